"""Replanning in the loop: the ``replan`` speed command (issue 12, item 2).

:class:`ReplanCommand` tracks its plan exactly as the ``plan`` controller does
(:class:`~slipplan.tracking.controllers.PlanCommand`: the servo inverted, the plan read
where the robot is, catching up no faster than the plan's own constraints allow), but
every ``[tracking] replan_period`` (default 0.1 s, at least one control period) it
replaces that plan by a new speed profile from the measured place and speed to rest at
the end of the course (or at the end of a receding window of ``replan_window`` m).

**What is replanned.** Only the speed profile (with the friction and the servos'
saturation as measured, below). The path, its grid and every
constraint on it are those of the tracked plan of :func:`~slipplan.tracking.
tracked_plan.tracked_plans` (planned on the path the guidance drives, with the servo's
ripple budgeted, :mod:`slipplan.tracking.tracked_plan`), made once before departure;
the native kernel's per-stage bands (:func:`slipplan.planning.native_backend.
kernel_arrays`) are computed once too (again only when the friction estimate
changes), and a replanning is the native kernel's backward pass over the stages ahead
and its greedy forward pass (:mod:`slipplan.planning.native_kernel`; TOPP-RA's two
passes, the time-optimal profile of the discretised problem wherever the greedy step is
optimal: no certificate and no barrier polish, which a 10 ms control period has no
room for). ``benchmarks/bench_replan.py`` measures one call.

**Where the profile starts.** At the robot: at the measured arc length (mapped onto the
plan's path) and the measured speed, with the part of the robot's stage that lies ahead
of it as the first, shorter stage (its constraints are the stage's own, at its two grid
points). When the measured speed is outside the controllable set there, the profile
starts from the nearest end of the set: from its upper bound when the robot is faster
than it can still brake from (for example after the friction estimate or the servo
estimate was lowered; ``Profile.clipped`` says so), the fastest one that is still
feasible from where the robot should be. The command then brakes at once, but, unlike
the ``plan`` command above its plan (which returns onto it within the period, braking
never held back), no harder than the profile's constraints admit at the robot's state
(:meth:`ReplanCommand.bounded`) when the servo estimate could deliver more than that:
the clipped start is below the robot by the whole gap, and returning onto it within
one 10 ms period asks the load for all of it at once. On a made-up chicane (a mug of
mu_s 0.15, both servos at 0.3 m/s^2 for 2 s from 0.5 s) a servo probe undone after the
recovery left the robot, in a bend, 1 % faster than the bound of the set of the
estimate undone to, and the return asked 1.33 m/s^2 where the constraints admitted
0.79: the mug broke away at 1.06 of its friction (``tests/test_replan.py``). Where the
constraints admit nothing at the robot's state, or the servo is believed saturated
below what they admit, the command is ``plan``'s: a saturated servo gives what it can.
How the two wheels share it is :meth:`ReplanCommand.wheel_targets`'s: while the servo is
believed saturated, the turn the guidance circle asks for first, braking with what is
left of the reach. (Sent as Eq. 29 gives them, a request beyond the saturation saturates
both wheels braking alike and freezes the yaw rate: on the waiter tray, both servos at
0.3 m/s^2 for 2 s from 1.0 s, at 1.31 rad/s for 0.25 s in a bend; the robot left the
path by 30 mm, and the guidance's catch-up at the wheels' full acceleration once they
recovered slid both glasses off.) The price of ``plan``'s request: a servo that
recovers while the robot is above its set delivers it for the one period before the
estimate sees it (on the chicane without the wheel-target rule, with a probe of 15 %, a
slip of 11 ms). The profile ends at rest at the course's end (or the window's).

**Friction learned online.** The controller keeps an estimate ``f`` of the true friction
as a fraction of the file's; the plans it makes scale the friction cones and the
rotational-slip limits by it (both are proportional to mu, Eq. 17-18), each object's by
its own estimate (the discretisation's labels ``friction:<name>`` and
``rotation:<name>`` name the object). ``replan_learn_scope`` says whose estimate a creep
lowers:

- ``"load"`` (default): one estimate for the whole load, the tray more slippery than
  the file says (a wet tray); a creep of any object lowers it, and every object is
  planned at it from then on, before it has crept itself;
- ``"object"``: one estimate per object, that item more slippery than the file says (a
  wet glass); a creep lowers the creeping object's estimate only, and the others keep
  their friction where they bind. A plan with a blanket margin on mu slows the robot
  for every object wherever any binds: on notebook 06's corner with cup1 20 % more
  slippery, ``replan`` arrives 0.05 s before the plan with a margin of 1.25, and 0.09 s
  on an S-bend where each cup binds alone in one bend
  (``tests/test_replan.py``). The price is that each object must show its own low
  friction, and one whose first demand above it comes in a bend slides there: on that
  corner a wet cup2 alone (its demand on the straight is 0.66 of its friction) slides
  31 mm in the bend, lost; with *both* cups 20 % more slippery, cup2 is still planned
  at the file's friction after cup1's creep on the straight, first creeps in the bend
  at speed and slides for 0.8 s (with ``"load"`` it never moves).

  :attr:`ReplanCommand.friction_estimates` gives each object's estimate,
  :attr:`ReplanCommand.friction_estimate` the lowest, and
  :attr:`ReplanCommand.friction_history` each change of the scales the plans use.

The estimates start at ``replan_friction_scale`` (1.0: the file is right; the user may
pass what today's tray is known to be, at the start of each leg: one number, or a table
by object name whose differing values need the ``"object"`` scope to learn), and with
``replan_learn`` (default) they are lowered from what the robot can see (below, ``f`` is
the estimate of the creeping object, the load's with ``"load"``):

- *creep*: an object is seen to move on the tray (a tray camera or tactile sensor; in
  the simulator an object that is not stuck, or broke away during the last control
  period);
- *break-away demand*: the friction the object needed over the control period in which
  it broke away, ``|f*| / (mu_s m g)`` with the file's mu_s, which the robot computes
  from its own measured motion and the object's place
  (:attr:`~slipplan.tracking.controllers.ControlInput.period_demand`): friction that
  did not hold, so an upper bound ``d`` of the true one.

At a break-away (a first creep, or a creep again after the object stuck) at a demand
``d`` below ``f`` (the plans asked no more than ``f`` holds, so ``f`` is too high),
``f`` falls by :data:`LEARN_STEP` and to at most ``(1 - LEARN_BACKOFF) d`` (``d`` is
the translational demand: an object with a footprint that breaks away spinning at a lower
one lowers ``f`` to that, on the safe side). A break-away
at a demand above ``f`` says nothing about the friction being lower than believed: the
robot itself left its plan (a disturbance that holds the speed where a cup needs the
robot to accelerate, or the jolt of another object's creep), and the creep is then
not counted as evidence (no step, no kinetic plans). While an object that gave evidence
creeps, the plans use the kinetic friction, ``f * min(mu_k / mu_s)`` over the objects
that share ``f`` (the load, or the object itself), so that the creeping object is
decelerated relative to the tray and sticks again, and
``f`` falls by :data:`LEARN_STEP` at each replanning until it does, unless the robot is
above what the kinetic plans allow (the profile starts at their bound, ``clipped``, and
the robot brakes at once, as hard as the kinetic plans' constraints admit (see "Where
the profile starts"): a lower estimate would only brake harder, which in a bend adds to the
creeping object's demand, and leave the estimate lower than the creep showed; on
notebook 06's corner, a tray 10 % more slippery than the file says, it did: an
estimate of 0.51 of the file's instead of 0.78, 6 % more time); an object that only
stuck again once the kinetic plans came down to the true kinetic friction leaves ``f``
at about the true friction, so ``f`` falls by ``LEARN_BACKOFF`` once more when it
sticks. Once every object is stuck again the plans return to ``f``. Each change of the
scales the plans use replans at once; the kernel's bands are cached per distinct vector
of scales (:meth:`Replanner.arrays`).

The demand of a break-away period is its largest, which can exceed the true friction
when the demand jumps within the step in which the object broke (from rest the inverted
servo brings the acceleration up to the wheels' cap at once: on notebook 06's corner
cup1's demand on the first straight is 0.824 of the file's friction from the first
period on, and it breaks away at that demand when the true friction is 0.8 or 0.7, at
0.66 when it is 0.6). The estimate is right after one break-away when the true friction
is within ``LEARN_BACKOFF`` of that demand; below, the creep goes on under the kinetic
plans and ``f`` falls at each replanning until the object sticks, and then once more.
Learning from creep means the first creep happens: the estimate
cannot be lowered before the friction has shown that it is lower, and a first creep
inside a bend at speed slides on until the robot has shed the centripetal demand (a
run that must not creep at all is given ``replan_friction_scale`` instead).
The estimate is never raised. ``replan_learn = false`` keeps ``f`` at
``replan_friction_scale``.

**The servos' saturation measured online** (``replan_servo_learn``, default true). The
``plan`` controller inverts a servo model (:mod:`slipplan.tracking.actuation`: a
first-order lag saturating at ``servo_max_accel``, else the robot's
``max_wheel_accel``); a servo that saturates lower (a weak battery, a hot motor, a
wheel on a ramp) delivers less than it is asked for, and a robot that does not know it
brakes for the next bend as its plan says, gets less and enters it too fast. Each
control period the controller reads each wheel's measured speed (wheel odometry,
:attr:`~slipplan.tracking.controllers.ControlInput.wheel_speeds`) against the model's
response to the command the wheel held over the last period
(:attr:`~slipplan.tracking.controllers.ControlInput.wheel_commands`: what the robot
sent, after the speed cap, the limiter and a disturbance, so that a command they clipped
is not taken for a weak servo), with :func:`~slipplan.tracking.actuation.servo_evidence`:

- a wheel that fell short of the model's response (by more than
  :data:`~slipplan.tracking.actuation.SATURATION_RTOL` of the period's change) shows a
  saturation: the estimate becomes the saturation that explains its response (exact for
  a first-order servo, whether it saturated for the whole period or part of it; the
  lower of the two wheels when both fell short);
- a period the model predicts shows the servo delivering its peak acceleration: the
  estimate rises to that peak over ``1 - WHEEL_HEADROOM`` if that is higher (the plans
  ask peaks of at most that fraction of the estimate, so none above what was delivered);
  and when that peak was the estimate's full one (the plans ran at the estimate and got
  it) the estimate is *probed* :data:`SERVO_PROBE` (25 %) higher, at most once per
  ``replan_period``: the probe stands while the next period asks for it and gets it, is
  undone when the next period does not ask for it (a probe is never left untested for a
  later braking to find wrong), and a period that falls short sets the estimate to the
  saturation measured. A command below the cap shows nothing more than it delivered.

The estimate (:attr:`ReplanCommand.servo_estimate`, m/s^2; its changes in
:attr:`ReplanCommand.servo_history`) moves only by more than :data:`SERVO_DEADBAND` (1 %)
and replans at once when it does; it is the model's saturation at most, and it snaps
back to it within the dead band. The plans give a servo saturating at the estimate the
wheel-acceleration limit :func:`~slipplan.tracking.tracked_plan.actuated_problem` gives
one (its headroom and ripple budget): the ``"wheel_accel"`` rows are scaled by
:meth:`ReplanCommand.wheel_scale`. A saturated servo is assumed saturated both ways: a
saturation measured while speeding up lowers the braking the plans count on. It lowers:

- the controllable sets (the backward pass): every profile brakes for the bends and the
  end as a servo saturating at the estimate can, so braking starts early enough;
- the speeding up only where the path turns (:func:`_scaled_where_turning`: where the
  two wheels' rows differ by more than :data:`STRAIGHT_RTOL`). On a straight the
  profile asks the full limit: a servo that saturates lower delivers what it can to
  both wheels alike (what ``plan`` gets, so a saturation that ends before the braking
  costs ``replan`` what it costs ``plan``), and one that has recovered shows it at once.
  In a turn a wheel asked for more than its servo delivers bends the path (the outer
  wheel saturates, the other does not, the yaw lags the bend) and a cup that binds
  there slides (measured on notebook 06's corner: a version that sped up at the full
  limit in the bend too lost cup2 there under a saturation of 0.6 m/s^2).

On notebook 06's corner with both servos saturated at 0.2 m/s^2 from 0.3 s for 3 s (the
straight, the braking for the bend and the bend), ``plan`` enters the bend too fast and
loses a cup; ``replan`` measures 0.2 in the first saturated period, completes in 5.83 s
without a slip (4.27 s undisturbed) and is back at the model's 1.0 m/s^2 after the servo
recovers (``tests/test_replan.py``, also for saturations of 0.15 to 0.6 m/s^2 from 0.1
to 0.5 s). What it cannot do: a saturation that first shows in the braking for a bend
(the robot already brakes at the wheels' limit when it finds out) comes too late for
any controller; a servo that recovers while the plans do not ask for the estimate's
full acceleration (cruising, or braking where friction binds first) is found only when
they next do. Without a finite servo model (no ``servo_max_accel`` nor
``max_wheel_accel``: no wheel rows to lower) the estimate is off. A servo that behaves
as its model leaves every period as the model predicts: the estimate never moves and
the run is the one without it.

Open courses only (a closed course's rest of the course is endless, and a window over
the seam would need the periodic lap's grid tiled); the run's metrics report
``replan_calls``, ``replan_time_median_s`` and ``replan_time_max_s``
(:meth:`slipplan.tracking.run.Run.metrics`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping
from types import SimpleNamespace

import numpy as np

from slipplan import limits as lim
from slipplan import slipmodel as sm
from slipplan.errors import ProblemError
from slipplan.planning.discretisation import Discretisation
from slipplan.problem import Problem, TrackingSettings
from slipplan.tracking.actuation import servo_evidence
from slipplan.tracking.controllers import (
    SPEED_COMMANDS,
    ControlInput,
    PlanCommand,
    TrackedPlans,
)
from slipplan.tracking.tracked_plan import WHEEL_HEADROOM, actuated_problem

__all__ = [
    "LEARN_BACKOFF",
    "LEARN_STEP",
    "MIN_FRICTION_SCALE",
    "MIN_SERVO_FRACTION",
    "SERVO_DEADBAND",
    "SERVO_PROBE",
    "STRAIGHT_RTOL",
    "Profile",
    "Replanner",
    "ReplanCommand",
    "object_names",
]

#: Relative back-off of the learned friction below the demand at which an object broke
#: away (an upper bound of the true friction), and below the estimate at which a long
#: creep stopped.
LEARN_BACKOFF = 0.05
#: The friction estimate falls by this fraction at each break-away below the estimate
#: and at each replanning while such an object still creeps.
LEARN_STEP = 0.05
#: The learned friction estimate is never lowered below this fraction of the file's.
MIN_FRICTION_SCALE = 0.05
#: The servo estimate changes (and the robot replans) only when the evidence moves it
#: by more than this fraction (below WHEEL_HEADROOM, so that the plans' braking stays
#: within a saturation a hair below the estimate).
SERVO_DEADBAND = 0.01
#: A grid point is on a straight, where a replanned profile speeds up at the full wheel
#: limit whatever the servo estimate, when its two wheels' accelerations differ by at
#: most this fraction (:func:`_scaled_where_turning`).
STRAIGHT_RTOL = 0.01
#: A period whose wheels delivered the full acceleration the estimate lets the plans
#: ask raises the estimate by this fraction (at most once per replan_period), so that
#: the plans probe whether the servo has recovered.
SERVO_PROBE = 0.25
#: The servo estimate is never lowered below this fraction of the model's saturation.
MIN_SERVO_FRACTION = 0.01
#: While the servo is believed saturated, the wheel targets are left to the servo's
#: own clipping when that turns the robot to within this (m/s, half the change of the
#: wheels' speed difference) of the turn the reach allows
#: (:meth:`ReplanCommand.wheel_targets`).
_TURN_ATOL = 1e-9
#: The constraint kinds whose bounds are proportional to an object's mu (labels
#: ``"friction:<name>"``, Eq. 17, and ``"rotation:<name>"``, Eq. 18).
_SCALED_KINDS = ("friction", "rotation")

#: The label of the wheel-acceleration rows (both wheels), which the servo estimate
#: scales.
_WHEEL_KIND = "wheel_accel"

#: A friction scale: one fraction for every object, or one per object by name.
FrictionScale = float | Mapping[str, float]


@dataclasses.dataclass(frozen=True)
class Profile:
    """A replanned speed profile along the tracked plan's path, from ``s[0]`` on.

    Attributes
    ----------
    s : ndarray, shape (n+1,)
        Arc length along the tracked plan's path, m (a slice of its grid).
    v : ndarray, shape (n+1,)
        Speed, m/s.
    a : ndarray, shape (n,)
        Path acceleration of each stage, m/s^2 (constant over the stage).
    t : ndarray, shape (n+1,)
        Time from the profile's start, s.
    discretisation : Discretisation
        The constraints it was planned with (the friction estimate applied; with
        ``wheel_scale < 1`` the wheel-acceleration limit scaled where the path turns),
        which it satisfies everywhere.
    clipped : bool
        Whether the measured start speed was outside the controllable set and the
        profile starts from its nearest end instead.
    wheel_scale : float
        The fraction of the tracked plan's wheel-acceleration limit the profile's
        controllable sets (where it must brake) were planned with, and its speeding up
        where the path turns; on a straight it speeds up at the full limit
        (:meth:`Replanner.__call__`).
    """

    s: np.ndarray
    v: np.ndarray
    a: np.ndarray
    t: np.ndarray
    discretisation: Discretisation
    clipped: bool = False
    wheel_scale: float = 1.0

    @property
    def traversal_time(self) -> float:
        """Time from the profile's start to its end, s."""
        return float(self.t[-1])

    def speed_at(self, s) -> np.ndarray:
        """Speed at arc length ``s`` (m), m/s (constant acceleration per stage)."""
        s = np.clip(np.asarray(s, dtype=float), self.s[0], self.s[-1])
        i = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.a) - 1)
        return np.sqrt(np.maximum(self.v[i] ** 2 + 2.0 * self.a[i] * (s - self.s[i]), 0.0))


