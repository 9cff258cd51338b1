"""The robustness report (f8stall.compare.robustness, scripts/robustness.py): the rows
agree with f8stall.robust_envelope, the open loop is scored on the plants the robust
envelope draws, the best agent of each algorithm is picked from envelopes.csv, and the
script's files and bad arguments."""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import robustness  # noqa: E402

import f8stall  # noqa: E402
from f8stall._spec import make_spec  # noqa: E402
from f8stall.compare.controllers import classical_controllers, optimal_controller  # noqa: E402
from f8stall.compare.optimum import Optimum, replay_open_loops  # noqa: E402
from f8stall.compare.robustness import (  # noqa: E402
    best_agents,
    criterion_met,
    open_loop_envelopes,
    robust_rows,
)
from f8stall.robust import plant_seeds  # noqa: E402

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
OPTIMAL = ROOT / "results" / "optimal.json"


@pytest.fixture(scope="module")
def out(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("robustness")
    robustness.main(["--quick", "--plants", "3", "--out", str(out)])
    return out


def test_the_script_writes_a_row_per_controller_spec_and_criterion(out):
    rows = list(csv.DictReader((out / "robustness.csv").open()))
    names = ["linear (LQR)", "2nd order", "3rd order", "optimal open loop"]
    assert [(r["controller"], r["env_id"], r["criterion"]) for r in rows] == [
        (n, e, c)
        for n in names
        for c in ("practical", "no_departure")
        for e in ("F8StallRobust-v0", "F8StallFault-v0")
    ]
    for r in rows:
        assert int(r["plants"]) == 3
        assert float(r["envelope_p5_deg"]) <= float(r["envelope_median_deg"])
    detail = json.loads((out / "robustness.json").read_text())["detail"]
    assert len(detail["3rd order"]["F8StallFault-v0"]["practical"]["envelopes_deg"]) == 3
    for name in ("robust_envelopes.png", "recovery_probability.png"):
        assert (out / "figures" / name).read_bytes()[:8] == PNG_MAGIC


def test_a_law_row_is_robust_envelope_s_own_result():
    gj3 = [c for c in classical_controllers() if c.algorithm == "gj3"]
    rows, detail = robust_rows(gj3, ["F8StallRobust-v0"], ["practical"], 4, 7, progress=str)
    r = f8stall.robust_envelope(f8stall.GarrardJordanPolicy(3), "F8StallRobust-v0", 4, 7)
    assert rows[0]["envelope_median_deg"] == round(r["median_deg"], 4)
    assert rows[0]["envelope_p5_deg"] == round(r["p5_deg"], 4)
    assert (
        detail["3rd order"]["F8StallRobust-v0"]["practical"]["envelopes_deg"] == r["envelopes_deg"]
    )
    # The nominal column is the nominal plant's envelope by the same criterion.
    nominal = f8stall.envelope(f8stall.GarrardJordanPolicy(3), criterion="practical")
    assert rows[0]["envelope_nominal_deg"] == nominal["alpha0_deg"]


def test_the_open_loop_is_exact_on_the_nominal_plant_and_not_on_drawn_ones():
    optimum = Optimum(OPTIMAL)
    solved = sorted(optimum.elevator)
    # F8Stall-v0 has no tables: every plant is the nominal one, where u* recovers
    # from every solved alpha0 (up to the limit, 38.13 deg).
    assert open_loop_envelopes(optimum, "F8Stall-v0", 2, 0, "practical") == [solved[-1]] * 2
    drawn = open_loop_envelopes(optimum, "F8StallFault-v0", 3, 0, "practical")
    assert all(e in [0.0, *solved] for e in drawn)
    # Plant 0 by hand: the first solved alpha0 that fails stops the run.
    seed0 = plant_seeds(make_spec("F8StallFault-v0", {}), 1, 0)[0]
    flights = replay_open_loops(
        make_spec("F8StallFault-v0", {}),
        solved,
        [optimum.elevator[a] for a in solved],
        seeds=[seed0] * len(solved),
    )
    met = [criterion_met(m, "practical") for m in flights]
    expected = 0.0 if not met[0] else solved[(met + [False]).index(False) - 1]
    assert drawn[0] == expected
    assert optimal_controller(optimum).envelopes["practical"] == optimum.limit_deg


def test_replay_refuses_seeds_that_do_not_match_the_flights():
    optimum = Optimum(OPTIMAL)
    a = sorted(optimum.elevator)[:2]
    with pytest.raises(ValueError, match="2 seeds for 1 states"):
        replay_open_loops(
            make_spec("F8StallRobust-v0", {}), a[:1], [optimum.elevator[a[0]]], seeds=[1, 2]
        )


@pytest.mark.parametrize("criterion", ["strict", "practical", "no_departure"])
def test_criterion_met_agrees_with_the_envelope_search(criterion):
    # The native search's envelope meets the criterion, its first failure does not.
    law = f8stall.GarrardJordanPolicy(3)
    e = f8stall.envelope(law, criterion=criterion, scan_step_deg=0.25)
    states = [[math.radians(a), 0.0, 0.0] for a in (e["alpha0_deg"], e["first_failure_deg"])]
    flights = f8stall._native.run_protocol(make_spec("F8Stall-v0", {}), law, states)
    assert [criterion_met(m, criterion) for m in flights] == [True, False]


def test_an_unknown_criterion_is_named():
    flight = f8stall._native.run_protocol(
        make_spec("F8Stall-v0", {}), f8stall.GarrardJordanPolicy(3), [[0.3, 0.0, 0.0]]
    )[0]
    with pytest.raises(ValueError, match="'nearly'"):
        criterion_met(flight, "nearly")


def test_best_agents_takes_the_best_practical_envelope_then_no_departure(tmp_path):
    path = tmp_path / "envelopes.csv"
    path.write_text(
        "controller,algorithm,seed,envelope_strict_deg,envelope_practical_deg,"
        "envelope_no_departure_deg,agent_path\n"
        "3rd order,gj3,,27.1,27.1,27.1,\n"
        "PPO seed 0,ppo,0,30,36,36,a/ppo-seed0\n"
        "PPO seed 1,ppo,1,0,37,37,a/ppo-seed1\n"
        "SAC seed 0,sac,0,0,0,37.5,a/sac-seed0\n"
        "SAC seed 1,sac,1,0,0,37.9,a/sac-seed1\n"
        "SAC seed 2,sac,2,0,0,37.9,a/sac-seed2\n"
    )
    assert best_agents(path) == {"ppo": "a/ppo-seed1", "sac": "a/sac-seed1"}


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--plants", "0"], "--plants 0"),
        (["--seed", "-1"], "--seed -1"),
        (["--env-ids", "F8StallNope-v0"], "F8StallNope-v0"),
        (["--ac-policy", "/nonexistent/policy.json"], "/nonexistent/policy.json"),
        (["--quick", "--optimal", "/nonexistent/optimal.json"], "/nonexistent/optimal.json"),
    ],
)
def test_bad_arguments_are_named(argv, message, capsys):
    with pytest.raises(SystemExit):
        robustness.parse_args(argv)
    assert message in capsys.readouterr().err
