"""Where the tracked run loses time against the nominal plan, and what the objects feel.

Run from the repository root:  ``python benchmarks/loss_budget.py``  (``--problems
paper_sine`` for some of them; ``--quick`` for the first and the last configuration only).

For every bundled problem the ``plan`` controller is simulated in a waterfall of
configurations, each switching one more cause off in the simulator (the tracked plan is
made anew for each, from the same ``[tracking]`` settings the run uses):

1. ``as shipped`` -- the file's settings;
2. ``limiter off`` -- the safety net of Sec. 5 (Eq. 25-29) removed;
3. ``no margin`` -- ``[tracking].plan_friction_margin = 1`` (no blanket margin on mu);
4. ``h = 1 ms`` -- a 1 ms control period, equal to the simulation step: the wheel
   commands change every step, so no zero-order-hold ripple is left to see (the servo's
   lag stays);
5. ``tau = 1 ms`` -- and a 1 ms servo: no lag either (the simulator, stepping at 1 ms,
   sees no ripple from it; a planner that knows the servo budgets the ripple such a fast
   servo really has within a 1 ms period, r = 1.58);
6. ``exact guidance`` -- and the diagnostic ``"course"`` guidance, which drives the
   course itself (curvature feed-forward and a linear feedback) instead of the paper's
   look-ahead arcs: the guidance's own curvature and yaw acceleration are gone.

For each run the gap to the nominal plan (what ``slipplan plan`` prints for the file) is
split into: the tracked plan's own cost (its traversal time over the nominal's: the
blanket margin, or the budgets for the servo and the driven path), the time lost at the
start (the run's lag behind the tracked plan at the end of the plan's first
acceleration), while running (the lag's growth up to the start of the plan's final
braking) and at the final stop with completion detection (the rest). On a closed course
the laps are reported instead: the first against the nominal standing-start lap, the
second against the nominal periodic lap.

"peak actual/plan" is the largest ratio, over the run's control periods where the plan
uses at least half of the friction budget, of an object's friction utilisation in the
simulator (the peak of the period, at 1 ms resolution) to the utilisation the tracked
plan budgets for it at the same arc length (its constraints, with their servo ripple if
any, against the nominal mu). It shows what the actuators and the guidance add on top of
what the plan expected.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_plan import machine  # noqa: E402

import slipplan  # noqa: E402
from slipplan.planning.result import friction_budget_used  # noqa: E402
from slipplan.tracking import simulate, tracked_plans  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

#: The waterfall: each configuration switches one more cause off.
CONFIGURATIONS = (
    ("as shipped", {}),
    ("limiter off", {"limiter": False}),
    ("no margin", {"plan_friction_margin": 1.0}),
    ("h = 1 ms", {"control_period": 0.001}),
    ("tau = 1 ms", {"servo_time_constant": 0.001}),
    ("exact guidance", {"guidance": "course"}),
)
#: Plan utilisation above which the actual/plan ratio is taken.
RATIO_FLOOR = 0.5


def _settings(problem, overrides: dict):
    keys = {k: v for k, v in overrides.items() if k != "limiter"}
    return dataclasses.replace(problem.tracking, **keys)


def _tracked_time(plans, laps: int) -> float:
    if hasattr(plans, "tracked_time"):
        return plans.tracked_time(laps)
    return plans.reference_time(laps)  # before the plan was planned for the robot


def _plan_time_at(plan, s: float) -> float:
    from slipplan.tracking.controllers import _plan_time_at as at

    return at(plan, s)


def analyse(problem, name: str, overrides: dict) -> dict:
    """One run of the waterfall and its loss split."""
    settings = _settings(problem, overrides)
    closed = problem.course.closed
    laps = settings.laps if closed else 1
    plans = tracked_plans(problem, settings)
    run = simulate(problem, "plan", plans=plans, **overrides)
    L = problem.course.length
    nominal = slipplan.plan(problem, periodic=True) if closed else slipplan.plan(problem)
    out = {
        "config": name,
        "completed": run.completed,
        "slips": sum(len(o.slip_intervals) for o in run.objects),
        "peak_util": max(o.max_utilisation for o in run.objects),
        "nominal": nominal.traversal_time,
    }
    # Lag of the run behind its tracked plan, as a function of progress.
    progress = np.maximum.accumulate(run.s)
    keep = np.concatenate([[True], np.diff(progress) > 1e-9])
    prog, t_run = progress[keep], run.t[keep]

    def lag(p: float) -> float:
        plan, sigma = plans.plan_at(p, L)
        base = 0.0
        if closed and p >= L:
            base = plans.first.traversal_time + ((p - L) // L) * plans.periodic.traversal_time
        return float(np.interp(p, prog, t_run)) - (base + _plan_time_at(plan, sigma))

    first = plans.first
    accel_end = np.flatnonzero(first.a[:-1] < 0)
    s_a = float(first.s[accel_end[0]]) if accel_end.size else 0.0
    p_a = _progress_of(plans, s_a, prog)
    tracked = _tracked_time(plans, laps)
    if closed:
        nominal_first = slipplan.plan(
            problem, v_start=0.0, v_end=float(nominal.v[0]), periodic=False
        ).traversal_time
        out.update(
            lap_times=run.lap_times,
            lap_ratios=[
                (run.lap_times[0] / nominal_first) if run.lap_times else math.nan,
                *(x / nominal.traversal_time for x in run.lap_times[1:]),
            ],
            plan_cost=plans.periodic.traversal_time / nominal.traversal_time - 1.0,
            start=lag(p_a) if run.completed else math.nan,
        )
    else:
        braking = np.flatnonzero(first.a[:-1] >= 0)
        s_b = float(first.s[braking[-1] + 1]) if braking.size else float(first.s[-1])
        p_b = _progress_of(plans, s_b, prog)
        out.update(
            time=run.completion_time,
            ratio=(run.completion_time / nominal.traversal_time) if run.completed else math.nan,
            plan_cost=tracked / nominal.traversal_time - 1.0,
            start=lag(p_a) if run.completed else math.nan,
            running=(lag(p_b) - lag(p_a)) if run.completed else math.nan,
            stop=(run.completion_time - tracked - lag(p_b)) if run.completed else math.nan,
        )
    out["ratio_util"] = _peak_ratio(problem, plans, run, L)
    return out


def _progress_of(plans, sigma: float, prog: np.ndarray) -> float:
    """The progress at which the first plan's path reaches ``sigma`` (inverse map)."""
    grid = np.linspace(0.0, float(prog[-1]), 4000)
    sig = np.array([plans.plan_at(p, float("inf"))[1] for p in grid])
    return float(np.interp(sigma, sig, grid))


