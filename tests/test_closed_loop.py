"""The plan controller keeps the plan's promise in the loop (issue 10).

On every course type (line, arc, sine, waypoints open and closed, segments with
clothoids; one to three objects off the reference point; with and without a
wheel-acceleration limit) and on every bundled problem, the ``plan`` controller
completes with no slip, a peak friction utilisation of at most 1 and a completion time
within 3 % of the nominal plan (closed course: every lap after the first against the
nominal periodic lap), and drives its tracked plan to within 1 %. Then the pieces:
the servo's exact inverse, its ripple, the split of the object's acceleration, the
admissible acceleration interval and the driven path as a course.
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from conftest import PROBLEMS

import slipplan
from slipplan import slipmodel as sm
from slipplan.course import Sine
from slipplan.planning import ServoBudget
from slipplan.planning.result import friction_budget_used
from slipplan.problem import load_problem, parse_problem
from slipplan.robot import CarriedObject, Robot
from slipplan.tracking import simulate, tracked_plans
from slipplan.tracking.actuation import inverted_horizon, servo_command, servo_step
from slipplan.tracking.driven_path import DrivenPath

#: Completion (or each lap after the first) at most this many times the nominal plan's.
TIME_RATIO = 1.03
#: ... and within this fraction of the tracked plan's own traversal time.
TRACKED_TOLERANCE = 0.01
#: The bundled problems' guidance cuts corners by at most this much, m (paper_round's
#: speed-scheduled look-ahead, L = 0.07 + 1.9 V^2, reaches 0.6 m on its straights).
CROSS_TRACK_BOUND = 0.08


def _robot(max_speed: float = 0.8, wheel_accel: float | None = None) -> str:
    accel = "" if wheel_accel is None else f"max_wheel_accel = {wheel_accel}\n"
    return f"""
[robot]
tread = 0.35
max_wheel_speed = 1.0
max_speed = {max_speed}
{accel}"""


def _obj(name: str, x: float, y: float, mu: float) -> str:
    return f"""
[[objects]]
name = "{name}"
position = [{x}, {y}]
mu_static = {mu}
mu_kinetic = {0.8 * mu:.4g}
"""


_CORNER = """
[course]
type = "segments"
[[course.segments]]
type = "line"
length = 1.5
[[course.segments]]
type = "clothoid"
length = 0.3
curvature_end = 2.5
[[course.segments]]
type = "arc"
radius = 0.4
angle = 0.8707963267948966   # pi/2 - 2 * (0.3 m * 2.5 / 2)
[[course.segments]]
type = "clothoid"
length = 0.3
curvature_end = 0.0
[[course.segments]]
type = "line"
length = 1.5
"""

_STADIUM = """
[course]
type = "segments"
closed = true
[[course.segments]]
type = "line"
length = 1.5
[[course.segments]]
type = "clothoid"
length = 0.25
curvature_end = 2.0
[[course.segments]]
type = "arc"
radius = 0.5
angle = 2.641592653589793    # pi - 2 * (0.25 m * 2.0 / 2)
[[course.segments]]
type = "clothoid"
length = 0.25
curvature_end = 0.0
[[course.segments]]
type = "line"
length = 1.5
[[course.segments]]
type = "clothoid"
length = 0.25
curvature_end = 2.0
[[course.segments]]
type = "arc"
radius = 0.5
angle = 2.641592653589793
[[course.segments]]
type = "clothoid"
length = 0.25
curvature_end = 0.0
"""


def _rose(n: int) -> str:
    """``n`` waypoints on the rose r = 1 + 0.35 cos(3 t), m, as a TOML array."""
    t = 2.0 * math.pi * np.arange(n) / n
    r = 1.0 + 0.35 * np.cos(3.0 * t)
    pts = zip(r * np.cos(t), r * np.sin(t), strict=True)
    return "[" + ", ".join(f"[{x:.6f}, {y:.6f}]" for x, y in pts) + "]"


#: New problems of every course type, as problem files.
CASES = {
    "line_two_objects": """
[course]
type = "line"
length = 4.0
"""
    + _robot(0.5)
    + _obj("cup", 0.12, 0.06, 0.15)
    + _obj("box", -0.1, -0.08, 0.2),
    "arc_two_objects_wheel_limit": """
[course]
type = "arc"
radius = 0.8
angle = 3.0
"""
    + _robot(0.8, 1.0)
    + _obj("cup", 0.1, 0.08, 0.1)
    + _obj("plate", -0.06, -0.1, 0.12),
    "sine_three_objects_wheel_limit": """
