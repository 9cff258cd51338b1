"""``f8stall.load_policy``: the adaptive critic's policy file flown from Python."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import f8stall


@pytest.fixture(scope="module")
def policy_path(ac_tiny_policy) -> Path:
    return ac_tiny_policy


@pytest.mark.slow
def test_loads_with_its_spec(policy_path):
    policy = f8stall.load_policy(policy_path)
    assert isinstance(policy, f8stall.NativePolicy)
    assert policy.name == "adaptive critic"
    assert policy.env_id == "F8Stall-v0"
    assert policy.elevator_limit_deg == 25.0


@pytest.mark.slow
def test_native_protocol_equals_flying_the_env(policy_path):
    policy = f8stall.load_policy(policy_path)
    native = f8stall.run_protocol(policy, alpha0_deg=20.0)
    env = gym.make("F8Stall-v0")
    obs, _ = env.reset(options={"alpha0_deg": 20.0})
    total, done = 0.0, False
    while not done:
        action, _ = policy.predict(obs)
        assert action.shape == (1,) and abs(action[0]) <= 1.0
        obs, reward, terminated, truncated, _ = env.step(action)
        total += reward
        done = terminated or truncated
    assert native["recovered"]
    # The env hands the policy float32 observations, the native protocol float64 ones.
    assert total == pytest.approx(-native["cost"], rel=1e-4)


@pytest.mark.slow
def test_evaluate_policy_takes_it(policy_path):
    from stable_baselines3.common.evaluation import evaluate_policy

    policy = f8stall.load_policy(policy_path)
    env = gym.make("F8Stall-v0", max_episode_steps=200)
    mean, _ = evaluate_policy(policy, env, n_eval_episodes=2, warn=False)
    assert np.isfinite(mean) and mean < 0.0


def test_missing_file_is_named(tmp_path):
    missing = tmp_path / "nope.json"
    with pytest.raises(FileNotFoundError, match="nope.json"):
        f8stall.load_policy(missing)


@pytest.mark.slow
def test_truncated_and_mismatched_files_fail_clearly(policy_path, tmp_path):
    text = policy_path.read_text()
    truncated = tmp_path / "truncated.json"
    truncated.write_text(text[: len(text) // 2])
    with pytest.raises(ValueError) as excinfo:
        f8stall.load_policy(truncated)
    assert str(excinfo.value)
    assert truncated.read_text() == text[: len(text) // 2], "a failed load must not touch the file"

    data = json.loads(text)
    data["schema_version"] = 999
    wrong = tmp_path / "wrong-version.json"
    wrong.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="999"):
        f8stall.load_policy(wrong)


@pytest.mark.slow
def test_the_adaptive_critic_pickles_and_flies_the_same(policy_path):
    import pickle

    policy = f8stall.load_policy(policy_path)
    back = pickle.loads(pickle.dumps(policy))
    assert back.env_id == policy.env_id
    obs = np.array([[0.5, 0.02, -0.1], [0.1, 0.0, 0.0]], dtype=np.float32)
    np.testing.assert_array_equal(back.predict(obs)[0], policy.predict(obs)[0])
    # repr: NaN (no recovery time) equals itself there.
    assert repr(f8stall.run_protocol(back, alpha0_deg=37.0)) == repr(
        f8stall.run_protocol(policy, alpha0_deg=37.0)
    )
