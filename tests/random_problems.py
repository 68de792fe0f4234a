"""Seeded random valid problems, shared by the test files that plan many of them.

:func:`random_problem` draws every course kind (lines, arcs, sines, open and closed
waypoint splines, segment courses with clothoids, with a curvature jump, and closed),
one to four objects (point or region placements, disc or rectangle footprints, tipping
heights), wheel-acceleration and speed limits, friction margins and end speeds.
"""

from __future__ import annotations

import math

import numpy as np

from slipplan.course import (
    Arc,
    ArcSegment,
    ClothoidSegment,
    Line,
    LineSegment,
    Segments,
    Sine,
    Waypoints,
)
from slipplan.problem import PlanSettings, Problem
from slipplan.robot import CarriedObject, Robot

COURSE_KINDS = (
    "line",
    "arc",
    "sine",
    "waypoints",
    "waypoints_closed",
    "segments",
    "segments_jump",
    "segments_closed",
)


def _random_course(rng, kind: str):
    if kind == "line":
        return Line(rng.uniform(0.5, 4.0))
    if kind == "arc":
        return Arc(rng.choice([-1, 1]) * rng.uniform(0.4, 2.0), rng.uniform(0.5, 4.0))
    if kind == "sine":
        return Sine(rng.uniform(0.05, 0.4), rng.uniform(1.5, 5.0), rng.uniform(1.0, 4.0))
    if kind == "waypoints":
        steps = rng.uniform([0.5, -0.7], [1.3, 0.7], size=(rng.integers(3, 6), 2))
        return Waypoints(np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)]))
    if kind == "waypoints_closed":
        n = rng.integers(5, 9)
        ang = np.sort(rng.uniform(0, 2 * np.pi, n)) + np.linspace(0, 0.3, n)
        rad = rng.uniform(1.0, 1.8) * (1 + 0.15 * rng.uniform(-1, 1, n))
        return Waypoints(np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1), closed=True)
    if kind in ("segments", "segments_jump"):
        segs = [LineSegment(rng.uniform(0.3, 1.5))]
        for _ in range(rng.integers(1, 3)):
            radius = rng.choice([-1, 1]) * rng.uniform(0.4, 1.5)
            if kind == "segments":
                lc = rng.uniform(0.1, 0.4)
                segs += [
                    ClothoidSegment(lc, 1 / radius),
                    ArcSegment(radius, rng.uniform(0.3, 1.5)),
                    ClothoidSegment(lc, 0.0),
                ]
            else:
                segs.append(ArcSegment(radius, rng.uniform(0.3, 1.5)))
            segs.append(LineSegment(rng.uniform(0.3, 1.5)))
        return Segments(segs)
    # a rounded rectangle: four equal corners, opposite sides equal, so it closes
    side_a, side_b = rng.uniform(0.5, 2.0, 2)
    radius = rng.uniform(0.3, 0.8)
    lc = rng.uniform(0.05, 0.6) * radius
    corner = [
        ClothoidSegment(lc, 1 / radius),
        ArcSegment(radius, math.pi / 2 - lc / radius),
        ClothoidSegment(lc, 0.0),
    ]
    segs = []
    for side in (side_a, side_b, side_a, side_b):
        segs += [LineSegment(side), *corner]
    return Segments(segs, closed=True)


def _random_object(rng, name: str) -> CarriedObject:
    kw: dict = {"name": name, "mu_static": float(rng.uniform(0.1, 0.8))}
    if rng.uniform() < 0.3:
        x0, y0 = rng.uniform(-0.15, 0.1, 2)
        w, h = rng.uniform(0.02, 0.08, 2)
        kw["region"] = ((x0, y0), (x0 + w, y0), (x0 + w, y0 + h), (x0, y0 + h))
    else:
        kw["position"] = tuple(float(v) for v in rng.uniform(-0.15, 0.15, 2))
    shape = rng.uniform()
    if shape < 0.3:
        kw["footprint_radius"] = float(rng.uniform(0.02, 0.06))
    elif shape < 0.6:
        kw["footprint"] = tuple(float(v) for v in rng.uniform(0.02, 0.08, 2))
    if shape < 0.6 and rng.uniform() < 0.6:
        kw["height"] = float(rng.uniform(0.03, 0.25))
    return CarriedObject(**kw)


def random_problem(seed: int) -> tuple[Problem, dict, str]:
    """A seeded random problem, the plan() options to solve it with, and its course kind."""
    rng = np.random.default_rng(seed)
    kind = COURSE_KINDS[seed % len(COURSE_KINDS)]
    course = _random_course(rng, kind)
    objects = [_random_object(rng, f"o{j}") for j in range(rng.integers(1, 5))]
    robot = Robot(
        tread=float(rng.uniform(0.25, 0.5)),
        max_wheel_speed=float(rng.uniform(0.5, 2.0)),
        max_wheel_accel=float(rng.uniform(0.5, 4.0)) if rng.uniform() < 0.5 else math.inf,
        max_speed=float(rng.uniform(0.3, 1.5)) if rng.uniform() < 0.5 else math.inf,
    )
    settings = {"friction_margin": float(rng.choice([1.0, rng.uniform(1.0, 1.5)]))}
    if not course.closed and rng.uniform() < 0.3:
        settings["v_start"] = float(rng.uniform(0.0, 0.3))
        settings["v_end"] = float(rng.uniform(0.0, 0.3))
    problem = Problem(
        course=course, robot=robot, objects=tuple(objects), plan=PlanSettings(**settings)
    )
    return problem, {"grid_points": int(rng.integers(60, 121))}, kind


