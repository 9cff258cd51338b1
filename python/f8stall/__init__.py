"""f8stall: the F-8 Crusader stall-recovery benchmark.

``import f8stall`` registers every built-in spec as a Gymnasium id (``F8Stall-v0``,
``F8StallFull-v0``, ``F8StallLag-v0``, and the robustness suite's ``F8StallRobust-v0``
and ``F8StallFault-v0``); ``gymnasium.make("f8stall:F8Stall-v0")``
imports it on its own.
"""

from __future__ import annotations

import gymnasium

from f8stall._native import NativeController, Spec, SpecError, builtin_spec_ids
from f8stall.env import F8StallEnv
from f8stall.policies import (
    AdaptiveCriticPolicy,
    GarrardJordanPolicy,
    LinearPolicy,
    NativePolicy,
    OnlineAdaptiveCriticPolicy,
    classical_policies,
    load_policy,
)
from f8stall.protocol import envelope, run_protocol, run_protocols, simulate
from f8stall.region import recovery_region
from f8stall.robust import recovery_probability, robust_envelope
from f8stall.vector import F8StallVectorEnv


def register_envs() -> list[str]:
    """Register every built-in spec with Gymnasium (once); returns the ids."""
    ids = builtin_spec_ids()
    for env_id in ids:
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="f8stall.env:F8StallEnv",
            vector_entry_point="f8stall.vector:F8StallVectorEnv",
            # None: the env truncates itself at its horizon, which follows dt,
            # action_repeat and horizon_s (a registered step count would not).
            max_episode_steps=None,
            kwargs={"env_id": env_id},
        )
    return ids


ENV_IDS = register_envs()

__all__ = [
    "AdaptiveCriticPolicy",
    "OnlineAdaptiveCriticPolicy",
    "ENV_IDS",
    "F8StallEnv",
    "F8StallVectorEnv",
    "GarrardJordanPolicy",
    "LinearPolicy",
    "NativeController",
    "NativePolicy",
    "Spec",
    "SpecError",
    "builtin_spec_ids",
    "classical_policies",
    "envelope",
    "load_policy",
    "recovery_region",
    "recovery_probability",
    "robust_envelope",
    "register_envs",
    "run_protocol",
    "run_protocols",
    "simulate",
]
