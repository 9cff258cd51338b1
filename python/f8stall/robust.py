"""Robust scores: the recovery envelope over many drawn plants and the recovery
probability against alpha0 (docs/robustness.md).

Plant ``k`` of ``robust_envelope(..., seed=s)`` is the plant a single env draws at
``reset(seed=s + k)``: its coefficients, fault, gusts and sensor noise, the same for
every alpha0 flown on it. Native policies fly in Rust, any other policy with an
SB3-style ``predict`` through the same batched flights of the vector core.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from gymnasium.utils import seeding

from f8stall import _native
from f8stall._initial import draw_episode
from f8stall._spec import make_spec
from f8stall.protocol import _flown, check_search_options, decision_kwargs

#: Under sensor noise and turbulence no flight stays within the strict 0.1 deg of
#: trim, so the robust scores take the 1 deg band or the stall angle.
RobustCriterion = Literal["practical", "no_departure"]


def plant_seeds(spec: _native.Spec, plants: int, seed: int) -> list[int]:
    """The episode seeds of plants ``0..plants``: plant ``k``'s is the one a single
    env of ``spec`` draws at ``reset(seed=seed + k)`` (0 for a spec without
    robustness tables, whose plant is the nominal one)."""
    seeds = []
    for k in range(plants):
        rng, _ = seeding.np_random(seed + k)
        _, episode_seed = draw_episode(spec, rng)
        seeds.append(0 if episode_seed is None else episode_seed)
    return seeds


def robust_envelope(
    policy: Any,
    env_id: str = "F8StallRobust-v0",
    plants: int = 100,
    seed: int = 0,
    *,
    criterion: RobustCriterion = "practical",
    max_alpha0_deg: float = 45.0,
    scan_step_deg: float = 0.25,
    resolution_deg: float = 0.01,
    **env_kwargs: Any,
) -> dict[str, Any]:
    """The recovery envelope (``f8stall.envelope``'s search, theta0 = q0 = 0) on each
    of ``plants`` drawn plants: ``{"criterion", "median_deg", "p5_deg",
    "envelopes_deg": [per plant], "plants": [{"seed", "alpha0_deg",
    "first_failure_deg", "islands_deg"}], "alpha0_deg": grid,
    "recovery_probability": fraction of plants meeting the criterion at each grid
    point}``. ``criterion``: ``"practical"`` (inside the 1 deg band at the end, never
    diverged) or ``"no_departure"`` (alpha below the stall at the end); the strict
    0.1 deg test is refused, since noise and gusts alone break it. The scan runs at
    ``scan_step_deg`` (0.25 deg) and bisects to ``resolution_deg``."""
    if criterion not in ("practical", "no_departure"):
        raise ValueError(
            f"criterion={criterion!r}: the robust envelope scores 'practical' or "
            "'no_departure' (the strict 0.1 deg test is broken by noise and gusts alone)"
        )
    if isinstance(plants, bool) or not isinstance(plants, (int, np.integer)) or plants < 1:
        raise ValueError(f"plants={plants!r}: must be a positive integer")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed={seed!r}: must be a non-negative integer")
    check_search_options(max_alpha0_deg, scan_step_deg, resolution_deg)
    spec = make_spec(env_id, decision_kwargs(policy, env_kwargs))
    seeds = plant_seeds(spec, int(plants), int(seed))
    result = _native.robust_envelope(
        spec,
        _flown(policy),
        seeds,
        float(max_alpha0_deg),
        float(scan_step_deg),
        float(resolution_deg),
        criterion,
    )
    result["envelopes_deg"] = [p["alpha0_deg"] for p in result["plants"]]
    result["env_id"] = env_id
    result["seed"] = int(seed)
    return result


def recovery_probability(
    policy: Any,
    env_id: str = "F8StallRobust-v0",
    plants: int = 100,
    seed: int = 0,
    **kwargs: Any,
) -> dict[str, np.ndarray]:
    """The fraction of ``plants`` drawn plants on which ``policy`` meets the criterion
    from each alpha0 of the scan: ``{"alpha0_deg", "probability"}`` (the keyword
    arguments as for ``robust_envelope``)."""
    r = robust_envelope(policy, env_id, plants, seed, **kwargs)
    return {"alpha0_deg": r["alpha0_deg"], "probability": r["recovery_probability"]}


def plot_recovery_probability(
    curves: dict[str, dict[str, np.ndarray]], path: str | None = None
) -> Any:
    """The recovery probability against alpha0 of each named curve (``name ->
    recovery_probability(...)``) on one matplotlib figure, saved to ``path`` when
    given (atomically); returns the figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for name, c in curves.items():
        ax.plot(c["alpha0_deg"], c["probability"], label=name)
    ax.axvline(_native.STALL_ALPHA_DEG, color="grey", lw=0.8, ls=":")
    ax.set_xlabel("alpha0 (deg)")
    ax.set_ylabel("fraction of plants recovered")
    ax.set_ylim(-0.02, 1.02)
    ax.legend()
    fig.tight_layout()
    if path is not None:
        from f8stall._atomic import write_atomically

        write_atomically(path, lambda p: fig.savefig(p, format="png", dpi=120))
    return fig


__all__ = ["plant_seeds", "plot_recovery_probability", "recovery_probability", "robust_envelope"]
