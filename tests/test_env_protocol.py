"""The paper's results reproduced by flying gymnasium.make("F8Stall-v0") from Python.

The laws act through the env's action (their command over the elevator limit, from
the env's float64 plant state); the native protocol of f8-plant is the reference.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import f8stall
from f8stall import GarrardJordanPolicy, LinearPolicy

LIMIT_RAD = math.radians(25.0)
# Garrard and Jordan's published laws, in Python, against the native ones.
K_PAPER = np.array([-0.052559, 0.5, 0.521044])


def law_python(order, x):
    u = K_PAPER @ x[:3]
    if order >= 2:
        u += 0.04 * x[0] ** 2 - 0.048 * x[0] * x[1]
    if order >= 3:
        u += 0.374 * x[0] ** 3 - 0.312 * x[0] ** 2 * x[1]
    return u


LAWS = {
    "linear": (LinearPolicy(), 25.69, 0.1),
    "2nd order": (GarrardJordanPolicy(2), 25.99, 0.1),
    "3rd order": (GarrardJordanPolicy(3), 27.0, 0.15),
}
ORDERS = {"linear": 1, "2nd order": 2, "3rd order": 3}


@pytest.fixture(scope="module")
def env():
    return gym.make("F8Stall-v0", dt=0.01, max_episode_steps=3000)


def fly(env, policy, alpha0_deg):
    """One episode with the law's command as the action; (return, last info)."""
    env.reset(options={"alpha0_deg": alpha0_deg})
    plant = env.unwrapped
    total = 0.0
    while True:
        action = np.array([policy.command_rad(plant.state) / LIMIT_RAD])
        _, reward, terminated, truncated, info = env.step(action)
        total += reward
        if terminated or truncated:
            return total, info


@pytest.mark.parametrize("name", list(LAWS))
def test_native_laws_are_the_published_ones(name):
    policy = LAWS[name][0]
    rng = np.random.default_rng(0)
    for _ in range(50):
        x = rng.uniform(-0.5, 0.5, size=3)
        assert policy.command_rad(x) == pytest.approx(law_python(ORDERS[name], x), abs=2e-6)


@pytest.mark.parametrize("name", list(LAWS))
def test_envelope_flown_from_python_reproduces_the_paper(env, name):
    policy, paper_deg, tolerance_deg = LAWS[name]
    native = f8stall.envelope(policy)
    # A bracket from the native search; the bisection inside it flies the env.
    lo, hi = native["alpha0_deg"] - 0.05, native["first_failure_deg"] + 0.05
    assert fly(env, policy, lo)[1]["recovered"]
    assert not fly(env, policy, hi)[1]["recovered"]
    while hi - lo > 0.005:
        mid = 0.5 * (lo + hi)
        if fly(env, policy, mid)[1]["recovered"]:
            lo = mid
        else:
            hi = mid
    envelope_deg = math.floor(lo / 0.01) * 0.01
    assert envelope_deg == pytest.approx(native["alpha0_deg"], abs=0.011)
    assert abs(envelope_deg - paper_deg) <= tolerance_deg


@pytest.mark.parametrize("name", list(LAWS))
@pytest.mark.parametrize("alpha0_deg", [15.0, 25.0, 25.6])
def test_returns_are_minus_the_protocol_cost(env, name, alpha0_deg):
    policy = LAWS[name][0]
    total, info = fly(env, policy, alpha0_deg)
    native = f8stall.run_protocol(policy, alpha0_deg=alpha0_deg)
    assert native["recovered"] and info["recovered"]
    assert total == pytest.approx(-native["cost"], rel=1e-9)
    for key in ("peak_alpha_deg", "altitude_loss_m", "peak_elevator_deg", "recovery_time_s"):
        assert info[key] == pytest.approx(native[key], rel=1e-9), key
    assert info["steps"] == native["steps"] == 3000
    assert info["time_above_stall_s"] == pytest.approx(native["time_above_stall_s"], abs=1e-9)


def test_a_diverging_episode_returns_minus_cost_minus_penalty(env):
    policy = LinearPolicy()
    total, info = fly(env, policy, 30.0)
    native = f8stall.run_protocol(policy, alpha0_deg=30.0)
    assert native["diverged"] and info["diverged"] and info["steps"] == native["steps"]
    assert total == pytest.approx(-native["cost"] - 100.0, rel=1e-9)


class PythonLinear:
    """A policy f8stall knows nothing about: flown through the env from Python."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        u = law_python(1, np.asarray(observation, dtype=np.float64))
        return np.clip(np.array([u / LIMIT_RAD], dtype=np.float32), -1.0, 1.0), state


def test_run_protocol_flies_python_policies_through_the_env():
    python = f8stall.run_protocol(PythonLinear(), alpha0_deg=20.0)
    native = f8stall.run_protocol(LinearPolicy(), alpha0_deg=20.0)
    assert python["recovered"] and native["recovered"]
    assert python["return"] == pytest.approx(-python["cost"], rel=1e-12)
    # float32 observations and 6-digit gains: close, not equal.
    assert python["cost"] == pytest.approx(native["cost"], rel=1e-4)
    assert python["altitude_loss_m"] == pytest.approx(native["altitude_loss_m"], rel=1e-4)


class Delegating:
    """A native law behind a plain Python predict: flown the Python way, on the float32
    observations, batched."""

    def __init__(self, policy):
        self.policy = policy
        self.calls = 0

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        self.calls += 1
        return self.policy.predict(observation)


@pytest.mark.parametrize("criterion", ["strict", "practical", "no_departure"])
def test_python_policies_get_the_same_envelope_search_as_native_ones(criterion):
    """One search, in Rust: the grid flown as one batch (one predict call per step),
    then bisection; rounding and islands exactly the native search's."""
    python = Delegating(GarrardJordanPolicy(3))
    e = f8stall.envelope(python, criterion=criterion, max_alpha0_deg=30.0)
    native = f8stall.envelope(GarrardJordanPolicy(3), criterion=criterion, max_alpha0_deg=30.0)
    assert e["criterion"] == criterion and native["criterion"] == criterion
    assert abs(e["alpha0_deg"] - native["alpha0_deg"]) <= 0.02, (e, native)
    # 3000 steps of the grid's batch, then each bisection point's 3000 steps alone.
    assert python.calls <= 3000 * 8


def test_criteria_order_the_envelopes():
    strict, practical, no_departure = (
        f8stall.envelope(LinearPolicy(), criterion=c)["alpha0_deg"]
        for c in ("strict", "practical", "no_departure")
    )
    assert strict <= practical <= no_departure
    with pytest.raises(ValueError, match='criterion "lenient"'):
        f8stall.envelope(LinearPolicy(), criterion="lenient")


def test_native_envelope_of_the_lag_variant_and_the_bad_options():
    lag = f8stall.envelope(GarrardJordanPolicy(3), env_id="F8StallLag-v0")
    assert 0.0 < lag["alpha0_deg"] < 45.0
    with pytest.raises(ValueError, match="scan_step_deg"):
        f8stall.envelope(LinearPolicy(), scan_step_deg=0.0)
    with pytest.raises(ValueError, match="exactly one"):
        f8stall.run_protocol(LinearPolicy())


def test_simulate_gives_the_time_history():
    metrics, history = f8stall.simulate(GarrardJordanPolicy(3), alpha0_deg=27.0)
    assert metrics["recovered"]
    assert len(history["t_s"]) == 3001
    assert history["alpha"][0] == pytest.approx(math.radians(27.0))
    assert history["cost"][-1] == pytest.approx(metrics["cost"])
