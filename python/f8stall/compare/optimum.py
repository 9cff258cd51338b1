"""The optimum: J* and u* at the alpha0s of the optimal control's JSON
(``scripts/optimal_control.py --out``), and at any other alpha0 solved on demand.

Solving needs the transcription (CasADi), which lives with the script that writes the
JSON; it is passed in as ``transcribe(horizon_s)``, so reading the JSON needs neither.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Protocol

import numpy as np

__all__ = ["Optimum", "Transcription"]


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
            self.elevator[key] = sol["U"]
            self._last = sol["w"]
