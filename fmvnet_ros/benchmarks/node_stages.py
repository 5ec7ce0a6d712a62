"""Per-stage latency of the running ``fmvnet_node`` on real KITTI scans, read from its debug topics.

    python -m fmvnet_ros.benchmarks.node_stages --kitti SEQUENCE_DIR [--model MODEL.onnx] [--scans 0-5]
        [--repeats 2] [--no-ring] [--threads N] [--precision auto] [--rate HZ]

Starts the installed ``fmvnet_node`` in its own process as ``fmvnet replay --live`` does
(:func:`fmvnet_ros.live.live_node`: the node's parameter file, reliable QoS both
ways), publishes each scan as a PointCloud2 in the ``fmvnet kitti2bag`` layout (x, y, z,
intensity, time float32 and, unless ``--no-ring``, a uint16 ``ring`` from RIG), waits for the
labelled cloud, and collects ``~/debug/processing_time/<stage>_ms``. Prints the median of every
stage over all scans and repetitions, and the node's own overhead: total minus inference.
With ``--rate HZ`` it publishes at that rate instead of one scan at a time, as a LiDAR does,
and also prints how many scans the node received, processed and dropped (its ``/diagnostics``
totals): whether it keeps up. The model (without ``--model``, the node's default ``auto``: the
shipped family's choice for this machine), execution provider and precision are the node's own, as
it reports them in ``/diagnostics``.
A random-init model is fine for timing: ``fmvnet export --random-init fast_fmvnet --width 2048``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fmvnet_core.benchmarks.options import positive
from fmvnet_core.data.bag_scans import kitti_clouds
from fmvnet_core.errors import FmvnetError
from fmvnet_core.inference.precision import PRECISION_CHOICES
from fmvnet_core.runtime.pacing import PacedSender, at_rate
from fmvnet_core.runtime.parameters import AUTO_MODEL
from fmvnet_core.runtime.topics import qualified, stage_time
from fmvnet_core.support.timing import SCAN_STAGES, cpu_description
from fmvnet_ros.live import STAGE_WAIT_S, Recorder, live_node, record_diagnostics, wait_for_totals
from fmvnet_ros.messages import array_message

#: Seconds to wait for each labelled cloud.
RESULT_TIMEOUT_S = 120.0


class NoLabelledCloud(FmvnetError):
    """A scan published one at a time got no labelled cloud back in time."""


@dataclass
class NodeStages:
    """What one run measured: scans sent and labelled back, each stage's figures (ms) in the
    order the node published them, and the node's last /diagnostics values."""

    sent: int = 0
    labelled: int = 0
    stage_ms: dict[str, list[float]] = field(default_factory=dict)
    diagnostics: dict[str, str] = field(default_factory=dict)


