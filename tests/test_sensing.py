"""Real sensing: sensor models, the state estimator, bounded commands, the auto margin and
their settings."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import ROOT

import slipplan
from slipplan.cli import main
from slipplan.errors import ProblemError
from slipplan.margins import SENSING_ALLOWANCE, auto_margins, plan_margins
from slipplan.tracking.estimator import PoseEstimator
from slipplan.tracking.sensing import Sensors, sensor_figures
from slipplan.tracking.shaping import limit_wheel_targets
from slipplan.tracking.simulator import Simulation

PAPER_SINE = ROOT / "problems" / "paper_sine.toml"
BOTTLE = ROOT / "problems" / "delivery_box_bottle.toml"


def drive_estimator(preset: str, seed: int, seconds: float = 30.0):
    """Exact kinematics of a robot on a circle (V = 0.5 m/s, omega = 0.25 rad/s) read by
    the preset's sensors and fused; returns the filter's and the raw fixes' errors."""
    dt, tread = 0.01, 0.4
    fig = sensor_figures(preset, None, dt)
    rng = np.random.default_rng(seed)
    sensors = Sensors(fig, tread, dt, rng)
    v, w = 0.5, 0.25
    wheels = (v - 0.5 * tread * w, v + 0.5 * tread * w)
    est = PoseEstimator(fig, (0.0, 0.0, 0.0), tread, dt, 0.05, math.inf)
    est.wheels = wheels  # in motion from the start, at the commanded speeds
    x = y = th = 0.0
    err, raw = [], []
    for k in range(int(seconds / dt)):
        dth = w * dt
        chord = 2.0 * v / w * math.sin(0.5 * dth)  # the exact arc of Eq. 2
        x += chord * math.cos(th + 0.5 * dth)
        y += chord * math.sin(th + 0.5 * dth)
        th += dth
        sensors.advance(wheels[0] * dt, wheels[1] * dt)
        est.predict(sensors.encoders(), sensors.gyro(dth), wheels)
        t = (k + 1) * dt
        fix = sensors.fix(t, x, y, th, dth)
        if fix is not None:
            # the fix that arrives was measured fix_latency ago: its error against the
            # truth then is the raw fix's error
            raw.append(fix)
            est.correct(fix)
        if t > 5.0:
            ex, ey, eth = (a - b for a, b in zip(est.filter_pose, (x, y, th), strict=True))
            err.append((ex, ey, math.remainder(eth, 2 * math.pi)))
    return np.array(err), raw, fig


@pytest.mark.parametrize(("preset", "fraction"), [("amr", 0.3), ("amr-jumps", 0.6)])
def test_estimator_error_well_below_the_raw_fix(preset, fraction):
    """After convergence the EKF's position and heading errors are a fraction of the
    fix's sigma (the jump fixes come about 20 times less often: less averaging)."""
    err, raw, fig = drive_estimator(preset, seed=3)
    pos = np.sqrt(np.mean(err[:, 0] ** 2 + err[:, 1] ** 2) / 2.0)
    heading = np.sqrt(np.mean(err[:, 2] ** 2))
    assert pos < fraction * fig.fix_sigma
    assert heading < fraction * fig.fix_heading_sigma
    assert len(raw) > 10


def test_raw_fix_has_the_stated_sigma():
    """The sensor model's fixes scatter with the stated sigma about the truth then."""
    dt = 0.01
    fig = sensor_figures("amr", None, dt)
    sensors = Sensors(fig, 0.4, dt, np.random.default_rng(1))
    dx = []
    for k in range(4000):
        fix = sensors.fix(k * dt, 1.0, 2.0, 0.3, 0.0)
        if fix is not None:
            dx.append((fix.x - 1.0, fix.theta - 0.3))
    d = np.array(dx)
    assert len(d) == pytest.approx(400, abs=2)  # 10 Hz over 40 s
    assert np.std(d[:, 0]) == pytest.approx(fig.fix_sigma, rel=0.15)
    assert np.std(d[:, 1]) == pytest.approx(fig.fix_heading_sigma, rel=0.15)


def test_encoder_quantisation_and_radius_error():
    """The encoders count whole steps of the believed radius's travel."""
    fig = sensor_figures("amr", None, 0.01)
    s = Sensors(fig, 0.4, 0.01, np.random.default_rng(0))
    s.advance(0.123456, 0.2)
    left, right = s.encoders()
    step = 2 * math.pi * 0.1 / 131072
    for counted, travel, ratio in ((left, 0.123456, s.radius_ratio[0]),
                                   (right, 0.2, s.radius_ratio[1])):
        assert counted / step == pytest.approx(round(counted / step), abs=1e-6)
        assert 0.0 <= travel / ratio - counted < step


