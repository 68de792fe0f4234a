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
- **Tipped**: an object with a ``height`` tips when the resultant of its weight and the
  horizontal force the tray exerts on it leaves its footprint
  (:func:`~slipplan.slipmodel.tipping_ratio`, the condition the planner imposes). That
  force is ``m a_rigid`` while the object sticks, capped at static friction in the step
  it breaks away, and kinetic friction while it slides. A tipped object is lost (reason
  ``"tipped"``, at the start of the step in which the resultant left the footprint): the
  onset is taken as the loss, the rocking that follows is not integrated.

**Regions.** An object given as a ``region`` is simulated at the centroid of the
region's convex hull and at each hull vertex (its *placements*, independent copies:
the robot does not feel its load). The bank reports, per object and at each instant,
the worst placement (the highest state code, the largest displacement, the largest
utilisation), and per object the record of its worst placement over the run (lost
first, the earliest first, then the longest slide, then the highest peak utilisation),
with every placement's summary beside it.

The robot is kinematic (its wheels follow their servos whatever the load does), so a
sliding object does not disturb the robot: the paper's cascade, in which one object's
slip jolts the robot and sets the others off, is not modelled.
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
    "TIPPED",
    "STATE_NAMES",
    "LOSS_REASONS",
    "ObjectBank",
    "object_start_position",
    "object_placements",
]

#: Object state codes, as stored in the run's time series (``LOST``: slid further than
#: ``max_slip_distance`` on a problem without a tray outline).
STUCK, SLIDING, SPINNING, SLIDING_SPINNING, FELL_OFF, LOST = 0, 1, 2, 3, 4, 5
#: State code of an object that tipped over.
TIPPED = 6
#: Names of the state codes (CSV).
STATE_NAMES = {
    STUCK: "stuck",
    SLIDING: "sliding",
    SPINNING: "spinning",
    SLIDING_SPINNING: "sliding+spinning",
    FELL_OFF: "fell_off",
    LOST: "lost",
    TIPPED: "tipped",
}
#: Why an object is lost: over the tray outline's edge, further than
#: ``max_slip_distance`` from its place (no outline), or tipped over.
LOSS_REASONS = ("fell_off", "slid_too_far", "tipped")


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


def object_placements(obj: CarriedObject) -> list[tuple[str, tuple[float, float]]]:
    """Where the simulator places an object, robot frame, m, with a label for each.

    An object with a ``position``: ``[("position", position)]``. An object with a
    ``region``: its hull's centroid (``"centroid"``) and then every vertex of the hull
    (``"vertex_0"``, ``"vertex_1"``, ..., in :attr:`CarriedObject.points` order).
    """
    start, at_centroid = object_start_position(obj)
    if not at_centroid:
        return [("position", start)]
    return [("centroid", start)] + [
        (f"vertex_{k}", (float(p[0]), float(p[1]))) for k, p in enumerate(obj.points)
    ]


