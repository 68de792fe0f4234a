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

__all__ = [
    "plan_figure",
    "speed_panel",
    "utilisation_panel",
    "course_panel",
    "time_panels",
    "binding_colors",
    "binding_name",
    "outside_legend",
    "save_figure",
    "limit_curves",
    "pyplot",
    "shade_intervals",
]

#: A limit curve above this speed everywhere is named as no limit, m/s (the range of
#: every speed of a problem file, :data:`slipplan.limits.SPEED_MAX`).
SPEED_MAX = 100.0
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
        plan's margin), ``"wheel"`` (the robot's speed caps: wheel speed, max_speed and
        the yaw-rate limit) and, when present,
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


#: Colours of the binding constraints of the robot (a load's constraints get theirs from
#: :data:`LOAD_PALETTES`, one shade per object).
ROBOT_LIMIT_COLORS = {
    # the robot's speed caps told apart by hue, not by shades of grey (a dark grey
    # max_speed beside a black stop and a mid-grey wheel speed read as one colour)
    "wheel_speed": "tab:gray",
    "max_speed": "#e6ab02",
    "yaw_rate": "tab:green",
    "wheel_accel": "tab:cyan",
    "yaw_accel": "tab:olive",
    "speed": "tab:gray",
    "stop": "k",
    "jerk": "gold",
    "none": "tab:blue",
}
#: Shades for each family of load constraints, in object order.
LOAD_PALETTES = {
    "friction": ("tab:red", "tab:orange", "#8c1c13", "tab:pink", "#e377c2"),
    "tipping": ("tab:purple", "#b39ddb", "#4a148c"),
    "rotation": ("tab:brown", "#d7a86e", "#5d4037"),
}
#: The limit-curve families of :func:`limit_curves` and how they are drawn.
LIMIT_STYLES = {
    "friction": ("tab:red", "friction limit"),
    "wheel": ("tab:gray", "robot's speed limits"),
    "tipping": ("tab:purple", "tipping limit"),
    "rows": ("tab:brown", "rotational-slip limit"),
}
#: Readable names of the binding labels.
BINDING_NAMES = {
    "wheel_speed": "wheel speed", "max_speed": "max_speed", "yaw_rate": "yaw rate",
    "wheel_accel": "wheel acceleration", "yaw_accel": "yaw acceleration",
    "stop": "stop at a curvature jump", "none": "nothing (transition)",
    "jerk": "jerk",
}


def binding_colors(labels) -> dict[str, str]:
    """A colour for every binding label in ``labels`` (load constraints by family and
    object, the robot's limits fixed)."""
    out: dict[str, str] = {}
    used = {k: 0 for k in LOAD_PALETTES}
    for lab in dict.fromkeys(str(x) for x in labels):
        family = lab.split(":", 1)[0]
        if lab in ROBOT_LIMIT_COLORS:
            out[lab] = ROBOT_LIMIT_COLORS[lab]
        elif family in LOAD_PALETTES:
            shades = LOAD_PALETTES[family]
            out[lab] = shades[used[family] % len(shades)]
            used[family] += 1
        else:
            out[lab] = "0.6"
    return out


def binding_name(label: str) -> str:
    """``"friction:cup"`` -> ``"friction, cup"``; robot limits by their name."""
    if label in BINDING_NAMES:
        return BINDING_NAMES[label]
    family, _, obj = label.partition(":")
    return f"{family}, {obj}" if obj else label


def _runs(labels) -> list[tuple[int, int, str]]:
    """Contiguous runs ``(first, last_exclusive, label)`` of equal labels."""
    labels = [str(x) for x in labels]
    out, start = [], 0
    for i in range(1, len(labels) + 1):
        if i == len(labels) or labels[i] != labels[start]:
            out.append((start, i, labels[start]))
            start = i
    return out


