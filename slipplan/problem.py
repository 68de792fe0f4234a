"""Problem files: a course, a robot, its load and the plan settings, in TOML.

Files are read with the standard library's :mod:`tomllib`; nothing in a file is ever
evaluated as code. Every key is checked against a declared schema: an unknown key, a
wrong type, NaN or infinity, or an impossible value raises :class:`ProblemError` whose
message names the file, the key path (``objects[1].mu_static``, zero-based indices)
and the value.
"""

from __future__ import annotations

import copy
import functools
import math
import numbers
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from slipplan import limits as lim
from slipplan.course import COURSE_TYPES, SEGMENT_TYPES, Course, make_course
from slipplan.errors import ProblemError
from slipplan.provenance import sha256_of
from slipplan.robot import CarriedObject, Robot, Tray
from slipplan.settings import Settings, Spec, read_table, setting, specs, unknown_key_message

__all__ = [
    "Problem",
    "PlanSettings",
    "TrackingSettings",
    "load_problem",
    "problem_from_bytes",
    "parse_problem",
    "DEFAULT_G",
    "DEFAULT_LAPS",
]

#: Standard gravity, m/s^2, used when a problem does not set ``g``.
DEFAULT_G = 9.81


# ---------------------------------------------------------------------------
# Settings value types
# ---------------------------------------------------------------------------
def _backend_names() -> tuple[str, ...]:
    from slipplan.planning.backend import BACKENDS

    return BACKENDS.names()


def _controller_names() -> tuple[str, ...]:
    from slipplan.tracking.controllers import SPEED_COMMANDS

    return SPEED_COMMANDS.names()


@dataclass(frozen=True)
class PlanSettings(Settings):
    """The ``[plan]`` table; every field is checked on construction.

    A backend's own options are in its ``[plan.<backend>]`` table
    (:attr:`Problem.backend_options`), declared by the backend.

    Parameters
    ----------
    backend : str or None
        The planner backend (a name of :data:`slipplan.planning.BACKENDS`); ``None``: the
        first backend of the registry's order (native, toppra, casadi) that imposes
        every constraint of the problem: native (which also imposes jerk limits, the
        constraints between stages).
    v_start, v_end : float or None
        Speed at the start and at the end of the course, m/s. ``None`` means 0 on an
        open course; on a closed course, when both are ``None`` the plan is the
        periodic lap (speed at the end equal to speed at the start).
    periodic : bool or None
        Force (true) or forbid (false) the periodic lap of a closed course; ``None``:
        periodic when neither end speed is given.
    friction_margin : float or "auto"
        Plan with ``mu_static / friction_margin`` for every object (>= 1); ``"auto"``:
        the margin the robot's sensing and the stated friction uncertainty need
        (:func:`slipplan.margins.auto_margins`).
    tipping_margin : float, "auto" or None
        Plan with each tipping limit ``g b / h`` divided by this (>= 1); ``"auto"``: the
        sensing's part of the auto margin; ``None`` (default): 1 when the friction
        margin is a number, the sensing's part when it is ``"auto"``.
    friction_uncertainty : float
        How far (a fraction) the true friction may lie below the file's; ``"auto"``
        margins cover it, ``1 / (1 - friction_uncertainty)``. Dimensionless, default 0.
    grid_step : float or None
        Largest grid spacing, m. ``None``: chosen from the course (see the planner).
    grid_points : int or None
        Number of grid points instead of ``grid_step``.
    grid_tolerance : float
        Wanted relative accuracy of the traversal time, which sets the automatic
        (non-uniform) grid; see :mod:`slipplan.planning.discretisation`.
    curvature_jump : str
        What to do at a curvature jump wherever it makes an infinite yaw acceleration
        matter (objects off the reference point, footprints, wheel-acceleration or
        yaw-acceleration limits): ``"blend"`` (default): plan on the course with each
        jump replaced by a clothoid transition (:mod:`slipplan.planning.blend`; the plan
        reports the largest deviation from the drawn course); ``"stop"``: the plan
        comes to rest at the jump; ``"error"``: refuse such a course and ask for a
        clothoid.
    blend_length : float or None
        Length of each ``"blend"`` transition, m; ``None``: derived from the robot's and
        the load's limits (:func:`slipplan.planning.blend.default_length`).
    """

    TABLE = "plan"
    EXCLUSIVE = (("grid_step", "grid_points"),)

    backend: str | None = setting(
        None, "str", choices=_backend_names, cli=True,
        doc="the planner backend; unset: native, the first one that imposes every "
        "constraint of the problem")
    v_start: float | None = setting(None, "float", unit="m/s", ge=0, le=lim.SPEED_MAX, cli=True,
                                    doc="speed at the start, of the plan and of a run; unset: "
                                    "0, or on a closed course with no end speed the "
                                    "periodic lap (plan.periodic)")
    v_end: float | None = setting(None, "float", unit="m/s", ge=0, le=lim.SPEED_MAX, cli=True,
                                  doc="speed at the end of an open course; unset: 0, or on "
                                  "a closed course with no end speed the periodic lap "
                                  "(plan.periodic)")
    periodic: bool | None = setting(
        None, "bool", doc="closed course: the periodic lap (default: when no end speed is set)")
    friction_margin: float | str = setting(
        1.0, "float", unit="-", ge=1, le=lim.MARGIN_MAX, cli=True, words=("auto",),
        doc="plan with mu_static / friction_margin ('auto': from the sensing and "
        "friction_uncertainty)")
    tipping_margin: float | str | None = setting(
        None, "float", unit="-", ge=1, le=lim.MARGIN_MAX, cli=True, words=("auto",),
        doc="plan with each tipping limit / tipping_margin (unset: 1, or with an auto "
        "friction margin its sensing part)")
    friction_uncertainty: float = setting(
        0.0, unit="-", ge=0, le=0.5, cli=True,
        doc="how far the true friction may lie below the file's (covered by 'auto')")
    grid_step: float | None = setting(None, "float", unit="m", ge=lim.GRID_STEP_MIN,
                                      le=lim.COURSE_LENGTH_MAX, cli=True,
                                      doc="a uniform grid with at most this spacing")
    grid_points: int | None = setting(None, "int", unit="points", ge=2,
                                      le=lim.GRID_POINTS_MAX, cli=True,
                                      doc="a uniform grid of this many points")
    grid_tolerance: float = setting(1e-3, unit="-", ge=1e-6, le=0.1, cli=True,
                                    doc="relative accuracy of the traversal time (auto grid)")
    curvature_jump: str = setting("blend", choices=("blend", "stop", "error"),
                                  doc="where the curvature jumps: a clothoid transition "
                                  "(blend), stop there, or refuse")
    blend_length: float | None = setting(None, "float", unit="m", ge=lim.LENGTH_MIN,
                                         le=lim.COURSE_LENGTH_MAX,
                                         doc="length of each blend transition (default: "
                                         "from the robot's and the load's limits)")


