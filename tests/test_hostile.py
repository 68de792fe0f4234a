"""Hostile problem files: seeded random mutations of the bundled problems, run through
the command line, each held to the contract of the README ("Command line"):

- the exit code is 0, 2 or 3 (never 1, a traceback, nor 4, a solver failure on input);
- 0 only with the CSV written; after a failure no output file (nor a temporary one);
- stderr holds exactly one line on a failure (none on success), without "Traceback",
  and no numpy or solver warning;
- a mutation that makes the file invalid whatever the rest says (NaN, infinity, a wrong
  type, an unknown key, a newline in a key, a wrong encoding, deep nesting, a huge file)
  is exit 2;
- every run ends within 60 s.

The default run tries ``DEFAULT_CASES`` mutated files in process (:func:`slipplan.cli.main`
with stdout and stderr captured, which is what the console script runs) and a handful
as real subprocesses; ``SLIPPLAN_FUZZ_CASES=N`` tries N (``SLIPPLAN_FUZZ_SEED`` picks
another seed).
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import math
import os
import random
import subprocess
import sys
import time
import tomllib
import warnings
from pathlib import Path
from typing import Any

import pytest

from slipplan.cli import main

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = sorted((ROOT / "problems").glob("*.toml"))
DEFAULT_CASES = 300
CASES = int(os.environ.get("SLIPPLAN_FUZZ_CASES", DEFAULT_CASES))
SEED = int(os.environ.get("SLIPPLAN_FUZZ_SEED", 20261221))
RUN_LIMIT_S = 60.0
#: Every this many mutated files is planned with TOPP-RA instead of the default backend.
TOPPRA_EVERY = 8


# ---------------------------------------------------------------------------
# A TOML writer for the mutated documents (inline tables, so any key is allowed)
# ---------------------------------------------------------------------------
def _key(k: str) -> str:
    return json.dumps(k)  # a TOML basic string: "\n" for a newline, \uXXXX for the rest


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(type(v))  # pragma: no cover


def dumps(doc: dict) -> str:
    """``doc`` as TOML (one line per top-level key)."""
    return "".join(f"{_key(k)} = {_value(v)}\n" for k, v in doc.items())


def test_writer_round_trips_every_bundled_problem():
    for path in PROBLEMS:
        doc = tomllib.loads(path.read_text())
        assert tomllib.loads(dumps(doc)) == doc


# ---------------------------------------------------------------------------
# Mutations
# ---------------------------------------------------------------------------
def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key path of a document (tables, arrays and leaves)."""
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            out.append(prefix + (k,))
            out += _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            if isinstance(v, (dict, list)):
                out += _paths(v, prefix + (i,))
            else:
                out.append(prefix + (i,))
    return out


