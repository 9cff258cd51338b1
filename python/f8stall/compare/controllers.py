"""The controllers of the comparison, each with what the table needs about it.

Anything with an SB3-style ``predict`` flies: the classical laws, each stable-baselines3
agent found under a runs folder (behind its VecNormalize), the adaptive critic (through
``f8stall.load_policy``, or the ``ac-train`` binary where that is missing) and the
optimal control's open loop, played back step by step.
"""

from __future__ import annotations

import json
import math
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

import f8stall
from f8stall.compare import PAPER_ALPHA0_DEG

if TYPE_CHECKING:
    from f8stall.compare.optimum import Optimum

__all__ = [
    "AcTrainCli",
    "Controller",
    "OpenLoopPolicy",
    "adaptive_critic_controller",
    "classical_controllers",
    "optimal_controller",
    "sb3_controllers",
]

History = dict[str, np.ndarray]
CRITERIA = ("strict", "practical", "no_departure")
DISPLAY_NAMES = {"crossq": "CrossQ"}


@dataclass
class Controller:
    name: str
    kind: str  # "classical", "adaptive critic", "sb3", "optimal"
    policy: Any = None
    train_wall_s: float | None = None
    env_steps: int | None = None
    # The env steps at which the saved policy was taken (``--keep best``: its best
    # evaluation's; else the end of training, ``env_steps``).
    kept_env_steps: int | None = None
    envelope_deg: float | None = None
    # ppo, sac, td3, tqc, crossq, lqr, gj2, gj3, adaptive_critic, optimal
    algorithm: str = ""
    seed: int | None = None
    action_repeat: int = 1
    agent_path: Path | None = None
    # criterion ("strict", "practical", "no_departure") -> envelope, deg
    envelopes: dict[str, float] = field(default_factory=dict)
    # The optimal open loop exists per alpha0 only: alpha0 -> elevator sequence (rad).
    open_loop: dict[float, np.ndarray] = field(default_factory=dict)


class OpenLoopPolicy:
    """u*(t) of the optimal control, played back step by step (one episode at a time)."""

    def __init__(self, elevator_rad: np.ndarray, elevator_limit_deg: float) -> None:
        self.action = np.asarray(elevator_rad) / math.radians(elevator_limit_deg)
        self.k = 0

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        if episode_start is not None and np.any(episode_start):
            self.k = 0
        a = self.action[self.k] if self.k < len(self.action) else 0.0
        self.k += 1
        n = np.asarray(observation).reshape(-1, np.asarray(observation).shape[-1]).shape[0]
        # float64: the env takes it as is, so u* reaches the plant unrounded.
        return np.full((n, 1), a, dtype=np.float64), state


def classical_controllers() -> list[Controller]:
    names = {"linear": "linear (LQR)", "2nd order": "2nd order", "3rd order": "3rd order"}
    algorithms = {"linear": "lqr", "2nd order": "gj2", "3rd order": "gj3"}
    out = []
    for p in f8stall.classical_policies():
        name = names.get(p.name, p.name)
        algo = algorithms.get(p.name, p.name)
        out.append(Controller(name, "classical", p, 0.0, 0, algorithm=algo))
    return out


def _kept_env_steps(record: dict[str, Any], manifest: Path) -> int:
    """The env steps of the saved policy: its ``kept`` evaluation's, or (a run from
    before ``--keep``) the end of training."""
    kept = record.get("kept", record)
    steps = kept.get("env_steps") if isinstance(kept, dict) else None
    if isinstance(steps, bool) or not isinstance(steps, int | float) or not steps >= 0:
        raise ValueError(f"{manifest}: kept={kept!r}: no env_steps of the saved policy")
    return int(steps)