@dataclass(frozen=True)
class TrackingSettings(Settings):
    """The ``[tracking]`` table: the online controller and the simulator.

    Every field is checked on construction; ``doc`` in each declaration says what it
    does, with its unit. The fields of one speed command only (``applies_to``) are
    ignored by the others.

    Parameters
    ----------
    controller : str
        The speed command a run uses (a name of
        :data:`slipplan.tracking.controllers.SPEED_COMMANDS`).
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
        Integration step of robot and objects, s; divides ``control_period``.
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
        Seed of the noise generator (and of the sensors' noise and per-run errors).
    sensing : str
        The robot's sensors: ``"ideal"`` (default, the exact pose and wheel speeds),
        ``"amr"`` or ``"amr-jumps"``, presets of encoders, gyro and localisation fixes
        fused by the state estimator, whose figures a ``[tracking.sensing]`` table
        changes (:mod:`slipplan.tracking.sensing`). ``pose_noise`` and
        ``heading_noise`` apply to ``"ideal"`` only.
    time_limit : float or None
        Simulated time after which a run that has not reached the end is reported as
        incomplete, s. ``None``: chosen from the plan.
    laps : int or None
        Laps driven on a closed course (``None``: 2); an error on an open course.
    plan_friction_margin : float
        Tracking margin (>= 1) on mu of the plan the ``plan`` controller tracks, on top
        of ``[plan].friction_margin``; reported as the run's ``tracking_margin``.
        Dimensionless, default 1.0: what the actuators and the guidance do to the
        objects is budgeted exactly where it acts (``plan_servo_ripple``,
        ``plan_path``), so a margin is only for what no model of the robot predicts
        (friction that varies along the route).
    plan_path : str
        What the tracked plan is planned on: ``"driven"`` (default), the path the
        guidance drives, predicted by driving the loop without the load at the plan's
        speed (:mod:`slipplan.tracking.tracked_plan`); ``"course"``, the course itself.
    plan_servo_ripple : bool
        Whether the tracked plan budgets the servo's acceleration ripple within a control
        period (:func:`slipplan.slipmodel.servo_ripple`, from ``control_period`` and
        ``servo_time_constant``) on the rate terms of the objects' accelerations.
        Default true.
    plan_epsilon : float
        The limiter's epsilon (Eq. 27) for the ``plan`` controller, m/s^2, kept from the
        upper bound only; there the limiter is a safety net, bounding the acceleration
        at the start of each control period. Default 0: the tracked plan already
        budgets the servo's ripple and the guidance's path, so the net acts only where
        a run leaves its plan.
    curvature_lateral_accel : float or None
        a_lat_max of the ``curvature`` baseline ``v <= sqrt(a_lat_max / |kappa_c|)``,
        m/s^2. ``None``: the lowest ``mu_static * g`` of the load.
    curvature_accel, curvature_decel : float or None
        The baseline's fixed acceleration and deceleration limits (positive numbers),
        m/s^2. ``None``: the lowest ``mu_static g`` of the load, capped at the robot's
        ``max_wheel_accel``: the friction budget a user of a navigation stack who knows
        the load would enter for each axis.
    friction_scale : float or dict of str to float
        The true friction of the simulated contacts as a fraction of the file's
        ``mu_static`` and ``mu_kinetic`` (> 0): one number for every object, or a table
        by object name (``{cup1 = 0.8}``: a wet glass; the objects it does not name keep
        1; a name that is not an object's is refused). Only the objects' physics in the
        simulator uses it; the plans, the limiter and the baseline still believe the
        file's values, as a robot would that does not know today's tray. Dimensionless.
    replan_period : float
        How often the ``replan`` controller plans the rest of the course (or its
        window) again from the measured place and speed, s; at least
        ``control_period``. Default 0.1 (:mod:`slipplan.tracking.replan`).
    replan_window : float or None
        ``replan``: how far ahead each replanning plans, m, to rest at the window's end
        (a receding horizon); ``None`` (default): to the end of the course.
    replan_friction_scale : float or dict of str to float
        ``replan``: the friction the controller believes at the start of the leg, as a
        fraction of the file's (the user's estimate of today's tray), dimensionless; or a
        table by object name, as ``friction_scale`` (``{cup1 = 0.8}``: the user knows
        that glass is wet), which plans each object at its own value and, when they
        differ and ``replan_learn`` is on, needs ``replan_learn_scope = "object"``.
    replan_learn : bool
        ``replan``: lower the friction estimate when an object is seen to creep
        (:mod:`slipplan.tracking.replan`). Default true.
    replan_servo_learn : bool
        ``replan``: estimate the wheel servos' saturation from the wheels' measured
        response to their commands, and brake as a servo saturated there can
        (:mod:`slipplan.tracking.replan`). Default true (a servo that behaves as its
        model leaves the runs as they were).
    replan_learn_scope : str
        ``replan``: what a creep says. ``"load"`` (default): the tray is more slippery
        than the file says, and one estimate for the whole load falls (the others are
        planned at it too, before they creep); ``"object"``: that object is (a wet
        glass), and only its own estimate falls (the others keep their friction, and a
        tray that is slippery for all shows at each object's first creep).
    disturbance_time : float or None
        A disturbance for every controller: from this time (s) for
        ``disturbance_duration`` the speed command sent to the wheels may not rise above
        the speed the robot had then (a slow vehicle ahead, a person crossing): the robot
        falls behind its plan. ``None`` (default): none.
    disturbance_duration : float
        How long the disturbance lasts, s (default 1).
    disturbance_kind : str
        ``"hold"`` (default): the speed held, as above. ``"servo"``: instead, both wheel
        servos saturate at ``disturbance_servo_accel`` over that time (a motor
        overheating, a battery sagging, a wheel on a slope) while the controllers still
        invert the servo they were given (they are not told; ``replan`` measures it from
        the wheel odometry, ``replan_servo_learn``).
    disturbance_servo_accel : float
        The servo disturbance's saturation, m/s^2 (default 0.2; no effect above the
        servos' own, ``servo_max_accel`` or the robot's ``max_wheel_accel``).
    max_slip_distance : float
        On a problem without a ``[tray]`` outline, an object whose centre of mass moves
        further than this from where it stood counts as lost (``objects_lost``,
        ``load_intact`` of the run's metrics), as one that slides over the outline's
        edge does; with an outline the edge decides and this is not used. m; default
        0.03 (a glass on a tray has about that much room before it meets a rim, a
        neighbour or the tray's edge; a larger slide is a failed delivery even where
        nothing falls). ``inf`` (API only): never lost.
    """

    TABLE = "tracking"
    EXCLUSIVE = (("stop_time", "stop_distance"),)

    controller: str = setting("plan", choices=_controller_names, cli=True,
                              doc="the speed command")
    lookahead: float = setting(0.1, unit="m", ge=1e-4, le=100.0, cli=True,
                               doc="look-ahead L0 to the guidance target (Sec. 4)")
    lookahead_gain: float = setting(0.0, unit="s^2/m", ge=0, le=100.0, cli=True,
                                    doc="c of the look-ahead L = L0 + c V^2 (Sec. 6.3)")
    guidance: str = setting("general", choices=("general", "paper", "course"),
                            doc="target at s + L on the course, or at x0 + L on y = f(x); "
                            "course: a diagnostic that drives the course's curvature")
    control_period: float = setting(0.01, unit="s", ge=1e-4, le=1.0, doc="controller period")
    sim_step: float = setting(0.001, unit="s", ge=1e-5, le=1.0,
                              doc="integration step (divides control_period)")
    epsilon: float = setting(0.1, unit="m/s^2", ge=0, le=lim.ACCEL_MAX,
                             doc="the limiter's epsilon (Eq. 27)")
    limiter: bool = setting(True, cli=True, doc="the acceleration limiter of Sec. 5")
    d_negative: str = setting("paper", choices=("paper", "least_slip"),
                              doc="the limiter when D < 0 (Eq. 25): the paper's 1.0, or -B/A")
    greedy_accel: float = setting(0.03, unit="m/s^2", ge=1e-4, le=lim.ACCEL_MAX,
                                  applies_to="greedy",
                                  doc="dV_0d/dt of the greedy ramp (Sec. 6.1)")
    greedy_ramp: str = setting("time", choices=("time", "speed"), applies_to="greedy",
                               doc="the ramp in time (Sec. 6.1) or as a desired acceleration")
    greedy_decel: float = setting(0.04, unit="m/s^2", ge=1e-4, le=lim.ACCEL_MAX,
                                  applies_to="greedy",
                                  doc="deceleration of the greedy stop command")
    stop_time: float | None = setting(None, "float", unit="s", gt=0, le=lim.TIME_MAX,
                                      applies_to="greedy",
                                      cli=True, doc="greedy: give the stop command at this time")
    stop_distance: float | None = setting(None, "float", unit="m", gt=0,
                                          le=lim.COURSE_LENGTH_MAX, applies_to="greedy",
                                          doc="greedy: give the stop command at this arc length")
    servo_time_constant: float = setting(0.05, unit="s", ge=1e-4, le=10.0,
                                         doc="time constant of each wheel's first-order servo")
    servo_max_accel: float = setting(math.inf, unit="m/s^2", ge=lim.ACCEL_MIN,
                                     le=lim.ACCEL_MAX, allow_inf=True,
                                     doc="servo saturation (unset: the robot's max_wheel_accel)")
    pose_noise: float = setting(0.0, unit="m", ge=0, le=1.0, doc="std. dev. of measured x and y")
    heading_noise: float = setting(0.0, unit="rad", ge=0, le=1.0,
                                   doc="std. dev. of measured heading")
    seed: int = setting(0, unit="-", ge=0, le=2**63 - 1, cli=True, doc="seed of the noise")
    sensing: str = setting(
        "ideal", choices=("ideal", "amr", "amr-jumps"), cli=True,
        doc="the robot's sensors: exact, or a preset fused by the state estimator "
        "(figures in [tracking.sensing])")
    time_limit: float | None = setting(None, "float", unit="s", gt=0, le=lim.TIME_MAX,
                                       doc="end an incomplete run here (default from the plan)")
    laps: int | None = setting(None, "int", unit="laps", ge=1, le=1000, cli=True,
                               doc="laps on a closed course; unset: 2")
    plan_friction_margin: float = setting(1.0, unit="-", ge=1, le=lim.MARGIN_MAX,
                                          applies_to="plan",
                                          doc="tracking margin on mu of the tracked plan")
    plan_path: str = setting("driven", choices=("driven", "course"), applies_to="plan",
                             doc="plan on the path the guidance drives, or on the course")
    plan_servo_ripple: bool = setting(True, applies_to="plan",
                                      doc="budget the servo's ripple within a period")
    plan_epsilon: float = setting(0.0, unit="m/s^2", ge=0, le=lim.ACCEL_MAX, applies_to="plan",
                                  doc="plan: the safety-net limiter's epsilon")
    curvature_lateral_accel: float | None = setting(
        None, "float", unit="m/s^2", ge=lim.ACCEL_MIN, le=lim.ACCEL_MAX, applies_to="curvature",
        doc="curvature baseline: lateral acceleration limit (default min mu g)")
    curvature_accel: float | None = setting(
        None, "float", unit="m/s^2", ge=lim.ACCEL_MIN, le=lim.ACCEL_MAX, applies_to="curvature",
        doc="curvature baseline: acceleration limit (default min mu g)")
    curvature_decel: float | None = setting(
        None, "float", unit="m/s^2", ge=lim.ACCEL_MIN, le=lim.ACCEL_MAX, applies_to="curvature",
        doc="curvature baseline: deceleration limit (default min mu g)")
    friction_scale: float | dict[str, float] = setting(
        1.0, "scales", unit="-", ge=1e-3, le=1e6,
        doc="the simulated contacts' true friction / the file's (or a table by object)")
    max_slip_distance: float = setting(
        0.03, unit="m", ge=1e-6, le=100.0, allow_inf=True,
        doc="without a [tray] outline: an object further than this from its place is lost")
    replan_period: float = setting(0.1, unit="s", ge=1e-4, le=lim.TIME_MAX, applies_to="replan",
                                   cli=True,
                                   doc="replan: plan the rest of the course this often "
                                   "(>= control_period)")
    replan_window: float | None = setting(
        None, "float", unit="m", ge=1e-3, le=lim.COURSE_LENGTH_MAX, applies_to="replan",
        doc="replan: plan this far ahead, to rest at its end (default: the rest of the course)")
    replan_friction_scale: float | dict[str, float] = setting(
        1.0, "scales", unit="-", ge=1e-3, le=1e3, applies_to="replan",
        doc="replan: the friction it believes at the start / the file's (or a table by object)")
    replan_learn: bool = setting(True, applies_to="replan",
                                 doc="replan: lower its friction estimate when an object creeps")
    replan_servo_learn: bool = setting(
        True, applies_to="replan",
        doc="replan: estimate the servos' saturation online and brake within it")
    replan_learn_scope: str = setting(
        "load", choices=("load", "object"), applies_to="replan",
        doc="replan: a creep lowers every object's friction estimate, or its own only")
    disturbance_time: float | None = setting(
        None, "float", unit="s", ge=0, le=lim.TIME_MAX, cli=True,
        doc="from this time the speed command may not rise above the speed then")
    disturbance_duration: float = setting(1.0, unit="s", gt=0, le=lim.TIME_MAX, cli=True,
                                          doc="how long the disturbance lasts")
    disturbance_kind: str = setting(
        "hold", choices=("hold", "servo"), cli=True,
        doc="the disturbance: the speed held, or both wheel servos saturated")
    disturbance_servo_accel: float = setting(
        0.2, unit="m/s^2", ge=lim.ACCEL_MIN, le=lim.ACCEL_MAX, cli=True,
        doc="servo disturbance: the acceleration both wheel servos saturate at")

    def check(self) -> None:
        """``sim_step`` divides ``control_period`` into a whole number of steps; the
        ``replan`` controller's ``replan_period`` is at least one control period; the
        raw ``pose_noise`` and ``heading_noise`` go with ``sensing = "ideal"`` only."""
        if self.sensing != "ideal":
            for key in ("pose_noise", "heading_noise"):
                if getattr(self, key) > 0:
                    raise ProblemError(
                        f"is white noise on the exact fix the controllers use directly, "
                        f"for sensing = 'ideal'; with sensing = {self.sensing!r} set the "
                        f"fix's noise in [tracking.sensing] (fix_sigma, fix_heading_sigma), "
                        f"got {getattr(self, key)!r}",
                        key=f"tracking.{key}",
                    )
        if self.controller == "replan" and self.replan_period < self.control_period * (
            1.0 - STEP_RATIO_TOL
        ):
            raise ProblemError(
                f"must be at least control_period ({self.control_period!r} s): a plan "
                f"cannot be made more often than the controller runs, got "
                f"{self.replan_period!r} s",
                key="tracking.replan_period",
            )
        n_sub = round(self.control_period / self.sim_step)
        if n_sub < 1 or abs(n_sub * self.sim_step - self.control_period) > (
            STEP_RATIO_TOL * self.control_period
        ):
            raise ProblemError(
                f"must divide control_period ({self.control_period!r} s) into a whole "
                f"number of steps, got {self.sim_step!r} s",
                key="tracking.sim_step",
            )

    @property
    def substeps(self) -> int:
        """Simulation steps per control period."""
        return round(self.control_period / self.sim_step)

    @property
    def n_laps(self) -> int:
        """Laps driven on a closed course (``laps``, default :data:`DEFAULT_LAPS`)."""
        return DEFAULT_LAPS if self.laps is None else self.laps