def _tables(node: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix] if isinstance(node, dict) else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _tables(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _tables(v, prefix + (i,))
    return out


def _get(doc: Any, path: tuple) -> Any:
    for p in path:
        doc = doc[p]
    return doc


def _numbers(doc: dict) -> list[tuple]:
    return [
        p
        for p in _paths(doc)
        if isinstance(_get(doc, p), (int, float)) and not isinstance(_get(doc, p), bool)
    ]


#: Mutations that leave no valid file, whatever else the file says: exit 2.
INVALID = {
    "nan",
    "inf",
    "-inf",
    "string",
    "table",
    "unknown_key",
    "newline_key",
    "latin1",
    "utf16",
    "garbage",
    "deep_tables",
    "deep_arrays",
    "huge",
}
VALUE_MUTATIONS = (
    "delete",
    "nan",
    "inf",
    "-inf",
    "string",
    "bool",
    "table",
    "zero",
    "negative",
    "huge_value",
    "tiny_value",
    "neg_huge",
    "scale",
    "scale",
    "range_end",
    "range_end",
    "range_end",
    "empty_array",
    "one_element",
    "unknown_key",
    "newline_key",
)
BYTE_MUTATIONS = ("latin1", "utf16", "garbage", "deep_tables", "deep_arrays")


def mutate(doc: dict, rng: random.Random, kind: str) -> tuple[dict, str]:
    """Apply one value mutation of ``kind`` at a random place; ``(doc, what)``."""
    doc = copy.deepcopy(doc)
    numeric = _numbers(doc)
    if kind in (
        "nan",
        "inf",
        "-inf",
        "zero",
        "negative",
        "huge_value",
        "tiny_value",
        "neg_huge",
        "scale",
        "range_end",
    ):
        path = rng.choice(numeric)
        old = _get(doc, path)
        if kind == "range_end":  # accepted, however extreme: it must plan or be infeasible
            spec = spec_of(doc, _key_path(path))
            new = rng.choice(range_ends(spec))
            new = int(new) if spec.kind == "int" else new
            _get(doc, path[:-1])[path[-1]] = new
            if path[-1] == "mu_static" and "mu_kinetic" in _get(doc, path[:-1]):
                _get(doc, path[:-1])["mu_kinetic"] = new  # keep mu_kinetic <= mu_static
            return doc, f"range end {new!r} at {path!r}"
        if kind == "scale":  # within the ranges or just outside them: times 1e-6 to 1e6
            factor = 10.0 ** rng.uniform(-6.0, 6.0)
            new = round(old * factor) if isinstance(old, int) else old * factor
            _get(doc, path[:-1])[path[-1]] = new if old else factor
            return doc, f"scale x {factor:.3g} at {path!r}"
        new = {
            "nan": math.nan,
            "inf": math.inf,
            "-inf": -math.inf,
            "zero": 0.0 * old,
            "negative": -old if old else -1.0,
            "huge_value": 1e300,
            "tiny_value": 1e-300,
            "neg_huge": -1e300,
        }[kind]
        if kind == "zero" and isinstance(old, int):
            new = 0
        _get(doc, path[:-1])[path[-1]] = new
    elif kind in ("string", "bool", "table", "delete"):
        path = rng.choice(_paths(doc))
        parent = _get(doc, path[:-1])
        if kind == "delete":
            if isinstance(parent, list) and len(parent) > 0:
                parent.pop(path[-1])
            else:
                del parent[path[-1]]
        else:
            old = parent[path[-1]]
            new = {"string": "fast", "bool": True, "table": {}}[kind]
            if kind == "string" and isinstance(old, str):
                new = ["fast"]
            if kind == "bool" and isinstance(old, bool):
                new = 1
            if kind == "table" and isinstance(old, dict):
                new = 1.5
            parent[path[-1]] = new
    elif kind in ("empty_array", "one_element"):
        arrays = [p for p in _paths(doc) if isinstance(_get(doc, p), list)]
        path = rng.choice(arrays)
        old = _get(doc, path)
        _get(doc, path[:-1])[path[-1]] = [] if kind == "empty_array" else old[:1]
    elif kind in ("unknown_key", "newline_key"):
        path = rng.choice(_tables(doc))
        key = "mu_statc" if kind == "unknown_key" else "evil\nkey\x1b[31m"
        _get(doc, path)[key] = 1.0
    else:  # pragma: no cover
        raise ValueError(kind)
    return doc, f"{kind} at {path!r}"


def mutate_bytes(text: str, rng: random.Random, kind: str) -> bytes:
    """A whole file that is not a problem file in the encoding or structure sense."""
    if kind == "latin1":
        return ('name = "caf\u00e9"\n' + text).encode("latin-1", errors="replace")
    if kind == "utf16":
        return text.encode("utf-16")
    if kind == "garbage":
        return bytes(rng.randrange(256) for _ in range(rng.randrange(1, 400)))
    depth = rng.choice((200, 1000, 5000))
    if kind == "deep_tables":
        return (text + "deep = " + "{a = " * depth + "1" + "}" * depth + "\n").encode()
    if kind == "deep_arrays":
        return (text + "deep = " + "[" * depth + "1" + "]" * depth + "\n").encode()
    raise ValueError(kind)  # pragma: no cover


def huge_segments(n: int) -> bytes:
    """A segments course of ``n`` line segments (a million: about 50 MB)."""
    head = (
        '[course]\ntype = "segments"\n'
        "[robot]\ntread = 0.3\nmax_wheel_speed = 1.0\n"
        '[[objects]]\nname = "a"\nposition = [0.0, 0.0]\nmu_static = 0.5\n'
    )
    return (head + '[[course.segments]]\ntype = "line"\nlength = 1.0\n' * n).encode()


# ---------------------------------------------------------------------------
# Running the command line and checking the contract
# ---------------------------------------------------------------------------
def run_cli(problem: Path, out: Path, *extra: str) -> tuple[int | None, str, str, float]:
    """``slipplan plan PROBLEM --csv OUT [EXTRA]`` in process: (exit code, stdout, stderr,
    seconds).

    The exit code is None when an exception escaped :func:`main` (a traceback); every
    warning is shown (as a fresh interpreter would show it the first time), so that a
    warning that reaches stderr is seen.
    """
    err, std = io.StringIO(), io.StringIO()
    t0 = time.perf_counter()
    with (
        warnings.catch_warnings(),
        contextlib.redirect_stderr(err),
        contextlib.redirect_stdout(std),
    ):
        warnings.simplefilter("always")
        try:
            code = main(["plan", str(problem), "--csv", str(out), *extra])
        except SystemExit as exc:  # argparse --help and friends; not expected here
            code = exc.code if isinstance(exc.code, int) else 1
        except BaseException as exc:  # noqa: BLE001 - the contract says none escapes
            print(f"Traceback: {type(exc).__name__}: {exc}", file=sys.stderr)
            code = None
    return code, std.getvalue(), err.getvalue(), time.perf_counter() - t0


def check_contract(code, stderr: str, out: Path, seconds: float, what: str, invalid: bool) -> None:
    """Assert the contract for one run (see the module docstring)."""
    tag = f"{what}: exit {code}, stderr {stderr!r}"
    assert "Traceback" not in stderr, tag
    assert code in (0, 2, 3), tag
    assert seconds < RUN_LIMIT_S, f"{tag}: {seconds:.1f} s"
    leftovers = [p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.")]
    assert not leftovers, f"{tag}: temporary files {leftovers}"
    if code == 0:
        assert not invalid, f"{tag}: an invalid file was planned"
        assert out.is_file() and out.read_text().count("\n") >= 3, tag
        assert stderr == "", tag
    else:
        assert not out.exists(), f"{tag}: an output file after a failure"
        assert stderr.endswith("\n") and stderr.count("\n") == 1, tag
        assert stderr.startswith(("error: ", "infeasible: ")), tag
    if invalid:
        assert code == 2, tag


#: Plans that load the compiled native kernel (numba) in a fresh interpreter: an open and
#: a periodic plan, and an infeasible start (the diagnosis), on coarse grids.
_WARM_KERNEL = """
import slipplan
from slipplan.errors import InfeasibleError
for name in ("paper_sine", "paper_round"):
    p = slipplan.load_problem(f"{root}/problems/{name}.toml")
    slipplan.plan(p, kernel="compiled", grid_points=60)
try:
    slipplan.plan(p.with_plan(v_start=100.0), kernel="compiled", grid_points=60)
except InfeasibleError:
    pass
"""


def _kernel_cache_is_warm() -> bool:
    """Whether numba's disk cache of the native kernel is at least as new as its source."""
    import importlib.util

    source = Path(importlib.util.find_spec("slipplan.planning.native_kernel").origin)
    index = list((source.parent / "__pycache__").glob(f"{source.stem}.*.nbi"))
    return bool(index) and min(f.stat().st_mtime for f in index) >= source.stat().st_mtime


@pytest.fixture(scope="module")
def warm_kernel():
    """numba's disk cache of the native kernel, filled before the timed runs.

    The ``auto`` kernel switches to the compiled one once a process has spent
    numba's start-up in the interpreted one, which the long in-process loops below
    reach; in a fresh checkout that first use compiles the kernel (25 s of CPU, 80-95 s
    wall on two busy cores), which a user pays once per installation and is not the
    run's. With a warm cache this costs nothing; otherwise a subprocess fills it.
    """
    if os.environ.get("NUMBA_CACHE_DIR") or not _kernel_cache_is_warm():
        code = _WARM_KERNEL.replace("{root}", str(ROOT).replace("\\", "/"))
        subprocess.run(
            [sys.executable, "-c", code],
            check=True,
            timeout=900,
            env={**os.environ, "SLIPPLAN_PROGRESS": "0"},
        )


def _cases(n: int, seed: int):
    """``n`` seeded cases: (name, bytes, what, invalid)."""
    rng = random.Random(seed)
    docs = {p.name: tomllib.loads(p.read_text()) for p in PROBLEMS}
    texts = {p.name: p.read_text() for p in PROBLEMS}
    for i in range(n):
        name = rng.choice(sorted(docs))
        if rng.random() < 0.08:
            kind = rng.choice(BYTE_MUTATIONS)
            yield name, mutate_bytes(texts[name], rng, kind), f"#{i} {name} {kind}", True
            continue
        doc, whats, invalid = docs[name], [], False
        for _ in range(rng.choice((1, 1, 1, 2, 3))):
            kind = rng.choice(VALUE_MUTATIONS)
            try:
                doc, what = mutate(doc, rng, kind)
            except (IndexError, KeyError):  # nothing of that kind left to mutate
                continue
            whats.append(what)
            if kind in INVALID:  # the last one: a later one could delete what it broke
                invalid = True
                break
        yield name, dumps(doc).encode(), f"#{i} {name} " + "; ".join(whats), invalid


def test_mutated_bundled_problems_keep_the_contract(tmp_path, warm_kernel):
    exits: dict[int | None, int] = {}
    slowest = 0.0
    for i, (name, raw, what, invalid) in enumerate(_cases(CASES, SEED)):
        case = tmp_path / f"c{i}"
        case.mkdir()
        problem = case / name
        problem.write_bytes(raw)
        out = case / "out.csv"
        extra = ("--backend", "toppra") if i % TOPPRA_EVERY == TOPPRA_EVERY - 1 else ()
        code, _, stderr, seconds = run_cli(problem, out, *extra)
        what += " " + " ".join(extra)
        slowest = max(slowest, seconds)
        exits[code] = exits.get(code, 0) + 1
        check_contract(code, stderr, out, seconds, what, invalid)
    # the mutations reach every outcome (a suite that only ever saw exit 2 tests little)
    assert exits.get(0, 0) > 0 and exits.get(2, 0) > 0, exits


def test_a_million_segments_is_refused_before_parsing(tmp_path):
    problem = tmp_path / "huge.toml"
    problem.write_bytes(huge_segments(1_000_000))
    out = tmp_path / "out.csv"
    code, _, stderr, seconds = run_cli(problem, out)
    check_contract(code, stderr, out, seconds, "a million segments", True)
    assert "MiB" in stderr and "huge.toml" in stderr


def test_too_many_segments_in_a_small_file_is_refused(tmp_path):
    problem = tmp_path / "many.toml"
    problem.write_bytes(huge_segments(20_000))
    out = tmp_path / "out.csv"
    code, _, stderr, seconds = run_cli(problem, out)
    check_contract(code, stderr, out, seconds, "20000 segments", True)
    assert "course.segments" in stderr and "20000" in stderr


def test_too_many_placements_are_refused(tmp_path):
    """Eight objects in 256-vertex regions: 2048 placements to check at every grid point."""
    head = '[course]\ntype = "line"\nlength = 2.0\n[robot]\ntread = 0.3\nmax_wheel_speed = 1.0\n'
    objects = []
    for i in range(8):
        ring = [
            [
                round(0.1 * math.cos(2 * math.pi * k / 256), 9),
                round(0.05 * i + 0.1 * math.sin(2 * math.pi * k / 256), 9),
            ]
            for k in range(256)
        ]
        objects.append(f'[[objects]]\nname = "o{i}"\nmu_static = 0.5\nregion = {ring}\n')
    problem = tmp_path / "crowd.toml"
    problem.write_text(head + "".join(objects))
    out = tmp_path / "out.csv"
    code, _, stderr, seconds = run_cli(problem, out)
    check_contract(code, stderr, out, seconds, "2048 placements", True)
    assert "2048 placements" in stderr


#: The issue's list (issue 14): values that ended in a traceback or in exit 4. Each is
#: exit 2 naming its key: (file, path in the document, value, key in the message).
ISSUE_CASES = [
    ("paper_sine", ("course", "amplitude"), 1e300, "course.amplitude"),
    ("paper_sine", ("course", "amplitude"), 1e-300, None),  # a straight line: plans
    ("paper_sine", ("course", "wavenumber"), 1e300, "course.wavenumber"),
    ("paper_sine", ("course", "wavenumber"), 1e-300, "course.wavenumber"),
    ("paper_sec62", ("course", "segments", 0, "length"), 1e300, "course.segments[0].length"),
    (
        "paper_sec62",
        ("course", "segments", 1, "curvature_end"),
        1e300,
        "course.segments[1].curvature_end",
    ),
    ("paper_sec62", ("course", "segments", 2, "radius"), 1e300, "course.segments[2].radius"),
    ("paper_sec62", ("course", "segments", 2, "radius"), 1e-300, "course.segments[2].radius"),
    ("warehouse_waypoints", ("course", "points", 3, 0), 1e300, "course.points[3][0]"),
    ("paper_sine", ("robot", "max_speed"), 1e300, "robot.max_speed"),
    ("delivery_box_bottle", ("objects", 0, "footprint", 0), 1e300, "objects[0].footprint[0]"),
    ("paper_sine", ("plan", "grid_points"), 10**18, "plan.grid_points"),
    ("paper_sine", ("plan", "grid_step"), 1e-300, "plan.grid_step"),
    ("paper_sine", ("plan", "toppra"), {"polygon_sides": 10**9}, "plan.toppra.polygon_sides"),
    ("paper_sine", ("g",), 1e-300, "g"),
    ("paper_sine", ("objects", 0, "mu_static"), 1e-300, "objects[0].mu_static"),
    ("paper_sine", ("robot", "max_wheel_speed"), 1e-300, "robot.max_wheel_speed"),
    ("paper_sine", ("robot", "max_speed"), 1e-300, "robot.max_speed"),
    ("paper_sine", ("robot", "max_wheel_accel"), 1e-300, "robot.max_wheel_accel"),
    ("paper_sine", ("robot", "tread"), 1e300, "robot.tread"),
    ("waiter_tray", ("objects", 2, "height"), 1e300, "objects[2].height"),
    ("paper_sine", ("plan", "friction_margin"), 1e300, "plan.friction_margin"),
    ("paper_sine", ("objects", 0, "position", 0), 1e300, "objects[0].position[0]"),
    ("paper_sine", ("objects", 0, "position", 1), -1e300, "objects[0].position[1]"),
    ("paper_sine", ("course", "x_end"), 1e300, "course.x_end"),
]


@pytest.mark.parametrize(
    "name,path,value,key", ISSUE_CASES, ids=[f"{c[0]}-{c[3] or 'plans'}" for c in ISSUE_CASES]
)
def test_the_issues_values_are_refused_naming_their_key(tmp_path, name, path, value, key):
    doc = tomllib.loads((ROOT / "problems" / f"{name}.toml").read_text())
    _get(doc, path[:-1])[path[-1]] = value
    problem = tmp_path / f"{name}.toml"
    problem.write_text(dumps(doc))
    out = tmp_path / "out.csv"
    code, _, stderr, seconds = run_cli(problem, out)
    check_contract(code, stderr, out, seconds, f"{path} = {value!r}", key is not None)
    if key is not None:
        assert f"{name}.toml: {key}: " in stderr, stderr


@pytest.mark.parametrize("mutation", ["nan", "newline_key", "deep_tables", "garbage", "valid"])
def test_real_subprocess_keeps_the_contract(tmp_path, mutation):
    """A few cases through the console entry point in a fresh interpreter (warnings,
    the recursion limit and stderr as a user sees them)."""
    rng = random.Random(mutation)
    source = ROOT / "problems" / "paper_sine.toml"
    doc = tomllib.loads(source.read_text())
    if mutation in BYTE_MUTATIONS:
        raw = mutate_bytes(source.read_text(), rng, mutation)
    elif mutation == "valid":
        raw = source.read_bytes()
    else:
        raw = dumps(mutate(doc, rng, mutation)[0]).encode()
    problem = tmp_path / "p.toml"
    problem.write_bytes(raw)
    out = tmp_path / "out.csv"
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "slipplan", "plan", str(problem), "--csv", str(out)],
        capture_output=True,
        text=True,
        timeout=RUN_LIMIT_S,
        env={**os.environ, "SLIPPLAN_PROGRESS": "0"},
    )
    check_contract(
        proc.returncode, proc.stderr, out, time.perf_counter() - t0, mutation, mutation != "valid"
    )
    assert (proc.returncode == 0) == (mutation == "valid"), proc.stderr


