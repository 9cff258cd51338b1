"""Tuning the SB3 agents with Optuna, on what the comparison scores.

Each trial trains an agent from the algorithm's YAML with a set of hyperparameters, the
first trial the YAML as written and the others sampled, for a fraction (0.4) of the
YAML's env steps (``n_timesteps``: a budget in steps, so a trial is the same on any
machine, same seed and same result; the YAMLs' budgets cost each algorithm minutes of
the same order on this project's 2-core machine), and scores it by its practical
envelope (``f8stall.envelope(..., criterion="practical")``, the 0.05 deg grid), not by
its training return. The strict and no-departure envelopes are recorded beside it.
Trials run two at a time on a local pool or spread over Ray; the study is Optuna's TPE,
seeded, driven by ask and tell. Every trial is a row of ``<out>/<algo>.csv``
(parameters, objective, envelopes, env steps, wall time), and the best one is written
as a zoo YAML, ``<out>/<algo>-best.yml``.

The spaces follow rl-baselines3-zoo's samplers (learning rate, batch, network,
entropy or noise, update ratio) with the discount sampled as a horizon in seconds
(``gamma = exp(-k dt / horizon_s)``) and the reward variant's L1 weight, the same for
every algorithm. Two widths of the shared part: ``"base"``, the first studies', and
``"wide"``, which reaches the long horizons and L1 weights PPO's search settled on
(20 s, 2.0) and beyond, and the bonus inside the tolerance.

Two objectives: ``"envelope"``, the practical envelope itself, and ``"measure"``, the
degrees of the alpha0 axis from which the flight recovers practically (0.05 deg times
the grid points of 0.05-38.5 deg that meet the test, islands above a failure
included). The envelope is all or nothing from trim: an agent that recovers from
nearly every start but cycles at trim scores 0 there, which leaves a study of agents
that are all 0 without a gradient; the measure equals the envelope where there are
no islands and ranks those agents by how much of the stall region they recover.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from f8stall.compare.tables import csv_text
from f8stall.compare.zoo import ALGORITHMS, gamma_for, load_hyperparams

__all__ = [
    "OBJECTIVES",
    "SPACES",
    "TRIAL_COLUMNS",
    "WIDTHS",
    "practical_measure_deg",
    "run_study",
    "sample",
    "trial_score",
]

NETS = {"small": [64, 64], "medium": [256, 256]}


class _Width:
    """The shared part of every algorithm's space: the discount's horizon, the reward
    variant and the learning rate's range."""

    def __init__(
        self,
        horizons_s: tuple[float, ...],
        l1_weights: tuple[float, ...],
        learning_rate: tuple[float, float],
        tolerance_bonuses_per_s: tuple[float, ...] | None,
    ) -> None:
        self.horizons_s = horizons_s
        self.l1_weights = l1_weights
        self.learning_rate = learning_rate
        self.tolerance_bonuses_per_s = tolerance_bonuses_per_s


WIDTHS = {
    "base": _Width((2.0, 5.0, 10.0), (0.3, 1.0, 3.0), (1e-4, 2e-3), None),
    "wide": _Width((5.0, 10.0, 20.0, 40.0), (1.0, 2.0, 4.0), (3e-4, 3e-3), (0.0, 0.02, 0.1)),
}
OBJECTIVES = ("envelope", "measure")
# The top of the stall region the agents train over, and the grid the measure counts.
MEASURE_TOP_DEG = 38.5
MEASURE_STEP_DEG = 0.05


def _common(trial: Any, width: _Width) -> dict[str, Any]:
    p = {
        "learning_rate": trial.suggest_float("learning_rate", *width.learning_rate, log=True),
        "horizon_s": trial.suggest_categorical("horizon_s", width.horizons_s),
        "l1_weight": trial.suggest_categorical("l1_weight", width.l1_weights),
    }
    if width.tolerance_bonuses_per_s is not None:
        p["tolerance_bonus_per_s"] = trial.suggest_categorical(
            "tolerance_bonus_per_s", width.tolerance_bonuses_per_s
        )
    return p


