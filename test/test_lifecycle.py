"""``fmvnet_lifecycle_node``, the managed node: its transitions driven by a real rclpy client calling
``/fmvnet_node/change_state`` and ``/fmvnet_node/get_state`` over DDS, with the labelled output
checked in each state, and (in this process, a real rclpy context) that cleanup frees the model.
"""

from __future__ import annotations

import gc
import signal
import time
import weakref

import numpy as np
import pytest

from fmvnet_core.data.bags import cloud_from_message
from fmvnet_core.runtime import topics
from fmvnet_core.scan.readers import read_kitti_scan
from fmvnet_core.scan.rings import ring_indices
from fmvnet_ros.messages import array_message

from bag_helpers import random_model
from ros_helpers import LIFECYCLE_EXECUTABLE, NODE_NAME, THREADS, NodeProcess, Peer, kitti_cloud, offline_labels, wait_until

LABELS = topics.qualified(topics.LABELS)
# 64 x 256 test models see all ~124k points of a scan; the node's default cap is for full-width models.
PARAMETERS = {"threads": THREADS, "qos.input.reliability": "reliable", "diagnostics.period_s": 0.5,
              "max_points": 200000}
QUIET_S = 2.0  # how long a scan that must not come out is waited for


class Lifecycle:
    """A real lifecycle client of the node: lifecycle_msgs services over DDS."""

    def __init__(self, peer: Peer) -> None:
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState, GetState

        self.peer, self.transition, self._change, self._get = peer, Transition, ChangeState, GetState

    def state(self) -> str:
        return self.peer.call(self._get, f"/{NODE_NAME}/get_state", self._get.Request()).current_state.label

    def change(self, transition_id: int, timeout: float = 120.0) -> bool:
        request = self._change.Request(transition=self.transition(id=transition_id))
        return self.peer.call(self._change, f"/{NODE_NAME}/change_state", request, timeout).success


@pytest.fixture(scope="module")
def model(tmp_path_factory, kitti_sequence):
    return random_model(tmp_path_factory, kitti_sequence)


@pytest.fixture(scope="module")
def scan(kitti_sequence):
    points = read_kitti_scan(kitti_sequence / "velodyne" / "000000.bin")
    ring = ring_indices(points).ring_index
    return points, ring, kitti_cloud(points, ring)


TRANSITIONS = f"/{NODE_NAME}/transition_event"


def _peer():
    from diagnostic_msgs.msg import DiagnosticArray
    from lifecycle_msgs.msg import TransitionEvent
    from sensor_msgs.msg import PointCloud2

    return Peer({LABELS: PointCloud2, topics.DIAGNOSTICS: DiagnosticArray, TRANSITIONS: TransitionEvent})


def _steps(peer: Peer) -> list[tuple[str, str]]:
    """(start state, goal state) of every transition event the node published."""
    return [(m.start_state.label, m.goal_state.label) for m in peer.wait_for(TRANSITIONS, 0, 0)]


def _status_says(peer: Peer, state: str, message: str) -> bool:
    status = peer.status(NODE_NAME)
    return status is not None and message in status.message and any(
        kv.key == "lifecycle state" and kv.value == state for kv in status.values)


@pytest.mark.ros
def test_a_configure_that_fails_leaves_the_node_unconfigured_with_the_reason_and_shutdown_exits_0(tmp_path):
    from diagnostic_msgs.msg import DiagnosticStatus

    node = NodeProcess(tmp_path / "node.log", {"model_path": "/nonexistent/model.onnx"}, executable=LIFECYCLE_EXECUTABLE)
    peer = _peer()
    lifecycle = Lifecycle(peer)
    try:
        assert lifecycle.state() == "unconfigured"  # up at once: no model is loaded before configure
        assert wait_until(lambda: _status_says(peer, "unconfigured", "unconfigured: no model loaded"), 10)
        assert lifecycle.change(lifecycle.transition.TRANSITION_CONFIGURE) is False
        assert lifecycle.state() == "unconfigured"
        reason = "configure failed: parameter model_path: model file '/nonexistent/model.onnx' not found"
        assert f"{reason}" in node.stderr_text() and "still unconfigured" in node.stderr_text()
        # /diagnostics says so, as an error, until a configure succeeds.
        assert wait_until(lambda: _status_says(peer, "unconfigured", reason), 10), peer.status(NODE_NAME)
        assert peer.status(NODE_NAME).level == DiagnosticStatus.ERROR
        # Not a transition of this state: refused (rclpy's own service would end the process).
        assert lifecycle.change(lifecycle.transition.TRANSITION_ACTIVATE) is False
        assert "transition 3 refused in state unconfigured" in node.stderr_text()
        assert lifecycle.change(lifecycle.transition.TRANSITION_UNCONFIGURED_SHUTDOWN) is True
        assert node.process.wait(20) == 0  # finalized: the process ends by itself
    finally:
        peer.close()
        node.stop()
    assert "Traceback" not in node.stderr_text(), node.stderr_text()


