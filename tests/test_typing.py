"""``f8stall.typing``: the dicts f8stall returns have the keys and the value types of
their TypedDicts."""

from __future__ import annotations

import math
import types
import typing

import gymnasium as gym
import numpy as np
import pytest

import f8stall
from f8stall.typing import EnvelopeResult, EpisodeMetrics, ProtocolResult, StepInfo


def is_of(value, tp) -> bool:
    """``value`` is of the annotation ``tp``, strictly (a bool is no int, an int or a
    numpy scalar no float)."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        return any(is_of(value, arg) for arg in args)
    if origin is list:
        return type(value) is list and all(is_of(v, args[0]) for v in value)
    if tp is type(None):
        return value is None
    return type(value) is tp


def assert_conforms(value: dict, typed_dict) -> None:
    hints = typing.get_type_hints(typed_dict)
    missing, extra = typed_dict.__required_keys__ - set(value), set(value) - set(hints)
    assert not missing and not extra, f"missing {sorted(missing)}, extra {sorted(extra)}"
    for key, v in value.items():
        assert is_of(v, hints[key]), f"{typed_dict.__name__}[{key!r}] = {v!r}: not {hints[key]}"


class ZeroElevator:
    """A Python policy: the elevator at neutral."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros(1, dtype=np.float32), state


def test_episode_metrics_are_the_native_metric_names():
    assert list(typing.get_type_hints(EpisodeMetrics)) == f8stall._native.METRIC_NAMES
    assert ProtocolResult.__required_keys__ == {*f8stall._native.METRIC_NAMES, "return"}
    assert StepInfo.__required_keys__ == {"elevator_deg", "altitude_m"}
    assert StepInfo.__optional_keys__ == set(f8stall._native.METRIC_NAMES)


@pytest.mark.parametrize("env_id", f8stall.ENV_IDS)
def test_step_infos_and_episode_metrics(env_id):
    env = gym.make(env_id, horizon_s=0.5)
    env.reset(seed=0)
    assert_conforms(env.unwrapped.episode_metrics(), EpisodeMetrics)
    done = False
    while not done:
        *_, terminated, truncated, info = env.step(env.action_space.sample())
        done = terminated or truncated
        assert_conforms(info, StepInfo)
        assert done == ("cost" in info)
    assert_conforms({k: info[k] for k in f8stall._native.METRIC_NAMES}, EpisodeMetrics)
    assert_conforms(env.unwrapped.episode_metrics(), EpisodeMetrics)


@pytest.mark.parametrize(
    ("policy", "alpha0_deg", "recovered"),
    [
        (f8stall.LinearPolicy(), 20.0, True),  # flown natively
        (f8stall.LinearPolicy(), 50.0, False),  # diverges: no recovery time
        (ZeroElevator(), 20.0, False),  # flown through the env
    ],
)
def test_run_protocol_gives_a_protocol_result(policy, alpha0_deg, recovered):
    result = f8stall.run_protocol(policy, alpha0_deg=alpha0_deg)
    assert_conforms(result, ProtocolResult)
    assert result["recovered"] is recovered
    assert math.isnan(result["recovery_time_s"]) is not recovered
    penalty = 100.0 if result["diverged"] else 0.0
    assert result["return"] == pytest.approx(-result["cost"] - penalty, rel=1e-12)


def test_envelope_gives_an_envelope_result():
    result = f8stall.envelope(f8stall.LinearPolicy())
    assert_conforms(result, EnvelopeResult)
    assert 25.0 < result["alpha0_deg"] < result["first_failure_deg"] < 26.0
