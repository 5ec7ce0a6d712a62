"""Values of command-line options that commands and benchmarks share."""

from __future__ import annotations

from ..errors import DataError


def parse_widths(text: str) -> list[int]:
    """``--widths`` text: comma-separated positive image widths, e.g. ``512,1024,2048``."""
    try:
        widths = [int(w) for w in text.split(",") if w.strip()]
    except ValueError as err:
        raise DataError(f"--widths {text!r}: expected comma-separated integers") from err
    if not widths or min(widths) < 1:
        raise DataError(f"--widths {text!r}: expected positive widths")
    return widths
