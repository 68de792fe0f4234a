"""Explanations of infeasibility: which constraint, where, by how much.

The reachability backends (TOPP-RA and native) fail in the same three ways, and raise
the same errors, built here: an empty controllable set (:func:`empty_set_error`), a
start too fast to brake (:func:`start_too_fast_error`, located by
:func:`explain_braking`) or too slow to reach the end speed
(:func:`start_too_slow_error`); and for a periodic lap, a course that cannot even be
driven from rest to rest (:func:`no_periodic_lap_error`).
"""

from __future__ import annotations

import math

import numpy as np

from slipplan.errors import InfeasibleError
from slipplan.planning.discretisation import Discretisation

__all__ = [
    "explain_point",
    "max_speed_at",
    "max_speeds_at",
    "explain_braking",
    "empty_set_error",
    "start_too_fast_error",
    "start_too_slow_error",
    "no_periodic_lap_error",
]


def _least_utilisation(disc: Discretisation, i: int, x: float) -> list[tuple[float, str]]:
    """For each constraint at grid point i, its smallest utilisation over all u at
    squared speed x, (m/s)^2."""
    out: list[tuple[float, str]] = []
    for pc in (disc.start, disc.end):
        Au, Ax = pc.cone_accel_coef[i], pc.cone_v2_coef[i]
        for j, lab in enumerate(pc.cone_label):
            nu = float(np.hypot(*Au[j]))
            cross = abs(Au[j, 0] * Ax[j, 1] - Au[j, 1] * Ax[j, 0])
            least = x * cross / nu if nu > 0 else x * float(np.hypot(*Ax[j]))
            out.append((least / pc.cone_radius[j], lab))
        for j, lab in enumerate(pc.row_label):
            least = 0.0 if pc.row_accel_coef[i, j] != 0 else abs(pc.row_v2_coef[i, j]) * x
            out.append((least / pc.row_bound[j], lab))
    cap = disc.v2_upper[i]
    label = "stop at curvature jump" if cap == 0 else str(disc.start.v2_upper_label[i])
    out.append(((x / cap) if cap > 0 else (math.inf if x > 0 else 0.0), label))
    return out


def max_speeds_at(disc: Discretisation, points) -> list[tuple[float, str]]:
    """The largest speed any acceleration allows at each grid point, and what limits it.

    One evaluation of :meth:`~slipplan.slipmodel.PathConstraints.v2_limits` per side for
    all the points (``plan()`` asks for both ends of every plan).

    Returns
    -------
    list of (float, str)
        Per point: the speed, m/s, and the limiting family (``"friction"``,
        ``"tipping"``, ``"rows"``) or the label of the speed bound.
    """
    idx = np.asarray(points, dtype=int)
    best = np.full(len(idx), math.inf)
    what = np.full(len(idx), "none", dtype=object)
    for pc in (disc.start, disc.end):
        mvc = pc.take(idx).v2_limits()
        for key in ("friction", "tipping", "rows"):
            lower = mvc[key] < best
            best = np.where(lower, mvc[key], best)
            what = np.where(lower, key, what)
    cap = disc.v2_upper[idx]
    lower = cap < best
    best = np.where(lower, cap, best)
    what = np.where(lower, disc.start.v2_upper_label[idx].astype(object), what)
    return [(math.sqrt(float(b)), str(w)) for b, w in zip(best, what, strict=True)]


def max_speed_at(disc: Discretisation, i: int) -> tuple[float, str]:
    """The largest speed any acceleration allows at grid point i, and what limits it."""
    return max_speeds_at(disc, [i])[0]


def explain_point(disc: Discretisation, i: int, v2: float | None) -> tuple[str, str]:
    """Name the constraint that makes grid point i infeasible at squared speed ``v2``.

    ``v2`` in (m/s)^2; None: say what limits the speed there at all.

    Returns
    -------
    label : str
        The constraint's label (``"friction:cup"``, ``"wheel_speed"``, ...).
    detail : str
        A sentence for an error message.
    """
    s = disc.s[i]
    if v2 is None:
        v_max, what = max_speed_at(disc, i)
        return what, f"at s = {s:.4g} m the speed is limited to {v_max:.4g} m/s by {what}"
    ranked = sorted(_least_utilisation(disc, i, v2), reverse=True)
    util, label = ranked[0]
    v = math.sqrt(max(v2, 0.0))
    if util > 1.0:
        return label, (
            f"at s = {s:.4g} m and v = {v:.4g} m/s, {label} is exceeded "
            f"({100 * util:.4g} % of its limit) whatever the acceleration"
        )
    return label, (
        f"at s = {s:.4g} m and v = {v:.4g} m/s no acceleration satisfies every constraint "
        f"together; the tightest is {label}"
    )


