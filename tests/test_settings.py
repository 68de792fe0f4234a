"""Settings that check themselves, registries that are the only list, and the README API.

The checks are driven by the declarations, but what they test is the behaviour of the
constructors, the loader, the overrides and the command line: a field whose rule were
lost somewhere would fail here.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

import slipplan
from slipplan.cli import build_parser, main
from slipplan.course import ArcSegment, ClothoidSegment, LineSegment
from slipplan.errors import ProblemError
from slipplan.planning import BACKENDS
from slipplan.planning.toppra_backend import ToppraBackend, ToppraOptions
from slipplan.problem import PlanSettings, TrackingSettings, load_problem
from slipplan.robot import CarriedObject, Robot, Tray
from slipplan.settings import specs
from slipplan.tracking import SPEED_COMMANDS, SpeedCommand, compare, simulate

ROOT = Path(__file__).resolve().parents[1]
PAPER_SINE = ROOT / "problems" / "paper_sine.toml"

#: Minimal valid constructor arguments of each settings type.
VALID = {
    PlanSettings: {},
    TrackingSettings: {},
    ToppraOptions: {},
    Robot: {"tread": 0.3, "max_wheel_speed": 1.0},
    CarriedObject: {"name": "cup", "mu_static": 0.3, "position": (0.1, 0.0)},
    Tray: {"outline": ((0, 0), (1, 0), (1, 1))},
    LineSegment: {"length": 1.0},
    ArcSegment: {"radius": 1.0, "angle": 1.0},
    ClothoidSegment: {"length": 1.0, "curvature_end": 1.0},
}


def _bad_values(spec):
    """Values each declared number must refuse: out of range, NaN, of the wrong type."""
    out = [float("nan"), "1", True]
    if spec.kind == "int":
        out.append(2.5)
    for bound in (spec.ge, spec.gt):
        if bound is not None:
            out.append(bound - 1.0 if spec.kind == "float" else int(bound) - 1)
    if spec.gt is not None:
        out.append(spec.gt)
    for bound in (spec.le, spec.lt):
        if bound is not None:
            out.append(bound * 2 + 1)
    if spec.lt is not None:
        out.append(spec.lt)
    if spec.ne is not None:
        out.append(spec.ne)
    if not spec.allow_inf:
        out.append(math.inf)
    return out


CASES = [
    (cls, name, value)
    for cls in VALID
    for name, spec in specs(cls).items()
    if spec.kind in ("float", "int")
    for value in _bad_values(spec)
]


@pytest.mark.parametrize("cls,name,value", CASES,
                         ids=[f"{c.__name__}.{n}={v!r}" for c, n, v in CASES])
def test_every_declared_number_is_checked_on_construction(cls, name, value):
    spec = specs(cls)[name]
    with pytest.raises(ProblemError) as info:
        cls(**{**VALID[cls], name: value})
    err = info.value
    assert err.key is not None and err.key.split(".")[-1] == name
    assert repr(value) in str(err) or str(value) in str(err)
    if spec.unit not in ("", "-") and spec.kind == "float":
        assert f"({spec.unit})" in str(err), str(err)


@pytest.mark.parametrize("cls,name", [(c, n) for c in VALID for n, s in specs(c).items()
                                      if s.kind == "str" and s.allowed()])
def test_every_declared_choice_is_checked(cls, name):
    with pytest.raises(ProblemError, match=r"must be one of .*got 'bogus'"):
        cls(**{**VALID[cls], name: "bogus"})


def test_issue_examples_are_refused():
    with pytest.raises(ProblemError, match=r"plan\.friction_margin: must be >= 1.*0\.5"):
        PlanSettings(friction_margin=0.5)
    with pytest.raises(ProblemError, match=r"plan\.toppra\.polygon_sides: must be >= 8"):
        ToppraOptions(polygon_sides=3)
    with pytest.raises(
        ProblemError, match=r"tracking\.lookahead: must be >= 0\.0001 and <= 100 \(m\), got -1"
    ):
        TrackingSettings(lookahead=-1)
    with pytest.raises(ProblemError, match=r"tracking\.d_negative: must be one of"):
        TrackingSettings(d_negative="bogus")


def test_defaults_are_valid_and_replace_checks_and_clears():
    t = TrackingSettings(stop_time=8.0)
    assert t.replace(stop_time=None).stop_time is None  # None restores the default
    assert t.replace(stop_distance=1.0).stop_time is None  # exclusive: the other clears
    with pytest.raises(ProblemError, match=r"did you mean 'lookahead'"):
        t.replace(lookahed=0.2)
    with pytest.raises(ProblemError, match=r"tracking\.lookahead"):
        t.replace(lookahead=0.0)
    with pytest.raises(ProblemError, match="at most one of grid_step and grid_points"):
        PlanSettings(grid_step=0.01, grid_points=100)


def test_a_file_value_can_be_cleared_by_an_override():
    problem = load_problem(PAPER_SINE).with_tracking(stop_time=8.0)
    early = simulate(problem, "greedy")
    assert not early.completed  # the stop command at 8 s halts it short of the end
    run = simulate(problem, "greedy", stop_time=None)
    assert run.settings.stop_time is None
    assert run.completed  # it stopped where the course needed it
    assert run.completion_time > early.simulated_time


def test_unknown_keys_suggest_the_closest(write_problem):
    from conftest import BASE

    text = BASE.replace("mu_static = 0.3", "mu_statc = 0.3")
    with pytest.raises(ProblemError, match=r"objects\[0\]\.mu_statc: unknown key \(did you "
                                           r"mean 'mu_static'\?"):
        load_problem(write_problem(text))


def test_segment_keys_from_a_file_carry_their_index(write_problem):
    text = """
