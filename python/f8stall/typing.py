"""The dicts f8stall returns, as ``TypedDict``s.

- ``EpisodeMetrics``: the protocol metrics of one episode (``f8_plant::protocol``), as
  ``env.unwrapped.episode_metrics()`` gives them and as the step that ends an episode
  carries them in its ``info``.
- ``ProtocolResult``: ``run_protocol``'s answer, the metrics and the undiscounted
  ``return``.
- ``EnvelopeResult``: ``envelope``'s answer.
- ``RegionResult``: ``recovery_region``'s answer.
- ``StepInfo``: the ``info`` of ``F8StallEnv.step``: the elevator and the altitude every
  step, the metrics only at the step that ends the episode.

They are plain dicts at run time; the classes only tell type checkers their keys.
"""

import sys

import numpy as np

# No ``from __future__ import annotations``: TypedDict reads ``NotRequired`` from the
# evaluated annotations at run time (``__required_keys__``).
if sys.version_info >= (3, 11):
    from typing import NotRequired, TypedDict
else:  # typing's TypedDict of 3.10 knows no NotRequired; gymnasium needs typing_extensions
    from typing_extensions import NotRequired, TypedDict

__all__ = [
    "EnvelopeResult",
    "EpisodeMetrics",
    "ProtocolResult",
    "RegionResult",
    "StepInfo",
]


class EpisodeMetrics(TypedDict):
    """The protocol metrics of one episode."""

    recovered: bool
    """Never diverged, and inside the recovery tolerance (0.1 deg, deg, deg/s) at the
    end: the paper's test."""
    diverged: bool
    """The state left the divergence bounds."""
    cost: float
    """The paper's cost ``J`` (without the divergence penalty)."""
    recovery_time_s: float
    """When the state entered the recovery band for good; NaN when it did not."""
    peak_alpha_deg: float
    time_above_stall_s: float
    altitude_loss_m: float
    peak_elevator_deg: float
    time_at_elevator_limit_s: float
    steps: int
    """Control intervals of ``dt`` flown (``action_repeat`` per env step)."""
    final_alpha_deg: float
    """The angle of attack at the episode's end (the no-departure criterion's)."""


# ``return`` is a keyword, so it takes the functional syntax.
_Return = TypedDict("_Return", {"return": float})


class ProtocolResult(EpisodeMetrics, _Return):
    """``run_protocol``'s answer: the metrics and the undiscounted ``return``, ``-cost``
    less the divergence penalty when the episode diverged."""


class EnvelopeResult(TypedDict):
    """``envelope``'s answer: the recovery envelope in alpha0 (theta0 = q0 = 0)."""

    alpha0_deg: float
    """The top of the interval of alpha0 from 0 up that recovers."""
    first_failure_deg: float | None
    """The lowest alpha0 found not to recover; None when all up to the maximum do."""
    islands_deg: list[float]
    """Grid points above the first failure that recover again."""
    criterion: str
    """What counts as recovering: ``"strict"``, ``"practical"`` or ``"no_departure"``."""


class StepInfo(TypedDict):
    """The ``info`` of ``F8StallEnv.step``; the metrics only where the episode ends."""

    elevator_deg: float
    """The applied elevator deflection."""
    altitude_m: float
    """The altitude change since the start of the episode."""
    recovered: NotRequired[bool]
    diverged: NotRequired[bool]
    cost: NotRequired[float]
    recovery_time_s: NotRequired[float]
    peak_alpha_deg: NotRequired[float]
    time_above_stall_s: NotRequired[float]
    altitude_loss_m: NotRequired[float]
    peak_elevator_deg: NotRequired[float]
    time_at_elevator_limit_s: NotRequired[float]
    steps: NotRequired[int]
    final_alpha_deg: NotRequired[float]


class RegionResult(TypedDict):
    """``recovery_region``'s answer. The maps have one row per value of the second
    axis (``q0_deg_s`` on the plane ``"alpha_q"``, ``theta0_deg`` on ``"alpha_theta"``)
    and one column per ``alpha0_deg``."""

    plane: str
    """``"alpha_q"`` (theta0 = 0) or ``"alpha_theta"`` (q0 = 0)."""
    alpha0_deg: np.ndarray
    q0_deg_s: NotRequired[np.ndarray]
    theta0_deg: NotRequired[np.ndarray]
    strict: np.ndarray
    """Never diverged, inside 0.1 deg (deg/s) of trim at the end: the paper's test."""
    practical: np.ndarray
    """Never diverged, inside the 1 deg (deg/s) band at the end."""
    no_departure: np.ndarray
    """Never diverged, alpha below the stall angle (23.5 deg) at the end."""
    diverged: np.ndarray
    """Left the divergence box (the episode terminated)."""
