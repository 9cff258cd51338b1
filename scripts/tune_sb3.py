#!/usr/bin/env python3
"""Tune the SB3 agents with Optuna: each algorithm's space, each trial trained for a
fraction of its YAML's env steps, scored by the practical envelope (not the return).

    python scripts/tune_sb3.py --algos ppo sac td3 tqc crossq --trials 4
    python scripts/tune_sb3.py --algos ppo --trials 20 --ray HOST:6379 --workers 8
    python scripts/tune_sb3.py --algos sac --trials 40 --budget-s 7200 --workers 1 \
        --width wide --objective measure --budget-fraction 1 \
        --hyperparams scripts/hyperparams/z300k --out results/tuning/wide

Writes ``<out>/<algo>.csv`` (one row per trial: parameters, objective, envelopes, env
steps, wall time) and ``<out>/<algo>-best.yml`` (the best trial as the zoo's YAML, to
copy into scripts/hyperparams/). The library is ``f8stall.compare.tuning``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from common import ROOT

from f8stall.compare.tuning import OBJECTIVES, WIDTHS, run_study
from f8stall.compare.zoo import ALGORITHMS

HYPERPARAMS_DIR = ROOT / "scripts" / "hyperparams"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--algos", nargs="+", default=["ppo", "sac", "td3", "tqc", "crossq"])
    p.add_argument(
        "--trials", type=int, default=2, help="trials per algorithm (the first: the YAML)"
    )
    p.add_argument(
        "--budget-fraction", type=float, default=0.4, help="of the YAML's n_timesteps per trial"
    )
    p.add_argument("--seed", type=int, default=0, help="the sampler's seed")
    p.add_argument("--out", type=Path, default=ROOT / "results" / "tuning")
    p.add_argument("--hyperparams", type=Path, default=HYPERPARAMS_DIR)
    p.add_argument("--workers", type=int, default=2, help="trials at a time")
    p.add_argument("--ray", metavar="ADDRESS", default=None, help="'local' or a cluster address")
    p.add_argument(
        "--width",
        choices=sorted(WIDTHS),
        default="wide",
        help="the space's shared part (base: the first study's, where today's PPO, TD3 and "
        "TQC YAMLs are not points)",
    )
    p.add_argument(
        "--objective",
        choices=OBJECTIVES,
        default="envelope",
        help="what the study maximises: the practical envelope, or the practical measure",
    )
    p.add_argument(
        "--trial-max-minutes",
        type=float,
        default=None,
        help="stop a trial's training after this many minutes (it is scored as it stands)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="go on from <out>/<algo>.csv's trials (told to the sampler, not retrained)",
    )
    p.add_argument(
        "--budget-s",
        type=float,
        default=None,
        help="per algorithm: no trial starts after this many seconds (running ones finish)",
    )
    p.add_argument("--quick", action="store_true", help="tiny budgets (CI)")
    args = p.parse_args(argv)
    unknown = [a for a in args.algos if a not in ALGORITHMS]
    if unknown:
        p.error(f"--algos {unknown}: unknown; known are {sorted(ALGORITHMS)}")
    if args.trials < 1 or args.workers < 1:
        p.error(f"--trials {args.trials} / --workers {args.workers}: must be at least 1")
    if not 0 < args.budget_fraction <= 1:
        p.error(f"--budget-fraction {args.budget_fraction}: must be in (0, 1]")
    for flag, v in (("--budget-s", args.budget_s), ("--trial-max-minutes", args.trial_max_minutes)):
        if v is not None and not (math.isfinite(v) and v > 0):
            p.error(f"{flag} {v}: must be a positive, finite number")
    if args.ray is not None and not args.ray:
        p.error("--ray needs 'local' or an address")
    return args


def main(argv: list[str] | None = None) -> dict[str, list[dict]]:
    args = parse_args(argv)
    started, studies = time.perf_counter(), {}
    for algo in args.algos:
        studies[algo] = run_study(
            algo,
            args.trials,
            args.out,
            args.hyperparams,
            seed=args.seed,
            workers=args.workers,
            ray_address=args.ray,
            quick=args.quick,
            budget_fraction=args.budget_fraction,
            width=args.width,
            objective=args.objective,
            budget_s=args.budget_s,
            resume=args.resume,
            trial_max_minutes=args.trial_max_minutes,
        )
        best = max(studies[algo], key=lambda r: r["objective"])
        print(
            f"{algo}: best {args.objective} {best['objective']:.2f} deg (trial {best['trial']}, "
            f"practical envelope {best['objective_practical_deg']:.2f} deg)",
            flush=True,
        )
    print(f"tuning: {time.perf_counter() - started:.0f} s in all", flush=True)
    return studies


if __name__ == "__main__":
    main(sys.argv[1:])
