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
  negative speed command is sent as 0. With ``disturbance_time`` set, the command may
  not rise above the speed the robot had then for ``disturbance_duration``
  (:meth:`Simulation.disturb`), or with ``disturbance_kind = "servo"`` both servos
  saturate at ``disturbance_servo_accel`` over that time (:meth:`Simulation.servo_cap`;
  the controllers are not told). The speed command also sees which objects creep and the
  friction each needed while it held and over the last period
  (:meth:`Simulation._load_seen`,
  :class:`~slipplan.tracking.controllers.ControlInput`), the wheel speeds (odometry) and
  the wheel commands the servos held over the last period.
- **Wheel servos**: each wheel follows its command through a first-order lag with time
  constant ``servo_time_constant`` (default 50 ms), saturated at ``servo_max_accel`` or,
  when that is unset, at the robot's ``max_wheel_accel`` (no saturation if neither is
  set). The lag is integrated exactly over each step.
- **Robot pose**, every ``sim_step`` (default 1 ms): ``V = (v_L + v_R)/2`` and
  ``omega = (v_R - v_L)/T`` (Eq. 1) are the step means of the servo's exact solution,
  and the pose follows Eq. 2 integrated exactly along the arc of the step.
- **Objects**, every ``sim_step``: stick-slip dynamics (:mod:`.objects`) along the
  robot's motion (step-mean acceleration, speed, yaw rate and yaw acceleration).

**Completion.** A run starts at the course's start pose, at ``[plan] v_start``
(default 0: from rest; :mod:`slipplan.validation`). On an open course that ends at rest
(``v_end`` unset or 0) it is complete at the first control instant at which the robot is at rest
(``V <= REST_SPEED``) within ``COMPLETION_RADIUS`` of the end point, having driven at
least the course length less that radius; one that ends at ``v_end > 0`` is complete
when its projected progress reaches the course length (interpolated between control
instants), without stopping. On a closed course it is complete when the
robot's projected progress reaches ``laps`` course lengths (the crossing time is
interpolated between control instants; lap times likewise); the robot does not stop.
A run that stops elsewhere (the speed command is 0 and the robot is at rest) or
reaches the time limit is reported as not complete, with no completion time.

**Projection.** The robot's progress is its projection onto the course: at the start the
course's own start (s = 0), or for a given ``start_pose`` the closest course point on the
branch the robot heads along (:func:`start_projection`); from then on the closest point
within ``PROJECTION_WINDOW`` of arc length of the previous projection. Where the course
crosses itself (a figure eight) the other branch is further away along the course than
that, so the projection stays on the branch the robot drives.

**Structure.** :class:`Simulation` holds the per-period state (:class:`LoopState`) and
runs each control period as a handful of named steps: :meth:`~Simulation.observe`
(progress, completion), :meth:`~Simulation.measure`, :meth:`~Simulation.guide`,
:meth:`~Simulation.command`, :meth:`~Simulation.limit`, :meth:`~Simulation.record`,
:meth:`~Simulation.actuate` (servos, pose, objects over the period).

**Plans.** A ``plan`` run tracks the plans of :func:`tracked_plans`, planned for the
robot (:mod:`.tracked_plan`); every run is compared with the nominal plans, those
``slipplan plan`` prints (:func:`reference_plans`), which is all a run of another
controller plans.

**Time limit.** ``[tracking].time_limit`` or, by default,
``TIME_LIMIT_FACTOR * tracked + TIME_LIMIT_SLACK`` with ``tracked`` the traversal
time of the plans over the run; when no plan exists, the distance to drive at
``FALLBACK_SPEED`` plus the slack.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from slipplan import slipmodel as sm
from slipplan.course import Course
from slipplan.errors import ProblemError
from slipplan.problem import Problem, TrackingSettings
from slipplan.progress import progress
from slipplan.settings import specs
from slipplan.tracking.actuation import servo_command, servo_step
from slipplan.tracking.controllers import (
    SPEED_COMMANDS,
    ControlInput,
    SpeedCommand,
    TrackedPlans,
)
from slipplan.tracking.estimator import PoseEstimator
from slipplan.tracking.guidance import Guidance, GuidanceOutput
from slipplan.tracking.limiter import Limiter, LimiterBounds
from slipplan.tracking.objects import SLIDING, SLIDING_SPINNING, SPINNING, STUCK, ObjectBank
from slipplan.tracking.run import ObjectTrace, Run, RunList
from slipplan.tracking.sensing import Sensors, sensor_figures
from slipplan.tracking.shaping import limit_wheel_targets
from slipplan.tracking.tracked_plan import reference_plans, tracked_plans
from slipplan.validation import end_speed, start_speed