[course]
type = "sine"
amplitude = 0.15
wavenumber = 4.0
x_end = 3.2
"""
    + _robot(0.8, 0.8)
    + _obj("a", 0.1, 0.1, 0.05)
    + _obj("b", -0.08, 0.05, 0.08)
    + _obj("c", 0.02, -0.12, 0.1),
    # The failing case: the paper's sine with two cups and a wheel limit.
    "sine_two_cups_wheel_limit": """
[course]
type = "sine"
amplitude = 0.2
wavenumber = 4.19
x_end = 3.0
"""
    + _robot(0.8, 0.3)
    + _obj("cup1", -0.05, 0.10, 0.025)
    + _obj("cup2", 0.08, -0.06, 0.03),
    "waypoints_open_two_objects": """
[course]
type = "waypoints"
points = [[0.0, 0.0], [1.5, 0.2], [2.5, 1.2], [2.2, 2.5], [1.0, 3.0]]
"""
    + _robot(0.8)
    + _obj("cup", 0.12, -0.05, 0.2)
    + _obj("tote", -0.05, 0.1, 0.3),
    "waypoints_closed_one_object_wheel_limit": """
[course]
type = "waypoints"
closed = true
points = [[0.0, 0.0], [2.0, 0.0], [2.6, 1.0], [1.5, 2.0], [0.0, 1.5]]
"""
    + _robot(0.8, 1.0)
    + _obj("block", 0.1, 0.1, 0.1),
    # The other failing case: line - clothoid - arc - clothoid - line, two cups.
    "corner_two_cups": _CORNER
    + _robot(0.8)
    + _obj("cup1", 0.1, 0.1, 0.1)
    + _obj("cup2", -0.08, -0.1, 0.12),
    "corner_two_cups_wheel_limit": _CORNER
    + _robot(0.8, 1.2)
    + _obj("cup1", 0.1, 0.1, 0.1)
    + _obj("cup2", -0.08, -0.1, 0.12),
    "stadium_three_objects": _STADIUM
    + _robot(0.8)
    + _obj("a", 0.12, 0.0, 0.15)
    + _obj("b", -0.05, 0.1, 0.2)
    + _obj("c", 0.0, -0.1, 0.25),
    # A slalom whose bends' exits meet the wheel limit at the friction limit: the wheel
    # servo saturated at the start of a period there and the cup slipped (1.025) before
    # the tracked plan kept r times its mean wheel acceleration under the saturation.
    "waypoints_slalom_two_objects_wheel_limit": """
[course]
type = "waypoints"
points = [[0.0, 0.0], [0.8, 0.4], [1.6, -0.4], [2.4, 0.4], [3.2, -0.4], [4.0, 0.4], [4.8, 0.0]]
"""
    + _robot(0.7, 0.8)
    + _obj("cup", 0.1, 0.06, 0.1)
    + _obj("plate", -0.05, -0.09, 0.13),
    # A closed three-lobed rose, r = 1 + 0.35 cos(3 t), through 15 waypoints.
    "waypoints_closed_rose_wheel_limit": """
