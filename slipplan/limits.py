"""The physical ranges of a problem file's numbers, in one place.

Every numeric key of a problem file is declared with a range (its :class:`~slipplan.settings.Spec`);
the bounds that several keys share, and the limits on what a file may make the planner
build (its size, its number of segments, points and grid points, the length and the
curvature of its course), are named here. They are wide -- a robot from a toy to a
truck, a tray from a coin to a table, a course from a millimetre to 100 km -- and they
keep every derived quantity (a squared speed, a cell count, a grid, the memory of a
segment list) far from overflow and underflow, so that every file they accept plans or
is reported infeasible with a reason. ``python -m slipplan.reference`` writes the
README's table of them.
"""

from __future__ import annotations

__all__ = [
    "MAX_FILE_BYTES",
    "MAX_ITEMS",
    "MAX_POLYGON_POINTS",
    "MAX_OBJECTS",
    "MAX_PLACEMENTS",
    "LENGTH_MIN",
    "COURSE_LENGTH_MAX",
    "WORLD_COORD_MAX",
    "ROBOT_COORD_MAX",
    "SIZE_MIN",
    "CURVATURE_MAX",
    "ANGLE_MAX",
    "SPEED_MIN",
    "SPEED_MAX",
    "ACCEL_MIN",
    "ACCEL_MAX",
    "G_MIN",
    "G_MAX",
    "MU_MIN",
    "MU_MAX",
    "MARGIN_MAX",
    "BUDGET_MIN",
    "GRID_POINTS_MAX",
    "GRID_STEP_MIN",
    "COURSE_CELLS_MAX",
    "TIME_MAX",
]

#: Largest problem file read, bytes (4 MiB: some 100 000 waypoints).
MAX_FILE_BYTES = 4 * 1024 * 1024
#: Most segments of a segments course and most waypoints.
MAX_ITEMS = 10_000
#: Most vertices of a region or a tray outline (their checks are quadratic).
MAX_POLYGON_POINTS = 256
#: Most carried objects.
MAX_OBJECTS = 64
#: Most placements checked at every grid point: the positions and the vertices of the
#: regions' convex hulls, summed over the objects (the constraint rows, and so the
#: planner's memory and time, grow with them).
MAX_PLACEMENTS = 1024

#: Shortest typed length (a segment, a line, x_end), m.
LENGTH_MIN = 1e-4
#: Longest course, m (100 km), and longest typed length.
COURSE_LENGTH_MAX = 1e5
#: Largest |coordinate| of a waypoint, world frame, m.
WORLD_COORD_MAX = 1e5
#: Largest |coordinate| on the robot (object positions, regions, the tray outline), m.
ROBOT_COORD_MAX = 10.0
#: Smallest size of an object (footprint, height) and of the robot's tread, m.
SIZE_MIN = 1e-4
#: Largest |curvature| a file may type or a sine may reach, 1/m (a 0.1 mm radius).
CURVATURE_MAX = 1e4
#: Largest turning angle of an arc, rad (about 160 turns).
ANGLE_MAX = 1e3

#: Slowest and fastest speed limits, m/s.
SPEED_MIN = 1e-3
SPEED_MAX = 100.0
#: Smallest and largest acceleration limits, m/s^2 (and yaw rates, rad/s, and so on).
ACCEL_MIN = 1e-3
ACCEL_MAX = 1e3
#: Gravity, m/s^2 (a small asteroid to ten times Jupiter).
G_MIN = 0.1
G_MAX = 100.0
#: Friction coefficients, dimensionless.
MU_MIN = 1e-3
MU_MAX = 10.0
#: Largest friction margin, dimensionless.
MARGIN_MAX = 100.0
#: Smallest friction budget of an object, ``mu_static g / friction_margin``, m/s^2 (g and
#: mu at their lowest together; below it TOPP-RA's polygons lose the profile).
BUDGET_MIN = 1e-4

#: Most grid points of a uniform grid (``grid_points``, or length / ``grid_step``).
GRID_POINTS_MAX = 50_000
#: Smallest ``grid_step``, m.
GRID_STEP_MIN = 1e-5
#: Most quadrature cells of a segments course (clothoids are cut where the heading
#: turns by 0.25 rad): a bound on the total turning of its clothoids.
COURSE_CELLS_MAX = 1_000_000
#: Longest time a file may give (stop, limit, disturbance), s (11.6 days).
TIME_MAX = 1e6
