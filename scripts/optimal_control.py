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

It then finds the largest alpha0 for which x(T) = 0 is reachable at all under the
elevator limit without leaving the protocol's divergence box (one NLP with alpha0 free
and maximised, checked at 0.01 deg): the physical limit of every controller's recovery
envelope. The same limit without the box is reported beside it.

    python scripts/optimal_control.py --out results/optimal.json
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the same parser, from PyPI
    import tomli as tomllib

import casadi as ca
import numpy as np
from common import COST_GRID_DEG, PAPER_ALPHA0_DEG, ROOT, write_json_atomically

Q_WEIGHT, R_WEIGHT = 0.25, 1.0
STATE_DECIMATION = 10
BOX_MARGIN_RAD = 1e-4


# ---------------------------------------------------------------------------------------
# 1. Arguments and the env spec (the one source of truth for dt, the limit, the box)
# ---------------------------------------------------------------------------------------
def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--spec", type=Path, default=ROOT / "envs" / "F8Stall-v0.toml")
    p.add_argument(
        "--alpha0-deg",
        type=float,
        nargs="+",
        default=sorted({*PAPER_ALPHA0_DEG, *COST_GRID_DEG}),
        help="initial alpha0s, deg (the table's and the report's cost grid)",
    )
    p.add_argument(
        "--horizon-s", type=float, default=None, help="optimisation horizon T (the spec's: 30 s)"
    )
    p.add_argument(
        "--check-horizon-s",
        type=float,
        default=None,
        help="solve again on this longer horizon to check that T settles (T + 10 s; 0: skip)",
    )
    p.add_argument("--limit-resolution-deg", type=float, default=0.01)
    p.add_argument("--no-limit", action="store_true", help="skip the feasibility limit")
    p.add_argument(
        "--no-unboxed-limit",
        action="store_true",
        help="skip the limit without the divergence box (reported for reference only)",
    )
    p.add_argument("--out", type=Path, default=ROOT / "results" / "optimal.json")
    p.add_argument("--verbose", action="store_true", help="IPOPT's own iteration log")
    args = p.parse_args(argv)
    args.spec_table = load_spec(args.spec)
    if args.horizon_s is None:
        args.horizon_s = float(args.spec_table["horizon_s"])
    if args.check_horizon_s is None:
        args.check_horizon_s = args.horizon_s + 10.0
    if not args.horizon_s > 0:
        p.error(f"--horizon-s must be > 0, got {args.horizon_s}")
    if args.check_horizon_s and args.check_horizon_s <= args.horizon_s:
        p.error(f"--check-horizon-s ({args.check_horizon_s}) must exceed --horizon-s or be 0")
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
    cost = (
        dt_s
        / 6.0
        * (cost_rate(x, u) + 2.0 * cost_rate(y2, u) + 2.0 * cost_rate(y3, u) + cost_rate(y4, u))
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
    """The NLP of one horizon, reused for every alpha0 (only the bounds of X_0 change):
    min J subject to the RK4 defects, |u| <= limit, the divergence box and x(T) = 0.
    ``max_alpha0`` is the same transcription with alpha0 free and maximised."""

    def __init__(self, spec: dict, horizon_s: float, verbose: bool = False):
        self.dt_s = float(spec["dt_s"])
        self.n = int(round(horizon_s / self.dt_s))
        self.limit_rad = math.radians(spec["elevator_limit_deg"])
        div = spec["divergence"]
        # The divergence box, 1e-4 rad inside: at the limit the optimum rides the box, and
        # the plant replaying u* open loop must not cross it on rounding.
        box = np.radians([div["alpha_deg"], div["theta_deg"], div["pitch_rate_deg_s"]])
        self.box = box - BOX_MARGIN_RAD
        n = self.n
        X = ca.MX.sym("X", 3, n + 1)
        U = ca.MX.sym("U", 1, n)
        step = rk4_interval(self.dt_s).map(n)
        x_next, cost = step(X[:, :n], U)
        J = ca.sum2(cost)
        w = ca.veccat(X, U)
        g = ca.vec(x_next - X[:, 1:])
        opts = {
            "ipopt.linear_solver": "mumps",
            "ipopt.tol": 1e-10,
            "ipopt.max_iter": 500,
            "ipopt.print_level": 5 if verbose else 0,
            "print_time": False,
        }
        self.solver = ca.nlpsol("ocp", "ipopt", {"x": w, "f": J, "g": g}, opts)
        # The largest alpha0 from which x(T) = 0 is reachable, as one NLP: alpha0 is a
        # decision variable. The 1e-6 J picks one control among the many at the limit
        # (it moves the optimum by far less than 0.01 deg).
        self.stretcher = ca.nlpsol(
            "max_alpha0", "ipopt", {"x": w, "f": -X[0, 0] + 1e-6 * J, "g": g}, opts
        )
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

    def _run(self, solver, alpha0_rad: float, guess: np.ndarray | None) -> dict:
        lbx, ubx = self.bounds(alpha0_rad)
        return self._run_bounds(
            solver, lbx, ubx, self.initial_guess(alpha0_rad) if guess is None else guess
        )

    def _run_bounds(self, solver, lbx: np.ndarray, ubx: np.ndarray, guess: np.ndarray) -> dict:
        x0 = np.clip(guess, lbx, ubx)
        g0 = np.zeros(3 * self.n)
        started = time.perf_counter()
        sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=g0, ubg=g0)
        stats = solver.stats()
        w = np.asarray(sol["x"]).ravel()
        X = w[: self.n_x].reshape((3, self.n + 1), order="F")
        U = w[self.n_x :]
        defect = float(np.max(np.abs(np.asarray(sol["g"]))))
        return {
            "success": bool(stats["success"]) and defect < 1e-8,
            "status": stats["return_status"],
            "iterations": int(stats["iter_count"]),
            "solve_s": time.perf_counter() - started,
            "cost": float(sol["f"]),
            "X": X,
            "U": U,
            "w": w,
        }

    def solve(self, alpha0_rad: float, guess: np.ndarray | None = None) -> dict:
        sol = self._run(self.solver, alpha0_rad, guess)
        sol["feasible"] = sol["success"]
        return sol

    def max_alpha0(self, guess: np.ndarray) -> dict:
        lbx, ubx = self.bounds(0.0)
        lbx[0], ubx[0] = 0.0, self.box[0]
        sol = self._run_bounds(self.stretcher, lbx, ubx, guess)
        sol["alpha0_deg"] = math.degrees(float(sol["X"][0, 0]))
        return sol

    def resample(self, other: Transcription, solution: dict) -> np.ndarray:
        """A warm start for this (longer) horizon from a shorter one's solution: trim after."""
        X = np.zeros((3, self.n + 1))
        U = np.zeros(self.n)
        m = min(other.n, self.n)
        X[:, : m + 1] = solution["X"][:, : m + 1]
        U[:m] = solution["U"][:m]
        return np.concatenate([X.ravel(order="F"), U])


