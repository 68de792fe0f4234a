"""The grid keeps its promises (issue 14, items 4 and 5).

- The automatic grid honours ``grid_tolerance`` on lines, arcs and sines: the traversal
  time is within the tolerance of the closed form (line: the trapezoidal or triangular
  rest-to-rest profile under the friction and speed limits; arc: the friction circle of
  an object at the centre, physics.md) or of the converged optimum (sine: Richardson
  extrapolation of two fine grids, the discretisation being first order).
- Every joint of the course (segment joints, spline knots, where dkappa/ds jumps) is a
  grid point on every grid, uniform ones included.
- No returned profile exceeds a constraint anywhere along the course, inside its stages
  included (an independent evaluation of the model at points inside every stage).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from random_problems import plan_peak
from scipy.integrate import quad

import slipplan
from slipplan.course import (
    Arc,
    ArcSegment,
    ClothoidSegment,
    Line,
    LineSegment,
    Segments,
    Sine,
    Waypoints,
)
from slipplan.planning.result import INTERIOR_TOL
from slipplan.problem import PlanSettings, Problem
from slipplan.robot import CarriedObject, Robot

G = 9.81
TOLERANCES = (4e-3, 1e-3)


def _problem(course, mu=0.3, position=(0.0, 0.0), robot=None, **plan):
    obj = CarriedObject(name="cup", position=position, mu_static=mu)
    robot = robot or Robot(tread=0.3, max_wheel_speed=50.0)
    return Problem(course=course, robot=robot, objects=(obj,), plan=PlanSettings(**plan))


def line_time(length: float, accel: float, v_max: float) -> float:
    """Rest to rest on a line under |u| <= accel and v <= v_max: triangular when the
    ramps meet (L <= v_max^2 / accel), else trapezoidal, s."""
    if length <= v_max**2 / accel:
        return 2.0 * math.sqrt(length / accel)
    return length / v_max + v_max / accel


def arc_time(length: float, radius: float, accel: float) -> float:
    """Rest to rest on an arc for an object at the centre: |(u, v^2 / R)| <= accel.

    Accelerating at the friction circle's edge, ``dx/ds = 2 sqrt(accel^2 - x^2/R^2)``
    gives ``x = accel R sin(2 s / R)``, which reaches the steady ``x = accel R`` at
    ``s = pi R / 4``; braking mirrors it. Time ``int ds / sqrt(x)`` over the ramps plus
    the steady part, s.
    """
    half = min(length / 2.0, math.pi * radius / 4.0)
    ramp, _ = quad(lambda phi: 1.0 / math.sqrt(math.sin(phi)), 0.0, 2.0 * half / radius)
    ramps = 2.0 * ramp * (radius / 2.0) / math.sqrt(accel * radius)
    return ramps + (length - 2.0 * half) / math.sqrt(accel * radius)


@pytest.mark.parametrize("tol", TOLERANCES)
@pytest.mark.parametrize(
    "length, v_max, mu",
    [(7.28, 0.3, 0.3), (7.28, 1.0, 0.3), (3.0, 0.2, 0.5), (20.0, 0.5, 0.3), (2.0, 5.0, 0.3)],
)
def test_line_time_within_tolerance_of_closed_form(length, v_max, mu, tol):
    # short ramps (v_max^2 / (2 mu g) of a few mm to cm) are what a fixed L/200 missed
    p = _problem(Line(length), mu=mu, robot=Robot(tread=0.3, max_wheel_speed=v_max))
    result = slipplan.plan(p, grid_tolerance=tol)
    exact = line_time(length, mu * G, v_max)
    assert 0.0 <= (result.traversal_time - exact) / exact <= tol


@pytest.mark.parametrize("tol", TOLERANCES)
@pytest.mark.parametrize("radius, angle", [(1.5, 3.0), (0.5, 1.0), (0.3, 6.0), (2.0, 0.5)])
def test_arc_time_within_tolerance_of_closed_form(radius, angle, tol):
    p = _problem(Arc(radius, angle))
    result = slipplan.plan(p, grid_tolerance=tol)
    exact = arc_time(radius * angle, radius, 0.3 * G)
    assert -1e-9 <= (result.traversal_time - exact) / exact <= tol


@pytest.mark.parametrize("tol", TOLERANCES)
def test_sine_time_within_tolerance_of_converged_optimum(tol):
    p = _problem(
        Sine(0.2, 4.19, 3.0),
        position=(0.1, 0.05),
        mu=0.3,
        robot=Robot(tread=0.3, max_wheel_speed=1.0),
    )
    fine, finer = (slipplan.plan(p, grid_tolerance=t).traversal_time for t in (2e-4, 1e-4))
    converged = 2.0 * finer - fine  # first order: T(tol) = T* + C tol
    result = slipplan.plan(p, grid_tolerance=tol)
    assert 0.0 <= (result.traversal_time - converged) / converged <= tol


def _joints_on_grid(course, result):
    return max(float(np.min(np.abs(result.s - j))) for j in course.breakpoints)


WAYPOINTS = Waypoints([[0.0, 0.0], [1.0, 0.0], [1.6, 0.5], [1.8, 1.3], [2.6, 1.6], [3.4, 1.2]])
SEGMENTS = Segments(
    [
        LineSegment(0.7),
        ClothoidSegment(0.3, 2.0),
        ArcSegment(0.5, 0.9),
        ClothoidSegment(0.25, 0.0),
        LineSegment(0.45),
    ]
)


@pytest.mark.parametrize("course", [WAYPOINTS, SEGMENTS], ids=["waypoints", "segments"])
@pytest.mark.parametrize("grid", [{"grid_step": 0.05}, {"grid_points": 101}, {}])
def test_joints_are_grid_points_and_no_stage_exceeds_inside(course, grid):
    p = _problem(course, position=(0.12, -0.06), robot=Robot(tread=0.3, max_wheel_speed=1.5))
    result = slipplan.plan(p, **grid)
    assert _joints_on_grid(course, result) <= 1e-12
    if "grid_points" in grid:  # at least that many points (the joints are added)
        assert result.n_points >= grid["grid_points"]
    if "grid_step" in grid:
        assert np.max(np.diff(result.s)) <= grid["grid_step"] * (1 + 1e-9)
    peak, where = plan_peak(p, result, per_stage=24)
    assert peak <= 1 + INTERIOR_TOL, (peak, where)


def test_interior_check_tightens_a_coarse_uniform_grid():
    # Issue 14's case: a uniform grid_step on a waypoint course; at grid points alone the
    # profile rides the limit, and between them it exceeded it (friction 1.0245).
    p = _problem(WAYPOINTS, position=(0.12, -0.06), robot=Robot(tread=0.3, max_wheel_speed=1.5))
    loose = slipplan.plan(p, grid_step=0.1, check_interior=False)
    held = slipplan.plan(p, grid_step=0.1)
    assert plan_peak(p, loose)[0] > 1 + 1e-3  # the discretised optimum alone exceeds
    assert held.interior_rounds >= 1
    assert plan_peak(p, held)[0] <= 1 + INTERIOR_TOL
    # what holding costs is small: under the coarse grid's own error
    assert held.traversal_time >= loose.traversal_time
    assert held.traversal_time <= loose.traversal_time * 1.02


#: A closed waypoint spline that turns back sharply near its last point: a curvature
#: spike of about 140 1/m over a few millimetres, between two grid points of a coarse
#: grid (the random suite's case that the check once missed).
CUSP_POINTS = [
    [1.7676928413395845, 0.08484093935960389], [1.3037211915144646, 1.4120663696412603],
    [-1.1673053980963326, 1.5174864680530256], [-1.6138233317585466, 0.548119161639504],
    [-1.717581924281695, -0.6637194297280649], [1.5318786387488381, -0.46421976463085735],
    [1.785776120085311, -0.11628719267170665], [1.686492029104342, 0.3533533522467268],
]


def _cusp_problem():
    course = Waypoints(CUSP_POINTS, closed=True)
    cup = CarriedObject(name="cup", mu_static=0.194, footprint_radius=0.037, height=0.048,
                        region=((-0.1166, -0.005), (-0.0893, -0.005), (-0.0893, 0.0285),
                                (-0.1166, 0.0285)))
    robot = Robot(tread=0.2528, max_wheel_speed=1.15, max_wheel_accel=1.56)
    return Problem(course=course, robot=robot, objects=(cup,),
                   plan=PlanSettings(friction_margin=1.445))


def test_a_curvature_spike_narrower_than_a_stage_is_held():
    p = _cusp_problem()
    probe = p.course.sample(40001)
    assert np.max(np.abs(probe.kappa)) > 50.0  # the spike is there ...
    loose = slipplan.plan(p, grid_points=72, check_interior=False)
    assert plan_peak(p, loose, per_stage=200)[0] > 2.0  # ... and the grid alone misses it
    held = slipplan.plan(p, grid_points=72)
    peak, where = plan_peak(p, held, per_stage=200)
    assert peak <= 1 + INTERIOR_TOL, (peak, where)
    assert abs(held.interior_utilisation - peak) <= 1e-4


def test_a_course_finer_than_its_probe_is_refused(monkeypatch):
    import slipplan.course as course_module
    from slipplan.errors import ProblemError

    monkeypatch.setattr(course_module, "PROBE_DEPTH", 0)  # the probe may not refine
    p = _cusp_problem()
    with pytest.raises(ProblemError, match=r"course: the curvature changes faster .* near s = "):
        slipplan.plan(p, grid_points=72)


def test_a_grid_too_coarse_to_check_is_refused_naming_the_place(monkeypatch):
    from slipplan.errors import ProblemError
    from slipplan.planning import result

    p = _cusp_problem()
    held = slipplan.plan(p, grid_points=72)  # the spike's stages are sampled densely
    assert held.interior_utilisation <= 1 + INTERIOR_TOL
    monkeypatch.setattr(result, "INTERIOR_MAX_SAMPLES", 200)
    with pytest.raises(ProblemError, match=r"plan.grid_points: the course changes too fast .*"
                       r"most in the stage at s = 11\.\d+ m"):
        slipplan.plan(p, grid_points=72)
