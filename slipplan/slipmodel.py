"""The slip model: the one place where the physics of the carried objects lives.

Everything that needs an object's acceleration (both planners, the online limiter,
the simulator, the plots) calls this module. Equation numbers are those of Mukono and
Minami, "Fastest Guidance Control Avoiding Slipping of Carrying Objects"; the path
form follows ``physics.md``.

Notation (SI units):

- ``kappa`` signed curvature (1/m), ``dkappa`` = d kappa / d s (1/m^2);
- ``v`` speed of the reference point (axle midpoint, m/s), ``a`` = dv/dt (m/s^2);
- in the TOPP plane ``u = a`` and ``x = v^2``;
- ``(px, py)`` an object's centre of mass in the robot frame (x forward, y left), m.

All functions are vectorised with numpy broadcasting over their array arguments.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from slipplan.robot import CarriedObject, Robot

__all__ = [
    "rigid_acceleration",
    "speed_utilisation",
    "sliding_acceleration",
    "breakaway_acceleration",
    "sliding_yaw_acceleration",
    "rotational_accel_bounds",
    "path_coefficients",
    "rate_and_steady_coefficients",
    "servo_ripple",
    "object_acceleration",
    "yaw_rate",
    "yaw_acceleration",
    "wheel_speeds",
    "wheel_accelerations",
    "rotational_limit",
    "friction_utilisation",
    "rotational_utilisation",
    "tipping_utilisation",
    "tipping_ratio",
    "slip_free_accel_bounds",
    "AccelBounds",
    "wheel_speed_cap",
    "speed_cap",
    "yaw_rate_cap",
    "PathConstraints",
    "path_constraints",
    "RateConstraints",
    "rate_constraints",
    "rate_values",
]


# ---------------------------------------------------------------------------
# Kinematics of a point fixed on the robot (Eq. 10)
# ---------------------------------------------------------------------------
def rigid_acceleration(dvdt, v, omega, domega, px, py) -> np.ndarray:
    """Inertial acceleration of a point fixed to the robot, in the robot frame (Eq. 10).

    ``a = [dv/dt, v omega] + (d omega/dt) [-py, px] - omega^2 [px, py]``: the
    acceleration of the reference point (tangential and centripetal; the reference
    point moves purely forward, Eq. 3), the yaw-acceleration term and the centripetal
    term of the robot's rotation.

    Parameters
    ----------
    dvdt : array_like
        Acceleration of the reference point along its heading, m/s^2.
    v : array_like
        Speed of the reference point, m/s.
    omega : array_like
        Yaw rate, rad/s.
    domega : array_like
        Yaw acceleration, rad/s^2.
    px, py : array_like
        Position of the point in the robot frame, m.

    Returns
    -------
    ndarray, shape (..., 2)
        ``(a_x, a_y)`` in the robot frame, m/s^2.
    """
    ax = dvdt - domega * py - omega * omega * px
    ay = v * omega + domega * px - omega * omega * py
    out = np.empty(np.broadcast_shapes(np.shape(ax), np.shape(ay)) + (2,))
    out[..., 0] = ax
    out[..., 1] = ay
    return out


def sliding_acceleration(dvdt, v, omega, domega, r, rho, mu_kinetic, g) -> np.ndarray:
    """Acceleration of a sliding object relative to the robot, robot frame (Eq. 19-20).

    From ``m (a_rigid(r) + 2 omega z x rho + d rho/dt) = f`` with Coulomb friction
    ``f = -mu_k m g rho / |rho|`` (Eq. 19).

    Parameters
    ----------
    dvdt, v, omega, domega : float or array_like
        Robot motion as in :func:`rigid_acceleration`.
    r : array_like, shape (..., 2)
        Object position in the robot frame, m.
    rho : array_like, shape (..., 2)
        Object velocity relative to the robot, robot frame, m/s (non-zero).
    mu_kinetic, g : float
        Sliding friction coefficient and gravity (m/s^2).

    Returns
    -------
    ndarray, shape (..., 2)
        ``d rho / dt``, m/s^2.
    """
    r = np.asarray(r, dtype=float)
    rho = np.asarray(rho, dtype=float)
    base = rigid_acceleration(dvdt, v, omega, domega, r[..., 0], r[..., 1])
    speed = np.linalg.norm(rho, axis=-1, keepdims=True)
    friction = -mu_kinetic * g * rho / np.where(speed > 0, speed, 1.0)
    coriolis = 2.0 * np.asarray(omega)[..., None] * np.stack([-rho[..., 1], rho[..., 0]], -1)
    return friction - base - coriolis


def breakaway_acceleration(a_rigid, mu_kinetic, g) -> np.ndarray:
    """Relative acceleration of an object at the instant it breaks free (Eq. 17, 19).

    At break-away the relative velocity is zero, so Eq. 19 gives no direction; the
    object starts to move opposite to the friction force ``f* = m a_rigid`` it needed
    (Eq. 13) and kinetic friction acts along ``f*``:
    ``d rho/dt = -a_rigid (1 - mu_k g / |a_rigid|)``.

    Parameters
    ----------
    a_rigid : array_like, shape (..., 2)
        The acceleration a stuck object would need, from :func:`rigid_acceleration`,
        robot frame, m/s^2 (non-zero).
    mu_kinetic : float
        Sliding friction coefficient.
    g : float
        Gravity, m/s^2.

    Returns
    -------
    ndarray, shape (..., 2)
        ``d rho / dt`` relative to the robot, robot frame, m/s^2.
    """
    a_rigid = np.asarray(a_rigid, dtype=float)
    norm = np.linalg.norm(a_rigid, axis=-1, keepdims=True)
    return -a_rigid * (1.0 - mu_kinetic * g / np.where(norm > 0, norm, np.inf))


def sliding_yaw_acceleration(domega, spin, limit_kinetic) -> np.ndarray:
    """Yaw acceleration of a spinning object relative to the robot (Eq. 14, 20), rad/s^2.

    ``I_z (d omega/dt + d spin/dt) = -sign(spin) gamma_k`` (Coulomb torque of the
    footprint, Eq. 20), so ``d spin/dt = -d omega/dt - sign(spin) limit_kinetic`` with
    ``limit_kinetic = gamma_k / I_z`` (:func:`rotational_limit` with ``mu_kinetic``).
    At ``spin = 0`` (break-away) the object starts to turn against the robot's yaw
    acceleration: ``d spin/dt = -sign(d omega/dt) (|d omega/dt| - limit_kinetic)``.

    Parameters
    ----------
    domega : array_like
        The robot's yaw acceleration, rad/s^2.
    spin : array_like
        The object's yaw rate relative to the robot, rad/s.
    limit_kinetic : float
        Kinetic torque over the moment of inertia, rad/s^2.

    Returns
    -------
    ndarray
        d spin / dt, rad/s^2.
    """
    domega = np.asarray(domega, dtype=float)
    spin = np.asarray(spin, dtype=float)
    sliding = -domega - np.sign(spin) * limit_kinetic
    start = -np.sign(domega) * (np.abs(domega) - limit_kinetic)
    return np.where(spin != 0.0, sliding, start)


def rotational_accel_bounds(kappa, dkappa_dt, v, limit) -> tuple[np.ndarray, np.ndarray]:
    """Acceleration interval that keeps the yaw acceleration within a limit (Eq. 14, 18).

    Online, ``d omega/dt = (d kappa/dt) V + kappa dV/dt`` (the guidance circle's
    curvature and its rate); ``|d omega/dt| <= limit`` is an interval of dV/dt. On a
    straight circle (``kappa = 0``) dV/dt does not matter: the interval is the whole
    line or empty.

    Parameters
    ----------
    kappa : array_like
        Curvature, 1/m.
    dkappa_dt : array_like
        Its time derivative, 1/(m s).
    v : array_like
        Speed, m/s.
    limit : float
        Largest yaw acceleration, rad/s^2 (:func:`rotational_limit`).

    Returns
    -------
    dvdt_min, dvdt_max : ndarray
        m/s^2; ``dvdt_min > dvdt_max`` (``+inf, -inf``) when no acceleration keeps the
        yaw acceleration within the limit.
    """
    kappa = np.asarray(kappa, dtype=float)
    turn = np.asarray(dkappa_dt, dtype=float) * np.asarray(v, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        lo = (-limit - turn) / kappa
        hi = (limit - turn) / kappa
    straight = kappa == 0.0
    free = np.abs(turn) <= limit
    dv_min = np.where(straight, np.where(free, -np.inf, np.inf), np.minimum(lo, hi))
    dv_max = np.where(straight, np.where(free, np.inf, -np.inf), np.maximum(lo, hi))
    return dv_min, dv_max


def yaw_rate(kappa, v) -> np.ndarray:
    """Yaw rate ``omega = kappa v`` on the course, rad/s (Eq. 21 with r_c = 1/kappa)."""
    return np.asarray(kappa) * np.asarray(v)


def yaw_acceleration(kappa, dkappa, v, a) -> np.ndarray:
    """Yaw acceleration ``d omega/dt = kappa' v^2 + kappa a`` on the course, rad/s^2."""
    v = np.asarray(v)
    return np.asarray(dkappa) * v * v + np.asarray(kappa) * np.asarray(a)


