"""The robustness report: each controller's envelope on the nominal plant beside its
envelopes over drawn plants (``f8stall.robust_envelope``), one row per controller, spec
and criterion, for ``results/robustness.csv`` and its figures.

The controllers are the comparison's (``f8stall.compare.controllers``): the three laws,
the adaptive critic, the adaptive critic trained over F8StallRobust-v0's uncertainty
(``ac-train train --env F8StallRobust-v0``), the best SB3 agent of each algorithm
(``best_agents``: its best seed on the nominal practical envelope in
``results/envelopes.csv``) and the optimal open loop,
which is the nominal plant's u*, replayed unchanged on each drawn plant: it shows what
feedback buys. It exists only at the alpha0s the optimum was solved at, so its envelope
on a plant is the highest of those (from the lowest up, every one meeting the
criterion), and 0 where the lowest fails.

``merge_rows`` and ``merge_detail`` fold the rows of some controllers (``scripts/
robustness.py --only``) into a report computed before.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import f8stall
from f8stall import _native
from f8stall._spec import make_spec
from f8stall.compare.controllers import Controller
from f8stall.compare.optimum import Optimum, replay_open_loops
from f8stall.compare.tables import csv_text
from f8stall.robust import plant_seeds

__all__ = [
    "ROBUST_COLUMNS",
    "ROBUST_ENV_IDS",
    "best_agents",
    "criterion_met",
    "figure_robust_envelopes",
    "merge_detail",
    "merge_rows",
    "open_loop_envelopes",
    "read_robustness_csv",
    "robust_rows",
    "robustness_csv",
]

ROBUST_ENV_IDS = ("F8StallRobust-v0", "F8StallFault-v0")

ROBUST_COLUMNS = (
    "controller",
    "algorithm",
    "seed",
    "env_id",
    "criterion",
    "plants",
    "envelope_nominal_deg",
    "envelope_median_deg",
    "envelope_p5_deg",
    "wall_s",
)

Row = dict[str, Any]

# The report's controllers by algorithm, in the report's order (the SB3 agents as
# f8stall.sb3.ALGORITHMS lists them); an algorithm not named here goes before the
# open loop.
ALGORITHM_ORDER = (
    "lqr",
    "gj2",
    "gj3",
    "adaptive_critic",
    "adaptive_critic_robust",
    "ppo",
    "sac",
    "td3",
    "tqc",
    "crossq",
)


def best_agents(envelopes_csv: Path) -> dict[str, str]:
    """The agent folder (as the CSV gives it, relative to the repo) of each learning
    algorithm's best seed in the comparison's ``envelopes.csv``: the best nominal
    practical envelope, then the best no-departure one, then the first listed."""
    best: dict[str, tuple[tuple[float, float], str]] = {}
    with open(envelopes_csv, newline="") as f:
        for r in csv.DictReader(f):
            if not r["agent_path"]:
                continue
            key = (float(r["envelope_practical_deg"]), float(r["envelope_no_departure_deg"]))
            if r["algorithm"] not in best or key > best[r["algorithm"]][0]:
                best[r["algorithm"]] = (key, r["agent_path"])
    return {algo: path for algo, (_, path) in best.items()}


def criterion_met(metrics: Mapping[str, Any], criterion: str) -> bool:
    """``f8_plant::Criterion::met`` on a flight's metrics dict."""
    if criterion == "practical":
        t = metrics["recovery_time_s"]
        return t is not None and not (isinstance(t, float) and math.isnan(t))
    if criterion == "no_departure":
        return not metrics["diverged"] and metrics["final_alpha_deg"] < _native.STALL_ALPHA_DEG
    if criterion == "strict":
        return bool(metrics["recovered"])
    raise ValueError(f"criterion={criterion!r}: expected 'strict', 'practical' or 'no_departure'")


