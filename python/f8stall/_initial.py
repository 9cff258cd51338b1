"""Initial states: drawn from a spec's distribution or given by reset options."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from f8stall._native import Spec

RESET_OPTIONS = ("alpha0_deg", "state")


def draw_initial_state(spec: Spec, rng: np.random.Generator) -> list[float]:
    """One draw of ``[alpha, theta, q]`` (rad, rad, rad/s) from the spec's uniform
    ranges. The single env and every sub-env of the vector env draw through here, so
    the same seed gives the same episodes in both."""
    low, high = spec.initial_state_deg
    return np.deg2rad(rng.uniform(low, high)).tolist()


def draw_initial_states(spec: Spec, rng: np.random.Generator, k: int) -> np.ndarray:
    """``k`` successive draws of ``draw_initial_state`` in one call, ``(k, 3)``: numpy
    draws the same numbers in the same order either way."""
    low, high = spec.initial_state_deg
    return np.deg2rad(rng.uniform(low, high, size=(k, 3)))


#: Episode seeds are drawn below this (numpy's int64 draws, exact as Python ints).
SEED_BOUND = 2**62


def draw_episode(spec: Spec, rng: np.random.Generator) -> tuple[list[float], int | None]:
    """One episode's draws: the initial state and, for a spec with robustness tables,
    the episode seed that decides its plant, gusts and sensor noise (None otherwise,
    and nothing more drawn: the nominal ids draw as they always did)."""
    state = draw_initial_state(spec, rng)
    if not spec.stochastic:
        return state, None
    return state, int(rng.integers(SEED_BOUND))


def draw_episodes(
    spec: Spec, rng: np.random.Generator, k: int
) -> tuple[np.ndarray, np.ndarray | None]:
    """``k`` successive ``draw_episode`` draws: ``(k, 3)`` states and ``(k,)`` uint64
    seeds (None without robustness tables), in the single env's order."""
    if not spec.stochastic:
        return draw_initial_states(spec, rng, k), None
    states, seeds = [], []
    for _ in range(k):
        state, seed = draw_episode(spec, rng)
        states.append(state)
        seeds.append(seed)
    return np.asarray(states, dtype=np.float64), np.asarray(seeds, dtype=np.uint64)


def state_from_options(spec: Spec, options: Mapping[str, Any]) -> list[float] | None:
    """The initial state the options ask for, or None to draw one. Raises ValueError
    naming any option that is unknown or impossible."""
    unknown = sorted(set(options) - set(RESET_OPTIONS))
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}: valid ones are {list(RESET_OPTIONS)}")
    if "alpha0_deg" in options and "state" in options:
        raise ValueError("reset options 'alpha0_deg' and 'state' exclude each other: give one")
    if "alpha0_deg" in options:
        alpha0 = options["alpha0_deg"]
        if isinstance(alpha0, bool) or not isinstance(alpha0, (int, float, np.number)):
            raise ValueError(f"reset option alpha0_deg={alpha0!r}: must be a number (deg)")
        try:
            alpha0 = float(alpha0)
        except OverflowError:
            raise ValueError(
                f"reset option alpha0_deg={alpha0!r:.40}: too large for a float"
            ) from None
        if not math.isfinite(alpha0):
            raise ValueError(f"reset option alpha0_deg={alpha0!r}: must be finite")
        bound = math.degrees(spec.divergence_bounds_rad[0])
        if abs(alpha0) >= bound:
            raise ValueError(
                f"reset option alpha0_deg={alpha0!r}: past the divergence bound "
                f"|alpha| < {bound:g} deg of {spec.id}"
            )
        return [math.radians(alpha0), 0.0, 0.0]
    if "state" in options:
        raw = options["state"]
        try:
            state = np.asarray(raw, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"reset option state={raw!r}: must be a sequence of numbers") from None
        if state.ndim != 1:
            raise ValueError(
                f"reset option state={raw!r}: must be flat [alpha, theta, q] (rad), "
                f"got shape {state.shape}"
            )
        return state.tolist()
    return None
