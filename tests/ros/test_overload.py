"""Overload: sensor messages far faster than the node classifies them (500 Hz per topic, 10x a
fast 50 Hz hand, for a minute by default) with ten experts. The node drops what it cannot take
and counts it (`lost_*` in /diagnostics, from the publishers' sequence numbers), its memory
stays flat, and it keeps answering with its models intact. The rates and the posteriors' delay
(99th percentile in the first and the last third of the run) are printed as a report, not
asserted: they are the machine's as much as the node's (docs/benchmarks.md, "Rate and
overload")."""
import os
import time

import rclpy

from conftest import DATASET
from helpers import RELIABLE, read_grasp
from stork_msgs.msg import ClassPosterior, GraspEvent
from test_node import client, teach  # noqa: F401  (the fixture)

CLASSES = ["blue_bear", "book", "empty_coke", "empty_vitamin_water", "full_vitamin_water",
           "lotion", "med_coke", "med_vitamin_water", "monkey_toy", "none"]


def rss_kib(pid):
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


def test_overload_drops_and_counts_with_flat_memory(client, stork_node):
    for k, c in enumerate(CLASSES):
        teach(client, k + 1, c, 1)
    rate = float(os.environ.get("STORK_OVERLOAD_RATE", "500"))
    seconds = float(os.environ.get("STORK_OVERLOAD_SECONDS", "60"))
    slices = [s for c in CLASSES for s in read_grasp(DATASET / f"{c}_2.txt")]
    joints = [client.joint_msg(0.0, enc) for enc, _ in slices]
    tactile = [client.tactile_msg(0.0, tax) for _, tax in slices]
    before = {}
    assert client.spin_until(lambda: before.update(client.diagnostics_values()) or
                             int(before.get("grasps", 0)) >= len(CLASSES), 5.0), before
    client.diagnostics.clear()
    received = {}
    client.create_subscription(ClassPosterior, "/stork/posterior", lambda m: received.setdefault(
        (m.header.stamp.sec, m.header.stamp.nanosec), time.perf_counter()), RELIABLE)
    sent, rss = {}, []
    grasp_id, n = 100, int(rate * seconds)
    period = 1.0 / rate
    t0 = time.perf_counter()
    for i in range(n):
        if i % 500 == 0:  # grasps of 500 steps (decision.max_grasp_steps is 600)
            if i:
                client.event(GraspEvent.END, grasp_id)
                grasp_id += 1
            client.event(GraspEvent.START, grasp_id)
        if i % int(rate * 5) == 0:
            rss.append(rss_kib(stork_node.proc.pid))
        client.clock_t += period
        j, t = joints[i % len(joints)], tactile[i % len(tactile)]
        client.stamp(j, client.clock_t)
        client.stamp(t, client.clock_t)
        client.joints.publish(j)
        sent[(t.header.stamp.sec, t.header.stamp.nanosec)] = time.perf_counter()
        client.tactile.publish(t)
        while (left := t0 + (i + 1) * period - time.perf_counter()) > 0:
            rclpy.spin_once(client, timeout_sec=min(left, 0.001))
    elapsed = time.perf_counter() - t0
    client.spin_for(3.0)
    client.event(GraspEvent.END, grasp_id)
    rss.append(rss_kib(stork_node.proc.pid))

    delays = [(sent[k], received[k] - sent[k]) for k in sent if k in received]
    delays.sort()
    assert delays, "no posterior at all"
    third = len(delays) // 3

    def p99(v):
        v = sorted(d for _, d in v)
        return v[int(0.99 * (len(v) - 1))]

    early, late = p99(delays[:third]), p99(delays[-third:])
    keys = {}
    assert client.spin_until(lambda: keys.update(client.diagnostics_values()) or
                             int(keys.get("grasps", 0)) >= int(before["grasps"]) + n // 500, 5.0), keys

    def grown(k):
        return int(keys.get(k, 0)) - int(before.get(k, 0))

    processed = grown("observations")
    print(f"\noverload: {n} tactile + {n} joint messages in {elapsed:.1f} s ({n / elapsed:.0f} Hz each); "
          f"{processed} classified ({processed / elapsed:.0f} Hz), {len(delays)} posteriors received; lost: "
          f"tactile {keys.get('lost_tactile')}, joint {keys.get('lost_joint_states')}, "
          f"unpaired {keys.get('dropped_unpaired')}; delay p99 first third {early * 1e3:.1f} ms, "
          f"last third {late * 1e3:.1f} ms; RSS {rss[1] / 1024:.1f} -> {rss[-1] / 1024:.1f} MiB "
          f"(samples {[round(r / 1024, 1) for r in rss]})")
    # Flat memory once running: from the sample at 20 s (samples every 5 s from the stream's
    # start), when the grasps kept for labels (node.finished_grasps_kept, 16 of one second
    # each here) have filled up, at most 4 MiB more.
    base = min(4, len(rss) - 1)
    assert max(rss[base:]) - rss[base] < 4 * 1024, rss
    # What did not become a posterior was counted as lost, unpaired or kept outside a grasp.
    accounted = grown("lost_tactile") + processed + grown("dropped_unpaired") + grown("outside_grasp")
    assert accounted == n, (accounted, n, before, keys)
    # The node still answers, with its ten experts.
    assert stork_node.alive()
    assert sorted(client.list_classes().classes) == sorted(CLASSES)
    teach(client, grasp_id + 1, "book", 3)
