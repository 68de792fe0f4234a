"""The ways of choosing the speed command V_0d, and their registry.

Every control period the simulator asks the speed command for the desired speed V_0d
(before the limiter); the guidance turns it into wheel commands. The commands are
classes registered in :data:`SPEED_COMMANDS` (the one list: ``[tracking] controller``,
the command line's ``--controller`` and :func:`~slipplan.tracking.compare` read it),
built with one signature, ``Command(problem, settings, plans)``:

- ``"greedy"`` -- the paper's online method (Sec. 6.1): ``V_0d = (dV_0d/dt) t``, then a
  stop command (:class:`GreedyCommand`). With the limiter off it reproduces the paper's
  unrestricted runs.
- ``"plan"`` -- the time-optimal plan, planned for the robot that drives it
  (:mod:`slipplan.tracking.tracked_plan`), read where the robot is, with the wheel
  servos inverted over each control period (:class:`PlanCommand`).
- ``"replan"`` -- the ``plan`` command's tracking, of a speed profile planned again
  every ``replan_period`` from the measured place and speed, with a friction estimate
  learned online (per object or for the whole load) and the wheel servos' saturation
  measured from wheel odometry (:class:`~slipplan.tracking.replan.ReplanCommand`).
- ``"curvature"`` -- the rule of standard pure-pursuit navigation stacks:
  ``v <= sqrt(a_lat_max / |kappa_c|)`` with fixed acceleration and deceleration limits
  (:class:`CurvatureCommand`).

Each command also states whether it needs the tracked plans (``needs_plans``), whether
the limiter is on by default (``default_limiter``: ``greedy`` and ``plan`` follow
``[tracking].limiter``; ``curvature`` is common practice, which has no slip limiter, so
it is off unless asked for), the limiter's epsilons (``limiter_epsilons``), whether the
simulator inverts the wheel servos for it (``inverts_servo``) and the speed that
schedules a speed-dependent look-ahead (``guidance_speed``), which other commands'
own settings it uses too (``shares_settings_of``: ``replan`` uses ``plan``'s), whether
:func:`~slipplan.tracking.compare` runs it unless told which to run
(``compared_by_default``) and which problems it refuses before anything is planned
(``check_problem``). A new command is a class decorated with ``@SPEED_COMMANDS.register``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from slipplan.planning.result import Plan
from slipplan.problem import Problem, TrackingSettings
from slipplan.registry import Registry
from slipplan.tracking.actuation import inverted_horizon
from slipplan.tracking.driven_path import PathMap, SpeedSchedule
from slipplan.tracking.limiter import prediction_horizon

__all__ = [
    "SPEED_COMMANDS",
    "SpeedCommand",
    "ControlInput",
    "CurvatureCommand",
    "GreedyCommand",
    "PlanCommand",
    "TrackedPlans",
]


@dataclass(frozen=True)
class ControlInput:
    """What a speed command sees in one control period.

    Attributes
    ----------
    t : float
        Time since the start, s.
    progress : float
        Distance driven along the course, m: the projected arc length, counted on over
        laps of a closed course.
    remaining : float
        Distance left to the end of an open course, m (inf on a closed course).
    v : float
        Measured speed, m/s.
    kappa_c : float
        Curvature of the guidance circle, 1/m.
    v_cap : float
        The speed cap on this circle: the robot's ``max_speed`` and the speed at which
        the outer wheel reaches ``max_wheel_speed``, m/s. The simulator applies it to
        every command.
    creeping : tuple of bool
        Per object: whether it is seen to move on the tray (not stuck now, or broke
        away during the last period), as a tray camera would see it. Lost objects:
        False.
    friction_demand : tuple of float
        Per object: the largest friction it needed over the last control period in
        which it stayed stuck, as a fraction of what the file's mu_s holds, ``|f*| /
        (mu_s m g)`` (dimensionless), what the robot computes from its own motion and
        the object's place: friction that held, a lower bound of the true one.
    period_demand : tuple of float
        Per object: the largest ``|f*| / (mu_s m g)`` over the last control period,
        whether or not it held (dimensionless, the same computation). In the period in
        which an object breaks away it is the demand the friction did not hold, an upper
        bound of the true friction; 0 for a lost object.
    wheel_speeds : tuple of float
        ``(left, right)`` wheel speeds now, m/s (wheel odometry, exact in the
        simulator); empty when not measured.
    wheel_commands : tuple of float
        ``(left, right)`` commands the wheel servos held over the last period, m/s (what
        the robot sent, after the speed cap, the limiter and the servo inversion); empty
        before the first period.
    """

    t: float
    progress: float
    remaining: float
    v: float
    kappa_c: float
    v_cap: float = math.inf
    creeping: tuple[bool, ...] = ()
    friction_demand: tuple[float, ...] = ()
    period_demand: tuple[float, ...] = ()
    wheel_speeds: tuple[float, ...] = ()
    wheel_commands: tuple[float, ...] = ()


@dataclass(frozen=True)
class TrackedPlans:
    """The plans a ``plan`` run tracks, and the nominal plans every run is compared with.

    Attributes
    ----------
    first : Plan
        Open course: the plan from ``[plan] v_start`` to ``v_end`` (default rest to
        rest). Closed course: the standing-start lap, from ``v_start`` (default rest)
        into the periodic lap's seam speed.
    periodic : Plan or None
        Closed course: the periodic lap, driven from the second lap on.
    friction_margin : float
        The friction margin both were planned with (``[plan].friction_margin`` times the
        tracking margin).
    first_map, periodic_map : PathMap
        Progress along the course (over the first lap; over a later lap, modulo the
        course length) -> arc length along the plan's path. The identity for a plan made
        on the course; for a plan made on the path the guidance drives
        (:class:`~slipplan.tracking.driven_path.DrivenPath`), the map the prediction
        measured.
    nominal_first, nominal_periodic : Plan or None
        The same plans for the course itself with ``[plan]``'s margin and nothing of the
        robot's actuation: what ``slipplan plan`` prints. Runs are compared with them.
    servo_ripple : tuple of float
        The ripple factors the tracked plans budget (:func:`slipplan.slipmodel.servo_ripple`).
    path : str
        ``"driven"`` or ``"course"``: what the tracked plans were planned on.
    iterations : int
        How many times the driven path was predicted (0 on the course).
    lookahead_speed : SpeedSchedule or None
        With a speed-scheduled look-ahead (``L = L0 + c V^2``, Sec. 6.3): the speed that
        schedules L along the course, the one the driven path was predicted with, so
        that the run drives the path its plans were made on
        (:func:`slipplan.tracking.tracked_plan.lookahead_schedule`). None: the measured
        speed.
    """

    first: Plan
    periodic: Plan | None
    friction_margin: float
    first_map: PathMap = field(default_factory=PathMap.identity)
    periodic_map: PathMap = field(default_factory=PathMap.identity)
    nominal_first: Plan | None = None
    nominal_periodic: Plan | None = None
    servo_ripple: tuple[float, ...] = (1.0,)
    path: str = "course"
    iterations: int = 0
    lookahead_speed: SpeedSchedule | None = None

    def speed_at_progress(self, progress: float, length: float) -> float:
        """The plans' speed at ``progress`` along the course (m), m/s."""
        plan, sigma = self.plan_at(progress, length)
        return float(plan.speed_at(min(sigma, float(plan.s[-1]))))

    def tracked_time(self, laps: int) -> float:
        """Traversal time of the tracked plans over the run, s (laps on a closed course)."""
        if self.periodic is None:
            return self.first.traversal_time
        return self.first.traversal_time + (laps - 1) * self.periodic.traversal_time

    def nominal_time(self, laps: int) -> float | None:
        """Traversal time of the nominal plans over the run, s (None if there are none)."""
        if self.nominal_first is None:
            return None
        if self.nominal_periodic is None:
            return self.nominal_first.traversal_time
        return self.nominal_first.traversal_time + (laps - 1) * self.nominal_periodic.traversal_time

    def plan_at(self, progress: float, length: float) -> tuple[Plan, float]:
        """The plan that applies at ``progress`` (m) and the arc length along it, m."""
        if self.periodic is None or progress < length:
            return self.first, self.first_map(progress)
        return self.periodic, self.periodic_map((progress - length) % length)


