#!/usr/bin/env python3
"""The whole comparison in one command: train everything, solve the optimum, report.

1. ``ac-train train`` (the adaptive critic, the cargo binary);
2. ``scripts/train_sb3.py``: PPO, SAC, TD3, TQC, CrossQ x 3 seeds at the set-up of
   ``scripts/hyperparams/`` (tuned by ``scripts/tune_sb3.py``), on a local pool or on
   Ray, the agents under ``<out>/agents/``; ``scripts/optimal_control.py`` (the
   optimal reference) on the first core the training leaves idle;
3. ``scripts/report.py``: the envelopes, tables and figures under ``--out``.

    python scripts/compare.py                      # full budgets (the committed results/)
    python scripts/compare.py --quick --out /tmp/q # the pipeline in a couple of minutes
    python scripts/compare.py --ray local          # the SB3 runs through a local Ray
    python scripts/compare.py --ray HOST:6379      # ... or through a Ray cluster
    python scripts/compare.py --resume             # after an interruption: the agents
                                                   # saved whole are kept, the rest trained

The adaptive critic's run goes under ``--runs``, everything else under ``--out``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import report
import train_sb3
from common import PAPER_ALPHA0_DEG, ROOT, write_json_atomically, write_text_atomically

from f8stall.compare.training import longest_first, trained_already

# --quick: the adaptive critic's configuration cut to two small cycles.
AC_QUICK_CONFIG = """\
[sampling]
trajectories = 8
[dhp]
cycles = 2
"""


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--quick", action="store_true", help="tiny budgets: the pipeline for CI")
    p.add_argument("--ray", metavar="ADDRESS", default=None, help="'local' or a cluster address")
    p.add_argument("--out", type=Path, default=ROOT / "results")
    p.add_argument("--runs", type=Path, default=None, help="training runs (default runs/[quick])")
    p.add_argument("--algos", nargs="+", default=list(train_sb3.DEFAULT_ALGOS))
    p.add_argument("--seeds", nargs="+", type=int, default=None, help="default: 0 1 2 (quick: 0)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument(
        "--max-minutes",
        type=float,
        default=None,
        help="wall-clock cap per SB3 run (none by default: the YAMLs' step budgets, so the "
        "same seed gives the same agent)",
    )
    p.add_argument(
        "--keep",
        choices=train_sb3.KEEP,
        default="best",
        help="each SB3 run's saved policy: its best evaluation (default, as in results/) or "
        "the last (scripts/train_sb3.py --keep)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="keep the SB3 agents under --out/agents that are whole and were trained with "
        "the same set-up, and train the rest (the adaptive critic, the optimum and the "
        "report are always made again)",
    )
    p.add_argument("--no-progress-bar", action="store_true")
    args = p.parse_args(argv)
    if args.runs is None:
        args.runs = ROOT / ("runs/quick" if args.quick else "runs")
    if args.seeds is None:
        args.seeds = [0] if args.quick else [0, 1, 2]
    # The training script checks the rest of its arguments itself.
    train_args = ["--algos", *args.algos, "--seeds", *map(str, args.seeds)]
    train_args += ["--workers", str(args.workers)]
    if args.max_minutes is not None:
        train_args += ["--max-minutes", str(args.max_minutes)]
    if args.ray is not None:
        train_args += ["--ray", args.ray]
    try:
        train_sb3.parse_args(train_args)
    except SystemExit as e:
        p.error(f"bad training arguments (exit {e.code}); see the message above")
    return args


class Background:
    """A command run beside the training: its wall time kept, and its failure told at
    once (so the user need not wait for the training to learn of it) and again, as
    the run's exit, by ``wait``."""

    def __init__(self, cmd: list[str]) -> None:
        self.cmd, self.wall_s, self.killed = cmd, 0.0, False
        started = time.perf_counter()
        self.proc = subprocess.Popen(cmd, cwd=ROOT)

        def watch() -> None:
            code = self.proc.wait()
            self.wall_s = time.perf_counter() - started
            if code != 0 and not self.killed:
                print(
                    f"\n*** {' '.join(cmd)} failed (exit {code}); the report will not run "
                    "(Ctrl-C stops the training)",
                    file=sys.stderr,
                    flush=True,
                )

        self.watcher = threading.Thread(target=watch, daemon=True)
        self.watcher.start()

    def kill(self) -> None:
        self.killed = True
        self.proc.kill()
        self.watcher.join()

    def wait(self) -> None:
        self.watcher.join()
        if self.proc.returncode != 0:
            raise SystemExit(f"{' '.join(self.cmd)} failed (exit {self.proc.returncode})")


