"""Views that results and problems carry for studies: moving an object, the load's speed
limit of a plan, time and progress of a run, and the acceleration panel's shading."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import BASE, ROOT

import slipplan
from slipplan.course import Arc, Line
from slipplan.errors import ProblemError
from slipplan.problem import Problem, load_problem, parse_problem
from slipplan.robot import CarriedObject, Robot
from slipplan.tracking import simulate
from slipplan.tracking.run import INTERVAL_KINDS, intervals

G = 9.81
PAPER_SINE = ROOT / "problems" / "paper_sine.toml"


def _toml(text: str) -> Problem:
    import tomllib

    return parse_problem(tomllib.loads(text))


# ---------------------------------------------------------------------------
# Problem.with_object
# ---------------------------------------------------------------------------
def test_with_object_equals_the_problem_written_with_that_object():
    moved = _toml(BASE).with_object("cup", position=(-0.05, 0.12), mass=0.4)
    written = _toml(BASE.replace("position = [0.1, 0.05]",
                                 "position = [-0.05, 0.12]\nmass = 0.4"))
    assert moved.objects == written.objects
    assert _toml(BASE).with_object(0, position=(-0.05, 0.12), mass=0.4).objects == moved.objects


def test_with_object_changes_only_the_chosen_object():
    a = CarriedObject(name="a", position=(0.1, 0.0), mu_static=0.3)
    b = CarriedObject(name="b", region=((0, 0), (0.1, 0), (0, 0.1)), mu_static=0.5)
    problem = Problem(course=Line(2.0), robot=Robot(tread=0.3, max_wheel_speed=1.0),
                      objects=(a, b))
    out = problem.with_object(-1, position=(0.02, 0.03), region=None)
    assert out.objects[0] is a
    assert out.objects[1].position == (0.02, 0.03) and out.objects[1].region is None
    assert out.objects[1].mu_static == 0.5
    assert problem.objects[1].region is not None  # the original is unchanged


@pytest.mark.parametrize(
    ("which", "overrides", "fragment"),
    [
        ("mug", {"mu_static": 0.2}, r"no object named 'mug'; the objects are cup"),
        (1, {"mu_static": 0.2}, r"no object 1: there are 1"),
        ("cup", {"mu_static": -0.2}, r"objects\[0\]\.mu_static"),
        ("cup", {"mu_statc": 0.2}, r"objects\[0\]\.mu_statc"),
    ],
)
def test_with_object_refuses_a_bad_object_or_value(which, overrides, fragment):
    with pytest.raises(ProblemError, match=fragment):
        _toml(BASE).with_object(which, **overrides)


# ---------------------------------------------------------------------------
# Plan.load_speed_limit
# ---------------------------------------------------------------------------
def _arc_problem(px, py, mu, radius, max_speed=math.inf, **obj_kw):
    obj = CarriedObject(name="block", position=(px, py), mu_static=mu, **obj_kw)
    return Problem(course=Arc(radius, 1.5), g=G, objects=(obj,),
                   robot=Robot(tread=0.3, max_wheel_speed=50.0, max_speed=max_speed))


@pytest.mark.parametrize(("px", "py", "mu", "radius"),
                         [(0.0, 0.0, 0.3, 1.0), (0.1, 0.05, 0.2, 0.8), (-0.05, -0.1, 0.5, -1.5)])
def test_load_speed_limit_on_an_arc_is_the_steady_closed_form(px, py, mu, radius):
    # Circle of radius R, steady speed: |a| = v^2 d / R^2 with d the distance from the
    # object to the circle's centre at (0, R) in the robot frame (physics.md).
    problem = _arc_problem(px, py, mu, radius).with_plan(friction_margin=1.0)
    plan = slipplan.plan(problem, "toppra")
    d = math.hypot(px, radius - py)
    expected = math.sqrt(mu * G * radius**2 / d)
    inner = (plan.s > 0.1 * plan.s[-1]) & (plan.s < 0.9 * plan.s[-1])
    assert plan.load_speed_limit()[inner] == pytest.approx(expected, rel=1e-6)


def test_load_speed_limit_leaves_out_the_robot_caps_and_keeps_the_margin():
    capped = _arc_problem(0.1, 0.0, 0.3, 1.0, max_speed=0.2)
    free = slipplan.plan(_arc_problem(0.1, 0.0, 0.3, 1.0), "toppra")
    plan = slipplan.plan(capped, "toppra")
    assert np.max(plan.limit_curves()["wheel"]) <= 0.2 + 1e-9
    assert np.interp(free.s, plan.s, plan.load_speed_limit()) == pytest.approx(
        free.load_speed_limit(), rel=1e-6)
    margin = slipplan.plan(capped.with_plan(friction_margin=1.44), "toppra")
    inner = (margin.s > 0.3) & (margin.s < 1.2)
    assert margin.load_speed_limit()[inner] == pytest.approx(
        np.interp(margin.s[inner], plan.s, plan.load_speed_limit()) / 1.2, rel=1e-6)


def test_load_speed_limit_is_the_lowest_load_curve():
    # A tall bottle: tipping and rotational slip join friction as load curves.
    problem = _arc_problem(0.05, 0.05, 0.6, 0.7, height=0.12, footprint_radius=0.03)
    plan = slipplan.plan(problem, "toppra")
    curves = plan.limit_curves()
    assert "tipping" in curves
    load = [v for key, v in curves.items() if key != "wheel"]
    assert np.array_equal(plan.load_speed_limit(), np.min(load, axis=0))
    assert np.all(plan.v <= plan.load_speed_limit() * (1 + 1e-6))


def test_load_speed_limit_is_infinite_on_a_straight():
    line = _toml(BASE)
    plan = slipplan.plan(line, "toppra")
    assert np.all(np.isinf(plan.load_speed_limit()))


# ---------------------------------------------------------------------------
# Run.progress_at, Run.time_at, Run.intervals
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def unrestricted():
    """The paper's Sec. 6.1 run without the limiter: it slips and meets D < 0."""
    return simulate(load_problem(PAPER_SINE), "greedy", limiter=False, stop_time=8.0)


