"""The paper's online acceleration limiter (Sec. 5, Eq. 25-29).

Every control period the limiter takes the guidance circle's curvature ``kappa_c`` and
its rate ``d kappa_c/dt`` (a difference over consecutive control periods) and the
measured speed V, and computes for every object the interval of dV/dt that keeps it
from slipping (Eq. 25 in curvature form, :func:`slipplan.slipmodel.slip_free_accel_bounds`). The
objects' intervals are intersected; an object with a footprint adds the interval that
keeps its yaw acceleration within the rotational limit (Eq. 14/18,
:func:`slipplan.slipmodel.rotational_accel_bounds`). An object given as a region is
bounded at every vertex of the region, which bounds every placement inside it.

The speed command V_0d becomes a requested acceleration (Eq. 26), which is clamped to
``[dV/dt_min + eps, dV/dt_max - eps]`` (Eq. 27) and turned back into a speed command
(Eq. 28); the wheel commands follow by Eq. 29 (= Eq. 22).

Two choices the paper leaves open, made here:

- **The prediction horizon of Eq. 26/28.** The paper divides by the control period,
  which assumes a servo that ramps the speed linearly over one period. The wheel servo
  of :mod:`slipplan.tracking.simulator` is a first-order lag with time constant tau:
  commanded a step from V to V~ it accelerates at ``(V~ - V) / tau`` at once and then
  less, so ``(V~ - V) / tau`` is the largest acceleration of the period, which is what
  the object feels first. The limiter bounds that: ``h = tau`` in Eq. 26 and 28
  (:func:`prediction_horizon`). With the paper's ``dt`` the limiter would overestimate
  the acceleration five-fold at the defaults (tau = 50 ms, dt = 10 ms) and
  underestimate it for a servo faster than the control period.
- **No acceleration avoids slip** (D < 0 for some object, Eq. 25; or, with several
  objects or a footprint, intervals that do not intersect). ``"paper"`` mode does what
  Sec. 6.2 does: the bound of that object becomes "indeterminate", dV/dt_max = 1.0
  (and, mirrored, dV/dt_min = -1.0, which the paper does not state); if the objects'
  intervals still do not intersect, the whole interval becomes [-1.0, 1.0].
  ``"least_slip"`` mode commands the acceleration that minimises the largest friction
  (and rotational) utilisation over the objects: ``-B/A`` of Eq. 25 for one object
  (physics.md), with no epsilon. Every such period is flagged, so that the run can
  report the events.

If the interval is narrower than the two epsilons, Eq. 27 contradicts itself; the middle of the
interval, the acceleration farthest from slipping either way, is commanded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slipplan import slipmodel as sm
from slipplan.problem import Problem

__all__ = [
    "PAPER_INDETERMINATE_ACCEL",
    "Limiter",
    "LimiterBounds",
    "prediction_horizon",
]

#: The paper's dV/dt_max when D < 0 (Sec. 6.2), m/s^2; its negative is used as the minimum.
PAPER_INDETERMINATE_ACCEL = 1.0
#: Candidates per pass of the 1-D search for the least-slip acceleration of several objects.
_LEAST_SLIP_SAMPLES = 201
#: Refinement passes of that search.
_LEAST_SLIP_PASSES = 3


def prediction_horizon(control_period: float, servo_time_constant: float) -> float:
    """Horizon h of Eq. 26/28 for a first-order wheel servo, s.

    A first-order lag commanded from V to V~ accelerates at ``(V~ - V) / tau`` at once,
    its largest acceleration of the control period; the limiter bounds that, so
    ``h = tau``. For a servo without lag (``tau = 0``) the paper's ``h = dt`` is used.

    Parameters
    ----------
    control_period : float
        dt, s.
    servo_time_constant : float
        tau, s.
    """
    if servo_time_constant <= 0:
        return control_period
    return servo_time_constant


@dataclass(frozen=True)
class LimiterBounds:
    """The limiter's bounds in one control period.

    Attributes
    ----------
    dvdt_max, dvdt_min : float
        The interval of dV/dt that keeps every object in place (after the D < 0
        handling), m/s^2.
    discriminant : float
        Smallest discriminant (the paper's D) of Eq. 25 over the objects, (m/s^2)^2.
    feasible : bool
        False when no acceleration avoids slip (a D < 0 event).
    least_slip : float
        The acceleration that minimises the largest utilisation over the objects,
        m/s^2 (computed only when ``feasible`` is False, else NaN).
    """

    dvdt_max: float
    dvdt_min: float
    discriminant: float
    feasible: bool
    least_slip: float = math.nan


class Limiter:
    """Eq. 25-29 for the load of one problem.

    Parameters
    ----------
    problem : Problem
    epsilon : float
        Eq. 27's epsilon, m/s^2 (>= 0), kept from the upper bound.
    epsilon_lower : float, optional
        The epsilon kept from the lower bound, m/s^2; default ``epsilon`` (Eq. 27 is
        symmetric). The ``plan`` controller passes ``-inf`` (no lower bound): its plan
        brakes at the friction limit on purpose, and a safety net that held that braking
        back would make the robot arrive too fast at the next bend.
    d_negative : {"paper", "least_slip"}
        What to do when no acceleration avoids slip (module docstring); checked by
        :class:`~slipplan.problem.TrackingSettings`.
    horizon : float
        h of Eq. 26/28, s (:func:`prediction_horizon`).
    rate_ripple : float, optional
        Factor on the curvature rate ``d kappa/dt`` of Eq. 25 (default 1). A speed
        command that inverts the servo requests the acceleration at the start of the
        period, r times the period's mean (:func:`slipplan.slipmodel.servo_ripple`); the
        yaw rate's change over the period peaks there by the same factor, so the bound
        is computed with ``r d kappa/dt``, which makes Eq. 25 the object's acceleration
        at that instant.
    """

    def __init__(
        self,
        problem: Problem,
        epsilon: float,
        d_negative: str,
        horizon: float,
        epsilon_lower: float | None = None,
        rate_ripple: float = 1.0,
    ):
        self.epsilon = float(epsilon)
        self.epsilon_lower = self.epsilon if epsilon_lower is None else float(epsilon_lower)
        self.d_negative = d_negative
        self.horizon = float(horizon)
        self.rate_ripple = float(rate_ripple)
        self.g = problem.g
        px, py, mu = [], [], []
        for obj in problem.objects:
            for p in obj.points:
                px.append(p[0])
                py.append(p[1])
                mu.append(obj.mu_static)
        self._px = np.array(px)
        self._py = np.array(py)
        self._mu = np.array(mu)
        self._rot = tuple(
            sm.rotational_limit(obj, problem.g) for obj in problem.objects if obj.has_footprint
        )

    def bounds(
        self, kappa: float, dkappa_dt: float, v: float, omega: float | None = None
    ) -> LimiterBounds:
        """The slip-free acceleration interval (Eq. 25 for every object, intersected).

        Parameters
        ----------
        kappa : float
            Guidance circle curvature, 1/m.
        dkappa_dt : float
            Its rate over the last control period, 1/(m s).
        v : float
            Measured speed, m/s.
        omega : float, optional
            Measured yaw rate, rad/s, for the centripetal terms (default ``kappa V``,
            the paper's; see :func:`slipplan.slipmodel.slip_free_accel_bounds`).
        """
        dkappa_dt = dkappa_dt * self.rate_ripple
        eb = sm.slip_free_accel_bounds(
            kappa, dkappa_dt, v, self._px, self._py, self._mu, self.g, omega=omega
        )
        D = eb.discriminant
        d_min = float(np.min(D))
        negative = D < 0
        hi = np.where(negative, PAPER_INDETERMINATE_ACCEL, eb.dvdt_max)
        lo = np.where(negative, -PAPER_INDETERMINATE_ACCEL, eb.dvdt_min)
        upper = float(np.min(hi))
        lower = float(np.max(lo))
        for limit in self._rot:
            r_lo, r_hi = sm.rotational_accel_bounds(kappa, dkappa_dt, v, limit)
            upper = min(upper, float(r_hi))
            lower = max(lower, float(r_lo))
        feasible = not bool(negative.any()) and lower <= upper
        if feasible:
            return LimiterBounds(upper, lower, d_min, True)
        if self.d_negative == "least_slip":
            a = self._least_slip(kappa, dkappa_dt, v, eb.least_slip)
            return LimiterBounds(a, a, d_min, False, a)
        if lower > upper:
            upper, lower = PAPER_INDETERMINATE_ACCEL, -PAPER_INDETERMINATE_ACCEL
        return LimiterBounds(upper, lower, d_min, False)

    def _worst_utilisation(self, dvdt: np.ndarray, kappa, dkappa_dt, v) -> np.ndarray:
        """Largest friction / rotational utilisation over the objects at each dV/dt."""
        dvdt = np.asarray(dvdt, dtype=float)[:, None]
        domega = dkappa_dt * v + kappa * dvdt
        acc = sm.rigid_acceleration(dvdt, v, kappa * v, domega, self._px, self._py)
        util = (np.linalg.norm(acc, axis=-1) / (self._mu * self.g)).max(axis=1)
        for limit in self._rot:
            util = np.maximum(util, np.abs(domega[:, 0]) / limit)
        return util

    def _least_slip(self, kappa, dkappa_dt, v, least_each: np.ndarray) -> float:
        """The dV/dt minimising the largest utilisation (convex in dV/dt), m/s^2."""
        least_each = np.asarray(least_each, dtype=float)
        if least_each.size == 1 and not self._rot:
            return float(least_each[0])  # -B/A of Eq. 25
        # The minimiser of a maximum of convex functions lies between their minimisers
        # (for the rotational term, the acceleration that zeroes the yaw acceleration).
        cands = list(least_each)
        if self._rot and kappa != 0:
            cands.append(-dkappa_dt * v / kappa)
        lo, hi = min(cands), max(cands)
        if hi - lo < 1e-12:
            return float(lo)
        for _ in range(_LEAST_SLIP_PASSES):
            grid = np.linspace(lo, hi, _LEAST_SLIP_SAMPLES)
            i = int(np.argmin(self._worst_utilisation(grid, kappa, dkappa_dt, v)))
            step = grid[1] - grid[0]
            lo, hi = grid[i] - step, grid[i] + step
        return float(0.5 * (lo + hi))

    def clamp(self, request: float, bounds: LimiterBounds) -> float:
        """Eq. 27: the commanded acceleration, m/s^2.

        Parameters
        ----------
        request : float
            Requested acceleration of Eq. 26, m/s^2.
        bounds : LimiterBounds
        """
        if not bounds.feasible and self.d_negative == "least_slip":
            return bounds.least_slip
        lo = bounds.dvdt_min + self.epsilon_lower
        hi = bounds.dvdt_max - self.epsilon
        if lo > hi:
            return 0.5 * (bounds.dvdt_min + bounds.dvdt_max)
        return min(max(request, lo), hi)
