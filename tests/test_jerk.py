"""Jerk-limited profiles: the constraints between stages.

Every number is checked against something computed here: the S-curve's closed form,
the jerk re-evaluated from the plan's own speeds and accelerations, and the jerk-free
optimum.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import slipplan
from slipplan import CarriedObject, Line, Problem, ProblemError, Robot, Sine
from slipplan.cli import main

G = 9.81


def scurve_time(D: float, v_m: float, a_m: float, j_m: float) -> float:
    """Rest-to-rest time over distance D with speed, acceleration and jerk limits.

    The seven-phase S-curve (physics.md): the accelerating half takes
    ``T_a(v) = v/a_m + a_m/j_m`` if ``v j_m >= a_m^2`` else ``2 sqrt(v/j_m)`` to reach v
    and covers ``v T_a / 2``; cruise at v_m if there is room, else the peak speed solves
    ``v T_a(v) = D``.
    """

    def t_acc(v: float) -> float:
        return v / a_m + a_m / j_m if v * j_m >= a_m * a_m else 2.0 * math.sqrt(v / j_m)

    if v_m * t_acc(v_m) <= D:
        return 2.0 * t_acc(v_m) + (D - v_m * t_acc(v_m)) / v_m
    lo, hi = 0.0, v_m
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if mid * t_acc(mid) < D else (lo, mid)
    return 2.0 * t_acc(lo)


def line_problem(jerk: float, v_max: float = 0.8, mu: float = 0.2, length: float = 3.0):
    robot = Robot(tread=0.3, max_wheel_speed=5.0, max_speed=v_max, max_jerk=jerk)
    obj = CarriedObject(name="o", mu_static=mu, position=(0.0, 0.0))
    return Problem(course=Line(length), robot=robot, objects=(obj,))


def independent_jerk(plan, dt: float = 1e-3) -> np.ndarray:
    """The path jerk from the plan's exported acceleration alone: finite differences of
    ``Plan.sample(t).a`` every ``dt`` (over the lap's seam too on a periodic plan). The
    acceleration is piecewise linear in time, so a difference is a mean of the jerk
    over its interval: its largest magnitude is at most the profile's peak jerk."""
    T = plan.traversal_time
    t = np.append(np.arange(0.0, T, dt), T)
    a = plan.sample(t).a
    j = np.diff(a) / np.diff(t)
    if plan.periodic:
        j = np.append(j, (plan.sample(dt).a - plan.sample(T - dt).a) / (2 * dt))
    return j


def discrete_stage_accel(plan) -> np.ndarray:
    """The grid's stage accelerations ``(v_{i+1}^2 - v_i^2) / (2 Delta_i)``, m/s^2."""
    return np.diff(plan.v**2) / (2.0 * np.diff(plan.s))


@pytest.mark.parametrize("v_max,length", [(0.8, 3.0), (0.8, 0.6), (5.0, 3.0)],
                         ids=["cruise", "short", "no-cruise"])
def test_straight_line_matches_the_s_curve(v_max, length):
    mu, J = 0.2, 2.0
    ref = scurve_time(length, v_max, mu * G, J)
    errors = []
    for n in (201, 801):
        plan = slipplan.plan(line_problem(J, v_max, mu, length), grid_points=n)
        errors.append(plan.traversal_time / ref - 1.0)
    # never faster than the closed form (the plan is a profile that keeps the limits in
    # time), within 0.3 % at 200 and 800 stages
    assert min(errors) >= -1e-9
    assert max(errors) < 3e-3


def test_limit_holds_at_every_sample_recomputed_from_v_and_a():
    J = 1.5
    p = slipplan.load_problem("problems/paper_sine.toml").with_robot(max_jerk=J)
    plan = slipplan.plan(p, grid_points=600)
    assert plan.backend == "native"  # the default imposes jerk limits
    assert plan.solution.jerk_solver == "barrier"
    j = independent_jerk(plan)
    assert np.max(np.abs(j)) <= J * (1 + 1e-9)
    assert np.max(np.abs(plan.jerk)) <= J * (1 + 1e-9)
    assert np.max(np.abs(j)) > 0.9 * J  # the limit binds somewhere
    assert "jerk" in plan.binding_share()
    # the friction circles still hold
    assert plan.max_friction_utilisation <= 1 + 1e-4


def test_wheel_jerk_limit_holds_recomputed_from_the_wheel_speeds():
    Jw = 1.0
    p = slipplan.load_problem("problems/paper_sine.toml").with_robot(max_wheel_jerk=Jw)
    plan = slipplan.plan(p, grid_points=500)
    b = 0.5 * p.robot.tread
    mid = p.course.evaluate(0.5 * (plan.s[:-1] + plan.s[1:]))
    v2_mid = 0.5 * (plan.v[:-1] ** 2 + plan.v[1:] ** 2)
    # the wheel-jerk limit is the discretised problem's (docs/jerk.md): between stage
    # midpoints, from the grid's stage accelerations
    a = discrete_stage_accel(plan)
    half = np.diff(plan.s) / (plan.v[:-1] + plan.v[1:])
    for sign in (1.0, -1.0):
        aw = a * (1 + sign * b * mid.kappa) + sign * b * mid.dkappa * v2_mid
        jw = np.diff(aw) / (half[:-1] + half[1:])
        jw = np.concatenate([[aw[0] / half[0]], jw, [-aw[-1] / half[-1]]])
        assert np.max(np.abs(jw)) <= Jw * (1 + 1e-4)


def test_traversal_time_converges_to_the_jerk_free_optimum():
    base = slipplan.load_problem("problems/paper_sine.toml")
    free = slipplan.plan(base, "casadi", grid_points=300).traversal_time
    times = [slipplan.plan(base.with_robot(max_jerk=J), grid_points=300).traversal_time
             for J in (0.5, 2.0, 8.0, 64.0)]
    assert all(t >= free * (1 - 1e-6) for t in times)
    assert all(a >= b - 1e-9 for a, b in zip(times, times[1:], strict=False))  # monotone
    assert times[-1] / free - 1 < 5e-3
    assert times[0] / free - 1 > 1e-2  # a tight limit really costs time


def test_csv_gains_the_jerk_column_only_with_a_limit(tmp_path, capsys):
    path = "problems/paper_sine.toml"
    out = tmp_path / "j.csv"
    assert main(["plan", path, "--grid-points", "300", "--max-jerk", "1.5",
                 "--csv", str(out)]) == 0
    header = out.read_text().splitlines()[0].split(",")
    assert header[11] == "j_mps3"
    rows = np.loadtxt(out, delimiter=",", skiprows=1, usecols=range(12))
    assert np.max(np.abs(rows[:, 11])) <= 1.5 * (1 + 1e-6)
    # the a column is continuous (no step between rows beyond the jerk limit)
    t, a = rows[:, 0], rows[:, 7]
    assert np.max(np.abs(np.diff(a))) <= 1.5 * np.max(np.diff(t)) * (1 + 1e-6)
    plain = tmp_path / "p.csv"
    assert main(["plan", path, "--grid-points", "300", "--csv", str(plain)]) == 0
    assert "j_mps3" not in plain.read_text().splitlines()[0]


@pytest.mark.parametrize("value", ["0", "-1", "nan"])
def test_bad_jerk_values_are_refused(value, tmp_path, capsys):
    out = tmp_path / "x.csv"
    code = main(["plan", "problems/paper_sine.toml", "--max-jerk", value, "--csv", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "--max-jerk" in err
    assert not out.exists()
    with pytest.raises(ProblemError, match=r"robot\.max_jerk.*m/s\^3"):
        Robot(tread=0.3, max_wheel_speed=1.0, max_jerk=float(value))


@pytest.mark.parametrize("backend", ["toppra"])
def test_backends_that_cannot_impose_jerk_refuse_it(backend):
    p = line_problem(2.0)
    with pytest.raises(ProblemError, match=rf"robot\.max_jerk.*{backend} backend cannot"):
        slipplan.plan(p, backend)


def test_without_jerk_limits_the_default_is_native():
    plan = slipplan.plan(line_problem(math.inf), grid_points=101)
    assert plan.backend == "native"


def test_jerk_limited_start_and_stop_at_a_curvature_jump():
    from slipplan import ArcSegment, LineSegment, Segments

    course = Segments([LineSegment(1.0), ArcSegment(0.8, 1.2), LineSegment(1.0)])
    robot = Robot(tread=0.3, max_wheel_speed=2.0, max_jerk=1.0)
    obj = CarriedObject(name="cup", mu_static=0.3, position=(0.1, 0.05))
    plan = slipplan.plan(Problem(course=course, robot=robot, objects=(obj,)), grid_points=400,
                         curvature_jump="stop")
    assert len(plan.stops) == 2
    j = independent_jerk(plan)
    assert np.max(np.abs(j)) <= 1.0 * (1 + 1e-9)
    # at each stop the robot is at rest with no acceleration
    for s_stop in plan.stops:
        t_stop = float(np.interp(s_stop, plan.s, plan.t))
        at = plan.sample(t_stop)
        assert abs(at.v) < 1e-12 and abs(at.a) < 1e-12


def test_periodic_lap_with_a_jerk_limit():
    from slipplan import Waypoints

    course = Waypoints([[0, 0], [2, 0], [2, 1.5], [0, 1.5]], closed=True)
    robot = Robot(tread=0.3, max_wheel_speed=1.5, max_jerk=1.0)
    obj = CarriedObject(name="cup", mu_static=0.3, position=(0.05, 0.0))
    p = Problem(course=course, robot=robot, objects=(obj,))
    plan = slipplan.plan(p, grid_points=300)
    assert plan.periodic
    assert np.max(np.abs(independent_jerk(plan))) <= 1.0 * (1 + 1e-9)
    # the acceleration closes over the seam
    assert plan.sample(0.0).a == pytest.approx(plan.sample(plan.traversal_time).a, abs=1e-9)


def test_sine_course_is_jerk_limited_with_both_limits():
    robot = Robot(tread=0.3, max_wheel_speed=1.0, max_jerk=2.0, max_wheel_jerk=2.5)
    obj = CarriedObject(name="cup", mu_static=0.1, position=(0.05, 0.05))
    p = Problem(course=Sine(0.2, 4.19, 2.0), robot=robot, objects=(obj,))
    plan = slipplan.plan(p, grid_points=300)
    assert np.max(np.abs(independent_jerk(plan))) <= 2.0 * (1 + 1e-9)


def _servo_overshoot(mean, ref_start, ref_end, h, tau) -> float:
    """Largest |servo acceleration - plan acceleration| at both ends of every period, m/s^2.

    A first-order servo (time constant tau) whose command is held for a period h and
    chosen to reach the period's end speed (the plan controller's inversion) accelerates
    at ``r * mean`` at the period's start, ``r = h / (tau (1 - exp(-h/tau)))``, decaying
    to ``r * mean * exp(-h/tau)`` at its end; ``mean`` is the period's speed change / h.
    """
    h = np.asarray(h, dtype=float)
    r = h / (tau * (1.0 - np.exp(-h / tau)))
    start = r * mean
    end = start * np.exp(-h / tau)
    return float(np.max(np.maximum(np.abs(start - ref_start), np.abs(end - ref_end))))


def _stage_accel(plan, s, side: int) -> np.ndarray:
    """The plan's stage acceleration just after (side > 0) or before ``s``, m/s^2."""
    i = np.searchsorted(plan.s, s, side="right" if side > 0 else "left") - 1
    return plan.a[np.clip(i, 0, len(plan.s) - 2)]


def test_jerk_limit_lowers_the_servo_acceleration_overshoot_of_plan_and_tracked_run():
    from slipplan.tracking import simulate, tracked_plans

    out = {}
    for jerk in (math.inf, 2.0):
        p = line_problem(jerk)
        tau, h = p.tracking.servo_time_constant, p.tracking.control_period
        plan = slipplan.plan(p)
        # the plan: the inverted servo driven at every control instant of the plan's time
        t = np.append(np.arange(0.0, plan.traversal_time, h), plan.traversal_time)
        v = plan.sample(t).v
        a_start = plan.sample(np.minimum(t[:-1] + 1e-9, plan.traversal_time)).a
        a_end = plan.sample(t[1:] - 1e-9).a
        on_plan = _servo_overshoot(np.diff(v) / np.diff(t), a_start, a_end, np.diff(t), tau)
        # the tracked run: the servo's acceleration from the run's own speeds, against
        # the tracked plan's acceleration where the robot is
        plans = tracked_plans(p)
        run = simulate(p, "plan", plans=plans)
        assert run.metrics()["slip_events"] == 0
        sigma = np.array([plans.plan_at(float(s), p.course.length)[1] for s in run.s])
        moving = run.v[1:] > 0.02  # leave out the completion test's creep at rest
        in_run = _servo_overshoot(
            (np.diff(run.v) / h)[moving], _stage_accel(plans.first, sigma[:-1], 1)[moving],
            _stage_accel(plans.first, sigma[1:], -1)[moving], h, tau,
        )
        out[jerk] = (on_plan, in_run)
    free, limited = out[math.inf], out[2.0]
    # jerk-free, the plan's acceleration jumps by the friction budget's order (mu g =
    # 1.96 m/s^2) within one period; jerk-limited by at most J h plus the ripple
    assert free[0] > 1.0 and free[1] > 1.0
    assert limited[0] < 0.5 * free[0] and limited[1] < 0.5 * free[1]


@pytest.mark.parametrize("excess", [5e-5, 5e-4, 5e-3])
def test_a_jerk_a_solver_tolerance_over_the_limit_is_scaled_within_it(excess):
    """A profile whose jerk exceeds its limit by a solver's tolerance (IPOPT on
    waiter_tray at max_jerk 2 came back 1.2e-4 over) is scaled, ``v^2 -> f v^2``, until
    the jerk, re-evaluated here from v and a, is within the limit, at the cost of ``1 -
    sqrt f`` of the time; beyond SCALE_EXCESS (1e-3) it is left to the check."""
    import dataclasses

    from slipplan.planning import SCALE_EXCESS, _hold_rates
    from slipplan.planning.discretisation import discretise
    from slipplan.planning.native_backend import NativeBackend, NativeOptions
    from slipplan.planning.result import build_plan

    J = 1.0
    problem = line_problem(J, v_max=5.0)
    disc = discretise(problem.with_plan(grid_points=200))
    solution = NativeBackend().solve(disc, v2_start=0.0, v2_end=0.0, periodic=False,
                                     options=NativeOptions())
    grid = build_plan(problem, disc, solution, backend="native", periodic=False)
    peak = np.max(np.abs(grid_jerk(grid))) / J
    g = ((1.0 + excess) / peak) ** (2.0 / 3.0)  # the jerk scales as (v^2)^1.5
    over = dataclasses.replace(solution, v2=solution.v2 * g)
    sol, interior, _ = _hold_rates(disc, over, 0.0, 0.0, False, (1.0, 0, 0.0), None)
    if excess > SCALE_EXCESS:
        assert sol is over  # left as it was: the plan's check refuses it
        return
    held = build_plan(problem, disc, sol, backend="native", periodic=False)
    jerk = np.max(np.abs(grid_jerk(held))) / J
    assert 1.0 - 1e-6 <= jerk <= 1.0
    f = sol.v2[1:-1] / over.v2[1:-1]  # at rest at both ends
    np.testing.assert_allclose(f, f[0], rtol=1e-12)
    v = np.sqrt(over.v2)
    T_over = np.sum(2 * np.diff(disc.s) / (v[:-1] + v[1:]))
    assert held.traversal_time == pytest.approx(T_over / math.sqrt(f[0]), rel=1e-9)
    assert interior[0] == pytest.approx(math.sqrt(f[0]))


def grid_jerk(plan) -> np.ndarray:
    """The discrete path jerk of a grid plan (``build_plan`` without a time-domain
    profile) from its s, v and a alone, between stage midpoints."""
    s, v, a = plan.s, plan.v, plan.a[:-1]
    half = np.diff(s) / (v[:-1] + v[1:])
    j = np.zeros(len(s))
    j[1:-1] = np.diff(a) / (half[:-1] + half[1:])
    if v[0] == 0:
        j[0] = a[0] / half[0]
    if v[-1] == 0:
        j[-1] = -a[-1] / half[-1]
    return j
