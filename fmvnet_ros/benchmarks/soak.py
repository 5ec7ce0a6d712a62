"""Soak benchmark of the running ``fmvnet_node``: real scans at a sensor's rate for minutes.

    python -m fmvnet_ros.benchmarks.soak --minutes N [--rate HZ] [--reliable] [--kitti SEQUENCE_DIR]
        [--model MODEL.onnx] [--domain-id ID]

Starts the installed ``fmvnet_node`` in its own process on its own ROS domain
(:func:`fmvnet_ros.live.live_node`: the node's parameter file; labelled output reliable) with
the node's default input QoS, best effort, and publishes best effort as a LiDAR driver does
(``--reliable``: both reliable, so that no scan is lost between the processes). The scans are
real SemanticKITTI scans in the ``fmvnet kitti2bag`` layout, repeated; their header stamps
advance by the sensor's scan period per scan sent, as a sensor's do, so the node's stamp-gap
estimate of scans lost in transit holds at any ``--rate``. Meanwhile it records the labelled
clouds, the node's ``/diagnostics`` and the node's resident memory (``VmRSS``) every
:data:`RSS_PERIOD_S`, and prints:

- sent, and the node's counters (received, processed, dropped, lost in transit, and the stamp
  jumps beside them, 0 here) with whether received + lost add up to sent, and processed +
  dropped + rejected + idle to received;
- the latency (labelled cloud back minus scan published, on this process's clock) per minute;
- the RSS slope after warm-up (the first minute, or the first half of shorter runs), by least
  squares, in MiB/min.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fmvnet_core.config import dataset_config
from fmvnet_core.data.bag_scans import kitti_clouds
from fmvnet_core.errors import FmvnetError
from fmvnet_core.runtime import health
from fmvnet_core.runtime.offline import resolve_model
from fmvnet_core.runtime.pacing import PacedSender, at_rate
from fmvnet_core.runtime.topics import INPUT_TOPIC
from fmvnet_core.support.timing import cpu_description
from fmvnet_ros.live import NodeProcessError, Recorder, live_node, record_diagnostics
from fmvnet_ros.messages import array_message

#: Seconds between two samples of the node's resident memory (a tenth of shorter runs, so that
#: they too have samples to fit after warm-up).
RSS_PERIOD_S = 2.0
#: Memory growth before this many seconds (or half the run, if shorter) is warm-up, not a leak.
WARM_UP_S = 60.0
#: The node's /diagnostics period during a soak.
DIAGNOSTICS_PERIOD_S = 1.0
#: After the last scan, at most how long to wait for the node's final totals and labelled clouds.
DRAIN_S = 10.0
DEFAULT_SEQUENCE = Path("..") / "shared" / "data" / "semantickitti" / "sequences" / "00"


@dataclass
class SoakResult:
    """What one soak measured: scans sent, the node's totals, latencies and memory samples."""

    rate_hz: float
    seconds: float
    reliable: bool
    sent: int = 0
    labelled: int = 0
    totals: dict[str, int] = field(default_factory=dict)  # health.COUNTERS -> the node's total
    latency: list[tuple[float, float]] = field(default_factory=list)  # (s since start published, ms)
    rss: list[tuple[float, float]] = field(default_factory=list)  # (s since start, MiB)
    labelled_span: tuple[int, int] | None = None  # indices of the first and last scans labelled back
    provider: str = "?"


