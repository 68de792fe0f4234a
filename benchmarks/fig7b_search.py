"""Search for a sine-course set-up in which both of the paper's Fig. 7 results hold.

The paper (Sec. 6.1, Fig. 7) reports two greedy runs on its sine course: (a) without the
acceleration limiter the carried block slips at about 7.74 s, just before the stop command
at 8.0 s; (b) with the limiter the robot drives on to a stop command at 15.5 s and the
block never slips. The paper prints neither the course's numbers, nor the block's place,
nor its friction, so they are ours to choose. This script searches all five of them.

Method
------
For a geometry (amplitude, wavenumber, x_end, block position) the unrestricted run's motion
does not depend on the block's friction until the block slips (the limiter is off and the
greedy ramp does not look at the load). One run with a block that cannot slip therefore
gives the block's demand ``d(t) = |a(t)| / g`` (its friction utilisation at mu = 1), and
the unrestricted run first slips at the first instant at which ``d(t) > mu``. So run (a)
slips inside the paper's window ``[T_LO, T_HI]`` exactly for mu in ``[M(T_LO), M(T_HI))``
with ``M`` the running maximum of ``d``; that interval is computed exactly, and run (b) is
simulated at friction values spread over it (the upper end is the most favourable to
(b)). A set-up counts as "paper-like" when (a) slips in the window and (b) neither slips
nor runs out of course before its stop command.

The geometries are drawn at random (seeded) over wide ranges; ``--samples`` sets how many.
The result is written as JSON (every sample, with its mu interval and (b)'s first slip)
and summarised on standard output; ``notebooks/01_paper_sec61`` reads the JSON for its
figure.

Run: ``python benchmarks/fig7b_search.py [--samples N] [--seed S] [--out FILE]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np

import slipplan
from slipplan.course import Sine

HERE = Path(__file__).resolve().parent
PROBLEM = HERE.parent / "problems" / "paper_sine.toml"
DEFAULT_OUT = HERE / "fig7b_search.json"

#: The paper's window for run (a)'s first slip (it reports 7.74 s), s.
T_LO, T_HI = 7.4, 8.0
#: Stop commands of runs (a) and (b), s (Sec. 6.1).
STOP_A, STOP_B = 8.0, 15.5
#: Sampling ranges: amplitude (m), wavenumber (rad/m), x_end (m), block x and y (m).
RANGES = {
    "amplitude": (0.03, 0.6),
    "wavenumber": (1.0, 9.0),
    "x_end": (3.0, 10.0),
    "px": (-0.15, 0.15),
    "py": (-0.2, 0.2),
}
#: Friction values tried for run (b), as fractions of the way up run (a)'s mu interval.
B_FRACTIONS = (0.999, 0.5)
#: mu_kinetic / mu_static of the block.
KINETIC_RATIO = 0.8


def variant(base, amplitude, wavenumber, x_end, px, py, mu):
    """The paper's problem with the course, the block's place and its friction changed."""
    course = Sine(float(amplitude), float(wavenumber), float(x_end))
    return base.replace(course=course).with_object(
        "block",
        position=(float(px), float(py)),
        mu_static=float(mu),
        mu_kinetic=float(KINETIC_RATIO * mu),
    )


def demand_window(problem) -> tuple[float, float] | None:
    """Run (a)'s friction interval ``[M(T_LO), M(T_HI))`` for a block that cannot slip."""
    run = slipplan.simulate(problem, "greedy", limiter=False, stop_time=STOP_A)
    t = np.asarray(run.t)
    d = np.asarray(run.objects[0].utilisation) * problem.objects[0].mu_static
    peak = np.maximum.accumulate(d)
    lo = float(peak[t <= T_LO][-1]) if np.any(t <= T_LO) else 0.0
    hi = float(peak[t <= T_HI][-1])
    return (lo, hi) if hi > lo else None


