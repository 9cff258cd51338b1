#!/usr/bin/env python3
"""Optimal-control reference for the F-8 stall recovery: CasADi + IPOPT.

For each alpha0 (theta0 = q0 = 0) it finds the open-loop minimum of

    J = 1/2 sum over intervals of integral (x'Qx + R u^2) dt,   Q = 0.25 I, R = 1,

under |u| <= 25 deg, by direct multiple-shooting transcription of the same discrete plant
the Rust crate flies: the control-affine model, one RK4 step per 0.01 s interval with the
control held, the cost integrated by the same RK4 stages as the state. The terminal state
is pinned, x(T) = 0; after T the zero control keeps the aircraft at trim at zero cost, so
the optimum over T is the optimum over the 30 s protocol horizon once T is long enough
(the script checks it by solving again on a longer horizon).

It then bisects the largest alpha0 for which x(T) = 0 is reachable at all under the
elevator limit (and without leaving the protocol's divergence box): the physical limit of
every controller's recovery envelope.

    python scripts/optimal_control.py --out results/optimal.json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import casadi as ca
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PAPER_ALPHA0_DEG = (25.69, 25.99, 27.0, 30.0, 35.0)
Q_WEIGHT, R_WEIGHT = 0.25, 1.0


# ---------------------------------------------------------------------------------------
# 1. Arguments and the env spec (the one source of truth for dt, the limit, the box)
# ---------------------------------------------------------------------------------------
def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--spec", type=Path, default=ROOT / "envs" / "F8Stall-v0.toml")
    p.add_argument("--alpha0-deg", type=float, nargs="+", default=list(PAPER_ALPHA0_DEG))
    p.add_argument("--horizon-s", type=float, default=10.0, help="optimisation horizon T")
    p.add_argument(
        "--check-horizon-s",
        type=float,
        default=15.0,
        help="solve again on this longer horizon to check that T settles (0: skip)",
    )
    p.add_argument(
        "--limit-bracket-deg",
        type=float,
        nargs=2,
        default=(36.0, 42.0),
        metavar=("LO", "HI"),
        help="bisection bracket for the feasibility limit",
    )
    p.add_argument("--limit-resolution-deg", type=float, default=0.01)
    p.add_argument("--no-limit", action="store_true", help="skip the feasibility bisection")
    p.add_argument("--out", type=Path, default=ROOT / "results" / "optimal.json")
    p.add_argument("--verbose", action="store_true", help="IPOPT's own iteration log")
    args = p.parse_args(argv)
    if not args.horizon_s > 0:
        p.error(f"--horizon-s must be > 0, got {args.horizon_s}")
    if args.check_horizon_s and args.check_horizon_s <= args.horizon_s:
        p.error(f"--check-horizon-s ({args.check_horizon_s}) must exceed --horizon-s or be 0")
    lo, hi = args.limit_bracket_deg
    if not lo < hi:
        p.error(f"--limit-bracket-deg needs LO < HI, got {lo} {hi}")
    if not args.limit_resolution_deg > 0:
        p.error(f"--limit-resolution-deg must be > 0, got {args.limit_resolution_deg}")
    for a in args.alpha0_deg:
        if not math.isfinite(a):
            p.error(f"--alpha0-deg must be finite, got {a}")
    return args


def load_spec(path: Path) -> dict:
    with open(path, "rb") as f:
        spec = tomllib.load(f)
    if spec.get("model") != "affine" or spec.get("actuator", {}).get("kind") != "ideal":
        raise SystemExit(
            f"{path}: the reference transcribes the affine model with the ideal elevator; "
            f"got model={spec.get('model')!r}, actuator={spec.get('actuator')!r}"
        )
    return spec


# ---------------------------------------------------------------------------------------
# 2. The plant: the affine model and one RK4 interval of [x, cost], as the crate does it
# ---------------------------------------------------------------------------------------
def f8_derivative(x, u):
    """xdot = A x + phi(x) + b u (f8-model.md); works on CasADi symbols and on floats."""
    alpha, theta, q = x[0], x[1], x[2]
    a2 = alpha * alpha
    alpha_dot = (
        -0.877 * alpha
        + q
        - 0.215 * u
        - a2 * q
        - 0.088 * alpha * q
        - 0.019 * theta * theta
        + 0.47 * a2
        + 3.846 * a2 * alpha
    )
    q_dot = -4.208 * alpha - 0.396 * q - 20.967 * u - 0.47 * a2 - 3.564 * a2 * alpha
    return alpha_dot, q, q_dot


def cost_rate(x, u):
    return 0.5 * (Q_WEIGHT * (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]) + R_WEIGHT * u * u)


def rk4_interval(dt_s: float) -> ca.Function:
    """(x, u) -> (x+, cost of the interval): RK4 stages shared by the state and the cost."""
    x = ca.SX.sym("x", 3)
    u = ca.SX.sym("u")

    def ode(z):
        return ca.vertcat(*f8_derivative(z, u))

    k1 = ode(x)
    y2 = x + 0.5 * dt_s * k1
    k2 = ode(y2)
    y3 = x + 0.5 * dt_s * k2
    k3 = ode(y3)
    y4 = x + dt_s * k3
    k4 = ode(y4)
    x_next = x + dt_s / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    cost = dt_s / 6.0 * (
        cost_rate(x, u) + 2.0 * cost_rate(y2, u) + 2.0 * cost_rate(y3, u) + cost_rate(y4, u)
    )
    return ca.Function("F", [x, u], [x_next, cost], ["x", "u"], ["x_next", "cost"])


def fly_numpy(alpha0_rad: float, elevator_rad: np.ndarray, dt_s: float):
    """Open-loop check outside CasADi: the same RK4 on floats, returns (x history, J)."""
    x = np.array([alpha0_rad, 0.0, 0.0])
    xs, total = [x.copy()], 0.0
    for u in elevator_rad:
        k1 = np.array(f8_derivative(x, u))
        y2 = x + 0.5 * dt_s * k1
        k2 = np.array(f8_derivative(y2, u))
        y3 = x + 0.5 * dt_s * k2
        k3 = np.array(f8_derivative(y3, u))
        y4 = x + dt_s * k3
        k4 = np.array(f8_derivative(y4, u))
        c = cost_rate(x, u) + 2 * cost_rate(y2, u) + 2 * cost_rate(y3, u) + cost_rate(y4, u)
        total += dt_s / 6.0 * c
        x = x + dt_s / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        xs.append(x.copy())
    return np.array(xs), total


# ---------------------------------------------------------------------------------------
# 3. The transcription: decision variables [X_0..X_N, U_0..U_{N-1}], defects as g = 0
# ---------------------------------------------------------------------------------------
class Transcription:
    """One NLP per horizon, reused for every alpha0 (only the bounds of X_0 change)."""

    def __init__(self, spec: dict, horizon_s: float, verbose: bool = False):
        self.dt_s = float(spec["dt_s"])
        self.n = int(round(horizon_s / self.dt_s))
        self.limit_rad = math.radians(spec["elevator_limit_deg"])
        div = spec["divergence"]
        self.box = np.radians([div["alpha_deg"], div["theta_deg"], div["pitch_rate_deg_s"]])
        n = self.n
        X = ca.MX.sym("X", 3, n + 1)
        U = ca.MX.sym("U", 1, n)
        step = rk4_interval(self.dt_s).map(n)
        x_next, cost = step(X[:, :n], U)
        nlp = {"x": ca.veccat(X, U), "f": ca.sum2(cost), "g": ca.vec(x_next - X[:, 1:])}
        opts = {
            "ipopt.linear_solver": "mumps",
            "ipopt.tol": 1e-10,
            "ipopt.max_iter": 500,
            "ipopt.print_level": 5 if verbose else 0,
            "print_time": False,
        }
        self.solver = ca.nlpsol("ocp", "ipopt", nlp, opts)
        self.n_x = 3 * (n + 1)

    def bounds(self, alpha0_rad: float):
        n = self.n
        lbX = np.tile(-self.box[:, None], (1, n + 1))
        ubX = np.tile(self.box[:, None], (1, n + 1))
        lbX[:, 0] = ubX[:, 0] = [alpha0_rad, 0.0, 0.0]
        lbX[:, n] = ubX[:, n] = 0.0
        lbU = np.full(n, -self.limit_rad)
        ubU = np.full(n, self.limit_rad)
        lbx = np.concatenate([lbX.ravel(order="F"), lbU])
        ubx = np.concatenate([ubX.ravel(order="F"), ubU])
        return lbx, ubx

    def initial_guess(self, alpha0_rad: float) -> np.ndarray:
        # Straight line in alpha to trim, the elevator nose-down: IPOPT takes it from there.
        n = self.n
        X = np.zeros((3, n + 1))
        X[0] = np.linspace(alpha0_rad, 0.0, n + 1)
        return np.concatenate([X.ravel(order="F"), np.full(n, 0.1)])

    def solve(self, alpha0_rad: float, guess: np.ndarray | None = None) -> dict:
        lbx, ubx = self.bounds(alpha0_rad)
        x0 = self.initial_guess(alpha0_rad) if guess is None else guess
        x0 = np.clip(x0, lbx, ubx)
        g0 = np.zeros(3 * self.n)
        started = time.perf_counter()
        sol = self.solver(x0=x0, lbx=lbx, ubx=ubx, lbg=g0, ubg=g0)
        stats = self.solver.stats()
        w = np.asarray(sol["x"]).ravel()
        X = w[: self.n_x].reshape((3, self.n + 1), order="F")
        U = w[self.n_x :]
        defect = float(np.max(np.abs(np.asarray(sol["g"])))) if self.n else 0.0
        return {
            "feasible": bool(stats["success"]) and defect < 1e-8,
            "status": stats["return_status"],
            "iterations": int(stats["iter_count"]),
            "solve_s": time.perf_counter() - started,
            "cost": float(sol["f"]),
            "X": X,
            "U": U,
            "w": w,
        }

    def resample(self, other: Transcription, solution: dict) -> np.ndarray:
        """A warm start for this (longer) horizon from a shorter one's solution: trim after."""
        X = np.zeros((3, self.n + 1))
        U = np.zeros(self.n)
        m = min(other.n, self.n)
        X[:, : m + 1] = solution["X"][:, : m + 1]
        U[:m] = solution["U"][:m]
        return np.concatenate([X.ravel(order="F"), U])


