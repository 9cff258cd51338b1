"""f8stall.recovery_region: the map against the protocol and the envelope, native and
Python policies flown alike, and the grids refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

import f8stall
from f8stall import GarrardJordanPolicy, LinearPolicy

CRITERIA = ("strict", "practical", "no_departure")


class Delegating:
    """A native law behind a plain Python predict, flown the Python way (float32
    observations, batched); counts its calls."""

    def __init__(self, policy, action_repeat=None):
        self.policy = policy
        self.calls = 0
        self.batch_sizes = set()
        if action_repeat is not None:
            self.action_repeat = action_repeat

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        self.calls += 1
        self.batch_sizes.add(observation.shape[0] if observation.ndim == 2 else 1)
        return self.policy.predict(observation)


@pytest.mark.parametrize(
    ("plane", "key", "state_of"),
    [
        ("alpha_q", "q0_deg_s", lambda a, s: [np.radians(a), 0.0, np.radians(s)]),
        ("alpha_theta", "theta0_deg", lambda a, s: [np.radians(a), np.radians(s), 0.0]),
    ],
)
def test_each_cell_is_the_protocol_from_its_start(plane, key, state_of):
    grid = (-20.0, 20.0, 10.0)
    r = f8stall.recovery_region(
        GarrardJordanPolicy(3), plane=plane, alpha0_deg=(20.0, 40.0, 5.0), **{key: grid}
    )
    assert r["plane"] == plane
    np.testing.assert_array_equal(r["alpha0_deg"], [20, 25, 30, 35, 40])
    np.testing.assert_array_equal(r[key], [-20, -10, 0, 10, 20])
    for name in (*CRITERIA, "diverged"):
        assert r[name].shape == (5, 5) and r[name].dtype == np.bool_
    for i, s in enumerate(r[key]):
        for j, a in enumerate(r["alpha0_deg"]):
            m = f8stall.run_protocol(GarrardJordanPolicy(3), state=state_of(a, s))
            assert r["strict"][i, j] == m["recovered"], (a, s)
            # The metrics give no recovery time as NaN.
            assert r["practical"][i, j] == (not math.isnan(m["recovery_time_s"])), (a, s)
            no_departure = (
                not m["diverged"] and m["final_alpha_deg"] < f8stall._native.STALL_ALPHA_DEG
            )
            assert r["no_departure"][i, j] == no_departure, (a, s)
            assert r["diverged"][i, j] == m["diverged"], (a, s)
    assert r["strict"].any() and not r["strict"].all()


def test_the_row_through_trim_is_the_envelope_and_the_criteria_nest():
    r = f8stall.recovery_region(LinearPolicy(), alpha0_deg=(0.0, 45.0, 0.25), q0_deg_s=(-5, 5, 5))
    trim = list(r["q0_deg_s"]).index(0.0)
    for criterion in CRITERIA:
        e = f8stall.envelope(LinearPolicy(), criterion=criterion)
        row = r[criterion][trim]
        inside = r["alpha0_deg"] <= e["alpha0_deg"]
        assert row[inside].all(), criterion
        above = r["alpha0_deg"] >= e["first_failure_deg"]
        islands = np.isin(np.round(r["alpha0_deg"], 6), np.round(e["islands_deg"], 6))
        np.testing.assert_array_equal(row[above], islands[above])
    assert not (r["strict"] & ~r["practical"]).any()
    assert not (r["practical"] & ~r["no_departure"]).any()
    assert not (r["diverged"] & r["no_departure"]).any()


def test_a_python_policy_is_flown_in_one_batch_and_agrees_with_the_native_law():
    grid = {"alpha0_deg": (20.0, 40.0, 1.0), "q0_deg_s": (-10.0, 10.0, 2.0)}
    python = Delegating(GarrardJordanPolicy(3))
    r = f8stall.recovery_region(python, **grid)
    native = f8stall.recovery_region(GarrardJordanPolicy(3), **grid)
    # One predict per control interval of the 30 s horizon, for all 231 starts at once.
    assert python.calls == 3000
    assert python.batch_sizes == {231}
    for criterion in CRITERIA:
        # float32 observations: a start right at the boundary may land either side.
        differ = np.count_nonzero(r[criterion] != native[criterion])
        assert differ <= 5, (criterion, differ)
    assert r["strict"].sum() > 20


def test_a_policy_with_an_action_repeat_decides_at_it():
    python = Delegating(GarrardJordanPolicy(3), action_repeat=5)
    r = f8stall.recovery_region(python, alpha0_deg=(20.0, 30.0, 5.0), q0_deg_s=(0.0, 0.0, 1.0))
    assert python.calls == 600
    assert r["no_departure"][0, 0]


def test_the_default_grid_is_the_planes_at_a_quarter_degree():
    r = f8stall.recovery_region(GarrardJordanPolicy(2), plane="alpha_q")
    assert r["alpha0_deg"][0] == 0.0 and r["alpha0_deg"][-1] == 45.0
    assert r["q0_deg_s"][0] == -25.0 and r["q0_deg_s"][-1] == 25.0
    assert np.all(np.diff(r["alpha0_deg"]) == 0.25) and np.all(np.diff(r["q0_deg_s"]) == 0.25)
    assert r["strict"].shape == (201, 181)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"plane": "alpha_r"}, ValueError, "plane='alpha_r'"),
        ({"plane": "alpha_q", "theta0_deg": (0, 1, 1)}, ValueError, "theta0_deg is not an axis"),
        ({"plane": "alpha_theta", "q0_deg_s": (0, 1, 1)}, ValueError, "q0_deg_s is not an axis"),
        ({"alpha0_deg": (0, 10)}, ValueError, r"expected \(start, stop, step\)"),
        ({"alpha0_deg": (0, 10, "x")}, ValueError, "'x' is not a number"),
        ({"alpha0_deg": (0, float("nan"), 1)}, ValueError, "nan is not a finite number"),
        ({"alpha0_deg": (0, 10, 0)}, ValueError, "alpha0_deg step = 0"),
        ({"alpha0_deg": (10, 0, 1)}, ValueError, "stop = 0 is below start = 10"),
        ({"alpha0_deg": (0, 60, 1)}, ValueError, "alpha0_deg stop = 60"),
        ({"q0_deg_s": (-200, 0, 1)}, ValueError, "q0_deg_s start = -200"),
        ({"plane": "alpha_theta", "theta0_deg": (0, 95, 1)}, ValueError, "theta0_deg stop = 95"),
        ({"alpha0_deg": (0, 45, 1e-4)}, ValueError, "at most 1000000"),
        ({"env_id": "F8Stall-v9"}, ValueError, "F8Stall-v9"),
    ],
)
def test_bad_grids_are_refused_naming_the_value(kwargs, error, match):
    with pytest.raises(error, match=match):
        f8stall.recovery_region(LinearPolicy(), **kwargs)


def test_an_object_without_predict_is_refused():
    with pytest.raises(TypeError, match="no predict"):
        f8stall.recovery_region(object(), alpha0_deg=(0, 1, 1), q0_deg_s=(0, 0, 1))


@pytest.mark.parametrize("plane", ["alpha_q", "alpha_theta"])
def test_the_answer_has_the_keys_of_region_result(plane):
    from f8stall.region import SECOND_AXIS
    from f8stall.typing import RegionResult

    r = f8stall.recovery_region(
        LinearPolicy(), plane=plane, alpha0_deg=(0, 1, 1), **{SECOND_AXIS[plane]: (0, 1, 1)}
    )
    assert set(r) == RegionResult.__required_keys__ | {SECOND_AXIS[plane]}
    assert SECOND_AXIS[plane] in RegionResult.__optional_keys__
