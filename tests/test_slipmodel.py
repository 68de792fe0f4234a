"""The slip model against closed forms and independent computations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from slipplan import slipmodel as sm
from slipplan.robot import CarriedObject, Robot

G = 9.81


def cup(px=0.1, py=0.05, mu=0.3, **kw):
    return CarriedObject(name="cup", position=(px, py), mu_static=mu, **kw)


# ---------------------------------------------------------------------------
# Closed forms of physics.md
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("px,py", [(0.0, 0.0), (0.2, -0.1), (-0.15, 0.12)])
def test_straight_line_acceleration_is_the_path_acceleration(px, py):
    # On a straight line (kappa = kappa' = 0) every object feels exactly u, whatever v.
    rng = np.random.default_rng(1)
    v = rng.uniform(0, 2, 50)
    a = rng.uniform(-3, 3, 50)
    acc = sm.object_acceleration(0.0, 0.0, v, a, px, py)
    np.testing.assert_allclose(acc[:, 0], a, atol=1e-15)
    np.testing.assert_allclose(acc[:, 1], 0.0, atol=1e-15)
    obj = cup(px, py, mu=0.4)
    np.testing.assert_allclose(
        sm.friction_utilisation(obj, 0.0, 0.0, v, a, G), np.abs(a) / (0.4 * G)
    )


@pytest.mark.parametrize("radius", [0.5, -0.8, 2.0])
@pytest.mark.parametrize("px,py", [(0.0, 0.0), (0.1, 0.05), (-0.2, -0.1)])
def test_circle_steady_speed_closed_form(radius, px, py):
    # |a| = kappa^2 x d with d the distance to the circle's centre (0, R) in the robot frame.
    k = 1.0 / radius
    d = math.hypot(px, radius - py)
    mu = 0.35
    v_max = math.sqrt(mu * G * radius**2 / d)
    acc = sm.object_acceleration(k, 0.0, v_max, 0.0, px, py)
    assert np.linalg.norm(acc) == pytest.approx(mu * G, rel=1e-12)
    obj = cup(px, py, mu=mu)
    assert sm.friction_utilisation(obj, k, 0.0, v_max, 0.0, G) == pytest.approx(1.0, rel=1e-12)
    # and the maximum-velocity curve of the path constraints gives the same speed
    pc = sm.path_constraints(np.array([k]), np.array([0.0]), Robot(0.3, 100.0), [obj], G)
    assert math.sqrt(pc.v2_limits()["friction"][0]) == pytest.approx(v_max, rel=1e-12)


def test_wheel_speeds_and_accelerations():
    k, dk, v, a, T = 2.0, -3.0, 0.5, 0.4, 0.35
    vl, vr = sm.wheel_speeds(k, v, T)
    # v = (vl + vr)/2 and omega = (vr - vl)/T (Eq. 1 with the intended matrix)
    assert (vl + vr) / 2 == pytest.approx(v)
    assert (vr - vl) / T == pytest.approx(k * v)
    al, ar = sm.wheel_accelerations(k, dk, v, a, T)
    assert (al + ar) / 2 == pytest.approx(a)
    assert (ar - al) / T == pytest.approx(sm.yaw_acceleration(k, dk, v, a))


# ---------------------------------------------------------------------------
# Finite differences of the world position of an object on a moving robot
# ---------------------------------------------------------------------------
def test_object_acceleration_matches_finite_differences_of_world_position():
    # The robot moves with analytic v(t) and omega(t); the object's world position is
    # P0 + R(theta) p. Its second derivative, rotated into the robot frame, must equal
    # the model's acceleration. Pose integrated with a fine RK4 independently of the model.
    def v_of(t):
        return 0.3 + 0.2 * math.sin(1.3 * t)

    def w_of(t):
        return 0.8 * math.cos(0.7 * t) + 0.3

    def dv_of(t):
        return 0.2 * 1.3 * math.cos(1.3 * t)

    def dw_of(t):
        return -0.8 * 0.7 * math.sin(0.7 * t)

    dt = 1e-4
    ts = np.arange(0.0, 3.0 + dt / 2, dt)
    pose = np.zeros((len(ts), 3))

    def f(t, q):
        return np.array([v_of(t) * math.cos(q[2]), v_of(t) * math.sin(q[2]), w_of(t)])

    for i in range(len(ts) - 1):
        t, q = ts[i], pose[i]
        k1 = f(t, q)
        k2 = f(t + dt / 2, q + dt / 2 * k1)
        k3 = f(t + dt / 2, q + dt / 2 * k2)
        k4 = f(t + dt, q + dt * k3)
        pose[i + 1] = q + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    p = np.array([0.12, -0.07])
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    world = np.stack([pose[:, 0] + c * p[0] - s * p[1], pose[:, 1] + s * p[0] + c * p[1]], 1)
    for i in (5000, 12345, 20000, 27000):
        acc_w = (world[i + 1] - 2 * world[i] + world[i - 1]) / dt**2
        th = pose[i, 2]
        acc_r = np.array(
            [
                math.cos(th) * acc_w[0] + math.sin(th) * acc_w[1],
                -math.sin(th) * acc_w[0] + math.cos(th) * acc_w[1],
            ]
        )
        t = ts[i]
        model = sm.rigid_acceleration(dv_of(t), v_of(t), w_of(t), dw_of(t), p[0], p[1])
        np.testing.assert_allclose(model, acc_r, atol=2e-5)


def test_path_coefficients_reproduce_object_acceleration():
    rng = np.random.default_rng(7)
    n = 500
    k, dk = rng.normal(0, 3, n), rng.normal(0, 10, n)
    v, a = rng.uniform(0, 1.5, n), rng.normal(0, 2, n)
    px, py = rng.normal(0, 0.2, n), rng.normal(0, 0.2, n)
    A_u, A_x = sm.path_coefficients(k, dk, px, py)
    direct = sm.object_acceleration(k, dk, v, a, px, py)
    np.testing.assert_allclose(A_u * a[:, None] + A_x * (v * v)[:, None], direct, atol=1e-12)
    # the closed forms written out in physics.md
    np.testing.assert_allclose(A_u[:, 0], 1 - k * py)
    np.testing.assert_allclose(A_u[:, 1], k * px)
    np.testing.assert_allclose(A_x[:, 0], -(dk * py + k**2 * px))
    np.testing.assert_allclose(A_x[:, 1], k + dk * px - k**2 * py)


# ---------------------------------------------------------------------------
# Eq. 25
# ---------------------------------------------------------------------------
def test_eq25_equals_direct_roots_on_random_states():
    rng = np.random.default_rng(2024)
    n = 4000
    k = rng.normal(0, 4, n)
    dkdt = rng.normal(0, 20, n)
    V = rng.uniform(0, 1.5, n)
    px, py = rng.normal(0, 0.15, n), rng.normal(0, 0.15, n)
    mu = rng.uniform(0.05, 0.8, n)
    b = sm.slip_free_accel_bounds(k, dkdt, V, px, py, mu, G)

    # Independent: |a(dV)|^2 - (mu g)^2 = 0 as a polynomial in dV, fitted from three
    # evaluations of the rigid-body acceleration with omega = kV, domega = dkdt V + k dV.
    def a_of(dV):
        return sm.rigid_acceleration(dV, V, k * V, dkdt * V + k * dV, px, py)

    q = [np.sum(a_of(z) ** 2, axis=-1) - (mu * G) ** 2 for z in (-1.0, 0.0, 1.0)]
    c2 = (q[0] + q[2]) / 2 - q[1]
    c1 = (q[2] - q[0]) / 2
    c0 = q[1]
    disc = c1**2 - 4 * c2 * c0
    has_roots = disc >= 0
    np.testing.assert_array_equal(b.discriminant >= 0, has_roots)
    h = has_roots
    r1 = (-c1[h] + np.sqrt(disc[h])) / (2 * c2[h])
    r2 = (-c1[h] - np.sqrt(disc[h])) / (2 * c2[h])
    np.testing.assert_allclose(b.dvdt_max[has_roots], np.maximum(r1, r2), rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(b.dvdt_min[has_roots], np.minimum(r1, r2), rtol=1e-8, atol=1e-8)

    # D < 0 exactly when no acceleration avoids slip: the least |a| over dV exceeds mu g.
    least = np.linalg.norm(a_of(b.least_slip), axis=-1)
    grid = np.linspace(-50, 50, 2001)
    brute = np.min([np.linalg.norm(a_of(z), axis=-1) for z in grid], axis=0)
    assert np.all(least <= brute + 1e-9)
    np.testing.assert_array_equal(b.discriminant < 0, least > mu * G)
    assert 0 < (b.discriminant < 0).sum() < n  # both cases occur in the sample


def test_eq25_matches_paper_radius_form():
    # The paper's Eq. 25 numerator/denominator in r_c form, for an object off-axis.
    rc, drc, V, xs, ys = 0.8, 0.3, 0.4, 0.12, 0.07
    b = sm.slip_free_accel_bounds(1 / rc, -drc / rc**2, V, xs, ys, 0.3, G)
    A = 1 - 2 * ys / rc + (xs**2 + ys**2) / rc**2
    minus_B = -(V * drc * ys / rc**2 - V * drc * (xs**2 + ys**2) / rc**3)
    assert (b.dvdt_max + b.dvdt_min) / 2 == pytest.approx(minus_B / A, rel=1e-12)


# ---------------------------------------------------------------------------
# Rotation and tipping
# ---------------------------------------------------------------------------
def test_rotational_limit_disc_closed_form():
    obj = cup(0.0, 0.0, mu=0.5, footprint_radius=0.03)
    assert sm.rotational_limit(obj, G) == pytest.approx(4 * 0.5 * G / (3 * 0.03))


def test_rectangle_mean_contact_radius_by_quadrature():
    obj = CarriedObject(name="box", position=(0, 0), mu_static=0.4, footprint=(0.05, 0.02))
    a, b = obj.footprint
    n = 800
    xs = (np.arange(n) + 0.5) / n * 2 * a - a
    ys = (np.arange(n) + 0.5) / n * 2 * b - b
    X, Y = np.meshgrid(xs, ys)
    assert obj.mean_contact_radius() == pytest.approx(np.hypot(X, Y).mean(), rel=1e-5)
    assert obj.polar_radius_of_gyration2() == pytest.approx((X**2 + Y**2).mean(), rel=1e-5)


def test_tipping_rectangle_on_straight_line():
    obj = CarriedObject(
        name="bottle", position=(0.1, 0.0), mu_static=2.0, footprint=(0.03, 0.03), height=0.15
    )
    a_tip = G * 0.03 / 0.15
    assert sm.tipping_utilisation(obj, 0.0, 0.0, 1.0, a_tip, G) == pytest.approx(1.0)
    assert sm.tipping_utilisation(obj, 0.0, 0.0, 1.0, -0.5 * a_tip, G) == pytest.approx(0.5)


def test_region_utilisation_is_worst_vertex_and_exceeds_interior():
    region = ((0.0, -0.1), (0.2, -0.1), (0.2, 0.1), (0.0, 0.1))
    obj = CarriedObject(name="glass", region=region, mu_static=0.3)
    rng = np.random.default_rng(3)
    k, dk = rng.normal(0, 3, 200), rng.normal(0, 10, 200)
    v, a = rng.uniform(0, 1, 200), rng.normal(0, 1, 200)
    worst = sm.friction_utilisation(obj, k, dk, v, a, G)
    per_vertex = [sm.friction_utilisation(cup(px, py, mu=0.3), k, dk, v, a, G) for px, py in region]
    np.testing.assert_allclose(worst, np.max(per_vertex, axis=0))
    for _ in range(20):
        px, py = rng.uniform(0, 0.2), rng.uniform(-0.1, 0.1)
        inside = sm.friction_utilisation(cup(px, py, mu=0.3), k, dk, v, a, G)
        assert np.all(inside <= worst + 1e-12)


def test_path_constraints_utilisation_consistent_with_model():
    rng = np.random.default_rng(5)
    P = 300
    k, dk = rng.normal(0, 3, P), rng.normal(0, 10, P)
    u, v = rng.normal(0, 1, P), rng.uniform(0, 1, P)
    objs = [
        cup(0.1, 0.05, mu=0.3, footprint_radius=0.04),
        CarriedObject(
            name="b", position=(-0.1, 0.0), mu_static=0.5, footprint=(0.03, 0.02), height=0.1
        ),
    ]
    robot = Robot(0.35, 0.8, max_wheel_accel=2.0, max_speed=0.6)
    pc = sm.path_constraints(k, dk, robot, objs, G, friction_margin=1.25)
    cones, rows, speed = pc.utilisation(u, v * v)
    fr = cones[:, [i for i, lab in enumerate(pc.cone_label) if lab == "friction:cup"]].max(1)
    np.testing.assert_allclose(fr / 1.25, sm.friction_utilisation(objs[0], k, dk, v, u, G))
    rot = rows[:, pc.row_label.index("rotation:cup")]
    np.testing.assert_allclose(rot / 1.25, sm.rotational_utilisation(objs[0], k, dk, v, u, G))
    tip = rows[:, [i for i, lab in enumerate(pc.row_label) if lab == "tipping:b"]].max(1)
    np.testing.assert_allclose(tip, sm.tipping_utilisation(objs[1], k, dk, v, u, G))
    wa = rows[:, [i for i, lab in enumerate(pc.row_label) if lab == "wheel_accel"]].max(1)
    al, ar = sm.wheel_accelerations(k, dk, v, u, robot.tread)
    np.testing.assert_allclose(wa, np.maximum(abs(al), abs(ar)) / 2.0)
    vl, vr = sm.wheel_speeds(k, v, robot.tread)
    expected = np.maximum(np.maximum(abs(vl), abs(vr)) / 0.8, v / 0.6)
    np.testing.assert_allclose(speed, expected)
