"""The node over a model directory of 1000 experts on disk (the synthetic classes of `stork bench
classes`, 10 basis vectors each): it starts with every one, classifies over all of them, learns a
label into a class whose training state it reads back from the class's file, grows a new class,
and after a restart holds what it learned."""
import subprocess

import pytest
from conftest import DATASET, ROOT, NodeProcess, stork_binary
from helpers import Client, read_grasp


@pytest.fixture(scope="module")
def thousand(tmp_path_factory):
    d = tmp_path_factory.mktemp("thousand") / "models"
    subprocess.run([stork_binary(), "bench", "classes", "--classes", "1000", "--basis", "10",
                    "--grasps", "1", "--model-dir", str(d), "--dataset", str(DATASET)],
                   check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    assert len(list(d.glob("*.expert"))) == 1000
    return d


def listing(c):
    r = c.list_classes()
    assert r.success, r.message
    return dict(zip(r.classes, r.grasps_learned))


def test_a_node_with_a_thousand_experts_on_disk_classifies_and_learns(ros, thousand):
    node = NodeProcess(thousand).start()
    c = Client()
    try:
        c.wait_connected()
        known = listing(c)
        assert len(known) == 1000, len(known)
        taught = known["class0003"]  # each synthetic class learned its 20 trials
        # The debug build classifies at about 14 Hz over 1000 experts: the grasp is sent at 10 Hz.
        c.send_grasp(read_grasp(DATASET / "book_3.txt"), 1, period=0.1)
        posteriors = [p for p in c.posteriors if p.grasp_id == 1]
        assert posteriors and len(posteriors[-1].classes) == 1000
        r = c.label(1, "class0003")
        assert r.success and not r.created_class and r.num_classes == 1000, r.message
        c.send_grasp(read_grasp(DATASET / "book_4.txt"), 2, period=0.1)
        r = c.label(2, "book")
        assert r.success and r.created_class and r.num_classes == 1001, r.message
        known = listing(c)
        assert (known["class0003"], known["book"], len(known)) == (taught + 1, 1, 1001)
    finally:
        c.destroy_node()
        node.stop()
    log = node.log.read_text()
    assert "does not load" not in log and "left out" not in log, log[-2000:]

    node = NodeProcess(thousand).start()
    c = Client()
    try:
        c.wait_connected()
        known = listing(c)
        assert (known["class0003"], known["book"], len(known)) == (taught + 1, 1, 1001)
        c.send_grasp(read_grasp(DATASET / "book_5.txt"), 3, period=0.1)
        r = c.label(3, "class0003")
        assert r.success and r.num_classes == 1001, r.message
        assert listing(c)["class0003"] == taught + 2
    finally:
        c.destroy_node()
        node.stop()