# ---------------------------------------------------------------------------------------
# 4. Main: the table's alpha0s, warm-started in order, then the feasibility limit
# ---------------------------------------------------------------------------------------
def feasibility_limit(ocp: Transcription, resolution_deg: float, guess: np.ndarray) -> dict:
    """The largest alpha0 (theta0 = q0 = 0) from which x(T) = 0 is reachable.

    Solved as one NLP (maximise alpha0 over the transcription with alpha0 free),
    warm-started from a solution near the limit, then checked at the resolution: the
    pinned min-J problem must solve at the limit rounded down. (Bisection on the
    pinned problem's success finds the same number, but each infeasible side costs
    IPOPT hundreds of restoration iterations.)
    """
    top = ocp.max_alpha0(guess)
    if not top["success"]:
        raise SystemExit(f"the max-alpha0 NLP did not converge: {top['status']}")
    limit_deg = math.floor(top["alpha0_deg"] / resolution_deg) * resolution_deg
    below = ocp.solve(math.radians(limit_deg), top["w"])
    if not below["feasible"]:
        raise SystemExit(
            f"the max-alpha0 NLP says {top['alpha0_deg']:.4f} deg, but min J from "
            f"{limit_deg:.2f} deg does not solve ({below['status']})"
        )
    return {
        "alpha0_deg": round(limit_deg, 6),
        "max_alpha0_deg": top["alpha0_deg"],
        "resolution_deg": resolution_deg,
        "cost_at_limit": below["cost"],
        "iterations": top["iterations"],
        "solve_s": round(top["solve_s"], 3),
        "peak_alpha_deg_at_limit": math.degrees(float(top["X"][0].max())),
        "peak_abs_theta_deg_at_limit": math.degrees(float(np.abs(top["X"][1]).max())),
        "peak_abs_pitch_rate_deg_s_at_limit": math.degrees(float(np.abs(top["X"][2]).max())),
    }


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    spec = args.spec_table
    started = time.perf_counter()
    ocp = Transcription(spec, args.horizon_s, args.verbose)
    check = (
        Transcription(spec, args.check_horizon_s, args.verbose) if args.check_horizon_s else None
    )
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
            if check is not None and alpha0_deg in PAPER_ALPHA0_DEG:
                longer = check.solve(alpha0, check.resample(ocp, sol))
                entry["cost_check_horizon"] = longer["cost"] if longer["feasible"] else None
            # u* in full (the report flies it through the plant again); the states
            # every 0.1 s, for reference.
            entry["elevator_rad"] = sol["U"].tolist()
            entry["states_every"] = STATE_DECIMATION
            entry["alpha_rad"] = np.round(sol["X"][0, ::STATE_DECIMATION], 9).tolist()
            entry["theta_rad"] = np.round(sol["X"][1, ::STATE_DECIMATION], 9).tolist()
            entry["pitch_rate_rad_s"] = np.round(sol["X"][2, ::STATE_DECIMATION], 9).tolist()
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

    limit = unboxed = None
    if not args.no_limit:
        if guess is None:
            raise SystemExit("the feasibility limit needs a solved alpha0 to start from")
        # Continuation towards the limit: a warm start near it keeps the max-alpha0 NLP
        # to a few dozen iterations.
        near = guess
        for alpha0_deg in (36.0, 37.0, 37.5, 38.0):
            if alpha0_deg > max(args.alpha0_deg):
                sol = ocp.solve(math.radians(alpha0_deg), near)
                if sol["feasible"]:
                    near = sol["w"]
        guess = near
        limit = feasibility_limit(ocp, args.limit_resolution_deg, guess)
        print(
            f"feasibility limit: {limit['alpha0_deg']:.2f} deg "
            f"(NLP max {limit['max_alpha0_deg']:.4f} deg, {limit['solve_s']} s)",
            flush=True,
        )
    if not args.no_limit and not args.no_unboxed_limit:
        # The same without the divergence box: the aircraft then loops (theta past
        # 360 deg), which the protocol counts as diverged, but it is the number the
        # model alone allows.
        free = {**spec, "divergence": {k: 1e4 for k in spec["divergence"]}}
        unboxed = feasibility_limit(
            Transcription(free, args.horizon_s), args.limit_resolution_deg, guess
        )
        print(f"  without the divergence box: {unboxed['alpha0_deg']:.2f} deg", flush=True)

    payload = {
        "spec": spec["id"],
        "dt_s": dt_s,
        "horizon_s": args.horizon_s,
        "check_horizon_s": args.check_horizon_s or None,
        "elevator_limit_deg": spec["elevator_limit_deg"],
        "divergence_box_deg": spec["divergence"],
        "solutions": solutions,
        "feasibility_limit": limit,
        "feasibility_limit_without_box": unboxed,
        "wall_s": round(time.perf_counter() - started, 2),
    }
    write_json_atomically(args.out, payload)
    print(f"wrote {args.out} in {payload['wall_s']} s")
    return payload


if __name__ == "__main__":
    main(sys.argv[1:])