def object_names(disc: Discretisation) -> tuple[str, ...]:
    """The objects named by ``disc``'s friction and rotational-slip labels, in order."""
    names: dict[str, None] = {}
    for lab in (*disc.start.cone_label, *disc.start.row_label):
        kind, _, name = lab.partition(":")
        if kind in _SCALED_KINDS:
            names[name] = None
    return tuple(names)


def _scaled(
    disc: Discretisation, scales: Mapping[str, float], wheel: float = 1.0
) -> Discretisation:
    """``disc`` with each object's friction cones and rotational-slip limits scaled.

    ``scales`` maps an object's name to the fraction of its friction the plans use
    (both the friction circle, Eq. 17, and the rotational limit, Eq. 18, are
    proportional to mu); an object it does not name keeps 1. ``wheel`` scales the
    wheel-acceleration rows (label ``"wheel_accel"``, both wheels).
    """
    if all(v == 1.0 for v in scales.values()) and wheel == 1.0:
        return disc

    def factors(labels, kind):
        out = np.ones(len(labels))
        for j, lab in enumerate(labels):
            k, _, name = lab.partition(":")
            if k == kind:
                out[j] = scales.get(name, 1.0)
            elif k == _WHEEL_KIND:
                out[j] = wheel
        return out

    out = {}
    for side in ("start", "end"):
        pc = getattr(disc, side)
        radius = pc.cone_radius * factors(pc.cone_label, "friction")
        bound = pc.row_bound * factors(pc.row_label, "rotation")
        out[side] = dataclasses.replace(pc, cone_radius=radius, row_bound=bound)
    return dataclasses.replace(disc, **out)


