"""Course geometry: planar curves parametrised by arc length.

A course is the path a two-wheel robot follows. It is described by its arc length ``s`` (m)
and, at every ``s``, its position ``x, y`` (m, world frame: x east, y north), its heading
``theta`` (rad, continuous along the course), its signed curvature ``kappa = d theta / d s``
(1/m, positive = left turn) and the derivative ``dkappa = d kappa / d s`` (1/m^2).

Every course starts at its first point heading along its tangent; :class:`Line`,
:class:`Arc`, :class:`Sine` and :class:`Segments` start at the origin heading +x.

Concrete courses:

- :class:`Line` -- a straight line.
- :class:`Arc` -- a circular arc.
- :class:`Sine` -- the graph ``y = amplitude * (1 - cos(wavenumber * x))``.
- :class:`Waypoints` -- a curvature-continuous cubic spline through given points.
- :class:`Segments` -- a chain of lines, arcs and clothoids.

:func:`make_course` builds one of them from its kind name and keyword parameters.

Notes
-----
Evaluation (:meth:`Course.evaluate`) is vectorised; projection of a point onto the course
(:meth:`Course.project`) is a scalar, per-control-step call: a coarse pick among a dense
table computed at construction, then a safeguarded Newton iteration in pure Python.
"""

from __future__ import annotations

import abc
import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from slipplan import limits as lim
from slipplan.errors import CourseError, ProblemError
from slipplan.settings import Settings, Spec, setting

__all__ = [
    "CoursePoints",
    "CurvatureJump",
    "Course",
    "Line",
    "Arc",
    "Sine",
    "Waypoints",
    "LineSegment",
    "ArcSegment",
    "ClothoidSegment",
    "Segments",
    "COURSE_TYPES",
    "make_course",
]

_TWO_PI = 2.0 * math.pi

# Gauss-Legendre rule on [0, 1]: integral_0^1 f(a) da ~ sum(_GL_B * f(_GL_A)).
_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)
_GL_A = 0.5 * (1.0 + _GL_X)
_GL_B = 0.5 * _GL_W
_GL_PAIRS: tuple[tuple[float, float], ...] = tuple(zip(_GL_A.tolist(), _GL_B.tolist(), strict=True))
_GL3_X, _GL3_W = np.polynomial.legendre.leggauss(3)
_GL3_A = 0.5 * (1.0 + _GL3_X)
_GL3_B = 0.5 * _GL3_W

# Tolerances and table sizes.
_JUMP_ABS = 1e-9  # 1/m
_JUMP_REL = 1e-9
_S_SLACK = 1e-9  # relative slack on s for open courses
_REPEAT_TOL = 1e-9  # m, distance under which two consecutive waypoints are "the same"
_CLOSE_POS_TOL = 1e-6  # m
_CLOSE_HEADING_TOL = 1e-6  # rad
_CELL_TURN = 0.05  # rad, largest heading change across one table cell
_CLOTHOID_PHASE = 0.25  # rad, largest phase change across one clothoid quadrature cell
_MAX_CELLS = 100_000

# The ranges of typed lengths (m), signed radii (m) and curvatures (1/m): slipplan.limits.
_LENGTH: dict[str, float] = {"ge": lim.LENGTH_MIN, "le": lim.COURSE_LENGTH_MAX}
_RADIUS: dict[str, float] = {
    "ge": -lim.COURSE_LENGTH_MAX, "le": lim.COURSE_LENGTH_MAX, "abs_ge": 1.0 / lim.CURVATURE_MAX
}
_CURVATURE: dict[str, float] = {"ge": -lim.CURVATURE_MAX, "le": lim.CURVATURE_MAX}


def _table_step(length: float) -> float:
    """Target arc-length spacing (m) of the dense tables of a course of this length (m)."""
    return max(min(0.01, length / 100.0), length / 40_000.0)


def _wrap_pi(a: np.ndarray) -> np.ndarray:
    """Wrap angles (rad) to [-pi, pi)."""
    return (a + math.pi) % _TWO_PI - math.pi


# --------------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------------


def _param(cls: type[Course], name: str, value: Any) -> Any:
    """``value`` checked against the declaration ``cls.PARAMS[name]`` (key ``course.<name>``).

    Raises :class:`CourseError` naming the key, the value and the unit.
    """
    try:
        return cls.PARAMS[name].check(value, f"course.{name}")
    except ProblemError as err:
        raise CourseError(err.detail, key=err.key) from None


# --------------------------------------------------------------------------------------------
# Public data classes
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class CoursePoints:
    """Samples of a course.

    Every field is an ndarray of the same shape as the ``s`` that was asked for (0-d arrays
    for a scalar ``s``).

    Attributes
    ----------
    s : numpy.ndarray
        Arc length, m. For an open course the value actually used (clipped to
        ``[0, length]``); for a closed course the value asked for (not wrapped).
    x, y : numpy.ndarray
        Position, m (x east, y north).
    theta : numpy.ndarray
        Heading, rad, continuous along the course (and over laps of a closed course);
        ``theta(0)`` is the start heading.
    kappa : numpy.ndarray
        Signed curvature ``d theta / d s``, 1/m, positive = left turn.
    dkappa : numpy.ndarray
        ``d kappa / d s``, 1/m^2.
    """

    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    kappa: np.ndarray
    dkappa: np.ndarray


@dataclass(frozen=True)
class CurvatureJump:
    """A point of the course where the curvature is discontinuous.

    Attributes
    ----------
    s : float
        Arc length of the jump, m.
    kappa_before : float
        Curvature just before ``s`` (left limit), 1/m.
    kappa_after : float
        Curvature just after ``s`` (right limit), 1/m.
    """

    s: float
    kappa_before: float
    kappa_after: float


# --------------------------------------------------------------------------------------------
# Base class
# --------------------------------------------------------------------------------------------


#: Uniformly spaced probe points of :meth:`Course.rate_profile`, ...
PROBE_POINTS = 8001
#: ... whose intervals are split into this many parts, ...
PROBE_SPLIT = 8
#: ... while an interval's length times the rate at its ends exceeds this (the local
#: length over which the curvature changes is then sampled at least 1 / PROBE_SPAN
#: times), ...
PROBE_SPAN = 0.05
#: ... up to this many times (a finest spacing of length / 8000 / 8^6, under 0.2 um on a
#: 100 m course).
PROBE_DEPTH = 6


