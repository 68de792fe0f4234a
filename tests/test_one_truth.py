"""One truth across commands: ``check``, ``plan`` and ``simulate`` agree on every file.

The corpus is every bundled problem, the bad-input values of ``tests/test_hostile.py``
(``ISSUE_CASES``), a seeded sample of its mutated files (``_cases``) and the cases of
issue 24 (a curvature jump with ``curvature_jump = "error"``, ``v_start`` above what the
constraints allow). For each file the three commands must agree on accept or refuse,
on the exit code and on the one line of the refusal. ``simulate`` runs the greedy
speed command with a 0.05 s time limit (``[tracking] time_limit``, which no command's
verdict depends on; the ``plan`` controller makes the same validation first, see the
tests at the end), so that the loop costs nothing.
"""

from __future__ import annotations

import contextlib
import io
import json
import tomllib
from pathlib import Path

import pytest
from test_hostile import ISSUE_CASES, PROBLEMS, _cases, _get, dumps

from slipplan.cli import main

ROOT = Path(__file__).resolve().parents[1]
#: Mutated files of the hostile corpus sampled here (seeded, as the hostile test's).
SAMPLE = 40
SEED = 20261224
#: Exit code of a run that completed but lost load (the simulate outcome, not a refusal).
ACCEPTED = {"check": (0,), "plan": (0,), "simulate": (0, 5)}


def _run(*argv: str) -> tuple[int, str]:
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = main(list(argv))
    return code, err.getvalue()


def _with_short_run(raw: bytes) -> bytes:
    """The file with ``[tracking] time_limit = 0.05`` when it is TOML with a table
    there (else unchanged: it is refused before any run)."""
    try:
        doc = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError, RecursionError):
        return raw
    tracking = doc.setdefault("tracking", {})
    if not isinstance(tracking, dict):
        return raw
    tracking["time_limit"] = 0.05
    try:
        return dumps(doc).encode()
    except (TypeError, ValueError, RecursionError):
        return raw


def _corpus():
    for p in PROBLEMS:
        yield p.name, p.read_bytes()
    for name, path, value, _ in ISSUE_CASES:
        doc = tomllib.loads((ROOT / "problems" / f"{name}.toml").read_text())
        _get(doc, path[:-1])[path[-1]] = value
        yield f"{name}.toml", dumps(doc).encode()
    dbb = tomllib.loads((ROOT / "problems" / "delivery_box_bottle.toml").read_text())
    yield "delivery_box_bottle.toml", dumps({**dbb, "plan": {"curvature_jump": "error"}}).encode()
    ww = tomllib.loads((ROOT / "problems" / "warehouse_waypoints.toml").read_text())
    yield "warehouse_waypoints.toml", dumps({**ww, "plan": {"v_start": 2.0}}).encode()
    yield "warehouse_waypoints.toml", dumps({**ww, "plan": {"v_end": 5.0}}).encode()
    for name, raw, _, _ in _cases(SAMPLE, SEED):
        yield name, raw


def test_check_plan_and_simulate_agree_on_every_file(tmp_path):
    seen: dict[int, int] = {}
    for i, (name, raw) in enumerate(_corpus()):
        case = tmp_path / f"c{i}"
        case.mkdir()
        path = case / name
        path.write_bytes(_with_short_run(raw))
        verdicts = {
            "check": _run("check", str(path)),
            "plan": _run("plan", str(path), "--csv", str(case / "p.csv")),
            "simulate": _run("simulate", str(path), "--controller", "greedy",
                             "--json", str(case / "r.json")),
        }
        tag = f"#{i} {name}: {verdicts}"
        accepted = {cmd: code in ACCEPTED[cmd] for cmd, (code, _) in verdicts.items()}
        assert len(set(accepted.values())) == 1, tag
        if not accepted["plan"]:
            codes = {code for code, _ in verdicts.values()}
            lines = {err for _, err in verdicts.values()}
            assert len(codes) == 1 and len(lines) == 1, tag  # same code, same message
            assert not (case / "p.csv").exists() and not (case / "r.json").exists(), tag
        seen[verdicts["plan"][0]] = seen.get(verdicts["plan"][0], 0) + 1
    # the corpus reaches every verdict: accepted, bad input, infeasible
    assert seen.get(0, 0) >= len(PROBLEMS) and seen.get(2, 0) > 10 and seen.get(3, 0) >= 2, seen


def _file_with(tmp_path: Path, name: str, **plan) -> Path:
    doc = tomllib.loads((ROOT / "problems" / name).read_text())
    doc["plan"] = {**doc.get("plan", {}), **plan}
    path = tmp_path / name
    path.write_text(dumps(doc))
    return path


def test_the_plan_controller_refuses_as_plan_does(tmp_path):
    """The default controller (``plan``) validates the file before it predicts anything."""
    for path in (_file_with(tmp_path, "warehouse_waypoints.toml", v_start=2.0),):
        code_plan, err_plan = _run("plan", str(path))
        code_sim, err_sim = _run("simulate", str(path))
        code_cmp, err_cmp = _run("compare", str(path))
        assert code_plan == code_sim == code_cmp == 3
        assert err_plan == err_sim == err_cmp and "v_start = 2 m/s exceeds" in err_plan
    path = _file_with(tmp_path, "delivery_box_bottle.toml", curvature_jump="error")
    results = {_run(cmd, str(path)) for cmd in ("check", "plan", "simulate", "compare")}
    assert len(results) == 1 and next(iter(results))[0] == 2, results


def test_simulate_starts_at_v_start_and_compares_with_the_plan_plan_prints(tmp_path):
    path = _file_with(tmp_path, "waiter_tray.toml", v_start=0.5)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["plan", str(path), "--json", str(tmp_path / "p.json")]) == 0
    planned = json.loads((tmp_path / "p.json").read_text())["traversal_time_s"]
    code, _ = _run("simulate", str(path), "--csv", str(tmp_path / "r.csv"),
                   "--json", str(tmp_path / "r.json"))
    assert code == 0
    run = json.loads((tmp_path / "r.json").read_text())
    assert run["reference_time_s"] == pytest.approx(planned, rel=1e-9)
    lines = (tmp_path / "r.csv").read_text().splitlines()
    header = lines[0].split(",")
    first = dict(zip(header, lines[1].split(","), strict=True))
    assert float(first["t_s"]) == 0.0
    assert float(first["v_mps"]) == pytest.approx(0.5, abs=1e-12)
    # a standing start would be slower than the plan from 0.5 m/s by far more than 1 %
    assert run["completion_time_s"] == pytest.approx(planned, rel=0.03)


def test_a_lost_load_exits_5_after_writing_its_outputs(tmp_path, capsys):
    """The paper's greedy run (Sec. 6.1) loses the block: exit 5 (cli.EXIT_LOAD_LOST),
    its JSON and CSV written; the planned run keeps it: exit 0."""
    from slipplan.cli import EXIT_LOAD_LOST

    sine = ROOT / "problems" / "paper_sine.toml"
    out = {k: tmp_path / f"g.{k}" for k in ("json", "csv")}
    code = main(["simulate", str(sine), "--controller", "greedy", "--json", str(out["json"]),
                 "--csv", str(out["csv"])])
    printed = capsys.readouterr().out
    assert EXIT_LOAD_LOST == 5 and code == EXIT_LOAD_LOST
    rec = json.loads(out["json"].read_text())
    assert rec["objects_lost"] == ["block"] and not rec["load_intact"]
    assert out["csv"].read_text().count("\n") > 100
    assert printed.startswith("LOAD LOST: block")
    assert main(["simulate", str(sine), "--controller", "plan"]) == 0
