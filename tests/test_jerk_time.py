"""Jerk limits that hold in continuous time (slipplan.planning.jerk_profile, jerk_time).

What is checked here is what the plan exports, sampled every millisecond
(``Plan.sample``), against numbers computed here: the S-curve's closed form and Ruckig
for the traversal time on lines, finite differences of the sampled acceleration for
the jerk, a fine quadrature of the sampled speed and acceleration for the consistency
of ``s``, ``v`` and ``a``, and the objects' friction and tipping utilisations evaluated
by :mod:`slipplan.slipmodel` at the sampled ``s, v, a`` (not the planner's numbers).
"""

from __future__ import annotations

import numpy as np
import pytest
from test_jerk import scurve_time  # the S-curve closed form, written once

import slipplan
from slipplan import CarriedObject, Line, Problem, Robot
from slipplan import slipmodel as sm
from slipplan.planning.jerk_profile import reconstruct

G = 9.81
DT = 1e-3


def ruckig_time(D: float, v_m: float, a_m: float, j_m: float) -> float:
    ruckig = pytest.importorskip("ruckig")
    inp = ruckig.InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [D]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v_m], [a_m], [j_m]
    traj = ruckig.Trajectory(1)
    assert ruckig.Ruckig(1).calculate(inp, traj) == ruckig.Result.Working
    return float(traj.duration)


def line(D: float, v_m: float, mu: float, J: float) -> Problem:
    robot = Robot(tread=0.3, max_wheel_speed=50.0, max_speed=v_m, max_jerk=J)
    return Problem(course=Line(D), robot=robot,
                   objects=(CarriedObject(name="o", mu_static=mu, position=(0.0, 0.0)),))


def sampled(plan, dt: float = DT):
    t = np.arange(0.0, plan.traversal_time, dt)
    return t, plan.sample(t)


def check_time_domain(plan, J: float) -> None:
    """Jerk by finite differences of a, a continuous, and v, s consistent with a, v."""
    t, smp = sampled(plan)
    da = np.diff(smp.a)
    assert np.max(np.abs(da)) / DT <= 1.01 * J  # |da/dt| <= 1.01 J, and no step in a
    # the end is reached at rest with no acceleration left
    end = plan.sample(plan.traversal_time)
    assert abs(end.v) < 1e-9 and abs(end.a) < 1e-6 and abs(end.s - plan.s[-1]) < 1e-9
    assert abs(smp.a[0]) < 1e-12 and smp.v[0] == 0.0
    # v and s against a 64-point composite Simpson rule of a and v between samples
    sub = np.linspace(0.0, DT, 65)
    tt = np.minimum(t[:-1, None] + sub[None, :], plan.traversal_time)
    fine = plan.sample(tt)
    w = np.ones(65)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    w *= DT / 64 / 3
    np.testing.assert_allclose(np.diff(smp.v), fine.a @ w, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.diff(smp.s), fine.v @ w, rtol=0, atol=1e-9)


def test_on_200_random_lines_the_plan_is_never_faster_than_the_exact_optimum():
    rng = np.random.default_rng(23)
    worst = 0.0
    for _ in range(200):
        D = float(rng.uniform(0.2, 5.0))
        v_m = float(rng.uniform(0.3, 3.0))
        mu = float(rng.uniform(0.1, 0.6))
        J = float(rng.uniform(0.5, 20.0))
        ref = scurve_time(D, v_m, mu * G, J)
        assert ruckig_time(D, v_m, mu * G, J) == pytest.approx(ref, rel=1e-9)
        plan = slipplan.plan(line(D, v_m, mu, J))
        excess = plan.traversal_time / ref - 1.0
        assert -1e-9 <= excess <= 5e-3, (D, v_m, mu, J, excess)
        assert plan.peak_jerk <= J * (1 + 1e-9)
        worst = max(worst, excess)
    assert worst > 1e-5  # the discretisation is not exact: it costs some time


@pytest.mark.parametrize("D,v_m,mu,J", [(3.0, 1.0, 0.3, 2.0), (0.6, 0.8, 0.2, 2.0),
                                        (3.0, 5.0, 0.2, 0.7), (1.0, 0.5, 0.5, 40.0)])
