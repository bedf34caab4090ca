"""End-to-end tests of `stork node` through rclpy: every topic and service, bad input, restart."""
import math

import pytest

from conftest import DATASET, NodeProcess
from helpers import FINGERS, Client, read_grasp
from sensor_msgs.msg import ChannelFloat32
from stork_msgs.srv import ForgetClass, LabelFeedback, SaveModels


@pytest.fixture
def client(ros, stork_node):
    c = Client()
    c.wait_connected()
    yield c
    c.destroy_node()


def teach(client, grasp_id, cls, trial):
    client.send_grasp(read_grasp(DATASET / f"{cls}_{trial}.txt"), grasp_id)
    r = client.label(grasp_id, cls)
    assert r.success, r.message
    return r


def test_grasps_posteriors_decisions_labels_and_class_list(client):
    r = teach(client, 1, "book", 1)
    assert r.created_class and r.num_classes == 1
    r = teach(client, 2, "lotion", 1)
    assert r.created_class and r.num_classes == 2
    slices = read_grasp(DATASET / "book_2.txt")
    d = client.send_grasp(slices, 3)
    assert d.label == "book" and d.steps == len(slices) and not d.early
    post = [p for p in client.posteriors if p.grasp_id == 3]
    assert [p.step for p in post] == list(range(1, len(slices) + 1)), "one posterior per step"
    for p in post:
        assert list(p.classes) == ["book", "lotion"]
        assert math.isclose(sum(p.probabilities) + p.new_probability, 1.0, rel_tol=1e-9)
        assert len(p.log_likelihoods) == 2
    assert post[-1].best_class == "book" and post[-1].confidence == max(post[-1].probabilities)
    r = client.label(0, "book")  # 0 = the most recent finished grasp
    assert r.success and not r.created_class and r.num_classes == 2, r.message
    lst = client.list_classes()
    assert lst.success and list(lst.classes) == ["book", "lotion"]
    assert list(lst.grasps_learned) == [2, 1] and all(b > 0 for b in lst.basis_vectors)
    assert client.spin_until(lambda: any("learned as \"book\"" in m.msg and m.name == "stork"
                                         for m in client.rosout), 5.0), "label logged to /rosout"
    assert client.spin_until(lambda: any(
        kv.key == "classes" and kv.value == "2"
        for d in client.diagnostics for s in d.status for kv in s.values), 5.0), "diagnostics at 1 Hz"
    v = client.diagnostics_values()
    # Every step took time in the handler and in transport; the recent p99 is at most the max.
    assert 0 < float(v["step_latency_p99_ms"]) <= float(v["step_latency_max_ms"]), v
    assert 0 < float(v["input_delay_p99_ms"]) < 5000, v


def test_forget_save_and_restart_keep_the_classes(ros, model_dir):
    node = NodeProcess(model_dir).start()
    c = Client()
    try:
        c.wait_connected()
        teach(c, 1, "book", 1)
        teach(c, 2, "none", 1)
        teach(c, 3, "lotion", 1)
        r = c.call(c.forget_cli, ForgetClass.Request(label="none"))
        assert r.success and r.reason == "", (r.message, r.reason)
        r = c.call(c.forget_cli, ForgetClass.Request(label="none"))
        assert not r.success and "no class" in r.message and r.reason == "unknown_class", r
        r = c.call(c.save_cli, SaveModels.Request())
        assert r.success and r.path == str(model_dir), r.message
    finally:
        c.destroy_node()
        node.stop()
    assert sorted(p.name for p in model_dir.glob("*.expert")) == ["book.expert", "lotion.expert"]
    node = NodeProcess(model_dir).start()
    c = Client()
    try:
        c.wait_connected()
        assert list(c.list_classes().classes) == ["book", "lotion"]
        # Grasps 1-3 are journalled, still labellable: a new grasp takes another id.
        d = c.send_grasp(read_grasp(DATASET / "lotion_2.txt"), 4)
        assert d.label == "lotion"
    finally:
        c.destroy_node()
        node.stop()


