"""The adaptation table: the adaptive critic's trained policy frozen and adapting
online (``f8stall.load_policy(path, adapt=True)``, docs/adaptive-critic.md "Online
adaptation") over the same drawn plants, by the practical criterion from alpha0 = 25,
30 and 33 deg (theta0 = q0 = 0). ``scripts/adaptation.py`` writes it to
``results/adaptation.csv``.

Plant k of a spec is the one ``reset(seed=seed + k)`` draws (``f8stall.robust.
plant_seeds``), the same for both policies and every alpha0; each flight starts from a
reset controller.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import f8stall
from f8stall import _native
from f8stall._spec import make_spec
from f8stall.compare.tables import csv_text
from f8stall.protocol import _flown
from f8stall.robust import plant_seeds

ALPHA0_DEG = (25.0, 30.0, 33.0)
COLUMNS = ("policy", "env_id", "fault", "plants", "recovered_fraction", "median_J")

#: The cases: an id, what its fault does, and the env keywords that make it. The
#: severe loss (5-15 % of the tail's power left) is where the frozen policy starts to
#: fail; the stuck elevator (jammed where it stood, from a time drawn in [0, 3] s)
#: leaves no authority to adapt to: it shows what adaptation cannot do.
CASES: tuple[tuple[str, str, Mapping[str, Any]], ...] = (
    ("F8StallFault-v0", "effectiveness 25-75 % from [0, 3] s", {}),
    (
        "F8StallFault-v0",
        "effectiveness 5-15 % from [0, 3] s",
        {"fault": {"kind": "effectiveness", "time_s": [0.0, 3.0], "effectiveness": [0.05, 0.15]}},
    ),
    (
        "F8StallFault-v0",
        "stuck from [0, 3] s",
        {"fault": {"kind": "stuck", "time_s": [0.0, 3.0]}},
    ),
    ("F8StallRobust-v0", "none", {}),
)


def practical(flight: Mapping[str, Any]) -> bool:
    """Never diverged, inside the 1 deg band at the end (``Criterion::Practical``; the
    native metrics give a NaN recovery time where the flight does not end in the
    band)."""
    t = flight["recovery_time_s"]
    return not flight["diverged"] and t is not None and not math.isnan(t)


def fly_case(
    policy: Any,
    env_id: str,
    env_kwargs: Mapping[str, Any],
    plants: int,
    seed: int,
    alpha0_deg: Sequence[float] = ALPHA0_DEG,
) -> list[Any]:
    """The flights of ``policy`` on plants ``0..plants`` from each of ``alpha0_deg``."""
    spec = make_spec(env_id, dict(env_kwargs))
    seeds = plant_seeds(spec, plants, seed)
    states = [[float(np.radians(a)), 0.0, 0.0] for _ in seeds for a in alpha0_deg]
    flight_seeds = [s for s in seeds for _ in alpha0_deg]
    return list(_native.run_protocol(spec, _flown(policy), states, flight_seeds))


def adaptation_rows(
    policy_path: Path | str,
    plants: int = 100,
    seed: int = 0,
    adaptation: Mapping[str, Any] | None = None,
    alpha0_deg: Sequence[float] = ALPHA0_DEG,
) -> list[dict[str, Any]]:
    """One row per policy (``frozen``, ``online``) and case: ``COLUMNS``, over the plants
    and ``alpha0_deg``."""
    policies = (
        ("frozen", f8stall.load_policy(policy_path)),
        ("online", f8stall.load_policy(policy_path, adapt=True, adaptation=adaptation)),
    )
    rows = []
    for env_id, fault, kwargs in CASES:
        for name, policy in policies:
            flights = fly_case(policy, env_id, kwargs, plants, seed, alpha0_deg)
            rows.append(
                {
                    "policy": name,
                    "env_id": env_id,
                    "fault": fault,
                    "plants": plants,
                    "recovered_fraction": round(
                        sum(practical(f) for f in flights) / len(flights), 4
                    ),
                    "median_J": round(statistics.median(f["cost"] for f in flights), 6),
                }
            )
    return rows


def adaptation_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    return csv_text(rows, COLUMNS)


__all__ = ["ALPHA0_DEG", "CASES", "COLUMNS", "adaptation_csv", "adaptation_rows", "fly_case"]
