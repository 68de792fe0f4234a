"""Stick-slip dynamics of the carried objects (Eq. 13-20, physics.md).

Each object is tracked on the tray in the robot frame: its position r, its velocity
relative to the robot rho and, for an object with a footprint, its yaw angle relative to
the robot and the rate of that angle (its "spin"). The physics is
:mod:`slipplan.slipmodel`'s; this module only integrates it and keeps the record.

- **Stuck** (rho = 0, spin = 0): friction must supply ``f* = m a_rigid(r)``
  (Eq. 10, 13). The object stays put while ``|f*| <= mu_s m g`` (Eq. 17) and, with a
  footprint, while the yaw acceleration is within the rotational limit (Eq. 14, 18).
- **Break-away**: the object starts to move opposite to f*
  (:func:`~slipplan.slipmodel.breakaway_acceleration`), or to turn against the robot's
  yaw acceleration (:func:`~slipplan.slipmodel.sliding_yaw_acceleration`).
- **Sliding**: ``d rho/dt`` of Eq. 19-20 with kinetic friction ``mu_k``
  (:func:`~slipplan.slipmodel.sliding_acceleration`); the position is advanced with the
  trapezoidal rule, exact for a constant relative acceleration. Translation and rotation
  are integrated separately, as the paper checks them separately (a real contact
  couples them through its limit surface).
- **Sticking again**: when the relative velocity reverses within a step, it reached zero
  inside the step; the object is put where that happened (linear interpolation within
  the step) and sticks if friction can hold it there, ``|f*| <= mu_s m g``; otherwise
  it breaks away again.
- **Lost**: when the problem has a tray outline and the object's centre of mass leaves
  it, the object falls off; without an outline, an object whose centre of mass moves
  further than ``[tracking] max_slip_distance`` from where it stood is lost (as if a
  tray edge stood that far in every direction: the tray's size is not known). Either
  way it is recorded and no longer simulated.

The robot is kinematic (its wheels follow their servos whatever the load does), so a
sliding object does not disturb the robot: the paper's cascade, in which one object's
slip jolts the robot and sets the others off, is not modelled. Nor is tipping
(physics.md, not in the paper): an object with a ``height`` slides here as if it could
not tip; the planner's tipping constraint is what keeps it upright.
"""

from __future__ import annotations

import math

import numpy as np

from slipplan import slipmodel as sm
from slipplan.problem import Problem
from slipplan.robot import CarriedObject

__all__ = [
    "STUCK",
    "SLIDING",
    "SPINNING",
    "SLIDING_SPINNING",
    "FELL_OFF",
    "LOST",
    "STATE_NAMES",
    "LOSS_REASONS",
    "ObjectBank",
    "object_start_position",
]

#: Object state codes, as stored in the run's time series (``LOST``: slid further than
#: ``max_slip_distance`` on a problem without a tray outline).
STUCK, SLIDING, SPINNING, SLIDING_SPINNING, FELL_OFF, LOST = 0, 1, 2, 3, 4, 5
#: Names of the state codes (CSV).
STATE_NAMES = {
    STUCK: "stuck",
    SLIDING: "sliding",
    SPINNING: "spinning",
    SLIDING_SPINNING: "sliding+spinning",
    FELL_OFF: "fell_off",
    LOST: "lost",
}
#: Why an object is lost: over the tray outline's edge, or further than
#: ``max_slip_distance`` from its place (no outline).
LOSS_REASONS = ("fell_off", "slid_too_far")