# ---------------------------------------------------------------------------
# Values at the ends of their ranges: accepted, so they plan or are infeasible
# ---------------------------------------------------------------------------
def spec_of(doc: dict, path: tuple):
    """The declaration (:class:`slipplan.settings.Spec`) of the number at ``path``."""
    from slipplan.course import COURSE_TYPES, SEGMENT_TYPES
    from slipplan.planning.backend import BACKENDS
    from slipplan.problem import ROOT_SPECS, PlanSettings, TrackingSettings
    from slipplan.robot import CarriedObject, Robot, Tray
    from slipplan.settings import specs

    head = path[0]
    if head == "g":
        return ROOT_SPECS["g"]
    if head == "robot":
        return specs(Robot)[path[1]]
    if head == "objects":
        return specs(CarriedObject)[path[2]]
    if head == "tray":
        return specs(Tray)[path[1]]
    if head == "tracking":
        return specs(TrackingSettings)[path[1]]
    if head == "plan":
        if path[1] in BACKENDS:
            return specs(BACKENDS[path[1]].Options)[path[2]]
        return specs(PlanSettings)[path[1]]
    if head == "course":
        if path[1] == "segments":
            seg = doc["course"]["segments"][path[2]]
            return specs(SEGMENT_TYPES[seg["type"]])[path[3]]
        return COURSE_TYPES[doc["course"]["type"]].PARAMS[path[1]]
    raise KeyError(path)  # pragma: no cover


