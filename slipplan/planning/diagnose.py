"""Explanations of infeasibility: which constraint, where, by how much."""

from __future__ import annotations

import math

import numpy as np

from slipplan.planning.discretisation import Discretisation

__all__ = ["explain_point", "max_speed_at"]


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


def max_speed_at(disc: Discretisation, i: int) -> tuple[float, str]:
    """The largest speed any acceleration allows at grid point i, and what limits it."""
    best, what = math.inf, "none"
    for pc in (disc.start, disc.end):
        mvc = pc.take(slice(i, i + 1)).v2_limits()
        for key in ("friction", "tipping", "rows"):
            if mvc[key][0] < best:
                best, what = float(mvc[key][0]), key
    if disc.v2_upper[i] < best:
        best, what = float(disc.v2_upper[i]), str(disc.start.v2_upper_label[i])
    return math.sqrt(best), what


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
