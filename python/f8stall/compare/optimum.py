"""The optimum: J* and u* at the alpha0s of the optimal control's JSON
(``scripts/optimal_control.py --out``), and at any other alpha0 solved on demand.

Solving needs the transcription (CasADi), which lives with the script that writes the
JSON; it is passed in as ``transcribe(horizon_s)``, so reading the JSON needs neither.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

__all__ = [
    "Optimum",
    "Transcription",
    "optimal_json_path",
    "replay_open_loop",
    "replay_open_loops",
]


class Transcription(Protocol):
    """``optimal_control.Transcription``: one solve from alpha0 (rad), warm-started from
    an earlier solution's ``w`` when given."""

    def solve(self, alpha0_rad: float, guess: Any = None) -> Mapping[str, Any]: ...


def _key(alpha0_deg: float) -> float:
    # alpha0s come from arguments, JSON and envelope searches: equal to 1e-6 deg is equal.
    return round(alpha0_deg, 6)


class Optimum:
    def __init__(
        self, path: Path, transcribe: Callable[[float], Transcription] | None = None
    ) -> None:
        self.data: dict[str, Any] = json.loads(Path(path).read_text())
        self.cost: dict[float, float] = {}
        self.elevator: dict[float, np.ndarray] = {}
        for s in self.data["solutions"]:
            if s["feasible"]:
                key = _key(s["alpha0_deg"])
                self.cost[key] = s["cost"]
                self.elevator[key] = np.asarray(s["elevator_rad"])
        limit = self.data.get("feasibility_limit") or {}
        self.limit_deg: float | None = limit.get("alpha0_deg")
        self._transcribe = transcribe
        self._ocp: Transcription | None = None
        self._last: Any = None

    @property
    def unboxed_limit_deg(self) -> float | None:
        """The feasibility limit without the divergence box, when the JSON has it."""
        return (self.data.get("feasibility_limit_without_box") or {}).get("alpha0_deg")

    def at(self, alpha0_deg: float, solve: bool = True) -> float | None:
        """J* from alpha0: from the JSON, else (``solve``, and a ``transcribe`` given)
        solved here; None where it is infeasible."""
        key = _key(alpha0_deg)
        if key not in self.cost and solve and self._transcribe is not None:
            if self.limit_deg is not None and alpha0_deg > self.limit_deg:
                return None
            self._solve(alpha0_deg)
        return self.cost.get(key)

    def _solve(self, alpha0_deg: float) -> None:
        assert self._transcribe is not None
        if self._ocp is None:
            self._ocp = self._transcribe(self.data["horizon_s"])
            self._last = None
        sol = self._ocp.solve(math.radians(alpha0_deg), self._last)
        # A warm start from a far alpha0 can fail where a cold one succeeds.
        if not sol["feasible"] and self._last is not None:
            sol = self._ocp.solve(math.radians(alpha0_deg))
        if sol["feasible"]:
            key = _key(alpha0_deg)
            self.cost[key] = sol["cost"]
            # The command the env is given ("command"; with the lag U is not it).
            self.elevator[key] = np.asarray(sol["command"] if "command" in sol else sol["U"])
            self._last = sol["w"]


def optimal_json_path(results_dir: Path, env_id: str) -> Path:
    """Where ``scripts/optimal_control.py`` writes a spec's optimum: ``optimal.json`` for
    the paper's ``F8Stall-v0`` (the report's), ``optimal-<env_id>.json`` for the others."""
    name = "optimal.json" if env_id == "F8Stall-v0" else f"optimal-{env_id}.json"
    return Path(results_dir) / name


def replay_open_loop(spec: Any, alpha0_deg: float, elevator_rad: Any) -> dict[str, Any]:
    """The protocol's metrics (``cost``, ``recovered``, ...) of the open-loop command
    ``elevator_rad`` (one per control interval, rad) flown from alpha0 (theta0 = q0 = 0)
    by the crate's env on ``spec`` (an ``f8stall.Spec``, built-in or from any TOML)."""
    return replay_open_loops(spec, [alpha0_deg], [elevator_rad])[0]


def replay_open_loops(
    spec: Any,
    alpha0_deg: Sequence[float],
    elevator_rad: Sequence[Any],
    seeds: Sequence[int] | None = None,
) -> list[dict[str, Any]]:
    """``replay_open_loop`` of each (alpha0, command sequence), flown as one batch;
    on a spec with robustness tables flight k on the plant of episode seed
    ``seeds[k]`` (``f8stall.robust.plant_seeds``)."""
    from f8stall import _native

    if len(alpha0_deg) != len(elevator_rad):
        raise ValueError(
            f"{len(alpha0_deg)} alpha0s for {len(elevator_rad)} command sequences: one each"
        )
    if len(alpha0_deg) > _FLIGHT_BLOCK:
        # The crate flies larger batches block by block, and the playback's rows and
        # step count span one block.
        raise ValueError(f"{len(alpha0_deg)} flights: at most {_FLIGHT_BLOCK} in one replay")
    policy = _OpenLoops(elevator_rad, spec.elevator_limit_deg)
    initial = [[math.radians(a), 0.0, 0.0] for a in alpha0_deg]
    flights = _native.run_protocol(spec, policy, initial, None if seeds is None else list(seeds))
    return [dict(m) for m in flights]


_FLIGHT_BLOCK = 4096  # f8_plant::env::fly::FLIGHT_BLOCK


class _OpenLoops:
    """Flight i's commands played back step by step, zero after its last; the batch's
    rows are the flights in order (the protocol keeps every row until all have landed)."""

    def __init__(self, elevator_rad: Sequence[Any], elevator_limit_deg: float) -> None:
        n = max((len(u) for u in elevator_rad), default=0)
        self.actions = np.zeros((len(elevator_rad), n + 1))
        for i, u in enumerate(elevator_rad):
            self.actions[i, : len(u)] = np.asarray(u, dtype=np.float64)
        self.actions /= math.radians(elevator_limit_deg)
        self.k = 0

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        k = min(self.k, self.actions.shape[1] - 1)
        self.k += 1
        # float64: the env takes it as is, so u* reaches the plant unrounded.
        return self.actions[:, k : k + 1].copy(), state
