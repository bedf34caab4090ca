#!/usr/bin/env python3
"""End-to-end latency of a stork node: the time from an rclpy publisher's tactile message to the
posterior for it arriving at an rclpy subscriber, at each --rates (Hz), with one expert per
class of the iCub dataset taught first (through the topics and /stork/label, like a user).

Starts its own node ($STORK_BIN; a fresh model directory, or --model-dir as it is) and must run
inside a loopback-only network namespace (it refuses otherwise):

    bash launch_scripts/in_loopback_ns.sh python launch_scripts/e2e_latency.py --json e2e.json

`stork bench speed --e2e` runs it so. Prints p50, p99, min and max per rate; the JSON has
`e2e_p50_ms` and `e2e_p99_ms` (maps from rate) and the details. With `--dashboard-pages N` the
node serves its dashboard (`--dashboard 127.0.0.1:0`) and N headless Chromium pages stay open
on it while measuring (selenium and the system browser: scripts/setup_browser.sh).
"""
import argparse
import json
import re
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests/ros"))
from conftest import DATASET, NodeProcess  # noqa: E402  (refuses outside a loopback namespace)
from helpers import RELIABLE, Client, read_grasp  # noqa: E402

import rclpy  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from stork_msgs.msg import ClassPosterior, GraspEvent, TactileState  # noqa: E402

CLASSES = ["blue_bear", "book", "empty_coke", "empty_vitamin_water", "full_vitamin_water",
           "lotion", "med_coke", "med_vitamin_water", "monkey_toy", "none"]
STEPS_PER_GRASP = 250  # below decision.max_grasp_steps (600)


def percentile(sorted_v, q):
    """Nearest-rank percentile of a sorted list."""
    k = max(0, min(len(sorted_v) - 1, int(round(q / 100 * len(sorted_v) + 0.5)) - 1))
    return sorted_v[k]


def steps(slices, grasps):
    """The stream: (joints and taxels, whether a grasp starts there), for ever. With `grasps`
    (lists of slices) each grasp as recorded, one after another; otherwise `slices` over and
    over in grasps of STEPS_PER_GRASP."""
    i = 0
    while True:
        if grasps:
            for k, s in enumerate(grasps[i % len(grasps)]):
                yield s, k == 0
        else:
            yield slices[i % len(slices)], i % STEPS_PER_GRASP == 0
        i += 1


def measure(client, rate, seconds, stream, grasp_id, breakdown):
    """Streams joint and tactile messages at `rate` for `seconds`; returns latencies in ms, the
    number of tactile messages without a posterior, the next grasp id and, with `breakdown`,
    where the time goes (see `parts`)."""
    received, looped, infos, sent_wall = {}, {}, {}, {}

    def on_posterior(m, info):
        key = (m.header.stamp.sec, m.header.stamp.nanosec)
        received.setdefault(key, time.perf_counter())
        infos.setdefault(key, (info["source_timestamp"], info["received_timestamp"], time.time_ns()))

    sub = client.create_subscription(ClassPosterior, "/stork/posterior", on_posterior, RELIABLE)
    loop_sub = breakdown and client.create_subscription(
        TactileState, "/tactile_states",
        lambda m: looped.setdefault((m.header.stamp.sec, m.header.stamp.nanosec), time.perf_counter()),
        qos_profile_sensor_data)
    if loop_sub:
        client.spin_for(0.3)  # discovery of the client's own subscription
    sent = {}
    period = 1.0 / rate
    n = int(seconds * rate)
    t_next = time.perf_counter()
    for i in range(n):
        (enc, taxels), starts = next(stream)
        if starts:
            if i:
                # Every step of the grasp classified before its END (as a hand's controller
                # would end it); the stream restarts after the new START.
                client.spin_until(lambda: all(k in received for k in sent), 1.0)
                client.event(GraspEvent.END, grasp_id)
                grasp_id += 1
            client.event(GraspEvent.START, grasp_id)
            client.spin_for(0.05)
            t_next = time.perf_counter()
        client.clock_t += period
        client.joints.publish(client.joint_msg(client.clock_t, enc))
        msg = client.tactile_msg(client.clock_t, taxels)
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        sent_wall[key] = time.time_ns()
        sent[key] = time.perf_counter()
        client.tactile.publish(msg)
        t_next += period
        while (left := t_next - time.perf_counter()) > 0:
            rclpy.spin_once(client, timeout_sec=min(left, 0.002))
    client.spin_until(lambda: all(k in received for k in sent), 2.0)
    client.event(GraspEvent.END, grasp_id)
    client.spin_for(0.2)
    client.destroy_subscription(sub)
    if loop_sub:
        client.destroy_subscription(loop_sub)
    lat = sorted((received[k] - t) * 1e3 for k, t in sent.items() if k in received)
    return lat, len(sent) - len(lat), grasp_id + 1, breakdown and parts(sent, looped, sent_wall, infos)


def parts(sent, looped, sent_wall, infos):
    """p50 and p99 in ms of the pieces of the path, from the posteriors' DDS timestamps (one
    clock, this machine's): `to_node_written` from the tactile publish to the node's write of
    the posterior (rclpy publish, transport, the node's DDS reception, its handler, its write);
    `back_transport` from that write to Fast DDS receiving it; `client_dispatch` from there to
    the rclpy callback; and `loopback` (the client receiving its own tactile message: one hop of
    rclpy and DDS without the node). The loopback subscription shares the client's executor
    with the posteriors', so the end-to-end figures of such a run are a little perturbed."""
    def p(v):
        v = sorted(v)
        return {"p50_ms": percentile(v, 50), "p99_ms": percentile(v, 99), "max_ms": v[-1]} if v else {}
    return {
        "to_node_written": p((src - sent_wall[k]) * 1e-6 for k, (src, _, _) in infos.items()),
        "back_transport": p((rcv - src) * 1e-6 for src, rcv, _ in infos.values()),
        "client_dispatch": p((cb - rcv) * 1e-6 for _, rcv, cb in infos.values()),
        "loopback": p((looped[k] - t) * 1e3 for k, t in sent.items() if k in looped),
    }