def _wait_for_stage_topics(recorder: Recorder, timeout: float) -> None:
    """Until the node's per-stage timing topics are discovered (then a moment to match them)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not all(
        recorder.node.count_publishers(qualified(stage_time(stage))) for stage in SCAN_STAGES
    ):
        time.sleep(0.05)
    time.sleep(1.0)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--model", type=Path, default=None,
                        help=f"ONNX model (default: the node's own, model_path {AUTO_MODEL})")
    parser.add_argument("--kitti", type=Path, required=True, metavar="SEQUENCE_DIR")
    parser.add_argument("--scans", default="0-5", metavar="A-B")
    parser.add_argument("--repeats", type=positive, default=2)
    parser.add_argument("--no-ring", action="store_true", help="publish without a ring field (node runs RIG)")
    parser.add_argument("--threads", type=int, default=0, help="inference threads of the node (0 = default)")
    parser.add_argument("--precision", choices=PRECISION_CHOICES, default="auto", help="the node's precision")
    parser.add_argument("--rate", type=float, default=0.0,
                        help="publish at this rate (Hz) instead of waiting for each result (0, the default)")
    return parser


def measure(model: Path | str, clouds: list[np.ndarray[Any, Any]], repeats: int, rate_hz: float, threads: int,
            precision: str, node_log: Path) -> NodeStages:
    """Publish ``clouds`` ``repeats`` times to the node running ``model`` (a file or ``auto``; ``threads``,
    ``precision``): at ``rate_hz``, or with 0 each once the previous one's result and timings are
    back (a :class:`NoLabelledCloud` if none comes within :data:`RESULT_TIMEOUT_S`)."""
    overrides = {"threads": threads, "precision": precision, "debug.publish_timings": True}
    result = NodeStages()
    with live_node(model, None, overrides, 100 + os.getpid() % 100, node_log, "fmvnet_bench_node",
                   keep_outputs=False) as (recorder, _):
        _wait_for_stage_topics(recorder, 10.0)
        record_diagnostics(recorder, result.diagnostics)
        sender = PacedSender(recorder.publisher.publish, at_rate(rate_hz) if rate_hz else None)

        def scan(index: int) -> tuple[int, Any]:
            stamp = time.time_ns()
            return stamp, array_message(clouds[index % len(clouds)], stamp, "velodyne")

        stamp = 0
        for stamp in sender.send(repeats * len(clouds), scan):
            if rate_hz:
                continue
            if not recorder.wait_for(stamp, RESULT_TIMEOUT_S):
                raise NoLabelledCloud(f"no labelled cloud for scan {sender.sent}; node log:\n{node_log.read_text()}")
            recorder.wait_for_stages(STAGE_WAIT_S)  # the node publishes its timings after the labels
        if rate_hz:  # the last scan's result
            recorder.wait_for(stamp, 5.0)
            recorder.wait_for_stages(STAGE_WAIT_S)
        result.sent = sender.sent
        wait_for_totals(recorder, result.diagnostics, result.sent)  # a /diagnostics report that counts every scan
        with recorder.lock:
            result.stage_ms = {stage: list(recorder.stages.get(stage, ())) for stage in SCAN_STAGES}
            result.labelled = len(recorder.outputs)
    return result


def report(result: NodeStages, args: argparse.Namespace, scans: int) -> None:
    """Print the medians of ``result`` (and, when paced, the node's totals) for a run of ``scans``
    real scans with ``args``."""
    sent, labelled, diagnostics = result.sent, result.labelled, result.diagnostics
    times = {stage: np.array(values[:sent]) for stage, values in result.stage_ms.items()}
    missing = [stage for stage, values in times.items() if len(values) < labelled]
    if missing:
        print(f"node_stages: no timing on some scans for {', '.join(missing)}", file=sys.stderr)
    scored = min(len(times["total"]), len(times["inference"]))
    overhead = times["total"][:scored] - times["inference"][:scored]
    pace = f"published at {args.rate:g} Hz" if args.rate else "one at a time"
    print(f"fmvnet_node stage medians over {labelled} labelled of {sent} scans ({scans} real scans x "
          f"{args.repeats}, {pace}), model {Path(diagnostics.get('model', '?')).name}"
          f"{' (model_path auto)' if args.model is None else ''} on {diagnostics.get('execution provider', '?')} in "
          f"{diagnostics.get('inference precision', '?')}, input {'without' if args.no_ring else 'with'} ring field, "
          f"CPU {cpu_description()}:")
    for stage in SCAN_STAGES:
        print(f"  {stage:>10s} {np.median(times[stage]):9.2f} ms")
    print(f"  {'overhead':>10s} {np.median(overhead):9.2f} ms  (total - inference, median per scan)")
    if args.rate:
        received = int(diagnostics.get("total received", 0))
        processed = int(diagnostics.get("total processed", 0))
        print(f"node totals: sent {sent}, received {received}, processed {processed}, dropped "
              f"{diagnostics.get('total dropped', 0)} (newer scan first); processed / received "
              f"{processed / max(received, 1):.3f}; labelled clouds back {labelled}")


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.rate < 0:
        parser.error(f"--rate must be >= 0, got {args.rate}")
    with tempfile.TemporaryDirectory(prefix="fmvnet-bench-node-") as tmp:
        try:
            clouds = [cloud for _, cloud in kitti_clouds(args.kitti, args.scans, with_ring=not args.no_ring)]
            result = measure(AUTO_MODEL if args.model is None else args.model.resolve(), clouds, args.repeats, args.rate, args.threads, args.precision,
                             Path(tmp) / "fmvnet_node.log")
        except NoLabelledCloud as err:
            print(err, file=sys.stderr)
            return 1
        except FmvnetError as err:
            print(f"node_stages: {err}", file=sys.stderr)
            return 1
    report(result, args, len(clouds))
    return 0


if __name__ == "__main__":
    sys.exit(main())
