"""The robustness suite from Python: the tables as gym.make keywords, the new ids'
seeded episodes (the vector env's sub-env i bit for bit the single env seeded s + i),
the sensors, and the robust envelope."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import f8stall
from f8stall import SpecError
from f8stall.robust import plant_seeds


def test_tables_are_keywords_checked_in_rust_and_none_turns_one_off():
    with pytest.raises(SpecError, match=r"uncertainty\.damping = 0\.9"):
        gym.make("F8Stall-v0", uncertainty={"damping": 0.9})
    with pytest.raises(SpecError, match="dampin"):
        gym.make("F8Stall-v0", uncertainty={"dampin": 0.1})
    with pytest.raises(SpecError, match=r"sensor\.noise_std_deg\[q\] = -1"):
        gym.make("F8Stall-v0", sensor={"noise_std_deg": [0.1, 0.1, -1.0]})
    with pytest.raises(SpecError, match="needs the lag actuator"):
        gym.make("F8Stall-v0", fault={"kind": "rate_limit", "time_s": 1.0, "rate_limit_deg_s": 5.0})
    with pytest.raises(SpecError, match="must be a dict"):
        gym.make("F8Stall-v0", turbulence=1.8)
    env = gym.make("F8StallRobust-v0", turbulence=None, sensor=None, uncertainty=None)
    assert not env.unwrapped.plant_spec.stochastic
    names = {"id": "F8StallRobust-v0", "description": env.unwrapped.plant_spec.description}
    paper = f8stall.Spec.builtin("F8Stall-v0")
    assert env.unwrapped.plant_spec == paper.with_overrides(json.dumps(names))
    part = gym.make("F8StallRobust-v0", turbulence={"sigma_w_m_s": 3.0}).unwrapped.plant_spec
    assert '"sigma_w_m_s":3.0' in part.to_json() and '"scale_length_m":266.7' in part.to_json()


def test_the_nominal_ids_draw_no_plant():
    for env_id in ("F8Stall-v0", "F8StallFull-v0", "F8StallLag-v0"):
        env = gym.make(env_id)
        _, info = env.reset(seed=0)
        assert info == {} and env.unwrapped.plant() is None
        assert not env.unwrapped.plant_spec.stochastic


def _episode(env_id, seed, steps=400, **kwargs):
    env = gym.make(env_id, **kwargs)
    obs, info = env.reset(seed=seed)
    out = [obs]
    for k in range(steps):
        obs, reward, terminated, truncated, _ = env.step(np.array([0.2 * np.sin(k / 30)]))
        out.append(np.append(obs, reward))
        if terminated or truncated:
            break
    return np.concatenate(out), info["plant"], env.unwrapped


@pytest.mark.parametrize("env_id", ["F8StallRobust-v0", "F8StallFault-v0"])
def test_same_seed_same_episode_and_info_names_the_plant(env_id):
    a, plant_a, _ = _episode(env_id, 5)
    b, plant_b, _ = _episode(env_id, 5)
    c, plant_c, _ = _episode(env_id, 6)
    assert np.array_equal(a, b) and plant_a == plant_b
    assert plant_a != plant_c and not np.array_equal(a[:3], c[:3]) or a.shape != c.shape
    assert set(plant_a) == {"seed", "coefficients", "fault"}
    assert len(plant_a["coefficients"]) == 17
    if env_id == "F8StallFault-v0":
        fault = plant_a["fault"]
        assert fault["kind"] == "effectiveness"
        assert 0.0 <= fault["time_s"] <= 3.0 and 0.25 <= fault["value"] <= 0.75
    else:
        assert plant_a["fault"] is None


@pytest.mark.parametrize("env_id", ["F8StallRobust-v0", "F8StallFault-v0"])
def test_sub_env_i_is_the_single_env_seeded_s_plus_i_across_autoresets(env_id):
    n, seed = 3, 11
    kwargs = {"horizon_s": 0.5}
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    singles = [gym.make(env_id, **kwargs) for _ in range(n)]
    obs, info = venv.reset(seed=seed)
    pending = [False] * n
    for i, s in enumerate(singles):
        o, si = s.reset(seed=seed + i)
        assert np.array_equal(obs[i], o)
        assert info["plant"]["seed"][i] == si["plant"]["seed"] == venv.plant(i)["seed"]
        assert venv.plant(i) == si["plant"]
    rng = np.random.default_rng(0)
    for _ in range(160):
        actions = rng.uniform(-1, 1, size=(n, 1)).astype(np.float32)
        obs, rewards, term, trunc, _ = venv.step(actions)
        for i, s in enumerate(singles):
            if pending[i]:
                o, _ = s.reset()
                pending[i] = False
                assert np.array_equal(obs[i], o) and rewards[i] == 0.0
                continue
            o, r, te, tr, _ = s.step(actions[i])
            assert np.array_equal(obs[i], o) and rewards[i] == r
            assert (term[i], trunc[i]) == (te, tr)
            pending[i] = te or tr
            if pending[i]:
                assert venv.plant(i) == s.unwrapped.plant()


def test_sensor_noise_moves_the_observations_and_not_the_state():
    quiet, _, e0 = _episode("F8StallRobust-v0", 2, sensor=None)
    noisy, _, e1 = _episode("F8StallRobust-v0", 2)
    assert quiet.shape == noisy.shape
    rewards = slice(6, None, 4)  # the first observation, then (observation, reward) rows
    assert np.array_equal(quiet[rewards], noisy[rewards])
    assert np.array_equal(e0.state, e1.state)
    assert not np.array_equal(e1.observed_state, e1.state)
    assert not np.array_equal(quiet[:3], noisy[:3])


def test_robust_envelope_scores_each_seeded_plant():
    law = f8stall.GarrardJordanPolicy(3)
    r = f8stall.robust_envelope(law, "F8StallFault-v0", plants=6, seed=4, max_alpha0_deg=35.0)
    assert r["criterion"] == "practical" and len(r["plants"]) == 6
    env = gym.make("F8StallFault-v0")
    for k, p in enumerate(r["plants"]):
        env.reset(seed=4 + k)
        assert p["seed"] == env.unwrapped.plant()["seed"]
    values = sorted(r["envelopes_deg"])
    assert r["median_deg"] == pytest.approx((values[2] + values[3]) / 2)
    assert values[0] <= r["p5_deg"] <= values[1]
    prob = r["recovery_probability"]
    assert prob.shape == r["alpha0_deg"].shape and prob[0] == 1.0 and prob[-1] == 0.0
    # Without robustness tables every plant is the nominal one: the envelope's.
    nominal = f8stall.robust_envelope(law, "F8Stall-v0", plants=2, criterion="no_departure")
    alone = f8stall.envelope(law, criterion="no_departure", scan_step_deg=0.25)
    assert nominal["envelopes_deg"] == [alone["alpha0_deg"]] * 2
    assert plant_seeds(f8stall.Spec.builtin("F8Stall-v0"), 2, 0) == [0, 0]
    with pytest.raises(ValueError, match="strict"):
        f8stall.robust_envelope(law, criterion="strict")
    with pytest.raises(ValueError, match="plants=0"):
        f8stall.robust_envelope(law, plants=0)


class _Predict:
    """The 3rd-order law as a Python policy, flown through the vector core."""

    def __init__(self):
        self.law = f8stall.GarrardJordanPolicy(3)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.law.predict(obs, state, episode_start, deterministic)


def test_a_python_policy_flies_the_same_plants():
    kwargs = {"plants": 3, "seed": 1, "max_alpha0_deg": 32.0, "scan_step_deg": 0.5}
    native = f8stall.robust_envelope(f8stall.GarrardJordanPolicy(3), "F8StallRobust-v0", **kwargs)
    python = f8stall.robust_envelope(_Predict(), "F8StallRobust-v0", **kwargs)
    assert [p["seed"] for p in python["plants"]] == [p["seed"] for p in native["plants"]]
    # float32 observations against the native law's float64 states: close, not equal.
    assert np.allclose(python["envelopes_deg"], native["envelopes_deg"], atol=0.3)
    curve = f8stall.recovery_probability(_Predict(), "F8StallRobust-v0", **kwargs)
    assert np.array_equal(curve["probability"], python["recovery_probability"])