def test_progress_at_interpolates_the_recorded_progress(unrestricted):
    run = unrestricted
    k = np.arange(0, len(run.t) - 1, 97)
    assert run.progress_at(run.t[k]) == pytest.approx(run.s[k], abs=1e-12)
    mid = 0.5 * (run.t[k] + run.t[k + 1])
    assert run.progress_at(mid) == pytest.approx(0.5 * (run.s[k] + run.s[k + 1]), abs=1e-12)
    assert isinstance(run.progress_at(1.0), float)
    for bad in (-0.1, float(run.t[-1]) + 0.5, [1.0, 1e6]):
        with pytest.raises(ProblemError, match=r"must lie in the run's 0 \.\. "):
            run.progress_at(bad)


def test_time_at_is_the_first_instant_that_reached_the_distance(unrestricted):
    run = unrestricted
    rng = np.random.default_rng(9)
    for target in rng.uniform(0.0, float(run.s.max()), 40):
        first = next(t for t, s in zip(run.t, run.s, strict=True) if s >= target)
        assert run.time_at(target) == first
    assert run.time_at(float(run.s.max()) + 0.01) is None


def test_intervals_of_each_kind_match_the_flags_and_records(unrestricted):
    run = unrestricted
    assert run.intervals("limiter") == []  # the limiter is off
    assert run.intervals("d_negative") == intervals(run.d_negative, run.t) != []
    assert run.intervals("slip") == [tuple(i) for i in run.objects[0].slip_intervals] != []
    with pytest.raises(ProblemError, match="must be one of 'limiter', 'd_negative', 'slip'"):
        run.intervals("slips")


def test_intervals_of_random_flags():
    rng = np.random.default_rng(5)
    for _ in range(50):
        flags = rng.random(rng.integers(1, 60)) < rng.uniform(0.1, 0.9)
        t = np.cumsum(rng.uniform(0.01, 0.1, flags.size))
        spans = intervals(flags, t)
        # every True sample lies in exactly one span, every False sample in none
        inside = [sum(a <= ti <= b for a, b in spans) for ti in t]
        assert inside == [int(f) for f in flags]
        assert all(a <= b for a, b in spans)
        assert len(spans) == int(flags[0]) + np.count_nonzero(flags[1:] & ~flags[:-1])


