#!/usr/bin/env python3
"""Train stable-baselines3 agents on F8Stall-v0: algorithms x seeds, locally or on Ray.

Each run reads its hyperparameters from scripts/hyperparams/<algo>.yml (rl-baselines3-zoo's
form: the env id is the top key), trains on the native vector env through
``f8stall.sb3.F8StallSB3VecEnv`` with SB3's progress bar and TensorBoard logs, and leaves

    <out>/<algo>/seed<k>/model.zip     the agent (SB3's own format)
    <out>/<algo>/seed<k>/run.json      wall time, env steps, hyperparameters, last episodes
    <out>/<algo>/seed<k>/tb/           TensorBoard event files

for the comparison report. Runs are independent: ``--ray local`` starts a local Ray,
``--ray ADDRESS`` joins a cluster (``ray start --head`` on one machine, ``ray start
--address ...`` on the others), and without ``--ray`` a local process pool of
``--workers`` runs them.

    python scripts/train_sb3.py --algos ppo sac td3 --seeds 0 1 --out runs/
    python scripts/train_sb3.py --quick --ray local

Adding an algorithm: an entry in ALGORITHMS and a hyperparams/<name>.yml.
"""

from __future__ import annotations

import argparse
import ast
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import yaml
from common import ROOT, write_atomically, write_json_atomically

ENV_ID = "F8Stall-v0"
HYPERPARAMS_DIR = ROOT / "scripts" / "hyperparams"
# name -> (module, class): imported in the worker, so the parent never imports torch.
ALGORITHMS = {
    "ppo": ("stable_baselines3", "PPO"),
    "sac": ("stable_baselines3", "SAC"),
    "td3": ("stable_baselines3", "TD3"),
    "tqc": ("sb3_contrib", "TQC"),
}
# Keys of the zoo's format that are not keyword arguments of the algorithm.
ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "env_kwargs", "noise_type", "noise_std")
# --quick: the same pipeline on a budget a CI machine runs in seconds.
QUICK = {
    "ppo": {"n_envs": 4, "n_timesteps": 2048, "n_steps": 256, "batch_size": 256, "n_epochs": 2},
    "sac": {"n_envs": 2, "n_timesteps": 600, "learning_starts": 200, "batch_size": 64},
    "td3": {"n_envs": 2, "n_timesteps": 600, "learning_starts": 200, "batch_size": 64},
    "tqc": {"n_envs": 2, "n_timesteps": 600, "learning_starts": 200, "batch_size": 64},
}


# ---------------------------------------------------------------------------------------
# 1. Hyperparameters: the zoo's YAML, checked
# ---------------------------------------------------------------------------------------
def load_hyperparams(algo: str, env_id: str = ENV_ID, directory: Path = HYPERPARAMS_DIR) -> dict:
    path = Path(directory) / f"{algo}.yml"
    if not path.is_file():
        raise ValueError(f"no hyperparameters for {algo!r}: {path} does not exist")
    with open(path) as f:
        table = yaml.safe_load(f)
    if not isinstance(table, dict) or env_id not in table:
        raise ValueError(f"{path}: no top-level key {env_id!r} (the zoo's form: env id first)")
    hp = dict(table[env_id])
    for key in ("n_timesteps", "policy"):
        if key not in hp:
            raise ValueError(f"{path}: {env_id}.{key} is missing")
    n = hp["n_timesteps"]
    if isinstance(n, bool) or not isinstance(n, (int, float)) or n <= 0:
        raise ValueError(f"{path}: n_timesteps={n!r} must be a positive number")
    hp["n_timesteps"] = int(n)
    hp.setdefault("n_envs", 1)
    if isinstance(hp["n_envs"], bool) or not isinstance(hp["n_envs"], int) or hp["n_envs"] < 1:
        raise ValueError(f"{path}: n_envs={hp['n_envs']!r} must be a positive integer")
    return hp


def _literal(text: Any, what: str) -> Any:
    """The zoo writes dicts as Python source strings ("dict(net_arch=[64, 64])")."""
    if not isinstance(text, str):
        return text
    tree = ast.parse(text, mode="eval").body
    if isinstance(tree, ast.Call) and isinstance(tree.func, ast.Name) and tree.func.id == "dict":
        if tree.args:
            raise ValueError(f"{what}={text!r}: dict(...) takes keyword arguments only")
        return {kw.arg: _literal(ast.unparse(kw.value), what) for kw in tree.keywords}
    try:
        return ast.literal_eval(tree)
    except ValueError:
        raise ValueError(f"{what}={text!r}: not a literal or dict(...) expression") from None


