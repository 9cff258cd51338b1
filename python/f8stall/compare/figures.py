"""The comparison's figures: time histories and J at each alpha0, the envelopes, and J
against alpha0.

matplotlib is imported inside the functions (``import f8stall`` never needs it), and
through its ``Figure`` class rather than pyplot: no GUI backend is chosen or needed,
PNG output goes through Agg whatever the caller's backend.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from f8stall._atomic import write_atomically
from f8stall.compare.controllers import Controller
from f8stall.compare.optimum import Optimum

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["figure_alpha0", "figure_cost", "figure_envelope", "line_styles", "save_figure"]

Styles = Mapping[str, Mapping[str, Any]]


def _figure(figsize: tuple[float, float]) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=figsize)


def save_figure(fig: Figure, path: Path) -> None:
    write_atomically(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))


def line_styles(controllers: Sequence[Controller]) -> dict[str, dict[str, Any]]:
    """A colour per family (an algorithm's seeds share it, told apart by the dash), the
    optimum black and dashed."""
    import matplotlib

    palette = matplotlib.colormaps["tab10"]
    styles: dict[str, dict[str, Any]] = {}
    seen: dict[str, int] = {}
    for c in controllers:
        family = c.name.split(" seed ")[0]
        if family not in seen:
            seen[family] = len(seen)
        k = sum(1 for n in styles if n.split(" seed ")[0] == family)
        styles[c.name] = {
            "color": "black" if c.kind == "optimal" else palette(seen[family] % 10),
            # The optimum dashed: near-optimal controllers show beneath it.
            "linestyle": "--" if c.kind == "optimal" else ("-", "--", ":", "-.")[k % 4],
            "linewidth": 2.0 if c.kind in ("optimal", "adaptive critic") else 1.2,
        }
    return styles


def figure_alpha0(
    alpha0: float,
    flown: Sequence[tuple[Controller, Mapping[str, Any]]],
    styles: Styles,
    path: Path,
) -> None:
    """The paper's form: alpha, theta, q and the elevator against time, and each J."""
    fig = _figure((8, 13))
    axes = fig.subplots(5, 1)
    panels = (
        ("alpha_deg", "alpha (deg)"),
        ("theta_deg", "theta (deg)"),
        ("q_deg_s", "q (deg/s)"),
        ("elevator_deg", "elevator (deg)"),
    )
    t_max = 10.0
    for ax, (key, label) in zip(axes[:4], panels, strict=True):
        for c, r in flown:
            h = r["history"]
            keep = h["t_s"] <= t_max
            ax.plot(h["t_s"][keep], h[key][keep], label=c.name, **styles[c.name])
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[3].axhline(25.0, color="grey", lw=0.8, ls=":")
    axes[3].axhline(-25.0, color="grey", lw=0.8, ls=":")
    axes[3].set_xlabel("t (s)")
    axes[0].legend(fontsize=7, ncol=2)
    names = [c.name for c, _ in flown]
    costs = [r["cost"] if r["recovered"] else np.nan for _, r in flown]
    colors = [styles[n]["color"] for n in names]
    axes[4].barh(names, costs, color=colors)
    for k, (_, r) in enumerate(flown):
        if not r["recovered"]:
            axes[4].text(
                0.01,
                k,
                "not recovered",
                va="center",
                fontsize=7,
                transform=axes[4].get_yaxis_transform(),
            )
    # Bars from 0 on a linear axis: near-equal costs look equal, and the rows of
    # controllers that did not recover (NaN bars) keep their place on the axis.
    axes[4].set_xlim(left=0.0)
    axes[4].set_ylim(-0.5, len(names) - 0.5)
    axes[4].set_xlabel("J (recovered only)")
    axes[4].tick_params(axis="y", labelsize=7)
    fig.suptitle(f"F8Stall-v0, alpha0 = {alpha0:g} deg (theta0 = q0 = 0)")
    fig.tight_layout()
    save_figure(fig, path)


def figure_envelope(
    controllers: Sequence[Controller], optimum: Optimum, styles: Styles, path: Path
) -> None:
    """Each controller's envelope as a bar, beside the stall and the optimum's limit."""
    fig = _figure((8, 0.4 * len(controllers) + 1.5))
    ax = fig.subplots()
    names = [c.name for c in controllers]
    values = [c.envelope_deg or 0.0 for c in controllers]
    ax.barh(names, values, color=[styles[n]["color"] for n in names])
    for k, v in enumerate(values):
        ax.text(v, k, f" {v:.2f}", va="center", fontsize=8)
    ax.axvline(23.5, color="grey", ls=":", label="stall, 23.5 deg")
    if optimum.limit_deg is not None:
        ax.axvline(optimum.limit_deg, color="black", ls="--", label="optimal-control limit")
    ax.set_xlabel("largest recoverable alpha0 (deg)")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    save_figure(fig, path)


def figure_cost(
    curves: Mapping[str, tuple[Sequence[float], Sequence[float]]], styles: Styles, path: Path
) -> None:
    """J against alpha0, log scale: one line per controller, recovered points only."""
    fig = _figure((8, 5))
    ax = fig.subplots()
    for name, (a, j) in curves.items():
        ax.plot(a, j, marker="o", ms=3, label=name, **styles[name])
    ax.set_yscale("log")
    ax.set_xlabel("alpha0 (deg)")
    ax.set_ylabel("J (recovered only)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    save_figure(fig, path)
