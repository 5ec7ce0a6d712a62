"""Interleaved A/B of the node's per-scan work around the model: this checkout's against another's.

    python -m fmvnet_ros.benchmarks.compare_node --model MODEL.onnx --kitti SEQUENCE_DIR --other CHECKOUT
        [--scans 0-5] [--repeats 20] [--clock wall|cpu] [--no-ring] [--json]

What ``fmvnet_node`` does to a scan besides inference, stage by stage as it reports them
(``~/debug/processing_time/<stage>_ms``): ``convert`` (parsing the serialized message and
:func:`~fmvnet_core.runtime.scan_input.read_scan` but for its rings), ``project`` (the rings: RIG,
or the ring order, then SU++), ``knni``, ``nla``, ``publish``, and
``overhead``: the whole scan minus inference. ``publish`` here is
:func:`~fmvnet_core.runtime.scan_io.write_labelled`, the message and rclpy's serialization of it (what
happens in the process before DDS delivers it; ``node_stages`` times the real one).

Two versions timed minutes apart compare the minutes (the development VMs change speed by up to
1.7x), so both run in this process on the same scans, call by call, in alternating order
(:func:`fmvnet_core.support.timing.interleaved_ms`). The other checkout (``git worktree add
/tmp/old REV``) is imported with its own ``fmvnet_core`` and ``fmvnet_ros``. The model runs once per
scan, untimed, and both versions then replay its output, so that inference neither costs time
nor varies between them (ONNX Runtime's threads need not give the same bits twice); the two
must make the same network input and publish byte-identical labelled clouds, and the report
says whether they did. Scans are in the ``fmvnet kitti2bag`` layout, as
``node_stages`` publishes them. ``--clock cpu`` counts the thread's CPU time instead of wall
time: steadier where other processes share the cores, but blind to waiting. Pin it to one core
(``taskset -c 1 python -m ...``) unless the code under test is multi-threaded.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import logging
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from fmvnet_core.benchmarks.compare import import_other
from fmvnet_core.benchmarks.options import positive
from fmvnet_core.data.bag_scans import kitti_clouds
from fmvnet_core.errors import FmvnetError
from fmvnet_core.support.allocator import retain_freed_memory
from fmvnet_core.support.timing import cpu_description, interleaved_ms

#: Stages reported, in the node's order, then the node's overhead (total - inference).
STAGES = ("convert", "project", "knni", "nla", "publish", "overhead")
CLOCKS = ("wall", "cpu")


@contextlib.contextmanager
def _clock(name: str) -> Iterator[None]:
    """Within: ``time.perf_counter``, which the node's stages are timed with, is the thread's CPU
    time if ``name`` is "cpu"."""
    wall = time.perf_counter
    if name == "cpu":
        time.perf_counter = time.thread_time
    try:
        yield
    finally:
        time.perf_counter = wall


class _Replay:
    """Stands in for the engine: the real model's output for the scan being labelled, run by the
    first version to label that scan and replayed to the other, which must give the same
    network input (``inputs_differ`` counts the scans where it did not)."""

    def __init__(self, engine: Any, shared: dict[int, tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]]) -> None:
        self.engine = engine
        self.shared = shared
        self.scan = 0
        self.inputs_differ = 0

    def __getattr__(self, name: str) -> Any:
        return getattr(self.engine, name)

    def run(self, tensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.scan not in self.shared:
            self.shared[self.scan] = (tensor.copy(), self.engine.run(tensor))
        expected, outputs = self.shared[self.scan]
        if not np.array_equal(tensor, expected):
            self.inputs_differ += 1
        return outputs


class NodePath:
    """One checkout's per-scan path of ``fmvnet_node`` around the model, on serialized clouds."""

    def __init__(self, modules: dict[str, ModuleType], model: Path,
                 shared: dict[int, tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]]) -> None:
        offline, self._messages = modules["offline"], modules["messages"]
        from rclpy.serialization import serialize_message  # rclpy's own: the same in both versions

        self._serialize = serialize_message
        settings = offline.node_parameters(None, {"model_path": str(model)})
        self.labeller = modules["labeller"].ScanLabeller(settings, logging.getLogger("compare_node"))
        self.labeller.warm_up()
        self.replay = _Replay(self.labeller.engine, shared)
        self.labeller.engine = self.replay
        self.times: dict[str, list[float]] = {stage: [] for stage in STAGES}

    def __call__(self, item: tuple[int, bytes]) -> tuple[Any, ...]:
        """Label serialized cloud ``item = (scan index, bytes)`` as the node does; its stages go
        to ``times``; returns the labelled cloud's layout and points. (Not the serialized
        message: the padding bytes of rclpy's CDR are whatever its buffer held.)"""
        index, raw = item
        self.replay.scan = index
        start = time.perf_counter()
        cloud = self._messages.parse_cloud(raw)
        parsed = time.perf_counter()
        result = self.labeller.label(cloud.buffer)
        labelled = time.perf_counter()
        output = self.labeller.labelled_cloud(result)
        message = self._messages.cloud_message(cloud.header, output)
        self._serialize(message)
        done = time.perf_counter()
        stages = result.timings_ms
        self.times["convert"].append(stages["convert"] + (parsed - start) * 1e3)
        for stage in ("project", "knni", "nla"):
            self.times[stage].append(stages[stage])
        self.times["publish"].append((done - labelled) * 1e3)
        # Inference replays a stored output: what it took is ~0, and is left out as in the node.
        self.times["overhead"].append((done - start) * 1e3 - stages["inference"])
        return tuple((f.name, f.offset, f.datatype, f.count) for f in output.fields), output.point_step, bytes(output.data)


