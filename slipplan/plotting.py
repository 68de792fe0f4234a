"""Figures of plans (and, in :mod:`slipplan.tracking`, of runs).

matplotlib is imported inside the functions, so ``import slipplan`` stays free of it.
The figures are drawn with the non-interactive Agg backend unless a backend is already
selected (as in a notebook).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from slipplan.planning.result import Plan

__all__ = ["plan_figure", "save_figure", "limit_curves", "pyplot", "shade_intervals"]

#: Rotational-slip utilisations are drawn only when they reach this level somewhere.
ROTATION_PLOT_THRESHOLD = 0.2


def pyplot():
    """``matplotlib.pyplot``, with the non-interactive Agg backend unless one is chosen."""
    import matplotlib

    if "matplotlib.pyplot" not in __import__("sys").modules:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def shade_intervals(ax, intervals, t_end: float, color: str, label: str,
                    alpha: float = 0.18) -> None:
    """Shade time intervals ``(start, end or None)`` (s) on ``ax``; label the first one.

    An interval without an end (still going when the run ended) runs to ``t_end``.
    """
    for i, (a, b) in enumerate(intervals):
        ax.axvspan(a, t_end if b is None else b, color=color, alpha=alpha, lw=0,
                   label=label if i == 0 else None)


def limit_curves(plan: Plan) -> dict[str, np.ndarray]:
    """Speed limits along the plan's grid, m/s: each constraint family on its own.

    Returns
    -------
    dict
        ``"friction"`` (the maximum-velocity curve of the friction circles, with the
        plan's margin), ``"wheel"`` (wheel-speed and speed limits) and, when present,
        ``"tipping"`` and ``"rows"`` (rotational slip and other rows that cap v).
    """
    disc = plan.discretisation
    a, b = disc.start.v2_limits(), disc.end.v2_limits()
    out = {
        "friction": np.sqrt(np.minimum(a["friction"], b["friction"])),
        "wheel": np.sqrt(disc.v2_upper),
    }
    for key in ("tipping", "rows"):
        cur = np.minimum(a[key], b[key])
        if np.isfinite(cur).any():
            out[key] = np.sqrt(cur)
    return out


def plan_figure(plan: Plan):
    """Velocity with its limit curves, friction utilisation, and the course by speed.

    Returns
    -------
    matplotlib.figure.Figure
    """
    plt = pyplot()
    from matplotlib.collections import LineCollection

    fig = plt.figure(figsize=(12, 8), layout="constrained")
    grid = fig.add_gridspec(2, 2, width_ratios=[1.2, 1])
    ax_v = fig.add_subplot(grid[0, :])
    ax_u = fig.add_subplot(grid[1, 0])
    ax_xy = fig.add_subplot(grid[1, 1])
    title = plan.problem.label
    fig.suptitle(
        f"{title}: fastest slip-free profile ({plan.backend}), traversal time "
        f"{plan.traversal_time:.3f} s"
    )

    curves = limit_curves(plan)
    v_peak = float(np.max(plan.v)) if np.max(plan.v) > 0 else 1.0
    v_top = max(1.25 * v_peak, min(1.6 * v_peak, 1.05 * float(np.max(curves["wheel"]))))
    styles = {
        "friction": ("tab:red", "friction limit (max-velocity curve)"),
        "wheel": ("tab:gray", "wheel-speed / speed limit"),
        "tipping": ("tab:purple", "tipping limit"),
        "rows": ("tab:olive", "rotational-slip limit"),
    }
    for key, vals in curves.items():
        color, label = styles[key]
        ax_v.plot(plan.s, np.minimum(vals, 10 * v_top), color=color, lw=1.2, ls="--", label=label)
    ax_v.plot(plan.s, plan.v, color="tab:blue", lw=2.0, label="planned speed")
    for s_stop in plan.stops:
        ax_v.axvline(s_stop, color="k", lw=0.8, ls=":")
    ax_v.set_ylim(0, v_top)
    ax_v.set_ylabel("speed v [m/s]")
    ax_v.set_title("Speed along the course and the limits that bind")
    ax_v.legend(loc="upper right", fontsize=8)
    ax_v.grid(alpha=0.3)

    for name, util in plan.slip_util.items():
        ax_u.plot(plan.s, util, lw=1.5, label=f"slip {name}")
    for name, util in plan.tip_util.items():
        ax_u.plot(plan.s, util, lw=1.2, ls="-.", label=f"tipping {name}")
    for name, util in plan.rot_util.items():
        if np.max(util) > ROTATION_PLOT_THRESHOLD:  # keep the panel readable
            ax_u.plot(plan.s, util, lw=1.0, ls=":", label=f"rotation {name}")
    ax_u.axhline(1.0, color="k", lw=0.8)
    if plan.friction_margin > 1:
        ax_u.axhline(
            1 / plan.friction_margin,
            color="k",
            lw=0.8,
            ls="--",
            label=f"1 / margin {plan.friction_margin:g}",
        )
    ax_u.set_ylim(0, 1.15)
    ax_u.set_xlabel("arc length s [m]")
    ax_v.set_xlabel("arc length s [m]")
    ax_u.set_ylabel("utilisation [-]")
    ax_u.set_title("Utilisation per object (1 = about to slip / tip)")
    ax_u.legend(loc="lower right", fontsize=8)
    ax_u.grid(alpha=0.3)

    pts = np.column_stack([plan.x, plan.y])
    segs = np.stack([pts[:-1], pts[1:]], axis=1)
    lc = LineCollection(segs, cmap="viridis", linewidths=3)
    lc.set_array(0.5 * (plan.v[:-1] + plan.v[1:]))
    ax_xy.add_collection(lc)
    ax_xy.plot(plan.x[0], plan.y[0], "ko", ms=5, label="start")
    ax_xy.autoscale()
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.margins(0.08)
    ax_xy.set_xlabel("x [m]")
    ax_xy.set_ylabel("y [m]")
    ax_xy.set_title("Course, coloured by planned speed")
    ax_xy.grid(alpha=0.3)
    ax_xy.legend(loc="best", fontsize=8)
    fig.colorbar(lc, ax=ax_xy, label="speed v [m/s]", shrink=0.8)
    return fig


def save_figure(fig, path: str | Path, dpi: int = 110) -> None:
    """Save a figure as PNG atomically (see :mod:`slipplan.outputs`), then close it."""
    from slipplan.outputs import write_all

    plt = pyplot()
    try:
        write_all([(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"))])
    finally:
        plt.close(fig)
