"""The robot, the objects it carries and the tray they stand on.

These are plain value types that check themselves on construction: every field is
declared once with :func:`slipplan.settings.setting` (unit, range, description), and the
problem-file schema and the README's reference tables are read from those declarations.
Unset limits are ``math.inf`` (as in Ruckig), never magic numbers. Every check raises
:class:`~slipplan.errors.ProblemError` naming the field, the value and the unit; the
problem-file loader adds the file and the key prefix.

Frames follow ``physics.md``: the robot frame has its origin at the midpoint of the
driving-wheel axle, x forward, y to the left.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from slipplan import limits as lim
from slipplan.errors import ProblemError
from slipplan.settings import Settings, setting

__all__ = ["Robot", "CarriedObject", "Tray", "convex_hull", "point_in_polygon"]

#: Names appear in CSV headers (``slip_util_<name>``), so they are kept to a safe set.
NAME_PATTERN = re.compile(r"^[A-Za-z0-9_\-]{1,64}$")


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull of 2-D points (Andrew's monotone chain), counter-clockwise.

    Parameters
    ----------
    points : ndarray, shape (n, 2)
        Points in the plane, m.

    Returns
    -------
    ndarray, shape (h, 2)
        Hull vertices in counter-clockwise order, collinear points removed.
    """
    pts = sorted(set(map(tuple, np.asarray(points, dtype=float))))
    if len(pts) <= 2:
        return np.array(pts, dtype=float)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def point_in_polygon(x: np.ndarray, y: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Whether points lie inside (or on the edge of) a simple polygon.

    Parameters
    ----------
    x, y : array_like
        Coordinates of the points, m (broadcast together).
    polygon : ndarray, shape (n, 2)
        Vertices of a simple polygon, m, in either orientation.

    Returns
    -------
    ndarray of bool
        True where the point is inside or within 1e-12 m of an edge.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    inside = np.zeros(np.broadcast(x, y).shape, dtype=bool)
    on_edge = np.zeros_like(inside)
    n = len(polygon)
    for i in range(n):
        x1, y1 = polygon[i]
        x2, y2 = polygon[(i + 1) % n]
        crosses = (y1 > y) != (y2 > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
        inside ^= crosses & (x < x_at)
        # distance to the edge, for points on the boundary
        ex, ey = x2 - x1, y2 - y1
        length2 = ex * ex + ey * ey
        t = np.clip(((x - x1) * ex + (y - y1) * ey) / length2, 0.0, 1.0) if length2 > 0 else 0.0
        dist2 = (x - (x1 + t * ex)) ** 2 + (y - (y1 + t * ey)) ** 2
        on_edge |= dist2 <= 1e-24
    return inside | on_edge


def _polygon_area(polygon: np.ndarray) -> float:
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _segments_cross(p1, p2, q1, q2) -> bool:
    """Proper crossing of segments p1p2 and q1q2 (touching at ends does not count)."""

    def orient(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])

    d1, d2 = orient(q1, q2, p1), orient(q1, q2, p2)
    d3, d4 = orient(p1, p2, q1), orient(p1, p2, q2)
    return d1 * d2 < 0 and d3 * d4 < 0


@dataclass(frozen=True)
class Robot(Settings):
    """A two-wheel differential-drive robot (the ``[robot]`` table).

    Parameters
    ----------
    tread : float
        Distance between the two driving wheels, m (the paper's T).
    max_wheel_speed : float
        Largest speed of either wheel's contact point, m/s.
    max_wheel_accel : float, optional
        Largest acceleration of either wheel, m/s^2. ``inf`` (default) when unlimited.
    max_speed : float, optional
        Largest speed of the reference point (axle midpoint), m/s. ``inf`` when unset.
    max_yaw_rate : float, optional
        Largest yaw rate ``|kappa v|``, rad/s (a speed limit ``v <= max_yaw_rate /
        |kappa|`` in bends). ``inf`` when unset.
    max_yaw_accel : float, optional
        Largest yaw acceleration ``|kappa a + kappa' v^2|``, rad/s^2. ``inf`` when unset;
        when set, the robot must stop where the curvature jumps.
    max_jerk : float, optional
        Largest path jerk ``da/dt`` of the reference point, m/s^3 (``inf``: none). Only
        backends that take constraints between stages impose it
        (:mod:`slipplan.planning.backend`).
    max_wheel_jerk : float, optional
        Largest jerk of either wheel, m/s^3 (``inf``: none); as ``max_jerk``.
    """

    TABLE = "robot"
    tread: float = setting(None, "float", unit="m", ge=lim.SIZE_MIN, le=lim.ROBOT_COORD_MAX,
                           required=True,
                           doc="distance between the driving wheels")
    max_wheel_speed: float = setting(None, "float", unit="m/s", ge=lim.SPEED_MIN,
                                     le=lim.SPEED_MAX, required=True,
                                     doc="largest speed of either wheel")
    max_wheel_accel: float = setting(math.inf, unit="m/s^2", ge=lim.ACCEL_MIN,
                                     le=lim.ACCEL_MAX, allow_inf=True,
                                     doc="largest acceleration of either wheel (unset: none)")
    max_speed: float = setting(math.inf, unit="m/s", ge=lim.SPEED_MIN, le=lim.SPEED_MAX,
                               allow_inf=True,
                               doc="largest speed of the axle midpoint (unset: none)")
    max_yaw_rate: float = setting(math.inf, unit="rad/s", ge=lim.ACCEL_MIN, le=lim.ACCEL_MAX,
                                  allow_inf=True,
                                  doc="largest yaw rate (unset: none)")
    max_yaw_accel: float = setting(math.inf, unit="rad/s^2", ge=lim.ACCEL_MIN,
                                   le=10 * lim.ACCEL_MAX, allow_inf=True,
                                   doc="largest yaw acceleration (unset: none)")
    max_jerk: float = setting(math.inf, unit="m/s^3", ge=lim.ACCEL_MIN,
                              le=1000 * lim.ACCEL_MAX, allow_inf=True, cli=True,
                              doc="largest path jerk da/dt (unset: none)")
    max_wheel_jerk: float = setting(math.inf, unit="m/s^3", ge=lim.ACCEL_MIN,
                                    le=1000 * lim.ACCEL_MAX, allow_inf=True, cli=True,
                                    doc="largest jerk of either wheel (unset: none)")


@dataclass(frozen=True)
class CarriedObject(Settings):
    """A loose object standing on the robot's tray (one ``[[objects]]`` table).

    Exactly one of ``position`` and ``region`` is given.

    Parameters
    ----------
    name : str
        Identifier, letters, digits, ``_`` and ``-`` only (it becomes a CSV column name).
    mu_static : float
        Static friction coefficient between object and tray, > 0.
    position : tuple of float, optional
        Centre of mass in the robot frame ``(x forward, y left)``, m.
    region : sequence of (x, y), optional
        Polygon in the robot frame, m, anywhere inside which the object may stand. The
        plan then holds for every placement in it (its convex hull's vertices are
        checked, which is exact because ``|a|`` is convex in the position).
    mu_kinetic : float, optional
        Sliding (Coulomb) friction coefficient, ``0 < mu_kinetic <= mu_static``;
        defaults to ``mu_static``.
    mass : float, optional
        Mass, kg. It cancels from every no-slip condition; it is carried for reports.
    footprint_radius : float, optional
        Radius of a disc-shaped footprint, m: enables the rotational-slip check of
        Eq. 14/18 (and tipping, with ``height``).
    footprint : tuple of float, optional
        Half-lengths ``(b_x, b_y)`` of a rectangular footprint, forward and sideways, m.
    height : float, optional
        Height of the centre of mass above the tray, m: enables the tipping check.
        Needs a footprint.
    """

    EXCLUSIVE = (("footprint_radius", "footprint"),)
    name: str = setting(None, "str", required=True,
                        doc="letters, digits, _ and -; names the CSV columns (default objectN)")
    mu_static: float = setting(None, "float", unit="-", ge=lim.MU_MIN, le=lim.MU_MAX,
                               required=True,
                               doc="static friction coefficient with the tray")
    position: tuple[float, float] | None = setting(
        None, "point", unit="m", ge=-lim.ROBOT_COORD_MAX, le=lim.ROBOT_COORD_MAX,
        doc="centre of mass, robot frame (x forward, y left)")
    region: tuple[tuple[float, float], ...] | None = setting(
        None, "points", unit="m", min_items=3, max_items=lim.MAX_POLYGON_POINTS,
        ge=-lim.ROBOT_COORD_MAX, le=lim.ROBOT_COORD_MAX,
        doc="instead of position: a polygon anywhere in which the object may stand")
    mu_kinetic: float | None = setting(None, "float", unit="-", ge=lim.MU_MIN, le=lim.MU_MAX,
                                       doc="sliding friction coefficient (default mu_static)")
    mass: float | None = setting(None, "float", unit="kg", ge=1e-6, le=1e6,
                                 doc="mass (cancels from every no-slip condition)")
    footprint_radius: float | None = setting(
        None, "float", unit="m", ge=lim.SIZE_MIN, le=lim.ROBOT_COORD_MAX,
        doc="disc footprint: enables rotational slip (Eq. 14/18)")
    footprint: tuple[float, float] | None = setting(
        None, "point", unit="m", ge=lim.SIZE_MIN, le=lim.ROBOT_COORD_MAX,
        doc="instead: half-lengths (forward, sideways) of a "
        "rectangle")
    height: float | None = setting(None, "float", unit="m", ge=lim.SIZE_MIN,
                                   le=lim.ROBOT_COORD_MAX,
                                   doc="centre of mass above the tray: enables tipping")
    points: np.ndarray = field(init=False, repr=False, compare=False)

    def check(self) -> None:
        """Rules between the fields: name, mu_kinetic <= mu_static, position xor region."""
        if not NAME_PATTERN.match(self.name):
            raise ProblemError(
                f"must be 1-64 letters, digits, '_' or '-', got {self.name!r}", key="name"
            )
        if self.mu_kinetic is None:
            object.__setattr__(self, "mu_kinetic", self.mu_static)
        elif self.mu_kinetic > self.mu_static:
            raise ProblemError(
                f"must be <= mu_static ({self.mu_static!r}), got {self.mu_kinetic!r}",
                key="mu_kinetic",
            )
        if (self.position is None) == (self.region is None):
            raise ProblemError(
                "give exactly one of 'position' and 'region'",
                key="position" if self.position is None else "region",
            )
        if self.position is not None:
            pts = np.array([self.position], dtype=float)
        else:
            hull = convex_hull(np.array(self.region, dtype=float))
            if len(hull) < 3 or abs(_polygon_area(hull)) < 1e-12:
                raise ProblemError(
                    f"must enclose an area (at least 3 points not on one line), got "
                    f"{self.region!r}",
                    key="region",
                )
            pts = hull
        pts.setflags(write=False)
        object.__setattr__(self, "points", pts)
        if self.height is not None and not self.has_footprint:
            raise ProblemError(
                "tipping needs a footprint: give 'footprint_radius' or 'footprint' "
                "with 'height'",
                key="height",
            )

    @property
    def has_footprint(self) -> bool:
        """True when a footprint is given (rotational slip is then checked)."""
        return self.footprint_radius is not None or self.footprint is not None

    @property
    def can_tip(self) -> bool:
        """True when ``height`` and a footprint are given (tipping is then checked)."""
        return self.height is not None

    def mean_contact_radius(self) -> float:
        """Mean distance ``rho`` of the footprint from its centre (uniform pressure), m.

        Disc of radius R: ``2 R / 3``. Rectangle with half-lengths (a, b):
        ``[2 a b d + a^3 ln((b + d)/a) + b^3 ln((a + d)/b)] / (6 a b)``, d = sqrt(a^2 + b^2).
        """
        if self.footprint_radius is not None:
            return 2.0 * self.footprint_radius / 3.0
        if self.footprint is None:
            raise ValueError(f"object {self.name!r} has no footprint")
        a, b = self.footprint
        d = math.hypot(a, b)
        return (2 * a * b * d + a**3 * math.log((b + d) / a) + b**3 * math.log((a + d) / b)) / (
            6 * a * b
        )

    def polar_radius_of_gyration2(self) -> float:
        """``I_z / m`` of a uniform footprint about its centre, m^2.

        Disc: ``R^2 / 2``; rectangle with half-lengths (a, b): ``(a^2 + b^2) / 3``.
        """
        if self.footprint_radius is not None:
            return 0.5 * self.footprint_radius**2
        if self.footprint is None:
            raise ValueError(f"object {self.name!r} has no footprint")
        a, b = self.footprint
        return (a * a + b * b) / 3.0


@dataclass(frozen=True)
class Tray(Settings):
    """The outline of the robot's tray, in the robot frame (the ``[tray]`` table).

    Parameters
    ----------
    outline : sequence of (x, y)
        Vertices of a simple polygon, m. Objects must stand inside it; an object that
        slides over its edge falls off.
    """

    TABLE = "tray"
    outline: tuple[tuple[float, float], ...] = setting(
        None, "points", unit="m", min_items=3, max_items=lim.MAX_POLYGON_POINTS,
        ge=-lim.ROBOT_COORD_MAX, le=lim.ROBOT_COORD_MAX, required=True,
        doc="vertices of a simple polygon, robot frame")
    polygon: np.ndarray = field(init=False, repr=False, compare=False)

    def check(self) -> None:
        """The outline is a simple polygon that encloses an area."""
        poly = np.array(self.outline, dtype=float)
        n = len(poly)
        for i in range(n):
            for j in range(i + 2, n):
                if i == 0 and j == n - 1:
                    continue
                if _segments_cross(poly[i], poly[(i + 1) % n], poly[j], poly[(j + 1) % n]):
                    raise ProblemError(
                        f"edges {i} and {j} cross: the outline must be a simple polygon",
                        key="tray.outline",
                    )
        if abs(_polygon_area(poly)) < 1e-12:
            raise ProblemError(f"must enclose an area, got {self.outline!r}",
                               key="tray.outline")
        poly.setflags(write=False)
        object.__setattr__(self, "polygon", poly)

    def contains(self, x, y) -> np.ndarray:
        """Whether robot-frame points ``(x, y)`` (m) lie on the tray."""
        return point_in_polygon(x, y, self.polygon)

    def check_object(self, obj: CarriedObject) -> None:
        """Raise ProblemError unless every placement of ``obj`` lies on the tray."""
        pts = obj.points
        inside = self.contains(pts[:, 0], pts[:, 1])
        key = "position" if obj.region is None else "region"
        if not inside.all():
            bad = pts[int(np.argmin(inside))]
            raise ProblemError(
                f"object {obj.name!r} at ({bad[0]:g}, {bad[1]:g}) m lies outside the tray outline",
                key=key,
            )
        if obj.region is not None:
            hull = obj.points
            m, n = len(hull), len(self.polygon)
            for i in range(m):
                for j in range(n):
                    if _segments_cross(
                        hull[i], hull[(i + 1) % m], self.polygon[j], self.polygon[(j + 1) % n]
                    ):
                        raise ProblemError(
                            f"object {obj.name!r}: region crosses the tray outline", key=key
                        )
