"""Stamps and clocks through rclpy, as a robot's drivers behave on a bad day: a far-future stamp,
nanoseconds of a second or more, a clock that steps back by a second and by a day, unreadable
messages; the node follows /clock with use_sim_time; parameter errors name the key and value."""
import math
import time

import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rosgraph_msgs.msg import Clock

from conftest import DATASET, NodeProcess
from helpers import Client, RELIABLE, read_grasp
from test_node import client, teach  # noqa: F401  (the fixture)

REANCHOR_AFTER = 3  # node.stamp_reanchor_after in config/stork.yaml


def classified_step_for_step(client, grasp_id, cls, trial):
    # START after the last message sent (one stamped at or after it would be adopted).
    client.clock_t += 0.05
    slices = read_grasp(DATASET / f"{cls}_{trial}.txt")
    d = client.send_grasp(slices, grasp_id)
    ok = client.spin_until(lambda: len([p for p in client.posteriors if p.grasp_id == grasp_id])
                           >= len(slices), 5.0)
    n = len([p for p in client.posteriors if p.grasp_id == grasp_id])
    assert ok and n == len(slices) and d.steps == len(slices), (grasp_id, n, d.steps, len(slices))


def pair(client, t, sec_nanosec=None):
    """One joint state and one tactile message stamped `t` (or with these raw fields)."""
    enc, taxels = read_grasp(DATASET / "book_1.txt")[0]
    j, m = client.joint_msg(t - 0.01, enc), client.tactile_msg(t, taxels)
    if sec_nanosec:
        for msg in (j, m):
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec_nanosec
    client.joints.publish(j)
    client.spin_for(0.01)
    client.tactile.publish(m)
    client.spin_for(0.01)


def idle(client, n):
    """`n` joint and tactile pairs between grasps, as sensors stream."""
    for _ in range(n):
        client.clock_t += 0.1
        pair(client, client.clock_t)


def diagnostics_until(client, cond, timeout=5.0):
    keys = {}
    ok = client.spin_until(lambda: keys.update(client.diagnostics_values()) or cond(keys), timeout)
    return ok, keys


@pytest.fixture
def robot(client):
    """The client, its clock far enough from 0 that it can step back a day."""
    client.clock_t = 200_000.0
    return client


def test_bad_stamps_and_clock_jumps_never_make_the_node_deaf(robot):
    client = robot
    teach(client, 1, "book", 1)
    teach(client, 2, "lotion", 1)
    # A driver's glitch: stamped a day ahead of the node's clock.
    pair(client, time.time() + 86400.0)
    classified_step_for_step(client, 3, "book", 2)
    # Nanoseconds of a second and a half.
    pair(client, 0, (int(client.clock_t) + 1, 1_500_000_000))
    classified_step_for_step(client, 4, "lotion", 2)
    # The robot's clock steps back by a second, then by a day: the sensors stream on.
    for step in (1.0, 86400.0):
        client.clock_t -= step
        idle(client, REANCHOR_AFTER)
    classified_step_for_step(client, 5, "book", 3)
    ok, keys = diagnostics_until(client, lambda k: int(k.get("reanchored_tactile_states", 0)) >= 2)
    assert ok, "; ".join(f"{k}={v}" for k, v in sorted(keys.items()))
    assert int(keys["rejected_future_stamp"]) == 2, keys
    assert int(keys["rejected_malformed_stamp"]) == 2, keys
    assert int(keys["reanchored_joint_states"]) == 2, keys
    assert int(keys["rejected_backwards_stamp"]) == 2 * 2 * (REANCHOR_AFTER - 1), keys
    assert any("jumped back" in l.msg for l in client.rosout), "a warning on /rosout"
    assert int(keys["grasps_ended_by_jump"]) == 0, keys