# ---------------------------------------------------------------------------
# accel_panel
# ---------------------------------------------------------------------------
def test_accel_panel_shades_the_kinds_asked_for_and_clips_at_the_budget(unrestricted):
    from matplotlib.colors import to_rgba

    from slipplan.plotting import pyplot
    from slipplan.tracking.plotting import INTERVAL_SHADES, accel_panel

    assert set(INTERVAL_SHADES) == set(INTERVAL_KINDS)
    plt = pyplot()
    run = unrestricted
    for shade in (("d_negative",), ("slip", "limiter"), ("d_negative", "slip"), ()):
        fig, ax = plt.subplots()
        top = accel_panel(ax, run, limit=1.5, shade=shade)
        assert top == pytest.approx(1.5 * run.problem.objects[0].mu_static * run.problem.g)
        for line in ax.get_lines():
            assert np.max(np.abs(line.get_ydata())) <= top + 1e-12
        spans = ax.patches
        expected = [iv for kind in shade for iv in run.intervals(kind)]
        assert len(spans) == len(expected)
        colors = [to_rgba(INTERVAL_SHADES[kind][0], INTERVAL_SHADES[kind][2])
                  for kind in shade for _ in run.intervals(kind)]
        assert np.allclose([p.get_facecolor() for p in spans], colors)
        labels = ax.get_legend_handles_labels()[1]
        for kind in shade:
            assert (INTERVAL_SHADES[kind][1] in labels) == bool(run.intervals(kind))
        plt.close(fig)
    fig, ax = plt.subplots()
    with pytest.raises(ProblemError, match="must be one of"):
        accel_panel(ax, run, shade=("slips",))
    plt.close(fig)


# ---------------------------------------------------------------------------
# Run.lap_metrics
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("max_slip_distance", [math.inf, 0.03])
def test_lap_metrics_count_each_lap_from_the_time_series(max_slip_distance):
    # Sec. 6.3's ramp taken in time: the block starts to slide in the second lap; it is
    # lost there unless it may slide without bound.
    problem = load_problem(ROOT / "problems" / "paper_round.toml")
    run = simulate(problem, "greedy", laps=3, greedy_ramp="time", epsilon=0.1,
                   max_slip_distance=max_slip_distance)
    laps = run.lap_metrics()
    assert [r["lap"] for r in laps] == [1, 2, 3]
    assert sum(r["lap_time_s"] for r in laps) == pytest.approx(run.completion_time)
    slips = [(a, b) for o in run.objects for a, b in o.slip_intervals]
    dt = run.t[1] - run.t[0]
    begin = 0.0
    for r, lap_time in zip(laps, run.lap_times, strict=True):
        end = begin + lap_time
        assert r["start_s"] == pytest.approx(begin)
        v_peak, limiter = 0.0, 0
        for t, v, active in zip(run.t, run.v, run.limiter_active, strict=True):
            if begin <= t < end:
                v_peak, limiter = max(v_peak, v), limiter + bool(active)
        assert r["max_speed_mps"] == v_peak
        assert r["limiter_active_time_s"] == pytest.approx(limiter * dt)
        assert r["slip_starts"] == len([a for a, _ in slips if begin <= a < end])
        assert r["sliding_at_end"] == any(a < end and (b is None or b >= end) for a, b in slips)
        flags = run.d_negative
        starts = [t for k, t in enumerate(run.t)
                  if flags[k] and (k == 0 or not flags[k - 1]) and begin <= t < end]
        assert r["d_negative_starts"] == len(starts)
        lost = run.objects[0].lost_time
        assert r["objects_lost"] == (["block"] if lost is not None and lost < end else [])
        begin = end
    assert sum(r["slip_starts"] for r in laps) >= 1
    if math.isinf(max_slip_distance):
        assert laps[1]["sliding_at_end"] and not any(r["objects_lost"] for r in laps)
    else:  # lost while sliding in lap 2: it slides no more
        assert laps[1]["objects_lost"] == laps[2]["objects_lost"] == ["block"]
        assert not laps[1]["sliding_at_end"] and laps[0]["objects_lost"] == []


def test_lap_metrics_are_empty_on_an_open_course(unrestricted):
    assert unrestricted.lap_metrics() == []
