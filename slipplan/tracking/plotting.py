"""Figures of simulated runs: what the paper's Fig. 7-11 and 13-19 show.

matplotlib is imported inside the functions (via :mod:`slipplan.plotting`), so importing
the tracking package stays free of it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from slipplan.plotting import outside_legend, pyplot, shade_intervals

if TYPE_CHECKING:  # pragma: no cover
    from slipplan.tracking.run import Run

__all__ = ["run_figure", "accel_panel", "ACCEL_AXIS_LIMIT", "INTERVAL_SHADES"]

#: The acceleration panel is clipped to this many times the largest friction budget
#: ``mu_static g`` of the load (the paper's "indeterminate" 1.0 m/s^2 would squash it).
ACCEL_AXIS_LIMIT = 2.0
#: How :func:`accel_panel` shades each kind of :meth:`Run.intervals`
#: (:data:`~slipplan.tracking.run.INTERVAL_KINDS`): colour, legend label, opacity.
INTERVAL_SHADES = {
    "d_negative": ("k", "D < 0", 0.18),
    "limiter": ("tab:green", "limiter acts", 0.25),
    "slip": ("tab:red", "an object slips", 0.18),
}
#: Samples of the course drawn under the trajectory.
_COURSE_SAMPLES = 600


def accel_panel(ax, run: Run, limit: float = ACCEL_AXIS_LIMIT, legend: bool = True,
                shade: Sequence[str] = ("d_negative",)) -> float:
    """The commanded acceleration against the limiter's bounds (the paper's Fig. 9, 13b, 18).

    Draws dV/dt_max and dV/dt_min of Eq. 25 and the commanded dV/dt of Eq. 27 against
    time, shades the intervals of the kinds in ``shade``, and clips the axis at ``limit``
    times the largest friction budget ``mu_static g`` of the load (the paper's
    "indeterminate" 1.0 m/s^2 would squash the panel).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    run : Run
    limit : float
        Clip level in units of the largest friction budget, -.
    legend : bool
        Draw the legend.
    shade : sequence of str
        Kinds of :meth:`Run.intervals` to shade, in drawing order: ``"d_negative"``
        (grey), ``"limiter"`` (green) and ``"slip"`` (red).

    Returns
    -------
    float
        The clip level, m/s^2.
    """
    problem = run.problem
    top = limit * max(o.mu_static for o in problem.objects) * problem.g
    t = run.t
    ax.plot(t, np.clip(run.accel_max, -top, top), color="tab:red", lw=1.0,
            label="dV/dt_max (Eq. 25)")
    ax.plot(t, np.clip(run.accel_min, -top, top), color="tab:purple", lw=1.0,
            label="dV/dt_min (Eq. 25)")
    ax.plot(t, np.clip(run.accel_command, -top, top), color="tab:blue", lw=1.3,
            label="commanded dV/dt (Eq. 27)")
    for kind in shade:
        spans = run.intervals(kind)  # a ProblemError for an unknown kind
        color, label, alpha = INTERVAL_SHADES[kind]
        shade_intervals(ax, spans, float(t[-1]), color, label, alpha=alpha)
    # the axis from the data drawn (clipped at the clip level), not the clip level itself
    drawn = [np.clip(x, -top, top) for x in (run.accel_max, run.accel_min, run.accel_command)]
    peak = max((float(np.max(np.abs(x[np.isfinite(x)]), initial=0.0)) for x in drawn),
               default=0.0)
    axis = min(1.05 * top, 1.08 * peak) if peak > 0 else 1.05 * top
    ax.set_ylim(-axis, axis)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("acceleration [m/s^2]")
    ax.grid(alpha=0.3)
    if legend:
        outside_legend(ax)
    return top


def run_figure(run: Run):
    """Trajectory against the course, speeds, acceleration against the limiter's bounds,
    and the objects' displacement on the tray.

    Parameters
    ----------
    run : Run

    Returns
    -------
    matplotlib.figure.Figure
    """
    plt = pyplot()
    problem = run.problem
    fig, axes = plt.subplots(2, 2, figsize=(16, 9), layout="constrained")
    ax_xy, ax_v, ax_a, ax_d = axes[0, 0], axes[0, 1], axes[1, 0], axes[1, 1]
    name = problem.label
    status = (
        f"completed in {run.completion_time:.2f} s"
        if run.completed
        else f"not completed ({run.end_reason} at {run.simulated_time:.1f} s)"
    )
    # the run's own time first; the plans by their names: the nominal plan (what
    # `slipplan plan` prints) and, for a controller that tracks one, the tracked plan
    if run.reference_time:
        status += f"; nominal plan {run.reference_time:.2f} s"
    if run.tracked_time is not None and run.tracking_margin is not None:
        status += f", tracked plan {run.tracked_time:.2f} s"
    fig.suptitle(
        f"{run.load_status()}\n{name}: {run.controller} speed command, limiter "
        f"{'on' if run.limiter else 'off'}, {status}",
        color="tab:red" if any(o.lost for o in run.objects) else "k",
    )
    t = run.t
    t_end = float(t[-1])
    slips = [(a, b) for o in run.objects for a, b in o.slip_intervals]

    # Trajectory against the course (the paper's Fig. 8, 13a, 17).
    pts = problem.course.sample(_COURSE_SAMPLES)
    ax_xy.plot(pts.x, pts.y, color="0.55", lw=3.0, alpha=0.6, label="course")
    ax_xy.plot(run.x, run.y, color="tab:blue", lw=1.2, label="robot (axle midpoint)")
    ax_xy.plot(run.x[0], run.y[0], "ko", ms=5, label="start")
    if slips:
        idx = np.searchsorted(t, [a for a, _ in slips])
        idx = np.clip(idx, 0, len(t) - 1)
        ax_xy.plot(run.x[idx], run.y[idx], "x", color="tab:red", ms=9, mew=2, label="slip starts")
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.set_xlabel("x [m]")
    ax_xy.set_ylabel("y [m]")
    worst = 1e3 * float(np.max(np.abs(run.cross_track)))
    ax_xy.set_title(f"Trajectory against the course (cross-track max {worst:.1f} mm)")
    ax_xy.grid(alpha=0.3)
    outside_legend(ax_xy)

    # Speeds (the paper's Fig. 7, 19).
    ax_v.plot(t, run.v_desired, color="tab:gray", lw=1.0, ls="--", label="desired V_0d")
    ax_v.plot(t, run.v_command, color="tab:orange", lw=1.0, label="command after limiter (Eq. 28)")
    ax_v.plot(t, run.v, color="tab:blue", lw=1.6, label="speed V")
    shade_intervals(ax_v, slips, t_end, "tab:red", "an object slips")
    _label(ax_v, "Translational velocity", "speed [m/s]")

    # Commanded acceleration against the limiter's bounds (the paper's Fig. 9, 13b, 18).
    top = accel_panel(ax_a, run)
    ax_a.set_title(f"Acceleration and the limiter's bounds (bounds clipped at +-{top:.2g} "
                   "m/s^2)")

    # Object displacement on the tray (the paper's Fig. 11).
    for o in run.objects:
        (line,) = ax_d.plot(t, 1e3 * o.displacement, lw=1.5, label=o.name)
        if o.lost:
            why = {"fell_off": "falls off", "tipped": "tips over"}.get(
                o.lost_reason, "is lost (slid too far)")
            ax_d.axvline(o.lost_time, color=line.get_color(), ls=":", lw=1.2)
            ax_d.plot([], [], color=line.get_color(), ls=":", label=f"{o.name} {why}")
    if problem.tray is None and np.isfinite(run.settings.max_slip_distance):
        limit = 1e3 * run.settings.max_slip_distance
        top = max((float(np.max(o.displacement)) for o in run.objects), default=0.0)
        if 1e3 * top >= 0.3 * limit:  # drawn where the objects come near it
            ax_d.axhline(limit, color="k", lw=0.9, ls=(0, (5, 4)),
                         label=f"max_slip_distance {limit:.0f} mm: lost beyond")
    shade_intervals(ax_d, slips, t_end, "tab:red", "slipping")
    _label(ax_d, "Carried objects: distance from where they stood",
           "displacement on the tray [mm]")
    return fig


def _label(ax, title: str, ylabel: str, xlabel: str = "t [s]") -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    outside_legend(ax)
