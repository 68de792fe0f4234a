"""Servo faults against the ``plan`` and ``replan`` controllers, course by course.

Run from the repository root:

    python benchmarks/servo_sweep.py             # the README's sweep (about 4 minutes)
    python benchmarks/servo_sweep.py --quick     # the faults from 0.5 s only

Both wheel servos saturate at 0.2 or 0.3 m/s^2 for 2 s from 0.5, 1.0 or 2.0 s (the
simulator's ``disturbance_kind = "servo"``; the controllers are not told) on the five
open bundled problems and the made-up open courses of ``benchmarks/courses/`` (a closed
course is refused by ``replan``). Each run is simulated with both controllers on the
same tracked plans, and one undisturbed run each as the reference. A line per run:
``K``/``L`` the load kept or lost, ``C``/``-`` completed or not, the slip events and the
completion time (s); then the totals the README's ``replan`` section quotes. To compare
with an earlier controller, run the script at that commit.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_plan import machine  # noqa: E402

from slipplan.problem import load_problem  # noqa: E402
from slipplan.tracking import simulate, tracked_plans  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
LEVELS = (0.2, 0.3)  # m/s^2
STARTS = (0.5, 1.0, 2.0)  # s
DURATION = 2.0  # s


def courses() -> list[Path]:
    """The open bundled problems and the made-up open courses."""
    files = sorted((ROOT / "problems").glob("*.toml")) + sorted(
        (ROOT / "benchmarks" / "courses").glob("*.toml"))
    return [f for f in files if not load_problem(f).course.closed]


def outcome(metrics: dict) -> tuple[bool, bool, int, float | None]:
    """(load kept, completed, slip events, completion time s or None) of a run."""
    return (bool(metrics["load_intact"]), bool(metrics["completed"]),
            int(metrics["slip_events"]), metrics["completion_time_s"])


def fmt(o) -> str:
    kept, done, slips, t = o
    return f"{'K' if kept else 'L'}{'C' if done else '-'} {slips:2d} {t if t else '-':>6}"


def main() -> int:
    """Print the runs and the totals."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="the faults from 0.5 s only")
    args = parser.parse_args()
    starts = STARTS[:1] if args.quick else STARTS
    t0 = time.perf_counter()
    totals = {"runs": 0, "plan kept": 0, "replan kept": 0, "replan completed with load": 0,
              "replan completed": 0, "only plan kept": 0, "only replan kept": 0}
    print(f"{'course':28s} {'fault':10s} {'plan':14s} {'replan':14s}")
    for path in courses():
        problem = load_problem(path).with_tracking(controller="replan")
        plans = tracked_plans(problem)
        for fault in [None] + [(s, a) for a in LEVELS for s in starts]:
            kw = {} if fault is None else {
                "disturbance_time": fault[0], "disturbance_duration": DURATION,
                "disturbance_kind": "servo", "disturbance_servo_accel": fault[1]}
            p = outcome(simulate(problem, "plan", plans=plans, **kw).metrics())
            r = outcome(simulate(problem, "replan", plans=plans, **kw).metrics())
            label = "none" if fault is None else f"{fault[0]} s, {fault[1]}"
            print(f"{path.stem:28s} {label:10s} {fmt(p):14s} {fmt(r):14s}", flush=True)
            if fault is None:
                continue
            totals["runs"] += 1
            totals["plan kept"] += p[0]
            totals["replan kept"] += r[0]
            totals["replan completed with load"] += r[0] and r[1]
            totals["replan completed"] += r[1]
            totals["only plan kept"] += p[0] and not r[0]
            totals["only replan kept"] += r[0] and not p[0]
    print()
    for k, v in totals.items():
        print(f"{k}: {v}")
    print(f"\n{time.perf_counter() - t0:.0f} s on {machine()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