def _key_path(path: tuple) -> tuple:
    """The path of the key a number belongs to (without the indices of a point or of a
    list of points)."""
    while isinstance(path[-1], int):
        path = path[:-1]
    return path


def range_ends(spec) -> list[float]:
    """The extreme values a declaration accepts (inclusive bounds; an exclusive bound
    nudged inside; for a signed radius, the smallest magnitudes too)."""
    out = []
    for inclusive, exclusive, sign in ((spec.ge, spec.gt, 1), (spec.le, spec.lt, -1)):
        if inclusive is not None:
            out.append(inclusive)
        elif exclusive is not None:
            out.append(exclusive + sign * max(abs(exclusive) * 1e-9, 1e-12))
    if spec.abs_ge is not None:
        out += [spec.abs_ge, -spec.abs_ge]
    return out


def boundary_cases():
    """(name, bytes, what): every number of every bundled file at each end of its range."""
    for path in PROBLEMS:
        doc = tomllib.loads(path.read_text())
        for p in _numbers(doc):
            spec = spec_of(doc, _key_path(p))
            old = _get(doc, p)
            for end in range_ends(spec):
                if spec.kind == "int":
                    end = int(end)
                new = copy.deepcopy(doc)
                _get(new, p[:-1])[p[-1]] = end
                yield path.name, dumps(new).encode(), f"{path.name} {p!r} {old!r} -> {end!r}"


