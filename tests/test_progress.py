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
