"""A fleet of stork nodes that learns as one (docs/fleet.md): three nodes in the namespaces
robot_a, robot_b and robot_c, each taught its own classes, classify every class; one killed
with SIGKILL while labels and records arrive catches up when it restarts; a fourth node started
with an empty model directory converges; at the end every node's expert files are identical. An
rclpy reader of the fleet topic checks the records' fields; a record of another hand profile is
refused; a burst of 100 records in a second is taken whole; a node that joins after the
durability depth is passed gets the rest through the summaries."""
import hashlib
import signal
import time
import uuid

from conftest import DATASET, NodeProcess
from helpers import Client, icub_layout, read_grasp
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from stork_msgs.msg import FleetRecord

DURABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_LAST)


def fleet_node(tmp_path, robot, fleet, model_dir=None, enabled=True):
    d = model_dir or tmp_path / f"models_{robot}"
    d.mkdir(exist_ok=True)
    args = ["--ros-args", "-r", f"__ns:=/{robot}", "-p", f"fleet.enabled:={str(enabled).lower()}",
            "-p", f"fleet.name:={fleet}", "-p", "fleet.summary_period:=1.0"]
    return NodeProcess(d, extra=args).start()


def experts(model_dir):
    """The SHA-256 of each expert file, by file name."""
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(model_dir.glob("*.expert"))}


def learned(c):
    r = c.list_classes()
    return dict(zip(r.classes, r.grasps_learned))


def teach(c, plan, first_id):
    """Sends and labels the grasps of `plan` [(class, trial)]; returns the next grasp id."""
    gid = first_id
    for cls, trial in plan:
        c.send_grasp(read_grasp(DATASET / f"{cls}_{trial}.txt"), gid, period=0.01)
        r = c.label(gid, cls)
        assert r.success, r.message
        gid += 1
    return gid


def wait_converged(clients, want, timeout=60.0):
    """Spins every client until each lists the classes and counts `want`."""
    end = time.time() + timeout
    while time.time() < end:
        got = [learned(c) for c in clients]
        if all(g == want for g in got):
            return got
        for c in clients:
            c.spin_for(0.1)
    raise AssertionError(f"not converged to {want}: {got}")


TAUGHT = {"robot_a": ["book", "lotion"], "robot_b": ["blue_bear", "monkey_toy"],
          "robot_c": ["full_coke", "empty_vitamin_water"]}
TEACH_TRIALS, TEST_TRIALS = [1, 2, 3], [11, 12]


def test_three_nodes_taught_apart_classify_every_class_as_one_taught_all(ros, tmp_path):
    robots = list(TAUGHT)
    nodes = {r: fleet_node(tmp_path, r, "as_one") for r in robots}
    single = fleet_node(tmp_path, "robot_single", "as_one", enabled=False)
    clients = {r: Client(ns=f"/{r}") for r in [*robots, "robot_single"]}
    try:
        for c in clients.values():
            c.wait_connected()
        for r in robots:
            teach(clients[r], [(cls, t) for cls in TAUGHT[r] for t in TEACH_TRIALS], 1)
        everything = [(cls, t) for r in robots for cls in TAUGHT[r] for t in TEACH_TRIALS]
        teach(clients["robot_single"], everything, 1)
        want = {cls: len(TEACH_TRIALS) for r in robots for cls in TAUGHT[r]}
        wait_converged([clients[r] for r in robots], want)
        tests = [(cls, t) for r in robots for cls in TAUGHT[r] for t in TEST_TRIALS]
        decided = {}
        for r, c in clients.items():
            decided[r] = [c.send_grasp(read_grasp(DATASET / f"{cls}_{t}.txt"), 100 + k, period=0.01)
                          for k, (cls, t) in enumerate(tests)]
        accuracy = {r: sum(d.label == cls for d, (cls, _) in zip(ds, tests)) / len(tests)
                    for r, ds in decided.items()}
        print(f"fleet accuracy {accuracy} on {len(tests)} grasps")
        for r in robots:
            assert accuracy[r] >= accuracy["robot_single"] - 1 / len(tests), accuracy
            # The same experts: the same decisions, to the last bit of the confidence.
            assert [(d.label, d.confidence) for d in decided[r]] == \
                [(d.label, d.confidence) for d in decided["robot_a"]], r
        files = {r: experts(nodes[r].model_dir) for r in robots}
        assert len(files["robot_a"]) == 6
        assert files["robot_a"] == files["robot_b"] == files["robot_c"]
    finally:
        for c in clients.values():
            c.destroy_node()
        for n in [*nodes.values(), single]:
            n.stop()


