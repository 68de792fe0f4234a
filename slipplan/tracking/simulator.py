"""The closed-loop simulator: controller, wheel servos, robot pose and carried objects.

One run, :func:`simulate`:

- **Controller**, every ``control_period`` (default 10 ms): it measures the pose (with
  optional seeded Gaussian noise on x, y and heading, for dead-reckoning error) and the
  speed (from the wheel encoders, exact), projects the measured position onto the
  course, runs the guidance of Sec. 4 (:mod:`.guidance`), asks the speed command for
  V_0d (:mod:`.controllers`), caps it at the robot's ``max_speed`` and at the speed
  where the outer wheel reaches ``max_wheel_speed``, passes it through the limiter of
  Sec. 5 when the limiter is on (:mod:`.limiter`; its bounds are computed and recorded
  in every run; for the ``plan`` controller it bounds the upper side only, at the start
  of the period), and sends wheel commands by Eq. 22/29. A speed command that inverts
  the servo (``plan``, :mod:`.actuation`) has each wheel sent the command that reaches
  Eq. 22's wheel speed exactly at the end of the period. The robot never reverses: a
  negative speed command is sent as 0.
- **Wheel servos**: each wheel follows its command through a first-order lag with time
  constant ``servo_time_constant`` (default 50 ms), saturated at ``servo_max_accel`` or,
  when that is unset, at the robot's ``max_wheel_accel`` (no saturation if neither is
  set). The lag is integrated exactly over each step.
- **Robot pose**, every ``sim_step`` (default 1 ms): ``V = (v_L + v_R)/2`` and
  ``omega = (v_R - v_L)/T`` (Eq. 1) are the step means of the servo's exact solution,
  and the pose follows Eq. 2 integrated exactly along the arc of the step.
- **Objects**, every ``sim_step``: stick-slip dynamics (:mod:`.objects`) along the
  robot's motion (step-mean acceleration, speed, yaw rate and yaw acceleration).

**Completion.** A run starts from rest at the course's start pose. On an open course
it is complete at the first control instant at which the robot is at rest
(``V <= REST_SPEED``) within ``COMPLETION_RADIUS`` of the end point, having driven at
least the course length less that radius. On a closed course it is complete when the
robot's projected progress reaches ``laps`` course lengths (the crossing time is
interpolated between control instants; lap times likewise); the robot does not stop.
A run that stops elsewhere (the speed command is 0 and the robot is at rest) or
reaches the time limit is reported as not complete, with no completion time.

**Time limit.** ``[tracking].time_limit`` or, by default,
``TIME_LIMIT_FACTOR * tracked + TIME_LIMIT_SLACK`` with ``tracked`` the traversal
time of the tracked plans over the run (:func:`tracked_plans`); when no plan exists,
the distance to drive at ``FALLBACK_SPEED`` plus the slack.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence

import numpy as np

from slipplan import slipmodel as sm
from slipplan.errors import InfeasibleError, ProblemError
from slipplan.problem import Problem, TrackingSettings, tracking_with
from slipplan.tracking.actuation import servo_command, servo_step
from slipplan.tracking.controllers import (
    SPEED_COMMANDS,
    ControlInput,
    PlanCommand,
    TrackedPlans,
)
from slipplan.tracking.guidance import Guidance
from slipplan.tracking.limiter import Limiter, prediction_horizon
from slipplan.tracking.objects import ObjectBank
from slipplan.tracking.run import ObjectTrace, Run
from slipplan.tracking.tracked_plan import tracked_plans

__all__ = [
    "CONTROLLERS",
    "COMPLETION_RADIUS",
    "REST_SPEED",
    "TIME_LIMIT_FACTOR",
    "TIME_LIMIT_SLACK",
    "FALLBACK_SPEED",
    "PROJECTION_WINDOW",
    "PLAN_EPSILON_FRACTION",
    "simulate",
    "compare",
    "tracked_plans",
    "resolve_settings",
]

#: The speed commands, in the order :func:`compare` runs them.
CONTROLLERS = ("plan", "greedy", "curvature")
#: An open-course run is complete when the robot rests within this distance of the end, m
#: (the default goal tolerance of common navigation stacks, Nav2's xy_goal_tolerance; the
#: run reports how far from the end it actually stopped).
COMPLETION_RADIUS = 0.25
#: Speed under which the robot counts as at rest, m/s.
REST_SPEED = 0.005
#: Default time limit: this many times the tracked plans' traversal time ...
TIME_LIMIT_FACTOR = 3.0
#: ... plus this, s.
TIME_LIMIT_SLACK = 10.0
#: Speed used for the default time limit when the problem has no plan, m/s.
FALLBACK_SPEED = 0.05
#: Half-width of the projection search around the previous projection, m.
PROJECTION_WINDOW = 0.5
#: Default epsilon of the ``plan`` controller's safety-net limiter, as a fraction of the
#: lowest mu_static g of the load (see ``TrackingSettings.plan_epsilon``): none, the
#: tracked plan budgets the servo's ripple itself.
PLAN_EPSILON_FRACTION = 0.0
#: Relative tolerance with which control_period must be a multiple of sim_step.
_STEP_RATIO_TOL = 1e-9


# ---------------------------------------------------------------------------
# Settings
# ---------------------------------------------------------------------------
def resolve_settings(problem: Problem, **overrides) -> TrackingSettings:
    """The tracking settings of a run: :func:`slipplan.problem.tracking_with`."""
    return tracking_with(problem, **overrides)


def _true_friction(problem: Problem, scale: float) -> Problem:
    """``problem`` with every object's friction scaled: the contacts the simulator sees."""
    if scale == 1.0:
        return problem
    objects = tuple(
        dataclasses.replace(o, mu_static=o.mu_static * scale, mu_kinetic=o.mu_kinetic * scale)
        for o in problem.objects
    )
    return problem.replace(objects=objects)


