"""docs/keys.md: current, and listing exactly the keys the loader accepts.

The loader's keys are read from the loader itself, not from the declarations the
reference is generated from: each table of a minimal file gets an unknown key, and the
refusal names the table's known keys ("known keys: ..."); the course and segment types
are read from the refusal of an unknown type. The two sets must be equal, table by table.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from slipplan.errors import ProblemError
from slipplan.keys import keys_markdown, write_keys
from slipplan.problem import problem_from_bytes

ROOT = Path(__file__).resolve().parents[1]
KEYS = ROOT / "docs" / "keys.md"
UNKNOWN = "zz_not_a_key"

COURSES = {
    "line": "length = 2.0",
    "arc": "radius = 1.0\nangle = 1.0",
    "sine": "amplitude = 0.1\nwavenumber = 2.0\nx_end = 2.0",
    "waypoints": "points = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.5]]",
    "segments": '[[course.segments]]\ntype = "line"\nlength = 1.0',
}
SEGMENTS = {"line": "length = 1.0", "arc": "radius = 1.0\nangle = 1.0",
            "clothoid": "length = 1.0\ncurvature_end = 1.0"}
ROBOT = "[robot]\ntread = 0.3\nmax_wheel_speed = 1.0\n"
OBJECT = "[[objects]]\nmu_static = 0.5\nposition = [0.0, 0.0]\n"


def _refusal(text: str) -> str:
    with pytest.raises(ProblemError) as info:
        problem_from_bytes(text.encode(), "probe.toml")
    return str(info.value)


def _known(text: str, raw: bool = False) -> set[str]:
    msg = _refusal(text)
    found = re.search(r"known keys: (.*)\)$", msg)
    assert found, msg
    keys = {k for k in found.group(1).split(", ") if k}
    return keys if raw else {k.replace(" (a table)", "") for k in keys}


def _choices(text: str) -> set[str]:
    msg = _refusal(text)
    return set(re.findall(r"'([a-z_]+)'", msg.split("must be one of ")[1].split(", got")[0]))


def _file(course: str = "line", table: str | None = None, extra: str = "") -> str:
    head = f'[course]\ntype = "{course}"\n'
    body = COURSES[course]
    if table == "course":
        head += f"{UNKNOWN} = 1\n"
    text = head + body + "\n" + ROBOT + OBJECT + extra
    return text


def loader_keys() -> dict[str, set[str]]:
    """The loader's accepted keys by table, from its own refusals."""
    out: dict[str, set[str]] = {}
    out["top level"] = _known(f"{UNKNOWN} = 1\n" + _file())
    out["[course]"] = {"type"}
    for kind in _choices(_file().replace('type = "line"', 'type = "zz"')):
        out[f'course (type = "{kind}")'] = _known(_file(kind, "course"))
    out["[[course.segments]]"] = {"type"}
    seg = _file("segments")
    bad = seg.replace('[[course.segments]]\ntype = "line"', '[[course.segments]]\ntype = "zz"')
    for kind in _choices(bad):
        text = _file("segments").replace(
            '[[course.segments]]\ntype = "line"\nlength = 1.0',
            f'[[course.segments]]\ntype = "{kind}"\n{SEGMENTS[kind]}\n{UNKNOWN} = 1')
        out[f'[[course.segments]] (type = "{kind}")'] = _known(text)
    out["[robot]"] = _known(_file().replace("tread = 0.3", f"tread = 0.3\n{UNKNOWN} = 1"))
    out["[[objects]]"] = _known(
        _file().replace("mu_static = 0.5", f"mu_static = 0.5\n{UNKNOWN} = 1"))
    out["[tray]"] = _known(_file(extra=f"[tray]\noutline = [[-1.0, -1.0], [1.0, -1.0], "
                                       f"[1.0, 1.0]]\n{UNKNOWN} = 1\n"))
    plan = _known(_file(extra=f"[plan]\n{UNKNOWN} = 1\n"), raw=True)
    backends = {k.replace(" (a table)", "") for k in plan if k.endswith(" (a table)")}
    out["[plan]"] = {k for k in plan if not k.endswith(" (a table)")}
    for name in backends:
        out[f"[plan.{name}]"] = _known(_file(extra=f"[plan.{name}]\n{UNKNOWN} = 1\n"))
    out["[tracking]"] = _known(_file(extra=f"[tracking]\n{UNKNOWN} = 1\n"))
    return out


def documented_keys() -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    table = None
    for line in KEYS.read_text(encoding="utf-8").splitlines():
        if line.startswith("## "):
            table = line[3:].strip()
            out[table] = set()
        elif table and line.startswith("| `"):
            out[table].add(line.split("`")[1])
    return out


def test_the_key_reference_is_current():
    assert write_keys(KEYS, check=True), "docs/keys.md is stale: run python -m slipplan.keys"
    assert KEYS.read_text(encoding="utf-8") == keys_markdown()


def test_the_key_reference_lists_exactly_the_keys_the_loader_accepts():
    accepted = loader_keys()
    documented = documented_keys()
    top = accepted.pop("top level")
    tables = {"course", "robot", "objects", "plan", "tray", "tracking"}
    assert top - tables == documented.pop("top level")
    assert tables <= top
    assert accepted.keys() == documented.keys()
    for table, keys in accepted.items():
        assert documented[table] == keys, table


def test_the_readme_links_the_key_reference():
    assert "(docs/keys.md)" in (ROOT / "README.md").read_text(encoding="utf-8")
