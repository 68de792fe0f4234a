"""TOPP-RA on extreme in-range budgets: it plans what the native backend plans, and agrees
with it within the polygons' allowance.

toppra's solver and passes judge feasibility with absolute tolerances; its forward pass
trimmed every step's squared speed by ``min(1e-8, 1e-4 x)`` (m/s)^2, which at a wheel
acceleration of 1e-3 m/s^2 on 2 mm stages is a 0.3 % change of a stage's acceleration:
the profile then broke the wheel-acceleration rows by up to 0.6 % and was refused (exit
4), and a friction circle by 0.05 % on a slow, slick one; a rounding at a stop emptied a
controllable set (exit 3, "infeasible"). These are the cases found by
setting two to four keys of the bundled problems to ends of their ranges
(slipplan/limits.py). Each is planned on one discretisation by both backends
(``check_interior=False``), and once as ``slipplan plan`` plans it.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from slipplan import load_problem, plan
from slipplan.planning.discretisation import discretise
from slipplan.planning.toppra_backend import solve_toppra

ROOT = Path(__file__).resolve().parents[1]
#: The polygon allowance of the other tests (tests/test_planning.py): M = 64 gives away
#: cos(pi/64) of the friction budget; the exact circles are never slower.
POLYGON_RTOL = 5e-3


def _dumps(doc: dict) -> str:
    from test_hostile import dumps

    return dumps(doc)


def _mutated(tmp_path, name: str, changes: dict):
    doc = tomllib.loads((ROOT / "problems" / f"{name}.toml").read_text())
    for key, value in changes.items():
        if key == "mu":
            for o in doc["objects"]:
                o["mu_static"] = value
                if "mu_kinetic" in o:
                    o["mu_kinetic"] = value
        elif key == "position":
            doc["objects"][0]["position"] = [value, value]
        elif "." in key:
            table, k = key.split(".")
            doc.setdefault(table, {})[k] = value
        else:
            doc[key] = value
    path = tmp_path / f"{name}.toml"
    path.write_text(_dumps(doc))
    return load_problem(path)


#: (bundled problem, changes): each broke a row by the percentage noted before the fix.
CASES = [
    ("paper_sine", {"robot.max_wheel_accel": 1e-3}),  # wheel_accel 0.392 %
    ("paper_sec62", {"robot.max_wheel_accel": 1e-3, "g": 100.0}),  # wheel_accel 0.585 %
    ("delivery_box_bottle", {"robot.max_wheel_accel": 1e-3, "position": -10.0}),  # 0.143 %
    ("paper_sec62", {"robot.tread": 10.0, "robot.max_wheel_accel": 1e-3}),  # 0.0204 %
    (  # friction:tote 0.0462 %
        "warehouse_waypoints",
        {"position": 10.0, "g": 0.1, "robot.tread": 1e-4, "mu": 1e-3},
    ),
    (  # the slowest wheels with a given start speed
        "paper_sine",
        {"robot.max_wheel_accel": 1e-3, "robot.max_wheel_speed": 1e-3, "plan.v_start": 5e-4},
    ),
    ("paper_sine", {"g": 100.0, "mu": 10.0, "robot.max_wheel_speed": 100.0}),  # the fastest
    # a wheel-speed bound 1e4 times every speed reached (slick, narrow robot): toppra's
    # units must follow the speeds reached, not the bound (a forward-pass failure when
    # they followed the largest bound)
    ("paper_sine", {"robot.tread": 1e-4, "robot.max_wheel_speed": 100.0, "g": 0.1}),
    # at the stop before the first arc the backward pass's set came out as
    # [7e-18, 0]: a false "infeasible" (exit 3) without the rounding allowance
    ("delivery_box_bottle", {"mu": 1e-3, "robot.max_speed": 100.0, "g": 100.0}),
]
IDS = [f"{n}-" + "-".join(f"{k}={v:g}" for k, v in c.items()) for n, c in CASES]


@pytest.mark.parametrize("name,changes", CASES, ids=IDS)
def test_toppra_plans_extreme_budgets_and_agrees_with_native(tmp_path, name, changes):
    p = _mutated(tmp_path, name, changes)
    native = plan(p, "native", check_interior=False)
    toppra = plan(p, "toppra", check_interior=False)
    assert toppra.discretisation.n_stages == native.discretisation.n_stages
    assert native.traversal_time <= toppra.traversal_time * (1 + 1e-6)
    assert toppra.traversal_time == pytest.approx(native.traversal_time, rel=POLYGON_RTOL)


@pytest.mark.parametrize("name,changes", CASES[:2], ids=IDS[:2])
def test_toppra_profile_holds_the_wheel_rows_to_rounding(tmp_path, name, changes):
    """The wheel-acceleration rows are exact in both backends: TOPP-RA's profile rides
    them to 1e-9 (the refusal threshold of a returned plan is 1e-4) and, where only
    they bind, has the native backend's time."""
    p = _mutated(tmp_path, name, changes)
    disc = discretise(p, p.plan)
    x, _, _ = solve_toppra(disc, v2_start=0.0, v2_end=0.0, periodic=False)
    u = np.diff(x) / (2.0 * disc.deltas)
    st, en = disc.start, disc.end
    at_start = st.row_accel_coef[:-1] * u[:, None] + st.row_v2_coef[:-1] * x[:-1, None]
    at_end = en.row_accel_coef[1:] * u[:, None] + en.row_v2_coef[1:] * x[1:, None]
    worst = max(np.abs(at_start).max(), np.abs(at_end).max()) / st.row_bound.min()
    assert 1.0 - 1e-6 < worst <= 1.0 + 1e-9  # it binds, and holds
    assert x.min() >= 0.0 and x[0] == x[-1] == 0.0


def test_the_command_line_plans_the_slowest_wheels_with_toppra(tmp_path, capsys):
    from slipplan.cli import main

    p = _mutated(tmp_path, "paper_sec62", {"robot.max_wheel_accel": 1e-3, "g": 100.0})
    out = tmp_path / "out.csv"
    assert main(["plan", p.source, "--backend", "toppra", "--csv", str(out)]) == 0
    native = plan(p, "native")
    rows = out.read_text().splitlines()
    t_end = float(rows[-1].split(",")[0])
    assert t_end == pytest.approx(native.traversal_time, rel=POLYGON_RTOL)
    assert math.isfinite(t_end)


@pytest.mark.parametrize("factor", [1e4, 1e6])
def test_a_unit_far_above_the_speeds_reached_is_corrected(monkeypatch, factor):
    """Given a unit of squared speed 1e4 or 1e6 times too large (a speed bound far above
    every speed an acceleration-limited plan reaches), the backend scales again to its
    controllable sets' own and finds the same profile. (A unit too small cannot come
    from v2_scale: every reachable squared speed is at most 1e3 of it.)"""
    import slipplan.planning.toppra_backend as tb

    p = load_problem(ROOT / "problems" / "paper_sine.toml")
    disc = discretise(p, p.plan)
    x_ref, _, info = solve_toppra(disc, v2_start=0.0, v2_end=0.0, periodic=False)
    good = tb.v2_scale(disc)
    assert info["v2_scale"] == good
    monkeypatch.setattr(tb, "v2_scale", lambda d: good * factor)
    x, _, info = solve_toppra(disc, v2_start=0.0, v2_end=0.0, periodic=False)
    assert tb.SCALE_RANGE[0] <= x.max() / info["v2_scale"] <= tb.SCALE_RANGE[1]
    np.testing.assert_allclose(x, x_ref, rtol=1e-9, atol=1e-12 * x_ref.max())