def test_a_killed_node_catches_up_and_a_new_node_converges(ros, tmp_path):
    robots = ["robot_a", "robot_b", "robot_c"]
    nodes = {r: fleet_node(tmp_path, r, "catch_up") for r in robots}
    clients = {r: Client(ns=f"/{r}") for r in robots}
    late = None
    try:
        for c in clients.values():
            c.wait_connected()
        ids = {r: 1 for r in robots}
        ids["robot_a"] = teach(clients["robot_a"], [("book", 1), ("book", 2)], ids["robot_a"])
        ids["robot_b"] = teach(clients["robot_b"], [("lotion", 1)], ids["robot_b"])
        wait_converged(clients.values(), {"book": 2, "lotion": 1})
        # Killed while records arrive: a label of robot_a's, then a burst of 40 records of
        # another origin written on the topic, robot_c killed halfway through the burst.
        c = clients["robot_a"]
        seen = []
        c.create_subscription(FleetRecord, "/stork_fleet/catch_up/records", seen.append, DURABLE)
        pub = c.create_publisher(FleetRecord, "/stork_fleet/catch_up/records", DURABLE)
        c.send_grasp(read_grasp(DATASET / "book_3.txt"), ids["robot_a"], period=0.01)
        assert c.label(ids["robot_a"], "book").success
        assert c.spin_until(lambda: seen, 10.0)
        for k in range(40):
            m = FleetRecord()
            for f in FleetRecord.get_fields_and_field_types():
                setattr(m, f, getattr(seen[0], f))
            m.id, m.origin, m.label = str(uuid.uuid4()), "/robot_z/stork", "burst"
            m.stamp_ns = seen[0].stamp_ns + k + 1
            pub.publish(m)
            c.spin_for(0.01)
            if k == 20:
                nodes["robot_c"].stop(signal.SIGKILL)
        ids["robot_a"] = teach(c, [("lotion", 2), ("monkey_toy", 1)], ids["robot_a"] + 1)
        ids["robot_b"] = teach(clients["robot_b"], [("monkey_toy", 2), ("book", 4)], ids["robot_b"])
        want = {"book": 4, "lotion": 2, "monkey_toy": 2, "burst": 40}
        wait_converged([clients["robot_a"], clients["robot_b"]], want)
        # Restarted: caught up from the others, nothing lost, nothing learned twice.
        nodes["robot_c"] = fleet_node(tmp_path, "robot_c", "catch_up", nodes["robot_c"].model_dir)
        clients["robot_c"].destroy_node()
        clients["robot_c"] = Client(ns="/robot_c")
        clients["robot_c"].wait_connected()
        wait_converged(clients.values(), want)
        # A fourth node with an empty model directory converges to the same experts.
        late = fleet_node(tmp_path, "robot_d", "catch_up")
        clients["robot_d"] = Client(ns="/robot_d")
        clients["robot_d"].wait_connected()
        wait_converged(clients.values(), want)
        for c in clients.values():
            c.spin_for(0.5)
        files = {r: experts(n.model_dir) for r, n in [*nodes.items(), ("robot_d", late)]}
        assert len(files["robot_a"]) == 4
        for r in files:
            assert files[r] == files["robot_a"], r
        records = {r: len(list(n.model_dir.glob("fleet/records/*.record")))
                   for r, n in [*nodes.items(), ("robot_d", late)]}
        assert set(records.values()) == {48}, records
    finally:
        for c in clients.values():
            c.destroy_node()
        for n in nodes.values():
            n.stop()
        if late:
            late.stop()


