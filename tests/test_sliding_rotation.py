"""A sliding object on a turning robot, against its motion in the world frame.

Without friction a carried object that has broken away moves in a straight line at
constant speed in the world frame, whatever the robot does. Written in the robot frame,
that motion holds every inertial term of Eq. 19-20 at once (the yaw-acceleration,
centripetal and Coriolis terms), so it checks their signs; earlier tests ran the sliding
model at zero yaw rate only and could not see a flipped Coriolis term.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from slipplan import slipmodel as sm
from slipplan.course import Line
from slipplan.problem import Problem
from slipplan.robot import CarriedObject, Robot
from slipplan.tracking.objects import ObjectBank

#: Gravity of these problems, m/s^2: the loader's least (the motion in the plane does
#: not depend on it), so that the least kinetic friction it takes, mu_k = 0.001, acts as
#: 1e-4 m/s^2 and moves the object by about 1e-5 m over a run, far below the tolerances.
G = 0.1
DT = 1e-3  # s, the simulator's step
MU_K = 0.001


def _problem(r0, mu_s=0.01) -> Problem:
    obj = CarriedObject(name="puck", position=tuple(r0), mu_static=mu_s, mu_kinetic=MU_K)
    problem = Problem(
        course=Line(3.0), robot=Robot(tread=0.3, max_wheel_speed=3.0), objects=(obj,), g=G
    )
    return problem.with_tracking(max_slip_distance=10.0)


def _rot(angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def world_straight_line(r0, v, omega, t):
    """Robot-frame position and velocity of a free object, from its world-frame line.

    The robot's reference point drives a circle (or turns in place, v = 0) at constant
    speed ``v`` and yaw rate ``omega``, starting at the origin heading +x; the object
    starts on the tray at ``r0`` moving with it and then moves freely.
    """
    r0 = np.asarray(r0, dtype=float)
    theta = omega * t
    if omega != 0.0:
        c = np.stack([v * np.sin(theta) / omega, v * (1 - np.cos(theta)) / omega], -1)
        c_dot = np.stack([v * np.cos(theta), v * np.sin(theta)], -1)
    else:
        c = np.stack([v * t, 0 * t], -1)
        c_dot = np.stack([v + 0 * t, 0 * t], -1)
    p_dot0 = np.array([v - omega * r0[1], omega * r0[0]])  # the tray point's velocity
    p = r0 + np.outer(t, p_dot0)
    back = _rot(-theta)  # world -> robot frame
    rel = p - c
    r = np.einsum("nij,nj->ni", back, rel)
    # d/dt of R(-theta) (p - c): -omega J r + R(-theta) (p_dot - c_dot), J = z x
    moving = np.einsum("nij,nj->ni", back, p_dot0 - c_dot)
    rho = moving - omega * np.stack([-r[:, 1], r[:, 0]], -1)
    return r, rho


@pytest.mark.parametrize(
    ("r0", "v", "omega"),
    [
        ((0.10, 0.05), 0.0, 2.0),  # turning in place, left
        ((0.10, -0.08), 0.0, -3.0),  # turning in place, right
        ((0.05, 0.10), 0.8, 2.0),  # driving a left circle of 0.4 m
        ((-0.06, -0.04), 1.0, -1.5),  # a right circle, object behind the axle
    ],
)
def test_frictionless_object_moves_straight_in_the_world(r0, v, omega):
    n = 400  # 0.4 s
    bank = ObjectBank(_problem(r0))
    bank.advance(0.0, DT, np.zeros(n), np.full(n, v), np.full(n, omega), np.zeros(n))
    rec = bank.record("puck")
    assert rec["intervals"] and rec["intervals"][0][0] == pytest.approx(0.0, abs=DT)
    t_end = n * DT
    r_exp, rho_exp = world_straight_line(r0, v, omega, np.array([t_end]))
    r_sim = np.array(rec["position"])
    rho_sim = np.array(rec["velocity"])
    slid = float(np.linalg.norm(r_exp[0] - np.asarray(r0)))
    assert slid > 0.02  # it really moved: a wrong sign would show as centimetres
    # the step is integrated to second order: 5e-3 of the distance slid over 0.4 s at 1 ms
    assert r_sim == pytest.approx(r_exp[0], abs=5e-3 * slid)
    assert rho_sim == pytest.approx(rho_exp[0], abs=1e-2 * float(np.linalg.norm(rho_exp[0])))


def test_sliding_acceleration_matches_the_world_frame_line():
    # The model's relative acceleration (Eq. 19-20 with mu_k -> 0) against the second
    # derivative of the robot-frame position of a straight world line, taken numerically.
    rng = np.random.default_rng(3)
    for _ in range(50):
        r0 = rng.uniform(-0.2, 0.2, 2)
        v = rng.uniform(0.0, 1.5)
        omega = rng.uniform(-3.0, 3.0)
        t = rng.uniform(0.05, 0.5)
        h = 1e-4
        r, rho = world_straight_line(r0, v, omega, np.array([t - h, t, t + h]))
        d_rho_numeric = (rho[2] - rho[0]) / (2 * h)
        d_rho = sm.sliding_acceleration(0.0, v, omega, 0.0, r[1], rho[1], 0.0, G)
        assert d_rho == pytest.approx(d_rho_numeric, abs=1e-5 * (1 + math.hypot(*d_rho)))
        # and the velocity the line gives is the derivative of its position
        assert rho[1] == pytest.approx((r[2] - r[0]) / (2 * h), abs=1e-6)
