"""``slipplan verify``: the slip model against MuJoCo, through verify's own rig.

Closed forms (sliding onset on a line, on a turntable, tipping onset), the bundled
problems at a margin and driven past it, the simulator against the replay of its own
runs, and the command line's errors.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import PROBLEMS, ROOT

pytest.importorskip("mujoco")

import slipplan  # noqa: E402
from slipplan.cli import EXIT_LOAD_LOST, main  # noqa: E402
from slipplan.course import Line  # noqa: E402
from slipplan.errors import ProblemError  # noqa: E402
from slipplan.physics import TrayMotion, verify, verify_motion  # noqa: E402
from slipplan.physics.rig import TIMESTEP  # noqa: E402
from slipplan.physics.verify import SLIP_DISTANCE  # noqa: E402
from slipplan.problem import Problem, load_problem  # noqa: E402
from slipplan.robot import CarriedObject, Robot  # noqa: E402

G = 9.81
#: Closed-form onsets hold at (1 - ONSET) of their load and give way at (1 + ONSET).
ONSET = 0.01
KEYS = ["name", "max_slide_m", "max_yaw_deg", "max_tilt_deg", "tipped", "first_slip_time_s"]


def one_object(**obj) -> Problem:
    obj = {"name": "o", "position": (0.0, 0.0), **obj}
    obj.setdefault("mu_kinetic", obj["mu_static"])  # onsets: MuJoCo's own, one coefficient
    return Problem(course=Line(3.0), robot=Robot(0.3, 2.0), objects=(CarriedObject(**obj),), g=G)


def motion(duration, dvdt=0.0, v=None, omega=0.0, domega=0.0) -> TrayMotion:
    """A motion of constant (or given per-step) terms, ``duration`` s."""
    n = int(round(duration / TIMESTEP))
    t = TIMESTEP * (np.arange(n) + 0.5)
    full = [np.broadcast_to(np.asarray(x(t) if callable(x) else x, float), (n,)).copy()
            for x in (dvdt, v if v is not None else (lambda t: dvdt * t), omega, domega)]
    return TrayMotion(TIMESTEP, *full, source="plan", time_scale=1.0)


# ---------------------------------------------------------------------------
# Closed forms
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("mu", [0.1, 0.3, 0.6])
def test_sliding_onset_on_a_line_is_mu_g(mu):
    duration = 0.6
    held = verify_motion(one_object(mu_static=mu), motion(duration, (1 - ONSET) * mu * G))
    assert held.objects[0].max_slide_m < SLIP_DISTANCE and held.objects[0].first_slip_time_s is None
    moved = verify_motion(one_object(mu_static=mu), motion(duration, (1 + ONSET) * mu * G))
    o = moved.objects[0]
    assert o.max_slide_m > SLIP_DISTANCE and not o.tipped
    assert o.first_slip_time_s is not None and o.first_slip_time_s < 0.1
    # well past the onset it slides at (a - mu g) relative to the tray:
    # s = (a - mu g) T^2 / 2, and then (a - mu g)^2 T^2 / (2 mu g) once the robot stops
    over = 0.05
    fast = verify_motion(one_object(mu_static=mu), motion(duration, (1 + over) * mu * G))
    expect = 0.5 * over * mu * G * duration**2 * (1 + over)
    # (MuJoCo's sliding friction under its soft cone is up to 0.6 % of mu N lower: at
    # 5 % over the onset that is up to 12 % more slide)
    assert fast.objects[0].max_slide_m == pytest.approx(expect, rel=0.15)


def test_turntable_onset_is_r_sqrt_alpha2_omega4_equal_mu_g():
    # Spin-up at constant alpha from rest, object at radius r: it needs
    # r sqrt(alpha^2 + omega^4) (yaw acceleration and centripetal terms of Eq. 10).
    mu, r = 0.6, 0.5
    alpha = 0.3 * mu * G / r  # the yaw term is 30 % of the friction budget
    t_star = ((mu * G / r) ** 2 - alpha**2) ** 0.25 / alpha  # the closed-form onset, s
    problem = one_object(mu_static=mu, position=(r, 0.0))
    result = verify_motion(problem, motion(t_star * 1.2, v=0.0, omega=lambda t: alpha * t,
                                           domega=alpha))
    t_slip = result.objects[0].first_slip_time_s
    assert t_slip is not None
    need = r * math.sqrt(alpha**2 + (alpha * t_slip) ** 4) / (mu * G)
    assert need == pytest.approx(1.0, abs=ONSET)
    # and held at constant yaw rate just under the onset's centripetal limit
    omega = math.sqrt((1 - ONSET) * mu * G / r)
    held = verify_motion(problem, motion(1.0, v=0.0, omega=omega))
    assert held.objects[0].max_slide_m < SLIP_DISTANCE


@pytest.mark.parametrize("footprint", [
    {"footprint": (0.03, 0.05), "height": 0.10},   # box, h / b_x = 3.3 (tips forward/back)
    {"footprint_radius": 0.04, "height": 0.06},    # disc, h / R = 1.5
])
def test_tipping_onset_is_g_b_over_h(footprint):
    b = footprint.get("footprint", (footprint.get("footprint_radius"),))[0]
    limit = G * b / footprint["height"]
    problem = one_object(mu_static=1.5, **footprint)  # friction far from giving way
    held = verify_motion(problem, motion(0.8, (1 - ONSET) * limit))
    tipped = verify_motion(problem, motion(0.8, (1 + ONSET) * limit))
    assert not held.objects[0].tipped and held.objects[0].max_tilt_deg < 0.2
    assert tipped.objects[0].tipped and tipped.objects[0].max_tilt_deg > 45
    assert held.objects[0].max_slide_m < SLIP_DISTANCE


# ---------------------------------------------------------------------------
# The bundled problems
# ---------------------------------------------------------------------------
def with_tipping_margin(problem: Problem, margin: float) -> Problem:
    """The problem with every height times ``margin``: planned with it, a plan keeps
    each object's tipping utilisation (with its true height) at most 1 / margin."""
    for o in problem.objects:
        if o.height is not None:
            problem = problem.with_object(o.name, height=o.height * margin)
    return problem