def explain_braking(
    disc: Discretisation, xs: np.ndarray, failed_at: int | None
) -> tuple[str, float, str]:
    """Why braking as hard as allowed from a too fast start does not work.

    Parameters
    ----------
    disc : Discretisation
    xs : ndarray, shape (N+1,)
        The braking profile, (m/s)^2, valid up to ``failed_at`` (or throughout).
    failed_at : int or None
        The grid point where no acceleration satisfied every constraint, or None if
        braking held every constraint but arrives at the end too fast.

    Returns
    -------
    label : str
        The limiting constraint.
    where : float
        Arc length, m.
    detail : str
        A sentence for the error message.
    """
    from collections import Counter

    from slipplan.planning.result import binding_labels

    if failed_at is not None:
        label, detail = explain_point(disc, failed_at, float(xs[failed_at]))
        return label, float(disc.s[failed_at]), detail
    xs_arr = np.asarray(xs, dtype=float)
    u = np.diff(xs_arr) / (2.0 * disc.deltas)
    labels = [lab for lab in binding_labels(disc, u, xs_arr) if lab not in ("none", "stop")]
    label = Counter(labels).most_common(1)[0][0] if labels else "unknown"
    detail = f"braking as hard as {label} allows still arrives at {math.sqrt(xs_arr[-1]):.4g} m/s"
    return label, float(disc.s[-1]), detail


def empty_set_error(disc: Discretisation, i: int, v2_end: float) -> InfeasibleError:
    """The error for an empty controllable set at grid point i (backward pass to v2_end)."""
    s = disc.s
    n = disc.n_stages
    label, detail = explain_point(disc, min(i + 1, n), v2_end if i + 1 >= n else None)
    return InfeasibleError(
        f"no speed profile can end at v_end = {math.sqrt(v2_end):.4g} m/s: the course cannot be "
        f"driven from s = {s[i]:.4g} m on ({detail})",
        s=float(s[i]),
        constraint=label,
    )


def start_too_fast_error(
    v2_start: float, v2_end: float, v2_fastest: float, braking: tuple[str, float, str]
) -> InfeasibleError:
    """The error for ``v2_start`` above the controllable set's upper end ``v2_fastest``.

    Squared speeds in (m/s)^2.

    ``braking`` is the result of :func:`explain_braking`.
    """
    label, where, detail = braking
    return InfeasibleError(
        f"v_start = {math.sqrt(v2_start):.4g} m/s is too fast: the fastest start that can reach "
        f"v_end = {math.sqrt(v2_end):.4g} m/s is {math.sqrt(max(v2_fastest, 0.0)):.4g} m/s; "
        f"braking from v_start fails at s = {where:.4g} m ({detail})",
        s=where,
        constraint=label,
    )


def start_too_slow_error(
    disc: Discretisation, v2_start: float, v2_end: float, v2_slowest: float
) -> InfeasibleError:
    """The error for ``v2_start`` below the controllable set's lower end ``v2_slowest``.

    Squared speeds in (m/s)^2.
    """
    return InfeasibleError(
        f"v_start = {math.sqrt(v2_start):.4g} m/s is too slow to reach "
        f"v_end = {math.sqrt(v2_end):.4g} m/s within the course: the slowest start that can "
        f"is {math.sqrt(v2_slowest):.4g} m/s",
        s=float(disc.s[-1]),
        constraint="v_end",
    )


def no_periodic_lap_error() -> InfeasibleError:
    """The error for a closed course without a periodic lap."""
    return InfeasibleError(
        "no periodic lap exists: the course cannot be driven even from rest to rest",
        s=0.0,
    )