def _ppo(trial: Any, width: _Width) -> dict[str, Any]:
    p = _common(trial, width)
    p["n_steps"] = trial.suggest_categorical("n_steps", (256, 512, 1024))
    p["batch_size"] = trial.suggest_categorical("batch_size", (64, 256))
    p["ent_coef"] = trial.suggest_categorical("ent_coef", (0.0, 1e-3))
    p["log_std_init"] = trial.suggest_categorical("log_std_init", (-2.0, -1.0, 0.0))
    p["net"] = trial.suggest_categorical("net", tuple(NETS))
    return p


def _off_policy(trial: Any, width: _Width) -> dict[str, Any]:
    p = _common(trial, width)
    p["batch_size"] = trial.suggest_categorical("batch_size", (128, 256))
    p["tau"] = trial.suggest_categorical("tau", (0.005, 0.02))
    p["gradient_steps"] = trial.suggest_categorical("gradient_steps", (1, 2, 4))
    p["net"] = trial.suggest_categorical("net", tuple(NETS))
    return p


def _td3(trial: Any, width: _Width) -> dict[str, Any]:
    p = _off_policy(trial, width)
    p["noise_std"] = trial.suggest_categorical("noise_std", (0.1, 0.3))
    return p


def _tqc(trial: Any, width: _Width) -> dict[str, Any]:
    p = _off_policy(trial, width)
    p["top_quantiles_to_drop_per_net"] = trial.suggest_categorical(
        "top_quantiles_to_drop_per_net", (2, 5)
    )
    return p


def _crossq(trial: Any, width: _Width) -> dict[str, Any]:
    p = _common(trial, width)
    p["batch_size"] = trial.suggest_categorical("batch_size", (128, 256))
    p["gradient_steps"] = trial.suggest_categorical("gradient_steps", (1, 2, 4))
    p["net"] = trial.suggest_categorical("net", tuple(NETS))
    return p


SPACES: dict[str, Callable[[Any, _Width], dict[str, Any]]] = {
    "ppo": _ppo,
    "sac": _off_policy,
    "td3": _td3,
    "tqc": _tqc,
    "crossq": _crossq,
}
TRIAL_COLUMNS = (
    "trial",
    "params",
    "objective_practical_deg",
    "practical_measure_deg",
    "objective",
    "envelope_strict_deg",
    "envelope_no_departure_deg",
    "env_steps",
    "train_wall_s",
    "study_s",
    "state",
)


def sample(algo: str, trial: Any, width: str = "base") -> dict[str, Any]:
    if width not in WIDTHS:
        raise ValueError(f"unknown space width {width!r}: known are {sorted(WIDTHS)}")
    return SPACES[algo](trial, WIDTHS[width])


def practical_measure_deg(envelope_deg: float, islands_deg: list[float]) -> float:
    """0.05 deg times the grid points of 0.05-38.5 deg that meet the practical test:
    every point up to the envelope, and the islands above it."""
    top, step = MEASURE_TOP_DEG, MEASURE_STEP_DEG
    below = math.floor(min(envelope_deg, top) / step + 1e-9)
    above = sum(1 for a in islands_deg if envelope_deg < a <= top + 1e-9)
    return round(step * (below + above), 6)


def yaml_params(algo: str, base: dict[str, Any], width: str = "base") -> dict[str, Any]:
    """The YAML's own set-up as a point of the algorithm's space: the study's first
    trial, so the search is measured against it."""
    from f8stall.compare.zoo import LinearSchedule, algorithm_kwargs, horizon_for

    kwargs = algorithm_kwargs(base)
    env_kwargs = base["env_kwargs"]
    decision_s = 0.01 * int(env_kwargs.get("action_repeat", 1))
    policy_kwargs = kwargs.get("policy_kwargs", {})
    arch = policy_kwargs.get("net_arch", [64, 64])
    arch = arch.get("pi", arch) if isinstance(arch, dict) else arch
    lr = kwargs["learning_rate"]
    params: dict[str, Any] = {
        "learning_rate": lr.start if isinstance(lr, LinearSchedule) else lr,
        "horizon_s": round(horizon_for(base["gamma"], decision_s), 6),
        "l1_weight": env_kwargs.get("reward", {}).get("l1_weight", 0.0),
        "batch_size": kwargs["batch_size"],
        "net": next(k for k, v in NETS.items() if v == list(arch)),
    }
    if WIDTHS[width].tolerance_bonuses_per_s is not None:
        params["tolerance_bonus_per_s"] = env_kwargs.get("reward", {}).get(
            "tolerance_bonus_per_s", 0.0
        )
    if algo == "ppo":
        params["n_steps"] = kwargs["n_steps"]
        params["ent_coef"] = kwargs["ent_coef"]
        params["log_std_init"] = policy_kwargs.get("log_std_init", 0.0)
        return params
    params["gradient_steps"] = kwargs["gradient_steps"]
    if algo != "crossq":
        params["tau"] = kwargs["tau"]
    if algo == "td3":
        params["noise_std"] = base["noise_std"]
    if algo == "tqc":
        params["top_quantiles_to_drop_per_net"] = kwargs["top_quantiles_to_drop_per_net"]
    return params


