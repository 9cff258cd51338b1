"""Fixtures the test files share."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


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
