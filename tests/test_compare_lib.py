"""``f8stall.compare``, the comparison's library, piece by piece on small inputs: the
tables from given rows, the optimum from a tiny JSON, flying controllers against
``f8stall.run_protocol``, the figures written as PNG. (The whole pipeline is
``tests/test_report_pipeline.py``, in the slow tier.)"""

from __future__ import annotations

import csv
import io
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import f8stall
from f8stall.compare import figures, flying
from f8stall.compare.controllers import (
    Controller,
    OpenLoopPolicy,
    classical_controllers,
    optimal_controller,
)
from f8stall.compare.figures import figure_alpha0, figure_cost, figure_envelope, line_styles
from f8stall.compare.optimum import Optimum
from f8stall.compare.tables import (
    COLUMNS,
    csv_table,
    markdown_report,
    markdown_table,
    table_row,
)

ROOT = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


class PythonLinear:
    """The linear law behind a plain Python ``predict``: flown the Python route."""

    def __init__(self) -> None:
        self.inner = f8stall.LinearPolicy()

    def predict(
        self,
        obs: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        return self.inner.predict(obs, state, episode_start, deterministic)


def flight(recovered: bool = True, cost: float = 0.5, **over: Any) -> dict[str, Any]:
    return {
        "recovered": recovered,
        "cost": cost,
        "recovery_time_s": 3.25,
        "peak_alpha_deg": 27.0,
        "altitude_loss_m": 12.5,
        "peak_elevator_deg": 25.0,
        **over,
    }


# ---------------------------------------------------------------------------------------
# Tables
# ---------------------------------------------------------------------------------------
def test_table_row_takes_the_flight_and_the_controller():
    c = Controller("PPO seed 0", "sb3", envelope_deg=26.0, train_wall_s=12.5, env_steps=2048)
    row = table_row(c, 25.690000001, flight(cost=0.6), j_star=0.5, at_envelope=False)
    assert set(row) == {*COLUMNS, "at_envelope"}
    assert row["controller"] == "PPO seed 0"
    assert row["alpha0_deg"] == 25.69
    assert row["J"] == 0.6 and row["J_over_optimum"] == pytest.approx(1.2)
    assert (row["envelope_deg"], row["train_wall_s"], row["env_steps"]) == (26.0, 12.5, 2048)
    # No ratio where the flight did not recover or there is no optimum.
    assert table_row(c, 30.0, flight(False), 0.5, False)["J_over_optimum"] is None
    assert table_row(c, 30.0, flight(), None, True)["J_over_optimum"] is None


def test_markdown_table_formats_each_kind_of_value():
    c = Controller("2nd order", "classical", envelope_deg=None, train_wall_s=0.0, env_steps=0)
    row = table_row(c, 27.0, flight(False, 0.0001234, recovery_time_s=None), None, False)
    lines = markdown_table([row]).splitlines()
    assert lines[0] == "| " + " | ".join(COLUMNS) + " |"
    assert lines[1] == "| " + " | ".join(["---"] * len(COLUMNS)) + " |"
    cells = [s.strip() for s in lines[2].strip("|").split("|")]
    assert dict(zip(COLUMNS, cells, strict=True)) == {
        "controller": "2nd order",
        "alpha0_deg": "27.0000",
        "recovered": "no",
        "J": "0.0001234",
        "J_over_optimum": "-",
        "recovery_time_s": "-",
        "peak_alpha_deg": "27.0000",
        "altitude_loss_m": "12.5000",
        "peak_elevator_deg": "25.0000",
        "envelope_deg": "-",
        "train_wall_s": "0",  # below 1e-3: significant digits
        "env_steps": "0",
    }


def test_csv_table_puts_the_envelope_rows_last_and_none_empty():
    a = Controller("a", "classical", envelope_deg=26.0)
    b = Controller("b", "sb3", envelope_deg=None)
    rows = [
        table_row(a, 30.0, flight(), 0.25, False),
        table_row(a, 26.0, flight(), None, True),
        table_row(b, 25.69, flight(), 0.25, False),
    ]
    read = list(csv.DictReader(io.StringIO(csv_table(rows))))
    assert [(r["controller"], r["alpha0_deg"]) for r in read] == [
        ("b", "25.69"),
        ("a", "30.0"),
        ("a", "26.0"),
    ]
    assert list(read[0]) == list(COLUMNS)
    assert read[0]["envelope_deg"] == "" and read[2]["J_over_optimum"] == ""
    assert read[1]["recovered"] == "True" and float(read[1]["J_over_optimum"]) == 2.0


def test_markdown_report_has_a_table_per_alpha0_and_the_limits():
    c = Controller("3rd order", "classical", envelope_deg=27.12)
    rows = [
        table_row(c, 25.69, flight(), None, False),
        table_row(c, 27.0, flight(), None, False),
        table_row(c, 27.12, flight(), None, True),
    ]
    md = markdown_report(rows, [25.69, 27.0], 38.13, None)
    assert md.startswith("# F8Stall-v0")
    sections = md.split("\n## ")[1:]
    assert [s.splitlines()[0] for s in sections] == [
        "alpha0 = 25.69 deg",
        "alpha0 = 27 deg",
        "at each controller's envelope",
    ]
    for s, a in zip(sections, ("25.6900", "27.0000", "27.1200"), strict=True):
        assert s.count("| 3rd order |") == 1 and f"| {a} |" in s
    assert "divergence box): 38.13 deg; without the box: None deg." in md


# ---------------------------------------------------------------------------------------
# The optimum
# ---------------------------------------------------------------------------------------
def optimal_json(tmp_path: Path, limit: dict[str, float] | None = None) -> Path:
    path = tmp_path / "optimal.json"
    data = {
        "horizon_s": 30.0,
        "wall_s": 7.5,
        "solutions": [
            {"alpha0_deg": 25.69, "feasible": True, "cost": 0.04, "elevator_rad": [0.1, 0.2]},
            {"alpha0_deg": 30.0000000004, "feasible": True, "cost": 0.1, "elevator_rad": [0.3]},
            {"alpha0_deg": 40.0, "feasible": False, "cost": 9.0, "elevator_rad": [0.0]},
        ],
        "feasibility_limit": limit if limit is not None else {"alpha0_deg": 38.13},
        "feasibility_limit_without_box": {"alpha0_deg": 41.5},
    }
    path.write_text(json.dumps(data))
    return path


class FakeTranscription:
    """J* = alpha0 (rad), u* = [alpha0]; infeasible from a warm start at ``cold_only``."""

    def __init__(self, horizon_s: float, cold_only: float | None = None) -> None:
        self.horizon_s, self.cold_only = horizon_s, cold_only
        self.calls: list[tuple[float, Any]] = []

    def solve(self, alpha0_rad: float, guess: Any = None) -> dict[str, Any]:
        self.calls.append((alpha0_rad, guess))
        warm_fails = guess is not None and alpha0_rad == self.cold_only
        return {
            "feasible": not warm_fails,
            "cost": alpha0_rad,
            "U": np.array([alpha0_rad]),
            "w": ("w", alpha0_rad),
        }


def test_optimum_reads_the_feasible_solutions_and_the_limits(tmp_path):
    opt = Optimum(optimal_json(tmp_path))
    assert opt.cost == {25.69: 0.04, 30.0: 0.1}
    assert opt.elevator[25.69].tolist() == [0.1, 0.2]
    assert (opt.limit_deg, opt.unboxed_limit_deg) == (38.13, 41.5)
    assert opt.at(30.0) == 0.1
    # Not in the JSON and nothing to solve it with: none.
    assert opt.at(27.0) is None and opt.at(40.0) is None
    c = optimal_controller(opt)
    assert (c.kind, c.envelope_deg, c.train_wall_s) == ("optimal", 38.13, 7.5)
    assert c.open_loop is opt.elevator


def test_optimum_solves_what_the_json_lacks_warm_started(tmp_path):
    a_cold = math.radians(28.0)
    made: list[FakeTranscription] = []

    def transcribe(horizon_s: float) -> FakeTranscription:
        made.append(FakeTranscription(horizon_s, cold_only=a_cold))
        return made[-1]

    opt = Optimum(optimal_json(tmp_path), transcribe)
    assert opt.at(25.69) == 0.04 and not made  # from the JSON, nothing solved
    assert opt.at(27.0, solve=False) is None and not made
    assert opt.at(27.0) == math.radians(27.0)
    assert opt.at(38.5) is None  # beyond the feasibility limit: not even tried
    assert opt.at(28.0) == a_cold  # the warm start fails, the cold one succeeds
    assert len(made) == 1 and made[0].horizon_s == 30.0
    assert made[0].calls == [
        (math.radians(27.0), None),
        (a_cold, ("w", math.radians(27.0))),
        (a_cold, None),
    ]
    assert opt.elevator[28.0].tolist() == [a_cold]
    # And the curve of J* takes every solved point, solving none afresh.
    grid = [25.69, 27.0, 28.0, 29.0]
    assert flying.cost_curve(optimal_controller(opt), grid, opt) == (
        [25.69, 27.0, 28.0],
        [0.04, math.radians(27.0), a_cold],
    )
    assert len(made[0].calls) == 3


# ---------------------------------------------------------------------------------------
# Flying
# ---------------------------------------------------------------------------------------
def test_classical_laws_fly_the_native_protocol():
    names = [c.name for c in classical_controllers()]
    assert names == ["linear (LQR)", "2nd order", "3rd order"]
    linear = classical_controllers()[0]
    alphas = [20.0, 27.5]
    plain = flying.fly(linear, alphas, history=False)
    traced = flying.fly(linear, alphas, history=True)
    for a, m, t in zip(alphas, plain, traced, strict=True):
        ref = f8stall.run_protocol(linear.policy, alpha0_deg=a)
        assert m is not None and t is not None
        assert (m["recovered"], m["cost"], m["steps"]) == (
            ref["recovered"],
            ref["cost"],
            ref["steps"],
        )
        assert t["cost"] == ref["cost"]
        h = t["history"]
        assert len(h["t_s"]) == ref["steps"] + 1
        assert h["alpha_deg"][0] == pytest.approx(a)
        assert h["theta_deg"][0] == 0.0 and h["q_deg_s"][0] == 0.0
    # 27.5 deg is beyond the linear law's envelope: no recovery time, as None.
    assert not plain[1]["recovered"] and plain[1]["recovery_time_s"] is None
    assert plain[0]["recovery_time_s"] > 0


def test_python_policies_fly_in_the_vector_env_as_the_protocol():
    policy = PythonLinear()
    alphas = [20.0, 25.69, 26.5]
    c = Controller("linear", "python", policy)
    for m_batch, m_plain, a in zip(
        flying.fly_batch(policy, alphas, history=True),
        flying.fly(c, alphas, history=False),
        alphas,
        strict=True,
    ):
        ref = f8stall.run_protocol(policy, alpha0_deg=a)
        assert m_plain is not None
        for m in (m_batch, m_plain):
            assert m["recovered"] == ref["recovered"] and m["steps"] == ref["steps"]
            assert m["cost"] == pytest.approx(ref["cost"], rel=1e-12)
        # The history: the native law's own, state by state (to the rounding of the
        # float32 observations a Python policy sees).
        _, h = f8stall.simulate(policy.inner, alpha0_deg=a)
        hist = m_batch["history"]
        assert len(hist["t_s"]) == len(h["t_s"])
        np.testing.assert_allclose(hist["t_s"], h["t_s"], atol=1e-12)
        for key, native in (("alpha_deg", "alpha"), ("theta_deg", "theta"), ("q_deg_s", "q")):
            np.testing.assert_allclose(hist[key], np.degrees(h[native]), rtol=0, atol=1e-6)
        np.testing.assert_allclose(
            hist["elevator_deg"][:-1], np.degrees(h["elevator_rad"][:-1]), rtol=0, atol=1e-5
        )


def test_envelope_of_a_python_policy_is_the_native_one():
    ours = flying.envelope(Controller("linear", "python", PythonLinear()))
    native = f8stall.envelope(f8stall.LinearPolicy())
    assert ours["alpha0_deg"] == pytest.approx(native["alpha0_deg"], abs=0.011)
    assert flying.envelope(classical_controllers()[0]) == native


def test_the_open_loop_replay_of_a_law_pays_its_cost():
    """The linear law's own elevator sequence, played open loop (the optimal route),
    flies the same deterministic plant to the same J."""
    metrics, h = f8stall.simulate(f8stall.LinearPolicy(), alpha0_deg=25.0)
    replay = Controller("replay", "optimal", open_loop={25.0: np.asarray(h["elevator_rad"])})
    flown, missing = flying.fly(replay, [25.0, 26.0], history=False)
    assert missing is None  # no sequence there
    assert flown is not None and flown["recovered"] == metrics["recovered"]
    assert flown["cost"] == pytest.approx(metrics["cost"], rel=1e-12)
    # One episode at a time: a new episode starts the sequence again.
    p = OpenLoopPolicy(np.array([0.1, 0.2]), elevator_limit_deg=25.0)
    obs = np.zeros((1, 3))
    first = [p.predict(obs, episode_start=np.array([k == 0]))[0].item() for k in range(3)]
    assert first == pytest.approx([0.1 / math.radians(25), 0.2 / math.radians(25), 0.0])
    assert p.predict(obs, episode_start=np.array([True]))[0].item() == first[0]


@pytest.mark.slow
def test_the_agents_flown_on_two_processes_are_flown_as_on_one(tmp_path):
    """``fly_all`` sends every second agent to a spawned process, which loads it from
    its folder: the envelopes and flights, time histories included, are those of one
    process, in the controllers' order."""
    from f8stall.compare.controllers import sb3_controllers

    for name in ("ppo-seed1", "tqc-seed1", "crossq-seed0"):
        (tmp_path / name).symlink_to(ROOT / "results" / "agents" / name)
    controllers = [classical_controllers()[2], *sb3_controllers(tmp_path)]
    alpha0, grid = [25.69, 30.0], [20.0, 30.0, 36.0]
    one = flying.fly_all(controllers, alpha0, grid, workers=1)
    two = flying.fly_all(controllers, alpha0, grid, workers=2)
    assert [f.envelopes for f in two] == [f.envelopes for f in one]
    assert one[2].envelopes["strict"] > 30.0  # TQC seed 1: flown from its envelope too
    for a, b in zip(one, two, strict=True):
        assert len(a.flights) == len(b.flights) == 2 + (a.envelopes["strict"] > 0)
        for x, y in zip([*a.flights, *a.curve], [*b.flights, *b.curve], strict=True):
            assert x.keys() == y.keys()
            for k in x:
                if k == "history":
                    for column in x[k]:
                        np.testing.assert_array_equal(x[k][column], y[k][column])
                else:
                    assert x[k] == y[k], k


def test_cost_curve_keeps_the_recovered_points(tmp_path):
    linear = classical_controllers()[0]
    grid = [20.0, 25.0, 27.5]
    alphas, costs = flying.cost_curve(linear, grid, Optimum(optimal_json(tmp_path)))
    assert alphas == [20.0, 25.0]
    assert costs == [f8stall.run_protocol(linear.policy, alpha0_deg=a)["cost"] for a in alphas]


# ---------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------
def test_line_styles_share_a_colour_per_family():
    cs = [
        Controller("PPO seed 0", "sb3"),
        Controller("PPO seed 1", "sb3"),
        Controller("adaptive critic", "adaptive critic"),
        Controller("optimal open loop", "optimal"),
    ]
    s = line_styles(cs)
    assert s["PPO seed 0"]["color"] == s["PPO seed 1"]["color"] != s["adaptive critic"]["color"]
    assert (s["PPO seed 0"]["linestyle"], s["PPO seed 1"]["linestyle"]) == ("-", "--")
    assert s["optimal open loop"] == {"color": "black", "linestyle": "--", "linewidth": 2.0}
    assert s["adaptive critic"]["linewidth"] == 2.0 and s["PPO seed 0"]["linewidth"] == 1.2


def test_figures_are_written_whole_as_png(tmp_path):
    linear, second, _ = classical_controllers()
    linear.envelope_deg, second.envelope_deg = 25.75, 26.0
    styles = line_styles([linear, second])
    flown = []
    for c in (linear, second):
        r = flying.fly(c, [25.99], history=True)[0]
        assert r is not None
        flown.append((c, r))
    assert not flown[0][1]["recovered"]  # drawn as "not recovered"
    opt = Optimum(optimal_json(tmp_path))
    paths = [tmp_path / "alpha0.png", tmp_path / "envelope.png", tmp_path / "cost.png"]
    figure_alpha0(25.99, flown, styles, paths[0])
    figure_envelope([linear, second], opt, styles, paths[1])
    figure_cost({"2nd order": ([20.0, 25.0], [0.01, 0.05])}, styles, paths[2])
    for p in paths:
        data = p.read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 5_000, p
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["alpha0.png", "envelope.png", "cost.png", "optimal.json"]
    )


