"""/diagnostics of `stork node` through rclpy: the hand profile's name as `hardware_id`, and the
level each condition gives: OK while the sensors publish, WARN after a refused message, ERROR
when the sensors fall silent for `node.sensor_timeout` and when the model directory cannot be
written (ERROR until a write succeeds)."""
import shutil
import time

import rclpy

from conftest import DATASET, NodeProcess
from helpers import Client, read_grasp

OK, WARN, ERROR = 0, 1, 2


def level(s):
    """A status's level as a number (rclpy gives the byte field as bytes)."""
    return s.level[0] if isinstance(s.level, bytes) else s.level


def statuses(c, since):
    """The node's statuses among the reports received after report number `since`."""
    return [s for d in c.diagnostics[since:] for s in d.status if s.name == "stork: classifier"]


def spin_publishing(c, enc, cond, timeout):
    """Spins until `cond()`, publishing a joint state every 0.2 s: the sensors are alive."""
    end, due = time.time() + timeout, 0.0
    while time.time() < end:
        if time.time() >= due:
            c.clock_t += 0.2
            c.joints.publish(c.joint_msg(c.clock_t, enc))
            due = time.time() + 0.2
        if cond():
            return True
        rclpy.spin_once(c, timeout_sec=0.01)
    return cond()


def reported(c, since, lvl, words):
    """A condition: a status of level `lvl` whose message holds `words`, after report `since`."""
    return lambda: any(level(s) == lvl and words in s.message for s in statuses(c, since))


def test_levels_follow_the_conditions(ros, model_dir):
    node = NodeProcess(model_dir, extra=["--ros-args", "-p", "node.sensor_timeout:=2.0"]).start()
    c = Client()
    slices = read_grasp(DATASET / "book_1.txt")
    enc, taxels = slices[0]
    try:
        c.wait_connected()
        # OK while the sensors publish (one report after the first message may still count
        # the silence before it).
        mark = len(c.diagnostics)
        assert spin_publishing(c, enc, lambda: sum(level(s) == OK for s in statuses(c, mark)) >= 2,
                               10.0), [(level(s), s.message) for s in statuses(c, mark)]
        ok = [s for s in statuses(c, mark) if level(s) == OK][-1]
        assert ok.hardware_id == "icub_right_hand", ok.hardware_id
        assert ok.message == "0 classes, 0 observations, 0 rejected", ok.message
        values = {kv.key: kv.value for kv in ok.values}
        assert values["ignored_patches"] == "0" and values["store_write_failures"] == "0", values

        # A refused message: WARN in the next report, naming it; then OK again.
        mark = len(c.diagnostics)
        missing = c.tactile_msg(c.clock_t, taxels)
        missing.sensors = missing.sensors[:4]
        c.tactile.publish(missing)
        assert spin_publishing(c, enc, reported(c, mark, WARN, "1 inputs refused since the last report"),
                               10.0), [(level(s), s.message) for s in statuses(c, mark)]
        mark = len(c.diagnostics)
        assert spin_publishing(c, enc, reported(c, mark, OK, "rejected"), 10.0), \
            [(level(s), s.message) for s in statuses(c, mark)]

        # No sensor message for node.sensor_timeout: ERROR, naming the silence.
        mark = len(c.diagnostics)
        assert c.spin_until(reported(c, mark, ERROR, "(node.sensor_timeout 2 s)"), 10.0), \
            [(level(s), s.message) for s in statuses(c, mark)]
        silent = [s for s in statuses(c, mark) if level(s) == ERROR][-1]
        assert silent.message.startswith("no sensor message for "), silent.message
        assert silent.hardware_id == "icub_right_hand"

        # The journal cannot be written (its folder is a file now): ERROR from the grasp's end
        # until a write succeeds (the label, once the folder is back).
        shutil.rmtree(model_dir / "grasps")
        (model_dir / "grasps").write_text("in the way")
        d = c.send_grasp(slices, 1)
        assert d.steps == len(slices)
        mark = len(c.diagnostics)
        assert spin_publishing(c, enc, reported(c, mark, ERROR, "the model directory cannot be written"),
                               10.0), [(level(s), s.message) for s in statuses(c, mark)]
        failing = [s for s in statuses(c, mark) if level(s) == ERROR][-1]
        assert "grasps" in failing.message, failing.message
        (model_dir / "grasps").unlink()
        (model_dir / "grasps").mkdir()
        r = c.label(1, "book")
        assert r.success, r.message
        mark = len(c.diagnostics)
        assert spin_publishing(c, enc, reported(c, mark, OK, "1 classes"), 10.0), \
            [(level(s), s.message) for s in statuses(c, mark)]
        values = {kv.key: kv.value for kv in statuses(c, mark)[-1].values}
        assert values["store_write_failures"] == "1", values
    finally:
        c.destroy_node()
        assert node.stop() == 0
