"""Start-up of a fresh process: 20 consecutive plans of paper_sine at 1000 stages.

Run as ``python benchmarks/bench_startup.py [--no-warm-up]``. Each measurement runs in
a fresh interpreter (a subprocess), with numba's disk cache warm (a first run fills it).
It prints the import time, the ``slipplan.warm_up()`` time (unless ``--no-warm-up``)
and the wall time of each of the 20 plans, ms, and the constant the native backend's
``auto`` kernel rule assumes (``COMPILED_STARTUP``) next to the measured start-up.
"""

from __future__ import annotations

import json
import subprocess
import sys

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import slipplan
t_import = time.perf_counter() - t0
warm = None
if sys.argv[1] == "warm":
    warm = slipplan.warm_up()
problem = slipplan.load_problem("problems/paper_sine.toml")
times = []
for _ in range(20):
    t = time.perf_counter()
    slipplan.plan(problem, grid_points=1001)
    times.append(time.perf_counter() - t)
from slipplan.planning.native_backend import COMPILED_STARTUP
print(json.dumps({"import": t_import, "warm_up": warm, "plans": times,
                  "assumed": COMPILED_STARTUP}))
"""


def run(mode: str) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, mode], capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    mode = "cold" if "--no-warm-up" in sys.argv else "warm"
    run("warm")  # fills numba's cache if it is cold
    res = run(mode)
    print(f"import slipplan: {1e3 * res['import']:.0f} ms")
    if res["warm_up"] is not None:
        print(f"slipplan.warm_up(): {1e3 * res['warm_up']:.0f} ms "
              f"(COMPILED_STARTUP assumes {1e3 * res['assumed']:.0f} ms)")
    print("20 plans of paper_sine at 1000 stages, ms:",
          " ".join(f"{1e3 * t:.0f}" for t in res["plans"]))
    print(f"first {1e3 * res['plans'][0]:.0f} ms, slowest after it "
          f"{1e3 * max(res['plans'][1:]):.0f} ms")


if __name__ == "__main__":
    main()
