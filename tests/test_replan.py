"""Replanning in the loop (issue 12, item 2): the ``replan`` controller.

The replanner's profiles against closed forms (a straight line, one object at the
reference point: bang-bang at mu g under a speed cap; a start too fast to brake from;
a window; the friction scale), its profile from rest against the tracked plan it
replans, the checks of ``replan_period`` (API and command line), and two closed-loop
runs on a short corner: a disturbance that holds the speed for a second, and a tray
whose friction is 20 % lower than the file says. Everything here takes about 30-40 s
on the shared 2-core machine, most of it the two tracked plans.
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from conftest import ROOT

from slipplan.errors import ProblemError
from slipplan.planning import plan
from slipplan.problem import load_problem, parse_problem
from slipplan.tracking import simulate, tracked_plans
from slipplan.tracking.replan import LEARN_BACKOFF, ReplanCommand, Replanner

LINE = """
name = "replan-line"
[course]
type = "line"
length = {length}
[robot]
tread = 0.3
max_wheel_speed = 10.0
max_speed = {vmax}
[[objects]]
name = "block"
position = [0.0, 0.0]
mu_static = {mu}
"""

#: A short corner (0.8 m straight, clothoid, arc of 0.4 m, clothoid, 0.8 m straight)
#: with two cups; the wheels' acceleration limit is above the cups' friction at the
#: file's mu and at 80 % of it, so that a slippery tray first shows on the straight.
CORNER = ROOT / "notebooks" / "replan_corner.toml"


def _line(length=2.0, vmax=0.5, mu=0.05):
    return parse_problem(tomllib.loads(LINE.format(length=length, vmax=vmax, mu=mu)), "line")


def _bang_bang_time(d: float, v0: float, a: float, vmax: float) -> float:
    """Fastest time over d (m) from v0 (m/s) to rest at |accel| <= a, speed <= vmax."""
    peak = math.sqrt(0.5 * (2.0 * a * d + v0 * v0))
    if peak <= vmax:
        return (peak - v0) / a + peak / a
    d_up = (vmax**2 - v0**2) / (2 * a)
    d_down = vmax**2 / (2 * a)
    return (vmax - v0) / a + (d - d_up - d_down) / vmax + vmax / a


@pytest.fixture(scope="module")
def line_replanner():
    problem = _line()
    nominal = plan(problem, "native", grid_points=4001)
    return problem, nominal, Replanner(nominal.discretisation)


@pytest.mark.parametrize("sigma, v0, scale", [(0.0, 0.0, 1.0), (0.3, 0.2, 1.0),
                                              (0.7337, 0.45, 1.0), (0.5, 0.1, 0.5),
                                              (1.2, 0.0, 0.8)])
def test_replanned_profile_is_the_closed_form_bang_bang(line_replanner, sigma, v0, scale):
    problem, _, rp = line_replanner
    a = scale * 0.05 * problem.g
    prof = rp(sigma, v0, scale=scale)
    assert prof.s[0] == pytest.approx(sigma, abs=1e-12) and prof.s[-1] == 2.0
    assert prof.v[0] == pytest.approx(v0, abs=1e-9) and prof.v[-1] == 0.0
    assert not prof.clipped
    assert np.all(np.abs(prof.a) <= a * (1 + 1e-9))
    expected = _bang_bang_time(2.0 - sigma, v0, a, 0.5)
    assert prof.traversal_time == pytest.approx(expected, rel=2e-3)


def test_a_start_too_fast_to_brake_from_starts_at_the_bound(line_replanner):
    problem, _, rp = line_replanner
    a = 0.05 * problem.g
    sigma = 1.9  # 0.1 m to the end: the braking bound is sqrt(2 a 0.1) = 0.313 m/s
    prof = rp(sigma, 0.45)
    assert prof.clipped
    assert prof.v[0] == pytest.approx(math.sqrt(2 * a * 0.1), rel=1e-6)
    assert prof.v[-1] == 0.0


def test_a_window_ends_at_rest_at_its_end(line_replanner):
    problem, _, rp = line_replanner
    a = 0.05 * problem.g
    prof = rp(0.2, 0.3, window=0.5)
    assert prof.s[-1] == pytest.approx(0.7, abs=1e-3) and prof.v[-1] == 0.0
    assert prof.traversal_time == pytest.approx(_bang_bang_time(0.5, 0.3, a, 0.5), rel=3e-3)


def test_replanning_from_rest_is_the_plan(line_replanner):
    _, nominal, rp = line_replanner
    prof = rp(0.0, 0.0)
    assert prof.traversal_time == pytest.approx(nominal.traversal_time, rel=1e-9)
    np.testing.assert_allclose(prof.v, nominal.v, atol=1e-9)


@pytest.mark.parametrize("period", [0.005, 0.0, -0.1, float("nan")])
def test_a_bad_replan_period_is_refused_naming_the_key(period):
    problem = _line()
    with pytest.raises(ProblemError) as err:
        problem.with_tracking(controller="replan", replan_period=period)
    assert "replan_period" in str(err.value)
    problem.with_tracking(controller="replan", replan_period=0.01)  # one period is fine
    problem.with_tracking(controller="greedy", control_period=0.2)  # not replan's concern


def test_cli_refuses_a_replan_period_below_the_control_period(tmp_path, capsys):
    from slipplan.cli import main

    path = tmp_path / "line.toml"
    path.write_text(LINE.format(length=2.0, vmax=0.5, mu=0.05))
    code = main(["simulate", str(path), "--controller", "replan", "--replan-period", "0.001"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "tracking.replan_period" in err and "Traceback" not in err


def test_a_closed_course_is_refused_before_planning():
    loop = parse_problem(tomllib.loads(
        '[course]\ntype = "waypoints"\nclosed = true\n'
        'points = [[0.0, 0.0], [2.0, 0.0], [2.6, 1.0], [1.5, 2.0], [0.0, 1.5]]\n'
        '[robot]\ntread = 0.3\nmax_wheel_speed = 1.0\n'
        '[[objects]]\nname = "b"\nposition = [0.0, 0.0]\nmu_static = 0.1\n'), "loop")
    assert loop.course.closed
    with pytest.raises(ProblemError, match="open courses only"):
        simulate(loop, "replan")


@pytest.fixture(scope="module")
def corner():
    problem = load_problem(CORNER)
    return problem, tracked_plans(problem)


def test_replanning_absorbs_a_disturbance_without_slip(corner):
    problem, plans = corner
    dt = problem.tracking.control_period
    runs = {c: simulate(problem, c, plans=plans, disturbance_time=0.5) for c in ("plan", "replan")}
    m = runs["replan"].metrics()
    assert m["completed"] and m["load_intact"] and m["slip_events"] == 0
    # held at 0.5 s for a second, the robot really falls behind ...
    assert m["completion_time_s"] > plans.first.traversal_time + 0.2
    # ... and replanning from where it is catches up as fast as the plan's constraints
    # allow: no slower than the plan controller (whose catch-up is the same bound).
    assert m["completion_time_s"] <= runs["plan"].metrics()["completion_time_s"] + dt + 1e-9
    n = m["replan_calls"]
    assert abs(n - m["completion_time_s"] / problem.tracking.replan_period) <= 2
    assert 0 < m["replan_time_median_s"] <= m["replan_time_max_s"]
    assert runs["plan"].metrics()["replan_calls"] == 0


def test_friction_lower_than_the_file_is_learned_online(corner, monkeypatch):
    problem, plans = corner
    dt = problem.tracking.control_period
    true = 0.8
    seen = []
    init = ReplanCommand.__init__

    def spy(self, *args, **kwargs):
        init(self, *args, **kwargs)
        seen.append(self)

    monkeypatch.setattr(ReplanCommand, "__init__", spy)
    margin = problem.with_tracking(plan_friction_margin=1.25)
    safe = simulate(margin, "plan", plans=tracked_plans(margin), friction_scale=true)
    blind = simulate(problem, "plan", plans=plans, friction_scale=true)
    learned = simulate(problem, "replan", plans=plans, friction_scale=true)
    told = simulate(problem, "replan", plans=plans, friction_scale=true,
                    replan_friction_scale=true, replan_learn=False)
    # the friction really is lower: the plan for the file's loses a cup
    assert not blind.metrics()["load_intact"]
    ms, ml, mt = safe.metrics(), learned.metrics(), told.metrics()
    assert ms["completed"] and ms["slip_events"] == 0
    # learned from the first creep: the estimate is at most the true friction (the
    # demand that held, less the back-off), the creep stays within millimetres, no cup
    # is lost, and the time is within 3 % of the margin that happens to be exact
    estimate = seen[0].friction_estimate
    assert 0.6 < estimate <= true * (1 - LEARN_BACKOFF) + 1e-9
    assert ml["completed"] and ml["load_intact"] and ml["slip_distance_m"] < 0.005
    assert ml["completion_time_s"] <= 1.03 * ms["completion_time_s"]
    # told the friction at the start: the same problem as the margin of 1 / 0.8
    assert mt["completed"] and mt["slip_events"] == 0
    assert mt["completion_time_s"] == pytest.approx(ms["completion_time_s"], abs=2 * dt + 1e-9)
