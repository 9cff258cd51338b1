#!/usr/bin/env python3
"""The robustness report: every controller's envelope on the nominal plant beside its
envelopes over drawn plants of F8StallRobust-v0 and F8StallFault-v0
(``f8stall.robust_envelope``: plant k is the one ``reset(seed=seed + k)`` draws), scored
by the practical and the no-departure criteria (under noise and gusts the strict 0.1 deg
test is broken by the noise alone). The library is ``f8stall.compare.robustness``.

Writes ``<out>/robustness.csv`` (one row per controller, spec and criterion: the nominal
envelope, the median and 5th percentile over the plants, the wall time),
``<out>/robustness.json`` (every plant's envelope and the recovery-probability curves),
``<out>/figures/robust_envelopes.png`` (the distribution per controller, practical) and
``<out>/figures/recovery_probability.png`` (the fraction of plants recovered against
alpha0, F8StallRobust-v0, practical).

    python scripts/robustness.py --ac-policy runs/ac/policy.json        # the committed run
    python scripts/robustness.py --quick --out /tmp/robust              # laws, 5 plants
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from common import ROOT, write_atomically, write_text_atomically

import f8stall
from f8stall.compare.controllers import Controller, classical_controllers, optimal_controller
from f8stall.compare.optimum import Optimum
from f8stall.compare.robustness import (
    ROBUST_ENV_IDS,
    best_agents,
    figure_robust_envelopes,
    robust_rows,
    robustness_csv,
)
from f8stall.robust import plot_recovery_probability

CRITERIA = ("practical", "no_departure")


# ---------------------------------------------------------------------------------------
# 1. Arguments
# ---------------------------------------------------------------------------------------
def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--ac-policy", type=Path, default=ROOT / "runs" / "ac" / "policy.json")
    p.add_argument("--envelopes", type=Path, default=ROOT / "results" / "envelopes.csv")
    p.add_argument("--optimal", type=Path, default=ROOT / "results" / "optimal.json")
    p.add_argument("--no-sb3", action="store_true", help="no SB3 agents")
    p.add_argument("--plants", type=int, default=100, help="drawn plants per spec")
    p.add_argument("--seed", type=int, default=0, help="plant k is reset(seed=seed + k)'s")
    p.add_argument("--env-ids", nargs="+", default=list(ROBUST_ENV_IDS))
    p.add_argument("--criteria", nargs="+", default=list(CRITERIA), choices=CRITERIA)
    p.add_argument("--quick", action="store_true", help="the laws and the open loop, 5 plants")
    p.add_argument("--out", type=Path, default=ROOT / "results")
    args = p.parse_args(argv)
    if args.quick:
        args.no_sb3, args.ac_policy, args.plants = True, None, min(args.plants, 5)
    if args.plants < 1:
        p.error(f"--plants {args.plants}: must be at least 1")
    if args.seed < 0:
        p.error(f"--seed {args.seed}: must be non-negative")
    known = f8stall.builtin_spec_ids()
    for env_id in args.env_ids:
        if env_id not in known:
            p.error(f"--env-ids {env_id}: not a built-in spec ({', '.join(known)})")
    if args.ac_policy is not None and not args.ac_policy.is_file():
        p.error(f"--ac-policy {args.ac_policy}: no such file (ac-train train --out ...)")
    if not args.optimal.is_file():
        p.error(f"--optimal {args.optimal}: no such file (scripts/optimal_control.py --out)")
    if not args.no_sb3 and not args.envelopes.is_file():
        p.error(f"--envelopes {args.envelopes}: no such file (scripts/compare.py writes it)")
    return args


# ---------------------------------------------------------------------------------------
# 2. The controllers: the laws, the critic, each algorithm's best agent, the open loop
# ---------------------------------------------------------------------------------------
def controllers(args: argparse.Namespace, optimum: Optimum) -> list[Controller]:
    out = classical_controllers()
    if args.ac_policy is not None:
        policy = f8stall.load_policy(args.ac_policy)
        out.append(
            Controller("adaptive critic", "adaptive critic", policy, algorithm="adaptive_critic")
        )
    if not args.no_sb3:
        import torch

        from f8stall.sb3 import load_agent

        torch.set_num_threads(1)  # 2 shared cores: torch's pool only costs here
        for algo, path in best_agents(args.envelopes).items():
            agent = load_agent(ROOT / path)
            name = f"{'CrossQ' if algo == 'crossq' else algo.upper()} seed {agent.seed}"
            out.append(Controller(name, "sb3", agent, algorithm=algo, seed=agent.seed))
    out.append(optimal_controller(optimum))
    return out


# ---------------------------------------------------------------------------------------
# 3. The run: robust envelopes, then the files
# ---------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> list[dict]:
    args = parse_args(argv)
    started = time.perf_counter()
    optimum = Optimum(args.optimal)
    flown = controllers(args, optimum)
    rows, detail = robust_rows(
        flown, args.env_ids, args.criteria, args.plants, args.seed, optimum=optimum
    )
    wall_s = time.perf_counter() - started

    out = args.out
    write_text_atomically(out / "robustness.csv", robustness_csv(rows))
    record = {
        "plants": args.plants,
        "seed": args.seed,
        "wall_s": round(wall_s, 1),
        "detail": detail,
    }
    write_text_atomically(out / "robustness.json", json.dumps(record, indent=1) + "\n")

    criterion = args.criteria[0]
    fig = figure_robust_envelopes(detail, rows, criterion)
    write_atomically(
        out / "figures" / "robust_envelopes.png", lambda p: fig.savefig(p, format="png", dpi=110)
    )
    env_id = args.env_ids[0]
    curves = {
        name: {
            "alpha0_deg": d[env_id][criterion]["alpha0_deg"],
            "probability": d[env_id][criterion]["recovery_probability"],
        }
        for name, d in detail.items()
        if "recovery_probability" in d[env_id][criterion]
    }
    plot_recovery_probability(curves, str(out / "figures" / "recovery_probability.png"))
    print(f"{len(rows)} rows in {wall_s:.1f} s: {out / 'robustness.csv'}", flush=True)
    return rows


if __name__ == "__main__":
    try:
        main()
    except (ValueError, OSError) as e:
        sys.exit(f"robustness.py: {e}")
