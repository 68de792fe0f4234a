"""The MuJoCo rig: rigid objects on a fixed tray, driven by the tray frame's inertial forces.

The tray is fixed in the world and is the robot frame (x forward, y left, origin at the
axle midpoint). Each object is a free rigid body (a box for a rectangle footprint, a
cylinder for a disc) standing on it, and is given, at every step, the inertial forces of
that frame computed from the commanded motion (Eq. 19-20 written as forces on a body in
the moving frame): ``-m (a_rigid(r) + 2 omega z x rho)`` at its centre of mass, with
``a_rigid`` of :func:`slipplan.slipmodel.rigid_acceleration` (the reference point's
acceleration, the yaw-acceleration term and the centripetal term) and the Coriolis
term of its velocity relative to the tray, and the yaw torque ``-I_z d omega/dt`` on its
own spin. Contact, friction, sliding and tipping are MuJoCo's; the rig only switches
each body's friction coefficient between ``mu_static`` and ``mu_kinetic`` (MuJoCo has
one). ``docs/verify.md`` says why the tray is fixed rather than driven, and how the
settings below were chosen.

``mujoco`` is imported when a :class:`Rig` is built, not with this module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slipplan import slipmodel as sm
from slipplan.robot import CarriedObject

__all__ = [
    "TIMESTEP",
    "IMPRATIO",
    "CONTACT_SOLREF",
    "CONDIM",
    "SLIDE_SPEED",
    "BREAKAWAY_TOLERANCE",
    "DEFAULT_MASS",
    "DEFAULT_FOOTPRINT_RADIUS",
    "SETTLE_TIME",
    "Body",
    "body_for",
    "Rig",
]

#: MuJoCo step, s. Half a millisecond, for the stiff contact below.
TIMESTEP = 5e-4
#: Ratio of frictional to normal constraint impedance: stiff friction, little creep.
IMPRATIO = 10.0
#: Contact time constant (s) and damping ratio (MuJoCo's ``solref``; at least two steps).
#: MuJoCo's default (0.02, 1) lets a tall object tip at about 0.98 of g b / h and creep
#: ten times more; (0.004, 1) at a 1 ms step still lets a bottle at 0.98 of g R / h rock
#: and fall over when its load reverses or turns at 10 rad/s (``docs/verify.md``).
CONTACT_SOLREF = (0.001, 1.0)
#: Contact dimensions: normal, two tangential and torsional friction. Without the
#: torsional one (``condim = 3``) MuJoCo's three contact points of a cylinder hold
#: its spin so loosely that a bottle turns under its tiny yaw torque and, near its
#: tipping limit, falls over.
CONDIM = 4
#: A body whose centre of mass moves faster than this over the tray slides, m/s: its
#: friction is then ``mu_kinetic`` (a held body creeps on MuJoCo's soft contact at
#: hundredths of a millimetre per second).
SLIDE_SPEED = 2e-4
#: The rig's break-away needs the inertial force over static friction by more than this
#: fraction: a plan held at utilisation 1 (to its rounding, 1e-6) is left to MuJoCo's
#: own friction there, which creeps rather than breaks away.
BREAKAWAY_TOLERANCE = 1e-3
#: Mass of an object whose file gives none, kg (it cancels from every condition).
DEFAULT_MASS = 0.5
#: Footprint radius of an object whose file gives no footprint, m.
DEFAULT_FOOTPRINT_RADIUS = 0.02
#: Time the objects settle on the tray, at rest, before the motion starts, s.
SETTLE_TIME = 0.1


@dataclass(frozen=True)
class Body:
    """One rigid body of the rig: an object at one placement.

    Attributes
    ----------
    name : str
        ``name`` or ``name@<placement>``.
    position : tuple of float
        Centre of mass on the tray, robot frame, m.
    shape : str
        ``"box"`` or ``"cylinder"``.
    half_sizes : tuple of float
        Box ``(b_x, b_y, h)``, cylinder ``(R, h)``: half-lengths, m; ``h`` is the centre
        of mass height above the tray.
    mass : float
        kg.
    mu : float
        Static friction coefficient.
    contact_radius : float
        Mean distance of the footprint from its centre, m: the lever of its torsional
        friction (Eq. 14, uniform pressure).
    mu_kinetic : float, optional
        Sliding friction coefficient (default ``mu``).
    """

    name: str
    position: tuple[float, float]
    shape: str
    half_sizes: tuple[float, ...]
    mass: float
    mu: float
    contact_radius: float
    mu_kinetic: float | None = None

    @property
    def kinetic(self) -> float:
        """Sliding friction coefficient (``mu`` when not given)."""
        return self.mu if self.mu_kinetic is None else self.mu_kinetic

    @property
    def height(self) -> float:
        """Centre of mass height above the tray, m."""
        return self.half_sizes[-1]

    @property
    def topple_angle(self) -> float:
        """Tilt at which the centre of mass passes over the nearest support edge, rad."""
        return math.atan2(min(self.half_sizes[:-1]), self.height)


def body_for(obj: CarriedObject, position: tuple[float, float], name: str) -> Body:
    """The rigid body of an object at a placement.

    Its footprint and ``height`` as the file gives them. Without a footprint: a disc of
    :data:`DEFAULT_FOOTPRINT_RADIUS`. Without a height: a flat body whose centre of mass
    stands at ``min(b, b / (2 mu_s))`` (``b`` the smallest half-width), so that
    friction gives way at half the load that would tip it (the planner does not check
    tipping for such an object, so the rig must not invent it). Without a mass:
    :data:`DEFAULT_MASS`.
    """
    if obj.footprint is not None:
        shape, widths = "box", (float(obj.footprint[0]), float(obj.footprint[1]))
    else:
        radius = obj.footprint_radius if obj.footprint_radius is not None else (
            DEFAULT_FOOTPRINT_RADIUS)
        shape, widths = "cylinder", (float(radius),)
    if obj.height is not None:
        h = float(obj.height)
    else:
        b = min(widths)
        h = min(b, 0.5 * b / obj.mu_static)
    mass = float(obj.mass) if obj.mass is not None else DEFAULT_MASS
    lever = obj.mean_contact_radius() if obj.has_footprint else 2.0 * widths[0] / 3.0
    return Body(name, (float(position[0]), float(position[1])), shape, (*widths, h), mass,
                float(obj.mu_static), float(lever), float(obj.mu_kinetic))


def _xml(bodies: list[Body], g: float) -> str:
    tc, damp = CONTACT_SOLREF
    parts = [
        '<mujoco model="slipplan-verify">',
        f'<option timestep="{TIMESTEP!r}" gravity="0 0 {-g!r}" cone="elliptic" '
        f'impratio="{IMPRATIO!r}"/>',
        f'<default><geom condim="{CONDIM}" solref="{tc!r} {damp!r}"/></default>',
        "<worldbody>",
        # tray: friction 0, so that each contact takes its object's (MuJoCo takes the max)
        '<geom name="tray" type="plane" size="0 0 1" friction="0 0 0" contype="1" '
        'conaffinity="2"/>',
    ]
    for i, b in enumerate(bodies):
        x, y = b.position
        size = " ".join(repr(float(s)) for s in b.half_sizes)
        torsion = b.mu * b.contact_radius  # torsional friction, m (Eq. 14's mu rho)
        parts.append(
            f'<body name="b{i}" pos="{x!r} {y!r} {b.height!r}"><freejoint/>'
            f'<geom type="{b.shape}" size="{size}" mass="{b.mass!r}" '
            f'friction="{b.mu!r} {torsion!r} 0" contype="2" conaffinity="1"/></body>'
        )
    parts += ["</worldbody>", "</mujoco>"]
    return "\n".join(parts)


def _axes(quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body x and z axes in the world from quaternions (w, x, y, z), shape (n, 3) each."""
    w, x, y, z = quat.T
    xa = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], -1)
    za = np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], -1)
    return xa, za


