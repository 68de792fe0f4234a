"""Online tracking: stick-slip closed forms, guidance, limiter, the paper's runs, the plan
controller on every bundled problem, and the simulate/compare command line."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT

import slipplan
from slipplan import slipmodel as sm
from slipplan.cli import main
from slipplan.course import Line
from slipplan.errors import ProblemError
from slipplan.problem import Problem, TrackingSettings, load_problem
from slipplan.robot import CarriedObject, Robot, Tray
from slipplan.tracking import METRIC_KEYS, ObjectBank, compare, simulate
from slipplan.tracking.guidance import circle_curvature
from slipplan.tracking.limiter import PAPER_INDETERMINATE_ACCEL, Limiter
from slipplan.tracking.objects import SLIDING, SPINNING, STUCK

G = 9.81
DT = 1e-3  # s, the simulator's default step
PAPER_SINE = ROOT / "problems" / "paper_sine.toml"
PAPER_SEC62 = ROOT / "problems" / "paper_sec62.toml"
#: Completion (or each lap after the first) at most this many times the nominal plan's.
PLAN_TIME_RATIO = 1.03
#: ... and within this fraction of the tracked plan's own traversal time.
PLAN_TRACKED_TOLERANCE = 0.01


def block_problem(px=0.0, py=0.0, mu=0.3, mu_k=None, course=None, tray=None, **obj_kw):
    obj = CarriedObject(
        name="block",
        position=(px, py),
        mu_static=mu,
        mu_kinetic=0.8 * mu if mu_k is None else mu_k,
        **obj_kw,
    )
    return Problem(
        course=course or Line(3.0),
        robot=Robot(tread=0.3, max_wheel_speed=2.0),
        objects=(obj,),
        g=G,
        tray=tray,
    )


def constant(value, n):
    return np.full(n, float(value))


# ---------------------------------------------------------------------------
# Stick-slip against closed forms (prescribed robot motion)
# ---------------------------------------------------------------------------
def test_object_stays_put_below_static_friction():
    mu = 0.3
    bank = ObjectBank(block_problem(0.1, 0.05, mu))
    n = 2000
    a = 0.8 * mu * G
    bank.advance(0.0, DT, constant(a, n), a * DT * np.arange(n), np.zeros(n), np.zeros(n))
    rec = bank.record("block")
    assert rec["intervals"] == []
    assert rec["position"] == rec["start"]
    assert rec["util_max"] == pytest.approx(0.8, rel=1e-12)


def test_breakaway_slides_at_the_closed_form_rate_and_sticks_again():
    mu_s, mu_k = 0.3, 0.2
    # never lost: the closed form is checked over a longer slide than max_slip_distance
    bank = ObjectBank(
        block_problem(0.1, 0.05, mu_s, mu_k).with_tracking(max_slip_distance=math.inf)
    )
    n1, n2 = 500, 2000
    a = 1.2 * mu_s * G
    rel = (1.2 * mu_s - mu_k) * G  # relative acceleration of the sliding object, m/s^2
    t1 = n1 * DT
    bank.advance(0.0, DT, constant(a, n1), a * DT * np.arange(n1), np.zeros(n1), np.zeros(n1))
    rec = bank.record("block")
    # breaks free at once, and slides backwards at (1.2 mu_s - mu_k) g
    assert rec["intervals"][0][0] == 0.0 and rec["intervals"][0][1] is None
    assert bank.codes() == [SLIDING]
    assert rec["velocity"][0] == pytest.approx(-rel * t1, rel=1e-9)
    assert rec["velocity"][1] == pytest.approx(0.0, abs=1e-12)
    assert rec["position"][0] - rec["start"][0] == pytest.approx(-0.5 * rel * t1**2, rel=1e-9)
    # the robot stops accelerating: kinetic friction brings the object to rest relative to
    # the robot after |rho| / (mu_k g), where it sticks again
    v1 = a * t1
    bank.advance(t1, DT, np.zeros(n2), constant(v1, n2), np.zeros(n2), np.zeros(n2))
    rec = bank.record("block")
    t_stick = t1 + rel * t1 / (mu_k * G)
    assert rec["intervals"] == [(0.0, pytest.approx(t_stick, abs=1e-9))]
    assert bank.codes() == [STUCK]
    slid = 0.5 * rel * t1**2 + (rel * t1) ** 2 / (2 * mu_k * G)
    assert rec["position"][0] - rec["start"][0] == pytest.approx(-slid, rel=1e-9)
    assert rec["distance"] == pytest.approx(slid, rel=1e-9)
    assert rec["velocity"] == (0.0, 0.0)


def test_rotational_slip_of_a_footprint_object():
    # A disc at the reference point: no translational load, only the yaw acceleration.
    mu_s, mu_k, radius = 0.3, 0.2, 0.04
    problem = block_problem(0.0, 0.0, mu_s, mu_k, footprint_radius=radius)
    lim_s = 4 * mu_s * G / (3 * radius)  # Eq. 14/18 for a uniform disc, rad/s^2
    lim_k = 4 * mu_k * G / (3 * radius)
    assert sm.rotational_limit(problem.objects[0], G) == pytest.approx(lim_s)
    bank = ObjectBank(problem)
    n = 200
    dw = 1.2 * lim_s
    bank.advance(0.0, DT, np.zeros(n), np.zeros(n), dw * DT * np.arange(n), constant(dw, n))
    assert bank.codes() == [SPINNING]
    rec = bank.record("block")
    spin_acc = dw - lim_k  # the object lags the robot's yaw
    assert rec["angle"] == pytest.approx(-0.5 * spin_acc * (n * DT) ** 2, rel=1e-9)
    assert rec["position"] == rec["start"]  # no translation at the reference point
    # constant yaw rate: it sticks again after spin / lim_k
    omega = dw * n * DT
    bank.advance(n * DT, DT, np.zeros(2000), np.zeros(2000), constant(omega, 2000), np.zeros(2000))
    rec = bank.record("block")
    assert bank.codes() == [STUCK]
    t_stick = n * DT + spin_acc * n * DT / lim_k
    assert rec["intervals"] == [(0.0, pytest.approx(t_stick, abs=1e-9))]


def test_object_that_slides_over_the_tray_edge_falls_off():
    mu_s, mu_k, edge = 0.3, 0.2, 0.05
    tray = Tray(outline=((-0.2, -0.2), (0.1 + edge, -0.2), (0.1 + edge, 0.2), (-0.2, 0.2)))
    bank = ObjectBank(block_problem(0.1, 0.0, mu_s, mu_k, tray=tray))
    n = 3000
    a = -1.2 * mu_s * G  # hard braking: the object slides forward
    bank.advance(0.0, DT, constant(a, n), 2.0 + a * DT * np.arange(n), np.zeros(n), np.zeros(n))
    rec = bank.record("block")
    rel = (1.2 * mu_s - mu_k) * G
    t_fall = math.sqrt(2 * edge / rel)
    assert rec["fell_off_time"] == pytest.approx(t_fall, abs=2 * DT)
    assert rec["intervals"][0][1] == rec["fell_off_time"]
    # no longer simulated: it stays where it left the tray
    assert rec["position"][0] == pytest.approx(0.1 + edge, abs=rel * t_fall * DT)
    assert bank.codes() == [4]


def test_object_falls_off_the_tray_in_a_closed_loop_run(paper_sine):
    # A tray just 8 mm around the block: the paper's unrestricted run throws it off.
    (px, py) = paper_sine.objects[0].position
    h = 0.008
    tray = Tray(outline=((px - h, py - h), (px + h, py - h), (px + h, py + h), (px - h, py + h)))
    run = simulate(paper_sine.replace(tray=tray), "greedy", limiter=False, stop_time=8.0)
    m = run.metrics()
    block = m["objects"][0]
    assert m["fell_off"] == ["block"] and block["fell_off"]
    assert block["fell_off_time_s"] > m["first_slip_time_s"]
    assert block["slip_intervals_s"][0][1] == block["fell_off_time_s"]
    dx, dy = block["final_displacement_m"]
    assert max(abs(dx), abs(dy)) == pytest.approx(h, abs=1e-4)  # it left over an edge
    gone = run.t > block["fell_off_time_s"] + 0.02
    assert np.all(run.objects[0].state[gone] == 4)
    assert np.all(run.objects[0].displacement[gone] == run.objects[0].displacement[-1])


def test_region_objects_are_simulated_at_their_centroid_and_vertices():
    region = ((0.0, 0.0), (0.2, 0.0), (0.2, 0.1), (0.05, 0.1))  # a trapezoid
    glass = CarriedObject(name="glass", region=region, mu_static=0.3)
    problem = block_problem(0.1, 0.0).replace(objects=(glass, block_problem().objects[0]))
    bank = ObjectBank(problem)
    rec = bank.record("glass")
    # centroid of the trapezoid: area-weighted mean of a rectangle and a triangle
    rect, tri = (0.15 * 0.1, (0.125, 0.05)), (0.5 * 0.05 * 0.1, (0.1 / 3, 0.1 / 3))
    cx = (rect[0] * rect[1][0] + tri[0] * tri[1][0]) / (rect[0] + tri[0])
    cy = (rect[0] * rect[1][1] + tri[0] * tri[1][1]) / (rect[0] + tri[0])
    assert rec["start"] == pytest.approx((cx, cy), abs=1e-12) and rec["at_centroid"]
    starts = [p["start"] for p in rec["placements"]]
    assert starts == [rec["start"], *(tuple(v) for v in glass.points)]
    assert not bank.record("block")["at_centroid"]
    run = simulate(problem, "plan")
    assert run.metrics()["objects"][0]["simulated_at_region_centroid"] is True


def test_stationary_and_constant_speed_never_slip():
    bank = ObjectBank(block_problem(0.15, -0.1, 0.05))
    n = 5000
    for v in (0.0, 0.8):
        bank.advance(0.0, DT, np.zeros(n), constant(v, n), np.zeros(n), np.zeros(n))
    rec = bank.record("block")
    assert rec["intervals"] == [] and rec["util_max"] == 0.0 and rec["position"] == rec["start"]
    # and closed loop: a greedy ramp to a speed cap, a cruise, a stop, on a straight line
    problem = block_problem(0.15, -0.1, 0.05)
    problem = problem.replace(robot=Robot(tread=0.3, max_wheel_speed=2.0, max_speed=0.2))
    run = simulate(problem, "greedy", greedy_accel=0.03)
    m = run.metrics()
    assert m["slip_events"] == 0 and m["completed"]
    cruise = (run.v > 0.199) & (run.t > 8.0) & (run.v_desired >= 0.2)
    assert cruise.sum() > 100
    # at constant speed on a straight line the object needs no friction at all
    assert np.max(run.objects[0].utilisation[cruise]) < 1e-3


# ---------------------------------------------------------------------------
# The paper's runs (Sec. 6.1, 6.2)
# ---------------------------------------------------------------------------
def _documented_slip_time() -> float:
    text = PAPER_SINE.read_text()
    found = re.search(r"starts to slip\s*(?:#\s*)?at ([0-9.]+) s", text)
    assert found, "paper_sine.toml must document the simulated slip time"
    return float(found.group(1))


@pytest.fixture(scope="module")
def paper_sine():
    return load_problem(PAPER_SINE)


def test_paper_sine_unrestricted_run_slips_at_the_documented_time(paper_sine):
    # Sec. 6.1: ramp 0.03 m/s^2, L = 0.1 m, limiter off, stop command at 8.0 s.
    assert paper_sine.tracking.lookahead == 0.1 and paper_sine.tracking.greedy_accel == 0.03
    run = simulate(paper_sine, "greedy", limiter=False, stop_time=8.0)
    t_slip = run.first_slip_time
    assert t_slip is not None and 7.5 <= t_slip <= 7.9
    assert t_slip == pytest.approx(_documented_slip_time(), abs=0.02)
    # the commanded acceleration exceeds the limiter's bound there (the paper's Fig. 9a)
    i = int(np.searchsorted(run.t, t_slip))
    assert np.any(run.accel_command[i - 5 : i + 5] > run.accel_max[i - 5 : i + 5])
    assert run.objects[0].slip_distance > 1e-3


def test_paper_sine_limited_run_does_not_slip(paper_sine):
    run = simulate(paper_sine, "greedy", limiter=True, stop_time=8.0)
    m = run.metrics()
    assert m["slip_events"] == 0 and m["first_slip_time_s"] is None
    assert m["max_friction_utilisation"] < 1.0
    # the limiter acted (it slowed the robot through the first crest) ...
    assert run.limiter_active.any()
    unrestricted = simulate(paper_sine, "greedy", limiter=False, stop_time=8.0)
    # ... without changing the trajectory much (Sec. 6.1, Fig. 8)
    assert m["max_cross_track_m"] < 0.005 and unrestricted.metrics()["max_cross_track_m"] < 0.005


def test_paper_sec62_lookahead_trades_d_negative_for_tracking_accuracy():
    # Sec. 6.2: with L = 0.1 m D < 0 appears in the bend and the object slips; with a
    # longer look-ahead it does not, and the robot cuts the bend more.
    problem = load_problem(PAPER_SEC62)
    short = simulate(problem, "greedy", lookahead=0.1)
    longer = simulate(problem, "greedy", lookahead=0.2)
    assert short.metrics()["d_negative_events"] >= 1 and short.metrics()["slip_events"] >= 1
    assert longer.metrics()["d_negative_events"] == 0 and longer.metrics()["slip_events"] == 0
    assert longer.metrics()["max_cross_track_m"] > 3 * short.metrics()["max_cross_track_m"]


# ---------------------------------------------------------------------------
# The plan controller's reference (every bundled problem: tests/test_closed_loop.py)
# ---------------------------------------------------------------------------
def test_runs_are_compared_with_the_nominal_plan_and_report_the_tracking_margin(
    paper_sine, bundled_plans
):
    plain = slipplan.plan(paper_sine, v_start=0.0, v_end=0.0)
    run = simulate(paper_sine, "plan", plans=bundled_plans("paper_sine"))
    assert run.reference_time == pytest.approx(plain.traversal_time, rel=1e-9)
    assert run.metrics()["tracking_margin"] == 1.0
    # With the robot's actuation and path ignored, a tracking margin m scales every
    # acceleration of the tracked plan by 1/m, so its time by sqrt(m).
    margin = 1.2
    run = simulate(
        paper_sine, "plan", plan_friction_margin=margin, plan_path="course", plan_servo_ripple=False
    )
    m = run.metrics()
    assert m["tracking_margin"] == margin and run.plan_friction_margin == margin
    assert m["reference_time_s"] == pytest.approx(plain.traversal_time, rel=1e-8)
    assert m["tracked_time_s"] == pytest.approx(plain.traversal_time * math.sqrt(margin), rel=2e-3)
    assert m["time_ratio"] == pytest.approx(m["completion_time_s"] / plain.traversal_time, rel=1e-5)


# ---------------------------------------------------------------------------
# Guidance (Sec. 4)
# ---------------------------------------------------------------------------
def test_guidance_circle_passes_through_the_target_tangent_to_the_heading():
    rng = np.random.default_rng(4)
    for _ in range(200):
        x, y, th = rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi)
        xt, yt = x + rng.uniform(-1, 1), y + rng.uniform(-1, 1)
        k, xd, yd = circle_curvature(x, y, th, xt, yt)
        if abs(k) < 1e-9:
            continue
        # centre on the left normal at distance 1/k: the circle is tangent to the heading
        cx, cy = x - math.sin(th) / k, y + math.cos(th) / k
        assert math.hypot(x - cx, y - cy) == pytest.approx(abs(1 / k), rel=1e-12)
        assert math.hypot(xt - cx, yt - cy) == pytest.approx(abs(1 / k), rel=1e-9)
        assert (x - cx) * math.cos(th) + (y - cy) * math.sin(th) == pytest.approx(0, abs=1e-12)
        assert math.hypot(xd, yd) == pytest.approx(math.hypot(xt - x, yt - y), rel=1e-12)
    # a target straight ahead gives a straight line, one to the left a left turn
    assert circle_curvature(0, 0, 0, 1, 0)[0] == 0.0
    assert circle_curvature(0, 0, 0, 0.0, 0.2)[0] == pytest.approx(10.0)


@pytest.mark.parametrize("mode", ["general", "paper"])
def test_guidance_converges_to_a_straight_course_from_a_lateral_offset(mode):
    problem = block_problem(0.0, 0.0, 0.5, 0.4, course=Line(4.0))
    run = simulate(problem, "plan", start_pose=(0.0, 0.1, 0.0), guidance=mode, lookahead=0.3)
    d = run.cross_track
    assert d[0] == pytest.approx(0.1, abs=1e-12)  # starts 0.1 m left of the course
    assert abs(d[-1]) < 1e-3
    far = run.s > 2.0
    assert np.max(np.abs(d[far])) < 2e-3
    # the distance to the course shrinks steadily until the robot first crosses it, and
    # it overshoots by less than a tenth of the offset
    cross = int(np.argmax(d < 0))
    assert cross > 0 and np.all(np.diff(d[: cross + 1]) <= 0)
    assert d.min() > -0.01


@pytest.fixture(scope="module")
def scheduled_plan_run():
    """The plan controller on paper_sine with a speed-scheduled look-ahead, and its plans."""
    from slipplan.tracking import tracked_plans

    paper_sine = load_problem(ROOT / "problems" / "paper_sine.toml")
    problem = paper_sine.replace(
        tracking=dataclasses.replace(paper_sine.tracking, lookahead=0.07, lookahead_gain=1.9)
    )
    plans = tracked_plans(problem)
    return plans, simulate(problem, "plan", plans=plans)


def test_speed_scheduled_lookahead_follows_l0_plus_c_v2(paper_sine, scheduled_plan_run):
    # The paper's methods schedule L on the measured speed ...
    run = simulate(paper_sine, "greedy", lookahead=0.07, lookahead_gain=1.9, stop_time=8.0)
    np.testing.assert_allclose(run.lookahead, 0.07 + 1.9 * run.v**2, rtol=1e-12)
    # ... the plan controller on the planned speed its driven path was predicted with
    # (that of the plans one prediction before, averaged over one look-ahead), which
    # follows the measured one.
    plans, run = scheduled_plan_run
    scheduled = np.array([plans.lookahead_speed(s) for s in run.s])
    np.testing.assert_allclose(run.lookahead, 0.07 + 1.9 * scheduled**2, rtol=1e-12)
    assert np.max(np.abs(scheduled - run.v)) <= 0.25 * np.max(run.v)
    assert np.median(np.abs(scheduled - run.v)) <= 0.05 * np.max(run.v)


def test_speed_scheduled_lookahead_plan_does_not_slip(scheduled_plan_run):
    # With the native backend the block used to creep in the final braking (peak
    # utilisation 1.004) while the driven path was resampled onto a 5 mm grid; on the
    # dry run's own samples it holds (0.998). The prediction still stops before it has
    # converged (more predictions move the plan from 10.44 s to 10.12 s).
    _, run = scheduled_plan_run
    m = run.metrics()
    assert m["slip_events"] == 0
    assert m["max_friction_utilisation"] <= 1.0


# ---------------------------------------------------------------------------
# Limiter (Sec. 5)
# ---------------------------------------------------------------------------
def test_limiter_bounds_are_eq25_intersected_over_objects():
    problem = block_problem(0.05, 0.1, 0.1)
    two = problem.replace(
        objects=problem.objects
        + (CarriedObject(name="cup", position=(-0.1, -0.05), mu_static=0.08),)
    )
    lim = Limiter(two, epsilon=0.0, d_negative="paper", horizon=0.05)
    k, dk, v = 2.0, 1.5, 0.3
    b = lim.bounds(k, dk, v)
    each = [
        sm.slip_free_accel_bounds(k, dk, v, o.position[0], o.position[1], o.mu_static, G)
        for o in two.objects
    ]
    assert b.feasible
    assert b.dvdt_max == pytest.approx(min(float(e.dvdt_max) for e in each))
    assert b.dvdt_min == pytest.approx(max(float(e.dvdt_min) for e in each))
    # at the bounds the binding object is exactly at its friction limit
    for a in (b.dvdt_max, b.dvdt_min):
        util = max(
            np.linalg.norm(sm.rigid_acceleration(a, v, k * v, dk * v + k * a, *o.position))
            / (o.mu_static * G)
            for o in two.objects
        )
        assert util == pytest.approx(1.0, rel=1e-9)
    # Eq. 27 with epsilon
    lim = Limiter(two, epsilon=0.1, d_negative="paper", horizon=0.05)
    assert lim.clamp(10.0, b) == pytest.approx(b.dvdt_max - 0.1)
    assert lim.clamp(-10.0, b) == pytest.approx(b.dvdt_min + 0.1)
    assert lim.clamp(0.5 * (b.dvdt_max + b.dvdt_min), b) == 0.5 * (b.dvdt_max + b.dvdt_min)


def test_limiter_d_negative_paper_and_least_slip():
    problem = block_problem(0.05, 0.1, 0.05)
    k, dk, v = 4.0, 0.0, 0.5  # centripetal 1.0 m/s^2 >> mu g = 0.49: D < 0
    paper = Limiter(problem, 0.1, "paper", 0.05).bounds(k, dk, v)
    assert not paper.feasible and paper.discriminant < 0
    assert paper.dvdt_max == PAPER_INDETERMINATE_ACCEL == 1.0
    least = Limiter(problem, 0.1, "least_slip", 0.05)
    b = least.bounds(k, dk, v)
    e = sm.slip_free_accel_bounds(k, dk, v, 0.05, 0.1, 0.05, G)
    assert least.clamp(0.7, b) == pytest.approx(float(e.least_slip))  # -B/A, no epsilon
    grid = np.linspace(-2, 2, 4001)
    norms = np.linalg.norm(sm.rigid_acceleration(grid, v, k * v, k * grid, 0.05, 0.1), axis=-1)
    assert float(e.least_slip) == pytest.approx(grid[np.argmin(norms)], abs=1e-3)


def test_d_negative_events_are_contiguous_intervals(paper_sine):
    run = simulate(paper_sine, "greedy", limiter=False, stop_time=8.0)
    m = run.metrics()
    flags = run.d_negative
    starts = np.count_nonzero(flags[1:] & ~flags[:-1]) + int(flags[0])
    assert m["d_negative_events"] == starts == len(m["d_negative_intervals_s"]) >= 1
    for a, b in m["d_negative_intervals_s"]:
        inside = (run.t >= a) & (run.t <= b)
        assert np.all(run.discriminant[inside] < 0)


def test_rotational_accel_bounds_match_the_yaw_acceleration():
    rng = np.random.default_rng(2)
    for _ in range(100):
        k, dk, v, lim = rng.uniform(-3, 3), rng.uniform(-5, 5), rng.uniform(0, 1), 2.0
        lo, hi = sm.rotational_accel_bounds(k, dk, v, lim)
        for a in (float(lo), float(hi)):
            assert abs(dk * v + k * a) == pytest.approx(lim, rel=1e-9)
    lo, hi = sm.rotational_accel_bounds(0.0, 10.0, 1.0, 2.0)
    assert lo > hi  # straight, but the curvature changes too fast: nothing helps


# ---------------------------------------------------------------------------
# Runs: closed courses, time limit, noise, settings
# ---------------------------------------------------------------------------
def test_closed_course_laps_and_json(bundled_plans):
    problem = load_problem(ROOT / "problems" / "paper_round.toml")
    run = simulate(problem, "plan", laps=1, plans=bundled_plans("paper_round"))
    m = run.metrics()
    assert m["laps"] == 1 and len(m["lap_times_s"]) == 1
    assert m["completion_time_s"] == pytest.approx(m["lap_times_s"][0])
    # one standing-start lap: compared with the nominal standing-start plan
    assert m["completion_time_s"] <= PLAN_TIME_RATIO * m["reference_time_s"]
    assert abs(m["completion_time_s"] / m["tracked_time_s"] - 1) <= PLAN_TRACKED_TOLERANCE
    assert run.s[-1] >= problem.course.length - 0.05
    json.dumps(m, allow_nan=False)


def test_run_that_runs_out_of_time_is_not_complete(paper_sine):
    run = simulate(paper_sine, "greedy", time_limit=5.0)
    m = run.metrics()
    assert m["completed"] is False and m["completion_time_s"] is None
    assert m["end"] == "time_limit" and run.t[-1] == pytest.approx(5.0)


def test_noise_is_seeded(paper_sine, bundled_plans):
    # The tracked plans do not depend on the noise (the driven path is predicted without).
    plans = bundled_plans("paper_sine")
    a = simulate(paper_sine, "plan", pose_noise=0.002, heading_noise=0.005, seed=3, plans=plans)
    b = simulate(paper_sine, "plan", pose_noise=0.002, heading_noise=0.005, seed=3, plans=plans)
    c = simulate(paper_sine, "plan", pose_noise=0.002, heading_noise=0.005, seed=4, plans=plans)
    np.testing.assert_array_equal(a.x, b.x)
    assert not np.array_equal(a.x, c.x)
    quiet = simulate(paper_sine, "plan", plans=plans)
    assert a.metrics()["rms_cross_track_m"] > quiet.metrics()["rms_cross_track_m"]


def test_bad_settings_name_the_key(paper_sine):
    with pytest.raises(ProblemError, match=r"tracking\.lookahed.*unknown key"):
        simulate(paper_sine, "plan", lookahed=0.2)
    with pytest.raises(ProblemError, match=r"tracking\.control_period.*must be.*-0\.01"):
        simulate(paper_sine, "plan", control_period=-0.01)
    with pytest.raises(ProblemError, match=r"lookahead.*must be.*nan"):
        simulate(paper_sine, "plan", lookahead=float("nan"))
    with pytest.raises(ProblemError, match=r"laps.*closed course"):
        simulate(paper_sine, "plan", laps=2)
    with pytest.raises(ProblemError, match=r"controller.*'fast'"):
        simulate(paper_sine, "fast")
    with pytest.raises(ProblemError, match=r"tracking\.sim_step.*whole number"):
        simulate(paper_sine, "plan", sim_step=0.003)


def test_tracking_keys_in_a_file(write_problem):
    from conftest import BASE

    p = load_problem(
        write_problem(
            BASE + "[tracking]\nplan_friction_margin = 1.3\n"
            "curvature_accel = 0.5\nplan_epsilon = 0.0\n"
        )
    )
    assert p.tracking.plan_friction_margin == 1.3 and p.tracking.curvature_accel == 0.5
    with pytest.raises(ProblemError, match=r"tracking\.plan_friction_margin.*>= 1"):
        load_problem(write_problem(BASE + "[tracking]\nplan_friction_margin = 0.9\n"))
    assert TrackingSettings().control_period == 0.01


def test_friction_scale_by_object(write_problem):
    """``[tracking] friction_scale`` as a table by object name: a wet glass among dry
    cups. The glass's contacts are scaled and the cup's are not (the greedy ramp's
    0.03 m/s^2 is above the glass's 0.2 * 0.01 * g = 0.020 m/s^2 and below the cup's 2.9
    m/s^2; scaled both, the cup's 0.029 m/s^2 is under it too); naming every object
    with one number is that number; a name that is not an object's, or a bad value, is
    refused naming the key and the value."""
    from conftest import BASE

    two = BASE + '[[objects]]\nname = "glass"\nposition = [0.0, -0.05]\nmu_static = 0.2\n'
    p = load_problem(write_problem(two + "[tracking]\nfriction_scale = {glass = 0.01}\n"))
    assert p.tracking.friction_scale == {"glass": 0.01}
    cup, glass = p.objects
    wet = p.with_friction_scale(p.tracking.friction_scale).objects
    assert wet[0] is cup
    assert (wet[1].mu_static, wet[1].mu_kinetic) == (0.01 * 0.2, 0.01 * glass.mu_kinetic)
    run = simulate(p, "greedy", time_limit=2.0)
    assert run.objects[0].slip_intervals == () and run.objects[1].slip_intervals
    both = {"friction_scale": 0.01, "time_limit": 2.0}
    every = simulate(p, "greedy", **both)
    named = simulate(p, "greedy", **{**both, "friction_scale": {"cup": 0.01, "glass": 0.01}})
    assert every.objects[0].slip_intervals  # the cup slides too, scaled both
    np.testing.assert_array_equal(every.v, named.v)
    drop = ("wall_time_s",)
    assert {k: v for k, v in every.metrics().items() if k not in drop} == {
        k: v for k, v in named.metrics().items() if k not in drop
    }
    for text, pattern in [
        ("{wine = 0.5}", r"tracking\.friction_scale\.wine: no object named 'wine'.*wine = 0\.5"),
        ("{glass = -0.5}", r"tracking\.friction_scale\.glass: must be >= 0\.001.*-0\.5"),
        ("{glass = nan}", r"tracking\.friction_scale\.glass: must be a finite number.*nan"),
        ("{glass = true}", r"tracking\.friction_scale\.glass: expected a number.*True"),
        ('"wet"', r"tracking\.friction_scale: expected a number or a table.*'wet'"),
    ]:
        with pytest.raises(ProblemError, match=pattern) as err:
            load_problem(write_problem(two + f"[tracking]\nfriction_scale = {text}\n"))
        assert "\n" not in str(err.value)
    with pytest.raises(ProblemError, match=r"tracking\.friction_scale\.wine: no object"):
        simulate(p, "greedy", friction_scale={"wine": 0.5})


def test_compare_runs_three_controllers_on_equal_terms(paper_sine):
    runs = compare(paper_sine)
    assert [r.controller for r in runs] == ["plan", "greedy", "curvature"]
    assert [r.limiter for r in runs] == [True, True, False]
    assert len({r.reference_time for r in runs}) == 1
    assert len({r.time_limit for r in runs}) == 1
    plan_run = runs[0]
    assert plan_run.completed and plan_run.metrics()["slip_events"] == 0


# ---------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------
def test_cli_simulate_writes_csv_plot_and_json(tmp_path, capsys):
    out = {k: tmp_path / f"run.{k}" for k in ("csv", "png", "json")}
    code = main(
        [
            "simulate",
            str(PAPER_SINE),
            "--controller",
            "greedy",
            "--limiter",
            "off",
            "--stop-time",
            "8.0",
            "--csv",
            str(out["csv"]),
            "--plot",
            str(out["png"]),
            "--json",
            str(out["json"]),
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "greedy (limiter off)" in printed and "slip event" in printed
    data = json.loads(out["json"].read_text())
    assert set(METRIC_KEYS) <= set(data)
    assert data["controller"] == "greedy" and data["completed"] is False
    assert 7.5 <= data["first_slip_time_s"] <= 7.9
    header = out["csv"].read_text().splitlines()[0].split(",")
    assert header[:3] == ["t_s", "x_m", "y_m"] and "state_block" in header
    assert out["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_compare_prints_a_table_and_writes_a_list(tmp_path, capsys):
    out = tmp_path / "cmp.json"
    code = main(["compare", str(PAPER_SINE), "--json", str(out)])
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].split()[:2] == ["load", "controller"]  # whether the load is intact first
    cells = [re.split(r"\s{2,}", ln) for ln in lines[2:5]]  # columns are 2+ spaces apart
    assert [c[1] for c in cells] == ["plan", "greedy", "curvature"]
    data = json.loads(out.read_text())
    assert [d["controller"] for d in data] == ["plan", "greedy", "curvature"]
    for d, ln in zip(data, lines[2:5], strict=True):
        assert set(METRIC_KEYS) <= set(d)
        assert ln.split()[0] == ("intact" if d["load_intact"] else "LOST")
        assert d["load_intact"] or ln.startswith(f"LOST {len(d['objects_lost'])}/")
    # the paper's greedy run loses the block: compare exits 5 (load lost), table written
    assert not data[1]["load_intact"] and code == 5


@pytest.mark.parametrize(
    "args,fragment",
    [
        (["--lookahead", "abc"], "--lookahead: expected a number (m), got 'abc'"),
        (["--lookahead", "-0.1"], "--lookahead: must be >= 0.0001 and <= 100 (m), got -0.1"),
        (
            ["--lookahead", "nan"],
            "--lookahead: must be a finite number >= 0.0001 and <= 100 (m), got nan",
        ),
        (["--lookahead", "0"], "--lookahead: must be >= 0.0001 and <= 100 (m), got 0.0"),
        (["--laps", "0"], "--laps: must be >= 1 and <= 1000 (laps), got 0"),
        (["--laps", "2"], "tracking.laps: laps only apply to a closed course"),
        (["--controller", "fast"], "--controller: invalid choice: 'fast'"),
        (["--limiter", "maybe"], "--limiter: invalid choice: 'maybe'"),
        (["--stop-time", "-3"], "--stop-time: must be > 0 and <= 1e+06 (s), got -3.0"),
        (["--stop-time", "3"], "tracking.stop_time: only the greedy controller"),
    ],
)
def test_cli_bad_options_exit_2_with_one_line_and_write_nothing(args, fragment, tmp_path, capsys):
    out = tmp_path / "run.json"
    code = main(["simulate", str(PAPER_SINE), "--json", str(out), *args])
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and fragment in err
    assert list(tmp_path.iterdir()) == []


def test_cli_missing_output_directory_and_bad_file(tmp_path, capsys):
    code = main(["compare", str(PAPER_SINE), "--json", str(tmp_path / "nope" / "c.json")])
    assert code == 2 and "--json" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text(PAPER_SINE.read_text().replace("lookahead = 0.1", "lookahead = -1.0"))
    code = main(["simulate", str(bad), "--json", str(tmp_path / "r.json")])
    err = capsys.readouterr().err
    assert code == 2 and "tracking.lookahead" in err and "-1.0" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


def test_public_api_exports_tracking():
    assert slipplan.simulate is simulate and slipplan.compare is compare
    assert slipplan.Run.__name__ == "Run"
    assert Path(slipplan.tracking.__file__).parent.name == "tracking"


def test_casadi_plan_tracks_like_the_toppra_plan(paper_sine):
    from slipplan.tracking import tracked_plans

    a = simulate(paper_sine, "plan", plans=tracked_plans(paper_sine, backend="toppra"))
    # CasADi's exact friction circles get the budget of TOPP-RA's inscribed polygons
    # (slipplan.tracking.tracked_plan.EXACT_CIRCLE_MARGIN).
    b_plans = tracked_plans(paper_sine, backend="casadi")
    assert b_plans.friction_margin == pytest.approx(1 / math.cos(math.pi / 64))
    b = simulate(paper_sine, "plan", plans=b_plans)
    assert b.reference_time <= a.reference_time * (1 + 1e-6)
    assert b.completion_time == pytest.approx(a.completion_time, rel=5e-3)
    assert a.metrics()["slip_events"] == b.metrics()["slip_events"] == 0


def test_speed_ramp_requests_the_greedy_acceleration():
    # greedy_ramp = "time": V_0d = a t, which a first-order servo follows at exactly a.
    # greedy_ramp = "speed": V_0d = V + a h with h = tau (the limiter's horizon, which
    # bounds the servo's peak acceleration), re-issued every dt from the measured speed:
    # the servo's mean acceleration is then a tau (1 - exp(-dt/tau)) / dt.
    obj = CarriedObject(name="box", position=(0.0, 0.0), mu_static=0.5)
    problem = Problem(course=Line(5.0), robot=Robot(0.3, 5.0), objects=(obj,))
    dt, tau, a = problem.tracking.control_period, problem.tracking.servo_time_constant, 0.2
    expected = {"time": a, "speed": a * tau * (1 - math.exp(-dt / tau)) / dt}
    for ramp, accel in expected.items():
        run = simulate(
            problem, "greedy", limiter=False, greedy_ramp=ramp, greedy_accel=a, stop_distance=4.0
        )
        window = (run.t > 1.0) & (run.t < 4.0)
        slope = np.polyfit(run.t[window], run.v[window], 1)[0]
        assert slope == pytest.approx(accel, rel=5e-3), ramp


def test_paper_round_speed_saturates_without_slip():
    # Sec. 6.3: with the file's settings (the ramp as a desired acceleration) the greedy
    # method goes round lap after lap, the speed saturates, and the block does not slip.
    problem = load_problem(ROOT / "problems" / "paper_round.toml")
    assert problem.tracking.greedy_ramp == "speed"
    run = simulate(problem, "greedy", laps=4)
    m = run.metrics()
    assert m["completed"] and m["slip_events"] == 0
    laps = m["lap_times_s"]
    assert abs(laps[-1] - laps[-2]) / laps[-1] < 0.01  # saturated: equal laps
    assert laps[0] > laps[1]  # the first lap starts from rest
