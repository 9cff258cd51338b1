"""The CPU kernels torch trains with (``f8stall.compare.kernels``): pinned to AVX2 where
the CPU has it, a user's own choice kept, and what was in force written in the run's
record."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from f8stall.compare import kernels

ROOT = Path(__file__).resolve().parents[1]


def test_pinning_sets_avx2_where_the_cpu_has_it_and_keeps_a_users_value():
    env: dict[str, str] = {}
    assert kernels.pin_cpu_kernels(env, has_avx2=True) == kernels.PINNED
    assert env == kernels.PINNED
    env = {"ATEN_CPU_CAPABILITY": "default"}
    assert kernels.pin_cpu_kernels(env, has_avx2=True) == {
        "ATEN_CPU_CAPABILITY": "default",
        "MKL_CBWR": "AVX2",
    }
    env = {}
    assert kernels.pin_cpu_kernels(env, has_avx2=False) == {}
    assert env == {}


def test_avx2_is_read_off_the_cpus_flags(tmp_path):
    with_avx2 = tmp_path / "a"
    with_avx2.write_text("processor\t: 0\nflags\t\t: fpu sse2 avx avx2 fma\n")
    without = tmp_path / "b"
    without.write_text("processor\t: 0\nflags\t\t: fpu sse2 avx avx2x\n")
    assert kernels.cpu_has_avx2(with_avx2) is True
    assert kernels.cpu_has_avx2(without) is False
    assert kernels.cpu_has_avx2(tmp_path / "missing") is False


_TRAIN = """
import hashlib, json, sys
from f8stall.compare.training import train_one
from f8stall.sb3 import load_agent
record = train_one("ppo", 0, sys.argv[1], sys.argv[2], quick=True, progress_bar=False)
state = load_agent(sys.argv[1] + "/ppo-seed0").model.policy.state_dict()
digest = hashlib.sha256(b"".join(v.numpy().tobytes() for v in state.values())).hexdigest()
print(json.dumps({"kernels": record["cpu_kernels"], "weights": digest}))
"""


def _train(tmp_path: Path, name: str, **env: str) -> dict:
    base = {k: v for k, v in os.environ.items() if k not in kernels.PINNED}
    out = subprocess.run(
        [sys.executable, "-c", _TRAIN, str(tmp_path / name), str(ROOT / "scripts" / "hyperparams")],
        env={**base, **env},
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_a_run_trains_on_the_pinned_kernels_and_records_them_and_a_users_choice_wins(tmp_path):
    pinned = _train(tmp_path, "pinned")
    chosen = _train(tmp_path, "chosen", ATEN_CPU_CAPABILITY="default", MKL_CBWR="COMPATIBLE")
    if kernels.cpu_has_avx2():
        assert pinned["kernels"] == {
            "torch_cpu_capability": "AVX2",
            "aten_cpu_capability": "avx2",
            "mkl_cbwr": "AVX2",
        }
    assert chosen["kernels"] == {
        "torch_cpu_capability": "DEFAULT",
        "aten_cpu_capability": "default",
        "mkl_cbwr": "COMPATIBLE",
    }
    # The kernels decide the weights: why they are pinned.
    assert pinned["weights"] != chosen["weights"]
