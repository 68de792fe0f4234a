"""The barrier method on the squared speeds: the jerk-limited optimum, against CasADi."""

from __future__ import annotations

import math

import numpy as np
import pytest

import slipplan
from slipplan import CarriedObject, Line, Problem, Robot
from slipplan import slipmodel as sm
from slipplan.planning.barrier import feasible_start, solve_barrier
from slipplan.planning.discretisation import discretise


def _solve(problem: Problem):
    disc = discretise(problem)
    # both plans of the same discretisation (the interior check would tighten stages)
    free = slipplan.plan(
        problem.with_robot(max_jerk=math.inf, max_wheel_jerk=math.inf),
        "casadi",
        check_interior=False,
    )
    v2 = free.v**2
    u = np.diff(v2) / (2 * disc.deltas)
    rates = sm.rate_values(
        disc.rates, u, v2, disc.deltas, rest_start=True, rest_end=True, periodic=False
    )
    result = solve_barrier(disc, 0.0, 0.0, feasible_start(disc, v2, rates))
    v = np.sqrt(result.v2)
    return disc, result, float(np.sum(2 * disc.deltas / (v[:-1] + v[1:])))


@pytest.mark.parametrize(
    "name,robot_keys,n",
    [
        ("line", None, 301),
        ("paper_sine", {"max_jerk": 1.5}, 400),
        ("paper_sine", {"max_jerk": 1.5, "max_wheel_jerk": 1.0}, 400),
        ("delivery_box_bottle", {"max_jerk": 2.0}, 400),
    ],
)
def test_barrier_reaches_the_ipopt_optimum_and_keeps_every_limit(name, robot_keys, n):
    if name == "line":
        p = Problem(
            course=Line(3.0),
            robot=Robot(tread=0.3, max_wheel_speed=5.0, max_speed=0.8, max_jerk=2.0),
            objects=(CarriedObject(name="o", mu_static=0.2, position=(0.0, 0.0)),),
        )
    else:
        p = slipplan.load_problem(f"problems/{name}.toml").with_robot(**robot_keys)
    # one discretisation for both solvers: the drawn course ("stop" at delivery_box's
    # jump, as discretise() itself treats it; "blend" would plan another course)
    p = p.with_plan(grid_points=n, curvature_jump="stop")
    disc, result, T = _solve(p)
    # IPOPT on the same discretisation (slipplan.plan would grade the grid next to the
    # rest ends and hold the jerk in time: a different problem, tests/test_jerk_time.py)
    from slipplan.planning.barrier import traversal
    from slipplan.planning.casadi_backend import solve_casadi

    free = slipplan.plan(p.with_robot(max_jerk=math.inf, max_wheel_jerk=math.inf), "casadi",
                         check_interior=False)
    x_ref, _, _ = solve_casadi(disc, v2_start=0.0, v2_end=0.0, periodic=False,
                              start_v2=free.v**2)
    assert T == pytest.approx(traversal(disc, x_ref), rel=2e-6)
    # every constraint holds, re-checked with the plan's own check
    u = np.diff(result.v2) / (2 * disc.deltas)
    from slipplan.planning.result import max_violation

    worst, _, _ = max_violation(disc, u, result.v2)
    assert worst <= 1 + 1e-9
    rates = sm.rate_values(
        disc.rates, u, result.v2, disc.deltas, rest_start=True, rest_end=True, periodic=False
    )
    assert np.max(np.abs(rates) / disc.rates.bound) <= 1 + 1e-9
