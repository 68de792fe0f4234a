"""The headline comparison of notebook 04, written into README.md.

Run from anywhere:  ``python benchmarks/headline.py``  (``--print`` only prints the
section, the README is left alone).

For every bundled problem it simulates the time-optimal plan tracked online (the default backend
and CasADi) and the paper's greedy method over a range of ramps dV_0d/dt, finds the fastest
greedy setting that never slips, and writes a small markdown table -- the plan's
completion time against that greedy setting's, and the time planning saves -- between
the markers ``<!-- headline:start -->`` and ``<!-- headline:end -->`` of README.md,
with the machine and the time the study took. The runs are exactly those of notebook
04 (``notebooks/slipstudy.py`` holds the shared code), with its full grid.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "notebooks"))
sys.path.insert(0, str(ROOT / "benchmarks"))

import slipstudy as ss  # noqa: E402
from bench_plan import machine  # noqa: E402

README = ROOT / "README.md"
START = "<!-- headline:start -->"
END = "<!-- headline:end -->"


def study() -> tuple[dict, float]:
    """Notebook 04's runs on every bundled problem, full grid; and the wall time, s."""
    wall = time.perf_counter()
    problems = ss.bundled()
    casadi = dict(zip(problems, ss.casadi_tracked_plans(problems.values()), strict=True))
    studies = ss.compare_courses(problems, ss.GREEDY_FRACTIONS_FULL, ss.REFINE_STEPS_FULL, casadi)
    return studies, time.perf_counter() - wall


def section(studies: dict, wall: float) -> str:
    """The README text between the markers."""
    rows, savings, shares = [], {}, {}
    backend = next(iter(studies.values()))["plans"].first.backend  # the default backend
    for stem, st in studies.items():
        best = st["fastest_greedy"]
        saved = ss.time_saved(st)
        if saved:
            savings[stem] = saved[1]
        laps = st["plan_default"].get("laps")
        name = f"`{stem}`" + (f" ({laps} laps)" if laps else "")
        shares[stem] = st["plans"].first.load_limited_share
        rows.append([
            name,
            f"{st['plan_default']['completion_time_s']:.2f} / "
            f"{st['plan_casadi']['completion_time_s']:.2f}",
            (f"{best['greedy_accel_mps2']:.3g} "
             f"({best['greedy_accel_mps2'] / st['problem'].friction_budget:.2g} mu g)"
             if best else "none in the range"),
            f"{best['completion_time_s']:.2f}" if best else "-",
            f"{saved[0]:.2f} s ({saved[1]:.0f} %)" if saved else "-",
            f"{100 * shares[stem]:.0f} %",
        ])
    table = ss.markdown_table(
        ["problem", f"tracked plan [s] {backend} / CasADi", "fastest slip-free greedy dV_0d/dt "
         "[m/s^2]", "its time [s]", "saved by planning", "plan time limited by the load"],
        rows, "lrrrrr")
    fractions = ss.GREEDY_FRACTIONS_FULL
    if savings:
        most, least = max(savings, key=savings.get), min(savings, key=savings.get)
        summary = (
            f"At zero slip, tracking the time-optimal plan saves {savings[least]:.0f} to "
            f"{savings[most]:.0f} % of the completion time of the fastest greedy ramp that "
            f"never slips ({len(savings)} of {len(studies)} bundled problems compared; most "
            f"on `{most}`, least on `{least}`). "
        )
        monotone = all(savings[a] <= savings[b] for a in savings for b in savings
                       if shares[a] < shares[b])
        summary += (
            "The saving grows with the share of the plan in which the load (friction, "
            "tipping), not the robot's speed and wheel limits, sets the speed (last column)."
            if monotone else
            "Compare the last column: the share of the plan in which the load (friction, "
            "tipping), not the robot's speed and wheel limits, sets the speed."
        )
    else:
        summary = "No greedy setting in the range completed any problem without slip."
    return "\n".join([
        summary,
        "",
        table,
        "",
        f"Completion times in slipplan's closed-loop simulator (guidance, wheel servos, "
        f"stick-slip load; the file's guidance settings). Greedy: the paper's ramp with its "
        f"limiter, dV_0d/dt = mu_min g x {fractions[0]:g} ... {fractions[-1]:g} "
        f"({len(fractions)} geometric steps, the fastest slip-free one refined by "
        f"{ss.REFINE_STEPS_FULL} bisection steps), braking at the same rate from where the "
        f"rest of the course needs it; \"slip-free\": completed with no slip event and the "
        f"load intact (nothing tipped or fell off). "
        f"Produced by `python benchmarks/headline.py` in {wall:.0f} s on {machine()}; "
        f"rerun it after changing a problem file or the tracking code. The study behind it, "
        f"with plots, is [`notebooks/04_planned_vs_greedy.ipynb`]"
        f"(notebooks/04_planned_vs_greedy.ipynb).",
    ])


def rewrite(text: str, body: str) -> str:
    """``text`` with the part between the markers replaced by ``body``."""
    i, j = text.find(START), text.find(END)
    if i < 0 or j < i:
        raise SystemExit(f"README.md has no '{START}' ... '{END}' section to rewrite")
    return text[: i + len(START)] + "\n" + body + "\n" + text[j:]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--print", action="store_true", help="print only, do not write")
    args = parser.parse_args(argv)
    if os.environ.get(ss.QUICK_ENV):
        print(f"note: {ss.QUICK_ENV} is ignored here; the headline always uses the full grid")
    studies, wall = study()
    body = section(studies, wall)
    print(body)
    if not args.print:
        new = rewrite(README.read_text(), body)
        tmp = README.with_name(README.name + ".tmp")
        tmp.write_text(new)
        tmp.replace(README)
        print(f"\nwrote the headline section of {README.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
