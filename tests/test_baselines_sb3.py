"""f8stall.sb3.F8StallSB3VecEnv: the native vector env behind stable-baselines3's VecEnv API.

The reference is SB3's own DummyVecEnv over single F8StallEnv's: same seeds, same
actions, so the same observations, rewards, dones and infos the SB3 algorithms read
(terminal_observation, TimeLimit.truncated), and SB3's wrappers work on top.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv, VecCheckNan, VecMonitor, VecNormalize

import f8stall  # noqa: F401  (registers the ids)
from f8stall.sb3 import F8StallSB3VecEnv

N, STEPS = 3, 7


def _dummy(n: int, **kwargs) -> DummyVecEnv:
    return DummyVecEnv([lambda: gym.make("F8Stall-v0", **kwargs) for _ in range(n)])


def _actions(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.uniform(-1, 1, size=(n, 1)).astype(np.float32)


def test_matches_dummy_vec_env_through_truncations():
    ours = F8StallSB3VecEnv(num_envs=N, max_episode_steps=STEPS)
    ref = _dummy(N, max_episode_steps=STEPS)
    ours.seed(11)
    ref.seed(11)
    np.testing.assert_array_equal(ours.reset(), ref.reset())
    rng = np.random.default_rng(0)
    ended = 0
    episode_return = np.zeros(N)
    for _ in range(3 * STEPS + 2):
        a = _actions(rng, N)
        o1, r1, d1, i1 = ours.step(a)
        o2, r2, d2, i2 = ref.step(a)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_allclose(r1, r2, rtol=1e-6)
        np.testing.assert_array_equal(d1, d2)
        episode_return += r2
        for k in np.flatnonzero(d1):
            ended += 1
            assert i1[k]["TimeLimit.truncated"] is True
            assert i2[k]["TimeLimit.truncated"] is True
            np.testing.assert_array_equal(
                i1[k]["terminal_observation"], i2[k]["terminal_observation"]
            )
            # SAME_STEP: the returned observation already starts the next episode.
            assert not np.array_equal(o1[k], i1[k]["terminal_observation"])
            # The protocol metrics of the episode come along (the reward is -cost).
            assert i1[k]["cost"] == pytest.approx(-episode_return[k], rel=1e-5)
            assert i1[k]["steps"] == STEPS
            episode_return[k] = 0.0
    assert ended == 3 * N


def test_termination_is_not_a_truncation():
    ours = F8StallSB3VecEnv(num_envs=2)
    # Just below the divergence bound, elevator full nose-up: it departs at once.
    ours.set_options({"alpha0_deg": 59.5})
    ours.reset()
    for _ in range(200):
        _, rewards, dones, infos = ours.step(-np.ones((2, 1), dtype=np.float32))
        if dones.any():
            break
    assert dones.all()
    for info in infos:
        assert info["TimeLimit.truncated"] is False
        assert info["diverged"] is True and info["recovered"] is False
        assert abs(info["terminal_observation"][0]) == pytest.approx(np.radians(60.0), rel=1e-6)
    assert (rewards < -50).all()  # the divergence penalty


def test_sb3_wrappers_run_on_it():
    venv = VecCheckNan(
        VecNormalize(VecMonitor(F8StallSB3VecEnv(num_envs=2, max_episode_steps=5))),
        raise_exception=True,
    )
    venv.seed(0)
    venv.reset()
    total = np.zeros(2)
    for _ in range(5):
        _, _, dones, infos = venv.step(np.zeros((2, 1), dtype=np.float32))
        total += venv.get_original_reward()
    assert dones.all()
    for k, info in enumerate(infos):
        assert info["episode"]["l"] == 5
        assert info["episode"]["r"] == pytest.approx(total[k], rel=1e-5)
        assert info["episode"]["r"] == pytest.approx(-info["cost"], rel=1e-5)


@pytest.mark.slow  # SB3 training
def test_ppo_learns_a_rollout_on_it():
    from stable_baselines3 import PPO

    venv = F8StallSB3VecEnv(num_envs=2, max_episode_steps=50)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(128)
    assert model.num_timesteps == 128
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (2, 1)


def test_bad_input_is_named():
    venv = F8StallSB3VecEnv(num_envs=2)
    venv.reset()
    with pytest.raises(ValueError, match=r"actions of shape \(3, 1\)"):
        venv.step(np.zeros((3, 1), dtype=np.float32))
    with pytest.raises(ValueError, match="SAME_STEP"):
        F8StallSB3VecEnv(num_envs=2, autoreset_mode="next_step")
    with pytest.raises(AttributeError, match="env_method.*'seed'.*episode_metrics"):
        venv.env_method("seed")
    with pytest.raises(ValueError, match="non-finite|NaN|nan|finite"):
        venv.step(np.full((2, 1), np.nan, dtype=np.float32))


def test_env_method_answers_per_sub_env_like_dummy_vec_env():
    venv = F8StallSB3VecEnv(num_envs=3)
    venv.seed(0)
    venv.reset()
    venv.step(np.zeros((3, 1), dtype=np.float32))
    metrics = venv.env_method("episode_metrics", indices=[0, 2])
    assert [m["steps"] for m in metrics] == [1, 1]
    assert venv.env_method("render") == [None, None, None]


def test_every_step_says_time_limit_truncated_and_an_ended_episode_its_return():
    """What DummyVecEnv + Monitor report: SB3 logs ep_rew_mean without VecMonitor."""
    venv = F8StallSB3VecEnv(num_envs=2, max_episode_steps=3)
    venv.seed(1)
    venv.reset()
    total = np.zeros(2)
    for _ in range(3):
        _, rewards, dones, infos = venv.step(np.zeros((2, 1), dtype=np.float32))
        total += rewards
        assert all("TimeLimit.truncated" in i for i in infos)
    assert dones.all() and all(i["TimeLimit.truncated"] for i in infos)
    for i, info in enumerate(infos):
        assert info["episode"]["l"] == 3
        assert info["episode"]["r"] == pytest.approx(total[i], rel=1e-6)
        assert info["episode"]["t"] >= 0.0
