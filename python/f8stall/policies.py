"""The classical controllers as stable-baselines3-style policies.

``predict`` maps observations to actions in the env's units (the elevator command
over its limit, clipped to [-1, 1]), one observation ``(3,)`` or a batch ``(n, 3)``
(``4`` with the actuator lag), so ``stable_baselines3.common.evaluation.evaluate_policy``
takes these objects. The law itself runs in Rust (``f8stall._native.NativeController``),
and ``f8stall.run_protocol`` / ``f8stall.envelope`` fly it natively.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from typing import Any, Literal, overload

import numpy as np

from f8stall._native import AdaptingController, NativeController, Spec
from f8stall._native import load_adapting_policy as _load_adapting_policy
from f8stall._native import load_policy as _load_policy


class NativePolicy:
    """Any native controller (an ``f8_plant::Controller`` in Rust) as a policy.

    ``elevator_limit_deg`` must be the env's: it converts the law's command (rad)
    into the env's action units.
    """

    def __init__(self, controller: NativeController, elevator_limit_deg: float = 25.0):
        if not (math.isfinite(elevator_limit_deg) and elevator_limit_deg > 0.0):
            raise ValueError(
                f"elevator_limit_deg={elevator_limit_deg!r}: must be a positive finite number"
            )
        self.native_controller = controller
        self.elevator_limit_deg = float(elevator_limit_deg)
        self._limit_rad = math.radians(self.elevator_limit_deg)

    @property
    def name(self) -> str:
        return self.native_controller.name

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """``(action, state)``: action ``(1,)`` for one observation, ``(n, 1)`` for a
        batch; ``state`` is passed through (the laws are memoryless)."""
        obs = np.asarray(observation)
        if obs.dtype not in (np.float32, np.float64):
            obs = obs.astype(np.float64)
        if obs.ndim == 1:
            return self.native_controller.actions(obs[None, :], self._limit_rad)[0], state
        if obs.ndim == 2:
            return self.native_controller.actions(obs, self._limit_rad), state
        raise ValueError(
            f"observation has shape {obs.shape}: expected (3,), (4,) or a batch (n, 3|4)"
        )

    def command_rad(self, state: np.ndarray) -> float:
        """The law's elevator command (rad, before saturation) at a plant state."""
        return self.native_controller.command(np.asarray(state, dtype=np.float64).tolist())

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, elevator_limit_deg={self.elevator_limit_deg})"


class LinearPolicy(NativePolicy):
    """The paper's LQR law ``u = -K x`` (``u = -0.052559 alpha + 0.5 theta + 0.521044 q``)."""

    def __init__(self, elevator_limit_deg: float = 25.0):
        super().__init__(NativeController.linear(), elevator_limit_deg)


class GarrardJordanPolicy(NativePolicy):
    """Garrard and Jordan's power-series law of order 2 or 3."""

    def __init__(self, order: int = 3, elevator_limit_deg: float = 25.0):
        if order == 2:
            controller = NativeController.second_order()
        elif order == 3:
            controller = NativeController.third_order()
        else:
            raise ValueError(f"order={order!r}: Garrard and Jordan's laws are of order 2 or 3")
        self.order = order
        super().__init__(controller, elevator_limit_deg)


def classical_policies(elevator_limit_deg: float = 25.0) -> list[NativePolicy]:
    """The paper's three laws, in its table's order: linear, 2nd and 3rd order."""
    return [
        LinearPolicy(elevator_limit_deg),
        GarrardJordanPolicy(2, elevator_limit_deg),
        GarrardJordanPolicy(3, elevator_limit_deg),
    ]


class AdaptiveCriticPolicy(NativePolicy):
    """The adaptive critic's trained action network, from an ``ac-train`` policy file.

    ``spec`` is the env spec it was trained for (``spec.id`` the Gymnasium id to fly it
    on); the network runs in Rust, clipped to that spec's elevator limit. A file whose
    training is not complete (a run's ``.ckpt`` checkpoint, or the file of a run that
    stopped early) is refused unless ``allow_incomplete``.
    """

    def __init__(self, path: str | os.PathLike[str], *, allow_incomplete: bool = False):
        controller, spec = _load_policy(os.fspath(path), allow_incomplete)
        self.path = os.fspath(path)
        self.spec: Spec = spec
        super().__init__(controller, spec.elevator_limit_deg)

    @property
    def env_id(self) -> str:
        return self.spec.id