def test_the_records_topic_carries_whole_records_and_refuses_another_hand(ros, tmp_path):
    node = fleet_node(tmp_path, "robot_a", "topic")
    c = Client(ns="/robot_a")
    records = []
    sub = c.create_subscription(FleetRecord, "/stork_fleet/topic/records", records.append, DURABLE)
    pub = c.create_publisher(FleetRecord, "/stork_fleet/topic/records", DURABLE)
    try:
        c.wait_connected()
        teach(c, [("book", 1)], 1)
        assert c.spin_until(lambda: records, 10.0), "no record on the fleet topic"
        r = records[0]
        assert str(uuid.UUID(r.id)) == r.id and uuid.UUID(r.id).version == 4
        assert (r.origin, r.origin_grasp, r.kind, r.label) == ("/robot_a/stork", 1, FleetRecord.TEACH, "book")
        assert r.hand_profile == "icub_right_hand" and r.observation_size == 34
        assert bytes(r.hand_layout) == icub_layout()
        assert len(r.observations) > 0 and len(r.observations) % 34 == 0
        assert r.stamp_ns > 1_700_000_000 * 10**9
        n = len(r.score_classes)
        assert len(r.score_mean_log_likelihoods) == n and len(r.score_squared_errors) == 34 * n
        assert len(r.score_checkpoints) == sum(r.score_checkpoint_counts)
        # Another hand's record (the same layout under another profile name) is refused.
        other = FleetRecord()
        for f in FleetRecord.get_fields_and_field_types():
            setattr(other, f, getattr(r, f))
        layout = bytes(r.hand_layout)
        assert b"icub_right_hand" in layout
        other.hand_layout = list(layout.replace(b"icub_right_hand", b"icub_other_hand"))
        other.hand_profile = "icub_other_hand"
        other.id = str(uuid.uuid4())
        pub.publish(other)
        assert c.spin_until(lambda: c.diagnostics_values().get("fleet_refused_other_hand") == "1", 10.0)
        # A burst of 100 records in one second is taken whole.
        for k in range(100):
            m = FleetRecord()
            for f in FleetRecord.get_fields_and_field_types():
                setattr(m, f, getattr(r, f))
            m.id, m.label, m.origin = str(uuid.uuid4()), "burst", "/robot_z/stork"
            m.stamp_ns = r.stamp_ns + k + 1
            pub.publish(m)
            c.spin_for(0.01)
        assert c.spin_until(lambda: learned(c).get("burst") == 100, 60.0), learned(c)
        assert learned(c) == {"book": 1, "burst": 100}
        assert c.spin_until(lambda: c.diagnostics_values().get("fleet_records") == "101", 10.0)
    finally:
        c.destroy_subscription(sub)
        c.destroy_node()
        node.stop()


def test_summaries_bring_what_the_durability_depth_no_longer_holds(ros, tmp_path):
    # Each writer keeps only its last 2 records for late joiners: the summaries bring the rest.
    def node(robot):
        d = tmp_path / f"models_{robot}"
        d.mkdir()
        args = ["--ros-args", "-r", f"__ns:=/{robot}", "-p", "fleet.enabled:=true",
                "-p", "fleet.name:=shallow", "-p", "fleet.history_depth:=2",
                "-p", "fleet.summary_period:=0.5"]
        return NodeProcess(d, extra=args).start()
    a = node("robot_a")
    ca = Client(ns="/robot_a")
    late, cl = None, None
    try:
        ca.wait_connected()
        teach(ca, [("book", 1), ("book", 2), ("lotion", 1), ("lotion", 2), ("book", 3)], 1)
        late = node("robot_b")
        cl = Client(ns="/robot_b")
        cl.wait_connected()
        wait_converged([ca, cl], {"book": 3, "lotion": 2}, timeout=30.0)
        assert experts(late.model_dir) == experts(a.model_dir)
    finally:
        for c in (ca, cl):
            if c:
                c.destroy_node()
        for n in (a, late):
            if n:
                n.stop()