# ---------------------------------------------------------------------------------------
# 4. Main: the table's alpha0s, warm-started in order, then the feasibility bisection
# ---------------------------------------------------------------------------------------
def write_json_atomically(path: Path, payload: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(payload, f, indent=1)
            f.write("\n")
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    spec = load_spec(args.spec)
    started = time.perf_counter()
    ocp = Transcription(spec, args.horizon_s, args.verbose)
    check = Transcription(spec, args.check_horizon_s, args.verbose) if args.check_horizon_s else None
    dt_s = ocp.dt_s

    solutions, guess = [], None
    for alpha0_deg in sorted(args.alpha0_deg):
        alpha0 = math.radians(alpha0_deg)
        sol = ocp.solve(alpha0, guess)
        if not sol["feasible"]:
            sol = ocp.solve(alpha0, None)  # a cold start before giving up
        entry = {
            "alpha0_deg": alpha0_deg,
            "feasible": sol["feasible"],
            "status": sol["status"],
            "iterations": sol["iterations"],
            "solve_s": round(sol["solve_s"], 3),
        }
        if sol["feasible"]:
            guess = sol["w"]
            _, j_numpy = fly_numpy(alpha0, sol["U"], dt_s)
            entry["cost"] = sol["cost"]
            entry["cost_numpy_replay"] = j_numpy
            if check is not None:
                longer = check.solve(alpha0, check.resample(ocp, sol))
                entry["cost_check_horizon"] = longer["cost"] if longer["feasible"] else None
            entry["elevator_rad"] = sol["U"].tolist()
            entry["alpha_rad"] = sol["X"][0].tolist()
            entry["theta_rad"] = sol["X"][1].tolist()
            entry["pitch_rate_rad_s"] = sol["X"][2].tolist()
            print(
                f"alpha0 {alpha0_deg:6.2f} deg: J* = {sol['cost']:.8f} "
                f"(numpy replay {j_numpy:.8f}, T={args.check_horizon_s or '-'} s: "
                f"{entry.get('cost_check_horizon')}), {sol['iterations']} it, "
                f"{sol['solve_s']:.2f} s",
                flush=True,
            )
        else:
            print(f"alpha0 {alpha0_deg:6.2f} deg: infeasible ({sol['status']})", flush=True)
        solutions.append(entry)

    limit = None
    if not args.no_limit:
        # Bisection on "x(T) = 0 is reachable"; each solve warm-starts from the last
        # feasible one (a nearby alpha0), which is what keeps IPOPT on the right branch.
        lo, hi = args.limit_bracket_deg
        lo_sol = ocp.solve(math.radians(lo), guess)
        if not lo_sol["feasible"]:
            lo_sol = ocp.solve(math.radians(lo), None)
        hi_sol = ocp.solve(math.radians(hi), lo_sol["w"] if lo_sol["feasible"] else None)
        if not lo_sol["feasible"] or hi_sol["feasible"]:
            raise SystemExit(
                f"--limit-bracket-deg {lo} {hi} does not bracket the limit: "
                f"feasible at {lo}: {lo_sol['feasible']}, at {hi}: {hi_sol['feasible']}"
            )
        best, trials = lo_sol, []
        while hi - lo > args.limit_resolution_deg * 0.5:
            mid = 0.5 * (lo + hi)
            sol = ocp.solve(math.radians(mid), best["w"])
            trials.append({"alpha0_deg": mid, "feasible": sol["feasible"], "status": sol["status"]})
            print(f"  limit bisection {mid:.4f} deg: {sol['status']}", flush=True)
            if sol["feasible"]:
                lo, best = mid, sol
            else:
                hi = mid
        limit = {
            "alpha0_deg": math.floor(lo / args.limit_resolution_deg) * args.limit_resolution_deg,
            "largest_feasible_deg": lo,
            "smallest_infeasible_deg": hi,
            "resolution_deg": args.limit_resolution_deg,
            "peak_alpha_deg_at_limit": math.degrees(float(best["X"][0].max())),
            "trials": trials,
        }
        print(f"feasibility limit: {limit['alpha0_deg']:.2f} deg (infeasible at {hi:.4f})")

    payload = {
        "spec": spec["id"],
        "dt_s": dt_s,
        "horizon_s": args.horizon_s,
        "check_horizon_s": args.check_horizon_s or None,
        "elevator_limit_deg": spec["elevator_limit_deg"],
        "divergence_box_deg": spec["divergence"],
        "solutions": solutions,
        "feasibility_limit": limit,
        "wall_s": round(time.perf_counter() - started, 2),
    }
    write_json_atomically(args.out, payload)
    print(f"wrote {args.out} in {payload['wall_s']} s")
    return payload


if __name__ == "__main__":
    main(sys.argv[1:])
