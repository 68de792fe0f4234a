"""Replanning in the loop (issue 12, item 2): the ``replan`` controller.

The replanner's profiles against closed forms (a straight line, one object at the
reference point: bang-bang at mu g under a speed cap; a start too fast to brake from; a
window; the friction scale), its profile from rest against the tracked plan it replans,
the checks of ``replan_period`` (API and command line), and closed-loop runs on a short
corner: why a profile replanned below the plan stays below it (so that a disturbance
that only slows the robot, a hold or a servo saturation that ends before the braking,
costs ``replan`` what it costs ``plan``), a servo saturation that lasts into the braking
for the bend, measured online by ``replan`` (which keeps the load where ``plan`` loses a
cup, over a few saturation levels and start times; the servo evidence against its closed
form; a profile braking within a lower wheel limit; an undisturbed run unchanged; on a
made-up chicane, a profile clipped after the servo recovered braked for within what the
load holds; on the waiter tray, a braking request beyond a saturation that no longer
freezes the turn), a hold that makes a cup creep without being taken for low friction,
and trays whose friction is 20 % and 30 % lower than the file says (10 %: a strict
xfail, the first creep is in the bend); one cup 20 % more slippery (a wet glass),
learned per object (``replan_learn_scope = "object"``) against a blanket margin of 1.25,
on the corner and on an S-bend, and the price of learning per object on a tray wet for
both. Everything here takes about 80 s on the shared 2-core machine (``-n 0``; the servo
tests about 30 s of it, the chicane's about 10 s, the waiter tray's about 7 s), most of
it the tracked plans (1.5-3.5 s each) and the runs (1-2 s each).
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from conftest import ROOT

from slipplan.errors import ProblemError
from slipplan.planning import plan
from slipplan.problem import load_problem, parse_problem
from slipplan.tracking import simulate, tracked_plans
from slipplan.tracking.replan import ReplanCommand, Replanner

LINE = """
name = "replan-line"
[course]
type = "line"
length = {length}
[robot]
tread = 0.3
max_wheel_speed = 10.0
max_speed = {vmax}
[[objects]]
name = "block"
position = [0.0, 0.0]
mu_static = {mu}
"""

#: A short corner (0.8 m straight, clothoid, arc of 0.4 m, clothoid, 0.8 m straight)
#: with two cups; the wheels' acceleration limit is above the cups' friction at the
#: file's mu and at 80 % of it, so that a slippery tray first shows on the straight.
CORNER = ROOT / "notebooks" / "replan_corner.toml"


def _line(length=2.0, vmax=0.5, mu=0.05):
    return parse_problem(tomllib.loads(LINE.format(length=length, vmax=vmax, mu=mu)), "line")


def _bang_bang_time(d: float, v0: float, a: float, vmax: float) -> float:
    """Fastest time over d (m) from v0 (m/s) to rest at |accel| <= a, speed <= vmax."""
    peak = math.sqrt(0.5 * (2.0 * a * d + v0 * v0))
    if peak <= vmax:
        return (peak - v0) / a + peak / a
    d_up = (vmax**2 - v0**2) / (2 * a)
    d_down = vmax**2 / (2 * a)
    return (vmax - v0) / a + (d - d_up - d_down) / vmax + vmax / a


@pytest.fixture(scope="module")
def line_replanner():
    problem = _line()
    nominal = plan(problem, "native", grid_points=4001)
    return problem, nominal, Replanner(nominal.discretisation)


@pytest.mark.parametrize(
    "sigma, v0, scale",
    [(0.0, 0.0, 1.0), (0.3, 0.2, 1.0), (0.7337, 0.45, 1.0), (0.5, 0.1, 0.5), (1.2, 0.0, 0.8)],
)
def test_replanned_profile_is_the_closed_form_bang_bang(line_replanner, sigma, v0, scale):
    problem, _, rp = line_replanner
    a = scale * 0.05 * problem.g
    prof = rp(sigma, v0, scale=scale)
    assert prof.s[0] == pytest.approx(sigma, abs=1e-12) and prof.s[-1] == 2.0
    assert prof.v[0] == pytest.approx(v0, abs=1e-9) and prof.v[-1] == 0.0
    assert not prof.clipped
    assert np.all(np.abs(prof.a) <= a * (1 + 1e-9))
    expected = _bang_bang_time(2.0 - sigma, v0, a, 0.5)
    assert prof.traversal_time == pytest.approx(expected, rel=2e-3)


def test_a_start_too_fast_to_brake_from_starts_at_the_bound(line_replanner):
    problem, _, rp = line_replanner
    a = 0.05 * problem.g
    sigma = 1.9  # 0.1 m to the end: the braking bound is sqrt(2 a 0.1) = 0.313 m/s
    prof = rp(sigma, 0.45)
    assert prof.clipped
    assert prof.v[0] == pytest.approx(math.sqrt(2 * a * 0.1), rel=1e-6)
    assert prof.v[-1] == 0.0


def test_a_window_ends_at_rest_at_its_end(line_replanner):
    problem, _, rp = line_replanner
    a = 0.05 * problem.g
    prof = rp(0.2, 0.3, window=0.5)
    assert prof.s[-1] == pytest.approx(0.7, abs=1e-3) and prof.v[-1] == 0.0
    assert prof.traversal_time == pytest.approx(_bang_bang_time(0.5, 0.3, a, 0.5), rel=3e-3)


def test_replanning_from_rest_is_the_plan(line_replanner):
    _, nominal, rp = line_replanner
    prof = rp(0.0, 0.0)
    assert prof.traversal_time == pytest.approx(nominal.traversal_time, rel=1e-9)
    np.testing.assert_allclose(prof.v, nominal.v, atol=1e-9)


def test_a_profile_with_a_lower_wheel_limit_brakes_within_it_only(line_replanner):
    """On a straight with the wheels' limit binding (0.3 m/s^2, under mu g = 0.49), a
    wheel scale of 0.5 brakes at 0.15 m/s^2 and still speeds up at 0.3 (the closed form:
    up at a1, down at a2, under the speed cap); at scale 1 the plain bang-bang."""
    problem, _, _ = line_replanner
    wheels = problem.with_robot(max_wheel_accel=0.3)
    rp = Replanner(plan(wheels, "native", grid_points=2001).discretisation)
    assert rp.has_wheel_limit

    def up_down_time(d, v0, a1, a2, vmax):
        peak = math.sqrt((2 * a1 * a2 * d + a2 * v0 * v0) / (a1 + a2))
        if peak <= vmax:
            return (peak - v0) / a1 + peak / a2
        cruise = d - (vmax**2 - v0**2) / (2 * a1) - vmax**2 / (2 * a2)
        return (vmax - v0) / a1 + cruise / vmax + vmax / a2

    for sigma, v0 in ((0.0, 0.0), (0.4, 0.2), (1.5, 0.3)):
        for wheel in (1.0, 0.5):
            prof = rp(sigma, v0, wheel=wheel)
            assert prof.wheel_scale == wheel and not prof.clipped
            assert np.max(prof.a) == pytest.approx(0.3, rel=1e-9)
            assert np.min(prof.a) == pytest.approx(-0.3 * wheel, rel=1e-9)
            want = up_down_time(2.0 - sigma, v0, 0.3, 0.3 * wheel, 0.5)
            assert prof.traversal_time == pytest.approx(want, rel=2e-3)


def test_the_servo_evidence_finds_the_saturation_that_explains_a_response():
    """A wheel's response to a held command, simulated by 1 ms steps of a servo that
    saturates at a_true (the simulator's), read against the model (tau = 50 ms, a =
    1.0 m/s^2): a servo saturated below the model's within the period (throughout or for
    part of it) gives back a_true; a response the model predicts (a command it meets,
    or a servo saturated above the command's peak) is no saturation, and its peak
    acceleration ``min(|c - v0| / tau, a)`` a lower bound."""
    from slipplan.tracking.actuation import servo_evidence, servo_step

    tau, h, model = 0.05, 0.01, 1.0
    rng = np.random.default_rng(3)
    for _ in range(200):
        v0 = rng.uniform(0.0, 0.8)
        cmd = v0 + rng.choice([-1, 1]) * rng.uniform(0.0005, 0.1)
        a_true = rng.uniform(0.05, 1.0)
        v1 = v0
        for _ in range(10):
            v1 = servo_step(v1, cmd, h / 10, tau, a_true, math.exp(-h / 10 / tau))
        peak = min(abs(cmd - v0) / tau, model)
        saturated, a = servo_evidence(v0, cmd, v1, h, tau, model)
        model_v1 = servo_step(v0, cmd, h, tau, model, math.exp(-h / tau))
        if abs(v1 - model_v1) <= 0.01 * abs(model_v1 - v0):
            assert not saturated and a == pytest.approx(peak, rel=1e-12)
        else:
            assert saturated and a < peak and a == pytest.approx(a_true, rel=1e-9)


def test_a_bad_servo_learn_value_is_refused_naming_the_key():
    with pytest.raises(ProblemError, match=r"tracking\.replan_servo_learn"):
        _line().with_tracking(controller="replan", replan_servo_learn="maybe")


@pytest.mark.parametrize("period", [0.005, 0.0, -0.1, float("nan")])
def test_a_bad_replan_period_is_refused_naming_the_key(period):
    problem = _line()
    with pytest.raises(ProblemError) as err:
        problem.with_tracking(controller="replan", replan_period=period)
    assert "replan_period" in str(err.value)
    problem.with_tracking(controller="replan", replan_period=0.01)  # one period is fine
    problem.with_tracking(controller="greedy", control_period=0.2)  # not replan's concern


def test_a_bad_learn_scope_is_refused_naming_the_key():
    with pytest.raises(ProblemError, match=r"tracking\.replan_learn_scope.*'load', 'object'"):
        _line().with_tracking(controller="replan", replan_learn_scope="glass")


def test_cli_refuses_a_replan_period_below_the_control_period(tmp_path, capsys):
    from slipplan.cli import main

    path = tmp_path / "line.toml"
    path.write_text(LINE.format(length=2.0, vmax=0.5, mu=0.05))
    code = main(["simulate", str(path), "--controller", "replan", "--replan-period", "0.001"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "tracking.replan_period" in err and "Traceback" not in err


def test_a_closed_course_is_refused_before_planning():
    loop = parse_problem(
        tomllib.loads(
            '[course]\ntype = "waypoints"\nclosed = true\n'
            "points = [[0.0, 0.0], [2.0, 0.0], [2.6, 1.0], [1.5, 2.0], [0.0, 1.5]]\n"
            "[robot]\ntread = 0.3\nmax_wheel_speed = 1.0\n"
            '[[objects]]\nname = "b"\nposition = [0.0, 0.0]\nmu_static = 0.1\n'
        ),
        "loop",
    )
    assert loop.course.closed
    with pytest.raises(ProblemError, match="open courses only"):
        simulate(loop, "replan")


@pytest.fixture(scope="module")
def corner():
    problem = load_problem(CORNER)
    return problem, tracked_plans(problem)


def test_a_profile_replanned_below_the_plan_stays_below_it(corner):
    """Why replanning cannot beat ``plan`` after a disturbance that only slows the robot.

    From any state below the tracked plan (``v <= v_plan(sigma)``) the fastest profile to
    the end never rises above the plan: a time-optimal plan from rest is ``min(F, B)``,
    the trajectory that accelerates at its limit from rest (F) and the one that brakes at
    its limit into the end (B); a trajectory accelerating at the same limit from a lower
    state cannot cross F (both solve ``dx/ds = 2 u_max(s, x)``) and the braking curve B is
    the same for both. Checked here over random states below the plan, to the plan's own
    slack at its grid points: the tracked plan, polished and certified by the native
    backend, stays up to 1e-4 inside the limits (0.79993 m/s under the 0.8 m/s cap), and
    its interior check may have scaled it further inside (``v^2 -> f v^2`` for an excess
    between grid points), while the replanner's greedy pass rides the grid's limits
    exactly: by homogeneity a profile at the grid's limits is at most
    ``1 / sqrt(peak)`` faster than one whose peak grid utilisation is ``peak``.
    """
    from slipplan.planning.result import max_violation

    _, plans = corner
    first = plans.first
    x = first.v**2
    peak = max_violation(first.discretisation, np.diff(x) / (2 * np.diff(first.s)), x)[0]
    slack = 1.0 / math.sqrt(min(peak, 1.0)) - 1.0 + 1e-4
    assert slack < 2e-3  # the plan is at its limits to within a hair
    rp = Replanner(first.discretisation)
    rng = np.random.default_rng(12)
    for sigma, frac in zip(
        rng.uniform(0.0, 0.95 * first.s[-1], 12), rng.uniform(0, 1, 12), strict=True
    ):
        v = frac * float(first.speed_at(sigma))
        prof = rp(float(sigma), v)
        assert prof is not None and not prof.clipped
        assert np.all(prof.v <= first.speed_at(prof.s) * (1 + slack) + 1e-9)


def test_a_lower_wheel_limit_is_kept_in_speeding_up_only_where_the_path_turns(corner):
    """The forward pass's wheel rows (``_scaled_where_turning``) on the corner's tracked
    plan: unchanged where the driven path is straight (the two wheels' accelerations
    within 1 % of each other: ``T |kappa| <= 0.02`` and ``T |kappa'| v^2`` within 2 % of
    the limit, from the path's own curvature), divided by the scale in the bend; the
    other rows untouched."""
    from slipplan.tracking.replan import _scaled_where_turning

    _, plans = corner
    disc = plans.first.discretisation
    out = _scaled_where_turning(disc, 0.5)
    tread = 0.35
    for side, pts in (("start", disc.right), ("end", disc.left)):
        pc, sc = getattr(disc, side), getattr(out, side)
        wheel = [j for j, lab in enumerate(pc.row_label) if lab == "wheel_accel"]
        other = [j for j in range(len(pc.row_label)) if j not in wheel]
        bound = pc.row_bound[wheel[0]]
        straight = (tread * np.abs(pts.kappa) <= 0.02) & (
            tread * np.abs(pts.dkappa) * pc.v2_upper <= 0.02 * bound
        )
        assert straight.any() and (~straight).any()
        ratio = sc.row_accel_coef[:, wheel] / pc.row_accel_coef[:, wheel]
        np.testing.assert_allclose(ratio, np.where(straight, 1.0, 2.0)[:, None] * [1, 1])
        np.testing.assert_array_equal(sc.row_accel_coef[:, other], pc.row_accel_coef[:, other])
        np.testing.assert_array_equal(sc.row_bound, pc.row_bound)


#: A servo that saturates: wheel acceleration capped at this, m/s^2 (the file's: 1.0).
SATURATED = 0.2


def _servo_fault(start: float, duration: float, level: float = SATURATED) -> dict:
    """The simulator's servo disturbance: both wheel servos saturate at ``level`` (m/s^2)
    from ``start`` for ``duration`` (s), while the controllers still invert the nominal
    servo (they are not told): ``disturbance_kind = "servo"``."""
    return {
        "disturbance_time": start,
        "disturbance_duration": duration,
        "disturbance_kind": "servo",
        "disturbance_servo_accel": level,
    }


def test_a_disturbance_in_the_file_does_not_shape_the_tracked_plans(corner):
    """The tracked plans' dry run (the driven-path prediction) drives undisturbed: a
    disturbance set in the file is the run's, which no plan can know of (the CLI plans
    with the file's settings; it predicted a held, or saturated, path before)."""
    problem, plans = corner
    held = tracked_plans(problem.with_tracking(**_servo_fault(0.3, 3.0)))
    # the same up to the kernel's rounding (interpreted or compiled, chosen by the work)
    assert held.first.traversal_time == pytest.approx(plans.first.traversal_time, rel=1e-9)
    np.testing.assert_allclose(held.first.v, plans.first.v, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("start", [0.5, 0.6])
def test_a_saturation_that_ends_in_the_braking_costs_replan_time_not_the_load(corner, start):
    """0.2 m/s^2 for 1 s, ending while the plan brakes for the bend: ``replan`` brakes
    within the saturation it measured, earlier than it turns out to need, and arrives
    after ``plan`` (which does not know of it and gets its servos back in time); neither
    slips. The price of assuming that a saturation lasts (README, "replan")."""
    problem, plans = corner
    fault = _servo_fault(start, 1.0)
    mp = simulate(problem, "plan", plans=plans, **fault).metrics()
    m = simulate(problem, "replan", plans=plans, **fault).metrics()
    for run in (mp, m):
        assert run["completed"] and run["load_intact"] and run["slip_events"] == 0
    assert m["completion_time_s"] > mp["completion_time_s"] + problem.tracking.control_period


def test_a_one_second_saturation_into_the_braking_loses_plan_the_load_not_replan(corner):
    """Issue 12's case as worded, a servo saturated for a second: 0.2 m/s^2 from 0.7 s,
    into the braking for the bend. ``plan`` brakes too late and loses the cups; ``replan``
    measures the saturation and completes without a slip."""
    problem, plans = corner
    fault = _servo_fault(0.7, 1.0)
    mp = simulate(problem, "plan", plans=plans, **fault).metrics()
    m = simulate(problem, "replan", plans=plans, **fault).metrics()
    assert not mp["load_intact"] and mp["slip_events"] >= 1
    assert m["completed"] and m["load_intact"] and m["slip_events"] == 0


def test_the_servo_disturbance_caps_the_servos_only_while_it_lasts(corner, monkeypatch):
    """Independently of the simulator's servo: every period's wheel response inside the
    disturbance reaches at most ``level`` (with the servo's own rate, within a step), and
    outside it the run is the undisturbed one until the disturbance starts."""
    problem, plans = corner
    level, start, duration = 0.3, 0.2, 0.5
    run = simulate(problem, "plan", plans=plans, **_servo_fault(start, duration, level))
    free = simulate(problem, "plan", plans=plans)
    t = np.asarray(run.t)
    dt = problem.tracking.control_period
    acc = np.diff(np.asarray(run.v)) / np.diff(t)
    inside = (t[:-1] >= start - 1e-9) & (t[1:] <= start + duration + 1e-9)
    assert inside.sum() >= int(duration / dt) - 1
    assert np.max(np.abs(acc[inside])) <= level * (1 + 1e-9)
    assert np.max(np.abs(np.diff(np.asarray(free.v)) / np.diff(np.asarray(free.t)))) > 2 * level
    before = int(np.count_nonzero(t <= start + 1e-9))
    np.testing.assert_array_equal(np.asarray(run.v)[:before], np.asarray(free.v)[:before])


@pytest.mark.parametrize(
    "kind, start, duration",
    [
        ("hold", 0.3, 1.0),
        ("hold", 0.5, 0.5),
        ("hold", 0.8, 1.0),
        ("servo", 0.0, 1.0),
        ("servo", 0.4, 0.5),
    ],
)
def test_a_disturbance_that_slows_the_robot_costs_replan_what_it_costs_plan(
    corner, monkeypatch, kind, start, duration
):
    """The speed held, or the servos saturated at 0.2 m/s^2, for a while on the straight.

    The issue asks for ``replan`` to be faster than ``plan`` here. It cannot be against
    this ``plan`` controller, and the test says so rather than a tuning accident: ``plan``
    reads its plan where the robot is (not on the plan's clock) and catches up no faster
    than the plan's constraints allow over each period, which is the forward pass from
    the measured state capped by the plan; since that pass stays below the plan's own
    (:func:`test_a_profile_replanned_below_the_plan_stays_below_it`), the cap never binds
    before the braking curve both share, and replanning finds the same motion. Either
    disturbance leaves the robot slower than its plan under the same constraints. (A
    saturation that lasts into the braking for the bend is where replanning wins: the
    robot cannot brake at the plan's rate, and ``replan``, which measures the servo's
    saturation, plans its braking within it,
    :func:`test_a_saturation_into_the_braking_is_measured_and_braked_for`.) Checked: the
    robot really falls behind, neither slips, and the two arrive within one control
    period; the servo estimate is not fooled by the hold (the commands it clips are
    the ones the wheels were sent, and they are met: no change recorded), and it finds
    the saturation within 0.1 % and is back at the model's once the servo recovers.
    """
    problem, plans = corner
    dt = problem.tracking.control_period
    seen = _spy(monkeypatch)
    if kind == "hold":
        timing = {"disturbance_time": start, "disturbance_duration": duration}
    else:
        timing = _servo_fault(start, duration)
    runs = {c: simulate(problem, c, plans=plans, **timing).metrics() for c in ("plan", "replan")}
    m, mp = runs["replan"], runs["plan"]
    assert m["completed"] and m["load_intact"] and m["slip_events"] == 0
    assert mp["completed"] and mp["slip_events"] == 0
    assert m["completion_time_s"] > plans.first.traversal_time + 0.05  # fell behind
    assert abs(m["completion_time_s"] - mp["completion_time_s"]) <= dt + 1e-9
    n = m["replan_calls"]
    assert abs(n - m["completion_time_s"] / problem.tracking.replan_period) <= 2
    assert 0 < m["replan_time_median_s"] <= m["replan_time_max_s"]
    assert mp["replan_calls"] == 0
    (command,) = seen
    if kind == "hold":
        assert command.servo_history == [] and command.servo_estimate == 1.0
    else:
        t_seen, first = command.servo_history[0]
        assert start <= t_seen <= start + 2 * dt
        assert first == pytest.approx(SATURATED, rel=1e-3)
        assert command.servo_estimate == 1.0  # recovered


def test_a_creep_the_disturbance_caused_is_not_taken_for_low_friction(corner, monkeypatch):
    """The speed held from 1.6 s, in the bend, while the plan accelerates out of it.

    Through the exit clothoid cup2 rides its friction limit *with* the plan's
    acceleration (the yaw acceleration of the falling curvature takes part of the
    demand); when the robot reaches the held speed the hold removes that acceleration at
    once and cup2 breaks away at 1.01 of the file's friction, under either controller
    (the file's friction is the true one here). A break-away above what the controller
    believes says nothing about the friction being lower, so ``replan`` keeps its
    estimate and drives as ``plan`` does (it took this for low friction before, lowered
    its estimate to 0.35 of the file's and arrived 0.73 s after ``plan``).
    """
    problem, plans = corner
    dt = problem.tracking.control_period
    seen = _spy(monkeypatch)
    runs = {
        c: simulate(problem, c, plans=plans, disturbance_time=1.6).metrics()
        for c in ("plan", "replan")
    }
    m, mp = runs["replan"], runs["plan"]
    assert mp["slip_events"] >= 1 and m["slip_events"] == mp["slip_events"]
    assert m["load_intact"] and mp["load_intact"]
    assert seen[0].friction_estimate == 1.0 and seen[0].friction_history == []
    assert abs(m["completion_time_s"] - mp["completion_time_s"]) <= dt + 1e-9


def _check_servo_estimate(command, level, start, duration, dt):
    """The servo estimate of a ``replan`` run whose servos saturated at ``level`` from
    ``start`` for ``duration``: measured within 0.1 % in the first saturated period, never
    below it by more, any estimate above what the wheels can have shown undone in the
    next period (a probe), and back at the model's (1.0 m/s^2) by the end of the run.

    What the wheels can show: a peak ``k level`` asked of the servo is seen as a
    saturation only once the period's speed change falls short of the model's by
    ``SATURATION_RTOL``, which this servo reaches at ``k = 1.068`` (found here by
    bisection on the servo's response); the plans ask peaks of ``(1 - WHEEL_HEADROOM)``
    of the estimate, so an estimate up to ``k level / (1 - WHEEL_HEADROOM)`` may stand."""
    from slipplan.tracking.actuation import servo_evidence, servo_step
    from slipplan.tracking.replan import SERVO_DEADBAND
    from slipplan.tracking.tracked_plan import WHEEL_HEADROOM

    tau = 0.05
    lo, hi = 1.0, 2.0
    for _ in range(40):
        k = 0.5 * (lo + hi)
        v1 = servo_step(0.0, k * level * tau, dt, tau, level, math.exp(-dt / tau))
        lo, hi = (lo, k) if servo_evidence(0.0, k * level * tau, v1, dt, tau, 1.0)[0] else (k, hi)
    assert 1.05 < hi < 1.1
    history = command.servo_history
    t_first, first = history[0]
    assert start <= t_first <= start + 2 * dt
    assert first == pytest.approx(level, rel=1e-3)
    during = [(t, e) for t, e in history if t <= start + duration + dt]
    assert min(e for _, e in during) >= level * (1 - 1e-3)
    shown = hi * level / (1.0 - WHEEL_HEADROOM) * (1.0 + SERVO_DEADBAND)
    for (t, e), (t_next, e_next) in zip(during, during[1:], strict=False):
        if e > shown:
            assert t_next == pytest.approx(t + dt) and e_next <= shown
    assert command.servo_estimate == 1.0


def test_a_saturation_into_the_braking_is_measured_and_braked_for(corner, monkeypatch):
    """The servos saturated at 0.2 m/s^2 from 0.3 s for 3 s: the first straight, the
    braking for the bend and the bend itself.

    ``plan`` asks its plan's braking (a mean of 0.89 m/s^2 per wheel), gets 0.2, enters
    the bend too fast and loses a cup; so does ``replan`` with ``replan_servo_learn =
    false`` (neither is told why the robot does not brake). ``replan`` measures the
    saturation from the first saturated period on (the wheels fell short of the servo
    model's response to the commands they were sent) and plans its braking, and its
    speeding up where the path turns, within it: it completes in 5.83 s without a slip,
    1.56 s after the undisturbed run (4.27 s). The estimate: as
    :func:`_check_servo_estimate` says.
    """
    problem, plans = corner
    dt = problem.tracking.control_period
    start, duration = 0.3, 3.0
    fault = _servo_fault(start, duration)
    seen = _spy(monkeypatch)
    mp = simulate(problem, "plan", plans=plans, **fault).metrics()
    blind = simulate(problem, "replan", plans=plans, replan_servo_learn=False, **fault).metrics()
    m = simulate(problem, "replan", plans=plans, **fault).metrics()
    for lost in (mp, blind):
        assert not lost["load_intact"] and lost["slip_events"] >= 1
    assert m["completed"] and m["load_intact"] and m["slip_events"] == 0
    assert seen[0].servo_history == [] and seen[0].servo_estimate == 1.0  # blind
    _check_servo_estimate(seen[1], SATURATED, start, duration, dt)
    assert m["completion_time_s"] > plans.first.traversal_time + 1.0


#: Saturation levels (m/s^2) and start times (s) on the first straight, while the plan
#: still speeds up (drawn once with a seeded generator, uniform in [0.15, 0.6] and
#: [0.1, 0.5]; later, the plan already brakes for the bend at the wheels' limit, and a
#: saturation first seen there comes too late for any controller).
_rng = np.random.default_rng(12)
_SATURATIONS = [
    (round(float(a), 3), round(float(b), 3))
    for a, b in zip(_rng.uniform(0.15, 0.6, 3), _rng.uniform(0.1, 0.5, 3), strict=True)
]


@pytest.mark.parametrize("level, start", _SATURATIONS)
def test_a_measured_saturation_keeps_the_load_where_plan_loses_it(
    corner, monkeypatch, level, start
):
    """Over saturations of 0.15 to 0.6 m/s^2 that start on the straight and last 3 s,
    into and through the bend: ``plan`` slips, ``replan`` completes without a slip and
    its estimate behaves as :func:`_check_servo_estimate` says."""
    problem, plans = corner
    dt = problem.tracking.control_period
    fault = _servo_fault(float(start), 3.0, float(level))
    seen = _spy(monkeypatch)
    mp = simulate(problem, "plan", plans=plans, **fault).metrics()
    m = simulate(problem, "replan", plans=plans, **fault).metrics()
    assert mp["slip_events"] >= 1
    assert m["completed"] and m["load_intact"] and m["slip_events"] == 0
    _check_servo_estimate(seen[0], float(level), float(start), 3.0, dt)


def test_an_undisturbed_run_is_what_it_was(corner, monkeypatch):
    """Undisturbed, the servos respond as their model says: the estimate never changes,
    and the run is the one without servo learning (the same completion time, 4.27 s)."""
    problem, plans = corner
    seen = _spy(monkeypatch)
    m = simulate(problem, "replan", plans=plans).metrics()
    off = simulate(problem, "replan", plans=plans, replan_servo_learn=False).metrics()
    assert seen[0].servo_learn and seen[0].servo_history == []
    assert seen[0].servo_estimate == seen[0].servo_model == 1.0
    assert m["completion_time_s"] == off["completion_time_s"]
    assert m["completion_time_s"] == pytest.approx(4.27, abs=problem.tracking.control_period)


#: A made-up chicane (waypoints) with a mug of mu_s 0.15 and a box; the wheels'
#: acceleration limit (1.5 m/s^2) binds in its bends' braking.
CHICANE = """
name = "made-up chicane"
[course]
type = "waypoints"
closed = false
points = [[0, 0], [1.0, 0.1], [1.6, 0.6], [2.0, 0.2], [2.7, -0.4], [3.5, 0.0], [4.2, 0.5]]
[robot]
tread = 0.32
max_wheel_speed = 1.2
max_wheel_accel = 1.5
[[objects]]
name = "mug"
position = [0.09, -0.06]
mu_static = 0.15
mu_kinetic = 0.12
[[objects]]
name = "box"
region = [[-0.05, -0.04], [0.05, -0.04], [0.05, 0.04], [-0.05, 0.04]]
mu_static = 0.3
height = 0.12
footprint = [0.04, 0.03]
"""


@pytest.fixture(scope="module")
def chicane():
    problem = parse_problem(tomllib.loads(CHICANE), "chicane")
    return problem, tracked_plans(problem)


@pytest.mark.parametrize("probe", [0.25, 0.3])
def test_a_profile_clipped_after_the_servo_recovered_brakes_within_the_load(
    chicane, monkeypatch, probe
):
    """The chicane, both servos at 0.3 m/s^2 for 2 s from 0.5 s: once they recover the
    estimate climbs back in probes; a probe the next period does not put to the test
    (friction, not the wheels, bounds the braking in the bend) is undone, and the robot,
    which the probed profile sped up to the bound of its larger controllable set, is
    above the set of the estimate undone to (3.09 s): the profile replanned there
    starts clipped, below the robot. Returning onto it within one period, as ``plan``
    returns onto its plan (braking not held back), asked 1.33 m/s^2 of the robot where
    its constraints admit 0.79, and the mug broke away (with a probe of 25 % or 30 %;
    of 10 %, 20 %, 40 % or 50 % the estimate happened to land elsewhere). Braking for a
    clipped profile at most at what the constraints admit (the servo estimate, 1.43
    m/s^2, could deliver more), the mug stays put; the
    estimate ends at the model's. Checked here: the case (a clipped period after the
    recovery whose return onto the profile asks more braking than the constraints
    admit), and the run (no slip, peak utilisation below 1, completed).

    The wheel targets' turn-first rule (:meth:`ReplanCommand.wheel_targets`, tested on
    the waiter tray below) is off here: with it the robot keeps its path in the
    saturation, the probes land elsewhere and the case does not arise (the run keeps
    the mug too, 7.39 s, peak utilisation 0.998)."""
    import slipplan.tracking.replan as rp
    from slipplan.tracking.controllers import SpeedCommand

    monkeypatch.setattr(rp, "SERVO_PROBE", probe)
    monkeypatch.setattr(ReplanCommand, "wheel_targets", SpeedCommand.wheel_targets)
    problem, plans = chicane
    seen = _spy(monkeypatch)
    asked = []
    bounded = ReplanCommand.bounded

    def spy(self, accel, lo, hi):
        asked.append((getattr(self.profile, "clipped", False), accel, lo, hi))
        return bounded(self, accel, lo, hi)

    monkeypatch.setattr(ReplanCommand, "bounded", spy)
    start, duration = 0.5, 2.0
    m = simulate(problem, "replan", plans=plans, **_servo_fault(start, duration, 0.3)).metrics()
    dt = problem.tracking.control_period
    command = seen[0]
    # the case: a profile clipped after the recovery, braking harder than admitted
    assert any(start + duration < t < start + duration + 1.0 for t in command.clipped_times)
    assert any(clipped and accel < lo <= hi for clipped, accel, lo, hi in asked)
    assert command.servo_estimate == command.servo_model == 1.5
    assert m["completed"] and m["load_intact"] and m["slip_events"] == 0
    assert m["max_friction_utilisation"] < 1.0
    assert m["completion_time_s"] < 7.5 + dt


WAITER = ROOT / "problems" / "waiter_tray.toml"


def test_a_braking_request_beyond_the_saturation_does_not_freeze_the_turn(monkeypatch):
    """The waiter tray, both servos at 0.3 m/s^2 for 2 s from 1.0 s (``plan`` cruises
    through it and keeps the load). ``replan`` measures the saturation at 1.78 s, in a
    bend; its profile, braking within 0.3 m/s^2 for the end of the course, starts below
    the robot (clipped) and asks it to brake far beyond the saturation. Sent as Eq. 29
    gives them, both wheels then saturate braking alike, their difference of speeds (the
    yaw rate) stays at 1.31 rad/s for 0.25 s while the path's curvature changes, the
    robot leaves the path by 30 mm, and once the servos recover the guidance's catch-up
    at the wheels' full acceleration slid both glasses off the tray. With the turn
    first (:meth:`ReplanCommand.wheel_targets`) it keeps the path, the load and
    completes without a slip. Checked: the old targets lose the load (so the test fails
    without the rule); the rule's targets against their closed form (a braking request
    far beyond the reach ``a h`` of both wheels: the turn the guidance circle asks for
    at the robot's speed, clipped to the reach, and what is left of it for the
    braking); an undisturbed run is the same run with the rule or without it (the
    estimate never moves). About 12 s (the tracked plans about 2 s, four runs)."""
    from slipplan.tracking.controllers import SpeedCommand

    problem = load_problem(WAITER)
    plans = tracked_plans(problem)
    fault = _servo_fault(1.0, 2.0, 0.3)
    seen = _spy(monkeypatch)
    m = simulate(problem, "replan", plans=plans, **fault).metrics()
    assert m["completed"] and m["load_intact"] and m["slip_events"] == 0
    assert m["max_friction_utilisation"] < 1.0
    command = seen[-1]
    assert command.servo_history[0][1] == pytest.approx(0.3, rel=1e-3)
    # the rule's targets, in closed form: wheels (0.9, 1.4) m/s, asked to brake to
    # (0.5, 0.7792) (a circle a hair tighter than the robot's); the reach 0.003 m/s.
    # Each wheel clipped to its reach would brake both by 0.003 and not turn at all
    command.servo_estimate, h = 0.3, command.period
    reach = 0.3 * h
    wheels, targets = (0.9, 1.4), (0.5, 0.7792)
    v_now, v_c = 1.15, 0.5 * (0.5 + 0.7792)
    half = 0.5 * ((0.7792 - 0.5) * v_now / v_c - 0.5)  # the turn, at the robot's speed
    assert 0.0 < half < reach
    mean = -(reach - half)  # braking with the rest of the reach
    left, right = command.wheel_targets(wheels, targets)
    assert (left, right) == pytest.approx((0.9 + mean - half, 1.4 + mean + half), abs=1e-15)
    assert right - left - 0.5 == pytest.approx(2.0 * half, abs=1e-15)
    assert abs(left - 0.9) <= reach + 1e-15 and abs(right - 1.4) <= reach + 1e-15
    command.servo_estimate = command.servo_model  # believed sound: sent as they are
    assert command.wheel_targets(wheels, targets) == targets
    plain = {}
    for rule in (True, False):
        if not rule:
            monkeypatch.setattr(ReplanCommand, "wheel_targets", SpeedCommand.wheel_targets)
        plain[rule] = simulate(problem, "replan", plans=plans)
    assert np.array_equal(plain[True].v, plain[False].v)
    assert np.array_equal(plain[True].omega, plain[False].omega)
    old = simulate(problem, "replan", plans=plans, **fault).metrics()
    assert not old["load_intact"]


@pytest.fixture(scope="module")
def oracle(corner):
    """The ``plan`` run with the margin 1 / true on a tray of friction ``true`` (cached)."""
    problem, _ = corner
    runs = {}

    def run(true):
        if true not in runs:
            margin = problem.with_tracking(plan_friction_margin=1.0 / true)
            runs[true] = simulate(
                margin, "plan", plans=tracked_plans(margin), friction_scale=true
            ).metrics()
        return runs[true]

    return run


def _spy(monkeypatch):
    """Collect every ReplanCommand built while the test runs."""
    seen = []
    init = ReplanCommand.__init__

    def spy(self, *args, **kwargs):
        init(self, *args, **kwargs)
        seen.append(self)

    monkeypatch.setattr(ReplanCommand, "__init__", spy)
    return seen


@pytest.mark.parametrize(
    "true",
    [
        0.8,
        0.7,
        pytest.param(
            0.9,
            marks=pytest.mark.xfail(
                strict=True,
                reason=(
                    "at 0.9 of the file's friction the straight cannot show it (the wheels' "
                    "acceleration cap holds cup1's demand there to 0.82 of the file's); the "
                    "first demand above 0.9 comes in the bend at 0.69 m/s, where the "
                    "centripetal demand cannot be shed quickly, and cup1 slides 31 mm over "
                    "0.55 s before it sticks again: the limit of learning from creep"
                ),
            ),
        ),
    ],
)
def test_friction_lower_than_the_file_is_learned_online(corner, oracle, monkeypatch, true):
    """A tray more slippery than the file says, learned from the first creep.

    The margin on mu that plans for exactly the true friction (1 / true) is the oracle:
    the fastest motion without any creep. The issue asks for ``replan`` to lose less
    time than it; no controller that learns from creep can, since its estimate must stay
    at or below the true friction (above it the load creeps on), and the oracle plans at
    the true one. What is checked instead:

    - *slip* means creep here: learning from creep means one creep happens (the estimate
      cannot fall before the friction has shown that it is lower). It must be one creep
      (one slip interval of cup1, no stick-slip chatter, cup2 never moves), at the start
      (the straight from rest, where easing off stops it at once), ending within a
      quarter of a second, and under half a millimetre: the load is intact by far (it is
      lost at 30 mm);
    - the estimate is at most the true friction and within 10 % of it;
    - the time: a plan at friction scale f is slower than the oracle's by at most
      sqrt(true / f) (a friction-limited stretch scales as 1 / sqrt(mu), the wheels' and
      speed limits not at all), plus two control periods for the creep's recovery.
    """
    problem, plans = corner
    dt = problem.tracking.control_period
    seen = _spy(monkeypatch)
    learned = simulate(problem, "replan", plans=plans, friction_scale=true)
    ms, ml = oracle(true), learned.metrics()
    assert ms["completed"] and ms["slip_events"] == 0
    cup1, cup2 = learned.objects
    assert len(cup1.slip_intervals) == 1 and cup2.slip_intervals == ()
    ((begin, end),) = cup1.slip_intervals
    assert begin < 0.05 and end - begin < 0.25
    assert ml["completed"] and ml["load_intact"] and ml["slip_distance_m"] < 5e-4
    estimate = seen[0].friction_estimate
    assert 0.9 * true < estimate <= true
    bound = ms["completion_time_s"] * math.sqrt(true / estimate) + 2 * dt
    assert ml["completion_time_s"] <= bound + 1e-9


@pytest.mark.parametrize("wet", ["cup1", "cup2"])
def test_one_wet_object_told_at_the_start_beats_the_blanket_margin_without_a_slip(corner, wet):
    """Issue 12's (b) with the user's word at the start of the leg: one cup 20 % more
    slippery than the file says, and ``replan_friction_scale = {cup: 0.8}``. The blanket
    margin of 1.25 (exactly that cup's true friction) also plans the other cup at 0.8 of
    its friction; told per object, ``replan`` plans each at its own and arrives earlier,
    without a creep."""
    problem, plans = corner
    dt = problem.tracking.control_period
    true = {wet: 0.8}
    margin = problem.with_tracking(plan_friction_margin=1.25)
    mm = simulate(margin, "plan", plans=tracked_plans(margin), friction_scale=true).metrics()
    told = simulate(
        problem,
        "replan",
        plans=plans,
        friction_scale=true,
        replan_friction_scale=true,
        replan_learn=False,
    ).metrics()
    assert mm["completed"] and mm["slip_events"] == 0
    assert told["completed"] and told["load_intact"] and told["slip_events"] == 0
    assert told["completion_time_s"] < mm["completion_time_s"] - 3 * dt


def test_start_values_by_object_are_checked_naming_the_key(corner):
    problem, plans = corner
    with pytest.raises(ProblemError, match=r"replan_friction_scale\.glass.*no object"):
        simulate(problem, "replan", plans=plans, replan_friction_scale={"glass": 0.8})
    with pytest.raises(ProblemError, match=r"replan_friction_scale: .*replan_learn_scope"):
        simulate(problem, "replan", plans=plans, replan_friction_scale={"cup1": 0.8})
    with pytest.raises(ProblemError, match=r"replan_friction_scale\.cup1"):
        simulate(
            problem, "replan", plans=plans, replan_friction_scale={"cup1": -1.0}, replan_learn=False
        )


def test_friction_told_at_the_start_is_the_margin_plan(corner, oracle):
    """Told the true friction (and not learning), ``replan`` solves the margin's problem."""
    problem, plans = corner
    dt = problem.tracking.control_period
    true = 0.8
    blind = simulate(problem, "plan", plans=plans, friction_scale=true)
    told = simulate(
        problem,
        "replan",
        plans=plans,
        friction_scale=true,
        replan_friction_scale=true,
        replan_learn=False,
    )
    # the friction really is lower: the plan for the file's loses a cup
    assert not blind.metrics()["load_intact"]
    ms, mt = oracle(true), told.metrics()
    assert mt["completed"] and mt["slip_events"] == 0
    assert mt["completion_time_s"] == pytest.approx(ms["completion_time_s"], abs=2 * dt + 1e-9)


#: An S-bend (the corner's bend to the left, then the same bend to the right) with two
#: cups of the same friction, one each side of the robot's centre: both show a slippery
#: tray on the first straight (the same demand there, 0.82 of the file's friction under
#: the wheels' acceleration cap), and each binds alone in one bend (the outer one).
S_BEND = """
name = "replan-s-bend"
[course]
type = "segments"
segments = [
    {type = "line", length = 0.8},
    {type = "clothoid", length = 0.3, curvature_end = 2.5},
    {type = "arc", radius = 0.4, angle = 0.8707963267948966},
    {type = "clothoid", length = 0.3, curvature_end = 0.0},
    {type = "clothoid", length = 0.3, curvature_end = -2.5},
    {type = "arc", radius = -0.4, angle = 0.8707963267948966},
    {type = "clothoid", length = 0.3, curvature_end = 0.0},
    {type = "line", length = 0.8},
]
[robot]
tread = 0.35
max_wheel_speed = 1.0
max_speed = 0.8
max_wheel_accel = 1.0
[[objects]]
name = "left"
position = [0.0, 0.1]
mu_static = 0.12
mu_kinetic = 0.096
[[objects]]
name = "right"
position = [0.0, -0.1]
mu_static = 0.12
mu_kinetic = 0.096
"""

#: The blanket margin a robot would plan with for a tray up to 20 % more slippery.
MARGIN = 1.25


@pytest.fixture(scope="module")
def courses(corner):
    """``name -> (problem, tracked plans, problem with MARGIN, its tracked plans)``."""
    out = {}

    def get(name):
        if name not in out:
            if name == "corner":
                problem, plans = corner
            else:
                problem = parse_problem(tomllib.loads(S_BEND), "s-bend")
                plans = tracked_plans(problem)
            margin = problem.with_tracking(plan_friction_margin=MARGIN)
            out[name] = (problem, plans, margin, tracked_plans(margin))
        return out[name]

    return get


@pytest.mark.parametrize(
    "course, slippery, true",
    [
        ("corner", "cup1", 0.8),
        ("s_bend", "left", 0.8),
        ("s_bend", "right", 0.8),
        pytest.param(
            "corner",
            "cup2",
            0.8,
            marks=pytest.mark.xfail(
                strict=True,
                reason=(
                    "cup2 does not bind on the corner's first straight (its demand there "
                    "is 0.66 of its file's friction): its first demand above 0.8 comes in "
                    "the bend, where it slides 31 mm, lost (the limit of learning from "
                    "creep, as for a tray 10 % more slippery)"
                ),
            ),
        ),
    ],
)
def test_one_slippery_object_is_learned_alone_and_beats_a_blanket_margin(
    courses, monkeypatch, course, slippery, true
):
    """One item of the load more slippery than the file says (a wet glass), learned per
    object (``replan_learn_scope = "object"``), against a plan with a blanket margin of
    1.25 on every object's mu.

    The margin slows the robot wherever any object binds; the learner lowers only the
    creeping object's friction, and keeps the others' full friction where they bind
    alone (cup2 in the corner's bend; on the S-bend the outer cup of each bend, so that
    either may be the wet one). Checked: the margin plan does not slip; ``replan`` keeps
    the load with one short creep of the slippery object only, at the start (the same
    bounds as :func:`test_friction_lower_than_the_file_is_learned_online`); its estimate
    is at most the true friction and within 10 % of it, and every other object's stays
    1; it arrives more than three control periods before the margin plan, and no earlier
    than the plan for the file's friction (which no learner can beat, less one period
    for the detection of completion).
    """
    problem, plans, margin, margin_plans = courses(course)
    dt = problem.tracking.control_period
    scale = {slippery: true}
    seen = _spy(monkeypatch)
    blanket = simulate(margin, "plan", plans=margin_plans, friction_scale=scale).metrics()
    learned = simulate(
        problem, "replan", plans=plans, friction_scale=scale, replan_learn_scope="object"
    )
    ml = learned.metrics()
    assert blanket["completed"] and blanket["slip_events"] == 0
    assert ml["completed"] and ml["load_intact"] and ml["slip_distance_m"] < 5e-4
    for obj in learned.objects:
        if obj.name == slippery:
            ((begin, end),) = obj.slip_intervals
            assert begin < 0.05 and end - begin < 0.25
        else:
            assert obj.slip_intervals == ()
    estimates = seen[0].friction_estimates
    assert 0.9 * true < estimates.pop(slippery) <= true
    assert set(estimates.values()) == {1.0}
    assert seen[0].friction_estimate == min(seen[0].friction_estimates.values())
    assert ml["completion_time_s"] < blanket["completion_time_s"] - 3 * dt
    assert ml["completion_time_s"] >= plans.first.traversal_time - dt


def test_a_creep_in_object_scope_says_nothing_about_the_others(corner, monkeypatch):
    """Why ``replan_learn_scope`` defaults to ``"load"``: a tray 20 % more slippery for
    every cup. Per object, cup1's creep on the straight lowers cup1's estimate only, and
    cup2, planned at the file's friction, first creeps in the bend at speed (where the
    centripetal demand cannot be shed quickly) and slides on for most of a second; for
    the load (:func:`test_friction_lower_than_the_file_is_learned_online`) cup1's creep
    lowers cup2's estimate too and cup2 never moves."""
    problem, plans = corner
    seen = _spy(monkeypatch)
    run = simulate(problem, "replan", plans=plans, friction_scale=0.8, replan_learn_scope="object")
    cup1, cup2 = run.objects
    assert cup1.slip_intervals[0][0] < 0.05  # the straight from rest
    assert cup2.slip_intervals and cup2.slip_intervals[0][0] > 1.0  # in the bend
    assert sum(b - a for a, b in cup2.slip_intervals) > 0.5
    estimates = seen[0].friction_estimates
    assert estimates["cup2"] < estimates["cup1"] < 0.8  # cup2 learned from its own slide


def test_a_scale_by_object_scales_that_object_only(line_replanner):
    """The replanner's scale by name is the uniform one for a single object, and the
    discretisation it plans with scales the named object's friction cones and
    rotational-slip limits only; a name that is not an object's is refused."""
    from slipplan.planning.discretisation import discretise

    problem, _, rp = line_replanner
    a, b = rp(0.3, 0.2, scale=0.6), rp(0.3, 0.2, scale={"block": 0.6})
    np.testing.assert_array_equal(a.v, b.v)
    with pytest.raises(ProblemError, match="no object named 'glass'"):
        rp(0.3, 0.2, scale={"glass": 0.6})
    two = problem.replace(
        objects=(
            problem.objects[0].replace(name="glass", footprint_radius=0.03),
            problem.objects[0].replace(position=(0.1, 0.1), footprint_radius=0.03),
        )
    )
    disc = discretise(two.with_plan(grid_points=201))
    scaled = Replanner(disc).arrays({"glass": 0.7})[0]
    for side in ("start", "end"):
        pc, out = getattr(disc, side), getattr(scaled, side)
        for labels, before, after in (
            (pc.cone_label, pc.cone_radius, out.cone_radius),
            (pc.row_label, pc.row_bound, out.row_bound),
        ):
            want = [0.7 if lab in ("friction:glass", "rotation:glass") else 1.0 for lab in labels]
            assert "rotation:glass" in pc.row_label and 0.7 in want
            np.testing.assert_allclose(after, before * np.array(want), rtol=1e-15)


def test_an_object_more_slippery_than_the_margin_is_kept_by_learning(courses, monkeypatch):
    """cup1 30 % more slippery than the file says, past what the margin of 1.25 covers:
    the margin plan loses cup1 in the bend, ``replan`` learning per object keeps the load
    after one creep at the start (longer than at 20 %: cup1 breaks away at 0.82 of its
    file's friction and sticks again only under the kinetic plans, the estimate falling
    at each replanning) and cup2 never moves."""
    problem, plans, margin, margin_plans = courses("corner")
    scale = {"cup1": 0.7}
    seen = _spy(monkeypatch)
    blanket = simulate(margin, "plan", plans=margin_plans, friction_scale=scale).metrics()
    learned = simulate(
        problem, "replan", plans=plans, friction_scale=scale, replan_learn_scope="object"
    )
    assert not blanket["load_intact"]
    ml = learned.metrics()
    assert ml["completed"] and ml["load_intact"] and ml["slip_distance_m"] < 5e-4
    cup1, cup2 = learned.objects
    ((begin, end),) = cup1.slip_intervals
    assert begin < 0.05 and end - begin < 0.25 and cup2.slip_intervals == ()
    estimates = seen[0].friction_estimates
    assert 0.9 * 0.7 < estimates["cup1"] <= 0.7 and estimates["cup2"] == 1.0
