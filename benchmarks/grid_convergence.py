"""How the traversal time converges with the grid; writes benchmarks/grid_convergence.md.

Run from the repository root:  python benchmarks/grid_convergence.py

For every bundled problem, TOPP-RA plans on the automatic grid for a range of
tolerances; the error is measured against a reference at a 4 times smaller
tolerance. The discretisation (constant acceleration per stage, constraints at both
stage ends) is conservative and converges at first order: the error halves when the
grid spacing halves. The constant in ``error ~ C * Delta / ell`` (``ell = 1 /
max(|kappa|, sqrt|kappa'|)``, the local length over which the curvature changes) that
this measures is what ``slipplan.planning.discretisation`` uses to turn a wanted
accuracy into a grid.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import slipplan

ROOT = Path(__file__).resolve().parents[1]
TOLERANCES = (4e-3, 2e-3, 1e-3, 5e-4)
REFERENCE_FACTOR = 4


def main() -> int:
    """Print and write the convergence table."""
    rows = [
        "| problem | grid tolerance | grid points | traversal time [s] | error vs reference |"
        " error / tolerance |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    worst = 0.0
    for path in sorted((ROOT / "problems").glob("*.toml")):
        problem = slipplan.load_problem(path)
        ref = slipplan.plan(problem, grid_tolerance=TOLERANCES[-1] / REFERENCE_FACTOR)
        for tol in TOLERANCES:
            r = slipplan.plan(problem, grid_tolerance=tol)
            err = (r.traversal_time - ref.traversal_time) / ref.traversal_time
            worst = max(worst, err / tol)
            rows.append(
                f"| {path.stem} | {tol:g} | {r.n_points} | {r.traversal_time:.5f} | "
                f"{100 * err:.4f} % | {err / tol:.2f} |"
            )
            print(rows[-1], flush=True)
    lines = [
        "# Grid convergence",
        "",
        "Produced by `python benchmarks/grid_convergence.py`. Reference: the same problem "
        f"at a {REFERENCE_FACTOR} times smaller tolerance. The error is positive (the "
        "discretisation is conservative) and first order.",
        "",
        *rows,
        "",
        f"Largest error / tolerance: {worst:.2f} (below 1 means the grid tolerance is an "
        "upper bound of the relative error of the traversal time).",
        "",
    ]
    out = ROOT / "benchmarks" / "grid_convergence.md"
    out.write_text("\n".join(lines))
    print(f"wrote {out}; largest error / tolerance {worst:.2f}")
    return 0 if np.isfinite(worst) else 1


if __name__ == "__main__":
    sys.exit(main())
