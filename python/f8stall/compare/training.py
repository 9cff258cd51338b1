"""Training the SB3 agents: one run (env, agent, learn, learning curve, save), and many
runs on a local process pool or on Ray.

A run trains on the native vector env (``f8stall.sb3.F8StallSB3VecEnv``) with its YAML's
``env_kwargs`` (the decision interval, the training starts, the reward variant), and
every ``eval_every`` env steps flies the current policy through the protocol from the
fixed starts ``EVAL_ALPHA0_DEG`` (theta0 = q0 = 0, the paper's 30 s, scored on J and the
three criteria, never on the training reward). It leaves, under ``<out>/<algo>-seed<k>/``:

    model.zip, vecnormalize.pkl   the agent (``f8stall.sb3.load_agent`` reads the folder)
    learning_curve.csv            env steps, wall time, success rates on the fixed starts
    agent.json                    the record: set-up, budget, wall time (written last)
"""

from __future__ import annotations

import csv
import inspect
import json
import math
import os
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from f8stall.compare.kernels import in_force, pin_cpu_kernels, start_ray
from f8stall.compare.tables import csv_text
from f8stall.compare.zoo import (
    ALGORITHMS,
    QUICK,
    algorithm_kwargs,
    callbacks,
    literal,
    load_hyperparams,
)

__all__ = [
    "CURVE_COLUMNS",
    "EVAL_ALPHA0_DEG",
    "KEEP",
    "agent_dir",
    "checkpoint_score",
    "longest_first",
    "read_curve",
    "run_all",
    "success_rates",
    "train_one",
    "trained_already",
    "trained_record",
]

# The learning curve's fixed starts: every 2 deg over the stall region's span.
EVAL_ALPHA0_DEG = tuple(float(a) for a in range(10, 40, 2))
CURVE_COLUMNS = (
    "env_steps",
    "train_wall_s",
    "success_strict",
    "success_practical",
    "success_no_departure",
    "mean_cost",
)
STALL_ALPHA_DEG = 23.5
# Which policy a run saves: the last, or the best on the learning curve's fixed starts.
KEEP = ("final", "best")


def agent_dir(out_dir: Path | str, algo: str, seed: int) -> Path:
    return Path(out_dir) / f"{algo}-seed{seed}"


def success_rates(flights: Sequence[dict[str, Any]]) -> dict[str, float]:
    """The fraction of ``flights`` (protocol results) that meet each criterion, as
    ``f8_plant::envelope::Criterion`` defines them, and their mean J."""
    n = len(flights)

    def frac(ok: Sequence[bool]) -> float:
        return sum(ok) / n

    return {
        "success_strict": frac([bool(f["recovered"]) for f in flights]),
        "success_practical": frac([_finite(f["recovery_time_s"]) for f in flights]),
        "success_no_departure": frac(
            [not f["diverged"] and f["final_alpha_deg"] < STALL_ALPHA_DEG for f in flights]
        ),
        "mean_cost": sum(float(f["cost"]) for f in flights) / n,
    }


def checkpoint_score(rates: dict[str, float]) -> tuple[float, ...]:
    """How ``keep="best"`` ranks the learning curve's evaluations: strict successes on
    the fixed starts first, then practical ones, then no departure, then the lower mean
    J. A later evaluation that ties an earlier one wins (more training)."""
    return (
        rates["success_strict"],
        rates["success_practical"],
        rates["success_no_departure"],
        -rates["mean_cost"],
    )


def _finite(v: Any) -> bool:
    return v is not None and math.isfinite(float(v))


