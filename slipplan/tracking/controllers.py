"""The ways of choosing the speed command V_0d, and their registry.

Every control period the simulator asks the speed command for the desired speed V_0d
(before the limiter); the guidance turns it into wheel commands. The commands are
classes registered in :data:`SPEED_COMMANDS` (the one list: ``[tracking] controller``,
the command line's ``--controller`` and :func:`~slipplan.tracking.compare` read it),
built with one signature, ``Command(problem, settings, plans)``:

- ``"greedy"`` -- the paper's online method (Sec. 6.1): ``V_0d = (dV_0d/dt) t``, then a
  stop command (:class:`GreedyCommand`). With the limiter off it reproduces the paper's
  unrestricted runs.
- ``"plan"`` -- the time-optimal plan of :func:`slipplan.plan`, read at the projected arc
  length with a preview that cancels the servo lag (:class:`PlanCommand`).
- ``"curvature"`` -- the rule of standard pure-pursuit navigation stacks:
  ``v <= sqrt(a_lat_max / |kappa_c|)`` with fixed acceleration and deceleration limits
  (:class:`CurvatureCommand`).

Each command also states whether it needs the tracked plans (``needs_plans``), whether
the limiter is on by default (``default_limiter``: ``greedy`` and ``plan`` follow
``[tracking].limiter``; ``curvature`` is common practice, which has no slip limiter, so
it is off unless asked for) and the limiter's epsilons (``limiter_epsilons``).
A new command is a class decorated with ``@SPEED_COMMANDS.register``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slipplan.planning.result import Plan
from slipplan.problem import Problem, TrackingSettings
from slipplan.registry import Registry

__all__ = [
    "SPEED_COMMANDS",
    "SpeedCommand",
    "ControlInput",
    "CurvatureCommand",
    "GreedyCommand",
    "PlanCommand",
    "TrackedPlans",
    "PLAN_EPSILON_FRACTION",
]

#: Default epsilon of the ``plan`` controller's safety-net limiter, as a fraction of the
#: lowest mu_static g of the load (see ``TrackingSettings.plan_epsilon``).
PLAN_EPSILON_FRACTION = 0.1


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
    """

    t: float
    progress: float
    remaining: float
    v: float
    kappa_c: float
    v_cap: float = math.inf


@dataclass(frozen=True)
class TrackedPlans:
    """The plans a ``plan`` run tracks (and every run is compared against).

    Attributes
    ----------
    first : Plan
        Open course: the plan from rest to rest. Closed course: the standing-start lap,
        from rest into the periodic lap's seam speed.
    periodic : Plan or None
        Closed course: the periodic lap, driven from the second lap on.
    friction_margin : float
        The friction margin both were planned with.
    """

    first: Plan
    periodic: Plan | None
    friction_margin: float

    def reference_time(self, laps: int) -> float:
        """Traversal time of the tracked plans over the run, s (laps on a closed course)."""
        if self.periodic is None:
            return self.first.traversal_time
        return self.first.traversal_time + (laps - 1) * self.periodic.traversal_time

    def plan_at(self, progress: float, length: float) -> tuple[Plan, float]:
        """The plan that applies at ``progress`` (m) and the arc length along it, m."""
        if self.periodic is None or progress < length:
            return self.first, progress
        return self.periodic, (progress - length) % length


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

    def __init__(self, problem: Problem, settings: TrackingSettings, plans: TrackedPlans | None):
        self.problem = problem
        self.settings = settings
        self.plans = plans

    def default_limiter(self) -> bool:
        """Whether the limiter is on unless the caller says otherwise."""
        return self.settings.limiter

    def limiter_epsilons(self) -> tuple[float, float]:
        """The limiter's epsilons kept from its upper and from its lower bound, m/s^2."""
        return self.settings.epsilon, self.settings.epsilon

    def desired_speed(self, inp: ControlInput) -> float:
        """V_0d, m/s."""
        raise NotImplementedError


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
        from slipplan.tracking.limiter import prediction_horizon

        super().__init__(problem, settings, plans)
        self.ramp = settings.greedy_ramp
        self.horizon = prediction_horizon(settings.control_period, settings.servo_time_constant)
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


