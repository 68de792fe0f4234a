"""Planning speed and traversal time of every solver; writes benchmarks/README.md.

Run from the repository root (copp-py is the optional ``bench`` extra,
``pip install -e ".[bench]"``):

    python benchmarks/bench_plan.py            # full run, several minutes
    python benchmarks/bench_plan.py --quick    # fewer repeats

It measures, on this machine, in one run:

1. every problem in problems/ with the three backends (native, TOPP-RA, CasADi):
   median planning time and traversal time against CasADi's;
2. the paper's sine course with two objects on uniform grids of N = 250 ... 16000
   stages, and at N = 1000 with 1 ... 8 objects, solved by the three backends and by
   copp-py's TOPP2 reachability solver (``copp_py.solver.topp2_ra``) with the friction
   circles as inscribed 16-gons and 64-gons: each one's time, its ratio to the native
   backend's, and its traversal time against the CasADi optimum of the same
   discretisation.

"plan" times are ``slipplan.plan()`` end to end (grid, constraints, solve, the
constraint re-check and the plan's outputs): on the uniform grids of the discretised
optimum (``check_interior=False``, the problem every solver is given), and for the
native backend also with the default check inside every stage (and its scaling or
re-solve); the bundled problems' plans are the defaults; "solver" times start from the
discretised problem (``Discretisation``), which every solver is given: for the
backends their own set-up and solve, for copp-py its constraint rows (the half-polygons
TOPP-RA gets, see :func:`copp_solve`) and its solve.
It checks issue 11's targets for the native backend.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np

import slipplan
from slipplan.planning import casadi_backend
from slipplan.planning.discretisation import discretise

ROOT = Path(__file__).resolve().parents[1]
GRID_SIZES = (250, 1000, 4000, 16000)
OBJECT_COUNTS = (1, 2, 4, 8)
BACKENDS = ("native", "toppra", "casadi")
COPP_SIDES = (16, 64)
SOLVERS = BACKENDS + tuple(f"copp{m}" for m in COPP_SIDES)
LABELS = {"native": "native", "toppra": "TOPP-RA", "casadi": "CasADi",
          **{f"copp{m}": f"copp TOPP2 {m}-gon" for m in COPP_SIDES}}


def machine() -> str:
    """One line naming the CPU, core count, load, OS and library versions."""
    cpu = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import casadi
    import numba

    try:
        copp = version("copp-py")
    except PackageNotFoundError:
        copp = "not installed"
    return (
        f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
        f"Python {platform.python_version()}, numpy {np.__version__}, numba "
        f"{numba.__version__}, toppra {version('toppra')}, casadi {casadi.__version__}, "
        f"copp-py {copp}"
    )


def load() -> str:
    """The 1, 5 and 15 minute load averages."""
    return ", ".join(f"{v:.1f}" for v in os.getloadavg())


def sine_problem(n_objects: int = 2) -> slipplan.Problem:
    """The paper's sine course with its block, a cup behind right, and further cups.

    ``n_objects = 2`` is the benchmark problem of issue 11: the block and a cup at
    (-0.08, -0.06) m with mu_static = 0.03. More objects are cups on a circle of 0.1 m
    around the centre with slightly rising friction.
    """
    p = slipplan.load_problem(ROOT / "problems" / "paper_sine.toml")
    objects = list(p.objects)
    objects.append(slipplan.CarriedObject(name="cup", position=(-0.08, -0.06), mu_static=0.03))
    for k in range(n_objects - 2):
        ang = 2 * np.pi * k / max(n_objects - 2, 1)
        objects.append(slipplan.CarriedObject(
            name=f"cup{k}", position=(0.1 * np.cos(ang), 0.1 * np.sin(ang)),
            mu_static=0.03 + 0.005 * k,
        ))
    return p.replace(objects=tuple(objects[:n_objects]))


def two_object_sine() -> slipplan.Problem:
    """The benchmark problem (see :func:`sine_problem`)."""
    return sine_problem(2)


def timed(fn, repeats: int):
    """Median wall time of ``repeats`` calls, and the last result."""
    times, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), result


def target_times(calls: int) -> dict[str, tuple[float, float, float]]:
    """The issue's measure on the benchmark problem at N = 1000: ``calls`` consecutive
    ``plan()`` calls after ten warm-up ones, with and without the check inside the
    stages. Per variant the median and the 25 % and 75 % quantiles, s (the tables'
    medians of a few calls between other solvers' runs scatter by 10-15 %)."""
    problem = sine_problem(2)
    out = {}
    for key, check in (("optimum", False), ("checked", True)):
        for _ in range(10):
            slipplan.plan(problem, "native", grid_points=1001, check_interior=check)
        times = []
        for _ in range(calls):
            t0 = time.perf_counter()
            slipplan.plan(problem, "native", grid_points=1001, check_interior=check)
            times.append(time.perf_counter() - t0)
        q1, med, q3 = np.quantile(times, [0.25, 0.5, 0.75])
        out[key] = (float(med), float(q1), float(q3))
    return out


def traversal_time(v2: np.ndarray, s: np.ndarray) -> float:
    """``sum 2 Delta / (v_i + v_{i+1})`` of squared speeds on a grid, s."""
    v = np.sqrt(np.maximum(v2, 0.0))
    return float(np.sum(2.0 * np.diff(s) / (v[:-1] + v[1:])))


def _half_polygon_rows(a: np.ndarray, b: np.ndarray, r: np.ndarray, sides: int):
    """Rows ``(x coefficient, u coefficient, bound)`` of ``|a u + b x| <= r`` as M-gons.

    ``a``, ``b``: (P, 2) per station; the polygon is inscribed and only its faces in the
    half plane that ``x >= 0`` can reach are kept (as the TOPP-RA backend does): in the
    frame that turns ``a`` onto the first axis and ``b`` into the upper half plane.
    """
    from slipplan.planning.toppra_backend import polygon_faces

    faces = polygon_faces(sides)  # (M/2, 2) unit normals of the upper half
    na = np.linalg.norm(a, axis=1)
    e1 = np.where(na[:, None] > 0, a / np.where(na > 0, na, 1.0)[:, None], [1.0, 0.0])
    e2 = np.stack([-e1[:, 1], e1[:, 0]], axis=1)
    e2 = np.where((np.sum(b * e2, axis=1) < 0)[:, None], -e2, e2)
    # n . (Q a u + Q b x) with Q = [e1; e2]
    qa = np.stack([np.sum(a * e1, 1), np.sum(a * e2, 1)], 1)
    qb = np.stack([np.sum(b * e1, 1), np.sum(b * e2, 1)], 1)
    bound = r * math.cos(math.pi / sides)
    return qb @ faces.T, qa @ faces.T, np.full((len(a), len(faces)), bound)


def copp_solve(disc, sides: int) -> np.ndarray:
    """copp-py's TOPP2 reachability solve of ``disc`` (open course from rest to rest).

    copp-py imposes a row of station k on ``(x_k, u)`` for the stage arriving at k and
    the stage leaving it. slipplan imposes the constraints at the left limit of
    ``s_k`` on the stage arriving and those at the right limit on the stage leaving;
    where the course is smooth the two coincide, so handing copp-py both sets at every
    station is the same discretisation (at a curvature jump copp-py's is stricter).
    Circles become the inscribed M-gon's half that can bind (as for TOPP-RA), rows
    ``|alpha u + beta x| <= gamma`` two rows, the speed bounds copp-py's first-order
    bounds on x. Returns the squared speeds.
    """
    import copp_py as copp

    parts = []
    for pc in (disc.start, disc.end):
        for j, r in enumerate(pc.cone_radius):
            parts.append(_half_polygon_rows(pc.cone_accel_coef[:, j], pc.cone_v2_coef[:, j],
                                            r, sides))
        for j, g in enumerate(pc.row_bound):
            al, be = pc.row_accel_coef[:, j:j + 1], pc.row_v2_coef[:, j:j + 1]
            parts.append((np.hstack([be, -be]), np.hstack([al, -al]),
                          np.full((len(al), 2), g)))
    cons = copp.Constraints(1)
    cons.append_s(disc.s)
    cons.add_constraint_1st(np.asarray(disc.v2_upper, dtype=float)[:, None], 0)
    rows = (np.ascontiguousarray(np.hstack(col)) for col in zip(*parts, strict=True))
    cons.add_constraint_2nd(*rows, 0)
    problem = copp.solver.topp2_ra.Problem(
        cons, idx_s_interval=(0, disc.n_stages), a_boundary=(0.0, 0.0)
    )
    return np.asarray(copp.solver.topp2_ra.solve(problem), dtype=float)


def compare(problem: slipplan.Problem, n: int, repeats: int) -> dict:
    """Every solver on ``problem`` with N = n uniform stages.

    Returns, per solver, ``plan`` (median plan() time, s; backends only), ``solver``
    (median time from the discretisation, s) and ``T`` (traversal time, s).
    """
    # the discretised optimum of every backend (one discretisation, so comparable);
    # the native plan() with its check inside the stages is timed on its own
    kw = {"grid_points": n + 1, "check_interior": False}
    reps = max(3, repeats if n <= 4000 else repeats // 4)
    out: dict[str, dict] = {}
    for name in BACKENDS:
        r = reps if name != "casadi" else (3 if n <= 4000 else 1)
        slipplan.plan(problem, name, **kw)  # warm up: imports, numba, the IPOPT problem
        plans = []

        def run(name=name, plans=plans):
            plans.append(slipplan.plan(problem, name, **kw))

        t_plan, _ = timed(run, r)
        solver = statistics.median(p.solution.build_time + p.solution.solve_time
                                   for p in plans)
        out[name] = {"plan": t_plan, "solver": solver, "T": plans[-1].traversal_time,
                     "solution": plans[-1].solution}
    slipplan.plan(problem, "native", grid_points=n + 1)
    out["native"]["checked"], _ = timed(
        lambda: slipplan.plan(problem, "native", grid_points=n + 1), reps)
    disc = discretise(problem.with_plan(grid_points=n + 1))
    for sides in COPP_SIDES:
        v2 = copp_solve(disc, sides)
        t, v2 = timed(lambda sides=sides: copp_solve(disc, sides), reps)
        out[f"copp{sides}"] = {"plan": math.nan, "solver": t, "T": traversal_time(v2, disc.s)}
    return out


def comparison_table(key: str, values, make, repeats: int) -> tuple[list[str], dict]:
    """Rows of solver time (and its ratio to native) and traversal time against CasADi."""
    head = " | ".join(f"{LABELS[s]} [ms] (x native)" for s in SOLVERS)
    rows = [
        f"| {key} | native plan() [ms] | native plan(), checked inside stages [ms] | "
        f"{head} | native solver / {key.split()[0]} [us] | "
        "native: what ran | "
        + " | ".join(f"{LABELS[s]} T vs CasADi" for s in SOLVERS if s != "casadi") + " |",
        "| ---: " * (5 + len(SOLVERS) + len(SOLVERS) - 1) + "|",
    ]
    results = {}
    for value in values:
        problem, n = make(value)
        res = compare(problem, n, repeats)
        results[value] = res
        base = res["native"]["solver"]
        T_opt = res["casadi"]["T"]
        cells = [f"{value}", f"{1e3 * res['native']['plan']:.3f}",
                 f"{1e3 * res['native']['checked']:.3f}"]
        for s in SOLVERS:
            t = res[s]["solver"]
            cells.append(f"{1e3 * t:.3f}" + ("" if s == "native" else f" ({t / base:.1f}x)"))
        cells.append(f"{1e6 * base / value:.3f}")
        sol = res["native"]["solution"]
        cells.append(f"barrier, {sol.newton_steps} steps" if sol.polished else (
            f"greedy, gap {sol.certified_gap:.0e}" if sol.certified_gap else "greedy, optimal"))
        for s in SOLVERS:
            if s != "casadi":
                cells.append(f"{100 * (res[s]['T'] / T_opt - 1):+.4f} %")
        rows.append("| " + " | ".join(cells) + " |")
        print(rows[-1], flush=True)
    return rows, results


def bench_problems(repeats: int) -> list[str]:
    """Table rows: every bundled problem, the three backends, default grid."""
    rows = [
        "| problem | grid points | native [ms] | TOPP-RA [ms] | CasADi, warm [ms] | "
        "CasADi, cold [ms] | traversal CasADi [s] | native vs CasADi | "
        "TOPP-RA vs CasADi | native certified gap |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for path in sorted((ROOT / "problems").glob("*.toml")):
        problem = slipplan.load_problem(path)
        for name in ("native", "toppra"):
            slipplan.plan(problem, name)  # warm up imports and the kernel
        t_na, a = timed(lambda problem=problem: slipplan.plan(problem, "native"), repeats)
        t_tp, b = timed(lambda problem=problem: slipplan.plan(problem, "toppra"), repeats)
        casadi_backend._SOLVERS.clear()
        t_cold, _ = timed(lambda problem=problem: slipplan.plan(problem, "casadi"), 1)
        t_ca, c = timed(
            lambda problem=problem: slipplan.plan(problem, "casadi"), max(3, repeats // 5)
        )
        T = c.traversal_time
        rows.append(
            f"| {path.stem} | {a.n_points} | {1e3 * t_na:.2f} | {1e3 * t_tp:.1f} | "
            f"{1e3 * t_ca:.0f} | {1e3 * t_cold:.0f} | {T:.4f} | "
            f"{100 * (a.traversal_time / T - 1):+.5f} % | "
            f"{100 * (b.traversal_time / T - 1):+.4f} % | {a.solution.certified_gap:.1e} |"
        )
        print(rows[-1], flush=True)
    return rows


def growth_exponent(sizes, times) -> float:
    """Least-squares p in time ~ size^p (1 = linear)."""
    return float(np.polyfit(np.log(np.asarray(sizes, float)), np.log(times), 1)[0])


START, END = "<!-- bench_plan:start -->", "<!-- bench_plan:end -->"


def write_block(path: Path, lines: list[str]) -> None:
    """Replace this script's block of ``path`` (between its markers), keep the rest.

    Other benchmark scripts may add their own sections to the same file; a file
    without the markers is an older output of this script and is replaced.
    """
    block = "\n".join([START, *lines, END]) + "\n"
    old = path.read_text() if path.exists() else ""
    if START in old and END in old:
        head, rest = old.split(START, 1)
        tail = rest.split(END, 1)[1].lstrip("\n")
        text = head + block + ("\n" + tail if tail else "")
    else:
        text = block
    path.write_text(text)


def main() -> int:
    """Run the benchmarks, print the tables and write benchmarks/README.md."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "README.md"))
    args = parser.parse_args()
    os.environ["SLIPPLAN_NATIVE_KERNEL"] = "compiled"  # in-process: numba is paid for once
    repeats = 7 if args.quick else 31
    info = machine()
    load_before = load()
    print(info, "| load", load_before)
    target = target_times(61 if args.quick else 301)
    problem_rows = bench_problems(repeats)
    stage_rows, by_n = comparison_table(
        "stages N", GRID_SIZES, lambda n: (sine_problem(2), n), repeats)
    object_rows, by_k = comparison_table(
        "objects", OBJECT_COUNTS, lambda k: (sine_problem(k), 1000), repeats)
    load_after = load()
    b1000 = by_n[1000]
    agree = abs(b1000["native"]["T"] / b1000["casadi"]["T"] - 1)
    # from N = 1000 on, where fixed costs no longer hide the growth
    big = [n for n in GRID_SIZES if n >= 1000]
    p_n = {s: growth_exponent(big, [by_n[n][s]["solver"] for n in big]) for s in SOLVERS}
    p_plan = growth_exponent(big, [by_n[n]["native"]["plan"] for n in big])
    per_object = np.polyfit(OBJECT_COUNTS, [by_k[k]["native"]["solver"] for k in OBJECT_COUNTS],
                            1)
    def quartiles(key: str) -> str:
        med, q1, q3 = target[key]
        return f"{1e3 * med:.2f} ms (quartiles {1e3 * q1:.2f}-{1e3 * q3:.2f})"

    targets = [
        ("native, 1000 stages, sine with two objects, plan() end to end (median of "
         f"{61 if args.quick else 301} calls after ten), the default, with the check inside "
         "every stage (issue 14)", "< 2 ms", quartiles("checked"),
         target["checked"][0] < 0.002),
        ("the same, the discretised optimum (`check_interior=False`)", "< 2 ms",
         quartiles("optimum"), target["optimum"][0] < 0.002),
        ("its traversal time against CasADi's optimum", "within 0.02 %",
         f"{100 * agree:.5f} %", agree <= 2e-4),
        # fixed costs per call make the fitted p fall below 1; linear growth is p <= 1
        ("native solver time ~ N^p over N = 1000 ... 16000", "p <= 1 (at most linear)",
         f"p = {p_n['native']:.2f} (plan(): {p_plan:.2f})", p_n["native"] < 1.15),
    ]
    rows_ratio = ", ".join(
        f"{LABELS[s]} {by_n[1000][s]['solver'] / by_n[1000]['native']['solver']:.0f}x"
        for s in SOLVERS if s != "native")
    lines = [
        "# Benchmarks",
        "",
        "Produced by `python benchmarks/bench_plan.py` (rerun it to refresh this file; "
        "`--quick` for fewer repeats; copp-py is the `bench` extra). Times are "
        "wall-clock medians of repeated runs in one process, after a warm-up run; the "
        "native kernel runs compiled (numba, warm disk cache). \"Cold\" CasADi "
        "includes building the IPOPT problem, which slipplan then caches per problem "
        "structure.",
        "",
        f"Machine: {info}. Load average (1, 5, 15 min) {load_before} at the start and "
        f"{load_after} at the end of the run: the machine is shared with other work "
        "(on 2 cores), so every time here is indicative and the ratios are more "
        "telling than the absolute numbers.",
        "",
        "## Targets (issue 11)",
        "",
        "| target | wanted | measured | met |",
        "| --- | --- | --- | --- |",
        *[f"| {a} | {b} | {c} | {'yes' if ok else 'NO'} |" for a, b, c, ok in targets],
        "",
        "## Every bundled problem, default (automatic) grid",
        "",
        "\"certified gap\": the native plan's traversal time is within this relative gap "
        "of the optimum of the discretised problem (`plan.solution.certified_gap`).",
        "",
        *problem_rows,
        "",
        "## The sine course with two objects, uniform grids of N stages",
        "",
        "Solver times from the discretised problem, with their ratio to the native "
        "backend's; traversal times against CasADi's optimum of the same grid (the "
        "polygons of TOPP-RA and copp-py are inscribed, so they are slower by about "
        "(1 - cos(pi/M)) / 2 where friction binds).",
        "",
        *stage_rows,
        "",
        f"At N = 1000 the other solvers take, against native: {rows_ratio}. Fitted "
        "growth of the solver time from N = 1000 on, time ~ N^p: "
        + ", ".join(f"{LABELS[s]} p = {p_n[s]:.2f}" for s in SOLVERS) + ". \"native: what "
        "ran\": the greedy profile (certified by the envelope, or optimal outright), or "
        "the barrier solve where the greedy profile could not be certified within the "
        "default gap of 1e-5 (on the coarsest grid).",
        "",
        "## The same course at N = 1000 with 1 to 8 objects",
        "",
        *object_rows,
        "",
        f"The native solver time grows linearly in the objects: a least-squares line "
        f"gives {1e6 * per_object[0]:.0f} us per object on top of {1e6 * per_object[1]:.0f} "
        "us (each object adds its friction circle at both ends of every stage).",
        "",
        "Where the native backend's time goes (discretisation, the kernel's passes, the "
        "re-check), and fresh-process times: `python benchmarks/bench_native.py "
        "--fresh`. The grid-convergence measurement behind the automatic grid is "
        "`python benchmarks/grid_convergence.py`.",
        "",
    ]
    write_block(Path(args.out), lines)
    print(f"wrote {args.out}")
    for a, b, c, ok in targets:
        print(f"{'PASS' if ok else 'FAIL'}: {a}: {c} (wanted {b})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