def test_bad_input_is_refused_and_the_node_keeps_answering(client, stork_node):
    slices = read_grasp(DATASET / "book_1.txt")
    client.event(0, 5)  # START
    client.spin_for(0.1)
    enc, taxels = slices[0]
    client.clock_t += 0.1
    client.joints.publish(client.joint_msg(client.clock_t, enc))
    bad = client.tactile_msg(client.clock_t, taxels)
    bad.sensors[1].values = bad.sensors[1].values[:11]  # 11 taxels
    client.tactile.publish(bad)
    nan = client.tactile_msg(client.clock_t, taxels)
    nan.sensors[0].values[3] = float("nan")
    client.tactile.publish(nan)
    renamed = client.tactile_msg(client.clock_t, taxels)
    renamed.sensors[2].name = "pinkie"  # ignored: "middle" is missing
    client.tactile.publish(renamed)
    missing = client.joint_msg(client.clock_t, enc)
    missing.name = missing.name[:-1]
    missing.position = missing.position[:-1]
    client.joints.publish(missing)
    client.joints.publish(client.joint_msg(client.clock_t - 50.0, enc))  # stamp going backwards
    four = client.tactile_msg(client.clock_t, taxels)
    four.sensors = four.sensors[:4]  # four fingertips
    client.tactile.publish(four)
    client.tactile.publish(client.tactile_msg(client.clock_t, taxels))  # good: one step
    client.tactile.publish(client.tactile_msg(client.clock_t, taxels))  # the same stamp again
    client.clock_t += 0.1
    client.tactile.publish(client.tactile_msg(client.clock_t, taxels))  # no joint state: refused at END
    client.event(0, 5)  # nested START
    client.spin_for(0.3)
    r = client.label(5, "book")
    assert not r.success and "in progress" in r.message, r.message
    client.event(1, 5)  # END
    client.event(1, 5)  # END without START
    client.spin_for(0.3)
    for grasp_id, label, words, reason in [
            (99, "book", "no finished grasp 99", "unknown_grasp"),
            (5, "", "must not be empty", "invalid_label"),
            (5, "x" * (1 << 20), "at most 128 bytes", "invalid_label")]:
        r = client.label(grasp_id, label)
        assert not r.success and words in r.message and r.reason == reason, (r.message, r.reason)
    assert stork_node.alive()
    assert list(client.list_classes().classes) == []
    keys = {}
    assert client.spin_until(lambda: keys.update(client.diagnostics_values())
                             or int(keys.get("rejected", 0)) >= 10, 5.0), keys
    for k in ["rejected_taxel_count", "rejected_non_finite", "rejected_missing_joint",
              "rejected_nested_start", "rejected_end_without_start",
              "rejected_backwards_stamp", "rejected_missing_finger", "rejected_duplicate_stamp",
              "dropped_unpaired"]:
        assert int(keys.get(k, 0)) >= 1, (k, keys)
    teach(client, 6, "book", 2)
    r = client.label(6, "lotion")
    assert not r.success and "already labelled" in r.message, r.message
    assert r.reason == "already_labelled", r.reason
    r = client.label(6, "book")
    assert not r.success and r.reason == "repeated_label", (r.message, r.reason)
    assert list(client.list_classes().classes) == ["book"]
    assert stork_node.alive()


def teach_two_and_classify(c):
    """Teaches book and lotion (grasps 1 and 2), then classifies lotion_2 as grasp 3: a posterior
    for every slice and the right decision. Returns lotion_2's slices."""
    teach(c, 1, "book", 1)
    teach(c, 2, "lotion", 1)
    slices = read_grasp(DATASET / "lotion_2.txt")
    d = c.send_grasp(slices, 3)
    assert d.label == "lotion" and d.steps == len(slices), d
    assert len([p for p in c.posteriors if p.grasp_id == 3]) == len(slices)
    return slices


