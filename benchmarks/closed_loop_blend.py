"""Every bundled problem in closed loop with the ``plan`` controller, ``curvature_jump``
= "blend" (the default) and "stop": slip events, peak utilisation, time against the plan.

Run from the repository root:  ``python benchmarks/closed_loop_blend.py``.

Each row: the problem, the curvature-jump mode, the nominal plan's traversal time (what
``slipplan plan`` prints), the run's completion (closed course: its laps) over the nominal
plan's time over the run, the slip events, the largest friction utilisation of the run,
whether the load is intact, and the transitions blended. Only a course with curvature
jumps that matter differs between the two modes (``delivery_box_bottle`` among the
bundled ones); the others are run once.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_plan import machine  # noqa: E402

import slipplan  # noqa: E402
from slipplan.tracking import simulate  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    print(f"# {machine()}")
    print("| problem | curvature_jump | plan [s] | run / plan | slip events | peak util | "
          "load | blended |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for path in sorted((ROOT / "problems").glob("*.toml")):
        problem = slipplan.load_problem(path)
        modes = ("blend", "stop")
        if not slipplan.plan(problem).blend:
            modes = ("blend",)
        for mode in modes:
            p = problem.with_plan(curvature_jump=mode)
            plan = slipplan.plan(p)
            t0 = time.perf_counter()
            run = simulate(p, "plan")
            m = run.metrics()
            blended = (", ".join(f"{ln:.3g} m" for _, ln in plan.blend.transitions)
                       if plan.blend else "-")
            ratio = m["time_ratio"]
            print(f"| {path.stem} | {mode} | {plan.traversal_time:.3f} | "
                  f"{ratio:.4f} | {m['slip_events']} | {m['max_friction_utilisation']:.3f} | "
                  f"{'intact' if m['load_intact'] else 'LOST'} | {blended} |"
                  f"  <!-- {time.perf_counter() - t0:.1f} s -->")


if __name__ == "__main__":
    main()
