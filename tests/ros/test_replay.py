"""The node plus the rclpy bag player over the whole dataset bag: the node's decisions grasp by
grasp equal those of `stork replay` on the same bag and order."""
import json
import os
import subprocess
import sys

from conftest import ROOT, NodeProcess, stork_binary

BAG = ROOT / "bags/icub_grasps.mcap"


def play(model_dir, played):
    """Runs a fresh node and the player over the bag; returns the player's process result and
    the node's log."""
    node = NodeProcess(model_dir, extra=["--ros-args", "-p", "node.sensor_qos:=reliable"]).start()
    try:
        rate = os.environ.get("STORK_REPLAY_RATE", "5")
        out = subprocess.run([sys.executable, str(ROOT / "launch_scripts/replay_bag.py"), str(BAG),
                              "--rate", rate, "--reliable", "--json", str(played)],
                             capture_output=True, text=True, timeout=900)
    finally:
        node.stop()
    return out, node.log.read_text()


def test_node_and_player_decide_like_native_replay(ros, model_dir, tmp_path):
    native = tmp_path / "native.json"
    subprocess.run([stork_binary(), "replay", str(BAG), "--order", "as-recorded", "--verbose", "false",
                    "--config", str(ROOT / "config/stork.yaml"), "--json", str(native)],
                   check=True, capture_output=True)
    expected = json.loads(native.read_text())
    played = tmp_path / "played.json"
    out, log = play(model_dir, played)
    if "before END" in out.stderr:
        # A sensor message the node never received (the player counts the posteriors of each
        # grasp): seen only with both cores saturated by other work, never as a wrong decision.
        # One fresh run with new models; a second loss fails the test.
        print("retrying once after a lost message:", out.stderr.strip().splitlines()[-1])
        for f in model_dir.iterdir():
            if f.is_file():
                f.unlink()
        out, log = play(model_dir, played)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    print(out.stdout.splitlines()[-1])
    # Every step reached the node before its END (the player says so when one did not).
    assert "before END" not in out.stderr, out.stderr[-3000:]
    got = json.loads(played.read_text())
    assert len(got) == len(expected) == 200
    mismatches = [(e["grasp"], e["truth"], e["label"], g["label"], e["steps"], g["steps"])
                  for e, g in zip(expected, got)
                  if (e["truth"], e["label"], e["steps"]) != (g["truth"], g["label"], g["steps"])]
    refused = [line for line in log.splitlines() if "refused" in line]
    assert not mismatches, (mismatches[:10], refused[:10])
    for e, g in zip(expected, got):
        assert abs(e["confidence"] - g["confidence"]) < 1e-9
