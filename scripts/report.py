#!/usr/bin/env python3
"""The comparison report: every controller through the stall-recovery protocol.

Controllers: the linear (LQR), 2nd- and 3rd-order Garrard-Jordan laws, the adaptive
critic trained by ``ac-train``, each stable-baselines3 agent and seed found under
``--agents`` (``<algo>-seed<k>/`` folders of ``scripts/train_sb3.py``), and the optimal
open-loop control of ``scripts/optimal_control.py``. Each is scored by its three
envelopes (strict, practical, no departure), flown from alpha0 = 25.69, 25.99, 27, 30,
35 deg (theta0 = q0 = 0) and from its own strict envelope, and the report writes

    <out>/envelopes.csv                 three envelopes per controller and seed, budget
    <out>/summary.md                    per algorithm: median envelopes, J at 30 deg
    <out>/table.md, <out>/table.csv     the protocol's metrics, J over the optimum,
                                        envelope, training wall time and env steps
    <out>/report.json                   the same, and the envelopes, for programs
    <out>/figures/alpha0_<a>.png        alpha, theta, q, elevator against time and J
    <out>/figures/envelope.png          the three envelopes beside the optimum's limit
    <out>/figures/cost_vs_alpha0.png    J against alpha0
    <out>/figures/learning_curves.png   the agents' success on fixed starts in training

The library is ``f8stall.compare`` (controllers, flying, optimum, tables, figures); this
script calls it in order.

    python scripts/report.py --agents results/agents --ac-policy runs/ac/policy.json \
        --optimal results/optimal.json --out results/
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

from common import (
    COST_GRID_DEG,
    PAPER_ALPHA0_DEG,
    ROOT,
    write_json_atomically,
    write_text_atomically,
)

from f8stall.compare import ENV_ID
from f8stall.compare.controllers import (
    Controller,
    adaptive_critic_controller,
    classical_controllers,
    optimal_controller,
    sb3_controllers,
)
from f8stall.compare.figures import (
    figure_alpha0,
    figure_cost,
    figure_envelope,
    figure_learning_curves,
    line_styles,
)
from f8stall.compare.flying import cost_curve, curve_of, fly, fly_all
from f8stall.compare.optimum import Optimum, Transcription
from f8stall.compare.tables import (
    csv_table,
    envelope_rows,
    envelopes_csv,
    markdown_report,
    summary_markdown,
    table_row,
)
from f8stall.compare.training import EVAL_ALPHA0_DEG, read_curve, success_rates


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument(
        "--agents", type=Path, default=ROOT / "results" / "agents", help="SB3 agents (train_sb3.py)"
    )
    p.add_argument("--ac-policy", type=Path, default=None, help="ac-train's policy file")
    p.add_argument("--ac-train-json", type=Path, default=None, help="its wall time and steps")
    p.add_argument("--ac-train-binary", type=Path, default=ROOT / "target" / "release" / "ac-train")
    p.add_argument("--optimal", type=Path, default=ROOT / "results" / "optimal.json")
    p.add_argument("--alpha0-deg", type=float, nargs="+", default=list(PAPER_ALPHA0_DEG))
    p.add_argument("--out", type=Path, default=ROOT / "results")
    p.add_argument(
        "--workers", type=int, default=2, help="processes that fly the agents (default 2)"
    )
    args = p.parse_args(argv)
    if args.workers < 1:
        p.error(f"--workers {args.workers}: must be at least 1")
    if not args.optimal.is_file():
        p.error(f"--optimal {args.optimal}: no such file (run scripts/optimal_control.py)")
    if args.ac_policy is not None and not args.ac_policy.is_file():
        p.error(f"--ac-policy {args.ac_policy}: no such file")
    if not args.agents.is_dir():
        p.error(f"--agents {args.agents}: no such directory")
    for a in args.alpha0_deg:
        if not (math.isfinite(a) and 0.0 <= a < 60.0):
            p.error(f"--alpha0-deg {a}: must be in [0, 60)")
    return args


def transcribe(horizon_s: float) -> Transcription:
    """The optimal control's transcription, for J* at alpha0s the JSON lacks (CasADi is
    imported only when one is needed)."""
    import optimal_control as oc

    return oc.Transcription(oc.load_spec(ROOT / "envs" / f"{ENV_ID}.toml"), horizon_s)


def learning_curves(controllers: list[Controller]) -> dict[str, list[dict[str, list[float]]]]:
    """Each algorithm's seeds' learning curves (columns as lists), each with the env
    steps of the policy it saved (``kept_env_steps``, one value)."""
    out: dict[str, list[dict[str, list[float]]]] = {}
    for c in controllers:
        if c.kind != "sb3" or c.agent_path is None:
            continue
        rows = read_curve(Path(c.agent_path) / "learning_curve.csv")
        if rows:
            curve = {k: [r[k] for r in rows] for k in rows[0]}
            if c.kept_env_steps is not None:
                curve["kept_env_steps"] = [float(c.kept_env_steps)]
            out.setdefault(c.algorithm, []).append(curve)
    return out


def ac_point(controllers: list[Controller]) -> tuple[float, float, float] | None:
    """The adaptive critic's (env steps, training wall s, practical success on the
    learning curves' starts)."""
    for c in controllers:
        if c.kind == "adaptive critic" and c.env_steps and c.train_wall_s:
            rates = success_rates(fly(c, list(EVAL_ALPHA0_DEG), history=False))
            return float(c.env_steps), float(c.train_wall_s), rates["success_practical"]
    return None


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    started = time.perf_counter()
    optimum = Optimum(args.optimal, transcribe)

    controllers = classical_controllers()
    if args.ac_policy is not None:
        controllers.append(
            adaptive_critic_controller(args.ac_policy, args.ac_train_json, args.ac_train_binary)
        )
    controllers += sb3_controllers(args.agents)
    optimal = optimal_controller(optimum)

    # Each controller's envelopes (by each criterion), its flights from the table's
    # alpha0s and its strict envelope, and from the cost curve's grid; the SB3 agents
    # shared with a second process.
    grid = sorted(set(COST_GRID_DEG) | set(args.alpha0_deg))
    flown = fly_all(controllers, args.alpha0_deg, grid, workers=args.workers)
    for c, f in zip(controllers, flown, strict=True):
        c.envelopes = f.envelopes
        c.envelope_deg = c.envelopes["strict"]
        scores = ", ".join(f"{k} {v:.2f}" for k, v in c.envelopes.items())
        print(f"{c.name}: envelopes {scores} deg", flush=True)
    everyone = [*controllers, optimal]

    # The table's rows: every controller from the table's alpha0s, then from its
    # envelope; the optimum last, from its feasibility limit (solved first), as its J*
    # solves start warm from the previous one.
    n_table = len(args.alpha0_deg)
    rows: list[dict[str, Any]] = []
    figures: dict[float, list[tuple[Controller, dict[str, Any]]]] = {}

    def add_rows(c: Controller, points: list[float], flights: list[Any]) -> None:
        for k, (a, r) in enumerate(zip(points, flights, strict=True)):
            if r is None:
                continue
            rows.append(table_row(c, a, r, optimum.at(a), at_envelope=k >= n_table))
            if k < n_table:
                figures.setdefault(a, []).append((c, r))

    for c, f in zip(controllers, flown, strict=True):
        add_rows(c, [*args.alpha0_deg, c.envelope_deg][: len(f.flights)], f.flights)
    points = list(args.alpha0_deg)
    if optimum.limit_deg is not None:
        optimum.at(optimum.limit_deg)
        points.append(optimum.limit_deg)
    add_rows(optimal, points, fly(optimal, points, history=True))

    # Cost against alpha0 on the grid (the optimum where it was solved).
    curves = {c.name: curve_of(grid, f.curve) for c, f in zip(controllers, flown, strict=True)}
    curves[optimal.name] = cost_curve(optimal, grid, optimum)

    out = args.out
    (out / "figures").mkdir(parents=True, exist_ok=True)
    styles = line_styles(everyone)
    for a, at_a in figures.items():
        figure_alpha0(a, at_a, styles, out / "figures" / f"alpha0_{a:g}.png")
    figure_envelope(everyone, optimum, styles, out / "figures" / "envelope.png")
    figure_cost(curves, styles, out / "figures" / "cost_vs_alpha0.png")
    learning = learning_curves(controllers)
    if learning:
        family_styles = {c.algorithm: styles[c.name] for c in controllers if c.kind == "sb3"}
        figure_learning_curves(
            learning,
            family_styles,
            out / "figures" / "learning_curves.png",
            ac_point=ac_point(controllers),
        )
    scores = envelope_rows(everyone, ROOT)
    write_text_atomically(out / "envelopes.csv", envelopes_csv(scores))
    summary = summary_markdown(scores, rows, optimum.at(30.0))
    write_text_atomically(out / "summary.md", summary)

    md = markdown_report(rows, args.alpha0_deg, optimum.limit_deg, optimum.unboxed_limit_deg)
    write_text_atomically(out / "table.md", md)
    write_text_atomically(out / "table.csv", csv_table(rows))
    report = {
        "env_id": ENV_ID,
        "alpha0_deg": list(args.alpha0_deg),
        "controllers": [
            {
                "name": c.name,
                "kind": c.kind,
                "envelope_deg": c.envelope_deg,
                "envelopes_deg": c.envelopes,
                "train_wall_s": c.train_wall_s,
                "env_steps": c.env_steps,
            }
            for c in everyone
        ],
        "rows": rows,
        "cost_vs_alpha0": curves,
        "optimal_limit_deg": optimum.limit_deg,
        "wall_s": round(time.perf_counter() - started, 2),
    }
    write_json_atomically(out / "report.json", report)
    print(f"report: {len(rows)} rows, {len(figures) + 2} figures in {out} ({report['wall_s']} s)")
    return report


if __name__ == "__main__":
    main(sys.argv[1:])
