"""The grid along the course and the constraints of every stage on it.

Both backends solve the same discretised problem, built here once:

- grid points ``s_0 = 0 < s_1 < ... < s_N = L``; the path acceleration ``u_i`` is
  constant on stage ``[s_i, s_{i+1}]``, so ``x_{i+1} = x_i + 2 (s_{i+1} - s_i) u_i``;
- every constraint is imposed at both ends of each stage ("interpolation"
  discretisation of TOPP-RA): on ``(u_i, x_i)`` with the course's right limits at
  ``s_i`` and on ``(u_i, x_{i+1})`` with its left limits at ``s_{i+1}``. Where the
  curvature jumps, the two sides therefore see their own curvature, and no constraint
  depends on how finely the jump is resolved.

Grid choice (when neither ``grid_step`` nor ``grid_points`` is given) follows from the
wanted accuracy ``plan.grid_tolerance`` (relative traversal time, default 1e-3). The
error of this discretisation is first order in the step and grows with how fast the
curvature changes: measured on the bundled courses it is at most ``0.11 Delta / ell``
with ``ell(s) = 1 / max(|kappa|, sqrt(|kappa'|))`` the local length over which the
curvature changes (``benchmarks/grid_convergence.py`` reruns the measurement). The grid
is therefore non-uniform, with local spacing
``Delta(s) = min(L / 200, 8 tol ell(s))`` (``ell`` smoothed by a running maximum of its
inverse over 1 % of the course), and N is kept within [50, 20000]. Every curvature
jump, and every joint of a ``segments`` course, is a grid point. ``grid_step`` (m) or
``grid_points`` give a uniform grid instead. The test suite checks that the traversal
time changes by less than 0.2 % when the automatic grid is halved.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slipplan.course import Course, CoursePoints
from slipplan.errors import ProblemError
from slipplan.problem import Problem
from slipplan.slipmodel import PathConstraints, path_constraints

__all__ = [
    "Discretisation",
    "discretise",
    "constraints_at",
    "auto_grid_step",
    "local_spacing",
    "MIN_POINTS",
    "MAX_POINTS",
]

#: Bounds on the number of grid points chosen automatically.
MIN_POINTS = 50
MAX_POINTS = 20000
#: Automatic grid: at most this fraction of the course length per step ...
AUTO_LENGTH_FRACTION = 1.0 / 200.0
#: ... and at most ``AUTO_SCALE_PER_TOL * tol * ell(s)``.
AUTO_SCALE_PER_TOL = 8.0
#: Default relative accuracy of the traversal time.
DEFAULT_GRID_TOLERANCE = 1e-3
#: Stages between two consecutive knots, at least: a piece between two stops needs two
#: so that the profile can rise between them.
MIN_STAGES_PER_PIECE = 2
#: Points of the probe sample that measures how fast the curvature changes.
PROBE_POINTS = 8001


@dataclass(frozen=True)
class Discretisation:
    """A discretised planning problem, shared by every backend.

    Attributes
    ----------
    s : ndarray, shape (N+1,)
        Grid, m.
    right, left : CoursePoints
        Course at the grid points, right limits (start of each stage) and left limits
        (end of each stage).
    start, end : PathConstraints
        Constraints at the right limits (``start.*[i]`` applies to ``(u_i, x_i)``) and
        at the left limits (``end.*[i+1]`` applies to ``(u_i, x_{i+1})``).
    friction_margin : float
        The margin applied to mu_static and the rotational-slip limits.
    servo_ripple : tuple of float
        The factors on the rate terms of the objects' accelerations
        (:func:`slipplan.slipmodel.path_constraints`); ``(1.0,)`` for the plan's own.
    ripple_offset : tuple of float or None
        When each factor applies relative to the middle of its period, s.
    reference_speed : callable or None
        The speed (m -> m/s) that turns ``ripple_offset`` into a distance.
    x_upper : ndarray, shape (N+1,)
        Upper bound of ``x`` at each grid point over both sides, (m/s)^2; 0 where the
        plan must stop.
    stops : tuple of float
        Arc lengths where the plan must come to rest (curvature jumps), m.
    closed : bool
        Whether the course is closed.
    """

    s: np.ndarray
    right: CoursePoints
    left: CoursePoints
    start: PathConstraints
    end: PathConstraints
    friction_margin: float
    x_upper: np.ndarray
    stops: tuple[float, ...]
    closed: bool
    servo_ripple: tuple[float, ...] = (1.0,)
    ripple_offset: tuple[float, ...] | None = None
    reference_speed: object = None

    @property
    def n_stages(self) -> int:
        """N, the number of stages."""
        return len(self.s) - 1

    @property
    def deltas(self) -> np.ndarray:
        """Stage lengths, m, shape (N,)."""
        return np.diff(self.s)


def _knots(course: Course) -> np.ndarray:
    """Arc lengths that must be grid points: ends, curvature jumps, segment joints."""
    L = course.length
    knots = [0.0, L] + [j.s for j in course.curvature_jumps]
    if course.kind == "segments":
        knots += list(np.asarray(course.breakpoints, dtype=float))
    knots = np.unique(np.clip(np.asarray(knots, dtype=float), 0.0, L))
    keep = np.concatenate([[True], np.diff(knots) > 1e-9 * L])
    knots = knots[keep]
    knots[-1] = L
    return knots


def local_spacing(course: Course, tolerance: float = DEFAULT_GRID_TOLERANCE):
    """The automatic grid spacing along the course (see the module docstring).

    Returns
    -------
    s : ndarray
        Probe arc lengths, m.
    spacing : ndarray
        Wanted grid spacing at each probe point, m.
    """
    from scipy.ndimage import maximum_filter1d

    probe = course.sample(PROBE_POINTS)
    rate = np.maximum(np.abs(probe.kappa), np.sqrt(np.abs(probe.dkappa)))
    # Use both one-sided values at jumps, and look a little ahead and behind.
    window = max(3, int(0.01 * PROBE_POINTS) | 1)
    rate = maximum_filter1d(rate, size=window, mode="nearest")
    L = course.length
    with np.errstate(divide="ignore"):
        spacing = np.minimum(L * AUTO_LENGTH_FRACTION, AUTO_SCALE_PER_TOL * tolerance / rate)
    return probe.s, spacing


def auto_grid_step(course: Course, tolerance: float = DEFAULT_GRID_TOLERANCE) -> float:
    """The smallest spacing of the automatic grid, m."""
    return float(np.min(local_spacing(course, tolerance)[1]))


def _build_grid(
    course: Course, step: float | None, n_points: int | None, tolerance: float
) -> np.ndarray:
    L = course.length
    knots = _knots(course)
    if n_points is not None or step is not None:
        if n_points is not None:
            step = L / max(n_points - 1, 1)
        pieces = []
        for a, b in zip(knots[:-1], knots[1:], strict=True):
            n = max(MIN_STAGES_PER_PIECE, math.ceil((b - a) / step - 1e-9))
            pieces.append(np.linspace(a, b, n + 1)[:-1])
        pieces.append(np.array([L]))
        return np.concatenate(pieces)
    s_probe, spacing = local_spacing(course, tolerance)
    density = 1.0 / spacing
    # cumulative number of stages along the course (trapezoid rule on the probe)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (density[1:] + density[:-1]) * np.diff(s_probe))])
    total = cum[-1]
    scale = 1.0
    if total + 1 < MIN_POINTS:
        scale = (MIN_POINTS - 1) / total
    elif total + 1 > MAX_POINTS:
        scale = (MAX_POINTS - 1) / total
    cum = cum * scale
    pieces = []
    for a, b in zip(knots[:-1], knots[1:], strict=True):
        ca, cb = np.interp([a, b], s_probe, cum)
        n = max(MIN_STAGES_PER_PIECE, math.ceil(cb - ca - 1e-9))
        targets = np.linspace(ca, cb, n + 1)[:-1]
        pts = np.interp(targets, cum, s_probe)
        pts[0] = a
        pieces.append(pts)
    pieces.append(np.array([L]))
    return np.concatenate(pieces)


def _jump_matters(problem: Problem) -> bool:
    """Whether an infinite yaw acceleration at a curvature jump violates a constraint."""
    if math.isfinite(problem.robot.max_wheel_accel):
        return True
    for obj in problem.objects:
        if obj.has_footprint or np.any(obj.points != 0.0):
            return True
    return False


def discretise(
    problem: Problem,
    *,
    grid_step: float | None = None,
    grid_points: int | None = None,
    grid_tolerance: float | None = None,
    friction_margin: float | None = None,
    servo_ripple: tuple[float, ...] = (1.0,),
    ripple_offset: tuple[float, ...] | None = None,
    reference_speed=None,
    grid: np.ndarray | None = None,
) -> Discretisation:
    """Build the grid and every stage constraint of ``problem``.

    Parameters
    ----------
    problem : Problem
    grid : ndarray, optional
        The grid itself, m (sorted; the course's ends, jumps and joints are added);
        overrides the other grid options.
    grid_step : float, optional
        Largest grid spacing, m; default from ``problem.plan`` or automatic.
    grid_points : int, optional
        Number of grid points (overrides ``grid_step``).
    grid_tolerance : float, optional
        Wanted relative accuracy of the traversal time for the automatic grid; default
        ``problem.plan.grid_tolerance``.
    friction_margin : float, optional
        Default ``problem.plan.friction_margin``.
    servo_ripple : tuple of float, optional
        Factors on the rate terms of the objects' accelerations, imposed one by one
        (:func:`slipplan.slipmodel.servo_ripple`); default ``(1.0,)``, the plan's own.
    ripple_offset : tuple of float, optional
        One per factor: when, relative to the middle of its control period, the instant
        the factor applies at comes, s (the period's start, ``-h/2``, for r; its end,
        ``+h/2``, for ``r exp(-h/tau)``): each grid point stands for a period's middle,
        and the factor's steady terms are taken that far away
        (``steady_points`` of :func:`slipplan.slipmodel.path_constraints`). Needs
        ``reference_speed``; default: all at the point itself.
    reference_speed : callable, optional
        ``s (m) -> v (m/s)``: the speed that turns ``ripple_offset`` into a distance, for
        example a previous plan's ``speed_at``.

    Raises
    ------
    ProblemError
        If the course has a curvature jump that matters and ``plan.curvature_jump`` is
        ``"error"``.
    """
    settings = problem.plan
    if grid_step is None and grid_points is None:
        grid_step, grid_points = settings.grid_step, settings.grid_points
    if friction_margin is None:
        friction_margin = settings.friction_margin
    if grid_tolerance is None:
        grid_tolerance = settings.grid_tolerance
    course = problem.course
    if grid is not None:
        L = course.length
        s = np.unique(np.clip(np.concatenate([np.asarray(grid, dtype=float), _knots(course)]),
                              0.0, L))
    else:
        s = _build_grid(course, grid_step, grid_points, grid_tolerance)
    right, left = course.evaluate(s, side=1), course.evaluate(s, side=-1)
    servo_ripple = tuple(float(r) for r in servo_ripple)
    if reference_speed is None:
        ripple_offset = None
    options = (float(friction_margin), servo_ripple, ripple_offset, reference_speed)
    start = _constraints(problem, right, *options, side=1)
    end = _constraints(problem, left, *options, side=-1)
    x_upper = np.minimum(start.x_upper, end.x_upper)
    stops: list[float] = []
    jumps = course.curvature_jumps
    if jumps and _jump_matters(problem):
        if settings.curvature_jump == "error":
            j = jumps[0]
            raise ProblemError(
                f"the curvature jumps at s = {j.s:.4g} m (from {j.kappa_before:.4g} to "
                f"{j.kappa_after:.4g} 1/m): an object off the reference point would feel an "
                "infinite yaw acceleration there. Join the pieces with a clothoid segment, "
                "or set plan.curvature_jump = 'stop' to stop at the jump",
                problem.source,
                "course",
            )
        for j in jumps:
            idx = int(np.argmin(np.abs(s - j.s)))
            x_upper[idx] = 0.0
            if course.closed and idx == 0:
                x_upper[-1] = 0.0
            stops.append(float(s[idx]))
    return Discretisation(
        s=s,
        right=right,
        left=left,
        start=start,
        end=end,
        friction_margin=float(friction_margin),
        x_upper=x_upper,
        stops=tuple(stops),
        closed=course.closed,
        servo_ripple=servo_ripple,
        ripple_offset=ripple_offset,
        reference_speed=reference_speed,
    )


def _constraints(
    problem: Problem, pts: CoursePoints, friction_margin, servo_ripple, ripple_offset,
    reference_speed, side: int,
) -> PathConstraints:
    """Every constraint at the course points ``pts`` (one side of each), with the options."""
    course = problem.course
    steady = None
    if ripple_offset is not None:
        s = np.asarray(pts.s, dtype=float)
        speed = np.asarray(reference_speed(s), dtype=float)
        steady = []
        for offset in ripple_offset:
            delta = offset * speed
            shifted = s + delta
            if not course.closed:
                shifted = np.clip(shifted, 0.0, course.length)
                delta = shifted - s
            there = course.evaluate(shifted, side=side)
            steady.append((there.kappa, there.dkappa, delta))
    return path_constraints(
        pts.kappa, pts.dkappa, problem.robot, problem.objects, problem.g, friction_margin,
        servo_ripple, steady,
    )


def constraints_at(problem: Problem, disc: Discretisation, s, side: int = 1) -> PathConstraints:
    """The constraints of ``disc`` (its margin, ripple and offsets) at any arc lengths.

    For checking a plan between its grid points, for example at each stage's middle.

    Parameters
    ----------
    problem : Problem
        The problem ``disc`` was made for.
    disc : Discretisation
    s : array_like
        Arc lengths, m.
    side : {1, -1}
        Right or left limits at curvature jumps.
    """
    pts = problem.course.evaluate(np.asarray(s, dtype=float), side=side)
    return _constraints(
        problem, pts, disc.friction_margin, disc.servo_ripple, disc.ripple_offset,
        disc.reference_speed, side,
    )
