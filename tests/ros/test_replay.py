"""The node plus the rclpy bag player over the whole dataset bag: the node's decisions grasp by
grasp equal those of `stork replay` on the same bag and order."""
import json

import pytest
import os
import subprocess
import sys

from conftest import ROOT, NodeProcess, stork_binary

BAG = ROOT / "bags/icub_grasps.mcap"


# Flaky under load (one grasp in 200 can lose an observation on the ROS path): opt-in with
# STORK_ROS_REPLAY=1 until that is fixed (issue 6 stays open).
@pytest.mark.skipif(os.environ.get("STORK_ROS_REPLAY") != "1", reason="opt-in: STORK_ROS_REPLAY=1")

def test_node_and_player_decide_like_native_replay(ros, model_dir, tmp_path):
    native = tmp_path / "native.json"
    subprocess.run([stork_binary(), "replay", str(BAG), "--order", "as-recorded", "--verbose", "false",
                    "--config", str(ROOT / "config/stork.yaml"), "--json", str(native)],
                   check=True, capture_output=True)
    expected = json.loads(native.read_text())
    node = NodeProcess(model_dir, extra=["--ros-args", "-p", "node.sensor_qos:=reliable"]).start()
    played = tmp_path / "played.json"
    try:
        rate = os.environ.get("STORK_REPLAY_RATE", "10")
        out = subprocess.run([sys.executable, str(ROOT / "launch_scripts/replay_bag.py"), str(BAG),
                              "--rate", rate, "--reliable", "--json", str(played)],
                             capture_output=True, text=True, timeout=600)
        assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
        print(out.stdout.splitlines()[-1])
    finally:
        node.stop()
    got = json.loads(played.read_text())
    assert len(got) == len(expected) == 200
    mismatches = [(e["grasp"], e["truth"], e["label"], g["label"], e["steps"], g["steps"])
                  for e, g in zip(expected, got)
                  if (e["truth"], e["label"], e["steps"]) != (g["truth"], g["label"], g["steps"])]
    refused = [l for l in node.log.read_text().splitlines() if "refused" in l]
    assert not mismatches, (mismatches[:10], refused[:10])
    for e, g in zip(expected, got):
        assert abs(e["confidence"] - g["confidence"]) < 1e-9
