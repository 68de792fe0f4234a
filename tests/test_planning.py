"""The planners against closed forms, an independent solver, each other, and bad cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import PROBLEMS

from slipplan import slipmodel as sm
from slipplan.cli import main
from slipplan.course import Arc, Line, Sine, Waypoints
from slipplan.errors import InfeasibleError
from slipplan.planning import plan
from slipplan.planning.result import FEASIBILITY_TOL
from slipplan.problem import PlanSettings, Problem, load_problem
from slipplan.robot import CarriedObject, Robot

G = 9.81
BACKENDS = ["toppra", "casadi"]
#: The TOPP-RA backend's friction polygon (M = 64) gives away cos(pi/64) of the budget.
POLYGON_FACTOR = math.cos(math.pi / 64)


def make(course, objects, robot=None, **plan_kw) -> Problem:
    robot = robot or Robot(tread=0.3, max_wheel_speed=50.0)
    return Problem(course=course, robot=robot, objects=tuple(objects), plan=PlanSettings(**plan_kw))


def obj(px=0.1, py=0.05, mu=0.3, name="cup", **kw):
    return CarriedObject(name=name, position=(px, py), mu_static=mu, **kw)


# ---------------------------------------------------------------------------
# Closed forms
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("v_max", [math.inf, 0.9])
def test_straight_line_is_bang_bang(backend, v_max):
    L, mu = 3.0, 0.3
    robot = Robot(tread=0.3, max_wheel_speed=50.0, max_speed=v_max)
    p = make(Line(L), [obj(0.12, -0.04, mu)], robot)
    result = plan(p, backend)
    a_max = mu * G * (POLYGON_FACTOR if backend == "toppra" else 1.0)
    if L < v_max**2 / a_max:
        expected = 2 * math.sqrt(L / a_max)
    else:
        expected = L / v_max + v_max / a_max
    assert result.traversal_time == pytest.approx(expected, rel=5e-3)
    # and against the exact friction budget, the polygon costs at most its stated loss
    exact = 2 * math.sqrt(L / (mu * G)) if L < v_max**2 / (mu * G) else L / v_max + v_max / (mu * G)
    assert exact * (1 - 1e-9) <= result.traversal_time <= exact / math.sqrt(POLYGON_FACTOR) * 1.005


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("radius,px,py", [(1.0, 0.1, 0.05), (-0.8, 0.0, 0.1), (1.5, -0.1, -0.1)])
def test_circle_steady_speed_is_closed_form(backend, radius, px, py):
    mu = 0.3
    d = math.hypot(px, radius - py)
    v_c = math.sqrt(mu * G * radius**2 / d)
    p = make(Arc(radius, 2 * math.pi), [obj(px, py, mu)])
    result = plan(p, backend)
    factor = math.sqrt(POLYGON_FACTOR) if backend == "toppra" else 1.0
    mid = (result.s > 0.35 * result.s[-1]) & (result.s < 0.65 * result.s[-1])
    np.testing.assert_allclose(result.v[mid], v_c * factor, rtol=2e-3)
    assert np.max(result.v) <= v_c * (1 + 1e-6)


# ---------------------------------------------------------------------------
# An independent forward-backward solver for an object at the reference point
# ---------------------------------------------------------------------------
def forward_backward_time(course, mu, n=20001):
    """Point-mass friction-circle solver |(u, k v^2)| <= mu g, as racing-line tools do.

    Written independently of slipplan's planners: a maximum-velocity curve, a forward
    pass of the largest acceleration and a backward pass of the largest deceleration,
    each explicit in s on a fine uniform grid, starting and ending at rest.
    """
    s = np.linspace(0.0, course.length, n)
    k = np.abs(course.evaluate(s).kappa)
    ds = s[1] - s[0]
    a = mu * G
    with np.errstate(divide="ignore"):
        x_mvc = np.where(k > 0, a / k, np.inf)
    x = np.minimum(x_mvc, 1e9)
    x[0] = 0.0
    for i in range(n - 1):  # forward: accelerate as hard as the circle allows
        lat = k[i] * x[i]
        ulim = math.sqrt(max(a * a - lat * lat, 0.0))
        x[i + 1] = min(x[i + 1], x[i] + 2 * ds * ulim)
    x[-1] = 0.0
    for i in range(n - 1, 0, -1):  # backward: brake as hard as the circle allows
        lat = k[i] * x[i]
        ulim = math.sqrt(max(a * a - lat * lat, 0.0))
        x[i - 1] = min(x[i - 1], x[i] + 2 * ds * ulim)
    v = np.sqrt(x)
    return float(np.sum(2 * ds / (v[:-1] + v[1:])))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(
    "course",
    [Sine(0.2, 4.19, 3.0), Waypoints([[0, 0], [1.5, 0.3], [2.5, 1.5], [2.0, 3.0], [0.5, 3.5]])],
    ids=["sine", "waypoints"],
)
def test_reference_point_object_matches_forward_backward_solver(backend, course):
    mu = 0.4
    p = make(course, [obj(0.0, 0.0, mu)])
    result = plan(p, backend)
    reference = forward_backward_time(course, mu)
    assert result.traversal_time == pytest.approx(reference, rel=5e-3)


# ---------------------------------------------------------------------------
# Discretisation quality
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["paper_sine", "paper_sec62", "warehouse_waypoints"])
def test_grid_refinement_converges(name):
    # The automatic grid for tolerance 1e-3 is the default; refine it once more.
    p = load_problem(f"problems/{name}.toml")
    runs = [plan(p, "toppra", grid_tolerance=tol) for tol in (2e-3, 1e-3, 5e-4)]
    times = [r.traversal_time for r in runs]
    assert len(runs[0].s) < len(runs[1].s) < len(runs[2].s)
    # between the two finest grids the traversal time changes by less than 0.2 %
    assert abs(times[2] - times[1]) / times[2] < 2e-3
    # the change shrinks under refinement, and the profile converges from below
    # (the interpolation discretisation is conservative)
    assert abs(times[2] - times[1]) <= abs(times[1] - times[0]) + 1e-12
    assert times[0] >= times[1] >= times[2]


#: Stated tolerance: between grid points the constant-u stages may exceed the friction
#: circle by this much (second order in the step).
MIDPOINT_TOL = 5e-3


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("path", PROBLEMS, ids=[p.stem for p in PROBLEMS])
def test_utilisation_at_grid_points_and_midpoints(backend, path):
    p = load_problem(path)
    result = plan(p, backend)
    s, v, a = result.s, result.v, result.a
    course = p.course
    # grid points, both sides of each, with the stage that leaves / arrives
    for side, acc in ((1, a[:-1]), (-1, a[:-1])):
        idx = slice(0, -1) if side == 1 else slice(1, None)
        pts = course.evaluate(s[idx], side=side)
        for o in p.objects:
            util = sm.friction_utilisation(o, pts.kappa, pts.dkappa, v[idx], acc, p.g)
            assert np.max(util) <= 1 + FEASIBILITY_TOL, o.name
    # midpoints of every stage: x is linear in s on a stage
    s_mid = 0.5 * (s[:-1] + s[1:])
    x_mid = v[:-1] ** 2 + (s_mid - s[:-1]) * 2 * a[:-1]
    pts = course.evaluate(s_mid)
    for o in p.objects:
        util = sm.friction_utilisation(o, pts.kappa, pts.dkappa, np.sqrt(x_mid), a[:-1], p.g)
        assert np.max(util) <= 1 + MIDPOINT_TOL, (o.name, float(np.max(util)))


# ---------------------------------------------------------------------------
# Boundary conditions
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_v_start_and_v_end_are_honoured(backend):
    p = make(Sine(0.2, 4.19, 3.0), [obj(0.05, 0.1, 0.3)], v_start=0.4, v_end=0.3)
    result = plan(p, backend)
    assert result.v[0] == pytest.approx(0.4, abs=1e-9)
    assert result.v[-1] == pytest.approx(0.3, abs=1e-6)
    # starting faster than from rest can only help
    slower = plan(p, backend, v_start=0.0, v_end=0.0)
    assert result.traversal_time < slower.traversal_time


@pytest.mark.parametrize("backend", BACKENDS)
def test_closed_course_profile_is_periodic_and_maximal(backend):
    p = load_problem("problems/paper_round.toml")
    result = plan(p, backend)
    assert result.periodic
    assert result.v[0] == pytest.approx(result.v[-1], rel=1e-9)
    # A lap entered faster than the periodic seam speed cannot close on itself.
    v_seam = result.v[0]
    with pytest.raises(InfeasibleError):
        plan(p, "toppra", v_start=v_seam * 1.01, v_end=v_seam * 1.01)
    # The periodic lap is no slower than any lap from and to a slower seam speed.
    slower = plan(p, "toppra", v_start=0.8 * v_seam, v_end=0.8 * v_seam)
    assert result.traversal_time <= slower.traversal_time * (1 + 1e-3)


# ---------------------------------------------------------------------------
# Backends agree
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("path", PROBLEMS, ids=[p.stem for p in PROBLEMS])
def test_backends_agree_on_bundled_problems(path):
    p = load_problem(path)
    a = plan(p, "toppra")
    b = plan(p, "casadi")
    assert a.traversal_time == pytest.approx(b.traversal_time, rel=5e-3)
    # exact cones cannot be slower than the inscribed polygons on the same grid
    assert b.traversal_time <= a.traversal_time * (1 + 1e-6)


def test_backends_agree_on_random_problems():
    rng = np.random.default_rng(11)
    for _ in range(6):
        pts = np.cumsum(rng.uniform([0.5, -0.8], [1.5, 0.8], size=(5, 2)), axis=0)
        objects = [
            obj(*rng.uniform(-0.15, 0.15, 2), mu=rng.uniform(0.1, 0.6), name=f"o{j}")
            for j in range(rng.integers(1, 4))
        ]
        robot = Robot(0.35, rng.uniform(0.5, 1.5), max_wheel_accel=rng.uniform(0.5, 3.0))
        p = make(Waypoints(np.vstack([[0, 0], pts])), objects, robot)
        a, b = plan(p, "toppra"), plan(p, "casadi")
        assert a.traversal_time == pytest.approx(b.traversal_time, rel=5e-3)


# ---------------------------------------------------------------------------
# Infeasible problems
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_v_start_that_cannot_be_braked_raises(backend):
    p = make(Line(1.0), [obj(0.1, 0.0, 0.3)], v_start=3.0, v_end=0.0)
    with pytest.raises(InfeasibleError) as info:
        plan(p, backend)
    # 3 m/s cannot be braked at mu g = 2.94 m/s^2 within 1 m: fastest start is sqrt(2 a L)
    msg = str(info.value)
    assert "v_start" in msg and "s =" in msg
    assert info.value.constraint is not None and info.value.constraint.startswith("friction")


@pytest.mark.parametrize("backend", BACKENDS)
def test_v_end_above_speed_limit_raises(backend):
    p = make(Line(1.0), [obj()], Robot(0.3, 1.0, max_speed=0.5), v_end=0.8)
    with pytest.raises(InfeasibleError, match="v_end"):
        plan(p, backend)


def test_cli_exit_codes_and_no_output_on_infeasible(tmp_path, write_problem):
    text = open("problems/paper_sine.toml").read().replace("v_start = 0.0", "v_start = 5.0")
    path = write_problem(text)
    csv, png = tmp_path / "o.csv", tmp_path / "o.png"
    assert main(["plan", str(path), "--csv", str(csv), "--plot", str(png)]) == 3
    assert not csv.exists() and not png.exists()
    assert main(["plan", "problems/paper_sine.toml", "--csv", str(tmp_path / "no" / "x.csv")]) == 2


def test_cli_plan_writes_csv_with_required_columns(tmp_path):
    csv, png = tmp_path / "out.csv", tmp_path / "out.png"
    assert (
        main(
            [
                "plan",
                "problems/warehouse_waypoints.toml",
                "--csv",
                str(csv),
                "--plot",
                str(png),
                "--backend",
                "casadi",
            ]
        )
        == 0
    )
    header = csv.read_text().splitlines()[0].split(",")
    base = "t_s,s_m,x_m,y_m,theta_rad,kappa_radpm,v_mps,a_mps2,omega_radps,v_left_mps,v_right_mps"
    assert header[:11] == base.split(",")
    assert header[11:13] == ["slip_util_tote", "slip_util_cup"]
    data = np.genfromtxt(csv, delimiter=",", skip_header=1, usecols=range(11))
    result = plan(load_problem("problems/warehouse_waypoints.toml"), "casadi")
    np.testing.assert_allclose(data[:, 0], result.t, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(data[:, 6], result.v, rtol=1e-6, atol=1e-9)
    # wheel speeds consistent with v and omega (Eq. 22)
    np.testing.assert_allclose((data[:, 9] + data[:, 10]) / 2, data[:, 6], atol=1e-6)
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


def test_casadi_warm_start_reaches_the_same_optimum_faster():
    p = load_problem("problems/paper_sine.toml")
    cold = plan(p, "casadi")
    seeded = plan(p, "casadi", warm_start=plan(p, "toppra"))
    again = plan(p, "casadi", warm_start=cold)  # same grid: its multipliers are reused too
    for r in (seeded, again):
        assert r.traversal_time == pytest.approx(cold.traversal_time, rel=1e-6)
    assert again.solution.iterations < cold.solution.iterations


@pytest.mark.parametrize(
    "kwargs,key",
    [
        ({"grid_step": float("nan")}, "plan.grid_step"),
        ({"grid_step": -0.01}, "plan.grid_step"),
        ({"grid_points": 1}, "plan.grid_points"),
        ({"grid_points": 10.5}, "plan.grid_points"),
        ({"grid_tolerance": 0.0}, "plan.grid_tolerance"),
        ({"backend": "gurobi"}, "backend"),
        ({"v_start": float("inf")}, "plan.v_start"),
        ({"friction_margin": 0.5}, "plan.friction_margin"),
    ],
)
def test_plan_api_rejects_bad_options(kwargs, key):
    from slipplan.errors import ProblemError

    p = make(Line(1.0), [obj()])
    with pytest.raises(ProblemError, match=key):
        plan(p, **kwargs)


def test_cli_failed_write_is_one_line_exit_2(tmp_path, capsys, monkeypatch):
    # A full disk (or any OSError while writing) is reported, not a traceback.
    import slipplan.outputs

    real_write = slipplan.outputs.os.replace

    def full_disk(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(slipplan.outputs.os, "replace", full_disk)
    code = main(["plan", "problems/paper_sec62.toml", "--csv", str(tmp_path / "o.csv")])
    monkeypatch.setattr(slipplan.outputs.os, "replace", real_write)
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left" in err
    assert list(tmp_path.iterdir()) == []  # the temporary file was removed too
