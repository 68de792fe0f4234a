"""How long ``slipplan verify`` takes, and what it finds, on every bundled problem.

Run from the repository root:  python benchmarks/bench_verify.py

For every bundled problem: the MuJoCo replay of its plan (median wall time of 3, the
planning excluded), at time scale 1 and at 1.05, with the largest slide and whether an
object fell over; and the same plan planned with a margin of 1.02 on friction and on
tipping (heights times 1.02), replayed with the true heights. Target: under 10 s per
replay on 2 cores. Prints a Markdown table for benchmarks/README.md.
"""

from __future__ import annotations

import os
import platform
import statistics
import time
from pathlib import Path

import slipplan
from slipplan.physics import verify

ROOT = Path(__file__).resolve().parents[1]
REPEATS = 3


def with_tipping_margin(problem, margin: float):
    """Heights times ``margin``: the plan keeps tipping utilisation <= 1 / margin."""
    for o in problem.objects:
        if o.height is not None:
            problem = problem.with_object(o.name, height=o.height * margin)
    return problem


def timed(plan, problem=None, time_scale=1.0):
    walls, result = [], None
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        result = verify(plan, problem, time_scale=time_scale)
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls), result


def verdict(result) -> str:
    slide = max(o.max_slide_m for o in result.objects)
    fell = [o.name for o in result.objects if o.tipped]
    return f"{1e3 * slide:.2f}" + (f", fell: {', '.join(fell)}" if fell else "")


def main() -> int:
    import mujoco

    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load "
          f"{os.getloadavg()[0]:.1f}, mujoco {mujoco.__version__}")
    print("| problem | bodies | motion [s] | wall [s] | margin 1.02: slide [mm] | "
          "margin 1: slide [mm] | margin 1 at 1.05x: slide [mm] |")
    print("| --- | ---: | ---: | ---: | --- | --- | --- |")
    for path in sorted((ROOT / "problems").glob("*.toml")):
        problem = slipplan.load_problem(path)
        plan = slipplan.plan(problem)
        wall, nominal = timed(plan)
        careful = slipplan.plan(with_tipping_margin(problem, 1.02), friction_margin=1.02)
        held = verify(careful, problem)
        fast = verify(plan, time_scale=1.05)
        print(f"| {path.stem} | {len(nominal.objects)} | {nominal.duration:.2f} | {wall:.2f} "
              f"| {verdict(held)} | {verdict(nominal)} | {verdict(fast)} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
