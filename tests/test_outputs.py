"""Safe, traceable outputs: one path per output, '-' for standard output, write errors
naming the user's path, --version, plan --json, and the provenance of every JSON."""

from __future__ import annotations

import hashlib
import json
import os
import re
import tomllib

import numpy as np
import pytest
from conftest import ROOT

import slipplan
from slipplan.cli import main
from slipplan.errors import ProblemError
from slipplan.planning import plan
from slipplan.problem import load_problem

PAPER_SEC62 = ROOT / "problems" / "paper_sec62.toml"
WAITER = ROOT / "problems" / "waiter_tray.toml"


def sha256(path) -> str:
    return hashlib.sha256(open(path, "rb").read()).hexdigest()


def test_version_is_the_packages(capsys):
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert slipplan.__version__ == meta["project"]["version"]
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip() == f"slipplan {meta['project']['version']}"


def test_api_write_error_names_the_users_path(tmp_path, monkeypatch):
    p = plan(load_problem(PAPER_SEC62))
    target = tmp_path / "missing" / "x.csv"
    with pytest.raises(ProblemError) as err:
        p.to_csv(target)
    msg = str(err.value)
    assert repr(str(target)) in msg and "does not exist" in msg
    assert ".x.csv." not in msg  # never the temporary file

    def refused(src, dst):
        raise PermissionError(13, "Permission denied", src)  # names the temporary file

    import slipplan.outputs

    monkeypatch.setattr(slipplan.outputs.os, "replace", refused)
    with pytest.raises(ProblemError) as err:
        p.to_csv(tmp_path / "y.csv")
    assert str(err.value) == f"cannot write {str(tmp_path / 'y.csv')!r}: Permission denied"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "args,fragment",
    [
        (["--csv", "{d}/a.out", "--plot", "{d}/a.out"], "--plot: '{d}/a.out' is also the --csv"),
        (["--csv", "{d}/a.out", "--json", "{d}/./a.out"], "is also the --csv output"),
        (["--csv", "-", "--json", "-"], "--json: standard output is also the --csv output"),
        (["--plot", "-"], "--plot: standard output ('-') takes only text"),
    ],
)
def test_two_outputs_on_one_path_are_refused(tmp_path, capsys, args, fragment):
    args = [a.format(d=tmp_path) for a in args]
    assert main(["plan", str(PAPER_SEC62), *args]) == 2
    assert fragment.format(d=tmp_path) in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_link_to_another_output_is_the_same_file(tmp_path, capsys):
    (tmp_path / "a.csv").write_text("old")
    os.symlink(tmp_path / "a.csv", tmp_path / "b.json")
    assert main(["plan", str(PAPER_SEC62), "--csv", str(tmp_path / "a.csv"),
                 "--json", str(tmp_path / "b.json")]) == 2
    assert "is also the --csv output" in capsys.readouterr().err
    assert (tmp_path / "a.csv").read_text() == "old"


def test_dash_writes_the_data_to_stdout_and_the_summary_to_stderr(tmp_path, capsys):
    png = tmp_path / "p.png"
    assert main(["plan", str(PAPER_SEC62), "--csv", "-", "--plot", str(png)]) == 0
    out, err = capsys.readouterr()
    p = plan(load_problem(PAPER_SEC62))
    assert out == p.csv_text()
    summary, wrote = err.splitlines()
    assert summary.split(", planned in")[0] == p.summary().split(", planned in")[0]
    assert wrote == f"wrote {png}" and png.read_bytes()[:4] == b"\x89PNG"
    assert not (tmp_path / "-").exists()
    assert main(["plan", str(PAPER_SEC62), "--json", "-"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["traversal_time_s"] == pytest.approx(p.traversal_time, rel=1e-12)
    assert err.startswith(f"{p.backend}: traversal time")


def test_plan_json_is_the_plans_summary_with_provenance(tmp_path):
    out = tmp_path / "plan.json"
    assert main(["plan", str(WAITER), "--json", str(out), "--backend", "casadi"]) == 0
    rec = json.loads(out.read_text())
    assert rec["options"] == {"backend": "casadi"}  # what the command line changed
    p = plan(load_problem(WAITER), "casadi")
    assert rec["slipplan_version"] == slipplan.__version__
    assert rec["input_path"] == str(WAITER) and rec["input_sha256"] == sha256(WAITER)
    assert rec["backend"] == "casadi" and rec["status"] in ("optimal", "acceptable")
    assert rec["traversal_time_s"] == pytest.approx(p.traversal_time, rel=1e-6)
    for o in p.problem.objects:
        peaks = rec["peak_utilisation"][o.name]
        assert peaks["friction"] == pytest.approx(float(np.max(p.slip_util[o.name])), rel=1e-5)
        assert peaks["tipping"] == pytest.approx(float(np.max(p.tip_util[o.name])), rel=1e-5)
    assert rec["margin_achieved"] == pytest.approx(1 / rec["max_friction_utilisation"])
    assert rec["friction_margin"] == 1.25
    share = rec["binding_share"]
    assert sum(share.values()) == pytest.approx(1.0, abs=1e-12)
    # an independent count: the time of the stages whose start binds a load constraint
    dt = np.diff(p.t)
    load = np.array([b.startswith(("friction:", "tipping:", "rotation:"))
                     for b in p.binding[:-1]])
    assert rec["load_limited_share"] == pytest.approx(dt[load].sum() / dt.sum(), rel=1e-6)
    assert rec["grid"]["points"] == p.n_points
    assert rec["grid"]["min_step_m"] == pytest.approx(float(np.diff(p.s).min()))
    assert rec["solve_time_s"] > 0 and rec["iterations"] >= 1


def test_every_json_output_carries_version_path_and_digest(tmp_path):
    sim, cmp_ = tmp_path / "sim.json", tmp_path / "cmp.json"
    assert main(["simulate", str(PAPER_SEC62), "--json", str(sim)]) == 0
    assert main(["compare", str(PAPER_SEC62), "--json", str(cmp_)]) == 5  # greedy loses it
    records = [json.loads(sim.read_text()), *json.loads(cmp_.read_text())]
    assert len(records) == 4
    for rec in records:
        assert rec["slipplan_version"] == slipplan.__version__
        assert rec["input_path"] == str(PAPER_SEC62)
        assert rec["input_sha256"] == sha256(PAPER_SEC62)


def test_a_problem_built_in_python_has_no_input(tmp_path):
    p = load_problem(PAPER_SEC62).replace(source=None, source_sha256=None)
    rec = plan(p).record()
    assert rec["input_path"] is None and rec["input_sha256"] is None
    assert re.fullmatch(r"\d+\.\d+\.\d+.*", rec["slipplan_version"])