def open_loop_envelopes(
    optimum: Optimum, env_id: str, plants: int, seed: int, criterion: str
) -> list[float]:
    """The open loop's envelope on each of the plants ``robust_envelope(..., plants,
    seed)`` draws: u*(alpha0) from ``optimum`` flown on plant k for every solved alpha0."""
    spec = make_spec(env_id, {})
    alpha0s = sorted(optimum.elevator)
    commands = [optimum.elevator[a] for a in alpha0s]
    out = []
    for plant_seed in plant_seeds(spec, plants, seed):
        flights = replay_open_loops(spec, alpha0s, commands, seeds=[plant_seed] * len(alpha0s))
        envelope = 0.0
        for a, m in zip(alpha0s, flights, strict=True):
            if not criterion_met(m, criterion):
                break
            envelope = a
        out.append(envelope)
    return out


def _quantiles(envelopes: Sequence[float]) -> tuple[float, float]:
    # The same order statistics as f8_plant::robust::envelope::quantile (linear
    # interpolation between the sorted values).
    v = np.asarray(envelopes, dtype=np.float64)
    return float(np.quantile(v, 0.5)), float(np.quantile(v, 0.05))


def robust_rows(
    controllers: Sequence[Controller],
    env_ids: Sequence[str],
    criteria: Sequence[str],
    plants: int,
    seed: int,
    optimum: Optimum | None = None,
    progress: Callable[[str], None] = print,
) -> tuple[list[Row], dict[str, Any]]:
    """One row per (controller, spec, criterion), and the per-plant envelopes and
    recovery-probability curves behind them (``{controller: {env_id: {criterion:
    {...}}}}``). ``optimum`` is the open loop's (its controller has no policy)."""
    rows: list[Row] = []
    detail: dict[str, Any] = {}
    for c in controllers:
        for criterion in criteria:
            nominal = _nominal(c, criterion)
            for env_id in env_ids:
                started = time.perf_counter()
                if c.kind == "optimal":
                    if optimum is None:
                        raise ValueError(f"{c.name}: the open loop needs the optimum")
                    envelopes = open_loop_envelopes(optimum, env_id, plants, seed, criterion)
                    median, p5 = _quantiles(envelopes)
                    result: dict[str, Any] = {"envelopes_deg": envelopes}
                else:
                    r = f8stall.robust_envelope(c.policy, env_id, plants, seed, criterion=criterion)
                    median, p5 = r["median_deg"], r["p5_deg"]
                    result = {
                        "envelopes_deg": r["envelopes_deg"],
                        "alpha0_deg": np.asarray(r["alpha0_deg"]).tolist(),
                        "recovery_probability": np.asarray(r["recovery_probability"]).tolist(),
                    }
                wall_s = time.perf_counter() - started
                detail.setdefault(c.name, {}).setdefault(env_id, {})[criterion] = result
                rows.append(
                    {
                        "controller": c.name,
                        "algorithm": c.algorithm,
                        "seed": c.seed,
                        "env_id": env_id,
                        "criterion": criterion,
                        "plants": plants,
                        "envelope_nominal_deg": nominal,
                        "envelope_median_deg": round(median, 4),
                        "envelope_p5_deg": round(p5, 4),
                        "wall_s": round(wall_s, 2),
                    }
                )
                progress(
                    f"{c.name:>22} {env_id:>17} {criterion:>12}: nominal {nominal:6.2f}, "
                    f"median {median:6.2f}, p5 {p5:6.2f} deg ({wall_s:.1f} s)"
                )
    return rows, detail


def _nominal(c: Controller, criterion: str) -> float:
    """The controller's envelope on the nominal plant (F8Stall-v0), by ``criterion``."""
    if criterion in c.envelopes:
        return float(c.envelopes[criterion])
    r = f8stall.envelope(c.policy, env_id="F8Stall-v0", criterion=criterion)  # type: ignore[arg-type]
    c.envelopes[criterion] = float(r["alpha0_deg"])
    return c.envelopes[criterion]


def robustness_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    return csv_text(rows, ROBUST_COLUMNS)


