"""The ``fmvnet`` command line: one entry point, one subcommand per job.

Each subcommand lives in its own module with ``add_arguments(parser)`` and ``run(args) -> int``;
modules are imported only when their subcommand runs, so ``fmvnet replay`` never loads torch
and ``fmvnet train`` never loads rclpy.

One error path for all of them (:func:`main`): a command raises, and an expected failure
becomes one line on stderr, ``fmvnet CMD: error: WHAT``, and exit status 1:
:class:`~fmvnet_core.errors.FmvnetError` (bad data, bags, models, unwritable outputs: the
message names the file or option and the fix) and an ``OSError`` about a named file.
:class:`~fmvnet_core.errors.UsageError` exits 2, as argparse's own usage errors do. SIGINT and
SIGTERM print ``fmvnet CMD: interrupted (SIGINT)`` and exit 130 / 143, as shells expect, after
the command's clean-up removed what it had half written (:mod:`fmvnet_core.support.interrupts`).
Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys

from fmvnet_core.errors import FmvnetError, UsageError
from fmvnet_core.support.interrupts import Interrupted, signals_raise

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "stats": ("fmvnet_core.commands.stats", "K_ratio and upper-bound mIoU of SP vs SU++ (Table V)"),
    "simstats": ("fmvnet_core.commands.simstats", "per-class statistics of real labelled scans beside the simulator's"),
    "viz": ("fmvnet_core.commands.viz", "write PNG range images (SP, SU++, SU++ +KNNI) of a scan"),
    "export": ("fmvnet_core.commands.export", "export a checkpoint to a self-describing ONNX file"),
    "train": ("fmvnet_core.commands.train", "train a model from a YAML config (torchrun for many GPUs)"),
    "eval": ("fmvnet_core.commands.eval", "per-class IoU of a checkpoint, ONNX model or labelled bag"),
    "pseudolabel": ("fmvnet_core.commands.pseudolabel", "label unlabelled scans with a teacher model (distillation)"),
    "kitti2bag": ("fmvnet_core.commands.kitti2bag", "write a KITTI sequence as a rosbag2 (MCAP) bag with rings"),
    "replay": ("fmvnet_ros.commands.replay", "run a bag through the pipeline, offline or live through the node"),
    "bench": ("fmvnet_ros.commands.bench", "per-stage latency over real scans or a bag"),
    "demo": ("fmvnet_ros.commands.demo", "simulate a sequence, replay it live through the node, report"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fmvnet", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, (_module, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def os_error_message(err: OSError) -> str:
    """One line for an ``OSError`` about a file: the file, the system's reason, what to check."""
    return f"{err.filename}: {err.strerror or err}; check the path and its permissions"


def run_command(name: str, argv: list[str]) -> int:
    """Parse ``argv`` for the subcommand ``name`` and run it (its own exit status), turning its
    expected failures and SIGINT / SIGTERM into one line on stderr and an exit status."""
    with signals_raise():
        try:
            module = importlib.import_module(COMMANDS[name][0])
            parser = argparse.ArgumentParser(prog=f"fmvnet {name}", description=COMMANDS[name][1])
            module.add_arguments(parser)
            return int(module.run(parser.parse_args(argv)) or 0)
        except KeyboardInterrupt as err:
            # Interrupted, or a plain one: Ctrl-C outside the main thread, where no handler is set
            interrupted = err if isinstance(err, Interrupted) else Interrupted(signal.SIGINT)
            print(f"fmvnet {name}: interrupted ({interrupted.signal_name})", file=sys.stderr)
            return interrupted.exit_status
        except FmvnetError as err:
            _error(name, str(err))
            return 2 if isinstance(err, UsageError) else 1
        except OSError as err:
            if err.filename is None:  # not about a file: unexpected, keep the traceback
                raise
            _error(name, os_error_message(err))
            return 1


def _error(name: str, message: str) -> None:
    # One line, whatever the message quotes (a parser's multi-line complaint, a path list).
    print(f"fmvnet {name}: error: " + " ".join(line.strip() for line in message.splitlines()), file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in COMMANDS:
        return run_command(argv[0], argv[1:])
    build_parser().parse_args(argv)  # prints usage / the unknown-command error
    return 2


if __name__ == "__main__":
    sys.exit(main())
