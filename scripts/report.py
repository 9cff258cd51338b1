#!/usr/bin/env python3
"""The comparison report: every controller through the stall-recovery protocol.

Controllers: the linear (LQR), 2nd- and 3rd-order Garrard-Jordan laws, the adaptive
critic trained by ``ac-train``, each stable-baselines3 agent and seed found under
``--runs``, and the optimal open-loop control of ``scripts/optimal_control.py``. Each is
flown from alpha0 = 25.69, 25.99, 27, 30, 35 deg (theta0 = q0 = 0) and from its own
envelope (the largest alpha0 it recovers from), and the report writes

    <out>/table.md, <out>/table.csv     the protocol's metrics, J over the optimum,
                                        envelope, training wall time and env steps
    <out>/report.json                   the same, and the envelopes, for programs
    <out>/figures/alpha0_<a>.png        alpha, theta, q, elevator against time and J
    <out>/figures/envelope.png          the envelopes beside the optimum's limit
    <out>/figures/cost_vs_alpha0.png    J against alpha0

Policies other than the native laws are flown N at a time in the native vector env
(one batched ``predict`` per control interval), with the same protocol metrics as
``f8stall.run_protocol`` (the vector env steps each plant exactly as ``F8StallEnv``).

    python scripts/report.py --runs runs/ --ac-policy runs/ac/policy.json \
        --optimal results/optimal.json --out results/
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from common import (
    COST_GRID_DEG,
    PAPER_ALPHA0_DEG,
    ROOT,
    write_atomically,
    write_json_atomically,
    write_text_atomically,
)

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import f8stall  # noqa: E402
from f8stall.vector import F8StallVectorEnv  # noqa: E402

ENV_ID = "F8Stall-v0"
METRICS = (
    "recovered",
    "cost",
    "recovery_time_s",
    "peak_alpha_deg",
    "altitude_loss_m",
    "peak_elevator_deg",
)
SCAN_STEP_DEG, MAX_ALPHA0_DEG, RESOLUTION_DEG = 0.05, 45.0, 0.01


# ---------------------------------------------------------------------------------------
# 1. Controllers: anything with an SB3-style predict, plus what the table needs about it
# ---------------------------------------------------------------------------------------
@dataclass
class Controller:
    name: str
    kind: str  # "classical", "adaptive critic", "sb3", "optimal"
    policy: Any = None
    train_wall_s: float | None = None
    env_steps: int | None = None
    envelope_deg: float | None = None
    # The optimal open loop exists per alpha0 only: alpha0 -> elevator sequence (rad).
    open_loop: dict[float, np.ndarray] = field(default_factory=dict)


class OpenLoopPolicy:
    """u*(t) of the optimal control, played back step by step (one episode at a time)."""

    def __init__(self, elevator_rad: np.ndarray, elevator_limit_deg: float):
        self.action = np.asarray(elevator_rad) / math.radians(elevator_limit_deg)
        self.k = 0

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        if episode_start is not None and np.any(episode_start):
            self.k = 0
        a = self.action[self.k] if self.k < len(self.action) else 0.0
        self.k += 1
        n = np.asarray(observation).reshape(-1, np.asarray(observation).shape[-1]).shape[0]
        # float64: the env takes it as is, so u* reaches the plant unrounded.
        return np.full((n, 1), a, dtype=np.float64), state


class NormalizedObsPolicy:
    """An SB3 model trained behind VecNormalize(norm_obs=True): normalise, then predict."""

    def __init__(self, model: Any, vecnormalize: Any):
        self.model, self.vecnormalize = model, vecnormalize

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = self.vecnormalize.normalize_obs(np.asarray(observation))
        return self.model.predict(obs, state, episode_start, deterministic)


def classical_controllers() -> list[Controller]:
    names = {"linear": "linear (LQR)", "2nd order": "2nd order", "3rd order": "3rd order"}
    out = []
    for p in f8stall.classical_policies():
        out.append(Controller(names.get(p.name, p.name), "classical", p, 0.0, 0))
    return out


def sb3_controllers(runs_dir: Path) -> list[Controller]:
    """Every runs/<algo>/seed<k>/run.json with its model.zip."""
    import importlib

    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    # Small batches: torch's thread pool only costs here (and 2 cores are shared).
    torch.set_num_threads(1)

    sys.path.insert(0, str(ROOT / "scripts"))
    from train_sb3 import ALGORITHMS

    found = []
    for record_path in sorted(Path(runs_dir).glob("*/seed*/run.json")):
        record = json.loads(record_path.read_text())
        algo = record["algo"]
        if algo not in ALGORITHMS:
            raise ValueError(f"{record_path}: unknown algorithm {algo!r}")
        module, cls_name = ALGORITHMS[algo]
        cls = getattr(importlib.import_module(module), cls_name)
        model = cls.load(record_path.parent / record["model"], device="cpu")
        policy: Any = model
        if record.get("vecnormalize"):
            vn = VecNormalize.load(
                str(record_path.parent / record["vecnormalize"]),
                _DummyVec(model.observation_space, model.action_space),
            )
            if vn.norm_obs:
                policy = NormalizedObsPolicy(model, vn)
        found.append(
            Controller(
                f"{algo.upper()} seed {record['seed']}",
                "sb3",
                policy,
                record["wall_s"],
                record["env_steps"],
            )
        )
    return found


class _DummyVec:
    """Just enough of a VecEnv for VecNormalize.load to attach its statistics to."""

    def __init__(self, observation_space, action_space):
        self.observation_space, self.action_space, self.num_envs = (
            observation_space,
            action_space,
            1,
        )
        self.render_mode = None

    def get_attr(self, name, indices=None):
        return [None]


class AcTrainCli:
    """The adaptive critic flown by the ``ac-train`` binary itself (``eval --json`` for the
    metrics and the envelope, ``simulate --csv`` for the time histories): the route when
    ``f8stall.load_policy`` is not there to fly it from Python."""

    def __init__(self, binary: Path, policy_path: Path):
        self.binary, self.policy_path = Path(binary), Path(policy_path)
        if not self.binary.is_file():
            raise SystemExit(
                f"{self.binary}: no ac-train binary (cargo build --release -p ac-train)"
            )

    def _run(self, *args: str) -> str:
        cmd = [str(self.binary), *args]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed: {done.stderr.strip()}")
        return done.stdout

    def _row(self, alpha0_deg: list[float]) -> dict:
        alphas = ",".join(repr(float(a)) for a in alpha0_deg)
        table = json.loads(
            self._run("eval", "--policy", str(self.policy_path), "--alpha0-deg", alphas, "--json")
        )
        classical = {"linear", "2nd order", "3rd order"}
        rows = [r for r in table["rows"] if r["controller"] not in classical]
        if len(rows) != 1:
            raise SystemExit(f"ac-train eval: expected one adaptive-critic row, got {rows}")
        return rows[0]

    def envelope(self) -> dict:
        return self._row([PAPER_ALPHA0_DEG[0]])["envelope"]

    def metrics(self, alpha0_deg: list[float]) -> list[dict]:
        return [dict(cell) for cell in self._row(alpha0_deg)["cells"]]

    def history(self, alpha0_deg: float, tmp_dir: Path) -> dict:
        path = Path(tmp_dir) / f"ac_{alpha0_deg:g}.csv"
        self._run(
            "simulate",
            "--policy",
            str(self.policy_path),
            "--alpha0-deg",
            repr(float(alpha0_deg)),
            "--csv",
            str(path),
        )
        data = np.genfromtxt(path, delimiter=",", names=True)
        path.unlink()
        return {
            "t_s": data["t_s"],
            "alpha_deg": data["alpha_deg"],
            "theta_deg": data["theta_deg"],
            "q_deg_s": data["pitch_rate_deg_s"],
            "elevator_deg": data["elevator_deg"],
        }


def adaptive_critic_controller(
    policy_path: Path, train_json: Path | None, binary: Path
) -> Controller:
    if hasattr(f8stall, "load_policy"):
        policy: Any = f8stall.load_policy(str(policy_path))
    else:
        policy = AcTrainCli(binary, policy_path)
    wall_s = steps = None
    if train_json is not None and train_json.is_file():
        meta = json.loads(train_json.read_text())
        wall_s, steps = meta.get("wall_s"), meta.get("env_steps")
    return Controller("adaptive critic", "adaptive critic", policy, wall_s, steps)


# ---------------------------------------------------------------------------------------
# 2. Flying: native laws by the crate's protocol, the rest N at a time in the vector env
# ---------------------------------------------------------------------------------------
def _is_native(policy: Any) -> bool:
    return isinstance(policy, (f8stall.NativePolicy, f8stall.NativeController))


def fly_batch(policy: Any, alpha0_deg: list[float], history: bool = False) -> list[dict]:
    """The protocol from each alpha0 (theta0 = q0 = 0): metrics, and optionally the time
    history (t_s, alpha/theta/q in deg, elevator in deg)."""
    n = len(alpha0_deg)
    venv = F8StallVectorEnv(num_envs=n, env_id=ENV_ID)
    venv.reset(seed=0)
    for i, a in enumerate(alpha0_deg):
        mask = np.zeros(n, dtype=np.bool_)
        mask[i] = True
        obs, _ = venv.reset(options={"alpha0_deg": float(a), "reset_mask": mask})
    done = np.zeros(n, dtype=np.bool_)
    results: list[dict | None] = [None] * n
    dt = venv.plant_spec.dt_s
    traces = [[] for _ in range(n)] if history else None
    episode_start = np.ones(n, dtype=np.bool_)
    state = None
    while not done.all():
        if history:
            states = venv.states
        action, state = policy.predict(
            obs, state=state, episode_start=episode_start, deterministic=True
        )
        episode_start[:] = False
        obs, _, terminated, truncated, info = venv.step(np.asarray(action))
        if history:
            for i in np.flatnonzero(~done):
                s = states[i]
                traces[i].append((s[0], s[1], s[2], info["elevator_deg"][i]))
        for i in np.flatnonzero((terminated | truncated) & ~done):
            m = {k: _py(info[k][i]) for k in info if not k.startswith("_") and info["_" + k][i]}
            results[i] = m
            done[i] = True
            if history:
                # The final state closes the history, with the last elevator held.
                # (NEXT_STEP autoreset: the plant still holds the ended episode's state.)
                s = venv.states[i]
                traces[i].append((s[0], s[1], s[2], traces[i][-1][3]))
    venv.close()
    out = []
    for i in range(n):
        r = dict(results[i])
        if history:
            tr = np.array(traces[i], dtype=np.float64)
            r["history"] = {
                "t_s": np.arange(len(tr)) * dt,
                "alpha_deg": np.degrees(tr[:, 0]),
                "theta_deg": np.degrees(tr[:, 1]),
                "q_deg_s": np.degrees(tr[:, 2]),
                "elevator_deg": tr[:, 3],
            }
        out.append(r)
    return out


def _py(v: Any) -> Any:
    return v.item() if isinstance(v, np.generic) else v


def fly(controller: Controller, alpha0_deg: list[float], history: bool) -> list[dict]:
    """The protocol's metrics from each alpha0 (None where there are none), a missing
    recovery time as None (the tables' "-", JSON's null)."""
    return [
        m if m is None or not _nan(m.get("recovery_time_s")) else {**m, "recovery_time_s": None}
        for m in _fly(controller, alpha0_deg, history)
    ]


def _nan(v: Any) -> bool:
    return isinstance(v, float) and math.isnan(v)


def _fly(controller: Controller, alpha0_deg: list[float], history: bool) -> list[dict]:
    if controller.kind == "optimal":
        out = []
        for a in alpha0_deg:
            u = controller.open_loop.get(round(a, 6))
            if u is None:
                out.append(None)
                continue
            limit_deg = f8stall.Spec.builtin(ENV_ID).elevator_limit_deg
            out.append(fly_batch(OpenLoopPolicy(u, limit_deg), [a], history)[0])
        return out
    policy = controller.policy
    if isinstance(policy, AcTrainCli):
        out = policy.metrics(alpha0_deg)
        if history:
            with tempfile.TemporaryDirectory() as tmp:
                for a, m in zip(alpha0_deg, out, strict=True):
                    m["history"] = policy.history(a, Path(tmp))
        return out
    if _is_native(policy):
        out = []
        for a in alpha0_deg:
            if history:
                metrics, h = f8stall.simulate(policy, alpha0_deg=a)
                metrics = dict(metrics)
                metrics["history"] = {
                    "t_s": np.asarray(h["t_s"]),
                    "alpha_deg": np.degrees(h["alpha"]),
                    "theta_deg": np.degrees(h["theta"]),
                    "q_deg_s": np.degrees(h["q"]),
                    "elevator_deg": np.degrees(h["elevator_rad"]),
                }
                out.append(metrics)
            else:
                out.append(dict(f8stall.run_protocol(policy, alpha0_deg=a)))
        return out
    if history:
        return fly_batch(policy, alpha0_deg, history)
    return [dict(m) for m in f8stall.run_protocols(policy, list(alpha0_deg), env_id=ENV_ID)]


def envelope(controller: Controller) -> dict:
    """The top of the interval of alpha0 from 0 up that recovers: the crate's one
    envelope search (``f8stall.envelope``), for native and Python policies alike."""
    policy = controller.policy
    if isinstance(policy, AcTrainCli):
        return policy.envelope()
    return dict(
        f8stall.envelope(
            policy,
            env_id=ENV_ID,
            max_alpha0_deg=MAX_ALPHA0_DEG,
            scan_step_deg=SCAN_STEP_DEG,
            resolution_deg=RESOLUTION_DEG,
        )
    )


# ---------------------------------------------------------------------------------------
# 3. The optimum: J* at the table's alpha0s (from the JSON) and at any other (solved here)
# ---------------------------------------------------------------------------------------
class Optimum:
    def __init__(self, path: Path):
        self.data = json.loads(Path(path).read_text())
        self.cost = {}
        self.elevator = {}
        for s in self.data["solutions"]:
            if s["feasible"]:
                key = round(s["alpha0_deg"], 6)
                self.cost[key] = s["cost"]
                self.elevator[key] = np.asarray(s["elevator_rad"])
        limit = self.data.get("feasibility_limit") or {}
        self.limit_deg = limit.get("alpha0_deg")
        self._ocp = None

    def at(self, alpha0_deg: float, solve: bool = True) -> float | None:
        """J* from alpha0: from the JSON, else (``solve``) solved here."""
        key = round(alpha0_deg, 6)
        if key not in self.cost and solve:
            if self.limit_deg is not None and alpha0_deg > self.limit_deg:
                return None
            self._solve(alpha0_deg)
        return self.cost.get(key)

    def _solve(self, alpha0_deg: float) -> None:
        sys.path.insert(0, str(ROOT / "scripts"))
        import optimal_control as oc

        if self._ocp is None:
            spec = oc.load_spec(ROOT / "envs" / f"{ENV_ID}.toml")
            self._ocp = oc.Transcription(spec, self.data["horizon_s"])
            self._last = None
        sol = self._ocp.solve(math.radians(alpha0_deg), self._last)
        if not sol["feasible"] and self._last is not None:
            sol = self._ocp.solve(math.radians(alpha0_deg))
        if sol["feasible"]:
            key = round(alpha0_deg, 6)
            self.cost[key] = sol["cost"]
            self.elevator[key] = sol["U"]
            self._last = sol["w"]


# ---------------------------------------------------------------------------------------
# 4. Tables and figures
# ---------------------------------------------------------------------------------------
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


def markdown_table(rows: list[dict]) -> str:
    head = "| " + " | ".join(COLUMNS) + " |\n| " + " | ".join("---" for _ in COLUMNS) + " |\n"
    body = "".join("| " + " | ".join(_fmt(r[c]) for c in COLUMNS) + " |\n" for r in rows)
    return head + body


def csv_table(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: ("" if r[c] is None else r[c]) for c in COLUMNS})
    return buf.getvalue()


def save_figure(fig, path: Path) -> None:
    write_atomically(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    plt.close(fig)


def _style(controllers: list[Controller]) -> dict[str, dict]:
    palette = plt.get_cmap("tab10")
    styles, seen = {}, {}
    for c in controllers:
        family = c.name.split(" seed ")[0]
        if family not in seen:
            seen[family] = len(seen)
        k = sum(1 for n in styles if n.split(" seed ")[0] == family)
        styles[c.name] = {
            "color": "black" if c.kind == "optimal" else palette(seen[family] % 10),
            # The optimum dashed: near-optimal controllers show beneath it.
            "linestyle": "--" if c.kind == "optimal" else ("-", "--", ":", "-.")[k % 4],
            "linewidth": 2.0 if c.kind in ("optimal", "adaptive critic") else 1.2,
        }
    return styles


def figure_alpha0(alpha0: float, flown: list[tuple[Controller, dict]], styles, path: Path):
    """The paper's form: alpha, theta, q and the elevator against time, and each J."""
    fig, axes = plt.subplots(5, 1, figsize=(8, 13))
    panels = (
        ("alpha_deg", "alpha (deg)"),
        ("theta_deg", "theta (deg)"),
        ("q_deg_s", "q (deg/s)"),
        ("elevator_deg", "elevator (deg)"),
    )
    t_max = 10.0
    for ax, (key, label) in zip(axes[:4], panels, strict=True):
        for c, r in flown:
            h = r["history"]
            keep = h["t_s"] <= t_max
            ax.plot(h["t_s"][keep], h[key][keep], label=c.name, **styles[c.name])
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[3].axhline(25.0, color="grey", lw=0.8, ls=":")
    axes[3].axhline(-25.0, color="grey", lw=0.8, ls=":")
    axes[3].set_xlabel("t (s)")
    axes[0].legend(fontsize=7, ncol=2)
    names = [c.name for c, _ in flown]
    costs = [r["cost"] if r["recovered"] else np.nan for _, r in flown]
    colors = [styles[n]["color"] for n in names]
    axes[4].barh(names, costs, color=colors)
    for k, (_, r) in enumerate(flown):
        if not r["recovered"]:
            axes[4].text(
                0.01,
                k,
                "not recovered",
                va="center",
                fontsize=7,
                transform=axes[4].get_yaxis_transform(),
            )
    # Bars from 0 on a linear axis: near-equal costs look equal, and the rows of
    # controllers that did not recover (NaN bars) keep their place on the axis.
    axes[4].set_xlim(left=0.0)
    axes[4].set_ylim(-0.5, len(names) - 0.5)
    axes[4].set_xlabel("J (recovered only)")
    axes[4].tick_params(axis="y", labelsize=7)
    fig.suptitle(f"F8Stall-v0, alpha0 = {alpha0:g} deg (theta0 = q0 = 0)")
    fig.tight_layout()
    save_figure(fig, path)


