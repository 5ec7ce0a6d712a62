"""The errors fmvnet raises: one base, :class:`FmvnetError`, so that a command catches one class.

Each error also derives from the stdlib class that says what went wrong, so ``except
ValueError`` still catches bad values:

* :class:`DataError` (``ValueError``): an input file, array, bag or typed-in value is malformed;
  the message names it and says how. Bad *data* is a ``DataError``.
* :class:`OutputError` (``OSError``): an output file or folder cannot be written where it was
  asked for (under a regular file, in ``/proc``, in a folder the user may not write); the
  message names the path and says to choose another.
* :class:`UsageError` (``ValueError``): options of a command that do not go together; a
  command exits with status 2 for it, as for argparse's own usage errors.
* A plain ``ValueError`` (not an :class:`FmvnetError`) is *caller misuse*: a function called
  with arguments its caller should not have passed (a window of 4, ``k`` out of range). A
  command turns what a user typed into a :class:`DataError` before it can get that far.
* :class:`ConfigError` (``ValueError``): a setting (a configuration file's key, a node
  parameter, a model's pipeline metadata) is missing or says something impossible; the message
  names it as ``section.key``, and ``source`` the file it came from where that is known.
  Two kinds of it: ``training.train_config.TrainingConfigError`` (a key of the training config
  being run, found by the run) and ``fmvnet_core.runtime.parameters.ParameterValueError`` (a node
  parameter).
* The rest, each where it is raised: ``fmvnet_core.data.bags.BagError`` (``ValueError``: a bag),
  ``fmvnet_core.scan.pointcloud.CloudError`` (``ValueError``: a PointCloud2 layout),
  ``fmvnet_core.scan.ring_source.RingRejected`` (a ``DataError``: a cloud's rings),
  ``fmvnet_core.inference.metadata.ModelError`` (``RuntimeError``: a model file),
  ``fmvnet_core.inference.export.ExportError`` (``RuntimeError``: an export), and in ``fmvnet_ros``
  ``cdr.CdrError``, ``scan_input.ScanRejected``, ``labeller.StartupError`` and ``live.NodeProcessError``
  (``RuntimeError``).

Not an error of this hierarchy: :class:`fmvnet_core.support.interrupts.Interrupted`, a
``KeyboardInterrupt`` that SIGINT and SIGTERM raise in a command, so that ``except FmvnetError``
never swallows a signal.
"""

from __future__ import annotations


class FmvnetError(Exception):
    """Base of every error that fmvnet raises on purpose."""


class DataError(FmvnetError, ValueError):
    """An input file or array is malformed; the message names it and says how."""


class OutputError(FmvnetError, OSError):
    """An output path cannot be written; the message names it and says to choose another."""


class UsageError(FmvnetError, ValueError):
    """A command's options do not go together; the message names them (exit status 2)."""


class ConfigError(FmvnetError, ValueError):
    """A setting is missing or says something impossible; the message names it (``section.key``).

    ``source`` is the file the setting came from, when known: it leads the text (``FILE: ...``),
    and whoever reads a file adds it with :meth:`located`, so that no caller has to recognise
    an error by its wording to say where it came from.
    """

    def __init__(self, message: str, source: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.source = source

    def __str__(self) -> str:
        return self.message if self.source is None else f"{self.source}: {self.message}"

    def __reduce__(self) -> tuple[type[ConfigError], tuple[str, str | None]]:
        return type(self), (self.message, self.source)

    def located(self, source: object) -> ConfigError:
        """This error with ``source`` (a path) as its file, unless it names a file already."""
        if self.source is not None:
            return self
        return type(self)(self.message, str(source))


def odd_window_problem(window: int, minimum: int) -> str | None:
    """What a neighbourhood window must be (``"a positive odd number"``, ``"an odd number >= 3"``)
    when ``window`` is not an odd number >= ``minimum``; None when it is."""
    if window >= minimum and window % 2 == 1:
        return None
    return "a positive odd number" if minimum <= 1 else f"an odd number >= {minimum}"


def check_odd_window(who: str, window: int, minimum: int = 1) -> None:
    """Raise ``ValueError`` (caller misuse) when ``window`` is not an odd number >= ``minimum``."""
    problem = odd_window_problem(window, minimum)
    if problem is not None:
        raise ValueError(f"{who}: window must be {problem}, got {window}")