def vm_rss_mib(pid: int) -> float | None:
    """Resident memory of process ``pid`` (MiB), from /proc/PID/status; None once it has gone."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    for line in status.splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return None


def rss_slope(samples: list[tuple[float, float]], after_s: float) -> tuple[float, int] | None:
    """(least-squares slope in MiB/min, samples used) of the (seconds, MiB) samples after
    ``after_s``; None with fewer than 3."""
    late = np.array([sample for sample in samples if sample[0] >= after_s], dtype=np.float64)
    if len(late) < 3:
        return None
    slope_per_s = np.polyfit(late[:, 0], late[:, 1], 1)[0]
    return float(slope_per_s * 60.0), len(late)


def minute_medians(latency: list[tuple[float, float]]) -> list[tuple[int, float, int]]:
    """(minute from 1, median ms, scans) of (seconds, ms) latencies, by the minute published."""
    by_minute: dict[int, list[float]] = {}
    for seconds, ms in latency:
        by_minute.setdefault(int(seconds // 60), []).append(ms)
    return [(minute + 1, float(np.median(values)), len(values)) for minute, values in sorted(by_minute.items())]


def report(result: SoakResult) -> str:
    """The printed summary of a soak."""
    totals = result.totals
    received, lost = totals[health.RECEIVED], totals[health.LOST]
    handled = sum(totals[key] for key in health.HANDLED)
    qos = "reliable" if result.reliable else "best effort (the node's default input QoS, as a driver publishes)"
    lines = [
        f"soak: {result.sent} real SemanticKITTI scans sent at {result.rate_hz:g} Hz for {result.seconds / 60:.2f} min, "
        f"input QoS {qos}; node on {result.provider}; CPU {cpu_description()}",
        f"node totals: received {received}, processed {totals[health.PROCESSED]}, dropped {totals[health.DROPPED]} "
        f"(newer scan arrived first), lost in transit {lost} (DDS reported {totals[health.LOST_REPORTED]}, stamp gaps "
        f"{totals[health.LOST_FROM_STAMPS]}), rejected {totals[health.REJECTED]}, idle {totals[health.IDLE]}; "
        f"stamp jumps {totals[health.STAMP_JUMP]} (counted beside, not as losses)",
    ]
    unaccounted = result.sent - received - lost
    # Stamp gaps show every scan lost between the first and the last one received, and those
    # lie within the first and last labelled back: only scans outside can go uncounted.
    first, last = result.labelled_span or (result.sent, -1)
    edges = first + result.sent - 1 - last if result.labelled_span else result.sent
    counted = f"  received + lost in transit = {received + lost}"
    if unaccounted == 0:
        lines.append(f"{counted} = sent: adds up")
    elif 0 < unaccounted <= edges:
        lines.append(
            f"{counted} of {result.sent} sent: adds up but for {unaccounted} lost at the edges, among the {edges} "
            f"scans sent before the first (scan {first}) or after the last (scan {last}) labelled cloud back, where "
            "no stamp gap can show a loss and DDS reported none"
        )
    else:
        problem = (f"{-unaccounted} more than sent" if unaccounted < 0
                   else f"{unaccounted} unaccounted, more than the {edges} scans at the edges")
        lines.append(f"{counted} of {result.sent} sent: does NOT add up ({problem})")
    lines.append(
        f"  processed + dropped + rejected + idle = {handled} of {received} received: "
        + ("adds up" if handled == received else f"{received - handled} still in the node at the last report")
    )
    lines.append(f"labelled clouds back: {result.labelled}")
    medians = minute_medians(result.latency)
    lines.append("latency, scan published -> labelled cloud back, median per minute: " + (
        ", ".join(f"min {minute}: {median:.1f} ms ({count} scans)" for minute, median, count in medians)
        if medians else "none came back"))
    warm_up = min(WARM_UP_S, result.seconds / 2)
    slope = rss_slope(result.rss, warm_up)
    rss = [mib for _, mib in result.rss]
    memory = f"node RSS {rss[0]:.1f} MiB at start, {max(rss):.1f} peak, {rss[-1]:.1f} at end" if rss else "node RSS: no sample"
    lines.append(memory + "; slope after the first " + (
        f"{warm_up:g} s: {slope[0]:+.3f} MiB/min (least squares over {slope[1]} samples)" if slope
        else f"{warm_up:g} s: too few samples"))
    if rss:
        # Whether growth levels off shows in the RSS at each minute's end, which one slope hides.
        by_minute = {int(seconds // 60): mib for seconds, mib in result.rss}
        lines.append("node RSS at the end of each minute: " + ", ".join(
            f"min {minute + 1}: {mib:.1f} MiB" for minute, mib in sorted(by_minute.items())))
    return "\n".join(lines)


def soak(sequence_dir: Path, model: Path, minutes: float, rate_hz: float, reliable: bool, domain: int,
         log_dir: Path) -> SoakResult:
    """Run the node under a soak of ``minutes`` at ``rate_hz`` (see the module doc)."""
    clouds = [cloud for _, cloud in kitti_clouds(sequence_dir, None)]
    period_ns = int(round(dataset_config("semantickitti").sensor.scan_period_s * 1e9))
    overrides: dict[str, object] = {"diagnostics.period_s": DIAGNOSTICS_PERIOD_S}
    if not reliable:
        overrides["qos.input.reliability"] = "best_effort"
    result = SoakResult(rate_hz=rate_hz, seconds=minutes * 60.0, reliable=reliable)
    diagnostics: dict[str, str] = {}
    node_log = log_dir / "fmvnet_node.log"
    with live_node(model, None, overrides, domain, node_log, "fmvnet_soak", keep_outputs=False) as (recorder, process):
        record_diagnostics(recorder, diagnostics)
        sender = PacedSender(_matched_publisher(recorder, reliable).publish, at_rate(rate_hz))
        done = threading.Event()
        sampler = threading.Thread(target=_sample_rss, args=(process.pid, sender.start, result, done), daemon=True)
        sampler.start()
        first_stamp = time.time_ns()

        def scan(index: int) -> tuple[int, Any]:
            if process.poll() is not None:
                raise NodeProcessError(f"fmvnet_node exited with code {process.returncode} during the soak "
                                       f"(log: {node_log})")
            stamp = first_stamp + index * period_ns
            return stamp, array_message(clouds[index % len(clouds)], stamp, "velodyne")

        sender.send_all(max(1, round(result.seconds * rate_hz)), scan)
        result.sent = sender.sent
        result.totals = _settled_totals(recorder, diagnostics)
        done.set()
        sampler.join()
        with recorder.lock:
            outputs = {stamp: received for stamp, (received, _) in recorder.outputs.items()}
            result.provider = diagnostics.get("execution provider", "?")
    _record_outputs(result, outputs, sender, first_stamp, period_ns)
    return result


def _matched_publisher(recorder: Recorder, reliable: bool) -> Any:
    """The recorder's reliable publisher, or a best-effort one as a driver's; once the node's input matched it."""
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import PointCloud2

    publisher = recorder.publisher if reliable else recorder.node.create_publisher(
        PointCloud2, INPUT_TOPIC, qos_profile_sensor_data)
    matched_by = time.monotonic() + DRAIN_S
    while publisher.get_subscription_count() == 0:
        if time.monotonic() > matched_by:
            raise NodeProcessError(f"the node's input did not match the soak's publisher within {DRAIN_S:g} s")
        time.sleep(0.05)
    return publisher


