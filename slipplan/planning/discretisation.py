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
curvature changes: measured on the bundled courses it is at most ``0.125 Delta / ell``
with ``ell(s) = 1 / max(|kappa|, sqrt(|kappa'|))`` the local length over which the
curvature changes (``benchmarks/grid_convergence.py`` reruns the measurement). Where
the curvature does not change (lines, arcs) what costs time is a speed ramp that ends
inside a stage: the profile under it is its chord, and a ramp shorter than a stage
costs that stage's time (:func:`ramp_step`, with the ramp length of
:func:`ramp_length`). The grid is therefore non-uniform, with local spacing
``Delta(s) = min(L / 200, ramp_step, 6 tol ell(s))`` (``ell`` smoothed by a running
maximum of its inverse over 1 % of the course), and N is kept within [50, 20000]: the
traversal time is then within ``grid_tolerance`` of the converged optimum on every
course kind (``tests/test_grid_accuracy.py`` against closed forms on lines and arcs and
a converged reference on a sine).

Every curvature jump, and every joint of the course (segment joints, spline knots:
where dkappa/ds jumps), is a grid point, on every grid. ``grid_step`` (m) or
``grid_points`` give a uniform grid instead: each piece between two joints is divided
into equal stages of at most ``grid_step`` (``L / (grid_points - 1)``), so the grid has
at least ``grid_points`` points (more where the joints fall between them), and at least
two stages per piece.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from slipplan.course import PROBE_POINTS, Course, CoursePoints
from slipplan.errors import ProblemError
from slipplan.problem import PlanSettings, Problem
from slipplan.slipmodel import (
    PathConstraints,
    RateConstraints,
    path_constraints,
    rate_constraints,
)

__all__ = [
    "Discretisation",
    "ServoBudget",
    "discretise",
    "jump_matters",
    "constraints_at",
    "auto_grid_step",
    "local_spacing",
    "ramp_length",
    "ramp_step",
    "MIN_POINTS",
    "MAX_POINTS",
]

#: Bounds on the number of grid points chosen automatically.
MIN_POINTS = 50
MAX_POINTS = 20000
#: Automatic grid: at most this fraction of the course length per step ...
AUTO_LENGTH_FRACTION = 1.0 / 200.0
#: ... and at most ``AUTO_SCALE_PER_TOL * tol * ell(s)`` (measured error at most
#: ``0.125 Delta / ell``: 0.75 tol, benchmarks/grid_convergence.md).
AUTO_SCALE_PER_TOL = 6.0
#: Default relative accuracy of the traversal time.
DEFAULT_GRID_TOLERANCE = 1e-3
#: Stages between two consecutive knots, at least: a piece between two stops needs two
#: so that the profile can rise between them.
MIN_STAGES_PER_PIECE = 2
#: PROBE_POINTS (imported from :mod:`slipplan.course`): points of the probe sample that
#: measures how fast the curvature changes (:meth:`slipplan.course.Course.probe`).


@dataclass(frozen=True)
class ServoBudget:
    """What the wheel servos do to the objects' accelerations, for the planner to budget.

    A plan made for the ``plan`` controller (:mod:`slipplan.tracking.tracked_plan`)
    imposes each friction and tipping constraint once per ripple factor
    (:func:`slipplan.slipmodel.path_constraints`); ``slipplan plan`` plans without one
    (``factors = (1.0,)``).

    Attributes
    ----------
    factors : tuple of float
        Factors on the rate terms of the objects' accelerations
        (:func:`slipplan.slipmodel.servo_ripple`), dimensionless, each > 0.
    offsets : tuple of float or None
        One per factor: when, relative to the middle of its control period, the instant
        the factor applies at comes, s (the period's start, ``-h/2``, for r; its end,
        ``+h/2``, for ``r exp(-h/tau)``). Each grid point stands for a period's middle,
        and the factor's steady terms are taken that far away (``steady_points`` of
        :func:`slipplan.slipmodel.path_constraints`). None: all at the point itself.
    reference_speed : callable or None
        ``s (m) -> v (m/s)``, vectorised: the speed that turns ``offsets`` into
        distances, for example a previous plan's ``speed_at``. Needed with ``offsets``.
    """

    factors: tuple[float, ...] = (1.0,)
    offsets: tuple[float, ...] | None = None
    reference_speed: Callable[[np.ndarray], np.ndarray] | None = None

    def __post_init__(self) -> None:
        factors = tuple(float(r) for r in self.factors)
        if not factors or not all(math.isfinite(r) and r > 0 for r in factors):
            raise ProblemError(
                f"must be finite factors > 0, got {self.factors!r}", key="servo_ripple"
            )
        object.__setattr__(self, "factors", factors)
        if self.offsets is not None:
            offsets = tuple(float(t) for t in self.offsets)
            if len(offsets) != len(factors) or not all(math.isfinite(t) for t in offsets):
                raise ProblemError(
                    f"must give one finite time (s) per ripple factor, got {self.offsets!r}",
                    key="ripple_offset",
                )
            if self.reference_speed is None:
                raise ProblemError("offsets need a reference speed", key="reference_speed")
            object.__setattr__(self, "offsets", offsets)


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
    v2_upper : ndarray, shape (N+1,)
        Upper bound of ``x`` at each grid point over both sides, (m/s)^2; 0 where the
        plan must stop.
    stops : tuple of float
        Arc lengths where the plan must come to rest (curvature jumps), m.
    closed : bool
        Whether the course is closed.
    rates : RateConstraints or None
        The constraints between consecutive stages (jerk limits), evaluated at the stage
        midpoints; None when the problem has none.
    servo : ServoBudget
        The servo ripple the constraints budget (none by default).
    """

    s: np.ndarray
    right: CoursePoints
    left: CoursePoints
    start: PathConstraints
    end: PathConstraints
    friction_margin: float
    v2_upper: np.ndarray
    stops: tuple[float, ...]
    closed: bool
    rates: RateConstraints | None = None
    servo: ServoBudget = ServoBudget()

    @property
    def n_stages(self) -> int:
        """N, the number of stages."""
        return len(self.s) - 1

    @functools.cached_property
    def deltas(self) -> np.ndarray:
        """Stage lengths, m, shape (N,) (computed once: the grid is fixed)."""
        return np.diff(self.s)


def grid_knots(course: Course) -> np.ndarray:
    """Arc lengths that must be grid points: ends, curvature jumps and every joint.

    The joints (``course.breakpoints``: segment joints, spline knots) are where the
    curvature or its derivative jumps; a stage that straddled one would see only the
    values at its ends.
    """
    cached = course.__dict__.get("_grid_knots")  # a course is immutable: once per course
    if cached is not None:
        return cached
    L = course.length
    knots = [0.0, L] + [j.s for j in course.curvature_jumps]
    knots += list(np.asarray(course.breakpoints, dtype=float))
    knots = np.unique(np.clip(np.asarray(knots, dtype=float), 0.0, L))
    keep = np.concatenate([[True], np.diff(knots) > 1e-9 * L])
    knots = knots[keep]
    knots[-1] = L
    knots.flags.writeable = False
    course.__dict__["_grid_knots"] = knots
    return knots


def ramp_length(problem: Problem, friction_margin: float = 1.0) -> float:
    """The distance over which the robot reaches its top speed on a straight, m.

    ``v_top^2 / (2 a_top)``: ``v_top`` the lower of ``max_speed`` and
    ``max_wheel_speed``, ``a_top`` the largest path acceleration every object and the
    wheels allow on a straight (``mu_static g / friction_margin``, tipping ``g b_x / h``
    or ``g R / h``, ``max_wheel_accel``). Where a ramp ends inside a stage the profile
    under it is linear, and the time that costs is what :func:`ramp_step` bounds.
    """
    robot = problem.robot
    g = problem.g
    limits = [robot.max_wheel_accel]
    for obj in problem.objects:
        limits.append(obj.mu_static * g / friction_margin)
        if obj.can_tip:
            reach = obj.footprint_radius if obj.footprint_radius is not None else obj.footprint[0]
            limits.append(g * reach / obj.height)
    v_top = min(robot.max_speed, robot.max_wheel_speed)
    return float(v_top * v_top / (2.0 * min(limits)))


def ramp_step(length: float, ramp: float, tolerance: float) -> float:
    """The grid step that resolves a speed ramp of length ``ramp`` (m) to ``tolerance``, m.

    A ramp that ends inside a stage of length Delta costs the stage's time, relative to
    the traversal time (about ``L / v_top``), ``Delta^2 / (8 d L)`` per ramp end when
    ``Delta <= d`` (the profile's kink replaced by its chord) and ``(Delta - d) / L``
    when the whole ramp fits in one stage. With two ramp ends the step
    ``min(sqrt(4 tol d L), max(d, tol L / 2))`` keeps the sum under ``tol`` (measured on
    lines: at most 0.3 tol, ``tests/test_grid_accuracy.py``).
    """
    if not ramp > 0 or not math.isfinite(ramp):
        return math.inf if math.isinf(ramp) else tolerance * length / 2.0
    return min(math.sqrt(4.0 * tolerance * ramp * length), max(ramp, tolerance * length / 2.0))


def local_spacing(
    course: Course, tolerance: float = DEFAULT_GRID_TOLERANCE, ramp: float = math.inf
):
    """The automatic grid spacing along the course (see the module docstring).

    Parameters
    ----------
    course : Course
    tolerance : float
        Wanted relative accuracy of the traversal time.
    ramp : float, optional
        The length of the robot's speed ramps on a straight (:func:`ramp_length`), m;
        default none (infinite).

    Returns
    -------
    s : ndarray
        Probe arc lengths, m.
    spacing : ndarray
        Wanted grid spacing at each probe point, m.
    """
    probe = course.probe()
    rate = np.maximum(np.abs(probe.kappa), np.sqrt(np.abs(probe.dkappa)))
    # Use both one-sided values at jumps, and look a little ahead and behind.
    window = max(3, int(0.01 * PROBE_POINTS) | 1)
    rate = _running_max(rate, window)
    L = course.length
    cap = min(L * AUTO_LENGTH_FRACTION, ramp_step(L, ramp, tolerance))
    with np.errstate(divide="ignore"):
        spacing = np.minimum(cap, AUTO_SCALE_PER_TOL * tolerance / rate)
    return probe.s, spacing


def _running_max(x: np.ndarray, window: int) -> np.ndarray:
    """The largest value within ``window // 2`` samples either side (edges repeated), as
    scipy.ndimage.maximum_filter1d(mode="nearest") for an odd window, whose import costs
    a one-shot command more than the whole plan."""
    half = window // 2
    padded = np.concatenate([np.full(half, x[0]), x, np.full(half, x[-1])])
    return np.lib.stride_tricks.sliding_window_view(padded, window).max(axis=1)


def auto_grid_step(
    course: Course, tolerance: float = DEFAULT_GRID_TOLERANCE, ramp: float = math.inf
) -> float:
    """The smallest spacing of the automatic grid, m."""
    return float(np.min(local_spacing(course, tolerance, ramp)[1]))


def _build_grid(
    course: Course, step: float | None, n_points: int | None, tolerance: float,
    ramp: float = math.inf,
) -> np.ndarray:
    L = course.length
    knots = grid_knots(course)
    if n_points is not None or step is not None:
        if n_points is not None:
            step = L / max(n_points - 1, 1)
        pieces = []
        for a, b in zip(knots[:-1], knots[1:], strict=True):
            n = max(MIN_STAGES_PER_PIECE, math.ceil((b - a) / step - 1e-9))
            # np.linspace(a, b, n + 1)[:-1] (the same operations), without its overhead
            pieces.append(np.arange(n, dtype=float) * ((b - a) / n) + a)
        pieces.append(np.array([L]))
        return np.concatenate(pieces)
    s_probe, spacing = local_spacing(course, tolerance, ramp)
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


def jump_matters(problem: Problem) -> bool:
    """Whether an infinite yaw acceleration at a curvature jump violates a constraint
    (objects off the reference point, footprints, wheel- or yaw-acceleration limits)."""
    return _jump_matters(problem)


def _jump_matters(problem: Problem) -> bool:
    """Whether an infinite yaw acceleration at a curvature jump violates a constraint."""
    if math.isfinite(problem.robot.max_wheel_accel) or math.isfinite(problem.robot.max_yaw_accel):
        return True
    for obj in problem.objects:
        if obj.has_footprint or np.any(obj.points != 0.0):
            return True
    return False


def discretise(
    problem: Problem,
    settings: PlanSettings | None = None,
    *,
    servo: ServoBudget | None = None,
    grid: np.ndarray | None = None,
) -> Discretisation:
    """Build the grid and every stage constraint of ``problem``.

    Parameters
    ----------
    problem : Problem
    settings : PlanSettings, optional
        The grid and margin to use; default ``problem.plan``.
    servo : ServoBudget, optional
        The servo ripple to budget (default none).
    grid : array_like, optional
        The grid itself, m (the course's ends, jumps and joints are added); overrides
        the grid settings.

    The course discretised is ``problem.course`` itself: a jump of it that matters
    is a stop unless ``curvature_jump`` is ``"error"``. ``"blend"`` is applied before,
    by :func:`slipplan.plan`, which discretises the course with its jumps replaced
    (:mod:`slipplan.planning.blend`).

    Raises
    ------
    ProblemError
        If the course has a curvature jump that matters and ``plan.curvature_jump`` is
        ``"error"``.
    """
    from slipplan.margins import plan_margins, with_tipping_margin

    settings = problem.plan if settings is None else settings
    friction_margin, tipping_margin = plan_margins(problem, settings)
    problem = with_tipping_margin(problem, tipping_margin)
    servo = ServoBudget() if servo is None else servo
    course = problem.course
    if grid is not None:
        given = np.asarray(grid, dtype=float)
        if given.ndim != 1 or not np.all(np.isfinite(given)):
            raise ProblemError("must be a 1-d array of finite arc lengths (m)", key="grid")
        s = np.unique(np.clip(np.concatenate([given, grid_knots(course)]), 0.0, course.length))
    else:
        s = _build_grid(course, settings.grid_step, settings.grid_points,
                        settings.grid_tolerance, ramp_length(problem, friction_margin))
    # Left and right limits differ only at the course's joints (and the seam of a closed
    # course): evaluate the course and the constraints once, then the left limits at
    # the grid points next to a joint, and splice them in.
    right = course.evaluate(s, side=1)
    start = _constraints(problem, right, friction_margin, servo, side=1)
    left, end = right, start
    near = _near_joints(course, s)
    differ = near[:0]
    if near.size:
        left_near = course.evaluate(s[near], side=-1)
        differ = np.flatnonzero(
            (left_near.kappa != right.kappa[near]) | (left_near.dkappa != right.dkappa[near])
            | (left_near.theta != right.theta[near])
        )
    if differ.size:
        near = near[differ]
        left_near = CoursePoints(**{
            name: np.asarray(getattr(left_near, name))[differ]
            for name in ("s", "x", "y", "theta", "kappa", "dkappa")
        })
        left = _splice_points(right, near, left_near)
        end = start.splice(
            near, _constraints(problem, left_near, friction_margin, servo, side=-1)
        )
    v2_upper = np.minimum(start.v2_upper, end.v2_upper)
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
            v2_upper[idx] = 0.0
            if course.closed and idx == 0:
                v2_upper[-1] = 0.0
            stops.append(float(s[idx]))
    rates = None
    robot = problem.robot
    if math.isfinite(robot.max_jerk) or math.isfinite(robot.max_wheel_jerk):
        mid = course.evaluate(0.5 * (s[:-1] + s[1:]))
        rates = rate_constraints(mid.kappa, mid.dkappa, robot)
    return Discretisation(
        s=s,
        right=right,
        left=left,
        start=start,
        end=end,
        friction_margin=float(friction_margin),
        v2_upper=v2_upper,
        stops=tuple(stops),
        closed=course.closed,
        rates=rates,
        servo=servo,
    )


def _near_joints(course: Course, s: np.ndarray) -> np.ndarray:
    """Indices of the grid points at or next to a joint, where left limits may differ.

    Elsewhere the course is smooth and its left and right limits are the same. The two
    grid points around every joint are taken, so that a joint that is not exactly a grid
    point (one closer than ``1e-9 L`` to another, merged by :func:`grid_knots`) is covered.
    The ends of an open course are no joints: only one side of each exists, and both
    ``side`` values evaluate it (``tests/test_course.py`` checks that on every course
    type); the seam of a closed course is one.
    """
    joints = grid_knots(course)
    if not course.closed:
        joints = joints[1:-1]
    if not joints.size:
        return np.empty(0, dtype=np.intp)
    i = np.searchsorted(s, joints)
    return np.unique(np.clip(np.concatenate([i - 1, i]), 0, len(s) - 1))


def _splice_points(pts: CoursePoints, index: np.ndarray, other: CoursePoints) -> CoursePoints:
    """``pts`` with the samples at ``index`` replaced by ``other`` (one per index)."""
    fields = {}
    for name in ("s", "x", "y", "theta", "kappa", "dkappa"):
        arr = np.array(getattr(pts, name), dtype=float)
        arr[index] = getattr(other, name)
        fields[name] = arr
    return CoursePoints(**fields)


def _constraints(
    problem: Problem, pts: CoursePoints, friction_margin: float, servo: ServoBudget, side: int
) -> PathConstraints:
    """Every constraint at the course points ``pts`` (one side of each), with ``servo``."""
    course = problem.course
    steady = None
    if servo.offsets is not None:
        s = np.asarray(pts.s, dtype=float)
        speed = np.asarray(servo.reference_speed(s), dtype=float)
        steady = []
        for offset in servo.offsets:
            delta = offset * speed
            shifted = s + delta
            if not course.closed:
                shifted = np.clip(shifted, 0.0, course.length)
                delta = shifted - s
            there = course.evaluate(shifted, side=side)
            steady.append((there.kappa, there.dkappa, delta))
    return path_constraints(
        pts.kappa, pts.dkappa, problem.robot, problem.objects, problem.g, friction_margin,
        servo.factors, steady,
    )


def constraints_at(problem: Problem, disc: Discretisation, s, side: int = 1) -> PathConstraints:
    """The constraints of ``disc`` (its margin and servo budget) at any arc lengths.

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
    return _constraints(problem, pts, disc.friction_margin, disc.servo, side)