class Rig:
    """A MuJoCo model of the tray and its bodies, stepped along a commanded motion.

    Parameters
    ----------
    bodies : list of Body
    g : float
        Gravity, m/s^2.

    Notes
    -----
    Object-object contacts are off (``contype``/``conaffinity``): the placements of one
    region object overlap, and the planner treats the objects independently.
    """

    def __init__(self, bodies: list[Body], g: float):
        import mujoco

        self._mj = mujoco
        self.bodies = list(bodies)
        self.g = float(g)
        self.model = mujoco.MjModel.from_xml_string(_xml(self.bodies, self.g))
        self.data = mujoco.MjData(self.model)
        n = len(self.bodies)
        self.n = n
        self._mass = np.array([b.mass for b in self.bodies])
        # body 0 is the world; bodies 1..n are the objects, in order
        self._izz = np.asarray(self.model.body_inertia[1:, 2], dtype=float).copy()
        self._half = np.array([b.height for b in self.bodies])
        self._base0 = np.zeros((n, 2))
        self._yaw0 = np.zeros(n)
        # views into MuJoCo's buffers (kept: fetching them costs more than a step)
        self._qpos = self.data.qpos.reshape(n, 7)
        self._qvel = self.data.qvel.reshape(n, 6)  # free joint: world linear velocity first
        self._force = self.data.xfrc_applied[1:]
        # MuJoCo has one friction coefficient: each body's geom takes mu_static while it
        # sticks and mu_kinetic while it slides (geom k + 1: geom 0 is the tray)
        self._mu = np.array([[b.mu, b.kinetic] for b in self.bodies])
        self._switch = bool((self._mu[:, 1] != self._mu[:, 0]).any())
        self._sliding = np.zeros(n, dtype=bool)
        self._friction = self.model.geom_friction[1:]
        self._lever = np.array([b.contact_radius for b in self.bodies])
        hold = (1.0 + BREAKAWAY_TOLERANCE) * self._mu[:, 0] * self._mass * self.g
        self._hold2 = hold**2  # N^2

    # ------------------------------------------------------------------ state
    def pose(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centre of mass (n, 3), body x axis (n, 3) and z axis (n, 3), from ``qpos``
        (``xpos`` lags a step behind)."""
        q = self._qpos
        xa, za = _axes(q[:, 3:7])
        return q[:, :3], xa, za

    def base_positions(self) -> np.ndarray:
        """Centre of each body's base on the tray, robot frame, m, shape (n, 2)."""
        com, _, za = self.pose()
        return com[:, :2] - self._half[:, None] * za[:, :2]

    def measure(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Each body's base centre (m, shape (n, 2)), its slide from where it settled
        (m), its tilt (rad) and its yaw relative to the tray (rad, absolute value)."""
        com, xa, za = self.pose()
        base = com[:, :2] - self._half[:, None] * za[:, :2]
        d = base - self._base0
        slide = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2)
        tilt = np.arccos(np.clip(za[:, 2], -1.0, 1.0))
        yaw = np.arctan2(xa[:, 1], xa[:, 0]) - self._yaw0
        yaw = np.abs((yaw + math.pi) % (2 * math.pi) - math.pi)
        return base, slide, tilt, yaw

    def settle(self) -> None:
        """Let the bodies settle at rest for :data:`SETTLE_TIME`; slides count from here."""
        self._force[:] = 0.0
        self._mj.mj_step(self.model, self.data, int(round(SETTLE_TIME / TIMESTEP)))
        com, xa, za = self.pose()
        self._base0 = com[:, :2] - self._half[:, None] * za[:, :2]
        self._yaw0 = np.arctan2(xa[:, 1], xa[:, 0])

    def drive(self, dvdt, v, omega, domega) -> None:
        """Load a motion: one entry per :data:`TIMESTEP` (step means), for :meth:`step`.

        The rigid acceleration of Eq. 10 is affine in the position on the tray, so it is
        evaluated once for the whole motion at the origin and per unit of x and of y
        (:func:`~slipplan.slipmodel.rigid_acceleration`).

        Parameters
        ----------
        dvdt, v, omega, domega : array_like, shape (n,)
            The reference point's acceleration (m/s^2) and speed (m/s), the yaw rate
            (rad/s) and yaw acceleration (rad/s^2).
        """
        dvdt, v, omega, domega = (np.asarray(a, dtype=float) for a in (dvdt, v, omega, domega))
        zero = np.zeros_like(dvdt)
        origin = sm.rigid_acceleration(dvdt, v, omega, domega, 0.0, 0.0)
        per_x = sm.rigid_acceleration(zero, zero, omega, domega, 1.0, 0.0)
        per_y = sm.rigid_acceleration(zero, zero, omega, domega, 0.0, 1.0)
        self._coef = np.column_stack([origin, per_x, per_y, 2.0 * omega, domega]).tolist()

    def step(self, i: int) -> None:
        """Step ``i`` of the loaded motion (:meth:`drive`): one :data:`TIMESTEP` under the
        frame's inertial forces, ``-m (a_rigid(r) + 2 omega z x rho)`` and
        ``-I_z d omega/dt`` (Eq. 10, 19)."""
        a0x, a0y, axx, axy, ayx, ayy, w2, dw = self._coef[i]
        q, vel, f = self._qpos, self._qvel, self._force
        x, y = q[:, 0], q[:, 1]
        m = self._mass
        f[:, 0] = (a0x + axx * x + ayx * y - w2 * vel[:, 1]) * -m
        f[:, 1] = (a0y + axy * x + ayy * y + w2 * vel[:, 0]) * -m
        f[:, 5] = self._izz * -dw  # the frame's yaw acceleration on the body's own spin
        if self._switch:
            self._kinetic_switch(vel, f)
        self._mj.mj_step(self.model, self.data)

    def _kinetic_switch(self, vel: np.ndarray, f: np.ndarray) -> None:
        """Give each body mu_kinetic while it slides: from the step in which its inertial
        force exceeds static friction ``mu_s m g`` (Coulomb's break-away) for as long as
        its centre of mass moves faster than :data:`SLIDE_SPEED`; mu_static otherwise."""
        sliding = (f[:, 0] ** 2 + f[:, 1] ** 2 > self._hold2) | (
            self._sliding & (vel[:, 0] ** 2 + vel[:, 1] ** 2 > SLIDE_SPEED**2))
        changed = sliding != self._sliding
        if changed.any():
            self._sliding = sliding
            mu = np.where(sliding, self._mu[:, 1], self._mu[:, 0])
            self._friction[:, 0] = mu
            self._friction[:, 1] = mu * self._lever

    def rest(self, steps: int = 1) -> None:
        """``steps`` of :data:`TIMESTEP` with the robot at rest (no inertial forces)."""
        self._force[:] = 0.0
        self._mj.mj_step(self.model, self.data, steps)
