"""Helpers for tests that run ``fmvnet_node`` as its own process over real DDS middleware.

- :func:`export_random_model`: a random-init Fast FMVNet exported (and self-verified) with
  ``fmvnet_core.inference.export`` -- cheap on CPU at 64x512 or 32x512;
- :class:`NodeProcess`: the installed ``fmvnet_node`` (or ``fmvnet_lifecycle_node``) executable
  with the shipped parameter file, its stderr captured to a file, stopped with SIGINT;
- :class:`Peer`: an rclpy node in the test process that publishes clouds to the node, collects
  what it publishes and calls its services (:meth:`Peer.call`: lifecycle, parameters);
- :func:`wait_until`: the one polling loop, for conditions nobody notifies;
- :func:`offline_engine`, :func:`offline_labels`: what the node should publish, from the same
  model run offline (``Pipeline`` + ``InferenceEngine``) with the node's threading.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from fmvnet_core.projection.pipeline import Pipeline, PipelineConfig
from fmvnet_core.runtime.parameters import NODE_NAME  # noqa: F401  # the tests take the node's name from here
from fmvnet_core.runtime.topics import DIAGNOSTICS, INPUT_TOPIC

from helpers import structured_cloud

REPO = Path(__file__).resolve().parent.parent
PARAM_FILE = REPO / "config" / "fmvnet_node.yaml"
NODE_EXECUTABLE = Path(sys.executable).parent / "fmvnet_node"
LIFECYCLE_EXECUTABLE = Path(sys.executable).parent / "fmvnet_lifecycle_node"
THREADS = 2  # the node and the offline engine use the same ONNX Runtime threading
#: The node and the offline engine on one runtime, so that their labels compare exactly: under
#: ``providers: [auto]`` each times the runtimes that run the model and keeps the faster, which
#: two processes can decide apart where several run it (an Intel CPU with the OpenVINO plugin).
#: test_engine checks auto's choice itself. A test's own ``providers`` replaces this one.
RUNTIME = {"providers": "[cpu]"}
# x y z intensity (f32), ring (u16): 18 bytes, padded to an odd 22 to exercise the byte copy.
KITTI_DTYPE = np.dtype({"names": ["x", "y", "z", "intensity", "ring"],
                        "formats": ["<f4", "<f4", "<f4", "<f4", "<u2"],
                        "offsets": [0, 4, 8, 12, 16], "itemsize": 22})


def kitti_cloud(points: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """A KITTI scan in :data:`KITTI_DTYPE`, with its rings."""
    return structured_cloud(points, KITTI_DTYPE, ring=ring)


def wait_until(predicate: Callable[[], object], timeout: float, period: float = 0.1) -> bool:
    """Poll ``predicate`` every ``period`` s until it is true (True) or ``timeout`` s pass (False).
    It is evaluated once more at the deadline, so a slow poll never misses the last chance."""
    deadline = time.monotonic() + timeout
    while True:
        if predicate():
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(min(period, max(0.0, deadline - time.monotonic())))


def domain_id() -> int:
    """A DDS domain of this test run alone, so that parallel runs do not hear each other."""
    return 100 + os.getpid() % 100


def export_random_model(path: Path, dataset: str, height: int, width: int, verify_scans: list[np.ndarray],
                        verify_rings: list[np.ndarray | None], projection: str = "su++",
                        arch: str = "fast_fmvnet") -> Path:
    """Export a random-init ``arch`` for ``dataset`` at ``height`` x ``width`` to ``path``."""
    import torch  # tests only: the node itself never imports torch

    from fmvnet_core.config import dataset_config
    from fmvnet_core.inference.export import build_metadata, export_model
    from fmvnet_core.models import create_model

    torch.manual_seed(123)

    config = dataclasses.replace(PipelineConfig.from_dataset(dataset), height=height, width=width, projection=projection)
    pipeline = Pipeline(config)
    tensors = [pipeline.preprocess(p, r).tensor for p, r in zip(verify_scans, verify_rings)]
    model = create_model(arch, dataset_config(dataset).classes.num_classes, aux_heads=False)
    metadata = build_metadata(
        arch, "fmvnet", dataset, config, trained=False,
        training_data="random initialisation (test model)", precision="fp32", dynamic_shape=False,
    )
    export_model(model, metadata, path, tensors, [f"scan{i}" for i in range(len(tensors))])
    return path


@functools.lru_cache(maxsize=4)
def offline_engine(model: Path):
    from fmvnet_core.inference.engine import InferenceEngine

    engine = InferenceEngine(model, providers=["cpu"], threads=THREADS)  # RUNTIME, as the node runs
    return engine, Pipeline(engine.pipeline_config)


def offline_labels(model: Path, points: np.ndarray, ring: np.ndarray | None):
    """(labels, confidence, colours of the classes) of (N, 4) ``points`` through ``model``."""
    engine, pipeline = offline_engine(model)
    prepared = pipeline.preprocess(points, ring)
    label_image, confidence_image = engine.run(prepared.tensor)
    labels, confidence = pipeline.postprocess(prepared, label_image, confidence_image)
    return labels, confidence, engine.metadata.colors_array


class NodeProcess:
    """``fmvnet_node`` in its own process; ``stderr_text()`` reads what it has logged so far."""

    def __init__(self, log_path: Path, parameters: dict[str, object], executable: Path = NODE_EXECUTABLE,
                 param_file: Path = PARAM_FILE, env: dict[str, str] | None = None,
                 remaps: dict[str, str] | None = None) -> None:
        args = [str(executable), "--ros-args", "--params-file", str(param_file)]
        for name, value in {**RUNTIME, **parameters}.items():
            args += ["-p", f"{name}:={value}"]
        for name, value in (remaps or {}).items():
            args += ["-r", f"{name}:={value}"]
        self.log_path = log_path
        self._log = log_path.open("w")
        full_env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id()), "PYTHONUNBUFFERED": "1",
                    "RCUTILS_COLORIZED_OUTPUT": "0", **(env or {})}
        self.process = subprocess.Popen(args, stdout=self._log, stderr=subprocess.STDOUT, env=full_env)

    def stderr_text(self) -> str:
        return self.log_path.read_text()

    def wait_for_log(self, text: str, timeout: float) -> str:
        """Wait until ``text`` appears in the log (or the process exits); return the log."""
        wait_until(lambda: text in self.stderr_text() or self.process.poll() is not None, timeout)
        return self.stderr_text()

    def stop(self, sig: int = signal.SIGINT, timeout: float = 20.0) -> int:
        if self.process.poll() is None:
            self.process.send_signal(sig)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._log.close()
        return self.process.returncode


class Peer:
    """Test-side rclpy node: publishes to the node's input (:data:`~fmvnet_core.runtime.topics.INPUT_TOPIC`), records the outputs."""

    def __init__(self, topics: dict[str, type]) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import PointCloud2

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id())
        self.node = rclpy.create_node("fmvnet_test_peer", context=self.context)
        self.qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.publisher = self.node.create_publisher(PointCloud2, INPUT_TOPIC, self.qos)
        self.received: dict[str, list] = {}
        self._subscriptions: dict[str, object] = {}
        self._clients: dict[str, object] = {}
        self._cond = threading.Condition()
        for topic, msg_type in topics.items():
            self.subscribe(topic, msg_type)
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self._executor.spin()
        except Exception:  # shutdown races end the spin
            pass

    def _recorder(self, topic: str):
        def record(msg) -> None:
            with self._cond:
                self.received[topic].append(msg)
                self._cond.notify_all()
        return record

    def subscribe(self, topic: str, msg_type: type):
        """Record ``topic`` (reliable QoS) into ``received[topic]``, so :meth:`wait_for` covers it."""
        with self._cond:
            self.received[topic] = []
        subscription = self.node.create_subscription(msg_type, topic, self._recorder(topic), self.qos)
        self._subscriptions[topic] = subscription
        return subscription

    def unsubscribe(self, topic: str) -> None:
        self.node.destroy_subscription(self._subscriptions.pop(topic))

    def wait_matched(self, publishers: tuple = (), topics: tuple[str, ...] = (), timeout: float = 30.0) -> bool:
        """True once each of ``publishers`` has a subscriber and each subscribed ``topic`` a publisher."""
        def matched() -> bool:
            return (all(pub.get_subscription_count() for pub in publishers)
                    and all(self._subscriptions[topic].get_publisher_count() for topic in topics))
        if not wait_until(matched, timeout):
            return False
        time.sleep(0.5)  # let the other side of the match settle too
        return True

    def wait_connected(self, topic: str, timeout: float = 30.0) -> bool:
        """True once the node subscribes to our input and publishes ``topic`` to us."""
        return self.wait_matched((self.publisher,), (topic,), timeout)

    def diagnostic(self, status_prefix: str, key: str) -> str | None:
        """The latest value of ``key`` in a /diagnostics status whose name starts with ``status_prefix``
        (None before one arrives); needs ``/diagnostics`` among the recorded topics."""
        with self._cond:
            messages = list(self.received[DIAGNOSTICS])
        values = {kv.key: kv.value for m in messages for status in m.status
                  if status.name.startswith(status_prefix) for kv in status.values}
        return values.get(key)

    def status(self, status_prefix: str):
        """The latest /diagnostics status whose name starts with ``status_prefix`` (None before one)."""
        with self._cond:
            messages = list(self.received[DIAGNOSTICS])
        statuses = [status for m in messages for status in m.status if status.name.startswith(status_prefix)]
        return statuses[-1] if statuses else None

    def call(self, srv_type: type, service: str, request, timeout: float = 60.0):
        """The response of ``service`` (a real rclpy client over DDS) to ``request``; fails the
        test if the service does not come up or answer within ``timeout`` s."""
        client = self._clients.get(service)
        if client is None:
            client = self._clients[service] = self.node.create_client(srv_type, service)
        assert client.wait_for_service(timeout_sec=timeout), f"service {service} not available"
        future = client.call_async(request)
        assert wait_until(future.done, timeout, period=0.02), f"no answer from {service} within {timeout} s"
        return future.result()

    def wait_for(self, topic: str, count: int, timeout: float) -> list:
        deadline = time.monotonic() + timeout
        with self._cond:
            while len(self.received[topic]) < count and time.monotonic() < deadline:
                self._cond.wait(max(0.0, deadline - time.monotonic()))
            return list(self.received[topic])

    def close(self) -> None:
        self._executor.shutdown()
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.context)
        self._thread.join(timeout=5)
