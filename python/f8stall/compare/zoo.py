"""The agents' set-up in rl-baselines3-zoo's YAML form (``scripts/hyperparams/<algo>.yml``).

The zoo's format keeps the env id as the top key and the algorithm's keyword arguments
beside a few keys of its own (``n_envs``, ``n_timesteps``, ``policy``, ``normalize``,
``env_kwargs``, ``noise_type``, ``noise_std``), with dicts written as Python source
(``"dict(net_arch=[64, 64])"``). ``python -m rl_zoo3.train --algo ALGO --env F8Stall-v0
--gym-packages f8stall -conf scripts/hyperparams/ALGO.yml`` reads the same files.

The discount follows from a horizon in seconds: ``gamma = exp(-k dt / horizon_s)`` for
a decision every ``k dt`` s (``gamma_for``), so it keeps its meaning when the decision
interval changes; each YAML's comment gives its horizon.
"""

from __future__ import annotations

import ast
import math
from pathlib import Path
from typing import Any

import yaml

from f8stall._algorithms import ALGORITHMS

__all__ = [
    "ALGORITHMS",
    "QUICK",
    "ZOO_KEYS",
    "algorithm_kwargs",
    "callbacks",
    "gamma_for",
    "horizon_for",
    "linear_schedule",
    "literal",
    "load_hyperparams",
]


# Keys of the zoo's format that are not keyword arguments of the algorithm.
ZOO_KEYS = (
    "n_envs",
    "n_timesteps",
    "policy",
    "normalize",
    "env_kwargs",
    "noise_type",
    "noise_std",
    "callback",
)
# --quick: the same pipeline on a budget a CI machine runs in seconds.
_OFF_POLICY_QUICK = {"n_envs": 2, "n_timesteps": 600, "learning_starts": 200, "batch_size": 64}
QUICK: dict[str, dict[str, Any]] = {
    "ppo": {"n_envs": 4, "n_timesteps": 2048, "n_steps": 256, "batch_size": 256, "n_epochs": 2},
    "sac": _OFF_POLICY_QUICK,
    "td3": _OFF_POLICY_QUICK,
    "tqc": _OFF_POLICY_QUICK,
    "crossq": _OFF_POLICY_QUICK,
}


def gamma_for(horizon_s: float, decision_s: float) -> float:
    """The discount whose horizon is ``horizon_s`` seconds at a decision every
    ``decision_s`` seconds: ``exp(-decision_s / horizon_s)``."""
    if not (horizon_s > 0 and decision_s > 0 and math.isfinite(horizon_s / decision_s)):
        raise ValueError(f"horizon_s={horizon_s!r}, decision_s={decision_s!r}: must be > 0")
    return math.exp(-decision_s / horizon_s)


def horizon_for(gamma: float, decision_s: float) -> float:
    """The horizon in seconds of ``gamma`` at a decision every ``decision_s`` s."""
    if not 0.0 < gamma < 1.0:
        raise ValueError(f"gamma={gamma!r}: must be in (0, 1)")
    return -decision_s / math.log(gamma)


def load_hyperparams(algo: str, directory: Path, env_id: str = "F8Stall-v0") -> dict[str, Any]:
    """``<directory>/<algo>.yml``'s entry for ``env_id``, checked."""
    path = Path(directory) / f"{algo}.yml"
    if algo not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algo!r}: known are {sorted(ALGORITHMS)}")
    if not path.is_file():
        raise ValueError(f"no hyperparameters for {algo!r}: {path} does not exist")
    try:
        table = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ValueError(f"{path}: not YAML: {e}") from None
    if not isinstance(table, dict) or env_id not in table:
        raise ValueError(f"{path}: no top-level key {env_id!r} (the zoo's form: env id first)")
    hp = dict(table[env_id])
    for key in ("n_timesteps", "policy"):
        if key not in hp:
            raise ValueError(f"{path}: {env_id}.{key} is missing")
    n = hp["n_timesteps"]
    if isinstance(n, bool) or not isinstance(n, (int, float)) or not n > 0:
        raise ValueError(f"{path}: n_timesteps={n!r} must be a positive number")
    hp["n_timesteps"] = int(n)
    hp.setdefault("n_envs", 1)
    if isinstance(hp["n_envs"], bool) or not isinstance(hp["n_envs"], int) or hp["n_envs"] < 1:
        raise ValueError(f"{path}: n_envs={hp['n_envs']!r} must be a positive integer")
    env_kwargs = hp.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise ValueError(f"{path}: env_kwargs={env_kwargs!r} must be a mapping")
    hp["env_kwargs"] = env_kwargs
    try:
        _callback_entries(hp.get("callback"))
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None
    return hp


