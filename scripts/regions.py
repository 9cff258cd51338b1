#!/usr/bin/env python3
"""Recovery regions on the nominal plant: for each controller, the starts it recovers
from on the (alpha0, q0) plane at theta0 = 0 and the (alpha0, theta0) plane at q0 = 0
(``f8stall.recovery_region``, 0.25 deg and deg/s apart), with the optimal-control
boundary drawn over them: for a few rows, the largest alpha0 from which an open-loop
command brings the aircraft to trim inside the divergence box (the feasibility limit of
``scripts/optimal_control.py``, solved with the row's q0 or theta0 as the start).

Writes ``<out>/regions.npz`` (every map), ``<out>/regions.csv`` (one row per controller
and plane: starts meeting each criterion, the envelope along the row through trim, the
map's wall time), ``<out>/region-boundary.csv`` (the optimal boundary points) and
``<out>/figures/region_alpha_q.png``, ``<out>/figures/region_alpha_theta.png``.

    python scripts/regions.py --ac-policy runs/ac/policy.json   # the maps (the boundary: results/)
    python scripts/regions.py --solve-boundary --figures-only   # the boundary (CasADi), redrawn
    python scripts/regions.py --quick --out /tmp/regions        # 1 deg grids, laws only
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from common import ROOT, write_atomically, write_text_atomically

import f8stall
from f8stall.compare.robustness import best_agents
from f8stall.compare.tables import csv_text
from f8stall.region import SECOND_AXIS

PLANES = ("alpha_q", "alpha_theta")
CRITERIA = ("strict", "practical", "no_departure")
LABELS = {"alpha_q": "q0 (deg/s), theta0 = 0", "alpha_theta": "theta0 (deg), q0 = 0"}
# The rows the optimal boundary is solved for (q0 deg/s, theta0 deg); the row through
# trim is the reference's own limit (results/optimal.json).
BOUNDARY_ROWS = {"alpha_q": (-20.0, -10.0, 10.0, 20.0), "alpha_theta": (-40.0, -20.0, 20.0, 40.0)}
BOUNDARY_RESOLUTION_DEG = 0.05


# ---------------------------------------------------------------------------------------
# 1. Arguments
# ---------------------------------------------------------------------------------------
def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--ac-policy", type=Path, default=ROOT / "runs" / "ac" / "policy.json")
    p.add_argument("--agents", type=Path, default=ROOT / "results" / "agents")
    p.add_argument(
        "--envelopes",
        type=Path,
        default=ROOT / "results" / "envelopes.csv",
        help="picks the best agent of each algorithm (practical, then no-departure envelope)",
    )
    p.add_argument("--no-sb3", action="store_true", help="the laws and the critic only")
    p.add_argument(
        "--step-deg", type=float, default=None, help="grid spacing, deg and deg/s (0.25)"
    )
    p.add_argument("--quick", action="store_true", help="1 deg grids, the laws only")
    p.add_argument(
        "--solve-boundary",
        action="store_true",
        help="solve the optimal boundary (CasADi) into <out>/region-boundary.csv first "
        "(else the figures draw the one there, if any)",
    )
    p.add_argument(
        "--optimal",
        type=Path,
        default=ROOT / "results" / "optimal.json",
        help="the reference's optimum: its feasibility limit is the row through trim",
    )
    p.add_argument(
        "--figures-only", action="store_true", help="no flights: the figures from <out>/regions.npz"
    )
    p.add_argument("--out", type=Path, default=ROOT / "results")
    args = p.parse_args(argv)
    if args.quick:
        args.no_sb3, args.ac_policy = True, None
    if args.step_deg is None:
        args.step_deg = 1.0 if args.quick else 0.25
    if not (math.isfinite(args.step_deg) and args.step_deg > 0):
        p.error(f"--step-deg {args.step_deg}: must be a positive number")
    if not args.figures_only and args.ac_policy is not None and not args.ac_policy.is_file():
        p.error(f"--ac-policy {args.ac_policy}: no such file (ac-train train --out ...)")
    return args


# ---------------------------------------------------------------------------------------
# 2. The controllers: the laws, the critic, the best SB3 agent of each algorithm
# ---------------------------------------------------------------------------------------
def controllers(args: argparse.Namespace) -> list[tuple[str, str, object]]:
    """(name, algorithm, policy) of each controller."""
    out: list[tuple[str, str, object]] = [
        ("linear (LQR)", "lqr", f8stall.LinearPolicy()),
        ("2nd order", "gj2", f8stall.GarrardJordanPolicy(2)),
        ("3rd order", "gj3", f8stall.GarrardJordanPolicy(3)),
    ]
    if args.ac_policy is not None:
        out.append(("adaptive critic", "adaptive_critic", f8stall.load_policy(args.ac_policy)))
    if not args.no_sb3:
        import torch

        from f8stall.sb3 import load_agent

        torch.set_num_threads(1)  # 2 shared cores: torch's pool only costs here
        for path in best_agents(args.envelopes).values():
            agent = load_agent(ROOT / path)
            name = f"{'CrossQ' if agent.algo == 'crossq' else agent.algo.upper()} seed {agent.seed}"
            out.append((name, agent.algo, agent))
    return out


# ---------------------------------------------------------------------------------------
# 3. The maps
# ---------------------------------------------------------------------------------------
def grid(plane: str, step: float) -> dict[str, tuple[float, float, float]]:
    top = 25.0 if plane == "alpha_q" else 45.0
    return {"alpha0_deg": (0.0, 45.0, step), SECOND_AXIS[plane]: (-top, top, step)}


def trim_edge(region: dict, criterion: str) -> float:
    """The envelope on the grid along the row through trim: the last alpha0 of the run
    from 0 up that meets ``criterion`` (NaN if alpha0 = 0 does not)."""
    row = region[criterion][list(region[SECOND_AXIS[region["plane"]]]).index(0.0)]
    fails = np.flatnonzero(~row)
    last = (fails[0] if len(fails) else len(row)) - 1
    return float(region["alpha0_deg"][last]) if last >= 0 else math.nan


def fly_maps(args: argparse.Namespace, flown: list) -> tuple[dict, list[dict]]:
    maps, rows = {}, []
    for name, algorithm, policy in flown:
        for plane in PLANES:
            started = time.perf_counter()
            r = f8stall.recovery_region(policy, plane=plane, **grid(plane, args.step_deg))
            wall_s = time.perf_counter() - started
            maps[(name, plane)] = r
            row = {"controller": name, "algorithm": algorithm, "plane": plane}
            row["starts"] = r["strict"].size
            for c in CRITERIA:
                row[f"{c}_starts"] = int(r[c].sum())
            row["diverged_starts"] = int(r["diverged"].sum())
            for c in CRITERIA:
                row[f"{c}_envelope_at_trim_deg"] = trim_edge(r, c)
            row["map_wall_s"] = round(wall_s, 2)
            rows.append(row)
            print(
                f"{name:16s} {plane:11s} {row['starts']} starts in {wall_s:6.2f} s: "
                + ", ".join(f"{c} {row[f'{c}_starts']}" for c in CRITERIA),
                flush=True,
            )
    return maps, rows


# ---------------------------------------------------------------------------------------
# 4. The optimal boundary (CasADi, only with --solve-boundary)
# ---------------------------------------------------------------------------------------
def solve_boundary(rows: dict[str, tuple[float, ...]] = BOUNDARY_ROWS) -> list[dict]:
    from optimal_control import Transcription, feasibility_limit, load_spec

    class OffAxis(Transcription):
        """The reference's transcription with theta0 and q0 pinned to the row's."""

        theta0_rad = 0.0
        q0_rad = 0.0

        def bounds(self, alpha0_rad):
            lbx, ubx, lbg, ubg = super().bounds(alpha0_rad)
            # X is stored column by column: X_0 = [alpha, theta, q] are the first three.
            lbx[1] = ubx[1] = self.theta0_rad
            lbx[2] = ubx[2] = self.q0_rad
            return lbx, ubx, lbg, ubg

    plant = load_spec(ROOT / "envs" / "F8Stall-v0.toml")
    started = time.perf_counter()
    ocp = OffAxis(plant, plant.horizon_s)
    print(f"transcription built in {time.perf_counter() - started:.1f} s", flush=True)
    points = []
    for plane, values in rows.items():
        for value in values:
            ocp.theta0_rad = math.radians(value) if plane == "alpha_theta" else 0.0
            ocp.q0_rad = math.radians(value) if plane == "alpha_q" else 0.0
            row_started = time.perf_counter()
            below = None
            # A start that solves, to warm-start the limit's NLP from.
            for alpha0_deg in (30.0, 20.0, 10.0, 0.0):
                sol = ocp.solve(math.radians(alpha0_deg))
                if sol["feasible"]:
                    below = (alpha0_deg, sol)
                    break
            point = {"plane": plane, "axis": SECOND_AXIS[plane], "value": value}
            if below is None:
                point.update(alpha0_limit_deg=math.nan, status="no start solves")
            else:
                print(f"{plane} {SECOND_AXIS[plane]} = {value}:", flush=True)
                limit = feasibility_limit(ocp, BOUNDARY_RESOLUTION_DEG, below)
                point.update(
                    alpha0_limit_deg=limit["alpha0_deg"],
                    status=limit["max_alpha0_status"],
                )
            point["solve_s"] = round(time.perf_counter() - row_started, 1)
            print(f"  -> {point}", flush=True)
            points.append(point)
    return points


def trim_points(optimal: Path) -> list[dict]:
    """The row through trim on both planes: the reference's feasibility limit."""
    limit = json.loads(optimal.read_text())["feasibility_limit"]
    return [
        {
            "plane": plane,
            "axis": SECOND_AXIS[plane],
            "value": 0.0,
            "alpha0_limit_deg": limit["alpha0_deg"],
            "status": limit.get("max_alpha0_status", f"from {optimal.name}"),
            "solve_s": limit["solve_s"],
        }
        for plane in PLANES
    ]


