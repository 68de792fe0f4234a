"""Seeded random valid problems, planned with the default backend and re-checked.

Every course kind, one to four objects (regions, footprints, tipping), wheel and speed
limits, friction margins, closed courses (periodic laps) and given end speeds
(``tests/random_problems.py``), on uniform grids of 60 to 120 points and on the
automatic grid in turn. Each plan is re-checked against an evaluation of the model
written in the test (physics.md), at its grid points and at twelve points inside every
stage: no profile may exceed any constraint by more than ``1 + INTERIOR_TOL`` anywhere
along the course (issue 14).

``SLIPPLAN_RANDOM_CASES`` sets the number of cases (default 32).
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from random_problems import COURSE_KINDS, plan_peak, random_problem

import slipplan
from slipplan.errors import InfeasibleError
from slipplan.planning.result import INTERIOR_TOL

N_CASES = int(os.environ.get("SLIPPLAN_RANDOM_CASES", "32"))


def _case(seed: int):
    problem, options, kind = random_problem(seed)
    if (seed // len(COURSE_KINDS)) % 2:
        options = {}  # the automatic grid
    return problem, options, kind


@pytest.mark.parametrize("seed", range(N_CASES))
def test_random_problem_holds_everywhere(seed):
    problem, options, kind = _case(seed)
    try:
        result = slipplan.plan(problem, **options)
    except InfeasibleError as err:
        # a refusal says where and why
        assert err.constraint and err.s is not None
        return
    # checked against the course the plan drives: the file's, or with curvature_jump =
    # "blend" (the default) the one with its jumps replaced by clothoids
    problem = result.problem
    peak, where = plan_peak(problem, result)
    assert peak <= 1 + INTERIOR_TOL, (kind, peak, where)
    # the planner's own interior estimate agrees with the independent one (sampled
    # finer where twelve points per stage step over a stage's peak: random case 1892,
    # 0.99985 at 12 points, 0.9999994 at 96, against the planner's 0.99999975)
    assert result.interior_utilisation <= 1 + INTERIOR_TOL
    if abs(result.interior_utilisation - peak) > 1e-4:
        peak, where = plan_peak(problem, result, per_stage=96)
        assert peak <= 1 + INTERIOR_TOL, (kind, peak, where)
    assert abs(result.interior_utilisation - peak) <= 1e-4, (result.interior_utilisation, peak)
    # every joint of the course (segment joints, spline knots) is a grid point
    for joint in problem.course.breakpoints:
        assert np.min(np.abs(result.s - joint)) <= 1e-9 * result.s[-1]
    if result.periodic:
        assert result.v[0] == pytest.approx(result.v[-1], rel=1e-12)
    else:
        assert result.v[0] == pytest.approx(problem.plan.v_start or 0.0, abs=1e-9)
        assert result.v[-1] == pytest.approx(problem.plan.v_end or 0.0, abs=1e-9)


def test_random_cases_cover_every_kind_and_most_plan():
    kinds, planned = set(), 0
    for seed in range(N_CASES):
        problem, options, kind = _case(seed)
        kinds.add(kind)
    assert kinds == set(COURSE_KINDS) or N_CASES < len(COURSE_KINDS)
    for seed in range(min(N_CASES, 16)):
        problem, options, _ = _case(seed)
        try:
            slipplan.plan(problem, **options)
            planned += 1
        except InfeasibleError:
            pass
    assert planned >= min(N_CASES, 16) // 2
