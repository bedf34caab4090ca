"""`stork replay --record`: the recording is read back by an independent reader (rosbags), every
message decoded with the schemas embedded in the file alone (an empty type store), the
decisions and label requests compared with `stork replay`'s own output, and every message path of the shipped
Foxglove layout resolved on the recorded messages. Opens no DDS participant."""
import json
import re
import subprocess

import pytest

from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

from conftest import ROOT, stork_binary

BAG = ROOT / "bags/icub_grasps.mcap"
LAYOUT = ROOT / "foxglove/stork.json"
TOPICS = {"/joint_states", "/tactile_states", "/stork/grasp_event", "/stork/true_label",
          "/stork/posterior", "/stork/decision", "/stork/label_request"}


def record(tmp_path, *extra):
    """Runs `stork replay --record`; returns the recording's path and the replay's decisions."""
    rec, js = tmp_path / "rec.mcap", tmp_path / "replay.json"
    subprocess.run([stork_binary(), "replay", str(BAG), "--verbose", "false", "--config",
                    str(ROOT / "config/stork.yaml"), "--record", str(rec), "--json", str(js), *extra],
                   check=True, capture_output=True, text=True, timeout=600)
    return rec, json.loads(js.read_text())


def read_all(path):
    """Every message of the file by topic, decoded with its embedded schema only."""
    store = get_typestore(Stores.EMPTY)
    out = {}
    with AnyReader([path]) as reader:
        for c in reader.connections:
            assert c.msgdef.data, f"{c.topic}: no embedded schema"
            store.register(get_types_from_msg(c.msgdef.data, c.msgtype))
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, store.deserialize_cdr(raw, conn.msgtype)))
    return types, out


@pytest.fixture(scope="module")
def shuffled(tmp_path_factory):
    """A recording of the bag shuffled with seed 2, decoded, and the replay's decisions."""
    rec, replayed = record(tmp_path_factory.mktemp("record"), "--order", "shuffled", "--seed", "2")
    return (*read_all(rec), replayed)


def test_a_recording_holds_inputs_posteriors_decisions_and_label_requests_with_their_schemas(shuffled):
    types, msgs, replayed = shuffled
    assert set(types) == TOPICS, types
    assert types["/stork/posterior"] == "stork_msgs/msg/ClassPosterior"
    assert types["/stork/decision"] == "stork_msgs/msg/GraspDecision"
    assert types["/stork/label_request"] == "stork_msgs/msg/LabelRequest"
    # Log times never go back (the replay re-times every grasp onto one clock).
    for topic, ms in msgs.items():
        times = [t for t, _ in ms]
        assert times == sorted(times), topic
    # One posterior per tactile message the pipeline took, one end decision per grasp.
    assert len(msgs["/stork/posterior"]) == len(msgs["/tactile_states"])
    assert len(msgs["/stork/true_label"]) == len(replayed) == 200
    ends = [m for _, m in msgs["/stork/decision"] if not m.early]
    assert len(ends) == len(replayed)
    for d, r in zip(ends, replayed):
        assert d.label == r["label"] and d.passed == r["passed"] and d.novel == r["novel"], (d, r)
        assert abs(d.confidence - r["confidence"]) < 1e-12 and d.steps == r["steps"]
    # A label request right after each end decision that is passed or novel, and no other.
    asked = [(m.grasp_id, m.novel, m.passed) for _, m in msgs["/stork/label_request"]]
    assert asked == [(d.grasp_id, d.novel, d.passed) for d in ends if d.passed or d.novel]
    assert asked and len(asked) < len(ends), len(asked)
    assert [m.data for _, m in msgs["/stork/true_label"]] == [r["truth"] for r in replayed]
    for _, p in msgs["/stork/posterior"]:
        assert abs(sum(p.probabilities) + p.new_probability - 1.0) < 1e-9
        assert len(p.probabilities) == len(p.classes) == len(p.log_likelihoods)
        if p.classes:
            assert p.best_class in p.classes


def test_the_recording_replays_to_the_same_decisions(tmp_path):
    rec, replayed = record(tmp_path)
    again = tmp_path / "again.json"
    subprocess.run([stork_binary(), "replay", str(rec), "--verbose", "false", "--config",
                    str(ROOT / "config/stork.yaml"), "--json", str(again)],
                   check=True, capture_output=True, timeout=600)
    assert json.loads(again.read_text()) == replayed


def resolve(msg, path):
    """Follows a Foxglove message path (fields, `[i]`, `[:]`) on a decoded message; a slice
    continues with its first element. Returns the value reached."""
    for name, index in re.findall(r"\.?([A-Za-z_][A-Za-z0-9_]*)((?:\[[^\]]*\])*)", path):
        msg = getattr(msg, name)
        for i in re.findall(r"\[([^\]]*)\]", index):
            assert len(msg) > 0, f"{path}: empty at {name}"
            msg = msg[0] if i == ":" else msg[int(i)]
    return msg


def test_every_path_of_the_foxglove_layout_resolves_on_the_recording(shuffled):
    _, msgs, _ = shuffled
    layout = json.loads(LAYOUT.read_text())
    paths = []
    for panel in layout["configById"].values():
        paths += [p["value"] for p in panel.get("paths", [])]
        if "topicPath" in panel:
            paths.append(panel["topicPath"])
    assert paths
    for path in paths:
        topic = max((t for t in msgs if path == t or path.startswith(t + ".")), key=len, default=None)
        assert topic, f"{path}: no such topic in the recording"
        field = path[len(topic):]
        if not field:
            continue
        # The last posterior has every class (10 after the whole bag).
        value = resolve(msgs[topic][-1][1], field)
        assert isinstance(value, (int, float)) or hasattr(value, "dtype"), (path, value)
