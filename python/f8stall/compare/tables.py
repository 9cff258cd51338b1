"""The comparison's tables: one row per controller and alpha0, in markdown and CSV."""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from f8stall.compare.controllers import Controller

__all__ = [
    "COLUMNS",
    "ENVELOPE_COLUMNS",
    "csv_table",
    "csv_text",
    "envelope_rows",
    "envelopes_csv",
    "summary_markdown",
    "markdown_report",
    "markdown_table",
    "table_row",
]

Row = dict[str, Any]

COLUMNS = (
    "controller",
    "alpha0_deg",
    "recovered",
    "J",
    "J_over_optimum",
    "recovery_time_s",
    "peak_alpha_deg",
    "altitude_loss_m",
    "peak_elevator_deg",
    "envelope_deg",
    "train_wall_s",
    "env_steps",
)


def table_row(
    controller: Controller,
    alpha0_deg: float,
    flight: Mapping[str, Any],
    j_star: float | None,
    at_envelope: bool,
) -> Row:
    """One flight's row: its metrics, J over the optimum's J* (where both exist), and the
    controller's envelope and training budget; ``at_envelope`` marks the flights from the
    controller's own envelope rather than the table's alpha0s."""
    return {
        "controller": controller.name,
        "alpha0_deg": round(alpha0_deg, 4),
        "recovered": bool(flight["recovered"]),
        "J": flight["cost"],
        "J_over_optimum": ((flight["cost"] / j_star) if (j_star and flight["recovered"]) else None),
        "recovery_time_s": flight["recovery_time_s"],
        "peak_alpha_deg": flight["peak_alpha_deg"],
        "altitude_loss_m": flight["altitude_loss_m"],
        "peak_elevator_deg": flight["peak_elevator_deg"],
        "envelope_deg": controller.envelope_deg,
        "train_wall_s": controller.train_wall_s,
        "env_steps": controller.env_steps,
        "at_envelope": at_envelope,
    }


def _fmt(v: Any, digits: int = 4) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{v:.{digits}g}" if abs(v) < 1e-3 or abs(v) >= 1e5 else f"{v:.{digits}f}"
    return str(v)


def markdown_table(rows: Sequence[Mapping[str, Any]]) -> str:
    head = "| " + " | ".join(COLUMNS) + " |\n| " + " | ".join("---" for _ in COLUMNS) + " |\n"
    body = "".join("| " + " | ".join(_fmt(r[c]) for c in COLUMNS) + " |\n" for r in rows)
    return head + body


