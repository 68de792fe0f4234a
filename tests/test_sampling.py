"""A plan read in time: exact per stage, consistent with its arc-length reading, closed
forms on a line, and clear errors outside the plan."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import ROOT

from slipplan.cli import main
from slipplan.course import Line
from slipplan.errors import ProblemError
from slipplan.planning import plan
from slipplan.planning.sampling import MAX_TIME_SAMPLES, SAMPLE_COLUMNS
from slipplan.problem import Problem, load_problem
from slipplan.robot import CarriedObject, Robot

G = 9.81
PAPER_SINE = ROOT / "problems" / "paper_sine.toml"
PAPER_ROUND = ROOT / "problems" / "paper_round.toml"
WAREHOUSE = ROOT / "problems" / "warehouse_waypoints.toml"


@pytest.fixture(scope="module")
def sine_plan():
    return plan(load_problem(PAPER_SINE))


@pytest.fixture(scope="module")
def round_plan():
    return plan(load_problem(PAPER_ROUND))


def test_line_samples_follow_the_bang_bang_closed_form():
    # Reference-point object on a line, no wheel limit binding: u = +-mu g (the 64-gon
    # gives away cos(pi/64)), so s(t) = a t^2 / 2 up to T/2 and mirrors after it.
    mu, length = 0.3, 2.0
    problem = Problem(course=Line(length), robot=Robot(0.3, 50.0),
                      objects=(CarriedObject(name="puck", position=(0.0, 0.0), mu_static=mu),))
    p = plan(problem, "casadi")  # exact friction circles
    a = mu * G
    T = 2 * math.sqrt(length / a)
    assert p.traversal_time == pytest.approx(T, rel=2e-3)
    t = np.random.default_rng(3).uniform(0, p.traversal_time, 200)
    got = p.sample(t)
    T = p.traversal_time  # compare shapes, not the grid's O(h) error in T
    up = t <= T / 2
    s_ref = np.where(up, 0.5 * a * t**2, length - 0.5 * a * (T - t) ** 2)
    v_ref = np.where(up, a * t, a * (T - t))
    np.testing.assert_allclose(got.s, s_ref, atol=5e-3)
    np.testing.assert_allclose(got.v, v_ref, atol=5e-3)
    np.testing.assert_allclose(np.abs(got.a), a, rtol=1e-6)  # bang-bang: |u| = mu g exactly
    np.testing.assert_allclose(got.x, got.s, atol=1e-12)  # a line along +x
    assert np.all(got.y == 0) and np.all(got.omega == 0)


def test_samples_at_the_grid_times_are_the_plan(sine_plan):
    p = sine_plan
    got = p.sample(p.t)
    for attr in ("s", "v", "x", "y", "theta", "omega", "v_left", "v_right"):
        np.testing.assert_allclose(getattr(got, attr), getattr(p, attr), rtol=1e-9,
                                   atol=1e-9, err_msg=attr)
    np.testing.assert_array_equal(got.a[:-1], p.a[:-1])


def test_time_and_arc_length_readings_agree_inside_stages(sine_plan):
    # v(t) from v_i + a_i (t - t_i) must equal v(s) from v_i^2 + 2 a_i (s - s_i) at the
    # s(t) the same formulas give: two independent readings of one exact profile.
    p = sine_plan
    t = np.sort(np.random.default_rng(0).uniform(0, p.traversal_time, 5000))
    got = p.sample(t)
    np.testing.assert_allclose(got.v, p.speed_at(got.s), atol=1e-9)
    np.testing.assert_allclose(got.a, p.acceleration_at(got.s), atol=1e-12)
    # ds/dt = v: the mean speed between neighbouring samples is the distance over time
    fine = p.sample(np.linspace(0, p.traversal_time, 200001))
    ds = np.diff(fine.s)
    mean_v = 0.5 * (fine.v[1:] + fine.v[:-1])
    np.testing.assert_allclose(ds, mean_v * np.diff(fine.t), atol=1e-9)
    # the pose is the course's at s, the wheels are Eq. 22, the yaw rate kappa v
    pts = p.problem.course.evaluate(got.s)
    np.testing.assert_allclose(got.x, pts.x, atol=1e-12)
    np.testing.assert_allclose(got.theta, pts.theta, atol=1e-12)
    tread = p.problem.robot.tread
    np.testing.assert_allclose(got.v_right - got.v_left, got.kappa * tread * got.v, atol=1e-12)
    np.testing.assert_allclose(0.5 * (got.v_right + got.v_left), got.v, atol=1e-12)
    np.testing.assert_allclose(got.omega, got.kappa * got.v, atol=1e-12)


def test_sample_is_vectorised_over_any_shape(sine_plan):
    t = np.linspace(0, sine_plan.traversal_time, 12).reshape(3, 4)
    got = sine_plan.sample(t)
    assert got.v.shape == (3, 4) and got.x.shape == (3, 4)
    assert float(sine_plan.sample(t[0, 1]).v) == pytest.approx(float(got.v[0, 1]), rel=1e-12)


@pytest.mark.parametrize(
    "call,fragment",
    [
        (lambda p: p.speed_at(99.0), "s: 99 m lies outside the plan, which covers [0, 3.472"),
        (lambda p: p.speed_at([0.5, -0.01]), "s: -0.01 m lies outside"),
        (lambda p: p.acceleration_at(3.5), "s: 3.5 m lies outside"),
        (lambda p: p.sample(-1.0), "t: -1 s lies outside the plan, which covers [0, 11.6"),
        (lambda p: p.sample([1.0, 1e3]), "t: 1000 s lies outside"),
        (lambda p: p.sample(float("nan")), "t: must be finite numbers (s), got nan"),
        (lambda p: p.sample_uniform(0.0), "dt: must be a positive number of seconds"),
        (lambda p: p.sample_uniform(1e-9), f"at most {MAX_TIME_SAMPLES}"),
    ],
)
def test_queries_outside_the_plan_are_clear_errors(sine_plan, call, fragment):
    with pytest.raises(ProblemError) as err:
        call(sine_plan)
    assert fragment in str(err.value)


def test_the_ends_are_inside(sine_plan):
    p = sine_plan
    assert float(p.speed_at(p.s[-1])) == pytest.approx(float(p.v[-1]), abs=1e-9)
    end = p.sample(p.traversal_time)
    assert float(end.s) == pytest.approx(p.s[-1], abs=1e-9) and float(end.v) == 0.0


def test_periodic_lap_is_read_modulo_the_lap(round_plan):
    p = round_plan
    assert p.periodic
    L, T = p.s[-1], p.traversal_time
    s = np.linspace(0, L, 37)
    np.testing.assert_allclose(p.speed_at(s + 2 * L), p.speed_at(s), atol=1e-9)
    np.testing.assert_allclose(p.speed_at(s - L), p.speed_at(s), atol=1e-9)
    t = np.linspace(0, T, 41)[:-1]
    later = p.sample(t + T)
    now = p.sample(t)
    np.testing.assert_allclose(later.s, now.s, atol=1e-9)
    np.testing.assert_allclose(later.v, now.v, atol=1e-9)


def test_cli_dt_writes_rows_uniform_in_time(tmp_path):
    out = tmp_path / "t.csv"
    assert main(["plan", str(WAREHOUSE), "--csv", str(out), "--dt", "0.01"]) == 0
    lines = out.read_text().splitlines()
    assert lines[0].split(",") == [name for name, _ in SAMPLE_COLUMNS]
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    p = plan(load_problem(WAREHOUSE))
    t = data[:, 0]
    assert t[0] == 0.0 and t[-1] == pytest.approx(p.traversal_time, rel=1e-8)  # 9 digits
    np.testing.assert_allclose(np.diff(t[:-1]), 0.01, atol=1e-9)
    assert 0 < t[-1] - t[-2] <= 0.01 + 1e-9
    # the last time, T, written with 9 digits can round past T itself
    ref = p.sample(np.minimum(t, p.traversal_time))
    for j, (_, attr) in enumerate(SAMPLE_COLUMNS):
        # t was written with 9 digits: the reference read at it differs by that much
        np.testing.assert_allclose(data[:, j], getattr(ref, attr), rtol=1e-8, atol=1e-6)


def test_cli_dt_needs_a_csv_and_a_positive_step(tmp_path, capsys):
    assert main(["plan", str(WAREHOUSE), "--dt", "0.01"]) == 2
    assert "--dt: samples the CSV in time: give --csv too" in capsys.readouterr().err
    assert main(["plan", str(WAREHOUSE), "--csv", str(tmp_path / "x.csv"), "--dt", "-1"]) == 2
    assert "must be a positive number of seconds" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
