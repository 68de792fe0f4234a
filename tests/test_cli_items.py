"""The command line's small promises of issue 24: an option does something or is
refused, batch takes plan's options, and every help text says one default."""

from __future__ import annotations

import contextlib
import csv
import io
import json
from pathlib import Path

import pytest

from slipplan.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
SEC62 = ROOT / "problems" / "paper_sec62.toml"


def _run(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


def test_compare_refuses_an_option_of_a_controller_it_does_not_run(tmp_path):
    code, _, err = _run("compare", str(SEC62), "--replan-period", "0.2",
                        "--json", str(tmp_path / "c.json"))
    assert code == 2 and "tracking.replan_period" in err and "--controllers" in err
    assert not (tmp_path / "c.json").exists()
    code, _, err = _run("compare", str(SEC62), "--controllers", "greedy,fast")
    assert code == 2 and "unknown controller 'fast'" in err


def test_compare_runs_the_controllers_named(tmp_path):
    out = tmp_path / "c.json"
    code, _, _ = _run("compare", str(SEC62), "--controllers", "curvature,greedy",
                      "--stop-time", "3", "--json", str(out))
    runs = json.loads(out.read_text())
    assert [r["controller"] for r in runs] == ["curvature", "greedy"]
    assert code == (5 if any(not r["load_intact"] for r in runs) else 0)
    greedy = runs[1]
    assert greedy["completed"] is False  # the stop command at 3 s, applied to greedy only


@pytest.mark.parametrize("args,key", [
    (("--disturbance-duration", "2"), "tracking.disturbance_duration"),
    (("--disturbance-kind", "servo"), "tracking.disturbance_kind"),
    (("--disturbance-time", "1", "--disturbance-servo-accel", "0.5"),
     "tracking.disturbance_servo_accel"),
])
def test_a_disturbance_option_without_its_disturbance_is_refused(args, key):
    code, _, err = _run("simulate", str(SEC62), "--controller", "greedy", *args)
    assert code == 2 and key in err and err.count("\n") == 1


def test_a_disturbance_option_with_its_disturbance_applies(tmp_path):
    """The hold disturbance from t = 1 s: for 0.5 s the greedy ramp resumes by 3.9 s,
    for 3 s the speed is still held there."""
    speeds = {}
    for d in ("0.5", "3"):
        path = tmp_path / f"r{d}.csv"
        code, _, _ = _run("simulate", str(SEC62), "--controller", "greedy",
                          "--disturbance-time", "1", "--disturbance-duration", d,
                          "--csv", str(path))
        assert code in (0, 5)
        rows = list(csv.DictReader(io.StringIO(path.read_text())))
        speeds[d] = {round(float(r["t_s"]), 2): float(r["v_mps"]) for r in rows}
    held, resumed = speeds["3"], speeds["0.5"]
    assert held[3.9] <= held[1.0] * 1.001 + 1e-4
    assert resumed[3.9] > resumed[1.0] + 0.02


def test_batch_takes_the_robot_options_of_plan(tmp_path, capsys):
    code, _, _ = _run("plan", str(SEC62), "--max-jerk", "0.5", "--json", str(tmp_path / "p.json"))
    assert code == 0
    planned = json.loads((tmp_path / "p.json").read_text())["traversal_time_s"]
    code, _, _ = _run("batch", str(SEC62), "--out", str(tmp_path / "b"), "--max-jerk", "0.5",
                      "--jobs", "1")
    assert code == 0
    row = next(csv.DictReader(io.StringIO((tmp_path / "b" / "summary.csv").read_text())))
    assert float(row["traversal_time_s"]) == pytest.approx(planned, rel=1e-8)
    code, _, _ = _run("plan", str(SEC62), "--json", str(tmp_path / "q.json"))
    free = json.loads((tmp_path / "q.json").read_text())["traversal_time_s"]
    assert planned > free * 1.003  # the limit acted


def test_every_help_text_gives_one_default_and_points_somewhere():
    parser = build_parser()
    sub = parser._subparsers._group_actions[0].choices
    for name, p in sub.items():
        for action in p._actions:
            text = action.help or ""
            assert text.count("(default") <= 1, (name, action.dest, text)
            assert "see periodic" not in text, (name, action.dest)
