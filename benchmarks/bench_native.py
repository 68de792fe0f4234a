"""Where the native backend's planning time goes, and how it grows.

Run from the repository root:

    python benchmarks/bench_native.py            # scaling tables
    python benchmarks/bench_native.py --fresh    # also fresh-process and compile times

The problem is that of ``benchmarks/bench_plan.py``: the paper's sine course with its
block and a cup at (-0.08, -0.06) m (mu_static = 0.03), on uniform grids. More objects
(for the object scaling) are further cups around the tray. Every row is the median of
repeated ``slipplan.plan(problem, backend="native", grid_points=N + 1)`` calls after a
warm-up call ("best": the fastest call), split into:

- discretise: ``discretise()`` (course evaluation and the constraint coefficients);
- bands: the kernel's per-stage arrays (:func:`native_kernel.stage_bands`);
- backward, forward: the two passes;
- envelope: the certificate's bound where the greedy step has conflicts;
- barrier solve: the exact solve where that bound is not within the gap (1e-6);
- re-check + outputs: ``build_plan()`` (the constraint re-check and the plan's arrays);
- other: the rest of ``plan()`` (option checks, the end-speed checks, dispatch).

The tables use the compiled kernel (``SLIPPLAN_NATIVE_KERNEL=compiled``); ``--fresh``
also times fresh processes with the default choice (``auto``: a one-shot plan runs the
kernel interpreted) and with the compiled kernel, and the first-ever compile.

Times are wall-clock on a shared machine: take them as indicative.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from bench_plan import sine_problem

import slipplan

ROOT = Path(__file__).resolve().parents[1]
os.environ["SLIPPLAN_NATIVE_KERNEL"] = "compiled"
STAGES = (250, 1000, 4000, 16000)
OBJECTS = (1, 2, 4, 8)
PARTS = ("discretise", "bands", "backward", "forward", "envelope", "polish", "assemble")


def measure(problem: slipplan.Problem, n: int, repeats: int) -> dict:
    """Median total and parts (s) of repeated native plans on N = n stages."""
    slipplan.plan(problem, "native", grid_points=n + 1)
    rows = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        r = slipplan.plan(problem, "native", grid_points=n + 1)
        total = time.perf_counter() - t0
        tm = r.timings
        parts = [tm.get(k, 0.0) for k in PARTS]
        rows.append([total, *parts, total - sum(parts)])
    med = np.median(np.array(rows), axis=0)
    out = dict(zip(("total", *PARTS, "other"), med, strict=True))
    out["best"] = float(np.min(np.array(rows)[:, 0]))
    out["evaluations"] = r.solution.evaluations
    out["traversal"] = r.traversal_time
    return out


def table(title: str, key: str, values, make, repeats: int, per: str) -> list[str]:
    lines = [
        f"### {title}",
        "",
        f"| {key} | total [ms] | best [ms] | discretise | bands | backward | forward "
        f"| envelope | barrier solve | re-check + outputs | other | kernel [ms] "
        f"| kernel / {per} [us] "
        f"| total / {per} [us] | evaluations / stage |",
        "| ---: " * 15 + "|",
    ]
    for v in values:
        problem, n, scale = make(v)
        reps = repeats if n <= 4000 else max(3, repeats // 4)
        m = measure(problem, n, reps)
        kernel = m["bands"] + m["backward"] + m["forward"] + m["envelope"] + m["polish"]
        lines.append(
            f"| {v} | {1e3 * m['total']:.3f} | {1e3 * m['best']:.3f} | "
            f"{1e3 * m['discretise']:.3f} | "
            f"{1e3 * m['bands']:.3f} | {1e3 * m['backward']:.3f} | {1e3 * m['forward']:.3f} | "
            f"{1e3 * m['envelope']:.3f} | {1e3 * m['polish']:.3f} | "
            f"{1e3 * m['assemble']:.3f} | {1e3 * m['other']:.3f} | {1e3 * kernel:.3f} | "
            f"{1e6 * kernel / scale:.2f} | {1e6 * m['total'] / scale:.2f} | "
            f"{m['evaluations'] / n:.2f} |"
        )
        print(lines[-1], flush=True)
    return lines


def fresh_process_times() -> list[str]:
    """Fresh-process costs: import, a plan with a warm cache, and the first-ever compile."""
    py = sys.executable
    code_plan = (
        "import slipplan; p = slipplan.load_problem('problems/paper_sine.toml'); "
        "slipplan.plan(p, 'native').to_csv('/tmp/bench_native_out.csv')"
    )

    def run(code: str | list[str], env=None) -> float:
        cmd = [py, "-c", code] if isinstance(code, str) else code
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, cwd=ROOT, env=env, stdout=subprocess.DEVNULL)
        return time.perf_counter() - t0

    def best(code: str | list[str], k: int = 5, env=None) -> float:
        return min(run(code, env) for _ in range(k))

    # As on a user's machine: Python may write (and then reads) its bytecode caches; a
    # PYTHONDONTWRITEBYTECODE=1 environment would compile every module at every start.
    auto = {k: v for k, v in os.environ.items()
            if k not in ("SLIPPLAN_NATIVE_KERNEL", "PYTHONDONTWRITEBYTECODE")}
    compiled = dict(auto, SLIPPLAN_NATIVE_KERNEL="compiled")
    cli = [str(Path(py).with_name("slipplan")), "plan", "problems/paper_sine.toml", "--csv",
           os.path.join(tempfile_dir() + "-out", "out.csv")]
    os.makedirs(os.path.dirname(cli[-1]), exist_ok=True)
    run(cli, auto)  # bytecode caches written
    lines = ["### Fresh processes (best of 5 runs; Python start-up included)", ""]
    lines.append(f"- `slipplan plan problems/paper_sine.toml --csv out.csv`, end to end: "
                 f"{1e3 * best(cli, env=auto):.0f} ms (issue 11: < 500 ms)")
    lines.append(f"- `python -c pass`: {1e3 * best('pass', env=auto):.0f} ms")
    lines.append(f"- `import numpy`: {1e3 * best('import numpy', env=auto):.0f} ms")
    lines.append(f"- `import slipplan`: {1e3 * best('import slipplan', env=auto):.0f} ms")
    lines.append(f"- `import numba`: {1e3 * best('import numba', env=auto):.0f} ms")
    run(code_plan, compiled)  # make sure the cache is warm
    what = "load `paper_sine.toml`, plan with `native`, write the CSV (what `slipplan plan"
    lines.append(
        f"- {what} ... --csv` does), default kernel choice (interpreted): "
        f"{1e3 * best(code_plan, env=auto):.0f} ms"
    )
    lines.append(
        f"- the same with the compiled kernel, warm numba cache: "
        f"{1e3 * best(code_plan, env=compiled):.0f} ms"
    )
    cache = Path(tempfile_dir())
    cold_env = dict(compiled, NUMBA_CACHE_DIR=str(cache))
    shutil.rmtree(cache, ignore_errors=True)
    cold = run(code_plan, cold_env)
    warm = best(code_plan, 3, cold_env)
    shutil.rmtree(cache, ignore_errors=True)
    lines.append(
        f"- the same with an empty numba cache (first-ever call: compiles the kernel): "
        f"{1e3 * cold:.0f} ms (then {1e3 * warm:.0f} ms from that cache)"
    )
    for line in lines[2:]:
        print(line, flush=True)
    return lines


def tempfile_dir() -> str:
    import tempfile

    return os.path.join(tempfile.gettempdir(), "slipplan-bench-numba-cache")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=31)
    parser.add_argument("--fresh", action="store_true", help="also time fresh processes")
    args = parser.parse_args()
    lines = table(
        "Stages (two objects)",
        "stages N",
        STAGES,
        lambda n: (sine_problem(2), n, n),
        args.repeats,
        "N",
    )
    lines += [""] + table(
        "Objects (1000 stages; per object and stage)",
        "objects",
        OBJECTS,
        lambda k: (sine_problem(k), 1000, 1000 * k),
        args.repeats,
        "(N objects)",
    )
    if args.fresh:
        lines += [""] + fresh_process_times()
    print()
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
