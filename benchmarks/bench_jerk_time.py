"""Jerk-limited plans held in time: cost and cross-check on every bundled problem.

For every bundled problem at about 1000 stages (``grid_points = 1001``) with
``max_jerk`` 2 m/s^3: the wall time of one ``slipplan.plan`` call (median of 3 after an
untimed one), how many rounds the time-domain check solved again
(``slipplan.planning.jerk_time``), the final slow-down ``lambda``, which solver the
native backend used for the jerk-limited problem (the barrier method, or IPOPT for a
periodic lap or a moving end), the traversal time and the jerk-free one; with
``--casadi`` also the CasADi backend's plan time (cold, and warm-started from the
native plan) and the relative difference of the two traversal times. Prints a markdown
table.

    python benchmarks/bench_jerk_time.py [--casadi] [--max-jerk J]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

import slipplan  # noqa: E402
from slipplan.errors import SolverError  # noqa: E402

PROBLEMS = ("paper_sine", "paper_sec62", "paper_round", "waiter_tray", "delivery_box_bottle",
            "warehouse_waypoints")


def timed(fn, repeats: int):
    fn()
    out, times = None, []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--casadi", action="store_true")
    ap.add_argument("--max-jerk", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    slipplan.warm_up()
    head = ("| problem | stages | native plan [ms] | rounds | slow-down | jerk solver | "
            "traversal [s] | jerk-free [s] |")
    if args.casadi:
        head += " CasADi cold [ms] | CasADi warm [ms] | native vs CasADi |"
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for name in PROBLEMS:
        base = slipplan.load_problem(ROOT / "problems" / f"{name}.toml")
        p = base.with_robot(max_jerk=args.max_jerk).with_plan(grid_points=1001)
        wall, plan = timed(lambda p=p: slipplan.plan(p), args.repeats)
        free = slipplan.plan(base.with_plan(grid_points=1001)).traversal_time
        row = (f"| {name} | {plan.n_points - 1} | {1e3 * wall:.0f} | "
               f"{plan.jerk_check['rounds']} | {plan.jerk_check['slowdown']:.5f} | "
               f"{plan.solution.jerk_solver} | {plan.traversal_time:.6f} | {free:.6f} |")
        if args.casadi:
            t0 = time.perf_counter()
            try:
                slipplan.plan(p, "casadi")
                cold = f"{1e3 * (time.perf_counter() - t0):.0f}"
            except SolverError as err:  # IPOPT from the jerk-free optimum, graded grid
                cold = f"fails ({1e3 * (time.perf_counter() - t0):.0f}: {str(err)[:40]})"
            t0 = time.perf_counter()
            ref = slipplan.plan(p, "casadi", warm_start=plan)
            warm = time.perf_counter() - t0
            diff = ref.traversal_time / plan.traversal_time - 1
            row += f" {cold} | {1e3 * warm:.0f} | {100 * diff:+.2e} % |"
        print(row, flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
