"""Solve time of jerk-limited plans (native and CasADi), at 1000 and 4000 stages.

The benchmark problem of ``bench_plan.py`` (the paper's sine course with its block and a
cup) with ``[robot] max_jerk`` set; the time of one ``slipplan.plan`` call, end to end,
with the default backend (native: the jerk-free optimum by its passes, then the elastic
barrier method of ``slipplan.planning.barrier``) and with CasADi (IPOPT from the same
jerk-free optimum), the cross-check: the two traversal times and their difference. A
second table runs both on ``waiter_tray`` (max_jerk 2, its own grid), the problem on
which a plain barrier start found a worse local optimum. A third table (the sweep)
plans every bundled problem with the jerk limits of :data:`SWEEP_LIMITS` on its own
grid, once each with the default backend, and says which jerk path solved it, after how
many Newton steps and how long the barrier method ran (to converge, or to give up and
hand over to IPOPT) and how long IPOPT then took. Prints markdown tables;
``benchmarks/README.md`` holds the last run's.

    python benchmarks/bench_jerk.py [--quick] [--no-sweep]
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
from slipplan.errors import SolverError  # noqa: E402

#: The jerk limit, m/s^3: it binds on the benchmark course.
MAX_JERK = 1.5
STAGES = (1000, 4000)
#: Target of issue 12 at 1000 stages, s.
TARGET = 0.1
#: The limits of the sweep over the bundled problems, m/s^3.
SWEEP_LIMITS = (
    {"max_jerk": 0.5},
    {"max_jerk": 2.0},
    {"max_jerk": 8.0},
    {"max_jerk": 1.0, "max_wheel_jerk": 1.5},
    {"max_wheel_jerk": 1.0},
    {"max_wheel_jerk": 3.0},
)


def timed(problem, backend: str | None, repeats: int):
    """Median wall and CPU time of ``slipplan.plan`` (after one untimed call), and the plan."""
    slipplan.plan(problem, backend)  # compile / build the solver once
    wall, cpu, plan = [], [], None
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        plan = slipplan.plan(problem, backend)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu), plan


def row(label, problem, repeats: int, casadi_repeats: int) -> tuple[str, float]:
    """One markdown row: native against CasADi on ``problem``."""
    w, c, plan = timed(problem, None, repeats)
    try:
        wc, cc, ref = timed(problem, "casadi", casadi_repeats)
    except SolverError as err:  # the plan's own check refused IPOPT's profile
        print(f"{label}: CasADi refused: {err}", file=sys.stderr)
        wc, ref = float("nan"), None
    free = slipplan.plan(problem.with_robot(max_jerk=float("inf")))
    sol = plan.solution
    start = sol.timings.get("jerk_free_start", float("nan"))
    if ref is None:
        casadi = "refused | - | - | -"
    else:
        casadi = (
            f"{1e3 * wc:.0f} | {ref.solution.iterations} | {ref.traversal_time:.6f} | "
            f"{100 * (plan.traversal_time / ref.traversal_time - 1):+.5f} %"
        )
    return (
        f"| {label} | {1e3 * w:.0f} | {1e3 * c:.0f} | {sol.jerk_solver} | {sol.newton_steps} | "
        f"{1e3 * start:.1f} | {casadi.split(' | ', 2)[0]} | {casadi.split(' | ', 2)[1]} | "
        f"{plan.traversal_time:.6f} | {casadi.split(' | ', 2)[2]} | "
        f"{100 * (plan.traversal_time / free.traversal_time - 1):+.1f} % |",
        w,
    )


def sweep() -> list[str]:
    """The sweep table: every bundled problem under every limit of SWEEP_LIMITS."""
    rows = [
        "| problem | limits [m/s^3] | stages | jerk path | Newton steps | barrier [ms] | "
        "IPOPT [ms] | plan [ms] | traversal [s] |",
        "| --- | --- | ---: | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for path in sorted((ROOT / "problems").glob("*.toml")):
        base = slipplan.load_problem(path)
        for limits in SWEEP_LIMITS:
            problem = base.with_robot(**limits)
            t0 = time.perf_counter()
            plan = slipplan.plan(problem)
            wall = time.perf_counter() - t0
            sol = plan.solution
            ipopt = sol.timings.get("ipopt", 0.0)
            # on a fallback the barrier's time is the solve time less IPOPT's
            spent = sol.timings.get("barrier", sol.solve_time - ipopt)
            steps = sol.newton_steps if sol.jerk_solver == "barrier" else "-"
            why = f" ({sol.jerk_note.split(' (')[0]})" if sol.jerk_note else ""
            text = ", ".join(f"{k} {v:g}" for k, v in limits.items())
            rows.append(
                f"| {path.stem} | {text} | {len(plan.s) - 1} | {sol.jerk_solver}{why} | "
                f"{steps} | {1e3 * spent:.0f} | {1e3 * ipopt:.0f} | {1e3 * wall:.0f} | "
                f"{plan.traversal_time:.6f} |"
            )
            print(rows[-1], file=sys.stderr, flush=True)
    return rows


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    parser.add_argument("--no-sweep", action="store_true", help="skip the bundled problems")
    args = parser.parse_args(argv)
    repeats = 1 if args.quick else 5
    casadi_repeats = 1
    head = [
        "| problem | native plan [ms] | CPU [ms] | jerk path | Newton steps | jerk-free start "
        "[ms] | CasADi plan [ms] | IPOPT iterations | traversal, native [s] | CasADi [s] | "
        "native vs CasADi | cost of the limit |",
        "| --- | ---: | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    rows = list(head)
    at_1000 = None
    problem = two_object_sine().with_robot(max_jerk=MAX_JERK)
    for n in STAGES:
        text, w = row(
            f"benchmark, {n} stages", problem.with_plan(grid_points=n + 1), repeats, casadi_repeats
        )
        rows.append(text)
        if n == 1000:
            at_1000 = w
    tray = slipplan.load_problem(ROOT / "problems" / "waiter_tray.toml").with_robot(max_jerk=2.0)
    text, _ = row("waiter_tray, max_jerk 2", tray, max(1, repeats // 2), casadi_repeats)
    rows.append(text)
    print(
        f"Jerk-limited planning, max_jerk = {MAX_JERK} m/s^3 (waiter_tray: 2); {machine()}; "
        f"load average {os.getloadavg()[0]:.1f}; Python {platform.python_version()}"
    )
    print()
    print("\n".join(rows))
    print()
    met = "met" if at_1000 is not None and at_1000 < TARGET else "not met"
    print(f"Target: under {1e3 * TARGET:.0f} ms at 1000 stages: {met} ({1e3 * at_1000:.0f} ms).")
    if not args.no_sweep:
        rows = sweep()
        print()
        print(f"Sweep over the bundled problems; load average {os.getloadavg()[0]:.1f}")
        print()
        print("\n".join(rows))


if __name__ == "__main__":
    main()