class SpeedCommand:
    """Base class of the speed commands.

    Parameters
    ----------
    problem : Problem
    settings : TrackingSettings
        The run's tracking settings.
    plans : TrackedPlans or None
        The tracked plans (None when the problem has none and the command does not
        need them).
    """

    name = ""
    #: Whether the command cannot run without the tracked plans.
    needs_plans = False
    #: Other commands whose own settings (``applies_to``) this command uses too.
    shares_settings_of: tuple[str, ...] = ()
    #: Whether :func:`~slipplan.tracking.compare` runs it when not told which to run.
    compared_by_default = True

    def __init__(self, problem: Problem, settings: TrackingSettings, plans: TrackedPlans | None):
        self.problem = problem
        self.settings = settings
        self.plans = plans

    @classmethod
    def check_problem(cls, problem: Problem) -> None:
        """Refuse a problem the command cannot drive, before anything is planned.

        Raises
        ------
        ProblemError
            Default: never.
        """

    def default_limiter(self) -> bool:
        """Whether the limiter is on unless the caller says otherwise."""
        return self.settings.limiter

    #: Whether the simulator inverts the wheel servos for this command: each wheel is
    #: sent the command that reaches Eq. 22's wheel speed exactly at the end of the
    #: period (:func:`~slipplan.tracking.actuation.servo_command`), Eq. 26's horizon is
    #: :func:`~slipplan.tracking.actuation.inverted_horizon` and the limiter bounds the
    #: acceleration at the start of the period. False: the paper's wheel commands.
    inverts_servo = False

    def limiter_epsilons(self) -> tuple[float, float]:
        """The limiter's epsilons kept from its upper and from its lower bound, m/s^2."""
        return self.settings.epsilon, self.settings.epsilon

    def prediction_horizon(self) -> float:
        """h of Eq. 26/28, s: :func:`~slipplan.tracking.limiter.prediction_horizon`."""
        return prediction_horizon(self.settings.control_period, self.settings.servo_time_constant)

    def guidance_speed(self, progress: float, v: float) -> float:
        """The speed that schedules the look-ahead ``L = L0 + c V^2``, m/s.

        Default: the measured speed ``v`` (Sec. 6.3). ``progress`` is the measured
        progress along the course, m.
        """
        return v

    def desired_speed(self, inp: ControlInput) -> float:
        """V_0d, m/s."""
        raise NotImplementedError

    def wheel_targets(
        self, wheels: tuple[float, float], targets: tuple[float, float]
    ) -> tuple[float, float]:
        """The wheel speeds to reach at the end of this period, m/s (a command that
        inverts the servo only).

        ``wheels`` are the wheels' speeds now and ``targets`` Eq. 29's wheel speeds for
        the period's command on the guidance circle, both ``(left, right)``, m/s.
        Default: ``targets`` unchanged.
        """
        return targets


