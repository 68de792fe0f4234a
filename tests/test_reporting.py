"""What a plan reports: each load constraint's margin, and each setting's source.

The margins achieved are checked against the CSV's own utilisation columns (an
independent reading of the same plan); the override rule (a command-line value replaces
the file's, in ``plan`` and in ``batch`` alike) against plans made with the value given
in the file.
"""

from __future__ import annotations

import csv
import io
import json
import tomllib
from pathlib import Path

import pytest
from test_hostile import dumps

import slipplan
from slipplan.cli import main

ROOT = Path(__file__).resolve().parents[1]


def _cli(capsys, *argv: str) -> tuple[int, str]:
    code = main(list(argv))
    return code, capsys.readouterr().out


def test_margins_of_friction_rotation_and_tipping_match_the_csv(tmp_path, capsys):
    path = ROOT / "problems" / "delivery_box_bottle.toml"
    code, out = _cli(capsys, "plan", str(path), "--csv", str(tmp_path / "p.csv"),
                     "--json", str(tmp_path / "p.json"))
    assert code == 0
    rows = list(csv.DictReader(io.StringIO((tmp_path / "p.csv").read_text())))
    rec = json.loads((tmp_path / "p.json").read_text())
    for kind, prefix in (("friction", "slip_util_"), ("rotation", "rot_util_"),
                         ("tipping", "tip_util_")):
        peak = max(float(r[c]) for r in rows for c in r if c.startswith(prefix))
        assert rec["peak_utilisations"][kind] == pytest.approx(peak, rel=1e-8)
        assert rec["margins_achieved"][kind] == pytest.approx(1.0 / peak, rel=1e-8)
        assert f"{kind} {1.0 / peak:#.3g} x" in out
    # the bottle's tipping binds: the summary says so, not only friction's 1.3 x
    assert rec["margins_achieved"]["tipping"] == pytest.approx(1.0, abs=1e-4)
    assert rec["margins_achieved"]["friction"] > 1.2


def test_margins_absent_where_no_object_has_the_constraint():
    plan = slipplan.plan(slipplan.load_problem(ROOT / "problems" / "paper_sine.toml"))
    assert plan.margins_achieved["rotation"] is None
    assert plan.margins_achieved["tipping"] is None
    assert plan.margins_achieved["friction"] == pytest.approx(plan.margin_achieved)
    assert "rotation" not in plan.summary() and "tipping" not in plan.summary()


def test_a_command_line_margin_replaces_the_files_in_plan_and_batch(tmp_path, capsys):
    path = ROOT / "problems" / "waiter_tray.toml"  # friction_margin = 1.25 in the file
    doc = tomllib.loads(path.read_text())
    doc["plan"]["friction_margin"] = 1.2
    same = tmp_path / "tray_12.toml"
    same.write_text(dumps(doc))
    in_file = slipplan.plan(slipplan.load_problem(same)).traversal_time

    code, out = _cli(capsys, "plan", str(path), "--friction-margin", "1.2",
                     "--json", str(tmp_path / "p.json"))
    assert code == 0 and "planned with friction margin 1.2 (command line)" in out
    rec = json.loads((tmp_path / "p.json").read_text())
    assert rec["settings"]["friction_margin"] == {"value": 1.2, "source": "command line"}
    assert rec["traversal_time_s"] == pytest.approx(in_file, rel=1e-12)

    code, out = _cli(capsys, "plan", str(path))
    assert "planned with friction margin 1.25 (file)" in out

    code, out = _cli(capsys, "batch", str(path), "--out", str(tmp_path / "b"),
                     "--friction-margin", "1.2", "--jobs", "1")
    assert code == 0 and "friction margin 1.2 (command line)" in out
    row = next(csv.DictReader(io.StringIO((tmp_path / "b" / "summary.csv").read_text())))
    assert float(row["friction_margin"]) == 1.2
    assert row["friction_margin_source"] == "command line"
    assert float(row["traversal_time_s"]) == pytest.approx(in_file, rel=1e-8)


def test_sources_in_the_api():
    problem = slipplan.load_problem(ROOT / "problems" / "waiter_tray.toml")
    plan = slipplan.plan(problem, friction_margin=1.5)
    assert plan.setting_sources["friction_margin"] == "override"
    assert plan.setting_sources["grid_tolerance"] == "default"
    assert slipplan.plan(problem).setting_sources["friction_margin"] == "file"
    assert slipplan.plan(problem).setting_sources["backend"] == "default"
    assert slipplan.plan(problem, "toppra").setting_sources["backend"] == "override"
    changed = problem.with_plan(friction_margin=1.1, v_end=0.0)
    assert slipplan.plan(changed).setting_sources["friction_margin"] == "file"
    assert slipplan.plan(changed).setting_sources["v_end"] == "problem"
