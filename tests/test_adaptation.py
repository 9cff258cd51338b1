"""``f8stall.load_policy(path, adapt=True)``: the adaptive critic adapting online, its
state per row cleared at ``episode_start``, the same flight for the same seed."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest

import f8stall
from f8stall.compare.adaptation import COLUMNS, adaptation_csv, adaptation_rows, practical

#: The tiny test policy's flights (to about 25 deg) move less per interval than the
#: deep stalls the default threshold is set for.
ADAPTATION = {"excitation": 0.002}


def fly_env(policy, seed, *, reset_at_start=True, env_id="F8StallFault-v0", alpha0_deg=20.0):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed, options={"alpha0_deg": alpha0_deg})
    actions, total, start = [], 0.0, True
    while True:
        starts = np.array([start]) if reset_at_start else None
        action, _ = policy.predict(obs, episode_start=starts)
        actions.append(float(action[0]))
        start = False
        obs, reward, terminated, truncated, _ = env.step(action)
        total += reward
        if terminated or truncated:
            return actions, -total


@pytest.mark.slow
def test_load_policy_adapt_gives_the_online_policy(ac_tiny_policy):
    p = f8stall.load_policy(ac_tiny_policy, adapt=True, adaptation=ADAPTATION)
    assert isinstance(p, f8stall.OnlineAdaptiveCriticPolicy)
    assert p.name == "adaptive critic (online)"
    assert p.env_id == "F8Stall-v0"
    assert p.adaptation["excitation"] == 0.002
    assert p.adaptation["forgetting"] == 0.995  # the others at their defaults
    with pytest.raises(ValueError, match="learning_rate"):
        f8stall.load_policy(ac_tiny_policy, adapt=True, adaptation={"learning_rate": 1.0})
    with pytest.raises(ValueError, match=r"forgetting = 2"):
        f8stall.load_policy(ac_tiny_policy, adapt=True, adaptation={"forgetting": 2.0})
    with pytest.raises(ValueError, match=r"actor_rate = nan: must be a finite number"):
        f8stall.load_policy(ac_tiny_policy, adapt=True, adaptation={"actor_rate": float("nan")})
    with pytest.raises(ValueError, match="adapt=True"):
        f8stall.load_policy(ac_tiny_policy, adaptation=ADAPTATION)


@pytest.mark.slow
def test_episode_start_clears_the_state(ac_tiny_policy):
    p = f8stall.load_policy(ac_tiny_policy, adapt=True, adaptation=ADAPTATION)
    first, j_first = fly_env(p, 3)
    again, j_again = fly_env(p, 3)
    assert again == first and j_again == j_first
    # Without episode_start the controller goes on from the last episode's end.
    carried, _ = fly_env(p, 3, reset_at_start=False)
    assert carried != first
    p.reset()
    assert fly_env(p, 3, reset_at_start=False)[0] == first
    # Frozen, the same plant flies otherwise: the adaptation did something.
    frozen, _ = fly_env(f8stall.load_policy(ac_tiny_policy), 3)
    assert frozen != first


@pytest.mark.slow
def test_rows_are_reset_one_by_one(ac_tiny_policy):
    p = f8stall.load_policy(ac_tiny_policy, adapt=True, adaptation=ADAPTATION)
    obs = np.array([[0.35, 0.0, 0.0], [0.30, 0.02, -0.1]])
    a0, _ = p.predict(obs, episode_start=np.array([True, True]))
    for k in range(30):  # a transient, so that the rows adapt
        p.predict(obs * (0.97**k), episode_start=np.array([False, False]))
    b, _ = p.predict(obs, episode_start=np.array([True, False]))
    assert b[0, 0] == a0[0, 0]  # row 0 was reset
    with pytest.raises(ValueError, match="episode_start has 1 entries for 2"):
        p.predict(obs, episode_start=np.array([True]))
    with pytest.raises(ValueError, match="observation 1 holds NaN"):
        p.predict(np.array([[0.1, 0.0, 0.0], [np.nan, 0.0, 0.0]]))
    with pytest.raises(ValueError, match=r"shape \[2, 5\]"):
        p.predict(np.zeros((2, 5)))
    with pytest.raises(TypeError, match="numpy array"):
        p.native_controller.actions([[0.1, 0.0, 0.0]], 0.4)
    with pytest.raises(ValueError, match="elevator_limit_rad = -1"):
        p.native_controller.actions(obs, -1.0)


@pytest.mark.slow
def test_native_flight_is_the_env_flight_and_repeats(ac_tiny_policy):
    p = f8stall.load_policy(ac_tiny_policy, adapt=True, adaptation=ADAPTATION)
    spec = f8stall._spec.make_spec("F8StallFault-v0", {})
    seeds = f8stall.robust.plant_seeds(spec, 4, 0)
    states = [[np.radians(20.0), 0.0, 0.0]] * 4
    flights = f8stall._native.run_protocol(spec, p.native_controller, states, seeds)
    assert f8stall._native.run_protocol(spec, p.native_controller, states, seeds) == flights
    # Plant 2 is reset(seed=2)'s; the env hands the policy float32 observations.
    _, j_env = fly_env(p, 2)
    assert j_env == pytest.approx(flights[2]["cost"], rel=1e-3)
    clone = pickle.loads(pickle.dumps(p.native_controller))
    assert clone.adaptation == p.native_controller.adaptation
    assert f8stall._native.run_protocol(spec, clone, states, seeds) == flights


@pytest.mark.slow
def test_adaptation_table(ac_tiny_policy):
    rows = adaptation_rows(ac_tiny_policy, plants=2, seed=0, adaptation=ADAPTATION)
    assert [(r["policy"], r["env_id"]) for r in rows] == [
        ("frozen", "F8StallFault-v0"),
        ("online", "F8StallFault-v0"),
    ] * 3 + [("frozen", "F8StallRobust-v0"), ("online", "F8StallRobust-v0")]
    for r in rows:
        assert r["plants"] == 2 and 0.0 <= r["recovered_fraction"] <= 1.0 and r["median_J"] > 0
    assert adaptation_csv(rows).splitlines()[0] == ",".join(COLUMNS)


def test_practical_reads_the_native_metrics():
    assert practical({"recovery_time_s": 4.2, "diverged": False})
    assert not practical({"recovery_time_s": float("nan"), "diverged": False})
    assert not practical({"recovery_time_s": float("nan"), "diverged": True})