__all__ = [
    "COMPLETION_RADIUS",
    "REST_SPEED",
    "TIME_LIMIT_FACTOR",
    "TIME_LIMIT_SLACK",
    "FALLBACK_SPEED",
    "PROJECTION_WINDOW",
    "START_BRANCH_DISTANCE",
    "LoopState",
    "Simulation",
    "simulate",
    "compare",
    "reference_plans",
    "start_projection",
    "tracked_plans",
    "servo_step",
]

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
#: A given start pose projects onto the branch whose tangent is closest to its heading
#: among the course points at most this much further away than the closest one, m.
START_BRANCH_DISTANCE = 0.1
#: Most local searches of the start projection (a longer course gets wider windows).
_START_SEARCHES = 10_000

#: The time series recorded at every control instant (the :class:`Run` fields).
_SERIES = (
    "t", "x", "y", "theta", "s", "cross_track", "v", "omega", "v_desired", "v_command",
    "accel_request", "accel_command", "accel_max", "accel_min", "discriminant", "kappa_c",
    "lookahead", "limiter_active", "d_negative",
)


@dataclass
class LoopState:
    """Everything that changes from one control period to the next.

    Attributes
    ----------
    t : float
        Time, s.
    x, y, theta : float
        True pose of the axle midpoint, m, m, rad.
    v_left, v_right : float
        Wheel speeds, m/s.
    s_true, progress_true : float
        Projection of the true position (m) and progress counted over laps (m).
    s_meas, progress_meas : float
        The same for the measured position.
    kappa_prev : float or None
        The guidance circle's curvature one period ago, 1/m.
    crossings : list of float
        Times at which laps ended, s.
    prev_t, prev_progress : float
        Time and true progress at the previous control instant.
    util : list of float
        Each object's largest friction utilisation over the last period.
    """

    t: float
    x: float
    y: float
    theta: float
    v_left: float = 0.0
    v_right: float = 0.0
    s_true: float = 0.0
    progress_true: float = 0.0
    s_meas: float = 0.0
    progress_meas: float = 0.0
    kappa_prev: float | None = None
    crossings: list[float] = field(default_factory=list)
    prev_t: float = 0.0
    prev_progress: float = 0.0
    util: list[float] = field(default_factory=list)

    @property
    def v(self) -> float:
        """Speed of the axle midpoint, m/s (Eq. 1)."""
        return 0.5 * (self.v_left + self.v_right)


@dataclass(frozen=True)
class _Decision:
    """What the controller decides in one period (recorded with the state)."""

    guidance: GuidanceOutput
    v_desired: float
    bounds: LimiterBounds
    request: float
    accel: float
    v_command: float
    limiter_active: bool


