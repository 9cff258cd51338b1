"""The stall-recovery protocol and the envelope search for any policy.

A native policy (``NativePolicy`` or a bare ``NativeController``) is flown by
``f8_plant`` itself. Any other object with an SB3-style ``predict`` is flown through
``F8StallEnv`` from Python, its actions from the float32 observations; the metrics
then come from the same ``f8_plant::protocol::Recorder`` the native protocol uses.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np

from f8stall import _native
from f8stall._initial import state_from_options
from f8stall._spec import make_spec
from f8stall.env import F8StallEnv
from f8stall.policies import NativePolicy


class Predictor(Protocol):
    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]: ...


def _native_controller(policy: Any) -> _native.NativeController | None:
    if isinstance(policy, _native.NativeController):
        return policy
    if isinstance(policy, NativePolicy):
        return policy.native_controller
    return None


def _initial(spec: _native.Spec, alpha0_deg: float | None, state: Any) -> list[float]:
    if (alpha0_deg is None) == (state is None):
        raise ValueError("give exactly one of alpha0_deg (deg) and state ([alpha, theta, q], rad)")
    options = {"alpha0_deg": alpha0_deg} if state is None else {"state": state}
    return state_from_options(spec, options)


def fly(env: F8StallEnv, policy: Predictor, initial_state: list[float]) -> dict[str, Any]:
    """One protocol episode of ``policy`` in ``env`` (unwrapped) from ``initial_state``:
    the metrics of the episode's last ``info`` and its undiscounted ``return``."""
    obs, _ = env.reset(options={"state": initial_state})
    total = 0.0
    lstm_state = None
    episode_start = np.ones((1,), dtype=bool)
    while True:
        action, lstm_state = policy.predict(
            obs, state=lstm_state, episode_start=episode_start, deterministic=True
        )
        episode_start[0] = False
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        if terminated or truncated:
            metrics = env.episode_metrics()
            metrics["return"] = total
            return metrics


def run_protocol(
    policy: Any,
    *,
    alpha0_deg: float | None = None,
    state: Any = None,
    env_id: str = "F8Stall-v0",
    **env_kwargs: Any,
) -> dict[str, Any]:
    """The protocol's metrics for ``policy`` from ``alpha0_deg`` (theta = q = 0) or
    ``state`` over the spec's horizon (``env_kwargs`` as for ``gymnasium.make``)."""
    spec = make_spec(env_id, env_kwargs)
    initial = _initial(spec, alpha0_deg, state)
    native = _native_controller(policy)
    if native is not None:
        return _native.run_protocol(spec, native, initial)
    return fly(F8StallEnv(env_id, **env_kwargs), policy, initial)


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
    native = _native_controller(policy)
    if native is None:
        raise TypeError(f"simulate() flies native policies only, not {type(policy).__name__}")
    spec = make_spec(env_id, env_kwargs)
    return _native.simulate(spec, native, _initial(spec, alpha0_deg, state))


def envelope(
    policy: Any,
    *,
    env_id: str = "F8Stall-v0",
    max_alpha0_deg: float = 45.0,
    scan_step_deg: float = 0.05,
    resolution_deg: float = 0.01,
    bracket_deg: tuple[float, float] | None = None,
    **env_kwargs: Any,
) -> dict[str, Any]:
    """The recovery envelope: the top of the interval of alpha0 (theta0 = q0 = 0) from
    0 up that recovers, as ``f8_plant::envelope`` finds it: every grid point of
    ``scan_step_deg`` up to ``max_alpha0_deg`` is flown, then bisection to
    ``resolution_deg`` above the last one that recovers; ``islands_deg`` lists the
    grid points above the first failure that recover again.

    For a Python policy ``bracket_deg=(lo, hi)`` (lo recovers, hi does not) skips the
    scan and only bisects (``islands_deg`` is then None): a full scan flies about a
    thousand episodes from Python.
    """
    spec = make_spec(env_id, env_kwargs)
    native = _native_controller(policy)
    if native is not None and bracket_deg is None:
        return _native.envelope(spec, native, max_alpha0_deg, scan_step_deg, resolution_deg)
    for key, v in (
        ("max_alpha0_deg", max_alpha0_deg),
        ("scan_step_deg", scan_step_deg),
        ("resolution_deg", resolution_deg),
    ):
        if not (math.isfinite(v) and v > 0.0):
            raise ValueError(f"{key}={v!r}: must be a positive finite number")
    if native is not None:
        env = None

        def recovers(a: float) -> bool:
            return _native.run_protocol(spec, native, [math.radians(a), 0.0, 0.0])["recovered"]
    else:
        env = F8StallEnv(env_id, **env_kwargs)

        def recovers(a: float) -> bool:
            return fly(env, policy, [math.radians(a), 0.0, 0.0])["recovered"]

    islands: list[float] | None
    if bracket_deg is not None:
        lo, hi = (float(x) for x in bracket_deg)
        if not lo < hi:
            raise ValueError(f"bracket_deg={bracket_deg!r}: must be (lo, hi) with lo < hi")
        if not recovers(lo):
            raise ValueError(f"bracket_deg={bracket_deg!r}: does not recover from lo = {lo} deg")
        if recovers(hi):
            raise ValueError(f"bracket_deg={bracket_deg!r}: recovers from hi = {hi} deg")
        islands = None
    else:
        n = round(max_alpha0_deg / scan_step_deg)
        fail = next((i for i in range(n + 1) if not recovers(i * scan_step_deg)), None)
        if fail is None:
            return {"alpha0_deg": max_alpha0_deg, "first_failure_deg": None, "islands_deg": []}
        if fail == 0:
            return {"alpha0_deg": 0.0, "first_failure_deg": 0.0, "islands_deg": []}
        lo, hi = (fail - 1) * scan_step_deg, fail * scan_step_deg
        islands = [i * scan_step_deg for i in range(fail + 1, n + 1) if recovers(i * scan_step_deg)]
    while hi - lo > resolution_deg * 0.5:
        mid = 0.5 * (lo + hi)
        if recovers(mid):
            lo = mid
        else:
            hi = mid
    return {
        "alpha0_deg": math.floor(lo / resolution_deg) * resolution_deg,
        "first_failure_deg": hi,
        "islands_deg": islands,
    }
