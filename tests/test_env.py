"""F8StallEnv: registration, SB3's checker, spaces, seeding, options, actions, kwargs,
render (Gymnasium's own checks: test_gym_conformance.py)."""

from __future__ import annotations

import math
import re
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import f8stall
from f8stall import F8StallEnv, LinearPolicy

IDS = ["F8Stall-v0", "F8StallFull-v0", "F8StallLag-v0", "F8StallRobust-v0", "F8StallFault-v0"]


def test_every_builtin_spec_is_registered_and_truncates_at_its_own_horizon():
    assert sorted(f8stall.builtin_spec_ids()) == sorted(IDS)
    for env_id in IDS:
        spec = gym.spec(env_id)
        # No TimeLimit of a fixed step count: it would be wrong for other dt or horizon_s.
        assert spec.max_episode_steps is None
        assert f8stall.Spec.builtin(env_id).max_episode_steps == 3000
        assert spec.vector_entry_point == "f8stall.vector:F8StallVectorEnv"


@pytest.mark.parametrize(
    ("kwargs", "steps"),
    [({}, 3000), ({"horizon_s": 60.0}, 6000), ({"dt": 0.005}, 6000), ({"action_repeat": 7}, 429)],
)
def test_horizon_and_dt_overrides_truncate_at_the_horizon_with_the_metrics(kwargs, steps):
    """Before: the registered max_episode_steps=3000 cut 60 s and dt=0.005 episodes at
    3000 steps, with no metrics in that info."""
    for env in (gym.make("F8Stall-v0", **kwargs), gym.make_vec("F8Stall-v0", 1, **kwargs)):
        env.reset(seed=0, options=None if hasattr(env, "num_envs") else {"alpha0_deg": 20.0})
        action = np.zeros((1, 1) if hasattr(env, "num_envs") else (1,), dtype=np.float32)
        taken, terminated, truncated = 0, False, False
        while not (np.any(terminated) or np.any(truncated)):
            _, _, terminated, truncated, info = env.step(action)
            taken += 1
        assert taken == steps and np.all(truncated), (kwargs, taken)
        assert np.all(info["steps"] == round(30.0 / 0.01) * (2 if steps == 6000 else 1))
        assert "recovered" in info


def test_module_prefixed_id_works_without_importing_f8stall():
    code = (
        "import sys, gymnasium\n"
        "assert 'f8stall' not in sys.modules\n"
        "env = gymnasium.make('f8stall:F8Stall-v0')\n"
        "obs, _ = env.reset(seed=0)\n"
        "print(type(env.unwrapped).__name__, obs.shape)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["F8StallEnv", "(3,)"]


@pytest.mark.parametrize("env_id", IDS)
def test_sb3_env_checker_passes_without_warnings(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env, warn=True)
    assert [str(w.message) for w in caught] == []


def test_spaces():
    env = gym.make("F8Stall-v0")
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    obs_space = env.observation_space
    assert obs_space.shape == (3,) and obs_space.dtype == np.float32
    np.testing.assert_allclose(obs_space.high, np.deg2rad([60.0, 90.0, 200.0]), rtol=1e-6)
    np.testing.assert_array_equal(obs_space.low, -obs_space.high)
    lag = gym.make("F8StallLag-v0")
    assert lag.observation_space.shape == (4,)
    assert lag.observation_space.high[3] == np.float32(math.radians(25.0))


def fly_random(env, seed, steps, action_seed=1):
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed)
    record = [(obs.tobytes(), 0.0, False, False, info)]
    for _ in range(steps):
        action = rng.uniform(-1.2, 1.2, size=(1,)).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        record.append((obs.tobytes(), reward, terminated, truncated, info))
        if terminated or truncated:
            obs, info = env.reset()
            record.append((obs.tobytes(), 0.0, False, False, info))
    return record


def test_same_seed_same_episode_bit_for_bit():
    a = fly_random(gym.make("F8Stall-v0", horizon_s=2.0), seed=7, steps=700)
    b = fly_random(gym.make("F8Stall-v0", horizon_s=2.0), seed=7, steps=700)
    assert repr(a) == repr(b)  # repr: NaN (no recovery time) equals itself
    c = fly_random(gym.make("F8Stall-v0", horizon_s=2.0), seed=8, steps=700)
    assert a[0][0] != c[0][0]


def test_initial_states_come_from_the_spec_ranges():
    env = gym.make("F8Stall-v0")
    env.reset(seed=0)
    starts = np.array([env.reset()[0] for _ in range(200)])
    low = np.deg2rad([10.0, -5.0, -5.0])
    high = np.deg2rad([35.0, 5.0, 5.0])
    assert np.all(starts >= low - 1e-6) and np.all(starts <= high + 1e-6)
    assert starts[:, 0].std() > np.deg2rad(5.0)


