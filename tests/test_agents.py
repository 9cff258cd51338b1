"""The RL leg's set-up and agents: the zoo YAMLs, the discount from a horizon, the agent
folders (``f8stall.sb3.save_agent`` / ``load_agent``), the learning curve's scores and
the tuning's spaces."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import f8stall
from f8stall.compare import training, tuning, zoo
from f8stall.compare.tables import csv_text

ROOT = Path(__file__).resolve().parents[1]
HYPERPARAMS = ROOT / "scripts" / "hyperparams"
ALGOS = ("ppo", "sac", "td3", "tqc", "crossq")


def test_gamma_is_the_horizon_in_seconds_at_the_decision_interval():
    assert zoo.gamma_for(5.0, 0.05) == pytest.approx(math.exp(-0.01))
    assert zoo.horizon_for(zoo.gamma_for(7.0, 0.01), 0.01) == pytest.approx(7.0)
    for bad in ((0.0, 0.05), (5.0, -1.0), (math.inf, 0.05)):
        with pytest.raises(ValueError, match="must be > 0"):
            zoo.gamma_for(*bad)
    with pytest.raises(ValueError, match="gamma=1.0"):
        zoo.horizon_for(1.0, 0.05)


@pytest.mark.parametrize("algo", ALGOS)
def test_every_yaml_is_the_task_set_up_and_its_comment_gives_its_gamma(algo):
    hp = zoo.load_hyperparams(algo, HYPERPARAMS)
    env_kwargs = hp["env_kwargs"]
    repeat = env_kwargs["action_repeat"]
    # 30 s training episodes: no TimeLimit shorter than the env's own horizon.
    assert "max_episode_steps" not in env_kwargs
    env = gym.make("F8Stall-v0", **env_kwargs)
    spec = env.unwrapped.plant_spec
    assert spec.horizon_s == 30.0 and spec.action_repeat == repeat
    assert json.loads(spec.to_json())["initial_state"]["alpha_deg"][1] >= 38.0
    text = (HYPERPARAMS / f"{algo}.yml").read_text()
    m = re.search(r"exp\(-([\d.]+) / ([\d.]+)\) = ([\d.]+)", text)
    assert m, "the comment states gamma = exp(-k dt / horizon_s)"
    decision_s, horizon_s, gamma = map(float, m.groups())
    assert decision_s == pytest.approx(repeat * spec.dt_s)
    assert hp["gamma"] == gamma == pytest.approx(zoo.gamma_for(horizon_s, decision_s), abs=1e-5)
    kwargs = zoo.algorithm_kwargs(hp)
    assert not set(kwargs) & set(zoo.ZOO_KEYS)


def test_bad_yaml_is_named(tmp_path):
    with pytest.raises(ValueError, match="unknown algorithm 'dqn'"):
        zoo.load_hyperparams("dqn", tmp_path)
    (tmp_path / "ppo.yml").write_text("F8Stall-v0: [unclosed\n")
    with pytest.raises(ValueError, match="not YAML"):
        zoo.load_hyperparams("ppo", tmp_path)
    (tmp_path / "ppo.yml").write_text("F8Stall-v0:\n  n_timesteps: -5\n  policy: MlpPolicy\n")
    with pytest.raises(ValueError, match="n_timesteps=-5"):
        zoo.load_hyperparams("ppo", tmp_path)
    text = "F8Stall-v0:\n  n_timesteps: 5\n  policy: MlpPolicy\n  env_kwargs: [1]\n"
    (tmp_path / "ppo.yml").write_text(text)
    with pytest.raises(ValueError, match="env_kwargs"):
        zoo.load_hyperparams("ppo", tmp_path)
    with pytest.raises(ValueError, match="dict\\(\\.\\.\\.\\) takes keyword arguments only"):
        zoo.literal("dict(1)", "policy_kwargs")
    with pytest.raises(ValueError, match="not a torch.nn module"):
        zoo.algorithm_kwargs({"policy_kwargs": "dict(activation_fn='nn.Nope')"})
    assert zoo.literal("dict(net_arch=[64, 64])", "x") == {"net_arch": [64, 64]}
    lin = zoo.algorithm_kwargs({"learning_rate": "lin_3e-4"})["learning_rate"]
    assert (lin(1.0), lin(0.5), repr(lin)) == (3e-4, 1.5e-4, "lin_0.0003")
    for bad in ("lin_x", "3e-4", "lin_-1"):
        with pytest.raises(ValueError, match=re.escape(f"learning_rate={bad!r}")):
            zoo.algorithm_kwargs({"learning_rate": bad})


def _flight(recovered: bool, band: bool, diverged: bool, final_alpha: float) -> dict:
    return {
        "recovered": recovered,
        "recovery_time_s": 5.0 if band else math.nan,
        "diverged": diverged,
        "final_alpha_deg": final_alpha,
        "cost": 1.0,
    }


def test_success_rates_follow_the_three_criteria():
    flights = [
        _flight(True, True, False, 0.0),
        _flight(False, True, False, 0.5),
        _flight(False, False, False, 10.0),
        _flight(False, False, True, 60.0),
    ]
    rates = training.success_rates(flights)
    assert rates["success_strict"] == 0.25
    assert rates["success_practical"] == 0.5
    assert rates["success_no_departure"] == 0.75
    assert rates["mean_cost"] == 1.0


def _tiny_ppo(tmp_path: Path, normalize: bool):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from f8stall.sb3 import F8StallSB3VecEnv

    venv = F8StallSB3VecEnv(num_envs=2, action_repeat=5)
    if normalize:
        venv = VecNormalize(venv)
    venv.seed(0)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=32, seed=0, device="cpu")
    model.learn(64)
    return model, venv


def test_a_training_run_writes_its_folder_and_nothing_in_the_temp_dir(tmp_path, monkeypatch):
    import tempfile

    temp = tmp_path / "temp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))
    # Where SB3's default logger would go (conftest points it elsewhere for the rest).
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    record = training.train_one(
        "ppo", 0, str(tmp_path / "agents"), str(HYPERPARAMS), quick=True, progress_bar=False
    )
    assert record["env_steps"] >= zoo.QUICK["ppo"]["n_timesteps"]
    assert (tmp_path / "agents" / "ppo-seed0" / "agent.json").is_file()
    # SB3's default logger would leave an empty SB3-<date> folder there (torch may
    # keep its compile cache there: not ours to remove).
    assert [p.name for p in temp.iterdir() if p.name.startswith("SB3-")] == []


@pytest.mark.parametrize("normalize", [True, False])
def test_a_saved_agent_flies_raw_observations_at_its_decision_interval(tmp_path, normalize):
    from f8stall.sb3 import load_agent, save_agent

    model, venv = _tiny_ppo(tmp_path, normalize)
    record = {"algo": "ppo", "seed": 0, "env_id": "F8Stall-v0", "action_repeat": 5}
    folder = save_agent(tmp_path / "ppo-seed0", model, venv, record)
    agent = load_agent(folder)
    assert (agent.algo, agent.seed, agent.action_repeat) == ("ppo", 0, 5)
    obs = np.array([[0.5, 0.01, -0.02], [0.1, 0.0, 0.0]], np.float32)
    seen = venv.normalize_obs(obs) if normalize else obs
    np.testing.assert_array_equal(agent.predict(obs)[0], model.predict(seen, deterministic=True)[0])
    # The protocol flies it every 5 control intervals, as an env made so would.
    env = gym.make("F8Stall-v0", action_repeat=5)
    o, _ = env.reset(options={"alpha0_deg": 30.0})
    done, ret = False, 0.0
    while not done:
        o, r, term, trunc, info = env.step(agent.predict(o)[0])
        ret += r
        done = term or trunc
    flown = f8stall.run_protocol(agent, alpha0_deg=30.0)
    assert flown["cost"] == info["cost"] and flown["steps"] == info["steps"]
    assert flown["return"] == pytest.approx(ret, rel=1e-12)
    # Given explicitly, the caller's decision interval wins.
    assert f8stall.run_protocol(agent, alpha0_deg=30.0, action_repeat=1)["cost"] != info["cost"]


@pytest.mark.parametrize("algo", ALGOS)
def test_an_agents_predict_is_sb3s_bit_for_bit_in_evaluation_mode(algo):
    """``Agent.predict`` skips SB3's per-call switch to evaluation mode: its actions are
    still SB3's own, one observation or many, deterministic or sampled; and a policy
    put back in training mode (CrossQ's batch renormalisation flies otherwise there)
    is switched back before it flies."""
    import torch

    from f8stall.sb3 import load_agent

    agent = load_agent(ROOT / "results" / "agents" / f"{algo}-seed0")
    policy = agent.model.policy
    rng = np.random.default_rng(7)

    def sb3(obs, deterministic=True):
        return agent.model.predict(agent.normalize(obs), deterministic=deterministic)[0]

    for shape in [(3,), (1, 3), (17, 3)]:
        obs = (rng.normal(size=shape) * [0.3, 0.2, 0.5]).astype(np.float32)
        ours = agent.predict(obs)[0]
        assert ours.shape == sb3(obs).shape and ours.dtype == sb3(obs).dtype
        np.testing.assert_array_equal(ours, sb3(obs))
        torch.manual_seed(3)
        sampled = agent.predict(obs, deterministic=False)[0]
        torch.manual_seed(3)
        np.testing.assert_array_equal(sampled, sb3(obs, deterministic=False))
        policy.set_training_mode(True)
        np.testing.assert_array_equal(agent.predict(obs)[0], sb3(obs))
        assert not policy.training
        policy.train()  # torch's own switch
        np.testing.assert_array_equal(agent.predict(obs)[0], sb3(obs))
        assert not policy.training
    # The state passes through, as SB3's does for a policy without one.
    assert agent.predict(np.zeros(3, np.float32), state="kept")[1] == "kept"
    with pytest.raises(ValueError):  # SB3's own check of the shape
        agent.predict(np.zeros((2, 4), np.float32))


def test_agent_folders_that_are_not_whole_are_refused_by_name(tmp_path):
    from f8stall.sb3 import load_agent

    with pytest.raises(FileNotFoundError, match="no agent.json"):
        load_agent(tmp_path)
    (tmp_path / "agent.json").write_text("{not json")
    with pytest.raises(ValueError, match="not JSON"):
        load_agent(tmp_path)
    (tmp_path / "agent.json").write_text(json.dumps({"format": "other/1"}))
    with pytest.raises(ValueError, match="format 'other/1'"):
        load_agent(tmp_path / "agent.json")
    manifest = {"format": "f8stall-sb3-agent/1", "algo": "dqn", "seed": 0, "env_id": "x"}
    (tmp_path / "agent.json").write_text(json.dumps({**manifest, "model": "model.zip"}))
    with pytest.raises(ValueError, match="algo='dqn'"):
        load_agent(tmp_path)
    (tmp_path / "agent.json").write_text(json.dumps({**manifest, "algo": "ppo"}))
    with pytest.raises(ValueError, match="'model' is missing"):
        load_agent(tmp_path)


class _Trial:
    """Optuna's suggest_* API answered with each space's first choice (or low end)."""

    def __init__(self) -> None:
        self.params: dict = {}

    def suggest_float(self, name, low, high, log=False):
        self.params[name] = low
        return low

    def suggest_categorical(self, name, choices):
        self.params[name] = choices[-1]
        return choices[-1]


@pytest.mark.parametrize("width", sorted(tuning.WIDTHS))
@pytest.mark.parametrize("algo", ALGOS)
def test_every_tuning_sample_is_an_agent_the_algorithm_builds(algo, width):
    import importlib

    from f8stall.sb3 import F8StallSB3VecEnv

    base = zoo.load_hyperparams(algo, HYPERPARAMS)
    params = tuning.sample(algo, _Trial(), width)
    hp = {**base, **tuning.overrides_for(algo, params, base)}
    decision_s = 0.01 * hp["env_kwargs"]["action_repeat"]
    assert hp["gamma"] == pytest.approx(zoo.gamma_for(params["horizon_s"], decision_s), abs=1e-6)
    reward = {"l1_weight": params["l1_weight"]}
    if width == "wide":
        # The wide space's last choices: a 40 s horizon, L1 weight 4, a bonus of 0.1.
        assert (params["horizon_s"], params["l1_weight"]) == (40.0, 4.0)
        reward["tolerance_bonus_per_s"] = 0.1
    assert hp["env_kwargs"]["reward"] == reward
    module, name = zoo.ALGORITHMS[algo]
    cls = getattr(importlib.import_module(module), name)
    venv = F8StallSB3VecEnv(num_envs=hp["n_envs"], **hp["env_kwargs"])
    model = cls(hp["policy"], venv, device="cpu", **zoo.algorithm_kwargs(hp))
    assert model.gamma == hp["gamma"]


def test_the_practical_measure_counts_the_grid_up_to_the_envelope_and_the_islands():
    # An envelope of 10.02 deg: the 200 grid points 0.05-10.00 deg.
    assert tuning.practical_measure_deg(10.02, []) == pytest.approx(10.0)
    # Islands above it count, those above 38.5 deg do not.
    assert tuning.practical_measure_deg(10.02, [12.0, 12.05, 38.5, 38.55]) == pytest.approx(10.15)
    # An envelope of 0 (a failure at trim) with the whole region above it: 770 points.
    islands = [round(0.05 * k, 2) for k in range(1, 900)]
    assert tuning.practical_measure_deg(0.0, islands) == pytest.approx(38.5)
    assert tuning.practical_measure_deg(45.0, []) == pytest.approx(38.5)


def test_a_study_refuses_an_unknown_width_objective_or_budget(tmp_path):
    for kwargs, named in [
        ({"width": "narrow"}, "'narrow'"),
        ({"objective": "return"}, "'return'"),
        ({"budget_s": -1.0}, "-1.0"),
        ({"budget_s": float("nan")}, "nan"),
        ({"trial_max_minutes": 0.0}, "trial_max_minutes=0.0"),
    ]:
        with pytest.raises(ValueError, match=named):
            tuning.run_study("sac", 1, tmp_path, HYPERPARAMS, **kwargs)
    assert not list(tmp_path.iterdir())


def _study_csv(path: Path, params: list[dict], numbers: list[int] | None = None) -> None:
    rows = []
    for k, p in zip(numbers or range(len(params)), params, strict=True):
        row = dict.fromkeys(tuning.TRIAL_COLUMNS, 0.0)
        row.update(trial=k, params=json.dumps(p, sort_keys=True), env_steps=600)
        row.update(state="complete", study_s=10.0 * (k + 1))
        rows.append(row)
    path.write_text(csv_text(rows, tuning.TRIAL_COLUMNS))


def test_a_resumed_study_refuses_a_csv_it_cannot_continue(tmp_path):
    sac = tuning.sample("sac", _Trial(), "wide")
    # Another space's point (the wide one's into the base space).
    _study_csv(tmp_path / "sac.csv", [sac])
    with pytest.raises(ValueError, match="not a point of sac's 'base' space"):
        tuning.run_study("sac", 2, tmp_path, HYPERPARAMS, width="base", resume=True)
    # A gap in the trial numbers.
    _study_csv(tmp_path / "sac.csv", [sac, sac], numbers=[0, 2])
    with pytest.raises(ValueError, match="trial row 1: trial 2"):
        tuning.run_study("sac", 3, tmp_path, HYPERPARAMS, width="wide", resume=True)
    # Past its budget already: nothing runs, the rows come back as they were.
    _study_csv(tmp_path / "sac.csv", [sac])
    rows = tuning.run_study(
        "sac", 5, tmp_path, HYPERPARAMS, width="wide", resume=True, budget_s=5.0, workers=1
    )
    assert [(r["trial"], r["study_s"]) for r in rows] == [(0, 10.0)]
    assert not (tmp_path / "trials").exists()


@pytest.mark.slow
def test_a_resumed_study_draws_and_scores_what_the_uninterrupted_one_does(tmp_path):
    def study(out: Path, trials: int, resume: bool = False) -> list[dict]:
        return tuning.run_study(
            "td3",
            trials,
            out,
            HYPERPARAMS,
            workers=1,
            quick=True,
            width="wide",
            objective="measure",
            resume=resume,
        )

    whole = study(tmp_path / "whole", 3)
    # Stopped after two trials: the third is drawn by the resumed study's sampler.
    study(tmp_path / "split", 2)
    split = study(tmp_path / "split", 3, resume=True)
    keys = ("trial", "params", "objective", "envelope_no_departure_deg", "env_steps")
    assert [[r[k] for k in keys] for r in split] == [[r[k] for k in keys] for r in whole]
    # The clock goes on across the resumption.
    assert split[0]["study_s"] < split[1]["study_s"] < split[2]["study_s"]


@pytest.mark.slow
def test_a_study_past_its_time_budget_starts_no_more_trials_and_a_trial_stops_at_its_cap(
    tmp_path,
):
    wide = dict(
        out_dir=tmp_path,
        hyperparams_dir=HYPERPARAMS,
        workers=1,
        quick=True,
        width="wide",
        objective="measure",
    )
    rows = tuning.run_study("sac", trials=3, budget_s=1e-6, trial_max_minutes=1e-4, **wide)
    # The first trial always runs; after it the budget is spent.
    assert [r["trial"] for r in rows] == [0]
    # Its training stopped at the trial's cap, short of the quick budget's 600 steps.
    assert 0 < rows[0]["env_steps"] < 600
    assert rows[0]["objective"] == rows[0]["practical_measure_deg"]
    best = tmp_path / "sac-best.yml"
    # The best YAML trains the capped trial again: its callback stops at the trial's steps.
    written = best.read_text()
    import yaml

    entry = yaml.safe_load(written)["F8Stall-v0"]
    stop = {"f8stall.sb3.StopAtEnvSteps": {"max_steps": rows[0]["env_steps"]}}
    assert entry["callback"] == [stop]
    assert f"--max-steps {rows[0]['env_steps']} does" in written
    # A resumption writes it from the CSV, with no trial to run.
    best.unlink()
    again = tuning.run_study("sac", trials=1, resume=True, **wide)
    assert again == rows and best.read_text() == written


@pytest.mark.slow
def test_a_run_stopped_by_its_step_cap_keeps_the_budgets_schedule(tmp_path):
    record = training.train_one(
        "sac", 0, str(tmp_path), str(HYPERPARAMS), quick=True, progress_bar=False, max_steps=300
    )
    # Stopped at 300 of the quick budget's 600 steps; the schedules still ran over 600.
    assert (record["env_steps"], record["budget_steps"], record["max_steps"]) == (300, 600, 300)
    assert not record["capped_by_wall_clock"]
    assert (
        training.read_curve(tmp_path / "sac-seed0" / "learning_curve.csv")[-1]["env_steps"] == 300
    )
    from f8stall.sb3 import load_agent

    # Half the schedule left (as of the last step's update, one step of 2 envs before the
    # end): over a 300-step budget it would be about 0.
    remaining = load_agent(tmp_path / "sac-seed0").model._current_progress_remaining
    assert 0.5 <= remaining <= 0.51


@pytest.mark.slow
def test_the_yamls_stop_callback_trains_what_the_step_cap_does(tmp_path):
    import torch
    import yaml

    from f8stall.sb3 import load_agent

    table = yaml.safe_load((HYPERPARAMS / "sac.yml").read_text())
    table["F8Stall-v0"]["callback"] = [{"f8stall.sb3.StopAtEnvSteps": {"max_steps": 300}}]
    (tmp_path / "hp").mkdir()
    (tmp_path / "hp" / "sac.yml").write_text(yaml.safe_dump(table))
    quick = dict(quick=True, progress_bar=False)
    by_flag = training.train_one(
        "sac", 0, str(tmp_path / "flag"), str(HYPERPARAMS), **quick, max_steps=300
    )
    by_yaml = training.train_one("sac", 0, str(tmp_path / "yaml"), str(tmp_path / "hp"), **quick)
    assert by_flag["env_steps"] == by_yaml["env_steps"] == 300
    a = load_agent(tmp_path / "flag" / "sac-seed0").model.policy.state_dict()
    b = load_agent(tmp_path / "yaml" / "sac-seed0").model.policy.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize(
    ("callback", "named"),
    [
        (3, "callback=3"),
        ([{"f8stall.sb3.StopAtEnvSteps": 5}], "callback={'f8stall.sb3.StopAtEnvSteps': 5}"),
        ("StopAtEnvSteps", "callback='StopAtEnvSteps'"),
    ],
)
def test_a_malformed_callback_entry_is_refused_by_name(tmp_path, callback, named):
    import yaml

    table = yaml.safe_load((HYPERPARAMS / "tqc.yml").read_text())
    table["F8Stall-v0"]["callback"] = callback
    (tmp_path / "tqc.yml").write_text(yaml.safe_dump(table))
    with pytest.raises(ValueError, match=re.escape(named)):
        zoo.load_hyperparams("tqc", tmp_path)


@pytest.mark.parametrize(
    ("entry", "named"),
    [
        ("f8stall.sb3.NoSuchCallback", "'f8stall.sb3.NoSuchCallback': no such class"),
        ("f8stall.sb3.Agent", "'f8stall.sb3.Agent': not a stable-baselines3 BaseCallback"),
        ({"f8stall.sb3.StopAtEnvSteps": {"max_steps": 0}}, "max_steps=0 must be an integer"),
        ({"f8stall.sb3.StopAtEnvSteps": {"steps": 5}}, "with {'steps': 5}"),
    ],
)
def test_a_callback_that_cannot_be_made_is_refused_by_name(entry, named):
    with pytest.raises(ValueError, match=re.escape(named)):
        zoo.callbacks({"callback": [entry]})


@pytest.mark.slow
def test_a_quick_study_writes_its_trials_and_best_yaml(tmp_path):
    rows = tuning.run_study(
        "td3",
        trials=2,
        out_dir=tmp_path,
        hyperparams_dir=HYPERPARAMS,
        workers=1,
        quick=True,
        width="wide",
    )
    assert [r["trial"] for r in rows] == [0, 1]
    text = (tmp_path / "td3.csv").read_text().splitlines()
    assert text[0].split(",") == list(tuning.TRIAL_COLUMNS)
    assert len(text) == 3
    import yaml

    entry = yaml.safe_load((tmp_path / "td3-best.yml").read_text())["F8Stall-v0"]
    assert entry["env_kwargs"]["action_repeat"] == 5
    assert not list(tmp_path.rglob("*.tmp"))


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["ppo", "tqc"])
def test_the_zoo_trains_from_our_yaml_unmodified(tmp_path, algo):
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", "F8Stall-v0"]
    cmd += ["--gym-packages", "f8stall", "-conf", str(HYPERPARAMS / f"{algo}.yml")]
    cmd += ["-n", "2048", "--log-folder", str(tmp_path), "--seed", "0", "--device", "cpu"]
    cmd += ["--eval-freq", "-1", "--n-eval-envs", "1"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    saved = list(tmp_path.rglob("F8Stall-v0.zip"))
    assert saved, done.stdout[-2000:]
    # The zoo made the env with our env_kwargs: the agent decides every 0.05 s.
    config = next(tmp_path.rglob("config.yml")).read_text()
    assert "action_repeat" in config and "l1_weight" in config


def test_the_summary_takes_medians_over_seeds_and_leaves_diverged_flights_out():
    from f8stall.compare.tables import summary_markdown

    def env(name, algo, strict, practical):
        return {
            "controller": name,
            "algorithm": algo,
            "envelope_strict_deg": strict,
            "envelope_practical_deg": practical,
            "envelope_no_departure_deg": practical,
            "env_steps": 100,
            "train_wall_s": 10.0,
        }

    envelopes = [
        env("PPO seed 0", "ppo", 0.0, 35.0),
        env("PPO seed 1", "ppo", 30.0, 36.0),
        env("PPO seed 2", "ppo", 31.0, 37.0),
        env("3rd order", "gj3", 27.12, 27.2),
    ]

    def row(name, j, peak):
        return {
            "controller": name,
            "alpha0_deg": 30.0,
            "at_envelope": False,
            "J": j,
            "peak_alpha_deg": peak,
        }

    rows = [
        row("PPO seed 0", 0.2, 30.1),
        row("PPO seed 1", 0.12, 30.2),
        row("PPO seed 2", 0.05, 61.0),
        row("3rd order", 0.07, 60.03),
    ]
    md = summary_markdown(envelopes, rows, 0.1)
    line = next(ln for ln in md.splitlines() if ln.startswith("| ppo |"))
    # Medians: strict 30, practical 36; J over the two seeds that did not diverge: 0.16.
    assert line.split(" | ")[1:8] == ["3", "30.00", "36.00", "36.00", "0.1600", "1.600", "100"]
    assert "| gj3 | 1 | 27.12 | 27.20 | 27.20 | - | - |" in md


def test_the_best_yaml_names_the_algorithm_as_the_tables_do_and_stops_a_capped_trial():
    import yaml

    base = zoo.load_hyperparams("crossq", HYPERPARAMS)
    row = {
        "trial": 3,
        "objective_practical_deg": 0.0,
        "practical_measure_deg": 1.5,
        "env_steps": 4004,
    }
    text = tuning._best_yaml("crossq", base, {}, row, Path("wide/crossq.csv"), 8000)
    assert text.startswith("# CrossQ on F8Stall-v0: the best trial (3) of the study in\n")
    entry = yaml.safe_load(text)["F8Stall-v0"]
    assert entry["callback"] == [{"f8stall.sb3.StopAtEnvSteps": {"max_steps": 4004}}]
    # The file trains the trial again: the zoo's loader reads it, callback and all.
    assert zoo.callbacks(entry)[0].max_steps == 4004
    # A trial that ran its steps needs no callback.
    whole = tuning._best_yaml("crossq", base, {}, {**row, "env_steps": 8000}, Path("c.csv"), 8000)
    assert "callback" not in yaml.safe_load(whole)["F8Stall-v0"]


def test_the_longest_recorded_runs_start_first_and_unrecorded_ones_before_them(tmp_path):
    for (algo, seed), wall_s in {("ppo", 0): 160.0, ("tqc", 0): 1950.0, ("td3", 0): 550.0}.items():
        folder = training.agent_dir(tmp_path, algo, seed)
        folder.mkdir()
        (folder / "agent.json").write_text(json.dumps({"train_wall_s": wall_s}))
    broken = training.agent_dir(tmp_path, "sac", 0)
    broken.mkdir()
    (broken / "agent.json").write_text("{not json")
    jobs = [("ppo", 0), ("sac", 0), ("td3", 0), ("tqc", 0), ("crossq", 0)]
    # sac's record is unreadable and crossq has none: both count as the longest, in order.
    assert training.longest_first(jobs, tmp_path) == [
        ("sac", 0),
        ("crossq", 0),
        ("tqc", 0),
        ("td3", 0),
        ("ppo", 0),
    ]


def _wait_for(flag: str, timeout_s: float) -> bool:
    """A pool job: whether ``flag`` came to exist within ``timeout_s``."""
    import time

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if Path(flag).exists():
            return True
        time.sleep(0.01)
    return Path(flag).exists()


def test_the_pool_calls_on_idle_once_when_a_worker_has_no_job_left(tmp_path):
    """What ``compare.py`` starts the optimal solve by: ``on_idle`` fires when a worker
    of the pool has nothing left to take, not before, and once."""
    calls = []

    def idle_then(flag):
        def idle():
            calls.append(flag)
            (tmp_path / flag).touch()

        return training._Once(idle)

    # One quick job beside one that waits for the flag: the quick one's end leaves a
    # worker idle, and the callback releases the other.
    flag = str(tmp_path / "a")
    jobs = [(str(tmp_path / "none"), 0.0), (flag, 60.0)]
    assert training._run_on_pool(_wait_for, jobs, 2, idle_then("a"), {}) == [False, True]
    assert calls == ["a"]
    # Two jobs wait on both workers with a third queued: no worker idles until both
    # give up, so the flag comes too late for them and in time for the third.
    flag = str(tmp_path / "b")
    jobs = [(flag, 2.0), (flag, 2.0), (flag, 60.0)]
    assert training._run_on_pool(_wait_for, jobs, 2, idle_then("b"), {}) == [False, False, True]
    assert calls == ["a", "b"]
    # Fewer jobs than workers: idle from the start.
    flag = str(tmp_path / "c")
    assert training._run_on_pool(_wait_for, [(flag, 60.0)], 2, idle_then("c"), {}) == [True]


def test_a_study_whose_yaml_is_not_a_point_of_its_space_is_refused_by_name(tmp_path):
    # TD3's YAML takes l1_weight 4, which the base space does not have.
    with pytest.raises(ValueError, match=re.escape("l1_weight=4.0 is not one of (0.3, 1.0, 3.0)")):
        tuning.run_study(
            "td3", trials=1, out_dir=tmp_path, hyperparams_dir=HYPERPARAMS, width="base"
        )
    assert not (tmp_path / "td3.csv").exists()


def test_checkpoints_rank_strict_then_practical_then_no_departure_then_lower_cost():
    def rates(*values):
        keys = ("success_strict", "success_practical", "success_no_departure", "mean_cost")
        return dict(zip(keys, values, strict=True))

    ranked = [
        rates(0.2, 0.2, 0.2, 0.1),
        rates(0.1, 0.9, 0.9, 0.1),
        rates(0.1, 0.8, 1.0, 0.1),
        rates(0.1, 0.8, 0.9, 0.1),
        rates(0.1, 0.8, 0.9, 0.2),
    ]
    scores = [training.checkpoint_score(r) for r in ranked]
    assert scores == sorted(scores, reverse=True)
    with pytest.raises(ValueError, match="keep='last'"):
        training.train_one("ppo", 0, "/nonexistent", str(HYPERPARAMS), quick=True, keep="last")


@pytest.mark.slow
def test_a_run_that_keeps_its_best_evaluation_saves_that_policy(tmp_path, monkeypatch):
    import itertools

    from f8stall.sb3 import load_agent

    def run(name, keep):
        out = tmp_path / name
        record = training.train_one(
            "ppo",
            0,
            str(out),
            str(HYPERPARAMS),
            quick=True,
            progress_bar=False,
            evaluations=4,
            keep=keep,
        )
        curve = training.read_curve(out / "ppo-seed0" / "learning_curve.csv")
        flown = training.success_rates(
            f8stall.run_protocols(load_agent(out / "ppo-seed0"), list(training.EVAL_ALPHA0_DEG))
        )
        return record, curve, flown

    def scores(row):
        return {k: row[k] for k in training.CURVE_COLUMNS if k != "train_wall_s"}

    final, final_curve, final_flown = run("final", "final")
    assert final["keep"] == "final" and final["kept"] == final["final"]
    assert len(final_curve) >= 4

    # The best by checkpoint_score, the latest of any tie; the same training.
    best, curve, flown = run("best", "best")
    ranked = [(training.checkpoint_score(r), i) for i, r in enumerate(curve)]
    assert best["kept"]["env_steps"] == curve[max(ranked)[1]]["env_steps"]
    assert [scores(r) for r in curve] == [scores(r) for r in final_curve]
    assert flown == {k: best["kept"][k] for k in flown}

    # Ranked so that the first evaluation wins: the saved policy is that one's, not the
    # last (restored, with its observation statistics), flown to the same scores.
    order = itertools.count()
    monkeypatch.setattr(training, "checkpoint_score", lambda rates: (-next(order),))
    first, curve, flown = run("first", "best")
    assert first["kept"]["env_steps"] == curve[0]["env_steps"] < curve[-1]["env_steps"]
    assert flown == {k: curve[0][k] for k in flown}
    assert flown["mean_cost"] != final_flown["mean_cost"]


def test_a_resumed_run_keeps_a_whole_agent_of_the_same_set_up_and_trains_the_rest(
    tmp_path, monkeypatch, capsys
):
    """``run_all(resume=True)`` (``train_sb3.py`` / ``compare.py --resume``): a folder
    whose agent is whole and of this very set-up is read back, not trained; another
    set-up, a missing file, an unreadable record or a run interrupted while training
    over it are trained again, and say why."""
    import f8stall.sb3

    out = tmp_path / "agents"
    setup = dict(out_dir=str(out), hyperparams_dir=str(HYPERPARAMS), quick=True, evaluations=2)
    [first] = training.run_all([("ppo", 0)], workers=1, progress_bar=False, **setup)
    assert "ppo-seed0: training\n" in capsys.readouterr().out
    folder = out / "ppo-seed0"
    manifest = folder / "agent.json"
    stamp = (manifest.read_bytes(), manifest.stat().st_mtime_ns)

    def no_training(*args, **kwargs):
        raise AssertionError(f"trained again: {args}")

    monkeypatch.setattr(training, "train_one", no_training)
    [again] = training.run_all([("ppo", 0)], workers=1, resume=True, **setup)
    assert again == json.loads(manifest.read_text())
    assert {k: again[k] for k in first} == first
    assert (manifest.read_bytes(), manifest.stat().st_mtime_ns) == stamp
    said = capsys.readouterr().out
    assert "resuming: 1 of 1 runs trained already (ppo-seed0)" in said
    assert "ppo-seed0: training" not in said

    # Any other set-up is not this agent, and the message names what differs.
    for change, named in [
        ({"evaluations": 3}, "evaluations"),
        ({"overrides": {"gamma": 0.9}}, "hyperparams.gamma"),
        ({"quick": False}, "quick"),
        ({"keep": "best"}, "keep"),
        ({"max_steps": 100}, "max_steps"),
    ]:
        record, why = training.trained_record("ppo", 0, **{**setup, **change})
        assert record is None and named in why, (change, why)
    assert training.trained_record("ppo", 1, **setup) == (None, "no whole agent there")

    # A missing model or an unreadable record: trained again, said so.
    calls = []
    monkeypatch.setattr(training, "train_one", lambda a, s, **kw: calls.append((a, s)) or {})
    model = (folder / "model.zip").read_bytes()
    (folder / "model.zip").unlink()
    training.run_all([("ppo", 0)], workers=1, resume=True, **setup)
    assert calls == [("ppo", 0)]
    assert "ppo-seed0: its model.zip is missing: training it again" in capsys.readouterr().out
    (folder / "model.zip").write_bytes(model)
    manifest.write_text('{"algo": "ppo", "seed"')
    record, why = training.trained_record("ppo", 0, **setup)
    assert record is None and why.startswith("its agent.json is unreadable"), why

    # A run interrupted while it trains over the folder leaves no agent that passes
    # for whole: its agent.json goes first.
    manifest.write_bytes(stamp[0])
    assert training.trained_record("ppo", 0, **setup)[0] is not None
    monkeypatch.undo()

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(f8stall.sb3, "F8StallSB3VecEnv", interrupted)
    with pytest.raises(KeyboardInterrupt):
        training.train_one("ppo", 0, progress_bar=False, **setup)
    assert training.trained_record("ppo", 0, **setup) == (None, "no whole agent there")


def test_the_committed_agents_are_the_yamls_set_up_as_they_are():
    """``results/agents/`` is the full run of ``scripts/hyperparams/`` as committed: a
    YAML changed without training its agents again fails here (the check that
    ``compare.py --resume`` makes)."""
    jobs = [(a, s) for a in ALGOS for s in (0, 1, 2)]
    kept = training.trained_already(
        jobs,
        out_dir=str(ROOT / "results" / "agents"),
        hyperparams_dir=str(HYPERPARAMS),
        keep="best",
    )
    assert sorted(kept) == sorted(jobs)


def test_runs_side_by_side_report_to_one_bar_each_drawn_by_the_parent(tmp_path, capsys):
    """With two workers and progress bars, each run's bar is drawn by the pool's
    parent under the run's name (the workers' own bars would overwrite each other),
    and ends at the run's budget; the records are the runs' own."""
    jobs = [("ppo", 0), ("sac", 0)]
    records = training.run_all(
        jobs,
        workers=2,
        out_dir=str(tmp_path),
        hyperparams_dir=str(HYPERPARAMS),
        quick=True,
        evaluations=1,
        progress_bar=True,
    )
    assert [(r["algo"], r["seed"]) for r in records] == jobs
    drawn = capsys.readouterr().out
    for (algo, seed), record in zip(jobs, records, strict=True):
        budget = zoo.QUICK[algo]["n_timesteps"]
        assert record["env_steps"] >= budget
        line = next(ln for ln in drawn.splitlines() if ln.startswith(f"{algo}-seed{seed} "))
        assert f"{budget}/{budget}" in line, drawn