class OnlineAdaptiveCriticPolicy:
    """The adaptive critic's policy adapting online (incremental DHP,
    docs/adaptive-critic.md "Online adaptation"): from the trained networks, each
    control interval it updates an RLS model of the measured transitions and takes one
    action and one critic step on the DHP targets built on it.

    Stateful: row ``i`` of the observation batches ``predict`` is given has its own
    controller, reset where ``episode_start[i]`` is true (and all of them when the
    number of rows changes, or by ``reset()``); without ``episode_start`` the rows go
    on from where they were. ``f8stall.run_protocol``, ``envelope`` and
    ``robust_envelope`` fly it natively, each flight from a reset controller.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        allow_incomplete: bool = False,
        adaptation: Mapping[str, Any] | None = None,
    ):
        if adaptation is not None and not isinstance(adaptation, Mapping):
            raise TypeError(f"adaptation={adaptation!r}: expected a dict of parameters")
        if adaptation is not None:
            for key, value in adaptation.items():
                # JSON has no NaN or infinity: name the value here, not the parse error.
                if isinstance(value, float) and not math.isfinite(value):
                    raise ValueError(f"adaptation.{key} = {value}: must be a finite number")
        text = None if adaptation is None else json.dumps(dict(adaptation))
        controller, spec = _load_adapting_policy(os.fspath(path), allow_incomplete, text)
        self.native_controller: AdaptingController = controller
        self.path = os.fspath(path)
        self.spec: Spec = spec
        self.elevator_limit_deg = float(spec.elevator_limit_deg)
        self._limit_rad = math.radians(self.elevator_limit_deg)

    @property
    def name(self) -> str:
        return self.native_controller.name

    @property
    def env_id(self) -> str:
        return self.spec.id

    @property
    def adaptation(self) -> dict[str, Any]:
        """The adaptation's parameters, every key."""
        return dict(json.loads(self.native_controller.adaptation))

    def reset(self) -> None:
        """Forget every row's episode."""
        self.native_controller.reset()

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """``(action, state)`` as the laws' ``predict``; ``episode_start`` (one bool,
        or one per row) resets the rows whose episode starts; ``state`` is passed
        through (the controllers keep their own)."""
        obs = np.asarray(observation)
        if obs.dtype not in (np.float32, np.float64):
            obs = obs.astype(np.float64)
        if obs.ndim not in (1, 2):
            raise ValueError(
                f"observation has shape {obs.shape}: expected (3,), (4,) or a batch (n, 3|4)"
            )
        batch = obs[None, :] if obs.ndim == 1 else obs
        starts = None
        if episode_start is not None:
            starts = [bool(s) for s in np.asarray(episode_start, dtype=bool).reshape(-1)]
        actions = self.native_controller.actions(batch, self._limit_rad, starts)
        return (actions[0] if obs.ndim == 1 else actions), state

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.path!r})"


@overload
def load_policy(
    path: str | os.PathLike[str],
    *,
    allow_incomplete: bool = ...,
    adapt: Literal[False] = ...,
    adaptation: None = ...,
) -> AdaptiveCriticPolicy: ...
@overload
def load_policy(
    path: str | os.PathLike[str],
    *,
    allow_incomplete: bool = ...,
    adapt: Literal[True],
    adaptation: Mapping[str, Any] | None = ...,
) -> OnlineAdaptiveCriticPolicy: ...
def load_policy(
    path: str | os.PathLike[str],
    *,
    allow_incomplete: bool = False,
    adapt: bool = False,
    adaptation: Mapping[str, Any] | None = None,
) -> AdaptiveCriticPolicy | OnlineAdaptiveCriticPolicy:
    """The policy of an ``ac-train train --out FILE`` run, with the same ``predict`` as
    the classical laws. A missing file raises ``FileNotFoundError``; a malformed,
    truncated or mismatched one ``ValueError`` naming the problem, and so does one whose
    training is not complete (``FILE.ckpt`` of an interrupted run) unless
    ``allow_incomplete=True``.

    ``adapt=True``: the policy adapting online (``OnlineAdaptiveCriticPolicy``), its
    state cleared at each ``episode_start``; ``adaptation`` sets some of its parameters
    (``forgetting``, ``initial_covariance``, ``excitation``, ``warmup_updates``,
    ``critic_rate``, ``actor_rate``, ``max_weight_change``; an unknown key or a bad value
    is a ``ValueError`` naming it)."""
    if not isinstance(adapt, bool):
        raise TypeError(f"adapt={adapt!r}: expected True or False")
    if adapt:
        return OnlineAdaptiveCriticPolicy(
            path, allow_incomplete=allow_incomplete, adaptation=adaptation
        )
    if adaptation is not None:
        raise ValueError("adaptation= needs adapt=True")
    return AdaptiveCriticPolicy(path, allow_incomplete=allow_incomplete)