# ---------------------------------------------------------------------------
# An independent evaluation of the model (physics.md), for re-checking plans
# ---------------------------------------------------------------------------
def _rectangle_rotation(bx: float, by: float) -> tuple[float, float]:
    """Mean distance from the centre (m) and polar radius of gyration squared (m^2) of a
    uniform rectangle of half-lengths ``bx``, ``by``, by a midpoint rule."""
    n = 400
    gx = (np.arange(n) + 0.5) / n * 2 * bx - bx
    gy = (np.arange(n) + 0.5) / n * 2 * by - by
    X, Y = np.meshgrid(gx, gy)
    return float(np.hypot(X, Y).mean()), (bx * bx + by * by) / 3.0


def independent_utilisation(problem: Problem, s, v2, u, side: int = 1) -> np.ndarray:
    """The largest utilisation of any constraint of ``problem`` at states ``(s, v^2, u)``.

    Written from physics.md, not from slipplan.slipmodel: an object at (px, py) of the
    robot frame feels ``a_x = u (1 - k py) - v^2 (k' py + k^2 px)`` and ``a_y = u k px +
    v^2 (k + k' px - k^2 py)``; friction ``|a| <= mu_s g / margin`` at every placement
    vertex, tipping ``|a| h <= g R`` (disc) or ``|a_x| h <= g b_x``, ``|a_y| h <= g b_y``,
    rotation ``|k' v^2 + k u| <= mu g rho / r_g^2`` (disc: ``4 mu g / (3 R)``), wheel
    accelerations ``|u (1 -/+ k T/2) -/+ (T/2) k' v^2|``, wheel speeds ``v (1 + |k| T/2)``
    and ``max_speed``. The course's curvature comes from the course itself (``side``:
    its right or left limits at a joint).
    """
    s = np.asarray(s, dtype=float)
    x = np.asarray(v2, dtype=float)
    u = np.asarray(u, dtype=float)
    pts = problem.course.evaluate(s, side=side)
    k, dk = np.asarray(pts.kappa), np.asarray(pts.dkappa)
    g = problem.g
    margin = problem.plan.friction_margin
    robot = problem.robot
    worst = np.zeros_like(s)
    for obj in problem.objects:
        places = np.asarray(obj.region if obj.region is not None else [obj.position], float)
        for px, py in places:
            ax = u * (1 - k * py) - x * (dk * py + k * k * px)
            ay = u * k * px + x * (k + dk * px - k * k * py)
            worst = np.maximum(worst, np.hypot(ax, ay) / (obj.mu_static * g / margin))
            if obj.height is not None:
                h = obj.height
                if obj.footprint_radius is not None:
                    worst = np.maximum(worst, np.hypot(ax, ay) * h / (g * obj.footprint_radius))
                else:
                    bx, by = obj.footprint
                    worst = np.maximum(worst, np.abs(ax) * h / (g * bx))
                    worst = np.maximum(worst, np.abs(ay) * h / (g * by))
        if obj.footprint_radius is not None or obj.footprint is not None:
            if obj.footprint_radius is not None:
                limit = 4 * obj.mu_static / margin * g / (3 * obj.footprint_radius)
            else:
                rho, rg2 = _rectangle_rotation(*obj.footprint)
                limit = obj.mu_static / margin * g * rho / rg2
            worst = np.maximum(worst, np.abs(dk * x + k * u) / limit)
    half = robot.tread / 2
    if math.isfinite(robot.max_wheel_accel):
        for sign in (1, -1):
            wheel = u * (1 + sign * k * half) + sign * half * dk * x
            worst = np.maximum(worst, np.abs(wheel) / robot.max_wheel_accel)
    v = np.sqrt(np.maximum(x, 0.0))
    worst = np.maximum(worst, v * (1 + np.abs(k) * half) / robot.max_wheel_speed)
    worst = np.maximum(worst, v / robot.max_speed)
    return worst


def plan_peak(problem: Problem, result, per_stage: int = 12) -> tuple[float, float]:
    """The largest independent utilisation of a plan at its grid points and at
    ``per_stage`` points inside each stage (constant u, ``v^2`` linear in s), and the
    arc length where it is, m."""
    s = result.s
    x = result.v**2
    u = np.diff(x) / (2 * np.diff(s))
    # ends with the stage's own one-sided curvature
    peak = np.maximum(
        independent_utilisation(problem, s[:-1], x[:-1], u, side=1),
        independent_utilisation(problem, s[1:], x[1:], u, side=-1),
    )
    where = s[:-1].copy()
    for f in (np.arange(per_stage) + 0.5) / per_stage:
        si = s[:-1] + f * np.diff(s)
        val = independent_utilisation(problem, si, x[:-1] + f * np.diff(x), u)
        where = np.where(val > peak, si, where)
        peak = np.maximum(peak, val)
    i = int(np.argmax(peak))
    return float(peak[i]), float(where[i])