def _sample_rss(pid: int, start: float, result: SoakResult, done: threading.Event) -> None:
    """Append process ``pid``'s resident memory to ``result.rss`` every :data:`RSS_PERIOD_S` until ``done``."""
    while not done.is_set():
        rss = vm_rss_mib(pid)
        if rss is not None:
            result.rss.append((time.perf_counter() - start, rss))
        done.wait(min(RSS_PERIOD_S, result.seconds / 10))


def _record_outputs(result: SoakResult, outputs: dict[int, float], sender: PacedSender, first_stamp: int,
                    period_ns: int) -> None:
    """Into ``result``: the labelled clouds back (``outputs``: stamp -> receive time), the first
    and last scans among them, and each one's latency by when it was published."""
    published_at, start = sender.published_at, sender.start
    result.labelled = len(outputs)
    indices = sorted((stamp - first_stamp) // period_ns for stamp in outputs if stamp in published_at)
    result.labelled_span = (indices[0], indices[-1]) if indices else None
    result.latency = [(published_at[stamp] - start, (received - published_at[stamp]) * 1e3)
                      for stamp, received in sorted(outputs.items()) if stamp in published_at]


def _settled_totals(recorder: Recorder, diagnostics: dict[str, str]) -> dict[str, int]:
    """The node's totals once two reports a period apart agree and every scan received has its
    fate counted, and the labelled clouds of the processed ones are back (or after DRAIN_S)."""
    deadline = time.perf_counter() + DRAIN_S
    previous: dict[str, int] = {}
    while True:
        time.sleep(DIAGNOSTICS_PERIOD_S)
        with recorder.lock:
            totals = {key: int(diagnostics.get(health.total_key(key), 0)) for key in health.COUNTERS}
            back = len(recorder.outputs)
        handled = sum(totals[key] for key in health.HANDLED)
        if (totals == previous and handled == totals[health.RECEIVED] and back >= totals[health.PROCESSED]) or (
            time.perf_counter() > deadline
        ):
            return totals
        previous = totals


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, required=True, help="how long to publish")
    parser.add_argument("--rate", type=float, default=10.0, help="scans per second (default 10, the HDL-64E's)")
    parser.add_argument("--reliable", action="store_true", help="reliable input QoS both ways instead of best effort")
    parser.add_argument("--kitti", type=Path, default=DEFAULT_SEQUENCE, metavar="SEQUENCE_DIR",
                        help=f"SemanticKITTI sequence whose scans are published (default {DEFAULT_SEQUENCE})")
    parser.add_argument("--model", default=None, help="the node's model (default: the shipped one)")
    parser.add_argument("--domain-id", type=int, default=100 + os.getpid() % 100,
                        help="ROS domain of the node and this process (default: one of 100..199 by process id)")
    args = parser.parse_args(argv)
    if args.minutes <= 0:
        parser.error(f"--minutes must be > 0, got {args.minutes}")
    if args.rate <= 0:
        parser.error(f"--rate must be > 0, got {args.rate}")
    try:
        model = resolve_model(args.model)
        with tempfile.TemporaryDirectory(prefix="fmvnet-soak-") as tmp:
            result = soak(args.kitti, model, args.minutes, args.rate, args.reliable, args.domain_id, Path(tmp))
    except FmvnetError as err:
        print(f"soak: {err}", file=sys.stderr)
        return 1
    print(report(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
