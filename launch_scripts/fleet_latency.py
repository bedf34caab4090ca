#!/usr/bin/env python3
"""What a fleet of stork nodes costs over DDS: the time from a label on one node until another
node has learned it (p50, p99), and the time a node started late with an empty model directory
takes to catch up on 1000 records.

Starts its own nodes ($STORK_BIN, fresh model directories, namespaces /robot_a, /robot_b,
/robot_c) and must run inside a loopback-only network namespace (it refuses otherwise):

    STORK_BIN=target/release/stork bash launch_scripts/in_loopback_ns.sh python launch_scripts/fleet_latency.py

Latency: grasps of the iCub dataset are sent to robot_a and labelled there; from the moment the
label is sent, robot_b's stork/list_classes is asked back to back until it counts the label
(each answer takes about a millisecond). Catch-up: 1000 records (the dataset's grasps under 50
classes, 20 each) are written on the fleet topic and taken by robot_a and robot_b; then robot_c
starts, and the time is from its start until its list counts all 1000.
"""
import argparse
import json
import sys
import tempfile
import time
import uuid
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests/ros"))
from conftest import DATASET, NodeProcess  # noqa: E402  (refuses outside a loopback namespace)
from helpers import Client, read_grasp  # noqa: E402

import rclpy  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from stork_msgs.msg import FleetRecord  # noqa: E402

CLASSES = ["blue_bear", "book", "empty_coke", "empty_vitamin_water", "full_vitamin_water",
           "lotion", "med_coke", "med_vitamin_water", "monkey_toy", "none"]
DURABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_LAST)


def percentile(sorted_v, q):
    k = max(0, min(len(sorted_v) - 1, int(round(q / 100 * len(sorted_v) + 0.5)) - 1))
    return sorted_v[k]


def node(root, robot):
    d = root / robot
    d.mkdir()
    args = ["--ros-args", "-r", f"__ns:=/{robot}", "-p", "fleet.enabled:=true",
            "-p", "fleet.name:=bench", "-p", "fleet.history_depth:=2000"]
    return NodeProcess(d, extra=args).start()


def total(c):
    return sum(c.list_classes().grasps_learned)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--labels", type=int, default=100, help="labels timed")
    ap.add_argument("--records", type=int, default=1000, help="records of the catch-up")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    rclpy.init()
    root = Path(tempfile.mkdtemp(prefix="stork-fleet-bench-"))
    nodes, clients = [], []
    try:
        a, b = node(root, "robot_a"), node(root, "robot_b")
        nodes += [a, b]
        ca, cb = Client(ns="/robot_a"), Client(ns="/robot_b")
        clients += [ca, cb]
        ca.wait_connected()
        cb.wait_connected()
        records = []
        ca.create_subscription(FleetRecord, "/stork_fleet/bench/records", records.append, DURABLE)
        latency, ack = [], []
        for k in range(args.labels):
            cls = CLASSES[k % len(CLASSES)]
            trial = 1 + (k // len(CLASSES)) % 20
            ca.send_grasp(read_grasp(DATASET / f"{cls}_{trial}.txt"), k + 1, period=0.005)
            before = total(cb)
            t0 = time.perf_counter()
            r = ca.label(k + 1, cls)
            ack.append(time.perf_counter() - t0)
            assert r.success, r.message
            while total(cb) == before:
                pass
            latency.append(time.perf_counter() - t0)
        latency.sort()
        ack.sort()
        out = {
            "labels": args.labels,
            "label_ack_p50_ms": percentile(ack, 50) * 1e3,
            "learned_elsewhere_p50_ms": percentile(latency, 50) * 1e3,
            "learned_elsewhere_p99_ms": percentile(latency, 99) * 1e3,
            "learned_elsewhere_max_ms": latency[-1] * 1e3,
        }
        print(f"label on robot_a learned by robot_b: p50 {out['learned_elsewhere_p50_ms']:.1f} ms, "
              f"p99 {out['learned_elsewhere_p99_ms']:.1f} ms, max {out['learned_elsewhere_max_ms']:.1f} ms "
              f"over {args.labels} labels (robot_a's own acknowledgement: p50 {out['label_ack_p50_ms']:.1f} ms)")
        # Catch-up: the real records, relabelled into 50 classes of 20, written on the topic.
        assert ca.spin_until(lambda: len(records) >= args.labels, 30.0)
        pub = ca.create_publisher(FleetRecord, "/stork_fleet/bench/records", DURABLE)
        ca.spin_for(1.0)
        base = total(ca)
        for k in range(args.records):
            src = records[k % args.labels]
            m = FleetRecord()
            for f in FleetRecord.get_fields_and_field_types():
                setattr(m, f, getattr(src, f))
            m.id, m.origin = str(uuid.uuid4()), "/robot_z/stork"
            m.label = f"class_{k % 50:02d}"
            m.stamp_ns = src.stamp_ns + 1_000_000_000 + k
            pub.publish(m)
            ca.spin_for(0.002)
        want = base + args.records
        assert ca.spin_until(lambda: total(ca) == want, 300.0), (total(ca), want)
        assert cb.spin_until(lambda: total(cb) == want, 300.0), (total(cb), want)
        t0 = time.perf_counter()
        c = node(root, "robot_c")
        nodes.append(c)
        cc = Client(ns="/robot_c")
        clients.append(cc)
        cc.wait_connected()
        deadline = time.time() + 600
        while total(cc) != want:
            assert time.time() < deadline, "robot_c did not catch up"
            cc.spin_for(0.05)
        out["catch_up_records"] = want
        out["catch_up_s"] = time.perf_counter() - t0
        print(f"robot_c, started late with an empty model directory, held all {want} records "
              f"and their experts {out['catch_up_s']:.1f} s after its start")
        if args.json:
            args.json.write_text(json.dumps(out, indent=1))
    finally:
        for cl in clients:
            cl.destroy_node()
        for n in nodes:
            n.stop()
        rclpy.shutdown()


if __name__ == "__main__":
    main()