#: Controller name -> speed-command class, in the order :func:`compare` runs them.
SPEED_COMMANDS: Registry[type[SpeedCommand]] = Registry("controller", "tracking.controller")


class GreedyCommand(SpeedCommand):
    """The paper's greedy online method (Sec. 6.1).

    ``V_0d(t) = (dV_0d/dt) t`` with ``dV_0d/dt = greedy_accel``, until a stop command:

    - at ``stop_time`` or once the robot has driven ``stop_distance``: from then on
      ``V_0d`` falls at ``greedy_decel`` from the speed the robot has at the stop
      command (the paper gives dV_0d/dt = -0.04 m/s^2 at t = 8.0 s);
    - by default, on an open course: as soon as the distance left is what stopping
      at ``greedy_decel`` needs, ``V^2 / (2 greedy_decel)``; then
      ``V_0d = sqrt(2 greedy_decel remaining)``, the same constant deceleration anchored
      to the end of the course, so that the robot comes to rest there.

    On a closed course without a stop setting the ramp never stops (Sec. 6.3).

    ``greedy_ramp`` says how the ramp is read. ``"time"`` (default) is Sec. 6.1's
    ``V_0d(t) = (dV_0d/dt) t``: after the limiter has slowed the robot in a bend, the gap
    to ``a t`` is closed on the next straight at the limiter's bound. ``"speed"`` reads
    dV_0d/dt as what Sec. 6.3 calls it, a desired acceleration: ``V_0d = V + (dV_0d/dt)
    h`` from the measured speed V, with h the limiter's prediction horizon, so that
    Eq. 26 requests exactly dV_0d/dt (h = tau bounds the servo's peak acceleration; its
    mean over a control period is ``tau (1 - exp(-dt/tau)) / dt``, 0.91 at the defaults,
    of that). Stop commands are the same in both.
    """

    name = "greedy"

    def __init__(self, problem: Problem, settings: TrackingSettings, plans=None):
        super().__init__(problem, settings, plans)
        self.ramp = settings.greedy_ramp
        self.horizon = self.prediction_horizon()
        self.accel = settings.greedy_accel
        self.decel = settings.greedy_decel
        self.stop_time = settings.stop_time
        self.stop_distance = settings.stop_distance
        self.closed = problem.course.closed
        self._stop_at: float | None = None
        self._stop_speed = 0.0
        self._to_end = False

    @property
    def stopping(self) -> bool:
        """True once the stop command has been given."""
        return self._stop_at is not None

    def desired_speed(self, inp: ControlInput) -> float:
        """V_0d, m/s."""
        if self._stop_at is None:
            if self.stop_time is not None:
                trigger = inp.t >= self.stop_time
            elif self.stop_distance is not None:
                trigger = inp.progress >= self.stop_distance
            else:
                trigger = not self.closed and inp.remaining <= inp.v * inp.v / (2 * self.decel)
                self._to_end = trigger
            if trigger:
                self._stop_at = inp.t
                self._stop_speed = inp.v
        if self._stop_at is None:
            if self.ramp == "speed":
                return inp.v + self.accel * self.horizon
            return self.accel * inp.t
        if self._to_end:
            return math.sqrt(2.0 * self.decel * max(inp.remaining, 0.0))
        return max(0.0, self._stop_speed - self.decel * (inp.t - self._stop_at))


