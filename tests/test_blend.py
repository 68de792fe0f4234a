"""curvature_jump = "blend": corners without stops (slipplan.planning.blend).

Checked against closed forms: the sideways shift a centred clothoid leaves behind,
``(k2 - k1) L^2 / 24``, the default length written out from the file's numbers, the
heading after the transition (the drawn course's), and in closed loop against the plan.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import slipplan
from slipplan.course import ArcSegment, LineSegment, Segments
from slipplan.errors import ProblemError
from slipplan.planning.blend import MAX_SHARE

ROOT = Path(__file__).resolve().parents[1]
DBB = ROOT / "problems" / "delivery_box_bottle.toml"


@pytest.fixture(scope="module")
def box():
    return slipplan.load_problem(DBB)


def test_delivery_box_plans_through_its_jump_faster_than_with_a_stop(box):
    blend = slipplan.plan(box)
    stop = slipplan.plan(box, curvature_jump="stop")
    assert stop.stops and not blend.stops
    # never at rest inside the course: through the jump at full speed (1.2 m/s), and
    # the only slowing is the braking to rest on the last 0.64 m arc
    inside = (blend.s > 0.5) & (blend.s < 7.3)
    assert float(np.min(blend.v[inside])) > 1.1
    assert float(blend.speed_at(7.0708)) > 1.19
    assert float(np.min(stop.v[(stop.s > 7.05) & (stop.s < 7.09)])) == 0.0
    assert blend.traversal_time < stop.traversal_time - 0.3
    (s_jump, length), = blend.blend.transitions
    assert s_jump == pytest.approx(3.0 + 0.5 + 1.0707963267948966 + 0.5 + 2.0, rel=1e-12)
    # the blended course is curvature-continuous and ends with the drawn heading
    driven, drawn = blend.blend.course, box.course
    assert driven.curvature_jumps == ()
    assert driven.length == pytest.approx(drawn.length, rel=1e-12)
    assert float(driven.evaluate(driven.length).theta) == pytest.approx(
        float(drawn.evaluate(drawn.length).theta), abs=1e-9)
    # the sideways shift the transition leaves: (k2 - k1) L^2 / 24, k from 0 to -1/0.8
    assert blend.blend.deviation == pytest.approx(1.25 * length**2 / 24, rel=0.02)
    assert "blended by clothoids" in blend.summary()


def test_default_length_from_the_robots_limits(box):
    """L = 2 |dk| v_c^2 / a_yaw, written out with delivery_box_bottle's numbers."""
    tread, k = 0.45, 1.25
    v2 = min(1.2**2, (1.5 / (1 + k * tread / 2)) ** 2, 0.4 * 9.81 / k)
    a_yaw = min(2 * 3.0 / tread,  # wheel acceleration
                0.6 * 9.81 / math.hypot(0.15, 0.10),  # parcel: its half-diagonal
                0.4 * 9.81 / (math.hypot(0.20, 0.12) + 0.037))  # bottle
    (_, length), = slipplan.plan(box).blend.transitions
    assert length == pytest.approx(2 * k * v2 / a_yaw, rel=1e-12)


def test_blend_length_is_the_users_and_capped_by_the_pieces(box):
    plan = slipplan.plan(box, blend_length=0.1)
    assert plan.blend.transitions[0][1] == pytest.approx(0.1)
    assert plan.blend.deviation == pytest.approx(1.25 * 0.1**2 / 24, rel=0.02)
    assert plan.setting_sources["blend_length"] == "override"
    # the last arc is 0.64 m long: a transition takes at most MAX_SHARE of it each side
    capped = slipplan.plan(box, blend_length=5.0)
    assert capped.blend.transitions[0][1] == pytest.approx(2 * MAX_SHARE * 0.8 * 0.8)
    with pytest.raises(ProblemError, match="plan.blend_length"):
        box.with_plan(blend_length=-1.0)


def test_error_and_stop_stay(box):
    with pytest.raises(ProblemError, match="curvature jumps at s = 7.071"):
        slipplan.plan(box, curvature_jump="error")
    assert slipplan.plan(box, curvature_jump="stop").stops == pytest.approx((7.0708,), abs=1e-3)


def test_a_closed_course_stops_at_its_jumps_and_says_why(box):
    stadium = Segments([LineSegment(1.0), ArcSegment(0.5, math.pi), LineSegment(1.0),
                        ArcSegment(0.5, math.pi)], closed=True)
    problem = box.replace(course=stadium)
    plan = slipplan.plan(problem)
    assert len(plan.stops) == 4 and plan.blend.transitions == ()
    assert "closed course" in plan.blend.note and "closed course" in plan.summary()


def test_the_plan_controller_keeps_the_load_within_3_percent_of_the_blended_plan(box):
    run = slipplan.simulate(box, "plan")
    m = run.metrics()
    assert m["slip_events"] == 0 and m["load_intact"]
    assert run.reference_time == pytest.approx(slipplan.plan(box).traversal_time, rel=1e-9)
    assert abs(m["time_ratio"] - 1.0) < 0.03


def test_random_chains_of_lines_and_arcs_blend_every_joint(box):
    """Seeded chains of lines and arcs (a jump at every joint): the blended course is
    curvature-continuous, as long as the drawn one, ends with its heading, lies within
    the sum of the transitions' shifts of it, and the plan never stops inside."""
    rng = np.random.default_rng(20261224)
    for _ in range(12):
        pieces = []
        for i in range(int(rng.integers(2, 6))):
            if i % 2 == 0:
                pieces.append(LineSegment(float(rng.uniform(0.3, 2.0))))
            else:
                radius = float(rng.choice([-1, 1]) * rng.uniform(0.4, 3.0))
                pieces.append(ArcSegment(radius, float(rng.uniform(0.3, 2.0))))
        drawn = Segments(pieces)
        problem = box.replace(course=drawn)
        plan = slipplan.plan(problem, grid_points=300)
        blend = plan.blend
        assert len(blend.transitions) == len(drawn.curvature_jumps)
        assert blend.course.curvature_jumps == () and not plan.stops
        assert blend.course.length == pytest.approx(drawn.length, rel=1e-12)
        assert float(blend.course.evaluate(blend.course.length).theta) == pytest.approx(
            float(drawn.evaluate(drawn.length).theta), abs=1e-9)
        shifts = sum(abs(j.kappa_after - j.kappa_before) * ln**2 / 24
                     for j, (_, ln) in zip(drawn.curvature_jumps, blend.transitions,
                                           strict=True))
        assert 0 < blend.deviation <= shifts * (1 + 1e-3) + 1e-9
        inside = (plan.s > 0.05 * drawn.length) & (plan.s < 0.95 * drawn.length)
        assert float(np.min(plan.v[inside])) > 0.05


def test_an_auto_margin_sizes_the_transition_as_its_number_does(box):
    # friction_margin = "auto" is a number only once resolved (slipplan.margins): the
    # transition it gets must be the one its effective margin, given as a number, gets.
    from slipplan.margins import plan_margins

    auto = box.with_plan(friction_margin="auto", friction_uncertainty=0.2)
    number = plan_margins(auto)[0]
    assert number == pytest.approx(1.0 / 0.8)  # ideal sensing: the uncertainty alone
    by_auto = slipplan.plan(auto).blend.transitions
    by_number = slipplan.plan(box.with_plan(friction_margin=number)).blend.transitions
    assert by_auto == by_number and by_auto[0][1] > 0
