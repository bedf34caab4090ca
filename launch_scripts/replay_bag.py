#!/usr/bin/env python3
"""Plays a bag of grasps (rosbag2 MCAP, e.g. bags/icub_grasps.mcap) to a running stork node
through rclpy: every message with its recorded timing scaled by --rate, and, instead of the
recorded /stork/true_label message, a call to /stork/label with that label once the node has
published its decision for the grasp. Prints each decision and the running accuracy.

    python launch_scripts/replay_bag.py bags/icub_grasps.mcap --rate 10 [--json OUT.json]

On the shared development machines run it inside the same loopback-only network namespace as
the node. Needs the ROS venv (launch_scripts/setup_ros_env.sh) with stork_msgs sourced.
"""
import argparse
import json
import sys
import time
from pathlib import Path

import rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from stork_msgs.msg import ClassPosterior, GraspDecision, GraspEvent, TactileState
from stork_msgs.srv import LabelFeedback

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
TYPES = {"/joint_states": JointState, "/tactile_states": TactileState,
         "/stork/grasp_event": GraspEvent, "/stork/true_label": String}


class Player(Node):
    def __init__(self, sensor_qos):
        super().__init__("stork_bag_player")
        self.pubs = {t: self.create_publisher(ty, t, sensor_qos if t in ("/joint_states", "/tactile_states")
                                              else RELIABLE)
                     for t, ty in TYPES.items() if t != "/stork/true_label"}
        self.decisions = {}
        self.posteriors = {}
        self.create_subscription(GraspDecision, "/stork/decision", self.on_decision, RELIABLE)
        self.create_subscription(ClassPosterior, "/stork/posterior", self.on_posterior, RELIABLE)
        self.label = self.create_client(LabelFeedback, "/stork/label")

    def on_decision(self, d):
        if not d.early:
            self.decisions[d.grasp_id] = d

    def on_posterior(self, p):
        self.posteriors[p.grasp_id] = self.posteriors.get(p.grasp_id, 0) + 1

    def spin_until(self, cond, timeout):
        end = time.time() + timeout
        while time.time() < end and not cond():
            rclpy.spin_once(self, timeout_sec=0.005)
        return cond()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bag")
    ap.add_argument("--rate", type=float, default=1.0, help="playback speed factor")
    ap.add_argument("--reliable", action="store_true",
                    help="publish the sensor topics reliably (for a node with node.sensor_qos: reliable)")
    ap.add_argument("--json", help="write the decisions grasp by grasp")
    ap.add_argument("--timeout", type=float, default=30.0, help="seconds to wait for discovery and replies")
    ap.add_argument("--settle", type=float, default=2.0,
                    help="seconds an END waits for the posteriors of the grasp's tactile messages")
    args = ap.parse_args()
    if args.rate <= 0:
        sys.exit("--rate must be positive")
    rclpy.init()
    player = Player(RELIABLE if args.reliable else qos_profile_sensor_data)
    ok = player.spin_until(lambda: player.label.service_is_ready() and all(
        p.get_subscription_count() > 0 for p in player.pubs.values()), args.timeout)
    if not ok:
        sys.exit("no stork node found (topics and /stork/label)")
    player.spin_until(lambda: False, 0.5)  # let discovery settle both ways

    rows, grasp_id, hits, known, seen, sent = [], None, 0, 0, set(), 0
    with AnyReader([Path(args.bag)]) as reader:
        conns = [c for c in reader.connections if c.topic in TYPES]
        t_bag0, t_wall0 = None, time.monotonic()
        for conn, t_ns, raw in reader.messages(connections=conns):
            if t_bag0 is None:
                t_bag0 = t_ns
            due = t_wall0 + (t_ns - t_bag0) * 1e-9 / args.rate
            while time.monotonic() < due:
                rclpy.spin_once(player, timeout_sec=max(0.0, min(0.005, due - time.monotonic())))
            if conn.topic == "/stork/grasp_event":
                ev = reader.deserialize(raw, conn.msgtype)
                grasp_id = ev.grasp_id
                if ev.event == GraspEvent.END:
                    # Topics are not ordered with each other: the END waits until the node
                    # has classified every tactile message of the grasp (or gives up).
                    if not player.spin_until(lambda: player.posteriors.get(grasp_id, 0) >= sent,
                                             args.settle):
                        print(f"grasp {grasp_id}: {player.posteriors.get(grasp_id, 0)} of {sent} "
                              f"steps classified before END", file=sys.stderr, flush=True)
                sent = 0
            elif conn.topic == "/tactile_states":
                sent += 1
            if conn.topic != "/stork/true_label":
                player.pubs[conn.topic].publish(bytes(raw))
                # Keep the joint state ahead of its tactile state on the wire, and a grasp
                # event ahead of the sensor messages after it (a START they overtake adopts
                # them anyway, by their stamps).
                gap = 0.005 if conn.topic == "/stork/grasp_event" else 0.003
                t_next = time.monotonic() + gap
                while time.monotonic() < t_next:
                    rclpy.spin_once(player, timeout_sec=0.001)
                continue
            truth = reader.deserialize(raw, conn.msgtype).data
            if not player.spin_until(lambda: grasp_id in player.decisions, args.timeout):
                sys.exit(f"no decision for grasp {grasp_id}")
            d = player.decisions[grasp_id]
            fut = player.label.call_async(LabelFeedback.Request(grasp_id=grasp_id, label=truth))
            if not player.spin_until(fut.done, args.timeout) or not fut.result().success:
                sys.exit(f"label of grasp {grasp_id} failed: {fut.result().message if fut.done() else 'timeout'}")
            if truth in seen:
                known += 1
                hits += d.label == truth
            seen.add(truth)
            rows.append({"grasp": len(rows) + 1, "grasp_id": grasp_id, "truth": truth, "label": d.label,
                         "confidence": d.confidence, "passed": d.passed, "steps": d.steps})
            acc = f"{hits / known:.3f} ({hits}/{known})" if known else "-"
            print(f"grasp {len(rows):>3} {truth:<20} -> {d.label!r:<22} {d.confidence:.3f}  accuracy {acc}",
                  flush=True)
    print(f"accuracy (grasps of known classes) {hits / known if known else 0.0:.3f}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    player.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
