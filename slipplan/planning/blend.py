"""Corners without stops: each curvature jump of a course replaced by a clothoid.

Where the curvature jumps (a line joined directly to an arc) the yaw acceleration
``kappa' v^2`` is infinite at any speed above 0, so a plan on the drawn course must stop
there (``curvature_jump = "stop"``). With ``curvature_jump = "blend"`` (the default) the
planner drives a course in which each jump from ``k1`` to ``k2`` (1/m) is replaced by a
clothoid of length ``L`` centred on the joint: ``L / 2`` is taken from the end of the
piece before it and ``L / 2`` from the start of the piece after it, and the curvature
runs linearly from ``k1`` to ``k2`` in between. The clothoid turns exactly what it
replaces (``(k1 + k2) L / 2``), so every heading after it is the drawn course's; every
point after it is shifted sideways by ``(k2 - k1) L^2 / 24`` (the first moment of the
curvature moved), which is what :attr:`Blend.deviation` reports with the rest: the
largest distance of the driven course from the drawn one (m), measured by projecting
the blended course onto the drawn one.

**Transition length.** ``[plan] blend_length`` (m), or by default the length over which
the yaw acceleration ``|k2 - k1| v^2 / L``, at the speed ``v`` the sharper side allows,
uses half of the smallest yaw-acceleration budget of the robot and its load
(:func:`default_length`)::

    L = 2 |k2 - k1| v_c^2 / a_yaw
    v_c^2 = min(max_speed^2, (max_wheel_speed / (1 + |k| T / 2))^2,
                (max_yaw_rate / |k|)^2, mu_min g / (friction_margin |k|)),  |k| = max(|k1|, |k2|)
    a_yaw = min(max_yaw_accel, 2 max_wheel_accel / T,
                min over objects mu_static g / (friction_margin r))

with ``T`` the tread and ``r`` an object's largest distance from the axle midpoint plus
its footprint's (radius, or half-diagonal); at least :data:`MIN_LENGTH` (1 mm). Either
length is capped at
:data:`MAX_SHARE` of each adjoining piece's length (two transitions at the ends of one
piece leave part of it as drawn); the lengths used are reported. A jump between pieces
too short for that (under ``2 LENGTH_MIN / (1 - 2 MAX_SHARE)``, 2 mm) keeps its stop.

**Closed courses.** On a closed course the sideways shifts would not close the loop:
there ``"blend"`` stops at the jumps as ``"stop"`` does, and :attr:`Blend.note` says so.
Only ``segments`` courses have curvature jumps (a waypoint spline is curvature-continuous).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slipplan import limits as lim
from slipplan.course import ArcSegment, ClothoidSegment, Course, LineSegment, Segments
from slipplan.margins import plan_margins
from slipplan.problem import PlanSettings, Problem

__all__ = ["Blend", "MAX_SHARE", "blended", "default_length"]

#: Largest share of an adjoining piece's length that a transition takes on each side
#: (it takes L / 2 from each; at most this times that piece's length).
MAX_SHARE = 0.45
#: Shortest transition, m: a jump so small that the default asks for less (a curvature
#: step of 1e-5 1/m) still gets a transition a segment can have.
MIN_LENGTH = 1e-3
#: Spacing of the points at which the driven course is compared with the drawn one, m
#: (at least :data:`_MIN_SAMPLES` points, at most :data:`_MAX_SAMPLES`).
_SAMPLE_STEP = 0.002
_MIN_SAMPLES = 500
_MAX_SAMPLES = 50_000
#: Newton steps of the projection onto the drawn course (quadratic convergence from a
#: start within millimetres).
_NEWTON_STEPS = 4


@dataclass(frozen=True)
class Blend:
    """What ``curvature_jump = "blend"`` did to a course.

    Attributes
    ----------
    drawn : Course
        The course as the file draws it.
    course : Course
        The course the plan drives (``drawn`` itself when nothing was blended).
    transitions : tuple of (float, float)
        Each blended jump: its arc length on the drawn course and the clothoid's
        length, m.
    deviation : float
        Largest distance of ``course`` from ``drawn``, m (0 when nothing was blended).
    note : str or None
        Why jumps were left to stop at (a closed course), if any were.
    """

    drawn: Course
    course: Course
    transitions: tuple[tuple[float, float], ...]
    deviation: float
    note: str | None = None

    def record(self) -> dict:
        """A JSON-safe summary: ``transitions`` (``s_m``, ``length_m``),
        ``max_deviation_m`` and ``note``."""
        return {
            "transitions": [{"s_m": s, "length_m": ln} for s, ln in self.transitions],
            "max_deviation_m": self.deviation,
            "note": self.note,
        }


def _pieces(course: Segments) -> list[tuple[float, float, float]]:
    """``(length, k_start, k_end)`` of each segment, m and 1/m."""
    out = []
    k_prev = 0.0
    for seg in course.segments:
        if isinstance(seg, LineSegment):
            piece = (seg.length, 0.0, 0.0)
        elif isinstance(seg, ArcSegment):
            piece = (abs(seg.radius) * seg.angle, 1.0 / seg.radius, 1.0 / seg.radius)
        else:
            k0 = k_prev if seg.curvature_start is None else seg.curvature_start
            piece = (seg.length, k0, seg.curvature_end)
        out.append(piece)
        k_prev = piece[2]
    return out


def _segment(length: float, k0: float, k1: float):
    """The segment of a piece: a line, an arc or a clothoid."""
    if k0 == 0.0 and k1 == 0.0:
        return LineSegment(length=length)
    if k0 == k1:
        return ArcSegment(radius=1.0 / k0, angle=abs(k0) * length)
    return ClothoidSegment(length=length, curvature_end=k1, curvature_start=k0)


def default_length(problem: Problem, k1: float, k2: float, friction_margin: float) -> float:
    """The default transition length of a jump from ``k1`` to ``k2`` (1/m), m (see the
    module docstring); ``0`` where nothing bounds the yaw acceleration."""
    robot = problem.robot
    tread = robot.tread
    k = max(abs(k1), abs(k2))
    g = problem.g
    mu_min = min(o.mu_static for o in problem.objects)
    speeds2 = [robot.max_speed ** 2, (robot.max_wheel_speed / (1.0 + 0.5 * k * tread)) ** 2,
               (robot.max_yaw_rate / k) ** 2, mu_min * g / (friction_margin * k)]
    v2 = min(x for x in speeds2 if math.isfinite(x))
    budgets = [robot.max_yaw_accel, 2.0 * robot.max_wheel_accel / tread]
    for obj in problem.objects:
        pts = np.asarray(obj.points, dtype=float).reshape(-1, 2)
        reach = float(np.max(np.hypot(pts[:, 0], pts[:, 1])))
        if obj.footprint_radius is not None:
            reach += obj.footprint_radius
        elif obj.footprint is not None:
            reach += math.hypot(*obj.footprint)
        if reach > 0:
            budgets.append(obj.mu_static * g / (friction_margin * reach))
    a_yaw = min((b for b in budgets if math.isfinite(b)), default=math.inf)
    if not math.isfinite(a_yaw):
        return 0.0
    return 2.0 * abs(k2 - k1) * v2 / a_yaw


def blended(problem: Problem, settings: PlanSettings) -> Blend:
    """The course ``problem`` is planned on under ``settings`` (``curvature_jump``).

    Cached on the course for the transition lengths asked for (a plan is made again
    and again in sweeps and in the loop).
    """
    course = problem.course
    jumps = course.curvature_jumps
    if settings.curvature_jump != "blend" or not jumps or not isinstance(course, Segments):
        return Blend(drawn=course, course=course, transitions=(), deviation=0.0)
    if course.closed:
        return Blend(drawn=course, course=course, transitions=(), deviation=0.0,
                     note="a closed course: transitions would not close the loop, so the "
                          "plan stops at its curvature jumps")
    pieces = _pieces(course)
    ends = np.cumsum([p[0] for p in pieces])
    joints = []  # (index of the piece before the jump, wanted length)
    for j in jumps:
        i = int(np.argmin(np.abs(ends - j.s)))
        wanted = (settings.blend_length if settings.blend_length is not None else
                  default_length(problem, j.kappa_before, j.kappa_after,
                                 plan_margins(problem, settings)[0]))
        joints.append((i, j.s, wanted))
    lengths = []
    for i, _, wanted in joints:
        shortest = min(pieces[i][0], pieces[i + 1][0])
        # a piece too short to give a transition its share and keep a valid remainder
        # (a segment of at least LENGTH_MIN) keeps its jump, where the plan stops
        fits = (1.0 - 2.0 * MAX_SHARE) * shortest >= 2.0 * lim.LENGTH_MIN
        wanted = max(wanted, MIN_LENGTH)
        lengths.append(min(wanted, 2.0 * MAX_SHARE * shortest) if fits else 0.0)
    key = tuple(lengths)
    cache = course.__dict__.setdefault("_blends", {})
    if key in cache:
        return cache[key]
    new = [list(p) for p in pieces]
    inserts = {}
    for (i, _, _), ln in zip(joints, lengths, strict=True):
        if ln <= 0.0:
            continue
        half = 0.5 * ln
        before, after = new[i], new[i + 1]
        # the pieces' curvature at their cut ends (linear along a clothoid)
        k_cut_before = before[1] + (before[2] - before[1]) * (before[0] - half) / before[0]
        k_cut_after = after[1] + (after[2] - after[1]) * half / after[0]
        before[0] -= half
        before[2] = k_cut_before
        after[0] -= half
        after[1] = k_cut_after
        inserts[i] = (ln, k_cut_before, k_cut_after)
    segments = []
    for i, (ln, k0, k1) in enumerate(new):
        segments.append(_segment(ln, k0, k1))
        if i in inserts:
            segments.append(_segment(*inserts[i]))
    if not inserts:
        return Blend(drawn=course, course=course, transitions=(), deviation=0.0,
                     note="every jump lies between pieces too short to blend: the plan "
                          "stops there")
    driven = Segments(segments, closed=False)
    used = tuple((float(s), float(ln)) for (_, s, _), ln in zip(joints, lengths, strict=True)
                 if ln > 0.0)
    kept = len(joints) - len(used)
    result = Blend(drawn=course, course=driven, transitions=used,
                   deviation=_deviation(course, driven),
                   note=(f"{kept} jump(s) between pieces too short to blend: the plan stops "
                         "there") if kept else None)
    cache[key] = result
    return result


def _deviation(drawn: Course, driven: Course) -> float:
    """Largest distance of ``driven`` from ``drawn``, m: each of its sample points
    projected onto ``drawn`` by Newton steps from the same arc length (the transitions
    keep the length, and move a point along the course by far less than a piece)."""
    n = int(min(max(driven.length / _SAMPLE_STEP, _MIN_SAMPLES), _MAX_SAMPLES))
    pts = driven.sample(n)
    x, y = np.asarray(pts.x, dtype=float), np.asarray(pts.y, dtype=float)
    s = np.asarray(pts.s, dtype=float).copy()
    for _ in range(_NEWTON_STEPS):
        at = drawn.evaluate(s)
        theta = np.asarray(at.theta, dtype=float)
        dx, dy = x - np.asarray(at.x), y - np.asarray(at.y)
        along = dx * np.cos(theta) + dy * np.sin(theta)
        kappa = np.asarray(at.kappa, dtype=float)
        across = -dx * np.sin(theta) + dy * np.cos(theta)
        s = np.clip(s + along / np.maximum(1.0 - kappa * across, 0.5), 0.0, drawn.length)
    at = drawn.evaluate(s)
    return float(np.max(np.hypot(x - np.asarray(at.x), y - np.asarray(at.y))))