def progress_at(run, t_query: float) -> float:
    """The true progress at the last control instant not after ``t_query``, m."""
    t = np.asarray(run.t)
    s = np.asarray(run.s)
    return float(s[t <= t_query][-1])


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=150)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    base = slipplan.load_problem(PROBLEM)
    rng = np.random.default_rng(args.seed)
    records = []
    t0 = time.perf_counter()
    for k in range(args.samples):
        geo = {key: float(rng.uniform(*span)) for key, span in RANGES.items()}
        rec = dict(geo)
        try:
            window = demand_window(variant(base, **geo, mu=1.0))
        except slipplan.ProblemError as err:  # pragma: no cover - a bad draw
            rec["error"] = str(err)
            records.append(rec)
            continue
        rec["mu_window"] = window
        rec["b"] = []
        if window is not None:
            # The limiter's clamp [min + eps, max - eps] (Eq. 27) leaves no room for the
            # ramp below mu g = epsilon + ramp: such a robot cannot start with it on.
            floor = (base.tracking.epsilon + base.tracking.greedy_accel) / base.g
            for frac in B_FRACTIONS:
                mu = window[0] + frac * (window[1] - window[0])
                if mu <= floor:
                    continue
                prob = variant(base, **geo, mu=mu)
                run_a = slipplan.simulate(prob, "greedy", limiter=False, stop_time=STOP_A)
                run_b = slipplan.simulate(prob, "greedy", limiter=True, stop_time=STOP_B)
                left = prob.course.length - progress_at(run_b, STOP_B)
                slip_a = run_a.first_slip_time
                rec["b"].append(
                    {
                        "a_slip_progress_m": None if slip_a is None else progress_at(run_a, slip_a),
                        "b_progress_at_stop_m": progress_at(run_b, STOP_B),
                        "mu_static": mu,
                        "a_first_slip_s": run_a.first_slip_time,
                        "b_first_slip_s": run_b.first_slip_time,
                        "b_course_left_at_stop_m": left,
                        "b_peak_utilisation": run_b.metrics()["max_friction_utilisation"],
                    }
                )
        records.append(rec)
        n_ok = sum(_paper_like(r) for r in records)
        print(
            f"[{k + 1}/{args.samples}] {time.perf_counter() - t0:.0f} s, "
            f"window {window}, paper-like so far: {n_ok}",
            flush=True,
        )
    out = {
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}",
        "seed": args.seed,
        "ranges": RANGES,
        "window_s": [T_LO, T_HI],
        "stops_s": [STOP_A, STOP_B],
        "samples": records,
        "wall_s": time.perf_counter() - t0,
    }
    args.out.write_text(json.dumps(out, indent=1))
    summarise(records)


def _paper_like(rec) -> bool:
    for b in rec.get("b", []):
        a_ok = b["a_first_slip_s"] is not None and T_LO <= b["a_first_slip_s"] <= T_HI
        # (b) must drive on past the place where (a) slipped, and not run out of course.
        drove_on = b["b_progress_at_stop_m"] > b["a_slip_progress_m"] if a_ok else False
        if (
            a_ok
            and drove_on
            and b["b_first_slip_s"] is None
            and (b["b_course_left_at_stop_m"] > 0.0)
        ):
            return True
    return False


def summarise(records) -> None:
    with_window = [r for r in records if r.get("mu_window")]
    like = [r for r in records if _paper_like(r)]
    print(
        f"{len(records)} geometries; run (a) can slip in [{T_LO}, {T_HI}] s for "
        f"{len(with_window)}; both results hold for {len(like)}"
    )
    for r in like:
        print(
            {k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items() if k != "b"},
            r["b"],
        )
    # The nearest misses: (b) slips latest among the geometries where (a) holds.
    misses = []
    for r in with_window:
        for b in r["b"]:
            if b["a_first_slip_s"] is not None and T_LO <= b["a_first_slip_s"] <= T_HI:
                misses.append((b["b_first_slip_s"] or math.inf, r, b))
    misses.sort(key=lambda m: -m[0])
    for t_b, r, b in misses[:5]:
        print(
            f"(b) first slip {t_b:.2f} s, left {b['b_course_left_at_stop_m']:.2f} m: "
            f"A {r['amplitude']:.3f}, k {r['wavenumber']:.3f}, x_end {r['x_end']:.2f}, "
            f"p ({r['px']:.3f}, {r['py']:.3f}), mu {b['mu_static']:.4f}"
        )


if __name__ == "__main__":
    main()
