"""How the traversal time converges with the grid; writes benchmarks/grid_convergence.md.

Run from the repository root:  python benchmarks/grid_convergence.py

For every bundled problem, and for a line and an arc with closed forms, the default
backend plans on the automatic grid for a range of tolerances. The error is measured
against the closed form (line: trapezoidal rest-to-rest under the friction and speed
limits; arc: an object at the centre, accelerating on its friction circle's edge, see
``tests/test_grid_accuracy.py``) or against the converged optimum, extrapolated from
two fine grids (``2 T(tol/4) - T(tol/2)`` at the smallest tolerance: the discretisation,
constant acceleration per stage with the constraints at both stage ends, converges at
first order). The constants of the automatic grid
(:mod:`slipplan.planning.discretisation`) come from this table: ``error ~ C Delta /
ell`` with ``ell = 1 / max(|kappa|, sqrt|kappa'|)``, and the ramp term that resolves
short speed ramps on straights.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
from scipy.integrate import quad

import slipplan
from slipplan.course import Arc, Line
from slipplan.problem import PlanSettings, Problem
from slipplan.robot import CarriedObject, Robot

ROOT = Path(__file__).resolve().parents[1]
TOLERANCES = (4e-3, 2e-3, 1e-3, 5e-4)
G = 9.81


def line_problem() -> tuple[Problem, float]:
    """A 7.28 m line with a 0.3 m/s wheel limit (ramps of 15 mm), and its closed form."""
    obj = CarriedObject(name="cup", position=(0.1, 0.05), mu_static=0.3)
    p = Problem(
        course=Line(7.28),
        robot=Robot(tread=0.3, max_wheel_speed=0.3),
        objects=(obj,),
        plan=PlanSettings(),
    )
    a, v = 0.3 * G, 0.3
    return p, 7.28 / v + v / a


def arc_problem() -> tuple[Problem, float]:
    """A 1.5 m radius, 3 rad arc, an object at the centre, and its closed form."""
    R, angle, a = 1.5, 3.0, 0.3 * G
    obj = CarriedObject(name="cup", position=(0.0, 0.0), mu_static=0.3)
    p = Problem(
        course=Arc(R, angle),
        robot=Robot(tread=0.3, max_wheel_speed=50.0),
        objects=(obj,),
        plan=PlanSettings(),
    )
    L = R * angle
    half = min(L / 2, math.pi * R / 4)
    ramp, _ = quad(lambda phi: 1 / math.sqrt(math.sin(phi)), 0.0, 2 * half / R)
    return p, 2 * ramp * (R / 2) / math.sqrt(a * R) + (L - 2 * half) / math.sqrt(a * R)


def main() -> int:
    """Print and write the convergence table."""
    rows = [
        "| problem | reference | grid tolerance | grid points | traversal time [s] | error |"
        " error / tolerance |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    cases = [("line_7.28m_short_ramps", *line_problem()), ("arc_R1.5m", *arc_problem())]
    for path in sorted((ROOT / "problems").glob("*.toml")):
        cases.append((path.stem, slipplan.load_problem(path), None))
    worst = 0.0
    for name, problem, exact in cases:
        if exact is None:
            t_half, t_quarter = (
                slipplan.plan(problem, grid_tolerance=TOLERANCES[-1] / k).traversal_time
                for k in (2, 4)
            )
            ref, kind = 2 * t_quarter - t_half, "converged"
        else:
            ref, kind = exact, "closed form"
        for tol in TOLERANCES:
            r = slipplan.plan(problem, grid_tolerance=tol)
            err = (r.traversal_time - ref) / ref
            worst = max(worst, err / tol)
            rows.append(
                f"| {name} | {kind} | {tol:g} | {r.n_points} | {r.traversal_time:.5f} | "
                f"{100 * err:.4f} % | {err / tol:.2f} |"
            )
            print(rows[-1], flush=True)
    lines = [
        "# Grid convergence",
        "",
        "Produced by `python benchmarks/grid_convergence.py`. Reference: the closed form "
        "(line, arc) or the converged optimum, extrapolated from the same problem at 2 and "
        f"4 times smaller tolerance than {TOLERANCES[-1]:g} (first order). The error is "
        "positive (the discretisation is conservative), and includes what the interior "
        "check costs (a profile tightened where it exceeded a constraint between grid "
        "points).",
        "",
        *rows,
        "",
        f"Largest error / tolerance: {worst:.2f} (at most 1: the grid tolerance bounds the "
        "relative error of the traversal time).",
        "",
    ]
    out = ROOT / "benchmarks" / "grid_convergence.md"
    out.write_text("\n".join(lines))
    print(f"wrote {out}; largest error / tolerance {worst:.2f}")
    return 0 if np.isfinite(worst) and worst <= 1.0 else 1


if __name__ == "__main__":
    sys.exit(main())
