#!/usr/bin/env python3
"""The adaptation table: the adaptive critic's policy frozen and adapting online
(``f8stall.load_policy(path, adapt=True)``) over the same drawn plants of
F8StallFault-v0 (its effectiveness loss, a severe one, and a stuck elevator), and
F8StallRobust-v0, by the practical criterion from alpha0 = 25, 30, 33 deg. The library
is ``f8stall.compare.adaptation``.

Writes ``<out>/adaptation.csv``: ``policy`` (frozen, online), ``env_id``, ``fault``,
``plants``, ``recovered_fraction`` (over the plants and the three alpha0s),
``median_J``.

    python scripts/adaptation.py --ac-policy runs/ac/policy.json        # 100 plants
    python scripts/adaptation.py --plants 5 --out /tmp/adapt             # quick
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from common import ROOT, write_text_atomically

from f8stall.compare.adaptation import ALPHA0_DEG, adaptation_csv, adaptation_rows


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--ac-policy", type=Path, default=ROOT / "runs" / "ac" / "policy.json")
    p.add_argument("--plants", type=int, default=100, help="drawn plants per case")
    p.add_argument("--seed", type=int, default=0, help="plant k is reset(seed=seed + k)'s")
    p.add_argument(
        "--adaptation",
        type=json.loads,
        default=None,
        help="parameters, e.g. '{\"actor_rate\": 0.003}'",
    )
    p.add_argument(
        "--alpha0-deg", type=float, nargs="+", default=list(ALPHA0_DEG), help="the starts"
    )
    p.add_argument("--out", type=Path, default=ROOT / "results")
    args = p.parse_args(argv)
    if args.plants < 1:
        p.error(f"--plants {args.plants}: must be at least 1")
    if args.seed < 0:
        p.error(f"--seed {args.seed}: must be non-negative")
    if any(not 0.0 <= a <= 45.0 for a in args.alpha0_deg):
        p.error(f"--alpha0-deg {args.alpha0_deg}: each in [0, 45]")
    if not args.ac_policy.is_file():
        p.error(f"--ac-policy {args.ac_policy}: no such file (ac-train train --seed 0 --out ...)")
    if args.adaptation is not None and not isinstance(args.adaptation, dict):
        p.error(f"--adaptation {args.adaptation!r}: expected a JSON object")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    start = time.perf_counter()
    rows = adaptation_rows(args.ac_policy, args.plants, args.seed, args.adaptation, args.alpha0_deg)
    args.out.mkdir(parents=True, exist_ok=True)
    text = adaptation_csv(rows)
    write_text_atomically(args.out / "adaptation.csv", text)
    sys.stdout.write(text)
    print(f"{args.out / 'adaptation.csv'}: {time.perf_counter() - start:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
