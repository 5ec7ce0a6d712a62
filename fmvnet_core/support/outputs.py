"""Output files and folders of the commands: each file appears whole or not at all, and a path
that cannot be written is an :class:`~fmvnet_core.errors.OutputError` naming it and the fix.

A file is written as ``.<name>.partial`` beside its final path and renamed over it
(:func:`write_bytes`), so a reader never sees half a PNG or half a JSON file, whatever stops
the writer; bags do the same with folders (:func:`fmvnet_core.data.bags.open_bag_writer`).
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

from ..errors import OutputError
from .interrupts import uninterrupted

_REMEDY = {
    # mkdir makes missing parents, so "no such file" means the place takes no new entries.
    errno.ENOENT: "nothing new can be made there (as in /proc)",
    errno.ENOTDIR: "a part of the path is a file, not a folder",
    errno.EEXIST: "a file of that name is in the way",
    errno.EACCES: "no permission to write there",
    errno.EPERM: "no permission to write there",
    errno.EROFS: "the file system is read-only",
    errno.ENOSPC: "the disk is full",
}


def output_error(path: str | Path, err: OSError, what: str) -> OutputError:
    """An :class:`OutputError` for ``err`` raised while writing ``what`` at ``path``: one line
    naming the path, the system's reason (and the path it concerns) and the fix."""
    path = Path(path)
    # The staged name beside the path (.NAME.partial, OUT.partial/) says nothing new; a parent
    # folder that could not be made does.
    where = f" ({err.filename})" if err.filename and Path(os.fsdecode(err.filename)).parent != path.parent else ""
    reason = err.strerror or str(err)
    hint = _REMEDY.get(err.errno or 0)
    return OutputError(
        f"cannot write {what} {path}: {reason}{where}{'; ' + hint if hint else ''}; "
        "choose a path in a folder you can write"
    )


def make_folder(path: str | Path, what: str = "output folder") -> Path:
    """Create the folder ``path`` (and its parents) unless it exists; an :class:`OutputError` when
    it cannot be."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise output_error(path, err, what) from err
    return path


def write_bytes(path: str | Path, data: bytes, what: str = "file") -> Path:
    """Write ``data`` to ``path`` through ``.<name>.partial`` and a rename (signals held meanwhile:
    :func:`~fmvnet_core.support.interrupts.uninterrupted`); returns the path."""
    path = Path(path)
    staged = path.with_name(f".{path.name}.partial")
    try:
        with uninterrupted():
            try:
                staged.write_bytes(data)
                os.replace(staged, path)
            finally:
                if staged.exists():  # False, not an error, when the folder is not there
                    staged.unlink()
    except OSError as err:
        raise output_error(path, err, what) from err
    return path


def write_text(path: str | Path, text: str, what: str = "file") -> Path:
    """:func:`write_bytes` of ``text`` in UTF-8."""
    return write_bytes(path, text.encode(), what)