def _scaled_where_turning(disc: Discretisation, wheel: float) -> Discretisation:
    """``disc`` with its wheel-acceleration rows scaled by ``wheel`` where the path turns.

    A grid point is on a straight when the two wheels' rows agree to within
    :data:`STRAIGHT_RTOL`: their coefficients of u differ by ``T |kappa|`` and those of
    ``v^2`` by ``T |kappa'|``, the latter weighed at the point's top speed against the
    wheels' limit. There the rows keep their bound; elsewhere both rows' coefficients
    are divided by ``wheel`` (``|alpha u + beta x| <= wheel b``), per grid point.
    """
    if wheel == 1.0:
        return disc
    out = {}
    for side in ("start", "end"):
        pc = getattr(disc, side)
        cols = [j for j, lab in enumerate(pc.row_label) if lab == _WHEEL_KIND]
        if not cols:
            return disc
        acc, v2 = pc.row_accel_coef.copy(), pc.row_v2_coef.copy()
        bound = float(np.min(pc.row_bound[cols]))
        turns = (np.ptp(acc[:, cols], axis=1) > 2.0 * STRAIGHT_RTOL) | (
            np.ptp(v2[:, cols], axis=1) * pc.v2_upper > 2.0 * STRAIGHT_RTOL * bound
        )
        factor = np.where(turns, 1.0 / wheel, 1.0)[:, None]
        acc[:, cols] *= factor
        v2[:, cols] *= factor
        out[side] = dataclasses.replace(pc, row_accel_coef=acc, row_v2_coef=v2)
    return dataclasses.replace(disc, **out)


