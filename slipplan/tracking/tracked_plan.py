"""The plan the ``plan`` controller tracks: planned for the robot that drives it.

``slipplan plan`` plans the course for an ideal robot. The robot of ``[tracking]``
differs from it in two predictable ways, and :func:`tracked_plans` budgets each exactly
where it acts, instead of a blanket factor on mu:

1. **Servo ripple within a control period.** The ``plan`` controller inverts the wheel
   servos (:mod:`slipplan.tracking.actuation`): each control period ends exactly at the
   plan's speed, so the *mean* accelerations are the plan's, but a first-order servo
   under a held command accelerates at r times the mean at the start of the period and
   ``r exp(-h/tau)`` times at its end (:func:`slipplan.slipmodel.servo_ripple`, 1.103
   and 0.903 at h = 10 ms, tau = 50 ms). That scales the rate terms of each object's
   acceleration (path acceleration and yaw acceleration), not the centripetal ones, so
   the plan imposes each friction and tipping constraint at both factors
   (:func:`slipplan.slipmodel.path_constraints`): a steady bend pays nothing, a
   friction-limited straight pays a factor sqrt(r) in time. That budget holds while
   neither wheel saturates within a period, so the plan's mean wheel acceleration is at
   most the saturation (``servo_max_accel``, default the robot's ``max_wheel_accel``)
   over r, and the peak ``r a`` at most ``max_wheel_accel`` (:func:`actuated_problem`).
2. **The guidance's own path.** The robot drives the guidance arcs, which anticipate,
   cut and settle around every bend; the objects feel that path's curvature and
   curvature rate. With ``plan_path = "driven"`` (default) the plan is made on the path
   the loop drives (:class:`~slipplan.tracking.driven_path.DrivenPath`), predicted by
   driving the closed loop once without the load, without the limiter and without
   measurement noise (none of which change the robot's motion in a run that tracks
   well), at the speed of the current plan; the new plan's speed changes that path a
   little (the distance covered in one control period, and a speed-scheduled
   look-ahead), so the prediction is repeated until the path's curvature changes by
   less than :data:`PATH_TOLERANCE` of its largest value (at most
   :data:`PATH_ITERATIONS` predictions). A speed-scheduled look-ahead is scheduled on
   the planned speed the path was predicted with (:func:`lookahead_schedule`). The
   path is interpolated through the dry run's own samples, one per control period
   (:func:`~slipplan.tracking.driven_path.thin_samples`).

   Not modelled: where the run's control instants fall. The run's speed differs from
   the prediction's by the last prediction's change, which moves its control instants
   along the path by up to a whole period, so a period that straddles a sharp bend of
   the guidance's curvature rate (a course joint fed forward by the ``"course"``
   guidance; the projection racing round the inside of a bend at a large cross-track)
   feels a mean curvature rate between the two sides', not the prediction's. Measured:
   1 slip event at a look-ahead of 0.4 m on paper_round (cross-track 240 mm), and with
   the ``"course"`` guidance at the default 10 ms period on a line into a clothoid. A
   budget for it would impose each constraint at both ends of the band of curvature
   rates a period can see there, which the planner does not offer.

A tracking margin on mu (``[tracking].plan_friction_margin``) is still available for
what a model cannot know (friction that varies, pose noise), and is reported as the
run's ``tracking_margin``; it defaults to 1.0.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from slipplan import limits as lim
from slipplan import slipmodel as sm
from slipplan.course import Course
from slipplan.errors import InfeasibleError, ProblemError, SolverError
from slipplan.margins import plan_margins
from slipplan.planning.discretisation import ServoBudget
from slipplan.problem import Problem, TrackingSettings
from slipplan.tracking.controllers import TrackedPlans
from slipplan.tracking.driven_path import (
    DrivenPath,
    PathMap,
    SpeedSchedule,
    thin_samples,
)

__all__ = [
    "PATH_ITERATIONS",
    "PATH_TOLERANCE",
    "PATH_SPACING",
    "SCHEDULE_UPDATES",
    "WHEEL_HEADROOM",
    "SCHEDULE_WINDOW",
    "actuated_problem",
    "lookahead_schedule",
    "midpoint_utilisation",
    "nominal_plans",
    "predict_driven_paths",
    "reference_plans",
    "tracked_plan_csv",
    "tracked_plans",
]

#: Fraction of a saturating servo's acceleration the tracked plan leaves the inverted
#: servo for corrections (see actuated_problem).
WHEEL_HEADROOM = 0.02
#: Extra friction margin of the tracked plans of a backend with exact friction circles
#: (``Backend.exact``): TOPP-RA's inscribed 64-gons give away up to cos(pi/64), 0.12 % of
#: the budget, which absorbs the part of a control period that straddles two stages of
#: different acceleration; an exact backend's stage accelerations step from stage to
#: stage at the limit (measured with CasADi: up to 0.1 % over the plan in such a
#: period), so its tracked plans keep the same 0.12 %.
EXACT_CIRCLE_MARGIN = 1.0 / math.cos(math.pi / 64)
#: The backend of the plans made while predicting the driven path (when the problem has
#: no constraints between stages, which only some backends impose): the native one, the
#: fastest (and exact; TOPP-RA's polygons and its import of scipy and matplotlib cost
#: about a second of every ``slipplan simulate`` before).
PREDICTION_BACKEND = "native"
#: Largest number of driven-path predictions.
PATH_ITERATIONS = 5
#: Predictions over which a speed-scheduled look-ahead's schedule follows the plans.
SCHEDULE_UPDATES = 2
#: The prediction stops when the path's curvature changes by less than this fraction of
#: its largest value from one prediction to the next.
PATH_TOLERANCE = 1e-3
#: Points of the progress grid on which two predictions are compared.
_CHANGE_POINTS = 2000
#: Least spacing of the driven path's curvature samples, m. The path is interpolated
#: through the dry run's own samples, one per control period (thin_samples), so that its
#: curvature rate is the one the robot drives between two control instants; only where
#: the robot is slow do the samples crowd, and there one is kept every PATH_SPACING.
PATH_SPACING = 1e-4
#: A speed-scheduled look-ahead is scheduled on the planned speed averaged over this
#: many look-aheads L0 of progress (see lookahead_schedule).
SCHEDULE_WINDOW = 1.0
#: Spacing of the look-ahead schedule's samples, m, and their least number.
_SCHEDULE_STEP = 0.005
_SCHEDULE_MIN_POINTS = 50
#: A stage is split when its middle exceeds a constraint by more than this ...
MIDPOINT_TOLERANCE = 1e-5
#: ... at most this many times over.
REFINE_ROUNDS = 3
REFINE_ROUNDS_DEFAULT = REFINE_ROUNDS
#: Relative back-off from the fastest reachable end speed of a first lap (the reachable
#: set's top is that of the grid points, and a backend's own passes may trim it by a hair).
_END_BACKOFF = 1e-4
#: Progress past the seam over which a closed course's first-lap path is sampled, m.
_SEAM_OVERLAP = 0.05
#: Halvings of the bisection for the first lap's end speed when the reach fails.
_END_BISECTIONS = 6
#: Friction scale of the dry run's objects: enough that nothing slips.
_DRY_FRICTION = 1e6
#: Speed under which the driven curvature is taken from the guidance command rather
#: than from yaw rate over speed, m/s.
_SLOW = 1e-3


def actuated_problem(problem: Problem, settings: TrackingSettings) -> Problem:
    """``problem`` with the wheel-acceleration limit the servo lets the plan use.

    The plan's wheel-acceleration rows bound the mean acceleration over a control period.
    A servo that saturates at ``a_sat`` (``servo_max_accel``, else the robot's
    ``max_wheel_accel``) delivers any mean up to ``a_sat`` without ever exceeding it, so:

    - saturation at or below ``max_wheel_accel`` (by default the servo saturates at the
      robot's ``max_wheel_accel``): the plan may use a mean of ``a_sat`` less
      :data:`WHEEL_HEADROOM`, divided by the servo ripple r when the plan budgets the
      ripple (``plan_servo_ripple``), so that the servo's peak at the start of a period,
      r times the mean, stays under its saturation. A wheel that saturates within a
      period accelerates flatter than the exponential, the other wheel does not, and the
      two no longer share one ripple factor: the object's rate terms (path and yaw
      acceleration) then turn away from the plan's, which the ripple budget of the
      friction constraints does not cover (measured: 0.07 % over mu_s on a figure eight
      where a bend's friction and wheel limits meet). A plan that rides the saturation
      exactly also leaves the inverted servo nothing to correct with: a wheel a hair
      behind its plan stays behind, the two wheels saturate unlike the plan's and bend
      the path, and a robot left above a profile that brakes at the wheel limit cannot
      get back under it;
    - saturation above ``max_wheel_accel`` (an explicit, faster ``servo_max_accel``): the
      servo's peak, r times the mean, must stay within the wheel limit, so the mean may
      be ``max_wheel_accel / r`` (at most ``a_sat``).

    The limit is not clamped: a servo that leaves the plan less than the least wheel
    acceleration a problem may state (:data:`slipplan.limits.ACCEL_MIN`, 1e-3 m/s^2) is
    refused, naming the key that sets the limit (raising the mean over what the servo
    delivers with its headroom would bring back the saturation described above).

    Parameters
    ----------
    problem : Problem
    settings : TrackingSettings

    Returns
    -------
    Problem
        ``problem`` itself when nothing changes.

    Raises
    ------
    ProblemError
        If the limit is under :data:`slipplan.limits.ACCEL_MIN`; the message names the
        key (``robot.max_wheel_accel`` or ``tracking.servo_max_accel``), its value, the
        limit it leaves and, when one exists, the least value of that key that works.
    """
    robot = problem.robot
    a_sat = settings.servo_max_accel
    from_servo = math.isfinite(a_sat)
    if not from_servo:
        a_sat = robot.max_wheel_accel
    if not math.isfinite(a_sat):
        return problem
    r, _ = sm.servo_ripple(settings.control_period, settings.servo_time_constant)
    limit = _wheel_accel_limit(a_sat, robot.max_wheel_accel, r, settings.plan_servo_ripple)
    if limit < lim.ACCEL_MIN:
        raise _wheel_accel_error(problem, settings, a_sat, from_servo, r, limit)
    return problem.with_robot(max_wheel_accel=limit)


def _wheel_accel_limit(a_sat: float, max_wheel_accel: float, r: float, budget: bool) -> float:
    """The plan's mean wheel-acceleration limit, m/s^2 (:func:`actuated_problem`), of a
    servo saturating at ``a_sat`` with ripple ``r`` (budgeted or not) on wheels limited
    to ``max_wheel_accel``."""
    if a_sat <= max_wheel_accel:
        return a_sat * (1.0 - WHEEL_HEADROOM) / (r if budget else 1.0)
    return min(a_sat * (1.0 - WHEEL_HEADROOM), max_wheel_accel / r)


def _wheel_accel_error(
    problem: Problem,
    settings: TrackingSettings,
    a_sat: float,
    from_servo: bool,
    r: float,
    limit: float,
) -> ProblemError:
    """The refusal of :func:`actuated_problem`: a limit under ``ACCEL_MIN``, naming the
    key that binds it and, when changing that key alone can, the least value that works."""
    mwa, budget = problem.robot.max_wheel_accel, settings.plan_servo_ripple
    head = 1.0 - WHEEL_HEADROOM
    if a_sat <= mwa:  # the saturation binds, with the headroom (and the ripple if budgeted)
        key = "tracking.servo_max_accel" if from_servo else "robot.max_wheel_accel"
        least = lim.ACCEL_MIN * (r if budget else 1.0) / head
        how = f"a {WHEEL_HEADROOM:.0%} headroom" + (" and the servo ripple" if budget else "")
    elif a_sat * head <= mwa / r:  # a faster servo's own saturation binds
        key, least = "tracking.servo_max_accel", lim.ACCEL_MIN / head
        how = f"a {WHEEL_HEADROOM:.0%} headroom"
    else:  # the servo's peak, r times the mean, binds at the wheel limit
        key, least, how = "robot.max_wheel_accel", lim.ACCEL_MIN * r, "the servo ripple"
    value = a_sat if key == "tracking.servo_max_accel" else mwa
    least *= 1.0 + 1e-9
    if key == "tracking.servo_max_accel":
        works = _wheel_accel_limit(least, mwa, r, budget) >= lim.ACCEL_MIN
    else:
        a_new = a_sat if from_servo else least  # unset, the saturation follows the wheels
        works = _wheel_accel_limit(a_new, least, r, budget) >= lim.ACCEL_MIN
    if "ripple" in how:
        how += (
            f" {r:.4g} of tracking.control_period = {settings.control_period:g} s and "
            f"servo_time_constant = {settings.servo_time_constant:g} s"
        )
    hint = f"; the plan controller needs {key} >= {least:.4g} m/s^2" if works else ""
    message = (
        f"{value:g} m/s^2 leaves the plan that the plan controller tracks a mean wheel "
        f"acceleration of {limit:.4g} m/s^2 after {how}, under the least a plan may use "
        f"({lim.ACCEL_MIN:g} m/s^2){hint}"
    )
    return ProblemError(message, problem.source, key)


def _on_path(problem: Problem, path: Course | None) -> Problem:
    """``problem`` planned on ``path`` (None: its own course).

    The tracking settings go back to their defaults (a planning problem has no guidance
    of its own: ``"paper"`` guidance needs a graph that a driven path has not), and the
    end speeds and periodicity to theirs (each plan sets its own).
    """
    if path is None:
        return problem
    return problem.replace(
        course=path,
        tracking=TrackingSettings(),
        plan=problem.plan.replace(v_start=None, v_end=None, periodic=None),
    )


def nominal_plans(problem: Problem, backend: str | None = None):
    """The plans a run is compared with: the course, ``[plan]``'s margin, no actuation.

    Open course: what ``slipplan plan`` prints, from ``[plan] v_start`` to ``v_end``
    (default rest to rest; a run starts and ends at those speeds). Closed course: the
    periodic lap and the standing-start lap from ``v_start`` (default rest) into its
    seam speed. Either way the file's own plan (:func:`slipplan.validation.validate`)
    is made first, so that a run refuses what ``slipplan plan`` refuses.

    Parameters
    ----------
    problem : Problem
    backend : str, optional
        Default ``[plan] backend``.

    Returns
    -------
    first, periodic : Plan, Plan or None
    """
    from slipplan.planning import plan
    from slipplan.validation import start_speed, validate

    own = validate(problem, backend)
    if problem.course.closed:
        periodic = own if own.periodic else plan(problem, backend, periodic=True,
                                                  v_start=None, v_end=None)
        first = _standing_start(problem, backend, float(periodic.v[0]),
                                v_start=start_speed(problem))
        return first, periodic
    return own, None


def reference_plans(problem: Problem, backend: str | None = None) -> TrackedPlans:
    """The nominal plans alone (:func:`nominal_plans`), as the plans of a run.

    What a run of a controller that tracks no plan is compared with (``greedy``,
    ``curvature``): it costs one or two plans, not the predictions of
    :func:`tracked_plans`. A ``plan`` run given these tracks the nominal plan on the
    course itself.
    """
    first, periodic = nominal_plans(problem, backend)
    return TrackedPlans(
        first=first,
        periodic=periodic,
        friction_margin=plan_margins(problem)[0],
        nominal_first=first,
        nominal_periodic=periodic,
    )


def _standing_start(problem: Problem, backend: str | None, seam: float,
                    v_start: float = 0.0, **options):
    """The first lap(s) from ``v_start`` (m/s, default rest) into the periodic lap's seam
    speed, or as close as allowed.

    When the seam speed cannot be reached at the end (a driven path's first plan ends
    on the second lap, whose end differs from the periodic lap's seam in its last
    grid points), the end speed is the fastest the path reaches, a hair less than the
    seam speed; the ``plan`` controller then joins the periodic plan from below, within
    the plan's own limits.
    """
    from slipplan.planning.discretisation import discretise
    from slipplan.planning.native_backend import max_end_speed

    try:
        return _plan_holding_between(
            problem, backend, v_start=v_start, v_end=seam, periodic=False, **options
        )
    except (InfeasibleError, SolverError):
        settings = problem.plan.replace(
            friction_margin=options.get("friction_margin", plan_margins(problem)[0])
        )
        disc = discretise(problem, settings, servo=options.get("servo"), grid=options.get("grid"))
        reach = max_end_speed(disc, v_start)
        v_end = min(seam, reach) * (1.0 - _END_BACKOFF)
        try:
            return _plan_holding_between(
                problem, backend, v_start=v_start, v_end=v_end, periodic=False, **options
            )
        except (InfeasibleError, SolverError):
            # The reach is that of the grid points; the planner's check inside the
            # stages can tighten the last stages below it (a sharp bend of the driven
            # path's curvature rate there): bisect for the fastest end it holds.
            return _fastest_end(problem, backend, v_end, options, v_start)


def _fastest_end(problem: Problem, backend: str | None, high: float, options: dict,
                 v_start: float = 0.0):
    """The first lap ending at the fastest speed under ``high`` (m/s) that the planner
    holds, to within :data:`_END_BISECTIONS` halvings (ending at rest always holds)."""
    best = _plan_holding_between(
        problem, backend, v_start=v_start, v_end=0.0, periodic=False, **options
    )
    low = 0.0
    for _ in range(_END_BISECTIONS):
        mid = 0.5 * (low + high)
        try:
            best = _plan_holding_between(
                problem, backend, v_start=v_start, v_end=mid, periodic=False, **options
            )
            low = mid
        except (InfeasibleError, SolverError):
            high = mid
    return best


def midpoint_utilisation(plan) -> np.ndarray:
    """The largest utilisation of any of the plan's constraints at each stage's middle.

    A plan holds its constraints at its grid points; between them the course's curvature
    (and its rate) changes while the stage's acceleration is constant, so they can be
    exceeded a little. With ``x`` linear in s over a stage, the middle has
    ``x = (x_i + x_{i+1}) / 2``; the constraints there are those of the plan's own
    discretisation (:func:`slipplan.planning.discretisation.constraints_at`).

    Returns
    -------
    ndarray, shape (N,)
        Dimensionless (1 = at the limit), exact friction circles.
    """
    from slipplan.planning.discretisation import constraints_at

    disc = plan.discretisation
    s = disc.s
    x = plan.v**2
    u = np.diff(x) / (2.0 * np.diff(s))
    middle = 0.5 * (s[:-1] + s[1:])
    cones, rows, _ = constraints_at(plan.problem, disc, middle).utilisation(
        u, 0.5 * (x[:-1] + x[1:])
    )
    util = np.zeros(len(middle))
    if cones.size:
        util = np.maximum(util, cones.max(axis=1))
    if rows.size:
        util = np.maximum(util, rows.max(axis=1))
    return util


def _plan_holding_between(
    problem: Problem, backend: str | None, rounds: int = REFINE_ROUNDS_DEFAULT, **options
):
    """:func:`slipplan.plan`, with its grid split where a stage's middle exceeds a limit.

    The stages whose middle exceeds a constraint (:func:`midpoint_utilisation`) are
    split in two and the plan is made again, up to ``rounds`` times: the tracked plan is
    driven exactly, so what it promises between its grid points counts.
    """
    from slipplan.planning import plan

    result = plan(problem, backend, **options)
    for _ in range(rounds):
        over = np.flatnonzero(midpoint_utilisation(result) > 1.0 + MIDPOINT_TOLERANCE)
        if not over.size:
            break
        s = result.s
        grid = np.sort(np.concatenate([s, 0.5 * (s[over] + s[over + 1])]))
        result = plan(problem, backend, **{**options, "grid": grid})
    return result


@dataclasses.dataclass(frozen=True)
class _SpeedOf:
    """``s -> v`` of a pair of plans, the periodic lap continuing after the first plan.

    The plans were made on another path (the previous prediction's), a little longer or
    shorter than the one planned now: past the first plan's end, without a periodic lap,
    its final speed holds.
    """

    first: object
    periodic: object

    def __call__(self, s):
        s = np.asarray(s, dtype=float)
        end = float(self.first.s[-1])
        first = self.first.speed_at(np.clip(s, 0.0, end))
        if self.periodic is None:
            return first
        return np.where(s <= end, first, self.periodic.speed_at(np.maximum(s - end, 0.0)))


def _plans_on(
    problem: Problem,
    backend: str | None,
    margin: float,
    ripple: tuple[float, ...],
    period: float,
    reference: tuple,
    first_path=None,
    periodic_path=None,
    grids: tuple = (None, None),
    rounds: int = REFINE_ROUNDS,
):
    """Tracked plans on the given paths (None: the course itself), on given grids if any.

    ``rounds``: how many times a plan's grid may be split where it exceeds a constraint
    between its grid points (:func:`_plan_holding_between`).

    ``reference`` is the (first, periodic) pair of plans whose speed places the instant
    each ripple factor applies at, half a control period before (r, the period's start)
    or after (``r exp(-h/tau)``, its end) each point, which stands for the middle of a
    period.
    """

    from slipplan.validation import end_speed, start_speed

    def servo(speed) -> ServoBudget:
        if len(ripple) == 2:
            return ServoBudget(ripple, (-0.5 * period, 0.5 * period), speed)
        return ServoBudget(ripple)

    options = {"friction_margin": margin, "rounds": rounds}
    first_options = dict(options, servo=servo(_SpeedOf(*reference)), grid=grids[0])
    if problem.course.closed:
        lap = _on_path(problem, periodic_path)
        lap_options = dict(options, servo=servo(reference[1].speed_at), grid=grids[1])
        periodic = _plan_holding_between(
            lap, backend, periodic=True, v_start=None, v_end=None, **lap_options
        )
        start = _on_path(problem, first_path)
        first = _standing_start(start, backend, float(periodic.v[0]),
                                v_start=start_speed(problem), **first_options)
        return first, periodic
    start = _on_path(problem, first_path)
    first = _plan_holding_between(
        start, backend, v_start=start_speed(problem), v_end=end_speed(problem),
        periodic=False, **first_options
    )
    return first, None


def _piece(run, p0: float, p1: float, spacing: float):
    """Driven-path samples over progress ``[p0, p1]`` of a dry run.

    Returns
    -------
    sigma, kappa : ndarray
        The arc length from 0 (m) of the run's samples, one per control instant, thinned
        where they crowd closer than ``spacing`` (:func:`thin_samples`), and the
        curvature at them (1/m).
    path_map : PathMap
        Progress from ``p0`` -> arc length from the piece's start.
    pose : tuple
        The robot's pose at ``p0``.
    """
    x, y, th = run.x, run.y, run.theta
    sigma = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    kc = run.kappa_c
    # With the servo inverted, the curvature at the end of a period is the guidance
    # command of its start; measured as yaw rate over speed wherever the robot moves.
    prev = np.concatenate([kc[:1], kc[:-1]])
    v = run.v
    kappa = np.where(v > _SLOW, run.omega / np.maximum(v, _SLOW), prev)
    progress = np.maximum.accumulate(run.s)
    keep = np.concatenate([[True], np.diff(progress) > 1e-12])
    progress, sigma, kappa = progress[keep], sigma[keep], kappa[keep]
    x, y, th = x[keep], y[keep], th[keep]
    p1 = min(p1, float(progress[-1]))
    s0 = float(np.interp(p0, progress, sigma))
    s1 = float(np.interp(p1, progress, sigma))
    inside = (progress > p0) & (progress < p1)
    sig_piece = np.concatenate([[s0], sigma[inside], [s1]]) - s0
    kap_piece = np.concatenate(
        [[np.interp(p0, progress, kappa)], kappa[inside], [np.interp(p1, progress, kappa)]]
    )
    map_p = np.concatenate([[p0], progress[inside], [p1]]) - p0
    grid, kap = thin_samples(sig_piece, kap_piece, spacing)
    pose = tuple(float(np.interp(p0, progress, c)) for c in (x, y, th))
    return grid, kap, PathMap(map_p, sig_piece), pose


def predict_driven_paths(problem: Problem, settings: TrackingSettings, plans: TrackedPlans):
    """Drive the loop once with ``plans`` and return the path it drove.

    The run is :func:`~slipplan.tracking.simulator.simulate` with the ``plan``
    controller, the limiter off, no measurement noise and no disturbance (the plan
    cannot know of one); on a closed course two laps,
    the first giving the standing-start path, the second the periodic one.

    Returns
    -------
    first_path, first_map, periodic_path, periodic_map
        :class:`DrivenPath` and :class:`PathMap` (the periodic pair None on an open
        course; on a closed one the first path covers both laps), or None if the run
        did not complete.
    """
    from slipplan.tracking.simulator import simulate

    closed = problem.course.closed
    L = problem.course.length
    # The load does not move the robot, so the dry run's objects are made to stick (no
    # stick-slip integration to pay for). A disturbance of the run is not the plan's to
    # know: the dry run drives undisturbed.
    dry = problem.replace(tracking=settings)
    run = simulate(
        dry,
        "plan",
        plans=plans,
        limiter=False,
        pose_noise=0.0,
        heading_noise=0.0,
        sensing="ideal",
        disturbance_time=None,
        friction_scale=_DRY_FRICTION,
        time_limit=None,
        **({"laps": 2} if closed else {}),
    )
    if not run.completed:
        return None
    step = PATH_SPACING
    if not closed:
        grid, kap, first_map, pose = _piece(run, 0.0, float(np.max(run.s)), step)
        return DrivenPath(grid, kap, pose), first_map, None, None
    # The first plan covers the first lap; the periodic lap is the second, which the dry
    # run drives with the periodic plan.
    # The first lap's path runs on a little into the second lap, so that its curvature
    # rate at the seam is the one the robot drives across it (a path cut at the seam
    # would have its end extrapolated from the last samples alone).
    g1, k1, first_map, pose1 = _piece(run, 0.0, L + _SEAM_OVERLAP, step)
    g2, k2, m2, pose2 = _piece(run, L, 2.0 * L, step)
    first = DrivenPath(g1, k1, pose1, length=min(first_map(L), float(g1[-1])))
    lap = DrivenPath(g2, k2, pose2, closed=True)
    return first, first_map, lap, m2


def lookahead_schedule(
    plans: TrackedPlans, problem: Problem, settings: TrackingSettings
) -> SpeedSchedule:
    """The speed that schedules a speed-dependent look-ahead for a run of ``plans``.

    The plans' speed along the course, averaged over :data:`SCHEDULE_WINDOW` look-aheads
    ``L0`` of progress. ``L = L0 + c V^2`` of the measured speed makes the target point
    run along the course at ``V (1 + 2 c dV/dt)``, which jumps wherever the plan
    switches between accelerating and braking; the guidance's curvature rate then
    jumps there too, at a place that moves with every change of the plan. Scheduled on
    the averaged planned speed, L follows the same law (``L0 + c V^2`` to within the
    average), the driven path has no such kinks, and it depends on the plan only as
    much as a constant look-ahead's does.

    On a closed course the average runs on across every seam: over the first lap into
    the periodic lap after it, and over a periodic lap into the next (the average
    wraps round the periodic lap), so that L has no jump at a seam. (An average that
    stopped at the end of the second lap, as it once did, left L a few millimetres off
    there: the driven periodic lap did not close, the seam of its curvature then had a
    step that the plan budgeted as a spike of curvature rate, and a run of more laps
    met a jump of L, and of curvature, at every seam.)

    Returns
    -------
    SpeedSchedule
        Over one course length (open course), or (closed course) the first lap, the
        lap after it and a periodic lap, which repeats.
    """
    from scipy.ndimage import uniform_filter1d

    L = problem.course.length
    closed = problem.course.closed
    per_lap = max(_SCHEDULE_MIN_POINTS, math.ceil(L / _SCHEDULE_STEP))
    laps = 3 if closed else 1
    grid = np.linspace(0.0, laps * L, laps * per_lap + 1)
    speed = np.array([plans.speed_at_progress(float(p), L) for p in grid])
    width = max(1, round(SCHEDULE_WINDOW * settings.lookahead / (grid[1] - grid[0])))
    smooth = uniform_filter1d(speed, size=width, mode="nearest")
    if closed:
        # The third lap: the periodic lap's average wrapped round it, which is the
        # second lap's average near the seam between them, and repeats.
        lap = speed[2 * per_lap : 3 * per_lap]
        smooth[2 * per_lap : 3 * per_lap] = uniform_filter1d(lap, size=width, mode="wrap")
        smooth[-1] = smooth[2 * per_lap]
    return SpeedSchedule(grid, smooth, L if closed else None)


def _path_change(old: TrackedPlans, new: TrackedPlans, length: float) -> float:
    """Largest change of the path's curvature between two predictions, relative.

    Both compared at the same progress along the course, over the first lap and (closed
    course) the periodic lap; relative to the largest curvature.
    """
    grid = np.linspace(0.0, length, _CHANGE_POINTS)
    pairs = [(old.first, old.first_map, new.first, new.first_map)]
    if new.periodic is not None:
        pairs.append((old.periodic, old.periodic_map, new.periodic, new.periodic_map))
    change, scale = 0.0, 0.0
    for a, a_map, b, b_map in pairs:
        ka = a.problem.course.evaluate(
            np.clip([a_map(p) for p in grid], 0.0, a.problem.course.length)
        ).kappa
        kb = b.problem.course.evaluate(
            np.clip([b_map(p) for p in grid], 0.0, b.problem.course.length)
        ).kappa
        change = max(change, float(np.max(np.abs(ka - kb))))
        scale = max(scale, float(np.max(np.abs(kb))))
    return change / scale if scale > 0 else change


def tracked_plans(
    problem: Problem, settings: TrackingSettings | None = None, backend: str | None = None
) -> TrackedPlans:
    """The plans a ``plan`` run tracks, planned for the robot of ``settings``.

    See the module docstring for what is budgeted. ``backend`` is the planner backend
    of the nominal and of the tracked plans (default ``[plan] backend``); the
    driven-path predictions in between plan with :data:`PREDICTION_BACKEND` (the
    native backend, the fastest; the path depends on the plan's speed only through the
    distance of a control period), unless the problem has constraints between stages
    (jerk limits), when they plan with ``backend``. On a driven path an exact backend's
    plans budget :data:`EXACT_CIRCLE_MARGIN` more; where ``backend`` is not the
    predictor, the final plans are solved with it on the last prediction's paths and
    grids. Pass the result to :func:`simulate` as ``plans=``.

    Parameters
    ----------
    problem : Problem
    settings : TrackingSettings, optional
        Default ``problem.tracking``.
    backend : str, optional
        A name of :data:`slipplan.planning.BACKENDS`.

    Returns
    -------
    TrackedPlans
        With the nominal plans (:func:`nominal_plans`) for the comparison.

    Raises
    ------
    InfeasibleError
        If no such plan exists.
    """
    settings = problem.tracking if settings is None else settings
    friction, tipping = plan_margins(problem)
    margin = friction * settings.plan_friction_margin
    # the tracked plans' friction margin is given as a number: keep the tipping one
    problem = problem.with_plan(tipping_margin=tipping)
    ripple = (
        sm.servo_ripple(settings.control_period, settings.servo_time_constant)
        if settings.plan_servo_ripple
        else (1.0,)
    )

    # the file's plan first (slipplan.validation): refused as `slipplan plan` refuses it
    nominal_first, nominal_periodic = nominal_plans(problem, backend)
    robot_problem = actuated_problem(problem, settings)
    backend = nominal_first.backend
    predictor = PREDICTION_BACKEND if nominal_first.discretisation.rates is None else backend
    h = settings.control_period
    reference = (nominal_first, nominal_periodic)
    if settings.plan_path == "course":
        course_backend, course_margin = backend, margin
    else:  # the predictor's plans are the final ones when it is the backend asked for
        course_backend, course_margin = predictor, _exact_margin(margin, predictor)
    first, periodic = _plans_on(robot_problem, course_backend, course_margin, ripple, h,
                                reference)
    common = {
        "friction_margin": course_margin,
        "nominal_first": nominal_first,
        "nominal_periodic": nominal_periodic,
        "servo_ripple": tuple(ripple),
    }
    plans = TrackedPlans(first=first, periodic=periodic, **common)
    if settings.plan_path == "course":
        return plans
    scheduled = settings.lookahead_gain > 0
    schedule = None
    for iteration in range(1, PATH_ITERATIONS + 1):
        # The dry run schedules a speed-dependent look-ahead on the speed of the plans it
        # drives; the plans made on its path keep that schedule (see TrackedPlans). The
        # schedule follows the plans for SCHEDULE_UPDATES predictions and is then held,
        # so that the last predictions converge as for a constant look-ahead.
        if scheduled and iteration <= SCHEDULE_UPDATES:
            schedule = lookahead_schedule(plans, problem, settings)
        plans = dataclasses.replace(plans, lookahead_speed=schedule)
        predicted = predict_driven_paths(problem, settings, plans)
        if predicted is None:
            break
        first_path, first_map, lap_path, lap_map = predicted
        reference = (plans.first, plans.periodic)
        first, periodic = _plans_on(
            robot_problem,
            predictor,
            course_margin,
            ripple,
            h,
            reference,
            first_path,
            lap_path,
        )
        new = TrackedPlans(
            first=first,
            periodic=periodic,
            first_map=first_map,
            periodic_map=lap_map if lap_map is not None else PathMap.identity(),
            path="driven",
            iterations=iteration,
            lookahead_speed=schedule,
            **common,
        )
        change = _path_change(plans, new, problem.course.length) if plans.path == "driven" else 1.0
        plans = new
        held = not scheduled or iteration > SCHEDULE_UPDATES
        if held and change < PATH_TOLERANCE:
            break
    if backend != predictor and plans.path == "driven":
        # The final plans with the wanted backend, on the predicted paths and on the
        # grids the predictor's plans there were refined to (one solve each).
        exact = _exact_margin(margin, backend)
        first, periodic = _plans_on(
            robot_problem,
            backend,
            exact,
            ripple,
            h,
            reference,
            plans.first.problem.course,
            plans.periodic.problem.course if plans.periodic is not None else None,
            grids=(plans.first.s, plans.periodic.s if plans.periodic is not None else None),
            rounds=0,
        )
        plans = dataclasses.replace(plans, first=first, periodic=periodic, friction_margin=exact)
    return plans


def _exact_margin(margin: float, backend: str) -> float:
    """The friction margin of a backend's tracked plans on a driven path: ``margin``,
    times :data:`EXACT_CIRCLE_MARGIN` for a backend with exact friction circles."""
    from slipplan.planning import BACKENDS

    return margin * (EXACT_CIRCLE_MARGIN if BACKENDS[backend].exact else 1.0)


def tracked_plan_csv(plans: TrackedPlans) -> str:
    """The tracked plans as one CSV document (``slipplan simulate --plan-csv``).

    The columns of :meth:`slipplan.Plan.csv_text`, along the plan's own path (the driven
    path: its ``x_m, y_m`` are where the guidance drives, ``s_m`` its arc length). On a
    closed course the standing-start lap, then one periodic lap with time and arc
    length counted on.
    """
    first = plans.first
    if plans.periodic is None:
        return first.csv_text()
    lap = plans.periodic
    cols = lap.columns()
    cols["t_s"] = cols["t_s"] + first.t[-1]
    cols["s_m"] = cols["s_m"] + first.s[-1]
    lines = [first.csv_text().rstrip("\n")]
    data = np.column_stack(list(cols.values()))
    for row, bind in zip(data[1:], lap.binding[1:], strict=True):
        lines.append(",".join(f"{v:.9g}" for v in row) + f",{bind}")
    return "\n".join(lines) + "\n"
