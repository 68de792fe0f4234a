"""The load can be lost: without a tray outline, an object that slides further than
``[tracking] max_slip_distance`` is lost, as one over the outline's edge is."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import BASE, ROOT

from slipplan.cli import main
from slipplan.course import Line
from slipplan.errors import ProblemError
from slipplan.problem import Problem, TrackingSettings, load_problem
from slipplan.robot import CarriedObject, Robot, Tray
from slipplan.tracking import ObjectBank, compare, simulate
from slipplan.tracking.objects import LOST, SLIDING

G = 9.81
DT = 1e-3
PAPER_ROUND = ROOT / "problems" / "paper_round.toml"


def braking_problem(tray=None, **tracking) -> Problem:
    obj = CarriedObject(name="block", position=(0.1, 0.0), mu_static=0.3, mu_kinetic=0.2)
    problem = Problem(course=Line(3.0), robot=Robot(0.3, 2.0), objects=(obj,), g=G, tray=tray)
    return problem.with_tracking(**tracking) if tracking else problem


def brake(bank, n, a):
    bank.advance(0.0, DT, np.full(n, a), 2.0 + a * DT * np.arange(n), np.zeros(n), np.zeros(n))


@pytest.mark.parametrize("limit", [0.01, 0.03, 0.08])
def test_an_object_that_slides_too_far_is_lost_at_the_closed_form_time(limit):
    # Hard braking at 1.2 mu_s g: the block slides forward at (1.2 mu_s - mu_k) g and
    # passes `limit` at t = sqrt(2 limit / rel).
    bank = ObjectBank(braking_problem(max_slip_distance=limit))
    brake(bank, 3000, -1.2 * 0.3 * G)
    rec = bank.record("block")
    rel = (1.2 * 0.3 - 0.2) * G
    t_lost = math.sqrt(2 * limit / rel)
    assert rec["lost_reason"] == "slid_too_far" and rec["fell_off_time"] is None
    assert rec["lost_time"] == pytest.approx(t_lost, abs=2 * DT)
    assert rec["intervals"] == [(0.0, rec["lost_time"])]
    assert rec["position"][0] - rec["start"][0] == pytest.approx(limit, abs=rel * t_lost * DT)
    assert bank.codes() == [LOST]


def test_default_limit_is_a_few_centimetres_and_unlimited_is_possible():
    assert 0.01 <= TrackingSettings().max_slip_distance <= 0.1
    bank = ObjectBank(braking_problem(max_slip_distance=math.inf))
    brake(bank, 3000, -1.2 * 0.3 * G)
    assert bank.record("block")["lost_time"] is None and bank.codes() == [SLIDING]


def test_with_an_outline_the_edge_decides_not_the_distance():
    big = Tray(outline=((-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)))
    bank = ObjectBank(braking_problem(tray=big, max_slip_distance=0.01))
    brake(bank, 500, -1.2 * 0.3 * G)
    rec = bank.record("block")
    assert rec["position"][0] - rec["start"][0] > 0.05  # far past 1 cm, still on the tray
    assert rec["lost_time"] is None


def test_metrics_summary_and_table_say_first_that_the_load_was_lost(capsys, bundled_plans):
    # The case: the curvature baseline on the round course has no tray outline
    # and throws the block off its place; the tracked plan keeps it.
    problem = load_problem(PAPER_ROUND)
    runs = compare(problem, controllers=["plan", "curvature"], plans=bundled_plans("paper_round"))
    plan_run, curv = runs
    m = curv.metrics()
    assert m["completed"]  # the robot got round ...
    assert not m["load_intact"] and m["objects_lost"] == ["block"]  # ... without its load
    block = m["objects"][0]
    assert block["lost"] and block["lost_reason"] == "slid_too_far"
    assert math.hypot(*block["final_displacement_m"]) == pytest.approx(
        problem.tracking.max_slip_distance, abs=2e-3)
    assert m["max_slip_distance_m"] == problem.tracking.max_slip_distance
    assert curv.summary().startswith("LOAD LOST: block (slid more than 30 mm from its place at")
    assert plan_run.metrics()["load_intact"] and plan_run.metrics()["objects_lost"] == []
    assert plan_run.summary().startswith("load intact; plan (limiter on): completed")
    rows = runs.table().splitlines()[2:]
    assert [r.split()[:2] for r in rows] == [["intact", "plan"], ["LOST", "1/1"]]
    # a lost load is its own exit code (cli.EXIT_LOAD_LOST), after the summary
    assert main(["simulate", str(PAPER_ROUND), "--controller", "curvature"]) == 5
    assert capsys.readouterr().out.startswith("LOAD LOST: block")


def test_a_lost_object_fell_off_when_there_is_an_outline():
    # With a tray just 8 mm around the block the paper's unrestricted run throws it over
    # the edge: lost for the reason "fell_off", listed in fell_off too.
    problem = load_problem(ROOT / "problems" / "paper_sine.toml")
    (px, py) = problem.objects[0].position
    h = 0.008
    tray = Tray(outline=((px - h, py - h), (px + h, py - h), (px + h, py + h), (px - h, py + h)))
    m = simulate(problem.replace(tray=tray), "greedy", limiter=False, stop_time=8.0).metrics()
    assert m["objects_lost"] == m["fell_off"] == ["block"] and not m["load_intact"]
    assert m["objects"][0]["lost_reason"] == "fell_off"
    assert m["max_slip_distance_m"] is None


def test_max_slip_distance_is_checked_like_every_key(write_problem, capsys):
    path = write_problem(BASE + "[tracking]\nmax_slip_distance = -0.01\n")
    assert main(["simulate", str(path)]) == 2
    assert ("tracking.max_slip_distance: must be >= 1e-06 and <= 100 (m), got -0.01"
            in capsys.readouterr().err)
    with pytest.raises(ProblemError, match="max_slip_distance"):
        simulate(load_problem(PAPER_ROUND), "plan", max_slip_distance=0.0)
