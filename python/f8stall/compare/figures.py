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

__all__ = [
    "figure_alpha0",
    "figure_cost",
    "figure_envelope",
    "figure_learning_curves",
    "figure_search_budget",
    "line_styles",
    "save_figure",
]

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
    """Each controller's three envelopes (strict, practical, no departure) as grouped
    bars, beside the stall and the optimum's limit."""
    criteria = (("strict", "strict (0.1 deg)", 1.0), ("practical", "practical (1 deg)", 0.6))
    criteria += (("no_departure", "no departure", 0.3),)
    fig = _figure((8.5, 0.55 * len(controllers) + 1.8))
    ax = fig.subplots()
    names = [c.name for c in controllers]
    y = np.arange(len(names))
    h = 0.8 / len(criteria)
    for k, (key, label, alpha) in enumerate(criteria):
        values = [c.envelopes.get(key) or 0.0 for c in controllers]
        colors = [styles[n]["color"] for n in names]
        offset = (k - 1) * h
        ax.barh(y + offset, values, height=h, color=colors, alpha=alpha, label=label)
        for j, v in enumerate(values):
            ax.text(v, y[j] + offset, f" {v:.2f}", va="center", fontsize=6)
    ax.set_yticks(y, names, fontsize=7)
    ax.invert_yaxis()
    ax.axvline(23.5, color="grey", ls=":", label="stall, 23.5 deg")
    if optimum.limit_deg is not None:
        ax.axvline(optimum.limit_deg, color="black", ls="--", label="optimal-control limit")
    ax.set_xlabel("envelope: largest alpha0 up to which every start meets the criterion (deg)")
    # Below the axes: inside, it would hide the bars nearest the optimum's limit.
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.05), ncol=3)
    fig.tight_layout()
    save_figure(fig, path)


def figure_learning_curves(
    curves: Mapping[str, Sequence[Mapping[str, Sequence[float]]]],
    styles: Mapping[str, Mapping[str, Any]],
    path: Path,
    ac_point: tuple[float, float, float] | None = None,
) -> None:
    """Practical success on the fixed starts against env steps and against training wall
    time: per algorithm the median of its seeds and their range as a band, and each
    seed's saved policy (its ``kept_env_steps``, where given) as a ring on its own
    curve; the adaptive critic (env steps, wall s, success) as a point."""
    fig = _figure((11, 4.2))
    axes = fig.subplots(1, 2, sharey=True)
    ringed = False
    for algo, seeds in curves.items():
        color = styles.get(algo, {}).get("color")
        for ax, x_key in zip(axes, ("env_steps", "train_wall_s"), strict=True):
            grid = np.linspace(0.0, max(max(s[x_key]) for s in seeds), 60)
            ys = np.array(
                [np.interp(grid, s[x_key], s["success_practical"]) for s in seeds], dtype=float
            )
            ax.plot(grid, np.median(ys, axis=0), color=color, label=algo.upper())
            ax.fill_between(grid, ys.min(axis=0), ys.max(axis=0), color=color, alpha=0.2)
            for s in seeds:
                if "kept_env_steps" not in s:
                    continue
                i = int(np.argmin(np.abs(np.asarray(s["env_steps"]) - s["kept_env_steps"][0])))
                ringed = True
                ax.plot(
                    [s[x_key][i]],
                    [s["success_practical"][i]],
                    marker="o",
                    ms=6,
                    mfc="none",
                    color=color,
                    ls="",
                )
    if ringed:
        axes[1].plot([], [], marker="o", mfc="none", color="grey", ls="", label="saved policy")
    if ac_point is not None:
        steps, wall_s, success = ac_point
        for ax, x in zip(axes, (steps, wall_s), strict=True):
            ax.plot(
                [x], [success], marker="*", ms=12, color="black", ls="", label="adaptive critic"
            )
    axes[0].set_xlabel("env steps (decisions)")
    axes[1].set_xlabel("training wall time (s, one core)")
    axes[0].set_ylabel("practical recoveries on the fixed starts (fraction)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.set_ylim(-0.02, 1.02)
    axes[1].legend(fontsize=8, loc="lower right")
    fig.suptitle("Learning curves: alpha0 = 10, 12, ..., 38 deg (theta0 = q0 = 0), 30 s protocol")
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


def figure_search_budget(rows: Sequence[Mapping[str, Any]], path: Path) -> None:
    """Each algorithm's search time (worker hours) as a stacked bar, a segment per
    study or round of hand runs (hatched where the time is an estimate), with the
    largest total as a line: the budget every other algorithm is measured against."""
    import matplotlib
    from matplotlib.patches import Patch

    order = list(dict.fromkeys(r["algorithm"] for r in rows))
    fig = _figure((9, 0.6 * len(order) + 2.2))
    ax = fig.subplots()
    palette = matplotlib.colormaps["tab10"]
    left = dict.fromkeys(order, 0.0)
    # A colour per kind of search: by hand, and each study folder.
    colours: dict[str, Any] = {}
    for r in rows:
        kind = r["kind"]
        colours.setdefault(kind, palette(len(colours) % 10))
        hours = float(r["worker_s"]) / 3600.0
        ax.barh(
            order.index(r["algorithm"]),
            hours,
            left=left[r["algorithm"]],
            color=colours[kind],
            edgecolor="white",
            hatch=None if r["measured"] else "//",
        )
        left[r["algorithm"]] += hours
    for y, algo in enumerate(order):
        ax.text(left[algo], y, f" {left[algo]:.2f} h", va="center", fontsize=8)
    most = max(left.values())
    line = ax.axvline(most, color="black", ls="--", lw=1.0, label=f"the largest, {most:.2f} h")
    ax.set_yticks(range(len(order)), [a.upper() for a in order])
    ax.invert_yaxis()
    ax.set_xlabel("training wall time of the runs that chose each set-up (worker hours)")
    ax.set_xlim(0.0, most * 1.15)
    handles = [Patch(facecolor=c, label=k) for k, c in colours.items()]
    handles += [Patch(facecolor="white", edgecolor="grey", hatch="//", label="estimated"), line]
    ax.legend(handles=handles, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=5)
    ax.set_title("Search budget per algorithm (hatched: estimated)", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)
