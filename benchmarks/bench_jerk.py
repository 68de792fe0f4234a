"""Solve time of jerk-limited plans (CasADi), at 1000 and 4000 stages.

The benchmark problem of ``bench_plan.py`` (the paper's sine course with its block and a
cup) with ``[robot] max_jerk`` set; the time of one ``slipplan.plan`` call, end to end,
which includes the jerk-free start the CasADi backend solves first. A second table
times the log-barrier Newton method of ``slipplan.planning.barrier`` on the same
discretisation (native jerk-free optimum, scaled into the limits, then the barrier
solve), which no backend uses yet: it reaches IPOPT's optimum here, but on
``waiter_tray`` with a jerk limit it was slower than CasADi and stopped at a local
optimum 0.16 % slower (issue 12 note). Prints markdown tables;
``benchmarks/README.md`` holds the last run's.

    python benchmarks/bench_jerk.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_plan import machine, two_object_sine  # noqa: E402

import slipplan  # noqa: E402

#: The jerk limit, m/s^3: it binds on the benchmark course.
MAX_JERK = 1.5
STAGES = (1000, 4000)
#: Target of issue 12 at 1000 stages, s.
TARGET = 0.1


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    args = parser.parse_args(argv)
    repeats = 1 if args.quick else 3
    problem = two_object_sine().with_robot(max_jerk=MAX_JERK)
    free = two_object_sine()
    rows = [
        "| stages | jerk-limited plan [ms] | CPU [ms] | IPOPT iterations | jerk-free start [ms] "
        "| traversal, jerk-limited [s] | jerk-free [s] | cost of the limit |",
        "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    at_1000 = None
    for n in STAGES:
        slipplan.plan(problem, grid_points=n + 1)  # build the solver once
        wall, cpu, plan = [], [], None
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            plan = slipplan.plan(problem, grid_points=n + 1)
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        ref = slipplan.plan(free, "casadi", grid_points=n + 1)
        w = statistics.median(wall)
        if n == 1000:
            at_1000 = w
        start = plan.solution.timings.get("jerk_free_start", float("nan"))
        rows.append(
            f"| {n} | {1e3 * w:.0f} | {1e3 * statistics.median(cpu):.0f} | "
            f"{plan.solution.iterations} | {1e3 * start:.1f} | {plan.traversal_time:.4f} | "
            f"{ref.traversal_time:.4f} | "
            f"{100 * (plan.traversal_time / ref.traversal_time - 1):+.1f} % |"
        )
    print(f"Jerk-limited planning, max_jerk = {MAX_JERK} m/s^3, backend {plan.backend}; "
          f"{machine()}; load average {os.getloadavg()[0]:.1f}; Python {platform.python_version()}")
    print()
    print("\n".join(rows))
    print()
    print()
    print(barrier_table(problem, repeats))
    print()
    met = "met" if at_1000 is not None and at_1000 < TARGET else "not met"
    print(f"Target: under {1e3 * TARGET:.0f} ms at 1000 stages: {met} ({1e3 * at_1000:.0f} ms).")


def barrier_table(problem, repeats: int) -> str:
    """The barrier method's time and traversal against CasADi's, as a markdown table."""
    import dataclasses

    import numpy as np

    from slipplan import slipmodel as sm
    from slipplan.planning.barrier import feasible_start, solve_barrier
    from slipplan.planning.discretisation import discretise
    from slipplan.planning.native_backend import solve_native

    rows = [
        "| stages | jerk-free (native) [ms] | barrier solve [ms] | Newton steps "
        "| traversal [s] | vs CasADi |",
        "| ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for n in STAGES:
        p = problem.with_plan(grid_points=n + 1)
        disc = discretise(p)
        ref = slipplan.plan(p, "casadi")
        t_free, t_bar, result = [], [], None
        for _ in range(repeats):
            t0 = time.perf_counter()
            x, _, _ = solve_native(dataclasses.replace(disc, rates=None), v2_start=0.0,
                                   v2_end=0.0, periodic=False)
            t1 = time.perf_counter()
            u = np.diff(x) / (2.0 * disc.deltas)
            rates = sm.rate_values(disc.rates, u, x, disc.deltas, rest_start=True,
                                   rest_end=True, periodic=False)
            result = solve_barrier(disc, 0.0, 0.0, feasible_start(disc, x, rates))
            t_free.append(t1 - t0)
            t_bar.append(time.perf_counter() - t1)
        v = np.sqrt(result.v2)
        T = float(np.sum(2.0 * disc.deltas / (v[:-1] + v[1:])))
        rows.append(
            f"| {n} | {1e3 * statistics.median(t_free):.1f} | "
            f"{1e3 * statistics.median(t_bar):.0f} | {result.newton_steps} | {T:.4f} | "
            f"{100 * (T / ref.traversal_time - 1):+.5f} % |"
        )
    return "Barrier method (slipplan.planning.barrier, not used by a backend):\n\n" + \
        "\n".join(rows)


if __name__ == "__main__":
    main()
