"""The wheel-acceleration limit of the plan the ``plan`` controller tracks
(:func:`slipplan.tracking.tracked_plan.actuated_problem`) at the least wheel
acceleration a problem may state: never a problem the loader would refuse.

The limit is recomputed here from the servo's ripple in closed form, ``r = (h/tau) /
(1 - exp(-h/tau))`` (physics.md, "Actuation"), and the 2 % headroom.
"""

from __future__ import annotations

import contextlib
import io
import math
from pathlib import Path

import pytest

from slipplan import load_problem
from slipplan.cli import main
from slipplan.errors import ProblemError
from slipplan.limits import ACCEL_MIN
from slipplan.tracking.tracked_plan import actuated_problem

ROOT = Path(__file__).resolve().parents[1]
HEADROOM = 0.02


def ripple(h: float, tau: float) -> float:
    return (h / tau) / (1.0 - math.exp(-h / tau))


@pytest.fixture(scope="module")
def sine():
    return load_problem(ROOT / "problems" / "paper_sine.toml")


def _least_message_value(message: str) -> float:
    return float(message.rsplit(">= ", 1)[1].split(" m/s^2")[0])


def test_the_least_wheel_acceleration_with_the_ripple_budget_is_refused_naming_the_key(sine):
    p = sine.with_robot(max_wheel_accel=ACCEL_MIN)
    t = p.tracking
    r = ripple(t.control_period, t.servo_time_constant)
    with pytest.raises(ProblemError) as info:
        actuated_problem(p, t)
    err = info.value
    assert err.key == "robot.max_wheel_accel"
    msg = str(err)
    assert "\n" not in msg and "0.001 m/s^2" in msg
    assert f"{ACCEL_MIN * (1 - HEADROOM) / r:.4g} m/s^2" in msg  # the limit it leaves
    least = ACCEL_MIN * r / (1 - HEADROOM)
    assert _least_message_value(msg) == pytest.approx(least, rel=1e-3)
    # the least value the message names works, and gives the plan ACCEL_MIN exactly
    ok = actuated_problem(p.with_robot(max_wheel_accel=least * (1 + 1e-6)), t)
    assert ok.robot.max_wheel_accel == pytest.approx(ACCEL_MIN, rel=1e-5)
    assert ok.robot.max_wheel_accel >= ACCEL_MIN


def test_without_the_ripple_budget_only_the_headroom_counts(sine):
    p = sine.with_robot(max_wheel_accel=ACCEL_MIN).with_tracking(plan_servo_ripple=False)
    with pytest.raises(ProblemError) as info:
        actuated_problem(p, p.tracking)
    assert info.value.key == "robot.max_wheel_accel"
    assert _least_message_value(str(info.value)) == pytest.approx(
        ACCEL_MIN / (1 - HEADROOM), rel=1e-3
    )
    a = ACCEL_MIN / (1 - HEADROOM) * 1.001
    ok = actuated_problem(p.with_robot(max_wheel_accel=a), p.tracking)
    assert ok.robot.max_wheel_accel == pytest.approx(a * (1 - HEADROOM), rel=1e-12)


def test_a_slow_servo_is_named_as_the_servo(sine):
    p = sine.with_robot(max_wheel_accel=1.0).with_tracking(servo_max_accel=ACCEL_MIN)
    with pytest.raises(ProblemError) as info:
        actuated_problem(p, p.tracking)
    assert info.value.key == "tracking.servo_max_accel"


def test_a_fast_servo_on_slow_wheels_is_limited_by_the_peak_at_the_wheels(sine):
    # the servo saturates far above the wheel limit: the mean may be max_wheel_accel / r
    t = sine.tracking
    r = ripple(t.control_period, t.servo_time_constant)
    p = sine.with_robot(max_wheel_accel=1.05 * ACCEL_MIN).with_tracking(servo_max_accel=1.0)
    with pytest.raises(ProblemError) as info:
        actuated_problem(p, p.tracking)
    assert info.value.key == "robot.max_wheel_accel"
    assert _least_message_value(str(info.value)) == pytest.approx(ACCEL_MIN * r, rel=1e-3)
    ok = actuated_problem(p.with_robot(max_wheel_accel=1.2 * ACCEL_MIN), p.tracking)
    assert ok.robot.max_wheel_accel == pytest.approx(1.2 * ACCEL_MIN / r, rel=1e-12)


def test_a_long_control_period_on_a_quick_servo(sine):
    # h = 1 s, tau = 1 ms: r = 1000, so even 0.5 m/s^2 leaves the plan under 1e-3 m/s^2
    p = sine.with_robot(max_wheel_accel=0.5).with_tracking(
        control_period=1.0, servo_time_constant=1e-3, sim_step=1e-3
    )
    with pytest.raises(ProblemError) as info:
        actuated_problem(p, p.tracking)
    assert info.value.key == "robot.max_wheel_accel"
    assert _least_message_value(str(info.value)) == pytest.approx(
        ACCEL_MIN * ripple(1.0, 1e-3) / (1 - HEADROOM), rel=1e-3
    )


def test_simulate_refuses_with_exit_2_and_one_line(tmp_path):
    text = (ROOT / "problems" / "paper_sine.toml").read_text()
    text = text.replace(
        "max_wheel_speed = 1.0\n", "max_wheel_speed = 1.0\nmax_wheel_accel = 0.001\n"
    )
    problem = tmp_path / "slow.toml"
    problem.write_text(text)
    out = tmp_path / "run.csv"
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(["simulate", str(problem), "--controller", "plan", "--csv", str(out)])
    assert code == 2
    assert err.getvalue().count("\n") == 1
    assert err.getvalue().startswith("error: ")
    assert "slow.toml: robot.max_wheel_accel: 0.001 m/s^2 leaves" in err.getvalue()
    assert not out.exists()
