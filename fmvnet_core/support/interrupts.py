"""SIGINT and SIGTERM as an exception in the ``fmvnet`` commands, and the few steps they must not cut.

A command runs inside :func:`signals_raise`: the first SIGINT or SIGTERM raises
:class:`Interrupted` (a ``KeyboardInterrupt``, so every ``finally`` and every ``except
BaseException`` clean-up runs, as for Ctrl-C) and later ones are ignored, so that the clean-up
the first one started is not cut short in turn. Python's default SIGTERM would end the process
without running any of it, leaving ``OUT.partial/`` folders behind.

Code that removes or moves a half-written output runs inside :func:`uninterrupted`: a signal
that arrives there is held until the block is done, so an output is either complete or gone.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

SIGNALS = (signal.SIGINT, signal.SIGTERM)

# Signals held while an uninterrupted() block runs (main thread only: Python runs handlers there).
_held: list[int] = []
_depth = 0


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived; ``exit_status`` is what a shell expects (128 + signal number)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def signal_name(self) -> str:
        return signal.Signals(self.signum).name

    @property
    def exit_status(self) -> int:
        return 128 + self.signum


def _raise_interrupted(signum: int, _frame: FrameType | None) -> None:
    if _depth:
        _held.append(signum)
        return
    for other in SIGNALS:
        signal.signal(other, signal.SIG_IGN)
    raise Interrupted(signum)


@contextmanager
def signals_raise() -> Iterator[None]:
    """SIGINT / SIGTERM raise :class:`Interrupted` inside the block; the previous handlers come
    back after it. Outside the main thread (where Python cannot set handlers) it does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signum: signal.getsignal(signum) for signum in SIGNALS}
    for signum in SIGNALS:
        signal.signal(signum, _raise_interrupted)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        _held.clear()


@contextmanager
def uninterrupted() -> Iterator[None]:
    """Hold SIGINT / SIGTERM until the block is done, then raise :class:`Interrupted` for the
    first one that arrived (if the block raised, that error becomes its ``__context__``)."""
    global _depth
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
        if _depth == 0 and _held:
            signum = _held[0]
            _held.clear()
            _raise_interrupted(signum, None)