def test_learning_curves_ring_each_seeds_saved_policy(tmp_path, monkeypatch):
    drawn = []
    monkeypatch.setattr(figures, "save_figure", lambda fig, path: drawn.append(fig))
    curve = {
        "env_steps": [10.0, 20.0, 30.0],
        "train_wall_s": [1.0, 2.0, 3.0],
        "success_practical": [0.2, 0.9, 0.4],
    }
    kept = {**curve, "kept_env_steps": [20.0]}
    figures.figure_learning_curves({"tqc": [kept, curve]}, {}, tmp_path / "lc.png")
    steps_ax, wall_ax = drawn[0].axes

    def rings(ax):
        return [
            (tuple(line.get_xdata()), tuple(line.get_ydata()))
            for line in ax.get_lines()
            if line.get_marker() == "o" and len(line.get_xdata())
        ]

    # One ring, on the seed that names its saved policy, at that evaluation.
    assert rings(steps_ax) == [((20.0,), (0.9,))]
    assert rings(wall_ax) == [((2.0,), (0.9,))]
    assert "saved policy" in [t.get_text() for t in wall_ax.get_legend().get_texts()]


@pytest.mark.parametrize("kept", [None, "60k", {"env_steps": None}, {"env_steps": -1}])
def test_an_agent_whose_kept_row_is_malformed_is_refused_by_name(tmp_path, kept):
    import shutil

    from f8stall.compare.controllers import sb3_controllers

    folder = tmp_path / "ppo-seed0"
    shutil.copytree(ROOT / "results" / "agents" / "ppo-seed0", folder)
    record = json.loads((folder / "agent.json").read_text())
    assert sb3_controllers(tmp_path)[0].kept_env_steps == record["kept"]["env_steps"]
    record["kept"] = kept
    (folder / "agent.json").write_text(json.dumps(record))
    with pytest.raises(ValueError, match=r"agent\.json: kept=.*no env_steps"):
        sb3_controllers(tmp_path)


def test_the_library_imports_without_matplotlib_or_sb3():
    code = (
        "import sys\n"
        "import f8stall.compare.controllers, f8stall.compare.flying, f8stall.compare.figures\n"
        "import f8stall.compare.optimum, f8stall.compare.tables\n"
        "heavy = {'matplotlib', 'stable_baselines3', 'torch', 'casadi'} & set(sys.modules)\n"
        "assert not heavy, heavy\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
