"""Progress bars: shown on a terminal or when asked, silent in a pipe, never on stdout."""

from __future__ import annotations

import subprocess
import sys

import pytest

from slipplan import progress as prog

SCRIPT = """
import slipplan.progress as p
p.PROGRESS_DELAY = 0.0
for _ in p.progress(range(3), desc="work"):
    pass
print("done")
"""


def run(env_value):
    env = {"PATH": "/usr/bin:/bin"}
    if env_value is not None:
        env[prog.PROGRESS_ENV] = env_value
    return subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                          env=env, timeout=120, check=True)


def test_quiet_when_output_is_not_a_terminal():
    out = run(None)  # pipes: no terminal, no Jupyter
    assert out.stdout == "done\n" and out.stderr == ""
    assert run("0").stderr == ""


def test_forced_bar_goes_to_stderr_only():
    out = run("1")
    assert out.stdout == "done\n"
    assert "work" in out.stderr and "/3" in out.stderr


@pytest.mark.parametrize("value,expected", [("1", True), ("0", False)])
def test_environment_switch(monkeypatch, value, expected):
    monkeypatch.setenv(prog.PROGRESS_ENV, value)
    assert prog.progress_enabled() is expected
    bar = prog.progress(range(2))
    assert bar.disable is (not expected)
    assert list(bar) == [0, 1]  # a disabled bar still iterates


def test_a_fine_grid_plan_reports_its_steps_and_stage_count(monkeypatch):
    # The TOPP-RA passes count their stage LPs (two per stage backward, one forward).
    from slipplan.course import Line
    from slipplan.planning import plan
    from slipplan.problem import Problem
    from slipplan.robot import CarriedObject, Robot

    seen = []
    real_step = prog.Activity.step

    def step(self, name, total=None):
        seen.append((name, total))
        real_step(self, name, total)

    counted = []
    monkeypatch.setattr(prog.Activity, "step", step)
    monkeypatch.setattr(prog.Activity, "count", lambda self, n: counted.append(n))
    monkeypatch.setenv(prog.PROGRESS_ENV, "1")
    problem = Problem(course=Line(2.0), robot=Robot(0.3, 1.0),
                      objects=(CarriedObject(name="cup", position=(0.1, 0.0), mu_static=0.3),))
    p = plan(problem, grid_points=5001)
    n = p.n_points - 1
    assert [name for name, _ in seen][:2] == ["grid and constraints", f"toppra, {n} stages"]
    assert (f"toppra, {n} stages: stage LPs", 3 * n) in seen
    assert sum(counted) == pytest.approx(3 * n, abs=prog_chunk())
    monkeypatch.setenv(prog.PROGRESS_ENV, "0")
    counted.clear()
    plan(problem, grid_points=5001)
    assert counted == []  # nothing is counted for a hidden line


def prog_chunk() -> int:
    from slipplan.planning.toppra_backend import PROGRESS_CHUNK

    return PROGRESS_CHUNK