@pytest.mark.parametrize("path", PROBLEMS, ids=[p.stem for p in PROBLEMS])
def test_bundled_plans_hold_at_a_margin_and_give_way_past_it(path):
    problem = load_problem(path)
    careful = slipplan.plan(with_tipping_margin(problem, 1.02), friction_margin=1.02)
    held = verify(careful, problem)
    for o in held.objects:
        assert o.max_slide_m < 1e-3 and not o.tipped, o
    # at margin 1, driven 5 % faster (accelerations 10 % up): every object the plan holds
    # at utilisation 1 slides more than 5 mm or tips (a cylinder is a cylinder here)
    plan = slipplan.plan(problem)
    fast = verify(plan, time_scale=1.05)
    assert fast.time_scale == 1.05
    assert fast.duration == pytest.approx(plan.traversal_time / 1.05, abs=2 * TIMESTEP)
    peaks = plan.record()["peak_utilisation"]
    bound = [name for name, p in peaks.items()
             if max(p["friction"] or 0.0, p["tipping"] or 0.0) >= 0.999]
    for name in bound:
        bodies = [o for o in fast.objects if o.object_name == name]
        assert any(o.max_slide_m > 5e-3 or o.tipped for o in bodies), (name, bodies)


# ---------------------------------------------------------------------------
# The simulator and the replay of its runs
# ---------------------------------------------------------------------------
def _simulated(run):
    """Per placement: (slipped or tipped, tipped, first slip s) by the simulator, the
    first slip being the start of the slip in which it first moved SLIP_DISTANCE."""
    out = {}
    for trace in run.objects:
        for p in trace.placements:
            name = trace.name if p["placement"] == "position" else f"{trace.name}@{p['placement']}"
            slid = p["distance"] > SLIP_DISTANCE or p["lost_reason"] in ("fell_off",
                                                                          "slid_too_far")
            first = None
            if slid and p["placement"] == trace.placement:
                moved = np.flatnonzero(trace.displacement > SLIP_DISTANCE)
                if moved.size:
                    at = run.t[moved[0]]
                    first = max(a for a, _ in trace.slip_intervals if a <= at)
            out[name] = (slid or p["lost_reason"] == "tipped", p["lost_reason"] == "tipped", first)
    return out


RUNS = [
    ("paper_sine", "greedy", {"limiter": False}),   # the paper's unrestricted run
    ("paper_sec62", "greedy", {"limiter": False}),
    ("paper_sine", "curvature", {}),
    ("paper_sec62", "curvature", {}),
    ("waiter_tray", "curvature", {}),
    ("delivery_box_bottle", "curvature", {}),
]


def test_simulator_and_verify_agree_on_what_slips_and_tips_and_when():
    slipping_runs = 0
    for stem, controller, kw in RUNS:
        run = slipplan.simulate(load_problem(ROOT / "problems" / f"{stem}.toml"), controller,
                                **kw)
        replay = verify(run).by_name()
        sim = _simulated(run)
        assert set(sim) == set(replay)
        for name, (disturbed, tipped, first) in sim.items():
            mj = replay[name]
            mj_disturbed = mj.tipped or mj.max_slide_m > SLIP_DISTANCE
            assert disturbed == mj_disturbed, (stem, controller, name, sim[name], mj)
            if tipped:
                assert mj.tipped, (stem, controller, name, mj)
            if first is not None and not mj.tipped:
                assert mj.first_slip_time_s == pytest.approx(first, abs=0.1), (stem, name)
        slipping_runs += any(d for d, _, _ in sim.values())
        if stem == "delivery_box_bottle":  # the bottle tips, in both
            assert sim["bottle"][1] and replay["bottle"].tipped
    assert slipping_runs >= 5


