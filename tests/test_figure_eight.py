"""Self-intersecting courses plan and simulate correctly (issue 14, item 3).

A figure eight through waypoints, closed (two laps) and open (one pass with its ends
beyond the crossing), planned and then driven by every speed command (``replan`` drives
open courses only). Where the course crosses itself the robot is equally close to both
branches; the simulator's projection must stay on the branch the robot drives. Each run
is checked against quantities the test computes itself from the course and the run's
own pose: the progress rises in steps no longer than the robot can drive in a control
period (a jump to the other branch would be about half a lap), the course's tangent at
the projection points along the robot's heading (the branches cross at about 90
degrees), every pass through the crossing is at the arc length of the branch being
driven (0, L/2, L, 3L/2 on the closed eight), the projection is the closest course
point within its window (a dense search here), the cross-track error stays small, the
run completes, and the plan controller's load never slips. Then a start pose at the
crossing projects onto the branch it heads along. About 30 s on the shared 2-core
machine, most of it the two tracked plans.
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from slipplan import slipmodel as sm
from slipplan.problem import parse_problem
from slipplan.tracking import simulate, tracked_plans
from slipplan.tracking.simulator import PROJECTION_WINDOW, start_projection

#: The eight: x = A sin t, y = (B/2) sin 2t (a lemniscate of Gerono), m. It crosses
#: itself at the origin at t = 0 and t = pi, where its tangents are at +-45 degrees to x.
A, B = 1.0, 1.0
#: Waypoints on the eight (a user's route would be as dense: the spline's curvature
#: follows the lemniscate's, 4 1/m at the top of each lobe, to within a few percent).
N_CLOSED = 32
N_OPEN = 28
#: The open eight runs from t = -T_OPEN to pi + T_OPEN: it starts and ends beyond the
#: crossing, through which it passes twice.
T_OPEN = 1.2
#: Largest distance from the course, m (the curvature baseline drives faster into the
#: lobes and cuts them more).
CROSS_TRACK = {"plan": 0.02, "greedy": 0.02, "replan": 0.02, "curvature": 0.05}
#: The course's tangent at the projection is within this angle of the robot's heading,
#: rad (the other branch at the crossing is 90 degrees off).
HEADING_AGREEMENT = math.radians(30.0)
#: An instant counts as a pass through the crossing within this distance of it, m.
AT_CROSSING = 0.02


def _points(t: np.ndarray) -> list[list[float]]:
    return [[round(A * math.sin(v), 9), round(0.5 * B * math.sin(2 * v), 9)] for v in t]


def _problem(closed: bool, n_closed: int | None = None):
    if closed:
        n = N_CLOSED if n_closed is None else n_closed
        points = _points(np.linspace(0.0, 2 * math.pi, n, endpoint=False))
    else:
        points = _points(np.linspace(-T_OPEN, math.pi + T_OPEN, N_OPEN))
    text = f"""