def _plan_speed_at_time(plan: Plan, t: float) -> float:
    """The plan's speed (m/s) at time ``t`` (s) from its start."""
    i = min(max(int(np.searchsorted(plan.t, t, side="right")) - 1, 0), len(plan.t) - 2)
    return max(0.0, float(plan.v[i] + plan.a[i] * (t - plan.t[i])))


class PlanCommand(SpeedCommand):
    """Track the time-optimal plan.

    ``V_0d = v_plan(t_plan(s) + tau_p)``: the speed the plan has ``tau_p`` seconds after
    it passes the projected arc length s, with ``tau_p = plan_preview`` (default the
    servo time constant). A first-order servo of time constant tau trails a speed ramp
    by ``a tau``, so this preview cancels the lag (to first order it is
    ``v(s) + a(s) tau_p``). Reading the preview in time, not in arc length, also starts
    the robot from rest, at the start and after a stop the plan makes at a curvature
    jump. On a closed course the standing-start plan is tracked over the first lap,
    then the periodic lap plan (the preview runs on across the seam). At the end of an
    open course (once the preview runs past the plan's end, or the robot past the
    course's end) the command keeps braking at the plan's final deceleration,
    ``V_0d = V - a_end tau_p``, until the robot is at rest: a jump of the command to 0
    would make the servo brake at ``V / tau``, harder than the plan allows. Likewise, on
    the plan's last braking arc the command never asks for more than the plan's own
    deceleration there (``V_0d >= V + a(s) tau_p``).
    """

    name = "plan"
    needs_plans = True

    def __init__(self, problem: Problem, settings: TrackingSettings, plans: TrackedPlans):
        super().__init__(problem, settings, plans)
        self.preview = (
            settings.servo_time_constant if settings.plan_preview is None else settings.plan_preview
        )
        self.length = problem.course.length
        self.closed = problem.course.closed
        #: The last stage's deceleration of the (open-course) plan, m/s^2.
        self.final_decel = abs(float(plans.first.a[-1]))
        #: Arc length where the plan's last braking arc (down to rest) begins, m.
        accelerating = np.flatnonzero(plans.first.a[:-1] >= 0.0)
        self.final_braking_start = (
            float(plans.first.s[accelerating[-1] + 1]) if accelerating.size else 0.0
        )

    def limiter_epsilons(self) -> tuple[float, float]:
        """``plan_epsilon`` (default :data:`PLAN_EPSILON_FRACTION` of the load's friction
        budget) from the upper bound, none from the lower (the limiter is a safety net:
        the plan brakes at the friction limit on purpose)."""
        eps = self.settings.plan_epsilon
        if eps is None:
            eps = PLAN_EPSILON_FRACTION * self.problem.friction_budget
        return eps, 0.0

    def _final_braking(self, v: float) -> float:
        """Command that brakes a first-order servo at the plan's final deceleration, m/s."""
        return max(0.0, v - self.final_decel * self.preview)

    def desired_speed(self, inp: ControlInput) -> float:
        """V_0d, m/s."""
        if not self.closed and inp.progress >= self.length:
            return self._final_braking(inp.v)
        plan, s = self.plans.plan_at(inp.progress, self.length)
        t = _plan_time_at(plan, s) + self.preview
        if t <= plan.traversal_time:
            v_cmd = _plan_speed_at_time(plan, t)
            if plan is self.plans.first and not self.closed and s >= self.final_braking_start:
                # On the plan's last braking arc, never ask the servo for more than the
                # plan's own deceleration: where the braking curve steepens towards the
                # stop, a robot slightly ahead of the plan would brake at (V - V_0d)/tau.
                a_here = float(plan.acceleration_at(s))
                v_cmd = max(v_cmd, inp.v + min(a_here, 0.0) * self.preview)
            return v_cmd
        if self.plans.periodic is None:
            return self._final_braking(inp.v)
        lap = self.plans.periodic
        return _plan_speed_at_time(lap, (t - plan.traversal_time) % lap.traversal_time)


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
