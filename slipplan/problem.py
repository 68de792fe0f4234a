"""Problem files: a course, a robot, its load and the plan settings, in TOML.

Files are read with the standard library's :mod:`tomllib`; nothing in a file is ever
evaluated as code. Every key is checked against a declared schema: an unknown key, a
wrong type, NaN or infinity, or an impossible value raises :class:`ProblemError` whose
message names the file, the key path (``objects[1].mu_static``, zero-based indices)
and the value.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from slipplan.course import (
    ArcSegment,
    ClothoidSegment,
    Course,
    LineSegment,
    make_course,
)
from slipplan.errors import ProblemError
from slipplan.robot import CarriedObject, Robot, Tray

__all__ = [
    "Problem",
    "PlanSettings",
    "TrackingSettings",
    "load_problem",
    "parse_problem",
    "tracking_with",
    "DEFAULT_G",
]

#: Standard gravity, m/s^2, used when a problem does not set ``g``.
DEFAULT_G = 9.81


# ---------------------------------------------------------------------------
# Settings value types
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class PlanSettings:
    """The ``[plan]`` table.

    Parameters
    ----------
    v_start, v_end : float or None
        Speed at the start and at the end of the course, m/s. ``None`` means 0 on an
        open course; on a closed course, when both are ``None`` the plan is the
        periodic lap (speed at the end equal to speed at the start).
    friction_margin : float
        Plan with ``mu_static / friction_margin`` for every object (>= 1).
    grid_step : float or None
        Largest grid spacing, m. ``None``: chosen from the course (see the planner).
    grid_points : int or None
        Number of grid points instead of ``grid_step``.
    grid_tolerance : float
        Wanted relative accuracy of the traversal time, which sets the automatic
        (non-uniform) grid; see :mod:`slipplan.planning.discretisation`.
    curvature_jump : str
        ``"stop"``: the plan comes to rest at a curvature jump wherever the jump makes
        an infinite yaw acceleration matter (objects off the reference point,
        footprints, wheel-acceleration limits); ``"error"``: refuse such a course and
        ask for a clothoid.
    polygon_sides : int
        Sides M of the polygon inscribed in each friction circle for the TOPP-RA
        backend (it gives away a factor cos(pi/M) of the friction budget).
    """

    v_start: float | None = None
    v_end: float | None = None
    friction_margin: float = 1.0
    grid_step: float | None = None
    grid_points: int | None = None
    grid_tolerance: float = 1e-3
    curvature_jump: str = "stop"
    polygon_sides: int = 64


@dataclass(frozen=True)
class TrackingSettings:
    """The ``[tracking]`` table: the online controller and the simulator.

    Parameters
    ----------
    lookahead : float
        Look-ahead distance L0 to the guidance target D_t, m (Sec. 4).
    lookahead_gain : float
        c in the speed-scheduled look-ahead ``L = L0 + c V^2`` (Sec. 6.3), s^2/m.
    guidance : str
        ``"general"`` (target at s_projected + L) or ``"paper"`` (target at x0 + L on a
        course y = f(x)); ``"course"`` is a diagnostic reference that drives the
        course's own curvature (not the paper's guidance, see
        :mod:`slipplan.tracking.guidance`).
    control_period : float
        Controller period, s.
    sim_step : float
        Integration step of robot and objects, s.
    epsilon : float
        The limiter's epsilon of Eq. 27, m/s^2.
    limiter : bool
        Whether the acceleration limiter of Sec. 5 is on for the ``greedy`` and ``plan``
        controllers (the ``curvature`` baseline runs without it unless asked).
    d_negative : str
        What the limiter does when D < 0: ``"paper"`` (dV/dt_max = 1.0) or
        ``"least_slip"`` (dV/dt = -B/A).
    greedy_accel : float
        dV_0d/dt of the greedy ramp V_0d = dV_0d/dt t, m/s^2 (Sec. 6.1).
    greedy_ramp : str
        How the greedy ramp is read: ``"time"``, ``V_0d = greedy_accel t`` (Sec. 6.1), or
        ``"speed"``, a desired acceleration from the measured speed, ``V_0d = V +
        greedy_accel h`` (Sec. 6.3's wording; see
        :class:`slipplan.tracking.controllers.GreedyCommand`).
    greedy_decel : float
        Deceleration of the stop command, m/s^2 (positive number).
    stop_time : float or None
        Time at which the greedy method starts to stop, s. ``None``: when the remaining
        distance is what it needs to stop at the end.
    stop_distance : float or None
        Arc length at which the greedy method starts to stop, m.
    servo_time_constant : float
        Time constant of each wheel's first-order servo, s.
    servo_max_accel : float
        Acceleration saturation of each wheel servo, m/s^2 (inf: the robot's
        ``max_wheel_accel``, no saturation if that is unset too).
    pose_noise : float
        Standard deviation of the measured position noise, m (0: none).
    heading_noise : float
        Standard deviation of the measured heading noise, rad.
    seed : int
        Seed of the noise generator.
    time_limit : float or None
        Simulated time after which a run that has not reached the end is reported as
        incomplete, s. ``None``: chosen from the plan.
    laps : int
        Laps driven on a closed course.
    plan_friction_margin : float
        Tracking margin (>= 1) on mu of the plan the ``plan`` controller tracks, on top
        of ``[plan].friction_margin``; reported as the run's ``tracking_margin``.
        Dimensionless, default 1.0: what the actuators and the guidance do to the
        objects is budgeted exactly where it acts (``plan_servo_ripple``,
        ``plan_path``), so a margin is only for what no model of the robot predicts
        (pose noise, friction that varies along the route).
    plan_path : str
        What the tracked plan is planned on: ``"driven"`` (default), the path the
        guidance drives, predicted by driving the loop without the load at the plan's
        speed (:mod:`slipplan.tracking.tracked_plan`); ``"course"``, the course itself.
    plan_servo_ripple : bool
        Whether the tracked plan budgets the servo's acceleration ripple within a control
        period (:func:`slipplan.slipmodel.servo_ripple`, from ``control_period`` and
        ``servo_time_constant``) on the rate terms of the objects' accelerations.
        Default true.
    plan_epsilon : float or None
        The limiter's epsilon (Eq. 27) for the ``plan`` controller, m/s^2, kept from the
        upper bound only; there the limiter is a safety net, bounding the acceleration
        at the start of each control period. ``None``: 0
        (``slipplan.tracking.simulator.PLAN_EPSILON_FRACTION`` times the lowest
        ``mu_static g``): the tracked plan already budgets the servo's ripple and the
        guidance's path, so the net acts only where a run leaves its plan.
    curvature_lateral_accel : float or None
        a_lat_max of the ``curvature`` baseline ``v <= sqrt(a_lat_max / |kappa_c|)``,
        m/s^2. ``None``: the lowest ``mu_static * g`` of the load.
    curvature_accel, curvature_decel : float or None
        The baseline's fixed acceleration and deceleration limits (positive numbers),
        m/s^2. ``None``: the lowest ``mu_static g`` of the load, capped at the robot's
        ``max_wheel_accel``: the friction budget a user of a navigation stack who knows
        the load would enter for each axis.
    friction_scale : float
        The true friction of the simulated contacts as a fraction of the file's
        ``mu_static`` and ``mu_kinetic`` (> 0). Only the objects' physics in the
        simulator uses it; the plans, the limiter and the baseline still believe the
        file's values, as a robot would that does not know today's tray. Dimensionless.
    """

    lookahead: float = 0.1
    lookahead_gain: float = 0.0
    guidance: str = "general"
    control_period: float = 0.01
    sim_step: float = 0.001
    epsilon: float = 0.1
    limiter: bool = True
    d_negative: str = "paper"
    greedy_accel: float = 0.03
    greedy_ramp: str = "time"
    greedy_decel: float = 0.04
    stop_time: float | None = None
    stop_distance: float | None = None
    servo_time_constant: float = 0.05
    servo_max_accel: float = math.inf
    pose_noise: float = 0.0
    heading_noise: float = 0.0
    seed: int = 0
    time_limit: float | None = None
    laps: int = 2
    plan_friction_margin: float = 1.0
    plan_path: str = "driven"
    plan_servo_ripple: bool = True
    plan_epsilon: float | None = None
    curvature_lateral_accel: float | None = None
    curvature_accel: float | None = None
    curvature_decel: float | None = None
    friction_scale: float = 1.0


@dataclass(frozen=True)
class Problem:
    """A complete planning problem.

    Parameters
    ----------
    course : Course
        The path, parametrised by arc length.
    robot : Robot
    objects : tuple of CarriedObject
        At least one.
    g : float
        Gravity, m/s^2.
    name, description : str
    plan : PlanSettings
    tracking : TrackingSettings
    tray : Tray or None
    source : str or None
        The file the problem was read from.
    """

    course: Course
    robot: Robot
    objects: tuple[CarriedObject, ...]
    g: float = DEFAULT_G
    name: str = ""
    description: str = ""
    plan: PlanSettings = field(default_factory=PlanSettings)
    tracking: TrackingSettings = field(default_factory=TrackingSettings)
    tray: Tray | None = None
    source: str | None = None

    def __post_init__(self) -> None:
        if not self.objects:
            raise ProblemError("at least one object is needed", self.source, "objects")
        names = [o.name for o in self.objects]
        for i, n in enumerate(names):
            if names.index(n) != i:
                raise ProblemError(
                    f"duplicate object name {n!r}", self.source, f"objects[{i}].name"
                )
        if self.tray is not None:
            for i, obj in enumerate(self.objects):
                try:
                    self.tray.check_object(obj)
                except ProblemError as err:
                    raise _in_context(err, self.source, f"objects[{i}]") from None

    def replace(self, **changes: Any) -> Problem:
        """A copy with some fields changed (``dataclasses.replace``), revalidated."""
        return replace(self, **changes)

    def summary(self) -> str:
        """One line describing the problem."""
        names = ", ".join(o.name for o in self.objects)
        label = self.name or (Path(self.source).stem if self.source else "problem")
        return (
            f"{label}: {self.course.describe()}; tread {self.robot.tread:g} m, "
            f"max wheel speed {self.robot.max_wheel_speed:g} m/s; "
            f"{len(self.objects)} object(s): {names}"
        )


# ---------------------------------------------------------------------------
# Schema
# ---------------------------------------------------------------------------
def _in_context(err: ProblemError, source: str | None, prefix: str | None) -> ProblemError:
    """Re-issue ``err`` with the file name and a key prefix added."""
    key = err.key
    if prefix:
        key = f"{prefix}.{key}" if key else prefix
    return type(err)(err.detail, source or err.source, key)


@dataclass(frozen=True)
class _Key:
    kind: str  # float | int | str | bool | point | points | table | tables
    required: bool = False
    check: Callable[[Any], str | None] | None = None
    choices: tuple[str, ...] = ()


def _gt0(v):
    return None if v > 0 else "must be > 0"


def _ge0(v):
    return None if v >= 0 else "must be >= 0"


def _ge1(v):
    return None if v >= 1 else "must be >= 1"


def _ne0(v):
    return None if v != 0 else "must not be 0"


def _ge2(v):
    return None if v >= 2 else "must be >= 2"


def _ge8(v):
    return None if v >= 8 else "must be >= 8"


class _Reader:
    """Reads and validates one TOML table against a schema, tracking key paths."""

    def __init__(self, source: str | None):
        self.source = source

    def error(self, key: str, message: str) -> ProblemError:
        return ProblemError(message, self.source, key)

    def value(self, key: str, raw: Any, spec: _Key) -> Any:
        kind = spec.kind
        if kind in ("float", "int"):
            if isinstance(raw, bool) or not isinstance(raw, (int, float)):
                raise self.error(key, f"expected a number, got {raw!r}")
            if kind == "int":
                if isinstance(raw, float):
                    raise self.error(key, f"expected an integer, got {raw!r}")
                val: Any = int(raw)
            else:
                val = float(raw)
                if not math.isfinite(val):
                    raise self.error(key, f"must be a finite number, got {raw!r}")
        elif kind == "str":
            if not isinstance(raw, str):
                raise self.error(key, f"expected a string, got {raw!r}")
            val = raw
            if spec.choices and val not in spec.choices:
                raise self.error(
                    key, f"must be one of {', '.join(map(repr, spec.choices))}, got {raw!r}"
                )
        elif kind == "bool":
            if not isinstance(raw, bool):
                raise self.error(key, f"expected true or false, got {raw!r}")
            val = raw
        elif kind in ("point", "points"):
            val = self.points(key, raw, single=kind == "point")
        elif kind == "table":
            if not isinstance(raw, dict):
                raise self.error(key, f"expected a table, got {raw!r}")
            val = raw
        elif kind == "tables":
            if not isinstance(raw, list) or not all(isinstance(t, dict) for t in raw):
                raise self.error(key, f"expected an array of tables, got {raw!r}")
            val = raw
        else:  # pragma: no cover - schema programming error
            raise AssertionError(kind)
        if spec.check is not None:
            problem = spec.check(val)
            if problem:
                raise self.error(key, f"{problem}, got {raw!r}")
        return val

    def points(self, key: str, raw: Any, single: bool) -> Any:
        if single:
            return self.pair(key, raw)
        if not isinstance(raw, list):
            raise self.error(key, f"expected a list of [x, y] pairs, got {raw!r}")
        return [self.pair(f"{key}[{i}]", p) for i, p in enumerate(raw)]

    def pair(self, key: str, raw: Any) -> tuple[float, float]:
        if not isinstance(raw, list) or len(raw) != 2:
            raise self.error(key, f"expected an [x, y] pair, got {raw!r}")
        for c in raw:
            if isinstance(c, bool) or not isinstance(c, (int, float)):
                raise self.error(key, f"expected numbers, got {raw!r}")
            if not math.isfinite(float(c)):
                raise self.error(key, f"must be finite numbers, got {raw!r}")
        return (float(raw[0]), float(raw[1]))

    def table(self, data: Mapping[str, Any], schema: Mapping[str, _Key], path: str) -> dict:
        """Validate ``data`` against ``schema``; return the values present."""
        prefix = f"{path}." if path else ""
        for k in data:
            if k not in schema:
                known = ", ".join(sorted(schema))
                raise self.error(f"{prefix}{k}", f"unknown key (known keys: {known})")
        out = {}
        for k, spec in schema.items():
            if k not in data:
                if spec.required:
                    raise self.error(f"{prefix}{k}", "required key is missing")
                continue
            out[k] = self.value(f"{prefix}{k}", data[k], spec)
        return out


_ROOT = {
    "name": _Key("str"),
    "description": _Key("str"),
    "g": _Key("float", check=_gt0),
    "course": _Key("table", required=True),
    "robot": _Key("table", required=True),
    "objects": _Key("tables", required=True),
    "plan": _Key("table"),
    "tray": _Key("table"),
    "tracking": _Key("table"),
}

_COURSES: dict[str, dict[str, _Key]] = {
    "line": {"length": _Key("float", True, _gt0)},
    "arc": {"radius": _Key("float", True, _ne0), "angle": _Key("float", True, _gt0)},
    "sine": {
        "amplitude": _Key("float", True),
        "wavenumber": _Key("float", True, _gt0),
        "x_end": _Key("float", True, _gt0),
    },
    "waypoints": {"points": _Key("points", True), "closed": _Key("bool")},
    "segments": {"segments": _Key("tables", True), "closed": _Key("bool")},
}

_SEGMENTS: dict[str, tuple[dict[str, _Key], type]] = {
    "line": ({"length": _Key("float", True, _gt0)}, LineSegment),
    "arc": (
        {"radius": _Key("float", True, _ne0), "angle": _Key("float", True, _gt0)},
        ArcSegment,
    ),
    "clothoid": (
        {
            "length": _Key("float", True, _gt0),
            "curvature_end": _Key("float", True),
            "curvature_start": _Key("float"),
        },
        ClothoidSegment,
    ),
}

_ROBOT = {
    "tread": _Key("float", True, _gt0),
    "max_wheel_speed": _Key("float", True, _gt0),
    "max_wheel_accel": _Key("float", check=_gt0),
    "max_speed": _Key("float", check=_gt0),
}

_OBJECT = {
    "name": _Key("str"),
    "position": _Key("point"),
    "region": _Key("points"),
    "mu_static": _Key("float", True, _gt0),
    "mu_kinetic": _Key("float", check=_gt0),
    "mass": _Key("float", check=_gt0),
    "footprint_radius": _Key("float", check=_gt0),
    "footprint": _Key("point"),
    "height": _Key("float", check=_gt0),
}

_PLAN = {
    "v_start": _Key("float", check=_ge0),
    "v_end": _Key("float", check=_ge0),
    "friction_margin": _Key("float", check=_ge1),
    "grid_step": _Key("float", check=_gt0),
    "grid_points": _Key("int", check=_ge2),
    "grid_tolerance": _Key(
        "float", check=lambda v: None if 1e-6 <= v <= 0.1 else "must be between 1e-6 and 0.1"
    ),
    "curvature_jump": _Key("str", choices=("stop", "error")),
    "polygon_sides": _Key("int", check=_ge8),
}

_TRAY = {"outline": _Key("points", True)}

_TRACKING = {
    "lookahead": _Key("float", check=_gt0),
    "lookahead_gain": _Key("float", check=_ge0),
    "guidance": _Key("str", choices=("general", "paper", "course")),
    "control_period": _Key("float", check=_gt0),
    "sim_step": _Key("float", check=_gt0),
    "epsilon": _Key("float", check=_ge0),
    "limiter": _Key("bool"),
    "d_negative": _Key("str", choices=("paper", "least_slip")),
    "greedy_accel": _Key("float", check=_gt0),
    "greedy_ramp": _Key("str", choices=("time", "speed")),
    "greedy_decel": _Key("float", check=_gt0),
    "stop_time": _Key("float", check=_gt0),
    "stop_distance": _Key("float", check=_gt0),
    "servo_time_constant": _Key("float", check=_gt0),
    "servo_max_accel": _Key("float", check=_gt0),
    "pose_noise": _Key("float", check=_ge0),
    "heading_noise": _Key("float", check=_ge0),
    "seed": _Key("int", check=_ge0),
    "time_limit": _Key("float", check=_gt0),
    "laps": _Key("int", check=lambda v: None if v >= 1 else "must be >= 1"),
    "plan_friction_margin": _Key("float", check=_ge1),
    "plan_path": _Key("str", choices=("driven", "course")),
    "plan_servo_ripple": _Key("bool"),
    "plan_epsilon": _Key("float", check=_ge0),
    "curvature_lateral_accel": _Key("float", check=_gt0),
    "curvature_accel": _Key("float", check=_gt0),
    "curvature_decel": _Key("float", check=_gt0),
    "friction_scale": _Key("float", check=_gt0),
}


# ---------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------
def load_problem(path: str | Path) -> Problem:
    """Read and validate a problem file.

    Parameters
    ----------
    path : str or Path
        A TOML file in the format documented in the README.

    Returns
    -------
    Problem

    Raises
    ------
    ProblemError
        If the file cannot be read, is not TOML, or any key is missing, unknown, of the
        wrong type or out of range. The message names the file, the key and the value.
    """
    source = str(path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ProblemError("no such file", source) from None
    except IsADirectoryError:
        raise ProblemError("is a directory, not a problem file", source) from None
    except OSError as err:
        raise ProblemError(f"cannot read file ({err.strerror})", source) from None
    except tomllib.TOMLDecodeError as err:
        raise ProblemError(f"not valid TOML: {err}", source) from None
    except UnicodeDecodeError:
        raise ProblemError("not valid TOML: the file is not UTF-8 text", source) from None
    return parse_problem(data, source)


def parse_problem(data: Mapping[str, Any], source: str | None = None) -> Problem:
    """Build a :class:`Problem` from an already-parsed TOML document.

    Parameters
    ----------
    data : mapping
        The document, as returned by :func:`tomllib.loads`.
    source : str, optional
        Name used in error messages.
    """
    rd = _Reader(source)
    root = rd.table(data, _ROOT, "")
    course = _parse_course(rd, root["course"])

    robot_vals = rd.table(root["robot"], _ROBOT, "robot")
    robot = _construct(Robot, robot_vals, source, "robot")

    if not root["objects"]:
        raise rd.error("objects", "at least one [[objects]] table is needed")
    objects = []
    for i, raw in enumerate(root["objects"]):
        vals = rd.table(raw, _OBJECT, f"objects[{i}]")
        vals.setdefault("name", f"object{i + 1}")
        if "region" in vals:
            vals["region"] = tuple(vals["region"])
        objects.append(_construct(CarriedObject, vals, source, f"objects[{i}]"))

    plan_vals = rd.table(root.get("plan", {}), _PLAN, "plan")
    if "grid_step" in plan_vals and "grid_points" in plan_vals:
        raise rd.error("plan.grid_points", "give at most one of grid_step and grid_points")
    plan = PlanSettings(**plan_vals)

    tracking_vals = rd.table(root.get("tracking", {}), _TRACKING, "tracking")
    if "stop_time" in tracking_vals and "stop_distance" in tracking_vals:
        raise rd.error("tracking.stop_distance", "give at most one of stop_time and stop_distance")
    if tracking_vals.get("guidance") == "paper" and course.graph is None:
        raise rd.error(
            "tracking.guidance",
            f"'paper' guidance needs a course y = f(x) (line or sine), got a {course.kind} course",
        )
    tracking = TrackingSettings(**tracking_vals)

    tray = None
    if "tray" in root:
        tray_vals = rd.table(root["tray"], _TRAY, "tray")
        tray = _construct(Tray, {"outline": tuple(tray_vals["outline"])}, source, "tray")

    return Problem(
        course=course,
        robot=robot,
        objects=tuple(objects),
        g=root.get("g", DEFAULT_G),
        name=root.get("name", ""),
        description=root.get("description", ""),
        plan=plan,
        tracking=tracking,
        tray=tray,
        source=source,
    )


def tracking_with(problem: Problem, **overrides: Any) -> TrackingSettings:
    """``problem.tracking`` with keyword overrides, each validated like the file's keys.

    Parameters
    ----------
    problem : Problem
    **overrides
        Any ``[tracking]`` key; a value ``None`` leaves the key as it is. Setting one of
        ``stop_time`` and ``stop_distance`` clears the other.

    Raises
    ------
    ProblemError
        For an unknown key or a bad value, naming ``tracking.<key>`` and the value.
    """
    given = {k: v for k, v in overrides.items() if v is not None}
    values = _Reader(problem.source).table(given, _TRACKING, "tracking")
    if "stop_time" in values and "stop_distance" in values:
        raise ProblemError(
            "give at most one of stop_time and stop_distance", problem.source,
            "tracking.stop_distance",
        )
    if "stop_time" in values:
        values["stop_distance"] = None
    elif "stop_distance" in values:
        values["stop_time"] = None
    return replace(problem.tracking, **values)


def _construct(cls: type, values: dict, source: str | None, prefix: str):
    """Call a validating constructor, adding file and key prefix to its errors."""
    try:
        return cls(**values)
    except ProblemError as err:
        raise _in_context(err, source, prefix) from None


def _parse_course(rd: _Reader, raw: Mapping[str, Any]) -> Course:
    if "type" not in raw:
        raise rd.error("course.type", "required key is missing")
    kind = rd.value("course.type", raw["type"], _Key("str", choices=tuple(_COURSES)))
    body = {k: v for k, v in raw.items() if k != "type"}
    vals = rd.table(body, _COURSES[kind], "course")
    if kind == "segments":
        segs = []
        for i, seg in enumerate(vals["segments"]):
            key = f"course.segments[{i}]"
            if "type" not in seg:
                raise rd.error(f"{key}.type", "required key is missing")
            seg_kind = rd.value(f"{key}.type", seg["type"], _Key("str", choices=tuple(_SEGMENTS)))
            schema, cls = _SEGMENTS[seg_kind]
            seg_vals = rd.table({k: v for k, v in seg.items() if k != "type"}, schema, key)
            segs.append(cls(**seg_vals))
        if not segs:
            raise rd.error("course.segments", "at least one segment is needed")
        vals["segments"] = segs
    try:
        return make_course(kind, **vals)
    except ProblemError as err:
        raise _in_context(err, rd.source, None) from None