def open_page(url):
    """A headless Chromium page (the system browser) showing `url`, its stream connected."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.support.ui import WebDriverWait
    o = webdriver.ChromeOptions()
    o.binary_location = "/usr/bin/chromium"
    for a in ["--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1280,900"]:
        o.add_argument(a)
    d = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=o)
    d.get(url)
    WebDriverWait(d, 60).until(lambda d: "connected" in d.find_element("id", "status").text)
    return d


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", type=float, nargs="+", default=[10.0, 50.0])
    ap.add_argument("--seconds", type=float, default=20.0, help="streaming time per rate")
    ap.add_argument("--teach", type=int, default=2, help="grasps taught per class before measuring")
    ap.add_argument("--json", help="write the figures here")
    ap.add_argument("--model-dir", type=Path, default=None,
                    help="start the node on this model directory (as it is: nothing is taught, "
                         "--teach only picks the dataset trial streamed) instead of a fresh one "
                         "taught through the topics, e.g. the 1000 experts `stork bench classes "
                         "--model-dir` writes")
    ap.add_argument("--as-recorded", action="store_true",
                    help="stream each grasp as the dataset recorded it, one object per grasp, "
                         "instead of the grasps' steps over and over in grasps of "
                         f"{STEPS_PER_GRASP} steps")
    ap.add_argument("--breakdown", action="store_true",
                    help="also report where the time goes (from DDS timestamps, and a loopback "
                         "subscription that perturbs the end-to-end figures a little)")
    ap.add_argument("--dashboard-pages", type=int, default=None, metavar="N",
                    help="serve the dashboard and keep N browser pages open on it")
    args = ap.parse_args()
    rclpy.init()
    with tempfile.TemporaryDirectory() as tmp:
        models = args.model_dir or Path(tmp) / "models"
        models.mkdir(exist_ok=True)
        dashboard = args.dashboard_pages is not None
        node = NodeProcess(models, extra=["--dashboard", "127.0.0.1:0"] if dashboard else []).start()
        pages = []
        try:
            if dashboard:
                url = re.search(r"dashboard: (http://\S+)", node.log.read_text()).group(1)
                pages = [open_page(url) for _ in range(args.dashboard_pages)]
            client = Client()
            client.wait_connected()
            grasp_id = 1
            for trial in range(1, 0 if args.model_dir else args.teach + 1):
                for c in CLASSES:
                    client.send_grasp(read_grasp(DATASET / f"{c}_{trial}.txt"), grasp_id, period=0.004)
                    r = client.label(grasp_id, c)
                    if not r.success:
                        sys.exit(f"label refused: {r.message}")
                    grasp_id += 1
            experts = len(client.list_classes().classes)
            recorded = [read_grasp(DATASET / f"{c}_{args.teach + 1}.txt") for c in CLASSES]
            slices = [s for g in recorded for s in g]
            out = {"e2e_p50_ms": {}, "e2e_p99_ms": {}, "e2e": {},
                   "dashboard_pages": args.dashboard_pages}
            print(f"end-to-end latency, tactile published -> posterior received, {experts} experts"
                  + (f", dashboard with {len(pages)} pages open" if dashboard else ""))
            for rate in args.rates:
                lat, lost, grasp_id, pieces = measure(client, rate, args.seconds,
                                                      steps(slices, args.as_recorded and recorded),
                                                      grasp_id,
                                                      args.breakdown)
                if not lat:
                    sys.exit(f"no posterior received at {rate:g} Hz")
                key = f"{rate:g}"
                p50, p99 = percentile(lat, 50), percentile(lat, 99)
                out["e2e_p50_ms"][key], out["e2e_p99_ms"][key] = p50, p99
                out["e2e"][key] = {"p50_ms": p50, "p99_ms": p99, "min_ms": lat[0], "max_ms": lat[-1],
                                   "messages": len(lat) + lost, "lost": lost, "experts": experts}
                print(f"  {rate:>5g} Hz: p50 {p50:.3f} ms, p99 {p99:.3f} ms, min {lat[0]:.3f}, "
                      f"max {lat[-1]:.3f} ms over {len(lat)} messages ({lost} without posterior)",
                      flush=True)
                if pieces:
                    out["e2e"][key]["parts"] = pieces
                    for name, f in pieces.items():
                        print(f"         {name}: " + ", ".join(f"{k} {v:.3f}" for k, v in f.items()),
                              flush=True)
            # The node's own figures: the time in its tactile handler for a step that produced a
            # posterior, mean and max over all its steps (teaching included), p99 of the last
            # 1024; and the p99 delay from the publisher's source timestamp to the handler.
            client.spin_for(1.5)
            diag = client.diagnostics_values()
            node_figs = {k: float(diag[k]) for k in ("step_latency_mean_ms", "step_latency_max_ms",
                                                 "step_latency_p99_ms", "input_delay_p99_ms",
                                                 "basis_vectors") if k in diag}
            out["e2e_node"] = node_figs
            print("  node's tactile handler: " + ", ".join(f"{k} {v:g}" for k, v in node_figs.items()))
            client.destroy_node()
        finally:
            for p in pages:
                p.quit()
            node.stop()
    rclpy.shutdown()
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