def _peak_ratio(problem, plans, run, L: float) -> float:
    """Largest actual/plan friction utilisation where the plan uses at least RATIO_FLOOR."""
    margin = plans.friction_margin
    worst = 0.0
    cache = {}
    for trace, obj in zip(run.objects, problem.objects, strict=True):
        for k in range(1, len(run.t)):
            plan, sigma = plans.plan_at(run.s[k - 1], L)
            key = (id(plan), obj.name)
            if key not in cache:
                cache[key] = friction_budget_used(plan, obj.name, margin)
            plan2, sigma2 = plans.plan_at(run.s[k], L)
            util = cache[key]
            lo, hi = sorted((sigma, sigma2 if plan2 is plan else float(plan.s[-1])))
            inside = (plan.s >= lo) & (plan.s <= hi)
            expected = max(
                float(np.interp(lo, plan.s, util)),
                float(np.interp(hi, plan.s, util)),
                float(util[inside].max()) if inside.any() else 0.0,
            )
            if expected >= RATIO_FLOOR:
                worst = max(worst, float(trace.utilisation[k]) / expected)
    return worst


def _pct(x: float) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{100 * x:+.1f} %"


def _sec(x: float) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:+.3f}"


def table(results: dict[str, list[dict]]) -> str:
    """The markdown table."""
    head = (
        "| problem | configuration | completed | time / nominal | tracked plan's cost | "
        "start [s] | running [s] | stop + detection [s] | slip events | peak util | "
        "peak actual/plan |"
    )
    lines = [head, "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for stem, rows in results.items():
        for r in rows:
            if "lap_ratios" in r:
                laps = " / ".join(f"{x:.3f}" for x in r["lap_ratios"])
                ratio = f"laps {laps}"
                running = stop = "-"
            else:
                ratio = "-" if not math.isfinite(r["ratio"]) else f"{r['ratio']:.3f}"
                running, stop = _sec(r["running"]), _sec(r["stop"])
            lines.append(
                f"| {stem} | {r['config']} | {'yes' if r['completed'] else 'no'} | {ratio} | "
                f"{_pct(r['plan_cost'])} | {_sec(r['start'])} | {running} | {stop} | "
                f"{r['slips']} | {r['peak_util']:.3f} | {r['ratio_util']:.3f} |"
            )
    return "\n".join(lines)


def main(argv=None) -> int:
    """Print the table (and the machine and the command)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problems", nargs="*", help="problem stems (default: all bundled)")
    parser.add_argument("--quick", action="store_true", help="first and last configuration")
    args = parser.parse_args(argv)
    paths = sorted((ROOT / "problems").glob("*.toml"))
    if args.problems:
        paths = [p for p in paths if p.stem in args.problems]
    configs = CONFIGURATIONS
    if args.quick:
        configs = (CONFIGURATIONS[0], CONFIGURATIONS[-1])
    wall = time.perf_counter()
    results: dict[str, list[dict]] = {}
    for path in paths:
        problem = slipplan.load_problem(path)
        rows, overrides = [], {}
        for name, change in configs:
            overrides = {**overrides, **change}
            rows.append(analyse(problem, name, dict(overrides)))
            print(f"{path.stem}: {name} done", file=sys.stderr, flush=True)
        results[path.stem] = rows
    print(table(results))
    print()
    print(
        f"Produced by `python benchmarks/loss_budget.py` in {time.perf_counter() - wall:.0f} s "
        f"on {machine()}."
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