def test_a_grasp_across_a_jump_ends_with_what_it_has(robot):
    client = robot
    teach(client, 1, "book", 1)
    slices = read_grasp(DATASET / "lotion_1.txt")
    client.event(0, 7)  # START of grasp 7
    client.spin_for(0.05)
    for enc, taxels in slices[:4]:
        client.clock_t += 0.1
        pair(client, client.clock_t)
    client.clock_t -= 3600.0
    idle(client, REANCHOR_AFTER)
    assert client.spin_until(lambda: any(d.grasp_id == 7 and not d.early for d in client.decisions))
    d = [d for d in client.decisions if d.grasp_id == 7 and not d.early][-1]
    assert d.steps == 4, d
    assert client.spin_until(lambda: any("grasp 7, begun before, ended there" in l.msg
                                         for l in client.rosout), 5.0)
    r = client.label(7, "lotion")
    assert r.success, r.message
    classified_step_for_step(client, 8, "book", 2)


def raw_cdr(*chunks):
    return b"\x00\x01\x00\x00" + b"".join(chunks)


def test_unreadable_messages_count_as_malformed_not_lost(client):
    # A readable pair first: the publishers' numbers are followed from it, so each unreadable
    # message after it leaves a gap that is not a loss.
    idle(client, 1)
    # Cut short inside the header, and a frame_id whose length is impossible.
    for payload in (raw_cdr(b"\x01\x00"), raw_cdr(b"\x05\x00\x00\x00\x00\x00\x00\x00\xf0\xff\xff\xff")):
        client.tactile.publish(payload)
        client.joints.publish(payload)
        client.spin_for(0.05)
    client.tactile.publish(raw_cdr(b"\x01\x00"))
    client.spin_for(0.05)
    idle(client, 2)
    ok, keys = diagnostics_until(client, lambda k: int(k.get("rejected_malformed_tactile_states", 0)) >= 3)
    assert ok, keys
    assert int(keys["rejected_malformed_joint_states"]) == 2, keys
    assert int(keys["lost_tactile"]) == 0 and int(keys["lost_joint_states"]) == 0, keys
    classified_step_for_step(client, 1, "book", 1)


def test_parameter_errors_name_the_key_and_the_value(client):
    params = AsyncParameterClient(client, "stork")
    assert params.wait_for_services(timeout_sec=10.0)
    for name, ptype, value, words in [
        ("decision.confidence_threshold", Parameter.Type.DOUBLE, math.nan, "decision.confidence_threshold = double NaN"),
        ("expert.rho", Parameter.Type.DOUBLE, math.inf, "expert.rho = double inf"),
        ("expert.capacity", Parameter.Type.STRING, "many", 'expert.capacity = string "many"'),
    ]:
        fut = params.set_parameters([Parameter(name, ptype, value)])
        assert client.spin_until(fut.done, 10.0)
        res = fut.result().results[0]
        assert not res.successful and words in res.reason, res.reason


@pytest.fixture
def sim_node(model_dir):
    n = NodeProcess(model_dir, extra=["--ros-args", "-p", "use_sim_time:=true"]).start()
    yield n
    n.stop()


def test_use_sim_time_follows_clock(ros, sim_node):
    c = Client()
    clock = c.create_publisher(Clock, "/clock", RELIABLE)
    try:
        c.wait_connected()
        assert c.spin_until(lambda: clock.get_subscription_count() > 0, 10.0)
        c.spin_for(2.5)
        assert c.diagnostics == [], "no report before simulated time runs"

        def tick(t):
            m = Clock()
            m.clock.sec, m.clock.nanosec = int(t), int(round((t % 1) * 1e9))
            clock.publish(m)
            c.spin_for(0.05)

        for t in (5000.0, 5000.5, 5001.0, 5002.0):
            tick(t)
        assert c.spin_until(lambda: len(c.diagnostics) >= 3, 5.0), len(c.diagnostics)
        stamps = [d.header.stamp.sec + d.header.stamp.nanosec * 1e-9 for d in c.diagnostics]
        assert stamps == [5000.0, 5001.0, 5002.0], stamps
        # Stamped 10 s ahead of simulated time: refused; a grasp on simulated time is classified.
        pair(c, 5012.0)
        c.clock_t = 4990.0
        classified_step_for_step(c, 1, "book", 1)
        tick(5003.0)
        ok, keys = diagnostics_until(c, lambda k: int(k.get("rejected_future_stamp", 0)) >= 2)
        assert ok, keys
        n = len(c.diagnostics)
        c.spin_for(2.5)
        assert len(c.diagnostics) == n, "the system clock does not time reports on simulated time"
    finally:
        c.destroy_node()