def figure_robust_envelopes(
    detail: Mapping[str, Any], rows: Sequence[Mapping[str, Any]], criterion: str
) -> Any:
    """Each controller's envelopes over the drawn plants (a box per spec, the plants as
    dots) beside its nominal envelope (a diamond): one panel per robust spec."""
    from matplotlib.figure import Figure

    env_ids = sorted({r["env_id"] for r in rows if r["criterion"] == criterion})
    names = list(dict.fromkeys(r["controller"] for r in rows if r["criterion"] == criterion))
    nominal = {r["controller"]: r["envelope_nominal_deg"] for r in rows}
    fig = Figure(figsize=(5.5 * len(env_ids), 0.45 * len(names) + 1.6))
    axes = fig.subplots(1, len(env_ids), sharey=True, squeeze=False)[0]
    rng = np.random.default_rng(0)  # the dots' vertical jitter only
    for ax, env_id in zip(axes, env_ids, strict=True):
        data = [detail[n][env_id][criterion]["envelopes_deg"] for n in names]
        ax.boxplot(data, orientation="horizontal", widths=0.6, showfliers=False)
        for i, d in enumerate(data, start=1):
            ax.scatter(d, i + rng.uniform(-0.18, 0.18, len(d)), s=5, alpha=0.35, color="C0")
            ax.scatter([nominal[names[i - 1]]], [i], marker="D", color="C3", zorder=3, s=22)
        ax.axvline(_native.STALL_ALPHA_DEG, color="grey", lw=0.8, ls=":")
        ax.set_title(f"{env_id}, {criterion} criterion")
        ax.set_xlabel("envelope (deg)")
    axes[0].set_yticks(range(1, len(names) + 1), names)
    axes[0].scatter([], [], marker="D", color="C3", label="nominal plant (F8Stall-v0)")
    axes[0].legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    return fig


def read_robustness_csv(path: Path) -> list[Row]:
    """The rows of a ``robustness.csv``, typed as ``robust_rows`` makes them."""
    rows = []
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames != list(ROBUST_COLUMNS):
            raise ValueError(f"{path}: columns {reader.fieldnames}, expected {ROBUST_COLUMNS}")
        for r in reader:
            row: Row = dict(r)
            row["seed"] = int(r["seed"]) if r["seed"] else None
            row["plants"] = int(r["plants"])
            for c in ROBUST_COLUMNS[6:]:
                row[c] = float(r[c])
            rows.append(row)
    return rows


def _rank(algorithm: str) -> int:
    if algorithm == "optimal":
        return len(ALGORITHM_ORDER) + 1
    if algorithm in ALGORITHM_ORDER:
        return ALGORITHM_ORDER.index(algorithm)
    return len(ALGORITHM_ORDER)


def merge_rows(existing: Sequence[Row], new: Sequence[Row]) -> list[Row]:
    """``existing`` with each row of ``new`` in place of the one of the same algorithm,
    spec and criterion (or added), the controllers in the report's order
    (``ALGORITHM_ORDER``, then the open loop), each one's rows as they were made. The
    report flies one controller per algorithm (an SB3 algorithm's best agent), so a
    row of another seed of the same algorithm is replaced too: the best agent of new
    agents may be another seed."""

    def key(r: Row) -> tuple[str, str, str]:
        return (r["algorithm"], r["env_id"], r["criterion"])

    replaced = {key(r): r for r in new}
    merged = [replaced.pop(key(r), r) for r in existing]
    merged.extend(r for r in new if key(r) in replaced)
    first: dict[str, int] = {}
    for i, r in enumerate(merged):
        first.setdefault(r["controller"], i)
    return sorted(merged, key=lambda r: (_rank(r["algorithm"]), first[r["controller"]]))


def merge_detail(
    existing: Mapping[str, Any], new: Mapping[str, Any], rows: Sequence[Row]
) -> dict[str, Any]:
    """The per-plant detail of ``merge_rows``' report: ``new``'s entries over
    ``existing``'s, per controller, spec and criterion, in the rows' order."""
    merged: dict[str, Any] = {}
    for name in dict.fromkeys(r["controller"] for r in rows):
        merged[name] = {}
        for source in (existing.get(name, {}), new.get(name, {})):
            for env_id, by_criterion in source.items():
                merged[name].setdefault(env_id, {}).update(by_criterion)
    return merged