def _plan_time_at(plan: Plan, s: float) -> float:
    """Time (s) at which the plan passes arc length ``s`` (m); exact for constant a per stage."""
    i = min(max(int(np.searchsorted(plan.s, s, side="right")) - 1, 0), len(plan.s) - 2)
    ds = s - plan.s[i]
    v_i = plan.v[i]
    v = math.sqrt(max(v_i * v_i + 2.0 * plan.a[i] * ds, 0.0))
    return float(plan.t[i]) + (2.0 * ds / (v_i + v) if v_i + v > 0 else 0.0)


class _Admissible:
    """The path accelerations a plan's own constraints admit over a control period, fast.

    The plan's constraints (its discretisation, with its servo ripple and margin) on
    the stage around s, interpolated linearly between the stage's two ends
    (:meth:`slipplan.slipmodel.PathConstraints.accel_bounds`, here for one point at a
    time). A tracked plan's grid point stands for the *middle* of a control period (its
    ripple factors' steady terms are taken half a period before and after it,
    :class:`~slipplan.planning.discretisation.ServoBudget`), so a period that starts at
    ``(s, v)`` and holds the path acceleration u is checked at its middle: at
    ``s + v h / 2`` and ``x = v^2 + u v h`` (the squared speed there, to first order in
    h; the ``(u h / 2)^2`` left out is below 1e-4 of x at the plans' accelerations and
    periods), still linear in u inside each norm.
    """

    def __init__(self, plan: Plan):
        disc = plan.discretisation
        self.s = disc.s
        self.closed = disc.closed
        self.n = disc.n_stages
        st, en = disc.start, disc.end
        self.cone = (
            st.cone_accel_coef[:-1],
            en.cone_accel_coef[1:],
            st.cone_v2_coef[:-1],
            en.cone_v2_coef[1:],
        )
        self.radius2 = st.cone_radius**2
        self.row = (
            st.row_accel_coef[:-1],
            en.row_accel_coef[1:],
            st.row_v2_coef[:-1],
            en.row_v2_coef[1:],
        )
        self.bound = st.row_bound

    def __call__(self, s: float, v: float, period: float = 0.0) -> tuple[float, float]:
        """``(u_min, u_max)``, m/s^2 (``u_min > u_max``: none).

        ``s`` (m) and ``v`` (m/s) at the start of a control period of ``period`` s
        (0: at the point itself).
        """
        lead = v * period
        s = s + 0.5 * lead
        if self.closed:
            s = s % float(self.s[-1])
        i = min(max(int(np.searchsorted(self.s, s, side="right")) - 1, 0), self.n - 1)
        w = min(max((s - self.s[i]) / (self.s[i + 1] - self.s[i]), 0.0), 1.0)
        x = v * v
        lo, hi = -math.inf, math.inf
        if self.radius2.size:
            u0, u1, x0, x1 = self.cone
            xc = (1.0 - w) * x0[i] + w * x1[i]
            au = (1.0 - w) * u0[i] + w * u1[i] + lead * xc
            ax = xc * x
            A = np.einsum("ij,ij->i", au, au)
            B = np.einsum("ij,ij->i", au, ax)
            C = np.einsum("ij,ij->i", ax, ax) - self.radius2
            D = B * B - A * C
            with np.errstate(divide="ignore", invalid="ignore"):
                root = np.sqrt(np.maximum(D, 0.0))
                c_lo = np.where(D < 0, -B / A, (-B - root) / A)
                c_hi = np.where(D < 0, -B / A, (-B + root) / A)
            ok = A > 0
            if ok.any():
                lo, hi = float(c_lo[ok].max()), float(c_hi[ok].min())
        if self.bound.size:
            a0, a1, b0, b1 = self.row
            bc = (1.0 - w) * b0[i] + w * b1[i]
            alpha = (1.0 - w) * a0[i] + w * a1[i] + lead * bc
            bx = bc * x
            for al, b, bd in zip(alpha, bx, self.bound, strict=True):
                if al != 0.0:
                    r1, r2 = (-bd - b) / al, (bd - b) / al
                    lo, hi = max(lo, min(r1, r2)), min(hi, max(r1, r2))
        return lo, hi


