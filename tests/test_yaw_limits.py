"""The robot's angular limits, max_yaw_rate and max_yaw_accel, in every backend."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import BASE

from slipplan import slipmodel as sm
from slipplan.cli import main
from slipplan.course import Arc, ClothoidSegment, Line, LineSegment, Segments
from slipplan.planning import BACKENDS, plan
from slipplan.problem import Problem, load_problem
from slipplan.robot import CarriedObject, Robot

G = 9.81


def arc_problem(radius, angle, **robot) -> Problem:
    # A grippy puck at the reference point and fast wheels: only the yaw limits bind.
    puck = CarriedObject(name="puck", position=(0.0, 0.0), mu_static=5.0)
    return Problem(course=Arc(radius, angle), robot=Robot(0.3, 50.0, **robot), objects=(puck,))


def arc_time(length, v_max, a_max) -> float:
    """Rest to rest over ``length`` with |a| <= a_max and v <= v_max (bang-coast-bang)."""
    if length >= v_max**2 / a_max:
        return length / v_max + v_max / a_max
    return 2 * math.sqrt(length / a_max)


@pytest.mark.parametrize("backend", list(BACKENDS))
@pytest.mark.parametrize("radius", [0.8, -1.5])
def test_yaw_rate_limit_on_an_arc_is_v_equals_omega_r(backend, radius):
    # On an arc, omega = v / R: the yaw-rate limit is the speed limit v <= omega_max |R|;
    # with the yaw acceleration limited too, |kappa u| <= alpha_max is |u| <= alpha_max |R|.
    w, alpha, angle = 0.5, 0.4, 2.5
    p = plan(arc_problem(radius, angle, max_yaw_rate=w, max_yaw_accel=alpha), backend)
    R = abs(radius)
    T = arc_time(R * angle, w * R, alpha * R)
    assert p.traversal_time == pytest.approx(T, rel=3e-3)
    assert float(np.max(p.v)) == pytest.approx(w * R, rel=1e-6)
    assert float(np.max(np.abs(p.omega))) <= w * (1 + 1e-6)
    labels = set(p.binding)
    assert "yaw_rate" in labels and "yaw_accel" in labels
    # the plan's own yaw acceleration respects the limit at every stage end
    dw = sm.yaw_acceleration(p.kappa, 0.0, p.v, p.a)
    assert float(np.max(np.abs(dw))) <= alpha * (1 + 1e-6)


@pytest.mark.parametrize("backend", list(BACKENDS))
def test_yaw_acceleration_on_a_clothoid_bounds_kappa_prime_v2(backend):
    # On a clothoid kappa' != 0, so |kappa u + kappa' v^2| <= alpha_max also caps the speed
    # where u = 0 could be chosen: v^2 <= alpha_max / kappa' at kappa = 0 (its start).
    alpha = 0.3
    course = Segments([LineSegment(0.5), ClothoidSegment(length=1.0, curvature_end=2.0)])
    puck = CarriedObject(name="puck", position=(0.0, 0.0), mu_static=5.0)
    p = plan(Problem(course=course, robot=Robot(0.3, 50.0, max_yaw_accel=alpha),
                     objects=(puck,)), backend)
    dkappa = 2.0 / 1.0
    at_start = int(np.argmin(np.abs(p.s - 0.5)))
    assert float(p.v[at_start]) <= math.sqrt(alpha / dkappa) * (1 + 1e-6)
    dw = sm.yaw_acceleration(p.kappa, np.where(p.s > 0.5, dkappa, 0.0), p.v, p.a)
    assert float(np.max(np.abs(dw[:-1]))) <= alpha * (1 + 1e-3)


def test_yaw_limits_leave_a_straight_line_alone():
    puck = CarriedObject(name="puck", position=(0.0, 0.0), mu_static=0.3)
    free = Problem(course=Line(2.0), robot=Robot(0.3, 50.0), objects=(puck,))
    limited = free.with_robot(max_yaw_rate=0.1, max_yaw_accel=0.1)
    assert plan(limited).traversal_time == pytest.approx(plan(free).traversal_time, rel=1e-12)


def test_yaw_rate_caps_the_online_speed_too():
    robot = Robot(0.3, 50.0, max_yaw_rate=0.5)
    assert float(sm.speed_cap(2.0, robot)) == pytest.approx(0.25)
    assert float(sm.speed_cap(0.0, robot)) == pytest.approx(50.0)  # the wheels on a straight


def test_yaw_keys_in_a_problem_file(write_problem, capsys):
    text = BASE.replace("max_wheel_speed = 1.0", "max_wheel_speed = 1.0\nmax_yaw_rate = 0.8\n"
                        "max_yaw_accel = 2.0")
    robot = load_problem(write_problem(text)).robot
    assert (robot.max_yaw_rate, robot.max_yaw_accel) == (0.8, 2.0)
    bad = write_problem(BASE.replace("max_wheel_speed = 1.0", "max_wheel_speed = 1.0\n"
                                     "max_yaw_rate = -1"), "bad.toml")
    assert main(["check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "robot.max_yaw_rate: must be >= 0.001 and <= 1000 (rad/s), got -1" in err
