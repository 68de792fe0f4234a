"""Batch planning over a directory with good, bad and infeasible files, and sweeps and
batches on a real dask.distributed cluster."""

from __future__ import annotations

import csv
import hashlib
import shutil
import warnings

import numpy as np
import pytest
from conftest import ROOT

from slipplan.batch import SUMMARY_COLUMNS, batch
from slipplan.cli import main
from slipplan.course import Line
from slipplan.errors import ProblemError
from slipplan.planning import plan
from slipplan.problem import Problem, load_problem
from slipplan.robot import CarriedObject, Robot
from slipplan.sweep import on_dask, sweep, traversal_time

GOOD = ("paper_sec62", "warehouse_waypoints", "delivery_box_bottle")
BAD = 'name = "bad"\n[course]\ntype = "line"\nlength = 2.0\n[robot]\ntread = 0.3\n' \
      'max_wheel_speed = 1.0\n[[objects]]\nposition = [0.1, 0.0]\nmu_statc = 0.3\n'


@pytest.fixture
def fleet(tmp_path):
    """A directory of three good problems, one bad file and one infeasible problem."""
    src = tmp_path / "routes"
    src.mkdir()
    for stem in GOOD:
        shutil.copy(ROOT / "problems" / f"{stem}.toml", src)
    (src / "typo.toml").write_text(BAD)
    text = (ROOT / "problems" / "paper_sine.toml").read_text()
    assert "v_start = 0.0" in text
    (src / "too_fast.toml").write_text(text.replace("v_start = 0.0", "v_start = 5.0"))
    (src / "notes.txt").write_text("not a problem")
    return src


def read_summary(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_batch_over_a_directory_plans_the_good_and_reports_the_rest(fleet, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["batch", str(fleet), "--out", str(out), "--jobs", "2"])
    assert code == 2  # some input was bad (it outranks the infeasible one)
    stdout, stderr = capsys.readouterr()
    rows = {r["name"] or r["problem"]: r for r in read_summary(out / "summary.csv")}
    assert list(read_summary(out / "summary.csv")[0]) == list(SUMMARY_COLUMNS)
    assert len(rows) == 5  # notes.txt is not a problem file
    statuses = sorted(r["status"] for r in rows.values())
    assert statuses == ["bad_input", "infeasible", "planned", "planned", "planned"]
    for stem in GOOD:
        path = fleet / f"{stem}.toml"
        row = next(r for r in rows.values() if r["problem"] == str(path))
        ref = plan(load_problem(path))
        assert float(row["traversal_time_s"]) == pytest.approx(ref.traversal_time, rel=1e-8)
        assert float(row["peak_friction_utilisation"]) == pytest.approx(
            ref.max_friction_utilisation, rel=1e-8)
        assert row["input_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
        profile = np.genfromtxt(out / row["profile"], delimiter=",", names=True,
                                dtype=None, encoding="utf-8")
        np.testing.assert_allclose(profile["v_mps"], ref.v, rtol=1e-8, atol=1e-9)
        assert f"planned {path}" in stdout
    bad = next(r for r in rows.values() if r["status"] == "bad_input")
    assert "did you mean 'mu_static'" in bad["error"] and bad["profile"] == ""
    infeasible = next(r for r in rows.values() if r["status"] == "infeasible")
    assert infeasible["problem"].endswith("too_fast.toml") and "v_start = 5" in infeasible["error"]
    assert stderr.count("\n") == 2 and "error: " in stderr and "infeasible: " in stderr
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [f"{s}.csv" for s in GOOD] + ["summary.csv"])
    assert "5 problem(s): 3 planned, 1 infeasible, 1 bad input" in stdout


def test_batch_exit_codes(fleet, tmp_path):
    (fleet / "typo.toml").unlink()
    assert main(["batch", str(fleet), "--out", str(tmp_path / "a")]) == 3  # infeasible
    (fleet / "too_fast.toml").unlink()
    assert main(["batch", str(fleet), "--out", str(tmp_path / "b"), "--jobs", "1",
                 "--dt", "0.05"]) == 0
    header = (tmp_path / "b" / "paper_sec62.csv").read_text().splitlines()[0]
    assert header.startswith("t_s,s_m,x_m") and "binding" not in header  # sampled in time


def test_batch_refuses_what_it_cannot_do_before_planning(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["batch", str(empty), "--out", str(tmp_path / "o")]) == 2
    assert "has no *.toml file" in capsys.readouterr().err
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    for d in (a, b):
        shutil.copy(ROOT / "problems" / "paper_sec62.toml", d)
    assert main(["batch", str(a), str(b), "--out", str(tmp_path / "o")]) == 2
    assert "would both write the profile 'paper_sec62.csv'" in capsys.readouterr().err
    (tmp_path / "file").write_text("x")
    with pytest.raises(ProblemError, match="is not a directory"):
        batch([a], tmp_path / "file")
    assert not (tmp_path / "o").exists()


def _mu_problem(mu: float) -> Problem:
    obj = CarriedObject(name="cup", position=(0.1, 0.02), mu_static=mu)
    return Problem(course=Line(2.0), robot=Robot(0.3, 50.0), objects=(obj,))


def test_sweep_and_batch_on_a_dask_cluster_equal_the_local_run(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    problems = [_mu_problem(mu) for mu in (0.1, 0.2, 0.35, 0.5)]
    local = sweep(traversal_time, problems, n_jobs=1)
    files = [ROOT / "problems" / f"{s}.toml" for s in GOOD]
    local_batch = batch(files, tmp_path / "local", n_jobs=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ResourceWarning)
        cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                           dashboard_address=None)
        try:
            with on_dask(cluster.scheduler_address) as client:
                workers = client.scheduler_info()["workers"]
                assert len(workers) == 2  # two real worker processes
                remote = sweep(traversal_time, problems, desc="dask")
                pids = client.run(lambda: __import__("os").getpid())
            remote_batch = batch(files, tmp_path / "dask", dask=cluster.scheduler_address)
        finally:
            cluster.close()
    assert len(set(pids.values())) == 2
    assert remote == local  # the same numbers, in the same order
    for a, b in zip(local_batch.items, remote_batch.items, strict=True):
        assert a.status == b.status == "planned" and a.problem == b.problem
        assert a.record["traversal_time_s"] == b.record["traversal_time_s"]
        assert a.profile_text == b.profile_text
    assert (tmp_path / "dask" / "summary.csv").exists()


def test_on_dask_refuses_an_unreachable_scheduler():
    pytest.importorskip("dask.distributed")
    with pytest.raises(ProblemError, match="cannot reach the Dask scheduler"):
        with on_dask("tcp://127.0.0.1:9"):
            pass