@pytest.mark.parametrize("seed", range(20))
def test_limit_wheel_targets_property(seed):
    """Random targets: each wheel moves at most a dt, and a target within reach is kept."""
    rng = np.random.default_rng(seed)
    wheels = tuple(rng.uniform(-1, 1, 2))
    targets = tuple(np.array(wheels) + rng.normal(0, 0.05, 2))
    a, dt = rng.uniform(0.1, 3.0), 0.01
    out = limit_wheel_targets(wheels, targets, a, dt)
    for w, t, o in zip(wheels, targets, out, strict=True):
        assert abs(o - w) <= a * dt * (1 + 1e-12)
        if abs(t - w) <= a * dt:
            assert o == t


class _Recording(Simulation):
    """A simulation that records each period's wheel targets and the estimate's speeds."""

    def wheel_commands(self, dec):
        from slipplan import slipmodel as sm

        targets = sm.wheel_speeds(dec.guidance.kappa_c, dec.v_command, self.problem.robot.tread)
        self.log.append((self.wheels_seen(), tuple(float(t) for t in targets)))
        return super().wheel_commands(dec)


@pytest.mark.parametrize("seed", [0, 1])
def test_command_change_per_period_bounded_under_noise(seed):
    """Closed loop with random, bounded sensing noise (4x amr): the wheel speeds the
    commands aim for at each period's end differ from the estimated speeds by at most
    max_wheel_accel x dt (the limit acts after the controller), and the commands that
    reach the servos never ask more than the servo model can do in a period."""
    from slipplan.tracking import SPEED_COMMANDS
    from slipplan.tracking.tracked_plan import tracked_plans

    p = slipplan.load_problem(PAPER_SINE).with_robot(max_wheel_accel=0.5)
    p = p.with_sensing(noise_scale=4.0).with_tracking(seed=seed, time_limit=3.0)
    plans = tracked_plans(p)
    sim = _Recording(p, SPEED_COMMANDS["plan"](p, p.tracking, plans), plans, True)
    sim.log = []
    sent = []
    orig = sim.wheel_commands

    def capture(dec):
        out = orig(dec)
        sent.append((sim.wheels_seen(), out))
        return out

    sim.wheel_commands = capture
    sim.run()
    a, h, tau = 0.5, p.tracking.control_period, p.tracking.servo_time_constant
    lag = -math.expm1(-h / tau)
    assert len(sent) > 100
    for (wl, wr), (cl, cr) in sent:
        # a target within a h of the wheel is inverted into a command within a h / lag
        # of it, or, where the servo (saturated at a) needs more, a (tau + h)
        # (actuation.servo_command): never more, whatever the noise
        bound = max(a * h / lag, a * (tau + h)) * (1 + 1e-9)
        assert abs(cl - wl) <= bound
        assert abs(cr - wr) <= bound


def test_ideal_sensing_is_the_exact_loop():
    """sensing = 'ideal' is today's perfect measurement: the same run, number for number."""
    p = slipplan.load_problem(PAPER_SINE).with_tracking(time_limit=4.0)
    a = slipplan.simulate(p, "plan").metrics()
    b = slipplan.simulate(p, "plan", sensing="ideal", seed=7).metrics()
    a.pop("wall_time_s"), b.pop("wall_time_s")
    assert a == b


def test_amr_sensing_removes_the_noise_amplification():
    """paper_sine, amr sensing with its auto margin: no slip, peak under 1 (the raw
    0.5 mm fix fed to the controllers, the issue's measurement, gave 15 slips)."""
    p = slipplan.load_problem(PAPER_SINE)
    good = slipplan.simulate(p.with_plan(friction_margin="auto"), "plan", sensing="amr").metrics()
    assert good["slip_events"] == 0
    assert good["max_friction_utilisation"] <= 1.0
    assert good["max_cross_track_m"] <= 0.03


def test_auto_margin_closed_form():
    """auto = (1 + allowance x noise) / (1 - u) for friction, (1 + allowance x noise) for
    tipping; 1 with ideal sensing and no stated uncertainty."""
    p = slipplan.load_problem(BOTTLE).with_plan(friction_margin="auto")
    assert plan_margins(p) == (1.0, 1.0)
    q = p.with_plan(friction_uncertainty=0.2).with_sensing(preset="amr", noise_scale=2.0)
    m = auto_margins(q)
    s = 1.0 + 2.0 * SENSING_ALLOWANCE["amr"]
    assert m.friction == pytest.approx(s / 0.8)
    assert m.tipping == pytest.approx(s)
    assert plan_margins(q) == pytest.approx((s / 0.8, s))
    # a fix twice as noisy doubles the allowance
    r = p.with_sensing(preset="amr", fix_sigma=0.02)
    assert auto_margins(r).sensing == pytest.approx(1.0 + 2.0 * SENSING_ALLOWANCE["amr"])


