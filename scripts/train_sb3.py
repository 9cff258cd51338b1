#!/usr/bin/env python3
"""Train stable-baselines3 agents on F8Stall-v0: algorithms x seeds, locally or on Ray.

Each run reads its set-up from scripts/hyperparams/<algo>.yml (rl-baselines3-zoo's form:
the env id is the top key; the zoo itself trains from the same files), trains on the
native vector env and leaves the agent under ``--out``:

    <out>/<algo>-seed<k>/model.zip, vecnormalize.pkl   the agent (f8stall.sb3.load_agent)
    <out>/<algo>-seed<k>/learning_curve.csv            success rates on fixed starts
    <out>/<algo>-seed<k>/agent.json                    set-up, env steps, wall time

The library is ``f8stall.compare.training``. Runs are independent: ``--ray local``
starts a local Ray, ``--ray ADDRESS`` joins a cluster (``ray start --head`` on one
machine, ``ray start --address ...`` on the others, f8stall installed on each), and
without ``--ray`` a local process pool of ``--workers`` runs them.

    python scripts/train_sb3.py --algos ppo sac --seeds 0 1 2 --out results/agents
    python scripts/train_sb3.py --quick --ray local --out /tmp/agents
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from common import ROOT

from f8stall.compare.training import KEEP, run_all
from f8stall.compare.zoo import ALGORITHMS, load_hyperparams

HYPERPARAMS_DIR = ROOT / "scripts" / "hyperparams"
DEFAULT_ALGOS = ["ppo", "sac", "td3", "tqc", "crossq"]


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--algos", nargs="+", default=DEFAULT_ALGOS)
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--out", type=Path, default=ROOT / "results" / "agents")
    p.add_argument("--hyperparams", type=Path, default=HYPERPARAMS_DIR, help="the YAMLs' folder")
    p.add_argument("--quick", action="store_true", help="tiny budgets (CI)")
    p.add_argument(
        "--ray", metavar="ADDRESS", default=None, help="'local' or a Ray cluster's address"
    )
    p.add_argument("--workers", type=int, default=2, help="parallel runs (pool or local Ray)")
    p.add_argument(
        "--max-minutes", type=float, default=None, help="wall-clock cap per run (minutes)"
    )
    p.add_argument(
        "--max-steps",
        type=int,
        default=None,
        help="stop each run after this many env steps (its schedules still over the YAML's "
        "n_timesteps): a tuning trial stopped by its time cap, trained again",
    )
    p.add_argument(
        "--keep",
        choices=KEEP,
        default="best",
        help="the policy saved: the best evaluation on the learning curve's fixed starts "
        "(default; strict, then practical successes; as the zoo's best_model) or the last",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="skip the runs whose agent is under --out already, whole and trained with the "
        "same set-up (an interrupted run, started again)",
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
    if args.max_steps is not None and args.max_steps < 1:
        p.error(f"--max-steps {args.max_steps}: must be at least 1")
    if args.ray is not None and not args.ray:
        p.error("--ray needs 'local' or an address")
    for algo in args.algos:
        try:
            load_hyperparams(algo, args.hyperparams)
        except ValueError as e:
            p.error(str(e))
    return args


def main(argv: list[str] | None = None) -> list[dict]:
    args = parse_args(argv)
    records = run_all(
        [(a, s) for a in args.algos for s in args.seeds],
        ray_address=args.ray,
        workers=args.workers,
        out_dir=str(args.out),
        hyperparams_dir=str(args.hyperparams),
        quick=args.quick,
        max_minutes=args.max_minutes,
        max_steps=args.max_steps,
        keep=args.keep,
        progress_bar=not args.no_progress_bar,
        resume=args.resume,
    )
    for r in records:
        f, k = r["final"], r["kept"]
        kept = (
            f"; kept the evaluation at {k['env_steps']:.0f} steps: practical "
            f"{k['success_practical']:.2f}, strict {k['success_strict']:.2f}"
            if r["keep"] == "best"
            else ""
        )
        print(
            f"{r['algo']}-seed{r['seed']}: {r['env_steps']} env steps in {r['train_wall_s']:.0f} s"
            f"{' (wall-clock cap)' if r['capped_by_wall_clock'] else ''}; practical success "
            f"{f['success_practical']:.2f}, strict {f['success_strict']:.2f} on the fixed starts"
            f"{kept}",
            flush=True,
        )
    return records


if __name__ == "__main__":
    try:
        main(sys.argv[1:])
    except KeyboardInterrupt:
        print(
            "\ninterrupted: run the same command with --resume to keep the agents saved whole",
            file=sys.stderr,
        )
        sys.exit(130)
