"""Keyword arguments of ``gymnasium.make`` -> an ``f8_plant`` env spec.

Python only maps the friendly names (``dt``, ``actuator="lag"``, ``tau_s``) onto the
spec's fields; the values are checked in Rust, by the same code that checks
``envs/*.toml``.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from f8stall._native import Spec, SpecError, builtin_spec_ids

#: Keyword arguments accepted by the env constructors besides ``env_id`` and
#: ``render_mode``. ``dt`` is the control interval in seconds (``dt_s`` in the spec).
SPEC_KWARGS = (
    "dt",
    "action_repeat",
    "model",
    "substeps",
    "horizon_s",
    "elevator_limit_deg",
    "divergence_penalty",
    "actuator",
    "tau_s",
    "rate_limit_deg_s",
    "initial_state",
    "divergence",
    "recovery",
    "reward",
    "uncertainty",
    "turbulence",
    "sensor",
    "fault",
)

_TABLES = ("initial_state", "divergence", "recovery", "reward")

#: The robustness tables (docs/robustness.md): a dict sets (some of) a table's
#: fields, ``None`` turns the table off; ``fault`` is replaced whole, since its keys
#: depend on its kind.
ROBUST_TABLES = ("uncertainty", "turbulence", "sensor", "fault")


def make_spec(env_id: str, kwargs: dict[str, Any]) -> Spec:
    """The built-in spec ``env_id`` with ``kwargs`` (see ``SPEC_KWARGS``) applied.
    Unknown keywords raise ``TypeError``; bad values ``SpecError`` (a ``ValueError``)
    naming them."""
    if env_id not in builtin_spec_ids():
        raise SpecError(f"unknown env_id {env_id!r}: built-in ids are {builtin_spec_ids()}")
    unknown = sorted(set(kwargs) - set(SPEC_KWARGS))
    if unknown:
        raise TypeError(
            f"unknown keyword argument(s) {unknown} for {env_id}: valid ones are "
            f"{['env_id', 'render_mode', 'max_episode_steps', *SPEC_KWARGS]}"
        )
    kwargs = {key: _plain(key, value) for key, value in kwargs.items()}
    spec = Spec.builtin(env_id)
    if not kwargs:
        return spec
    base = json.loads(spec.to_json())
    patch: dict[str, Any] = {}
    for key in (
        "model",
        "substeps",
        "action_repeat",
        "horizon_s",
        "elevator_limit_deg",
        "divergence_penalty",
    ):
        if key in kwargs:
            patch[key] = kwargs[key]
    if "dt" in kwargs:
        patch["dt_s"] = kwargs["dt"]
    for table in _TABLES:
        if table in kwargs:
            value = kwargs[table]
            if not isinstance(value, dict):
                raise SpecError(f"{table}={value!r}: must be a dict of its fields")
            # A partial table keeps the spec's other fields.
            patch[table] = {**base[table], **value}
    for table in ROBUST_TABLES:
        if table in kwargs:
            value = kwargs[table]
            if value is None:
                patch[table] = None
                continue
            if not isinstance(value, dict):
                raise SpecError(f"{table}={value!r}: must be a dict of its fields or None")
            given = base.get(table) if table != "fault" else None
            patch[table] = {**(given or {}), **value}
    actuator = _actuator(base["actuator"], kwargs)
    if actuator is not None:
        patch["actuator"] = actuator
    try:
        text = json.dumps(patch, allow_nan=False)
    except (TypeError, ValueError) as e:  # a value json cannot carry
        raise SpecError(f"{env_id} with {_short(kwargs)}: {e}") from None
    try:
        return spec.with_overrides(text)
    except ValueError as e:
        raise SpecError(f"{env_id} with {_short(kwargs)}: {e}") from None


def _short(value: Any) -> str:
    """``repr(value)``, cut to about 80 characters."""
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _plain(key: str, value: Any) -> Any:
    """``value`` with numpy scalars as Python numbers (``np.float32(0.01)`` is a valid
    ``dt``), checked for what JSON cannot carry: non-finite floats and oversized
    integers are ``SpecError``s naming the keyword."""
    if isinstance(value, dict):
        return {k: _plain(f"{key}.{k}", v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(f"{key}[{i}]", v) for i, v in enumerate(value)]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        raise SpecError(f"{key}={value!r}: must be a finite number")
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 2**53:
        raise SpecError(f"{key}={_short(value)}: out of range")
    return value


def _actuator(base: dict[str, Any], kwargs: dict[str, Any]) -> dict[str, Any] | None:
    lag_keys = {k: kwargs[k] for k in ("tau_s", "rate_limit_deg_s") if k in kwargs}
    kind = kwargs.get("actuator")
    if isinstance(kind, dict):
        if lag_keys:
            raise SpecError(
                f"actuator={kind!r} together with {sorted(lag_keys)}: give the lag's "
                "fields in one place"
            )
        return kind
    if kind is None and not lag_keys:
        return None
    if kind is None:
        kind = base["kind"]
    if kind == "ideal":
        if lag_keys:
            raise SpecError(f"{sorted(lag_keys)} need actuator='lag' (the actuator is ideal)")
        return {"kind": "ideal"}
    if kind == "lag":
        fields = {k: v for k, v in base.items() if k != "kind"} if base["kind"] == "lag" else {}
        fields.update(lag_keys)
        if "tau_s" not in fields:
            raise SpecError("actuator='lag' needs tau_s (the lag's time constant, s)")
        return {"kind": "lag", **fields}
    raise SpecError(f"actuator={kind!r}: expected 'ideal', 'lag' or a dict with 'kind'")
