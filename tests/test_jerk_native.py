"""The native backend's jerk path (elastic barrier method) against CasADi, and its fallbacks.

Every number is checked against something independent: IPOPT's optimum of the same
discretisation, the jerk re-evaluated from the plan's own speeds and accelerations, and
finite differences of the compiled barrier function.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from test_jerk import discrete_stage_accel, independent_jerk, line_problem

import slipplan
from slipplan import CarriedObject, Problem, Robot, Waypoints
from slipplan.errors import SolverError
from slipplan.planning import barrier
from slipplan.planning.discretisation import discretise


@pytest.mark.parametrize(
    "name,keys,n",
    [
        ("paper_sine", {"max_jerk": 1.5}, 400),
        ("delivery_box_bottle", {"max_jerk": 2.0}, 300),
        ("warehouse_waypoints", {"max_jerk": 1.0, "max_wheel_jerk": 1.5}, 300),
    ],
)
def test_native_reaches_the_ipopt_optimum(name, keys, n):
    p = slipplan.load_problem(f"problems/{name}.toml").with_robot(**keys).with_plan(grid_points=n)
    plan = slipplan.plan(p)
    assert plan.backend == "native" and plan.solution.jerk_solver == "barrier"
    # IPOPT started from the native plan (it does not converge from the jerk-free
    # optimum on the grid graded next to the rest ends): the same local optimum, through
    # the same rounds of the time-domain check, within 0.1 % (the cross-check's tolerance)
    ref = slipplan.plan(p, "casadi", warm_start=plan)
    assert plan.traversal_time == pytest.approx(ref.traversal_time, rel=1e-3)
    if "max_jerk" in keys:
        j = independent_jerk(plan)
        assert np.max(np.abs(j)) <= keys["max_jerk"] * (1 + 1e-9)


def test_a_periodic_lap_and_a_moving_start_are_handed_to_casadi():
    course = Waypoints([[0, 0], [2, 0], [2, 1.5], [0, 1.5]], closed=True)
    robot = Robot(tread=0.3, max_wheel_speed=1.5, max_jerk=1.0)
    obj = CarriedObject(name="cup", mu_static=0.3, position=(0.05, 0.0))
    lap = slipplan.plan(Problem(course=course, robot=robot, objects=(obj,)), grid_points=200)
    assert lap.backend == "native" and lap.periodic
    assert lap.solution.jerk_solver == "casadi" and "periodic" in lap.solution.jerk_note
    moving = slipplan.plan(line_problem(2.0), grid_points=101, v_start=0.3)
    assert moving.solution.jerk_solver == "casadi" and "end speed" in moving.solution.jerk_note
    assert moving.v[0] == pytest.approx(0.3)
    assert "barrier" not in lap.timings and "barrier" not in moving.timings  # never ran


def test_a_barrier_solve_that_does_not_converge_falls_back_to_casadi(monkeypatch):
    def fail(*args, **kwargs):
        raise SolverError("no convergence (test)")

    monkeypatch.setattr(barrier, "solve_jerk_limited", fail)
    # from rest to rest the grid is graded next to both ends, where IPOPT does not
    # converge from the jerk-free optimum: the hand-over fails, and says so
    with pytest.raises(SolverError, match="handed the jerk-limited problem to IPOPT "
                       r"\(the barrier method did not converge .*which failed too"):
        slipplan.plan(line_problem(2.0), grid_points=101)
    # with a moving start (graded at the end only) the barrier is not tried and IPOPT
    # solves it; the plan says so
    plan = slipplan.plan(line_problem(2.0), grid_points=101, v_start=0.3)
    assert plan.solution.jerk_solver == "casadi" and "end speed" in plan.solution.jerk_note
    assert "IPOPT" in plan.summary()
    assert np.max(np.abs(independent_jerk(plan))) <= 2.0 * (1 + 3e-3)


def test_compiled_barrier_derivatives_match_finite_differences():
    from slipplan.planning import jerk_kernel as jk

    p = slipplan.load_problem("problems/paper_sine.toml")
    p = p.with_robot(max_jerk=1.5, max_wheel_jerk=2.0).with_plan(grid_points=40)
    disc = discretise(p)
    free_disc = dataclasses.replace(disc, rates=None)
    x_free = slipplan.plan(p.with_robot(max_jerk=np.inf, max_wheel_jerk=np.inf)).v ** 2
    assert len(x_free) == len(disc.s) and free_disc.rates is None
    x = 0.9 * x_free
    slack = barrier.elastic_slack(disc, x, 0.1)
    fixed = np.zeros(len(x), dtype=bool)
    fixed[[0, -1]] = True
    args = barrier._Terms(disc, fixed).kernel_args(True, True)
    n1, nq = len(x), slack.shape[0]
    g, H, C = np.empty(n1), np.empty((3, n1)), np.empty((3, n1))
    sgs, shs, shz = np.zeros((nq, n1)), np.ones((nq, n1)), np.zeros((nq, n1, 3))
    t, rho = 30.0, 100.0
    # no cone multipliers: the primal barrier's Hessian, the exact one of Phi_t
    jk.assemble(x, t, *args, g, H, C, rho, slack, sgs, shs, shz, np.zeros((0, n1 - 1)))
    # the full gradient in x: undo the slacks' Schur complement on g
    gx = g.copy()
    for i in range(n1):
        b = i - 1 if 1 <= i <= n1 - 2 else (0 if i == 0 else n1 - 3)
        gx[b : b + 3] += shz[:, i, :].T @ (sgs[:, i] / shs[:, i])
    gx[fixed] = 0.0
    rng = np.random.default_rng(1)
    dx = rng.normal(size=n1) * 1e-3 * x_free.max()
    dx[fixed] = 0.0
    ds = rng.normal(size=slack.shape) * 1e-3 * slack
    a = 1e-6
    change = jk.phi_change(x, dx, a, t, *args, rho, slack, ds)
    assert change / a == pytest.approx(gx @ dx + np.sum(sgs * ds), rel=1e-4)
    # the Newton step's second-order term: Phi(x + a d) - Phi(x) + a dec = a^2 dec / 2
    S, rhs, d = np.empty((3, n1)), np.empty(n1), np.empty(n1)
    assert jk._direction(H, C, S, g, rhs, d) == 0  # the exact Hessian, positive definite
    dec = -g @ d + np.sum(sgs**2 / shs)
    dsn = np.zeros_like(slack)
    for i in range(n1):
        b = i - 1 if 1 <= i <= n1 - 2 else (0 if i == 0 else n1 - 3)
        dsn[:, i] = -(sgs[:, i] + shz[:, i, :] @ d[b : b + 3]) / shs[:, i]
    a = 1e-4 * min(1.0, jk.max_step(x, d, *args[:6], args[10], args[11], 0.99))
    second = (jk.phi_change(x, d, a, t, *args, rho, slack, dsn) + a * dec) / (a * a)
    assert second == pytest.approx(dec / 2, rel=2e-2)


def _wheel_jerks(problem, plan) -> np.ndarray:
    """Each wheel's discrete jerk at every sample, from the plan's s, v and the course (the
    wheel-jerk limit is the discretised problem's, docs/jerk.md)."""
    b = 0.5 * problem.robot.tread
    mid = problem.course.evaluate(0.5 * (plan.s[:-1] + plan.s[1:]))
    v2_mid = 0.5 * (plan.v[:-1] ** 2 + plan.v[1:] ** 2)
    a = discrete_stage_accel(plan)
    half = np.diff(plan.s) / (plan.v[:-1] + plan.v[1:])
    out = []
    for sign in (1.0, -1.0):
        aw = a * (1 + sign * b * mid.kappa) + sign * b * mid.dkappa * v2_mid
        jw = np.diff(aw) / (half[:-1] + half[1:])
        out.append(np.concatenate([[aw[0] / half[0]], jw, [-aw[-1] / half[-1]]]))
    return np.array(out)


def test_a_wheel_jerk_spike_is_solved_by_the_barrier_with_its_cone_multipliers(monkeypatch):
    # paper_sec62's clothoid entry (curvature rate 0 -> 20 1/m^2) under a wheel-jerk
    # limit forces the robot nearly to rest there; with the primal barrier's cone
    # weights (KAPPA = 0), steps to 0.99 of the boundary and the slacks priced at RHO
    # from the first centring, the elastic solve takes its centring cap here (the
    # plan would fall back to IPOPT: 200 s on the file's grid)
    keys = {"max_jerk": 1.0, "max_wheel_jerk": 1.5}
    p = slipplan.load_problem("problems/paper_sec62.toml").with_robot(**keys)
    p = p.with_plan(grid_points=400)
    disc = discretise(p)
    free = slipplan.plan(p.with_robot(max_jerk=np.inf, max_wheel_jerk=np.inf), check_interior=False)
    assert len(free.v) == len(disc.s)
    with monkeypatch.context() as m:
        m.setattr(barrier, "KAPPA", 0.0)
        m.setattr(barrier, "TO_BOUNDARY", 0.99)
        with pytest.raises(SolverError, match="a centring took more than"):
            barrier.solve_jerk_limited(disc, free.v**2)
    plan = slipplan.plan(p)
    assert plan.solution.jerk_solver == "barrier"
    assert plan.solution.newton_steps <= 2 * barrier.MAX_NEWTON
    ref = slipplan.plan(p, "casadi", warm_start=plan)
    assert plan.traversal_time == pytest.approx(ref.traversal_time, rel=1e-3)
    assert np.max(np.abs(independent_jerk(plan))) <= keys["max_jerk"] * (1 + 1e-9)
    assert np.max(np.abs(_wheel_jerks(p, plan))) <= keys["max_wheel_jerk"] * (1 + 1e-9)


def test_a_solve_that_does_not_converge_stops_within_one_centring_cap(monkeypatch):
    # a centring cap below what the first centring needs: the solve stops at the cap
    # (it used to run its 1000-step budget, seconds, before the fallback)
    p = slipplan.load_problem("problems/waiter_tray.toml").with_robot(max_jerk=0.5)
    disc = discretise(p.with_plan(grid_points=300))
    free = slipplan.plan(
        p.with_robot(max_jerk=np.inf).with_plan(grid_points=300), check_interior=False
    )
    monkeypatch.setattr(barrier, "FIRST_NEWTON", 20)
    with pytest.raises(SolverError, match="a centring took more than 20") as err:
        barrier.solve_jerk_limited(disc, free.v**2)
    steps = int(re.search(r"after (\d+) Newton steps", str(err.value)).group(1))
    assert steps == 20 < barrier.MAX_STEPS
    # the later centrings have their own cap (the first ends within FIRST_NEWTON)
    monkeypatch.setattr(barrier, "FIRST_NEWTON", 600)
    monkeypatch.setattr(barrier, "MAX_NEWTON", 1)
    with pytest.raises(SolverError, match="a centring took more than 1 Newton") as err:
        barrier.solve_jerk_limited(disc, free.v**2)
    steps = int(re.search(r"after (\d+) Newton steps", str(err.value)).group(1))
    assert 20 < steps <= 600 + 1


def test_waiter_tray_at_max_jerk_half_is_solved_natively():
    # jerk-free rates 1600 times the limit: the primal barrier's first centring crawled
    # along nearly active cones, and the plan fell back to IPOPT (33-41 s on the
    # file's grid); now the barrier solves it, on the file's grid and on coarse ones
    base = slipplan.load_problem("problems/waiter_tray.toml")
    plan = slipplan.plan(base.with_robot(max_jerk=0.5))
    assert plan.solution.jerk_solver == "barrier" and not plan.solution.jerk_note
    assert "barrier" in plan.timings and "ipopt" not in plan.timings
    assert np.max(np.abs(independent_jerk(plan))) <= 0.5 * (1 + 1e-9)
    # IPOPT on a coarse grid (6 s there): the same optimum within 1e-5
    coarse = base.with_robot(max_jerk=0.5).with_plan(grid_points=150)
    nat = slipplan.plan(coarse)
    ref = slipplan.plan(coarse, "casadi", warm_start=nat)
    assert nat.solution.jerk_solver == "barrier"
    assert nat.traversal_time == pytest.approx(ref.traversal_time, rel=1e-3)
    # the traversal time falls as the limit rises, towards the jerk-free optimum
    times = [nat.traversal_time] + [
        slipplan.plan(base.with_robot(max_jerk=j).with_plan(grid_points=150)).traversal_time
        for j in (0.6, 0.8, 1.2, 2.0, np.inf)
    ]
    assert np.all(np.diff(times) < 0), times


def test_a_blended_corner_at_a_tight_jerk_limit_is_solved_by_the_barrier():
    # delivery_box_bottle's corner blended by clothoids (the default) at max_jerk 0.5:
    # the clothoids' ends add jerk-free rate spikes of 2200 times the limit to the
    # graded rest ends', and the first centring took 306 Newton steps, over the 300
    # that later centrings get; the plan failed (IPOPT did not converge either)
    J = 0.5
    problem = slipplan.load_problem("problems/delivery_box_bottle.toml").with_robot(max_jerk=J)
    plan = slipplan.plan(problem)
    assert plan.blend.transitions and plan.solution.jerk_solver == "barrier"
    t = np.arange(0.0, plan.traversal_time, 1e-3)
    smp = plan.sample(t)
    assert abs(smp.a[0]) < 1e-12 and abs(smp.v[0]) < 1e-12
    assert np.max(np.abs(np.diff(smp.a))) / 1e-3 <= 1.01 * J
    # stopping at the corner instead costs time: blending is the faster plan
    stop = slipplan.plan(problem, curvature_jump="stop")
    assert plan.traversal_time < stop.traversal_time