class Replanner:
    """Fast replanning of the speed profile on a fixed discretisation (native kernel).

    Parameters
    ----------
    disc : Discretisation
        The path's grid and constraints (an open course's).
    kernel : str, optional
        ``"auto"``, ``"compiled"`` (default: the control loop calls it thousands of
        times) or ``"interpreted"``.
    """

    def __init__(self, disc: Discretisation, kernel: str | None = None, calls: int = 1):
        from slipplan.planning.native_backend import (
            EVALUATIONS_OPEN,
            INTERPRETED_COST,
            kernel_arrays,
            kernel_module,
        )

        self.base = disc
        #: The objects whose friction a scale can change, in the order of its keys.
        self.objects = object_names(disc)
        n_bands = 2 * (len(disc.start.cone_radius) + len(disc.start.row_bound))
        work = INTERPRETED_COST * disc.n_stages * (n_bands + 1) * EVALUATIONS_OPEN * calls
        self.nk = kernel_module(disc.n_stages, n_bands, False, kernel, work)
        self._kernel_arrays = kernel_arrays
        self._arrays: dict[tuple[float, ...], tuple] = {}
        # The kernel's first calls (a compile, or loading its disk cache), here rather
        # than in the first timed replanning: one from rest, one from inside a stage.
        self(float(disc.s[0]), 0.0)
        self(0.5 * float(disc.s[0] + disc.s[1]), 0.0)

    def scales(self, scale: FrictionScale) -> tuple[float, ...]:
        """Each object's friction scale, in the order of :attr:`objects`.

        ``scale`` is one fraction for every object, or a mapping from object names to
        fractions (an object it does not name keeps 1).
        """
        if not isinstance(scale, Mapping):
            return (float(scale),) * len(self.objects)
        unknown = [name for name in scale if name not in self.objects]
        if unknown:
            raise ProblemError(
                f"no object named {unknown[0]!r}; the objects are {', '.join(self.objects)}",
                key="scale",
            )
        return tuple(float(scale.get(name, 1.0)) for name in self.objects)

    @property
    def has_wheel_limit(self) -> bool:
        """Whether the discretisation has wheel-acceleration rows (a wheel scale acts)."""
        return _WHEEL_KIND in self.base.start.row_label

    def arrays(self, scale: FrictionScale, wheel: float = 1.0, turning: bool = False) -> tuple:
        """``(disc, bands, x_cap, deltas)`` at a friction scale and a scale of the
        wheel-acceleration limit: everywhere, or with ``turning`` only where the path
        turns (:func:`_scaled_where_turning`); cached per vector of scales."""
        if wheel == 1.0:
            turning = False
        scales = self.scales(scale)
        key = (*scales, float(wheel), turning)
        out = self._arrays.get(key)
        if out is None:
            by_name = dict(zip(self.objects, scales, strict=True))
            if turning:
                disc = _scaled_where_turning(self.arrays(by_name)[0], wheel)
            else:
                disc = _scaled(self.base, by_name, wheel)
            out = self._arrays[key] = (disc, *self._kernel_arrays(disc, self.nk))
        return out

    def _first_stage(self, disc: Discretisation, i: int, length: float):
        """The kernel's band and cap of the part of stage ``i`` ahead of the robot.

        The stage's own constraints (at its two grid points) over the shorter length
        ``length`` (m) from the robot to the stage's end.
        """
        st, en = disc.start, disc.end
        cut = slice(i, i + 2)
        return self.nk.stage_bands(
            st.cone_accel_coef[cut],
            st.cone_v2_coef[cut],
            en.cone_accel_coef[cut],
            en.cone_v2_coef[cut],
            st.cone_radius,
            st.row_accel_coef[cut],
            st.row_v2_coef[cut],
            en.row_accel_coef[cut],
            en.row_v2_coef[cut],
            st.row_bound,
            disc.v2_upper[cut],
            np.array([length]),
        )

    def __call__(
        self,
        sigma: float,
        v: float,
        window: float | None = None,
        scale: FrictionScale = 1.0,
        wheel: float = 1.0,
    ) -> Profile | None:
        """The fastest profile from ``(sigma, v)`` to rest at the end (or window's end).

        With ``wheel < 1`` the controllable sets (the backward pass: from where the robot
        can still brake to rest, and slow enough for every bend) are those of the
        wheel-acceleration limit scaled by ``wheel``, and the greedy forward pass stays
        inside them with the limit scaled only where the path turns
        (:func:`_scaled_where_turning`): the profile brakes as a servo that saturates at
        the lower limit can, and on a straight asks the full limit where it speeds up (a
        servo that saturates lower delivers what it can to both wheels alike, which costs
        no more than the ``plan`` controller's asking, and a servo that has recovered
        shows it).

        Parameters
        ----------
        sigma : float
            Arc length along the path, m.
        v : float
            Measured speed, m/s (clipped into the controllable set, see the module
            docstring).
        window : float, optional
            Plan this far ahead, m (to rest at the window's end, on a grid point);
            default the rest of the path.
        scale : float or mapping of str to float
            Friction estimate as a fraction of the discretisation's: one for every
            object, or per object name (others 1), dimensionless.
        wheel : float
            Scale of the wheel-acceleration limit where the profile must brake, in
            (0, 1], dimensionless.

        Returns
        -------
        Profile or None
            None when no profile exists from there (empty controllable sets), or the
            robot is at the path's end.
        """
        # the forward pass's constraints: the wheel limit scaled where the path turns;
        # the backward pass's: scaled everywhere (all three the same arrays at 1)
        disc, bands, _, deltas = self.arrays(scale, wheel, turning=True)
        brake_disc, brake_bands, x_cap, _ = self.arrays(scale, wheel)
        s = disc.s
        N = disc.n_stages
        if sigma >= s[-1] - _SNAP:
            return None
        sigma = max(float(sigma), float(s[0]))
        # The robot is in stage i0; the profile starts at the robot, with the part of
        # stage i0 ahead of it (unless the robot is at its end) and then stages i0+1...
        i0 = min(max(int(np.searchsorted(s, sigma, side="right")) - 1, 0), N - 1)
        head = float(s[i0 + 1]) - sigma
        first = i0 + 1 if head <= _SNAP else i0
        i1 = N
        if window is not None:
            i1 = min(N, max(first + 1, int(np.searchsorted(s, sigma + window, side="left"))))
        nk = self.nk
        count = np.zeros(3, dtype=np.int64)
        K = np.empty((i1 - i0, 2))  # controllable sets at s[i0 + 1] ... s[i1]
        if (
            i1 > i0 + 1
            and nk.backward_pass(
                brake_bands[i0 + 1 : i1],
                x_cap[i0 + 1 : i1],
                deltas[i0 + 1 : i1],
                0.0,
                0.0,
                K,
                count,
            )
            >= 0
        ):
            return None
        if i1 == i0 + 1:
            K[0] = 0.0
        if first == i0:
            b0, c0 = self._first_stage(brake_disc, i0, head)
            if brake_disc is not disc:
                b0_brake, (b0, _) = b0, self._first_stage(disc, i0, head)
            else:
                b0_brake = b0
            K0 = np.empty((2, 2))
            if nk.backward_pass(b0_brake, c0, np.array([head]), K[0, 0], K[0, 1], K0, count) >= 0:
                return None
            x0 = v * v
            clipped = x0 > K0[0, 1] * (1.0 + _CLIP_RTOL) or x0 < K0[0, 0] * (1.0 - _CLIP_RTOL)
            x0 = min(max(x0, float(K0[0, 0])), float(K0[0, 1]))
            x_head, u_head = np.empty(2), np.empty(1)
            if (
                nk.forward_pass(
                    b0, np.array([head]), K0, x0, x_head, u_head, np.empty(1, dtype=np.bool_)
                )
                >= 0
            ):
                return None
            x1 = float(x_head[1])
        else:
            x1 = v * v
            clipped = x1 > K[0, 1] * (1.0 + _CLIP_RTOL) or x1 < K[0, 0] * (1.0 - _CLIP_RTOL)
            x1 = min(max(x1, float(K[0, 0])), float(K[0, 1]))
            x0 = x1
        n = i1 - i0 - 1
        x = np.empty(n + 1)
        u = np.empty(n)
        if (
            n
            and nk.forward_pass(
                bands[i0 + 1 : i1], deltas[i0 + 1 : i1], K, x1, x, u, np.empty(n, dtype=np.bool_)
            )
            >= 0
        ):
            return None
        x[0] = x1
        if first == i0:
            grid = np.concatenate([[sigma], s[i0 + 1 : i1 + 1]])
            x = np.concatenate([[x0], x])
        else:
            grid = s[i0 + 1 : i1 + 1]
        d = np.diff(grid)
        vel = np.sqrt(np.maximum(x, 0.0))
        pair = vel[:-1] + vel[1:]
        with np.errstate(divide="ignore", invalid="ignore"):
            dt = np.where(pair > 0, 2.0 * d / pair, 0.0)
        t = np.concatenate([[0.0], np.cumsum(dt)])
        return Profile(grid, vel, np.diff(x) / (2.0 * d), t, disc, clipped, float(wheel))


