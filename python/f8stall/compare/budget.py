"""The search budget each algorithm has had: the worker time of every training run
spent choosing its set-up, so that "every algorithm gets the same search budget" is a
table one can check rather than a claim.

Two sources under ``results/tuning/``: the Optuna studies' CSVs (``<algo>.csv`` in the
folder or a subfolder, one row per trial, its ``train_wall_s``), which the studies
write themselves, and ``hand-runs.csv``, the ledger of the runs tried by hand
(``scripts/train_sb3.py`` with a variant's YAML; ``docs/baselines.md`` describes each),
one row per algorithm and round, with ``measured`` false where the time is an
estimate. Worker time is a training run's own wall time; the runs went two at a time
on the 2-core machine, each beside another.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from f8stall._algorithms import ALGORITHMS
from f8stall.compare.tables import csv_text

__all__ = [
    "BUDGET_COLUMNS",
    "HAND_RUN_COLUMNS",
    "budget_csv",
    "read_hand_runs",
    "search_budget",
    "study_rows",
    "totals_s",
]

HAND_RUNS = "hand-runs.csv"
BUDGET = "budget.csv"
HAND_RUN_COLUMNS = ("algorithm", "date", "runs", "worker_s", "measured", "what")
BUDGET_COLUMNS = ("algorithm", "search", "runs", "worker_s", "measured")
# The order of the tables and the figure: the algorithms as the comparison lists them.
ORDER = tuple(ALGORITHMS)


def read_hand_runs(path: Path) -> list[dict[str, Any]]:
    """The hand runs' ledger, checked: every column present, no other, a known
    algorithm, a whole number of runs and a finite, non-negative time."""
    path = Path(path)
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        header = tuple(reader.fieldnames or ())
        if set(header) != set(HAND_RUN_COLUMNS):
            missing = sorted(set(HAND_RUN_COLUMNS) - set(header))
            unknown = sorted(set(header) - set(HAND_RUN_COLUMNS))
            raise ValueError(f"{path}: columns missing {missing}, unknown {unknown}")
        rows = []
        for line, raw in enumerate(reader, start=2):
            rows.append(_hand_run(path, line, raw))
    return rows


def _hand_run(path: Path, line: int, raw: Mapping[str, str]) -> dict[str, Any]:
    where = f"{path}, line {line}"
    algo = raw["algorithm"]
    if algo not in ALGORITHMS:
        raise ValueError(f"{where}: algorithm {algo!r} unknown; known are {sorted(ALGORITHMS)}")
    try:
        runs = int(raw["runs"])
        worker_s = float(raw["worker_s"])
    except (TypeError, ValueError):
        raise ValueError(
            f"{where}: runs {raw['runs']!r} and worker_s {raw['worker_s']!r} must be numbers"
        ) from None
    if runs < 0 or not (math.isfinite(worker_s) and worker_s >= 0):
        raise ValueError(f"{where}: runs {runs} and worker_s {worker_s} must be finite and >= 0")
    if raw["measured"] not in ("true", "false"):
        raise ValueError(f"{where}: measured {raw['measured']!r} must be true or false")
    return {
        "algorithm": algo,
        "date": raw["date"],
        "runs": runs,
        "worker_s": worker_s,
        "measured": raw["measured"] == "true",
        "what": raw["what"],
    }


def study_rows(tuning_dir: Path) -> list[dict[str, Any]]:
    """One row per study CSV under ``tuning_dir`` (``<algo>.csv``, at any depth but
    the trials' own folders): its trials and their summed training wall time."""
    tuning_dir = Path(tuning_dir)
    rows = []
    for path in sorted(tuning_dir.rglob("*.csv")):
        rel = path.relative_to(tuning_dir)
        if path.stem not in ALGORITHMS or "trials" in rel.parts:
            continue
        with path.open(newline="") as f:
            trials = list(csv.DictReader(f))
        try:
            worker_s = sum(float(t["train_wall_s"]) for t in trials)
        except (KeyError, ValueError):
            raise ValueError(f"{path}: not a study's CSV (no numeric train_wall_s)") from None
        rows.append(
            {
                "algorithm": path.stem,
                "search": f"Optuna, {rel.as_posix()}",
                # The figure's colour: the study's folder (not a column of budget.csv).
                "kind": f"Optuna, {(Path('results/tuning') / rel.parent).as_posix()}/",
                "runs": len(trials),
                "worker_s": round(worker_s, 2),
                "measured": True,
            }
        )
    return rows


def search_budget(tuning_dir: Path) -> list[dict[str, Any]]:
    """Every search of every algorithm, the studies and the hand runs, in the
    comparison's order of algorithms."""
    tuning_dir = Path(tuning_dir)
    rows = study_rows(tuning_dir)
    hand = tuning_dir / HAND_RUNS
    if hand.is_file():
        for r in read_hand_runs(hand):
            rows.append(
                {
                    "algorithm": r["algorithm"],
                    "search": f"by hand, {r['date']}: {r['what']}",
                    "kind": "by hand",
                    "runs": r["runs"],
                    "worker_s": r["worker_s"],
                    "measured": r["measured"],
                }
            )
    return sorted(rows, key=lambda r: ORDER.index(r["algorithm"]))


def totals_s(rows: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """Each algorithm's search time in all, s."""
    out: dict[str, float] = {}
    for r in rows:
        out[r["algorithm"]] = out.get(r["algorithm"], 0.0) + float(r["worker_s"])
    return out


def budget_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """``budget.csv``: the rows, ``measured`` written as the ledger writes it."""
    plain = [{**r, "measured": "true" if r["measured"] else "false"} for r in rows]
    return csv_text(plain, BUDGET_COLUMNS)
