"""The native backend against CasADi's exact optimum, closed forms, TOPP-RA's errors.

The random problems use coarse uniform grids (60 to 120 points) to keep CasADi's
share of the run short. On such grids TOPP-RA's greedy forward step is often not the
optimum of the discretised problem (see :mod:`slipplan.planning.native_kernel`); the
native backend then certifies a lower bound of the optimum and solves the problem
exactly (:mod:`slipplan.planning.native_polish`). Every plan must agree with CasADi's
within its certified gap (the default 1e-5, and 1e-6 asked for) plus IPOPT's
tolerance, and CasADi's optimum must never beat the certified lower bound.

``SLIPPLAN_NATIVE_CASES`` sets the number of seeded random problems (default 200), drawn
by ``tests/random_problems.py``. Plans here skip the interior check (``check_interior =
False``): they compare the backends' optima of one discretisation.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import PROBLEMS
from random_problems import COURSE_KINDS, random_problem

from slipplan.course import (
    Arc,
    ArcSegment,
    ClothoidSegment,
    Line,
    LineSegment,
    Segments,
)
from slipplan.errors import InfeasibleError
from slipplan.planning import plan as _plan
from slipplan.planning.diagnose import max_speed_at
from slipplan.planning.discretisation import discretise
from slipplan.planning.result import max_violation
from slipplan.problem import PlanSettings, Problem, load_problem
from slipplan.robot import CarriedObject, Robot

G = 9.81
#: Agreement wanted with CasADi's optimum of the same transcription (relative time).
AGREEMENT = 5e-4
#: The native backend's default certified gap to the optimum (``optimality_gap``).
GAP = 1e-5
#: A tighter gap every random problem is also solved to.
TIGHT_GAP = 1e-6
#: Relative traversal-time accuracy of IPOPT at the CasADi backend's tolerances
#: (measured spread on problems where the greedy profile is provably optimal: 3e-8).
SOLVER_RTOL = 1e-6
#: Largest constraint utilisation accepted at the grid points (the kernel's slack is
#: about 1e-12; build_plan itself refuses above 1 + 1e-4).
UTILISATION_TOL = 1e-9
N_CASES = int(os.environ.get("SLIPPLAN_NATIVE_CASES", "200"))


def plan(*args, **kw):
    """:func:`slipplan.plan` on the discretised problem itself, ``check_interior=False``:
    this file compares backends on one discretisation, and each backend's own interior
    tightening (tests/test_random_problems.py checks it) would make them differ."""
    return _plan(*args, check_interior=False, **kw)


def make(course, objects, robot=None, **plan_kw) -> Problem:
    robot = robot or Robot(tread=0.3, max_wheel_speed=50.0)
    return Problem(course=course, robot=robot, objects=tuple(objects), plan=PlanSettings(**plan_kw))


def obj(px=0.1, py=0.05, mu=0.3, name="cup", **kw):
    return CarriedObject(name=name, position=(px, py), mu_static=mu, **kw)


def worst_utilisation(result) -> float:
    """Largest utilisation of any constraint at any stage end of a plan, recomputed."""
    x = result.v**2
    u = np.diff(x) / (2.0 * np.diff(result.s))
    return max_violation(result.discretisation, u, x)[0]


# ---------------------------------------------------------------------------
# Closed forms
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("v_max", [math.inf, 0.9])
def test_straight_line_is_exact_bang_bang(v_max):
    # |u| <= mu g exactly; with the switching point on the grid, the constant-u
    # transcription is exact, so the time is the closed form to rounding.
    L, mu = 3.0, 0.3
    a = mu * G
    robot = Robot(tread=0.3, max_wheel_speed=50.0, max_speed=v_max)
    result = plan(make(Line(L), [obj(0.12, -0.04, mu)], robot), "native", grid_points=301)
    if L < v_max**2 / a:
        expected = 2 * math.sqrt(L / a)
        assert result.traversal_time == pytest.approx(expected, rel=1e-9)
    else:
        # the two switching points are off the grid: first order in the step
        expected = L / v_max + v_max / a
        assert result.traversal_time == pytest.approx(expected, rel=2e-3)
        assert result.traversal_time >= expected * (1 - 1e-12)


@pytest.mark.parametrize("v0,v_max,a_wheel", [(0.0, math.inf, math.inf), (0.3, math.inf, 1.5),
                                               (0.0, 1.1, math.inf)])
def test_max_end_speed_on_a_line_is_the_closed_form(v0, v_max, a_wheel):
    # On a straight line the object feels u alone: from v0 the fastest end speed is
    # sqrt(v0^2 + 2 a L), a = min(mu g, the wheels' limit), capped by the speed limit.
    from slipplan.planning.native_backend import max_end_speed

    L, mu = 2.5, 0.3
    robot = Robot(tread=0.3, max_wheel_speed=50.0, max_speed=v_max, max_wheel_accel=a_wheel)
    disc = discretise(make(Line(L), [obj(0.12, -0.04, mu)], robot, grid_points=201))
    expected = min(math.sqrt(v0**2 + 2 * min(mu * G, a_wheel) * L), v_max)
    assert max_end_speed(disc, v0) == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("path", PROBLEMS, ids=[p.stem for p in PROBLEMS])
def test_max_end_speed_is_toppras_without_its_polygons(path):
    # TOPP-RA's reachable set with inscribed 64-gons can only be smaller: its top lies
    # below the exact one by at most what the polygon gives away (cos(pi/64) of the
    # friction budget, about 0.06 % in speed)
    from slipplan.planning import native_backend, toppra_backend

    problem = load_problem(path)
    disc = discretise(problem, problem.plan.replace(grid_points=200))
    exact = native_backend.max_end_speed(disc, 0.0)
    polygons = toppra_backend.max_end_speed(disc, 0.0)
    assert exact > 0.0
    assert polygons <= exact * (1 + 1e-9)
    assert polygons >= exact * (1 - 1.5e-3)


@pytest.mark.parametrize("radius,px,py", [(1.0, 0.1, 0.05), (-0.8, 0.0, 0.1), (1.5, -0.1, -0.1)])
def test_circle_steady_speed_is_closed_form(radius, px, py):
    mu = 0.3
    d = math.hypot(px, radius - py)
    v_c = math.sqrt(mu * G * radius**2 / d)
    result = plan(make(Arc(radius, 2 * math.pi), [obj(px, py, mu)]), "native")
    mid = (result.s > 0.35 * result.s[-1]) & (result.s < 0.65 * result.s[-1])
    np.testing.assert_allclose(result.v[mid], v_c, rtol=1e-9)


def test_stops_exactly_at_a_curvature_jump():
    course = Segments([LineSegment(1.0), ArcSegment(0.8, 1.2), LineSegment(0.7)])
    result = plan(make(course, [obj(0.1, 0.05, 0.4)]), "native", grid_points=200,
                  curvature_jump="stop")
    assert result.stops == pytest.approx((1.0, 1.0 + 0.8 * 1.2))  # line-arc, arc-line
    idx = [int(np.argmin(np.abs(result.s - s))) for s in result.stops]
    assert np.all(result.v[idx] == 0.0)
    moving = np.ones(len(result.s), dtype=bool)
    moving[[0, -1, *idx]] = False
    assert np.all(result.v[moving] > 0)


# ---------------------------------------------------------------------------
# The kernel's sets against an independent feasibility check
# ---------------------------------------------------------------------------
def _least_utilisation(disc, i: int, x: float) -> float:
    """min over u of the largest utilisation of stage i at x_i = x (brute force).

    Uses the PathConstraints utilisation (the re-check's code), not the kernel; the
    next set is not included. Convex in u: a fine grid refined around its minimum.
    """
    st = disc.start.take(slice(i, i + 1))
    en = disc.end.take(slice(i + 1, i + 2))
    delta = disc.s[i + 1] - disc.s[i]

    def worst(u):
        u = np.atleast_1d(u)
        xs = np.full_like(u, x)
        c0, r0, _ = st.take(np.zeros(len(u), dtype=int)).utilisation(u, xs)
        c1, r1, _ = en.take(np.zeros(len(u), dtype=int)).utilisation(u, xs + 2 * delta * u)
        parts = [p.max(axis=1) for p in (c0, r0, c1, r1) if p.shape[1]]
        return np.max(np.stack(parts), axis=0)

    lo, hi = -50.0, 50.0
    for _ in range(6):
        u = np.linspace(lo, hi, 2001)
        w = worst(u)
        k = int(np.argmin(w))
        lo, hi = u[max(k - 2, 0)], u[min(k + 2, len(u) - 1)]
    return float(worst(np.array([0.5 * (lo + hi)]))[0])


def test_free_stage_sets_are_tight_against_brute_force():
    # With a free end (no next-set bound binding), hi_i is the stage's largest
    # admissible x: feasible at hi_i, infeasible just above it.
    from slipplan.planning import native_kernel as nk
    from slipplan.planning.native_backend import kernel_arrays

    p = load_problem("problems/paper_sine.toml")
    cup = CarriedObject(name="cup", position=(-0.08, -0.06), mu_static=0.03)
    disc = discretise(p.replace(objects=p.objects + (cup,)).with_plan(grid_points=401))
    bands, x_cap, deltas = kernel_arrays(disc)
    count = np.zeros(1, dtype=np.int64)
    checked = 0
    for i in range(0, disc.n_stages, 13):
        inv2d = 0.5 / deltas[i]
        lo, hi = nk._stage_set(bands, i, x_cap[i], 0.0, np.inf, inv2d, count)
        assert lo == 0.0
        assert _least_utilisation(disc, i, hi) <= 1 + 1e-9
        if hi < disc.v2_upper[i]:
            assert _least_utilisation(disc, i, hi * (1 + 1e-6)) > 1 + 1e-8
            checked += 1
    assert checked > 10


def test_controllable_sets_contain_the_casadi_optimum():
    # The exact optimum must lie in the exact controllable sets (to the solvers'
    # tolerances), and the native profile never below CasADi's by more than that.
    p = load_problem("problems/paper_sec62.toml")
    n = plan(p, "native")
    c = plan(p, "casadi")
    K = n.solution.controllable_sets
    xc = c.v**2
    scale = float(np.max(xc))
    assert np.all(xc <= K[:, 1] + 1e-6 * scale)
    assert np.all(xc >= K[:, 0] - 1e-6 * scale)


# ---------------------------------------------------------------------------
# Agreement with CasADi
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("path", PROBLEMS, ids=[p.stem for p in PROBLEMS])
def test_agrees_with_casadi_on_bundled_problems(path):
    p = load_problem(path)
    n = plan(p, "native")
    c = plan(p, "casadi")
    assert abs(n.traversal_time - c.traversal_time) <= AGREEMENT * c.traversal_time
    assert n.solution.certified_gap <= GAP
    assert c.traversal_time >= n.solution.lower_bound * (1 - SOLVER_RTOL)
    assert worst_utilisation(n) <= 1 + UTILISATION_TOL
    if n.periodic:
        assert n.v[0] == pytest.approx(n.v[-1], rel=1e-12)


def test_benchmark_problem_agrees_within_two_hundredths_of_a_percent():
    p = load_problem("problems/paper_sine.toml")
    cup = CarriedObject(name="cup", position=(-0.08, -0.06), mu_static=0.03)
    p = p.replace(objects=p.objects + (cup,))
    n = plan(p, "native", grid_points=1001)
    c = plan(p, "casadi", grid_points=1001)
    assert abs(n.traversal_time - c.traversal_time) <= 2e-4 * c.traversal_time
    # exact cones are never slower than TOPP-RA's inscribed polygons on the same grid
    t = plan(p, "toppra", grid_points=1001)
    assert n.traversal_time <= t.traversal_time * (1 + 1e-9)


def test_periodic_lap_is_closed_and_maximal():
    p = load_problem("problems/paper_round.toml")
    # TOPP-RA's lap (the greedy profile, uncertified) starts at the largest seam speed
    greedy = plan(p, "native", optimality_gap=math.inf)
    assert greedy.periodic
    v_seam = greedy.v[0]
    assert greedy.v[-1] == pytest.approx(v_seam, rel=1e-12)
    # A lap entered 0.1 % faster than the seam speed cannot close on itself.
    with pytest.raises(InfeasibleError):
        plan(p, "native", v_start=v_seam * 1.001, v_end=v_seam * 1.001)
    # The optimal lap, planned as an open course between its own seam speeds, is the
    # same lap (the open problem is the periodic one with the seam fixed): both are
    # certified within 1e-6 of their optima, which are equal.
    result = plan(p, "native")
    assert result.v[-1] == pytest.approx(result.v[0], rel=1e-12)
    same = plan(p, "native", v_start=result.v[0], v_end=result.v[0])
    assert same.traversal_time == pytest.approx(result.traversal_time, rel=2 * GAP)
    assert result.traversal_time <= greedy.traversal_time


# ---------------------------------------------------------------------------
# Seeded random problems (tests/random_problems.py)
# ---------------------------------------------------------------------------
def _features(problem: Problem) -> set[str]:
    out = {f"objects={len(problem.objects)}"}
    for o in problem.objects:
        if o.region is not None:
            out.add("region")
        if o.can_tip:
            out.add("tipping:disc" if o.footprint_radius is not None else "tipping:rectangle")
        if o.has_footprint:
            out.add("rotation")
    if math.isfinite(problem.robot.max_wheel_accel):
        out.add("max_wheel_accel")
    if math.isfinite(problem.robot.max_speed):
        out.add("max_speed")
    return out


def test_random_problems_cover_every_feature():
    kinds, feats = set(), set()
    for seed in range(N_CASES):
        problem, _, kind = random_problem(seed)
        kinds.add(kind)
        feats |= _features(problem)
    assert kinds == set(COURSE_KINDS)
    wanted = {f"objects={n}" for n in (1, 2, 3, 4)} | {
        "region", "tipping:disc", "tipping:rectangle", "rotation", "max_wheel_accel", "max_speed"
    }
    assert wanted <= feats


def _masked(message: str) -> str:
    """An error message with its numbers replaced, to compare wording across backends."""
    return re.sub(r"[-+]?\d+(\.\d+)?(e[-+]?\d+)?", "#", message)


@pytest.mark.parametrize("seed", range(N_CASES))
def test_agrees_with_casadi_on_random_problem(seed):
    problem, options, _ = random_problem(seed)
    try:
        native = plan(problem, "native", **options)
    except InfeasibleError as err:
        # then TOPP-RA finds it infeasible too, and says so in the same words
        with pytest.raises(InfeasibleError) as ref:
            plan(problem, "toppra", **options)
        assert err.constraint == ref.value.constraint
        assert err.s == pytest.approx(ref.value.s, abs=1e-9)
        assert _masked(str(err)) == _masked(str(ref.value))
        return
    casadi = plan(problem, "casadi", **options)
    assert native.periodic == casadi.periodic == problem.course.closed
    T_opt = casadi.traversal_time
    tight = plan(problem, "native", optimality_gap=TIGHT_GAP, **options)
    for result, gap in ((native, GAP), (tight, TIGHT_GAP)):
        sol = result.solution
        T = result.traversal_time
        rel = (T - T_opt) / T_opt
        assert sol.status == "optimal" and sol.certified_gap <= gap
        # the certificate is a lower bound of the optimum: IPOPT's cannot beat it
        assert T_opt >= sol.lower_bound * (1 - SOLVER_RTOL), (T_opt, sol.lower_bound)
        # so the plan is within the certified gap of CasADi, and never faster than it
        assert -SOLVER_RTOL <= rel <= sol.certified_gap + SOLVER_RTOL, (rel, sol)
        assert abs(rel) <= AGREEMENT
        if sol.greedy_conflicts == 0 and not result.periodic:
            # the lattice property holds along the profile: the greedy profile is optimal
            assert sol.certified_gap == 0.0 and not sol.polished
        # the returned profile is never slower than the greedy one it started from
        assert T <= sol.greedy_time * (1 + 1e-12)
        assert worst_utilisation(result) <= 1 + UTILISATION_TOL
        if result.periodic:
            assert result.v[0] == pytest.approx(result.v[-1], rel=1e-12)


def test_random_problems_exercise_the_exact_solve():
    # The barrier solve must have run on open courses from rest, open courses with given
    # end speeds (the start point's special case) and periodic laps, and the envelope's
    # certificate alone (no solve) must have sufficed somewhere with conflicts, or the
    # agreement tests above would not test them.
    seen = set()
    for seed in range(N_CASES):
        problem, options, _ = random_problem(seed)
        try:
            sol = plan(problem, "native", optimality_gap=TIGHT_GAP, **options).solution
        except InfeasibleError:
            continue
        ends = problem.plan.v_start or problem.plan.v_end
        if sol.polished:
            seen.add("periodic" if problem.course.closed else ("ends" if ends else "rest"))
        elif sol.greedy_conflicts and sol.certified_gap > 0:
            seen.add("envelope")
    assert seen == {"periodic", "ends", "rest", "envelope"}


def test_optimality_gap_option():
    # A closed course where the greedy lap stops where the curvature falls steeply
    # within one stage; the optimum is a slower seam (found by the seeded search).
    seed = next(s for s in range(N_CASES) if _greedy_gap(s) > 0.05)
    problem, options, _ = random_problem(seed)
    greedy = plan(problem, "native", optimality_gap=math.inf, **options)
    exact = plan(problem, "native", **options)
    loose = plan(problem, "native", optimality_gap=1e-2, **options)
    assert not greedy.solution.polished and greedy.solution.newton_steps == 0
    assert greedy.traversal_time == pytest.approx(exact.solution.greedy_time, rel=1e-15)
    assert exact.traversal_time < greedy.traversal_time * (1 - 0.05)
    assert loose.solution.certified_gap <= 1e-2
    assert exact.traversal_time * (1 - GAP) <= loose.traversal_time
    assert loose.solution.newton_steps < exact.solution.newton_steps


def _greedy_gap(seed: int) -> float:
    problem, options, _ = random_problem(seed)
    try:
        sol = plan(problem, "native", **options).solution
    except InfeasibleError:
        return 0.0
    return sol.greedy_time / sol.lower_bound - 1.0


@pytest.mark.parametrize("kernel", ["compiled", "interpreted"])
def test_tridiagonal_solvers_against_dense_solves(kernel):
    from slipplan.planning import native_backend

    nk = native_backend.kernel_module(1, 1, False, kernel)
    rng = np.random.default_rng(3)
    for n in (2, 3, 17):
        d = rng.uniform(2.5, 4.0, n)
        e = rng.uniform(-1.0, 1.0, n)
        b = rng.normal(size=n)
        x = np.empty(n)
        T = np.diag(d) + np.diag(e[:-1], 1) + np.diag(e[:-1], -1)
        nk.solve_tridiagonal(d, e[: n - 1], b, x)
        np.testing.assert_allclose(x, np.linalg.solve(T, b), rtol=1e-12)
        if n > 2:  # cyclic: e[n-1] couples the last row and the first
            T[0, -1] = T[-1, 0] = e[-1]
            nk.solve_cyclic(d, e, b, x)
            np.testing.assert_allclose(x, np.linalg.solve(T, b), rtol=1e-12)


def test_stage_balls_are_the_utilisations():
    # |P x_i + Q x_{i+1}| is each constraint's utilisation at u = (x_{i+1} - x_i)/(2 Delta)
    from slipplan.planning.native_polish import stage_balls
    from slipplan.planning.result import stage_utilisation

    problem, options, _ = next(
        random_problem(s) for s in range(N_CASES)
        if any(o.can_tip or o.has_footprint for o in random_problem(s)[0].objects)
    )
    disc = discretise(problem.with_plan(**options))
    P, Q = stage_balls(disc)
    rng = np.random.default_rng(5)
    x = rng.uniform(0.0, 1.0, disc.n_stages + 1) * disc.v2_upper
    u = np.diff(x) / (2 * disc.deltas)
    (c0, r0, _), (c1, r1, _) = stage_utilisation(disc, u, x)
    util = np.linalg.norm(P * x[:-1, None, None] + Q * x[1:, None, None], axis=-1)
    assert r0.shape[1] > 0
    np.testing.assert_allclose(util, np.concatenate([c0, c1, r0, r1], axis=1), rtol=1e-9,
                               atol=1e-12)


# ---------------------------------------------------------------------------
# Infeasible problems: the same errors as TOPP-RA
# ---------------------------------------------------------------------------
def _both(problem, **options):
    errors = []
    for backend in ("native", "toppra"):
        with pytest.raises(InfeasibleError) as info:
            plan(problem, backend, **options)
        errors.append(info.value)
    return errors


def test_v_start_too_fast_names_the_place_and_constraint():
    # 2.5 m/s is below the wheel limit at s = 0 but cannot be braked within 1 m
    p = make(Line(1.0), [obj(0.1, 0.0, 0.3)], v_start=2.5, v_end=0.0)
    native, toppra = _both(p)
    assert native.constraint == toppra.constraint == "friction:cup"
    assert native.s == toppra.s == pytest.approx(1.0)
    assert _masked(str(native)) == _masked(str(toppra))
    # the fastest start that can stop within L at mu g is sqrt(2 mu g L)
    fastest = float(re.search(r"the fastest start .* is ([\d.]+) m/s", str(native)).group(1))
    assert fastest == pytest.approx(math.sqrt(2 * 0.3 * G * 1.0), rel=1e-3)


def test_braking_failure_inside_the_course_is_located():
    # Into a tight arc too fast: 0.1 m of braking at mu g from 1.4 m/s leaves 1.17 m/s
    # at the arc, whose friction limit is sqrt(mu g R) = 0.94 m/s; braking as hard as
    # friction allows fails on the way in.
    course = Segments(
        [LineSegment(0.05), ClothoidSegment(0.05, 1 / 0.3), ArcSegment(0.3, 1.0),
         ClothoidSegment(0.1, 0.0), LineSegment(0.5)]
    )
    p = make(course, [obj(0.0, 0.0, 0.3)], v_start=1.4, v_end=0.0)
    disc = discretise(p)
    assert 1.4 < max_speed_at(disc, 0)[0]  # v_start itself is allowed at s = 0
    native, toppra = _both(p)
    assert native.constraint == toppra.constraint
    assert native.constraint.startswith("friction")
    assert 0.0 < native.s < 0.1 + 0.3
    assert native.s == pytest.approx(toppra.s, abs=0.02)
    assert _masked(str(native)) == _masked(str(toppra))


def test_v_start_too_slow_for_v_end():
    # From rest, 1 m at mu g = 2.94 m/s^2 reaches at most 2.42 m/s.
    p = make(Line(1.0), [obj(0.1, 0.0, 0.3)], v_start=0.0, v_end=2.6)
    native, toppra = _both(p)
    assert native.constraint == toppra.constraint == "v_end"
    assert native.s == toppra.s == pytest.approx(1.0)
    assert _masked(str(native)) == _masked(str(toppra))


def test_v_end_unreachable_after_a_stop_gives_an_empty_set():
    # The robot must stop at the curvature jump 0.2 m before the end and cannot reach
    # v_end = 1.5 m/s from there: the controllable sets become empty at the stop.
    course = Segments([LineSegment(1.0), ArcSegment(1.0, 0.2)])
    p = make(course, [obj(0.1, 0.05, 0.3)], v_start=0.0, v_end=1.5, curvature_jump="stop")
    disc = discretise(p.with_plan(grid_points=120))
    assert 1.5 < max_speed_at(disc, disc.n_stages)[0]
    native, toppra = _both(p, grid_points=120)
    assert "no speed profile can end at v_end" in str(native)
    assert native.constraint == toppra.constraint
    assert native.s == toppra.s
    assert native.s == pytest.approx(1.0, abs=0.02)
    assert _masked(str(native)) == _masked(str(toppra))


# ---------------------------------------------------------------------------
# Packaging
# ---------------------------------------------------------------------------
def test_import_slipplan_does_not_import_numba():
    # A one-shot plan runs the kernel interpreted: numba's start-up would cost more.
    env = {k: v for k, v in os.environ.items() if k != "SLIPPLAN_NATIVE_KERNEL"}
    code = (
        "import sys, slipplan; assert 'numba' not in sys.modules; "
        "r = slipplan.plan(slipplan.load_problem('problems/paper_sec62.toml'), 'native'); "
        "assert r.solution.kernel == 'interpreted'; "
        "assert 'numba' not in sys.modules and 'toppra' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True, env=env)
    # asked for, the compiled kernel is used, and still without toppra
    code = (
        "import sys, slipplan; "
        "r = slipplan.plan(slipplan.load_problem('problems/paper_sec62.toml'), 'native'); "
        "assert r.solution.kernel == 'compiled'; "
        "assert 'numba' in sys.modules and 'toppra' not in sys.modules"
    )
    subprocess.run(
        [sys.executable, "-c", code], check=True, env=dict(env, SLIPPLAN_NATIVE_KERNEL="compiled")
    )


def test_a_one_shot_plan_compiles_only_a_costly_exact_solve():
    # Four objects at 1000 stages: the passes are cheap interpreted, the barrier solve
    # (about 40 Newton steps over 16 constraints per stage) is not. One solve (the
    # interior check's second solve would find the kernel compiled by then).
    env = {k: v for k, v in os.environ.items() if k != "SLIPPLAN_NATIVE_KERNEL"}
    code = (
        "import sys; sys.path.insert(0, 'benchmarks'); import slipplan; "
        "from bench_plan import sine_problem; "
        "r = slipplan.plan(sine_problem(4), grid_points=1001, optimality_gap=1e-6, "
        "check_interior=False).solution; "
        "assert r.polished, r; "
        "assert (r.kernel, r.solve_kernel) == ('interpreted', 'compiled'), r"
    )
    subprocess.run([sys.executable, "-c", code], check=True, env=env)


@pytest.mark.parametrize("name", ["paper_sec62", "paper_round", "delivery_box_bottle"])
def test_interpreted_and_compiled_kernels_give_the_same_plan(name):
    p = load_problem(f"problems/{name}.toml")
    plans = {}
    for mode in ("interpreted", "compiled"):
        plans[mode] = plan(p, "native", kernel=mode)
        assert plans[mode].solution.kernel == mode
    a, b = plans["interpreted"], plans["compiled"]
    np.testing.assert_allclose(a.v, b.v, rtol=1e-12, atol=1e-12)
    assert a.traversal_time == pytest.approx(b.traversal_time, rel=1e-13)
    assert a.solution.greedy_conflicts == b.solution.greedy_conflicts


def test_kernel_is_chosen_by_the_file_then_the_environment(tmp_path, monkeypatch):
    text = open("problems/paper_sec62.toml").read()
    path = tmp_path / "p.toml"
    path.write_text(text + '\n[plan.native]\nkernel = "interpreted"\n')
    monkeypatch.setenv("SLIPPLAN_NATIVE_KERNEL", "compiled")
    assert plan(load_problem(path)).solution.kernel == "interpreted"  # the file wins
    assert plan(load_problem("problems/paper_sec62.toml")).solution.kernel == "compiled"


def test_bad_kernel_choice_is_refused(monkeypatch, tmp_path):
    from slipplan.errors import ProblemError

    with pytest.raises(ProblemError, match=r"plan\.native\.kernel.*'fast'"):
        plan(make(Line(1.0), [obj()]), "native", kernel="fast")
    path = tmp_path / "p.toml"
    path.write_text(open("problems/paper_sec62.toml").read() + '\n[plan.native]\nkernl = 1\n')
    with pytest.raises(ProblemError, match=r"did you mean 'kernel'"):
        load_problem(path)
    monkeypatch.setenv("SLIPPLAN_NATIVE_KERNEL", "fast")
    with pytest.raises(ProblemError, match="SLIPPLAN_NATIVE_KERNEL"):
        plan(make(Line(1.0), [obj()]), "native")
