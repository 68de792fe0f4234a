"""Problem files: what they accept, and a clear one-line error for everything else."""

from __future__ import annotations

import subprocess
import sys

import pytest
from conftest import BASE, PROBLEMS

from slipplan.cli import main
from slipplan.errors import ProblemError
from slipplan.problem import load_problem, parse_problem


def test_issue_example_is_accepted_as_written(write_problem):
    text = """
name = "paper-sine"          # optional
description = "..."          # optional
g = 9.81                     # optional
[course]
type = "sine"                # "line" | "arc" | "sine" | "waypoints" | "segments"
amplitude = 0.2              # sine: m
wavenumber = 4.19            # sine: rad/m
x_end = 3.0                  # sine: m
[robot]
tread = 0.35                 # m
max_wheel_speed = 0.8        # m/s
max_wheel_accel = 2.0        # m/s^2, optional
max_speed = 0.6              # m/s, optional
[[objects]]                  # one table per carried object, at least one
name = "cup"
position = [0.10, 0.05]      # m, robot frame
mu_static = 0.3
mu_kinetic = 0.25            # optional
mass = 0.3                   # kg, optional
[plan]                       # optional
v_start = 0.0                # m/s
v_end = 0.0                  # m/s
"""
    p = load_problem(write_problem(text))
    assert p.robot.tread == 0.35 and p.robot.max_speed == 0.6
    assert p.objects[0].mu_kinetic == 0.25 and p.objects[0].position == (0.1, 0.05)
    assert p.course.kind == "sine" and p.plan.v_end == 0.0
    assert p.course.length > 3.0


def test_defaults(write_problem):
    p = load_problem(write_problem(BASE))
    obj = p.objects[0]
    assert obj.mu_kinetic == obj.mu_static
    assert p.g == 9.81
    assert p.robot.max_wheel_accel == float("inf")


@pytest.mark.parametrize("path", PROBLEMS, ids=[p.stem for p in PROBLEMS])
def test_bundled_problems_pass_check(path, capsys):
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("ok: ") and out.count("\n") == 1


def _replace(old: str, new: str) -> str:
    assert old in BASE
    return BASE.replace(old, new)


