"""Plans that hold on a real tray: placement regions, tipping, rotation, margins, outlines."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import BASE

from slipplan.cli import main
from slipplan.course import Arc, ClothoidSegment, Line, LineSegment, Segments, Sine
from slipplan.errors import ProblemError
from slipplan.planning import plan
from slipplan.problem import PlanSettings, Problem, load_problem
from slipplan.robot import CarriedObject, Robot, Tray

G = 9.81
POLYGON_FACTOR = math.cos(math.pi / 64)
REGION = ((0.05, -0.02), (0.20, -0.02), (0.20, 0.10), (0.05, 0.10))


def make(course, objects, robot=None, **plan_kw):
    return Problem(
        course=course,
        robot=robot or Robot(0.3, 50.0),
        objects=tuple(objects),
        plan=PlanSettings(**plan_kw),
    )


def at(p, mu=0.3, name="glass", **kw):
    return CarriedObject(name=name, position=tuple(p), mu_static=mu, **kw)


# ---------------------------------------------------------------------------
# Placement regions
# ---------------------------------------------------------------------------
def test_region_plan_is_never_faster_than_any_point_inside():
    course = Sine(0.2, 4.19, 3.0)
    region = CarriedObject(name="glass", region=REGION, mu_static=0.3)
    t_region = plan(make(course, [region])).traversal_time
    rng = np.random.default_rng(8)
    lo, hi = np.min(REGION, axis=0), np.max(REGION, axis=0)
    for _ in range(8):
        p = rng.uniform(lo, hi)
        assert plan(make(course, [at(p)])).traversal_time <= t_region * (1 + 1e-9)
    # the vertices themselves too, and the region is the plan of all vertices at once
    per_vertex = [plan(make(course, [at(v)])).traversal_time for v in REGION]
    assert max(per_vertex) <= t_region * (1 + 1e-9)
    all_vertices = make(course, [at(v, name=f"v{i}") for i, v in enumerate(REGION)])
    assert plan(all_vertices).traversal_time == pytest.approx(t_region, rel=1e-9)


@pytest.mark.parametrize("backend", ["toppra", "casadi"])
def test_region_plan_equals_plan_for_the_binding_vertex(backend):
    # On a left-hand arc the placement farthest from the circle's centre (0, R) always
    # binds, so the region's plan is exactly that vertex's plan.
    R = 1.0
    course = Arc(R, 2.0)
    far = max(REGION, key=lambda v: math.hypot(v[0], R - v[1]))
    region = CarriedObject(name="glass", region=REGION, mu_static=0.3)
    a = plan(make(course, [region]), backend)
    b = plan(make(course, [at(far)]), backend)
    assert a.traversal_time == pytest.approx(b.traversal_time, rel=1e-9)
    # the CSV column reports the worst placement
    np.testing.assert_allclose(a.slip_util["glass"], b.slip_util["glass"], rtol=1e-9)


def test_non_convex_region_uses_its_hull():
    notched = ((0.05, -0.02), (0.20, -0.02), (0.12, 0.03), (0.20, 0.10), (0.05, 0.10))
    obj = CarriedObject(name="g", region=notched, mu_static=0.3)
    assert sorted(map(tuple, obj.points)) == sorted(REGION)


# ---------------------------------------------------------------------------
# Tipping
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("backend", ["toppra", "casadi"])
def test_tall_narrow_bottle_is_limited_by_tipping_on_a_line(backend):
    L, h, bx = 2.0, 0.25, 0.03
    bottle = CarriedObject(
        name="bottle", position=(0.1, 0.0), mu_static=1.2, footprint=(bx, 0.03), height=h
    )
    r = plan(make(Line(L), [bottle]), backend)
    a_tip = G * bx / h  # |a_x| h <= g b_x
    assert a_tip < 1.2 * G  # tipping, not slip, is the tighter limit
    assert r.traversal_time == pytest.approx(2 * math.sqrt(L / a_tip), rel=5e-3)
    labels = set(r.binding) - {"none"}
    assert labels == {"tipping:bottle"}
    assert np.max(r.tip_util["bottle"]) == pytest.approx(1.0, abs=1e-4)
    assert np.max(r.slip_util["bottle"]) < 0.2


def test_disc_tipping_closed_form_and_csv_column(tmp_path):
    L, h, R = 2.0, 0.2, 0.03
    bottle = CarriedObject(
        name="bottle", position=(0.0, 0.0), mu_static=1.5, footprint_radius=R, height=h
    )
    r = plan(make(Line(L), [bottle]), "casadi")
    assert r.traversal_time == pytest.approx(2 * math.sqrt(L * h / (G * R)), rel=5e-3)
    header = r.csv_text().splitlines()[0].split(",")
    assert header.index("tip_util_bottle") == header.index("slip_util_bottle") + 1


# ---------------------------------------------------------------------------
# Rotational slip (Eq. 14/18)
# ---------------------------------------------------------------------------
def fb_time_with_rotation(course, mu, w_max, n=40001):
    """Independent forward-backward solver for an object at the reference point.

    At the reference point a = (u, kappa v^2), so translation never sees kappa'; the
    footprint adds |kappa u + kappa' v^2| <= w_max. For each x the admissible u is an
    interval (friction circle intersected with the rotation band); the forward pass
    takes its top, the backward pass its bottom.
    """
    s = np.linspace(0.0, course.length, n)
    pts = course.evaluate(s)
    k, dk = pts.kappa, pts.dkappa
    ds = s[1] - s[0]
    a = mu * G

    def u_range(i, x):
        lat = k[i] * x
        if abs(lat) > a:
            return None
        half = math.sqrt(a * a - lat * lat)
        lo, hi = -half, half
        if abs(k[i]) > 1e-12:
            b1, b2 = (-w_max - dk[i] * x) / k[i], (w_max - dk[i] * x) / k[i]
            lo, hi = max(lo, min(b1, b2)), min(hi, max(b1, b2))
        elif abs(dk[i] * x) > w_max:
            return None
        return (lo, hi) if lo <= hi else None

    def x_cap(i):  # largest feasible x at point i, by bisection
        lo, hi = 0.0, 100.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if u_range(i, mid) else (lo, mid)
        return lo

    x = np.array([x_cap(i) for i in range(0, n)])
    x[0] = 0.0
    for i in range(n - 1):
        r = u_range(i, x[i])
        x[i + 1] = min(x[i + 1], x[i] + 2 * ds * max(r[1], 0.0))
    x[-1] = 0.0
    for i in range(n - 1, 0, -1):
        r = u_range(i, x[i])
        x[i - 1] = min(x[i - 1], x[i] + 2 * ds * max(-r[0], 0.0))
    v = np.sqrt(x)
    return float(np.sum(2 * ds / (v[:-1] + v[1:])))


@pytest.mark.parametrize("backend", ["toppra", "casadi"])
def test_rotational_slip_on_a_clothoid_at_the_reference_point(backend):
    # Only the yaw acceleration acts on the footprint: |kappa u + kappa' x| <= 4 mu g / (3R).
    # A wide, flat footprint on a tightening clothoid (kappa 0 -> 6 1/m), where the
    # yaw acceleration, not the translation, limits the speed.
    course = Segments([LineSegment(0.5), ClothoidSegment(1.5, 6.0)])
    R, mu = 0.5, 0.6
    plate = CarriedObject(name="plate", position=(0.0, 0.0), mu_static=mu, footprint_radius=R)
    w_max = 4 * mu * G / (3 * R)
    r = plan(make(course, [plate]), backend, grid_tolerance=5e-4)
    # re-evaluated independently: yaw acceleration at both ends of every stage
    for side, idx in ((1, slice(0, -1)), (-1, slice(1, None))):
        pts = course.evaluate(r.s[idx], side=side)
        dw = pts.dkappa * r.v[idx] ** 2 + pts.kappa * r.a[:-1]
        assert np.max(np.abs(dw)) <= w_max * (1 + 1e-4)
    assert np.max(r.rot_util["plate"]) == pytest.approx(1.0, abs=1e-3)
    without = plan(make(course, [at((0.0, 0.0), mu=mu, name="plate")]), backend)
    assert r.traversal_time > without.traversal_time * 1.01
    assert r.traversal_time == pytest.approx(fb_time_with_rotation(course, mu, w_max), rel=5e-3)


# ---------------------------------------------------------------------------
# Friction margin
# ---------------------------------------------------------------------------
def test_friction_margin_plans_with_reduced_mu_and_reports_achieved_margin(capsys):
    L = 3.0
    nominal = plan(make(Line(L), [at((0.1, 0.0))]))
    careful = plan(make(Line(L), [at((0.1, 0.0))], friction_margin=1.25))
    assert careful.traversal_time == pytest.approx(
        nominal.traversal_time * math.sqrt(1.25), rel=1e-3
    )
    assert careful.margin_achieved == pytest.approx(1.25, rel=1e-3)
    assert careful.margin_achieved >= 1.25 * (1 - 1e-6)
    assert main(["plan", "problems/waiter_tray.toml"]) == 0
    out = capsys.readouterr().out
    achieved = float(out.split("margin achieved friction ")[1].split(" ")[0])
    assert achieved >= 1.25 * (1 - 1e-3)


# ---------------------------------------------------------------------------
# Tray outline and validation of the new keys
# ---------------------------------------------------------------------------
def test_tray_rejects_objects_outside_it():
    tray = Tray(((-0.1, -0.1), (0.1, -0.1), (0.1, 0.1), (-0.1, 0.1)))
    inside = at((0.05, 0.05))
    Problem(course=Line(1.0), robot=Robot(0.3, 1.0), objects=(inside,), tray=tray)
    with pytest.raises(ProblemError, match="outside the tray"):
        Problem(course=Line(1.0), robot=Robot(0.3, 1.0), objects=(at((0.15, 0.0)),), tray=tray)
    big = CarriedObject(name="g", region=((0.0, 0.0), (0.3, 0.0), (0.0, 0.05)), mu_static=0.3)
    with pytest.raises(ProblemError, match="outside the tray"):
        Problem(course=Line(1.0), robot=Robot(0.3, 1.0), objects=(big,), tray=tray)


def _obj(extra: str) -> str:
    return BASE.replace("position = [0.1, 0.05]\n", extra)


BAD = [
    (
        "region-two-points",
        _obj("region = [[0.0, 0.0], [0.1, 0.0]]\n"),
        "objects[0].region",
        "at least 3",
    ),
    (
        "region-collinear",
        _obj("region = [[0.0, 0.0], [0.1, 0.0], [0.2, 0.0]]\n"),
        "objects[0].region",
        "area",
    ),
    (
        "region-nan",
        _obj("region = [[0.0, 0.0], [0.1, nan], [0.2, 0.1]]\n"),
        "objects[0].region[1]",
        "finite",
    ),
    (
        "height-without-footprint",
        _obj("position = [0.1, 0.05]\nheight = 0.2\n"),
        "objects[0].height",
        "footprint",
    ),
    (
        "negative-height",
        _obj("position = [0.1, 0.05]\nfootprint_radius = 0.02\nheight = -0.2\n"),
        "objects[0].height",
        ">= 0.0001 and <= 10 (m), got -0.2",
    ),
    (
        "zero-footprint-radius",
        _obj("position = [0.1, 0.05]\nfootprint_radius = 0.0\n"),
        "objects[0].footprint_radius",
        ">= 0.0001 and <= 10 (m), got 0.0",
    ),
    (
        "negative-footprint-half-length",
        _obj("position = [0.1, 0.05]\nfootprint = [0.02, -0.01]\n"),
        "objects[0].footprint[1]",
        ">= 0.0001 and <= 10 (m), got -0.01",
    ),
    (
        "two-footprints",
        _obj("position = [0.1, 0.05]\nfootprint = [0.02, 0.01]\nfootprint_radius = 0.02\n"),
        "objects[0].footprint",
        "at most one",
    ),
    ("margin-nan", BASE + "[plan]\nfriction_margin = nan\n", "plan.friction_margin", "finite"),
    (
        "margin-string",
        BASE + '[plan]\nfriction_margin = "1.25"\n',
        "plan.friction_margin",
        "number",
    ),
    (
        "tray-crossing",
        BASE + "[tray]\noutline = [[0, 0], [1, 1], [1, 0], [0, 1]]\n",
        "tray.outline",
        "simple polygon",
    ),
    (
        "tray-unknown-key",
        BASE + "[tray]\noutlines = [[0, 0], [1, 0], [0, 1]]\n",
        "tray.outlines",
        "unknown key",
    ),
    (
        "object-off-tray",
        BASE + "[tray]\noutline = [[-0.05, -0.05], [0.05, -0.05], [0.05, 0.05]]\n",
        "objects[0].position",
        "outside the tray",
    ),
]


@pytest.mark.parametrize("case,text,key,fragment", BAD, ids=[b[0] for b in BAD])
def test_new_keys_reject_bad_values(case, text, key, fragment, write_problem, capsys):
    path = write_problem(text)
    with pytest.raises(ProblemError) as info:
        load_problem(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: {key}:"), msg
    assert fragment in msg, msg
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and key in err


# ---------------------------------------------------------------------------
# The friction margin in closed loop
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["paper_sine", "waiter_tray"])
def test_margin_plan_survives_lower_true_friction_in_simulation(name):
    # The true mu is 20 % below the file's; the controller, its plans and its limiter do
    # not know it (friction_scale acts on the simulated contacts only).
    import dataclasses

    from slipplan.tracking import simulate

    nominal = load_problem(f"problems/{name}.toml")
    slips = {}
    for margin in (1.25, 1.0):
        planned = nominal.replace(plan=dataclasses.replace(nominal.plan, friction_margin=margin))
        run = simulate(planned, "plan", friction_scale=0.8)
        assert run.completed
        slips[margin] = run.metrics()["slip_events"]
    assert slips[1.25] == 0
    assert slips[1.0] > 0