def _plan_speed_at_time(plan: Plan, t: float) -> float:
    """The plan's speed (m/s) at time ``t`` (s) from its start."""
    i = min(max(int(np.searchsorted(plan.t, t, side="right")) - 1, 0), len(plan.t) - 2)
    return max(0.0, float(plan.v[i] + plan.a[i] * (t - plan.t[i])))


class PlanCommand(SpeedCommand):
    """Track the time-optimal plan: the servo inverted, the plan read where the robot is.

    Every control period the command is the plan's speed one control period h after the
    plan passes the robot's place, ``V_0d = v_plan(t_plan(sigma) + h)``, with sigma the
    robot's progress along the course mapped onto the plan's path
    (:meth:`TrackedPlans.plan_at`). The simulator then sends each wheel the command
    that makes its first-order servo reach Eq. 22's wheel speed for ``V_0d`` exactly at
    the end of the period (:func:`~slipplan.tracking.actuation.servo_command`), so that
    at every control instant the robot has the plan's speed and the guidance's yaw rate
    ``kappa_c V``: no servo lag to cancel, in speed or in yaw, and the within-period
    ripple of the acceleration is the one the plan budgets
    (:func:`slipplan.slipmodel.servo_ripple`). Eq. 26 divides by
    :func:`~slipplan.tracking.actuation.inverted_horizon`, so that the limiter, a safety
    net here, bounds the acceleration at the start of the period, the largest one.

    Why read the plan at the robot's place, not on its clock: a time-optimal profile is
    the upper boundary of the admissible speeds, so at every s it is already at one of
    its limits or must brake for one ahead. A robot that fell behind the plan's clock
    cannot catch up "within the plan's limits" by going faster than ``v_plan(s)``;
    reading the plan at its own s keeps it exactly on those limits, and the time it
    loses is only what it lost before (it loses nothing at the start: from rest the
    inverted servo reaches ``v_plan(h)`` at h, ahead of the plan's linear ramp in
    distance).

    On a closed course the standing-start plan is tracked over the first lap, then the
    periodic lap plan (the one-period look-ahead in time runs on across the seam). At
    the end of an open course (the plan's end within one period) the command is the
    plan's final speed, 0, which the inverted servo reaches at the end of the period
    with a mean deceleration below the plan's; a robot a hair faster than the plan there
    is braked no harder than the plan's final deceleration (``V_0d >= V - a_end h``: at
    a wheel-acceleration limit both wheels would saturate alike and bend the path at the
    stop), and past the plan's end the command keeps braking at that deceleration.
    """

    name = "plan"
    needs_plans = True
    inverts_servo = True

    def __init__(self, problem: Problem, settings: TrackingSettings, plans: TrackedPlans):
        super().__init__(problem, settings, plans)
        self.period = settings.control_period
        self.tau = settings.servo_time_constant
        self.length = problem.course.length
        self.closed = problem.course.closed
        #: The last stage's deceleration of the (open-course) plan, m/s^2.
        self.final_decel = abs(float(plans.first.a[-1]))
        self._admissible: dict[int, _Admissible] = {}

    def limiter_epsilons(self) -> tuple[float, float]:
        """``plan_epsilon`` from the upper bound, no lower bound at all.

        The limiter is a safety net here: the plan brakes at the friction limit on
        purpose, and a net that held that braking back (where its model of the coming
        period is a hair tighter than the plan's) would leave the robot above a profile
        it can then never get back under.
        """
        return self.settings.plan_epsilon, -math.inf

    def prediction_horizon(self) -> float:
        """h of Eq. 26/28 for this command, s (:func:`inverted_horizon`)."""
        return inverted_horizon(self.period, self.tau)

    def guidance_speed(self, progress: float, v: float) -> float:
        """The speed that schedules the look-ahead ``L = L0 + c V^2``, m/s.

        The planned speed there (:attr:`TrackedPlans.lookahead_speed`) when the plans
        were made on a predicted driven path, else the measured speed ``v``: with a
        speed-scheduled look-ahead the path the guidance drives depends on the speed
        almost one for one (a faster robot looks further and cuts more), and scheduling
        on the speed the path was predicted with makes the run drive that path.
        """
        schedule = self.plans.lookahead_speed
        return v if schedule is None else schedule(progress)

    def tracked_here(self, inp: ControlInput) -> tuple[Plan, float]:
        """The plan that applies where the robot is, and its arc length along it, m."""
        return self.plans.plan_at(inp.progress, self.length)

    def admissible(self, plan: Plan) -> _Admissible:
        """The path accelerations ``plan``'s own constraints admit (cached per plan)."""
        admissible = self._admissible.get(id(plan))
        if admissible is None:
            admissible = self._admissible[id(plan)] = _Admissible(plan)
        return admissible

    def desired_speed(self, inp: ControlInput) -> float:
        """V_0d, m/s: the speed to have at the end of this control period."""
        plan, sigma = self.tracked_here(inp)
        final_decel = abs(float(plan.a[-1])) if self.plans.periodic is None else 0.0
        if self.plans.periodic is None and sigma >= plan.s[-1]:
            return max(0.0, inp.v - final_decel * self.period)
        t = _plan_time_at(plan, sigma) + self.period
        if t <= plan.traversal_time:
            target = _plan_speed_at_time(plan, t)
        elif self.plans.periodic is None:
            # The plan ends within this period: stop, but no harder than the plan stops.
            target = max(float(plan.v[-1]), inp.v - final_decel * self.period)
        else:
            lap = self.plans.periodic
            target = _plan_speed_at_time(lap, (t - plan.traversal_time) % lap.traversal_time)
        # A robot that fell behind its plan (slower than the plan where it is) catches
        # up no faster than the plan's own constraints allow over the coming period
        # (checked at its middle, where the plan's grid points stand). Braking is
        # not held back: the target never brakes harder than the plan does plus what
        # returns the robot to the plan within the period, and a robot left above a
        # profile that brakes at the friction limit could never get back under it.
        lo, hi = self.admissible(plan)(sigma, inp.v, self.period)
        accel = self.bounded((target - inp.v) / self.period, lo, hi)
        return inp.v + accel * self.period

    def bounded(self, accel: float, lo: float, hi: float) -> float:
        """The path acceleration to command, m/s^2, from the one the plan asks for and
        the interval ``[lo, hi]`` its constraints admit over the coming period: catching up
        is held to ``hi``, braking is not held back (see :meth:`desired_speed`)."""
        return min(accel, hi)