def ac_env_steps(policy_path: Path) -> int:
    """Plant steps of the adaptive critic's training rollouts, from its policy file:
    (pre-training + cycles) x trajectories x rollout length. (The action targets' own
    one-step look-aheads are not counted.)"""
    policy = json.loads(policy_path.read_text())
    sampling = policy["config"]["sampling"]
    dt_s = policy["spec"]["dt_s"]
    per_cycle = sampling["trajectories"] * round(sampling["rollout_s"] / dt_s)
    return (1 + policy["training"]["cycles_done"]) * per_cycle


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    started = time.perf_counter()
    runs, out = args.runs, args.out
    (runs / "ac").mkdir(parents=True, exist_ok=True)

    # 1. The adaptive critic, alone (its training time is one of the results).
    subprocess.run(["cargo", "build", "--release", "-p", "ac-train"], cwd=ROOT, check=True)
    ac_cmd = [str(ROOT / "target" / "release" / "ac-train"), "train"]
    ac_cmd += ["--out", str(runs / "ac" / "policy.json"), "--seed", "0"]
    if args.quick:
        write_text_atomically(runs / "ac" / "quick.toml", AC_QUICK_CONFIG)
        ac_cmd += ["--config", str(runs / "ac" / "quick.toml")]
    if (runs / "ac" / "policy.json").exists():
        (runs / "ac" / "policy.json").unlink()  # a fresh run, not a resume
    print("$ " + " ".join(ac_cmd), flush=True)
    t0 = time.perf_counter()
    if subprocess.run(ac_cmd, cwd=ROOT).returncode != 0:
        raise SystemExit(f"{' '.join(ac_cmd)} failed")
    ac_wall_s = time.perf_counter() - t0
    write_json_atomically(
        runs / "ac" / "train.json",
        {"wall_s": round(ac_wall_s, 2), "env_steps": ac_env_steps(runs / "ac" / "policy.json")},
    )

    # 2. The stable-baselines3 agents; the optimal reference solves on the first core
    # that the training leaves idle (its last runs going on on the others), so that it
    # slows no run and no core waits for it.
    opt_cmd = [sys.executable, str(ROOT / "scripts" / "optimal_control.py")]
    opt_cmd += ["--out", str(out / "optimal.json")]
    if args.quick:
        # The table's alpha0s and the limit only (the cost curve keeps its optimum there).
        opt_cmd += ["--check-horizon-s", "0", "--no-unboxed-limit", "--alpha0-deg"]
        opt_cmd += [str(a) for a in PAPER_ALPHA0_DEG]
    optimal: list[Background] = []

    def start_optimal() -> None:
        if not optimal:
            print("$ " + " ".join(opt_cmd), flush=True)
            optimal.append(Background(opt_cmd))

    if args.quick:
        start_optimal()  # the quick training is shorter than the solve: both at once

    t0 = time.perf_counter()
    agents = out / "agents"
    # The runs that took longest in the committed run start first (TQC's three take
    # half the training), so the two workers end together.
    jobs = [(a, s) for a in args.algos for s in args.seeds]
    train_kwargs = dict(
        out_dir=str(agents),
        hyperparams_dir=str(train_sb3.HYPERPARAMS_DIR),
        quick=args.quick,
        max_minutes=args.max_minutes,
        keep=args.keep,
    )
    resumed = list(trained_already(jobs, **train_kwargs)) if args.resume else []
    try:
        train_sb3.run_all(
            jobs if args.quick else longest_first(jobs, ROOT / "results" / "agents"),
            ray_address=args.ray,
            workers=args.workers,
            on_idle=start_optimal,
            progress_bar=not args.no_progress_bar,
            resume=args.resume,
            **train_kwargs,
        )
    except BaseException:
        for o in optimal:
            o.kill()  # no solve left behind by a failed or interrupted training
        raise
    sb3_s = time.perf_counter() - t0
    start_optimal()  # (if the callback failed to)
    optimal[0].wait()  # raises SystemExit if the solve failed
    optimal_s = optimal[0].wall_s

    # 3. The report.
    t0 = time.perf_counter()
    report.main(
        [
            "--agents",
            str(agents),
            "--ac-policy",
            str(runs / "ac" / "policy.json"),
            "--ac-train-json",
            str(runs / "ac" / "train.json"),
            "--optimal",
            str(out / "optimal.json"),
            "--out",
            str(out),
            "--workers",
            str(args.workers),
        ]
    )
    report_s = time.perf_counter() - t0
    timing = {
        "command": " ".join(["scripts/compare.py", *(argv if argv is not None else sys.argv[1:])]),
        "quick": args.quick,
        "ray": args.ray,
        "wall_s": round(time.perf_counter() - started, 1),
        "ac_train_s": round(ac_wall_s, 1),
        "optimal_s": round(optimal_s, 1),
        "sb3_training_s": round(sb3_s, 1),
        # Kept from an earlier run (--resume), not trained in this one's time.
        "resumed_runs": [f"{a}-seed{s}" for a, s in resumed],
        "report_s": round(report_s, 1),
    }
    write_json_atomically(out / "timing.json", timing)
    print(json.dumps(timing, indent=1))


if __name__ == "__main__":
    try:
        main()
    except KeyboardInterrupt:
        print(
            "\ninterrupted: run the same command with --resume to keep the agents saved whole",
            file=sys.stderr,
        )
        sys.exit(130)