class Simulation:
    """One closed-loop run (see the module docstring); :meth:`run` returns the :class:`Run`.

    Parameters
    ----------
    problem : Problem
        With the run's tracking settings (``problem.tracking``).
    command : SpeedCommand
    plans : TrackedPlans or None
    use_limiter : bool
    start_pose : (x, y, theta), optional
        m, m, rad; default the course's start pose.
    """

    def __init__(self, problem: Problem, command: SpeedCommand, plans: TrackedPlans | None,
                 use_limiter: bool, start_pose: Sequence[float] | None = None):
        st = problem.tracking
        course = problem.course
        self.problem = problem
        self.settings = st
        self.command_source = command
        self.plans = plans
        self.use_limiter = use_limiter
        self.closed = course.closed
        self.length = course.length
        self.n_laps = st.n_laps if self.closed else 1
        self.n_sub = st.substeps
        self.dt_c = st.control_period
        self.dt_s = st.control_period / self.n_sub
        self.tau = st.servo_time_constant
        self.decay = math.exp(-self.dt_s / self.tau)
        self.a_servo = (
            st.servo_max_accel if math.isfinite(st.servo_max_accel)
            else problem.robot.max_wheel_accel
        )
        # A command that inverts the servo (``plan``) sends, per wheel, the command that
        # reaches Eq. 29's wheel speed at the end of the period; its Eq. 26 horizon makes
        # the request the acceleration at the start of the period, where it peaks, and
        # the limiter sees the yaw rate's change peak there by the same ripple factor.
        self.inverts = command.inverts_servo
        self.horizon = command.prediction_horizon()
        self.guidance = Guidance(course, st.guidance, st.lookahead, st.lookahead_gain)
        eps_upper, eps_lower = command.limiter_epsilons()
        self.epsilon = eps_upper
        self.limiter = Limiter(
            problem, eps_upper, st.d_negative, self.horizon, epsilon_lower=eps_lower,
            rate_ripple=sm.servo_ripple(self.dt_c, self.tau)[0] if self.inverts else 1.0,
        )
        self.bank = ObjectBank(problem.with_friction_scale(st.friction_scale))
        #: Each object's true friction as a fraction of the file's.
        self.true_scales = problem.friction_scales(st.friction_scale, "tracking.friction_scale")
        self.rng = np.random.default_rng(st.seed)
        self.noisy = st.pose_noise > 0 or st.heading_noise > 0
        # Real sensing (:mod:`.sensing`): the controllers see the estimator's pose and
        # wheel speeds (:mod:`.estimator`), never the truth.
        figures = sensor_figures(st.sensing, problem.sensing, self.dt_c, problem.source)
        self.sensors: Sensors | None = None
        self.estimator: PoseEstimator | None = None
        end = course.evaluate(self.length)
        self.end_xy = (float(end.x), float(end.y))
        self.reference, self.reference_lap = _reference_times(plans, self.n_laps)
        if st.time_limit is not None:
            self.time_limit = st.time_limit
        elif plans is not None:
            self.time_limit = TIME_LIMIT_FACTOR * plans.tracked_time(self.n_laps) + (
                TIME_LIMIT_SLACK)
        else:
            self.time_limit = self.n_laps * self.length / FALLBACK_SPEED + TIME_LIMIT_SLACK
        if start_pose is None:
            x, y, th = (float(c) for c in course.start_pose)
            s0 = 0.0
        else:
            x, y, th = (float(c) for c in start_pose)
            s0 = start_projection(course, x, y, th)
        p0 = s0 - self.length if self.closed and s0 > 0.5 * self.length else s0
        # The run starts at [plan] v_start (default rest), each wheel on the course's
        # curvature there (Eq. 29), and on an open course ends at v_end.
        v0 = start_speed(problem)
        self.v_end = 0.0 if self.closed else end_speed(problem)
        wl0, wr0 = (float(w) for w in sm.wheel_speeds(
            float(course.evaluate(s0).kappa), v0, problem.robot.tread))
        self.state = LoopState(t=0.0, x=x, y=y, theta=th, v_left=wl0, v_right=wr0,
                               s_true=s0, progress_true=p0,
                               s_meas=s0, progress_meas=p0, prev_progress=p0,
                               util=[0.0] * len(self.bank))
        if figures is not None:
            self.sensors = Sensors(figures, problem.robot.tread, self.dt_c, self.rng)
            self.estimator = PoseEstimator(figures, (x, y, th), problem.robot.tread,
                                           self.dt_c, self.tau, self.a_servo)
        self.series: dict[str, list] = {k: [] for k in _SERIES}
        self.object_series: list[dict[str, list]] = [
            {"state": [], "dx": [], "dy": [], "util": []} for _ in range(len(self.bank))
        ]
        self._buffers = np.empty((4, self.n_sub))
        self._held: float | None = None
        self._held_demand = [0.0] * len(self.bank)
        #: The wheel commands held over the last period, m/s (none before the first).
        self._sent: tuple[float, ...] = ()

    # ------------------------------------------------------------------ steps
    def _advance_progress(self, prev_s: float, prev_p: float, s: float) -> float:
        """Progress counted over laps, from a projection that wraps at the seam."""
        if not self.closed:
            return s
        delta = s - prev_s
        if delta < -0.5 * self.length:
            delta += self.length
        elif delta > 0.5 * self.length:
            delta -= self.length
        return prev_p + delta

    def observe(self) -> tuple[float, bool]:
        """The true state: projection, progress, cross-track error, completion.

        Returns
        -------
        cross_track : float
            Signed distance from the course, m.
        done : bool
            Whether the run is complete at this instant.
        """
        st = self.state
        s_new, cross = self.problem.course.project(st.x, st.y, st.s_true, PROJECTION_WINDOW)
        st.progress_true = self._advance_progress(st.s_true, st.progress_true, s_new)
        st.s_true = s_new
        done = False
        if self.closed:
            while (len(st.crossings) < self.n_laps
                   and st.progress_true >= (len(st.crossings) + 1) * self.length):
                target = (len(st.crossings) + 1) * self.length
                moved = st.progress_true - st.prev_progress
                frac = (target - st.prev_progress) / moved if moved > 0 else 1.0
                st.crossings.append(st.prev_t + frac * (st.t - st.prev_t))
            done = len(st.crossings) >= self.n_laps
        elif self.v_end > 0.0:  # a run that ends moving is complete at the end
            if st.progress_true >= self.length and not st.crossings:
                moved = st.progress_true - st.prev_progress
                frac = (self.length - st.prev_progress) / moved if moved > 0 else 1.0
                st.crossings.append(st.prev_t + frac * (st.t - st.prev_t))
            done = bool(st.crossings)
        else:
            done = (
                st.v <= REST_SPEED
                and st.progress_true >= self.length - COMPLETION_RADIUS
                and math.hypot(st.x - self.end_xy[0], st.y - self.end_xy[1])
                <= COMPLETION_RADIUS
            )
        st.prev_t, st.prev_progress = st.t, st.progress_true
        return cross, done

    def wheels_seen(self) -> tuple[float, float]:
        """The wheel speeds the controllers see, m/s: the estimator's, else exact."""
        if self.estimator is not None:
            return self.estimator.wheels
        return self.state.v_left, self.state.v_right

    def speed_seen(self) -> float:
        """The speed the controllers see, m/s (Eq. 1 of :meth:`wheels_seen`)."""
        left, right = self.wheels_seen()
        return 0.5 * (left + right)

    def sense(self, commands: tuple[float, float]) -> None:
        """The sensors' reading of the last period, into the estimator; a fix that
        arrives now is fused (:mod:`.sensing`, :mod:`.estimator`)."""
        st, tread = self.state, self.problem.robot.tread
        _, vel, omega, _ = self._buffers
        dt = self.dt_s
        yaw = float(np.sum(omega)) * dt
        travel = float(np.sum(vel)) * dt
        self.sensors.advance(travel - 0.5 * tread * yaw, travel + 0.5 * tread * yaw)
        self.estimator.predict(self.sensors.encoders(), self.sensors.gyro(yaw), commands)
        fix = self.sensors.fix(st.t + self.dt_c, st.x, st.y, st.theta, yaw)
        if fix is not None:
            self.estimator.correct(fix)

    def measure(self) -> tuple[float, float, float]:
        """The measured pose (with the seeded noise, if any; the estimate with real
        sensing) and its progress."""
        st, cfg = self.state, self.settings
        if self.estimator is not None:
            xm, ym, thm = self.estimator.pose
            s_new, _ = self.problem.course.project(xm, ym, st.s_meas, PROJECTION_WINDOW)
            st.progress_meas = self._advance_progress(st.s_meas, st.progress_meas, s_new)
            st.s_meas = s_new
            return xm, ym, thm
        if not self.noisy:
            st.s_meas, st.progress_meas = st.s_true, st.progress_true
            return st.x, st.y, st.theta
        xm = st.x + cfg.pose_noise * self.rng.standard_normal()
        ym = st.y + cfg.pose_noise * self.rng.standard_normal()
        thm = st.theta + cfg.heading_noise * self.rng.standard_normal()
        s_new, _ = self.problem.course.project(xm, ym, st.s_meas, PROJECTION_WINDOW)
        st.progress_meas = self._advance_progress(st.s_meas, st.progress_meas, s_new)
        st.s_meas = s_new
        return xm, ym, thm

    def guide(self, pose: tuple[float, float, float]) -> tuple[GuidanceOutput, float]:
        """The guidance circle (Sec. 4) and its curvature rate over the last period."""
        st = self.state
        v_look = self.command_source.guidance_speed(st.progress_meas, self.speed_seen())
        gd = self.guidance.update(*pose, st.s_meas, v_look)
        rate = 0.0 if st.kappa_prev is None else (gd.kappa_c - st.kappa_prev) / self.dt_c
        st.kappa_prev = gd.kappa_c
        return gd, rate

    def command(self, gd: GuidanceOutput) -> tuple[float, float]:
        """The speed command's V_0d on this circle, capped; and the cap, m/s."""
        st = self.state
        v_cap = float(sm.speed_cap(gd.kappa_c, self.problem.robot))
        remaining = math.inf if self.closed else self.length - st.progress_meas
        inp = ControlInput(st.t, st.progress_meas, remaining, self.speed_seen(), gd.kappa_c,
                           v_cap, *self._load_seen(), self.wheels_seen(), self._sent)
        return min(self.command_source.desired_speed(inp), v_cap), v_cap

    def _load_seen(self) -> tuple[tuple[bool, ...], tuple[float, ...], tuple[float, ...]]:
        """What the robot sees of its load: which objects creep, and their demands.

        An object creeps when it is not stuck (and not lost) or broke away during the
        last period (its utilisation of the true friction exceeded 1). Its demand is
        the largest ``|f*| / (mu_s m g)``, with the file's mu_s, over a period: the
        true utilisation times the object's true friction scale, the same number the robot
        computes from its own motion. Returned: the creep flags, the demand of the last
        period in which it held (stayed stuck; 0 until the robot has moved) and the
        demand of the last period, held or not.
        """
        util = self.state.util
        codes = self.bank.codes()
        scales = self.true_scales
        creeping = tuple(
            code in (SLIDING, SPINNING, SLIDING_SPINNING) or (code == STUCK and u > 1.0)
            for code, u in zip(codes, util, strict=True)
        )
        held = self._held_demand
        for k, (c, u) in enumerate(zip(creeping, util, strict=True)):
            if not c and codes[k] == STUCK:
                held[k] = u * scales[k]
        return creeping, tuple(held), tuple(u * k for u, k in zip(util, scales, strict=True))

    def _disturbed(self, kind: str) -> bool:
        """Whether a disturbance of ``kind`` acts in this control period."""
        st = self.settings
        start = st.disturbance_time
        return (st.disturbance_kind == kind and start is not None
                and start - 1e-12 <= self.state.t < start + st.disturbance_duration - 1e-12)

    def servo_cap(self) -> float:
        """The servos' saturation in this period, m/s^2: their own, or the servo
        disturbance's (``disturbance_kind = "servo"``) while it lasts."""
        if self._disturbed("servo"):
            return min(self.a_servo, self.settings.disturbance_servo_accel)
        return self.a_servo

    def disturb(self, v_command: float) -> float:
        """The hold disturbance (``disturbance_time``): no rise above the speed it began at."""
        if not self._disturbed("hold"):
            return v_command
        if self._held is None:
            self._held = self.speed_seen()
        return min(v_command, self._held)

    def limit(self, gd: GuidanceOutput, kappa_rate: float, v_desired: float,
              v_cap: float) -> _Decision:
        """The limiter of Sec. 5: Eq. 25 bounds, Eq. 26 request, Eq. 27 clamp, Eq. 28."""
        wl, wr = self.wheels_seen()
        v = 0.5 * (wl + wr)
        # An inverted servo's robot is still on the previous circle at the period start.
        omega = (wr - wl) / self.problem.robot.tread if self.inverts else None
        bounds = self.limiter.bounds(gd.kappa_c, kappa_rate, v, omega)
        request = (v_desired - v) / self.horizon  # Eq. 26
        if self.use_limiter:
            accel = self.limiter.clamp(request, bounds)  # Eq. 27
            v_command = v + accel * self.horizon  # Eq. 28
        else:
            accel, v_command = request, v_desired
        v_command = min(max(self.disturb(v_command), 0.0), v_cap)  # never reverse
        return _Decision(gd, v_desired, bounds, request, accel, v_command,
                         self.use_limiter and accel != request)

    def record(self, cross_track: float, dec: _Decision) -> None:
        """Append this control instant to the time series."""
        st = self.state
        b = dec.bounds
        for key, val in (
            ("t", st.t), ("x", st.x), ("y", st.y), ("theta", st.theta),
            ("s", st.progress_true), ("cross_track", cross_track), ("v", st.v),
            ("omega", (st.v_right - st.v_left) / self.problem.robot.tread),
            ("v_desired", dec.v_desired), ("v_command", dec.v_command),
            ("accel_request", dec.request), ("accel_command", dec.accel),
            ("accel_max", b.dvdt_max), ("accel_min", b.dvdt_min),
            ("discriminant", b.discriminant), ("kappa_c", dec.guidance.kappa_c),
            ("lookahead", dec.guidance.lookahead), ("limiter_active", dec.limiter_active),
            ("d_negative", not b.feasible),
        ):
            self.series[key].append(val)
        codes, disps = self.bank.codes(), self.bank.displacements()
        for rec, code, (dx, dy), util in zip(self.object_series, codes, disps, st.util,
                                             strict=True):
            rec["state"].append(code)
            rec["dx"].append(dx)
            rec["dy"].append(dy)
            rec["util"].append(util)

    def wheel_commands(self, dec: _Decision) -> tuple[float, float]:
        """The held wheel commands of this period, m/s (Eq. 29).

        For a command that inverts the servo, each wheel's is the command that brings it
        to Eq. 29's wheel speed at the end of the period
        (:func:`~slipplan.tracking.actuation.servo_command`).
        """
        cmd_l, cmd_r = (float(w) for w in sm.wheel_speeds(
            dec.guidance.kappa_c, dec.v_command, self.problem.robot.tread))  # Eq. 29
        if self.inverts:
            wl, wr = self.wheels_seen()
            cmd_l, cmd_r = self.command_source.wheel_targets((wl, wr), (cmd_l, cmd_r))
            if self.estimator is not None:  # bounded command changes (:mod:`.shaping`)
                cmd_l, cmd_r = limit_wheel_targets(
                    (wl, wr), (cmd_l, cmd_r), self.problem.robot.max_wheel_accel, self.dt_c)
            cmd_l = servo_command(wl, cmd_l, self.dt_c, self.tau, self.a_servo)
            cmd_r = servo_command(wr, cmd_r, self.dt_c, self.tau, self.a_servo)
        return cmd_l, cmd_r

    def actuate(self, dec: _Decision) -> None:
        """Wheel servos, pose (Eq. 1-2 along each step's arc) and objects over a period."""
        st = self.state
        tread = self.problem.robot.tread
        cmd_l, cmd_r = self.wheel_commands(dec)
        self._sent = (cmd_l, cmd_r)
        dvdt, vel, omega, domega = self._buffers
        dt = self.dt_s
        cap = self.servo_cap()  # the controller inverted the nominal servo (not told)
        vl, vr, x, y, th = st.v_left, st.v_right, st.x, st.y, st.theta
        for i in range(self.n_sub):
            vl1 = servo_step(vl, cmd_l, dt, self.tau, cap, self.decay)
            vr1 = servo_step(vr, cmd_r, dt, self.tau, cap, self.decay)
            acc_l = (vl1 - vl) / dt
            acc_r = (vr1 - vr) / dt
            v_mid = 0.25 * (vl + vl1 + vr + vr1)  # Eq. 1, step means
            w_mid = 0.5 * ((vr + vr1) - (vl + vl1)) / tread
            half = 0.5 * w_mid * dt
            chord = v_mid * dt * (math.sin(half) / half if half != 0.0 else 1.0)
            x += chord * math.cos(th + half)  # Eq. 2 along the step's arc
            y += chord * math.sin(th + half)
            th += 2.0 * half
            dvdt[i] = 0.5 * (acc_l + acc_r)
            vel[i] = v_mid
            omega[i] = w_mid
            domega[i] = (acc_r - acc_l) / tread
            vl, vr = vl1, vr1
        st.v_left, st.v_right, st.x, st.y, st.theta = vl, vr, x, y, th
        self.bank.advance(st.t, dt, dvdt, vel, omega, domega)
        st.util = self.bank.period_utilisation()
        if self.estimator is not None:
            self.sense((cmd_l, cmd_r))

    # ------------------------------------------------------------------ the loop
    def run(self) -> Run:
        """Simulate until the run completes, stops or reaches the time limit."""
        wall0 = time.perf_counter()
        end_reason = "time_limit"
        completion: float | None = None
        max_steps = int(math.ceil(self.time_limit / self.dt_c)) + 1
        st = self.state
        for j in range(max_steps):
            st.t = j * self.dt_c
            cross, done = self.observe()
            if done:
                completion = (st.crossings[self.n_laps - 1] if self.closed
                              else st.crossings[0] if st.crossings else st.t)
            pose = self.measure()
            gd, rate = self.guide(pose)
            v_desired, v_cap = self.command(gd)
            decision = self.limit(gd, rate, v_desired, v_cap)
            self.record(cross, decision)
            if done:
                end_reason = "completed"
                break
            if j > 0 and v_desired <= 0.0 and st.v <= REST_SPEED:
                end_reason = "stopped"
                break
            if st.t >= self.time_limit:
                break
            self.actuate(decision)
        return self._result(completion, end_reason, time.perf_counter() - wall0)

    def _result(self, completion: float | None, end_reason: str, wall: float) -> Run:
        traces = []
        for name, rec in zip(self.bank.names, self.object_series, strict=True):
            info = self.bank.record(name)
            traces.append(ObjectTrace(
                name=name,
                start=info["start"],
                at_centroid=info["at_centroid"],
                state=np.asarray(rec["state"], dtype=np.int8),
                displacement_x=np.asarray(rec["dx"]),
                displacement_y=np.asarray(rec["dy"]),
                utilisation=np.asarray(rec["util"]),
                slip_intervals=tuple((a, b) for a, b in info["intervals"]),
                slip_distance=info["distance"],
                slip_rotation=info["rotation"],
                fell_off_time=info["fell_off_time"],
                lost_time=info["lost_time"],
                lost_reason=info["lost_reason"],
                max_utilisation=info["util_max"],
                max_rotational_utilisation=(
                    info["rot_util_max"] if info["has_footprint"] else None
                ),
                max_tipping_utilisation=info["tip_util_max"] if info["can_tip"] else None,
                placement=info["placement"],
                placements=tuple(info["placements"]),
            ))
        arrays: dict[str, Any] = {k: np.asarray(v, dtype=float) for k, v in self.series.items()}
        for key in ("limiter_active", "d_negative"):
            arrays[key] = np.asarray(self.series[key], dtype=bool)
        crossings = self.state.crossings
        return Run(
            problem=self.problem,
            controller=self.command_source.name,
            settings=self.settings,
            limiter=self.use_limiter,
            epsilon=self.epsilon,
            laps=self.n_laps if self.closed else None,
            objects=tuple(traces),
            completed=completion is not None,
            completion_time=completion,
            lap_times=tuple(np.diff([0.0, *crossings]).tolist()) if self.closed else (),
            end_reason=end_reason,
            simulated_time=float(arrays["t"][-1]),
            time_limit=self.time_limit,
            reference_time=self.reference,
            reference_lap_time=self.reference_lap,
            plan_friction_margin=(
                self.plans.friction_margin if self.plans is not None else None
            ),
            tracked_time=self.plans.tracked_time(self.n_laps) if self.plans else None,
            tracked_lap_time=(
                self.plans.periodic.traversal_time
                if self.plans is not None and self.plans.periodic is not None else None
            ),
            tracking_margin=(
                self.settings.plan_friction_margin
                if "plan" in (self.command_source.name, *self.command_source.shares_settings_of)
                else None
            ),
            replan_times=tuple(getattr(self.command_source, "replan_times", ())),
            horizon=self.horizon,
            wall_time=wall,
            **arrays,
        )


