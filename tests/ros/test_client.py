"""`stork call` and `stork play` (the Rust clients) against an unsecured node, and how a client
asks again when an answer is late (tests/ros/test_security.py covers them secured)."""
import subprocess
import threading
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from stork_msgs.srv import ForgetClass, LabelFeedback, ListClasses

from conftest import ROOT, stork_binary

BAG = ROOT / "bags/icub_grasps.mcap"
LATE_S = 6.5  # longer than the client's 5 s before it asks again


def stork(*args, timeout=20):
    return subprocess.run([stork_binary(), *map(str, args), "--timeout", str(timeout)],
                          capture_output=True, text=True, timeout=120)


def test_play_and_every_call_against_a_node(stork_node):
    r = stork("play", BAG, "--grasps", 2, "--rate", 5)
    assert r.returncode == 0, r.stderr[-3000:]
    assert 'grasp 1 learned as "blue_bear"' in r.stdout, r.stdout
    assert 'grasp 2 learned as "book"' in r.stdout, r.stdout
    r = stork("call", "list-classes")
    assert r.returncode == 0, r.stderr[-2000:]
    assert [l.split("\t")[0] for l in r.stdout.splitlines()] == ["blue_bear", "book"]
    assert "asking again" not in r.stderr
    r = stork("call", "save-models")
    assert r.returncode == 0 and str(stork_node.model_dir) in r.stdout, r.stdout + r.stderr[-2000:]
    r = stork("call", "label", "mug", "--grasp-id", 999)
    assert r.returncode != 0 and "no finished grasp 999" in r.stderr, r.stderr[-2000:]
    r = stork("call", "label", "mug", "--grasp-id", 2)
    assert r.returncode != 0 and 'already labelled "book"' in r.stderr, r.stderr[-2000:]
    r = stork("call", "forget-class", "book")
    assert r.returncode == 0, r.stderr[-2000:]
    r = stork("call", "list-classes")
    assert r.stdout.startswith("blue_bear") and "book" not in r.stdout, r.stdout
    assert sorted(p.name for p in stork_node.model_dir.glob("*.expert")) == ["blue_bear.expert"]


class LateServer:
    """A stand-in for the node that answers its first request of `srv` only after LATE_S and
    the later ones at once, with `answer(n)` for the n-th request (from 1)."""

    def __init__(self, ns, srv_type, name, answer):
        self.node = Node("late_server", namespace=ns)
        self.requests = []
        self.answer = answer
        self.node.create_service(srv_type, name, self.serve)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def serve(self, request, response):
        self.requests.append(request)
        if len(self.requests) == 1:
            time.sleep(LATE_S)
        return self.answer(len(self.requests), request, response)

    def close(self):
        self.executor.shutdown()
        self.thread.join(5)
        self.node.destroy_node()


@pytest.fixture
def late(ros):
    servers = []
    yield lambda *a: servers.append(LateServer(*a)) or servers[-1]
    for s in servers:
        s.close()


def test_a_late_answer_is_asked_again_from_new_endpoints(late):
    def answer(n, req, resp):
        resp.success, resp.classes = True, [f"answer{n}"]
        resp.grasps_learned, resp.basis_vectors = [n], [0]
        return resp
    s = late("/late1", ListClasses, "stork/list_classes", answer)
    t0 = time.monotonic()
    r = stork("call", "list-classes", "--namespace", "/late1")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "no answer within 5 s, asking again" in r.stderr, r.stderr[-2000:]
    assert len(s.requests) == 2
    # The first answer went to the endpoints the client had given up; the second is printed.
    assert r.stdout.startswith("answer2\t2 grasps"), r.stdout
    print(f"\nlate answer: the client printed the second answer {time.monotonic() - t0:.1f} s after "
          f"it started (the first answer comes after {LATE_S} s)")


def test_a_repeated_label_of_a_named_grasp_is_recognised(late):
    def answer(n, req, resp):
        resp.success = n == 1
        resp.message = (f"grasp {req.grasp_id} learned as \"{req.label}\"" if n == 1 else
                        f"grasp {req.grasp_id} is already labelled \"{req.label}\"")
        resp.reason = "" if n == 1 else "repeated_label"
        return resp
    s = late("/late2", LabelFeedback, "stork/label", answer)
    r = stork("call", "label", "mug", "--grasp-id", 5, "--namespace", "/late2")
    assert r.returncode == 0, r.stderr[-2000:]
    assert 'grasp 5 learned as "mug" (answer to a repeated request)' in r.stdout, r.stdout
    assert [(q.grasp_id, q.label) for q in s.requests] == [(5, "mug"), (5, "mug")]


def test_a_label_for_another_grasp_is_still_refused_after_asking_again(late):
    def answer(n, req, resp):
        resp.success, resp.message = False, f"grasp {req.grasp_id} is already labelled \"cup\""
        resp.reason = "already_labelled"
        return resp
    late("/late3", LabelFeedback, "stork/label", answer)
    r = stork("call", "label", "mug", "--grasp-id", 5, "--namespace", "/late3")
    assert r.returncode != 0 and 'already labelled "cup"' in r.stderr, r.stderr[-2000:]


def test_the_latest_grasp_label_and_forget_are_never_sent_twice(late):
    def learned(n, req, resp):
        resp.success, resp.message = True, f"grasp 9 learned as \"{req.label}\""
        return resp
    s = late("/late4", LabelFeedback, "stork/label", learned)
    r = stork("call", "label", "mug", "--namespace", "/late4")  # grasp id 0: the latest
    assert r.returncode == 0, r.stderr[-2000:]
    assert "asking again" not in r.stderr and len(s.requests) == 1, r.stderr[-2000:]
    assert 'grasp 9 learned as "mug"' in r.stdout

    def forgotten(n, req, resp):
        resp.success, resp.message = True, f"forgot {req.label}"
        return resp
    s = late("/late5", ForgetClass, "stork/forget_class", forgotten)
    r = stork("call", "forget-class", "mug", "--namespace", "/late5")
    assert r.returncode == 0 and r.stdout.strip() == "forgot mug", r.stdout + r.stderr[-2000:]
    assert "asking again" not in r.stderr and len(s.requests) == 1, r.stderr[-2000:]
