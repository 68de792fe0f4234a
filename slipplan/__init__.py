"""slipplan: the fastest velocity profile that keeps a robot's load from slipping.

>>> import slipplan
>>> problem = slipplan.load_problem("problems/paper_sine.toml")
>>> plan = slipplan.plan(problem, backend="toppra")      # or backend="casadi"
>>> plan.traversal_time, plan.max_friction_utilisation   # doctest: +SKIP
>>> run = slipplan.simulate(problem, controller="plan")  # closed loop, stick-slip load
>>> run.metrics()["completion_time_s"]                   # doctest: +SKIP

``import slipplan`` imports neither matplotlib nor toppra nor casadi; they are loaded
when a plot is drawn or a backend runs.
"""

from slipplan import provenance
from slipplan.course import (
    Arc,
    ArcSegment,
    ClothoidSegment,
    Course,
    CoursePoints,
    CurvatureJump,
    Line,
    LineSegment,
    Segments,
    Sine,
    Waypoints,
    make_course,
)
from slipplan.errors import (
    CourseError,
    InfeasibleError,
    ProblemError,
    SlipplanError,
    SolverError,
)
from slipplan.planning import BACKENDS, Plan, plan
from slipplan.problem import PlanSettings, Problem, TrackingSettings, load_problem, parse_problem
from slipplan.robot import CarriedObject, Robot, Tray
from slipplan.validation import validate
from slipplan.warmup import warm_up

# The closed loop (slipplan.tracking) is imported on first use: planning alone, the
# CLI's `plan` in a fresh process, does not pay for it.
_LAZY = {"Run": "slipplan.tracking", "compare": "slipplan.tracking",
         "simulate": "slipplan.tracking"}
# The MuJoCo replay (slipplan.physics) likewise; mujoco itself only when a replay runs.
_LAZY["verify"] = "slipplan.physics"


def __getattr__(name: str):
    import importlib

    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    if name == "tracking":
        return importlib.import_module("slipplan.tracking")
    raise AttributeError(f"module 'slipplan' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__version__ = provenance.VERSION

__all__ = [
    "Arc", "ArcSegment", "ClothoidSegment", "Course", "CoursePoints", "CurvatureJump",
    "Line", "LineSegment", "Segments", "Sine", "Waypoints", "make_course",
    "CourseError", "InfeasibleError", "ProblemError", "SlipplanError", "SolverError",
    "BACKENDS", "Plan", "plan",
    "PlanSettings", "Problem", "TrackingSettings", "load_problem", "parse_problem",
    "CarriedObject", "Robot", "Tray",
    "Run", "compare", "simulate", "validate",
    "verify", "warm_up",
]