def test_a_line_sampled_at_a_millisecond_keeps_the_jerk_and_is_consistent(D, v_m, mu, J):
    plan = slipplan.plan(line(D, v_m, mu, J))
    check_time_domain(plan, J)
    # the CSV's j_mps3 column is the derivative of a leaving each row, and its a column
    # the sampled acceleration there
    eps = 0.25 * float(np.min(np.diff(plan.t)))
    a0 = plan.sample(plan.t[:-1]).a
    a1 = plan.sample(plan.t[:-1] + eps).a
    np.testing.assert_allclose(plan.columns()["a_mps2"][:-1], a0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(plan.jerk[:-1], (a1 - a0) / eps, rtol=0, atol=1e-6 * J)
    assert np.all(np.abs(plan.jerk) <= J * (1 + 1e-9))


def test_the_profile_reproduces_the_grid_speeds_and_the_s_curve_ramp():
    # a jerk-J start from rest: s = J t^3 / 6, v = J t^2 / 2; the grid samples it
    J = 3.0
    t = np.linspace(0.0, 1.0, 41)
    s, v = J * t**3 / 6, J * t**2 / 2
    prof = reconstruct(s, np.concatenate([v[:-1], [v[-1]]]))
    # the first stage is the ramp from rest: exactly the S-curve's duration and jerk
    assert prof.h[0] == pytest.approx(t[1], rel=1e-12)
    assert prof.half_jerks[0][0] == pytest.approx(J, rel=1e-9)
    # every grid point is passed at its own arc length and speed
    ss, vv, _, _, _ = prof.at(prof.t)
    np.testing.assert_allclose(ss, s, rtol=0, atol=1e-12)
    np.testing.assert_allclose(vv, v, rtol=0, atol=1e-12)
    # and the constant-jerk ramp comes back with the times it was sampled at
    np.testing.assert_allclose(prof.t, t, rtol=0, atol=1e-6)


BUNDLED = ["paper_sine", "paper_sec62", "paper_round", "waiter_tray", "delivery_box_bottle",
           "warehouse_waypoints"]


@pytest.mark.parametrize("J", [0.5, 2.0, 10.0])
@pytest.mark.parametrize("name", BUNDLED)
def test_every_bundled_problem_keeps_jerk_friction_and_tipping_in_time(name, J):
    problem = slipplan.load_problem(f"problems/{name}.toml").with_robot(max_jerk=J)
    plan = slipplan.plan(problem, grid_points=250)
    t = np.arange(0.0, plan.traversal_time, DT)
    smp = plan.sample(t)
    if not plan.periodic:
        assert abs(smp.a[0]) < 1e-12
    assert np.max(np.abs(np.diff(smp.a))) / DT <= 1.01 * J
    # the loads, from slipmodel at the sampled s, v, a (nominal mu over the margin)
    pts = problem.course.evaluate(smp.s)
    margin = plan.friction_margin
    for obj in problem.objects:
        fr = sm.friction_utilisation(obj, pts.kappa, pts.dkappa, smp.v, smp.a, problem.g)
        assert np.max(fr) * margin <= 1 + 1e-6, obj.name
        if obj.can_tip:
            tip = sm.tipping_utilisation(obj, pts.kappa, pts.dkappa, smp.v, smp.a, problem.g)
            assert np.max(tip) * margin <= 1 + 1e-6, obj.name


def test_a_very_loose_jerk_limit_converges_to_the_jerk_free_plan():
    # the time-domain profile smooths the jerk-free plan's acceleration steps over a
    # stage, which costs O(stage) time: within 0.1 % at 4000 points
    base = slipplan.load_problem("problems/paper_sine.toml")
    free = slipplan.plan(base, grid_points=4000).traversal_time
    times = {}
    for J in (10.0, 1e4):
        plan = slipplan.plan(base.with_robot(max_jerk=J), grid_points=4000)
        assert plan.peak_jerk <= J * (1 + 1e-9)
        times[J] = plan.traversal_time
    assert free <= times[1e4] <= free * (1 + 1e-3)
    assert times[10.0] > times[1e4] + 1e-3 * free  # a real limit costs more


def test_the_peak_jerk_is_reported_labelled_and_drawn_against_its_limit(tmp_path):
    from slipplan.cli import main

    J = 2.0
    plan = slipplan.plan(line(3.0, 1.0, 0.3, J), grid_points=300)
    assert plan.peak_jerk == pytest.approx(np.max(np.abs(independent_peak(plan))), rel=1e-6)
    assert f"peak jerk {plan.peak_jerk:.4g} m/s^3 (limit 2)" in plan.summary()
    rec = plan.record()
    assert rec["peak_jerk_mps3"] == pytest.approx(plan.peak_jerk)
    assert rec["max_jerk_mps3"] == J and rec["jerk_solver"] == "barrier"
    # on a line the jerk binds wherever friction and speed do not: the ramps
    assert plan.binding_share()["jerk"] > 0.2
    out = tmp_path / "r.json"
    assert main(["plan", "problems/paper_sine.toml", "--max-jerk", "2", "--grid-points", "200",
                 "--json", str(out)]) == 0
    import json

    assert json.loads(out.read_text())["peak_jerk_mps3"] <= 2.0 * (1 + 1e-9)
    pytest.importorskip("matplotlib")
    fig = plan.plot()
    jerk_axes = [ax for ax in fig.axes if ax.get_ylabel() == "jerk [m/s^3]"]
    assert len(jerk_axes) == 1
    levels = sorted({round(float(ln.get_ydata()[0]), 9) for ln in jerk_axes[0].lines
                     if len(set(np.ravel(ln.get_ydata()))) == 1})
    assert levels[0] == -J and levels[-1] == J  # the limit, drawn
    import matplotlib.pyplot as plt

    plt.close(fig)


def independent_peak(plan) -> np.ndarray:
    """Finite differences of the sampled acceleration every 0.1 ms."""
    t = np.arange(0.0, plan.traversal_time, 1e-4)
    return np.diff(plan.sample(t).a) / 1e-4
