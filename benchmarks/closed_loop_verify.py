"""Closed-loop runs with real sensing, judged by MuJoCo as well as by the simulator.

The simulator shares its slip model with the planner; ``slipplan verify`` (MuJoCo) does
not. Every bundled problem and every made-up course (``benchmarks/courses``), prepared as
``noise_sweep.py`` prepares them (``mu_kinetic = 0.8 mu_static``, ``friction_margin =
"auto"``), is driven by the ``plan`` controller with ``sensing = "amr"`` for a few seeds;
each run is then replayed in MuJoCo (``slipplan.verify(run)``, the run's own motion).
Printed per run: the simulator's slip events, peak friction and tipping utilisation,
objects lost, time over the nominal plan at margin 1; MuJoCo's largest slide of any body
(mm) and whether any body fell.

    python benchmarks/closed_loop_verify.py [--seeds 3] [--preset amr]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))

from noise_sweep import nominal_time, prepared, problem_files  # noqa: E402

import slipplan  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--preset", default="amr")
    parser.add_argument("--controller", default="plan")
    args = parser.parse_args(argv)
    print(
        f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, load {os.getloadavg()[0]:.1f}"
    )
    print(
        "| problem | seed | slips | peak friction | peak tipping | lost | time / nominal "
        "| MuJoCo max slide [mm] | MuJoCo fell |"
    )
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |")
    worst_slide, failures = 0.0, 0
    t0 = time.perf_counter()
    for path in problem_files():
        problem = prepared(path, 0.0)
        q = problem.with_sensing(preset=args.preset)
        for seed in range(args.seeds):
            run = slipplan.simulate(q, args.controller, seed=seed)
            m = run.metrics()
            laps = run.laps or 1
            done = m["completion_time_s"]
            ratio = done / nominal_time(problem, laps) if done is not None else float("nan")
            check = slipplan.verify(run)
            slide = max(o.max_slide_m for o in check.objects)
            fell = [o.name for o in check.objects if o.tipped]
            tip = m.get("max_tipping_utilisation")
            worst_slide = max(worst_slide, slide)
            failures += bool(m["slip_events"] or m["objects_lost"] or fell)
            print(
                f"| {os.path.basename(path)[:-5]} | {seed} | {m['slip_events']} | "
                f"{m['max_friction_utilisation']:.3f} | "
                f"{'-' if tip is None else f'{tip:.3f}'} | {len(m['objects_lost'])} | "
                f"{ratio:.3f} | {1e3 * slide:.2f} | {', '.join(fell) or 'no'} |",
                flush=True,
            )
    print(
        f"\nruns with a slip, a loss or a fall: {failures}; largest MuJoCo slide "
        f"{1e3 * worst_slide:.2f} mm; {time.perf_counter() - t0:.0f} s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