#: Laps driven on a closed course unless ``[tracking] laps`` says otherwise.
DEFAULT_LAPS = 2
#: Relative tolerance with which control_period must be a multiple of sim_step.
STEP_RATIO_TOL = 1e-9


@functools.cache
def _default_options(options: type[Settings]) -> Settings:
    """A backend's default options, made once (settings are immutable)."""
    return options()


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
    backend_options : mapping of str to Settings
        Options of the backends that the file sets (``[plan.<backend>]`` tables); a
        backend not listed uses its defaults (:meth:`options_for`).
    source_sha256 : str or None
        SHA-256 (hex) of the file's bytes as read, for the provenance of outputs
        (:mod:`slipplan.provenance`); None for a problem built in Python.
    file_keys : frozenset of str
        The dotted keys of the ``[plan]``, ``[tracking]`` and ``[robot]`` tables the file
        set (``"plan.friction_margin"``): where an effective setting came from
        (:mod:`slipplan.overrides`).
    sensing : SensingSettings or None
        The ``[tracking.sensing]`` table (:mod:`slipplan.tracking.sensing`): the figures
        that change the preset's; None: the preset's figures.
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
    backend_options: Mapping[str, Settings] = field(default_factory=dict)
    source_sha256: str | None = None
    file_keys: frozenset[str] = frozenset()
    sensing: Settings | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "objects", tuple(self.objects))
        object.__setattr__(
            self, "g", _in_file(self.source, lambda: _ROOT_SPECS["g"].check(self.g, "g"))
        )
        if not self.objects:
            raise ProblemError("at least one object is needed", self.source, "objects")
        placements = sum(len(o.points) for o in self.objects)
        if placements > lim.MAX_PLACEMENTS:
            raise ProblemError(
                f"{len(self.objects)} objects stand at {placements} placements (positions "
                f"and region hull vertices), more than {lim.MAX_PLACEMENTS}: give fewer "
                "objects or simpler regions",
                self.source, "objects",
            )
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
        tracking = self.tracking
        closed = self.course.closed
        if tracking.guidance == "paper" and (self.course.graph is None or closed):
            raise ProblemError(
                f"'paper' guidance needs an open course y = f(x) (line or sine), got a "
                f"{self.course.kind} course",
                self.source,
                "tracking.guidance",
            )
        if tracking.laps is not None and not closed:
            raise ProblemError(
                f"laps only apply to a closed course, this one is open (got {tracking.laps})",
                self.source,
                "tracking.laps",
            )
        if self.plan.periodic and not closed:
            raise ProblemError("a periodic plan needs a closed course", self.source,
                               "plan.periodic")
        for key in ("friction_scale", "replan_friction_scale"):
            if isinstance(getattr(tracking, key), Mapping):
                self.friction_scales(getattr(tracking, key), f"tracking.{key}")
        self._check_grid(self.plan)
        from slipplan.tracking.sensing import sensor_figures

        sensor_figures(tracking.sensing, self.sensing, tracking.control_period, self.source)

    def check_plan_settings(self, settings: PlanSettings) -> None:
        """Refuse plan settings that make this problem too large or too slight to plan.

        The loader calls it with the file's settings and the planner with those a plan
        is made with (the file's and the overrides of :func:`slipplan.plan` or the
        command line): a uniform grid of more than
        :data:`~slipplan.limits.GRID_POINTS_MAX` points (checked before it is built, and
        on construction too), or an object whose friction budget ``mu_static g /
        friction_margin`` (m/s^2) is under :data:`~slipplan.limits.BUDGET_MIN`. (The
        budget is not checked on construction: the simulator's contacts of a low
        ``[tracking] friction_scale`` are a problem that is never planned.)

        Raises
        ------
        ProblemError
            Naming ``plan.grid_step``, ``plan.friction_margin`` or the object's
            ``mu_static``.
        """
        from slipplan.margins import plan_margins

        self._check_grid(settings)
        self._check_budget(plan_margins(self, settings)[0])

    def _check_grid(self, settings: PlanSettings) -> None:
        step = settings.grid_step
        if step is not None and self.course.length / step + 1 > lim.GRID_POINTS_MAX:
            raise ProblemError(
                f"makes a grid of {self.course.length / step + 1:.3g} points on this "
                f"{self.course.length:.6g} m course, more than {lim.GRID_POINTS_MAX}: give a "
                f"larger grid_step (m), got {step!r}",
                self.source, "plan.grid_step",
            )

    def _check_budget(self, margin: float) -> None:
        for i, obj in enumerate(self.objects):
            budget = obj.mu_static * self.g / margin
            if budget < lim.BUDGET_MIN:
                key = "plan.friction_margin" if margin > 1 else f"objects[{i}].mu_static"
                raise ProblemError(
                    f"leaves {obj.name!r} a friction budget mu_static g / friction_margin = "
                    f"{obj.mu_static:g} x {self.g:g} m/s^2 / {margin:g} = {budget:.3g} m/s^2, "
                    f"less than {lim.BUDGET_MIN:g} m/s^2",
                    self.source, key,
                )

    def replace(self, **changes: Any) -> Problem:
        """A copy with some fields changed (``dataclasses.replace``), revalidated."""
        return replace(self, **changes)

    def with_plan(self, **overrides: Any) -> Problem:
        """A copy with ``[plan]`` keys overridden (checked; ``None`` restores a default)."""
        try:
            return self.replace(plan=self.plan.replace(**overrides))
        except ProblemError as err:
            raise _in_context(err, self.source, None) from None

    def with_tracking(self, **overrides: Any) -> Problem:
        """A copy with ``[tracking]`` keys overridden (checked; ``None`` restores a default,
        so ``stop_time=None`` clears the file's value)."""
        try:
            return self.replace(tracking=self.tracking.replace(**overrides))
        except ProblemError as err:
            raise _in_context(err, self.source, None) from None

    def with_sensing(self, **overrides: Any) -> Problem:
        """A copy with ``[tracking.sensing]`` figures overridden (checked; ``None``
        restores the preset's); ``preset=`` also sets ``[tracking] sensing``."""
        from slipplan.tracking.sensing import SensingSettings

        table = self.sensing if self.sensing is not None else SensingSettings(
            preset=self.tracking.sensing if self.tracking.sensing != "ideal" else "amr")
        try:
            table = table.replace(**overrides)
            tracking = self.tracking.replace(sensing=table.preset)
            return self.replace(sensing=table, tracking=tracking)
        except ProblemError as err:
            raise _in_context(err, self.source, None) from None

    def with_robot(self, **overrides: Any) -> Problem:
        """A copy with ``[robot]`` keys overridden (checked)."""
        try:
            return self.replace(robot=self.robot.replace(**overrides))
        except ProblemError as err:
            raise _in_context(err, self.source, None) from None

    def with_object(self, which: int | str, **overrides: Any) -> Problem:
        """A copy with one object's keys overridden (checked; ``None`` restores a default).

        Parameters
        ----------
        which : int or str
            The object's index in :attr:`objects` (zero-based) or its name.
        **overrides
            ``[[objects]]`` keys, for example ``position=(0.1, 0.0)`` (m, robot frame)
            with ``region=None`` to stand a region object at one point.
        """
        names = [o.name for o in self.objects]
        if isinstance(which, str):
            if which not in names:
                raise ProblemError(f"no object named {which!r}; the objects are "
                                   f"{', '.join(names)}", self.source, "objects")
            index = names.index(which)
        elif -len(names) <= which < len(names):
            index = which % len(names)
        else:
            raise ProblemError(f"no object {which}: there are {len(names)}", self.source,
                               "objects")
        try:
            changed = self.objects[index].replace(**overrides)
        except ProblemError as err:
            raise _in_context(err, self.source, f"objects[{index}]") from None
        objects = self.objects[:index] + (changed,) + self.objects[index + 1:]
        return self.replace(objects=objects)

    def friction_scales(
        self, scale: float | Mapping[str, float], key: str = "friction_scale"
    ) -> tuple[float, ...]:
        """Each object's friction scale (in the order of :attr:`objects`), dimensionless.

        ``scale`` is one number for every object or a mapping from object names to
        numbers (the objects it does not name: 1). Each must be finite and > 0.

        Raises
        ------
        ProblemError
            Naming ``key`` (and the object) for a name that is not an object's or a
            value that is not a finite number > 0.
        """
        names = [o.name for o in self.objects]
        if isinstance(scale, Mapping):
            for name, value in scale.items():
                if name not in names:
                    raise ProblemError(
                        f"no object named {name!r} (the objects are {', '.join(names)}), "
                        f"got {name} = {value!r}",
                        self.source,
                        f"{key}.{name}",
                    )
            items = [(f"{key}.{n}", scale.get(n, 1.0)) for n in names]
        else:
            items = [(key, scale)] * len(names)
        out = []
        for where, value in items:
            if (
                isinstance(value, bool)
                or not isinstance(value, numbers.Real)
                or not (math.isfinite(value) and value > 0)
            ):
                raise ProblemError(
                    f"must be a finite number > 0, got {value!r}", self.source, where
                )
            out.append(float(value))
        return tuple(out)

    def with_friction_scale(self, scale: float | Mapping[str, float]) -> Problem:
        """A copy with each object's ``mu_static`` and ``mu_kinetic`` multiplied by its scale.

        ``scale`` is one number for every object, or a mapping from object names to
        numbers (the objects it does not name keep their friction; see
        :meth:`friction_scales`). The simulator uses it for ``[tracking]
        friction_scale`` (the contacts it simulates, up to 1e6 for a dry run in which
        nothing slips); studies use it for a load more or less slippery than the file
        says. The scaled coefficients are not a file's values: the range of
        ``mu_static`` (:mod:`slipplan.limits`) does not apply to them, only that they
        are finite and > 0.
        """
        scales = self.friction_scales(scale)
        if all(k == 1.0 for k in scales):
            return self
        objects = []
        for o, k in zip(self.objects, scales, strict=True):
            if k == 1.0:
                objects.append(o)
                continue
            scaled = copy.copy(o)  # a frozen dataclass: set its two fields on the copy
            object.__setattr__(scaled, "mu_static", o.mu_static * k)
            object.__setattr__(scaled, "mu_kinetic", o.mu_kinetic * k)
            objects.append(scaled)
        return self.replace(objects=tuple(objects))

    def options_for(self, backend: str) -> Settings:
        """The options of a backend: the file's ``[plan.<backend>]`` or the defaults."""
        from slipplan.planning.backend import BACKENDS

        cls = BACKENDS.get_checked(backend, "plan.backend")
        return self.backend_options.get(backend) or _default_options(cls.Options)

    @property
    def label(self) -> str:
        """The problem's name, else its file's stem, else ``"problem"``."""
        if self.name:
            return self.name
        return Path(self.source).stem if self.source else "problem"

    @property
    def friction_budget(self) -> float:
        """The smallest friction budget of the load, ``min mu_static g``, m/s^2."""
        return min(o.mu_static for o in self.objects) * self.g

    def summary(self) -> str:
        """One line describing the problem."""
        names = ", ".join(o.name for o in self.objects)
        return (
            f"{self.label}: {self.course.describe()}; tread {self.robot.tread:g} m, "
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


def _in_file(source: str | None, check: Callable[[], Any]) -> Any:
    try:
        return check()
    except ProblemError as err:
        raise _in_context(err, source, None) from None


#: The top level of a problem file.
_ROOT_SPECS = {
    "name": Spec("str", doc="a name for reports"),
    "description": Spec("str", doc="a sentence for reports"),
    "g": Spec("float", unit="m/s^2", ge=lim.G_MIN, le=lim.G_MAX, doc="gravity (default 9.81)"),
    "course": Spec("tables", required=True),
    "robot": Spec("tables", required=True),
    "objects": Spec("tables", required=True, max_items=lim.MAX_OBJECTS),
    "plan": Spec("tables"),
    "tray": Spec("tables"),
    "tracking": Spec("tables"),
}
#: The declarations of the top level (public, for the README's table of ranges).
ROOT_SPECS = _ROOT_SPECS
_TABLES = ("course", "robot", "plan", "tray", "tracking")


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
            raw = fh.read(lim.MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise ProblemError("no such file", source) from None
    except IsADirectoryError:
        raise ProblemError("is a directory, not a problem file", source) from None
    except OSError as err:
        raise ProblemError(f"cannot read file ({err.strerror})", source) from None
    return problem_from_bytes(raw, source)


def problem_from_bytes(raw: bytes, source: str | None = None) -> Problem:
    """Validate a problem file's bytes (what :func:`load_problem` reads).

    For problems whose file was read elsewhere (the batch planner reads each file once
    and sends its bytes to the workers, which need no shared file system).

    Parameters
    ----------
    raw : bytes
        The file's content, UTF-8 TOML.
    source : str, optional
        The file's path, for messages and the provenance of outputs.

    Returns
    -------
    Problem
        With ``source_sha256`` the SHA-256 of ``raw``.
    """
    if len(raw) > lim.MAX_FILE_BYTES:
        raise ProblemError(
            f"is larger than {lim.MAX_FILE_BYTES // 2**20} MiB, too large for a problem file "
            f"(at most {lim.MAX_ITEMS} segments or waypoints)", source)
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise ProblemError(f"not valid TOML: {err}", source) from None
    except UnicodeDecodeError:
        raise ProblemError("not valid TOML: the file is not UTF-8 text", source) from None
    except RecursionError:
        raise ProblemError("not a problem file: arrays or tables nested too deeply",
                           source) from None
    except MemoryError:  # pragma: no cover - the size limit comes first
        raise ProblemError("not a problem file: too large to read", source) from None
    return replace(parse_problem(data, source), source_sha256=sha256_of(raw))


def parse_problem(data: Mapping[str, Any], source: str | None = None) -> Problem:
    """Build a :class:`Problem` from an already-parsed TOML document.

    The schema is the declarations of the value types themselves (courses'
    ``PARAMS``, :class:`~slipplan.robot.Robot`, :class:`~slipplan.robot.CarriedObject`,
    :class:`PlanSettings`, the backends' options, :class:`TrackingSettings`).

    Parameters
    ----------
    data : mapping
        The document, as returned by :func:`tomllib.loads`.
    source : str, optional
        Name used in error messages.
    """
    root = dict(data)
    for k in root:
        if k not in _ROOT_SPECS:
            raise ProblemError(unknown_key_message(k, _ROOT_SPECS), source, k)
    for k, spec in _ROOT_SPECS.items():
        if spec.required and k not in root:
            raise ProblemError("required key is missing", source, k)
    for k in _TABLES:
        if k in root and not isinstance(root[k], Mapping):
            raise ProblemError(f"expected a table, got {root[k]!r}", source, k)
    if not isinstance(root["objects"], list) or not all(
        isinstance(o, Mapping) for o in root["objects"]
    ):
        raise ProblemError(f"expected an array of tables, got {root['objects']!r}", source,
                           "objects")
    scalar_specs = {k: _ROOT_SPECS[k] for k in ("name", "description", "g")}
    scalars = read_table({k: root[k] for k in scalar_specs if k in root}, scalar_specs,
                         source, "")
    course = _parse_course(root["course"], source)
    robot = Robot.from_table(root["robot"], source)
    if not root["objects"]:
        raise ProblemError("at least one [[objects]] table is needed", source, "objects")
    _in_file(source, lambda: ROOT_SPECS["objects"].check(root["objects"], "objects"))
    objects = []
    for i, raw in enumerate(root["objects"]):
        raw = dict(raw)
        raw.setdefault("name", f"object{i + 1}")
        objects.append(CarriedObject.from_table(raw, source, f"objects[{i}]"))
    plan, options = _parse_plan(root.get("plan"), source)
    tracking_table = root.get("tracking")
    sensing = None
    if isinstance(tracking_table, Mapping) and isinstance(tracking_table.get("sensing"), Mapping):
        from slipplan.tracking.sensing import SensingSettings

        sensing = SensingSettings.from_table(tracking_table["sensing"], source)
        tracking_table = {**tracking_table, "sensing": sensing.preset}
    tracking = TrackingSettings.from_table(tracking_table, source)
    tray = Tray.from_table(root["tray"], source) if "tray" in root else None
    problem = Problem(
        course=course,
        robot=robot,
        objects=tuple(objects),
        g=scalars.get("g", DEFAULT_G),
        name=scalars.get("name", ""),
        description=scalars.get("description", ""),
        plan=plan,
        tracking=tracking,
        tray=tray,
        source=source,
        backend_options=options,
        file_keys=frozenset(
            f"{table}.{k}" for table in ("plan", "tracking", "robot")
            for k in (root.get(table) or {})
        ),
        sensing=sensing,
    )
    problem.check_plan_settings(problem.plan)
    return problem


def _parse_plan(raw: Mapping[str, Any] | None, source: str | None):
    """``[plan]`` and its backends' ``[plan.<backend>]`` tables."""
    from slipplan.planning.backend import BACKENDS

    table = dict(raw or {})
    options = {}
    for name in BACKENDS:
        if name in table:
            options[name] = BACKENDS[name].Options.from_table(
                table.pop(name), source, f"plan.{name}"
            )
    for k in table:
        if k not in specs(PlanSettings):
            known = list(specs(PlanSettings)) + [f"{n} (a table)" for n in BACKENDS]
            raise ProblemError(unknown_key_message(k, known), source, f"plan.{k}")
    return PlanSettings.from_table(table, source), options


def _parse_course(raw: Mapping[str, Any], source: str | None) -> Course:
    if "type" not in raw:
        raise ProblemError("required key is missing", source, "course.type")
    kind = Spec("str", choices=tuple(COURSE_TYPES)).check
    try:
        kind_name = kind(raw["type"], "course.type")
    except ProblemError as err:
        raise _in_context(err, source, None) from None
    cls = COURSE_TYPES[kind_name]
    body = {k: v for k, v in raw.items() if k != "type"}
    vals = read_table(body, cls.PARAMS, source, "course")
    if "segments" in vals:
        segs = []
        for i, seg in enumerate(vals["segments"]):
            key = f"course.segments[{i}]"
            if not isinstance(seg, Mapping):
                raise ProblemError(f"expected a table, got {seg!r}", source, key)
            if "type" not in seg:
                raise ProblemError("required key is missing", source, f"{key}.type")
            check = Spec("str", choices=tuple(SEGMENT_TYPES)).check
            try:
                seg_kind = check(seg["type"], f"{key}.type")
            except ProblemError as err:
                raise _in_context(err, source, None) from None
            seg_body = {k: v for k, v in seg.items() if k != "type"}
            segs.append(SEGMENT_TYPES[seg_kind].from_table(seg_body, source, key))
        if not segs:
            raise ProblemError("at least one segment is needed", source, "course.segments")
        vals["segments"] = segs
    try:
        return make_course(kind_name, **vals)
    except ProblemError as err:
        raise _in_context(err, source, None) from None