def test_parameters_are_listed_read_and_set(client):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    params = AsyncParameterClient(client, "stork")
    assert params.wait_for_services(timeout_sec=10.0)

    def done(fut):
        assert client.spin_until(fut.done, 10.0)
        return fut.result()

    names = done(params.list_parameters()).result.names
    for k in ["decision.confidence_threshold", "expert.noise_variance", "features.differenced",
              "hand.joints", "hand.patches", "hand.taxels", "features.normalisation.encoder_range",
              "features.normalisation.pressure_range", "node.sensor_qos", "node.model_dir",
              "node.finished_grasps_kept", "node.diagnostics_period", "expert.prediction_precision"]:
        assert k in names, names
    got = done(params.get_parameters(["node.sensor_qos", "node.finished_grasps_kept",
                                      "node.diagnostics_period"]))
    assert [got.values[0].string_value, got.values[1].integer_value] == ["best_effort", 16], got
    res = done(params.set_parameters([Parameter("node.finished_grasps_kept", Parameter.Type.INTEGER, 3)]))
    assert not res.results[0].successful and "cannot change" in res.results[0].reason, res
    got = done(params.get_parameters(["decision.confidence_threshold", "features.differenced"]))
    assert got.values[0].double_value == 0.99 and got.values[1].bool_value is False

    # Early decisions happen with the default 2 steps; with 1000 steps none can.
    teach(client, 1, "book", 1)
    teach(client, 2, "lotion", 1)
    client.send_grasp(read_grasp(DATASET / "book_3.txt"), 3)
    assert any(d.early for d in client.decisions if d.grasp_id == 3)
    res = done(params.set_parameters([Parameter("decision.early_decision_steps", Parameter.Type.INTEGER, 1000)]))
    assert res.results[0].successful, res.results[0].reason
    client.send_grasp(read_grasp(DATASET / "book_4.txt"), 4)
    assert not any(d.early for d in client.decisions if d.grasp_id == 4)

    # The precision of predictions is fixed while the node runs (each expert's copy is built from
    # its training state, which stays in its file); the node goes on deciding at f32.
    got = done(params.get_parameters(["expert.prediction_precision"]))
    assert got.values[0].string_value == "f32", got
    res = done(params.set_parameters([Parameter("expert.prediction_precision", Parameter.Type.STRING, "f64")]))
    assert not res.results[0].successful and "cannot change" in res.results[0].reason, res
    client.send_grasp(read_grasp(DATASET / "book_5.txt"), 5)
    assert [d.label for d in client.decisions if d.grasp_id == 5] == ["book"], client.decisions

    for name, ptype, value, words in [
        ("decision.confidence_threshold", Parameter.Type.DOUBLE, 1.5, "must be in (0, 1]"),
        ("features.differenced", Parameter.Type.BOOL, True, "cannot change while the node runs"),
    ]:
        res = done(params.set_parameters([Parameter(name, ptype, value)]))
        assert not res.results[0].successful and words in res.results[0].reason, res.results[0].reason
    got = done(params.get_parameters(["decision.confidence_threshold", "decision.early_decision_steps",
                                      "expert.prediction_precision"]))
    assert got.values[0].double_value == 0.99 and got.values[1].integer_value == 1000
    assert got.values[2].string_value == "f32", got


PROBE = """
import sys, time, rclpy
from stork_msgs.srv import ListClasses
rclpy.init()
n = rclpy.create_node("probe")
c = n.create_client(ListClasses, sys.argv[1])
ok = c.wait_for_service(timeout_sec=float(sys.argv[2]))
if ok:
    f = c.call_async(ListClasses.Request())
    end = time.time() + 10
    while not f.done() and time.time() < end:
        rclpy.spin_once(n, timeout_sec=0.05)
    ok = f.done() and f.result().success
print("FOUND" if ok else "ABSENT")
"""


def test_domain_id_and_namespace_are_honoured(model_dir):
    import os
    import subprocess
    import sys

    node = NodeProcess(model_dir, extra=["--ros-args", "-r", "__ns:=/right_hand"],
                       env={"ROS_DOMAIN_ID": "7"}).start()
    try:
        def probe(domain, service, wait):
            env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
            out = subprocess.run([sys.executable, "-c", PROBE, service, str(wait)], env=env,
                                 capture_output=True, text=True, timeout=60)
            return out.stdout.strip().splitlines()[-1] if out.stdout.strip() else out.stderr
        assert probe(7, "/right_hand/stork/list_classes", 15) == "FOUND"
        assert probe(0, "/right_hand/stork/list_classes", 3) == "ABSENT"
    finally:
        node.stop()


def test_a_burst_of_1000_service_calls_is_answered(client, stork_node):
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from stork_msgs.srv import ListClasses
    teach(client, 1, "book", 1)
    # A client whose own queue holds the whole burst (the default keeps the last 10).
    deep = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
    lister = client.create_client(ListClasses, "/stork/list_classes", qos_profile=deep)
    labeller = client.create_client(LabelFeedback, "/stork/label", qos_profile=deep)
    assert client.spin_until(lambda: lister.service_is_ready() and labeller.service_is_ready(), 10.0)
    client.spin_for(0.5)
    futures = [lister.call_async(ListClasses.Request()) for _ in range(1000)]
    futures += [labeller.call_async(LabelFeedback.Request(grasp_id=77, label="x")) for _ in range(100)]
    assert client.spin_until(lambda: all(f.done() for f in futures), 60.0), \
        f"{sum(f.done() for f in futures)} of {len(futures)} answered"
    assert all(f.result().success and list(f.result().classes) == ["book"] for f in futures[:1000])
    assert all(not f.result().success and "no finished grasp 77" in f.result().message for f in futures[1000:])
    assert stork_node.alive()
    assert list(client.list_classes().classes) == ["book"]