def figure_envelope(controllers: list[Controller], optimum: Optimum, styles, path: Path):
    fig, ax = plt.subplots(figsize=(8, 0.4 * len(controllers) + 1.5))
    names = [c.name for c in controllers]
    values = [c.envelope_deg or 0.0 for c in controllers]
    ax.barh(names, values, color=[styles[n]["color"] for n in names])
    for k, v in enumerate(values):
        ax.text(v, k, f" {v:.2f}", va="center", fontsize=8)
    ax.axvline(23.5, color="grey", ls=":", label="stall, 23.5 deg")
    if optimum.limit_deg is not None:
        ax.axvline(optimum.limit_deg, color="black", ls="--", label="optimal-control limit")
    ax.set_xlabel("largest recoverable alpha0 (deg)")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    save_figure(fig, path)


def figure_cost(curves: dict[str, tuple[list, list]], styles, path: Path):
    fig, ax = plt.subplots(figsize=(8, 5))
    for name, (a, j) in curves.items():
        ax.plot(a, j, marker="o", ms=3, label=name, **styles[name])
    ax.set_yscale("log")
    ax.set_xlabel("alpha0 (deg)")
    ax.set_ylabel("J (recovered only)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    save_figure(fig, path)


# ---------------------------------------------------------------------------------------
# 5. Main
# ---------------------------------------------------------------------------------------
def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--runs", type=Path, default=ROOT / "runs", help="SB3 runs (train_sb3.py)")
    p.add_argument("--ac-policy", type=Path, default=None, help="ac-train's policy file")
    p.add_argument("--ac-train-json", type=Path, default=None, help="its wall time and steps")
    p.add_argument("--ac-train-binary", type=Path, default=ROOT / "target" / "release" / "ac-train")
    p.add_argument("--optimal", type=Path, default=ROOT / "results" / "optimal.json")
    p.add_argument("--alpha0-deg", type=float, nargs="+", default=list(PAPER_ALPHA0_DEG))
    p.add_argument("--out", type=Path, default=ROOT / "results")
    args = p.parse_args(argv)
    if not args.optimal.is_file():
        p.error(f"--optimal {args.optimal}: no such file (run scripts/optimal_control.py)")
    if args.ac_policy is not None and not args.ac_policy.is_file():
        p.error(f"--ac-policy {args.ac_policy}: no such file")
    if not args.runs.is_dir():
        p.error(f"--runs {args.runs}: no such directory")
    for a in args.alpha0_deg:
        if not (math.isfinite(a) and 0.0 <= a < 60.0):
            p.error(f"--alpha0-deg {a}: must be in [0, 60)")
    return args


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    started = time.perf_counter()
    optimum = Optimum(args.optimal)

    controllers = classical_controllers()
    if args.ac_policy is not None:
        controllers.append(
            adaptive_critic_controller(args.ac_policy, args.ac_train_json, args.ac_train_binary)
        )
    controllers += sb3_controllers(args.runs)
    optimal = Controller(
        "optimal open loop",
        "optimal",
        train_wall_s=optimum.data.get("wall_s"),
        envelope_deg=optimum.limit_deg,
        open_loop=optimum.elevator,
    )

    # Envelopes first: each controller is also flown from its own.
    for c in controllers:
        c.envelope_deg = envelope(c)["alpha0_deg"]
        print(f"{c.name}: envelope {c.envelope_deg:.2f} deg", flush=True)
    everyone = [*controllers, optimal]
    styles = _style(everyone)

    rows, figures = [], {}
    for c in everyone:
        points = list(args.alpha0_deg)
        if c.envelope_deg and c.kind != "optimal":
            points.append(c.envelope_deg)
        if c.kind == "optimal" and optimum.limit_deg is not None:
            optimum.at(optimum.limit_deg)
            optimal.open_loop = optimum.elevator
            points.append(optimum.limit_deg)
        n_table = len(args.alpha0_deg)
        for k, (a, r) in enumerate(zip(points, fly(c, points, history=True), strict=True)):
            if r is None:
                continue
            j_star = optimum.at(a)
            rows.append(
                {
                    "controller": c.name,
                    "alpha0_deg": round(a, 4),
                    "recovered": bool(r["recovered"]),
                    "J": r["cost"],
                    "J_over_optimum": (r["cost"] / j_star) if (j_star and r["recovered"]) else None,
                    "recovery_time_s": r["recovery_time_s"],
                    "peak_alpha_deg": r["peak_alpha_deg"],
                    "altitude_loss_m": r["altitude_loss_m"],
                    "peak_elevator_deg": r["peak_elevator_deg"],
                    "envelope_deg": c.envelope_deg,
                    "train_wall_s": c.train_wall_s,
                    "env_steps": c.env_steps,
                    "at_envelope": k >= n_table,
                }
            )
            if k < n_table:
                figures.setdefault(a, []).append((c, r))

    # Cost against alpha0 on a grid (the optimum solved there too).
    curves = {}
    grid = sorted(set(COST_GRID_DEG) | set(args.alpha0_deg))
    for c in everyone:
        if c.kind == "optimal":
            pts = [(a, optimum.at(a, solve=False)) for a in grid]
            pts = [(a, j) for a, j in pts if j is not None]
        else:
            pts = [
                (a, r["cost"])
                for a, r in zip(grid, fly(c, grid, False), strict=True)
                if r["recovered"]
            ]
        curves[c.name] = ([a for a, _ in pts], [j for _, j in pts])

    out = args.out
    (out / "figures").mkdir(parents=True, exist_ok=True)
    for a, flown in figures.items():
        figure_alpha0(a, flown, styles, out / "figures" / f"alpha0_{a:g}.png")
    figure_envelope(everyone, optimum, styles, out / "figures" / "envelope.png")
    figure_cost(curves, styles, out / "figures" / "cost_vs_alpha0.png")

    table_rows = sorted(rows, key=lambda r: (r["at_envelope"], r["alpha0_deg"]))
    md = ["# F8Stall-v0: the stall-recovery protocol, every controller\n"]
    for a in args.alpha0_deg:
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
        f"divergence box): {optimum.limit_deg} deg; without the box: "
        f"{(optimum.data.get('feasibility_limit_without_box') or {}).get('alpha0_deg')} deg.\n"
    )
    write_text_atomically(out / "table.md", "".join(md))
    write_text_atomically(out / "table.csv", csv_table(table_rows))
    report = {
        "env_id": ENV_ID,
        "alpha0_deg": list(args.alpha0_deg),
        "controllers": [
            {
                "name": c.name,
                "kind": c.kind,
                "envelope_deg": c.envelope_deg,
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