def start_projection(course: Course, x: float, y: float, theta: float) -> float:
    """Arc length (m) of a start pose's projection, on the branch the robot heads along.

    Where the course crosses or nearly touches itself, a point has two or more nearly
    closest course points, one on each branch. Of the local closest points (searched in
    overlapping windows of ``PROJECTION_WINDOW`` along the whole course) that lie at most
    ``START_BRANCH_DISTANCE`` further away than the closest one, this picks the one whose
    tangent is closest to the heading; elsewhere that is the closest point.

    Parameters
    ----------
    course : Course
    x, y : float
        Start position, m.
    theta : float
        Start heading, rad.

    Returns
    -------
    float
        Arc length, m.
    """
    s_near, _ = course.project(x, y)
    length = course.length
    width = max(PROJECTION_WINDOW, length / _START_SEARCHES)
    if length <= 2.0 * width:
        return s_near
    # Overlapping windows: a local closest point on the edge of one lies inside the next;
    # a search that ends on its window's edge found no local closest point there.
    found = [s_near]
    for h in np.arange(0.0, length + 0.5 * width, width):
        s_h = course.project(x, y, float(h), width)[0]
        gap = abs(math.remainder(s_h - h, length)) if course.closed else abs(s_h - h)
        at_end = not course.closed and s_h in (0.0, length)
        if gap < width * (1.0 - 1e-9) or at_end:
            found.append(s_h)
    s_all = np.array(found)
    pts = course.evaluate(s_all)
    dist = np.hypot(np.asarray(pts.x) - x, np.asarray(pts.y) - y)
    near = dist <= dist[0] + START_BRANCH_DISTANCE
    best = int(np.argmax(np.cos(np.asarray(pts.theta)[near] - theta)))
    return float(s_all[near][best])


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


