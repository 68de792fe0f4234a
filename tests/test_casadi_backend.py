"""The CasADi backend on extreme in-range inputs (issue 14), against the native backend.

Each case is a bundled problem file with one key (or a friction pair) moved to an end
of its range in :mod:`slipplan.limits`: a friction budget of 0.01 or 0.0025 m/s^2, a
wheel-speed or wheel-acceleration limit of 1e-3, an object 14 m from the axle. Unscaled,
IPOPT ended these in its restoration phase, 0.2 % over a bound, or ran for minutes;
in characteristic units (module docstring of :mod:`slipplan.planning.casadi_backend`)
each must plan, agree with the native backend (an independent solver of the same
discretisation) within 0.05 % in traversal time, and keep every constraint at the grid
points. Uniform grids of 301 points keep the file's run to a few seconds per case;
the scaling does not depend on the grid.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from conftest import ROOT

from slipplan.planning import plan
from slipplan.planning.result import max_violation
from slipplan.problem import load_problem

#: Agreement wanted between the backends (relative traversal time), issue 11.
AGREEMENT = 5e-4
#: Largest utilisation accepted at the grid points: IPOPT's constraint tolerance is
#: 1e-9 of each (scaled) bound.
UTILISATION_TOL = 1e-7
GRID_POINTS = 301


def _set(text: str, key: str, value: str) -> str:
    """``text`` with every ``key = ...`` line (``mu_*``) or the first one given ``value``;
    the key is added at the top (``g``) or to ``[robot]`` when the file has none."""
    pattern = re.compile(rf"^{key}\s*=.*$", re.M)
    if pattern.search(text):
        return pattern.sub(f"{key} = {value}", text, count=0 if key.startswith("mu_") else 1)
    if key == "g":
        return f"g = {value}\n" + text
    return text.replace("[robot]\n", f"[robot]\n{key} = {value}\n", 1)


CASES = {
    "paper_sine g=1 mu=0.01": (
        "paper_sine",
        {"g": "1.0", "mu_static": "0.01", "mu_kinetic": "0.01"},
    ),
    "paper_sine g=0.1": ("paper_sine", {"g": "0.1"}),
    "paper_sine max_wheel_speed=1e-3": ("paper_sine", {"max_wheel_speed": "1e-3"}),
    "paper_sec62 max_wheel_accel=1e-3": ("paper_sec62", {"max_wheel_accel": "1e-3"}),
    "paper_sine object at (10, 10) m": ("paper_sine", {"position": "[10.0, 10.0]"}),
    "warehouse g=1 mu=0.01": (
        "warehouse_waypoints",
        {"g": "1.0", "mu_static": "0.01", "mu_kinetic": "0.01"},
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_extreme_inputs_plan_and_agree_with_native(case, tmp_path):
    stem, changes = CASES[case]
    text = (ROOT / "problems" / f"{stem}.toml").read_text()
    for key, value in changes.items():
        text = _set(text, key, value)
    path = tmp_path / f"{stem}.toml"
    path.write_text(text)
    problem = load_problem(path)
    options = {"grid_points": GRID_POINTS, "check_interior": False}
    native = plan(problem, "native", **options)
    casadi = plan(problem, "casadi", **options)
    assert casadi.solution.status == "optimal"
    rel = casadi.traversal_time / native.traversal_time - 1.0
    assert abs(rel) <= AGREEMENT, f"{case}: CasADi {rel:+.2e} against native"
    x = casadi.solution.v2
    u = np.diff(x) / (2.0 * np.diff(casadi.s))
    worst, where, what = max_violation(casadi.discretisation, u, x)
    assert worst <= 1.0 + UTILISATION_TOL, f"{case}: {what} at {worst:.9f} (point {where})"
