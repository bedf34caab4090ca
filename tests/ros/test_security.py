"""DDS Security: a node started with `--security-enclave` talks only to participants
whose identity its CA signed and whose signed permissions allow what they do. The peers are
RustDDS (`stork play` / `stork call` with enclaves): the rclpy wheels here are built without
DDS Security (docs/dds-security.md), so the only rclpy peer is the unsecured one, which must be
ignored. Needs $STORK_SECURE_BIN, a stork built with `--features security` (scripts/test.sh
builds it)."""
import os
import shutil
import subprocess
import time
import uuid

import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from stork_msgs.msg import FleetRecord, GraspEvent

from conftest import DATASET, ROOT, NodeProcess
from helpers import Client, icub_layout, read_grasp

FLEET_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_LAST)

SECURE_BIN = os.environ.get("STORK_SECURE_BIN")
pytestmark = pytest.mark.skipif(
    not SECURE_BIN, reason="STORK_SECURE_BIN is unset (cargo build --features security)")
BAG = ROOT / "bags/icub_grasps.mcap"
# A permitted peer normally finds the node within 1-3 s (authentication, then key exchange);
# in CI it can take more than 10 s, so peers that must succeed get 30 s.
PERMITTED_S = 30
# RustDDS 0.15 now and then leaves a new secured participant without the keys of one of the
# node's endpoints (how often: docs/dds-security.md; RustDDS logs "Could not find a remote
# EndpointCryptoHandle"), and that process never gets through. A permitted command that
# failed that way (no node found, or no answer) is run once more as a new process: only
# commands whose repeat changes nothing are wrapped (listing classes, a player that found no
# node, a label for a grasp that does not exist).
UNREACHED = ("no stork node found", "server found within", "did not answer within")
# The secured nodes share their teaching as the fleet "secure".
FLEET = ["--ros-args", "-p", "fleet.enabled:=true", "-p", "fleet.name:=secure"]


@pytest.fixture(scope="module")
def keys(tmp_path_factory):
    """Our keystore (node, labeller, observer, and a `forger` identity), a foreign keystore with
    its own CA, and a forged enclave: our CA's identity with a foreign CA's permissions."""
    base = tmp_path_factory.mktemp("keystores")
    ks, foreign, forged = base / "ks", base / "foreign", base / "forged"
    mk = ["bash", str(ROOT / "scripts/make_keystore.sh")]
    subprocess.run(mk + [str(ks)], check=True, capture_output=True)
    subprocess.run(mk + [str(ks), "forger:observer"], check=True, capture_output=True)
    subprocess.run(mk + [str(ks), "--namespace", "/robot_b", "stork_b:node", "observer_b:observer"],
                   check=True, capture_output=True)
    subprocess.run(mk + [str(foreign), "intruder:labeller", "forger:labeller"], check=True,
                   capture_output=True)
    forged.mkdir()
    for f in ("cert.pem", "key.pem", "identity_ca.cert.pem"):
        shutil.copy(ks / "enclaves/forger" / f, forged / f)
    for f in ("permissions.p7s", "permissions_ca.cert.pem", "governance.p7s"):
        shutil.copy(foreign / "enclaves/forger" / f, forged / f)
    e = ks / "enclaves"
    return {"ks": ks, "node": e / "stork", "labeller": e / "labeller", "observer": e / "observer",
            "node_b": e / "stork_b", "observer_b": e / "observer_b",
            "intruder": foreign / "enclaves/intruder", "forged": forged}


@pytest.fixture(scope="module")
def secure_node(keys, tmp_path_factory):
    d = tmp_path_factory.mktemp("secure") / "models"
    d.mkdir()
    n = NodeProcess(d, extra=["--security-enclave", str(keys["node"]), *FLEET], binary=SECURE_BIN).start()
    yield n
    n.stop()


def stork(*args, enclave=None, timeout=PERMITTED_S, env=None):
    cmd = [SECURE_BIN, *map(str, args), "--timeout", str(timeout)]
    if enclave is not None:
        cmd += ["--security-enclave", str(enclave)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, **(env or {})))


def permitted(*args, **kw):
    """`stork(...)` for a peer that must get through: run again once if it never reached the
    node (see UNREACHED)."""
    r = stork(*args, **kw)
    # A player that found the node has published: it is not run again.
    unreached = UNREACHED[:1] if args[0] == "play" else UNREACHED
    if r.returncode != 0 and any(m in r.stderr for m in unreached):
        print(f"\nsecured peer {args[:2]} did not reach the node, run again: {r.stderr[-300:]}")
        r = stork(*args, **kw)
    return r


def classes(keys, observer="observer", namespace=""):
    r = permitted("call", "list-classes", "--namespace", namespace, enclave=keys[observer])
    assert r.returncode == 0, r.stderr[-2000:]
    return [line.split("\t")[0] for line in r.stdout.splitlines()]