def read_boundary(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return [
            {**r, "value": float(r["value"]), "alpha0_limit_deg": float(r["alpha0_limit_deg"])}
            for r in csv.DictReader(f)
        ]


# ---------------------------------------------------------------------------------------
# 5. Figures: one panel per controller, shaded by the strongest criterion met
# ---------------------------------------------------------------------------------------
def figure(plane: str, names: list[str], maps: dict, boundary: list[dict], path: Path) -> None:
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.figure import Figure

    columns = 3
    rows = math.ceil(len(names) / columns)
    fig = Figure(figsize=(4.2 * columns, 3.4 * rows + 0.6), layout="constrained")
    axes = fig.subplots(rows, columns, squeeze=False, sharex=True, sharey=True)
    colours = ListedColormap(["#d9d9d9", "#fdd49e", "#9ecae1", "#2171b5"])
    norm = BoundaryNorm([-0.5, 0.5, 1.5, 2.5, 3.5], colours.N)
    key = SECOND_AXIS[plane]
    points = [b for b in boundary if b["plane"] == plane and math.isfinite(b["alpha0_limit_deg"])]
    for ax, name in zip(axes.flat, names, strict=False):
        r = maps[(name, plane)]
        level = sum(r[c].astype(int) for c in CRITERIA)
        a, s = r["alpha0_deg"], r[key]
        step = a[1] - a[0] if len(a) > 1 else 1.0
        image = ax.imshow(
            level,
            origin="lower",
            aspect="auto",
            cmap=colours,
            norm=norm,
            interpolation="nearest",
            extent=(a[0] - step / 2, a[-1] + step / 2, s[0] - step / 2, s[-1] + step / 2),
        )
        if points:
            ax.plot(
                [b["alpha0_limit_deg"] for b in points],
                [b["value"] for b in points],
                "k^--",
                markersize=5,
                linewidth=0.8,
                label="optimal open-loop limit",
            )
        ax.axvline(f8stall._native.STALL_ALPHA_DEG, color="k", linewidth=0.5, linestyle=":")
        ax.set_title(name, fontsize=10)
    for ax in axes.flat[len(names) :]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("alpha0 (deg)")
    for ax in axes[:, 0]:
        ax.set_ylabel(LABELS[plane])
    bar = fig.colorbar(image, ax=axes, ticks=[0, 1, 2, 3], shrink=0.6)
    bar.ax.set_yticklabels(["departs", "no departure", "practical", "strict"])
    if points:
        axes.flat[0].legend(loc="lower left", fontsize=7)
    fig.suptitle(f"Recovery regions on the nominal plant, F8Stall-v0 ({plane})")
    write_atomically(path, lambda tmp: fig.savefig(tmp, format="png", dpi=100))


# ---------------------------------------------------------------------------------------
# 6. The files: every map in one .npz (read back by --figures-only)
# ---------------------------------------------------------------------------------------
def save_maps(path: Path, names: list[str], maps: dict) -> None:
    arrays = {"controllers": np.array(names)}
    for i, name in enumerate(names):
        for plane in PLANES:
            r = maps[(name, plane)]
            arrays[f"{plane}/alpha0_deg"] = r["alpha0_deg"]
            arrays[f"{plane}/{SECOND_AXIS[plane]}"] = r[SECOND_AXIS[plane]]
            for c in (*CRITERIA, "diverged"):
                arrays[f"{plane}/{i}/{c}"] = r[c]

    def write(tmp: Path) -> None:
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **arrays)
        tmp.write_bytes(buffer.getvalue())

    write_atomically(path, write)


