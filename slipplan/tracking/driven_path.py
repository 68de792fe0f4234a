"""The path the guidance actually drives, as a course a planner can plan on.

The robot does not drive the course: it drives the arcs of the guidance (Sec. 4), which
anticipate a bend by the look-ahead, cut into it and settle behind it. The objects feel
the curvature and the curvature rate of *that* path. Planned on the course, a profile
budgets the wrong yaw acceleration (kappa' v^2 [-py, px]) and the wrong centripetal
terms wherever the two differ: on clothoids, at bend entries and exits, and most at a
curvature jump, which the guidance smooths into a finite curvature rate.

For a fixed look-ahead and wheels that reach their commands (the ``plan`` controller
inverts the servos, so its yaw rate reaches ``kappa_c V`` at the end of every control
period), the driven path depends on the speed only through the distance covered in one
control period: it can be predicted by driving the loop once without the load
(:func:`slipplan.tracking.tracked_plan.tracked_plans` does, and repeats it at the new
plan's speed until the plan stops changing). This module holds what that produces:

- :class:`DrivenPath` -- a :class:`~slipplan.course.Course` given by its curvature as a
  function of its own arc length (Akima's cubic through samples, so kappa' is
  continuous), heading and position by integration;
- :class:`PathMap` -- the map from the progress along the course (the projected arc
  length the controller measures) to the arc length of the driven path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from slipplan.course import Course

__all__ = ["DrivenPath", "PathMap", "SpeedSchedule", "resample_curvature", "thin_samples"]

#: Subdivisions of each sample interval when integrating the position.
_POSITION_SUBSTEPS = 4
#: Samples wrapped around the seam of a closed path, on each side.
_WRAP_SAMPLES = 8


class DrivenPath(Course):
    """A path given by its curvature ``kappa(sigma)`` along its own arc length sigma.

    Parameters
    ----------
    sigma : array_like, shape (n,)
        Increasing arc lengths of the samples, m, starting at 0. Samples beyond
        ``length`` only shape the curvature rate at the end.
    kappa : array_like, shape (n,)
        Signed curvature at the samples, 1/m.
    start_pose : (x, y, theta)
        Pose at sigma = 0, m, m, rad.
    closed : bool
        A periodic lap (``sigma`` from 0 to the lap length; the last sample is made to
        repeat the first): planned as a closed course. The position need not close: a
        planner needs only the curvature and its rate.
    length : float, optional
        Where the path ends, m (default ``sigma[-1]``).

    Notes
    -----
    ``kappa`` is Akima's piecewise-cubic interpolant of the samples: ``dkappa`` is
    continuous and, measured on the paper's sine course sampled every 4 mm, within 0.1 %
    of the true curvature rate's largest value; where the guidance changes its
    curvature rate abruptly it does not ring as a cubic spline would (whose rate is a
    hundred times closer on smooth samples). A closed path is interpolated through
    samples wrapped around the seam, so that ``kappa`` and ``dkappa`` are periodic.
    Heading is the exact integral, position the integral of the heading (cubic Hermite
    with exact derivatives).
    """

    kind = "driven"

    def __init__(self, sigma, kappa, start_pose, closed: bool = False, length=None):
        from scipy.interpolate import Akima1DInterpolator, CubicHermiteSpline

        sigma = np.asarray(sigma, dtype=float)
        kappa = np.asarray(kappa, dtype=float).copy()
        if sigma.ndim != 1 or sigma.shape != kappa.shape or sigma.size < 4:
            raise ValueError("sigma and kappa must be 1-d arrays of the same length >= 4")
        if sigma[0] != 0.0 or not np.all(np.diff(sigma) > 0):
            raise ValueError("sigma must start at 0 and increase")
        length = float(sigma[-1]) if length is None else float(length)
        if not 0.0 < length <= sigma[-1]:
            raise ValueError("length must lie in (0, sigma[-1]]")
        if closed:
            kappa[-1] = kappa[0]
            lap = float(sigma[-1])
            wrap = min(_WRAP_SAMPLES, sigma.size - 2)
            ext_s = np.concatenate([sigma[-1 - wrap : -1] - lap, sigma, sigma[1 : 1 + wrap] + lap])
            ext_k = np.concatenate([kappa[-1 - wrap : -1], kappa, kappa[1 : 1 + wrap]])
            self._spline = Akima1DInterpolator(ext_s, ext_k)
        else:
            self._spline = Akima1DInterpolator(sigma, kappa)
        self._dspline = self._spline.derivative()
        self._anti = self._spline.antiderivative()
        self._anti0 = float(self._anti(0.0))
        x0, y0, th0 = (float(c) for c in start_pose)
        theta = self._theta
        # Position: integrate (cos theta, sin theta) on a grid finer than the samples.
        knots = np.concatenate([sigma[sigma < length], [length]])
        fine = np.concatenate(
            [
                np.linspace(a, b, _POSITION_SUBSTEPS, endpoint=False)
                for a, b in zip(knots[:-1], knots[1:], strict=True)
            ]
            + [knots[-1:]]
        )
        th = th0 + theta(fine)
        c, s = np.cos(th), np.sin(th)
        d = np.diff(fine)
        # Simpson on each fine interval with the midpoint heading.
        mid = th0 + theta(0.5 * (fine[:-1] + fine[1:]))
        dx = d / 6.0 * (c[:-1] + 4.0 * np.cos(mid) + c[1:])
        dy = d / 6.0 * (s[:-1] + 4.0 * np.sin(mid) + s[1:])
        xs = x0 + np.concatenate([[0.0], np.cumsum(dx)])
        ys = y0 + np.concatenate([[0.0], np.cumsum(dy)])
        self._x = CubicHermiteSpline(fine, xs, c)
        self._y = CubicHermiteSpline(fine, ys, s)
        self._th0 = th0
        kmax = float(np.max(np.abs(kappa)))
        turning = float(theta(length)) if closed else 0.0
        self._finish(
            length=length,
            closed=closed,
            breakpoints=np.array([0.0, length]),
            kappa_max=kmax,
            tab_s=fine,
            tab_x=xs,
            tab_y=ys,
            turning=turning,
        )

    def _theta(self, s):
        """Heading change from sigma = 0, rad."""
        return self._anti(s) - self._anti0

    def _eval(self, s, side):
        s = np.asarray(s, dtype=float)
        th = self._th0 + self._theta(s)
        return self._x(s), self._y(s), th, self._spline(s), self._dspline(s)

    def _native(self, u):
        L = self._length
        lap = 0.0
        if self._closed:
            lap, u = divmod(u, L)
        u = min(max(u, 0.0), L)
        th = self._th0 + float(self._theta(u)) + lap * self._turning
        k = float(self._spline(u))
        c, s = math.cos(th), math.sin(th)
        return float(self._x(u)), float(self._y(u)), c, s, -k * s, k * c

    def describe(self) -> str:
        """One line: ``"driven path, 3.46 m"``."""
        kind = "closed " if self._closed else ""
        return f"{kind}driven path, {self._length:.4g} m"


@dataclass(frozen=True)
class PathMap:
    """Progress along the course -> arc length along a plan's path, m -> m.

    Piecewise linear through samples; beyond them it continues with slope 1. The
    identity (no samples) for a plan made on the course itself.

    Attributes
    ----------
    progress : ndarray
        Increasing course arc lengths, m.
    sigma : ndarray
        The path's arc length at each, m (non-decreasing).
    """

    progress: np.ndarray
    sigma: np.ndarray

    @classmethod
    def identity(cls) -> PathMap:
        """The map of a plan made on the course."""
        return cls(np.zeros(0), np.zeros(0))

    def __call__(self, progress: float) -> float:
        """Arc length along the path at ``progress`` along the course, m."""
        p, q = self.progress, self.sigma
        if p.size == 0:
            return float(progress)
        if progress <= p[0]:
            return float(q[0] + (progress - p[0]))
        if progress >= p[-1]:
            return float(q[-1] + (progress - p[-1]))
        return float(np.interp(progress, p, q))


@dataclass(frozen=True)
class SpeedSchedule:
    """A speed as a function of the progress along the course, m -> m/s.

    A shape-preserving cubic (PCHIP) through samples, so that its rate of change is
    continuous (a look-ahead scheduled on it moves its target smoothly), constant beyond
    the last sample; on a closed course progress past ``progress[-1]`` repeats the last
    ``lap`` metres (the periodic lap).

    Attributes
    ----------
    progress : ndarray
        Increasing progress, m.
    speed : ndarray
        Speed at each, m/s.
    lap : float or None
        Course length of a closed course, m (None: open).
    """

    progress: np.ndarray
    speed: np.ndarray
    lap: float | None = None
    _interp: object = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        from scipy.interpolate import PchipInterpolator

        object.__setattr__(self, "_interp", PchipInterpolator(self.progress, self.speed))

    def __call__(self, progress: float) -> float:
        """Speed at ``progress``, m/s."""
        p = self.progress
        end = float(p[-1])
        if self.lap is not None and progress > end:
            progress = end - self.lap + (progress - end) % self.lap
        progress = min(max(progress, float(p[0])), end)
        return float(self._interp(progress))


def resample_curvature(sigma, kappa, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Curvature samples on a uniform grid of about ``step`` from 0 to ``sigma[-1]``.

    Linear interpolation of the samples (which crowd where the robot drove slowly, at
    the start and at stops).

    Parameters
    ----------
    sigma : array_like
        Non-decreasing arc lengths, m, starting at 0.
    kappa : array_like
        Curvature at them, 1/m.
    step : float
        Wanted spacing, m.

    Returns
    -------
    sigma, kappa : ndarray
        The uniform grid (at least 5 points) and the curvature on it.
    """
    sigma = np.asarray(sigma, dtype=float)
    kappa = np.asarray(kappa, dtype=float)
    keep = np.concatenate([[True], np.diff(sigma) > 0])
    sigma, kappa = sigma[keep], kappa[keep]
    length = float(sigma[-1])
    n = max(5, math.ceil(length / step) + 1)
    grid = np.linspace(0.0, length, n)
    return grid, np.interp(grid, sigma, kappa)


