"""Every bundled problem with its own settings at max_jerk 0.5, 2 and 10 m/s^3.

For each: whether it plans, the traversal time, the reported peak jerk, the largest
``|da/dt|`` of the plan's 1 ms samples (finite differences), which solver the native
backend used for the jerk-limited problem, and the wall time of the plan. Prints a
markdown table.

    python benchmarks/jerk_bundled_sweep.py
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

import slipplan

ROOT = Path(__file__).resolve().parents[1]
DT = 1e-3


def main() -> None:
    print("| problem | max_jerk | traversal s | peak jerk | sampled max da/dt | solver | wall s |")
    print("|---|---|---|---|---|---|---|")
    for path in sorted((ROOT / "problems").glob("*.toml")):
        for J in (0.5, 2.0, 10.0):
            problem = slipplan.load_problem(path).with_robot(max_jerk=J)
            t0 = time.perf_counter()
            try:
                plan = slipplan.plan(problem)
            except Exception as err:  # noqa: BLE001 - reported in the table
                print(f"| {path.stem} | {J:g} | failed: {type(err).__name__} | | | | "
                      f"{time.perf_counter() - t0:.1f} |", flush=True)
                continue
            wall = time.perf_counter() - t0
            smp = plan.sample(np.arange(0.0, plan.traversal_time, DT))
            jmax = float(np.max(np.abs(np.diff(smp.a))) / DT)
            solver = plan.record().get("jerk_solver", "")
            print(f"| {path.stem} | {J:g} | {plan.traversal_time:.4f} | {plan.peak_jerk:.4g} | "
                  f"{jmax:.4g} | {solver} | {wall:.1f} |", flush=True)


if __name__ == "__main__":
    main()