BOUNDARY_CASES = int(os.environ.get("SLIPPLAN_FUZZ_CASES", DEFAULT_CASES)) // 5


def test_numbers_at_the_ends_of_their_ranges_plan_or_are_infeasible(tmp_path, warm_kernel):
    """Every number of every bundled file set to each end of its declared range (a
    seeded sample of them by default): accepted, so it plans or is infeasible; exit 2
    only from a rule between keys (mu_kinetic <= mu_static, a closed chain that no
    longer closes, an object off the tray, a course longer than 100 km)."""
    cases = list(boundary_cases())
    rng = random.Random(SEED)
    if BOUNDARY_CASES < len(cases):
        cases = rng.sample(cases, BOUNDARY_CASES)
    planned = 0
    for i, (name, raw, what) in enumerate(cases):
        case = tmp_path / f"b{i}"
        case.mkdir()
        problem = case / name
        problem.write_bytes(raw)
        out = case / "out.csv"
        code, _, stderr, seconds = run_cli(problem, out)
        check_contract(code, stderr, out, seconds, what, False)
        assert code != 2 or "must be >=" not in stderr, f"{what}: {stderr}"  # the range holds
        planned += code == 0
    assert planned > len(cases) // 3


def test_readme_table_of_ranges_is_current():
    from slipplan.reference import update_readme

    assert update_readme(ROOT / "README.md", check=True), (
        "README.md's table of ranges is stale: run python -m slipplan.reference"
    )


if __name__ == "__main__":  # pragma: no cover - explore: python tests/test_hostile.py N SEED
    import tempfile

    n = int(sys.argv[1]) if len(sys.argv) > 1 else CASES
    seed = int(sys.argv[2]) if len(sys.argv) > 2 else SEED
    bad, seen = 0, {}
    with tempfile.TemporaryDirectory() as tmp:
        for i, (name, raw, what, invalid) in enumerate(_cases(n, seed)):
            case = Path(tmp) / f"c{i}"
            case.mkdir()
            problem = case / name
            problem.write_bytes(raw)
            out = case / "out.csv"
            extra = ("--backend", "toppra") if i % TOPPRA_EVERY == TOPPRA_EVERY - 1 else ()
            code, _, stderr, seconds = run_cli(problem, out, *extra)
            what += " " + " ".join(extra)
            seen[code] = seen.get(code, 0) + 1
            try:
                check_contract(code, stderr, out, seconds, what, invalid)
            except AssertionError as exc:
                bad += 1
                print("FAIL", str(exc)[:600])
            if seconds > 10:
                print(f"SLOW {seconds:.1f} s {what}")
    print(f"{bad} of {n} broke the contract; exit codes {seen}")
