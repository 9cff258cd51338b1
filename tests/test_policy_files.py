"""The files of an ``ac-train`` run from Python: an unfinished policy (a checkpoint) is
refused unless asked for, and the scripts' writes are whole or not at all, a full disk
included."""

from __future__ import annotations

import errno
import json
import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

import f8stall
from f8stall._atomic import (
    STALE_AFTER_S,
    write_atomically,
    write_json_atomically,
    write_text_atomically,
)


@pytest.fixture(scope="module")
def run_dir(ac_tiny_policy) -> Path:
    return ac_tiny_policy.parent


@pytest.mark.slow
def test_a_finished_run_leaves_the_policy_and_its_lock_only(run_dir):
    assert sorted(p.name for p in run_dir.iterdir()) == ["policy.json", "policy.json.lock"]
    assert json.loads((run_dir / "policy.json").read_text())["training"]["complete"]


def unfinished(run_dir: Path, tmp_path: Path) -> Path:
    """The policy as a run that stopped before the end leaves it in its checkpoint."""
    data = json.loads((run_dir / "policy.json").read_text())
    data["training"]["complete"] = False
    path = tmp_path / "policy.json.ckpt"
    path.write_text(json.dumps(data))
    return path


@pytest.mark.slow
def test_an_unfinished_policy_is_refused_unless_allowed(run_dir, tmp_path):
    ckpt = unfinished(run_dir, tmp_path)
    with pytest.raises(ValueError, match=r"policy\.json\.ckpt: training is not complete"):
        f8stall.load_policy(ckpt)
    with pytest.raises(ValueError, match="not complete"):
        f8stall.AdaptiveCriticPolicy(ckpt)
    allowed = f8stall.load_policy(ckpt, allow_incomplete=True)
    finished = f8stall.load_policy(run_dir / "policy.json")
    obs = np.array([0.5, -0.1, -0.3], dtype=np.float32)
    assert allowed.predict(obs)[0] == pytest.approx(finished.predict(obs)[0], abs=0.0)
    # Allowing changes nothing for a finished file.
    again = f8stall.load_policy(run_dir / "policy.json", allow_incomplete=True)
    assert again.predict(obs)[0] == finished.predict(obs)[0]


def names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_writes_replace_the_file_whole(tmp_path):
    target = tmp_path / "deep" / "table.md"
    write_text_atomically(target, "old\n")
    write_text_atomically(target, "new\n")
    assert target.read_text() == "new\n"
    assert names(target.parent) == ["table.md"]
    assert (target.stat().st_mode & 0o777) == 0o644
    with pytest.raises(ValueError):
        write_json_atomically(target, {"x": float("nan")})
    assert target.read_text() == "new\n"


def test_a_write_that_fails_half_way_leaves_the_old_file(tmp_path):
    target = tmp_path / "report.json"
    write_text_atomically(target, "old\n")

    def half_then_full(tmp: Path) -> None:
        tmp.write_text("half of the n")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    with pytest.raises(OSError) as excinfo:
        write_atomically(target, half_then_full)
    assert excinfo.value.errno == errno.ENOSPC
    assert target.read_text() == "old\n"
    assert names(tmp_path) == ["report.json"]


def mount_tmpfs(folder: Path, size: str) -> bool:
    try:
        done = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)],
            capture_output=True,
        )
    except OSError:
        return False
    return done.returncode == 0


def fill(path: Path) -> None:
    """Writes until the filesystem is full, and checks that it is."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o644)
    try:
        while True:
            os.write(fd, b"\0" * 4096)
    except OSError as e:
        assert e.errno == errno.ENOSPC
    finally:
        os.close(fd)


def test_a_full_disk_leaves_the_old_file_whole(tmp_path):
    disk = tmp_path / "disk"
    disk.mkdir()
    if not mount_tmpfs(disk, "64k"):
        # Not root: a write that fails as a full disk does (the test above's case, on a
        # bigger file).
        target = disk / "table.csv"
        write_text_atomically(target, "old\n")

        def full(tmp: Path) -> None:
            with open(tmp, "w") as f:
                f.write("x" * 10_000)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        with pytest.raises(OSError, match="No space left"):
            write_atomically(target, full)
        assert target.read_text() == "old\n"
        assert names(disk) == ["table.csv"]
        return
    try:
        target = disk / "table.csv"
        write_text_atomically(target, "old\n")
        fill(disk / "filler")
        with pytest.raises(OSError) as excinfo:
            write_text_atomically(target, "new " * 10_000)
        assert excinfo.value.errno == errno.ENOSPC
        assert target.read_text() == "old\n"
        assert names(disk) == ["filler", "table.csv"]
        (disk / "filler").unlink()
        write_text_atomically(target, "new\n")
        assert target.read_text() == "new\n"
    finally:
        subprocess.run(["umount", str(disk)], check=True)


def test_a_target_that_is_not_a_regular_file_is_refused_by_name(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("precious")
    link = tmp_path / "figure.png"
    link.symlink_to(victim)
    with pytest.raises(FileExistsError, match="figure.png exists and is a symbolic link"):
        write_text_atomically(link, "ours")
    assert link.is_symlink() and victim.read_text() == "precious"
    with pytest.raises(FileExistsError, match="/dev/full exists and is a device"):
        write_text_atomically("/dev/full", "ours")
    with pytest.raises(FileExistsError, match="is a folder"):
        write_text_atomically(tmp_path, "ours")


def test_a_planted_symlink_at_the_old_temporary_name_is_not_followed(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("precious")
    for pid in (os.getpid(), os.getppid()):
        (tmp_path / f".table.csv.tmp-{pid}").symlink_to(victim)
    write_text_atomically(tmp_path / "table.csv", "ours")
    assert victim.read_text() == "precious"
    assert (tmp_path / "table.csv").read_text() == "ours"


def test_long_names_and_stale_temporaries(tmp_path):
    for n in (200, 245, 250, 255):
        write_text_atomically(tmp_path / ("n" * n), "x")
    assert len(names(tmp_path)) == 4
    stale = tmp_path / ".report.json.ab3_y9z1.tmp"
    fresh = tmp_path / ".report.json.Zq81xA.tmp"
    other = tmp_path / ".notes.tmp"
    for p in (stale, fresh, other):
        p.write_text("half")
    old = time.time() - 2 * STALE_AFTER_S
    os.utime(stale, (old, old))
    os.utime(other, (old, old))
    write_text_atomically(tmp_path / "report.json", "{}\n")
    assert not stale.exists()
    assert fresh.exists() and other.exists(), "a writer may be mid-write; not ours"
