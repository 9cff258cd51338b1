"""``F8StallSB3VecEnv``: the native vector env as a stable-baselines3 ``VecEnv``.

stable-baselines3 keeps its own vector-env API (``step`` returns ``obs, rewards, dones,
infos`` with a list of dicts, and an episode that ends is reset in the same step).
This adapter runs ``F8StallVectorEnv`` in ``AutoresetMode.SAME_STEP`` and translates:
when sub-env ``i`` ends, ``obs[i]`` is already the next episode's first observation,
``infos[i]["terminal_observation"]`` the last one of the episode that ended and
``infos[i]["TimeLimit.truncated"]`` is ``truncated and not terminated`` (on every step,
as ``DummyVecEnv`` reports it, and what SB3's off-policy buffers and PPO's
bootstrapping read). The protocol metrics of the episode (``recovered``, ``cost``, ...)
and SB3's ``episode`` (``r`` the return, ``l`` the steps, ``t`` the wall time since
the adapter was made, as ``Monitor`` gives it) come with them, so SB3 logs
``ep_rew_mean`` without a ``VecMonitor``.

```python
from stable_baselines3 import PPO
from f8stall.sb3 import F8StallSB3VecEnv

venv = F8StallSB3VecEnv(num_envs=16, env_id="F8Stall-v0", max_episode_steps=1000)
venv.seed(0)
model = PPO("MlpPolicy", venv).learn(100_000)
```

Needs ``stable-baselines3`` (``pip install f8stall[baselines]``); the rest of the
package does not import this module.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from f8stall._algorithms import ALGORITHMS
from f8stall.vector import F8StallVectorEnv

#: Keys of the vector env's batched info that are per step, the rest are per episode.
_STEP_KEYS = ("elevator_deg", "altitude_m")


class F8StallSB3VecEnv(VecEnv):
    """``num_envs`` native F-8 plants behind stable-baselines3's ``VecEnv`` API.

    Keyword arguments are those of ``F8StallVectorEnv`` (``env_id``,
    ``max_episode_steps`` and the spec overrides of ``gymnasium.make``); the
    autoreset mode is always SAME_STEP, the one SB3 expects. Seeds and reset options
    go through ``seed()`` and ``set_options()`` as for any SB3 ``VecEnv``.
    """

    def __init__(self, num_envs: int = 1, env_id: str = "F8Stall-v0", **kwargs: Any):
        if "autoreset_mode" in kwargs:
            raise ValueError(
                f"autoreset_mode={kwargs['autoreset_mode']!r}: F8StallSB3VecEnv always uses "
                "SAME_STEP (stable-baselines3 resets an ended episode in the same step)"
            )
        self.vector_env = F8StallVectorEnv(
            num_envs=num_envs, env_id=env_id, autoreset_mode=AutoresetMode.SAME_STEP, **kwargs
        )
        self.env_id = env_id
        self._actions: np.ndarray | None = None
        self._t_start = time.time()
        super().__init__(
            self.vector_env.num_envs,
            self.vector_env.single_observation_space,
            self.vector_env.single_action_space,
        )

    # -- reset / step --------------------------------------------------------------
    def reset(self) -> VecEnvObs:
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        if all(not o for o in self._options):
            obs, _ = self.vector_env.reset(seed=seeds)
        else:
            # Options differ per sub-env: reset them one at a time through the mask.
            if seeds is not None:
                self.vector_env.reset(seed=seeds)
            for i, options in enumerate(self._options):
                mask = np.zeros(self.num_envs, dtype=np.bool_)
                mask[i] = True
                obs, _ = self.vector_env.reset(options={**options, "reset_mask": mask})
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions, dtype=np.float32)
        if actions.shape == (self.num_envs,):
            actions = actions[:, None]
        if actions.shape != (self.num_envs, 1):
            raise ValueError(
                f"actions of shape {actions.shape}: expected ({self.num_envs}, 1) or "
                f"({self.num_envs},)"
            )
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async(): call step() instead")
        actions, self._actions = self._actions, None
        obs, rewards, terminated, truncated, info = self.vector_env.step(actions)
        dones = terminated | truncated
        time_limit = truncated & ~terminated
        infos: list[dict[str, Any]] = [
            {"TimeLimit.truncated": bool(time_limit[i])} for i in range(self.num_envs)
        ]
        for key in _STEP_KEYS:
            if key in info:
                for i in np.flatnonzero(info["_" + key]):
                    infos[i][key] = float(info[key][i])
        if dones.any():
            final_info = info["final_info"]
            for i in np.flatnonzero(dones):
                episode = infos[i]
                for key, value in final_info.items():
                    if not key.startswith("_") and final_info["_" + key][i]:
                        episode[key] = _scalar(value[i])
                episode["terminal_observation"] = info["final_obs"][i]
                episode["episode"] = {
                    "r": float(info["_episode_return"][i]),
                    "l": int(info["_episode_steps"][i]),
                    "t": round(time.time() - self._t_start, 6),
                }
                self.reset_infos[i] = {}
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.vector_env.close()

    # -- attributes: the sub-envs are Rust plants, so the vector env answers for all --
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self.vector_env, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if sorted(self._get_indices(indices)) != list(range(self.num_envs)):
            raise NotImplementedError(
                f"set_attr({attr_name!r}) on a subset of sub-envs: the native sub-envs "
                "share one Python object; set it on all of them"
            )
        setattr(self.vector_env, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """``method_name`` of each sub-env in ``indices``, as ``DummyVecEnv`` calls it:
        the native sub-envs answer ``episode_metrics`` (the protocol metrics so far)
        and ``render`` (None: they do not render); for anything else use the vector env
        behind it, ``F8StallSB3VecEnv.vector_env``."""
        known = {
            "episode_metrics": lambda i: self.vector_env.episode_metrics(i),
            "render": lambda i: None,
        }
        if method_name not in known:
            raise AttributeError(
                f"env_method({method_name!r}): the native sub-envs have "
                f"{sorted(known)}; use F8StallSB3VecEnv.vector_env for the rest"
            )
        return [
            known[method_name](i, *method_args, **method_kwargs) for i in self._get_indices(indices)
        ]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    @property
    def states(self) -> np.ndarray:
        """The plant states ``(N, 4)`` float64 ``[alpha, theta, q, elevator]``."""
        return self.vector_env.states

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]


def _scalar(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    return value


# ---------------------------------------------------------------------------------------
# Training callbacks that a YAML can name (the zoo's ``callback:`` key)
# ---------------------------------------------------------------------------------------
class StopAtEnvSteps(BaseCallback):
    """Stops training once ``max_steps`` env steps are done, while the schedules
    (``lin_<value>``) still run over the ``total_timesteps`` given to ``learn``.

    A tuning trial stopped by its time cap is trained again exactly with it: the YAML
    keeps the trial's ``n_timesteps`` and names this callback with the trial's steps,

    ```yaml
    callback:
      - f8stall.sb3.StopAtEnvSteps: {max_steps: 70436}
    ```

    which ``scripts/train_sb3.py`` and ``python -m rl_zoo3.train`` both read."""

    def __init__(self, max_steps: int, verbose: int = 0) -> None:
        if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
            raise ValueError(f"StopAtEnvSteps: max_steps={max_steps!r} must be an integer >= 1")
        super().__init__(verbose)
        self.max_steps = max_steps

    def _on_step(self) -> bool:
        return self.num_timesteps < self.max_steps


# ---------------------------------------------------------------------------------------
# Trained agents on disk: results/agents/<algo>-seed<k>/
# ---------------------------------------------------------------------------------------
AGENT_FORMAT = "f8stall-sb3-agent/1"
AGENT_FILE = "agent.json"


class _StatsOnly:
    """What ``VecNormalize.load`` needs of a venv to attach its statistics to."""

    num_envs = 1

    def __init__(self, observation_space: Any, action_space: Any) -> None:
        self.observation_space, self.action_space = observation_space, action_space
        self.render_mode = None

    def get_attr(self, name: str, indices: Any = None) -> list[None]:
        return [None]


class Agent:
    """A trained SB3 agent that flies the env's raw observations.

    ``predict(obs, deterministic=True)`` normalises the observation with the training
    run's ``VecNormalize`` statistics (when it had them) and asks the model, so
    ``f8stall.run_protocol``, ``f8stall.envelope`` and a plain env loop fly it as they
    fly any policy. ``action_repeat`` is the decision interval it was trained at (the
    protocol functions fly it there); ``record`` is its ``agent.json``."""

    def __init__(self, model: Any, normalizer: Any, record: dict[str, Any]) -> None:
        self.model, self.normalizer, self.record = model, normalizer, record
        self.algo: str = record["algo"]
        self.seed: int = record["seed"]
        self.env_id: str = record["env_id"]
        self.action_repeat: int = int(record.get("action_repeat", 1))

    def normalize(self, observation: np.ndarray) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float32)
        if self.normalizer is None:
            return obs
        return self.normalizer.normalize_obs(obs).astype(np.float32)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3's ``BasePolicy.predict`` on the normalised observation, the same
        arithmetic and so the same actions, but without its per-call switch to
        evaluation mode: that walks every module of the policy and took a quarter of
        an envelope search's time. The switch is made here whenever the policy is not
        in evaluation mode (after loading, or after ``model.learn`` or
        ``policy.train()`` turned it back); a submodule put in training mode by hand
        (``policy.actor.train()``) needs ``policy.set_training_mode(False)`` again."""
        policy = self.model.policy
        if policy.training:
            policy.set_training_mode(False)
        obs_tensor, vectorized = policy.obs_to_tensor(self.normalize(observation))
        with th.no_grad():
            actions = policy._predict(obs_tensor, deterministic=deterministic)
        actions = actions.cpu().numpy().reshape((-1, *policy.action_space.shape))
        if isinstance(policy.action_space, gym.spaces.Box):
            if policy.squash_output:
                actions = policy.unscale_action(actions)
            else:
                low, high = policy.action_space.low, policy.action_space.high
                actions = np.clip(actions, low, high)
        if not vectorized:
            actions = actions.squeeze(axis=0)
        return actions, state

    def __repr__(self) -> str:
        return (
            f"Agent({self.algo}, seed {self.seed}, {self.env_id}, "
            f"action_repeat={self.action_repeat})"
        )