BAD = [
    # (case id, file text, key path in message, fragment of message)
    ("not-toml", "this is [ not toml", None, "not valid TOML"),
    (
        "missing-table",
        BASE.split("[robot]")[0] + BASE.split("max_wheel_speed = 1.0")[1],
        "robot",
        "required key is missing",
    ),
    ("missing-key", _replace("mu_static = 0.3", ""), "objects[0].mu_static", "missing"),
    (
        "unknown-key",
        _replace("mu_static = 0.3", "mu_statc = 0.3"),
        "objects[0].mu_statc",
        "unknown key",
    ),
    ("unknown-root-key", BASE + "\nspeed = 3\n", "speed", "unknown key"),
    ("wrong-type", _replace("tread = 0.3", 'tread = "wide"'), "robot.tread", "expected a number"),
    ("bool-as-number", _replace("tread = 0.3", "tread = true"), "robot.tread", "expected a number"),
    ("nan", _replace("tread = 0.3", "tread = nan"), "robot.tread", "finite"),
    (
        "inf",
        _replace("max_wheel_speed = 1.0", "max_wheel_speed = inf"),
        "robot.max_wheel_speed",
        "finite",
    ),
    ("zero-tread", _replace("tread = 0.3", "tread = 0.0"), "robot.tread",
     ">= 0.0001 and <= 10 (m)"),
    (
        "negative-speed",
        _replace("max_wheel_speed = 1.0", "max_wheel_speed = -1.0"),
        "robot.max_wheel_speed",
        ">= 0.001 and <= 100 (m/s)",
    ),
    ("zero-length", _replace("length = 2.0", "length = 0"), "course.length",
     ">= 0.0001 and <= 100000 (m)"),
    (
        "zero-radius",
        _replace('type = "line"\nlength = 2.0', 'type = "arc"\nradius = 0.0\nangle = 1.0'),
        "course.radius",
        "0",
    ),
    ("mu-zero", _replace("mu_static = 0.3", "mu_static = 0.0"), "objects[0].mu_static",
     ">= 0.001 and <= 10"),
    (
        "mu-kinetic-too-big",
        _replace("mu_static = 0.3", "mu_static = 0.3\nmu_kinetic = 0.4"),
        "objects[0].mu_kinetic",
        "mu_static",
    ),
    (
        "one-waypoint",
        _replace('type = "line"\nlength = 2.0', 'type = "waypoints"\npoints = [[0.0, 0.0]]'),
        "course.points",
        "2",
    ),
    (
        "repeated-waypoint",
        _replace(
            'type = "line"\nlength = 2.0',
            'type = "waypoints"\npoints = [[0.0, 0.0], [1.0, 0.0], [1.0, 0.0]]',
        ),
        "course.points[2]",
        "repeat",
    ),
    ("unknown-course", _replace('type = "line"', 'type = "spiral"'), "course.type", "spiral"),
    ("no-objects", "objects = []\n" + BASE.split("[[objects]]")[0], "objects", "at least one"),
    (
        "position-and-region",
        _replace("position = [0.1, 0.05]", "position = [0.1, 0.05]\nregion = [[0,0],[1,0],[0,1]]"),
        "objects[0].region",
        "exactly one",
    ),
    (
        "bad-position",
        _replace("position = [0.1, 0.05]", "position = [0.1]"),
        "objects[0].position",
        "[x, y]",
    ),
    (
        "duplicate-name",
        BASE + '[[objects]]\nname = "cup"\nposition = [0, 0]\nmu_static = 0.2\n',
        "objects[1].name",
        "duplicate",
    ),
    ("bad-name", _replace('name = "cup"', 'name = "my cup,1"'), "objects[0].name", "letters"),
    ("negative-v-start", BASE + "[plan]\nv_start = -1.0\n", "plan.v_start", ">= 0"),
    ("margin-below-one", BASE + "[plan]\nfriction_margin = 0.8\n", "plan.friction_margin", ">= 1"),
]


@pytest.mark.parametrize("case,text,key,fragment", BAD, ids=[b[0] for b in BAD])
def test_bad_input_raises_problem_error(case, text, key, fragment, write_problem):
    path = write_problem(text)
    with pytest.raises(ProblemError) as info:
        load_problem(path)
    msg = str(info.value)
    assert msg.startswith(str(path)), msg
    if key is not None:
        assert f"{key}:" in msg, msg
    assert fragment.lower() in msg.lower(), msg
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("case,text,key,fragment", BAD, ids=[b[0] for b in BAD])
def test_bad_input_through_check(case, text, key, fragment, write_problem, capsys):
    path = write_problem(text)
    assert main(["check", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0]


def test_check_in_a_real_process_prints_no_traceback(write_problem, tmp_path):
    path = write_problem(_replace("mu_static = 0.3", "mu_statc = 0.3"))
    before = set(tmp_path.iterdir())
    proc = subprocess.run(
        [sys.executable, "-m", "slipplan", "check", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1 and "objects[0].mu_statc" in proc.stderr
    assert set(tmp_path.iterdir()) == before


def test_missing_file_and_usage_errors(tmp_path, capsys):
    assert main(["check", str(tmp_path / "nope.toml")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["frobnicate"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1


def test_strings_are_never_evaluated(write_problem):
    # A string where a number belongs is rejected, not evaluated.
    path = write_problem(_replace("tread = 0.3", "tread = \"__import__('os').getcwd()\""))
    with pytest.raises(ProblemError, match="expected a number"):
        load_problem(path)


def test_parse_problem_from_dict():
    import tomllib

    data = tomllib.loads(BASE)
    p = parse_problem(data)
    assert p.objects[0].name == "cup"
