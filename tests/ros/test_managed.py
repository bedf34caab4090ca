"""The node as ROS 2 engineers manage it: lifecycle transitions driven as a lifecycle manager
drives them (checked against rclpy's own LifecycleNode for names and semantics), the classify
action through rclpy's ActionClient, the RViz markers, and quiet logs on a clean run."""
import os
import re
import subprocess
import time

import pytest
import rclpy
from lifecycle_msgs.msg import State, Transition, TransitionEvent
from lifecycle_msgs.srv import ChangeState, GetAvailableStates, GetAvailableTransitions, GetState
from rclpy.action import ActionClient
from action_msgs.msg import GoalStatus
from stork_msgs.action import ClassifyGrasp
from stork_msgs.msg import GraspEvent
from stork_msgs.srv import LabelFeedback
from visualization_msgs.msg import Marker, MarkerArray

from conftest import DATASET, ROOT, NodeProcess, stork_binary
from helpers import RELIABLE, Client, read_grasp

BOOK = read_grasp(DATASET / "book_1.txt")
BOOK2 = read_grasp(DATASET / "book_2.txt")


class Manager(Client):
    """A lifecycle manager's view of the node, beside the plain client."""

    def __init__(self):
        super().__init__()
        self.change = self.create_client(ChangeState, "/stork/change_state")
        self.get_state = self.create_client(GetState, "/stork/get_state")
        self.states = self.create_client(GetAvailableStates, "/stork/get_available_states")
        self.transitions = self.create_client(GetAvailableTransitions, "/stork/get_available_transitions")
        self.graph = self.create_client(GetAvailableTransitions, "/stork/get_transition_graph")
        self.events_seen = []
        self.create_subscription(TransitionEvent, "/stork/transition_event", self.events_seen.append, RELIABLE)
        self.markers = []
        self.create_subscription(MarkerArray, "/stork/markers", self.markers.append, RELIABLE)

    def ready(self):
        assert self.spin_until(lambda: all(c.service_is_ready() for c in (
            self.change, self.get_state, self.states, self.transitions, self.graph)), 15.0)
        self.spin_for(0.5)

    def state(self):
        return self.call(self.get_state, GetState.Request()).current_state.label

    def transition(self, id=0, label=""):
        n = len(self.events_seen)
        ok = self.call(self.change, ChangeState.Request(transition=Transition(id=id, label=label))).success
        if ok:
            assert self.spin_until(lambda: len(self.events_seen) >= n + 2, 5.0), "two transition events"
        return ok

    def available(self):
        r = self.call(self.transitions, GetAvailableTransitions.Request())
        return [(t.transition.id, t.transition.label, t.start_state.label, t.goal_state.label)
                for t in r.available_transitions]

    def stream(self, slices, period=0.02):
        """Joint and tactile states of `slices`, stamped by the system clock."""
        for enc, taxels in slices:
            t = time.time()
            self.joints.publish(self.joint_msg(t - 0.005, enc))
            self.spin_for(period / 2)
            self.tactile.publish(self.tactile_msg(t, taxels))
            self.spin_for(period / 2)


def reference_answers():
    """rclpy's LifecycleNode's answers, for the names and ids of states and transitions."""
    from rclpy.lifecycle import LifecycleNode
    ref = LifecycleNode("stork_reference_lifecycle")
    c = rclpy.create_node("stork_reference_client")
    try:
        from rclpy.executors import SingleThreadedExecutor
        ex = SingleThreadedExecutor()
        ex.add_node(ref)
        ex.add_node(c)

        def ask(srv, name):
            cli = c.create_client(srv, f"/stork_reference_lifecycle/{name}")
            assert cli.wait_for_service(timeout_sec=10)
            fut = cli.call_async(srv.Request())
            ex.spin_until_future_complete(fut, 10)
            return fut.result()
        states = [(s.id, s.label) for s in ask(GetAvailableStates, "get_available_states").available_states]
        graph = [(t.transition.id, t.transition.label, t.start_state.label, t.goal_state.label)
                 for t in ask(GetAvailableTransitions, "get_transition_graph").available_transitions]
        return states, graph
    finally:
        c.destroy_node()
        ref.destroy_node()


