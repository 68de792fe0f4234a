"""The plan controller away from its defaults: look-ahead, uncertain friction, other courses.

Run from the repository root:  ``python benchmarks/robustness.py``  (``--part lookahead``,
``friction`` or ``courses`` for one part).

1. **Look-ahead sweep.** Every bundled problem with the guidance look-ahead L0 = 0.05,
   0.1, 0.15, 0.2, 0.3 and 0.4 m (a speed-scheduled look-ahead keeps its gain).
2. **Uncertain friction.** Every bundled problem planned with ``[plan] friction_margin =
   1.25`` and simulated with ``[tracking] friction_scale = 0.8``: the true friction is
   exactly what the plan assumes, so the plan's own budget is all there is.
3. **Made-up courses** beyond the test suite's: seeded random waypoint routes, a bend
   entered straight from a line (a curvature jump), a hairpin, objects with footprints
   (rotational slip), a pure friction-limited straight (bang-bang: the servo's ripple
   costs it sqrt(r) in time, the floor of any controller with this servo), a servo that
   saturates below the wheel limit.

Each row: completed, slip events, peak friction utilisation, completion over the
nominal plan (closed course: the worst lap after the first over the nominal periodic
lap), completion over the tracked plan, and the largest cross-track error.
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
from slipplan.course import ArcSegment, ClothoidSegment, LineSegment, make_course  # noqa: E402
from slipplan.robot import CarriedObject, Robot  # noqa: E402
from slipplan.tracking import simulate  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
LOOKAHEADS = (0.05, 0.1, 0.15, 0.2, 0.3, 0.4)


def run_case(problem, **overrides) -> dict:
    """Simulate the plan controller; the figures of one row."""
    try:
        run = simulate(problem, "plan", **overrides)
    except slipplan.SlipplanError as err:
        return {"error": f"{type(err).__name__}: {err}"}
    m = run.metrics()
    if problem.course.closed:
        ratios = m.get("lap_time_ratios") or [math.nan]
        ratio = max(ratios) if m["completed"] else math.nan
    else:
        ratio = m["time_ratio"] if m["completed"] else math.nan
    tracked = (
        m["completion_time_s"] / m["tracked_time_s"] if m["completed"] else math.nan
    )
    return {
        "completed": m["completed"],
        "slips": m["slip_events"],
        "util": m["max_friction_utilisation"],
        "ratio": ratio,
        "tracked": tracked,
        "xt": m["max_cross_track_m"],
    }


def _row(label: str, r: dict) -> str:
    if "error" in r:
        return f"| {label} | error: {r['error']} | | | | | |"
    def f(x):
        return "-" if x is None or not math.isfinite(x) else f"{x:.3f}"

    return (
        f"| {label} | {'yes' if r['completed'] else 'no'} | {r['slips']} | {r['util']:.3f} | "
        f"{f(r['ratio'])} | {f(r['tracked'])} | {1e3 * r['xt']:.1f} |"
    )


HEAD = (
    "| case | completed | slip events | peak util | time / nominal | time / tracked | "
    "max cross-track [mm] |\n| --- | --- | ---: | ---: | ---: | ---: | ---: |"
)


def lookahead_sweep(paths) -> str:
    """Part 1."""
    rows = [HEAD]
    for path in paths:
        problem = slipplan.load_problem(path)
        for L0 in LOOKAHEADS:
            rows.append(_row(f"{path.stem}, L0 = {L0:g} m", run_case(problem, lookahead=L0)))
            print(rows[-1], file=sys.stderr, flush=True)
    return "\n".join(rows)


def uncertain_friction(paths) -> str:
    """Part 2."""
    rows = [HEAD]
    for path in paths:
        problem = slipplan.load_problem(path)
        problem = problem.replace(plan=dataclasses.replace(problem.plan, friction_margin=1.25))
        rows.append(_row(path.stem, run_case(problem, friction_scale=0.8)))
        print(rows[-1], file=sys.stderr, flush=True)
    return "\n".join(rows)


def _problem(course, objects, robot=None, **tracking) -> slipplan.Problem:
    p = slipplan.Problem(
        course=course, robot=robot or Robot(0.35, 1.0, max_speed=0.8), objects=tuple(objects)
    )
    if tracking:
        p = p.replace(tracking=dataclasses.replace(p.tracking, **tracking))
    return p


def _obj(name, x, y, mu, **kw) -> CarriedObject:
    return CarriedObject(name=name, position=(x, y), mu_static=mu, mu_kinetic=0.8 * mu, **kw)


def made_up() -> dict[str, slipplan.Problem]:
    """The extra courses of part 3."""
    rng = np.random.default_rng(7)
    cases: dict[str, slipplan.Problem] = {}
    for i in range(3):
        pts = np.cumsum(rng.uniform([0.6, -0.8], [1.4, 0.8], size=(6, 2)), axis=0)
        pts = np.vstack([[0.0, 0.0], pts])
        objs = [
            _obj(f"o{j}", *rng.uniform(-0.12, 0.12, 2), float(rng.uniform(0.05, 0.3)))
            for j in range(int(rng.integers(1, 4)))
        ]
        accel = float(rng.uniform(0.5, 2.0)) if i % 2 else math.inf
        robot = Robot(0.4, 1.2, max_wheel_accel=accel, max_speed=1.0)
        cases[f"random waypoints {i}"] = _problem(make_course("waypoints", points=pts), objs, robot)
    cases["line into an arc (curvature jump)"] = _problem(
        make_course("segments", segments=[LineSegment(1.5), ArcSegment(0.6, 1.5),
                                          LineSegment(1.0)]),
        [_obj("cup", 0.1, 0.05, 0.15), _obj("box", -0.05, -0.1, 0.2)],
    )
    cases["hairpin"] = _problem(
        make_course("segments", segments=[
            LineSegment(1.0), ClothoidSegment(0.3, 3.0), ArcSegment(1 / 3.0, math.pi - 0.9),
            ClothoidSegment(0.3, 0.0), LineSegment(1.0)]),
        [_obj("cup", 0.1, 0.08, 0.12), _obj("glass", -0.06, -0.08, 0.15)],
        Robot(0.35, 1.0, max_wheel_accel=1.0, max_speed=0.8),
    )
    cases["footprints (rotational slip)"] = _problem(
        make_course("sine", amplitude=0.15, wavenumber=5.0, x_end=2.5),
        [_obj("mug", 0.1, 0.0, 0.2, footprint_radius=0.03),
         _obj("plate", -0.05, 0.1, 0.15, footprint_radius=0.1)],
    )
    cases["friction-limited straight (bang-bang)"] = _problem(
        make_course("line", length=3.0), [_obj("block", 0.1, 0.05, 0.05)], Robot(0.3, 2.0)
    )
    cases["servo saturating below the wheel limit"] = _problem(
        make_course("sine", amplitude=0.2, wavenumber=3.0, x_end=3.0),
        [_obj("cup", 0.1, 0.1, 0.2)],
        Robot(0.35, 1.0, max_wheel_accel=2.0, max_speed=0.8),
        servo_max_accel=0.6,
    )
    cases["closed stadium, look-ahead 0.2 m"] = _problem(
        make_course("segments", closed=True, segments=[
            LineSegment(2.0), ClothoidSegment(0.3, 2.5), ArcSegment(0.4, math.pi - 0.75),
            ClothoidSegment(0.3, 0.0), LineSegment(2.0), ClothoidSegment(0.3, 2.5),
            ArcSegment(0.4, math.pi - 0.75), ClothoidSegment(0.3, 0.0)]),
        [_obj("cup", 0.12, 0.05, 0.1)],
        lookahead=0.2,
    )
    return cases


def made_up_courses() -> str:
    """Part 3."""
    rows = [HEAD]
    for name, problem in made_up().items():
        rows.append(_row(name, run_case(problem)))
        print(rows[-1], file=sys.stderr, flush=True)
    return "\n".join(rows)


def main(argv=None) -> int:
    """Print the three tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=("lookahead", "friction", "courses"))
    args = parser.parse_args(argv)
    paths = sorted((ROOT / "problems").glob("*.toml"))
    wall = time.perf_counter()
    parts = {
        "lookahead": ("Look-ahead sweep", lambda: lookahead_sweep(paths)),
        "friction": (
            "friction_margin = 1.25, friction_scale = 0.8", lambda: uncertain_friction(paths)
        ),
        "courses": ("Made-up courses", made_up_courses),
    }
    for key, (title, fn) in parts.items():
        if args.part and key != args.part:
            continue
        print(f"### {title}\n\n{fn()}\n")
    print(
        f"Produced by `python benchmarks/robustness.py` in {time.perf_counter() - wall:.0f} s "
        f"on {machine()}."
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
