"""The stall-recovery protocol and the envelope search for any policy.

Both run in Rust (``f8_plant::env::fly`` and ``f8_plant::envelope``), through the
env's own step: a native policy (``NativePolicy`` or a bare ``NativeController``) is
flown on the plant state, any other object with an SB3-style ``predict`` on the
observations the env shows, many flights batched into one ``predict`` call (one
observation ``(d,)`` when a single flight is flown, as an env gives it).
"""

from __future__ import annotations

import math
from typing import Any, Literal, Protocol

import numpy as np

from f8stall import _native
from f8stall._initial import state_from_options
from f8stall._spec import make_spec
from f8stall.policies import NativePolicy, OnlineAdaptiveCriticPolicy
from f8stall.typing import EnvelopeResult, ProtocolResult

Criterion = Literal["strict", "practical", "no_departure"]


class Predictor(Protocol):
    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]: ...


def decision_kwargs(policy: Any, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """``env_kwargs`` with the policy's own decision interval: a policy that states an
    ``action_repeat`` (an agent trained at it, ``f8stall.sb3.load_agent``) is flown at
    it unless the caller gives one."""
    repeat = getattr(policy, "action_repeat", None)
    if repeat is None or "action_repeat" in env_kwargs:
        return env_kwargs
    return {**env_kwargs, "action_repeat": repeat}


def _flown(policy: Any) -> Any:
    """What the native side flies: the controller of a native policy, else the policy."""
    if isinstance(policy, (NativePolicy, OnlineAdaptiveCriticPolicy)):
        return policy.native_controller
    return policy


def _initial(spec: _native.Spec, alpha0_deg: float | None, state: Any) -> list[float]:
    if (alpha0_deg is None) == (state is None):
        raise ValueError("give exactly one of alpha0_deg (deg) and state ([alpha, theta, q], rad)")
    options = {"alpha0_deg": alpha0_deg} if state is None else {"state": state}
    initial = state_from_options(spec, options)
    assert initial is not None
    return initial


def run_protocol(
    policy: Any,
    *,
    alpha0_deg: float | None = None,
    state: Any = None,
    env_id: str = "F8Stall-v0",
    **env_kwargs: Any,
) -> ProtocolResult:
    """The protocol's metrics for ``policy`` from ``alpha0_deg`` (theta = q = 0) or
    ``state`` over the spec's horizon (``env_kwargs`` as for ``gymnasium.make``), and
    the episode's undiscounted ``return``: one dict shape for every policy. A policy
    with an ``action_repeat`` attribute decides at that interval (``decision_kwargs``)."""
    spec = make_spec(env_id, decision_kwargs(policy, env_kwargs))
    initial = _initial(spec, alpha0_deg, state)
    return _native.run_protocol(spec, _flown(policy), [initial])[0]  # type: ignore[return-value]


def run_protocols(
    policy: Any,
    alpha0_deg: list[float],
    *,
    env_id: str = "F8Stall-v0",
    **env_kwargs: Any,
) -> list[ProtocolResult]:
    """``run_protocol`` from each of ``alpha0_deg``, flown as one batch."""
    spec = make_spec(env_id, decision_kwargs(policy, env_kwargs))
    initial = [_initial(spec, a, None) for a in alpha0_deg]
    return _native.run_protocol(spec, _flown(policy), initial)  # type: ignore[return-value]


def simulate(
    policy: NativePolicy | _native.NativeController,
    *,
    alpha0_deg: float | None = None,
    state: Any = None,
    env_id: str = "F8Stall-v0",
    **env_kwargs: Any,
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The metrics and the time history (``t_s, alpha, theta, q, elevator_rad,
    altitude_m, cost``) of a native policy."""
    native = _flown(policy)
    if not isinstance(native, _native.NativeController):
        raise TypeError(f"simulate() flies native policies only, not {type(policy).__name__}")
    spec = make_spec(env_id, env_kwargs)
    return _native.simulate(spec, native, _initial(spec, alpha0_deg, state))


def check_search_options(max_alpha0_deg: Any, scan_step_deg: Any, resolution_deg: Any) -> None:
    """The envelope search's numbers are finite numbers (the crate checks the rest)."""
    for key, v in (
        ("max_alpha0_deg", max_alpha0_deg),
        ("scan_step_deg", scan_step_deg),
        ("resolution_deg", resolution_deg),
    ):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.number)):
            raise ValueError(f"{key}={v!r}: must be a number (deg)")
        if not math.isfinite(float(v)):
            raise ValueError(f"{key}={v!r}: must be a positive finite number")


def envelope(
    policy: Any,
    *,
    env_id: str = "F8Stall-v0",
    criterion: Criterion = "strict",
    max_alpha0_deg: float = 45.0,
    scan_step_deg: float = 0.05,
    resolution_deg: float = 0.01,
    **env_kwargs: Any,
) -> EnvelopeResult:
    """The recovery envelope: the top of the interval of alpha0 (theta0 = q0 = 0) from
    0 up whose every flight meets ``criterion``, found by ``f8_plant::envelope``: every
    grid point of ``scan_step_deg`` up to ``max_alpha0_deg`` is flown (as one batch),
    then bisection to ``resolution_deg`` above the last one that meets it;
    ``islands_deg`` lists the grid points above the first failure that meet it again.

    ``criterion``: ``"strict"`` (never diverged, inside the recovery tolerance of 0.1
    deg, deg, deg/s at the end: the paper's test), ``"practical"`` (inside the 1 deg
    band at the end) or ``"no_departure"`` (never diverged, alpha below the stall
    angle of 23.5 deg at the end).

    A policy with an ``action_repeat`` attribute decides at that interval
    (``decision_kwargs``); the horizon is the spec's in plant time either way.
    """
    spec = make_spec(env_id, decision_kwargs(policy, env_kwargs))
    check_search_options(max_alpha0_deg, scan_step_deg, resolution_deg)
    return _native.envelope(  # type: ignore[return-value]
        spec,
        _flown(policy),
        float(max_alpha0_deg),
        float(scan_step_deg),
        float(resolution_deg),
        criterion,
    )
