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
from slipplan.tracking import Run, compare, simulate

__version__ = provenance.VERSION

__all__ = [
    "Arc", "ArcSegment", "ClothoidSegment", "Course", "CoursePoints", "CurvatureJump",
    "Line", "LineSegment", "Segments", "Sine", "Waypoints", "make_course",
    "CourseError", "InfeasibleError", "ProblemError", "SlipplanError", "SolverError",
    "BACKENDS", "Plan", "plan",
    "PlanSettings", "Problem", "TrackingSettings", "load_problem", "parse_problem",
    "CarriedObject", "Robot", "Tray",
    "Run", "compare", "simulate",
]
