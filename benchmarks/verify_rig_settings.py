"""Why the MuJoCo rig uses the settings it does (docs/verify.md, benchmarks/README.md).

Run from the repository root:  python benchmarks/verify_rig_settings.py

A bottle (disc R = 0.037 m, centre of mass h = 0.12 m, mu 1.5 so that only tipping
matters) on the rig, loaded at a fraction of its tipping limit g R / h: held in one
direction, reversed after 0.5 s (-> -0.93: a plan braking into a stop and starting
off), and turning at 10 rad/s; then the bundled problems planned with a margin of 1.02
on friction and tipping. For three settings: the issue's (1 ms, solref 0.004,
condim 3), the same with torsional friction (condim 4), and the rig's (0.5 ms, solref
0.001, condim 4). Prints the largest tilt (deg); > 45 means it fell over.
"""

from __future__ import annotations

import math

import numpy as np

import slipplan
import slipplan.physics.rig as rig
from slipplan.physics import verify

SETTINGS = {
    "1 ms, solref 0.004, condim 3": (1e-3, (0.004, 1.0), 3),
    "1 ms, solref 0.004, condim 4": (1e-3, (0.004, 1.0), 4),
    "0.5 ms, solref 0.001, condim 4 (the rig)": (5e-4, (0.001, 1.0), 4),
}
R, H, G = 0.037, 0.12, 9.81


def max_tilt(load) -> float:
    """Largest tilt (deg) of the bottle at the origin under ``load(t)`` (fractions of the
    tipping limit, x and y), 1.2 s."""
    dt = rig.TIMESTEP
    n = int(1.2 / dt)
    t = (np.arange(n) + 0.5) * dt
    ax, ay = load(t)
    body = rig.Body("bottle", (0.0, 0.0), "cylinder", (R, H), 1.2, 1.5, 2 * R / 3)
    r = rig.Rig([body], G)
    r.settle()
    w = 1e-7  # a lateral load as v omega at the origin, omega negligible
    limit = G * R / H
    r.drive(ax * limit, ay * limit / w, np.full(n, w), np.zeros(n))
    worst = 0.0
    for i in range(n):
        r.step(i)
        if i % 10 == 0:
            worst = max(worst, float(r.measure()[2][0]))
    return math.degrees(worst)


def with_tipping_margin(problem, margin):
    for o in problem.objects:
        if o.height is not None:
            problem = problem.with_object(o.name, height=o.height * margin)
    return problem


def main() -> int:
    loads = {
        "held 0.98": lambda t: (0.98 + 0 * t, 0 * t),
        "held 0.99": lambda t: (0.99 + 0 * t, 0 * t),
        "0.98 reversed": lambda t: (np.where(t < 0.5, 0.98, -0.93), 0 * t),
        "0.98 turning": lambda t: (0.98 * np.cos(10 * t), 0.98 * np.sin(10 * t)),
        "held 1.01": lambda t: (1.01 + 0 * t, 0 * t),
    }
    problems = [slipplan.load_problem(f"problems/{s}.toml")
                for s in ("delivery_box_bottle", "waiter_tray")]
    plans = [slipplan.plan(with_tipping_margin(p, 1.02), friction_margin=1.02)
             for p in problems]
    print("| settings | " + " | ".join(loads) + " | delivery plan, margin 1.02 | "
          "waiter plan, margin 1.02 |")
    print("| --- |" + " ---: |" * (len(loads) + 2))
    for label, (step, solref, condim) in SETTINGS.items():
        rig.TIMESTEP, rig.CONTACT_SOLREF, rig.CONDIM = step, solref, condim
        cells = [f"{max_tilt(load):.2f}" for load in loads.values()]
        for problem, plan in zip(problems, plans, strict=True):
            result = verify(plan, problem)
            cells.append(f"{max(o.max_tilt_deg for o in result.objects):.2f}")
        print(f"| {label} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
