"""The SB3 runs through Ray (a local Ray started by the runner, two tiny runs), and the
same runs on the local process pool: same seed, same result, whichever way it ran."""

from __future__ import annotations

import json
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import train_sb3  # noqa: E402

from f8stall.compare.kernels import cpu_has_avx2  # noqa: E402

pytestmark = pytest.mark.slow  # a local Ray cluster and two SB3 trainings


def _policy(agent_dir: Path) -> dict:
    import io

    import torch

    with zipfile.ZipFile(agent_dir / "model.zip") as z:
        return torch.load(io.BytesIO(z.read("policy.pth")), map_location="cpu")


def _run(jobs, out, **kwargs):
    return train_sb3.run_all(
        jobs,
        out_dir=str(out),
        hyperparams_dir=str(train_sb3.HYPERPARAMS_DIR),
        quick=True,
        workers=2,
        progress_bar=False,
        **kwargs,
    )


def test_two_tiny_runs_on_local_ray_then_the_pool_agree(tmp_path):
    ray_out, pool_out = tmp_path / "ray", tmp_path / "pool"
    records = _run([("ppo", 0), ("td3", 0)], ray_out, ray_address="local")
    assert sorted((r["algo"], r["seed"]) for r in records) == [("ppo", 0), ("td3", 0)]
    for r in records:
        agent = ray_out / f"{r['algo']}-seed0"
        manifest = json.loads((agent / "agent.json").read_text())
        assert {k: manifest[k] for k in r} == json.loads(json.dumps(r))
        assert r["env_steps"] >= r["budget_steps"] > 0

    pool = _run([("ppo", 0)], pool_out)
    assert pool[0]["env_steps"] == records[0]["env_steps"]
    # Ray's workers and the pool's trained on the same, pinned kernels.
    assert records[0]["cpu_kernels"] == pool[0]["cpu_kernels"]
    if cpu_has_avx2():
        assert pool[0]["cpu_kernels"]["aten_cpu_capability"] == "avx2"
    a, b = _policy(ray_out / "ppo-seed0"), _policy(pool_out / "ppo-seed0")
    assert a.keys() == b.keys()
    for key in a:
        assert (a[key] == b[key]).all(), key