class CurvatureCommand(SpeedCommand):
    """The curvature-regulated speed rule of pure-pursuit navigation stacks (baseline).

    The target speed is the smallest of the speed cap (``ControlInput.v_cap``),
    ``sqrt(a_lat_max / |kappa_c|)`` with ``kappa_c`` the curvature of the pure-pursuit
    arc to the look-ahead point (the guidance circle, as regulated pure pursuit uses),
    and, on an open course, ``sqrt(2 decel remaining)`` (approach to the goal). The
    command then moves towards it by at most ``accel dt`` up and ``decel dt`` down per
    control period, as a velocity smoother does.

    Defaults: ``a_lat_max`` is the lowest ``mu_static g`` of the load; ``accel`` and
    ``decel`` are the same number, capped at the robot's ``max_wheel_accel``: the
    friction budget, entered for each axis on its own, which is how a user of a
    navigation stack who knows the load (and the drives) sets the limits.
    The rule looks neither at the yaw acceleration nor at where the objects stand, and
    it lets the tangential and lateral accelerations add up.
    """

    name = "curvature"

    def __init__(self, problem: Problem, settings: TrackingSettings, plans=None):
        super().__init__(problem, settings, plans)
        mu_g = problem.friction_budget
        self.lateral = (
            mu_g if settings.curvature_lateral_accel is None else settings.curvature_lateral_accel
        )
        axis = min(mu_g, problem.robot.max_wheel_accel)
        self.accel = axis if settings.curvature_accel is None else settings.curvature_accel
        self.decel = axis if settings.curvature_decel is None else settings.curvature_decel
        self.dt = settings.control_period
        self.closed = problem.course.closed
        self._last = 0.0

    def default_limiter(self) -> bool:
        """Whether the limiter is on unless the caller says otherwise (never: baseline)."""
        return False

    def desired_speed(self, inp: ControlInput) -> float:
        """V_0d, m/s."""
        target = inp.v_cap
        k = abs(inp.kappa_c)
        if k > 0:
            target = min(target, math.sqrt(self.lateral / k))
        if not self.closed:
            target = min(target, math.sqrt(2.0 * self.decel * max(inp.remaining, 0.0)))
        cmd = min(max(target, self._last - self.decel * self.dt), self._last + self.accel * self.dt)
        self._last = cmd
        return cmd


# Registration order is the order of compare(): the plan first, then the paper's
# online method, then the navigation stacks' baseline.
for _command in (PlanCommand, GreedyCommand, CurvatureCommand):
    SPEED_COMMANDS.register(_command)
# The replanning command registers itself after these, when slipplan.tracking (whose
# __init__ imports slipplan.tracking.replan) is imported, as any import of this module
# does first.
