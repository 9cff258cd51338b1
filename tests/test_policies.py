"""The classical controllers as SB3-style policies."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import f8stall
from f8stall import GarrardJordanPolicy, LinearPolicy, NativeController, classical_policies


def test_classical_policies_are_the_paper_three():
    assert [p.name for p in classical_policies()] == ["linear", "2nd order", "3rd order"]
    assert NativeController.third_order().name == "3rd order"


@pytest.mark.parametrize("policy", classical_policies(), ids=lambda p: p.name)
def test_predict_single_and_batched(policy):
    rng = np.random.default_rng(0)
    batch = rng.uniform(-0.8, 0.8, size=(64, 3)).astype(np.float32)
    actions, state = policy.predict(batch, state="kept", episode_start=np.ones(64, dtype=bool))
    assert actions.shape == (64, 1) and actions.dtype == np.float32 and state == "kept"
    assert np.all(np.abs(actions) <= 1.0) and np.any(np.abs(actions) == 1.0)
    for obs, action in zip(batch, actions, strict=True):
        single, _ = policy.predict(obs)
        assert single.shape == (1,) and single == action
        u = policy.command_rad(obs.astype(np.float64))
        assert single[0] == np.float32(np.clip(u / math.radians(25.0), -1.0, 1.0))
    lag_obs = np.concatenate([batch, np.zeros((64, 1), np.float32)], axis=1)
    np.testing.assert_array_equal(policy.predict(lag_obs)[0], actions)


def test_predict_rejects_bad_observations():
    with pytest.raises(ValueError, match=r"\(2, 2, 3\)"):
        LinearPolicy().predict(np.zeros((2, 2, 3)))
    with pytest.raises(ValueError, match=r"\[2, 5\]"):
        LinearPolicy().predict(np.zeros((2, 5)))
    with pytest.raises(ValueError, match="order=4"):
        GarrardJordanPolicy(4)
    with pytest.raises(ValueError, match="elevator_limit_deg"):
        LinearPolicy(elevator_limit_deg=0.0)


def test_linear_gain_is_the_papers():
    k = [-LinearPolicy().command_rad(np.eye(3)[i]) for i in range(3)]
    np.testing.assert_allclose(k, [0.052559, -0.5, -0.521044], atol=1e-6)


@pytest.mark.parametrize("policy", classical_policies(), ids=lambda p: p.name)
def test_evaluate_policy_takes_them_and_scores_minus_the_protocol_cost(policy):
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: Monitor(gym.make("F8Stall-v0"))])
    venv.seed(3)
    rewards, lengths = evaluate_policy(policy, venv, n_eval_episodes=3, return_episode_rewards=True)
    # The same initial states (float64, from the same seed), flown natively.
    env = gym.make("F8Stall-v0")
    starts = []
    for k in range(3):
        env.reset(seed=3 if k == 0 else None)
        starts.append(env.unwrapped.state[:3].tolist())
    for reward, length, start in zip(rewards, lengths, starts, strict=True):
        native = f8stall.run_protocol(policy, state=start)
        expected = -native["cost"] - (100.0 if native["diverged"] else 0.0)
        assert length == native["steps"]
        # The policy saw float32 observations, the native law float64 states.
        assert reward == pytest.approx(expected, rel=1e-4)