def test_reset_options():
    env = gym.make("F8Stall-v0")
    obs, _ = env.reset(options={"alpha0_deg": 30.0})
    np.testing.assert_array_equal(obs, np.float32([math.radians(30.0), 0.0, 0.0]))
    np.testing.assert_array_equal(env.unwrapped.state, [math.radians(30.0), 0.0, 0.0, 0.0])
    obs, _ = env.reset(options={"state": [0.1, -0.2, 0.3]})
    np.testing.assert_array_equal(obs, np.float32([0.1, -0.2, 0.3]))
    lag = gym.make("F8StallLag-v0")
    obs, _ = lag.reset(options={"state": [0.1, 0.0, 0.0, -0.2]})
    np.testing.assert_array_equal(obs, np.float32([0.1, 0.0, 0.0, -0.2]))
    obs, _ = lag.reset(options={"state": [0.1, 0.0, 0.0]})
    assert obs[3] == 0.0


@pytest.mark.parametrize(
    ("env_id", "options", "names"),
    [
        ("F8Stall-v0", {"alpha_deg": 30.0}, ["alpha_deg", "alpha0_deg"]),
        ("F8Stall-v0", {"alpha0_deg": 30.0, "state": [0, 0, 0]}, ["alpha0_deg", "state"]),
        ("F8Stall-v0", {"alpha0_deg": 75.0}, ["alpha0_deg=75.0", "divergence"]),
        ("F8Stall-v0", {"alpha0_deg": float("nan")}, ["alpha0_deg=nan"]),
        ("F8Stall-v0", {"alpha0_deg": "30"}, ["alpha0_deg='30'"]),
        ("F8Stall-v0", {"state": [0.1, 0.0]}, ["state", "2 values"]),
        ("F8Stall-v0", {"state": [0.1, 0.0, 0.0, 0.0]}, ["state", "4 values"]),
        ("F8Stall-v0", {"state": [0.1, 0.0, float("inf")]}, ["state", "inf"]),
        ("F8Stall-v0", {"state": [2.0, 0.0, 0.0]}, ["state", "divergence"]),
        ("F8Stall-v0", {"state": "abc"}, ["state"]),
        ("F8StallLag-v0", {"state": [0.1, 0.0, 0.0, 0.9]}, ["elevator", "limit"]),
    ],
)
def test_impossible_reset_options_raise_naming_them(env_id, options, names):
    env = gym.make(env_id)
    with pytest.raises(ValueError) as e:
        env.reset(options=options)
    for name in names:
        assert name in str(e.value)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_actions_raise_value_error_and_lose_nothing(bad):
    env = gym.make("F8Stall-v0")
    env.reset(seed=0)
    before = env.unwrapped.state.copy()
    for action in (np.array([bad], dtype=np.float32), np.array([bad]), bad, [bad]):
        with pytest.raises(ValueError, match="not a finite number"):
            env.step(action)
    np.testing.assert_array_equal(env.unwrapped.state, before)
    env.step(np.zeros(1, dtype=np.float32))


@pytest.mark.parametrize(
    ("action", "shape"),
    [
        (np.zeros(2, dtype=np.float32), "(2,)"),
        (np.zeros((1, 1), dtype=np.float32), "(1, 1)"),
        (np.zeros(0), "(0,)"),
        ([0.1, 0.2], "(2,)"),
    ],
)
def test_wrong_action_shapes_raise_naming_the_shape(action, shape):
    env = gym.make("F8Stall-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action has shape " + re.escape(shape)):
        env.step(action)


def test_non_numeric_action_raises_type_error_naming_it():
    env = gym.make("F8Stall-v0")
    env.reset(seed=0)
    with pytest.raises(TypeError, match="action 'up' has dtype"):
        env.step("up")
    with pytest.raises(TypeError, match="action None is not a number"):
        env.step(None)


def test_out_of_range_actions_are_clipped_as_the_elevator_saturates():
    results = []
    for action in (1.0, 3.0, np.float64(50.0)):
        env = gym.make("F8Stall-v0")
        env.reset(options={"alpha0_deg": 20.0})
        obs, reward, *_, info = env.step(np.array([action]))
        results.append((obs.tobytes(), reward))
        assert info["elevator_deg"] == pytest.approx(25.0, rel=1e-12)
    assert results[0] == results[1] == results[2]
    env = gym.make("F8Stall-v0")
    env.reset(options={"alpha0_deg": 20.0})
    *_, info = env.step(np.array([-7.0], dtype=np.float32))
    assert info["elevator_deg"] == pytest.approx(-25.0, rel=1e-12)


