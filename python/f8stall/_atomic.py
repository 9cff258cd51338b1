"""Whole-or-nothing file writes, for the scripts' outputs as for ``ac-train``'s (its
``store`` module follows the same rules): a temporary file created exclusively under a
random name beside the target (``tempfile.mkstemp``: a file or symlink planted at the
name is never opened), written, flushed to the disk, renamed over the target, and the
folder flushed. Readers (and a machine that loses power) see the old file or the new
one, never part of one; on any error (a full disk) the temporary file is removed and the
target is as it was. A target that exists and is not a regular file (a symlink, a
device, a folder) is an error naming it, not something to replace. Temporary files of
killed writers (``.<name>.<random>.tmp``, untouched for 15 minutes) are removed on the
next write to their folder."""

from __future__ import annotations

import json
import os
import re
import stat
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

# The longest file name most filesystems take (NAME_MAX), bytes.
MAX_NAME_BYTES = 255
# A temporary file of ours untouched this long belongs to a writer that was killed.
STALE_AFTER_S = 15 * 60
# mkstemp's random part is 8 characters, ac-train's 6.
_OURS = re.compile(r"^\..+\.[A-Za-z0-9_]{6,8}\.tmp$")


def _fsync(path: Path | str) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _temp_prefix(name: str) -> str:
    """``.<name>.``, the name cut so that the whole temporary name fits NAME_MAX."""
    room = MAX_NAME_BYTES - 2 - 8 - len(".tmp")
    cut = name.encode()[:room].decode(errors="ignore")
    return f".{cut}."


def _check_target(path: Path) -> None:
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return
    if stat.S_ISREG(mode):
        return
    kind = (
        "a symbolic link"
        if stat.S_ISLNK(mode)
        else "a folder"
        if stat.S_ISDIR(mode)
        else "a device, socket or pipe"
    )
    raise FileExistsError(f"{path} exists and is {kind}, not a regular file: not replaced")


def remove_stale_temporaries(folder: Path | str, min_age_s: float = STALE_AFTER_S) -> int:
    """Removes our temporary files in ``folder`` untouched for ``min_age_s`` or longer."""
    now = time.time()
    removed = 0
    for entry in os.scandir(folder):
        if not _OURS.match(entry.name) or not entry.is_file(follow_symlinks=False):
            continue
        try:
            if now - entry.stat(follow_symlinks=False).st_mtime >= min_age_s:
                os.unlink(entry.path)
                removed += 1
        except FileNotFoundError:
            pass  # its writer finished it meanwhile
    return removed


def write_atomically(path: Path | str, write: Callable[[Path], None]) -> None:
    """``write(tmp)`` into a temporary file beside ``path``, then renamed over ``path``
    (folders on the way are made first). ``write`` may reopen ``tmp`` as it likes
    (``savefig``, ``model.save``): the bytes are flushed to the disk after it returns."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _check_target(path)
    try:
        remove_stale_temporaries(path.parent)
    except OSError:
        pass  # a leftover that cannot be removed does not stop this write
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=_temp_prefix(path.name), suffix=".tmp")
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