def overrides_for(algo: str, params: dict[str, Any], base: dict[str, Any]) -> dict[str, Any]:
    """The YAML keys that ``params`` (a sample) change in ``base`` (the YAML's entry)."""
    env_kwargs = dict(base["env_kwargs"])
    decision_s = 0.01 * int(env_kwargs.get("action_repeat", 1))
    env_kwargs["reward"] = {"l1_weight": params["l1_weight"]}
    if params.get("tolerance_bonus_per_s"):
        env_kwargs["reward"]["tolerance_bonus_per_s"] = params["tolerance_bonus_per_s"]
    # A schedule in the YAML (the zoo's "lin_<start>") keeps its form with the new start.
    scheduled = str(base.get("learning_rate", "")).startswith("lin_")
    lr = params["learning_rate"]
    out: dict[str, Any] = {
        "env_kwargs": env_kwargs,
        "learning_rate": f"lin_{lr:g}" if scheduled else lr,
        "gamma": round(gamma_for(params["horizon_s"], decision_s), 6),
        "batch_size": params["batch_size"],
    }
    net = NETS[params["net"]]
    if algo == "ppo":
        out["n_steps"] = params["n_steps"]
        out["ent_coef"] = params["ent_coef"]
        out["policy_kwargs"] = (
            f"dict(log_std_init={params['log_std_init']}, net_arch=dict(pi={net}, vf={net}))"
        )
        return out
    out["gradient_steps"] = params["gradient_steps"]
    if algo == "crossq":
        out["policy_kwargs"] = f"dict(net_arch=dict(pi={net}, qf={[4 * w for w in net]}))"
        return out
    out["tau"] = params["tau"]
    extra = ""
    if algo == "tqc":
        extra = ", n_quantiles=25, n_critics=2"
        out["top_quantiles_to_drop_per_net"] = params["top_quantiles_to_drop_per_net"]
    out["policy_kwargs"] = f"dict(net_arch={net}{extra})"
    if algo == "td3":
        out["noise_std"] = params["noise_std"]
    return out


def trial_score(agent_folder: Path) -> dict[str, float]:
    """The trained agent's three envelopes (deg) on the 0.05 deg grid, and the
    practical measure (deg)."""
    import f8stall
    from f8stall.sb3 import load_agent

    agent = load_agent(agent_folder)
    score: dict[str, float] = {}
    for c in ("practical", "strict", "no_departure"):
        found = f8stall.envelope(agent, env_id=agent.env_id, criterion=c)
        score[c] = found["alpha0_deg"]
        if c == "practical":
            score["measure"] = practical_measure_deg(found["alpha0_deg"], found["islands_deg"])
    return score


def _trial(
    algo: str,
    number: int,
    overrides: dict[str, Any],
    out_dir: str,
    hyperparams_dir: str,
    quick: bool,
    max_minutes: float | None = None,
) -> dict[str, Any]:
    """One trial in a worker: train (stopped at ``max_minutes`` of training, if given),
    score."""
    from f8stall.compare.training import train_one

    folder = Path(out_dir) / "trials"
    record = train_one(
        algo,
        number,
        str(folder / algo),
        hyperparams_dir,
        quick=quick,
        progress_bar=False,
        overrides=overrides,
        evaluations=1,
        max_minutes=max_minutes,
    )
    score = trial_score(folder / algo / f"{algo}-seed{number}")
    return {"record": record, "score": score}