# ---------------------------------------------------------------------------
# The API
# ---------------------------------------------------------------------------
def _uses(controller: str) -> tuple[str, ...]:
    """The controllers whose own settings ``controller`` uses (itself included)."""
    cls = SPEED_COMMANDS[controller] if controller in SPEED_COMMANDS.names() else None
    return (controller, *getattr(cls, "shares_settings_of", ()))


def _check_applies(controller: str, overrides: dict[str, Any], source: str | None) -> None:
    """Refuse an override that belongs to another controller (``applies_to``)."""
    declared = specs(TrackingSettings)
    for name in overrides:
        owner = declared[name].applies_to if name in declared else None
        if owner is not None and owner not in _uses(controller):
            raise ProblemError(
                f"only the {owner} controller uses it, this run uses {controller!r} "
                f"(got {overrides[name]!r})",
                source, f"tracking.{name}",
            )


#: The disturbance's own settings: each needs a disturbance (``disturbance_time``), and
#: ``disturbance_servo_accel`` one of kind ``"servo"``.
_DISTURBANCE_KEYS = ("disturbance_duration", "disturbance_kind", "disturbance_servo_accel")


def _check_disturbance(problem: Problem, overrides: dict[str, Any]) -> None:
    """Refuse a disturbance option given for a run it does nothing in, as an unused
    ``stop_time`` is refused (the file's values are the file's)."""
    st = problem.tracking
    for name in _DISTURBANCE_KEYS:
        if name not in overrides or overrides[name] is None:
            continue
        if st.disturbance_time is None:
            raise ProblemError(
                f"only applies to a disturbance, and this run has none: give "
                f"disturbance_time too (got {overrides[name]!r})",
                problem.source, f"tracking.{name}",
            )
        if name == "disturbance_servo_accel" and st.disturbance_kind != "servo":
            raise ProblemError(
                f"only applies to disturbance_kind = 'servo', this run's is "
                f"{st.disturbance_kind!r} (got {overrides[name]!r})",
                problem.source, f"tracking.{name}",
            )


