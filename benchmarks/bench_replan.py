"""One replanning call of the ``replan`` controller: a 20 m window at 5 mm (4000 stages).

The benchmark problem of ``bench_plan.py`` (the paper's sine course with its block and a
cup: two objects), the sine continued to 30 m, on a uniform 5 mm grid, with the servo
ripple the tracked plans budget (two ripple factors: every friction cone twice, as in a
``replan`` run). One call of :class:`slipplan.tracking.replan.Replanner` plans a
window of 20 m (4000 stages) from a measured place and speed, to rest at the window's
end, as the controller does every ``replan_period``; the places are spread over the
first 10 m and the speeds are those of the full plan there, less 10 % (a robot that
fell behind). The target of issue 12 is one call within the 10 ms control period.

The breakdown times the pieces of a call on their own: the backward pass (controllable
sets over the window), the first, partial stage (its bands and its two passes), the
forward pass, and the rest (slicing, the profile's times in numpy, Python).

    python benchmarks/bench_replan.py [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_plan import load, machine, two_object_sine  # noqa: E402

from slipplan import slipmodel as sm  # noqa: E402
from slipplan.course import Sine  # noqa: E402
from slipplan.planning import ServoBudget  # noqa: E402
from slipplan.planning.discretisation import discretise  # noqa: E402
from slipplan.tracking.replan import Replanner  # noqa: E402

#: Course length, window and grid step, m.
LENGTH_X = 30.0
WINDOW = 20.0
STEP = 0.005
#: The 10 ms control period, s: the target of one call.
TARGET = 0.010


def problem():
    """The benchmark problem with its sine continued to ``LENGTH_X`` m."""
    p = two_object_sine()
    c = p.course
    return p.replace(course=Sine(amplitude=c.amplitude, wavenumber=c.wavenumber,
                                 x_end=LENGTH_X))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer calls")
    args = parser.parse_args(argv)
    calls = 50 if args.quick else 400
    p = problem()
    L = p.course.length
    grid = np.linspace(0.0, L, round(L / STEP) + 1)
    ripple = sm.servo_ripple(p.tracking.control_period, p.tracking.servo_time_constant)
    t0 = time.perf_counter()
    disc = discretise(p, p.plan, servo=ServoBudget(ripple), grid=grid)
    t_disc = time.perf_counter() - t0
    t0 = time.perf_counter()
    rp = Replanner(disc, kernel="compiled")
    t_init = time.perf_counter() - t0
    full = rp(0.0, 0.0)
    rng = np.random.default_rng(0)
    sigmas = rng.uniform(0.0, L - WINDOW - 1.0, calls)
    speeds = 0.9 * full.speed_at(sigmas)
    times, stages = [], []
    for sg, v in zip(sigmas, speeds, strict=True):
        t0 = time.perf_counter()
        prof = rp(float(sg), float(v), WINDOW)
        times.append(time.perf_counter() - t0)
        stages.append(len(prof.s) - 1)
    # The pieces of one call, timed alone on the same windows.
    nk = rp.nk
    _, bands, x_cap, deltas = rp.arrays(1.0)
    s = disc.s
    piece = {"backward pass": [], "first stage": [], "forward pass": []}
    for sg, v in zip(sigmas, speeds, strict=True):
        i0 = int(np.searchsorted(s, sg, side="right")) - 1
        i1 = int(np.searchsorted(s, sg + WINDOW, side="left"))
        b, xc, d = bands[i0 + 1:i1], x_cap[i0 + 1:i1], deltas[i0 + 1:i1]
        K = np.empty((i1 - i0, 2))
        count = np.zeros(3, dtype=np.int64)
        t0 = time.perf_counter()
        nk.backward_pass(b, xc, d, 0.0, 0.0, K, count)
        t1 = time.perf_counter()
        head = float(s[i0 + 1] - sg)
        b0, c0 = rp._first_stage(disc, i0, head)
        K0 = np.empty((2, 2))
        nk.backward_pass(b0, c0, np.array([head]), K[0, 0], K[0, 1], K0, count)
        x0 = min(float(v) ** 2, float(K0[0, 1]))
        xh, uh = np.empty(2), np.empty(1)
        nk.forward_pass(b0, np.array([head]), K0, x0, xh, uh, np.empty(1, dtype=np.bool_))
        t2 = time.perf_counter()
        n = i1 - i0 - 1
        x, u = np.empty(n + 1), np.empty(n)
        nk.forward_pass(b, d, K, float(xh[1]), x, u, np.empty(n, dtype=np.bool_))
        t3 = time.perf_counter()
        piece["backward pass"].append(t1 - t0)
        piece["first stage"].append(t2 - t1)
        piece["forward pass"].append(t3 - t2)
    med = statistics.median(times)
    print(f"machine: {machine()}")
    print(f"load (1, 5, 15 min): {load()}")
    print(f"course {L:.2f} m, {disc.n_stages} stages of {STEP * 1000:.0f} mm, "
          f"{len(p.objects)} objects, {disc.start.cone_radius.size} cones and "
          f"{disc.start.row_bound.size} rows per point; once per run: the discretisation "
          f"{t_disc:.2f} s, the replanner {t_init * 1000:.0f} ms (the kernel's bands, "
          f"loading its compiled code, two warm-up calls)")
    print()
    print("| replanning call (20 m window) | stages | median [ms] | max [ms] | target [ms] "
          "| met |")
    print("| --- | ---: | ---: | ---: | ---: | --- |")
    print(f"| Replanner, {calls} calls | {statistics.median(stages):.0f} | {med * 1e3:.3f} | "
          f"{max(times) * 1e3:.3f} | {TARGET * 1e3:.0f} | {'yes' if med <= TARGET else 'NO'} |")
    print()
    print("| piece of a call | median [ms] | share of the median call |")
    print("| --- | ---: | ---: |")
    total = 0.0
    for name, vals in piece.items():
        m = statistics.median(vals)
        total += m
        print(f"| {name} | {m * 1e3:.3f} | {100 * m / med:.0f} % |")
    print(f"| the rest (slicing, the profile's times, Python) | {(med - total) * 1e3:.3f} | "
          f"{100 * (med - total) / med:.0f} % |")


if __name__ == "__main__":
    main()