# ---------------------------------------------------------------------------
# The run
# ---------------------------------------------------------------------------
def simulate(
    problem: Problem,
    controller: str = "plan",
    *,
    limiter: bool | None = None,
    lookahead: float | None = None,
    laps: int | None = None,
    start_pose: Sequence[float] | None = None,
    plans: TrackedPlans | None = None,
    **tracking,
) -> Run:
    """Drive the course in closed loop and simulate the load.

    Parameters
    ----------
    problem : Problem
    controller : {"plan", "greedy", "curvature"}
        The speed command (:mod:`slipplan.tracking.controllers`).
    limiter : bool, optional
        Switch the limiter of Sec. 5 on or off. Default: the controller's
        (``greedy`` and ``plan``: ``[tracking].limiter``; ``curvature``: off).
    lookahead : float, optional
        L0 of the guidance, m (default ``[tracking].lookahead``).
    laps : int, optional
        Laps on a closed course (default ``[tracking].laps``); an error on an open one.
    start_pose : (x, y, theta), optional
        Start pose, m, m, rad; default the course's start pose.
    plans : TrackedPlans, optional
        Plans computed before by :func:`tracked_plans` with the same settings (saves
        planning again, as :func:`compare` does).
    **tracking
        Overrides of any other ``[tracking]`` key, for example ``stop_time=8.0``,
        ``epsilon=0.0`` or ``d_negative="least_slip"`` (see :func:`resolve_settings`).

    Returns
    -------
    Run

    Raises
    ------
    ProblemError
        For a bad option.
    InfeasibleError
        If the ``plan`` controller is asked for and the problem has no plan.
    """
    if controller not in SPEED_COMMANDS:
        raise ProblemError(
            f"must be one of {', '.join(map(repr, CONTROLLERS))}, got {controller!r}",
            key="controller",
        )
    if limiter is not None and not isinstance(limiter, bool):
        raise ProblemError(f"must be True or False, got {limiter!r}", key="limiter")
    if laps is not None:
        if isinstance(laps, bool) or not isinstance(laps, int) or laps < 1:
            raise ProblemError(f"must be an integer >= 1, got {laps!r}", key="laps")
        if not problem.course.closed:
            raise ProblemError(
                f"laps only apply to a closed course, this one is open (got {laps!r})",
                key="laps",
            )
    if lookahead is not None and (
        isinstance(lookahead, bool)
        or not isinstance(lookahead, (int, float))
        or not math.isfinite(lookahead)
        or lookahead <= 0
    ):
        raise ProblemError(f"must be a finite number > 0, got {lookahead!r}", key="lookahead")
    settings = resolve_settings(problem, lookahead=lookahead, laps=laps, **tracking)
    n_laps = settings.laps if problem.course.closed else 1
    dt_c = settings.control_period
    dt_s = settings.sim_step
    n_sub = round(dt_c / dt_s)
    if n_sub < 1 or abs(n_sub * dt_s - dt_c) > _STEP_RATIO_TOL * dt_c:
        raise ProblemError(
            f"must divide control_period ({dt_c!r} s) into a whole number of steps, got "
            f"{dt_s!r}",
            problem.source,
            "tracking.sim_step",
        )
    if start_pose is not None:
        try:
            good = len(start_pose) == 3 and all(math.isfinite(float(c)) for c in start_pose)
        except (TypeError, ValueError):
            good = False
        if not good:
            raise ProblemError(
                f"must be three finite numbers, got {start_pose!r}", key="start_pose"
            )

    # Built before planning, so that a bad guidance setting fails at once.
    guidance = Guidance(
        problem.course, settings.guidance, settings.lookahead, settings.lookahead_gain
    )
    if plans is None:
        try:
            plans = tracked_plans(problem, settings)
        except InfeasibleError:
            if controller == "plan":
                raise
            plans = None
    reference, reference_lap = _reference_times(plans, n_laps)
    if settings.time_limit is not None:
        time_limit = settings.time_limit
    elif plans is not None:
        time_limit = TIME_LIMIT_FACTOR * plans.tracked_time(n_laps) + TIME_LIMIT_SLACK
    else:
        time_limit = n_laps * problem.course.length / FALLBACK_SPEED + TIME_LIMIT_SLACK

    if controller == "plan":
        command = PlanCommand(problem, settings, plans)
        epsilon = settings.plan_epsilon
        if epsilon is None:
            epsilon = PLAN_EPSILON_FRACTION * min(o.mu_static for o in problem.objects) * problem.g
    else:
        command = SPEED_COMMANDS[controller](problem, settings)
        epsilon = settings.epsilon
    use_limiter = command.default_limiter(settings) if limiter is None else limiter

    wall0 = time.perf_counter()
    return _run(
        problem,
        controller,
        settings,
        guidance,
        command,
        use_limiter,
        epsilon,
        n_laps,
        n_sub,
        time_limit,
        start_pose,
        plans,
        reference,
        reference_lap,
        wall0,
    )