[course]
type = "waypoints"
closed = true
points = """
    + _rose(15)
    + "\n[tracking]\nlaps = 2\n"
    + _robot(0.7, 1.0)
    + _obj("cup", 0.06, -0.07, 0.15),
}


def _check_run(problem, run) -> dict:
    m = run.metrics()
    assert m["completed"] and m["end"] == "completed"
    assert m["slip_events"] == 0 and m["max_friction_utilisation"] <= 1.0
    assert m["fell_off"] == []
    assert m["tracking_margin"] == 1.0
    if problem.course.closed:
        assert len(m["lap_times_s"]) == problem.tracking.n_laps
        assert sum(m["lap_times_s"]) == pytest.approx(m["completion_time_s"], rel=1e-8)
        assert max(m["lap_time_ratios"]) <= TIME_RATIO
    else:
        # completion is detected at control instants: one period of it on top (on a 4 s
        # arc a tracked plan at 1.0303 of the nominal completes at 1.0288 or 1.0313 as
        # its last period ends before or after the detection instant)
        period = problem.tracking.control_period
        assert m["completion_time_s"] <= TIME_RATIO * m["reference_time_s"] + period, m
        assert m["end_distance_m"] <= 0.25
    assert abs(m["completion_time_s"] / m["tracked_time_s"] - 1) <= TRACKED_TOLERANCE
    return m


@pytest.mark.parametrize("name", list(CASES))
def test_plan_controller_keeps_its_promise_on_every_course_type(name):
    problem = parse_problem(tomllib.loads(CASES[name]), name)
    assert any(np.any(o.points != 0.0) for o in problem.objects)
    m = _check_run(problem, simulate(problem, "plan"))
    assert m["max_cross_track_m"] <= 0.02


@pytest.mark.parametrize("path", PROBLEMS, ids=[p.stem for p in PROBLEMS])
def test_plan_controller_keeps_its_promise_on_every_bundled_problem(path, bundled_plans):
    problem = load_problem(path)
    m = _check_run(problem, simulate(problem, "plan", plans=bundled_plans(path.stem)))
    assert m["max_cross_track_m"] <= CROSS_TRACK_BOUND


def test_the_run_is_at_the_plans_speed_and_curvature_at_every_control_instant():
    # The servo is inverted over every period and the plan is made on the path the
    # guidance drives: at each control instant the robot has the plan's speed and the
    # plan's curvature where it is, to a fraction of a percent.
    problem = parse_problem(tomllib.loads(CASES["corner_two_cups"]), "corner")
    plans = tracked_plans(problem)
    run = simulate(problem, "plan", plans=plans)
    length = problem.course.length
    moving = run.v > 0.05
    v_plan, k_plan = [], []
    for p in run.s[moving]:
        plan, sigma = plans.plan_at(float(p), length)
        v_plan.append(float(plan.speed_at(sigma)))
        k_plan.append(float(plan.problem.course.evaluate(min(sigma, plan.s[-1])).kappa))
    v_plan, k_plan = np.array(v_plan), np.array(k_plan)
    assert np.max(np.abs(run.v[moving] - v_plan)) <= 2e-3 * np.max(v_plan)
    kappa = run.omega[moving] / run.v[moving]
    assert np.max(np.abs(kappa - k_plan)) <= 2e-3 * np.max(np.abs(k_plan))
    # ... and that path is not the course's: the guidance turns in before the clothoid
    # and overshoots the arc's curvature a little, as a damped second-order response.
    k_course = problem.course.evaluate(run.s[moving]).kappa
    assert np.max(np.abs(k_plan - k_course)) > 0.05 * 2.5


def test_ripple_is_budgeted_only_where_it_acts():
    # On a friction-limited straight only the path acceleration counts: the ripple r
    # divides the usable acceleration, so the bang-bang time grows by sqrt(r) exactly.
    # On a circle at steady speed nothing ripples: the speed limit is unchanged.
    r = sm.servo_ripple(0.01, 0.05)
    block = CarriedObject(name="block", position=(0.1, 0.05), mu_static=0.05)
    line = slipplan.Problem(course=slipplan.Line(2.0), robot=Robot(0.3, 5.0), objects=(block,))
    plain = slipplan.plan(line)
    rippled = slipplan.plan(line, servo=ServoBudget(r))
    assert rippled.traversal_time == pytest.approx(plain.traversal_time * math.sqrt(r[0]), rel=2e-3)
    arc = line.replace(course=slipplan.Arc(0.8, 2.0))
    k, dk = np.array([1 / 0.8]), np.array([0.0])
    plain_c = sm.path_constraints(k, dk, arc.robot, arc.objects, arc.g)
    rippled_c = sm.path_constraints(k, dk, arc.robot, arc.objects, arc.g, servo_ripple=r)
    assert rippled_c.v2_limits()["friction"][0] == pytest.approx(
        plain_c.v2_limits()["friction"][0], rel=1e-12
    )


def test_servo_ripple_is_the_peak_and_trough_of_the_exponential():
    h, tau = 0.01, 0.05
    r_start, r_end = sm.servo_ripple(h, tau)
    t = np.linspace(0.0, h, 100001)
    accel = np.exp(-t / tau)  # any command: the acceleration decays as exp(-t/tau)
    mean = np.trapezoid(accel, t) / h
    assert r_start == pytest.approx(accel[0] / mean, rel=1e-9)
    assert r_end == pytest.approx(accel[-1] / mean, rel=1e-9)
    assert inverted_horizon(h, tau) == pytest.approx(h / r_start, rel=1e-12)


@pytest.mark.parametrize("a_max", [math.inf, 3.0, 0.8])
def test_servo_command_reaches_the_target_at_the_end_of_the_period(a_max):
    rng = np.random.default_rng(1)
    h, tau, n = 0.01, 0.05, 10
    decay = math.exp(-h / n / tau)
    for _ in range(200):
        v0, target = rng.uniform(0.0, 1.0, 2)
        cmd = servo_command(v0, target, h, tau, a_max)
        v = v0
        for _ in range(n):  # the simulator's sub-steps
            v = servo_step(v, cmd, h / n, tau, a_max, decay)
        if abs(target - v0) < a_max * h:
            assert v == pytest.approx(target, abs=1e-9)
        else:  # out of reach: saturated the whole period
            assert abs(v - v0) == pytest.approx(a_max * h, rel=1e-9)


def test_rate_and_steady_terms_add_up_to_the_path_coefficients():
    rng = np.random.default_rng(2)
    k, dk, px, py = rng.normal(size=(4, 50))
    A_u, A_x = sm.path_coefficients(k, dk, px, py)
    B_u, A_rate, A_steady = sm.rate_and_steady_coefficients(k, dk, px, py)
    np.testing.assert_allclose(B_u, A_u, rtol=1e-14)
    np.testing.assert_allclose(A_rate + A_steady, A_x, rtol=1e-12, atol=1e-15)


def test_accel_bounds_are_where_a_constraint_reaches_its_limit():
    rng = np.random.default_rng(3)
    robot = Robot(0.35, 1.0, max_wheel_accel=1.5)
    objs = [CarriedObject(name="cup", position=(0.1, 0.05), mu_static=0.2, footprint_radius=0.04)]
    k, dk = rng.uniform(-2, 2, 30), rng.uniform(-5, 5, 30)
    pc = sm.path_constraints(k, dk, robot, objs, 9.81, servo_ripple=(1.1, 0.9))
    x = rng.uniform(0.0, 0.2, 30)
    lo, hi = pc.accel_bounds(x)
    ok = lo <= hi
    assert ok.any()
    for u, expect in ((lo, 1.0), (hi, 1.0), (0.5 * (lo + hi), None)):
        cones, rows, _ = pc.utilisation(np.where(ok, u, 0.0), x)
        worst = np.maximum(cones.max(axis=1), rows.max(axis=1))[ok]
        if expect is None:
            assert np.all(worst <= 1.0 + 1e-9)
        else:
            np.testing.assert_allclose(worst, expect, rtol=1e-7)


def test_driven_path_from_samples_reproduces_a_course():
    course = Sine(0.2, 4.19, 3.0)
    s = np.linspace(0.0, course.length, 800)
    pts = course.evaluate(s)
    path = DrivenPath(s, pts.kappa, course.start_pose)
    check = np.linspace(0.0, course.length, 333)
    a, b = course.evaluate(check), path.evaluate(check)
    np.testing.assert_allclose(b.kappa, a.kappa, atol=2e-5)
    np.testing.assert_allclose(b.dkappa, a.dkappa, atol=2e-3 * np.max(np.abs(a.dkappa)))
    assert np.max(np.hypot(b.x - a.x, b.y - a.y)) < 1e-4
    assert not path.curvature_jumps


def test_cli_simulate_reports_the_nominal_ratio_and_writes_the_tracked_plan(
    write_problem, tmp_path, capsys
):
    import json

    from slipplan.cli import main

    path = write_problem(CASES["line_two_objects"], "line.toml")
    out, report = tmp_path / "plan.csv", tmp_path / "run.json"
    assert main(["simulate", str(path), "--plan-csv", str(out), "--json", str(report)]) == 0
    assert "vs plan" in capsys.readouterr().out
    m = json.loads(report.read_text())
    nominal = slipplan.plan(load_problem(path)).traversal_time
    assert m["reference_time_s"] == pytest.approx(nominal, rel=1e-8)
    assert m["tracking_margin"] == 1.0 and m["time_ratio"] <= TIME_RATIO
    rows = out.read_text().splitlines()
    head = rows[0].split(",")
    assert head[:2] == ["t_s", "s_m"] and head[-1] == "binding"
    t_end = float(rows[-1].split(",")[0])
    assert t_end == pytest.approx(m["tracked_time_s"], rel=1e-8)


@pytest.mark.parametrize("period", [0.0, 0.01, 0.05])
def test_admissible_interval_is_checked_at_the_middle_of_the_coming_period(period):
    # A tracked plan's grid point stands for the middle of a control period (its ripple
    # factors' steady terms half a period before and after it). The catch-up bound of the
    # plan command for a period that starts at (s, v) and holds u is the plan's own
    # constraints at the period's middle, s + v h / 2, at the squared speed there,
    # v^2 + u v h: checked here against PathConstraints.utilisation at a grid point.
    from slipplan.planning.discretisation import constraints_at
    from slipplan.tracking.controllers import _Admissible

    h, tau = 0.01, 0.05
    cup = CarriedObject(name="cup", position=(0.08, 0.05), mu_static=0.12)
    problem = slipplan.Problem(course=Sine(0.2, 4.19, 2.0), robot=Robot(0.35, 1.0), objects=(cup,))
    servo = ServoBudget(
        sm.servo_ripple(h, tau), (-0.5 * h, 0.5 * h), lambda s: np.full(np.shape(s), 0.4)
    )
    plan = slipplan.plan(problem, servo=servo)
    admissible = _Admissible(plan)
    disc = plan.discretisation
    checked = 0
    for i in range(5, len(plan.s) - 5, max(1, len(plan.s) // 40)):
        v = 0.6 * float(plan.v[i])
        lo, hi = admissible(float(plan.s[i]) - 0.5 * v * period, v, period)
        assert lo <= hi and math.isfinite(lo) and math.isfinite(hi)
        here = constraints_at(problem, disc, np.array([plan.s[i]]))
        for u in (lo, hi):
            cones, rows, _ = here.utilisation(np.array([u]), np.array([v * v + u * v * period]))
            worst = max(cones.max(), rows.max() if rows.size else 0.0)
            assert worst == pytest.approx(1.0, rel=1e-7)
        checked += 1
    assert checked >= 20


# ---------------------------------------------------------------------------
# A tight closed loop with a speed-scheduled look-ahead, over three laps: every seam.


def test_plan_keeps_its_budget_across_the_seams_of_a_tight_loop():
    # A 3.9 m rounded rectangle (0.3 m corners), the paper's block and look-ahead
    # L = 0.07 + 1.9 V^2, three laps (about 14 s to plan and run). The look-ahead is
    # scheduled on the planned speed averaged over L0; that average used to stop at the
    # end of the second lap, so L jumped by 1.9 mm at every seam after it: the block
    # slipped in the third lap (peak utilisation 1.18), and the driven periodic lap did
    # not close.
    corner = [
        {"type": "clothoid", "length": 0.15, "curvature_end": 1.0 / 0.3},
        {"type": "arc", "radius": 0.3, "angle": math.pi / 2 - 0.5},
        {"type": "clothoid", "length": 0.15, "curvature_end": 0.0},
    ]
    sides = [{"type": "line", "length": a} for a in (0.2, 0.1, 0.2, 0.1)]
    doc = {
        "course": {
            "type": "segments",
            "closed": True,
            "segments": [seg for side in sides for seg in (side, *corner)],
        },
        "robot": {"tread": 0.3, "max_wheel_speed": 1.0},
        "objects": [
            {
                "name": "block",
                "position": [-0.05, 0.1],
                "mu_static": 0.025,
                "mu_kinetic": 0.02,
                "mass": 0.5,
            }
        ],
        "tracking": {"lookahead": 0.07, "lookahead_gain": 1.9, "laps": 3},
    }
    problem = parse_problem(doc)
    plans = tracked_plans(problem)
    L = problem.course.length
    # The schedule has no step at any seam.
    for k in (1, 2, 3):
        assert plans.lookahead_speed(k * L + 1e-9) == pytest.approx(
            plans.lookahead_speed(k * L - 1e-9), abs=1e-6
        )
    run = simulate(problem, "plan", plans=plans, limiter=False)
    m = run.metrics()
    assert m["completed"] and m["slip_events"] == 0
    assert m["max_friction_utilisation"] <= 1.0
    # What the block feels in each control period against what the tracked plan budgets
    # over the same stretch of its path, where the plan uses half the budget or more:
    # within 0.5 % (the run's control instants do not fall where the prediction's did).
    util = {
        id(p): friction_budget_used(p, "block", plans.friction_margin)
        for p in (plans.first, plans.periodic)
    }
    trace = run.objects[0]
    worst, counted = 0.0, 0
    for k in range(1, len(run.t)):
        plan, a = plans.plan_at(run.s[k - 1], L)
        plan2, b = plans.plan_at(run.s[k], L)
        if plan2 is not plan:
            b = float(plan.s[-1])
        lo, hi = sorted((a, b))
        inside = (plan.s >= lo) & (plan.s <= hi)
        u = util[id(plan)]
        expected = max(
            np.interp(lo, plan.s, u),
            np.interp(hi, plan.s, u),
            u[inside].max() if inside.any() else 0.0,
        )
        if expected >= 0.5:
            counted += 1
            worst = max(worst, trace.utilisation[k] / expected)
    assert counted > 500
    assert worst <= 1.005
