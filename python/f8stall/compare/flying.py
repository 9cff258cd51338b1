"""Flying a controller through the protocol: its metrics from many alpha0, its time
histories, its envelope.

The native laws are flown by the crate's protocol; every other policy N at a time in the
native vector env (one batched ``predict`` per control interval), with the same metrics
as ``f8stall.run_protocol`` (the vector env steps each plant exactly as ``F8StallEnv``).
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

import f8stall
from f8stall.compare import ENV_ID
from f8stall.compare.controllers import CRITERIA, AcTrainCli, Controller, OpenLoopPolicy
from f8stall.compare.optimum import Optimum
from f8stall.protocol import Predictor, decision_kwargs
from f8stall.vector import F8StallVectorEnv

__all__ = ["Flown", "cost_curve", "envelope", "fly", "fly_all", "fly_batch", "fly_controller"]

SCAN_STEP_DEG, MAX_ALPHA0_DEG, RESOLUTION_DEG = 0.05, 45.0, 0.01

Flight = dict[str, Any]


def _is_native(policy: Any) -> bool:
    return isinstance(policy, (f8stall.NativePolicy, f8stall.NativeController))


def fly_batch(
    policy: Predictor, alpha0_deg: Sequence[float], history: bool = False
) -> list[Flight]:
    """The protocol from each alpha0 (theta0 = q0 = 0): metrics, and optionally the time
    history (t_s, alpha/theta/q in deg, elevator in deg)."""
    n = len(alpha0_deg)
    venv = F8StallVectorEnv(num_envs=n, env_id=ENV_ID, **decision_kwargs(policy, {}))
    venv.reset(seed=0)
    for j, a in enumerate(alpha0_deg):
        mask = np.zeros(n, dtype=np.bool_)
        mask[j] = True
        obs, _ = venv.reset(options={"alpha0_deg": float(a), "reset_mask": mask})
    done = np.zeros(n, dtype=np.bool_)
    results: list[Flight | None] = [None] * n
    dt = venv.plant_spec.dt_s * venv.plant_spec.action_repeat
    traces: list[list[tuple[float, float, float, float]]] = [[] for _ in range(n)]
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
    for result, trace in zip(results, traces, strict=True):
        r = dict(result or {})
        if history:
            tr = np.array(trace, dtype=np.float64)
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


def fly(controller: Controller, alpha0_deg: Sequence[float], history: bool) -> list[Flight | None]:
    """The protocol's metrics from each alpha0 (None where there are none), a missing
    recovery time as None (the tables' "-", JSON's null)."""
    return [
        m if m is None or not _nan(m.get("recovery_time_s")) else {**m, "recovery_time_s": None}
        for m in _fly(controller, alpha0_deg, history)
    ]


def _nan(v: Any) -> bool:
    return isinstance(v, float) and math.isnan(v)


def _fly(controller: Controller, alpha0_deg: Sequence[float], history: bool) -> list[Flight | None]:
    if controller.kind == "optimal":
        # The open loop exists only where the optimum was solved.
        flights: list[Flight | None] = []
        for a in alpha0_deg:
            u = controller.open_loop.get(round(a, 6))
            if u is None:
                flights.append(None)
                continue
            limit_deg = f8stall.Spec.builtin(ENV_ID).elevator_limit_deg
            flights.append(fly_batch(OpenLoopPolicy(u, limit_deg), [a], history)[0])
        return flights
    policy = controller.policy
    if isinstance(policy, AcTrainCli):
        out = policy.metrics(list(alpha0_deg))
        if history:
            with tempfile.TemporaryDirectory() as tmp:
                for a, m in zip(alpha0_deg, out, strict=True):
                    m["history"] = policy.history(a, Path(tmp))
        return list(out)
    if _is_native(policy):
        out = []
        for a in alpha0_deg:
            if history:
                metrics, h = f8stall.simulate(policy, alpha0_deg=a)
                flight = dict(metrics)
                flight["history"] = {
                    "t_s": np.asarray(h["t_s"]),
                    "alpha_deg": np.degrees(h["alpha"]),
                    "theta_deg": np.degrees(h["theta"]),
                    "q_deg_s": np.degrees(h["q"]),
                    "elevator_deg": np.degrees(h["elevator_rad"]),
                }
                out.append(flight)
            else:
                out.append(dict(f8stall.run_protocol(policy, alpha0_deg=a)))
        return list(out)
    if history:
        return list(fly_batch(policy, alpha0_deg, history))
    return [dict(m) for m in f8stall.run_protocols(policy, list(alpha0_deg), env_id=ENV_ID)]


def envelope(controller: Controller, criterion: str = "strict") -> dict[str, Any]:
    """The top of the interval of alpha0 from 0 up that meets ``criterion``: the crate's
    one envelope search (``f8stall.envelope``), for native and Python policies alike (an
    agent at its own decision interval)."""
    policy = controller.policy
    if isinstance(policy, AcTrainCli):
        if criterion != "strict":
            raise ValueError(
                f"the ac-train binary scores the strict criterion only, not {criterion!r}"
            )
        return policy.envelope()
    return dict(
        f8stall.envelope(
            policy,
            env_id=ENV_ID,
            criterion=criterion,  # type: ignore[arg-type]
            max_alpha0_deg=MAX_ALPHA0_DEG,
            scan_step_deg=SCAN_STEP_DEG,
            resolution_deg=RESOLUTION_DEG,
        )
    )


def cost_curve(
    controller: Controller, grid: Sequence[float], optimum: Optimum
) -> tuple[list[float], list[float]]:
    """J against alpha0 on ``grid``, where it recovers; the optimum's J* where the JSON
    (or an earlier solve) has it, not solved afresh for the curve."""
    if controller.kind == "optimal":
        maybe = [(a, optimum.at(a, solve=False)) for a in grid]
        pts = [(a, j) for a, j in maybe if j is not None]
        return [a for a, _ in pts], [j for _, j in pts]
    return curve_of(grid, fly(controller, grid, False))


def curve_of(
    grid: Sequence[float], flights: Sequence[Flight | None]
) -> tuple[list[float], list[float]]:
    """J against alpha0 from the flights on ``grid``, where they recover."""
    pts = [(a, r["cost"]) for a, r in zip(grid, flights, strict=True) if r and r["recovered"]]
    return [a for a, _ in pts], [j for _, j in pts]


@dataclass
class Flown:
    """What the report flies of one controller: its envelope by each criterion, its
    flights with their time histories from the table's alpha0s and then from its
    strict envelope (where that is above 0), and its flights on the cost grid."""

    envelopes: dict[str, float]
    flights: list[Flight | None]
    curve: list[Flight | None]


def fly_controller(
    controller: Controller, alpha0_deg: Sequence[float], grid: Sequence[float]
) -> Flown:
    envelopes = {k: envelope(controller, k)["alpha0_deg"] for k in CRITERIA}
    points = list(alpha0_deg)
    if envelopes["strict"]:
        points.append(envelopes["strict"])
    return Flown(envelopes, fly(controller, points, history=True), fly(controller, grid, False))


def _fly_agents(
    paths: Sequence[Path], alpha0_deg: Sequence[float], grid: Sequence[float]
) -> list[Flown]:
    """``fly_controller`` of the agents saved under ``paths``, in a worker process."""
    import torch

    from f8stall.sb3 import load_agent

    torch.set_num_threads(1)
    flown = []
    for path in paths:
        agent = load_agent(path)
        flown.append(fly_controller(Controller(str(path), "sb3", agent), alpha0_deg, grid))
    return flown


def fly_all(
    controllers: Sequence[Controller],
    alpha0_deg: Sequence[float],
    grid: Sequence[float],
    workers: int = 1,
) -> list[Flown]:
    """``fly_controller`` of each controller, in order. With ``workers`` > 1 every
    ``workers``-th SB3 agent from the second on (where most of the time goes: torch's
    forward passes) flies in one of ``workers - 1`` spawned processes, which load it
    from its folder; the same flights, since each is a function of the policy alone."""
    agents = [i for i, c in enumerate(controllers) if c.kind == "sb3" and c.agent_path is not None]
    shares = {w: agents[w::workers] for w in range(1, workers)} if workers > 1 else {}
    away = {i for share in shares.values() for i in share}
    results: dict[int, Flown] = {}
    if not any(shares.values()):
        return [fly_controller(c, alpha0_deg, grid) for c in controllers]
    # spawn: torch and a forked parent do not mix.
    with ProcessPoolExecutor(max_workers=len(shares), mp_context=get_context("spawn")) as pool:
        futures = {
            w: pool.submit(
                _fly_agents,
                [controllers[i].agent_path for i in share],
                list(alpha0_deg),
                list(grid),
            )
            for w, share in shares.items()
            if share
        }
        for i, c in enumerate(controllers):
            if i not in away:
                results[i] = fly_controller(c, alpha0_deg, grid)
        for w, future in futures.items():
            results.update(zip(shares[w], future.result(), strict=True))
    return [results[i] for i in range(len(controllers))]