class _Object:
    """Mutable state and record of one placement of one object."""

    def __init__(self, obj: CarriedObject, g: float, position: tuple[float, float],
                 placement: str = "position"):
        self.name = obj.name
        self.placement = placement
        self.obj = obj
        self.g = g
        self.mu_kinetic = float(obj.mu_kinetic)
        self.friction_limit = obj.mu_static * g  # m/s^2, Eq. 17
        if obj.has_footprint:
            self.rot_static = sm.rotational_limit(obj, g)  # rad/s^2, Eq. 18
            self.rot_kinetic = sm.rotational_limit(obj, g, obj.mu_kinetic)  # Eq. 20
        else:
            self.rot_static = math.inf
            self.rot_kinetic = math.inf
        self.can_tip = bool(obj.can_tip)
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
        self.tip_util_period = 0.0
        self.util_max = 0.0
        self.rot_util_max = 0.0
        self.tip_util_max = 0.0

    @property
    def slipping(self) -> bool:
        return self.sliding or self.spinning

    @property
    def code(self) -> int:
        if self.lost_time is not None:
            return {"fell_off": FELL_OFF, "tipped": TIPPED}.get(self.lost_reason, LOST)
        return (SLIDING if self.sliding else 0) + (SPINNING if self.spinning else 0)

    def tipping(self, load) -> np.ndarray:
        """Tipping utilisation of contact loads per unit mass (zeros if it cannot tip)."""
        if not self.can_tip:
            return np.zeros(np.shape(load)[:-1])
        return sm.tipping_ratio(self.obj, load, self.g)

    def capped(self, acc: np.ndarray) -> np.ndarray:
        """The contact load of a stuck object: its rigid acceleration, at most static
        friction (the step in which it breaks away), m/s^2."""
        norm = np.linalg.norm(acc, axis=-1, keepdims=True)
        return acc * np.minimum(1.0, self.friction_limit / np.where(norm > 0, norm, 1.0))

    def begin(self, t: float) -> None:
        if not self.intervals or self.intervals[-1][1] is not None:
            self.intervals.append([t, None])

    def end(self, t: float) -> None:
        if self.intervals and self.intervals[-1][1] is None:
            self.intervals[-1][1] = t

    def severity(self) -> tuple:
        """Sort key of the worst placement: lost (the earliest), slid, peak utilisation."""
        lost = self.lost_time is not None
        return (lost, -self.lost_time if lost else 0.0, self.distance + self.rotation,
                max(self.util_max, self.tip_util_max, min(self.rot_util_max, 1e300)))


