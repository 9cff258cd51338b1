#!/usr/bin/env python3
"""The search budget per algorithm: every Optuna study under results/tuning/ and the
hand runs' ledger (results/tuning/hand-runs.csv), as a table and a figure.

    python scripts/search_budget.py   # writes results/tuning/budget.csv and
                                      # results/figures/search_budget.png

The library is ``f8stall.compare.budget``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from common import ROOT

from f8stall._atomic import write_text_atomically
from f8stall.compare.budget import BUDGET, budget_csv, search_budget, totals_s
from f8stall.compare.figures import figure_search_budget


def main(argv: list[str] | None = None) -> dict[str, float]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--tuning", type=Path, default=ROOT / "results" / "tuning")
    figure = ROOT / "results" / "figures" / "search_budget.png"
    p.add_argument("--figure", type=Path, default=figure)
    args = p.parse_args(argv)
    if not args.tuning.is_dir():
        p.error(f"--tuning {args.tuning}: not a folder")
    try:
        rows = search_budget(args.tuning)
    except ValueError as e:
        p.error(str(e))
    if not rows:
        p.error(f"--tuning {args.tuning}: no study CSV and no hand-runs.csv")
    write_text_atomically(args.tuning / BUDGET, budget_csv(rows))
    figure_search_budget(rows, args.figure)
    totals = totals_s(rows)
    most = max(totals.values())
    for algo, seconds in totals.items():
        short = f", {(most - seconds) / 3600:.2f} h short of it" if seconds < most else ""
        print(f"{algo}: {seconds / 3600:.2f} h ({seconds / most:.0%} of the largest{short})")
    return totals


if __name__ == "__main__":
    main(sys.argv[1:])