def test_a_permitted_labeller_teaches_and_an_observer_lists(secure_node, keys):
    r = permitted("play", BAG, "--grasps", 2, "--rate", 5, enclave=keys["labeller"])
    assert r.returncode == 0, r.stderr[-3000:]
    assert 'grasp 1 learned as "blue_bear"' in r.stdout, r.stdout
    assert 'grasp 2 learned as "book"' in r.stdout, r.stdout
    assert classes(keys) == ["blue_bear", "book"]
    assert sorted(p.name for p in secure_node.model_dir.glob("*.expert")) == ["blue_bear.expert", "book.expert"]
    # The ROS variables find the same enclave in the keystore.
    env = {"ROS_SECURITY_ENABLE": "true", "ROS_SECURITY_STRATEGY": "Enforce",
           "ROS_SECURITY_KEYSTORE": str(keys["ks"]), "ROS_SECURITY_ENCLAVE_OVERRIDE": "/observer"}
    r = permitted("call", "list-classes", env=env)
    assert r.returncode == 0 and r.stdout.startswith("blue_bear"), r.stderr[-2000:]


def test_an_observer_may_not_create_a_label_writer(secure_node, keys):
    r = stork("call", "label", "mug", enclave=keys["observer"])
    assert r.returncode != 0
    assert "not allowed by security" in r.stderr and "rq/stork/labelRequest" in r.stderr, r.stderr[-2000:]
    assert "mug" not in classes(keys)


def test_forged_permissions_are_refused_by_the_node(secure_node, keys):
    """The forger's own permissions CA accepts its writer locally; the node's does not."""
    r = stork("call", "label", "forged", enclave=keys["forged"], timeout=6)
    assert r.returncode != 0
    assert "not allowed by security" not in r.stderr, "refused locally, not by the node"
    assert "no stork/label server found" in r.stderr or "did not answer" in r.stderr, r.stderr[-2000:]
    assert "forged" not in classes(keys)


def test_a_foreign_ca_is_never_authenticated(secure_node, keys):
    r = stork("play", BAG, "--grasps", 1, "--rate", 5, enclave=keys["intruder"], timeout=6)
    assert r.returncode != 0
    assert "no stork node found" in r.stderr, r.stderr[-2000:]
    r = stork("call", "label", "intruder", enclave=keys["intruder"], timeout=6)
    assert r.returncode != 0 and "no stork/label server found" in r.stderr, r.stderr[-2000:]
    assert "intruder" not in classes(keys)


def test_an_unsecured_rclpy_peer_is_ignored(ros, secure_node, keys):
    c = Client()
    try:
        with pytest.raises(AssertionError, match="not discovered"):
            c.wait_connected(timeout=5)
        # Its grasp reaches nothing: no posteriors, no finished grasp 77 to label.
        slices = read_grasp(DATASET / "lotion_1.txt")[:8]
        c.event(GraspEvent.START, 77)
        for enc, taxels in slices:
            c.clock_t += 0.1
            c.joints.publish(c.joint_msg(c.clock_t - 0.01, enc))
            c.tactile.publish(c.tactile_msg(c.clock_t, taxels))
            c.spin_for(0.02)
        c.event(GraspEvent.END, 77)
        # Meanwhile a permitted grasp is classified, and rclpy hears none of its posteriors.
        r = permitted("play", BAG, "--skip", 2, "--grasps", 1, "--rate", 5, "--no-label",
                      enclave=keys["labeller"])
        assert r.returncode == 0, r.stderr[-2000:]
        c.spin_for(1.0)
        assert c.posteriors == [] and c.decisions == []
        assert not c.label_cli.service_is_ready()
        r = permitted("call", "label", "lotion", "--grasp-id", 77, enclave=keys["labeller"])
        assert r.returncode != 0 and "no finished grasp 77" in r.stderr, r.stderr[-2000:]
    finally:
        c.destroy_node()
    assert "lotion" not in classes(keys)


def test_a_secured_fleet_node_learns_from_its_fleet_and_never_from_an_unsecured_peer(ros, secure_node, keys, tmp_path):
    """A second node of the fleet, in /robot_b with its own node enclave, learns what the first
    was taught; a tombstone an unsecured rclpy peer writes on the fleet topic reaches neither."""
    d = tmp_path / "models_b"
    d.mkdir()
    extra = ["--security-enclave", str(keys["node_b"]), *FLEET, "-r", "__ns:=/robot_b"]
    b = NodeProcess(d, extra=extra, binary=SECURE_BIN).start()
    c = Client()
    try:
        deadline = time.time() + PERMITTED_S
        while "book" not in classes(keys, "observer_b", "/robot_b"):
            assert time.time() < deadline, "robot_b did not learn the fleet's classes"
            time.sleep(1.0)
        assert {"blue_bear", "book"} <= set(classes(keys, "observer_b", "/robot_b"))
        forget = FleetRecord(id=str(uuid.uuid4()), origin="/intruder/stork", kind=FleetRecord.FORGET,
                             label="book", hand_profile="icub_right_hand", hand_layout=list(icub_layout()),
                             stamp_ns=time.time_ns() + 10**12)
        pub = c.create_publisher(FleetRecord, "/stork_fleet/secure/records", FLEET_QOS)
        for _ in range(20):
            pub.publish(forget)
            c.spin_for(0.1)
        time.sleep(2.0)
        assert "book" in classes(keys) and "book" in classes(keys, "observer_b", "/robot_b")
        assert not any(f"{forget.id}.record" == p.name for p in d.glob("fleet/records/*"))
    finally:
        c.destroy_node()
        b.stop()