def _reference_times(plans: TrackedPlans | None, laps: int) -> tuple[float | None, float | None]:
    """What a run is compared with: the nominal plans' time over the run and lap, s.

    The nominal plans are those ``slipplan plan`` makes for the file (the course, the
    file's margin, no actuation); plans built without them stand for themselves.
    """
    if plans is None:
        return None, None
    reference = plans.nominal_time(laps)
    if reference is None:
        reference = plans.tracked_time(laps)
    lap = plans.nominal_periodic if plans.nominal_periodic is not None else plans.periodic
    return reference, (lap.traversal_time if lap is not None else None)


def _run(
    problem: Problem,
    controller: str,
    settings: TrackingSettings,
    guidance: Guidance,
    command,
    use_limiter: bool,
    epsilon: float,
    n_laps: int,
    n_sub: int,
    time_limit: float,
    start_pose,
    plans: TrackedPlans | None,
    reference: float | None,
    reference_lap: float | None,
    wall0: float,
) -> Run:
    course = problem.course
    robot = problem.robot
    closed = course.closed
    length = course.length
    tread = robot.tread
    dt_c = settings.control_period
    dt_s = dt_c / n_sub
    tau = settings.servo_time_constant
    a_servo = (
        settings.servo_max_accel
        if math.isfinite(settings.servo_max_accel)
        else robot.max_wheel_accel
    )
    decay = math.exp(-dt_s / tau)
    # A speed command that inverts the servo (``plan``) sends, per wheel, the command
    # that reaches Eq. 29's wheel speed at the end of the period; its Eq. 26 horizon
    # makes the request the acceleration at the start of the period.
    inverts = getattr(command, "inverts_servo", False)
    horizon = command.prediction_horizon() if inverts else prediction_horizon(dt_c, tau)
    # The plan controller's safety net bounds the upper side only: its plan brakes at the
    # friction limit on purpose, and a net that held back that braking (where its model
    # of the coming period is a hair tighter than the plan's) would leave the robot above
    # a profile it can then never get back under.
    lim = Limiter(
        problem,
        epsilon,
        settings.d_negative,
        horizon,
        epsilon_lower=-math.inf if controller == "plan" else None,
        rate_ripple=sm.servo_ripple(dt_c, tau)[0] if inverts else 1.0,
    )
    bank = ObjectBank(_true_friction(problem, settings.friction_scale))
    n_obj = len(bank)
    noisy = settings.pose_noise > 0 or settings.heading_noise > 0
    rng = np.random.default_rng(settings.seed)
    end_x, end_y = (float(c) for c in (course.evaluate(length).x, course.evaluate(length).y))

    x, y, th = (float(c) for c in (start_pose if start_pose is not None else course.start_pose))
    vl = vr = 0.0

    def progress_start(px: float, py: float) -> tuple[float, float]:
        s0, _ = course.project(px, py)
        p0 = s0 - length if closed and s0 > 0.5 * length else s0
        return s0, p0

    def advance_progress(prev_s: float, prev_p: float, s: float) -> float:
        if not closed:
            return s
        delta = s - prev_s
        if delta < -0.5 * length:
            delta += length
        elif delta > 0.5 * length:
            delta -= length
        return prev_p + delta

    s_true, p_true = progress_start(x, y)
    s_meas, p_meas = s_true, p_true

    cols: dict[str, list] = {
        k: []
        for k in (
            "t", "x", "y", "theta", "s", "cross_track", "v", "omega", "v_desired",
            "v_command", "accel_request", "accel_command", "accel_max", "accel_min", "D",
            "kappa_c", "lookahead", "limiter_active", "d_negative",
        )
    }
    obj_codes: list[list[int]] = [[] for _ in range(n_obj)]
    obj_dx: list[list[float]] = [[] for _ in range(n_obj)]
    obj_dy: list[list[float]] = [[] for _ in range(n_obj)]
    obj_util: list[list[float]] = [[] for _ in range(n_obj)]
    util_now = [0.0] * n_obj

    crossings: list[float] = []
    completion_time: float | None = None
    end_reason = "time_limit"
    kappa_prev: float | None = None
    prev_t = 0.0
    prev_p = p_true
    buf_dvdt = np.empty(n_sub)
    buf_v = np.empty(n_sub)
    buf_w = np.empty(n_sub)
    buf_dw = np.empty(n_sub)
    max_steps = int(math.ceil(time_limit / dt_c)) + 1

    for j in range(max_steps):
        t = j * dt_c
        # --- the true state: progress, cross-track error, completion ---------------
        s_new, d_true = course.project(x, y, s_true, PROJECTION_WINDOW)
        p_true = advance_progress(s_true, p_true, s_new)
        s_true = s_new
        v = 0.5 * (vl + vr)
        done = False
        if closed:
            while len(crossings) < n_laps and p_true >= (len(crossings) + 1) * length:
                target = (len(crossings) + 1) * length
                frac = (target - prev_p) / (p_true - prev_p) if p_true > prev_p else 1.0
                crossings.append(prev_t + frac * (t - prev_t))
            if len(crossings) >= n_laps:
                completion_time = crossings[n_laps - 1]
                done = True
        elif (
            v <= REST_SPEED
            and p_true >= length - COMPLETION_RADIUS
            and math.hypot(x - end_x, y - end_y) <= COMPLETION_RADIUS
        ):
            completion_time = t
            done = True
        prev_t, prev_p = t, p_true

        # --- measurement --------------------------------------------------------------
        if noisy:
            xm = x + settings.pose_noise * rng.standard_normal()
            ym = y + settings.pose_noise * rng.standard_normal()
            thm = th + settings.heading_noise * rng.standard_normal()
            s_m_new, _ = course.project(xm, ym, s_meas, PROJECTION_WINDOW)
            p_meas = advance_progress(s_meas, p_meas, s_m_new)
            s_meas = s_m_new
        else:
            xm, ym, thm = x, y, th
            s_meas, p_meas = s_true, p_true

        # --- guidance (Sec. 4) and speed command -----------------------------------
        # The plan controller schedules a speed-dependent look-ahead on its plan's speed.
        v_look = command.lookahead_speed(p_meas, v) if inverts else v
        gd = guidance.update(xm, ym, thm, s_meas, v_look)
        kappa = gd.kappa_c
        dkappa_dt = 0.0 if kappa_prev is None else (kappa - kappa_prev) / dt_c
        kappa_prev = kappa
        v_cap = min(robot.max_speed, robot.max_wheel_speed / (1.0 + 0.5 * tread * abs(kappa)))
        remaining = math.inf if closed else length - p_meas
        v_desired = min(
            command.desired_speed(ControlInput(t, p_meas, remaining, v, kappa, v_cap)), v_cap
        )

        # --- limiter (Sec. 5, Eq. 25-29) --------------------------------------------
        # An inverted servo's robot is still on the previous circle at the period start.
        bounds = lim.bounds(kappa, dkappa_dt, v, (vr - vl) / tread if inverts else None)
        request = (v_desired - v) / horizon  # Eq. 26
        if use_limiter:
            accel = lim.clamp(request, bounds)  # Eq. 27
            v_command = v + accel * horizon  # Eq. 28
        else:
            accel = request
            v_command = v_desired
        v_command = min(max(v_command, 0.0), v_cap)
        cmd_l, cmd_r = (float(w) for w in sm.wheel_speeds(kappa, v_command, tread))  # Eq. 29
        if inverts:
            cmd_l = servo_command(vl, cmd_l, dt_c, tau, a_servo)
            cmd_r = servo_command(vr, cmd_r, dt_c, tau, a_servo)

        # --- record the control instant ---------------------------------------------
        for key, val in (
            ("t", t), ("x", x), ("y", y), ("theta", th), ("s", p_true),
            ("cross_track", d_true), ("v", v), ("omega", (vr - vl) / tread),
            ("v_desired", v_desired), ("v_command", v_command), ("accel_request", request),
            ("accel_command", accel), ("accel_max", bounds.dvdt_max),
            ("accel_min", bounds.dvdt_min), ("D", bounds.D), ("kappa_c", kappa),
            ("lookahead", gd.lookahead),
            ("limiter_active", use_limiter and accel != request),
            ("d_negative", not bounds.feasible),
        ):
            cols[key].append(val)
        for i, (code, (dx, dy)) in enumerate(zip(bank.codes(), bank.displacements(), strict=True)):
            obj_codes[i].append(code)
            obj_dx[i].append(dx)
            obj_dy[i].append(dy)
            obj_util[i].append(util_now[i])

        if done:
            end_reason = "completed"
            break
        if j > 0 and v_desired <= 0.0 and v <= REST_SPEED:
            end_reason = "stopped"
            break
        if t >= time_limit:
            break

        # --- robot and objects over one control period ------------------------------
        for i in range(n_sub):
            vl1 = servo_step(vl, cmd_l, dt_s, tau, a_servo, decay)
            vr1 = servo_step(vr, cmd_r, dt_s, tau, a_servo, decay)
            acc_l = (vl1 - vl) / dt_s
            acc_r = (vr1 - vr) / dt_s
            v_mid = 0.25 * (vl + vl1 + vr + vr1)  # Eq. 1, step means
            w_mid = 0.5 * ((vr + vr1) - (vl + vl1)) / tread
            half = 0.5 * w_mid * dt_s
            chord = v_mid * dt_s * (math.sin(half) / half if half != 0.0 else 1.0)
            x += chord * math.cos(th + half)  # Eq. 2 along the step's arc
            y += chord * math.sin(th + half)
            th += 2.0 * half
            buf_dvdt[i] = 0.5 * (acc_l + acc_r)
            buf_v[i] = v_mid
            buf_w[i] = w_mid
            buf_dw[i] = (acc_r - acc_l) / tread
            vl, vr = vl1, vr1
        bank.advance(t, dt_s, buf_dvdt, buf_v, buf_w, buf_dw)
        util_now = bank.period_utilisation()

    t_end = cols["t"][-1]
    traces = []
    for i, name in enumerate(bank.names):
        rec = bank.record(name)
        traces.append(
            ObjectTrace(
                name=name,
                start=rec["start"],
                at_centroid=rec["at_centroid"],
                state=np.asarray(obj_codes[i], dtype=np.int8),
                displacement_x=np.asarray(obj_dx[i]),
                displacement_y=np.asarray(obj_dy[i]),
                utilisation=np.asarray(obj_util[i]),
                slip_intervals=tuple((a, b) for a, b in rec["intervals"]),
                slip_distance=rec["distance"],
                slip_rotation=rec["rotation"],
                fell_off_time=rec["fell_off_time"],
                max_utilisation=rec["util_max"],
                max_rotational_utilisation=rec["rot_util_max"] if rec["has_footprint"] else None,
            )
        )
    arrays = {k: np.asarray(v, dtype=float) for k, v in cols.items()}
    arrays["limiter_active"] = np.asarray(cols["limiter_active"], dtype=bool)
    arrays["d_negative"] = np.asarray(cols["d_negative"], dtype=bool)
    lap_times = tuple(np.diff([0.0, *crossings]).tolist()) if closed else ()
    return Run(
        problem=problem,
        controller=controller,
        settings=settings,
        limiter=use_limiter,
        epsilon=epsilon,
        laps=n_laps if closed else None,
        objects=tuple(traces),
        completed=completion_time is not None,
        completion_time=completion_time,
        lap_times=lap_times,
        end_reason=end_reason,
        simulated_time=t_end,
        time_limit=time_limit,
        reference_time=reference,
        reference_lap_time=reference_lap,
        plan_friction_margin=plans.friction_margin if plans is not None else None,
        tracked_time=plans.tracked_time(n_laps) if plans is not None else None,
        tracked_lap_time=(
            plans.periodic.traversal_time if plans is not None and plans.periodic else None
        ),
        tracking_margin=settings.plan_friction_margin if controller == "plan" else None,
        horizon=horizon,
        wall_time=time.perf_counter() - wall0,
        **arrays,
    )


