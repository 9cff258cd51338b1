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
    python scripts/robustness.py --only adaptive_critic_robust          # those rows, merged

The controllers: the three laws, the adaptive critic (``--ac-policy``, ``ac-train train
--seed 0``), the critic trained over F8StallRobust-v0's uncertainty
(``--ac-robust-policy``, committed in results/agents/), each SB3 algorithm's best agent
and the optimal open loop. ``--only ALGORITHM ...`` flies only those controllers (by
the CSV's ``algorithm``) and merges their rows into the report already in ``--out``
(same plants and seed), redrawing the figures from the whole.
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
    ALGORITHM_ORDER,
    ROBUST_ENV_IDS,
    best_agents,
    figure_robust_envelopes,
    merge_detail,
    merge_rows,
    read_robustness_csv,
    robust_rows,
    robustness_csv,
)
from f8stall.robust import plot_recovery_probability

CRITERIA = ("practical", "no_departure")
ROBUST_AC_POLICY = ROOT / "results" / "agents" / "ac-F8StallRobust-v0-seed0" / "policy.json"
ALGORITHMS = (*ALGORITHM_ORDER, "optimal")
SB3_ALGORITHMS = ("ppo", "sac", "td3", "tqc", "crossq")


# ---------------------------------------------------------------------------------------
# 1. Arguments
# ---------------------------------------------------------------------------------------
def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--ac-policy", type=Path, default=ROOT / "runs" / "ac" / "policy.json")
    p.add_argument(
        "--ac-robust-policy",
        type=Path,
        default=ROBUST_AC_POLICY,
        help="the critic trained on F8StallRobust-v0 (ac-train train --env ...)",
    )
    p.add_argument("--envelopes", type=Path, default=ROOT / "results" / "envelopes.csv")
    p.add_argument("--optimal", type=Path, default=ROOT / "results" / "optimal.json")
    p.add_argument("--no-sb3", action="store_true", help="no SB3 agents")
    p.add_argument("--plants", type=int, default=100, help="drawn plants per spec")
    p.add_argument("--seed", type=int, default=0, help="plant k is reset(seed=seed + k)'s")
    p.add_argument("--env-ids", nargs="+", default=list(ROBUST_ENV_IDS))
    p.add_argument("--criteria", nargs="+", default=list(CRITERIA), choices=CRITERIA)
    p.add_argument("--quick", action="store_true", help="the laws and the open loop, 5 plants")
    p.add_argument("--out", type=Path, default=ROOT / "results")
    p.add_argument(
        "--only",
        nargs="+",
        choices=ALGORITHMS,
        metavar="ALGORITHM",
        help=f"only these controllers, merged into <out>'s report ({', '.join(ALGORITHMS)})",
    )
    args = p.parse_args(argv)
    if args.quick:
        args.no_sb3, args.ac_policy, args.plants = True, None, min(args.plants, 5)
        args.ac_robust_policy = None
    if args.only is not None:
        only = set(args.only)
        if "adaptive_critic" not in only:
            args.ac_policy = None
        if "adaptive_critic_robust" not in only:
            args.ac_robust_policy = None
        if not only & set(SB3_ALGORITHMS):
            args.no_sb3 = True
        for name in ("robustness.csv", "robustness.json"):
            if not (args.out / name).is_file():
                p.error(f"--only: no report {args.out / name} to merge into (run it whole first)")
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
    if args.ac_robust_policy is not None and not args.ac_robust_policy.is_file():
        p.error(
            f"--ac-robust-policy {args.ac_robust_policy}: no such file "
            "(ac-train train --env envs/F8StallRobust-v0.toml --out ...)"
        )
    if not args.optimal.is_file():
        p.error(f"--optimal {args.optimal}: no such file (scripts/optimal_control.py --out)")
    if not args.no_sb3 and not args.envelopes.is_file():
        p.error(f"--envelopes {args.envelopes}: no such file (scripts/compare.py writes it)")
    return args


# ---------------------------------------------------------------------------------------
# 2. The controllers: the laws, the critic, each algorithm's best agent, the open loop
# ---------------------------------------------------------------------------------------
def controllers(args: argparse.Namespace, optimum: Optimum) -> list[Controller]:
    def wanted(algorithm: str) -> bool:
        return args.only is None or algorithm in args.only

    out = [c for c in classical_controllers() if wanted(c.algorithm)]
    if args.ac_policy is not None:
        policy = f8stall.load_policy(args.ac_policy)
        out.append(
            Controller("adaptive critic", "adaptive critic", policy, algorithm="adaptive_critic")
        )
    if args.ac_robust_policy is not None:
        policy = f8stall.load_policy(args.ac_robust_policy)
        seed = json.loads(Path(args.ac_robust_policy).read_text())["seed"]
        name = "adaptive critic (robust-trained)"
        out.append(
            Controller(
                name, "adaptive critic", policy, algorithm="adaptive_critic_robust", seed=seed
            )
        )
    if not args.no_sb3:
        import torch

        from f8stall.sb3 import load_agent

        torch.set_num_threads(1)  # 2 shared cores: torch's pool only costs here
        for algo, path in best_agents(args.envelopes).items():
            if not wanted(algo):
                continue
            agent = load_agent(ROOT / path)
            name = f"{'CrossQ' if algo == 'crossq' else algo.upper()} seed {agent.seed}"
            out.append(Controller(name, "sb3", agent, algorithm=algo, seed=agent.seed))
    if wanted("optimal"):
        out.append(optimal_controller(optimum))
    return out


def merged(
    args: argparse.Namespace, rows: list[dict], detail: dict, wall_s: float
) -> tuple[list[dict], dict, dict]:
    """``--only``: this run's rows and detail folded into the report in ``--out``; its
    record keeps the whole run's wall time and lists the merged runs under
    ``updates``."""
    record = json.loads((args.out / "robustness.json").read_text())
    if (record["plants"], record["seed"]) != (args.plants, args.seed):
        raise ValueError(
            f"--only: {args.out / 'robustness.json'} has {record['plants']} plants from seed "
            f"{record['seed']}, this run {args.plants} from {args.seed}"
        )
    all_rows = merge_rows(read_robustness_csv(args.out / "robustness.csv"), rows)
    all_detail = merge_detail(record.pop("detail"), detail, all_rows)
    update = {"only": list(args.only), "wall_s": round(wall_s, 1)}
    record["updates"] = [*record.get("updates", []), update]
    return all_rows, all_detail, record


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
    record: dict = {"plants": args.plants, "seed": args.seed, "wall_s": round(wall_s, 1)}
    if args.only is not None:
        rows, detail, record = merged(args, rows, detail, wall_s)
    record["detail"] = detail
    write_text_atomically(out / "robustness.csv", robustness_csv(rows))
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
