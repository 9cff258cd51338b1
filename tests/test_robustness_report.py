"""The robustness report (f8stall.compare.robustness, scripts/robustness.py): the rows
agree with f8stall.robust_envelope, the open loop is scored on the plants the robust
envelope draws, the best agent of each algorithm is picked from envelopes.csv, and the
script's files and bad arguments."""

from __future__ import annotations

import csv
import json
import math
import shutil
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
    merge_detail,
    merge_rows,
    open_loop_envelopes,
    read_robustness_csv,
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


ROBUST_AC = ROOT / "results" / "agents" / "ac-F8StallRobust-v0-seed0" / "policy.json"


def _row(name, algorithm, env_id, criterion, median):
    return {
        "controller": name,
        "algorithm": algorithm,
        "seed": None,
        "env_id": env_id,
        "criterion": criterion,
        "plants": 3,
        "envelope_nominal_deg": 30.0,
        "envelope_median_deg": median,
        "envelope_p5_deg": median - 1.0,
        "wall_s": 1.0,
    }


def test_merge_rows_replaces_in_place_and_adds_in_the_report_s_order():
    existing = [
        _row("3rd order", "gj3", "R", "practical", 26.0),
        _row("adaptive critic", "adaptive_critic", "R", "practical", 37.0),
        _row("PPO seed 1", "ppo", "R", "practical", 36.0),
        _row("optimal open loop", "optimal", "R", "practical", 0.0),
    ]
    new = [
        _row("adaptive critic (robust-trained)", "adaptive_critic_robust", "R", "practical", 38),
        _row("3rd order", "gj3", "R", "practical", 26.5),
    ]
    merged = merge_rows(existing, new)
    assert [(r["controller"], r["envelope_median_deg"]) for r in merged] == [
        ("3rd order", 26.5),
        ("adaptive critic", 37.0),
        ("adaptive critic (robust-trained)", 38),
        ("PPO seed 1", 36.0),
        ("optimal open loop", 0.0),
    ]
    detail = merge_detail(
        {"3rd order": {"R": {"practical": {"envelopes_deg": [1.0]}}}},
        {"3rd order": {"R": {"no_departure": {"envelopes_deg": [2.0]}}}},
        merged,
    )
    assert list(detail) == [r["controller"] for r in merged]
    # New agents whose best is another seed: that seed's rows replace the old seed's.
    reseeded = merge_rows(merged, [_row("PPO seed 0", "ppo", "R", "practical", 37.5)])
    assert [r["controller"] for r in reseeded] == [r["controller"] for r in merged[:3]] + [
        "PPO seed 0",
        "optimal open loop",
    ]
    assert detail["3rd order"]["R"] == {
        "practical": {"envelopes_deg": [1.0]},
        "no_departure": {"envelopes_deg": [2.0]},
    }


def test_only_flies_the_named_controllers_and_merges_them_into_the_report(out, tmp_path):
    merged_out = tmp_path / "merged"
    shutil.copytree(out, merged_out)
    before = read_robustness_csv(merged_out / "robustness.csv")
    robustness.main(["--only", "adaptive_critic_robust", "--plants", "3", "--out", str(merged_out)])
    rows = read_robustness_csv(merged_out / "robustness.csv")
    new = [r for r in rows if r["algorithm"] == "adaptive_critic_robust"]
    assert [(r["env_id"], r["criterion"]) for r in new] == [
        (e, c)
        for c in ("practical", "no_departure")
        for e in ("F8StallRobust-v0", "F8StallFault-v0")
    ]
    # Every row of the laws and the open loop is the one before, the critic's before
    # the open loop's.
    assert [r for r in rows if r not in new] == before
    assert [r["algorithm"] for r in rows][-8:] == ["adaptive_critic_robust"] * 4 + ["optimal"] * 4
    policy = f8stall.load_policy(ROBUST_AC)
    r = f8stall.robust_envelope(policy, "F8StallRobust-v0", 3, 0)
    assert new[0]["envelope_median_deg"] == round(r["median_deg"], 4)
    assert new[0]["seed"] == 0
    record = json.loads((merged_out / "robustness.json").read_text())
    name = "adaptive critic (robust-trained)"
    assert (
        record["detail"][name]["F8StallRobust-v0"]["practical"]["envelopes_deg"]
        == (r["envelopes_deg"])
    )
    assert record["updates"][0]["only"] == ["adaptive_critic_robust"]
    assert "3rd order" in record["detail"]
    assert (merged_out / "figures" / "robust_envelopes.png").read_bytes()[:8] == PNG_MAGIC


def test_only_refuses_a_report_of_other_plants(out, tmp_path):
    merged_out = tmp_path / "other"
    shutil.copytree(out, merged_out)
    with pytest.raises(ValueError, match="3 plants from seed 0, this run 4"):
        robustness.main(["--only", "gj3", "--plants", "4", "--out", str(merged_out)])
    with pytest.raises(SystemExit):
        robustness.parse_args(["--only", "gj3", "--out", str(tmp_path / "none")])