def csv_text(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> str:
    """``rows`` as CSV with a header of ``columns`` (None as an empty cell)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: ("" if r[c] is None else r[c]) for c in columns})
    return buf.getvalue()


def csv_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """Every row, those from the table's alpha0s first, each group by alpha0."""
    ordered = sorted(rows, key=lambda r: (r["at_envelope"], r["alpha0_deg"]))
    return csv_text(ordered, COLUMNS)


def markdown_report(
    rows: Sequence[Mapping[str, Any]],
    alpha0_deg: Sequence[float],
    limit_deg: float | None,
    unboxed_limit_deg: float | None,
) -> str:
    """table.md: a table per alpha0, one of the flights from each envelope, and the
    optimum's feasibility limits."""
    md = ["# F8Stall-v0: the stall-recovery protocol, every controller\n"]
    for a in alpha0_deg:
        md.append(f"\n## alpha0 = {a:g} deg\n\n")
        md.append(
            markdown_table(
                [r for r in rows if r["alpha0_deg"] == round(a, 4) and not r["at_envelope"]]
            )
        )
    md.append("\n## at each controller's envelope\n\n")
    md.append(markdown_table([r for r in rows if r["at_envelope"]]))
    md.append(
        f"\nOptimal-control feasibility limit (x(T) = 0 reachable with |u| <= 25 deg inside the "
        f"divergence box): {limit_deg} deg; without the box: {unboxed_limit_deg} deg.\n"
    )
    return "".join(md)


ENVELOPE_COLUMNS = (
    "controller",
    "algorithm",
    "seed",
    "action_repeat",
    "envelope_strict_deg",
    "envelope_practical_deg",
    "envelope_no_departure_deg",
    "env_steps",
    "kept_env_steps",
    "train_wall_s",
    "agent_path",
)


def envelope_rows(controllers: Sequence[Controller], root: Path | None = None) -> list[Row]:
    """results/envelopes.csv's rows: each controller's three envelopes, its budget (and,
    for a trained agent, the env steps of the policy it saved), and where its agent lies
    (relative to ``root`` when under it)."""
    rows = []
    for c in controllers:
        path = c.agent_path
        if path is not None and root is not None and Path(path).is_relative_to(root):
            path = Path(path).relative_to(root)
        rows.append(
            {
                "controller": c.name,
                "algorithm": c.algorithm,
                "seed": c.seed,
                "action_repeat": c.action_repeat,
                "envelope_strict_deg": c.envelopes.get("strict"),
                "envelope_practical_deg": c.envelopes.get("practical"),
                "envelope_no_departure_deg": c.envelopes.get("no_departure"),
                "env_steps": c.env_steps,
                "kept_env_steps": c.kept_env_steps,
                "train_wall_s": c.train_wall_s,
                "agent_path": None if path is None else str(path),
            }
        )
    return rows


def envelopes_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    return csv_text(rows, ENVELOPE_COLUMNS)


def summary_markdown(
    envelopes: Sequence[Mapping[str, Any]],
    rows: Sequence[Mapping[str, Any]],
    j_star_30: float | None,
) -> str:
    """summary.md: per algorithm, the median over its seeds of each envelope and of J at
    alpha0 = 30 deg (its ratio to J*; a flight that diverged has no comparable J), and the
    median training budget."""
    import statistics

    by_algo: dict[str, list[Mapping[str, Any]]] = {}
    for e in envelopes:
        by_algo.setdefault(e["algorithm"], []).append(e)
    j30: dict[str, float] = {}
    diverged30: set[str] = set()
    for r in rows:
        if r["alpha0_deg"] == 30.0 and not r["at_envelope"]:
            j30[r["controller"]] = r["J"]
            if r["peak_alpha_deg"] is not None and r["peak_alpha_deg"] >= 60.0:
                diverged30.add(r["controller"])

    def med(values: list[Any]) -> float | None:
        present = [float(v) for v in values if v is not None]
        return statistics.median(present) if present else None

    head = (
        "| algorithm | seeds | strict (deg) | practical (deg) | no departure (deg) "
        "| J at 30 deg | J / J* at 30 deg | env steps | training (s) |\n"
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n"
    )
    lines = []
    for algo, es in by_algo.items():
        flown = [e["controller"] for e in es if e["controller"] not in diverged30]
        j = med([j30.get(c) for c in flown]) if flown else None
        ratio = j / j_star_30 if (j is not None and j_star_30) else None
        cells = [
            algo,
            str(len(es)),
            _fmt(med([e["envelope_strict_deg"] for e in es]), 2),
            _fmt(med([e["envelope_practical_deg"] for e in es]), 2),
            _fmt(med([e["envelope_no_departure_deg"] for e in es]), 2),
            _fmt(j),
            _fmt(ratio, 3),
            _fmt(_int(med([e["env_steps"] for e in es]))),
            _fmt(med([e["train_wall_s"] for e in es]), 1),
        ]
        lines.append("| " + " | ".join(cells) + " |\n")
    return (
        "# F8Stall-v0: each algorithm's median over its seeds\n\n"
        "Envelopes by criterion (strict: within 0.1 deg at 30 s; practical: within 1 deg; "
        "no departure: alpha below the stall at 30 s, never diverged). J at 30 deg: the "
        "median over the seeds that did not diverge from there.\n\n" + head + "".join(lines)
    )


def _int(v: float | None) -> int | None:
    return None if v is None else round(v)
