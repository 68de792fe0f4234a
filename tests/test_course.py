"""Tests of slipplan.course: every check compares with an independent computation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import cumulative_simpson, simpson
from scipy.special import fresnel

from slipplan.course import (
    Arc,
    ArcSegment,
    ClothoidSegment,
    Course,
    CoursePoints,
    CurvatureJump,
    Line,
    LineSegment,
    Segments,
    Sine,
    Waypoints,
    make_course,
)
from slipplan.errors import CourseError

# --------------------------------------------------------------------------------------------
# Courses used throughout
# --------------------------------------------------------------------------------------------

K_CORNER = 1.0 / 0.3  # 1/m, curvature of the rounded-rectangle corners
L_CLOTHOID = 0.2  # m


def rounded_rectangle(a: float = 1.0, b: float = 0.6) -> list:
    """Four corners of [line, clothoid 0 -> k, arc, clothoid k -> 0], turning pi/2 each."""
    arc_angle = math.pi / 2 - K_CORNER * L_CLOTHOID
    segs = []
    for side in (a, b, a, b):
        segs += [
            LineSegment(side),
            ClothoidSegment(L_CLOTHOID, K_CORNER),
            ArcSegment(1.0 / K_CORNER, arc_angle),
            ClothoidSegment(L_CLOTHOID, 0.0),
        ]
    return segs


def open_points(seed: int, n: int = 7) -> np.ndarray:
    """Random waypoints marching in +x (no self-approach)."""
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.uniform(0.4, 1.0, n))
    y = rng.uniform(-0.4, 0.4, n)
    return np.column_stack([x, y])


def star_points(seed: int, n: int = 9) -> np.ndarray:
    """Random star-shaped loop, counter-clockwise."""
    rng = np.random.default_rng(seed)
    ang = np.linspace(0.0, 2 * np.pi, n, endpoint=False) + rng.uniform(-0.15, 0.15, n)
    r = rng.uniform(1.5, 2.0, n)
    return np.column_stack([r * np.cos(ang), r * np.sin(ang)])


COURSES = {
    "line": lambda: Line(2.5),
    "arc_left": lambda: Arc(0.8, 2.0),
    "arc_right": lambda: Arc(-1.2, 4.0),
    "sine": lambda: Sine(0.2, 2 * math.pi / 1.5, 3.0),
    "sine_flat": lambda: Sine(0.0, 3.0, 2.0),
    "waypoints_open": lambda: Waypoints(open_points(1)),
    "waypoints_closed": lambda: Waypoints(star_points(2), closed=True),
    "waypoints_two": lambda: Waypoints([[1.0, 1.0], [2.0, 3.0]]),
    "segments_open": lambda: Segments(
        [
            LineSegment(0.5),
            ClothoidSegment(0.6, 2.0),
            ArcSegment(0.5, 1.0),
            ClothoidSegment(0.4, -1.0),
            ArcSegment(-1.0, 0.5),
        ]
    ),
    "segments_closed": lambda: Segments(rounded_rectangle(), closed=True),
}


@pytest.fixture(scope="module", params=sorted(COURSES))
def course(request) -> Course:
    return COURSES[request.param]()


# --------------------------------------------------------------------------------------------
# Generic differential identities, for every course type
# --------------------------------------------------------------------------------------------


def pieces(course: Course):
    """Yield (a, b) of every piece between breakpoints."""
    bp = course.breakpoints
    yield from zip(bp[:-1].tolist(), bp[1:].tolist(), strict=True)


def test_theta_is_integral_of_kappa(course):
    for a, b in pieces(course):
        s = np.linspace(a, b, 4001)
        p = course.evaluate(s[:-1], side=1)
        last = course.evaluate(s[-1], side=-1)
        kappa = np.append(p.kappa, last.kappa)
        theta = np.append(p.theta, last.theta)
        integral = cumulative_simpson(kappa, x=s, initial=0.0)
        np.testing.assert_allclose(theta - theta[0], integral, rtol=0, atol=1e-9)


def test_dkappa_is_derivative_of_kappa(course):
    h = 1e-5
    for a, b in pieces(course):
        s = np.linspace(a + 2 * h, b - 2 * h, 301)
        p = course.evaluate(s)
        fd = (course.evaluate(s + h).kappa - course.evaluate(s - h).kappa) / (2 * h)
        np.testing.assert_allclose(p.dkappa, fd, rtol=0, atol=1e-5 * (1 + np.abs(fd).max()))


def test_position_derivative_is_unit_heading(course):
    h = 1e-5
    for a, b in pieces(course):
        s = np.linspace(a + 2 * h, b - 2 * h, 301)
        p = course.evaluate(s)
        hi = course.evaluate(s + h)
        lo = course.evaluate(s - h)
        tx = (hi.x - lo.x) / (2 * h)
        ty = (hi.y - lo.y) / (2 * h)
        np.testing.assert_allclose(tx, np.cos(p.theta), atol=1e-7)
        np.testing.assert_allclose(ty, np.sin(p.theta), atol=1e-7)


def test_continuous_across_breakpoints(course):
    bp = course.breakpoints
    left = course.evaluate(bp, side=-1)
    right = course.evaluate(bp, side=1)
    np.testing.assert_allclose(left.x, right.x, atol=1e-12)
    np.testing.assert_allclose(left.y, right.y, atol=1e-12)
    np.testing.assert_allclose(left.theta, right.theta, atol=1e-12)
    # Interior jumps reported are exactly where the two limits of kappa differ.
    jumps = {j.s for j in course.curvature_jumps if j.s > 0}
    for sj, kl, kr in zip(bp[1:-1], left.kappa[1:-1], right.kappa[1:-1], strict=True):
        assert (abs(kl - kr) > 1e-9) == (sj in jumps)


def test_chord_sum_converges_to_length(course):
    sums = []
    for n in (1000, 2000):
        p = course.sample(n + 1)
        sums.append(np.hypot(np.diff(p.x), np.diff(p.y)).sum())
    richardson = (4 * sums[1] - sums[0]) / 3  # chord sums err by O(1/n^2)
    # inscribed chords only grow under refinement (equal on a straight line, to rounding)
    assert sums[0] <= sums[1] * (1 + 1e-15) <= course.length * (1 + 1e-12)
    assert abs(richardson - course.length) < 1e-9 * course.length


def test_start_pose_and_shapes(course):
    p = course.evaluate(0.0)
    assert isinstance(p, CoursePoints)
    assert p.x.shape == () and p.kappa.shape == ()
    assert course.start_pose == pytest.approx((float(p.x), float(p.y), float(p.theta)))
    grid = np.linspace(0, course.length, 12).reshape(3, 4)
    q = course.evaluate(grid)
    assert q.theta.shape == (3, 4) and q.s.shape == (3, 4)
    smp = course.sample(5)
    assert smp.s[0] == 0.0 and smp.s[-1] == pytest.approx(course.length)
    assert course.breakpoints[0] == 0.0 and course.breakpoints[-1] == course.length
    assert np.all(np.diff(course.breakpoints) > 0)
    assert course.kind in course.describe() and f"{course.length:.2f} m" in course.describe()
    with pytest.raises(ValueError):
        course.sample(1)
    with pytest.raises(ValueError):
        course.evaluate(0.5, side=0)
    with pytest.raises(ValueError):
        course.evaluate(np.nan)


def test_open_course_range(course):
    if course.closed:
        return
    L = course.length
    with pytest.raises(ValueError):
        course.evaluate(-1e-6 * L)
    with pytest.raises(ValueError):
        course.evaluate([0.0, L * (1 + 1e-6)])
    p = course.evaluate([-1e-10 * L, L * (1 + 1e-10)])  # within slack: clipped
    np.testing.assert_array_equal(p.s, [0.0, L])


def test_open_ends_are_one_sided(course):
    """Only one side of an open course's end exists: both ``side`` values evaluate it.

    The discretisation relies on it (it evaluates left limits at interior joints only).
    """
    if course.closed:
        return
    ends = [0.0, course.length]
    right, left = course.evaluate(ends, side=1), course.evaluate(ends, side=-1)
    for name in ("x", "y", "theta", "kappa", "dkappa"):
        np.testing.assert_array_equal(getattr(left, name), getattr(right, name), err_msg=name)


# --------------------------------------------------------------------------------------------
# Projection
# --------------------------------------------------------------------------------------------


def offset_points(course: Course, s: np.ndarray, d: np.ndarray):
    p = course.evaluate(s)
    return p.x - d * np.sin(p.theta), p.y + d * np.cos(p.theta)


def s_error(course: Course, s1: float, s2: float) -> float:
    e = abs(s1 - s2)
    return min(e, course.length - e) if course.closed else e


def test_project_recovers_offset_points(course):
    rng = np.random.default_rng(7)
    n = 150
    L = course.length
    s = rng.uniform(0.02 * L, 0.98 * L, n)
    kappa = np.abs(course.evaluate(s).kappa)
    # |d| below half the local radius of curvature, at most 0.15 m.
    dmax = np.minimum(0.15, 0.5 / np.maximum(kappa, 1e-9))
    d = rng.uniform(-1, 1, n) * dmax
    qx, qy = offset_points(course, s, d)
    for i in range(n):
        for hint in (None, s[i] + rng.uniform(-0.1, 0.1)):
            s_p, d_p = course.project(qx[i], qy[i], s_hint=hint)
            assert s_error(course, s_p, s[i]) < 1e-9, (i, hint)
            assert d_p == pytest.approx(d[i], abs=1e-9)


def test_project_closed_across_seam():
    for c in (COURSES["waypoints_closed"](), COURSES["segments_closed"]()):
        L = c.length
        for s_true, hint in ((0.01, L - 0.02), (L - 0.01, 0.02), (0.0, L - 0.1), (0.03, -0.05)):
            qx, qy = offset_points(c, np.array([s_true]), np.array([0.05]))
            s_p, d_p = c.project(qx[0], qy[0], s_hint=hint)
            assert s_error(c, s_p, s_true) < 1e-9
            assert 0.0 <= s_p < L
            assert d_p == pytest.approx(0.05, abs=1e-9)
        # hints many laps away are wrapped
        qx, qy = offset_points(c, np.array([0.4]), np.array([-0.02]))
        s_p, _ = c.project(qx[0], qy[0], s_hint=0.4 + 3 * L)
        assert s_p == pytest.approx(0.4, abs=1e-9)


def test_project_beyond_open_ends():
    line = Line(2.0)
    assert line.project(-0.5, 0.3) == pytest.approx((0.0, 0.3))
    assert line.project(2.7, -0.2, s_hint=1.9) == pytest.approx((2.0, -0.2))
    arc = Arc(1.0, math.pi / 2)  # ends at (1, 1) heading +y; its left normal is -x
    s, d = arc.project(1.4, 1.6)
    assert s == pytest.approx(arc.length, abs=1e-12)
    assert d == pytest.approx(-0.4, abs=1e-12)
    s, d = arc.project(-0.3, -0.2, s_hint=0.1)
    assert s == pytest.approx(0.0, abs=1e-12)
    assert d == pytest.approx(-0.2, abs=1e-12)


def test_project_respects_window():
    line = Line(3.0)
    s, d = line.project(2.0, 0.1, s_hint=0.5, window=0.3)
    assert s == pytest.approx(0.8, abs=1e-12)
    assert d == pytest.approx(0.1, abs=1e-12)
    # A sine whose point near s = 2 is searched for around s = 0.2 with a small window.
    sine = COURSES["sine"]()
    qx, qy = offset_points(sine, np.array([2.0]), np.array([0.0]))
    s, _ = sine.project(qx[0], qy[0], s_hint=0.2, window=0.25)
    assert 0.0 <= s <= 0.45 + 1e-12
    with pytest.raises(ValueError):
        line.project(1.0, 0.0, s_hint=1.0, window=0.0)


# --------------------------------------------------------------------------------------------
# Sine
# --------------------------------------------------------------------------------------------

A_SINE = 0.2
K_SINE = 2 * math.pi / 1.5
X_END = 3.0


def sine_derivatives(x):
    f = A_SINE * (1 - np.cos(K_SINE * x))
    f1 = A_SINE * K_SINE * np.sin(K_SINE * x)
    f2 = A_SINE * K_SINE**2 * np.cos(K_SINE * x)
    f3 = -A_SINE * K_SINE**3 * np.sin(K_SINE * x)
    return f, f1, f2, f3


def test_sine_curvature_matches_analytic():
    c = Sine(A_SINE, K_SINE, X_END)
    s = np.linspace(0, c.length, 1001)
    p = c.evaluate(s)
    x = c.x_of_s(s)
    f, f1, f2, f3 = sine_derivatives(x)
    g = 1 + f1**2
    kappa = f2 / g**1.5
    dkappa_dx = f3 / g**1.5 - 3 * f1 * f2**2 / g**2.5
    dkappa_ds = dkappa_dx / np.sqrt(g)
    np.testing.assert_allclose(p.x, x, atol=1e-14)
    np.testing.assert_allclose(p.y, f, atol=1e-14)
    np.testing.assert_allclose(p.theta, np.arctan(f1), atol=1e-13)
    np.testing.assert_allclose(p.kappa, kappa, atol=1e-12)
    np.testing.assert_allclose(p.dkappa, dkappa_ds, atol=1e-11)
    # the curvature peaks at the crest: A k^2
    assert c.evaluate(0.0).kappa == pytest.approx(A_SINE * K_SINE**2, rel=1e-14)


def test_sine_arc_length_against_simpson():
    c = Sine(A_SINE, K_SINE, X_END)
    x = np.linspace(0, X_END, 200001)
    speed = np.sqrt(1 + sine_derivatives(x)[1] ** 2)
    total = simpson(speed, x=x)
    assert c.length == pytest.approx(total, rel=1e-12)
    cum = cumulative_simpson(speed, x=x, initial=0.0)
    idx = np.arange(0, x.size, 1234)
    np.testing.assert_allclose(c.s_of_x(x[idx]), cum[idx], rtol=0, atol=1e-10 * total)
    np.testing.assert_allclose(c.x_of_s(cum[idx]), x[idx], rtol=0, atol=1e-10)
    # s_of_x and x_of_s are inverse of each other
    s = np.linspace(0, c.length, 777)
    np.testing.assert_allclose(c.s_of_x(c.x_of_s(s)), s, atol=1e-12)
    with pytest.raises(ValueError):
        c.s_of_x(X_END + 0.1)
    with pytest.raises(ValueError):
        c.x_of_s(-0.1)


def test_sine_graph_and_describe():
    c = Sine(0.2, 4.18879, 3.0)
    assert c.describe().startswith("sine course, 3.47 m, amplitude 0.2 m, wavenumber 4.19 rad/m")
    x = np.linspace(0, 3, 11)
    np.testing.assert_allclose(c.graph(x), 0.2 * (1 - np.cos(4.18879 * x)), atol=1e-15)
    np.testing.assert_allclose(Line(2.0).graph(x), 0.0)
    assert Arc(1.0, 1.0).graph is None
    assert Waypoints([[0, 0], [1, 0]]).graph is None
    flat = Sine(0.0, 3.0, 2.0)
    assert flat.length == pytest.approx(2.0, rel=1e-15)
    assert np.all(flat.sample(9).kappa == 0.0)


def test_sine_negative_amplitude_turns_right_first():
    c = Sine(-0.1, 2.0, 2.0)
    assert c.evaluate(0.0).kappa == pytest.approx(-0.4)
    assert c.evaluate(0.5).y < 0


# --------------------------------------------------------------------------------------------
# Arc and line
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("radius, angle", [(0.8, 2.0), (-1.5, 1.0), (2.0, 7.0), (-0.3, 0.2)])
def test_arc_length_and_end_pose(radius, angle):
    c = Arc(radius, angle)
    assert c.length == pytest.approx(abs(radius) * angle, rel=1e-15)
    phi = math.copysign(angle, radius)  # signed heading change
    end = c.evaluate(c.length)
    assert float(end.x) == pytest.approx(radius * math.sin(phi), abs=1e-12)
    assert float(end.y) == pytest.approx(radius * (1 - math.cos(phi)), abs=1e-12)
    assert float(end.theta) == pytest.approx(phi, abs=1e-12)
    assert np.all(c.sample(7).kappa == 1.0 / radius)
    assert c.curvature_jumps == ()
    # every point is at distance |R| from the centre (0, R)
    p = c.sample(101)
    np.testing.assert_allclose(np.hypot(p.x, p.y - radius), abs(radius), rtol=1e-14)


def test_line():
    c = Line(2.5)
    p = c.sample(6)
    np.testing.assert_allclose(p.x, np.linspace(0, 2.5, 6))
    assert np.all(p.y == 0) and np.all(p.theta == 0) and np.all(p.kappa == 0)
    assert c.start_pose == (0.0, 0.0, 0.0)
    assert not c.closed and c.curvature_jumps == ()


# --------------------------------------------------------------------------------------------
# Waypoints
# --------------------------------------------------------------------------------------------

WAYPOINT_SETS = [(open_points(seed), False) for seed in (11, 12, 13)] + [
    (star_points(seed), True) for seed in (21, 22, 23)
]


@pytest.mark.parametrize("points, closed", WAYPOINT_SETS)
def test_waypoints_spline_properties(points, closed):
    c = Waypoints(points, closed=closed)
    n = len(points)
    bp = c.breakpoints
    assert bp.size == n + (1 if closed else 0)
    # passes through every point, at the breakpoints
    at = c.evaluate(bp)
    expected = np.vstack([points, points[:1]]) if closed else points
    np.testing.assert_allclose(np.column_stack([at.x, at.y]), expected, atol=1e-12)
    # breakpoints are the arc lengths of the points: consistent with the chord sums between
    for a, b in zip(bp[:-1], bp[1:], strict=True):
        p = c.evaluate(np.linspace(a, b, 2001))
        piece = np.hypot(np.diff(p.x), np.diff(p.y)).sum()
        assert piece == pytest.approx(b - a, rel=1e-6)
        assert piece <= b - a
    # curvature continuous at the knots (both the exact limits and a small step aside)
    eps = 1e-7
    inner = bp[1:-1] if not closed else bp
    left = c.evaluate(inner, side=-1).kappa
    right = c.evaluate(inner, side=1).kappa
    np.testing.assert_allclose(left, right, atol=1e-9)
    kmax = np.abs(c.sample(2001).kappa).max()
    off = c.evaluate(inner[(inner > eps) & (inner < c.length - eps)] + eps).kappa
    on = c.evaluate(inner[(inner > eps) & (inner < c.length - eps)] - eps).kappa
    assert np.abs(off - on).max() < 1e-5 * (1 + kmax)
    assert c.curvature_jumps == ()
    # heading equals atan2 of the finite-difference tangent
    h = 1e-6
    s = np.linspace(h, c.length - h, 997)
    hi = c.evaluate(s + h)
    lo = c.evaluate(s - h)
    fd = np.arctan2(hi.y - lo.y, hi.x - lo.x)
    dth = (c.evaluate(s).theta - fd + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(dth).max() < 1e-8
    if closed:
        # heading keeps growing over laps; positions repeat
        assert c.start_pose[2] + 2 * np.pi == pytest.approx(float(c.evaluate(c.length).theta))
        s = np.linspace(0, c.length, 50)
        p1 = c.evaluate(s)
        p2 = c.evaluate(s + 2 * c.length)
        np.testing.assert_allclose(p2.x, p1.x, atol=1e-12)
        np.testing.assert_allclose(p2.theta, p1.theta + 4 * np.pi, atol=1e-12)
        np.testing.assert_allclose(
            c.evaluate(-s).theta, c.evaluate(c.length - s).theta - 2 * np.pi, atol=1e-12
        )
    else:
        # natural end conditions: no curvature at the ends
        ends = c.evaluate([0.0, c.length])
        np.testing.assert_allclose(ends.kappa, 0.0, atol=1e-9)
        heading0 = math.atan2(*(points[1] - points[0])[::-1])
        assert abs(c.start_pose[2] - heading0) < 1.0  # starts heading roughly to point 1


def test_waypoints_two_points_are_a_line():
    c = Waypoints([[1.0, 1.0], [4.0, 5.0]])
    assert c.length == pytest.approx(5.0, rel=1e-14)
    p = c.sample(11)
    np.testing.assert_allclose(p.kappa, 0.0, atol=1e-14)
    np.testing.assert_allclose(p.x, np.linspace(1, 4, 11), atol=1e-14)
    np.testing.assert_allclose(p.y, np.linspace(1, 5, 11), atol=1e-14)
    assert c.start_pose[2] == pytest.approx(math.atan2(4, 3))


def test_waypoints_circle_approximates_circle():
    ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    c = Waypoints(np.column_stack([np.cos(ang), np.sin(ang)]), closed=True)
    assert c.length == pytest.approx(2 * np.pi, rel=1e-4)
    np.testing.assert_allclose(c.sample(200).kappa, 1.0, atol=1e-2)
    assert c.start_pose[:2] == pytest.approx((1.0, 0.0))
    assert c.start_pose[2] == pytest.approx(np.pi / 2, abs=1e-3)


# --------------------------------------------------------------------------------------------
# Segments
# --------------------------------------------------------------------------------------------


def test_clothoid_curvature_linear_and_position():
    c = Segments([ClothoidSegment(2.0, 1.5, curvature_start=-0.5)])
    s = np.linspace(0, 2.0, 101)
    p = c.evaluate(s)
    np.testing.assert_allclose(p.kappa, -0.5 + s, atol=1e-14)
    np.testing.assert_allclose(p.dkappa, 1.0, atol=1e-14)
    np.testing.assert_allclose(p.theta, -0.5 * s + 0.5 * s**2, atol=1e-13)
    # Fresnel closed form for a clothoid starting straight: theta = c s^2 / 2
    sharp = 3.0
    c2 = Segments([ClothoidSegment(2.5, sharp * 2.5)])
    s = np.linspace(0, 2.5, 57)
    p = c2.evaluate(s)
    scale = math.sqrt(math.pi / sharp)
    fs, fc = fresnel(s / scale)
    np.testing.assert_allclose(p.x, scale * fc, atol=1e-10)
    np.testing.assert_allclose(p.y, scale * fs, atol=1e-10)


def test_clothoid_start_defaults_to_previous_end():
    c = Segments([ArcSegment(-2.0, 0.5), ClothoidSegment(1.0, 1.0)])
    assert c.curvature_jumps == ()
    # arc length 2 * 0.5 = 1 m, then halfway along the clothoid from -0.5 to 1: 0.25
    assert float(c.evaluate(1.5).kappa) == pytest.approx(0.25, abs=1e-14)
    first = Segments([ClothoidSegment(1.0, 2.0)])
    assert float(first.evaluate(0.0).kappa) == 0.0


def test_line_then_arc_reports_one_jump():
    c = Segments([LineSegment(1.5), ArcSegment(0.5, 1.0)])
    assert c.curvature_jumps == (CurvatureJump(1.5, 0.0, 2.0),)
    np.testing.assert_allclose(c.breakpoints, [0.0, 1.5, 2.0])
    assert float(c.evaluate(1.5, side=-1).kappa) == 0.0
    assert float(c.evaluate(1.5, side=1).kappa) == 2.0
    end = c.evaluate(2.0)
    assert float(end.x) == pytest.approx(1.5 + 0.5 * math.sin(1.0), abs=1e-14)
    assert float(end.y) == pytest.approx(0.5 * (1 - math.cos(1.0)), abs=1e-14)


def test_rounded_rectangle_closes_without_jumps():
    c = Segments(rounded_rectangle(), closed=True)
    assert c.closed
    assert c.curvature_jumps == ()
    assert c.length == pytest.approx(
        2 * (1.0 + 0.6) + 4 * (2 * L_CLOTHOID) + 4 * 0.3 * (math.pi / 2 - K_CORNER * L_CLOTHOID)
    )
    end = c.evaluate(c.length, side=-1)
    assert float(end.x) == pytest.approx(0.0, abs=1e-12)
    assert float(end.y) == pytest.approx(0.0, abs=1e-12)
    assert float(end.theta) == pytest.approx(2 * math.pi, abs=1e-12)
    # periodic over laps, theta increases by 2 pi per lap
    s = np.linspace(0, c.length, 33)
    p0 = c.evaluate(s)
    p1 = c.evaluate(s + c.length)
    np.testing.assert_allclose(p1.x, p0.x, atol=1e-12)
    np.testing.assert_allclose(p1.theta, p0.theta + 2 * math.pi, atol=1e-12)
    # the width of the rectangle: the corner advances in x by 0.3 + the clothoid offset
    mid_top = c.evaluate(c.length / 2)  # top side, heading -x
    assert float(mid_top.theta) == pytest.approx(math.pi, abs=1e-9)


def test_stadium_reports_seam_jump():
    c = Segments(
        [LineSegment(2.0), ArcSegment(1.0, math.pi), LineSegment(2.0), ArcSegment(1.0, math.pi)],
        closed=True,
    )
    jumps = c.curvature_jumps
    assert [j.s for j in jumps] == pytest.approx([0.0, 2.0, 2 + math.pi, 4 + math.pi])
    assert (jumps[0].kappa_before, jumps[0].kappa_after) == (1.0, 0.0)
    assert float(c.evaluate(0.0, side=-1).kappa) == 1.0
    assert float(c.evaluate(0.0, side=1).kappa) == 0.0
    assert float(c.evaluate(c.length, side=1).kappa) == 0.0
    assert float(c.evaluate(0.0, side=-1).theta) == pytest.approx(0.0, abs=1e-12)


def test_open_chain_that_does_not_close_raises():
    segs = [LineSegment(1.0), ArcSegment(1.0, math.pi), LineSegment(1.1), ArcSegment(1.0, math.pi)]
    Segments(segs)  # fine when open
    with pytest.raises(CourseError, match="course.closed") as err:
        Segments(segs, closed=True)
    assert err.value.key == "course.closed"
    assert "0.1" in str(err.value)


# --------------------------------------------------------------------------------------------
# Validation and the factory
# --------------------------------------------------------------------------------------------

BAD = [
    (lambda: Line(0.0), "course.length"),
    (lambda: Line(-1.0), "course.length"),
    (lambda: Line(float("nan")), "course.length"),
    (lambda: Line(float("inf")), "course.length"),
    (lambda: Line("2"), "course.length"),
    (lambda: Arc(0.0, 1.0), "course.radius"),
    (lambda: Arc(float("inf"), 1.0), "course.radius"),
    (lambda: Arc(1.0, 0.0), "course.angle"),
    (lambda: Arc(1.0, -1.0), "course.angle"),
    (lambda: Sine(float("nan"), 1.0, 1.0), "course.amplitude"),
    (lambda: Sine(0.1, 0.0, 1.0), "course.wavenumber"),
    (lambda: Sine(0.1, -2.0, 1.0), "course.wavenumber"),
    (lambda: Sine(0.1, 1.0, 0.0), "course.x_end"),
    (lambda: Waypoints([[0, 0]]), "course.points"),
    (lambda: Waypoints([[0, 0], [1, 0]], closed=True), "course.points"),
    (lambda: Waypoints([[0, 0], [1, 0], [1, 0], [2, 1]]), "course.points[2]"),
    (lambda: Waypoints([[0, 0], [1, 0], [1, 1], [0, 0]], closed=True), "course.points[3]"),
    (lambda: Waypoints([[0, 0], [1, float("nan")]]), "course.points[1]"),
    (lambda: Waypoints([[0, 0, 0], [1, 0, 0]]), "course.points[0]"),
    (lambda: Segments([]), "course.segments"),
    # Segments check themselves on construction (the problem file adds the index:
    # tests/test_problem.py).
    (lambda: LineSegment(0.0), "length"),
    (lambda: ArcSegment(0.0, 1.0), "radius"),
    (lambda: ArcSegment(1.0, -0.5), "angle"),
    (lambda: ClothoidSegment(-1.0, 1.0), "length"),
    (lambda: ClothoidSegment(1.0, float("inf")), "curvature_end"),
    (lambda: ClothoidSegment(1.0, 1.0, float("nan")), "curvature_start"),
    (lambda: Segments([LineSegment(1.0), "arc"]), "course.segments[1]"),
    (lambda: make_course("spiral", length=1.0), "course.type"),
    (lambda: make_course("line"), "course.length"),
    (lambda: make_course("line", length=1.0, radius=2.0), "course.radius"),
]


@pytest.mark.parametrize("build, key", BAD)
def test_bad_values_raise_course_error(build, key):
    with pytest.raises(CourseError) as err:
        build()
    assert err.value.key == key
    assert key in str(err.value)
    assert isinstance(err.value, ValueError)


def test_closed_repeat_message_explains():
    with pytest.raises(CourseError, match="automatically"):
        Waypoints([[0, 0], [1, 0], [1, 1], [0, 0]], closed=True)


def test_make_course_registry():
    assert isinstance(make_course("line", length=2.0), Line)
    assert make_course("arc", radius=-1.0, angle=1.0).length == pytest.approx(1.0)
    s = make_course("sine", amplitude=0.1, wavenumber=2.0, x_end=1.0)
    assert s.kind == "sine"
    w = make_course("waypoints", points=star_points(3), closed=True)
    assert w.closed and w.kind == "waypoints"
    g = make_course("segments", segments=rounded_rectangle(), closed=True)
    assert g.kind == "segments" and g.closed
