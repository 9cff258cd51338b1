"""Whole-or-nothing file writes, for the scripts' outputs as for ``ac-train``'s: a
temporary file beside the target, flushed to the disk, renamed over the target, and the
folder flushed, so that readers (and a machine that loses power) see the old file or
the new one, never part of one; on any error (a full disk) the temporary file is
removed and the target is as it was."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any


def _fsync(path: Path | str, flags: int = os.O_RDONLY) -> None:
    fd = os.open(path, flags)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_atomically(path: Path | str, write: Callable[[Path], None]) -> None:
    """``write(tmp)`` into a temporary file beside ``path``, then renamed over ``path``
    (folders on the way are made first). ``write`` may reopen ``tmp`` as it likes
    (``savefig``, ``model.save``): the bytes are flushed to the disk after it returns."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        _fsync(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if os.name == "posix":
        # The rename itself made durable; the file is whole either way, so a folder
        # that cannot be synced (some filesystems refuse) is not an error.
        try:
            _fsync(path.parent)
        except OSError:
            pass


def write_text_atomically(path: Path | str, text: str) -> None:
    write_atomically(path, lambda tmp: tmp.write_text(text))


def write_json_atomically(path: Path | str, payload: Any) -> None:
    """JSON (no NaN or infinity: ``ValueError`` before anything is written)."""
    text = json.dumps(payload, indent=1, allow_nan=False) + "\n"
    write_text_atomically(path, text)