class ObjectBank:
    """The carried objects of a problem, integrated along a prescribed robot motion.

    Parameters
    ----------
    problem : Problem
        Its objects, ``g`` and ``tray`` are used.
    positions : sequence of (x, y), optional
        Start positions, robot frame, m (one placement each); default
        :func:`object_placements`.

    Notes
    -----
    :meth:`advance` takes the robot's motion over a run of equal steps (one control
    period in the simulator). While an object is stuck, its no-slip and no-tip checks
    are evaluated for all the steps at once; only a slipping object is integrated step
    by step. The read-out methods give one value per object: that of its worst
    placement (module docstring).
    """

    def __init__(self, problem: Problem, positions=None):
        self.tray = problem.tray
        #: Without a tray outline, an object further than this from its start is lost, m.
        self.max_slip_distance = problem.tracking.max_slip_distance
        self.names = tuple(o.name for o in problem.objects)
        self._placements: list[list[_Object]] = []
        for i, obj in enumerate(problem.objects):
            if positions is None:
                where = object_placements(obj)
            else:
                where = [("position", (float(positions[i][0]), float(positions[i][1])))]
            self._placements.append([_Object(obj, problem.g, p, label) for label, p in where])
        self._objs = [o for group in self._placements for o in group]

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
            o.tip_util_period = 0.0
            if o.lost_time is None:
                self._advance_one(o, t0, dt, motion)
            o.util_max = max(o.util_max, o.util_period)
            o.rot_util_max = max(o.rot_util_max, o.rot_util_period)
            o.tip_util_max = max(o.tip_util_max, o.tip_util_period)

    def _advance_one(self, o: _Object, t0: float, dt: float, motion) -> None:
        dvdt, v, omega, domega = motion
        n = dvdt.shape[0]
        k = 0
        while k < n and o.lost_time is None:
            if not o.slipping:
                # Stuck: check Eq. 17 (and Eq. 18, and tipping) for every remaining step.
                acc = sm.rigid_acceleration(dvdt[k:], v[k:], omega[k:], domega[k:], o.r[0], o.r[1])
                util = np.hypot(acc[:, 0], acc[:, 1]) / o.friction_limit
                rot = np.abs(domega[k:]) / o.rot_static
                tip = o.tipping(o.capped(acc))
                bad = (util > 1.0) | (rot > 1.0) | (tip > 1.0)
                if not bad.any():
                    o.util_period = max(o.util_period, float(util.max()))
                    o.rot_util_period = max(o.rot_util_period, float(rot.max()))
                    o.tip_util_period = max(o.tip_util_period, float(tip.max()))
                    return
                j = int(np.argmax(bad))
                o.util_period = max(o.util_period, float(util[: j + 1].max()))
                o.rot_util_period = max(o.rot_util_period, float(rot[: j + 1].max()))
                o.tip_util_period = max(o.tip_util_period, float(tip[: j + 1].max()))
                k += j
                if tip[j] > 1.0:
                    self._tip(o, t0 + k * dt)
                    return
                o.begin(t0 + k * dt)
            self._slip_step(o, t0 + k * dt, dt, dvdt[k], v[k], omega[k], domega[k])
            k += 1

    @staticmethod
    def _tip(o: _Object, t: float) -> None:
        """The object tips over at ``t`` (s): lost, no longer simulated."""
        o.lost_time, o.lost_reason = t, "tipped"
        o.sliding = o.spinning = False
        o.end(t)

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
        load = o.capped(acc)  # contact load per unit mass (tipping), m/s^2

        if not o.sliding and util > 1.0:
            o.sliding = True
            o.rho[:] = 0.0
        if o.sliding:
            rho = o.rho
            speed = math.hypot(rho[0], rho[1])
            if speed == 0.0:
                drho = sm.breakaway_acceleration(acc, o.mu_kinetic, g)
                load = acc * (o.mu_kinetic * g / math.hypot(acc[0], acc[1]))
            else:
                drho = sm.sliding_acceleration(
                    dvdt, v, omega, domega, o.r, rho, o.mu_kinetic, g
                )  # Eq. 19-20
                load = -o.mu_kinetic * g * rho / speed  # kinetic friction (Eq. 19)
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

        tip = float(o.tipping(load))
        o.tip_util_period = max(o.tip_util_period, tip)
        if tip > 1.0:
            self._tip(o, t)
            return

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
        return len(self._placements)

    def codes(self) -> list[int]:
        """Current state code of each object (:data:`STATE_NAMES`), worst placement."""
        return [max(o.code for o in group) for group in self._placements]

    def displacements(self) -> list[tuple[float, float]]:
        """Current displacement of each object from its start, robot frame, m (the
        placement that moved furthest)."""
        out = []
        for group in self._placements:
            o = max(group, key=lambda p: math.hypot(*(p.r - p.start)))
            out.append((float(o.r[0] - o.start[0]), float(o.r[1] - o.start[1])))
        return out

    def period_utilisation(self) -> list[float]:
        """Largest friction utilisation ``|f*| / (mu_s m g)`` of each object over the
        last :meth:`advance` (at its position at the time; above 1 at a break-away;
        the largest over its placements)."""
        return [max(o.util_period for o in group) for group in self._placements]

    def period_tipping_utilisation(self) -> list[float]:
        """Largest tipping utilisation of each object over the last :meth:`advance`
        (:func:`~slipplan.slipmodel.tipping_ratio`; 0 for an object that cannot tip)."""
        return [max(o.tip_util_period for o in group) for group in self._placements]

    @staticmethod
    def _summary(o: _Object) -> dict:
        return {
            "placement": o.placement,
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
            "tip_util_max": o.tip_util_max,
        }

    def record(self, name: str) -> dict:
        """Everything recorded of one object: its worst placement's record.

        Returns
        -------
        dict
            ``start`` (m), ``position`` (m), ``velocity`` (m/s, relative), ``angle``
            (rad, relative yaw), ``intervals`` (list of [start, end] in s, end None if
            still slipping), ``distance`` (m slid), ``rotation`` (rad turned),
            ``fell_off_time`` (s or None), ``lost_time`` (s or None, any reason),
            ``lost_reason`` (:data:`LOSS_REASONS` or None), ``util_max``,
            ``rot_util_max`` and ``tip_util_max``, of the worst placement;
            ``placement`` (its label, :func:`object_placements`), ``at_centroid``,
            ``has_footprint``, ``can_tip``, and ``placements`` (the same record, without
            these last keys, of every placement).
        """
        group = self._placements[self.names.index(name)]
        worst = max(group, key=_Object.severity)
        out = self._summary(worst)
        out.update({
            "at_centroid": worst.placement == "centroid",
            "has_footprint": math.isfinite(worst.rot_static),
            "can_tip": worst.can_tip,
            "placements": [self._summary(o) for o in group],
        })
        return out