def path_coefficients(kappa, dkappa, px, py) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients of an object's acceleration in the TOPP plane: ``a = A_u u + A_x x``.

    Derived from :func:`rigid_acceleration` with ``omega = kappa v`` and
    ``d omega/dt = kappa' x + kappa u`` (``physics.md``):
    ``A_u = [1 - kappa py, kappa px]``,
    ``A_x = [-(kappa' py + kappa^2 px), kappa + kappa' px - kappa^2 py]``.

    Parameters
    ----------
    kappa, dkappa : array_like
        Curvature (1/m) and its arc-length derivative (1/m^2).
    px, py : array_like
        Object position in the robot frame, m.

    Returns
    -------
    A_u : ndarray, shape (..., 2)
        Acceleration per unit path acceleration u (dimensionless).
    A_x : ndarray, shape (..., 2)
        Acceleration per unit squared speed x = v^2, 1/m.
    """
    kappa = np.asarray(kappa, dtype=float)
    dkappa = np.asarray(dkappa, dtype=float)
    # a is linear in (u, x): evaluate the rigid-body formula at (u, v) = (1, 0) and (0, 1).
    a_u = rigid_acceleration(1.0, 0.0, 0.0, kappa, px, py)
    a_x = rigid_acceleration(0.0, 1.0, kappa, dkappa, px, py)
    return a_u, a_x


def rate_and_steady_coefficients(kappa, dkappa, px, py):
    """:func:`path_coefficients` split by where each term comes from.

    ``a = A_u u + A_rate x + A_steady x`` with

    - the *rate* terms, those of the time derivatives of the speed and of the yaw rate,
      ``[u, 0] + (d omega/dt) [-py, px]`` with ``d omega/dt = kappa' x + kappa u``:
      ``A_u = [1 - kappa py, kappa px]`` and ``A_rate = kappa' [-py, px]``;
    - the *steady* terms, those of the speed and the yaw rate themselves,
      ``[0, v omega] - omega^2 [px, py]`` with ``omega = kappa v``:
      ``A_steady = [-kappa^2 px, kappa - kappa^2 py]``.

    A wheel servo that ripples within a control period (:func:`servo_ripple`) scales the
    rate terms only: both wheels' accelerations decay together, so the speed's and the
    yaw rate's time derivatives do, while the speed and the yaw rate stay continuous.
    The parameters are those of :func:`path_coefficients` (1/m, 1/m^2, m, m).

    Returns
    -------
    A_u : ndarray, shape (..., 2)
        Dimensionless, as in :func:`path_coefficients`.
    A_rate, A_steady : ndarray, shape (..., 2)
        1/m; ``A_rate + A_steady`` is ``A_x`` of :func:`path_coefficients`.
    """
    kappa = np.asarray(kappa, dtype=float)
    dkappa = np.asarray(dkappa, dtype=float)
    # Eq. 10 once, at the three unit states stacked on a leading axis: (dv/dt, v, omega,
    # d omega/dt) = (1, 0, 0, kappa), (0, 0, 0, kappa') and (0, 1, kappa, 0).
    shape = np.broadcast_shapes(kappa.shape, dkappa.shape)
    omega = np.zeros((3, *shape))
    omega[2] = kappa
    domega = np.zeros((3, *shape))
    domega[0] = kappa
    domega[1] = dkappa
    unit = (3,) + (1,) * len(shape)
    a = rigid_acceleration(_UNIT_DVDT.reshape(unit), _UNIT_V.reshape(unit), omega, domega,
                           px, py)
    return a[0], a[1], a[2]


_UNIT_DVDT = np.array([1.0, 0.0, 0.0])
_UNIT_V = np.array([0.0, 0.0, 1.0])


def servo_ripple(control_period: float, time_constant: float) -> tuple[float, float]:
    """How far a servo's acceleration strays from its mean within a control period.

    A first-order wheel servo of time constant tau, driven by a command held for a
    control period h (zero-order hold), has within the period ``v(t) = c + (v0 - c)
    exp(-t/tau)``: its acceleration decays as ``exp(-t/tau)``. Whatever the command,
    the acceleration at time t of the period is ``rho(t)`` times its mean over the period,
    with

        rho(t) = (h/tau) exp(-t/tau) / (1 - exp(-h/tau)),

    largest at the start, ``r = (h/tau) / (1 - exp(-h/tau))``, smallest at the end,
    ``r exp(-h/tau)`` (physics.md, "Actuation"). At h = 10 ms, tau = 50 ms: 1.1033 and
    0.9033. A command that brings the wheel to the plan's speed at the end of the period
    (the ``plan`` controller's exact inversion) makes the mean the plan's, so the
    object feels the plan's rate terms (:func:`rate_and_steady_coefficients`) scaled by
    some rho in ``[r exp(-h/tau), r]``. ``|rho P + Q|`` is convex in rho, so the two
    ends bound every instant of the period.

    Parameters
    ----------
    control_period : float
        h, s (> 0).
    time_constant : float
        tau, s; 0 means a servo without lag (no ripple).

    Returns
    -------
    r_start, r_end : float
        rho at the start and at the end of the period (dimensionless; ``(1, 1)``
        without lag).
    """
    if time_constant <= 0.0:
        return 1.0, 1.0
    q = control_period / time_constant
    decay = math.exp(-q)
    r = q / -math.expm1(-q)
    return r, r * decay


def object_acceleration(kappa, dkappa, v, a, px, py) -> np.ndarray:
    """Acceleration of an object that sticks to the robot on the course (Eq. 10), m/s^2.

    Parameters
    ----------
    kappa, dkappa : array_like
        Curvature (1/m) and d kappa/ds (1/m^2) at the robot's position.
    v, a : array_like
        Speed (m/s) and path acceleration (m/s^2).
    px, py : array_like
        Object position in the robot frame, m.

    Returns
    -------
    ndarray, shape (..., 2)
        ``(a_x, a_y)`` in the robot frame, m/s^2.
    """
    v = np.asarray(v, dtype=float)
    kappa = np.asarray(kappa, dtype=float)
    return rigid_acceleration(a, v, kappa * v, yaw_acceleration(kappa, dkappa, v, a), px, py)


def wheel_speeds(kappa, v, tread: float) -> tuple[np.ndarray, np.ndarray]:
    """Left and right wheel speeds ``v (1 -/+ kappa T/2)`` (Eq. 22), m/s."""
    kappa = np.asarray(kappa, dtype=float)
    v = np.asarray(v, dtype=float)
    half = 0.5 * tread * kappa
    return v * (1.0 - half), v * (1.0 + half)


def wheel_accelerations(kappa, dkappa, v, a, tread: float) -> tuple[np.ndarray, np.ndarray]:
    """Left and right wheel accelerations on the course, m/s^2.

    ``a_R = a (1 + kappa T/2) + (T/2) kappa' v^2``, ``a_L = a (1 - kappa T/2) - (T/2) kappa' v^2``.
    """
    kappa = np.asarray(kappa, dtype=float)
    a = np.asarray(a, dtype=float)
    x = np.asarray(v, dtype=float) ** 2
    half = 0.5 * tread
    turn = half * np.asarray(dkappa, dtype=float) * x
    return a * (1.0 - half * kappa) - turn, a * (1.0 + half * kappa) + turn


def wheel_speed_cap(kappa, robot: Robot) -> np.ndarray:
    """The speed at which the outer wheel reaches ``max_wheel_speed`` (Eq. 22), m/s.

    ``v_max_wheel / (1 + |kappa| T / 2)``: on a circle of curvature kappa the outer wheel
    runs ``1 + |kappa| T/2`` times as fast as the axle midpoint.
    """
    return robot.max_wheel_speed / (1.0 + 0.5 * robot.tread * np.abs(np.asarray(kappa)))


def yaw_rate_cap(kappa, robot: Robot) -> np.ndarray:
    """The speed at which the yaw rate ``|kappa| v`` reaches ``max_yaw_rate``, m/s (inf on a
    straight or without the limit)."""
    k = np.abs(np.asarray(kappa, dtype=float))
    if robot.max_yaw_rate == math.inf:  # no limit (the default): skip the division
        return np.full(k.shape, math.inf)
    with np.errstate(divide="ignore"):
        return np.where(k > 0, robot.max_yaw_rate / k, np.inf)


def speed_cap(kappa, robot: Robot) -> np.ndarray:
    """The largest speed of the axle midpoint on a circle of curvature kappa, m/s.

    The smallest of :func:`wheel_speed_cap`, :func:`yaw_rate_cap` and the robot's
    ``max_speed``.
    """
    return np.minimum(np.minimum(wheel_speed_cap(kappa, robot), robot.max_speed),
                      yaw_rate_cap(kappa, robot))


# ---------------------------------------------------------------------------
# Limits of one object
# ---------------------------------------------------------------------------
def rotational_limit(obj: CarriedObject, g: float, mu: float | None = None) -> float:
    """Largest yaw acceleration the object's footprint holds (Eq. 14, 18), rad/s^2.

    ``|I_z d omega/dt| <= gamma`` with ``gamma = mu m g rho`` (uniform pressure, ``rho``
    the mean contact radius) gives ``|d omega/dt| <= mu g rho / (I_z/m)``; a disc of
    radius R gives ``4 mu g / (3 R)``. Translation and rotation are checked separately,
    as in the paper (a real contact couples them through its limit surface).

    Parameters
    ----------
    obj : CarriedObject
        Must have a footprint.
    g : float
        Gravity, m/s^2.
    mu : float, optional
        Friction coefficient to use, default ``obj.mu_static``.
    """
    mu = obj.mu_static if mu is None else mu
    return mu * g * obj.mean_contact_radius() / obj.polar_radius_of_gyration2()


def _placement_accelerations(obj: CarriedObject, kappa, dkappa, v, a) -> np.ndarray:
    """Eq. 10 at every placement of ``obj`` (its position, or its region's hull vertices):
    shape ``(..., n_placements, 2)``, m/s^2."""
    pts = obj.points
    return object_acceleration(
        np.asarray(kappa)[..., None], np.asarray(dkappa)[..., None],
        np.asarray(v)[..., None], np.asarray(a)[..., None], pts[:, 0], pts[:, 1],
    )


def friction_utilisation(obj: CarriedObject, kappa, dkappa, v, a, g: float) -> np.ndarray:
    """``|a| / (mu_static g)`` of the worst placement of ``obj`` (Eq. 13, 17, 23).

    Returns
    -------
    ndarray
        Utilisation (dimensionless): the object slips above 1.
    """
    acc = _placement_accelerations(obj, kappa, dkappa, v, a)
    return np.linalg.norm(acc, axis=-1).max(axis=-1) / (obj.mu_static * g)


def rotational_utilisation(obj: CarriedObject, kappa, dkappa, v, a, g: float) -> np.ndarray:
    """``|d omega/dt| / rotational_limit`` (Eq. 14, 18); zeros if there is no footprint."""
    dw = yaw_acceleration(kappa, dkappa, v, a)
    if not obj.has_footprint:
        return np.zeros(np.shape(dw))
    return np.abs(dw) / rotational_limit(obj, g)


def tipping_utilisation(obj: CarriedObject, kappa, dkappa, v, a, g: float) -> np.ndarray:
    """Tipping utilisation of the worst placement (physics.md, not in the paper).

    Rectangle: ``max(|a_x| h / (g b_x), |a_y| h / (g b_y))``; disc: ``|a| h / (g R)``.
    Zeros when the object has no ``height``.
    """
    if not obj.can_tip:
        return np.zeros(np.broadcast(kappa, dkappa, v, a).shape)
    acc = _placement_accelerations(obj, kappa, dkappa, v, a)
    return tipping_ratio(obj, acc, g).max(axis=-1)


def tipping_ratio(obj: CarriedObject, load, g: float) -> np.ndarray:
    """Tipping utilisation of a horizontal contact load (physics.md, not in the paper).

    The object stays upright while the resultant of its weight and the horizontal force
    the tray exerts on it, ``m * load``, passes through its footprint: rectangle
    ``max(|l_x| h / (g b_x), |l_y| h / (g b_y))``, disc ``|l| h / (g R)``. For an object
    that sticks, ``load`` is its rigid acceleration (Eq. 10); for one that slides, its
    kinetic friction per unit mass.

    Parameters
    ----------
    obj : CarriedObject
        Must be able to tip (``height`` and a footprint).
    load : array_like, shape (..., 2)
        Horizontal contact force per unit mass, robot frame, m/s^2.
    g : float
        Gravity, m/s^2.

    Returns
    -------
    ndarray, shape (...)
        Dimensionless: the object starts to tip above 1.
    """
    load = np.asarray(load, dtype=float)
    h = obj.height
    if obj.footprint_radius is not None:
        return np.linalg.norm(load, axis=-1) * h / (g * obj.footprint_radius)
    bx, by = obj.footprint
    return np.maximum(np.abs(load[..., 0]) * h / (g * bx), np.abs(load[..., 1]) * h / (g * by))


# ---------------------------------------------------------------------------
# The online limiter's bounds (Eq. 25) in curvature form
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class AccelBounds:
    """Result of :func:`slip_free_accel_bounds`; arrays broadcast over the inputs.

    Attributes
    ----------
    dvdt_max, dvdt_min : ndarray
        The acceleration interval that keeps ``|a| <= mu g``, m/s^2; NaN where D < 0.
    discriminant : ndarray
        The paper's D of Eq. 25, (m/s^2)^2 scaled by A; negative when no
        acceleration avoids slip.
    least_slip : ndarray
        ``-B/A``, the acceleration that minimises ``|a|``, m/s^2.
    """

    dvdt_max: np.ndarray
    dvdt_min: np.ndarray
    discriminant: np.ndarray
    least_slip: np.ndarray


def slip_free_accel_bounds(
    kappa, dkappa_dt, v, px, py, mu: float, g: float, omega=None
) -> AccelBounds:
    """Acceleration bounds that keep an object from slipping (the paper's Eq. 25).

    This is Eq. 25 in curvature form (``physics.md``).

    With ``omega = kappa V`` and ``d omega/dt = (d kappa/dt) V + kappa dV/dt`` the
    object's acceleration is ``a = alpha dV/dt + beta`` (from :func:`rigid_acceleration`);
    ``|a|^2 = (mu g)^2`` is a quadratic in dV/dt with ``A = |alpha|^2``,
    ``B = alpha . beta``, ``C = |beta|^2 - (mu g)^2``, ``D = B^2 - A C`` and roots
    ``(-B +- sqrt(D)) / A``. Substituting ``kappa = 1/r_c`` gives the paper's Eq. 25.

    Parameters
    ----------
    kappa : array_like
        Curvature of the guidance circle, 1/m.
    dkappa_dt : array_like
        Its time derivative, 1/(m s).
    v : array_like
        Robot speed, m/s.
    px, py : array_like
        Object position in the robot frame, m.
    mu : float
        Friction coefficient (static), dimensionless.
    g : float
        Gravity, m/s^2.
    omega : array_like, optional
        The robot's yaw rate now, rad/s, for the centripetal terms
        ``[0, V omega] - omega^2 [px, py]``. Default ``kappa V`` (the paper's: the robot
        on the guidance circle). A robot whose yaw rate reaches the circle's only by the
        end of the period (a servo inverted over the period) is still on the previous
        circle at its start, where the acceleration peaks.

    Returns
    -------
    AccelBounds
    """
    kappa = np.asarray(kappa, dtype=float)
    v = np.asarray(v, dtype=float)
    omega = kappa * v if omega is None else np.asarray(omega, dtype=float)
    domega0 = np.asarray(dkappa_dt, dtype=float) * v
    beta = rigid_acceleration(0.0, v, omega, domega0, px, py)
    alpha = rigid_acceleration(1.0, v, omega, domega0 + kappa, px, py) - beta
    A = np.sum(alpha * alpha, axis=-1)
    B = np.sum(alpha * beta, axis=-1)
    C = np.sum(beta * beta, axis=-1) - (mu * g) ** 2
    D = B * B - A * C
    with np.errstate(invalid="ignore", divide="ignore"):
        root = np.sqrt(np.where(D >= 0, D, np.nan))
        # A >= (1 - kappa py)^2 + (kappa px)^2 vanishes only at the centre of the circle.
        safe_A = np.where(A > 1e-300, A, np.nan)
        dvdt_max = (-B + root) / safe_A
        dvdt_min = (-B - root) / safe_A
        least = -B / safe_A
    degenerate = ~(A > 1e-300)
    if np.any(degenerate):
        # The object sits at the circle's centre: dV/dt does not change its acceleration.
        free = degenerate & (C <= 0)
        dvdt_max = np.where(free, np.inf, dvdt_max)
        dvdt_min = np.where(free, -np.inf, dvdt_min)
        least = np.where(degenerate, 0.0, least)
        D = np.where(degenerate, np.where(C <= 0, 0.0, -1.0), D)
    return AccelBounds(dvdt_max=dvdt_max, dvdt_min=dvdt_min, discriminant=D, least_slip=least)


# ---------------------------------------------------------------------------
# All constraints in the TOPP plane, for the planners
# ---------------------------------------------------------------------------
def speed_utilisation(v2, v2_upper) -> np.ndarray:
    """``sqrt(v2 / v2_upper)``, the speed as a fraction of its limit: 0 at rest, infinite
    above a zero bound (a stop). ``v2`` and ``v2_upper`` in (m/s)^2."""
    x = np.asarray(v2, dtype=float)
    upper = np.asarray(v2_upper, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        speed = np.sqrt(np.maximum(x, 0.0) / upper)
    stop = upper <= 0.0
    if stop.any():
        speed = np.where(stop, np.where(x > 0, np.inf, 0.0), speed)
    return speed


@dataclass(frozen=True)
class PathConstraints:
    """Every constraint of a problem on a set of course points, in the TOPP plane.

    Three families, all convex in the path acceleration u and the squared speed
    ``x = v^2`` (the TOPP plane; ``x`` is a local name only, the public names say
    ``v2``); ``P`` is the number of points:

    - cones: ``|cone_accel_coef[p, j] u + cone_v2_coef[p, j] x| <= cone_radius[j]``
      (2-vector norm): friction circles (one per object placement) and disc tipping;
    - rows: ``|row_accel_coef[p, j] u + row_v2_coef[p, j] x| <= row_bound[j]``: wheel
      accelerations, the yaw-acceleration limit, rotational slip and rectangle tipping;
    - ``0 <= x <= v2_upper[p]``: wheel speeds, the speed limit and the yaw-rate limit.

    Attributes
    ----------
    cone_accel_coef : ndarray, shape (P, n_cones, 2)
        Acceleration of the cone's point per unit path acceleration (dimensionless).
    cone_v2_coef : ndarray, shape (P, n_cones, 2)
        Acceleration per unit squared speed, 1/m.
    cone_radius : ndarray, shape (n_cones,)
        m/s^2.
    cone_label : tuple of str
        For example ``"friction:cup"``, ``"tipping:bottle"``.
    row_accel_coef, row_v2_coef : ndarray, shape (P, n_rows)
        The row's coefficients of u and of v^2 (units of ``row_bound`` per m/s^2 and per
        (m/s)^2).
    row_bound : ndarray, shape (n_rows,)
    row_label : tuple of str
        ``"wheel_accel"``, ``"yaw_accel"``, ``"rotation:<name>"``, ``"tipping:<name>"``.
    v2_upper : ndarray, shape (P,)
        (m/s)^2.
    v2_upper_label : ndarray of str, shape (P,)
        ``"wheel_speed"``, ``"max_speed"`` or ``"yaw_rate"``, whichever is lowest.
    """

    cone_accel_coef: np.ndarray
    cone_v2_coef: np.ndarray
    cone_radius: np.ndarray
    cone_label: tuple[str, ...]
    row_accel_coef: np.ndarray
    row_v2_coef: np.ndarray
    row_bound: np.ndarray
    row_label: tuple[str, ...]
    v2_upper: np.ndarray
    v2_upper_label: np.ndarray

    @property
    def n_points(self) -> int:
        """Number of course points P."""
        return self.v2_upper.shape[0]

    def take(self, index) -> PathConstraints:
        """The constraints at a subset of the points (a slice or an index array)."""
        return PathConstraints(
            self.cone_accel_coef[index], self.cone_v2_coef[index], self.cone_radius,
            self.cone_label, self.row_accel_coef[index], self.row_v2_coef[index],
            self.row_bound, self.row_label, self.v2_upper[index], self.v2_upper_label[index],
        )

    def splice(self, index, other: PathConstraints) -> PathConstraints:
        """These constraints with the points at ``index`` replaced by ``other``'s.

        ``other`` holds the same constraints (labels and bounds) at ``len(index)``
        points, for example the left limits at a course's joints.
        """
        if other.cone_label != self.cone_label or other.row_label != self.row_label:
            raise ValueError("splice needs the same constraints at the other points")
        arrays = []
        for name in ("cone_accel_coef", "cone_v2_coef", "row_accel_coef", "row_v2_coef",
                     "v2_upper", "v2_upper_label"):
            mine, theirs = getattr(self, name), np.asarray(getattr(other, name))
            arr = mine.astype(np.result_type(mine, theirs))  # a copy; labels keep length
            arr[index] = theirs
            arrays.append(arr)
        ca, cx, ra, rx, up, lab = arrays
        return PathConstraints(ca, cx, self.cone_radius, self.cone_label, ra, rx,
                               self.row_bound, self.row_label, up, lab)

    def utilisation(self, u, v2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Utilisation of every constraint at states ``(u[p], v2[p])``.

        ``u`` path accelerations (m/s^2), ``v2`` squared speeds ((m/s)^2).

        Returns
        -------
        cones : ndarray, shape (P, n_cones)
        rows : ndarray, shape (P, n_rows)
        speed : ndarray, shape (P,)
            ``sqrt(v2 / v2_upper)``, the speed as a fraction of its limit.
        """
        u = np.asarray(u, dtype=float)
        x = np.asarray(v2, dtype=float)
        a = self.cone_accel_coef * u[:, None, None]
        a += self.cone_v2_coef * x[:, None, None]
        a *= a  # |a|^2 without hypot's overflow guard (accelerations, not near 1e154)
        cones = np.sqrt(a[..., 0] + a[..., 1])
        cones /= self.cone_radius
        rows = np.abs(self.row_accel_coef * u[:, None] + self.row_v2_coef * x[:, None])
        rows = rows / self.row_bound
        return cones, rows, speed_utilisation(x, self.v2_upper)

    def accel_bounds(self, v2) -> tuple[np.ndarray, np.ndarray]:
        """The interval of path acceleration u that meets every constraint at ``v2``.

        Each cone ``|A_u u + A_x x| <= r`` is a quadratic inequality in u,
        ``|A_u|^2 u^2 + 2 (A_u . A_x) x u + |A_x|^2 x^2 - r^2 <= 0``, so an interval
        (empty when ``|A_u x A_x| x / |A_u| > r``: x above the cone's largest squared
        speed, :meth:`v2_limits`); each row ``|alpha u + beta x| <= b`` an interval (or
        all u or none when ``alpha = 0``). Their intersection is returned.

        Parameters
        ----------
        v2 : array_like, shape (P,)
            Squared speed at each point, (m/s)^2.

        Returns
        -------
        u_min, u_max : ndarray, shape (P,)
            m/s^2; ``u_min > u_max`` where no acceleration meets every constraint. A
            cone that no acceleration meets contributes its least-utilisation
            acceleration ``-(A_u . A_x) x / |A_u|^2`` to both ends, so that the bounds
            stay finite and point the way out.
        """
        x = np.asarray(v2, dtype=float)
        lo = np.full(x.shape, -np.inf)
        hi = np.full(x.shape, np.inf)
        if self.cone_radius.size:
            au = self.cone_accel_coef
            ax = self.cone_v2_coef * x[:, None, None]
            A = np.sum(au * au, axis=-1)
            B = np.sum(au * ax, axis=-1)
            C = np.sum(ax * ax, axis=-1) - self.cone_radius**2
            D = B * B - A * C
            with np.errstate(divide="ignore", invalid="ignore"):
                root = np.sqrt(np.maximum(D, 0.0))
                c_lo = np.where(A > 0, (-B - root) / A, np.where(C <= 0, -np.inf, np.inf))
                c_hi = np.where(A > 0, (-B + root) / A, np.where(C <= 0, np.inf, -np.inf))
                least = -B / A
            empty = (D < 0) & (A > 0)
            c_lo = np.where(empty, least, c_lo)
            c_hi = np.where(empty, least, c_hi)
            lo = np.maximum(lo, c_lo.max(axis=1))
            hi = np.minimum(hi, c_hi.min(axis=1))
        if self.row_bound.size:
            alpha = self.row_accel_coef
            bx = self.row_v2_coef * x[:, None]
            with np.errstate(divide="ignore", invalid="ignore"):
                r1 = (-self.row_bound - bx) / alpha
                r2 = (self.row_bound - bx) / alpha
            free = np.abs(bx) <= self.row_bound
            flat = alpha == 0
            r_lo = np.where(flat, np.where(free, -np.inf, np.inf), np.minimum(r1, r2))
            r_hi = np.where(flat, np.where(free, np.inf, -np.inf), np.maximum(r1, r2))
            lo = np.maximum(lo, r_lo.max(axis=1))
            hi = np.minimum(hi, r_hi.min(axis=1))
        return lo, hi

    def v2_limits(self) -> dict[str, np.ndarray]:
        """Largest ``x = v^2`` each constraint family allows at some ``u``, (m/s)^2.

        A cone ``|A_u u + A_x x| <= r`` admits a ``u`` iff the line ``x A_x + t A_u``
        passes within r of the origin: ``x <= r |A_u| / |A_u x A_x|``.

        Returns
        -------
        dict
            ``"friction"`` (over cones labelled friction), ``"tipping"``, ``"rows"``
            and ``"speed"`` (wheel speed and max speed); each shape (P,), inf where
            the family does not limit x.
        """
        cross = np.abs(
            self.cone_accel_coef[..., 0] * self.cone_v2_coef[..., 1]
            - self.cone_accel_coef[..., 1] * self.cone_v2_coef[..., 0]
        )
        norm_u = np.linalg.norm(self.cone_accel_coef, axis=-1)
        with np.errstate(divide="ignore"):
            x_cone = np.where(cross > 0, self.cone_radius * norm_u / cross, np.inf)
        x_cone = np.where(
            norm_u > 0,
            x_cone,
            (self.cone_radius / np.linalg.norm(self.cone_v2_coef, axis=-1).clip(1e-300)),
        )
        out: dict[str, np.ndarray] = {}
        for kind in ("friction", "tipping"):
            cols = [j for j, lab in enumerate(self.cone_label) if lab.startswith(kind + ":")]
            out[kind] = x_cone[:, cols].min(axis=1) if cols else np.full(self.n_points, np.inf)
        with np.errstate(divide="ignore"):
            x_row = np.where(
                np.abs(self.row_accel_coef) > 0,
                np.inf,
                self.row_bound / np.abs(self.row_v2_coef).clip(1e-300),
            )
        out["rows"] = x_row.min(axis=1) if x_row.shape[1] else np.full(self.n_points, np.inf)
        out["speed"] = self.v2_upper.copy()
        return out


#: The names of the squared-speed bounds, ``PathConstraints.v2_upper_label``'s values.
_UPPER_LABELS = np.array(["wheel_speed", "max_speed", "yaw_rate"])


def _points_first(coef: np.ndarray, cols: list[tuple[int, int]]) -> np.ndarray:
    """The columns ``cols`` (factor, placement) of ``coef`` (shape (factor, placement,
    P, 2)) as a C-contiguous array of shape (P, len(cols), 2)."""
    nf, n, P, _ = coef.shape
    flat = coef.reshape(nf * n, P, 2)
    index = [t * n + j for t, j in cols]
    if index != list(range(nf * n)):
        flat = flat[index]
    # the transpose as one of complex pairs: numpy copies 16-byte items twice as fast
    pairs = np.ascontiguousarray(flat).view(np.complex128)[..., 0]
    return np.ascontiguousarray(pairs.T).view(float).reshape(P, len(index), 2)


def path_constraints(
    kappa: np.ndarray,
    dkappa: np.ndarray,
    robot: Robot,
    objects: Sequence[CarriedObject],
    g: float,
    friction_margin: float = 1.0,
    servo_ripple: Sequence[float] = (1.0,),
    steady_points: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None,
) -> PathConstraints:
    """Assemble every constraint of the problem at the given course points.

    Parameters
    ----------
    kappa, dkappa : ndarray, shape (P,)
        Curvature (1/m) and d kappa/ds (1/m^2) at the points.
    robot : Robot
    objects : sequence of CarriedObject
    g : float
        Gravity, m/s^2.
    friction_margin : float, optional
        Plan with ``mu_static / friction_margin`` (>= 1 is conservative). Applies to
        translational and rotational slip, not to tipping.
    servo_ripple : sequence of float, optional
        Factors rho by which the actuators scale the rate terms of the object's
        acceleration (:func:`rate_and_steady_coefficients`), for example the two ends of
        :func:`servo_ripple`. Every friction and tipping circle, and every rectangle
        tipping row, is imposed once per factor, ``|rho (A_u u + A_rate x) + A_steady x|
        <= r``; the rotational rows and the yaw-acceleration row (the yaw acceleration
        is all rate) with the largest factor. Default ``(1.0,)``: the plan's own
        accelerations, one constraint each. The wheel-acceleration rows are left alone:
        they bound the mean over a period, which a servo that saturates at that limit
        delivers without exceeding it.
    steady_points : sequence of (kappa, dkappa, delta), optional
        One per factor of ``servo_ripple``, arrays of shape (P,): where the steady
        terms that go with that factor are taken, ``delta`` (m) from the point, with the
        curvature (1/m) and curvature rate (1/m^2) there. A factor multiplies the *mean*
        rate over a control period, which is the rate at the period's middle; the point
        stands for that middle, and the factor applies at an instant ``delta`` away
        (the period's start, ``-v h/2``, for r; its end, ``+v h/2``, for ``r
        exp(-h/tau)``). There the squared speed is ``x + 2 delta u`` (constant u over
        the period), so the cone is ``|rho (A_u u + A_rate x) + A_steady(s + delta)
        (x + 2 delta u)| <= r``, still linear in (u, x) inside the norm. Default: each
        point's own, ``delta = 0``.

    Returns
    -------
    PathConstraints

    Raises
    ------
    ValueError
        For a factor that is not finite and positive, or ``steady_points`` of another
        length than ``servo_ripple`` (a programming error: the planner checks user input).
    """
    kappa = np.asarray(kappa, dtype=float)
    dkappa = np.asarray(dkappa, dtype=float)
    P = kappa.shape[0]
    radius, cone_label = [], []
    alpha_list, beta_list, bound, row_label = [], [], [], []

    factors = tuple(float(r) for r in servo_ripple)
    if not factors or not all(math.isfinite(r) and r > 0 for r in factors):
        raise ValueError(f"servo_ripple must be positive factors, got {servo_ripple!r}")
    own_points = steady_points is None
    if own_points:  # the steady terms at the point itself, delta = 0 (not read below)
        steady_points = [None] * len(factors)
    elif len(steady_points) != len(factors):
        raise ValueError("steady_points needs one (kappa, dkappa, delta) per servo_ripple factor")
    else:
        steady_points = [
            tuple(np.broadcast_to(np.asarray(a, dtype=float), (P,)) for a in sp)
            for sp in steady_points
        ]
    rho_max = max(factors)
    nf = len(factors)
    # Eq. 10 once for every placement of every object (in object order), the points
    # along the last axis (numpy is fast on long inner loops): shape (placement, P, 2).
    counts = [len(obj.points) for obj in objects]
    first = np.concatenate([[0], np.cumsum(counts)]).astype(int)
    pts_all = (np.concatenate([obj.points for obj in objects]) if objects
               else np.zeros((0, 2)))
    px, py = pts_all[:, 0, None], pts_all[:, 1, None]
    A_u, A_rate, A_here = rate_and_steady_coefficients(kappa[None], dkappa[None], px, py)
    # The (u, x) coefficients of each ripple factor, with its own steady point: arrays
    # of shape (factor, placement, P, 2).
    if own_points and factors == (1.0,):  # the plan's own accelerations, delta = 0
        coef_u = A_u[None]
        coef_x = (A_rate + A_here)[None]
    else:
        coef_u = np.empty((nf,) + A_u.shape)
        coef_x = np.empty_like(coef_u)
        for t, (rho, point) in enumerate(zip(factors, steady_points, strict=True)):
            if own_points:  # the steady terms at the point itself, delta = 0
                coef_u[t] = rho * A_u
                coef_x[t] = rho * A_rate + A_here
                continue
            k_s, dk_s, delta = point
            _, _, A_steady = rate_and_steady_coefficients(k_s[None], dk_s[None], px, py)
            coef_u[t] = rho * A_u + 2.0 * delta[None, :, None] * A_steady
            coef_x[t] = rho * A_rate + A_steady
    cone_cols = []  # (factor, placement) of every cone, in order
    for o, obj in enumerate(objects):
        mu = obj.mu_static / friction_margin
        placements = range(first[o], first[o + 1])
        # Eq. 23: one friction circle per placement vertex (and ripple factor).
        for j in placements:
            for t in range(nf):
                cone_cols.append((t, j))
                radius.append(mu * g)
                cone_label.append(f"friction:{obj.name}")
        if obj.has_footprint:
            # Eq. 14/18: |kappa u + kappa' x| <= rotational limit, at the largest factor.
            alpha_list.append(rho_max * kappa)
            beta_list.append(rho_max * dkappa)
            bound.append(rotational_limit(obj, g, mu))
            row_label.append(f"rotation:{obj.name}")
        if obj.can_tip:
            h = obj.height
            if obj.footprint_radius is not None:
                for j in placements:
                    for t in range(nf):
                        cone_cols.append((t, j))
                        radius.append(g * obj.footprint_radius / h)
                        cone_label.append(f"tipping:{obj.name}")
            else:
                for j in placements:
                    for axis, half in enumerate(obj.footprint):
                        for t in range(nf):
                            alpha_list.append(coef_u[t, j, :, axis])
                            beta_list.append(coef_x[t, j, :, axis])
                            bound.append(g * half / h)
                            row_label.append(f"tipping:{obj.name}")
    cone_u = _points_first(coef_u, cone_cols)
    cone_x = _points_first(coef_x, cone_cols)

    if math.isfinite(robot.max_wheel_accel):
        half = 0.5 * robot.tread
        for sign in (1.0, -1.0):  # right wheel, left wheel
            alpha_list.append(1.0 + sign * half * kappa)
            beta_list.append(sign * half * dkappa)
            bound.append(robot.max_wheel_accel)
            row_label.append("wheel_accel")

    if math.isfinite(robot.max_yaw_accel):
        # |d omega/dt| = |kappa u + kappa' x| <= max_yaw_accel (physics.md), at its peak
        # within a control period (the largest ripple factor).
        alpha_list.append(rho_max * kappa)
        beta_list.append(rho_max * dkappa)
        bound.append(robot.max_yaw_accel)
        row_label.append("yaw_accel")

    x_wheel = wheel_speed_cap(kappa, robot) ** 2
    x_speed = np.full(P, robot.max_speed**2)
    x_yaw = yaw_rate_cap(kappa, robot) ** 2  # omega = kappa v <= max_yaw_rate
    x_lin = np.minimum(x_wheel, x_speed)
    v2_upper = np.minimum(x_lin, x_yaw)
    code = (x_wheel > x_speed).astype(np.intp)  # an index into _UPPER_LABELS
    code[x_yaw < x_lin] = 2
    x_label = _UPPER_LABELS[code]

    def stack(items, shape):
        return np.stack(items, axis=1) if items else np.zeros(shape)

    return PathConstraints(
        cone_accel_coef=cone_u,
        cone_v2_coef=cone_x,
        cone_radius=np.asarray(radius, dtype=float),
        cone_label=tuple(cone_label),
        row_accel_coef=stack(alpha_list, (P, 0)),
        row_v2_coef=stack(beta_list, (P, 0)),
        row_bound=np.asarray(bound, dtype=float),
        row_label=tuple(row_label),
        v2_upper=v2_upper,
        v2_upper_label=x_label,
    )


# ---------------------------------------------------------------------------
# Constraints between stages: rates of change (jerk)
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class RateConstraints:
    """Limits on how fast a stage quantity may change from one stage to the next.

    The inter-stage kind of path constraint. Each row ``j`` is a quantity that is affine
    in the stage's acceleration and its squared speed at the stage's midpoint,

        ``q[i, j] = accel_coef[i, j] u_i + v2_coef[i, j] (v2_i + v2_{i+1}) / 2``,

    and its rate is limited, ``|d q / dt| <= bound[j]``. Discretised between the
    midpoints of consecutive stages (:func:`rate_values`):

        ``|q[i, j] - q[i-1, j]| <= bound[j] tau_i``,
        ``tau_i = Delta_{i-1} / (v_{i-1} + v_i) + Delta_i / (v_i + v_{i+1})``,

    the time from the middle of stage ``i-1`` to the middle of stage ``i``. At an end of
    the course where the robot is at rest the quantity is 0 beyond the end (a robot at
    rest has no acceleration), with half a stage of time; on a periodic lap the last
    stage precedes the first. The time between midpoints stays finite at a stop (v_i = 0)
    as long as the neighbouring speeds are not, which is what keeps a jerk limit well
    posed at the start, at the end and at a stop at a curvature jump: along the path
    ``j = v du/ds`` vanishes at v = 0 and would not restrain the acceleration there.

    Rows today (physics.md, "Derivatives along the path"): the path jerk ``da/dt``
    (``q = u``, label ``"jerk"``) and each wheel's jerk (``q = u (1 -/+ kappa b) -/+ b
    kappa' v^2``, ``b = T/2``, label ``"wheel_jerk"``), whose continuous form is ``j (1
    -/+ kappa b) -/+ b v (3 u kappa' + v^2 kappa'')``.

    Attributes
    ----------
    accel_coef, v2_coef : ndarray, shape (N, n_rows)
        Coefficients of u (dimensionless) and of the midpoint squared speed (1/m) at
        each stage's midpoint.
    bound : ndarray, shape (n_rows,)
        Largest rate, units of q per second (m/s^3 for the jerks).
    label : tuple of str
    point_scale : ndarray, shape (N+1, n_rows), optional
        A factor on each grid point's discrete rate (:func:`rate_values`): above 1 it
        tightens the bound there. The planner sets it where the time-domain profile's
        own jerk exceeds the discrete one (:mod:`slipplan.planning.jerk_time`); None
        is 1 everywhere.
    """

    accel_coef: np.ndarray
    v2_coef: np.ndarray
    bound: np.ndarray
    label: tuple[str, ...]
    point_scale: np.ndarray | None = None

    @property
    def n_rows(self) -> int:
        """Number of rate-limited quantities."""
        return len(self.bound)


def rate_constraints(kappa_mid, dkappa_mid, robot: Robot) -> RateConstraints | None:
    """The rate constraints of a robot at the stage midpoints, or None if it has none.

    Parameters
    ----------
    kappa_mid, dkappa_mid : ndarray, shape (N,)
        Curvature (1/m) and its arc-length derivative (1/m^2) at the stage midpoints.
    robot : Robot
        ``max_jerk`` and ``max_wheel_jerk`` (m/s^3) are the bounds.
    """
    kappa_mid = np.asarray(kappa_mid, dtype=float)
    dkappa_mid = np.asarray(dkappa_mid, dtype=float)
    accel, v2, bound, label = [], [], [], []
    if math.isfinite(robot.max_jerk):
        accel.append(np.ones_like(kappa_mid))
        v2.append(np.zeros_like(kappa_mid))
        bound.append(robot.max_jerk)
        label.append("jerk")
    if math.isfinite(robot.max_wheel_jerk):
        half = 0.5 * robot.tread
        for sign in (1.0, -1.0):  # right wheel, left wheel (the wheel accelerations)
            accel.append(1.0 + sign * half * kappa_mid)
            v2.append(sign * half * dkappa_mid)
            bound.append(robot.max_wheel_jerk)
            label.append("wheel_jerk")
    if not bound:
        return None
    return RateConstraints(np.stack(accel, axis=1), np.stack(v2, axis=1),
                           np.asarray(bound, dtype=float), tuple(label))


def rate_values(rates: RateConstraints, u, v2, deltas, *, rest_start: bool, rest_end: bool,
                periodic: bool) -> np.ndarray:
    """The discrete rates of :class:`RateConstraints` at every grid point.

    Parameters
    ----------
    rates : RateConstraints
    u : ndarray, shape (N,)
        Stage accelerations, m/s^2.
    v2 : ndarray, shape (N+1,)
        Squared speeds at the grid points, (m/s)^2.
    deltas : ndarray, shape (N,)
        Stage lengths, m.
    rest_start, rest_end : bool
        Whether the robot is at rest before the first and after the last stage.
    periodic : bool
        Whether the last stage precedes the first (a periodic lap).

    Returns
    -------
    ndarray, shape (N+1, n_rows)
        The rate arriving at each grid point (at grid point i, from the middle of the
        stage before to the middle of the stage after), units of q per second, times
        ``rates.point_scale`` if set; 0 where no stage or no rest lies on one side.
    """
    u = np.asarray(u, dtype=float)
    v = np.sqrt(np.maximum(np.asarray(v2, dtype=float), 0.0))
    deltas = np.asarray(deltas, dtype=float)
    q = rates.accel_coef * u[:, None] + rates.v2_coef * (0.5 * (v[:-1] ** 2 + v[1:] ** 2))[:, None]
    half = deltas / (v[:-1] + v[1:])  # half of each stage's time, s
    out = np.zeros((len(v), rates.n_rows))
    out[1:-1] = (q[1:] - q[:-1]) / (half[:-1] + half[1:])[:, None]
    if periodic:
        wrap = (q[0] - q[-1]) / (half[-1] + half[0])
        out[0] = out[-1] = wrap
    else:
        if rest_start:
            out[0] = q[0] / half[0]
        if rest_end:
            out[-1] = -q[-1] / half[-1]
    if rates.point_scale is not None:
        out = out * rates.point_scale
    return out
