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
