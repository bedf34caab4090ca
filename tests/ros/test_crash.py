"""Crash safety: the node is killed with SIGKILL at random points while it trains and saves
after labels, or between a grasp's end and its label; after each restart every acknowledged
label is present, every model file loads, and a grasp that ended before the kill can still be
labelled. STORK_CRASH_TRIALS sets the number of trials (default 5; scripts/test.sh runs 50)."""
import os
import random
import signal
import time

import rclpy
from conftest import DATASET, NodeProcess
from helpers import Client, read_grasp
from stork_msgs.srv import LabelFeedback

CLASSES = ["book", "lotion", "none"]


def test_kill_9_never_loses_an_acknowledged_label(ros, model_dir):
    trials = int(os.environ.get("STORK_CRASH_TRIALS", "5"))
    rng = random.Random(int(os.environ.get("STORK_CRASH_SEED", "7")))
    acked = {c: 0 for c in CLASSES}      # labels the node acknowledged
    attempted = {c: 0 for c in CLASSES}  # labels sent, acknowledged or not
    killed_before_ack = labelled_after_restart = 0
    unlabelled = None  # (grasp id, class) of a grasp that ended before a kill, not labelled
    for trial in range(trials):
        node = NodeProcess(model_dir).start()
        c = Client()
        try:
            c.wait_connected()
            lst = c.list_classes()
            learned = dict(zip(lst.classes, lst.grasps_learned))
            for cls in CLASSES:
                # Every acknowledged label survived; nothing appeared that was never sent.
                assert acked[cls] <= learned.get(cls, 0) <= attempted[cls], (trial, cls, learned, acked)
            assert not list(model_dir.glob("*.corrupt-*")), "a model file did not load"
            assert not list(model_dir.glob("grasps/*.corrupt-*")), "a journalled grasp did not load"
            if unlabelled:
                gid, cls = unlabelled
                r = c.label(gid, cls)
                assert r.success, (trial, gid, r.message)
                attempted[cls] += 1
                acked[cls] += 1
                labelled_after_restart += 1
                unlabelled = None
            cls = rng.choice(CLASSES)
            trial_no = rng.randint(1, 20)
            c.send_grasp(read_grasp(DATASET / f"{cls}_{trial_no}.txt"), trial + 1)
            if rng.random() < 0.3:
                # Killed after the grasp's end, before its label: labelled after the restart.
                unlabelled = (trial + 1, cls)
                node.stop(signal.SIGKILL)
                continue
            attempted[cls] += 1
            fut = c.label_cli.call_async(LabelFeedback.Request(grasp_id=0, label=cls))
            # Kill somewhere between sending the request and well after the reply.
            deadline = time.time() + rng.uniform(0.0, 0.15)
            while time.time() < deadline:
                rclpy.spin_once(c, timeout_sec=0.001)
            if fut.done() and fut.result().success:
                acked[cls] += 1
            else:
                killed_before_ack += 1
            node.stop(signal.SIGKILL)
        finally:
            c.destroy_node()
            node.stop()
    node = NodeProcess(model_dir).start()
    c = Client()
    try:
        c.wait_connected()
        lst = c.list_classes()
        learned = dict(zip(lst.classes, lst.grasps_learned))
        for cls in CLASSES:
            assert acked[cls] <= learned.get(cls, 0) <= attempted[cls], (cls, learned, acked)
        assert not list(model_dir.glob("*.corrupt-*"))
        assert not list(model_dir.glob(".tmp-*")), "a leftover temporary file was not cleaned"
    finally:
        c.destroy_node()
        node.stop()
    print(f"crash trials {trials}: {sum(acked.values())} labels acknowledged and kept, "
          f"{killed_before_ack} killed before the acknowledgement, "
          f"{labelled_after_restart} grasps labelled after a kill between their end and label")