def object_start_position(obj: CarriedObject) -> tuple[tuple[float, float], bool]:
    """Where an object stands when a run starts, robot frame, m.

    An object with a ``position`` stands there. An object given as a ``region`` (it
    may stand anywhere inside) is simulated at the centroid of the region's convex
    hull; the second value says so.

    Returns
    -------
    position : tuple of float
    at_centroid : bool
    """
    if obj.position is not None:
        return (float(obj.position[0]), float(obj.position[1])), False
    hull = obj.points
    x, y = hull[:, 0], hull[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * cross.sum()
    cx = ((x + xn) * cross).sum() / (6.0 * area)
    cy = ((y + yn) * cross).sum() / (6.0 * area)
    return (float(cx), float(cy)), True


class _Object:
    """Mutable state and record of one object."""

    def __init__(self, obj: CarriedObject, g: float, position: tuple[float, float]):
        self.name = obj.name
        self.g = g
        self.mu_kinetic = float(obj.mu_kinetic)
        self.friction_limit = obj.mu_static * g  # m/s^2, Eq. 17
        if obj.has_footprint:
            self.rot_static = sm.rotational_limit(obj, g)  # rad/s^2, Eq. 18
            self.rot_kinetic = sm.rotational_limit(obj, g, obj.mu_kinetic)  # Eq. 20
        else:
            self.rot_static = math.inf
            self.rot_kinetic = math.inf
        self.start = np.array(position, dtype=float)
        self.r = self.start.copy()
        self.rho = np.zeros(2)
        self.spin = 0.0
        self.angle = 0.0
        self.sliding = False
        self.spinning = False
        self.fell_off_time: float | None = None
        self.lost_time: float | None = None
        self.lost_reason: str | None = None
        self.intervals: list[list[float | None]] = []
        self.distance = 0.0
        self.rotation = 0.0
        self.util_period = 0.0
        self.rot_util_period = 0.0
        self.util_max = 0.0
        self.rot_util_max = 0.0

    @property
    def slipping(self) -> bool:
        return self.sliding or self.spinning

    @property
    def code(self) -> int:
        if self.lost_time is not None:
            return FELL_OFF if self.lost_reason == "fell_off" else LOST
        return (SLIDING if self.sliding else 0) + (SPINNING if self.spinning else 0)

    def begin(self, t: float) -> None:
        if not self.intervals or self.intervals[-1][1] is not None:
            self.intervals.append([t, None])

    def end(self, t: float) -> None:
        if self.intervals and self.intervals[-1][1] is None:
            self.intervals[-1][1] = t


class ObjectBank:
    """The carried objects of a problem, integrated along a prescribed robot motion.

    Parameters
    ----------
    problem : Problem
        Its objects, ``g`` and ``tray`` are used.
    positions : sequence of (x, y), optional
        Start positions, robot frame, m; default :func:`object_start_position`.

    Notes
    -----
    :meth:`advance` takes the robot's motion over a run of equal steps (one control
    period in the simulator). While an object is stuck, its no-slip check is evaluated
    for all the steps at once; only a slipping object is integrated step by step.
    """

    def __init__(self, problem: Problem, positions=None):
        self.tray = problem.tray
        #: Without a tray outline, an object further than this from its start is lost, m.
        self.max_slip_distance = problem.tracking.max_slip_distance
        self.names = tuple(o.name for o in problem.objects)
        starts = []
        self.at_centroid = []
        for i, obj in enumerate(problem.objects):
            if positions is None:
                pos, centroid = object_start_position(obj)
            else:
                pos, centroid = (float(positions[i][0]), float(positions[i][1])), False
            starts.append(pos)
            self.at_centroid.append(centroid)
        self._objs = [
            _Object(o, problem.g, p) for o, p in zip(problem.objects, starts, strict=True)
        ]

    # ------------------------------------------------------------------ integration
    def advance(self, t0: float, dt: float, dvdt, v, omega, domega) -> None:
        """Integrate every object over ``n`` steps of ``dt`` starting at ``t0``.

        Parameters
        ----------
        t0 : float
            Time at the start of the first step, s.
        dt : float
            Step, s.
        dvdt, v, omega, domega : array_like, shape (n,)
            The robot's acceleration (m/s^2), speed (m/s), yaw rate (rad/s) and yaw
            acceleration (rad/s^2) over each step (the simulator passes step means).
        """
        motion = tuple(np.asarray(a, dtype=float) for a in (dvdt, v, omega, domega))
        for o in self._objs:
            o.util_period = 0.0
            o.rot_util_period = 0.0
            if o.lost_time is None:
                self._advance_one(o, t0, dt, motion)
            o.util_max = max(o.util_max, o.util_period)
            o.rot_util_max = max(o.rot_util_max, o.rot_util_period)

    def _advance_one(self, o: _Object, t0: float, dt: float, motion) -> None:
        dvdt, v, omega, domega = motion
        n = dvdt.shape[0]
        k = 0
        while k < n and o.lost_time is None:
            if not o.slipping:
                # Stuck: check Eq. 17 (and Eq. 18) for every remaining step at once.
                acc = sm.rigid_acceleration(dvdt[k:], v[k:], omega[k:], domega[k:], o.r[0], o.r[1])
                util = np.hypot(acc[:, 0], acc[:, 1]) / o.friction_limit
                rot = np.abs(domega[k:]) / o.rot_static
                bad = (util > 1.0) | (rot > 1.0)
                if not bad.any():
                    o.util_period = max(o.util_period, float(util.max()))
                    o.rot_util_period = max(o.rot_util_period, float(rot.max()))
                    return
                j = int(np.argmax(bad))
                o.util_period = max(o.util_period, float(util[: j + 1].max()))
                o.rot_util_period = max(o.rot_util_period, float(rot[: j + 1].max()))
                k += j
                o.begin(t0 + k * dt)
            self._slip_step(o, t0 + k * dt, dt, dvdt[k], v[k], omega[k], domega[k])
            k += 1

    def _slip_step(self, o: _Object, t: float, dt: float, dvdt, v, omega, domega) -> None:
        """One step of an object that slips (or has just broken away) in some way."""
        g = o.g
        acc = sm.rigid_acceleration(dvdt, v, omega, domega, o.r[0], o.r[1])
        util = math.hypot(acc[0], acc[1]) / o.friction_limit
        rot_util = abs(domega) / o.rot_static
        o.util_period = max(o.util_period, util)
        o.rot_util_period = max(o.rot_util_period, rot_util)
        stuck_at: list[float] = []  # when a mode of slip ended within this step, s
        moved = False

        if not o.sliding and util > 1.0:
            o.sliding = True
            o.rho[:] = 0.0
        if o.sliding:
            rho = o.rho
            speed = math.hypot(rho[0], rho[1])
            if speed == 0.0:
                drho = sm.breakaway_acceleration(acc, o.mu_kinetic, g)
            else:
                drho = sm.sliding_acceleration(
                    dvdt, v, omega, domega, o.r, rho, o.mu_kinetic, g
                )  # Eq. 19-20
            rho_new = rho + drho * dt
            along = float(rho_new @ rho)
            if speed > 0.0 and along <= 0.0:
                # The relative velocity reached zero within the step.
                frac = min(1.0, speed * speed / float(rho @ (rho - rho_new)))
                step = 0.5 * rho * frac * dt
                o.r = o.r + step
                o.distance += math.hypot(step[0], step[1])
                o.rho = np.zeros(2)
                here = sm.rigid_acceleration(dvdt, v, omega, domega, o.r[0], o.r[1])
                if math.hypot(here[0], here[1]) <= o.friction_limit:
                    o.sliding = False
                    stuck_at.append(t + frac * dt)
            else:
                step = 0.5 * (rho + rho_new) * dt
                o.r = o.r + step
                o.distance += math.hypot(step[0], step[1])
                o.rho = rho_new
            moved = True

        if not o.spinning and rot_util > 1.0:
            o.spinning = True
            o.spin = 0.0
        if o.spinning:
            spin = o.spin
            dspin = float(sm.sliding_yaw_acceleration(domega, spin, o.rot_kinetic))
            spin_new = spin + dspin * dt
            if spin != 0.0 and spin_new * spin <= 0.0:
                frac = min(1.0, spin / (spin - spin_new))
                turn = 0.5 * spin * frac * dt
                o.angle += turn
                o.rotation += abs(turn)
                o.spin = 0.0
                if abs(domega) <= o.rot_static:
                    o.spinning = False
                    stuck_at.append(t + frac * dt)
            else:
                turn = 0.5 * (spin + spin_new) * dt
                o.angle += turn
                o.rotation += abs(turn)
                o.spin = spin_new

        reason = self._loss(o) if moved else None
        if reason is not None:
            o.lost_time, o.lost_reason = t + dt, reason
            if reason == "fell_off":
                o.fell_off_time = o.lost_time
            o.sliding = o.spinning = False
            o.end(t + dt)
            return
        if not o.slipping:
            o.end(max(stuck_at) if stuck_at else t)

    def _loss(self, o: _Object) -> str | None:
        """Whether (and why, :data:`LOSS_REASONS`) an object that moved is now lost."""
        if self.tray is not None:
            return None if bool(self.tray.contains(o.r[0], o.r[1])) else "fell_off"
        away = math.hypot(o.r[0] - o.start[0], o.r[1] - o.start[1])
        return "slid_too_far" if away > self.max_slip_distance else None

    # ------------------------------------------------------------------ read-out
    def __len__(self) -> int:
        return len(self._objs)

    def codes(self) -> list[int]:
        """Current state code of each object (:data:`STATE_NAMES`)."""
        return [o.code for o in self._objs]

    def displacements(self) -> list[tuple[float, float]]:
        """Current displacement of each object from its start, robot frame, m."""
        return [(float(o.r[0] - o.start[0]), float(o.r[1] - o.start[1])) for o in self._objs]

    def period_utilisation(self) -> list[float]:
        """Largest friction utilisation ``|f*| / (mu_s m g)`` of each object over the
        last :meth:`advance` (at its position at the time; above 1 at a break-away)."""
        return [o.util_period for o in self._objs]

    def record(self, name: str) -> dict:
        """Everything recorded of one object.

        Returns
        -------
        dict
            ``start`` (m), ``position`` (m), ``velocity`` (m/s, relative), ``angle``
            (rad, relative yaw), ``intervals`` (list of [start, end] in s, end None if
            still slipping), ``distance`` (m slid), ``rotation`` (rad turned),
            ``fell_off_time`` (s or None), ``lost_time`` (s or None, either reason),
            ``lost_reason`` (:data:`LOSS_REASONS` or None), ``util_max`` and
            ``rot_util_max``.
        """
        o = self._objs[self.names.index(name)]
        return {
            "start": (float(o.start[0]), float(o.start[1])),
            "position": (float(o.r[0]), float(o.r[1])),
            "velocity": (float(o.rho[0]), float(o.rho[1])),
            "angle": o.angle,
            "intervals": [tuple(iv) for iv in o.intervals],
            "distance": o.distance,
            "rotation": o.rotation,
            "fell_off_time": o.fell_off_time,
            "lost_time": o.lost_time,
            "lost_reason": o.lost_reason,
            "util_max": o.util_max,
            "rot_util_max": o.rot_util_max,
            "at_centroid": self.at_centroid[self.names.index(name)],
            "has_footprint": math.isfinite(o.rot_static),
        }
