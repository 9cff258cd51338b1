"""Recovery regions: the starts off the alpha axis a policy recovers from.

``recovery_region`` flies every start of a grid over the (alpha0, q0) plane at
theta0 = 0 or the (alpha0, theta0) plane at q0 = 0 through ``f8_plant::region``, all
as one batch, and returns which of the envelope's criteria each start meets. A native
policy is flown on the plant state in Rust, any other object with an SB3-style
``predict`` on the observations the env shows, the whole grid in one ``predict`` call
per decision, as ``f8stall.envelope`` flies it.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np

from f8stall import _native
from f8stall._spec import make_spec
from f8stall.protocol import _flown, decision_kwargs
from f8stall.typing import RegionResult

Plane = Literal["alpha_q", "alpha_theta"]

# The second axis of each plane: its keyword, and its key in the answer.
SECOND_AXIS = {"alpha_q": "q0_deg_s", "alpha_theta": "theta0_deg"}


def _axis(key: str, value: Any) -> tuple[float, float, float] | None:
    if value is None:
        return None
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 3:
        raise ValueError(f"{key}={value!r}: expected (start, stop, step)")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float, np.number)):
            raise ValueError(f"{key}={value!r}: {v!r} is not a number")
        if not math.isfinite(float(v)):
            raise ValueError(f"{key}={value!r}: {v} is not a finite number")
    start, stop, step = (float(v) for v in value)
    return start, stop, step


def recovery_region(
    policy: Any,
    env_id: str = "F8Stall-v0",
    plane: Plane = "alpha_q",
    *,
    alpha0_deg: tuple[float, float, float] | None = None,
    q0_deg_s: tuple[float, float, float] | None = None,
    theta0_deg: tuple[float, float, float] | None = None,
    **env_kwargs: Any,
) -> RegionResult:
    """The recovery region of ``policy`` on ``plane``: every start of the grid flown
    through the protocol (the spec's horizon), and for each which criteria it meets.

    ``plane="alpha_q"``: alpha0 against q0 at theta0 = 0 (grid ``q0_deg_s``, default
    ``(-25, 25, 0.25)`` deg/s); ``plane="alpha_theta"``: alpha0 against theta0 at q0 = 0
    (grid ``theta0_deg``, default ``(-45, 45, 0.25)`` deg). ``alpha0_deg`` defaults to
    ``(0, 45, 0.25)``. Each grid is ``(start, stop, step)``, stop included when on the
    grid; a grid that reaches the divergence box, steps backwards or holds more than a
    million starts raises ``ValueError`` naming the value.

    Returns the axes and boolean maps ``strict``, ``practical``, ``no_departure`` (the
    criteria of ``f8stall.envelope``) and ``diverged``, of shape ``(len(second axis),
    len(alpha0_deg))``. A policy with an ``action_repeat`` attribute decides at that
    interval (``decision_kwargs``); ``env_kwargs`` as for ``gymnasium.make``.
    """
    if plane not in SECOND_AXIS:
        raise ValueError(f"plane={plane!r}: expected 'alpha_q' or 'alpha_theta'")
    other = "theta0_deg" if plane == "alpha_q" else "q0_deg_s"
    if (theta0_deg if plane == "alpha_q" else q0_deg_s) is not None:
        raise ValueError(f"{other} is not an axis of plane {plane!r} (it is 0 there)")
    key = SECOND_AXIS[plane]
    second = _axis(key, q0_deg_s if plane == "alpha_q" else theta0_deg)
    spec = make_spec(env_id, decision_kwargs(policy, env_kwargs))
    return _native.recovery_region(  # type: ignore[return-value]
        spec, _flown(policy), plane, _axis("alpha0_deg", alpha0_deg), second
    )