# ---------------------------------------------------------------------------
# The command line and the API
# ---------------------------------------------------------------------------
SINE = ROOT / "problems" / "paper_sine.toml"


def test_cli_replays_a_plan_csv_and_a_run_csv(tmp_path, capsys):
    plan_csv, run_csv = tmp_path / "plan.csv", tmp_path / "run.csv"
    assert main(["plan", str(SINE), "--csv", str(plan_csv)]) == 0
    code = main(["simulate", str(SINE), "--controller", "curvature", "--csv", str(run_csv)])
    assert code == EXIT_LOAD_LOST  # the block slides off; the run is still written
    out_json, out_png = tmp_path / "v.json", tmp_path / "v.png"
    assert main(["verify", str(SINE), "--plan-csv", str(plan_csv), "--time-scale", "1.05",
                 "--json", str(out_json), "--plot", str(out_png)]) == 0
    data = json.loads(out_json.read_text())
    assert [list(o) for o in data["objects"]] == [KEYS]
    assert data["time_scale"] == 1.05 and data["source"] == "plan"
    assert data["objects"][0]["max_slide_m"] > 5e-3  # 5 % too fast on a friction-bound plan
    assert out_png.stat().st_size > 0
    # the CSV replays as the plan itself does
    direct = verify(slipplan.plan(load_problem(SINE)), time_scale=1.05).objects[0]
    assert data["objects"][0]["max_slide_m"] == pytest.approx(direct.max_slide_m, rel=0.02)
    assert main(["verify", str(SINE), "--run-csv", str(run_csv), "--json", str(out_json)]) == 0
    block = json.loads(out_json.read_text())["objects"][0]
    assert block["first_slip_time_s"] is not None and not block["tipped"]
    assert "SLID: block" in capsys.readouterr().out


@pytest.mark.parametrize("args,message", [
    (["--time-scale", "0"], "must be a positive number"),
    (["--time-scale", "-1"], "must be a positive number"),
    (["--plan-csv", "{problem}"], "is not a plan CSV"),
    (["--run-csv", "{plan}"], "is not a run CSV"),
])
def test_cli_bad_input_is_one_line_exit_2(tmp_path, capsys, args, message):
    plan_csv = tmp_path / "plan.csv"
    plan_csv.write_text("t_s,s_m,v_mps,a_mps2\n0,0,0,1\n1,0.5,1,0\n")
    args = [a.format(problem=SINE, plan=plan_csv) for a in args]
    out = tmp_path / "v.json"
    assert main(["verify", str(SINE), *args, "--json", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and "Traceback" not in err[0]
    assert not out.exists()


def test_bad_rows_name_the_file_column_and_row(tmp_path, write_problem):
    short = write_problem("name='t'\n[course]\ntype='line'\nlength=1.0\n[robot]\ntread=0.3\n"
                          "max_wheel_speed=1.0\n[[objects]]\nname='cup'\nposition=[0.1,0.0]\n"
                          "mu_static=0.3\n")
    csv = tmp_path / "p.csv"
    csv.write_text("t_s,s_m,v_mps,a_mps2\n0,0,0,1\n1,0.5,1,x\n")
    with pytest.raises(ProblemError, match=r"p\.csv.*a_mps2.*row 2"):
        slipplan.physics.read_csv(csv, "plan", load_problem(short))
    csv.write_text("t_s,s_m,v_mps,a_mps2\n0,0,0,1\n1,2.5,1,0\n")  # off a 1 m course
    with pytest.raises(ProblemError, match="off the course"):
        slipplan.physics.read_csv(csv, "plan", load_problem(short))
    nothing = write_problem("name='t'\n[course]\ntype='line'\nlength=1.0\n[robot]\ntread=0.3\n"
                            "max_wheel_speed=1.0\n", "none.toml")
    assert main(["verify", str(nothing)]) == 2


def test_without_mujoco_verify_says_how_to_install(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco raises ImportError
    assert main(["verify", str(SINE)]) == 2
    err = capsys.readouterr().err
    assert 'pip install "slipplan[physics]"' in err and "Traceback" not in err
    with pytest.raises(ProblemError, match="physics"):
        verify(None)


def test_import_slipplan_does_not_import_mujoco():
    code = "import sys, slipplan; slipplan.verify; print('mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120)
    assert out.stdout.strip() == "False"


def test_api_refuses_what_it_cannot_replay():
    with pytest.raises(ProblemError, match="positive"):
        verify(slipplan.plan(load_problem(SINE)), time_scale=0.0)
    with pytest.raises(ProblemError, match="Plan, a Run"):
        verify("plan.csv")