def load_maps(path: Path) -> tuple[list[str], dict]:
    with np.load(path) as f:
        names = [str(n) for n in f["controllers"]]
        maps = {}
        for i, name in enumerate(names):
            for plane in PLANES:
                key = SECOND_AXIS[plane]
                r = {
                    "plane": plane,
                    "alpha0_deg": f[f"{plane}/alpha0_deg"],
                    key: f[f"{plane}/{key}"],
                }
                r.update({c: f[f"{plane}/{i}/{c}"] for c in (*CRITERIA, "diverged")})
                maps[(name, plane)] = r
    return names, maps


# ---------------------------------------------------------------------------------------
# 7. Main
# ---------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> list[dict]:
    args = parse_args(argv)
    boundary_path = args.out / "region-boundary.csv"
    if args.solve_boundary:
        boundary = solve_boundary() + trim_points(args.optimal)
        boundary.sort(key=lambda b: (PLANES.index(b["plane"]), b["value"]))
        columns = ["plane", "axis", "value", "alpha0_limit_deg", "status", "solve_s"]
        write_text_atomically(boundary_path, csv_text(boundary, columns))
        print(f"wrote {boundary_path}")
    boundary = read_boundary(boundary_path)

    rows: list[dict] = []
    if args.figures_only:
        names, maps = load_maps(args.out / "regions.npz")
    else:
        flown = controllers(args)
        names = [name for name, _, _ in flown]
        maps, rows = fly_maps(args, flown)
        save_maps(args.out / "regions.npz", names, maps)
        write_text_atomically(args.out / "regions.csv", csv_text(rows, list(rows[0])))
        print(f"wrote {args.out}: regions.npz, regions.csv")
    for plane in PLANES:
        path = args.out / "figures" / f"region_{plane}.png"
        figure(plane, names, maps, boundary, path)
        print(f"wrote {path}")
    return rows


if __name__ == "__main__":
    main(sys.argv[1:])
