"""Pay the compiled kernels' start-up once, where the caller chooses: :func:`warm_up`."""

from __future__ import annotations

import time

__all__ = ["warm_up"]


def warm_up(jerk: bool = True) -> float:
    """Load the compiled planning kernels now, so that no later plan stalls.

    The native backend's kernels are compiled by numba and cached on disk; the first
    plan of a process that uses them pays numba's import and the loading (or, with a
    cold cache, the compilation) of every kernel: about a second, once per process
    (``benchmarks/bench_startup.py`` measures it). In ``auto`` mode the backend plans
    interpreted until that cost is worth paying, so a process that replans in a loop
    would stall once, at an unpredictable call. ``warm_up()`` pays it here instead: it
    plans a short line with the compiled kernels (jerk-free and, with ``jerk``, with a
    jerk limit, which loads the barrier method's kernels too), after which every plan
    uses the loaded kernels.

    Returns
    -------
    float
        The time it took, s.
    """
    t0 = time.perf_counter()
    from slipplan.course import Line
    from slipplan.planning import plan
    from slipplan.problem import Problem
    from slipplan.robot import CarriedObject, Robot

    robot = Robot(tread=0.3, max_wheel_speed=2.0, max_speed=1.0)
    obj = CarriedObject(name="warm-up", mu_static=0.3, position=(0.0, 0.0))
    problem = Problem(course=Line(1.0), robot=robot, objects=(obj,))
    plan(problem, grid_points=60, kernel="compiled")
    if jerk:
        plan(problem.with_robot(max_jerk=2.0), grid_points=60, kernel="compiled")
    return time.perf_counter() - t0
