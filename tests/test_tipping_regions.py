"""The simulator guards what the plan guards: tipping (the planner's own condition) and
every placement of a region object, against closed forms written here."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import ROOT

from slipplan import slipmodel as sm
from slipplan.cli import EXIT_LOAD_LOST, main
from slipplan.course import Line
from slipplan.problem import Problem, load_problem
from slipplan.robot import CarriedObject, Robot
from slipplan.tracking import ObjectBank, simulate
from slipplan.tracking.objects import SLIDING, TIPPED

G = 9.81
DT = 1e-3
DELIVERY = ROOT / "problems" / "delivery_box_bottle.toml"


def tall_problem(mu=0.8, **obj_kw) -> Problem:
    obj = CarriedObject(name="tall", position=(0.0, 0.0), mu_static=mu,
                        mu_kinetic=0.9 * mu, **obj_kw)
    return Problem(course=Line(3.0), robot=Robot(0.3, 2.0), objects=(obj,), g=G)


def ramp(bank, n, rate, omega=0.0):
    """Acceleration rising at ``rate`` (m/s^3) from rest, constant yaw rate."""
    t = DT * np.arange(n)
    a = rate * (t + 0.5 * DT)
    v = 0.5 * rate * (t + 0.5 * DT) ** 2
    bank.advance(0.0, DT, a, v, np.full(n, omega), np.zeros(n))


@pytest.mark.parametrize("radius,height", [(0.04, 0.12), (0.03, 0.2)])
def test_a_disc_tips_where_its_acceleration_reaches_g_r_over_h(radius, height):
    # mu = 0.8 > R / h: the resultant leaves the footprint before friction gives way.
    bank = ObjectBank(tall_problem(footprint_radius=radius, height=height))
    rate = 2.0  # m/s^3
    ramp(bank, 3000, rate)
    rec = bank.record("tall")
    t_tip = G * radius / (height * rate)  # a(t) h = g R
    assert rec["lost_reason"] == "tipped" and bank.codes() == [TIPPED]
    assert rec["lost_time"] == pytest.approx(t_tip, abs=1.5 * DT)
    assert rec["intervals"] == [] and rec["distance"] == 0.0  # it tipped, it did not slide
    assert rec["tip_util_max"] == pytest.approx(1.0, abs=rate * DT * height / (G * radius) * 1.5)


def test_a_low_friction_object_slides_instead_of_tipping():
    # mu = 0.2 < R / h = 1/3: friction gives way first, and kinetic friction (at most
    # mu_k g) cannot tip it afterwards.
    radius, height, mu = 0.04, 0.12, 0.2
    bank = ObjectBank(tall_problem(mu=mu, footprint_radius=radius, height=height)
                      .with_tracking(max_slip_distance=math.inf))
    ramp(bank, 1500, 2.0)
    rec = bank.record("tall")
    assert rec["lost_time"] is None and bank.codes() == [SLIDING]
    assert rec["intervals"][0][0] == pytest.approx(mu * G / 2.0, abs=1.5 * DT)
    assert rec["tip_util_max"] == pytest.approx(mu * height / radius, rel=1e-9)


def test_a_rectangle_tips_sideways_on_its_narrow_side():
    # Acceleration c forward, yaw rate w: a = (c, v w) at the reference point. The
    # forward ratio c h / (g b_x) stays 0.25; sideways the object tips at v w h = g b_y.
    bx, by, height, c, w = 0.15, 0.05, 0.2, 0.25 * G * 0.15 / 0.2, 1.5
    bank = ObjectBank(tall_problem(mu=2.0, footprint=(bx, by), height=height))
    t = DT * np.arange(4000)
    bank.advance(0.0, DT, np.full(t.size, c), c * (t + 0.5 * DT), np.full(t.size, w),
                 np.zeros(t.size))
    rec = bank.record("tall")
    t_tip = G * by / (height * c * w)
    assert rec["lost_reason"] == "tipped"
    assert rec["lost_time"] == pytest.approx(t_tip, abs=1.5 * DT)


def test_tipping_ratio_is_the_planners_condition():
    obj = CarriedObject(name="b", position=(0.2, 0.1), mu_static=0.4, footprint_radius=0.037,
                        height=0.12)
    rng = np.random.default_rng(3)
    k, dk, v, a = rng.normal(size=(4, 50)) * [[2.0], [3.0], [0.5], [1.0]]
    acc = sm.object_acceleration(k, dk, v, a, 0.2, 0.1)
    expect = np.hypot(acc[:, 0], acc[:, 1]) * 0.12 / (G * 0.037)
    assert np.allclose(sm.tipping_ratio(obj, acc, G), expect, rtol=1e-12)
    assert np.allclose(sm.tipping_utilisation(obj, k, dk, v, a, G), expect, rtol=1e-12)


def test_curvature_tips_the_bottle_and_the_json_says_so(tmp_path, capsys):
    out = tmp_path / "run.json"
    code = main(["simulate", str(DELIVERY), "--controller", "curvature", "--json", str(out)])
    assert code == EXIT_LOAD_LOST  # the outputs are written first
    line = capsys.readouterr().out
    m = json.loads(out.read_text())
    assert "bottle" in m["objects_lost"] and not m["load_intact"]
    bottle = next(o for o in m["objects"] if o["name"] == "bottle")
    assert bottle["lost_reason"] == "tipped" and bottle["slip_events"] == 0
    assert bottle["max_tipping_utilisation"] > 1.0
    assert m["max_tipping_utilisation"] >= bottle["max_tipping_utilisation"]
    assert f"bottle (tipped at {bottle['lost_time_s']:.2f} s)" in line
    assert "tipping" in line


def test_without_a_height_the_tipping_key_is_null():
    problem = tall_problem()
    run = simulate(problem.replace(course=Line(0.5)), "greedy", greedy_accel=0.5)
    m = run.metrics()
    assert "max_tipping_utilisation" in m and m["max_tipping_utilisation"] is None
    assert m["objects"][0]["max_tipping_utilisation"] is None


# ---------------------------------------------------------------------------
# Regions: every vertex and the centroid
# ---------------------------------------------------------------------------
REGION = ((0.0, -0.1), (0.2, -0.1), (0.2, 0.1), (0.05, 0.1))


def region_problem(mu=0.3) -> Problem:
    obj = CarriedObject(name="glass", region=REGION, mu_static=mu, mu_kinetic=0.8 * mu)
    return Problem(course=Line(3.0), robot=Robot(0.3, 2.0), objects=(obj,), g=G)


def test_a_region_object_is_simulated_at_every_vertex_and_its_centroid():
    # Steady turn, speed v, yaw rate w: a placement p needs w^2 |p - c| with c = (0, v/w)
    # the turn centre (physics.md's circle closed form).
    mu, v, w = 0.3, 0.5, 2.0
    bank = ObjectBank(region_problem(mu))
    n = 200
    bank.advance(0.0, DT, np.zeros(n), np.full(n, v), np.full(n, w), np.zeros(n))
    rec = bank.record("glass")
    labels = [p["placement"] for p in rec["placements"]]
    assert labels == ["centroid"] + [f"vertex_{k}" for k in range(4)]
    centre = np.array([0.0, v / w])
    for p in rec["placements"]:
        need = w * w * np.hypot(*(np.array(p["start"]) - centre)) / (mu * G)
        assert p["util_max"] == pytest.approx(need, rel=1e-12)
    # the worst is the vertex furthest from the turn centre, (0.2, -0.1)
    assert rec["placement"] == "vertex_1" and rec["start"] == (0.2, -0.1)
    assert bank.period_utilisation() == [pytest.approx(max(p["util_max"]
                                                           for p in rec["placements"]))]


def test_only_the_far_vertex_slips_and_it_is_the_one_reported():
    mu, v = 0.3, 0.5
    # the far vertex (0.2, -0.1) slips, the others hold: w between their limits.
    centre_dist = lambda p, w: math.hypot(p[0], p[1] - v / w)  # noqa: E731
    w = 3.2
    far = w * w * centre_dist((0.2, -0.1), w) / (mu * G)
    others = [w * w * centre_dist(p, w) / (mu * G) for p in REGION if p != (0.2, -0.1)]
    assert far > 1.0 > max(others)
    bank = ObjectBank(region_problem(mu).with_tracking(max_slip_distance=math.inf))
    n = 100
    bank.advance(0.0, DT, np.zeros(n), np.full(n, v), np.full(n, w), np.zeros(n))
    rec = bank.record("glass")
    slid = {p["placement"]: p["distance"] for p in rec["placements"]}
    assert slid["vertex_1"] > 0 and all(d == 0 for k, d in slid.items() if k != "vertex_1")
    assert rec["placement"] == "vertex_1" and rec["intervals"][0][0] == 0.0
    assert bank.codes() == [SLIDING]
    assert bank.displacements()[0] == pytest.approx(
        tuple(np.subtract(rec["position"], rec["start"])))


def test_waiter_tray_region_reported_at_its_worst_placement_in_a_run():
    problem = load_problem(ROOT / "problems" / "waiter_tray.toml")
    region_objs = [o for o in problem.objects if o.region is not None]
    assert region_objs
    run = simulate(problem, "curvature")
    m = run.metrics()
    for obj in region_objs:
        rec = next(o for o in m["objects"] if o["name"] == obj.name)
        assert len(rec["placements"]) == len(obj.points) + 1
        peaks = [p["max_friction_utilisation"] for p in rec["placements"]]
        trace = next(o for o in run.objects if o.name == obj.name)
        # the time series is the worst placement's at every instant
        assert np.max(trace.utilisation) == pytest.approx(max(peaks), rel=1e-5)  # JSON: 6 digits