[course]
type = "segments"
[[course.segments]]
type = "line"
length = 1.0
[[course.segments]]
type = "arc"
radius = 0.0
angle = 1.0
[robot]
tread = 0.3
max_wheel_speed = 1.0
[[objects]]
position = [0.0, 0.0]
mu_static = 0.3
"""
    with pytest.raises(
        ProblemError,
        match=r"course\.segments\[1\]\.radius: must be .*magnitude >= 0\.0001 \(m\), got 0\.0",
    ):
        load_problem(write_problem(text))


def _choices(help_text: str, flag: str) -> list[str]:
    match = re.search(re.escape(flag) + r" \{([^}]*)\}", help_text)
    assert match, help_text
    return match.group(1).split(",")


def test_cli_choices_are_the_registries():
    parser = build_parser()
    sub = parser._subparsers._group_actions[0].choices  # argparse's API for subcommands
    assert _choices(sub["plan"].format_help(), "--backend") == list(BACKENDS)
    assert _choices(sub["simulate"].format_help(), "--controller") == list(SPEED_COMMANDS)


@pytest.fixture
def extra_backend():
    @BACKENDS.register
    class Toppra16(ToppraBackend):
        """A test backend: TOPP-RA with a coarse polygon by default."""

        name = "toppra16"

    yield Toppra16
    BACKENDS.unregister("toppra16")


def test_a_new_backend_is_one_registration(extra_backend, capsys):
    problem = load_problem(PAPER_SINE)
    coarse = slipplan.plan(problem, "toppra16", polygon_sides=16)
    fine = slipplan.plan(problem, "toppra")
    # a 16-gon gives away cos(pi/16) of the friction budget: a slower plan
    assert coarse.traversal_time > fine.traversal_time * 1.005
    assert coarse.backend == "toppra16"
    assert main(["plan", str(PAPER_SINE), "--backend", "toppra16"]) == 0
    assert "toppra16" in capsys.readouterr().out


@pytest.fixture
def extra_command():
    @SPEED_COMMANDS.register
    class Crawl(SpeedCommand):
        """A test speed command: a tenth of the speed cap, stopping at the end."""

        name = "crawl"

        def desired_speed(self, inp):
            return 0.0 if inp.remaining <= 0.05 else 0.1 * min(inp.v_cap, 0.5)

    yield Crawl
    SPEED_COMMANDS.unregister("crawl")


def test_a_new_speed_command_is_one_registration(extra_command):
    problem = load_problem(PAPER_SINE)
    run = simulate(problem, "crawl", limiter=False)
    assert run.controller == "crawl"
    assert 0 < max(run.v) <= 0.05 + 1e-6
    assert [r.controller for r in compare(problem, time_limit=5.0)][-1] == "crawl"


def test_no_module_imports_another_modules_private_name():
    statement = re.compile(r"^\s*from (slipplan[\w.]*) import (\([^)]*\)|[^\n]*)", re.M)
    offenders = []
    files = list((ROOT / "slipplan").rglob("*.py")) + list((ROOT / "notebooks").glob("*.py"))
    for path in files:
        for m in statement.finditer(path.read_text()):
            names = re.findall(r"\b\w+\b", m.group(2).split("#")[0])
            offenders += [f"{path.name}: {m.group(1)}.{n}" for n in names if n.startswith("_")]
    assert offenders == []


def test_readme_python_api_runs_as_written(tmp_path):
    """The README's Python blocks run, from the repository root, as a user would."""
    readme = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", readme, flags=re.S)
    assert blocks
    code = blocks[0].replace('"profile.csv"', repr(str(tmp_path / "profile.csv")))
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "profile.csv").exists()