def _start_pose(start_pose) -> tuple[float, float, float] | None:
    if start_pose is None:
        return None
    try:
        good = len(start_pose) == 3 and all(math.isfinite(float(c)) for c in start_pose)
    except (TypeError, ValueError):
        good = False
    if not good:
        raise ProblemError(f"must be three finite numbers (m, m, rad), got {start_pose!r}",
                           key="start_pose")
    return tuple(float(c) for c in start_pose)


def simulate(
    problem: Problem,
    controller: str | None = None,
    *,
    start_pose: Sequence[float] | None = None,
    plans: TrackedPlans | None = None,
    **overrides: Any,
) -> Run:
    """Drive the course in closed loop and simulate the load.

    Parameters
    ----------
    problem : Problem
    controller : str, optional
        The speed command, a name of
        :data:`~slipplan.tracking.controllers.SPEED_COMMANDS` (default ``[tracking]
        controller``, ``"plan"``).
    start_pose : (x, y, theta), optional
        Start pose, m, m, rad; default the course's start pose.
    plans : TrackedPlans, optional
        Plans computed before by :func:`tracked_plans` with the same settings (saves
        planning again, as :func:`compare` does). Default: :func:`tracked_plans` for a
        command that tracks them (``plan``), else only the nominal plans the run is
        compared with (:func:`reference_plans`).
    **overrides
        Any ``[tracking]`` key, checked like the file's values, for example
        ``lookahead=0.2``, ``laps=3``, ``limiter=False``, ``stop_time=8.0`` or
        ``d_negative="least_slip"``; ``None`` restores a key's default
        (``stop_time=None`` clears the file's). ``limiter`` given here overrides the
        controller's default (the ``curvature`` baseline runs without it unless asked).
        A key that only another controller uses is an error.

    Returns
    -------
    Run

    Raises
    ------
    ProblemError
        For a bad option.
    InfeasibleError
        If the file's plan (:func:`slipplan.validation.validate`) does not exist, for
        every controller: a run refuses what ``slipplan plan`` refuses.
    SolverError
        If a solver fails on the file's plan.
    """
    name = problem.tracking.controller if controller is None else controller
    cls = SPEED_COMMANDS.get_checked(name, "controller")
    cls.check_problem(problem)
    _check_applies(name, overrides, problem.source)
    pose = _start_pose(start_pose)
    problem = problem.with_tracking(**overrides, controller=name)
    _check_disturbance(problem, overrides)
    if plans is None:  # both make the file's plan first: refused as `plan` refuses it
        plans = tracked_plans(problem) if cls.needs_plans else reference_plans(problem)
    command = cls(problem, problem.tracking, plans)
    use_limiter = overrides["limiter"] if overrides.get("limiter") is not None else (
        command.default_limiter()
    )
    return Simulation(problem, command, plans, bool(use_limiter), pose).run()


