"""The paper's arc guidance (Sec. 4): a target point D_t and the circle through it.

At every control period the robot picks a target point D_t on the course at the
look-ahead distance L and drives, for one period, on the circle that passes through its
own position P_t and through D_t and is tangent to its heading there (the paper's
Fig. 2-3). In the robot frame, with D_t at ``(x_D, y_D)``, that circle has the signed
curvature ``kappa_c = 2 y_D / (x_D^2 + y_D^2)`` (positive: turn left). The speed command
V_0d then sets the yaw rate ``omega_0d = V_0d kappa_c`` (Eq. 21) and the wheel speeds
``V_0d (1 -/+ kappa_c T/2)`` (Eq. 22, :func:`slipplan.slipmodel.wheel_speeds`).

Two ways to place D_t:

- ``"paper"``: the course is a graph ``y = f(x)`` running towards +x, and
  ``D_t = (x_0 + L, f(x_0 + L))`` with ``x_0`` the robot's x (Sec. 4). Past the course's
  last x the graph's own formula is used (a sine continues as a sine, a line as a line).
- ``"general"``: any course; D_t is the course point at arc length ``s_p + L``, ``s_p``
  the projection of the robot onto the course. On a closed course ``s_p + L`` wraps
  around the lap; past the end of an open course D_t continues on the end tangent (L ahead
  of the robot's own place along it once the robot is past the end), so the guidance
  stays smooth while the robot comes to rest at the end.

The look-ahead is constant or speed-scheduled, ``L = L0 + c V^2`` (Sec. 6.3).

A third mode, ``"course"``, is not the paper's and is not meant for a robot: it is the
reference that *drives the course itself* (``benchmarks/loss_budget.py`` uses it to
switch the guidance off as a cause of loss). It feeds the course's own curvature at the
projection forward and corrects the lateral error e (m, positive left) and the heading
error psi (rad) linearly, ``kappa_c = kappa(s_p) - e / L^2 - 2 psi / L``: in arc length
the errors then obey ``e'' + (2/L) e' + e/L^2 = 0`` (critically damped over L), with no
forcing by the course's curvature, so a robot whose servo reaches its commands drives
the course to within its discretisation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slipplan.course import Course

__all__ = ["Guidance", "GuidanceOutput", "circle_curvature", "lookahead"]


def lookahead(base: float, gain: float, v: float) -> float:
    """Speed-scheduled look-ahead ``L = L0 + c V^2`` (Sec. 6.3), m.

    Parameters
    ----------
    base : float
        L0, m.
    gain : float
        c, s^2/m (0: constant look-ahead).
    v : float
        Robot speed, m/s.
    """
    return base + gain * v * v


def circle_curvature(
    x: float, y: float, theta: float, x_target: float, y_target: float
) -> tuple[float, float, float]:
    """Curvature of the circle through the robot and D_t, tangent to the heading (Sec. 4).

    Parameters
    ----------
    x, y : float
        Robot position (axle midpoint), world frame, m.
    theta : float
        Robot heading, rad.
    x_target, y_target : float
        The target point D_t, world frame, m.

    Returns
    -------
    kappa_c : float
        Signed curvature ``2 y_D / (x_D^2 + y_D^2)``, 1/m (0 if D_t is at the robot).
    x_d, y_d : float
        D_t in the robot frame (x forward, y left), m.
    """
    dx = x_target - x
    dy = y_target - y
    c = math.cos(theta)
    s = math.sin(theta)
    x_d = c * dx + s * dy
    y_d = -s * dx + c * dy
    dist2 = x_d * x_d + y_d * y_d
    if dist2 <= 0.0:
        return 0.0, x_d, y_d
    return 2.0 * y_d / dist2, x_d, y_d


@dataclass(frozen=True)
class GuidanceOutput:
    """What the guidance computes in one control period.

    Attributes
    ----------
    kappa_c : float
        Curvature of the guidance circle, 1/m (r_c = 1 / kappa_c).
    lookahead : float
        The look-ahead L used, m.
    x_target, y_target : float
        D_t, world frame, m.
    """

    kappa_c: float
    lookahead: float
    x_target: float
    y_target: float


class Guidance:
    """Arc guidance of Sec. 4 on one course.

    Parameters
    ----------
    course : Course
    mode : {"general", "paper", "course"}
        How D_t is placed (see the module docstring). ``"paper"`` needs a course with a
        graph ``y = f(x)`` (``course.graph``), an open one.
    base : float
        L0, m (> 0).
    gain : float
        c of ``L = L0 + c V^2``, s^2/m (>= 0).

    The values come checked from :class:`~slipplan.problem.TrackingSettings`, and the
    :class:`~slipplan.problem.Problem` has checked that ``"paper"`` has a graph.
    """

    def __init__(self, course: Course, mode: str, base: float, gain: float):
        self.course = course
        self.mode = mode
        self.base = float(base)
        self.gain = float(gain)
        end = course.evaluate(course.length)
        self._end = (float(end.x), float(end.y))
        self._end_tangent = (math.cos(float(end.theta)), math.sin(float(end.theta)))
        self._graph = course.graph

    def target(
        self, x: float, y: float, s_projected: float, distance: float
    ) -> tuple[float, float]:
        """The target point D_t, world frame, m.

        Parameters
        ----------
        x, y : float
            Robot's world position, m (x alone places D_t in the ``"paper"`` mode).
        s_projected : float
            Robot's projection onto the course, m (used by the ``"general"`` mode).
        distance : float
            Look-ahead L, m.
        """
        if self.mode == "paper":
            xt = x + distance
            return xt, float(self._graph(np.float64(xt)))
        course = self.course
        st = s_projected + distance
        if not course.closed and st > course.length:
            beyond = st - course.length
            if s_projected >= course.length:
                # Past the end: measure along the end tangent from the robot's own place.
                along = (x - self._end[0]) * self._end_tangent[0] + (
                    y - self._end[1]
                ) * self._end_tangent[1]
                beyond = max(beyond, along + distance)
            return (
                self._end[0] + beyond * self._end_tangent[0],
                self._end[1] + beyond * self._end_tangent[1],
            )
        pt = course.evaluate(st)
        return float(pt.x), float(pt.y)

    def update(self, x: float, y: float, theta: float, s_projected: float, v: float):
        """Guidance for one control period from the measured pose and speed.

        Parameters
        ----------
        x, y : float
            Measured position, m.
        theta : float
            Measured heading, rad.
        s_projected : float
            Projection of the measured position onto the course, m.
        v : float
            Measured speed, m/s (sets the scheduled look-ahead).

        Returns
        -------
        GuidanceOutput
        """
        dist = lookahead(self.base, self.gain, v)
        xt, yt = self.target(x, y, s_projected, dist)
        if self.mode == "course":
            kappa_c = self._course_curvature(x, y, theta, s_projected, dist)
        else:
            kappa_c, _, _ = circle_curvature(x, y, theta, xt, yt)
        return GuidanceOutput(kappa_c=kappa_c, lookahead=dist, x_target=xt, y_target=yt)

    def _course_curvature(
        self, x: float, y: float, theta: float, s_projected: float, scale: float
    ) -> float:
        """The ``"course"`` mode: course curvature fed forward plus error feedback, 1/m."""
        course = self.course
        s = s_projected if course.closed else min(max(s_projected, 0.0), course.length)
        pt = course.evaluate(s)
        th = float(pt.theta)
        e = math.cos(th) * (y - float(pt.y)) - math.sin(th) * (x - float(pt.x))
        psi = math.remainder(theta - th, 2.0 * math.pi)
        return float(pt.kappa) - e / (scale * scale) - 2.0 * psi / scale
