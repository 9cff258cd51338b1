"""The comparison pipeline end to end on its quick budgets (scripts/compare.py --quick):
every controller in the tables, every figure written, the optimum below everyone.

One module-scoped run of the pipeline (it trains three SB3 agents and the adaptive
critic, solves the optimal control, and reports) feeds every test here.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import compare  # noqa: E402
import report  # noqa: E402
import train_sb3  # noqa: E402

import f8stall  # noqa: E402
from f8stall.compare.zoo import load_hyperparams  # noqa: E402
from f8stall.sb3 import load_agent  # noqa: E402

PAPER_ALPHA0_DEG = (25.69, 25.99, 27.0, 30.0, 35.0)
CONTROLLERS = (
    "linear (LQR)",
    "2nd order",
    "3rd order",
    "adaptive critic",
    "PPO seed 0",
    "SAC seed 0",
    "TD3 seed 0",
    "TQC seed 0",
    "CrossQ seed 0",
    "optimal open loop",
)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

# The pipeline trains SB3 agents and the adaptive critic (cargo) and solves the optimal
# control (CasADi/IPOPT): minutes, so all of it is in the slow tier.
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def quick(tmp_path_factory) -> dict:
    base = tmp_path_factory.mktemp("quick")
    out, runs = base / "results", base / "runs"
    compare.main(["--quick", "--out", str(out), "--runs", str(runs), "--no-progress-bar"])
    return {
        "out": out,
        "runs": runs,
        "report": json.loads((out / "report.json").read_text()),
        "optimal": json.loads((out / "optimal.json").read_text()),
        "csv": list(csv.DictReader((out / "table.csv").open())),
    }


def test_tables_hold_every_controller_at_every_alpha0(quick):
    rows = quick["csv"]
    assert {r["controller"] for r in rows} == set(CONTROLLERS)
    for name in CONTROLLERS:
        mine = [r for r in rows if r["controller"] == name]
        alphas = [float(r["alpha0_deg"]) for r in mine]
        for a in PAPER_ALPHA0_DEG:
            assert alphas.count(a) >= 1, (name, a)
        envelope = float(mine[0]["envelope_deg"])
        # And one more row at its own envelope when it has one.
        assert len(mine) == len(PAPER_ALPHA0_DEG) + (1 if envelope > 0 else 0), name
        if envelope > 0:
            assert envelope in alphas
    md = (quick["out"] / "table.md").read_text()
    for name in CONTROLLERS:
        assert md.count(f"| {name} |") == len([r for r in rows if r["controller"] == name])
    for a in PAPER_ALPHA0_DEG:
        assert f"## alpha0 = {a:g} deg" in md


def test_training_columns_come_from_the_agents(quick):
    rows = {r["controller"]: r for r in quick["csv"]}
    scores = {r["controller"]: r for r in csv.DictReader((quick["out"] / "envelopes.csv").open())}
    for algo, name in (
        ("ppo", "PPO"),
        ("sac", "SAC"),
        ("td3", "TD3"),
        ("tqc", "TQC"),
        ("crossq", "CrossQ"),
    ):
        agent = quick["out"] / "agents" / f"{algo}-seed0"
        record = json.loads((agent / "agent.json").read_text())
        row = rows[f"{name} seed 0"]
        assert int(row["env_steps"]) == record["env_steps"] >= record["budget_steps"]
        # compare.py keeps each run's best evaluation by default, and says where it was.
        assert record["keep"] == "best"
        kept = int(scores[f"{name} seed 0"]["kept_env_steps"])
        assert kept == record["kept"]["env_steps"] <= record["env_steps"]
        assert float(row["train_wall_s"]) == pytest.approx(record["train_wall_s"])
        assert record["action_repeat"] == 5 == record["env_kwargs"]["action_repeat"]
        assert (agent / "model.zip").stat().st_size > 1000
        curve = list(csv.DictReader((agent / "learning_curve.csv").open()))
        assert curve and float(curve[-1]["env_steps"]) == record["env_steps"]
    assert int(rows["adaptive critic"]["env_steps"]) > 0
    assert float(rows["adaptive critic"]["train_wall_s"]) > 0


def test_envelopes_csv_has_every_controller_and_three_scores(quick):
    rows = list(csv.DictReader((quick["out"] / "envelopes.csv").open()))
    assert [r["controller"] for r in rows] == [c for c in CONTROLLERS]
    algorithms = [r["algorithm"] for r in rows]
    assert algorithms == [
        "lqr",
        "gj2",
        "gj3",
        "adaptive_critic",
        "ppo",
        "sac",
        "td3",
        "tqc",
        "crossq",
        "optimal",
    ]
    by = {r["algorithm"]: r for r in rows}
    assert float(by["gj3"]["envelope_strict_deg"]) == pytest.approx(27.12, abs=0.011)
    for r in rows:
        strict, practical = float(r["envelope_strict_deg"]), float(r["envelope_practical_deg"])
        # A strict recovery is a practical one: the practical envelope is never lower.
        assert practical >= strict, r
    for algo in ("ppo", "sac", "td3", "tqc", "crossq"):
        assert by[algo]["agent_path"].endswith(f"agents/{algo}-seed0")
        assert by[algo]["action_repeat"] == "5" and by[algo]["seed"] == "0"
        # The agent there flies the same envelope the report gave it.
        agent = load_agent(quick["out"] / "agents" / f"{algo}-seed0")
        strict = f8stall.envelope(agent)["alpha0_deg"]
        assert strict == float(by[algo]["envelope_strict_deg"])


def test_figures_exist_and_are_png(quick):
    figures = quick["out"] / "figures"
    names = [f"alpha0_{a:g}.png" for a in PAPER_ALPHA0_DEG] + [
        "envelope.png",
        "cost_vs_alpha0.png",
        "learning_curves.png",
    ]
    for name in names:
        data = (figures / name).read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 10_000, name
    # Written whole: no temporary file left behind.
    assert not list(quick["out"].rglob("*.tmp"))


def test_classical_rows_are_the_native_protocol(quick):
    rows = [r for r in quick["report"]["rows"] if r["controller"] == "3rd order"]
    policy = f8stall.GarrardJordanPolicy(3)
    for r in rows:
        native = f8stall.run_protocol(policy, alpha0_deg=r["alpha0_deg"])
        assert r["recovered"] == native["recovered"]
        assert r["J"] == native["cost"]
    envelopes = {c["name"]: c["envelope_deg"] for c in quick["report"]["controllers"]}
    assert envelopes["linear (LQR)"] == pytest.approx(25.75, abs=0.011)
    assert envelopes["2nd order"] == pytest.approx(26.00, abs=0.011)
    assert envelopes["3rd order"] == pytest.approx(27.12, abs=0.011)


def test_optimum_is_below_every_controller(quick):
    """J* <= J of every controller that recovers from the same alpha0 (a lower J would be
    a bug in one of them), and the plant flying u* open loop pays J*."""
    optimal = {
        round(s["alpha0_deg"], 4): s["cost"] for s in quick["optimal"]["solutions"] if s["feasible"]
    }
    compared = 0
    for r in quick["report"]["rows"]:
        a = r["alpha0_deg"]
        if not r["recovered"]:
            continue
        if a in optimal:
            assert optimal[a] <= r["J"] * (1 + 1e-9), r
            compared += 1
        if r["J_over_optimum"] is not None:
            assert r["J_over_optimum"] >= 1 - 1e-9, r
    # At least: linear at 25.69, 2nd order at 25.69 and 25.99, 3rd order at those and 27,
    # and the optimum at all five.
    assert compared >= 1 + 2 + 3 + len(PAPER_ALPHA0_DEG)
    for r in quick["report"]["rows"]:
        if r["controller"] == "optimal open loop" and r["alpha0_deg"] in optimal:
            assert r["recovered"]
            assert r["J"] == pytest.approx(optimal[r["alpha0_deg"]], rel=1e-7)


def test_optimal_feasibility_limit_is_between_38_and_39(quick):
    limit = quick["optimal"]["feasibility_limit"]
    assert 38.0 <= limit["alpha0_deg"] <= 39.0
    assert limit["max_alpha0_deg"] - limit["alpha0_deg"] < limit["resolution_deg"]
    # Every controller's envelope is inside the physical limit.
    for c in quick["report"]["controllers"]:
        assert c["envelope_deg"] <= limit["max_alpha0_deg"], c


def test_optimal_horizon_settles():
    """x(30 s) = 0 then zero control: the same optimum as on a 40 s horizon."""
    import optimal_control as oc

    plant = oc.load_spec(ROOT / "envs" / "F8Stall-v0.toml")
    a = math.radians(30.0)
    short = oc.Transcription(plant, 30.0).solve(a)
    long = oc.Transcription(plant, 40.0).solve(a)
    assert short["feasible"] and long["feasible"]
    assert short["cost"] == pytest.approx(long["cost"], rel=1e-8)
    # The float replay of u* (independent of CasADi) pays the same J and ends at trim.
    xs, j = plant.fly(a, short["command"])
    assert j == pytest.approx(short["cost"], rel=1e-9)
    assert np.abs(xs[-1]).max() < 1e-6


def test_timing_records_each_phase(quick):
    timing = json.loads((quick["out"] / "timing.json").read_text())
    phases = ("ac_train_s", "optimal_s", "sb3_training_s", "report_s")
    assert all(timing[k] > 0 for k in phases), timing
    # The solve runs beside the training, the rest one after the other.
    serial = timing["ac_train_s"] + timing["sb3_training_s"] + timing["report_s"]
    assert serial <= timing["wall_s"] < serial + timing["optimal_s"] + 30.0


def test_a_resumed_pipeline_trains_only_the_agents_it_does_not_find_whole(quick, tmp_path):
    """``compare.py --resume`` after a run interrupted in its training: the agents that
    were saved whole are kept as they are, the one that was not is trained again (to
    the same policy: same seed), and the report is made over all of them."""
    import shutil

    out, runs = tmp_path / "results", tmp_path / "runs"
    shutil.copytree(quick["out"] / "agents", out / "agents")
    # The interruption: TD3's agent was being written (agent.json goes last).
    (out / "agents" / "td3-seed0" / "agent.json").unlink()
    kept = {
        p.parent.name: (p.read_bytes(), p.stat().st_mtime_ns)
        for p in (out / "agents").glob("*/model.zip")
        if p.parent.name != "td3-seed0"
    }
    compare.main(
        ["--quick", "--resume", "--out", str(out), "--runs", str(runs), "--no-progress-bar"]
    )
    timing = json.loads((out / "timing.json").read_text())
    assert sorted(timing["resumed_runs"]) == sorted(kept)
    for name, stamp in kept.items():
        model = out / "agents" / name / "model.zip"
        assert (model.read_bytes(), model.stat().st_mtime_ns) == stamp, name
    retrained = json.loads((out / "agents" / "td3-seed0" / "agent.json").read_text())
    original = json.loads((quick["out"] / "agents" / "td3-seed0" / "agent.json").read_text())
    times = ("train_wall_s", "eval_wall_s", "final", "kept")
    assert {k: v for k, v in retrained.items() if k not in times} == {
        k: v for k, v in original.items() if k not in times
    }
    assert retrained["final"]["mean_cost"] == original["final"]["mean_cost"]
    rows = list(csv.DictReader((out / "table.csv").open()))
    assert {r["controller"] for r in rows} == set(CONTROLLERS)


def test_bad_arguments_are_named(tmp_path, capsys):
    with pytest.raises(SystemExit):
        report.parse_args(["--optimal", str(tmp_path / "missing.json")])
    assert "missing.json" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        report.parse_args(["--workers", "0"])
    assert "--workers 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train_sb3.parse_args(["--algos", "dqn"])
    assert "dqn" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train_sb3.parse_args(["--workers", "0"])
    assert "--workers 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        compare.parse_args(["--seeds", "-1"])
    with pytest.raises(ValueError, match="no top-level key"):
        bad = tmp_path / "ppo.yml"
        bad.write_text("CartPole-v1:\n  n_timesteps: 10\n  policy: MlpPolicy\n")
        load_hyperparams("ppo", tmp_path)