def compare(
    problem: Problem,
    *,
    controllers: Sequence[str] | None = None,
    plans: TrackedPlans | None = None,
    **overrides: Any,
) -> RunList:
    """Run the speed commands on equal terms.

    The same problem, guidance, look-ahead, servo, noise (same seed), control period,
    time limit and reference plan for every controller; each with its own default
    limiter setting (``plan`` and ``greedy``: ``[tracking].limiter``; ``curvature``:
    off, as common practice has no slip limiter).

    Parameters
    ----------
    problem : Problem
    controllers : sequence of str, optional
        Default: every registered speed command that is compared by default
        (``compared_by_default``: all but ``replan``, which only runs when named), in
        registration order.
    **overrides
        ``[tracking]`` keys as for :func:`simulate`; a key that belongs to one
        controller goes to that controller's run only.

    Returns
    -------
    RunList
        The runs in the order of ``controllers``, with :meth:`~RunList.table`.
    """
    names = (
        tuple(c for c in SPEED_COMMANDS if SPEED_COMMANDS[c].compared_by_default)
        if controllers is None else tuple(controllers)
    )
    for c in names:
        SPEED_COMMANDS.get_checked(c, "controller").check_problem(problem)
    checked = problem.with_tracking(**overrides)  # every override checked once, up front
    _check_disturbance(checked, overrides)
    declared = specs(TrackingSettings)
    for key, value in overrides.items():  # an option of a controller not compared
        owner = declared[key].applies_to if key in declared else None
        if owner is not None and value is not None and not any(
                owner in _uses(c) for c in names):
            raise ProblemError(
                f"only the {owner} controller uses it, and it is not compared here "
                f"(compared: {', '.join(names)}; add it with --controllers) "
                f"(got {value!r})",
                problem.source, f"tracking.{key}",
            )
    tracking = any(SPEED_COMMANDS[c].needs_plans for c in names)
    if plans is None:  # both make the file's plan first: refused as `plan` refuses it
        plans = tracked_plans(checked) if tracking else reference_plans(checked)
    declared = specs(TrackingSettings)
    runs = []
    for c in progress(names, desc=f"compare {problem.label}", unit="run"):
        own = {k: v for k, v in overrides.items()
               if k not in declared or declared[k].applies_to in (None, *_uses(c))}
        runs.append(simulate(problem, c, plans=plans, **own))
    return RunList(runs)
