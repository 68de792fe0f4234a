"""A plan read at arbitrary times or arc lengths, exactly.

Without a jerk limit the plan's path acceleration is constant on each stage ``[s_i,
s_{i+1}]``, so inside a stage that starts at time ``t_i`` with speed ``v_i`` and
acceleration ``a_i``

    v(t) = v_i + a_i (t - t_i),   s(t) = s_i + v_i (t - t_i) + a_i (t - t_i)^2 / 2,

and, read by arc length, ``v(s)^2 = v_i^2 + 2 a_i (s - s_i)``. Both are exact for the
plan (not an interpolation of its samples); the pose, curvature, yaw rate and wheel
speeds then follow from the course at ``s`` (:meth:`slipplan.course.Course.evaluate`)
and :mod:`slipplan.slipmodel`. A jerk-limited plan is read from its time-domain profile
instead (:mod:`slipplan.planning.jerk_profile`: acceleration continuous and piecewise
linear in time), just as exactly, with its jerk ``j``.

Queries outside the plan raise :class:`~slipplan.errors.ProblemError`: an arc length
outside ``[0, L]`` or a time outside ``[0, T]`` (``T`` the traversal time). A periodic
lap repeats, so there both are taken modulo the lap (``L``, ``T``) instead, and the
arc length returned lies within the lap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from slipplan import slipmodel as sm
from slipplan.errors import ProblemError
from slipplan.outputs import write_text

if TYPE_CHECKING:  # pragma: no cover
    from slipplan.planning.result import Plan

__all__ = [
    "PlanSamples",
    "SAMPLE_COLUMNS",
    "RANGE_TOL",
    "MAX_TIME_SAMPLES",
    "sample_times",
    "stage_index",
    "uniform_times",
    "arc_length_query",
    "time_query",
]

#: The columns of a time-sampled profile (``Plan.sample``, ``slipplan plan --dt``), in
#: order, SI units in the names: time, arc length, pose, curvature, speed, path
#: acceleration, yaw rate and wheel speeds.
SAMPLE_COLUMNS = (
    ("t_s", "t"),
    ("s_m", "s"),
    ("x_m", "x"),
    ("y_m", "y"),
    ("theta_rad", "theta"),
    ("kappa_radpm", "kappa"),
    ("v_mps", "v"),
    ("a_mps2", "a"),
    ("omega_radps", "omega"),
    ("v_left_mps", "v_left"),
    ("v_right_mps", "v_right"),
)
#: Relative slack (of the course length or the traversal time) by which a query may lie
#: outside the plan and still be read at its end (floating-point rounding).
RANGE_TOL = 1e-9
#: Most rows a uniformly time-sampled profile may have (``--dt`` too small otherwise
#: fills the memory).
MAX_TIME_SAMPLES = 10_000_000


@dataclass(frozen=True, eq=False, repr=False)
class PlanSamples:
    """A plan read at given times (:meth:`slipplan.planning.result.Plan.sample`).

    Every array has the shape of the times asked for.

    Attributes
    ----------
    t : ndarray
        Time from the plan's start, s (within the lap for a periodic plan).
    s : ndarray
        Arc length, m.
    x, y, theta : ndarray
        Pose of the axle midpoint on the course, m, m, rad.
    kappa : ndarray
        Curvature of the course there, 1/m (the stage's side at a curvature jump).
    v : ndarray
        Speed, m/s.
    a : ndarray
        Path acceleration, m/s^2 (that of the stage the time falls in; at a stage
        boundary the stage that starts there).
    omega : ndarray
        Yaw rate ``kappa v``, rad/s.
    v_left, v_right : ndarray
        Wheel speeds (Eq. 22), m/s.
    """

    t: np.ndarray
    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    kappa: np.ndarray
    v: np.ndarray
    a: np.ndarray
    omega: np.ndarray
    v_left: np.ndarray
    v_right: np.ndarray
    #: Path jerk ``da/dt`` of a jerk-limited plan (that of the piece the time falls in),
    #: m/s^3; None without a jerk limit.
    j: np.ndarray | None = None

    def __len__(self) -> int:
        return int(np.size(self.t))

    def __repr__(self) -> str:
        if not len(self):
            return "PlanSamples(0 samples)"
        return (f"PlanSamples({len(self)} samples, t = {np.min(self.t):.6g} ... "
                f"{np.max(self.t):.6g} s)")

    def columns(self) -> dict[str, np.ndarray]:
        """The CSV columns (:data:`SAMPLE_COLUMNS`, and ``j_mps3`` for a jerk-limited
        plan), flattened, in order."""
        cols = {name: np.ravel(getattr(self, attr)) for name, attr in SAMPLE_COLUMNS}
        if self.j is not None:
            cols["j_mps3"] = np.ravel(self.j)
        return cols

    def csv_text(self) -> str:
        """The samples as CSV text: a header row with units, one row per time."""
        cols = self.columns()
        data = np.column_stack(list(cols.values()))
        lines = [",".join(cols)]
        lines.extend(",".join(f"{v:.9g}" for v in row) for row in data)
        return "\n".join(lines) + "\n"

    def to_csv(self, path: str | Path) -> None:
        """Write :meth:`csv_text` atomically (see :mod:`slipplan.outputs`)."""
        write_text(path, self.csv_text())


def _finite(values: np.ndarray, what: str, unit: str) -> None:
    if values.size and not np.isfinite(values).all():
        bad = float(values[~np.isfinite(values)].flat[0])
        raise ProblemError(f"must be finite numbers ({unit}), got {bad!r}", key=what)


def _in_range(values: np.ndarray, end: float, periodic: bool, what: str, unit: str,
              hint: str) -> np.ndarray:
    """``values`` checked to lie in ``[0, end]`` (or wrapped into it when periodic)."""
    _finite(values, what, unit)
    if periodic:
        return np.mod(values, end)
    slack = RANGE_TOL * max(end, 1.0)
    outside = (values < -slack) | (values > end + slack)
    if outside.any():
        bad = float(values[outside].flat[0])
        raise ProblemError(
            f"{bad:.6g} {unit} lies outside the plan, which covers [0, {end:.6g}] {unit}"
            f" ({hint})",
            key=what,
        )
    return np.clip(values, 0.0, end)


def arc_length_query(plan: Plan, s) -> np.ndarray:
    """Arc lengths ``s`` (m) checked against the plan (see the module docstring)."""
    return _in_range(np.asarray(s, dtype=float), float(plan.s[-1]), plan.periodic, "s", "m",
                     "the course length")


def time_query(plan: Plan, t) -> np.ndarray:
    """Times ``t`` (s) checked against the plan (see the module docstring)."""
    return _in_range(np.asarray(t, dtype=float), float(plan.traversal_time), plan.periodic,
                     "t", "s", "the traversal time")


def stage_index(grid: np.ndarray, values: np.ndarray) -> np.ndarray:
    """The stage ``i`` with ``grid[i] <= value < grid[i+1]`` (the last stage at the end)."""
    i = np.searchsorted(grid, values, side="right") - 1
    return np.clip(i, 0, len(grid) - 2)


def sample_times(plan: Plan, t) -> PlanSamples:
    """The plan at times ``t`` (s), exact for its constant-acceleration stages.

    Parameters
    ----------
    plan : Plan
    t : float or array_like
        Times from the plan's start, s, within ``[0, traversal_time]`` (any value for a
        periodic lap, taken modulo the lap time).

    Returns
    -------
    PlanSamples

    Raises
    ------
    ProblemError
        For a time outside the plan or not finite.
    """
    t = time_query(plan, t)
    if getattr(plan, "profile", None) is not None:
        return _sample_profile(plan, t)
    i = stage_index(plan.t, t)
    tau = t - plan.t[i]
    v_i, a_i = plan.v[i], plan.a[i]
    v = np.maximum(v_i + a_i * tau, 0.0)
    # At a stage's end the plan's own speed there (rounding must not leave a hair of
    # speed where the plan comes to rest).
    v = np.where(t >= plan.t[i + 1], plan.v[i + 1], v)
    s = plan.s[i] + v_i * tau + 0.5 * a_i * tau * tau
    # Rounding must not carry s out of the stage (and so onto the other side of a jump).
    s = np.clip(s, plan.s[i], plan.s[i + 1])
    return _on_course(plan, t, s, v, a_i.astype(float), i)


def _sample_profile(plan: Plan, t: np.ndarray) -> PlanSamples:
    """A jerk-limited plan at times t: its time-domain profile read exactly
    (:meth:`slipplan.planning.jerk_profile.JerkProfile.at`), acceleration continuous."""
    s, v, a, j, i = plan.profile.at(t)
    return _on_course(plan, t, s, v, a, i, j)


def _on_course(plan: Plan, t, s, v, a, i, j=None) -> PlanSamples:
    """The samples at arc lengths ``s`` of stages ``i``: pose, curvature, yaw rate and
    wheel speeds from the course (at a stage's very end, the stage's own left curvature)."""
    pts = plan.problem.course.evaluate(s, side=1)
    kappa = np.asarray(pts.kappa, dtype=float)
    at_end = s >= plan.s[i + 1]
    if np.any(at_end):
        left = plan.problem.course.evaluate(s, side=-1)
        kappa = np.where(at_end, left.kappa, kappa)
    v_left, v_right = sm.wheel_speeds(kappa, v, plan.problem.robot.tread)
    return PlanSamples(
        t=t, s=s, x=np.asarray(pts.x, dtype=float), y=np.asarray(pts.y, dtype=float),
        theta=np.asarray(pts.theta, dtype=float), kappa=kappa, v=v, a=a,
        omega=sm.yaw_rate(kappa, v), v_left=v_left, v_right=v_right, j=j,
    )


def uniform_times(plan: Plan, dt: float) -> np.ndarray:
    """``0, dt, 2 dt, ...`` up to the traversal time T, and T itself as the last time, s.

    Raises
    ------
    ProblemError
        If ``dt`` is not a positive finite number (s), or would give more than
        :data:`MAX_TIME_SAMPLES` rows.
    """
    if isinstance(dt, bool) or not isinstance(dt, (int, float, np.floating, np.integer)) or not (
        math.isfinite(float(dt)) and dt > 0
    ):
        raise ProblemError(f"must be a positive number of seconds, got {dt!r}", key="dt")
    T = float(plan.traversal_time)
    n = math.floor(T / dt * (1 + 1e-12)) + 1
    if n + 1 > MAX_TIME_SAMPLES:
        raise ProblemError(
            f"{dt!r} s gives {n + 1} rows over the {T:.4g} s plan (at most "
            f"{MAX_TIME_SAMPLES}); use a larger time step",
            key="dt",
        )
    t = np.arange(n) * float(dt)
    t = t[t < T * (1 - RANGE_TOL)] if T > 0 else t[:1]
    return np.append(t, T) if T > 0 else t