def _serialized_clouds(sequence_dir: Path, scans: str, with_ring: bool) -> list[bytes]:
    from rclpy.serialization import serialize_message

    from fmvnet_ros.messages import array_message

    clouds = [cloud for _, cloud in kitti_clouds(sequence_dir, scans, with_ring)]
    return [serialize_message(array_message(cloud, 1_000_000_000 + i, "velodyne")) for i, cloud in enumerate(clouds)]


#: Where a checkout keeps the node's per-scan modules, by role: since issue 25's runtime move
#: (fmvnet_core/runtime), and before it (fmvnet_ros).
NODE_MODULES: tuple[dict[str, str], ...] = tuple(
    {"offline": f"{package}.offline", "labeller": f"{package}.labeller", "messages": "fmvnet_ros.messages",
     "scan_io": f"{package}.scan_io"}
    for package in ("fmvnet_core.runtime", "fmvnet_ros")
)


def compare(model: Path, sequence_dir: Path, other: Path, scans: str = "0-5", repeats: int = 20,
            clock: str = "wall", with_ring: bool = True) -> dict[str, Any]:
    """Medians per stage (ms) of this checkout and ``other``, interleaved, and whether the two
    published the same bytes for every scan."""
    layout = next((names for names in NODE_MODULES if (other / f"{names['labeller'].replace('.', '/')}.py").is_file()),
                  NODE_MODULES[0])  # import_other names the checkout that has neither
    loaded = import_other(other, list(layout.values()))
    theirs = {role: loaded[name] for role, name in layout.items()}
    mine = {role: importlib.import_module(name) for role, name in NODE_MODULES[0].items()}
    raws = _serialized_clouds(sequence_dir, scans, with_ring)
    items = list(enumerate(raws))
    shared: dict[int, tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]] = {}
    paths = {"this": NodePath(mine, model, shared), "other": NodePath(theirs, model, shared)}
    # Also the warm-up of the scan-sized buffers; the model runs on each scan here, once.
    outputs = {name: [path(item) for item in items] for name, path in paths.items()}
    same = outputs["this"] == outputs["other"] and paths["other"].replay.inputs_differ == 0
    for path in paths.values():
        path.times = {stage: [] for stage in STAGES}
    with _clock(clock):
        interleaved_ms(list(paths.values()), items, repeats * len(items))
    return {
        "cpu": cpu_description(),
        "clock": clock,
        "scans": len(raws),
        "repeats": repeats,
        "identical_output": same,
        "median_ms": {name: {stage: float(np.median(path.times[stage])) for stage in STAGES}
                      for name, path in paths.items()},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmvnet_ros.benchmarks.compare_node", description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, required=True)
    parser.add_argument("--kitti", type=Path, required=True, metavar="SEQUENCE_DIR")
    parser.add_argument("--other", type=Path, required=True, help="the other checkout (its root folder)")
    parser.add_argument("--scans", default="0-5", metavar="A-B")
    parser.add_argument("--repeats", type=positive, default=20)
    parser.add_argument("--clock", choices=CLOCKS, default="wall",
                        help="wall time (as the node reports) or the thread's CPU time")
    parser.add_argument("--no-ring", action="store_true", help="clouds without a ring field (the node runs RIG)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    retain_freed_memory()
    try:
        report = compare(args.model, args.kitti, args.other, args.scans, args.repeats, args.clock, not args.no_ring)
    except FmvnetError as err:
        print(f"compare_node: {err}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    medians = report["median_ms"]
    print(f"fmvnet_node's work around the model on {report['cpu']}, {report['scans']} scans x {report['repeats']}, "
          f"interleaved, {report['clock']} clock; median ms per scan:")
    print(f"  {'stage':>10s} {'this':>9s} {'other':>9s} {'this/other':>11s}")
    for stage in STAGES:
        this, that = medians["this"][stage], medians["other"][stage]
        print(f"  {stage:>10s} {this:9.3f} {that:9.3f} {this / that if that else float('nan'):11.3f}")
    print("  labelled clouds: " + ("byte-identical on every scan" if report["identical_output"] else "DIFFER"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
