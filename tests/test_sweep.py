"""The sweep helper: parallel results equal serial ones, in order."""

from __future__ import annotations

import math

import pytest

import slipplan
from slipplan.course import Line
from slipplan.problem import PlanSettings, Problem
from slipplan.robot import CarriedObject, Robot
from slipplan.sweep import default_jobs, sweep, traversal_time

G = 9.81


def _problem(mu: float) -> Problem:
    obj = CarriedObject(name="cup", position=(0.1, 0.0), mu_static=mu)
    return Problem(course=Line(2.0), robot=Robot(0.3, 50.0), objects=(obj,))


def test_parallel_sweep_matches_serial_and_closed_form():
    mus = [0.1, 0.2, 0.3, 0.4, 0.5]
    problems = [_problem(mu) for mu in mus]
    parallel = sweep(traversal_time, problems, n_jobs=2)
    serial = sweep(traversal_time, problems, n_jobs=1)
    assert parallel == serial
    # bang-bang on a line with the exact friction circle of the default (native)
    # backend: T = 2 sqrt(L / (mu g)); TOPP-RA's inscribed 64-gon would be 0.06 % slower
    for mu, t in zip(mus, parallel, strict=True):
        assert t == pytest.approx(2 * math.sqrt(2.0 / (mu * G)), rel=2e-4)


def test_traversal_time_plans_with_the_default_backend():
    p = _problem(0.3)
    assert traversal_time(p) == slipplan.plan(p).traversal_time
    assert slipplan.plan(p).backend == "native"
    assert traversal_time(p, "toppra") == slipplan.plan(p, "toppra").traversal_time


def test_infeasible_case_gives_nan():
    p = _problem(0.3).replace(plan=PlanSettings(v_start=10.0))  # cannot brake within 2 m
    assert math.isnan(traversal_time(p))


def test_jobs_from_environment(monkeypatch):
    monkeypatch.setenv("SLIPPLAN_JOBS", "3")
    assert default_jobs() == 3
    monkeypatch.setenv("SLIPPLAN_JOBS", "many")
    with pytest.raises(ValueError, match="SLIPPLAN_JOBS"):
        default_jobs()
    monkeypatch.delenv("SLIPPLAN_JOBS")
    assert default_jobs() == -1
