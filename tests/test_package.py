"""Packaging facts: import cost, optional plotting, the console script."""

from __future__ import annotations

import subprocess
import sys


def test_import_does_not_load_matplotlib_or_solvers():
    code = (
        "import sys, slipplan; "
        "print(','.join(m for m in ('matplotlib', 'toppra', 'casadi', 'numba') "
        "if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120)
    assert out.stdout.strip() == ""


def test_public_api_is_exported():
    import slipplan

    for name in ("load_problem", "plan", "Problem", "Plan", "ProblemError", "InfeasibleError"):
        assert hasattr(slipplan, name), name


def test_readme_quick_start_is_what_ci_runs():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    readme = (root / "README.md").read_text()
    ci = (root / ".ci" / "run").read_text().strip().splitlines()[-1]
    assert ci in readme
    assert ".venv/bin/slipplan plan problems/paper_sine.toml --csv out.csv --plot out.png" in readme


def test_readme_problem_file_example_is_valid(tmp_path):
    # The documented format must load as written (doc drift fails here).
    import re
    from pathlib import Path

    from slipplan.problem import load_problem

    root = Path(__file__).resolve().parents[1]
    readme = (root / "README.md").read_text()
    blocks = re.findall(r"```toml\n(.*?)```", readme, flags=re.S)
    assert blocks, "README has no TOML example"
    path = tmp_path / "readme.toml"
    path.write_text(blocks[0])
    problem = load_problem(path)
    cup = problem.objects[0]
    assert cup.can_tip and cup.has_footprint and problem.tray is not None