def save_agent(path: Any, model: Any, venv: Any, record: dict[str, Any]) -> Path:
    """Write ``model`` (and the statistics of ``venv`` when it is a ``VecNormalize``)
    under the folder ``path``, each file whole or not at all; ``agent.json`` last, so a
    folder without it is an agent that was never completely written."""
    from stable_baselines3.common.vec_env import VecNormalize

    from f8stall._atomic import write_atomically, write_json_atomically

    folder = Path(path)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / AGENT_FILE).unlink(missing_ok=True)

    def save_model(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            model.save(f)

    write_atomically(folder / "model.zip", save_model)
    normalizer = None
    if isinstance(venv, VecNormalize) and venv.norm_obs:
        write_atomically(folder / "vecnormalize.pkl", lambda tmp: venv.save(str(tmp)))
        normalizer = "vecnormalize.pkl"
    write_json_atomically(
        folder / AGENT_FILE,
        {"format": AGENT_FORMAT, **record, "model": "model.zip", "vecnormalize": normalizer},
    )
    return folder


def load_agent(path: Any) -> Agent:
    """The agent saved under the folder ``path`` (or its ``agent.json``): its model
    and observation statistics, as an ``Agent`` that takes raw observations."""
    import importlib

    from stable_baselines3.common.vec_env import VecNormalize

    folder = Path(path)
    if folder.name == AGENT_FILE:
        folder = folder.parent
    manifest = folder / AGENT_FILE
    if not manifest.is_file():
        raise FileNotFoundError(
            f"{folder}: no {AGENT_FILE} (not an agent folder, or one never completely written)"
        )
    try:
        record = json.loads(manifest.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{manifest}: not JSON: {e}") from None
    if not isinstance(record, dict) or record.get("format") != AGENT_FORMAT:
        found = _get(record, "format")
        raise ValueError(f"{manifest}: format {found!r}, expected {AGENT_FORMAT!r}")
    for key in ("algo", "seed", "env_id", "model"):
        if key not in record:
            raise ValueError(f"{manifest}: {key!r} is missing")
    algo = record["algo"]
    if algo not in ALGORITHMS:
        raise ValueError(f"{manifest}: algo={algo!r}: known are {sorted(ALGORITHMS)}")
    module, name = ALGORITHMS[algo]
    cls = getattr(importlib.import_module(module), name)
    model = cls.load(folder / record["model"], device="cpu")
    normalizer = None
    if record.get("vecnormalize"):
        stats_only: Any = _StatsOnly(model.observation_space, model.action_space)
        normalizer = VecNormalize.load(str(folder / record["vecnormalize"]), stats_only)
        normalizer.training = False
    return Agent(model, normalizer, record)


def _get(record: Any, key: str) -> Any:
    return record.get(key) if isinstance(record, dict) else None


__all__ = [
    "ALGORITHMS",
    "Agent",
    "F8StallSB3VecEnv",
    "StopAtEnvSteps",
    "load_agent",
    "save_agent",
]
