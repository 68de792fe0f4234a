"""Shared fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = sorted((ROOT / "problems").glob("*.toml"))

BASE = """
name = "t"
[course]
type = "line"
length = 2.0
[robot]
tread = 0.3
max_wheel_speed = 1.0
[[objects]]
name = "cup"
position = [0.1, 0.05]
mu_static = 0.3
"""


@pytest.fixture
def write_problem(tmp_path):
    """Write TOML text to a file and return its path."""

    def _write(text: str, name: str = "p.toml") -> Path:
        path = tmp_path / name
        path.write_text(text)
        return path

    return _write


@pytest.fixture(scope="session")
def bundled_plans():
    """The tracked plans of a bundled problem as its file sets it up, made once a session.

    ``bundled_plans("paper_round")`` is ``tracked_plans(load_problem(...))`` for
    ``problems/paper_round.toml``. Planning for the robot is the dear part of a ``plan``
    run (paper_round's takes about 15 s on the 2-core machine) and it is deterministic,
    so the test files that drive a bundled problem with its own settings share one
    result (one per pytest-xdist worker) instead of planning it again in every test.
    Pass it to ``simulate(..., plans=...)`` only with overrides that the tracked plans do
    not depend on: ``laps`` (the driven-path prediction always drives two laps), the
    measurement noise and its seed (the prediction drives without noise), the load's
    ``max_slip_distance`` and the controller.
    """
    from slipplan.problem import load_problem
    from slipplan.tracking import tracked_plans

    cache: dict = {}

    def _plans(stem: str):
        if stem not in cache:
            cache[stem] = tracked_plans(load_problem(ROOT / "problems" / f"{stem}.toml"))
        return cache[stem]

    return _plans