def test_divergence_terminates_with_the_penalty_and_a_finite_observation_in_the_box():
    env = gym.make("F8Stall-v0")
    env.reset(options={"state": [math.radians(58.0), 0.0, math.radians(150.0)]})
    for _ in range(500):
        obs, reward, terminated, truncated, info = env.step(np.array([-1.0], dtype=np.float32))
        if terminated:
            break
    assert terminated and not truncated
    assert reward < -100.0
    assert np.all(np.isfinite(obs)) and obs in env.observation_space
    assert info["diverged"] is True and info["recovered"] is False
    assert isinstance(info["recovery_time_s"], float) and math.isnan(info["recovery_time_s"])
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.step(np.zeros(1, dtype=np.float32))


def test_step_before_reset_raises():
    env = F8StallEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(1, dtype=np.float32))


def test_info_every_step_and_metrics_when_the_horizon_ends():
    env = gym.make("F8Stall-v0", horizon_s=10.0)
    policy = LinearPolicy()
    obs, _ = env.reset(options={"alpha0_deg": 20.0})
    rewards, altitudes = [], []
    for step in range(1, 1001):
        action, _ = policy.predict(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(reward)
        altitudes.append(info["altitude_m"])
        assert set(info) >= {"elevator_deg", "altitude_m"}
        assert abs(info["elevator_deg"]) <= 25.0
        if step < 1000:
            assert not (terminated or truncated) and "recovered" not in info
    assert truncated and not terminated
    assert set(info) >= set(f8stall._native.METRIC_NAMES)
    assert info["recovered"] is True and info["steps"] == 1000
    assert info["cost"] == pytest.approx(-sum(rewards), rel=1e-12)
    assert info["altitude_loss_m"] == pytest.approx(-min(altitudes), rel=1e-12)
    assert info["peak_alpha_deg"] == pytest.approx(20.0, abs=0.5)
    assert 0.0 < info["recovery_time_s"] < 10.0


def test_kwargs_map_onto_the_spec():
    env = gym.make("F8Stall-v0", dt=0.02, horizon_s=1.0, elevator_limit_deg=20.0)
    spec = env.unwrapped.plant_spec
    assert (spec.dt_s, spec.horizon_s, spec.elevator_limit_deg) == (0.02, 1.0, 20.0)
    env.reset(seed=0)
    steps = 0
    while True:
        *_, terminated, truncated, info = env.step(np.ones(1, dtype=np.float32))
        steps += 1
        if terminated or truncated:
            break
    assert info["elevator_deg"] == pytest.approx(20.0)
    assert terminated or steps == 50
    full = gym.make("F8Stall-v0", model="full", substeps=4).unwrapped.plant_spec
    assert (full.model, full.substeps) == ("full", 4)
    lag = gym.make("F8Stall-v0", actuator="lag", tau_s=0.1, rate_limit_deg_s=40.0)
    assert lag.observation_space.shape == (4,)
    assert '"tau_s":0.1' in lag.unwrapped.plant_spec.to_json()
    ideal = gym.make("F8StallLag-v0", actuator="ideal")
    assert ideal.observation_space.shape == (3,)
    assert gym.make("F8StallLag-v0", tau_s=0.2).unwrapped.plant_spec.has_lag
    part = gym.make("F8Stall-v0", initial_state={"alpha_deg": [20.0, 20.0]}).unwrapped
    assert part.plant_spec.initial_state_deg == ([20.0, -5.0, -5.0], [20.0, 5.0, 5.0])


def test_unknown_kwargs_fail_with_the_valid_ones():
    with pytest.raises(TypeError) as e:
        gym.make("F8Stall-v0", dt_ms=10)
    assert "dt_ms" in str(e.value)
    for valid in ("dt", "model", "elevator_limit_deg", "actuator", "tau_s", "horizon_s"):
        assert valid in str(e.value)


@pytest.mark.parametrize(
    ("kwargs", "names"),
    [
        ({"dt": -0.01}, ["dt_s = -0.01"]),
        ({"dt": 1.0, "horizon_s": 0.5}, ["horizon_s = 0.5"]),
        ({"model": "linear"}, ["linear"]),
        ({"elevator_limit_deg": 95.0}, ["elevator_limit_deg = 95"]),
        ({"substeps": 0}, ["substeps = 0"]),
        ({"tau_s": 0.1}, ["tau_s", "actuator='lag'"]),
        ({"actuator": "lag"}, ["tau_s"]),
        ({"actuator": "lag", "tau_s": -1.0}, ["actuator.tau_s = -1"]),
        ({"actuator": "hydraulic"}, ["hydraulic"]),
        ({"initial_state": {"alpha_deg": [10.0, 70.0]}}, ["initial_state.alpha_deg"]),
        ({"recovery": {"band": 1.0}}, ["band"]),
    ],
)
def test_bad_kwarg_values_raise_naming_them(kwargs, names):
    with pytest.raises(ValueError) as e:
        gym.make("F8Stall-v0", **kwargs)
    for name in names:
        assert name in str(e.value)


def test_render_rgb_array():
    env = gym.make("F8Stall-v0", render_mode="rgb_array")
    env.reset(options={"alpha0_deg": 22.0})
    first = env.render()
    assert first.shape == (400, 600, 3) and first.dtype == np.uint8
    policy = LinearPolicy()
    obs = env.unwrapped.state[:3].astype(np.float32)
    for _ in range(100):
        obs, *_ = env.step(policy.predict(obs)[0])
    later = env.render()
    assert later.shape == (400, 600, 3)
    assert np.count_nonzero(np.any(first != later, axis=2)) > 500
    env.close()


def test_render_without_a_mode_warns():
    env = gym.make("F8Stall-v0")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.unwrapped.render() is None


def test_render_human_opens_a_window_where_there_is_one(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # a display without a screen
    env = gym.make("F8Stall-v0", render_mode="human")
    assert env.unwrapped.metadata["render_fps"] == 100  # real time at dt = 0.01 s
    env.unwrapped.metadata["render_fps"] = 10_000  # keep the test fast
    env.reset(options={"alpha0_deg": 20.0})
    for _ in range(5):
        env.step(np.zeros(1, dtype=np.float32))
    assert env.unwrapped._window is not None
    env.close()
    assert env.unwrapped._window is None


def test_the_l1_reward_variant_pays_its_term_and_leaves_the_metrics_and_the_vector_env_alike():
    kw = {"action_repeat": 5, "reward": {"l1_weight": 1.0}}
    variant, paper = gym.make("F8Stall-v0", **kw), gym.make("F8Stall-v0", action_repeat=5)
    vec = gym.make_vec("F8Stall-v0", num_envs=2, vectorization_mode="vector_entry_point", **kw)
    opts = {"alpha0_deg": 30.0}
    variant.reset(seed=3, options=opts)
    paper.reset(seed=3, options=opts)
    vec.reset(seed=3, options=opts)
    gap, action = 0.0, np.array([0.2], np.float32)
    while True:
        obs, r, term, trunc, info = variant.step(action)
        _, r0, term0, trunc0, info0 = paper.step(action)
        vobs, vr, *_ = vec.step(np.stack([action, action]))
        np.testing.assert_array_equal(vobs[0], obs)
        assert vr[0] == r
        # Each interval pays about dt * |x|_1: at least the end state's share.
        assert r < r0 - 0.009 * float(np.abs(obs).sum())
        gap += r0 - r
        if term or trunc:
            break
    assert (term, trunc) == (term0, trunc0)
    assert info["cost"] == info0["cost"] and info["recovered"] == info0["recovered"]
    assert gap > 0.01


def test_the_tolerance_bonus_is_paid_inside_the_tolerance_alike_in_the_single_and_vector_env():
    kw = {"reward": {"l1_weight": 2.0, "tolerance_bonus_per_s": 0.1}}
    bonus, plain = gym.make("F8Stall-v0", **kw), gym.make("F8Stall-v0", reward={"l1_weight": 2.0})
    vec = gym.make_vec("F8Stall-v0", num_envs=2, vectorization_mode="vector_entry_point", **kw)
    # From trim the zero command stays inside the 0.1 deg tolerance; from 0.3 deg of
    # pitch it starts outside.
    for theta_deg, inside in ((0.0, True), (0.3, False)):
        opts = {"state": [0.0, np.radians(theta_deg), 0.0]}
        bonus.reset(seed=1, options=opts)
        plain.reset(seed=1, options=opts)
        vec.reset(seed=1, options=opts)
        zero = np.zeros(1, np.float32)
        _, r, *_, info = bonus.step(zero)
        _, r0, *_, info0 = plain.step(zero)
        _, vr, *_ = vec.step(np.stack([zero, zero]))
        assert r == (r0 + 0.1 * 0.01 if inside else r0)
        assert vr[0] == r
    bonus.reset(seed=1, options={"alpha0_deg": 30.0})
    plain.reset(seed=1, options={"alpha0_deg": 30.0})
    for _ in range(3000):
        *_, term, trunc, info = bonus.step(np.array([0.1], np.float32))
        *_, info0 = plain.step(np.array([0.1], np.float32))
        if term or trunc:
            break
    assert info["cost"] == info0["cost"] and info["recovered"] == info0["recovered"]


@pytest.mark.parametrize(
    "reward, named",
    [
        ({"l1_weight": -1.0}, "reward.l1_weight = -1"),
        ({"tolerance_bonus_per_s": 1e3}, "reward.tolerance_bonus_per_s = 1000"),
        ({"l2": 1.0}, "l2"),
        (3.0, "reward=3.0"),
    ],
)
def test_bad_reward_options_are_named(reward, named):
    with pytest.raises(f8stall.SpecError, match=re.escape(named)):
        gym.make("F8Stall-v0", reward=reward)