class Course(abc.ABC):
    """A planar course parametrised by arc length.

    Subclasses compute their geometry in ``__init__`` and then call :meth:`_finish`. They
    implement :meth:`_eval` (vectorised evaluation for ``s`` in ``[0, length]``),
    :meth:`_native` (scalar position and derivatives in the subclass's own curve parameter,
    used by :meth:`project`) and, when that parameter is not arc length,
    :meth:`_s_of_native`.

    Attributes
    ----------
    kind : str
        ``"line"``, ``"arc"``, ``"sine"``, ``"waypoints"`` or ``"segments"``.
    graph : callable or None
        ``y = f(x)`` (vectorised, m -> m) for courses that are graphs over x (:class:`Sine`,
        :class:`Line`); ``None`` otherwise.
    """

    kind: ClassVar[str] = ""
    #: The constructor's parameters, declared once (unit, range, whether required): the
    #: constructor checks its arguments with them and the problem-file schema is read
    #: from them (:func:`slipplan.settings.read_table`).
    PARAMS: ClassVar[dict[str, Spec]] = {}
    graph: Callable[[np.ndarray], np.ndarray] | None = None

    _length: float
    _closed: bool
    _breakpoints: np.ndarray
    _jumps: tuple[CurvatureJump, ...]
    _turning: float
    _start: tuple[float, float, float]

    # ---------------------------------------------------------------- subclass interface

    @abc.abstractmethod
    def _eval(
        self, s: np.ndarray, side: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Evaluate at 1-d ``s`` within ``[0, length]``: ``x, y, theta, kappa, dkappa``.

        ``theta`` is continuous over one lap with ``theta(0)`` the start heading. ``side``
        selects right (+1) or left (-1) limits at breakpoints.
        """

    @abc.abstractmethod
    def _native(self, u: float) -> tuple[float, float, float, float, float, float]:
        """Scalar ``x, y, dx/du, dy/du, d2x/du2, d2y/du2`` at native parameter ``u``.

        For a closed course ``u`` may lie in the second lap ``[period, 2 * period]``.
        """

    def _s_of_native(self, u: float) -> float:
        """Arc length (m) at native parameter ``u`` (second lap gives ``s + length``)."""
        return u

    @abc.abstractmethod
    def describe(self) -> str:
        """One-line human-readable description of the course.

        Returns
        -------
        str
            For example ``"sine course, 3.62 m, amplitude 0.2 m, wavenumber 4.19 rad/m"``.
        """

    def _finish(
        self,
        *,
        length: float,
        closed: bool,
        breakpoints: np.ndarray,
        kappa_max: float,
        tab_s: np.ndarray,
        tab_u: np.ndarray | None = None,
        tab_x: np.ndarray | None = None,
        tab_y: np.ndarray | None = None,
        u_period: float | None = None,
        turning: float = 0.0,
    ) -> None:
        """Store the common data and build the projection tables.

        Parameters
        ----------
        length : float
            Course length, m.
        closed : bool
            Whether the course is a loop.
        breakpoints : numpy.ndarray
            Sorted arc lengths (m) of piece joints, including 0 and ``length``.
        kappa_max : float
            Largest ``|kappa|`` along the course, 1/m (scales the jump tolerance).
        tab_s : numpy.ndarray
            Dense, non-decreasing arc lengths (m) from 0 to ``length`` for projection.
        tab_u : numpy.ndarray, optional
            Native parameter at ``tab_s`` (defaults to ``tab_s``).
        tab_x, tab_y : numpy.ndarray, optional
            Positions at ``tab_s``, m (computed with :meth:`_eval` when omitted).
        u_period : float, optional
            Native parameter range of one lap of a closed course (defaults to ``length``).
        turning : float
            Heading change over one lap of a closed course, rad (a multiple of 2 pi).
        """
        self._length = float(length)
        self._closed = bool(closed)
        bp = np.array(breakpoints, dtype=float)
        bp[0] = 0.0
        bp[-1] = self._length
        bp.flags.writeable = False
        self._breakpoints = bp
        self._turning = float(turning)

        x0, y0, th0, _, _ = self._eval(np.zeros(1), 1)
        self._start = (float(x0[0]) + 0.0, float(y0[0]) + 0.0, float(th0[0]) + 0.0)

        # Curvature jumps at interior joints (and at s = 0 for a closed course).
        tol = _JUMP_ABS + _JUMP_REL * float(kappa_max)
        jumps: list[CurvatureJump] = []
        if self._closed:
            kb = float(self._eval(np.array([self._length]), -1)[3][0])
            ka = float(self._eval(np.zeros(1), 1)[3][0])
            if abs(kb - ka) > tol:
                jumps.append(CurvatureJump(0.0, kb, ka))
        inner = bp[1:-1]
        if inner.size:
            kb_all = self._eval(inner, -1)[3]
            ka_all = self._eval(inner, 1)[3]
            for sj, kb, ka in zip(inner.tolist(), kb_all.tolist(), ka_all.tolist(), strict=True):
                if abs(kb - ka) > tol:
                    jumps.append(CurvatureJump(sj, kb, ka))
        self._jumps = tuple(jumps)

        # Projection tables (doubled over two laps for a closed course).
        ts = np.asarray(tab_s, dtype=float)
        tu = ts if tab_u is None else np.asarray(tab_u, dtype=float)
        if tab_x is None or tab_y is None:
            tab_x, tab_y = self._eval(ts, 1)[:2]
        tx = np.asarray(tab_x, dtype=float)
        ty = np.asarray(tab_y, dtype=float)
        self._tab_n = ts.size
        self._tab_x1 = tx
        self._tab_y1 = ty
        if self._closed:
            per = self._length if u_period is None else float(u_period)
            ts = np.concatenate([ts, ts[1:] + self._length])
            tu = np.concatenate([tu, tu[1:] + per])
            tx = np.concatenate([tx, tx[1:]])
            ty = np.concatenate([ty, ty[1:]])
        self._tab_s = ts.tolist()
        self._tab_u = tu.tolist()
        self._tab_x = tx
        self._tab_y = ty
        self._u_tol = 1e-12 * max(1.0, self._length)

    # ---------------------------------------------------------------- public properties

    @property
    def length(self) -> float:
        """Course length, m."""
        return self._length

    @property
    def closed(self) -> bool:
        """Whether the course is a loop (s is then taken modulo :attr:`length`)."""
        return self._closed

    @property
    def breakpoints(self) -> np.ndarray:
        """Sorted arc lengths (m) where the geometry changes piece, including 0 and length.

        Segment joints and spline knots; a planner puts grid points there. Read-only array.
        """
        return self._breakpoints

    @property
    def curvature_jumps(self) -> tuple[CurvatureJump, ...]:
        """Joints where the curvature is discontinuous.

        Interior joints where ``|kappa_before - kappa_after| > 1e-9 + 1e-9 * max|kappa|``
        (1/m) and, for a closed course, the joint at ``s = 0`` (reported at ``s = 0.0``).
        """
        return self._jumps

    @property
    def start_pose(self) -> tuple[float, float, float]:
        """``x`` (m), ``y`` (m) and ``theta`` (rad) at ``s = 0``."""
        return self._start

    def probe(self) -> CoursePoints:
        """The course at :data:`PROBE_POINTS` uniformly spaced arc lengths (as
        :meth:`sample`), computed once per course: the automatic grid and
        :meth:`rate_profile` read it on every plan."""
        cached = self.__dict__.get("_probe")
        if cached is None:
            cached = self.sample(PROBE_POINTS)
            for name in ("s", "x", "y", "theta", "kappa", "dkappa"):
                getattr(cached, name).flags.writeable = False
            self.__dict__["_probe"] = cached
        return cached

    def rate_profile(self) -> tuple[np.ndarray, np.ndarray]:
        """How fast the geometry changes along the course, resolved wherever it changes.

        The rate ``r = max(|kappa|, sqrt|dkappa/ds|)`` (1/m) is the inverse of the local
        length over which the curvature changes. It is sampled at :data:`PROBE_POINTS`
        uniformly spaced arc lengths, and every probe interval whose length times the
        larger rate at its ends exceeds :data:`PROBE_SPAN` is split into
        :data:`PROBE_SPLIT` parts, up to :data:`PROBE_DEPTH` times: a feature as narrow as
        a near-cusp of a waypoint spline (a curvature of 100 1/m over a few mm) is then
        seen, where any fixed sampling would step over it. Computed once per course.

        The rate returned also takes the higher derivatives of the curvature,
        ``|d^n kappa / ds^n|^(1 / (n + 1))`` for n = 2 to 4, from divided differences of
        ``dkappa/ds`` on the probe (each within one piece between the course's joints):
        what a cubic through grid points misses grows with the fourth, and on a sine of
        wavenumber k the curvature's derivatives grow faster than ``|kappa|`` and
        ``sqrt|dkappa/ds|`` say (about 3 times the rate on a sine of amplitude 0.16 m
        and k = 2.7 rad/m).

        Returns
        -------
        s : ndarray
            Probe arc lengths from 0 to :attr:`length`, increasing, m.
        rate : ndarray
            ``r`` at ``s``, 1/m.

        Raises
        ------
        CourseError
            If the geometry changes faster than the finest probe resolves (a cusp: the
            curvature grows without bound), naming the place.
        """
        cached = self.__dict__.get("_rate_profile")
        if cached is not None:
            return cached
        pts = self.probe()
        s = np.asarray(pts.s)
        dk = np.asarray(pts.dkappa)
        rate = np.maximum(np.abs(pts.kappa), np.sqrt(np.abs(dk)))
        for depth in range(PROBE_DEPTH + 1):
            h = np.diff(s)
            wide = np.flatnonzero(h * np.maximum(rate[:-1], rate[1:]) > PROBE_SPAN)
            if not wide.size:
                break
            if depth == PROBE_DEPTH or h[wide].min() < 1e-12 * self._length:
                i = int(wide[np.argmax(rate[wide])])
                raise CourseError(
                    f"the curvature changes faster than slipplan resolves near s = "
                    f"{s[i]:.6g} m (|kappa| or sqrt|dkappa/ds| reaches {rate[i]:.4g} 1/m "
                    f"over {h[i]:.3g} m: a cusp); smooth the course there",
                    key="course",
                )
            new = (s[wide, None] + (h[wide] / PROBE_SPLIT)[:, None]
                   * np.arange(1, PROBE_SPLIT)).ravel()
            p_new = self.evaluate(new)
            r_new = np.maximum(np.abs(p_new.kappa), np.sqrt(np.abs(p_new.dkappa)))
            order = np.argsort(np.concatenate([s, new]), kind="stable")
            s = np.concatenate([s, new])[order]
            rate = np.concatenate([rate, r_new])[order]
            dk = np.concatenate([dk, p_new.dkappa])[order]
        rate = np.maximum(rate, self._higher_rates(s, dk))
        s.flags.writeable = False
        rate.flags.writeable = False
        self.__dict__["_rate_profile"] = (s, rate)
        return s, rate

    def _higher_rates(self, s: np.ndarray, dk: np.ndarray) -> np.ndarray:
        """``max_n |d^n kappa / ds^n|^(1 / (n + 1))``, n = 2, 3, 4, at the probe points
        ``s`` (1/m), from divided differences of ``dk = dkappa/ds`` there (``n - 1``-th
        ones times ``(n - 1)!``) whose points lie in one piece between joints, each
        spread over its points."""
        piece = np.searchsorted(self._breakpoints[1:-1], s, side="right")
        out = np.zeros(s.size)
        dd = dk
        for m in range(1, 4):  # m-th divided difference: kappa^(m+1) / m! ... times m!
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                dd = (dd[1:] - dd[:-1]) / (s[m:] - s[:-m])
            same = piece[m:] == piece[:-m]
            with np.errstate(over="ignore", invalid="ignore"):
                v = np.abs(dd * math.factorial(m)) ** (1.0 / (m + 2))
            v = np.where(same & np.isfinite(v), v, 0.0)
            for k in range(m + 1):  # every point of the difference's support
                np.maximum(out[k:k + v.size], v, out=out[k:k + v.size])
        return out

    # ---------------------------------------------------------------- evaluation

    def evaluate(self, s: float | np.ndarray | Sequence[float], side: int = 1) -> CoursePoints:
        """Evaluate the course at arc lengths ``s``.

        Parameters
        ----------
        s : float or array_like
            Arc length(s), m. Open course: must lie in ``[0, length]`` (a slack of
            ``1e-9 * length`` is clipped). Closed course: any finite value; the position
            is periodic and ``theta`` keeps increasing over laps
            (``theta(s + length) = theta(s) + 2 pi * winding``).
        side : {1, -1}
            At breakpoints, +1 gives right limits (the value just after ``s``), -1 left
            limits (just before). Only ``kappa`` and ``dkappa`` differ at jumps.

        Returns
        -------
        CoursePoints
            Arrays of the shape of ``s``.

        Raises
        ------
        ValueError
            If ``s`` is not finite, lies outside an open course, or ``side`` is not +-1.
        """
        if side not in (1, -1):
            raise ValueError(f"side must be 1 or -1, got {side!r}")
        s_in = np.asarray(s, dtype=float)
        shape = s_in.shape
        flat = s_in.reshape(-1)
        L = self._length
        if flat.size and not np.isfinite(flat).all():
            raise ValueError("s must be finite")
        if self._closed:
            laps, sm = np.divmod(flat, L)
            np.clip(sm, 0.0, L, out=sm)
            if side < 0:
                seam = sm == 0.0
                if seam.any():
                    sm[seam] = L
                    laps[seam] -= 1.0
            x, y, th, k, dk = self._eval(sm, side)
            if self._turning != 0.0:
                th = th + laps * self._turning
            s_out = flat.copy()
        else:
            if flat.size:
                slack = _S_SLACK * L
                lo = float(flat.min())
                hi = float(flat.max())
                if lo < -slack or hi > L + slack:
                    raise ValueError(
                        f"s must lie in [0, {L:.12g}] m on this open course, "
                        f"got values in [{lo:.12g}, {hi:.12g}]"
                    )
            s_out = np.minimum(np.maximum(flat, 0.0), L)
            x, y, th, k, dk = self._eval(s_out, side)
        return CoursePoints(
            s=s_out.reshape(shape),
            x=x.reshape(shape),
            y=y.reshape(shape),
            theta=th.reshape(shape),
            kappa=k.reshape(shape),
            dkappa=dk.reshape(shape),
        )

    def sample(self, n: int) -> CoursePoints:
        """Evaluate at ``n`` uniformly spaced arc lengths from 0 to :attr:`length` inclusive.

        Parameters
        ----------
        n : int
            Number of samples, >= 2.

        Returns
        -------
        CoursePoints
            1-d arrays of length ``n``.
        """
        n = int(n)
        if n < 2:
            raise ValueError(f"n must be >= 2, got {n}")
        return self.evaluate(np.linspace(0.0, self._length, n))

    # ---------------------------------------------------------------- projection

    def project(
        self,
        x: float,
        y: float,
        s_hint: float | None = None,
        window: float | None = None,
    ) -> tuple[float, float]:
        """Closest course point to ``(x, y)`` and the signed lateral error.

        Parameters
        ----------
        x, y : float
            The point, m.
        s_hint : float, optional
            Arc length (m) near which to search (for example the previous projection).
            Without it the whole course is searched.
        window : float, optional
            Half-width (m) of the search interval ``[s_hint - window, s_hint + window]``
            (wrapped on a closed course, clipped on an open one). Default
            ``min(length, 0.5)``. Ignored without ``s_hint``.

        Returns
        -------
        s : float
            Arc length of the closest course point, m (in ``[0, length)`` on a closed
            course, ``[0, length]`` on an open one).
        d : float
            Signed lateral error, m, positive when the point lies left of the course
            direction. On an open course a point beyond an end projects to ``s = 0`` or
            ``s = length`` and ``d`` is its signed distance along the end normal.
        """
        qx = float(x)
        qy = float(y)
        L = self._length
        if s_hint is None:
            dx = self._tab_x1 - qx
            dy = self._tab_y1 - qy
            k = int(np.argmin(dx * dx + dy * dy))
            i_lo = 0
            i_hi = len(self._tab_s) - 1
            if self._closed and k == 0:
                k = self._tab_n - 1
            lo, hi = 0.0, self._tab_s[-1]
        else:
            w = min(L, 0.5) if window is None else float(window)
            if not w > 0.0:
                raise ValueError(f"window must be > 0 m, got {window!r}")
            sh = float(s_hint)
            if not math.isfinite(sh):
                raise ValueError(f"s_hint must be finite, got {s_hint!r}")
            if self._closed:
                w = min(w, 0.5 * L)
                sh = sh % L
                lo = sh - w
                hi = sh + w
                if lo < 0.0:
                    lo += L
                    hi += L
            else:
                sh = min(max(sh, 0.0), L)
                lo = max(0.0, sh - w)
                hi = min(L, sh + w)
            ts = self._tab_s
            last = len(ts) - 1
            i_lo = max(bisect.bisect_right(ts, lo) - 1, 0)
            i_hi = min(bisect.bisect_left(ts, hi), last)
            dx = self._tab_x[i_lo : i_hi + 1] - qx
            dy = self._tab_y[i_lo : i_hi + 1] - qy
            k = i_lo + int(np.argmin(dx * dx + dy * dy))
        u, px, py, tx, ty = self._refine(qx, qy, k, i_lo, i_hi)
        s = self._s_of_native(u)
        if s < lo or s > hi:
            # The local minimum lies just outside the requested window: clamp to it.
            s = min(max(s, lo), hi)
            pts = self._eval(np.array([s % L if self._closed else s]), 1)
            px = float(pts[0][0])
            py = float(pts[1][0])
            th = float(pts[2][0])
            tx = math.cos(th)
            ty = math.sin(th)
        d = tx * (qy - py) - ty * (qx - px)
        if self._closed:
            s = s % L
            if s >= L:
                s = 0.0
        else:
            s = min(max(s, 0.0), L)
        return s, d

    def _refine(
        self, qx: float, qy: float, k: int, i_lo: int, i_hi: int
    ) -> tuple[float, float, float, float, float]:
        """Safeguarded Newton search for the closest point near table entry ``k``.

        Minimises ``|P(u) - q|^2 / 2`` over the native parameter ``u`` within the table
        entries ``[i_lo, i_hi]``, bracketed by the neighbours of ``k``.

        Returns
        -------
        tuple of float
            ``u``, the point ``px, py`` (m) and the unit tangent ``tx, ty`` there.
        """
        tu = self._tab_u
        nat = self._native
        tol = self._u_tol
        u = tu[k]
        px = py = dx = dy = 0.0
        for _attempt in range(8):
            a_i = k - 1 if k > i_lo else i_lo
            b_i = k + 1 if k < i_hi else i_hi
            a = tu[a_i]
            b = tu[b_i]
            u = tu[k]
            for _ in range(60):
                px, py, dx, dy, ddx, ddy = nat(u)
                ex = px - qx
                ey = py - qy
                g = ex * dx + ey * dy
                if g > 0.0:
                    b = u
                elif g < 0.0:
                    a = u
                else:
                    break
                h = dx * dx + dy * dy + ex * ddx + ey * ddy
                if h > 0.0:
                    step = -g / h
                    if -tol <= step <= tol:
                        u = min(max(u + step, a), b)
                        break
                    un = u + step
                    if not a < un < b:
                        un = 0.5 * (a + b)
                else:
                    un = 0.5 * (a + b)
                u = un
                if b - a <= tol:
                    break
            # A minimum found at a bracket end that is not a range end may lie beyond it.
            if u - tu[a_i] <= tol and a_i > i_lo and a_i != k:
                k = a_i
                continue
            if tu[b_i] - u <= tol and b_i < i_hi and b_i != k:
                k = b_i
                continue
            break
        px, py, dx, dy, _, _ = nat(u)
        sp = math.hypot(dx, dy)
        return u, px, py, dx / sp, dy / sp

    def __repr__(self) -> str:
        return f"<{type(self).__name__}: {self.describe()}>"


# --------------------------------------------------------------------------------------------
# Line and arc
# --------------------------------------------------------------------------------------------


def _check_length(length: float, key: str, what: str) -> None:
    """CourseError naming ``key`` unless ``LENGTH_MIN <= length <= COURSE_LENGTH_MAX`` (m);
    called before anything of that length is built."""
    if not (lim.LENGTH_MIN <= length <= lim.COURSE_LENGTH_MAX):
        raise CourseError(
            f"{what} is {length:.6g} m: a course must be {lim.LENGTH_MIN:g} m to "
            f"{lim.COURSE_LENGTH_MAX:g} m long",
            key=key,
        )


def _uniform_table(length: float, kappa_max: float, extra: np.ndarray | None = None) -> np.ndarray:
    """Uniform arc lengths (m) from 0 to ``length`` for the projection table.

    The step is the table step, and small enough that the heading turns at most
    ``2 * _CELL_TURN`` per step where ``|kappa| = kappa_max`` (1/m); ``extra`` arc lengths
    (segment joints) are merged in.
    """
    step = _table_step(length)
    if kappa_max > 0.0:
        step = min(step, 2.0 * _CELL_TURN / kappa_max)
    n = int(min(max(math.ceil(length / step), 64), _MAX_CELLS))
    s = np.linspace(0.0, length, n + 1)
    if extra is not None and extra.size:
        s = np.union1d(s, np.clip(extra, 0.0, length))
    return s


class Line(Course):
    """A straight line from the origin heading +x.

    Parameters
    ----------
    length : float
        Length, m, > 0.

    Raises
    ------
    CourseError
        If ``length`` is not a finite number > 0 (key ``course.length``).
    """

    kind: ClassVar[str] = "line"
    PARAMS: ClassVar[dict[str, Spec]] = {
        "length": Spec("float", unit="m", **_LENGTH, required=True,
                       doc="length of the line"),
    }

    def __init__(self, length: float):
        L = _param(Line, "length", length)
        self.graph = _zero_graph
        self._finish(
            length=L,
            closed=False,
            breakpoints=np.array([0.0, L]),
            kappa_max=0.0,
            tab_s=_uniform_table(L, 0.0),
        )

    def _eval(self, s, side):
        z = np.zeros_like(s)
        return s.copy(), z, z.copy(), z.copy(), z.copy()

    def _native(self, u):
        return u, 0.0, 1.0, 0.0, 0.0, 0.0

    def describe(self) -> str:
        return f"line course, {self._length:.2f} m"


def _zero_graph(x: np.ndarray) -> np.ndarray:
    """The graph of the x axis: ``y = 0`` (m) for every ``x`` (m)."""
    return np.zeros_like(np.asarray(x, dtype=float))


class Arc(Course):
    """A circular arc from the origin heading +x.

    Parameters
    ----------
    radius : float
        Signed radius, m, nonzero: positive turns left (centre at ``(0, radius)``),
        negative turns right.
    angle : float
        Turning angle magnitude, rad, > 0 (may exceed 2 pi). The length is
        ``|radius| * angle`` and the curvature ``1 / radius``.

    Raises
    ------
    CourseError
        On a bad value (keys ``course.radius``, ``course.angle``).
    """

    kind: ClassVar[str] = "arc"
    PARAMS: ClassVar[dict[str, Spec]] = {
        "radius": Spec("float", unit="m", **_RADIUS,
                       required=True, doc="signed radius, positive = left turn"),
        "angle": Spec("float", unit="rad", gt=0, le=lim.ANGLE_MAX, required=True,
                      doc="turning angle"),
    }

    def __init__(self, radius: float, angle: float):
        R = _param(Arc, "radius", radius)
        phi = _param(Arc, "angle", angle)
        self.radius = R
        self.angle = phi
        self._k = 1.0 / R
        L = abs(R) * phi
        _check_length(L, "course.angle", f"|radius| angle = {abs(R):g} m x {phi:g} rad")
        self._finish(
            length=L,
            closed=False,
            breakpoints=np.array([0.0, L]),
            kappa_max=abs(self._k),
            tab_s=_uniform_table(L, abs(self._k)),
        )

    def _eval(self, s, side):
        R = self.radius
        th = s * self._k
        x = R * np.sin(th)
        y = 2.0 * R * np.sin(0.5 * th) ** 2
        return x, y, th, np.full_like(s, self._k), np.zeros_like(s)

    def _native(self, u):
        R = self.radius
        k = self._k
        th = u * k
        c = math.cos(th)
        sn = math.sin(th)
        h = math.sin(0.5 * th)
        return R * sn, 2.0 * R * h * h, c, sn, -k * sn, k * c

    def describe(self) -> str:
        turn = "left" if self.radius > 0 else "right"
        return (
            f"arc course, {self._length:.2f} m, radius {abs(self.radius):.3g} m ({turn} turn), "
            f"angle {self.angle:.3g} rad ({math.degrees(self.angle):.1f} deg)"
        )


# --------------------------------------------------------------------------------------------
# Arc-length tables for curves given in another parameter
# --------------------------------------------------------------------------------------------


class _ArcLengthMap:
    """Arc length ``s(u)`` of a curve with speed ``ds/du = v(u) > 0``, and its inverse.

    ``s`` is tabulated at knots ``u_j`` by 5-point Gauss-Legendre quadrature on every cell;
    between knots ``s(u)`` is a Gauss-Legendre integral from the cell start. The inverse
    ``u(s)`` is a cubic Hermite guess (from ``du/ds = 1/v`` at the knots, error ~1e-8 of a
    cell) refined by one vectorised Newton step, which brings it to rounding level.

    Parameters
    ----------
    knots : numpy.ndarray
        Increasing parameter knots ``u_j``.
    speed : callable
        ``speed(w, j)`` -> ``v`` vectorised, at ``u = u_j + w`` on cell ``j``: ``j`` is a 1-d
        integer array and ``w`` has shape ``j.shape`` or ``(k,) + j.shape`` (the cell
        selects the polynomial piece to use).
    """

    def __init__(self, knots: np.ndarray, speed: Callable[[np.ndarray, np.ndarray], np.ndarray]):
        u = np.asarray(knots, dtype=float)
        m = u.size - 1
        cells = np.arange(m)
        h = np.diff(u)
        cell_len = h * (_GL_B @ speed(_GL_A[:, None] * h, cells))
        s = np.concatenate([[0.0], np.cumsum(cell_len)])
        v = np.concatenate([speed(np.zeros(m), cells), speed(h[-1:], cells[-1:])])
        self.u = u
        self.s = s
        self.v = v
        self.m = m
        self.speed = speed
        # Per-cell data of the Hermite guess.
        self._s0 = s[:-1]
        self._inv_hs = 1.0 / np.diff(s)
        self._u0 = u[:-1]
        self._du = h
        self._m0 = np.diff(s) / v[:-1]
        self._m1 = np.diff(s) / v[1:]
        # the same per cell as one table's columns, gathered by one take (u_of_s)
        self._cells = np.stack([self._s0, self._inv_hs, self._du, self._m0, self._m1,
                                self._u0])

    @property
    def length(self) -> float:
        """Total arc length, m."""
        return float(self.s[-1])

    def cell_of_u(self, u: np.ndarray) -> np.ndarray:
        """Cell index of each parameter value."""
        j = np.searchsorted(self.u, u, side="right") - 1
        return np.clip(j, 0, self.m - 1)

    def s_of_u(self, u: np.ndarray, j: np.ndarray | None = None) -> np.ndarray:
        """Vectorised ``s(u)``, m; ``j`` are the cells of ``u`` when known."""
        if j is None:
            j = self.cell_of_u(u)
        w = u - self.u[j]
        return self.s[j] + w * (_GL_B @ self.speed(_GL_A[:, None] * w, j))

    def u_of_s(self, s: np.ndarray, side: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised inverse: parameter ``u`` and cell index ``j`` at arc lengths ``s`` (m).

        ``side`` = +1 takes the cell starting at a knot, -1 the cell ending there.
        """
        j = np.searchsorted(self.s, s, side="right" if side > 0 else "left") - 1
        np.minimum(np.maximum(j, 0, out=j), self.m - 1, out=j)  # np.clip costs twice this
        s0, inv_hs, du, m0, m1, u0 = self._cells.take(j, axis=1)
        t = (s - s0) * inv_hs
        t2 = t * t
        t3 = t2 * t
        w = du * (3.0 * t2 - 2.0 * t3) + m0 * (t3 - 2.0 * t2 + t) + m1 * (t3 - t2)
        # One Newton step on s(u_j + w) = s; 3-point Gauss-Legendre suffices on part of a cell.
        # The speed at the three nodes and at w itself in one call.
        at = np.empty((4,) + w.shape)
        np.multiply(_GL3_A[:, None], w, out=at[:3])
        at[3] = w
        speed = self.speed(at, j)
        integral = w * (_GL3_B @ speed[:3])
        w = w - (s0 + integral - s) / speed[3]
        np.minimum(np.maximum(w, 0.0, out=w), du, out=w)
        return u0 + w, j, w


# --------------------------------------------------------------------------------------------
# Sine
# --------------------------------------------------------------------------------------------


def _within(values: np.ndarray, upper: float, name: str) -> np.ndarray:
    """``values`` flattened and clipped to ``[0, upper]`` (m), allowing a relative slack of
    ``1e-9 * upper``; ValueError for values outside or not finite."""
    flat = values.reshape(-1)
    slack = _S_SLACK * upper
    if flat.size and not (
        np.isfinite(flat).all() and flat.min() >= -slack and flat.max() <= upper + slack
    ):
        raise ValueError(f"{name} must lie in [0, {upper:.12g}] m")
    return np.clip(flat, 0.0, upper)


class Sine(Course):
    """The graph ``y = amplitude * (1 - cos(wavenumber * x))`` for ``0 <= x <= x_end``.

    Starts at the origin heading +x. Curvature and its derivative are exact (from the
    derivatives of f); arc length is computed by Gauss-Legendre quadrature on a fine table
    (relative error far below 1e-10) and inverted by Newton steps.

    Parameters
    ----------
    amplitude : float
        Amplitude ``A``, m, finite (0 gives a straight line, negative turns right first).
    wavenumber : float
        Wavenumber ``k``, rad/m, > 0.
    x_end : float
        Last x, m, > 0.

    Raises
    ------
    CourseError
        On a bad value (keys ``course.amplitude``, ``course.wavenumber``, ``course.x_end``).
    """

    kind: ClassVar[str] = "sine"
    PARAMS: ClassVar[dict[str, Spec]] = {
        "amplitude": Spec("float", unit="m", ge=-lim.COURSE_LENGTH_MAX,
                          le=lim.COURSE_LENGTH_MAX, required=True,
                          doc="A of y = A (1 - cos(k x))"),
        "wavenumber": Spec("float", unit="rad/m", ge=1.0 / lim.COURSE_LENGTH_MAX,
                           le=lim.CURVATURE_MAX, required=True,
                           doc="k of y = A (1 - cos(k x))"),
        "x_end": Spec("float", unit="m", **_LENGTH, required=True,
                      doc="last x of the course"),
    }

    def __init__(self, amplitude: float, wavenumber: float, x_end: float):
        A = _param(Sine, "amplitude", amplitude)
        k = _param(Sine, "wavenumber", wavenumber)
        xe = _param(Sine, "x_end", x_end)
        self.amplitude = A
        self.wavenumber = k
        self.x_end = xe
        self._a1 = A * k
        self._a2 = A * k * k
        self._a3 = A * k**3
        slope = abs(self._a1)
        vmax = math.sqrt(1.0 + slope * slope)
        if abs(self._a2) > lim.CURVATURE_MAX:
            raise CourseError(
                f"makes a curvature |amplitude| wavenumber^2 = {abs(self._a2):.3g} 1/m at "
                f"x = 0, more than {lim.CURVATURE_MAX:g} 1/m, got {A!r} m",
                key="course.amplitude",
            )
        # the length lies between x_end and x_end sqrt(1 + (A k)^2)
        _check_length(xe * vmax, "course.x_end", "the length of the sine (at most)")
        hx = _table_step(xe) / vmax
        if self._a2 != 0.0:
            hx = min(hx, _CELL_TURN / abs(self._a2))
        m = int(min(max(math.ceil(xe / hx), 64), _MAX_CELLS))
        knots = np.linspace(0.0, xe, m + 1)
        self._hx = xe / m
        self._knots = knots
        self._amap = _ArcLengthMap(knots, self._speed)
        self._knots_list = knots.tolist()
        self._s_list = self._amap.s.tolist()
        self.graph = self.f
        L = self._amap.length
        self._finish(
            length=L,
            closed=False,
            breakpoints=np.array([0.0, L]),
            kappa_max=abs(self._a2),
            tab_s=self._amap.s,
            tab_u=knots,
            tab_x=knots,
            tab_y=self.f(knots),
        )

    def _speed(self, w: np.ndarray, cell: np.ndarray) -> np.ndarray:
        """``ds/dx = sqrt(1 + f'^2)`` at ``x = knot[cell] + w`` (m)."""
        fp = self._a1 * np.sin(self.wavenumber * (self._knots.take(cell) + w))
        return np.sqrt(1.0 + fp * fp)

    def f(self, x: np.ndarray) -> np.ndarray:
        """The course as a graph: ``y = A (1 - cos(k x))``, m, for ``x`` in m (vectorised)."""
        x = np.asarray(x, dtype=float)
        return 2.0 * self.amplitude * np.sin(0.5 * self.wavenumber * x) ** 2

    def s_of_x(self, x: float | np.ndarray) -> np.ndarray:
        """Arc length (m) from the start to the course point above ``x`` (m).

        ``x`` (float or array) lies in ``[0, x_end]`` (a slack of ``1e-9 x_end`` is
        clipped); the result has its shape.
        """
        xa = np.asarray(x, dtype=float)
        flat = _within(xa, self.x_end, "x")
        j = np.minimum((flat / self._hx).astype(np.intp), self._amap.m - 1)
        return self._amap.s_of_u(flat, j).reshape(xa.shape)

    def x_of_s(self, s: float | np.ndarray) -> np.ndarray:
        """The x (m) of the course point at arc length ``s`` (m).

        ``s`` (float or array) lies in ``[0, length]`` (a slack of ``1e-9 length`` is
        clipped); the result has its shape.
        """
        sa = np.asarray(s, dtype=float)
        return self._amap.u_of_s(_within(sa, self._length, "s"))[0].reshape(sa.shape)

    def _eval(self, s, side):
        x = self._amap.u_of_s(s, side)[0]
        kx = self.wavenumber * x
        sn = np.sin(kx)
        cs = np.cos(kx)
        f1 = self._a1 * sn
        f2 = self._a2 * cs
        f3 = -self._a3 * sn
        q = 1.0 + f1 * f1
        v = np.sqrt(q)
        v3 = q * v
        kappa = f2 / v3
        dkappa = (f3 / v3 - 3.0 * f1 * f2 * f2 / (v3 * q)) / v
        y = 2.0 * self.amplitude * np.sin(0.5 * kx) ** 2
        return x, y, np.arctan(f1), kappa, dkappa

    def _native(self, u):
        kx = self.wavenumber * u
        sn = math.sin(kx)
        h = math.sin(0.5 * kx)
        return (
            u,
            2.0 * self.amplitude * h * h,
            1.0,
            self._a1 * sn,
            0.0,
            self._a2 * math.cos(kx),
        )

    def _s_of_native(self, u):
        m = self._amap.m
        j = int(u / self._hx)
        j = 0 if j < 0 else (m - 1 if j >= m else j)
        u0 = self._knots_list[j]
        w = u - u0
        a1 = self._a1
        k = self.wavenumber
        acc = 0.0
        for a, b in _GL_PAIRS:
            fp = a1 * math.sin(k * (u0 + a * w))
            acc += b * math.sqrt(1.0 + fp * fp)
        return self._s_list[j] + w * acc

    def describe(self) -> str:
        return (
            f"sine course, {self._length:.2f} m, amplitude {self.amplitude:.3g} m, "
            f"wavenumber {self.wavenumber:.3g} rad/m, x_end {self.x_end:.3g} m"
        )


# --------------------------------------------------------------------------------------------
# Waypoints
# --------------------------------------------------------------------------------------------


class Waypoints(Course):
    """A curvature-continuous cubic spline through given points, by arc length.

    The spline is chord-length parametrised, with natural end conditions on an open course
    (so ``kappa = 0`` at both ends) and periodic ones on a closed course; it passes through
    every point and is re-parametrised by its true arc length. The course starts at the
    first point heading along the spline tangent. Two points give a straight line.

    Parameters
    ----------
    points : array_like, shape (n, 2)
        The points, m; ``n >= 2`` (``n >= 3`` when closed). Consecutive points must differ;
        a closed course joins the last point to the first by itself (do not repeat it).
    closed : bool
        Whether the course is a loop.

    Raises
    ------
    CourseError
        On bad points (keys ``course.points`` and ``course.points[i]``).

    Attributes
    ----------
    points : numpy.ndarray
        The points, shape (n, 2), m (read-only).
    """

    kind: ClassVar[str] = "waypoints"
    PARAMS: ClassVar[dict[str, Spec]] = {
        "points": Spec("points", unit="m", min_items=2, max_items=lim.MAX_ITEMS,
                       ge=-lim.WORLD_COORD_MAX, le=lim.WORLD_COORD_MAX, required=True,
                       doc="the [x, y] points the spline passes through"),
        "closed": Spec("bool", default=False, doc="whether the course is a loop"),
    }

    def __init__(self, points: Any, closed: bool = False):
        closed = _param(Waypoints, "closed", closed)
        pts = _check_points(points, closed)
        pts.flags.writeable = False
        self.points = pts
        P = np.vstack([pts, pts[:1]]) if closed else pts
        chords = np.hypot(*np.diff(P, axis=0).T)
        tk = np.concatenate([[0.0], np.cumsum(chords)])
        _check_length(float(tk[-1]), "course.points", "the polygon through the points")
        # scipy is imported here, not at module level, to keep `import slipplan` light.
        from scipy.interpolate import CubicSpline

        try:
            spline = CubicSpline(tk, P, axis=0, bc_type="periodic" if closed else "natural")
        except ValueError as err:
            raise CourseError(f"no spline passes through these points ({err})",
                              key="course.points") from None
        c = np.asarray(spline.c)  # (4, pieces, 2): P = c0 tau^3 + c1 tau^2 + c2 tau + c3
        npc = c.shape[1]
        self._period = float(tk[-1])

        # Estimate length and turning of every piece to choose its sub-cells.
        frac = np.linspace(0.0, 1.0, 17)
        dt = np.diff(tk)
        tau = dt[:, None] * frac[None, :]
        a, b, cc = (c[i][:, None, :] for i in range(3))
        d1 = (3.0 * a * tau[..., None] + 2.0 * b) * tau[..., None] + cc
        d2 = 6.0 * a * tau[..., None] + 2.0 * b
        v = np.hypot(d1[..., 0], d1[..., 1])
        if not v.min() > 1e-3 * v.max():
            raise CourseError(
                "the spline through these points stops (zero speed); move the points apart",
                key="course.points",
            )
        rate = np.abs(d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]) / (v * v)
        seg_len = np.trapezoid(v, tau, axis=1)
        seg_turn = np.trapezoid(rate, tau, axis=1)
        step = _table_step(float(seg_len.sum()))
        counts = np.maximum(np.ceil(np.maximum(seg_len / step, seg_turn / _CELL_TURN)), 2)
        total = counts.sum()
        if total > _MAX_CELLS:
            counts = np.maximum(np.ceil(counts * (_MAX_CELLS / total)), 2)
        counts = counts.astype(np.intp)
        cell_piece = np.repeat(np.arange(npc), counts)
        first = np.concatenate([[0], np.cumsum(counts)[:-1]])
        local = (np.arange(cell_piece.size) - first[cell_piece]) / counts[cell_piece]
        knots = np.concatenate([tk[cell_piece] + dt[cell_piece] * local, tk[-1:]])
        knots[first] = tk[:-1]

        # Taylor coefficients of every sub-cell: P(knot_j + w) = p0 + p1 w + p2 w^2 + p3 w^3.
        t0 = (knots[:-1] - tk[cell_piece])[:, None]
        a, b, cc, dd = (c[i][cell_piece] for i in range(4))
        p0 = ((a * t0 + b) * t0 + cc) * t0 + dd
        p1 = (3.0 * a * t0 + 2.0 * b) * t0 + cc
        p2 = 3.0 * a * t0 + b
        p3 = a
        p0[first] = P[:-1]  # the spline passes through the points exactly
        self._p = np.stack([p0, p1, p2, p3])  # (4, cells, 2)
        self._px = [np.ascontiguousarray(z[:, 0]) for z in (p0, p1, p2, p3)]
        self._py = [np.ascontiguousarray(z[:, 1]) for z in (p0, p1, p2, p3)]
        # |P'(w)|^2 = e0 + e1 w + e2 w^2 + e3 w^3 + e4 w^4.
        q1 = 2.0 * p2
        q2 = 3.0 * p3
        self._e = tuple(
            np.sum(z, axis=1)
            for z in (q2 * q2, 2.0 * q1 * q2, q1 * q1 + 2.0 * p1 * q2, 2.0 * p1 * q1, p1 * p1)
        )  # e4, e3, e2, e1, e0
        self._amap = _ArcLengthMap(knots, self._speed)
        amap = self._amap
        L = amap.length

        # Scalar tables for project().
        self._knots_list = knots.tolist()
        self._s_list = amap.s.tolist()
        self._p_lists = [[self._p[i, :, d].tolist() for i in range(4)] for d in (0, 1)]
        self._e_lists = [e.tolist() for e in self._e]

        # Position, unwrapped heading and curvature at the knots.
        hl = float(amap.u[-1] - amap.u[-2])
        end = self._p[:, -1, :]
        end_d1 = (3.0 * end[3] * hl + 2.0 * end[2]) * hl + end[1]
        end_d2 = 6.0 * end[3] * hl + 2.0 * end[2]
        kx = np.concatenate([p0[:, 0], [P[-1, 0]]])
        ky = np.concatenate([p0[:, 1], [P[-1, 1]]])
        k1 = np.vstack([p1, end_d1])
        k2 = np.vstack([2.0 * p2, end_d2])
        self._theta_knots = np.unwrap(np.arctan2(k1[:, 1], k1[:, 0]))
        sp = np.hypot(k1[:, 0], k1[:, 1])
        kappa_k = (k1[:, 0] * k2[:, 1] - k1[:, 1] * k2[:, 0]) / sp**3
        turning = 0.0
        if closed:
            turning = _TWO_PI * round(float(self._theta_knots[-1] - self._theta_knots[0]) / _TWO_PI)
        self._finish(
            length=L,
            closed=closed,
            breakpoints=amap.s[np.concatenate([first, [knots.size - 1]])],
            kappa_max=float(np.abs(kappa_k).max()),
            tab_s=amap.s,
            tab_u=knots,
            tab_x=kx,
            tab_y=ky,
            u_period=self._period,
            turning=turning,
        )

    def _speed(self, w: np.ndarray, cell: np.ndarray) -> np.ndarray:
        """Spline speed ``|dP/dt|`` (dimensionless) at ``knot[cell] + w``."""
        e4, e3, e2, e1, e0 = (e.take(cell) for e in self._e)
        return np.sqrt((((e4 * w + e3) * w + e2) * w + e1) * w + e0)

    def _eval(self, s, side):
        _, j, w = self._amap.u_of_s(s, side)
        x0, x1, x2, x3 = (z.take(j) for z in self._px)
        y0, y1, y2, y3 = (z.take(j) for z in self._py)
        x = ((x3 * w + x2) * w + x1) * w + x0
        y = ((y3 * w + y2) * w + y1) * w + y0
        d1x = (3.0 * x3 * w + 2.0 * x2) * w + x1
        d1y = (3.0 * y3 * w + 2.0 * y2) * w + y1
        d2x = 6.0 * x3 * w + 2.0 * x2
        d2y = 6.0 * y3 * w + 2.0 * y2
        q = d1x * d1x + d1y * d1y
        v = np.sqrt(q)
        v3 = q * v
        cr = d1x * d2y - d1y * d2x
        cr3 = 6.0 * (d1x * y3 - d1y * x3)
        dot = d1x * d2x + d1y * d2y
        kappa = cr / v3
        dkappa = (cr3 / v3 - 3.0 * cr * dot / (v3 * q)) / v
        th0 = self._theta_knots.take(j)
        theta = th0 + _wrap_pi(np.arctan2(d1y, d1x) - th0)
        return x, y, theta, kappa, dkappa

    def _cell(self, u: float) -> tuple[int, float, float]:
        """Sub-cell, offset in it and lap offset (m) of spline parameter ``u``."""
        lap = 0.0
        if self._closed and (u >= self._period or u < 0.0):
            n = math.floor(u / self._period)
            u -= n * self._period
            lap = n * self._length
        knots = self._knots_list
        j = bisect.bisect_right(knots, u) - 1
        last = len(knots) - 2
        j = 0 if j < 0 else (last if j > last else j)
        return j, u - knots[j], lap

    def _native(self, u):
        j, w, _ = self._cell(u)
        (x0, x1, x2, x3), (y0, y1, y2, y3) = self._p_lists
        a0, a1, a2, a3 = x0[j], x1[j], x2[j], x3[j]
        b0, b1, b2, b3 = y0[j], y1[j], y2[j], y3[j]
        return (
            ((a3 * w + a2) * w + a1) * w + a0,
            ((b3 * w + b2) * w + b1) * w + b0,
            (3.0 * a3 * w + 2.0 * a2) * w + a1,
            (3.0 * b3 * w + 2.0 * b2) * w + b1,
            6.0 * a3 * w + 2.0 * a2,
            6.0 * b3 * w + 2.0 * b2,
        )

    def _s_of_native(self, u):
        j, w, lap = self._cell(u)
        e4, e3, e2, e1, e0 = (e[j] for e in self._e_lists)
        acc = 0.0
        for a, b in _GL_PAIRS:
            z = a * w
            acc += b * math.sqrt((((e4 * z + e3) * z + e2) * z + e1) * z + e0)
        return lap + self._s_list[j] + w * acc

    def describe(self) -> str:
        shape = ", closed" if self._closed else ""
        return f"waypoints course, {self._length:.2f} m, {len(self.points)} points{shape}"


def _check_points(points: Any, closed: bool) -> np.ndarray:
    """Validate waypoints and return them as a float array of shape (n, 2)."""
    pts = np.array(_param(Waypoints, "points", points), dtype=float)
    n = pts.shape[0]
    if closed and n < 3:
        raise CourseError(f"a closed course needs at least 3 points, got {n}",
                          key="course.points")
    gaps = np.hypot(*np.diff(pts, axis=0).T)
    rep = np.nonzero(gaps < _REPEAT_TOL)[0]
    if rep.size:
        i = int(rep[0]) + 1
        raise CourseError(
            f"repeats the previous point {pts[i - 1].tolist()}; consecutive points must differ",
            key=f"course.points[{i}]",
        )
    if closed and math.hypot(*(pts[-1] - pts[0])) < _REPEAT_TOL:
        raise CourseError(
            f"repeats the first point {pts[0].tolist()}; closed courses join the last point "
            "to the first automatically, do not repeat it",
            key=f"course.points[{n - 1}]",
        )
    return pts


# --------------------------------------------------------------------------------------------
# Segments
# --------------------------------------------------------------------------------------------


class _SegmentBase(Settings):
    """A piece of a :class:`Segments` chain; it checks its fields on construction.

    The fields are declared with their units and ranges (``setting(...)``); a bad value
    raises :class:`CourseError` naming the field.
    """

    ERROR = CourseError
    name: ClassVar[str] = ""


@dataclass(frozen=True)
class LineSegment(_SegmentBase):
    """A straight segment: ``length`` (m, > 0)."""

    name: ClassVar[str] = "line"
    length: float = setting(None, "float", unit="m", **_LENGTH, required=True,
                            doc="length")


@dataclass(frozen=True)
class ArcSegment(_SegmentBase):
    """A circular arc: signed ``radius`` (m, nonzero, positive = left turn) and turning
    ``angle`` (rad, > 0); its length is ``|radius| angle``."""

    name: ClassVar[str] = "arc"
    radius: float = setting(None, "float", unit="m", **_RADIUS,
                            required=True, doc="signed radius, positive = left turn")
    angle: float = setting(None, "float", unit="rad", gt=0, le=lim.ANGLE_MAX, required=True,
                           doc="turning angle")


@dataclass(frozen=True)
class ClothoidSegment(_SegmentBase):
    """A clothoid, curvature linear in arc length: ``length`` (m, > 0), ``curvature_end``
    (1/m) and ``curvature_start`` (1/m; ``None``: where the previous segment ends, 0 for
    the first)."""

    name: ClassVar[str] = "clothoid"
    length: float = setting(None, "float", unit="m", **_LENGTH, required=True,
                            doc="length")
    curvature_end: float = setting(None, "float", unit="1/m", **_CURVATURE, required=True,
                                   doc="curvature at the end")
    curvature_start: float | None = setting(
        None, "float", unit="1/m", **_CURVATURE,
        doc="curvature at the start (default: where the previous segment ends)",
    )


_Segment = LineSegment | ArcSegment | ClothoidSegment
#: Segment type name (the ``type`` key of a problem file's segment table) -> class.
SEGMENT_TYPES: dict[str, type[Settings]] = {
    cls.name: cls for cls in (LineSegment, ArcSegment, ClothoidSegment)
}


def _cell_moves(
    th0: np.ndarray, k0: np.ndarray, c: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Displacement (m) after arc length ``u`` (m) from heading ``th0`` (rad).

    Curvature ``k0 + c * v`` (1/m) along the way: closed form when ``c == 0`` (line or arc),
    5-point Gauss-Legendre otherwise (cells are short enough for ~1e-15 relative accuracy).
    """
    dx = np.empty_like(u)
    dy = np.empty_like(u)
    curved = c != 0.0
    flat = ~curved
    if flat.any():
        uf = u[flat]
        half = 0.5 * k0[flat] * uf
        chord = uf * np.sinc(half / math.pi)
        ang = th0[flat] + half
        dx[flat] = chord * np.cos(ang)
        dy[flat] = chord * np.sin(ang)
    if curved.any():
        uc = u[curved]
        v = uc[:, None] * _GL_A
        ph = th0[curved][:, None] + v * (k0[curved][:, None] + 0.5 * c[curved][:, None] * v)
        dx[curved] = uc * (np.cos(ph) @ _GL_B)
        dy[curved] = uc * (np.sin(ph) @ _GL_B)
    return dx, dy


class Segments(Course):
    """A chain of line, arc and clothoid segments from the origin heading +x.

    Parameters
    ----------
    segments : sequence of LineSegment, ArcSegment, ClothoidSegment
        The chain, in order; not empty.
    closed : bool
        Whether the course is a loop. The chain must then end at its start pose (position
        within 1e-6 m, heading within 1e-6 rad modulo 2 pi); the joint at ``s = 0`` is a
        curvature jump when the end and start curvatures differ.

    Raises
    ------
    CourseError
        On a bad segment (keys like ``course.segments[2].radius``), an empty chain
        (``course.segments``) or a closed chain that does not close (``course.closed``).
    """

    kind: ClassVar[str] = "segments"
    PARAMS: ClassVar[dict[str, Spec]] = {
        "segments": Spec("tables", required=True, max_items=lim.MAX_ITEMS,
                         doc="the chain: tables with type = line, arc or clothoid"),
        "closed": Spec("bool", default=False, doc="whether the course is a loop"),
    }

    def __init__(self, segments: Sequence[_Segment], closed: bool = False):
        if isinstance(segments, (str, bytes)) or not isinstance(segments, Sequence):
            raise CourseError(
                "must be a list of LineSegment, ArcSegment or ClothoidSegment",
                key="course.segments",
            )
        if len(segments) == 0:
            raise CourseError("must list at least one segment", key="course.segments")
        closed = _param(Segments, "closed", closed)
        self.segments: tuple[_Segment, ...] = tuple(segments)

        # Pieces: length, start curvature, sharpness (d kappa / d s).
        lengths: list[float] = []
        k_starts: list[float] = []
        sharp: list[float] = []
        k_prev = 0.0
        for i, seg in enumerate(self.segments):
            key = f"course.segments[{i}]"
            # Segments check their own values on construction (their declarations).
            if isinstance(seg, LineSegment):
                ln = seg.length
                k0, cc = 0.0, 0.0
            elif isinstance(seg, ArcSegment):
                ln = abs(seg.radius) * seg.angle
                k0, cc = 1.0 / seg.radius, 0.0
            elif isinstance(seg, ClothoidSegment):
                ln = seg.length
                k0 = k_prev if seg.curvature_start is None else seg.curvature_start
                cc = (seg.curvature_end - k0) / ln
            else:
                raise CourseError(
                    f"must be a LineSegment, ArcSegment or ClothoidSegment, got {seg!r}",
                    key=key,
                )
            lengths.append(ln)
            k_starts.append(k0)
            sharp.append(cc)
            k_prev = k0 + cc * ln
        _check_length(math.fsum(lengths), "course.segments", "the sum of the segments' lengths")

        # Cells: one per line/arc, several per clothoid (bounded phase change per cell).
        seg_len = np.array(lengths)
        seg_k0 = np.array(k_starts)
        seg_c = np.array(sharp)
        seg_k1 = seg_k0 + seg_c * seg_len
        n_sub = np.ones(seg_len.size, dtype=np.intp)
        clo = seg_c != 0.0
        n_sub[clo] = np.maximum(
            np.ceil(
                seg_len[clo]
                * np.maximum(np.abs(seg_k0[clo]), np.abs(seg_k1[clo]))
                / _CLOTHOID_PHASE
            ),
            1,
        ).astype(np.intp)
        if int(n_sub.sum()) > lim.COURSE_CELLS_MAX:
            worst = int(np.argmax(n_sub))
            raise CourseError(
                f"the clothoids turn too much: {int(n_sub.sum())} quadrature cells of "
                f"{_CLOTHOID_PHASE:g} rad (at most {lim.COURSE_CELLS_MAX}); this segment "
                f"makes {int(n_sub[worst])}: shorten it or lower its curvature",
                key=f"course.segments[{worst}]",
            )
        seg_start = np.concatenate([[0.0], np.cumsum(seg_len)])
        L = float(seg_start[-1])
        cell_seg = np.repeat(np.arange(seg_len.size), n_sub)
        first = np.concatenate([[0], np.cumsum(n_sub)[:-1]])
        local = (np.arange(cell_seg.size) - first[cell_seg]) / n_sub[cell_seg]
        off = seg_len[cell_seg] * local  # offset of the cell start inside its segment
        c_s = seg_start[cell_seg] + off
        c_s[first] = seg_start[:-1]
        c_c = seg_c[cell_seg]
        c_k = seg_k0[cell_seg] + c_c * off
        c_len = np.diff(np.concatenate([c_s, [L]]))
        # Headings at cell starts: exact integral of the curvature, accumulated.
        dth = c_len * (c_k + 0.5 * c_c * c_len)
        c_th = np.concatenate([[0.0], np.cumsum(dth)])
        # Positions at cell starts: accumulate cell displacements.
        mx, my = _cell_moves(c_th[:-1], c_k, c_c, c_len)
        c_x = np.concatenate([[0.0], np.cumsum(mx)])
        c_y = np.concatenate([[0.0], np.cumsum(my)])
        end = (float(c_x[-1]), float(c_y[-1]), float(c_th[-1]))

        turning = 0.0
        if closed:
            gap = math.hypot(end[0], end[1])
            hgap = float(_wrap_pi(np.array(end[2]))[()])
            if gap > _CLOSE_POS_TOL or abs(hgap) > _CLOSE_HEADING_TOL:
                raise CourseError(
                    f"the chain does not return to its start pose: it ends at "
                    f"x = {end[0]:.9g} m, y = {end[1]:.9g} m, theta = {end[2]:.9g} rad, "
                    f"a gap of {gap:.3g} m and {hgap:.3g} rad (allowed "
                    f"{_CLOSE_POS_TOL:g} m, {_CLOSE_HEADING_TOL:g} rad); "
                    "fix the segments or set closed to false",
                    key="course.closed",
                )
            turning = _TWO_PI * round(end[2] / _TWO_PI)

        self._c_s = c_s
        self._c_x = c_x[:-1]
        self._c_y = c_y[:-1]
        self._c_th = c_th[:-1]
        self._c_k = c_k
        self._c_c = c_c
        self._cell_lists = list(
            zip(
                c_s.tolist(),
                self._c_x.tolist(),
                self._c_y.tolist(),
                self._c_th.tolist(),
                c_k.tolist(),
                c_c.tolist(),
                strict=True,
            )
        )
        self._c_s_list = c_s.tolist()
        self._end_pose = end
        kappa_max = float(max(np.abs(seg_k0).max(), np.abs(seg_k1).max()))
        self._counts = {
            name: sum(isinstance(sg, t) for sg in self.segments)
            for name, t in (
                ("line", LineSegment),
                ("arc", ArcSegment),
                ("clothoid", ClothoidSegment),
            )
        }
        self._finish(
            length=L,
            closed=closed,
            breakpoints=seg_start,
            kappa_max=kappa_max,
            tab_s=_uniform_table(L, kappa_max, seg_start),
            turning=turning,
        )

    def _eval(self, s, side):
        j = np.searchsorted(self._c_s, s, side="right" if side > 0 else "left") - 1
        np.clip(j, 0, self._c_s.size - 1, out=j)
        u = s - self._c_s[j]
        th0 = self._c_th[j]
        k0 = self._c_k[j]
        c = self._c_c[j]
        mx, my = _cell_moves(th0, k0, c, u)
        theta = th0 + u * (k0 + 0.5 * c * u)
        return self._c_x[j] + mx, self._c_y[j] + my, theta, k0 + c * u, c.copy()

    def _native(self, u):
        L = self._length
        if self._closed and (u >= L or u < 0.0):
            u = u % L
        j = bisect.bisect_right(self._c_s_list, u) - 1
        last = len(self._c_s_list) - 1
        j = 0 if j < 0 else (last if j > last else j)
        s0, x0, y0, th0, k0, c = self._cell_lists[j]
        v = u - s0
        kap = k0 + c * v
        th = th0 + v * (k0 + 0.5 * c * v)
        if c == 0.0:
            half = 0.5 * k0 * v
            sc = math.sin(half) / half if abs(half) > 1e-8 else 1.0 - half * half / 6.0
            ang = th0 + half
            px = x0 + v * sc * math.cos(ang)
            py = y0 + v * sc * math.sin(ang)
        else:
            ax = 0.0
            ay = 0.0
            for a, b in _GL_PAIRS:
                w = a * v
                ph = th0 + w * (k0 + 0.5 * c * w)
                ax += b * math.cos(ph)
                ay += b * math.sin(ph)
            px = x0 + v * ax
            py = y0 + v * ay
        ct = math.cos(th)
        st = math.sin(th)
        return px, py, ct, st, -kap * st, kap * ct

    @property
    def end_pose(self) -> tuple[float, float, float]:
        """``x`` (m), ``y`` (m), ``theta`` (rad) at the end of the chain."""
        return self._end_pose

    def describe(self) -> str:
        parts = ", ".join(f"{n} {name}" for name, n in self._counts.items() if n)
        shape = ", closed" if self._closed else ""
        n = len(self.segments)
        return (
            f"segments course, {self._length:.2f} m, {n} segment{'s' if n != 1 else ''} "
            f"({parts}){shape}"
        )


# --------------------------------------------------------------------------------------------
# Factory
# --------------------------------------------------------------------------------------------

#: Course type name (the ``type`` key of a problem file's ``[course]``) -> class.
COURSE_TYPES: dict[str, type[Course]] = {
    cls.kind: cls for cls in (Line, Arc, Sine, Waypoints, Segments)
}


def make_course(kind: str, **params: Any) -> Course:
    """Build a course from its kind name and constructor parameters.

    Parameters
    ----------
    kind : str
        ``"line"``, ``"arc"``, ``"sine"``, ``"waypoints"`` or ``"segments"``.
    **params
        The constructor parameters of the course class (for ``"segments"``,
        ``segments`` is a list of :class:`LineSegment`, :class:`ArcSegment` and
        :class:`ClothoidSegment`).

    Returns
    -------
    Course

    Raises
    ------
    CourseError
        On an unknown kind (key ``course.type``), an unknown or missing parameter
        (key ``course.<name>``) or a bad value.
    """
    try:
        cls = COURSE_TYPES[kind]
    except (KeyError, TypeError):
        known = ", ".join(COURSE_TYPES)
        raise CourseError(
            f"unknown course type {kind!r}; expected one of {known}", key="course.type"
        ) from None
    names = list(cls.PARAMS)
    for name in params:
        if name not in cls.PARAMS:
            raise CourseError(
                f"is not a parameter of a {kind} course (expected {', '.join(names)})",
                key=f"course.{name}",
            )
    for name, spec in cls.PARAMS.items():
        if spec.required and name not in params:
            raise CourseError(f"is required for a {kind} course", key=f"course.{name}")
    return cls(**params)