def sb3_controllers(agents_dir: Path) -> list[Controller]:
    """Every agent folder ``<agents_dir>/<algo>-seed<k>/`` with its ``agent.json``
    (``f8stall.sb3.load_agent``), in the order of ``ALGORITHMS`` and then by seed."""
    import torch

    from f8stall.sb3 import ALGORITHMS, load_agent

    # Small batches: torch's thread pool only costs here (and 2 cores are shared).
    torch.set_num_threads(1)
    order = list(ALGORITHMS)
    found = []
    for manifest in Path(agents_dir).glob("*/agent.json"):
        agent = load_agent(manifest.parent)
        found.append(
            Controller(
                f"{DISPLAY_NAMES.get(agent.algo, agent.algo.upper())} seed {agent.seed}",
                "sb3",
                agent,
                agent.record["train_wall_s"],
                agent.record["env_steps"],
                algorithm=agent.algo,
                seed=agent.seed,
                action_repeat=agent.action_repeat,
                agent_path=manifest.parent,
                kept_env_steps=_kept_env_steps(agent.record, manifest),
            )
        )
    found.sort(key=lambda c: (order.index(c.algorithm), c.seed))
    return found


class AcTrainCli:
    """The adaptive critic flown by the ``ac-train`` binary itself (``eval --json`` for the
    metrics and the envelope, ``simulate --csv`` for the time histories): the route when
    ``f8stall.load_policy`` is not there to fly it from Python."""

    def __init__(self, binary: Path, policy_path: Path) -> None:
        self.binary, self.policy_path = Path(binary), Path(policy_path)
        if not self.binary.is_file():
            raise SystemExit(
                f"{self.binary}: no ac-train binary (cargo build --release -p ac-train)"
            )

    def _run(self, *args: str) -> str:
        cmd = [str(self.binary), *args]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed: {done.stderr.strip()}")
        return done.stdout

    def _row(self, alpha0_deg: list[float]) -> dict[str, Any]:
        alphas = ",".join(repr(float(a)) for a in alpha0_deg)
        table = json.loads(
            self._run("eval", "--policy", str(self.policy_path), "--alpha0-deg", alphas, "--json")
        )
        classical = {"linear", "2nd order", "3rd order"}
        rows = [r for r in table["rows"] if r["controller"] not in classical]
        if len(rows) != 1:
            raise SystemExit(f"ac-train eval: expected one adaptive-critic row, got {rows}")
        return rows[0]

    def envelope(self) -> dict[str, Any]:
        return self._row([PAPER_ALPHA0_DEG[0]])["envelope"]

    def metrics(self, alpha0_deg: list[float]) -> list[dict[str, Any]]:
        return [dict(cell) for cell in self._row(alpha0_deg)["cells"]]

    def history(self, alpha0_deg: float, tmp_dir: Path) -> History:
        path = Path(tmp_dir) / f"ac_{alpha0_deg:g}.csv"
        self._run(
            "simulate",
            "--policy",
            str(self.policy_path),
            "--alpha0-deg",
            repr(float(alpha0_deg)),
            "--csv",
            str(path),
        )
        data = np.genfromtxt(path, delimiter=",", names=True)
        path.unlink()
        return {
            "t_s": data["t_s"],
            "alpha_deg": data["alpha_deg"],
            "theta_deg": data["theta_deg"],
            "q_deg_s": data["pitch_rate_deg_s"],
            "elevator_deg": data["elevator_deg"],
        }


def adaptive_critic_controller(
    policy_path: Path, train_json: Path | None, binary: Path
) -> Controller:
    if hasattr(f8stall, "load_policy"):
        policy: Any = f8stall.load_policy(str(policy_path))
    else:
        policy = AcTrainCli(binary, policy_path)
    wall_s = steps = None
    if train_json is not None and train_json.is_file():
        meta = json.loads(train_json.read_text())
        wall_s, steps = meta.get("wall_s"), meta.get("env_steps")
    return Controller(
        "adaptive critic", "adaptive critic", policy, wall_s, steps, algorithm="adaptive_critic"
    )


def optimal_controller(optimum: Optimum) -> Controller:
    """The optimal open loop: its envelope the optimum's feasibility limit, its elevator
    sequences the optimum's own dict (so the ones solved later fly too). Up to the limit
    it ends at trim exactly, so its envelope is the limit by every criterion."""
    limit = optimum.limit_deg
    return Controller(
        "optimal open loop",
        "optimal",
        train_wall_s=optimum.data.get("wall_s"),
        envelope_deg=limit,
        open_loop=optimum.elevator,
        algorithm="optimal",
        envelopes={} if limit is None else dict.fromkeys(CRITERIA, limit),
    )