def _best_yaml(
    algo: str,
    base: dict[str, Any],
    best: dict[str, Any],
    row: dict[str, Any],
    csv_path: Path,
    steps: int,
) -> str:
    """The zoo's YAML of the ``best`` trial (its ``row``), whose budget was ``steps``."""
    import yaml

    from f8stall.compare.controllers import DISPLAY_NAMES

    entry = {**base, **best}
    decision_s = 0.01 * int(entry["env_kwargs"].get("action_repeat", 1))
    horizon = -decision_s / math.log(entry["gamma"])
    name = DISPLAY_NAMES.get(algo, algo.upper())
    head = (
        f"# {name} on F8Stall-v0: the best trial ({row['trial']}) of the study in\n"
        f"# {csv_path.parent.name}/{csv_path.name}, practical envelope "
        f"{row['objective_practical_deg']} deg, measure {row['practical_measure_deg']} deg.\n"
        f"# gamma = exp(-k dt / horizon_s) = exp(-{decision_s:g} / {horizon:.3g}).\n"
    )
    if int(row["env_steps"]) < steps:
        # Stopped by the trial's time cap: the schedules ran over `steps`, not over what
        # was trained, so a replay stops by count.
        entry["callback"] = [{"f8stall.sb3.StopAtEnvSteps": {"max_steps": int(row["env_steps"])}}]
        head += (
            f"# The trial stopped at its time cap after {row['env_steps']} of {steps} env steps:\n"
            f"# the callback stops a run there with the schedules over n_timesteps {steps}, so\n"
            "# this file trains the trial again (as scripts/train_sb3.py --max-steps "
            f"{row['env_steps']} does).\n"
        )
    return head + yaml.safe_dump({"F8Stall-v0": entry}, sort_keys=False)


def _check_in_space(algo: str, params: dict[str, Any], width: str, path: Path) -> None:
    """The YAML as written must be a point of the space: it is the study's trial 0."""

    class Point:
        def suggest_categorical(self, name: str, choices: tuple[Any, ...]) -> Any:
            if params[name] not in choices:
                raise ValueError(f"{name}={params[name]!r} is not one of {choices}")
            return params[name]

        def suggest_float(self, name: str, low: float, high: float, log: bool = False) -> Any:
            if not low <= params[name] <= high:
                raise ValueError(f"{name}={params[name]!r} is outside [{low:g}, {high:g}]")
            return params[name]

    try:
        sample(algo, Point(), width)
    except ValueError as e:
        raise ValueError(
            f"{path}: the YAML as written is not a point of the {width!r} space ({e}); "
            f"known widths: {sorted(WIDTHS)}"
        ) from None


def _objective(score: dict[str, float], objective: str) -> float:
    return score["practical"] if objective == "envelope" else score["measure"]


