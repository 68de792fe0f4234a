"""How fast closed-loop runs simulate; writes benchmarks/tracking.md.

Run from the repository root:  python benchmarks/bench_tracking.py

For every bundled problem and the three speed commands: wall time of one simulated run
(median of 5, planning excluded by passing the tracked plans in), simulated time, and
the ratio (how many times faster than real time). The notebooks sweep many runs, so a
15 s run should take well under a second.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_plan import machine  # noqa: E402

import slipplan  # noqa: E402
from slipplan.tracking import SPEED_COMMANDS, simulate, tracked_plans  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
REPEATS = 5


def main() -> int:
    """Print and write the table."""
    rows = [
        "| problem | controller | simulated [s] | wall time [s] | faster than real time |",
        "| --- | --- | ---: | ---: | ---: |",
    ]
    for path in sorted((ROOT / "problems").glob("*.toml")):
        problem = slipplan.load_problem(path)
        plans = tracked_plans(problem)
        for controller in SPEED_COMMANDS:
            walls = []
            for _ in range(REPEATS):
                t0 = time.perf_counter()
                run = simulate(problem, controller, plans=plans)
                walls.append(time.perf_counter() - t0)
            wall = statistics.median(walls)
            rows.append(
                f"| {path.stem} | {controller} | {run.simulated_time:.2f} | {wall:.3f} | "
                f"{run.simulated_time / wall:.0f} x |"
            )
            print(rows[-1], flush=True)
    text = "\n".join(
        ["# Tracking simulation speed", "",
         "Produced by `python benchmarks/bench_tracking.py`; control period 10 ms, "
         "simulation step 1 ms (the defaults).", "", f"Machine: {machine()}.", "", *rows, ""]
    )
    (ROOT / "benchmarks" / "tracking.md").write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