def test_a_grasp_ended_before_a_kill_is_labelled_after_the_restart_and_once_only(ros, model_dir):
    node = NodeProcess(model_dir).start()
    c = Client()
    try:
        c.wait_connected()
        for gid, cls in [(1, "book"), (2, "lotion")]:
            c.send_grasp(read_grasp(DATASET / f"{cls}_1.txt"), gid)
            assert c.label(gid, cls).success
        c.send_grasp(read_grasp(DATASET / "book_2.txt"), 3)
    finally:
        c.destroy_node()
        node.stop(signal.SIGKILL)
    node = NodeProcess(model_dir).start()
    c = Client()
    try:
        c.wait_connected()
        r = c.label(3, "book")
        assert r.success and not r.created_class, r.message
        for gid, cls in [(3, "book"), (2, "lotion")]:
            r = c.label(gid, cls)
            assert not r.success and r.reason == "repeated_label", (gid, r)
        lst = c.list_classes()
        assert dict(zip(lst.classes, lst.grasps_learned)) == {"book": 2, "lotion": 1}
        c.send_grasp(read_grasp(DATASET / "lotion_2.txt"), 4)
    finally:
        c.destroy_node()
        node.stop(signal.SIGKILL)
    node = NodeProcess(model_dir).start()
    c = Client()
    try:
        c.wait_connected()
        # Acknowledged before the last restart, the label is still recognised as repeated.
        r = c.label(3, "book")
        assert not r.success and r.reason == "repeated_label", r
        assert c.label(4, "lotion").success
        # A new grasp naming the id of one kept from before the restart replaces it.
        c.send_grasp(read_grasp(DATASET / "book_3.txt"), 1)
        r = c.label(1, "book")
        assert r.success, r.message
        lst = c.list_classes()
        assert dict(zip(lst.classes, lst.grasps_learned)) == {"book": 3, "lotion": 2}
    finally:
        c.destroy_node()
        node.stop()


def test_a_damaged_model_file_is_moved_aside_and_the_rest_load(ros, model_dir):
    """Damage in what an expert predicts with is found at start (the file moved aside); in its
    training state, when its class is taught (the label refused, the class kept)."""
    node = NodeProcess(model_dir).start()
    c = Client()
    try:
        c.wait_connected()
        for k, cls in enumerate(["book", "lotion", "none"]):
            c.send_grasp(read_grasp(DATASET / f"{cls}_1.txt"), k + 1)
            assert c.label(0, cls).success
    finally:
        c.destroy_node()
        node.stop()
    # The sections of an expert file: magic and version (12 bytes), then each section's length
    # (8 bytes), CRC-32 (4) and bytes: the head, the prediction, the training state.
    def sections(data):
        at, found = 12, []
        for _ in range(3):
            n = int.from_bytes(data[at:at + 8], "little")
            found.append((at + 12, n))
            at += 12 + n
        return found

    lotion = model_dir / "lotion.expert"
    data = bytearray(lotion.read_bytes())
    start, n = sections(data)[1]
    data[start + n // 2] ^= 0x40  # one flipped bit in what it predicts with
    lotion.write_bytes(bytes(data))
    book = model_dir / "book.expert"
    book.write_bytes(book.read_bytes()[:100])  # cut short
    none = model_dir / "none.expert"
    good = none.read_bytes()
    data = bytearray(good)
    start, n = sections(data)[2]
    data[start + n // 2] ^= 0x40  # one flipped bit in its training state, read when taught
    none.write_bytes(bytes(data))
    node = NodeProcess(model_dir).start()
    c = Client()
    try:
        c.wait_connected()
        assert list(c.list_classes().classes) == ["none"]
        c.send_grasp(read_grasp(DATASET / "none_2.txt"), 10)
        r = c.label(10, "none")
        assert not r.success and r.reason == "not_loaded" and "CRC-32" in r.message, r
        assert list(c.list_classes().grasps_learned) == [1]
        none.write_bytes(good)
        r = c.label(10, "none")
        assert r.success, r.message
        assert list(c.list_classes().grasps_learned) == [2]
    finally:
        c.destroy_node()
        node.stop()
    moved = sorted(p.name.split(".corrupt-")[0] for p in model_dir.glob("*.corrupt-*"))
    assert moved == ["book.expert", "lotion.expert"]
    log = node.log.read_text()
    assert "CRC-32" in log and "cut short" in log, log[-2000:]