def run_study(
    algo: str,
    trials: int,
    out_dir: Path,
    hyperparams_dir: Path,
    seed: int = 0,
    workers: int = 2,
    ray_address: str | None = None,
    quick: bool = False,
    budget_fraction: float = 0.4,
    width: str = "base",
    objective: str = "envelope",
    budget_s: float | None = None,
    resume: bool = False,
    trial_max_minutes: float | None = None,
) -> list[dict[str, Any]]:
    """``trials`` trials of ``algo``, ``workers`` at a time, each trained for
    ``budget_fraction`` of the YAML's env steps, over the space of ``width``, scored by
    ``objective``; with ``budget_s``, no trial starts once that much wall time has
    passed (the ones running finish), so studies of different algorithms can be given
    the same time; with ``trial_max_minutes``, a trial's training stops there (its
    ``env_steps`` say how far it got), so that one costly point of the space cannot
    take a budget's whole time. Returns the rows written to ``<out_dir>/<algo>.csv``; the CSV and
    the best trial's YAML are rewritten (whole) after every trial.

    With ``resume``, the trials already in the CSV are told to the sampler again (not
    trained), the study's clock goes on from the last one's ``study_s``, and the next
    trial is the one after them. Trial ``k``'s draw comes from a sampler seeded
    ``seed + k - 1`` over the history of trials ``0..k-1``, so a resumed study draws what
    the uninterrupted one would have (with one worker: with more, the history at each
    draw depends on which trials have finished)."""
    import optuna

    from f8stall._atomic import write_text_atomically

    if algo not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algo!r}: known are {sorted(ALGORITHMS)}")
    if width not in WIDTHS:
        raise ValueError(f"unknown space width {width!r}: known are {sorted(WIDTHS)}")
    if objective not in OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}: known are {list(OBJECTIVES)}")
    if trials < 1 or workers < 1 or not 0 < budget_fraction <= 1:
        raise ValueError(
            f"trials={trials}, workers={workers}, budget_fraction={budget_fraction}: "
            "must be > 0 (the fraction at most 1)"
        )
    if budget_s is not None and not (math.isfinite(budget_s) and budget_s > 0):
        raise ValueError(f"budget_s={budget_s!r}: must be a positive number of seconds")
    if trial_max_minutes is not None and not (
        math.isfinite(trial_max_minutes) and trial_max_minutes > 0
    ):
        raise ValueError(f"trial_max_minutes={trial_max_minutes!r}: must be a positive number")
    base = load_hyperparams(algo, hyperparams_dir)
    steps = max(1, int(base["n_timesteps"] * budget_fraction))
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path = out_dir / f"{algo}.csv"
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="maximize", sampler=_sampler(seed, 0))
    rows = _replay(study, algo, width, csv_path) if resume and csv_path.is_file() else []
    if not rows:
        # The first trial is the YAML as written (horizons rounded to the space's choices).
        first = yaml_params(algo, base, width)
        horizons = WIDTHS[width].horizons_s
        first["horizon_s"] = min(horizons, key=lambda h: abs(h - first["horizon_s"]))
        _check_in_space(algo, first, width, Path(hyperparams_dir) / f"{algo}.yml")
        study.enqueue_trial(first)
    # The study's clock: the time it has run, across resumptions.
    clock_offset_s = float(rows[-1]["study_s"]) if rows else 0.0
    submit, gather, shutdown = _executor(workers, ray_address)
    started = time.perf_counter()
    asked = len(rows)

    def clock_s() -> float:
        return clock_offset_s + time.perf_counter() - started

    def write_best() -> None:
        best = max(rows, key=lambda r: (r["objective"], r["envelope_strict_deg"]))
        best_overrides = overrides_for(algo, json.loads(best["params"]), base)
        write_text_atomically(
            out_dir / f"{algo}-best.yml",
            _best_yaml(algo, base, best_overrides, best, csv_path, steps),
        )

    if rows:
        # A resumed study's best YAML is written from its CSV first, trials or none.
        write_best()

    def in_budget() -> bool:
        # The first trial always runs: a study of none has no best.
        return budget_s is None or asked == 0 or clock_s() < budget_s

    try:
        pending: list[tuple[Any, dict[str, Any], Any]] = []
        while (asked < trials and in_budget()) or pending:
            while asked < trials and len(pending) < workers and in_budget():
                study.sampler = _sampler(seed, asked)
                trial = study.ask()
                params = sample(algo, trial, width)
                overrides = {**overrides_for(algo, params, base), "n_timesteps": steps}
                job = submit(
                    _trial,
                    algo,
                    trial.number,
                    overrides,
                    str(out_dir),
                    str(hyperparams_dir),
                    quick,
                    trial_max_minutes,
                )
                pending.append((trial, params, job))
                asked += 1
                # A trial can take the better part of an hour: say what is training.
                print(
                    f"{algo} trial {trial.number} started at {clock_s():.0f} s of the study: "
                    f"{json.dumps(params, sort_keys=True)}",
                    flush=True,
                )
            trial, params, job = pending.pop(0)
            result = gather(job)
            score, record = result["score"], result["record"]
            value = _objective(score, objective)
            study.tell(trial, value)
            rows.append(
                {
                    "trial": trial.number,
                    "params": json.dumps(params, sort_keys=True),
                    "objective_practical_deg": score["practical"],
                    "practical_measure_deg": score["measure"],
                    "objective": value,
                    "envelope_strict_deg": score["strict"],
                    "envelope_no_departure_deg": score["no_departure"],
                    "env_steps": record["env_steps"],
                    "train_wall_s": record["train_wall_s"],
                    "study_s": round(clock_s(), 2),
                    "state": "complete",
                }
            )
            rows.sort(key=lambda r: r["trial"])
            write_text_atomically(csv_path, csv_text(rows, TRIAL_COLUMNS))
            write_best()
            print(
                f"{algo} trial {trial.number}: practical {score['practical']:.2f} deg "
                f"(measure {score['measure']:.2f} deg), strict {score['strict']:.2f} deg, "
                f"{record['env_steps']} steps in {record['train_wall_s']:.0f} s of training "
                f"(study clock {clock_s():.0f} s)",
                flush=True,
            )
    finally:
        shutdown()
    return rows