def test_a_second_node_on_the_same_model_directory_is_refused(ros, stork_node, model_dir):
    with pytest.raises(RuntimeError, match="in use by another stork process"):
        NodeProcess(model_dir).start()
    assert stork_node.alive()


def test_an_object_never_taught_is_flagged_novel_and_passed(client):
    """Three classes taught three grasps each; a grasp of an untaught object is published with
    `novel` and `passed` set and its posterior over the known classes; a known one is not."""
    gid = 0
    for trial in (1, 2, 3):
        for cls in ("book", "lotion", "blue_bear"):
            gid += 1
            teach(client, gid, cls, trial)
    for cls in ("monkey_toy", "med_coke"):
        gid += 1
        d = client.send_grasp(read_grasp(DATASET / f"{cls}_1.txt"), gid)
        assert d.novel and d.passed, (cls, d)
        post = [p for p in client.posteriors if p.grasp_id == gid]
        assert post and list(post[-1].classes) == ["book", "lotion", "blue_bear"]
    gid += 1
    d = client.send_grasp(read_grasp(DATASET / "book_4.txt"), gid)
    assert d.label == "book" and not d.novel and not d.passed, d


def test_tactile_msgs_type_is_taken_when_configured(ros, model_dir):
    """With `node.tactile_type:=tactile_msgs/msg/TactileState` the node classifies and learns
    from tactile_msgs messages (the fixture package in tests/ros/fixtures). A publisher of one
    type does not match a subscription of the other, so no decision would come if the setting
    were ignored."""
    from tactile_msgs.msg import TactileState as ToolboxTactileState
    node = NodeProcess(model_dir, extra=[
        "--ros-args", "-p", "node.tactile_type:=tactile_msgs/msg/TactileState"]).start()
    c = Client(tactile_type=ToolboxTactileState)
    try:
        c.wait_connected()
        teach_two_and_classify(c)
    finally:
        c.destroy_node()
        node.stop()


THREE_JOINTS = ["r_thumb_proximal", "r_thumb_distal", "r_index_proximal", "r_index_distal",
                "r_middle_proximal", "r_middle_distal"]


def test_a_three_finger_hand_is_classified_and_other_hands_are_refused(ros, model_dir):
    """The node started with config/three_finger.yaml takes 6 joints and 3 fingertips, learns
    and classifies grasps of that hand (derived from the iCub recordings), takes a message of
    the iCub's five fingertips ignoring (and counting) the two it does not name, and refuses at
    start a model directory of another hand, naming both."""
    node = NodeProcess(model_dir, config="config/three_finger.yaml").start()
    c = Client(joints=THREE_JOINTS, fingers=["thumb", "index", "middle"])
    try:
        c.wait_connected()
        slices = teach_two_and_classify(c)
        assert list(c.list_classes().classes) == ["book", "lotion"]

        enc, taxels = slices[0]
        c.event(0, 4)  # START
        c.spin_for(0.1)
        c.clock_t += 0.1
        c.joints.publish(c.joint_msg(c.clock_t, enc))
        five = c.tactile_msg(c.clock_t, taxels)
        five.sensors = [ChannelFloat32(name=n, values=[float(v) for v in vals])
                        for n, vals in zip(FINGERS, taxels)]
        c.tactile.publish(five)
        c.spin_for(0.3)
        c.event(1, 4)  # END
        assert c.spin_until(lambda: any(p.grasp_id == 4 and p.step == 1 for p in c.posteriors), 5.0), \
            "the five fingertips' message is classified from the three the profile names"
        keys = {}
        assert c.spin_until(lambda: keys.update(c.diagnostics_values())
                            or int(keys.get("ignored_patches", 0)) >= 2, 5.0), keys
        assert "rejected_missing_finger" not in keys, keys
    finally:
        c.destroy_node()
        assert node.stop() == 0
    assert len(list(model_dir.glob("*.expert"))) == 2

    # The same directory under the iCub profile: refused at start, both profiles named.
    with pytest.raises(RuntimeError) as refused:
        NodeProcess(model_dir).start()
    msg = str(refused.value)
    assert "expert learned with hand profile three_finger" in msg, msg
    assert "the configuration's hand profile is icub_right_hand" in msg, msg
    assert len(list(model_dir.glob("*.expert"))) == 2