def outside_legend(ax, **kwargs) -> None:
    """A legend to the right of the axes, outside the data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
              fontsize=8, **kwargs)


def speed_panel(ax, plan: Plan, strip=None) -> float:
    """The planned speed along the course, coloured by the constraint that binds, with
    the limit curves; limits above the plotted range are marked at the top edge (and
    named in the legend). ``strip``: an axes under it for the band of binding labels.

    Returns
    -------
    float
        The top of the speed axis, m/s.
    """
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D

    curves = limit_curves(plan)
    v_peak = float(np.max(plan.v)) if np.max(plan.v) > 0 else 1.0
    v_top = max(1.25 * v_peak, min(1.6 * v_peak, 1.05 * float(np.max(curves["wheel"]))))
    handles = []
    for key, vals in curves.items():
        color, label = LIMIT_STYLES[key]
        above = ~(vals <= v_top)  # inf and NaN count as above
        if above.all():
            finite = vals[np.isfinite(vals)]
            # a limit above any robot's speed (a row that barely depends on v) is no
            # limit: say so rather than print its 1e150 m/s
            if finite.size and finite.min() <= SPEED_MAX:
                low = f"lowest {finite.min():.3g} m/s"
            else:
                low = f"nowhere under {SPEED_MAX:g} m/s"
            handles.append(Line2D([], [], color=color, ls="none", marker="^",
                                  label=f"{label}: above the plot ({low})"))
            continue
        ax.plot(plan.s, np.where(above, np.nan, vals), color=color, lw=1.1, ls="--",
                zorder=2)
        marks = [0.5 * (plan.s[a] + plan.s[b - 1]) for a, b, lab in _runs(above) if lab == "True"]
        ax.plot(marks, [v_top] * len(marks), ls="none", marker="^", ms=7, color=color,
                clip_on=False, zorder=4)
        suffix = " (^ where above the plot)" if marks else ""
        handles.append(Line2D([], [], color=color, ls="--", marker="^" if marks else None,
                              label=label + suffix))
    colors = binding_colors(plan.binding)
    pts = np.column_stack([plan.s, plan.v])
    lc = LineCollection(np.stack([pts[:-1], pts[1:]], axis=1), linewidths=2.4, zorder=3,
                        colors=[colors[str(b)] for b in plan.binding[:-1]])
    ax.add_collection(lc)
    shares = plan.binding_share()
    for lab in sorted(colors, key=lambda k: -shares.get(k, 0.0)):
        share = shares.get(lab)
        if share is None:
            continue
        pct = f"{100 * share:.0f} %" if share >= 0.005 else "< 1 %"
        handles.append(Line2D([], [], color=colors[lab], lw=2.4,
                              label=f"speed, {binding_name(lab)} binds: {pct}"))
    for i, s_stop in enumerate(plan.stops):
        ax.axvline(s_stop, color="k", lw=0.9, ls=":", zorder=1)
        if i == 0:
            handles.append(Line2D([], [], color="k", lw=0.9, ls=":",
                                  label="stop at a curvature jump"))
    ax.set_xlim(plan.s[0], plan.s[-1])
    ax.set_ylim(0, v_top)
    ax.set_ylabel("speed v [m/s]")
    ax.set_title("Speed along the course, coloured by the constraint that binds "
                 "(share of the time)")
    ax.grid(alpha=0.3)
    outside_legend(ax, handles=handles)
    if strip is not None:
        for a, b, lab in _runs(plan.binding[:-1]):
            strip.axvspan(plan.s[a], plan.s[b], color=colors[lab], lw=0)
        strip.set_yticks([])
        strip.set_ylabel("binds", rotation=0, ha="right", va="center")
        strip.set_xlim(plan.s[0], plan.s[-1])
        strip.set_xlabel("arc length s [m]")
        ax.tick_params(labelbottom=False)
    else:
        ax.set_xlabel("arc length s [m]")
    return v_top


def utilisation_panel(ax, plan: Plan) -> None:
    """Utilisation of every object's constraints along the course, drawn over their
    reference lines (1 = about to slip or tip; 1 / margin when planned with one)."""
    # The reference lines are thin, dashed and grey, under the (thicker, translucent)
    # data: a utilisation that rides a reference, as a time-optimal plan's does, shows
    # in its own colour, with the reference showing through.
    ax.axhline(1.0, color="0.35", lw=0.9, ls=(0, (5, 4)), zorder=2,
               label="1: about to slip / tip")
    if plan.friction_margin > 1:
        ax.axhline(1 / plan.friction_margin, color="0.35", lw=0.9, ls=(0, (1, 3)), zorder=2,
                   label=f"1 / margin {plan.friction_margin:g} (the plan's bound)")
    peak = 1.0
    for name, util in plan.slip_util.items():
        ax.plot(plan.s, util, lw=2.2, alpha=0.8, label=f"slip {name}", zorder=3)
        peak = max(peak, float(np.max(util)))
    for name, util in plan.tip_util.items():
        ax.plot(plan.s, util, lw=1.2, ls="-.", label=f"tipping {name}", zorder=3)
        peak = max(peak, float(np.max(util)))
    for name, util in plan.rot_util.items():
        if np.max(util) > ROTATION_PLOT_THRESHOLD:  # keep the panel readable
            ax.plot(plan.s, util, lw=1.0, ls=":", label=f"rotation {name}", zorder=3)
    ax.set_ylim(0, 1.12 * peak)
    ax.set_xlim(plan.s[0], plan.s[-1])
    ax.set_xlabel("arc length s [m]")
    ax.set_ylabel("utilisation [-]")
    ax.set_title("Utilisation per object (nominal mu)")
    ax.grid(alpha=0.3)
    outside_legend(ax)


def course_panel(ax, plan: Plan, fig=None) -> None:
    """The course coloured by the planned speed, with its start, waypoints, segment
    joints and the stops at curvature jumps."""
    from matplotlib.collections import LineCollection

    pts = np.column_stack([plan.x, plan.y])
    lc = LineCollection(np.stack([pts[:-1], pts[1:]], axis=1), cmap="viridis", linewidths=3)
    lc.set_array(0.5 * (plan.v[:-1] + plan.v[1:]))
    ax.add_collection(lc)
    ax.plot(plan.x[0], plan.y[0], "ko", ms=6, label="start", zorder=4)
    course = plan.problem.course
    waypoints = getattr(course, "points", None)
    if waypoints is not None:
        wp = np.asarray(waypoints, dtype=float)
        ax.plot(wp[:, 0], wp[:, 1], "o", mfc="white", mec="k", ms=5, ls="none",
                label="waypoints", zorder=5)
    elif course.kind == "segments" and len(course.breakpoints):
        joints = course.evaluate(np.asarray(course.breakpoints, dtype=float))
        ax.plot(joints.x, joints.y, "|", color="k", ms=9, mew=1.5, ls="none",
                label="segment joints", zorder=5)
    if plan.stops:
        stop_pts = course.evaluate(np.asarray(plan.stops, dtype=float))
        ax.plot(stop_pts.x, stop_pts.y, "X", color="tab:red", mec="k", ms=10, ls="none",
                label="stop at a curvature jump", zorder=6)
    ax.autoscale()
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.08)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Course, coloured by planned speed")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.1), ncol=4, fontsize=8,
              borderaxespad=0.0, frameon=False)
    if fig is not None:
        fig.colorbar(lc, ax=ax, label="speed v [m/s]", shrink=0.85, pad=0.03)


def time_panels(ax_v, ax_a, plan: Plan) -> None:
    """Speed and wheel speeds (``ax_v``) and the path acceleration (``ax_a``) against
    time. The speed is linear in time on each stage, so the lines are exact; the
    acceleration is the stages' constant one (steps). A jerk-limited plan's
    acceleration is piecewise linear in time (lines) and its jerk is drawn against
    ``max_jerk`` on a second axis."""
    t = plan.t
    ax_v.plot(t, plan.v, color="tab:blue", lw=2.0, label="speed v", zorder=3)
    ax_v.plot(t, plan.v_left, color="tab:green", lw=1.0, label="left wheel", zorder=2)
    ax_v.plot(t, plan.v_right, color="tab:orange", lw=1.0, label="right wheel", zorder=2)
    robot = plan.problem.robot
    top = float(max(np.max(plan.v_left), np.max(plan.v_right), np.max(plan.v)))
    if robot.max_wheel_speed <= 1.3 * top:
        ax_v.axhline(robot.max_wheel_speed, color="0.45", lw=1.0, ls=(0, (6, 3)), zorder=1,
                     label="max_wheel_speed")
    if plan.profile is not None:
        # a jerk-limited plan: acceleration piecewise linear in time, and its jerk
        # against the limit on a second axis
        ax_a.plot(t, plan.profile.alpha, color="tab:blue", lw=1.4, label="path acceleration a")
        ax_j = ax_a.twinx()
        j1, j2 = plan.profile.half_jerks
        tj = np.column_stack([t[:-1], 0.5 * (t[:-1] + t[1:]), 0.5 * (t[:-1] + t[1:]),
                              t[1:]]).ravel()
        jj = np.column_stack([j1, j1, j2, j2]).ravel()
        ax_j.plot(tj, jj, color="gold", lw=1.0, label="jerk da/dt")
        jmax = float(robot.max_jerk)
        if np.isfinite(jmax):
            for sign in (1, -1):
                ax_j.axhline(sign * jmax, color="goldenrod", lw=1.0, ls=(0, (3, 2)),
                             label="+- max_jerk" if sign > 0 else None)
            ax_j.set_ylim(-1.6 * jmax, 1.6 * jmax)
        ax_j.set_ylabel("jerk [m/s^3]")
        ax_j.legend(loc="lower right", fontsize=7)
    else:
        ax_a.step(t, plan.a, where="post", color="tab:blue", lw=1.4,
                  label="path acceleration a")
    amax = float(np.max(np.abs(plan.a))) if len(plan.a) else 1.0
    lim = 1.15 * max(amax, 1e-3)
    if robot.max_wheel_accel <= 1.3 * lim:
        for sign in (1, -1):
            ax_a.axhline(sign * robot.max_wheel_accel, color="0.45", lw=1.0, ls=(0, (6, 3)),
                         zorder=1, label="+- max_wheel_accel" if sign > 0 else None)
        lim = max(lim, 1.08 * robot.max_wheel_accel)
    t_stops = np.interp(plan.stops, plan.s, plan.t) if plan.stops else []
    for ax in (ax_v, ax_a):
        for ts in t_stops:
            ax.axvline(ts, color="k", lw=0.9, ls=":", zorder=1)
        ax.set_xlim(t[0], t[-1])
        ax.set_xlabel("time t [s]")
        ax.grid(alpha=0.3)
    ax_v.set_ylabel("speed [m/s]")
    ax_v.set_title("Speeds against time")
    ax_a.set_ylabel("acceleration [m/s^2]")
    ax_a.set_title("Acceleration against time")
    ax_a.set_ylim(-lim, lim)
    outside_legend(ax_v)
    outside_legend(ax_a)


def plan_figure(plan: Plan):
    """The plan's figure: speed along the course coloured by what binds (with the limit
    curves and a band of the binding constraints), utilisation per object, the course
    by speed (waypoints, stops), and speeds and acceleration against time.

    Returns
    -------
    matplotlib.figure.Figure
    """
    plt = pyplot()
    # Fixed positions (figure fractions) rather than a layout engine: every legend has a
    # reserved place beside its panel, outside the data, whatever its length.
    fig = plt.figure(figsize=(15, 13.5))
    ax_v = fig.add_axes((0.06, 0.765, 0.62, 0.17))
    strip = fig.add_axes((0.06, 0.735, 0.62, 0.022), sharex=ax_v)
    ax_u = fig.add_axes((0.06, 0.48, 0.62, 0.19))
    ax_tv = fig.add_axes((0.06, 0.265, 0.34, 0.15))
    ax_ta = fig.add_axes((0.06, 0.045, 0.34, 0.15))
    ax_xy = fig.add_axes((0.58, 0.08, 0.33, 0.33))
    extra = ", periodic lap" if plan.periodic else ""
    margins = ", ".join(f"{k} {m:#.3g} x" for k, m in plan.margins_achieved.items()
                        if m is not None)
    fig.suptitle(
        f"{plan.problem.label}: fastest slip-free profile ({plan.backend}), traversal time "
        f"{plan.traversal_time:.3f} s{extra}; margin achieved {margins} nominal"
    )
    speed_panel(ax_v, plan, strip)
    utilisation_panel(ax_u, plan)
    course_panel(ax_xy, plan, fig)
    time_panels(ax_tv, ax_ta, plan)
    return fig


def save_figure(fig, path: str | Path, dpi: int = 110) -> None:
    """Save a figure as PNG atomically (see :mod:`slipplan.outputs`), then close it."""
    from slipplan.outputs import write_all

    plt = pyplot()
    try:
        write_all([(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"))])
    finally:
        plt.close(fig)
