"""What a hostile or careless caller gets: a clear error naming the value, never a
panic, an abort, a hang or a silently absurd plant (issue: env core, points 2, 5, 6)."""

from __future__ import annotations

import copy
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest

import f8stall
from f8stall import F8StallVectorEnv, GarrardJordanPolicy, LinearPolicy


def test_a_law_on_an_empty_batch_gives_an_empty_batch_not_a_panic():
    actions, _ = GarrardJordanPolicy(3).predict(np.zeros((0, 3), dtype=np.float32))
    assert actions.shape == (0, 1) and actions.dtype == np.float32


def test_a_law_refuses_a_nan_observation_naming_it():
    obs = np.array([[0.1, 0.0, 0.0], [np.nan, 0.0, 0.0]], dtype=np.float32)
    with pytest.raises(ValueError, match="observation 1 holds NaN"):
        LinearPolicy().predict(obs)


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"dt": 1e100}, "dt_s"),
        ({"dt": 1e3}, "dt_s"),
        ({"substeps": 10**8}, "substeps"),
        ({"dt": float("nan")}, "dt=nan"),
        ({"horizon_s": float("inf")}, "horizon_s=inf"),
        ({"action_repeat": 0}, "action_repeat"),
        ({"divergence": {"alpha_deg": float("nan")}}, "divergence.alpha_deg=nan"),
        ({"substeps": 10**400}, "substeps="),
    ],
)
def test_absurd_spec_values_are_refused_naming_the_keyword(kwargs, named):
    with pytest.raises(f8stall.SpecError, match=named) as excinfo:
        gym.make("F8Stall-v0", **kwargs)
    assert isinstance(excinfo.value, ValueError)
    assert "malformed overrides: expected value" not in str(excinfo.value)


def test_numpy_scalars_are_valid_keyword_values():
    env = gym.make("F8Stall-v0", dt=np.float32(0.02), substeps=np.int64(2))
    assert env.unwrapped.plant_spec.dt_s == pytest.approx(0.02)
    assert env.unwrapped.plant_spec.substeps == 2


def test_an_overflowing_alpha0_is_a_value_error_naming_it():
    env = gym.make("F8Stall-v0")
    with pytest.raises(ValueError, match="alpha0_deg"):
        env.reset(options={"alpha0_deg": 10**400})


def test_episode_metrics_before_any_reset_is_an_error_not_a_recovery():
    env = gym.make("F8Stall-v0")
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.episode_metrics()


def test_an_unaligned_action_array_is_read_right():
    """Before: read through an aligned pointer (undefined behaviour)."""
    raw = np.zeros(9, dtype=np.uint8)
    unaligned = np.frombuffer(raw.data, dtype=np.float64, count=1, offset=1)
    unaligned[...] = 0.25
    assert not unaligned.flags.aligned
    a, b = gym.make("F8Stall-v0"), gym.make("F8Stall-v0")
    a.reset(seed=0)
    b.reset(seed=0)
    np.testing.assert_array_equal(a.step(unaligned)[0], b.step(np.array([0.25]))[0])
    strided = np.array([[0.25, 9.0]])[:, 0]
    np.testing.assert_array_equal(a.step(strided)[0], b.step(np.array([0.25]))[0])


def test_vector_outputs_are_fully_written_every_step():
    """Before: created uninitialised; now every element is the step's own."""
    vec = F8StallVectorEnv(num_envs=5, max_episode_steps=2)
    vec.reset(seed=0)
    for _ in range(5):
        obs, rewards, terminated, truncated, info = vec.step(np.zeros((5, 1), np.float32))
        assert np.isfinite(obs).all() and np.isfinite(rewards).all()
        assert terminated.dtype == truncated.dtype == np.bool_
        assert set(np.unique(terminated.view(np.uint8))) <= {0, 1}


def test_laws_and_specs_pickle():
    for policy in f8stall.classical_policies():
        back = pickle.loads(pickle.dumps(policy))
        obs = np.array([[0.4, 0.01, -0.02]], dtype=np.float32)
        np.testing.assert_array_equal(back.predict(obs)[0], policy.predict(obs)[0])
        assert back.name == policy.name
    spec = f8stall.Spec.builtin("F8StallLag-v0")
    assert pickle.loads(pickle.dumps(spec)) == spec
    assert copy.deepcopy(spec).to_json() == spec.to_json()


def test_a_tampered_env_pickle_is_refused_naming_the_problem():
    env = gym.make("F8Stall-v0").unwrapped
    env.reset(seed=0)
    text = env._core.to_json()
    with pytest.raises(ValueError, match="malformed env core state"):
        f8stall._native.EnvCore.from_json(text.replace('"dt_s":0.01', '"dt_s":-1.0'))
    with pytest.raises(ValueError, match="malformed env core state"):
        f8stall._native.EnvCore.from_json(text[: len(text) // 2])


def test_subproc_vec_env_reads_the_spec_from_its_workers():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = make_vec_env("f8stall:F8Stall-v0", n_envs=2, vec_env_cls=SubprocVecEnv)
    try:
        specs = venv.get_attr("plant_spec")
        assert [s.id for s in specs] == ["F8Stall-v0", "F8Stall-v0"]
        assert math.isclose(specs[0].dt_s, 0.01)
    finally:
        venv.close()