def read_curve(path: Path | str) -> list[dict[str, float]]:
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def train_one(
    algo: str,
    seed: int,
    out_dir: str,
    hyperparams_dir: str,
    quick: bool = False,
    max_minutes: float | None = None,
    progress_bar: bool = True,
    env_id: str = "F8Stall-v0",
    overrides: dict[str, Any] | None = None,
    evaluations: int = 20,
    max_steps: int | None = None,
    keep: str = "final",
    report: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Train ``algo`` with ``seed`` (hyperparameters from ``hyperparams_dir``, then
    ``overrides``, then the quick budget); returns (and writes) the run's record.
    ``report(env_steps, budget)``, if given, is told how far the training is, about
    twice a second and at its end.

    ``max_minutes`` stops the training at that wall time, ``max_steps`` at that many
    env steps; either way the schedules still run over the YAML's ``n_timesteps``, so
    ``max_steps`` set to a capped run's ``env_steps`` trains that run again.

    ``keep="best"`` saves the policy (and observation statistics) of the learning
    curve's evaluation that ``checkpoint_score`` ranks first, as rl_zoo3's
    ``EvalCallback`` keeps ``best_model.zip``; the record's ``kept`` row says which.
    The training itself is the same either way."""
    if keep not in KEEP:
        raise ValueError(f"keep={keep!r}: must be one of {KEEP}")
    import copy
    import importlib

    # Before torch loads its kernels (a no-op in a worker that inherited them).
    pin_cpu_kernels()
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.vec_env import VecNormalize

    import f8stall
    from f8stall._atomic import write_text_atomically
    from f8stall.sb3 import Agent, F8StallSB3VecEnv, StopAtEnvSteps, save_agent

    # One thread per run: the runs themselves are the parallelism.
    torch.set_num_threads(1)
    hp = _hyperparams(algo, hyperparams_dir, env_id, overrides, quick)
    # The YAML's own callbacks (the zoo's `callback:` key), made before any work so that
    # a bad one fails first; they run beside the learning curve's.
    named = callbacks(hp)
    if max_steps is not None:
        # The step cap is the YAML's stop callback, given on the command line.
        named.append(StopAtEnvSteps(max_steps))
    folder = agent_dir(out_dir, algo, seed)
    folder.mkdir(parents=True, exist_ok=True)
    # The folder holds no whole agent until this run's is saved: an older agent.json
    # beside this run's learning curve would pass for one (``trained_record``).
    (folder / "agent.json").unlink(missing_ok=True)

    # The env: N native plants with the YAML's set-up, optionally normalised.
    env_kwargs = dict(hp["env_kwargs"])
    venv: Any = F8StallSB3VecEnv(num_envs=hp["n_envs"], env_id=env_id, **env_kwargs)
    normalize = literal(hp.get("normalize", False), "normalize")
    if normalize:
        options = normalize if isinstance(normalize, dict) else {}
        venv = VecNormalize(venv, gamma=hp.get("gamma", 0.99), **options)
    venv.seed(seed)
    action_repeat = int(env_kwargs.get("action_repeat", 1))

    module, name = ALGORITHMS[algo]
    cls = getattr(importlib.import_module(module), name)
    model = cls(hp["policy"], venv, seed=seed, device="cpu", verbose=0, **algorithm_kwargs(hp))
    # SB3's default logger makes an empty tempdir/SB3-<date> folder on every learn();
    # the run's record and learning curve are its log.
    model.set_logger(Logger(folder=None, output_formats=[]))
    record: dict[str, Any] = {
        "algo": algo,
        "seed": seed,
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "action_repeat": action_repeat,
        "quick": quick,
        "hyperparams": _recorded(hp),
        "evaluations": evaluations,
    }

    # The learning curve: the policy as it stands, flown through the protocol.
    def evaluate() -> dict[str, float]:
        normalizer = venv if isinstance(venv, VecNormalize) and venv.norm_obs else None
        agent = Agent(model, normalizer, record)
        flights = f8stall.run_protocols(agent, list(EVAL_ALPHA0_DEG), env_id=env_id)
        return success_rates(flights)

    budget = hp["n_timesteps"]
    every = max(1, budget // max(1, evaluations))

    def snapshot() -> tuple[dict[str, Any], Any]:
        """The policy's tensors and, when normalised, the observation and return
        statistics, copied."""
        state = {k: v.detach().clone() for k, v in model.policy.state_dict().items()}
        stats = copy.deepcopy((venv.obs_rms, venv.ret_rms)) if normalize else None
        return state, stats

    def restore(saved: tuple[dict[str, Any], Any]) -> None:
        state, stats = saved
        model.policy.load_state_dict(state)
        if stats is not None:
            venv.obs_rms, venv.ret_rms = stats

    class Progress(BaseCallback):
        """Evaluates every ``every`` env steps (its time kept out of the training
        time), keeps the best evaluation's policy for ``keep="best"`` and stops at the
        wall-clock cap."""

        def __init__(self) -> None:
            super().__init__()
            self.started = time.perf_counter()
            self.eval_s, self.next_eval, self.capped = 0.0, every, False
            self.reported = -math.inf
            self.rows: list[dict[str, float]] = []
            self.best: tuple[tuple[float, ...], dict[str, float], Any] | None = None

        def train_wall_s(self) -> float:
            return time.perf_counter() - self.started - self.eval_s

        def log(self) -> None:
            t0 = time.perf_counter()
            rates = evaluate()
            self.eval_s += time.perf_counter() - t0
            row = {"env_steps": float(self.num_timesteps), "train_wall_s": self.train_wall_s()}
            self.rows.append({**row, **rates})
            score = checkpoint_score(rates)
            if keep == "best" and (self.best is None or score >= self.best[0]):
                t0 = time.perf_counter()
                self.best = (score, self.rows[-1], snapshot())
                self.eval_s += time.perf_counter() - t0

        def _on_step(self) -> bool:
            if report is not None and time.perf_counter() - self.reported > 0.5:
                self.reported = time.perf_counter()
                report(self.num_timesteps, budget)
            if self.num_timesteps >= self.next_eval:
                self.next_eval += every
                self.log()
            cap = None if max_minutes is None else 60.0 * max_minutes
            if cap is not None and self.train_wall_s() > cap:
                self.capped = True
                return False
            return True

    progress = Progress()
    model.learn(total_timesteps=budget, callback=[progress, *named], progress_bar=progress_bar)
    if not progress.rows or progress.rows[-1]["env_steps"] < model.num_timesteps:
        progress.log()
    wall_s = progress.train_wall_s()
    if report is not None:
        report(int(model.num_timesteps), budget)
    kept = progress.rows[-1]
    if progress.best is not None:
        _, kept, saved = progress.best
        restore(saved)

    write_text_atomically(folder / "learning_curve.csv", csv_text(progress.rows, CURVE_COLUMNS))
    record.update(
        {
            "env_steps": int(model.num_timesteps),
            "budget_steps": budget,
            "train_wall_s": round(wall_s, 2),
            "eval_wall_s": round(progress.eval_s, 2),
            "capped_by_wall_clock": progress.capped,
            "max_minutes": max_minutes,
            "max_steps": max_steps,
            "final": progress.rows[-1],
            "keep": keep,
            "kept": kept,
            "learning_curve": "learning_curve.csv",
            "torch_threads": 1,
            "cpu_kernels": in_force(),
            "cpu_count": os.cpu_count(),
        }
    )
    save_agent(folder, model, venv, record)
    venv.close()
    return record


# What a run is trained with: train_one's arguments and their defaults (read once, from
# train_one itself, so that the resume check cannot disagree with it).
_TRAIN_ONE = inspect.signature(train_one)


def _plain(v: Any) -> bool:
    return isinstance(v, (int, float, str, bool, dict, list)) or v is None


def _hyperparams(
    algo: str,
    hyperparams_dir: str,
    env_id: str,
    overrides: dict[str, Any] | None,
    quick: bool,
) -> dict[str, Any]:
    """A run's hyperparameters: the YAML's, then ``overrides``, then the quick budget."""
    hp = load_hyperparams(algo, Path(hyperparams_dir), env_id)
    hp.update(overrides or {})
    if quick:
        hp.update(QUICK[algo])
    return hp


def _recorded(hp: dict[str, Any]) -> dict[str, Any]:
    """``hp`` as a record keeps it (the zoo's objects as their text)."""
    return {k: v if _plain(v) else str(v) for k, v in hp.items()}


def trained_record(algo: str, seed: int, **kwargs: Any) -> tuple[dict[str, Any] | None, str]:
    """The record of the agent that ``train_one(algo, seed, **kwargs)`` would leave, if
    a whole one is under its ``out_dir`` already (its ``agent.json``, written last, and
    its model), trained with the same set-up: the same hyperparameters (the YAML as it
    is now), env, seed, budget caps, evaluations and ``keep``. Else ``None`` and why
    not. (The code that trained it is not compared: resume only runs of this checkout.)"""
    run = _TRAIN_ONE.bind(algo, seed, **kwargs)
    run.apply_defaults()
    a = run.arguments
    folder = agent_dir(a["out_dir"], algo, seed)
    try:
        record = json.loads((folder / "agent.json").read_text())
    except FileNotFoundError:
        return None, "no whole agent there"
    except (OSError, ValueError) as e:
        return None, f"its agent.json is unreadable ({e})"
    if not isinstance(record, dict):
        return None, "its agent.json is not a record"
    hp = _hyperparams(algo, a["hyperparams_dir"], a["env_id"], a["overrides"], a["quick"])
    same = ("algo", "seed", "env_id", "quick", "evaluations", "max_minutes", "max_steps", "keep")
    # Compared as JSON keeps them (tuples as lists, keys as text).
    wanted = json.loads(json.dumps({**{k: a[k] for k in same}, "hyperparams": _recorded(hp)}))
    # Records from before "evaluations" was kept were made with the default.
    old = {"evaluations": _TRAIN_ONE.parameters["evaluations"].default}
    have = {k: record.get(k, old.get(k)) for k in wanted}
    differ = [k for k in wanted if have[k] != wanted[k]]
    if "hyperparams" in differ and isinstance(have["hyperparams"], dict):
        keys = sorted(set(have["hyperparams"]) | set(wanted["hyperparams"]))
        differ.remove("hyperparams")
        differ += [
            f"hyperparams.{k}"
            for k in keys
            if have["hyperparams"].get(k) != wanted["hyperparams"].get(k)
        ]
    if differ:
        return None, f"trained with another set-up ({', '.join(differ)} differ)"
    for name in (record.get("model"), record.get("vecnormalize")):
        if name is not None and not (folder / str(name)).is_file():
            return None, f"its {name} is missing"
    return record, "trained already"


def longest_first(jobs: Sequence[tuple[str, int]], recorded: Path | str) -> list[tuple[str, int]]:
    """``jobs`` with the longest first, by each run's ``train_wall_s`` in the agents
    under ``recorded`` (an earlier run's folder), so that a pool's workers finish
    together rather than one waiting on the last long run. A job with no record there
    counts as the longest; ties keep their order."""

    def wall_s(job: tuple[str, int]) -> float:
        try:
            record = json.loads((agent_dir(recorded, *job) / "agent.json").read_text())
            return float(record["train_wall_s"])
        except (OSError, ValueError, KeyError, TypeError):
            return math.inf

    return sorted(jobs, key=wall_s, reverse=True)


def run_all(
    jobs: Sequence[tuple[str, int]],
    ray_address: str | None = None,
    workers: int = 2,
    on_idle: Callable[[], None] | None = None,
    resume: bool = False,
    **kwargs: Any,
) -> list[dict[str, Any]]:
    """``train_one(algo, seed, **kwargs)`` for each job: on a local process pool of
    ``workers``, or on Ray (``"local"`` starts one with ``workers`` CPUs, anything else
    is a cluster's address; every node needs the package installed).

    ``on_idle`` is called once, as soon as a worker of the local pool has no job left
    to take (the last jobs running on the others), so that other work can use its
    core; on Ray, or with one worker, once the jobs are done. It must return at once
    (it runs on the pool's thread).

    ``resume``: a job whose agent is already under ``out_dir``, whole and trained with
    the same set-up (``trained_record``), is not trained again; its record is read
    back. The records are in the jobs' order either way."""
    done = trained_already(jobs, verbose=True, **kwargs) if resume else {}
    todo = [job for job in jobs if job not in done]
    trained = iter(_run_jobs(todo, ray_address, workers, on_idle, kwargs))
    return [done[job] if job in done else next(trained) for job in jobs]


def trained_already(
    jobs: Sequence[tuple[str, int]], verbose: bool = False, **kwargs: Any
) -> dict[tuple[str, int], dict[str, Any]]:
    """The jobs of ``run_all(jobs, resume=True, **kwargs)`` that it would not train
    again, with their records; ``verbose`` says which, and why the others' folders
    do not serve."""
    done: dict[tuple[str, int], dict[str, Any]] = {}
    for a, s in jobs:
        record, why = trained_record(a, s, **kwargs)
        if record is not None:
            done[(a, s)] = record
        elif verbose and why != "no whole agent there":
            print(f"{a}-seed{s}: {why}: training it again", flush=True)
    if verbose and done:
        names = ", ".join(f"{a}-seed{s}" for a, s in done)
        print(f"resuming: {len(done)} of {len(jobs)} runs trained already ({names})", flush=True)
    return done


def _run_jobs(
    jobs: Sequence[tuple[str, int]],
    ray_address: str | None,
    workers: int,
    on_idle: Callable[[], None] | None,
    kwargs: dict[str, Any],
) -> list[dict[str, Any]]:
    idle = _Once(on_idle)
    if not jobs:
        idle()
        return []
    print(f"{len(jobs)} runs: {', '.join(f'{a}-seed{s}' for a, s in jobs)}", flush=True)
    # The workers inherit the pinned kernels (f8stall.compare.kernels).
    pin_cpu_kernels()
    if ray_address is not None:
        import ray

        start_ray(ray_address, workers)
        try:
            remote = ray.remote(num_cpus=1)(_train_named)
            records = ray.get([remote.remote(a, s, **kwargs) for a, s in jobs])
        finally:
            ray.shutdown()
        idle()
        return records
    if workers == 1:
        records = [_train_named(a, s, **kwargs) for a, s in jobs]
        idle()
        return records
    if not kwargs.get("progress_bar", True):
        return _run_on_pool(_train_named, jobs, workers, idle, kwargs)
    # Runs side by side each drawing their own bar would overwrite each other's lines:
    # the workers report to this process, which draws one bar a run.
    with _Bars() as bars:
        return _run_on_pool(
            _train_named, jobs, workers, idle, {**kwargs, "progress_bar": False}, bars.queue
        )


# In a pool's worker: where its runs report their progress (``_Bars``), if anywhere.
_PROGRESS: Any = None


def _report_to(queue: Any) -> None:
    global _PROGRESS
    _PROGRESS = queue


def _train_named(algo: str, seed: int, **kwargs: Any) -> dict[str, Any]:
    """``train_one``, its start announced, or its progress reported to the pool's
    parent when that draws the bars."""
    name = f"{algo}-seed{seed}"
    queue = _PROGRESS
    if queue is None:
        print(f"{name}: training", flush=True)
        return train_one(algo, seed, **kwargs)
    # (No line of its own: it would cut through the bars, which name the run.)
    return train_one(algo, seed, report=lambda n, total: queue.put((name, n, total)), **kwargs)


class _Bars:
    """One progress bar per run of a pool, drawn by this process from what the
    workers put on ``queue``: ``(name, env_steps, budget)``."""

    def __init__(self) -> None:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.queue = get_context("spawn").Queue()
        self.progress = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
        )
        self.tasks: dict[str, Any] = {}
        self.drawer = threading.Thread(target=self._draw, daemon=True)

    def _draw(self) -> None:
        while (item := self.queue.get()) is not None:
            name, n, total = item
            if name not in self.tasks:
                self.tasks[name] = self.progress.add_task(name, total=total)
            self.progress.update(self.tasks[name], completed=min(n, total))

    def __enter__(self) -> _Bars:
        self.progress.start()
        self.drawer.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.queue.put(None)
        self.drawer.join()
        self.progress.stop()
        self.queue.close()


def _run_on_pool(
    fn: Callable[..., Any],
    jobs: Sequence[tuple[Any, ...]],
    workers: int,
    idle: Callable[[], None],
    kwargs: dict[str, Any],
    progress: Any = None,
) -> list[Any]:
    """``fn(*job, **kwargs)`` for each job on a pool of ``workers`` spawned processes,
    in order; ``idle()`` once a worker has no job left to take, and again at the end
    (``run_all`` passes a callback that acts only the first time). ``progress``: the
    queue the workers' runs report to (``_Bars``)."""
    # spawn: torch and a forked parent do not mix.
    with ProcessPoolExecutor(
        max_workers=workers,
        mp_context=get_context("spawn"),
        initializer=_report_to,
        initargs=(progress,),
    ) as pool:
        futures = [pool.submit(fn, *job, **kwargs) for job in jobs]
        unfinished = len(futures)
        lock = threading.Lock()

        def one_done(_: Any) -> None:
            nonlocal unfinished
            with lock:
                unfinished -= 1
                a_worker_idles = unfinished < workers
            if a_worker_idles:
                idle()

        if unfinished < workers:
            idle()
        for f in futures:
            f.add_done_callback(one_done)
        records = [f.result() for f in futures]
    idle()
    return records


class _Once:
    """A callback called at most once, from any thread."""

    def __init__(self, callback: Callable[[], None] | None) -> None:
        self.callback, self.lock = callback, threading.Lock()

    def __call__(self) -> None:
        with self.lock:
            callback, self.callback = self.callback, None
        if callback is not None:
            callback()
