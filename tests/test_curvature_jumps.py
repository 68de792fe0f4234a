"""Curvature jumps are handled explicitly, never by a grid-dependent speed limit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from slipplan.cli import main
from slipplan.course import ArcSegment, LineSegment, Segments
from slipplan.errors import ProblemError
from slipplan.planning import plan
from slipplan.problem import PlanSettings, Problem
from slipplan.robot import CarriedObject, Robot

G = 9.81
BACKENDS = ["native", "toppra", "casadi"]


def line_then_arc(radius=0.5):
    return Segments([LineSegment(1.0), ArcSegment(radius, math.pi / 2), LineSegment(0.5)])


def problem(position, robot=None, **plan_kw):
    # these tests are of "stop" (and "error"); "blend", the default, is test_blend.py's
    plan_kw.setdefault("curvature_jump", "stop")
    obj = CarriedObject(name="cup", position=position, mu_static=0.3)
    return Problem(course=line_then_arc(), robot=robot or Robot(0.3, 5.0),
                   objects=(obj,), plan=PlanSettings(**plan_kw))


@pytest.mark.parametrize("backend", BACKENDS)
def test_off_centre_object_stops_at_each_jump_independently_of_the_grid(backend):
    p = problem((0.1, 0.05))
    assert [round(j.s, 9) for j in p.course.curvature_jumps] == [1.0, round(1.0 + math.pi / 4, 9)]
    times = []
    for tol in (2e-3, 1e-3, 5e-4):
        r = plan(p, backend, grid_tolerance=tol)
        assert r.stops == pytest.approx([1.0, 1.0 + math.pi / 4])
        for s_stop in r.stops:
            i = int(np.argmin(np.abs(r.s - s_stop)))
            assert r.s[i] == pytest.approx(s_stop, abs=1e-12)  # the jump is a grid point
            assert r.v[i] == 0.0 or r.v[i] < 1e-6
            assert r.binding[i] == "stop"
        times.append(r.traversal_time)
    # A grid-dependent speed limit at the jump would make the time grow without bound
    # under refinement; an explicit stop converges like any other plan.
    assert abs(times[2] - times[1]) / times[2] < 2e-3
    assert abs(times[2] - times[1]) <= abs(times[1] - times[0]) + 1e-9


@pytest.mark.parametrize("backend", BACKENDS)
def test_reference_point_object_drives_through_the_jump_at_the_arc_speed(backend):
    # At the reference point the yaw acceleration does not act on the object, so the jump
    # needs no stop: the speed there is the steady speed of the arc, sqrt(mu g R).
    p = problem((0.0, 0.0))
    r = plan(p, backend)
    assert r.stops == ()
    i = int(np.argmin(np.abs(r.s - 1.0)))
    v_arc = math.sqrt(0.3 * G * 0.5)
    factor = math.sqrt(math.cos(math.pi / 64)) if backend == "toppra" else 1.0
    assert r.v[i] <= v_arc * (1 + 1e-6)
    assert r.v[i] == pytest.approx(v_arc * factor, rel=2e-3)


def test_wheel_acceleration_limit_also_forces_a_stop():
    p = problem((0.0, 0.0), robot=Robot(0.3, 5.0, max_wheel_accel=3.0))
    assert plan(p).stops == pytest.approx([1.0, 1.0 + math.pi / 4])


def test_error_policy_refuses_the_course(write_problem, capsys):
    p = problem((0.1, 0.05), curvature_jump="error")
    with pytest.raises(ProblemError, match="clothoid"):
        plan(p)
    text = """
[course]
type = "segments"
[[course.segments]]
type = "line"
length = 1.0
[[course.segments]]
type = "arc"
radius = 0.5
angle = 1.0
[robot]
tread = 0.3
max_wheel_speed = 1.0
[[objects]]
name = "cup"
position = [0.1, 0.0]
mu_static = 0.3
[plan]
curvature_jump = "error"
"""
    assert main(["plan", str(write_problem(text))]) == 2
    assert "clothoid" in capsys.readouterr().err