def _callback_entries(value: Any) -> list[tuple[str, dict[str, Any]]]:
    """The zoo's ``callback:`` forms (a class path, ``{path: {kwargs}}``, or a list of
    those) as ``(class path, kwargs)`` pairs."""
    if value is None:
        return []
    entries = []
    for item in value if isinstance(value, list) else [value]:
        if isinstance(item, str):
            name, kwargs = item, {}
        elif isinstance(item, dict) and len(item) == 1:
            name, kwargs = next(iter(item.items()))
            kwargs = {} if kwargs is None else kwargs
        else:
            raise ValueError(f"callback={item!r}: a class path or {{class path: {{kwargs}}}}")
        if not isinstance(name, str) or "." not in name or not isinstance(kwargs, dict):
            raise ValueError(f"callback={item!r}: a class path or {{class path: {{kwargs}}}}")
        entries.append((name, kwargs))
    return entries


def callbacks(hp: dict[str, Any]) -> list[Any]:
    """The callbacks an entry's ``callback:`` key names, made as the zoo makes them
    (``module.Class(**kwargs)``), for ``learn``."""
    import importlib

    from stable_baselines3.common.callbacks import BaseCallback

    made = []
    for name, kwargs in _callback_entries(hp.get("callback")):
        module, _, cls_name = name.rpartition(".")
        try:
            cls = getattr(importlib.import_module(module), cls_name)
        except (ImportError, AttributeError):
            raise ValueError(f"callback {name!r}: no such class") from None
        if not (isinstance(cls, type) and issubclass(cls, BaseCallback)):
            raise ValueError(f"callback {name!r}: not a stable-baselines3 BaseCallback")
        try:
            made.append(cls(**kwargs))
        except TypeError as e:
            raise ValueError(f"callback {name!r} with {kwargs!r}: {e}") from None
    return made


def literal(text: Any, what: str) -> Any:
    """A value of the zoo's YAML: Python source strings ("dict(net_arch=[64, 64])",
    "{'norm_obs': True}") become their values, anything else is returned as is."""
    if not isinstance(text, str):
        return text
    try:
        tree = ast.parse(text, mode="eval").body
    except SyntaxError:
        raise ValueError(f"{what}={text!r}: not a Python expression") from None
    if isinstance(tree, ast.Call) and isinstance(tree.func, ast.Name) and tree.func.id == "dict":
        if tree.args:
            raise ValueError(f"{what}={text!r}: dict(...) takes keyword arguments only")
        return {kw.arg: literal(ast.unparse(kw.value), what) for kw in tree.keywords}
    try:
        return ast.literal_eval(tree)
    except ValueError:
        # A bare name the zoo allows (an activation function, "nn.ReLU") stays a string.
        return text


def algorithm_kwargs(hp: dict[str, Any]) -> dict[str, Any]:
    """The algorithm's keyword arguments of a hyperparameter entry: everything but the
    zoo's own keys, with the policy's dict parsed and the action noise built."""
    kwargs = {k: v for k, v in hp.items() if k not in ZOO_KEYS}
    for key in ("learning_rate", "clip_range"):
        if isinstance(kwargs.get(key), str):
            kwargs[key] = linear_schedule(kwargs[key], key)
    if "policy_kwargs" in kwargs:
        pk = literal(kwargs["policy_kwargs"], "policy_kwargs")
        if not isinstance(pk, dict):
            raise ValueError(f"policy_kwargs={kwargs['policy_kwargs']!r}: must be a dict")
        kwargs["policy_kwargs"] = _activation(pk)
    noise = hp.get("noise_type")
    if noise is not None:
        if noise != "normal":
            raise ValueError(f"noise_type={noise!r}: only 'normal' is known")
        import numpy as np
        from stable_baselines3.common.noise import NormalActionNoise

        std = float(hp.get("noise_std", 0.1))
        kwargs["action_noise"] = NormalActionNoise(np.zeros(1), std * np.ones(1))
    return kwargs


class LinearSchedule:
    """The zoo's ``lin_<value>``: ``value`` at the start, falling linearly to 0 (SB3 calls
    it with the remaining progress, 1 to 0). A class, not a lambda: models pickle it."""

    def __init__(self, start: float) -> None:
        self.start = start

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.start

    def __repr__(self) -> str:
        return f"lin_{self.start:g}"


def linear_schedule(text: str, what: str) -> LinearSchedule:
    value = text.removeprefix("lin_")
    try:
        start = float(value)
    except ValueError:
        start = math.nan
    if not text.startswith("lin_") or not (math.isfinite(start) and start > 0):
        raise ValueError(f"{what}={text!r}: a number or 'lin_<positive number>'")
    return LinearSchedule(start)


def _activation(policy_kwargs: dict[str, Any]) -> dict[str, Any]:
    """``activation_fn="nn.Tanh"`` (the zoo's spelling) as the torch class."""
    name = policy_kwargs.get("activation_fn")
    if isinstance(name, str):
        from torch import nn

        short = name.removeprefix("nn.")
        if not hasattr(nn, short):
            raise ValueError(f"policy_kwargs.activation_fn={name!r}: not a torch.nn module")
        policy_kwargs = {**policy_kwargs, "activation_fn": getattr(nn, short)}
    return policy_kwargs
