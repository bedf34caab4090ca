"""Objects the node was never taught, end to end through rclpy: each one's first grasp ends with a
decision flagged novel and a request for its label on stork/label_request; taught through
stork/label, its later grasps are recognised. P(an object not yet taught) on the posteriors
agrees with the decisions and the label requests."""
import math

import pytest

from conftest import ROOT
from helpers import Client, bag_grasps

BIG_BAG = ROOT / "bags/icub_grasps.mcap"
SMALL_BAG = ROOT / "bags/icub_small.mcap"


@pytest.fixture
def client(ros, stork_node):
    c = Client()
    c.wait_connected()
    c.threshold, c.novelty_threshold = thresholds(c)
    yield c
    c.destroy_node()


def thresholds(client):
    """The node's decision.confidence_threshold and decision.novelty.threshold (infinite when the
    node has no such parameter: no z-score flags a grasp)."""
    from rcl_interfaces.msg import ParameterType
    from rclpy.parameter_client import AsyncParameterClient
    params = AsyncParameterClient(client, "stork")
    assert params.wait_for_services(timeout_sec=10.0)
    fut = params.get_parameters(["decision.confidence_threshold", "decision.novelty.threshold"])
    assert client.spin_until(fut.done, 10.0)
    confidence, novelty = fut.result().values
    assert confidence.type == ParameterType.PARAMETER_DOUBLE, confidence
    set_ = novelty.type == ParameterType.PARAMETER_DOUBLE
    return confidence.double_value, novelty.double_value if set_ else math.inf


def of_grasp(items, grasp_id):
    return [m for m in items if m.grasp_id == grasp_id]


def end_of_grasp(client, grasp_id, slices):
    """Sends a grasp; returns its end decision, its posteriors (every step received) and its label
    request (None if the node asked for no label: one would come right after the decision)."""
    d = client.send_grasp(slices, grasp_id)
    assert d.steps == len(slices), d
    assert client.spin_until(lambda: len(of_grasp(client.posteriors, grasp_id)) == d.steps), \
        f"grasp {grasp_id}: {len(of_grasp(client.posteriors, grasp_id))} of {d.steps} posteriors"
    asked = d.passed or d.novel
    client.spin_until(lambda: of_grasp(client.label_requests, grasp_id), 5.0 if asked else 0.3)
    requests = of_grasp(client.label_requests, grasp_id)
    assert len(requests) <= 1, requests
    return d, of_grasp(client.posteriors, grasp_id), (requests or [None])[0]


def check_agreement(client, d, posteriors, request):
    """P(new) on every posterior is a probability completing the classes' to 1; the last one is the
    end decision's, whose `novel` is P(new) >= confidence (or the last novelty z-score above its
    threshold); the label request says the same."""
    assert [p.step for p in posteriors] == list(range(1, d.steps + 1))
    for p in posteriors:
        assert 0.0 <= p.new_probability <= 1.0, p
        assert len(p.probabilities) == len(p.classes) == len(p.log_likelihoods), p
        assert math.isclose(sum(p.probabilities) + p.new_probability, 1.0, abs_tol=1e-9), p
        if p.classes:
            assert p.confidence == max(p.probabilities) and p.best_class in p.classes, p
        else:
            assert p.new_probability == 1.0 and p.best_class == "" and p.confidence == 0.0, p
        assert math.isfinite(p.novelty), p
    last = posteriors[-1]
    assert last.new_probability == d.new_probability, (last, d)
    assert last.confidence == d.confidence and last.best_class == d.label, (last, d)
    assert d.novel == (d.new_probability >= d.confidence
                       or last.novelty > client.novelty_threshold), (d, last.novelty)
    assert d.passed == (d.novel or d.confidence < client.threshold), d
    if d.passed or d.novel:
        assert request is not None, f"no label request for grasp {d.grasp_id}: {d}"
        assert (request.best_class, request.confidence, request.new_probability,
                request.novel, request.passed) == (d.label, d.confidence, d.new_probability,
                                                   d.novel, d.passed), (request, d)
        assert request.reason == ("new object" if d.novel else "below the threshold"), request
    else:
        assert request is None, (request, d)


def test_each_new_object_asks_for_its_label_and_is_recognised_once_taught(client):
    """The node starts with no class; the bag's first and second grasps of four objects come one
    at a time, each labelled through stork/label after its decision."""
    classes = ["blue_bear", "book", "lotion", "monkey_toy"]
    seen = {}
    grasps = []
    for label, slices in bag_grasps(BIG_BAG):
        if label in classes:
            seen[label] = seen.get(label, 0) + 1
            if seen[label] <= 2:
                grasps.append((label, seen[label], slices))
    # Rounds: trial 1 of every class, then trial 2.
    assert [(c, t) for c, t, _ in grasps] == [(c, t) for t in (1, 2) for c in classes]
    assert list(client.list_classes().classes) == []
    for gid, (cls, trial, slices) in enumerate(grasps, start=1):
        d, posteriors, request = end_of_grasp(client, gid, slices)
        check_agreement(client, d, posteriors, request)
        if trial == 1:
            assert d.novel and d.passed, (cls, d)
            assert request is not None and request.grasp_id == gid and request.novel, (cls, request)
            assert request.reason == "new object", request
            if gid > 1:
                # Named the best of the classes taught so far, with P(new) above it.
                assert d.label in classes[:gid - 1] and d.new_probability >= d.confidence, (cls, d)
        else:
            assert d.label == cls and not d.novel, (cls, d)
        r = client.label(gid, cls)
        assert r.success and r.created_class == (trial == 1), (cls, r.message)
    assert list(client.list_classes().classes) == classes
    # No request for a grasp the classifier was sure of, none twice.
    client.spin_for(0.3)
    asked = [m.grasp_id for m in client.label_requests]
    assert len(asked) == len(set(asked))
    assert set(asked) == {d.grasp_id for d in client.decisions if not d.early and (d.passed or d.novel)}


def test_new_probability_on_the_posteriors_agrees_with_the_decisions(client):
    """Every grasp of the small bag (three objects, three rounds), each labelled after its
    decision: the posteriors' P(new) against the end decisions and label requests, and early
    decisions made only while P(new) is below 1 - threshold."""
    novel = []
    for gid, (label, slices) in enumerate(bag_grasps(SMALL_BAG), start=1):
        d, posteriors, request = end_of_grasp(client, gid, slices)
        check_agreement(client, d, posteriors, request)
        novel.append(d.novel)
        # P(new) alone decides `novel` in the grasps seen here.
        assert d.novel == (d.new_probability >= d.confidence), (d, posteriors[-1].novelty)
        for e in of_grasp(client.decisions, gid):
            if e.early:
                at = posteriors[e.steps - 1]
                assert (e.new_probability, e.confidence, e.label) == \
                    (at.new_probability, at.confidence, at.best_class), (e, at)
                assert e.new_probability < 1 - client.threshold, e
                assert all(p.decided for p in posteriors[e.steps - 1:]), e
        assert client.label(gid, label).success
    # Both sides of `novel` were seen.
    assert novel[0] and not all(novel), novel