# ---------------------------------------------------------------------------------------
# 2. One run: env, agent, learn, save
# ---------------------------------------------------------------------------------------
def train_one(
    algo: str,
    seed: int,
    out_dir: str,
    quick: bool = False,
    max_minutes: float | None = None,
    progress_bar: bool = True,
    env_id: str = ENV_ID,
) -> dict:
    """Train ``algo`` with ``seed``; returns (and writes) the run's record."""
    import importlib

    import numpy as np
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from f8stall.sb3 import F8StallSB3VecEnv

    # One thread per run: the runs themselves are the parallelism.
    torch.set_num_threads(1)
    hp = load_hyperparams(algo, env_id)
    if quick:
        hp.update(QUICK[algo])
    run_dir = Path(out_dir) / algo / f"seed{seed}"
    run_dir.mkdir(parents=True, exist_ok=True)

    # The env: N native plants, episode statistics, optionally rescaled rewards.
    env_kwargs = dict(hp.get("env_kwargs") or {})
    venv = VecMonitor(F8StallSB3VecEnv(num_envs=hp["n_envs"], env_id=env_id, **env_kwargs))
    normalize = _literal(hp.get("normalize", False), "normalize")
    if normalize:
        options = normalize if isinstance(normalize, dict) else {}
        venv = VecNormalize(venv, gamma=hp.get("gamma", 0.99), **options)
    venv.seed(seed)

    # The agent: the YAML's keys are the algorithm's keyword arguments.
    module, name = ALGORITHMS[algo]
    cls = getattr(importlib.import_module(module), name)
    kwargs = {k: v for k, v in hp.items() if k not in ZOO_KEYS}
    if "policy_kwargs" in kwargs:
        kwargs["policy_kwargs"] = _literal(kwargs["policy_kwargs"], "policy_kwargs")
    if hp.get("noise_type") == "normal":
        kwargs["action_noise"] = NormalActionNoise(np.zeros(1), hp["noise_std"] * np.ones(1))
    elif hp.get("noise_type") is not None:
        raise ValueError(f"{algo}.yml: noise_type={hp['noise_type']!r}: only 'normal' is known")
    model = cls(
        hp["policy"],
        venv,
        seed=seed,
        device="cpu",
        verbose=0,
        tensorboard_log=str(run_dir / "tb"),
        **kwargs,
    )

    # A wall-clock cap: training stops there, and the record says how far it got.
    class WallClock(BaseCallback):
        def __init__(self, limit_s: float | None):
            super().__init__()
            self.limit_s, self.started = limit_s, time.perf_counter()
            self.capped = False

        def _on_step(self) -> bool:
            if self.limit_s is not None and time.perf_counter() - self.started > self.limit_s:
                self.capped = True
                return False
            return True

    clock = WallClock(None if max_minutes is None else 60.0 * max_minutes)
    started = time.perf_counter()
    model.learn(
        total_timesteps=hp["n_timesteps"],
        callback=clock,
        progress_bar=progress_bar,
        tb_log_name=f"{algo}_seed{seed}",
    )
    wall_s = time.perf_counter() - started

    # Save: the model (and VecNormalize's statistics) whole or not at all.
    def save_model(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            model.save(f)

    write_atomically(run_dir / "model.zip", save_model)
    if isinstance(venv, VecNormalize):
        write_atomically(run_dir / "vecnormalize.pkl", lambda tmp: venv.save(str(tmp)))
    episodes = list(model.ep_info_buffer or [])
    record = {
        "algo": algo,
        "seed": seed,
        "env_id": env_id,
        "quick": quick,
        "env_steps": int(model.num_timesteps),
        "budget_steps": hp["n_timesteps"],
        "wall_s": round(wall_s, 2),
        "capped_by_wall_clock": clock.capped,
        "max_minutes": max_minutes,
        "hyperparams": {
            k: (v if isinstance(v, (int, float, str, bool, dict, list)) else str(v))
            for k, v in hp.items()
        },
        "last_episodes_mean_return": (
            float(np.mean([e["r"] for e in episodes])) if episodes else None
        ),
        "model": "model.zip",
        "vecnormalize": "vecnormalize.pkl" if isinstance(venv, VecNormalize) else None,
    }
    write_json_atomically(run_dir / "run.json", record)
    venv.close()
    return record


# ---------------------------------------------------------------------------------------
# 3. Many runs: a local process pool, or Ray (local or a cluster)
# ---------------------------------------------------------------------------------------
def run_all(
    algos: list[str],
    seeds: list[int],
    out_dir: Path,
    quick: bool = False,
    ray_address: str | None = None,
    workers: int = 2,
    max_minutes: float | None = None,
    progress_bar: bool = True,
) -> list[dict]:
    jobs = [(algo, seed) for algo in algos for seed in seeds]
    kwargs = {
        "out_dir": str(out_dir),
        "quick": quick,
        "max_minutes": max_minutes,
        "progress_bar": progress_bar,
    }
    print(f"{len(jobs)} runs: {', '.join(f'{a}/seed{s}' for a, s in jobs)}", flush=True)
    if ray_address is not None:
        import ray

        # The workers import this script's module (train_one) from scripts/: on a cluster
        # every node needs the checkout at the same path (or a runtime_env working_dir).
        scripts_dir = str(Path(__file__).resolve().parent)
        pythonpath = os.pathsep.join(p for p in (scripts_dir, os.environ.get("PYTHONPATH")) if p)
        runtime_env = {"env_vars": {"PYTHONPATH": pythonpath}}
        if ray_address == "local":
            ray.init(num_cpus=workers, include_dashboard=False, runtime_env=runtime_env)
        else:
            ray.init(address=ray_address, runtime_env=runtime_env)
        try:
            remote = ray.remote(num_cpus=1)(train_one)
            # The workers import the scripts' modules from here.
            futures = [remote.remote(a, s, **kwargs) for a, s in jobs]
            return ray.get(futures)
        finally:
            ray.shutdown()
    if workers == 1:
        return [train_one(a, s, **kwargs) for a, s in jobs]
    # spawn: torch and a forked parent do not mix.
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        futures = [pool.submit(train_one, a, s, **kwargs) for a, s in jobs]
        return [f.result() for f in futures]


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--algos", nargs="+", default=["ppo", "sac", "td3"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    p.add_argument("--out", type=Path, default=ROOT / "runs")
    p.add_argument("--quick", action="store_true", help="tiny budgets (CI)")
    p.add_argument(
        "--ray", metavar="ADDRESS", default=None, help="'local' or a Ray cluster's address"
    )
    p.add_argument("--workers", type=int, default=2, help="parallel runs (pool or local Ray)")
    p.add_argument(
        "--max-minutes", type=float, default=None, help="wall-clock cap per run (minutes)"
    )
    p.add_argument("--no-progress-bar", action="store_true")
    args = p.parse_args(argv)
    unknown = [a for a in args.algos if a not in ALGORITHMS]
    if unknown:
        p.error(f"--algos {unknown}: unknown; known are {sorted(ALGORITHMS)}")
    if len(set(args.algos)) != len(args.algos) or len(set(args.seeds)) != len(args.seeds):
        p.error(f"--algos {args.algos} / --seeds {args.seeds}: repeated entries")
    if any(s < 0 for s in args.seeds):
        p.error(f"--seeds {args.seeds}: must be non-negative")
    if args.workers < 1:
        p.error(f"--workers {args.workers}: must be at least 1")
    if args.max_minutes is not None and not args.max_minutes > 0:
        p.error(f"--max-minutes {args.max_minutes}: must be > 0")
    if args.ray is not None and not args.ray:
        p.error("--ray needs 'local' or an address")
    for algo in args.algos:
        try:
            load_hyperparams(algo)
        except ValueError as e:
            p.error(str(e))
    return args


def main(argv: list[str] | None = None) -> list[dict]:
    args = parse_args(argv)
    records = run_all(
        args.algos,
        args.seeds,
        args.out,
        quick=args.quick,
        ray_address=args.ray,
        workers=args.workers,
        max_minutes=args.max_minutes,
        progress_bar=not args.no_progress_bar,
    )
    for r in records:
        print(
            f"{r['algo']}/seed{r['seed']}: {r['env_steps']} env steps in {r['wall_s']:.0f} s"
            f"{' (wall-clock cap)' if r['capped_by_wall_clock'] else ''}",
            flush=True,
        )
    return records


if __name__ == "__main__":
    main(sys.argv[1:])