def _sampler(seed: int, number: int) -> Any:
    """The sampler that draws trial ``number``: seeded ``seed + number - 1`` (trial 0 is
    the YAML, enqueued; trial 1's sampler is the study's first, as before resumption
    existed), so that a draw depends on the seed and the history alone."""
    import optuna

    return optuna.samplers.TPESampler(seed=seed + max(number - 1, 0), n_startup_trials=4)


# The CSV's columns that are not numbers of seconds or degrees.
_COLUMN_TYPES: dict[str, Callable[[str], Any]] = {
    "trial": int,
    "env_steps": int,
    "params": str,
    "state": str,
}


def _replay(study: Any, algo: str, width: str, csv_path: Path) -> list[dict[str, Any]]:
    """The CSV's trials told to ``study`` again, in order; returns its rows. A CSV of
    another space, a gap in its trial numbers or a row without a finished trial is
    refused, naming it."""
    import csv

    with csv_path.open(newline="") as f:
        raw = list(csv.DictReader(f))
    rows: list[dict[str, Any]] = []
    elapsed_s = 0.0
    for k, r in enumerate(raw):
        where = f"{csv_path}, trial row {k}"
        try:
            number = int(r["trial"])
            params = json.loads(r["params"])
            value = float(r["objective"] or r["objective_practical_deg"])
            wall_s = float(r["train_wall_s"])
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"{where}: not a study row ({e})") from None
        if number != k or r.get("state") != "complete":
            raise ValueError(f"{where}: trial {number!r}, state {r.get('state')!r}: cannot resume")
        # Rows written before the study's clock existed: their training times summed.
        elapsed_s += wall_s
        study_s = float(r["study_s"]) if r.get("study_s") else elapsed_s
        study.enqueue_trial(params)
        trial = study.ask()
        try:
            drawn = sample(algo, trial, width)
        except ValueError as e:  # Optuna's: a value outside the space's choices
            drawn = {"outside the space": str(e)}
        if drawn != params:
            raise ValueError(
                f"{where}: parameters {params} are not a point of {algo}'s {width!r} space "
                f"({drawn})"
            )
        study.tell(trial, value)
        # Rows written before the measure and the clock existed lack those columns.
        typed = {c: _COLUMN_TYPES.get(c, float)(r[c]) for c in TRIAL_COLUMNS if r.get(c)}
        typed.setdefault("practical_measure_deg", value)
        rows.append({**typed, "objective": value, "study_s": study_s})
    return rows


def _executor(workers: int, ray_address: str | None) -> tuple[Any, Any, Any]:
    """submit(fn, *args) -> job, gather(job) -> result, shutdown(): a spawn pool or Ray,
    its workers on the pinned CPU kernels (``f8stall.compare.kernels``)."""
    from f8stall.compare.kernels import pin_cpu_kernels, start_ray

    pin_cpu_kernels()
    if ray_address is not None:
        import ray

        start_ray(ray_address, workers)
        cache: dict[Any, Any] = {}

        def submit(fn: Any, *args: Any) -> Any:
            if fn not in cache:
                cache[fn] = ray.remote(num_cpus=1)(fn)
            return cache[fn].remote(*args)

        return submit, ray.get, ray.shutdown
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"))
    return pool.submit, lambda job: job.result(), pool.shutdown