name = "figure_eight_{"closed" if closed else "open"}"
[course]
type = "waypoints"
closed = {str(closed).lower()}
points = {points}
[robot]
tread = 0.35
max_wheel_speed = 1.0
max_speed = 0.6
max_wheel_accel = 1.0
[[objects]]
name = "cup"
position = [0.08, 0.05]
mu_static = 0.12
mu_kinetic = 0.1
""" + ("[tracking]\nlaps = 2\n" if closed else "")
    return parse_problem(tomllib.loads(text), "figure_eight")


def _crossings(course) -> list[float]:
    """Arc lengths (m) at which the course passes through the origin, from a dense search."""
    s = np.linspace(0.0, course.length, 200_001)
    pts = course.evaluate(s)
    r = np.hypot(pts.x, pts.y)
    local = (r[1:-1] <= r[:-2]) & (r[1:-1] <= r[2:]) & (r[1:-1] < 1e-3)
    found = s[1:-1][local].tolist()
    if course.closed and r[0] < 1e-3:
        found = [0.0] + [v for v in found if v > 1e-3]
    return found


@pytest.fixture(scope="module")
def eights():
    """Both eights and their tracked plans, planned once for the module."""
    out = {}
    for closed in (True, False):
        problem = _problem(closed)
        out[closed] = (problem, tracked_plans(problem))
    return out


def _check(problem, run, controller: str) -> None:
    course = problem.course
    L = course.length
    m = run.metrics()
    dt = problem.tracking.control_period
    s = run.s
    # Progress: never back, never further in a period than the robot drove (a jump to
    # the other branch of the crossing would be about L/2).
    steps = np.diff(s)
    assert steps.min() >= -1e-9
    assert steps.max() <= 1.5 * max(float(run.v.max()), 1e-3) * dt
    # The course's tangent at the projection points along the robot's heading.
    s_lap = np.mod(s, L) if course.closed else np.clip(s, 0.0, L)
    pts = course.evaluate(s_lap)
    assert np.cos(run.theta - pts.theta).min() >= math.cos(HEADING_AGREEMENT)
    # The projection is the closest course point within its window: a dense search.
    for k in range(0, s.size, max(1, s.size // 200)):
        window = np.linspace(s_lap[k] - PROJECTION_WINDOW, s_lap[k] + PROJECTION_WINDOW, 2001)
        window = np.mod(window, L) if course.closed else np.clip(window, 0.0, L)
        near = course.evaluate(window)
        dense = np.hypot(near.x - run.x[k], near.y - run.y[k]).min()
        on = math.hypot(pts.x[k] - run.x[k], pts.y[k] - run.y[k])
        assert on <= dense + 1e-6
        if course.closed or 0.0 < s_lap[k] < L:  # beyond an end: the end normal's part
            assert abs(run.cross_track[k]) == pytest.approx(on, abs=1e-6)
    # Every pass through the crossing is on the branch driven: at the progress of the
    # crossings of the course, in order.
    near_cross = np.hypot(run.x, run.y) <= AT_CROSSING
    passes = []
    for k in np.flatnonzero(near_cross):
        if not passes or s[k] - passes[-1][-1] > 0.5:
            passes.append([])
        passes[-1].append(s[k])
    cross = _crossings(course)
    expected = [
        lap * L + c for lap in range(problem.tracking.n_laps if course.closed else 1) for c in cross
    ]
    assert len(passes) >= len(expected) - (1 if course.closed else 0)
    for got, want in zip(passes, expected, strict=False):
        assert min(abs(np.array(got) - want)) <= AT_CROSSING + 0.01
    # Small cross-track error; the run completes.
    assert m["max_cross_track_m"] <= CROSS_TRACK[controller]
    assert m["completed"] and m["end"] == "completed", run.summary()
    if course.closed:
        assert len(m["lap_times_s"]) == 2
        assert s[-1] >= 2 * L - 1.5 * float(run.v.max()) * dt
    else:
        assert m["end_distance_m"] <= 0.25 and s[-1] >= L - 0.25
    if controller == "plan":
        assert m["slip_events"] == 0 and m["max_friction_utilisation"] <= 1.0


def test_the_eights_cross_themselves_at_right_angles():
    # The set-up the checks rely on: two crossings per lap, at L/2 apart on the closed
    # eight (it is point-symmetric), with the branches about 90 degrees apart there.
    for closed in (True, False):
        course = _problem(closed).course
        cross = _crossings(course)
        assert len(cross) == 2
        theta = course.evaluate(np.array(cross)).theta
        assert abs(math.cos(theta[1] - theta[0])) <= 0.1
        if closed:
            assert cross[0] == 0.0 and cross[1] == pytest.approx(course.length / 2, rel=1e-4)
            assert course.closed


@pytest.mark.parametrize("controller", ["plan", "greedy", "curvature"])
def test_closed_eight_two_laps_keep_to_the_branch(eights, controller):
    problem, plans = eights[True]
    _check(problem, simulate(problem, controller, plans=plans), controller)


@pytest.mark.parametrize("controller", ["plan", "greedy", "curvature", "replan"])
def test_open_eight_keeps_to_the_branch(eights, controller):
    problem, plans = eights[False]
    _check(problem, simulate(problem, controller, plans=plans), controller)


@pytest.mark.parametrize("n_points", [12, 16, 20, 24])
def test_plan_controller_never_slips_on_an_eight_of_any_waypoint_density(n_points):
    # The module's eight has 32 waypoints; fewer make a spline whose curvature and
    # curvature rate differ from the lemniscate's (sharper lobes, other bends). With 16 the
    # robot, a hair behind its plan where the plan accelerates at the friction limit,
    # caught up at a bound checked half a control period early (issue: 2 slips, the
    # first at utilisation 1.0006; the object, moved, later needed 1.053); with 20, where
    # a bend's friction and wheel limits meet, a wheel servo saturated at the start of a
    # period and the two wheels' ripple parted (1.0006, then 1.008). Each run:
    # no slip, peak utilisation at most 1, the run and its second lap within 3 % of the
    # nominal plans' (standing start and periodic lap; the periodic lap alone) and within
    # 1 % of its tracked plan.
    problem = _problem(True, n_points)
    plans = tracked_plans(problem)
    run = simulate(problem, "plan", plans=plans)
    m = run.metrics()
    # Neither wheel servo saturates (a saturated wheel breaks the ripple budget): the
    # servo's peak in each period, r times the period's mean wheel acceleration (from
    # the run's speed and yaw rate), stays under the robot's max_wheel_accel.
    r, _ = sm.servo_ripple(problem.tracking.control_period, problem.tracking.servo_time_constant)
    half = 0.5 * problem.robot.tread
    for wheel in (run.v + half * run.omega, run.v - half * run.omega):
        peak = r * np.abs(np.diff(wheel)) / problem.tracking.control_period
        assert peak.max() <= problem.robot.max_wheel_accel
    assert m["completed"] and m["end"] == "completed"
    assert m["slip_events"] == 0 and m["max_friction_utilisation"] <= 1.0, m
    assert m["time_ratio"] <= 1.03 and len(m["lap_time_ratios"]) == 1
    assert m["lap_time_ratios"][0] <= 1.03
    assert abs(m["completion_time_s"] / m["tracked_time_s"] - 1) <= 0.01
    assert m["max_cross_track_m"] <= CROSS_TRACK["plan"]


def test_a_start_pose_at_the_crossing_projects_onto_the_branch_it_heads_along():
    course = _problem(True).course
    first, second = _crossings(course)
    th1, th2 = (float(t) for t in course.evaluate(np.array([first, second])).theta)
    L = course.length
    for heading, want in ((th1, first), (th2, second)):
        for dx, dy in ((0.0, 0.0), (0.003, -0.002), (-0.004, 0.001)):
            got = start_projection(course, dx, dy, heading)
            assert abs(math.remainder(got - want, L)) <= 0.01
    # Away from the crossing only one branch is near: the closest point, whatever the
    # heading.
    for heading in (0.0, 2.0, -2.5):
        assert start_projection(course, 0.3, 0.2, heading) == pytest.approx(
            course.project(0.3, 0.2)[0], abs=1e-9
        )
    # A run started there along the second branch drives that branch from the start.
    run = simulate(_problem(True), "greedy", start_pose=(0.0, 0.0, th2), stop_time=2.0)
    assert abs(math.remainder(run.s[0] - second, L)) <= 1e-6
    assert np.cos(run.theta[:50] - course.evaluate(np.mod(run.s[:50], L)).theta).min() > 0.9