def thin_samples(sigma, kappa, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """The curvature samples themselves, thinned where they crowd closer than ``spacing``.

    The dry run samples the driven curvature once per control period, at the control
    instants; the curvature rate the objects feel over a period is the chord slope
    between two such samples (the servo's mean yaw acceleration,
    :func:`slipplan.slipmodel.servo_ripple`). An interpolant through the samples
    themselves keeps that chord slope wherever the guidance's curvature rate bends
    sharply (a course joint fed forward, the projection racing round the inside of a
    bend at a large cross-track error); a resampling onto a grid coarser than the
    samples rounds such a bend off, and the plan then budgets less yaw acceleration than
    the robot makes (measured: 2.7 % less at a look-ahead of 0.4 m on the round course).
    Only where the robot drives slowly (at the start, at stops) do the samples crowd,
    and there one is kept at least every ``spacing``.

    Parameters
    ----------
    sigma : array_like
        Non-decreasing arc lengths, m, starting at 0.
    kappa : array_like
        Curvature at them, 1/m.
    spacing : float
        Least distance between two kept samples, m (the last sample is always kept).

    Returns
    -------
    sigma, kappa : ndarray
        The kept samples (at least 5: a piece shorter than ``5 spacing`` is resampled
        uniformly, :func:`resample_curvature`).
    """
    sigma = np.asarray(sigma, dtype=float)
    kappa = np.asarray(kappa, dtype=float)
    length = float(sigma[-1])
    if length < 5.0 * spacing:
        return resample_curvature(sigma, kappa, length / 4.0)
    keep = np.zeros(sigma.size, dtype=bool)
    last = -math.inf
    for i, s in enumerate(sigma):
        if s - last >= spacing:
            keep[i] = True
            last = s
    # The end sample replaces a kept one closer to it than the spacing.
    tail = np.flatnonzero(keep)[-1]
    if length - sigma[tail] < spacing and tail > 0:
        keep[tail] = False
    keep[-1] = True
    return sigma[keep], kappa[keep]
