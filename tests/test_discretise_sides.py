"""The discretisation's left limits, spliced in at the joints only, are the full ones.

:func:`slipplan.planning.discretisation.discretise` evaluates the course and the
constraints once (right limits) and the left limits only next to a joint, where they can
differ. Here the left limits are computed the long way, on every grid point with
``side=-1``, and compared.
"""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest
from conftest import PROBLEMS

import slipplan
from slipplan.planning.discretisation import discretise
from slipplan.slipmodel import path_constraints

SEGMENTS = """
name = "joints"
[course]
type = "segments"
closed = false
[[course.segments]]
type = "line"
length = 0.7
[[course.segments]]
type = "arc"
radius = 0.4
angle = 1.3
[[course.segments]]
type = "clothoid"
length = 0.5
curvature_end = -1.5
[[course.segments]]
type = "arc"
radius = -0.6
angle = 0.9
[robot]
tread = 0.3
max_wheel_speed = 1.0
max_wheel_accel = 2.0
[[objects]]
name = "cup"
position = [0.1, 0.05]
mu_static = 0.3
[[objects]]
name = "box"
region = [[-0.05, -0.05], [0.05, -0.05], [0.05, 0.05]]
mu_static = 0.5
height = 0.1
footprint = [0.03, 0.02]
[plan]
curvature_jump = "stop"
{grid}
"""


#: The robot and load of the stadium and the loop (the course comes first).
ONE_CUP = """
[robot]
tread = 0.3
max_wheel_speed = 1.0
[[objects]]
name = "cup"
position = [0.1, 0.05]
mu_static = 0.3
[plan]
{grid}
"""
STADIUM = """
name = "stadium"
[course]
type = "segments"
closed = true
[[course.segments]]
type = "line"
length = 1.0
[[course.segments]]
type = "arc"
radius = 0.4
angle = 3.141592653589793
[[course.segments]]
type = "line"
length = 1.0
[[course.segments]]
type = "arc"
radius = 0.4
angle = 3.141592653589793
""" + ONE_CUP
LOOP = """
name = "loop"
[course]
type = "waypoints"
closed = true
points = [[0, 0], [1, 0.2], [1.6, 1.0], [0.8, 1.7], [-0.3, 1.1]]
""" + ONE_CUP
TEMPLATES = {"segments": SEGMENTS, "stadium": STADIUM, "loop": LOOP}
CASES = [path.name for path in PROBLEMS] + [
    f"{kind} {grid}".strip()
    for kind in TEMPLATES
    for grid in ("", "grid_points = 157", "grid_step = 0.013")
]


def _problem(case: str) -> slipplan.Problem:
    if case.endswith(".toml"):
        return slipplan.load_problem(PROBLEMS[0].parent / case)
    kind, _, grid = case.partition(" ")
    return slipplan.parse_problem(tomllib.loads(TEMPLATES[kind].replace("{grid}", grid)))


@pytest.mark.parametrize("case", CASES)
def test_left_limits_match_a_full_evaluation(case):
    problem = _problem(case)
    disc = discretise(problem)
    full = problem.course.evaluate(disc.s, side=-1)
    for field in ("x", "y", "theta", "kappa", "dkappa"):
        np.testing.assert_allclose(
            getattr(disc.left, field), getattr(full, field), rtol=1e-12, atol=1e-12, err_msg=field
        )
    end = path_constraints(
        full.kappa, full.dkappa, problem.robot, problem.objects, problem.g, disc.friction_margin
    )
    for f in dataclasses.fields(end):
        mine, ref = getattr(disc.end, f.name), getattr(end, f.name)
        if isinstance(ref, np.ndarray) and ref.dtype.kind == "f":
            np.testing.assert_allclose(mine, ref, rtol=1e-12, atol=1e-12, err_msg=f.name)
        elif isinstance(ref, np.ndarray):
            assert (mine == ref).all(), f.name
        else:
            assert mine == ref, f.name


def test_a_course_with_jumps_has_left_limits_that_differ():
    """The splice is exercised: at the joints the two sides really differ."""
    problem = _problem("segments")
    disc = discretise(problem)
    differ = np.flatnonzero(disc.left.kappa != disc.right.kappa)
    joints = [j.s for j in problem.course.curvature_jumps]
    assert len(joints) >= 2
    np.testing.assert_allclose(disc.s[differ], joints, atol=1e-12)