@pytest.mark.ros
def test_configure_activate_deactivate_activate_labels_only_while_active(tmp_path, model, scan):
    points, ring, cloud = scan
    node = NodeProcess(tmp_path / "node.log", {"model_path": model, **PARAMETERS}, executable=LIFECYCLE_EXECUTABLE)
    peer = _peer()
    lifecycle = Lifecycle(peer)
    transition = lifecycle.transition
    stamp = iter(range(1_600_000_000_000_000_000, 1_700_000_000_000_000_000, 100_000_000))
    expected, _, _ = offline_labels(model, points, ring)

    def exchange() -> np.ndarray:
        before = len(peer.received[LABELS])
        peer.publisher.publish(array_message(cloud, next(stamp), "velodyne"))
        received = peer.wait_for(LABELS, before + 1, 60)
        assert len(received) > before, f"no labelled cloud while active:\n{node.stderr_text()}"
        return cloud_from_message(received[before])["label"]

    def nothing_comes_out() -> bool:
        before = len(peer.received[LABELS])
        peer.publisher.publish(array_message(cloud, next(stamp), "velodyne"))
        time.sleep(QUIET_S)
        return len(peer.received[LABELS]) == before

    try:
        assert lifecycle.state() == "unconfigured"
        assert peer.publisher.get_subscription_count() == 0, [  # no input subscription yet
            (i.node_name, i.node_namespace) for i in peer.node.get_subscriptions_info_by_topic(peer.publisher.topic_name)]
        assert lifecycle.change(transition.TRANSITION_CONFIGURE) is True
        assert lifecycle.state() == "inactive" and "warmed up in" in node.stderr_text()
        # Inactive: the outputs exist (the peer's subscription matches them), the input does not.
        assert peer.wait_matched(topics=(LABELS,), timeout=30)
        assert peer.publisher.get_subscription_count() == 0 and nothing_comes_out()
        assert wait_until(lambda: _status_says(peer, "inactive", "inactive: model loaded, not taking scans"), 10)

        assert lifecycle.change(transition.TRANSITION_ACTIVATE) is True and lifecycle.state() == "active"
        assert peer.wait_connected(LABELS, timeout=30), node.stderr_text()
        np.testing.assert_array_equal(exchange(), expected)

        assert lifecycle.change(transition.TRANSITION_DEACTIVATE) is True and lifecycle.state() == "inactive"
        assert wait_until(lambda: peer.publisher.get_subscription_count() == 0, 10)
        assert nothing_comes_out()

        assert lifecycle.change(transition.TRANSITION_ACTIVATE) is True and lifecycle.state() == "active"
        assert peer.wait_connected(LABELS, timeout=30)
        np.testing.assert_array_equal(exchange(), expected)  # the model kept through deactivate
        assert node.stderr_text().count("warmed up in") == 1
        # The counters went on through the pause: the two scans sent while inactive never arrived.
        assert wait_until(lambda: peer.diagnostic(NODE_NAME, "total processed") == "2", 10)
        assert peer.diagnostic(NODE_NAME, "total received") == "2"
        assert _status_says(peer, "active", "")

        assert lifecycle.change(transition.TRANSITION_DEACTIVATE) is True
        # What the launch file's autostart waits for (configuring -> inactive) came once; a
        # deactivate ends deactivating -> inactive, which it leaves alone.
        assert wait_until(lambda: _steps(peer).count(("deactivating", "inactive")) == 2, 10), _steps(peer)
        assert _steps(peer).count(("configuring", "inactive")) == 1
        assert lifecycle.change(transition.TRANSITION_CLEANUP) is True and lifecycle.state() == "unconfigured"
        assert wait_until(lambda: peer._subscriptions[LABELS].get_publisher_count() == 0, 10)  # outputs gone
        assert "cleaned up: model freed" in node.stderr_text()
        assert lifecycle.change(transition.TRANSITION_CONFIGURE) is True  # configured again, from scratch
        assert lifecycle.change(transition.TRANSITION_ACTIVATE) is True
        assert peer.wait_connected(LABELS, timeout=30)
        np.testing.assert_array_equal(exchange(), expected)
        rc = node.stop(signal.SIGINT)  # shuts down from active and exits cleanly
    finally:
        peer.close()
        node.stop()
    text = node.stderr_text()
    assert rc == 0 and "shut down from active" in text and "Traceback" not in text, text


@pytest.mark.ros
def test_cleanup_frees_the_model_and_shutdown_finalizes_in_process(model):
    """The same node class in this process, on a real rclpy context, driven by its own triggers."""
    import rclpy
    from rclpy.lifecycle import TransitionCallbackReturn
    from rclpy.parameter import Parameter

    from fmvnet_ros.lifecycle_node import FmvnetLifecycleNode

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=None)
    try:
        node = FmvnetLifecycleNode(context=context, parameter_overrides=[
            Parameter("model_path", value=str(model)), Parameter("threads", value=THREADS),
            Parameter("max_points", value=200000)])
        assert node.state == "unconfigured" and node._segmentation is None
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS and node.state == "inactive"
        engine = weakref.ref(node._segmentation.labeller.engine)
        worker = node._segmentation._worker
        assert node.trigger_cleanup() == TransitionCallbackReturn.SUCCESS and node.state == "unconfigured"
        gc.collect()
        assert engine() is None and not worker.is_alive()  # the model and the worker thread are gone
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        node.trigger_shutdown()  # from inactive
        assert node.finished and node._segmentation is None
        node.close()  # what the executable does on its way out: nothing more to do once finalized
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