def compare(
    problem: Problem,
    *,
    controllers: Sequence[str] = CONTROLLERS,
    lookahead: float | None = None,
    laps: int | None = None,
    **tracking,
) -> list[Run]:
    """Run the speed commands on equal terms.

    The same problem, guidance, look-ahead, servo, noise (same seed), control period,
    time limit and reference plan for every controller; each with its own default
    limiter setting (``plan`` and ``greedy``: ``[tracking].limiter``; ``curvature``:
    off, as common practice has no slip limiter).

    Parameters
    ----------
    problem : Problem
    controllers : sequence of str
        Default ``("plan", "greedy", "curvature")``.
    lookahead, laps, **tracking
        As for :func:`simulate`.

    Returns
    -------
    list of Run
        In the order of ``controllers``.
    """
    for c in controllers:
        if c not in SPEED_COMMANDS:
            raise ProblemError(
                f"must be one of {', '.join(map(repr, CONTROLLERS))}, got {c!r}",
                key="controller",
            )
    settings = resolve_settings(problem, lookahead=lookahead, laps=laps, **tracking)
    try:
        plans = tracked_plans(problem, settings)
    except InfeasibleError:
        if "plan" in controllers:
            raise
        plans = None
    return [
        simulate(problem, c, lookahead=lookahead, laps=laps, plans=plans, **tracking)
        for c in controllers
    ]