#: A robot within this distance of a grid point (m) starts its profile there.
_SNAP = 1e-6
#: A start speed counts as clipped when its square is outside the controllable set by
#: more than this, relative (a robot that tracks well rides the set's upper end).
_CLIP_RTOL = 1e-3


#: With real sensing, the wheel-speed shortfall (m/s, and per m/s of the wheel's speed)
#: that the estimate's own error explains and the servo estimate ignores: 3 mm/s, several
#: times what the encoders' scale error and the estimator's lag leave in a period.
SENSED_EVIDENCE_ATOL = 0.003


class ReplanCommand(PlanCommand):
    """Track a plan made again every ``replan_period`` from the measured state.

    See the module docstring. The tracking itself is :class:`PlanCommand`'s, on the
    latest profile; the first profile is the tracked plan itself (planned from rest
    before departure), the first replanning comes one ``replan_period`` later, and any
    change of the friction estimate or of the servo estimate replans at once.
    """

    name = "replan"
    needs_plans = True
    inverts_servo = True
    shares_settings_of = ("plan",)
    compared_by_default = False

    @classmethod
    def check_problem(cls, problem: Problem) -> None:
        """Refuse a closed course (see the module docstring)."""
        if problem.course.closed:
            raise ProblemError(
                "the replan controller drives open courses only (use plan on a closed one)",
                problem.source,
                "tracking.controller",
            )

    def __init__(self, problem: Problem, settings: TrackingSettings, plans: TrackedPlans):
        self.check_problem(problem)
        super().__init__(problem, settings, plans)
        calls = max(1, round(plans.first.traversal_time / settings.replan_period))
        self.replanner = Replanner(plans.first.discretisation, calls=calls)
        self.replan_period = settings.replan_period
        self.window = settings.replan_window
        self.learn = settings.replan_learn
        #: The objects' names, in the order of the load.
        self.names = tuple(o.name for o in problem.objects)
        n = len(self.names)
        #: ``replan_learn_scope``: ``"load"``, one estimate for every object (a creep
        #: lowers them all), or ``"object"``, one per object (a creep lowers its own).
        self.scope = settings.replan_learn_scope
        key = "tracking.replan_friction_scale"
        starts = problem.friction_scales(settings.replan_friction_scale, key)
        # The objects that share an estimate (by index), and each group's estimate, a
        # fraction of the file's mu (see the module docstring); each starts at its
        # objects' replan_friction_scale. Start values that differ by object are one
        # estimate each (with learning, only where a creep lowers its own object's).
        by_object = self.scope == "object" or len(set(starts)) > 1
        if by_object and self.scope == "load" and self.learn:
            raise ProblemError(
                "start values that differ by object need replan_learn_scope = 'object' "
                "(or replan_learn = false): one estimate for the load cannot start at "
                f"several, got {settings.replan_friction_scale!r}",
                problem.source,
                key,
            )
        self._groups = [[k] for k in range(n)] if by_object else [list(range(n))]
        self._group_estimates = [starts[members[0]] for members in self._groups]
        self._group_of = [0] * n
        for g, members in enumerate(self._groups):
            for k in members:
                self._group_of[k] = g
        ratios = [(o.mu_kinetic or o.mu_static) / o.mu_static for o in problem.objects]
        # While a group creeps its plans use the kinetic friction, the lowest mu_k / mu_s
        # of its objects.
        self._kinetic_ratios = [min(ratios[k] for k in members) for members in self._groups]
        #: Wall time of each replanning, s.
        self.replan_times: list[float] = []
        #: ``(t, {name: friction scale used})`` at each change of the scales the plans use.
        self.friction_history: list[tuple[float, dict[str, float]]] = []
        #: Times at which a profile started from the controllable set's bound, s.
        self.clipped_times: list[float] = []
        self._scale_used = self._scales([False] * len(self._groups))
        self._next = self.replan_period
        self._seen = [False] * n
        self._informative = [False] * n
        self._stepped_in_creep = [False] * len(self._groups)
        first = self._first_profile(plans.first, self._scale_used)
        self.profile = first
        self._constraints_by_scale: dict[tuple[float, ...], SimpleNamespace] = {}
        # The servo model the simulator inverts (its saturation: servo_max_accel, else
        # the robot's max_wheel_accel) and the servo estimate (see the module docstring)
        self._tau = settings.servo_time_constant
        self.servo_model = (
            settings.servo_max_accel
            if math.isfinite(settings.servo_max_accel)
            else problem.robot.max_wheel_accel
        )
        self.servo_learn = (
            settings.replan_servo_learn
            and math.isfinite(self.servo_model)
            and self.replanner.has_wheel_limit
        )
        # the lowest estimate: MIN_SERVO_FRACTION of the model's, and enough for the
        # plans' wheel limit to stay above the least a problem may state
        self._servo_floor = max(
            MIN_SERVO_FRACTION * self.servo_model,
            2.0 * lim.ACCEL_MIN * sm.servo_ripple(settings.control_period, self._tau)[0],
        )
        #: The estimate of the wheel servos' saturation, m/s^2 (the model's until a
        #: wheel falls short of its command).
        self.servo_estimate = self.servo_model
        #: ``(t, servo_estimate)`` at each change of the estimate, s and m/s^2.
        self.servo_history: list[tuple[float, float]] = []
        self._wheel_used = self._wheel = 1.0
        # With real sensing the wheel speeds are estimates (:mod:`.estimator`): a
        # shortfall counts only beyond what their error explains, m/s (per m/s of speed).
        self._evidence_atol = 1e-9 if settings.sensing == "ideal" else SENSED_EVIDENCE_ATOL
        self._wheels_before: tuple[float, ...] = ()
        self._probe_at = 0.0
        self._probe_from: float | None = None

    @property
    def friction_estimates(self) -> dict[str, float]:
        """Each object's friction estimate by name, a fraction of its file's mu."""
        return {
            name: self._group_estimates[g]
            for name, g in zip(self.names, self._group_of, strict=True)
        }

    @property
    def friction_estimate(self) -> float:
        """The lowest friction estimate of the load, a fraction of the file's mu (with
        ``replan_learn_scope = "load"`` every object's)."""
        return min(self._group_estimates)

    def _scales(self, told) -> tuple[float, ...]:
        """Each object's friction scale for the plans: its group's estimate, times the
        group's kinetic ratio while the group creeps (``told[g]``)."""
        return tuple(
            self._group_estimates[g] * (self._kinetic_ratios[g] if told[g] else 1.0)
            for g in self._group_of
        )

    def _by_name(self, scales: tuple[float, ...]) -> dict[str, float]:
        return dict(zip(self.names, scales, strict=True))

    def _first_profile(self, plan, scales: tuple[float, ...]):
        """The tracked plan itself (scale 1), else a plan from the run's start speed
        (``[plan] v_start``, default rest) at the scales."""
        from slipplan.validation import start_speed

        if all(s == 1.0 for s in scales):
            return plan
        v0 = start_speed(self.problem)
        profile = self.replanner(0.0, v0, self.window, self._by_name(scales))
        if profile is None:
            raise ProblemError(
                f"no slip-free plan from {v0:g} m/s at friction scale {scales[0]!r}",
                self.problem.source,
                "tracking.replan_friction_scale",
            )
        return profile

    def tracked_here(self, inp: ControlInput):
        """The latest profile and the robot's arc length along its path, m."""
        return self.profile, self.plans.first_map(inp.progress)

    def admissible(self, plan):
        """The constraints of the latest profile (at the friction scales it used)."""
        scales = self._scale_used
        holder = self._constraints_by_scale.get(scales)
        if holder is None:
            disc = self.replanner.arrays(self._by_name(scales))[0]
            holder = self._constraints_by_scale[scales] = SimpleNamespace(discretisation=disc)
        return super().admissible(holder)

    def _learn(self, inp: ControlInput) -> tuple[float, ...]:
        """Update the friction estimates from the objects; the scales the plans use now."""
        creeping = inp.creeping
        told = [False] * len(self._groups)
        if not self.learn or not creeping:
            return self._scales(told)
        # still creeping at a replanning, within what the kinetic plans allow: lower it
        # again (above it, the robot already brakes at once, and a lower estimate would
        # only brake harder, which in a bend adds to the creeping object's demand)
        above = getattr(self.profile, "clipped", False)
        due = inp.t >= self._next - 1e-9
        for g, members in enumerate(self._groups):
            before = f = self._group_estimates[g]
            stepped = False
            for k in members:
                if not creeping[k] or self._seen[k]:
                    continue
                # k broke away (also again soon after re-sticking) at the demand d of
                # the last period: the true friction is below d. Below the estimate,
                # the plans asked no more than f holds, so f is too high; above it (a
                # disturbance, a jolt from another object's creep) the break says
                # nothing about that
                d = inp.period_demand[k] if k < len(inp.period_demand) else math.inf
                self._informative[k] = d < before
                if d < before:
                    f = min(f, (1.0 - LEARN_BACKOFF) * d)
                    if not stepped:
                        f = min(f, before * (1.0 - LEARN_STEP))  # once, however many break
                        stepped = True
            told[g] = any(creeping[k] and self._informative[k] for k in members)
            if told[g] and not stepped and not above and due:
                f *= 1.0 - LEARN_STEP
                self._stepped_in_creep[g] = True
            if not told[g] and self._stepped_in_creep[g]:
                # re-stuck only once the kinetic plans came down to the true kinetic
                # friction: f is then about the true friction, not below it
                f *= 1.0 - LEARN_BACKOFF
                self._stepped_in_creep[g] = False
            self._group_estimates[g] = max(MIN_FRICTION_SCALE, f)
        self._seen = list(creeping)
        return self._scales(told)

    def wheel_scale(self, estimate: float) -> float:
        """The fraction of the tracked plan's wheel-acceleration limit a servo that
        saturates at ``estimate`` (m/s^2) leaves the plans, dimensionless: the limit
        :func:`~slipplan.tracking.tracked_plan.actuated_problem` gives that servo (its
        headroom and ripple budget) over the limit it gives the model's."""
        if estimate >= self.servo_model:
            return 1.0

        def limit(a):
            servo = self.problem.with_tracking(servo_max_accel=a)
            return actuated_problem(servo, servo.tracking).robot.max_wheel_accel

        return limit(estimate) / limit(self.servo_model)

    def _learn_servo(self, inp: ControlInput) -> float:
        """Update the servo estimate from the wheels' last period; the wheel scale the
        plans use now (see the module docstring)."""
        before, self._wheels_before = self._wheels_before, inp.wheel_speeds
        if not self.servo_learn or not before or len(inp.wheel_commands) != len(before):
            return self._wheel
        model, est = self.servo_model, self.servo_estimate
        seen = [
            servo_evidence(v0, c, v1, self.period, self._tau, model,
                           atol=self._evidence_atol * (1.0 + abs(v1)))
            for v0, c, v1 in zip(before, inp.wheel_commands, inp.wheel_speeds, strict=True)
        ]
        short = [a for saturated, a in seen if saturated]
        pending, self._probe_from = self._probe_from, None
        if short:
            new = max(min(short), self._servo_floor)
        else:
            # delivered as commanded: the saturation is at least the peak it delivered,
            # and the plans ask peaks of at most (1 - WHEEL_HEADROOM) of the estimate
            peak = max(a for _, a in seen)
            new = max(est, min(model, peak / (1.0 - WHEEL_HEADROOM)))
            asked_all = peak >= (1.0 - WHEEL_HEADROOM) * est * (1.0 - SERVO_DEADBAND)
            if pending is not None and not asked_all:
                # a probe the plans did not put to the test: back to what was shown
                new = max(pending, min(model, peak / (1.0 - WHEEL_HEADROOM)))
            elif asked_all and new < model and inp.t >= self._probe_at - 1e-9:
                # the plans asked the estimate's full acceleration and got it: probe
                self._probe_from = new
                new = min(model, new * (1.0 + SERVO_PROBE))
                self._probe_at = inp.t + self.replan_period
        if abs(new - est) > SERVO_DEADBAND * est:
            if new >= model * (1.0 - SERVO_DEADBAND):
                new = model
            self.servo_estimate = new
            self.servo_history.append((inp.t, new))
            self._wheel = self.wheel_scale(new)
        return self._wheel

    def desired_speed(self, inp: ControlInput) -> float:
        """V_0d, m/s: replan when due, then track as :class:`PlanCommand` does."""
        wheel = self._learn_servo(inp)
        scales = self._learn(inp)
        if inp.t >= self._next - 1e-9 or scales != self._scale_used or wheel != self._wheel_used:
            sigma = self.plans.first_map(inp.progress)
            t0 = time.perf_counter()
            profile = self.replanner(sigma, inp.v, self.window, self._by_name(scales), wheel)
            self.replan_times.append(time.perf_counter() - t0)
            if profile is not None:
                if scales != self._scale_used:
                    self.friction_history.append((inp.t, self._by_name(scales)))
                self.profile = profile
                self._scale_used = scales
                self._wheel_used = wheel
                if profile.clipped and inp.v * inp.v > profile.v[0] ** 2:
                    self.clipped_times.append(inp.t)
            while self._next <= inp.t + 1e-9:
                self._next += self.replan_period
        return super().desired_speed(inp)

    def wheel_targets(
        self, wheels: tuple[float, float], targets: tuple[float, float]
    ) -> tuple[float, float]:
        """The wheel speeds to reach at the end of this period, m/s: while the servo is
        believed saturated, the turn first, then the speed.

        ``targets`` are Eq. 29's wheel speeds ``v_c (1 -/+ kappa_c T/2)`` for the period's
        command ``v_c`` on the guidance circle, ``wheels`` the wheels' speeds now, both
        ``(left, right)``. With the servo estimate ``a`` (m/s^2) at the model's saturation
        they are sent as they are (an undisturbed run is unchanged). Below it, a wheel
        changes by at most ``a h`` in the period (a servo saturated for the whole of it),
        and the servo clips a target beyond that wheel by wheel: a braking request beyond
        the saturation saturates both wheels alike, the difference of their speeds (the
        yaw rate) stays what it was, and the robot leaves the path wherever its curvature
        changes. When that clipping turns the robot less than the reach allows, the
        targets become: half the change of the wheels' speed difference the circle asks
        for at the robot's speed now (``kappa_c T v``), clipped to ``a h``, one wheel up
        and the other down, and the change of speed towards ``v_c`` with what is left of
        ``a h``. On the waiter tray, both servos at 0.3 m/s^2 for 2 s from 1.0 s: the
        saturation, measured at 1.78 s, put the robot above its controllable set, the
        braking request froze the yaw rate at 1.31 rad/s for 0.25 s in a bend, the robot
        left the path by up to 30 mm and, the servos recovered, the guidance's catch-up
        at the wheels' full acceleration slid both glasses off; with this rule it keeps
        the path and the load (``tests/test_replan.py``).
        """
        if self.servo_estimate >= self.servo_model:
            return targets
        (l0, r0), (l1, r1) = wheels, targets
        reach = self.servo_estimate * self.period
        if abs(l1 - l0) <= reach and abs(r1 - r0) <= reach:
            return targets
        # half the change of the wheels' speed difference the guidance circle asks for
        # at the robot's speed now (its difference there, kappa_c T v), what the servo's
        # own clipping of each wheel to its reach would give, and the most the reach
        # allows
        v_c, v_now = 0.5 * (l1 + r1), 0.5 * (l0 + r0)
        ratio = v_now / v_c if v_c > 0.0 else 1.0
        wanted = 0.5 * ((r1 - l1) * ratio - (r0 - l0))
        clipped = 0.5 * (min(max(r1 - r0, -reach), reach) - min(max(l1 - l0, -reach), reach))
        half = min(max(wanted, -reach), reach)
        if abs(clipped - wanted) <= abs(half - wanted) + _TURN_ATOL:
            return targets  # the saturated servo turns as well as it can by itself
        # the turn first, then the speed with what is left of the reach
        spare = reach - abs(half)
        mean = min(max(v_c - v_now, -spare), spare)
        return l0 + mean - half, r0 + mean + half

    def bounded(self, accel: float, lo: float, hi: float) -> float:
        """The path acceleration to command, m/s^2 (see :meth:`PlanCommand.bounded`).

        As ``plan``'s (catching up held to ``hi``, braking back onto the profile not
        held back), except that a profile that starts above its controllable set
        (``clipped``) is braked for no harder than the constraints admit, ``lo``, when
        the servo as estimated could deliver more (``servo_estimate > -lo``): the
        profile's start is that set's bound, not the robot's speed, and returning onto
        it within one period asks the load for the whole gap at once. A servo believed
        weaker than that is asked as before: it delivers what it can, and
        :meth:`wheel_targets` shares its reach between the turn and the braking (see
        the module docstring).
        """
        accel = min(accel, hi)
        if getattr(self.profile, "clipped", False) and -self.servo_estimate < lo <= hi:
            accel = max(accel, lo)
        return accel


SPEED_COMMANDS.register(ReplanCommand)