def test_tipping_margin_is_a_height_factor():
    """A plan at tipping_margin m equals the plan of the load with heights x m."""
    p = slipplan.load_problem(BOTTLE)
    tall = p
    for o in p.objects:
        if o.can_tip:
            tall = tall.with_object(o.name, height=o.height * 1.3)
    a = slipplan.plan(p, tipping_margin=1.3)
    b = slipplan.plan(tall)
    assert a.traversal_time == pytest.approx(b.traversal_time, rel=1e-9)
    assert a.traversal_time > slipplan.plan(p).traversal_time


@pytest.mark.parametrize(("table", "key"), [
    ("[tracking.sensing]\nfix_sigma = -0.01\n", "tracking.sensing.fix_sigma"),
    ("[tracking.sensing]\nfix_rate = 500.0\n", "tracking.sensing.fix_rate"),
    ("[tracking]\nsensing = \"lidar\"\n", "tracking.sensing"),
    ("[tracking.sensing]\npreset = \"lidar\"\n", "tracking.sensing.preset"),
    ("[plan]\nfriction_margin = 0.9\n", "plan.friction_margin"),
    ("[plan]\ntipping_margin = 0.5\n", "plan.tipping_margin"),
    ("[plan]\nfriction_margin = \"automatic\"\n", "plan.friction_margin"),
    ("[tracking]\nsensing = \"amr\"\npose_noise = 0.01\n", "tracking.pose_noise"),
])
def test_bad_input_names_the_key(write_problem, capsys, table, key):
    base = PAPER_SINE.read_text()
    # the file has [plan] and [tracking] tables: add the key to the right one
    head, _, rest = table.partition("\n")
    if head in base:
        text = base.replace(head + "\n", head + "\n" + rest, 1)
    else:
        text = base + "\n" + table
    path = write_problem(text)
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert key in err and "Traceback" not in err


def test_sensing_table_and_cli(write_problem, capsys):
    """A [tracking.sensing] table sets the preset and figures; --sensing/--seed on the CLI."""
    text = PAPER_SINE.read_text() + '\n[tracking.sensing]\npreset = "amr-jumps"\nfix_sigma = 0.02\n'
    p = slipplan.load_problem(write_problem(text))
    assert p.tracking.sensing == "amr-jumps"
    fig = sensor_figures(p.tracking.sensing, p.sensing, p.tracking.control_period)
    assert fig.fix_sigma == 0.02 and fig.fix_mode == "jumps"
    with pytest.raises(ProblemError, match="tracking.sensing.fix_rate"):
        p.with_sensing(fix_rate=1000.0, fix_mode="periodic")
    assert main(["simulate", str(PAPER_SINE), "--sensing", "bogus"]) == 2


def _slick(path):
    p = slipplan.load_problem(path)
    for o in p.objects:
        p = p.with_object(o.name, mu_kinetic=0.8 * o.mu_static)
    return p


def _slips(problem, margin, seeds, preset="amr"):
    q = problem.with_plan(friction_margin=margin).with_tracking(sensing=preset)
    return sum(slipplan.simulate(q, "plan", seed=s).metrics()["slip_events"] for s in seeds)


@pytest.mark.parametrize("path", [PAPER_SINE, ROOT / "benchmarks" / "courses" / "cafe.toml"])
def test_auto_margin_against_brute_force(path):
    """The smallest margin on a grid at which the closed loop (amr, mu_k = 0.8 mu_s,
    two seeds) does not slip: the plan at 1.0 does slip (a margin is needed), and the
    auto margin is at least the brute-force one (it covers the loop)."""
    p = _slick(path)
    seeds = (0, 1)
    auto = plan_margins(p.with_plan(friction_margin="auto").with_tracking(sensing="amr"))[0]
    assert _slips(p, 1.0, seeds) > 0
    needed = next(m for m in (1.005, 1.01, 1.015, 1.02, 1.03, 1.05) if _slips(p, m, seeds) == 0)
    assert needed <= auto + 1e-9


def test_sweep_worst_case_regression():
    """The sweep's worst case (benchmarks/noise_sweep.py --margin 1.01: paper_sec62,
    amr-jumps, seed 1, the one run that slipped there) at the auto margin: no slip,
    nothing lost, true peak <= 1; and its amr twin."""
    p = _slick(ROOT / "problems" / "paper_sec62.toml").with_plan(friction_margin="auto")
    for preset, seed in (("amr-jumps", 1), ("amr", 1)):
        m = slipplan.simulate(p, "plan", sensing=preset, seed=seed).metrics()
        assert m["slip_events"] == 0 and not m["objects_lost"]
        assert m["max_friction_utilisation"] <= 1.0