def test_lifecycle_as_a_lifecycle_manager_drives_it(ros, model_dir):
    ref_states, ref_graph = reference_answers()
    node = NodeProcess(model_dir, extra=["--ros-args", "-p", "node.lifecycle:=true"]).start()
    m = Manager()
    try:
        m.ready()
        assert m.state() == "unconfigured"
        states = m.call(m.states, GetAvailableStates.Request()).available_states
        assert [(s.id, s.label) for s in states] == ref_states
        g = m.call(m.graph, GetAvailableTransitions.Request()).available_transitions
        assert [(t.transition.id, t.transition.label, t.start_state.label, t.goal_state.label)
                for t in g] == ref_graph
        assert m.available() == [(1, "configure", "unconfigured", "configuring"),
                                 (5, "shutdown", "unconfigured", "shuttingdown")]
        # Unconfigured: the services answer, saying why they refuse; no input is taken.
        r = m.list_classes()
        assert not r.success and "unconfigured" in r.message, r.message
        m.spin_for(1.0)
        assert m.joints.get_subscription_count() == 0
        assert not list(model_dir.iterdir()), "the model directory is opened at configure"

        assert m.transition(id=Transition.TRANSITION_CONFIGURE)
        assert m.state() == "inactive"
        ev = [(e.start_state.label, e.goal_state.label) for e in m.events_seen[-2:]]
        assert ev == [("unconfigured", "configuring"), ("configuring", "inactive")]
        assert not m.transition(id=Transition.TRANSITION_DEACTIVATE), "not from inactive"
        r = m.label(0, "book")
        assert not r.success and r.reason == "inactive", r

        assert m.transition(label="activate")
        assert m.state() == "active"
        m.wait_connected()
        d = m.send_grasp(BOOK, 1)
        assert d.label == "" and d.novel
        assert m.label(1, "book").success
        assert m.list_classes().classes == ["book"]

        # Deactivate: input is no longer taken, the services refuse, a grasp in progress ends.
        m.event(GraspEvent.START, 2)
        m.spin_for(0.3)
        assert m.transition(id=Transition.TRANSITION_DEACTIVATE)
        assert m.state() == "inactive"
        n = len(m.posteriors)
        m.stream(BOOK[:10])
        m.spin_for(0.5)
        assert len(m.posteriors) == n, "no input taken while inactive"
        m.event(GraspEvent.END, 2)
        m.spin_for(0.3)
        assert not any(d.grasp_id == 2 for d in m.decisions), "the grasp in progress was abandoned"
        assert not m.list_classes().success

        # Active again: the grasp begun before deactivation is gone; a new one is classified.
        assert m.transition(id=Transition.TRANSITION_ACTIVATE)
        m.wait_connected()
        d = m.send_grasp(BOOK2, 3)
        assert d.grasp_id == 3 and d.label == "book", d
        assert not m.transition(id=Transition.TRANSITION_CLEANUP), "cleanup is not a transition of active"

        assert m.transition(label="shutdown")
        assert m.state() == "finalized"
        ev = [(e.start_state.label, e.goal_state.label) for e in m.events_seen[-2:]]
        assert ev == [("active", "shuttingdown"), ("shuttingdown", "finalized")]
        assert m.available() == []
        assert node.alive(), "finalized, the process runs until it is stopped"
    finally:
        m.destroy_node()
        node.stop()
    # What was learned while active persists.
    assert (model_dir / "book.stork").exists() or any(p.name.startswith("book") for p in model_dir.iterdir())


def test_configure_fails_and_stays_unconfigured_when_the_model_directory_cannot_be_used(ros, tmp_path):
    blocked = tmp_path / "a-file"
    blocked.write_text("not a directory")
    node = NodeProcess(blocked, extra=["--ros-args", "-p", "node.lifecycle:=true"]).start()
    m = Manager()
    try:
        m.ready()
        assert not m.transition(id=Transition.TRANSITION_CONFIGURE)
        assert m.state() == "unconfigured"
        ev = [(e.start_state.label, e.goal_state.label) for e in m.events_seen[-2:]]
        assert ev == [("unconfigured", "configuring"), ("configuring", "unconfigured")]
        assert node.alive()
    finally:
        m.destroy_node()
        node.stop()


class ActionUser(Manager):
    def __init__(self):
        super().__init__()
        self.action = ActionClient(self, ClassifyGrasp, "/stork/classify_grasp")
        self.feedback = []

    def goal(self, max_steps=0):
        fut = self.action.send_goal_async(ClassifyGrasp.Goal(max_steps=max_steps),
                                          feedback_callback=lambda f: self.feedback.append(f.feedback))
        assert self.spin_until(fut.done, 10.0), "goal answered"
        return fut.result()

    def result(self, handle, timeout=15.0):
        fut = handle.get_result_async()
        assert self.spin_until(fut.done, timeout), "result arrived"
        return fut.result()


