"""Fixtures the test files share."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session", autouse=True)
def sb3_logs_in_the_test_folder(tmp_path_factory):
    """SB3 makes a tempdir/SB3-<date> folder for each model trained without a logger of
    its own (the tests' tiny models, the zoo's runs, which inherit the variable): keep
    them in pytest's folder, not the machine's temp dir."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SB3_LOGDIR", str(tmp_path_factory.mktemp("sb3-logs")))
        yield


@pytest.fixture(scope="session")
def ac_tiny_policy(tmp_path_factory) -> Path:
    """A real (two-cycle) ac-train run: the file format, not the training, is on test.
    Its folder holds what the run left (the policy and its lock). It builds and runs
    ac-train with cargo, so the tests that take it are marked slow."""
    out = tmp_path_factory.mktemp("ac") / "policy.json"
    subprocess.run(
        ["cargo", "run", "--release", "-q", "-p", "ac-train", "--", "train"]
        + ["--config", str(ROOT / "tests/data/ac-tiny.toml"), "--out", str(out)],
        cwd=ROOT,
        check=True,
        capture_output=True,
    )
    return out
