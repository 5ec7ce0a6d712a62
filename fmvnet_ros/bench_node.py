"""Per-stage latency of the running ``fmvnet_node`` on real KITTI scans, read from its debug topics.

    python -m fmvnet_ros.bench_node --model MODEL.onnx --kitti SEQUENCE_DIR [--scans 0-5]
        [--repeats 2] [--no-ring] [--threads N]

Starts the installed ``fmvnet_node`` (with config/fmvnet_node.yaml, reliable input QoS) in its
own process, publishes each scan as a PointCloud2 in the ``fmvnet kitti2bag`` layout (x, y, z, intensity,
time float32 and, unless ``--no-ring``, a uint16 ``ring`` from RIG), waits for the
labelled cloud, and collects ``~/debug/processing_time/<stage>_ms``. Prints the median of every
stage over all scans and repetitions, and the node's own overhead: total minus inference.
A random-init model is fine for timing: ``fmvnet export --random-init fast_fmvnet --width 2048``.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from numpy.lib.recfunctions import repack_fields
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Float64

from fmvnet_core.bags import scan_cloud
from fmvnet_core.commands.kitti2bag import kitti_scans
from fmvnet_core.config import dataset_config
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence
from fmvnet_ros.messages import array_message
from fmvnet_ros.node import NODE_NAME, STAGES

PARAM_FILE = Path(__file__).resolve().parent.parent / "config" / "fmvnet_node.yaml"


def _clouds(sequence_dir: Path, scans: str, with_ring: bool) -> list[np.ndarray]:
    """The scans in the ``fmvnet kitti2bag`` layout (ring from RIG, per-point time)."""
    sequence = SemanticKittiSequence(sequence_dir, scans)
    sensor = dataset_config(sequence.dataset).sensor
    clouds = [scan_cloud(s.points, s.ring_index, s.time) for s in kitti_scans(sequence, sensor, 0.0, skew=False)]
    if not with_ring:
        clouds = [repack_fields(cloud[["x", "y", "z", "intensity", "time"]]) for cloud in clouds]
    return clouds


class _Collector:
    def __init__(self, node) -> None:
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.cond = threading.Condition()
        self.labels = 0
        self.times: dict[str, list[float]] = {stage: [] for stage in STAGES}
        self.publisher = node.create_publisher(PointCloud2, f"/{NODE_NAME}/input/points", qos)
        node.create_subscription(PointCloud2, f"/{NODE_NAME}/output/labels", self._on_labels, qos)
        for stage in STAGES:
            node.create_subscription(Float64, f"/{NODE_NAME}/debug/processing_time/{stage}_ms",
                                     self._on_time(stage), 10)

    def _on_labels(self, _msg) -> None:
        with self.cond:
            self.labels += 1
            self.cond.notify_all()

    def _on_time(self, stage: str):
        def record(msg: Float64) -> None:
            with self.cond:
                self.times[stage].append(msg.data)
                self.cond.notify_all()
        return record

    def wait(self, count: int, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        with self.cond:
            while time.monotonic() < deadline and not (
                self.labels >= count and all(len(v) >= count for v in self.times.values())
            ):
                self.cond.wait(0.1)
            return self.labels >= count


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, required=True)
    parser.add_argument("--kitti", type=Path, required=True, metavar="SEQUENCE_DIR")
    parser.add_argument("--scans", default="0-5", metavar="A-B")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--no-ring", action="store_true", help="publish without a ring field (node runs RIG)")
    parser.add_argument("--threads", type=int, default=0, help="ONNX Runtime threads of the node (0 = default)")
    args = parser.parse_args(argv)

    clouds = _clouds(args.kitti, args.scans, not args.no_ring)
    domain = 100 + os.getpid() % 100
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "PYTHONUNBUFFERED": "1"}
    node_cmd = [str(Path(sys.executable).parent / "fmvnet_node"), "--ros-args", "--params-file", str(PARAM_FILE),
                "-p", f"model_path:={args.model.resolve()}", "-p", "qos.input.reliability:=reliable",
                "-p", f"threads:={args.threads}"]
    with tempfile.TemporaryFile("w+") as log:
        process = subprocess.Popen(node_cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain)
        peer = rclpy.create_node("fmvnet_bench_node", context=context)
        collector = _Collector(peer)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(peer)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()
        try:
            deadline = time.monotonic() + 90
            while time.monotonic() < deadline and not (
                collector.publisher.get_subscription_count() and peer.count_publishers(f"/{NODE_NAME}/output/labels")
            ):
                time.sleep(0.1)
            time.sleep(1.0)
            sent = 0
            for _ in range(args.repeats):
                for cloud in clouds:
                    sent += 1
                    collector.publisher.publish(array_message(cloud, time.time_ns(), "velodyne"))
                    if not collector.wait(sent, 120):
                        log.seek(0)
                        print(f"no labelled cloud for scan {sent}; node log:\n{log.read()}", file=sys.stderr)
                        return 1
        finally:
            process.send_signal(signal.SIGINT)
            process.wait(30)
            executor.shutdown()
            peer.destroy_node()
            rclpy.shutdown(context=context)

    times = {stage: np.array(values[:sent]) for stage, values in collector.times.items()}
    overhead = times["total"] - times["inference"]
    print(f"fmvnet_node stage medians over {sent} scans ({len(clouds)} real scans x {args.repeats}), "
          f"model {args.model.name}, input {'without' if args.no_ring else 'with'} ring field:")
    for stage in STAGES:
        print(f"  {stage:>10s} {np.median(times[stage]):9.2f} ms")
    print(f"  {'overhead':>10s} {np.median(overhead):9.2f} ms  (total - inference, median per scan)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