def test_the_classify_action(ros, stork_node):
    u = ActionUser()
    try:
        u.wait_connected()
        assert u.action.wait_for_server(timeout_sec=15)
        u.clock_t = time.time() - 30
        u.send_grasp(BOOK, 1)
        assert u.label(1, "book").success

        # A goal opens a grasp; feedback is its posteriors; END on the topic gives the result.
        h = u.goal()
        assert h.accepted
        u.stream(BOOK2)
        assert u.spin_until(lambda: len(u.feedback) >= len(BOOK2) - 1, 10.0), len(u.feedback)
        grasp = u.feedback[-1].posterior.grasp_id
        assert all(f.posterior.grasp_id == grasp for f in u.feedback)
        steps = [f.posterior.step for f in u.feedback]
        assert steps == list(range(1, len(steps) + 1)), steps
        m = GraspEvent()
        u.stamp(m, time.time())
        m.event, m.grasp_id = GraspEvent.END, grasp
        u.events.publish(m)
        r = u.result(h)
        assert r.status == GoalStatus.STATUS_SUCCEEDED
        assert r.result.decision.grasp_id == grasp and r.result.decision.label == "book"
        assert r.result.decision.steps == len(steps) and not r.result.decision.early

        # A step limit ends the grasp by itself.
        u.feedback.clear()
        h = u.goal(max_steps=5)
        assert h.accepted
        u.stream(BOOK2[:12])
        r = u.result(h)
        assert r.status == GoalStatus.STATUS_SUCCEEDED
        assert r.result.decision.steps == 5, r.result.decision
        assert [f.posterior.step for f in u.feedback][:5] == [1, 2, 3, 4, 5]

        # One grasp at a time: a second goal is rejected; a cancel ends the grasp as it is.
        u.feedback.clear()
        h = u.goal()
        assert h.accepted
        second = u.goal()
        assert not second.accepted
        assert u.spin_until(lambda: any("rejected" in l.msg and "one grasp at a time" in l.msg
                                        for l in u.rosout), 5.0), "the reason is logged"
        u.stream(BOOK2[:8])
        assert u.spin_until(lambda: len(u.feedback) >= 7, 10.0)
        c = h.cancel_goal_async()
        assert u.spin_until(c.done, 10.0)
        assert len(c.result().goals_canceling) == 1
        r = u.result(h)
        assert r.status == GoalStatus.STATUS_CANCELED
        assert r.result.decision.steps >= 7 and r.result.decision.label == "book", r.result.decision

        # A grasp opened on the topic refuses goals until it ends.
        u.event(GraspEvent.START, 40)
        u.spin_for(0.3)
        assert not u.goal().accepted
        u.event(GraspEvent.END, 40)
        u.spin_for(0.3)
        h = u.goal(max_steps=3)
        assert h.accepted
        u.stream(BOOK[:5])
        assert u.result(h).status == GoalStatus.STATUS_SUCCEEDED
    finally:
        u.action.destroy()
        u.destroy_node()


def test_markers_name_the_best_class_in_the_marker_frame(ros, model_dir):
    node = NodeProcess(model_dir, extra=["--ros-args", "-p", "node.marker_frame:=r_hand"]).start()
    m = Manager()
    try:
        m.wait_connected()
        m.send_grasp(BOOK, 1)
        assert m.spin_until(lambda: len(m.markers) >= len(BOOK) - 1, 10.0), len(m.markers)
        text = [k for k in m.markers[-1].markers if k.ns == "stork/decision"]
        assert len(text) == 1
        t = text[0]
        assert t.type == Marker.TEXT_VIEW_FACING and t.header.frame_id == "r_hand"
        assert t.text == "new object 1.00", t.text
        # The iCub profile gives its fingertips' taxel positions: one sphere list per patch, in
        # the patch's frame, a sphere per taxel coloured by pressure.
        spheres = [k for k in m.markers[-1].markers if k.ns == "stork/taxels"]
        assert [k.header.frame_id for k in spheres] == ["thumb", "index", "middle", "ring", "little"]
        for k in spheres:
            assert k.type == Marker.SPHERE_LIST and len(k.points) == 12 and len(k.colors) == 12
            assert all(max(abs(p.x), abs(p.y), abs(p.z)) < 0.03 for p in k.points), "within a fingertip"
        # Somewhere a taxel is pressed harder than another: the colours differ.
        assert any(len({(c.r, c.g, c.b) for c in k.colors}) > 1 for k in spheres)
        assert m.label(1, "book").success
        m.markers.clear()
        m.send_grasp(BOOK2, 2)
        assert m.spin_until(lambda: len(m.markers) > 0, 10.0)
        t = [k for k in m.markers[-1].markers if k.ns == "stork/decision"][0]
        assert re.fullmatch(r"(book \d\.\d\d|new object \d\.\d\d \(best book \d\.\d\d\))", t.text), t.text
    finally:
        m.destroy_node()
        node.stop()


def log_problems(text):
    return [l for l in text.splitlines() if re.search(r"\b(WARN|ERROR)\b", l)]


def test_a_clean_run_logs_no_warning_on_either_side(ros, model_dir):
    env = {k: v for k, v in os.environ.items() if k not in ("ROS_DISTRO", "RUST_LOG")}
    # The default filter (an empty RUST_LOG): warnings and errors.
    node = NodeProcess(model_dir, env={"RUST_LOG": ""})
    node.start()
    try:
        play = subprocess.run([stork_binary(), "play", str(ROOT / "bags/icub_grasps.mcap"), "--grasps", "2",
                               "--rate", "5", "--timeout", "20"], capture_output=True, text=True, timeout=120, env=env)
        assert play.returncode == 0, play.stderr
        call = subprocess.run([stork_binary(), "call", "list-classes", "--timeout", "20"],
                              capture_output=True, text=True, timeout=60, env=env)
        assert call.returncode == 0, call.stderr
        for out in (play.stderr, call.stderr):
            assert log_problems(out) == [], out
            assert "ROS_DISTRO" not in out
    finally:
        node.stop()
    text = node.log.read_text()
    assert "stork node ready" in text
    assert log_problems(text) == [], text[-3000:]
