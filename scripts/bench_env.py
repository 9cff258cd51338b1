"""Side-by-side speed of F8Stall-v0 against Gymnasium's own envs, in one run.

1. ``env.step`` of ``gymnasium.make("F8Stall-v0")`` against ``gymnasium.make("Pendulum-v1")``
   (both with gymnasium.make's wrappers, a fixed action so sampling is not timed, reset
   when an episode ends).
2. Plant steps per second of the native vector env,
   ``gymnasium.make_vec("F8Stall-v0", num_envs=N, vectorization_mode="vector_entry_point")``,
   against Gymnasium's ``CartPoleVectorEnv`` made the same way, at N = 1, 64, 4096
   (fixed actions; both autoreset).

Each measurement is repeated ``--rounds`` times, alternating the two envs, and the
best round of each is kept (the machine's other load only ever slows a round down).

``--baseline DIR`` adds a third column: the same F8Stall measurements of another build
of f8stall installed in ``DIR`` (``pip install --no-deps --target DIR f8stall-*.whl``,
built from an earlier commit), run in a subprocess alternating with this build's, so
that a change is measured against its parent side by side.

    .venv/bin/python scripts/bench_env.py [--baseline DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import gymnasium as gym
import numpy as np

import f8stall  # noqa: F401  (registers F8Stall-v0)


def run_for(step, reset, seconds: float) -> tuple[int, float]:
    """Calls ``step`` (and ``reset`` when it says the episode ended) in batches of
    100 until ``seconds`` have passed; returns (calls, elapsed seconds)."""
    calls = 0
    start = time.perf_counter()
    while True:
        for _ in range(100):
            if step():
                reset()
        calls += 100
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return calls, elapsed


def time_single(env_id: str, action: np.ndarray, seconds: float) -> float:
    """Seconds per env.step."""
    env = gym.make(env_id)
    env.reset(seed=0)

    def step() -> bool:
        _, _, terminated, truncated, _ = env.step(action)
        return terminated or truncated

    calls, elapsed = run_for(step, env.reset, seconds)
    env.close()
    return elapsed / calls


def time_vector(env_id: str, num_envs: int, action: np.ndarray, seconds: float) -> float:
    """Plant steps per second (sub-env steps, num_envs per call); both vector envs
    autoreset themselves."""
    env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
    env.reset(seed=0)

    def step() -> bool:
        env.step(action)
        return False

    step()  # warm-up
    calls, elapsed = run_for(step, env.reset, seconds)
    env.close()
    return num_envs * calls / elapsed


def f8_round(sizes: list[int], seconds: float) -> dict[str, float]:
    """One round of the F8Stall measurements: seconds per env.step, plant steps/s."""
    out = {"single": time_single("F8Stall-v0", np.array([0.1], dtype=np.float32), seconds)}
    for n in sizes:
        out[str(n)] = time_vector("F8Stall-v0", n, np.zeros((n, 1), dtype=np.float32), seconds)
    return out


def f8_round_in(path: str | None, sizes: list[int], seconds: float) -> dict[str, float]:
    """``f8_round`` in a fresh interpreter importing f8stall from ``path`` first (None:
    as installed)."""
    env = dict(os.environ)
    if path is not None:
        env["PYTHONPATH"] = os.pathsep.join([path, env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    argv = [sys.executable, __file__, "--worker", "--seconds", str(seconds), "--sizes"]
    out = subprocess.run(
        [*argv, *map(str, sizes)], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=0.5, help="per measurement")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 4096])
    parser.add_argument("--baseline", help="folder holding another build of f8stall")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(f8_round(args.sizes, args.seconds)))
        return
    if args.baseline is not None:
        compare_builds(args)
        return

    print(
        f"python {platform.python_version()}, gymnasium {gym.__version__}, "
        f"numpy {np.__version__}, {os.cpu_count()} cpus, "
        f"load average {os.getloadavg()[0]:.2f} at start"
    )
    rows = []

    f8_action = np.array([0.1], dtype=np.float32)
    pendulum_action = np.array([0.5], dtype=np.float32)
    f8_s, pendulum_s = [], []
    for _ in range(args.rounds):
        f8_s.append(time_single("F8Stall-v0", f8_action, args.seconds))
        pendulum_s.append(time_single("Pendulum-v1", pendulum_action, args.seconds))
    f8_best, pendulum_best = min(f8_s), min(pendulum_s)
    rows.append(
        (
            "env.step, us per step",
            "F8Stall-v0 vs Pendulum-v1",
            f"{f8_best * 1e6:.2f}",
            f"{pendulum_best * 1e6:.2f}",
            pendulum_best / f8_best,
        )
    )

    for n in args.sizes:
        f8_rates, cartpole_rates = [], []
        f8_actions = np.zeros((n, 1), dtype=np.float32)
        cartpole_actions = np.ones(n, dtype=np.int64)
        for _ in range(args.rounds):
            f8_rates.append(time_vector("F8Stall-v0", n, f8_actions, args.seconds))
            cartpole_rates.append(time_vector("CartPole-v1", n, cartpole_actions, args.seconds))
        f8_best, cartpole_best = max(f8_rates), max(cartpole_rates)
        rows.append(
            (
                f"vector, N = {n}, M plant steps/s",
                "F8Stall-v0 vs CartPole-v1",
                f"{f8_best / 1e6:.3f}",
                f"{cartpole_best / 1e6:.3f}",
                f8_best / cartpole_best,
            )
        )

    print(f"load average {os.getloadavg()[0]:.2f} at end, best of {args.rounds} rounds\n")
    header = ("measure", "envs", "F8Stall", "reference", "ratio (F8 faster by)")
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(4)]
    print(" | ".join(h.ljust(w) for h, w in zip(header, [*widths, 0], strict=False)))
    print("-|-".join("-" * w for w in [*widths, len(header[4])]))
    for row in rows:
        cells = [str(c).ljust(w) for c, w in zip(row[:4], widths, strict=True)]
        print(" | ".join([*cells, f"{row[4]:.1f}x"]))


def compare_builds(args: argparse.Namespace) -> None:
    """This build, the baseline build and Gymnasium's references, round by round."""
    print(f"load average {os.getloadavg()[0]:.2f} at start; baseline {args.baseline}")
    this, base, ref = [], [], []
    for _ in range(args.rounds):
        this.append(f8_round_in(None, args.sizes, args.seconds))
        base.append(f8_round_in(args.baseline, args.sizes, args.seconds))
        r = {"single": time_single("Pendulum-v1", np.array([0.5], np.float32), args.seconds)}
        for n in args.sizes:
            r[str(n)] = time_vector("CartPole-v1", n, np.ones(n, dtype=np.int64), args.seconds)
        ref.append(r)
    print(f"load average {os.getloadavg()[0]:.2f} at end, best of {args.rounds} rounds\n")
    print("measure | this build | baseline | reference | this / baseline | this / reference")
    print("-|-|-|-|-|-")
    t, b, p = (min(x["single"] for x in rows) for rows in (this, base, ref))
    print(
        f"env.step, us | {t * 1e6:.2f} | {b * 1e6:.2f} | {p * 1e6:.2f} (Pendulum-v1) | "
        f"{b / t:.3f}x faster | {p / t:.1f}x faster"
    )
    for n in args.sizes:
        t, b, p = (max(x[str(n)] for x in rows) for rows in (this, base, ref))
        print(
            f"vector N = {n}, M plant steps/s | {t / 1e6:.2f} | {b / 1e6:.2f} | "
            f"{p / 1e6:.2f} (CartPole) | {t / b:.2f}x | {t / p:.2f}x"
        )


if __name__ == "__main__":
    main()
