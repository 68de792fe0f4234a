"""Closed-loop runs with real sensing: slip, loss, time and tracking against sensor noise.

Every bundled problem (``problems/*.toml``) and every made-up course
(``benchmarks/courses/*.toml``), with each object's ``mu_kinetic = 0.8 mu_static``,
planned with ``[plan] friction_margin = "auto"``, driven with ``[tracking] sensing``
(default ``amr``) at ``noise_scale`` 0, 0.5, 1, 2 and 4 (x the preset's figures) by the
``plan``, ``replan`` (open courses) and ``greedy`` (limiter on) controllers, seeded.
Per run: slip events, the largest slide (m), the true peak friction utilisation,
objects lost, the completion time over the nominal plan's at margin 1.0, and the
largest cross-track error (m). ``--friction-scale 0.9 --uncertainty 0.1`` is the
"sensing and friction error" case of issue 21.

    python benchmarks/noise_sweep.py --quick                    # 2 seeds, amr at 1x
    python benchmarks/noise_sweep.py --out sweep.csv --figure docs/noise_sweep.png

The full sweep (20 seeds, five levels, three controllers, two presets) is long (hours
on one core); ``--quick`` takes a few minutes. Prints one line per
(problem, controller, preset, level) with the worst over the seeds, and the worst case
of the whole sweep.
"""

from __future__ import annotations

import argparse
import csv
import glob
import math
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import slipplan  # noqa: E402
from slipplan.errors import SlipplanError  # noqa: E402

#: Kinetic over static friction of every object in the sweep.
KINETIC_RATIO = 0.8


def problem_files() -> list[str]:
    """The bundled problems and the made-up courses."""
    return sorted(glob.glob(os.path.join(ROOT, "problems", "*.toml"))) + sorted(
        glob.glob(os.path.join(ROOT, "benchmarks", "courses", "*.toml")))


def prepared(path: str, uncertainty: float, margin: str | float = "auto"):
    """The problem with mu_k = 0.8 mu_s and the margin (default the auto margin)."""
    p = slipplan.load_problem(path)
    for o in p.objects:
        p = p.with_object(o.name, mu_kinetic=KINETIC_RATIO * o.mu_static)
    return p.with_plan(friction_margin=margin, friction_uncertainty=uncertainty)


def nominal_time(problem, laps: int) -> float:
    """The nominal plan's time over the run at friction margin 1.0, s."""
    from slipplan.tracking.tracked_plan import reference_plans

    plans = reference_plans(problem.with_plan(friction_margin=1.0, tipping_margin=1.0))
    return plans.nominal_time(laps)


def one_run(problem, controller: str, preset: str, level: float, seed: int,
            friction_scale: float) -> dict:
    """One seeded run's metrics."""
    q = problem.with_sensing(preset=preset, noise_scale=level)
    run = slipplan.simulate(q, controller, seed=seed, friction_scale=friction_scale)
    m = run.metrics()
    laps = run.laps or 1
    ref = nominal_time(problem, laps)
    done = m["completion_time_s"]
    return {
        "slip_events": m["slip_events"],
        "max_slide_m": m["slip_distance_m"] or 0.0,
        "peak_util": m["max_friction_utilisation"],
        "objects_lost": len(m["objects_lost"]),
        "time_ratio": (done / ref) if done is not None else math.inf,
        "max_cross_track_m": m["max_cross_track_m"],
        "margin": run.plan_friction_margin,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 seeds, level 1 only, amr")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--levels", type=float, nargs="+", default=[0.0, 0.5, 1.0, 2.0, 4.0])
    ap.add_argument("--presets", nargs="+", default=["amr", "amr-jumps"])
    ap.add_argument("--controllers", nargs="+", default=["plan", "replan", "greedy"])
    ap.add_argument("--problems", nargs="+", default=None, help="default: all")
    ap.add_argument("--friction-scale", type=float, default=1.0,
                    help="true friction / the file's (default 1)")
    ap.add_argument("--uncertainty", type=float, default=0.0,
                    help="[plan] friction_uncertainty (default 0)")
    ap.add_argument("--margin", default="auto",
                    help="[plan] friction_margin: 'auto' (default) or a number (1.0 measures "
                    "what the loop adds over a plan without margin)")
    ap.add_argument("--out", help="CSV of every run")
    ap.add_argument("--figure", help="PNG: peak utilisation and time against noise")
    args = ap.parse_args(argv)
    if args.quick:
        args.seeds, args.levels, args.presets = 2, [1.0], ["amr"]
    files = args.problems or problem_files()
    rows = []
    t0 = time.perf_counter()
    for path in files:
        margin = args.margin if args.margin == "auto" else float(args.margin)
        problem = prepared(path, args.uncertainty, margin)
        name = os.path.basename(path)
        for controller in args.controllers:
            if controller == "replan" and problem.course.closed:
                continue
            for preset in args.presets:
                for level in args.levels:
                    group = []
                    for seed in range(args.seeds):
                        try:
                            rec = one_run(problem, controller, preset, level, seed,
                                          args.friction_scale)
                        except SlipplanError as err:
                            print(f"{name} {controller}: {err}", file=sys.stderr)
                            break
                        rec.update(problem=name, controller=controller, preset=preset,
                                   level=level, seed=seed)
                        group.append(rec)
                    rows.extend(group)
                    if group:
                        print(f"{name:28s} {controller:7s} {preset:9s} x{level:<4g} "
                              f"slips {sum(r['slip_events'] for r in group):3d}  "
                              f"lost {sum(r['objects_lost'] for r in group):2d}  "
                              f"peak {max(r['peak_util'] for r in group):.3f}  "
                              f"time {max(r['time_ratio'] for r in group):.3f}  "
                              f"xtrack {max(r['max_cross_track_m'] for r in group):.4f}  "
                              f"margin {group[0]['margin']:.3f}", flush=True)
    if rows:
        worst = max(rows, key=lambda r: (r["slip_events"], r["peak_util"]))
        print(f"worst: {worst}")
    print(f"{len(rows)} runs in {time.perf_counter() - t0:.0f} s")
    if args.out and rows:
        with open(args.out, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    if args.figure and rows:
        figure(rows, args.figure)
    return 0


def figure(rows: list[dict], path: str) -> None:
    """Peak utilisation and time ratio (worst over problems and seeds) against noise."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.4))
    keys = sorted({(r["controller"], r["preset"]) for r in rows})
    for controller, preset in keys:
        sel = [r for r in rows if r["controller"] == controller and r["preset"] == preset]
        levels = sorted({r["level"] for r in sel})
        peak = [max(r["peak_util"] for r in sel if r["level"] == v) for v in levels]
        ratio = [max(r["time_ratio"] for r in sel if r["level"] == v) for v in levels]
        ax1.plot(levels, peak, marker="o", label=f"{controller}, {preset}")
        ax2.plot(levels, ratio, marker="o", label=f"{controller}, {preset}")
    ax1.axhline(1.0, color="k", lw=0.8, ls=":")
    ax1.set_xlabel("noise (x the preset's figures)")
    ax1.set_ylabel("worst true peak friction utilisation")
    ax2.set_xlabel("noise (x the preset's figures)")
    ax2.set_ylabel("worst time / nominal plan at margin 1")
    ax1.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    sys.exit(main())
