"""Time-optimal, slip-free velocity profiles along a course.

:func:`plan` discretises the problem once (:mod:`.discretisation`) and hands it to a
backend from a small registry: ``"toppra"`` (reachability analysis with the toppra
package, friction circles as inscribed polygons) or ``"casadi"`` (direct transcription
with exact second-order-cone friction circles, solved by IPOPT).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from slipplan.errors import InfeasibleError, ProblemError, SolverError
from slipplan.planning.diagnose import max_speed_at
from slipplan.planning.discretisation import Discretisation, discretise
from slipplan.planning.result import Plan, build_plan
from slipplan.problem import Problem

__all__ = ["plan", "BACKENDS", "Plan"]


def _toppra(disc: Discretisation, x_start, x_end, periodic, options: dict):
    from slipplan.planning.toppra_backend import solve_toppra

    return solve_toppra(
        disc,
        x_start=x_start,
        x_end=x_end,
        periodic=periodic,
        polygon_sides=options["polygon_sides"],
    )


def _casadi(disc: Discretisation, x_start, x_end, periodic, options: dict):
    from slipplan.planning.casadi_backend import solve_casadi

    return solve_casadi(
        disc,
        x_start=x_start,
        x_end=x_end,
        periodic=periodic,
        warm_start=options.get("warm_start"),
    )


#: Backend name -> solver function ``(disc, x_start, x_end, periodic, options)``.
BACKENDS: dict[str, Callable] = {"toppra": _toppra, "casadi": _casadi}


def plan(
    problem: Problem,
    backend: str = "toppra",
    *,
    v_start: float | None = None,
    v_end: float | None = None,
    periodic: bool | None = None,
    grid_step: float | None = None,
    grid_points: int | None = None,
    grid_tolerance: float | None = None,
    friction_margin: float | None = None,
    polygon_sides: int | None = None,
    warm_start: Plan | None = None,
    servo_ripple: tuple[float, ...] | None = None,
    ripple_offset: tuple[float, ...] | None = None,
    reference_speed=None,
    grid=None,
) -> Plan:
    """The fastest velocity profile along the course that keeps every object in place.

    Constraints, all at once: every object's friction circle (Eq. 23 in path form),
    rotational slip (Eq. 14/18) for objects with a footprint, tipping for objects with
    a height, wheel-speed and wheel-acceleration limits, the speed limit, the speeds
    at both ends, and stops at curvature jumps (see :mod:`.discretisation`).

    Parameters
    ----------
    problem : Problem
    backend : {"toppra", "casadi"}
    v_start, v_end : float, optional
        Speeds at the start and the end, m/s. Default: ``problem.plan``'s, else 0. On a
        closed course with neither given, the plan is the periodic lap.
    periodic : bool, optional
        Force (True) or forbid (False) the periodic lap; needs a closed course.
    grid_step : float, optional
        Largest grid spacing, m.
    grid_points : int, optional
        Number of grid points (uniform grid).
    grid_tolerance : float, optional
        Relative accuracy of the traversal time wanted from the automatic grid.
    friction_margin : float, optional
        Plan with ``mu_static / friction_margin``; default ``problem.plan``'s.
    polygon_sides : int, optional
        Sides of the friction polygons of the TOPP-RA backend.
    warm_start : Plan, optional
        A previous plan of the same problem: the CasADi backend starts from it.
    servo_ripple : tuple of float, optional
        Factors by which the wheel servos scale the rate terms (path acceleration and
        yaw acceleration) of the objects' accelerations within a control period, for
        example :func:`slipplan.slipmodel.servo_ripple`; each is imposed. Default: none,
        the plan's own accelerations (what ``slipplan plan`` plans).
    ripple_offset : tuple of float, optional
        One per ripple factor, s: when, relative to the middle of its control period,
        the factor applies (see :func:`slipplan.planning.discretisation.discretise`).
    reference_speed : callable, optional
        ``s -> v`` (m -> m/s) turning ``ripple_offset`` into a distance.
    grid : array_like, optional
        The grid itself, m (the course's ends, jumps and joints are added); overrides
        ``grid_step``, ``grid_points`` and ``grid_tolerance``.

    Returns
    -------
    Plan

    Raises
    ------
    ProblemError
        For an unknown backend or inconsistent options.
    InfeasibleError
        If no profile satisfies the constraints; says where and which constraint.
    SolverError
        If the backend fails or returns a profile that violates a constraint.
    """
    if backend not in BACKENDS:
        raise ProblemError(
            f"unknown backend {backend!r} (known: {', '.join(sorted(BACKENDS))})",
            key="backend",
        )
    closed = problem.course.closed
    vs = problem.plan.v_start if v_start is None else v_start
    ve = problem.plan.v_end if v_end is None else v_end
    if periodic is None:
        periodic = closed and vs is None and ve is None
    if periodic and not closed:
        raise ProblemError("a periodic plan needs a closed course", problem.source, "periodic")
    for name, val in (("v_start", vs), ("v_end", ve)):
        if val is not None and (not math.isfinite(val) or val < 0):
            raise ProblemError(
                f"must be a finite speed >= 0, got {val!r}", problem.source, f"plan.{name}"
            )
    vs = 0.0 if vs is None else float(vs)
    ve = 0.0 if ve is None else float(ve)
    if friction_margin is not None and not (
        math.isfinite(friction_margin) and friction_margin >= 1
    ):
        raise ProblemError(
            f"must be >= 1, got {friction_margin!r}", problem.source, "plan.friction_margin"
        )
    for name, val, ok, what in (
        ("grid_step", grid_step, lambda v: v > 0, "> 0 (m)"),
        ("grid_tolerance", grid_tolerance, lambda v: 1e-6 <= v <= 0.1, "between 1e-6 and 0.1"),
    ):
        if val is not None and (
            isinstance(val, bool)
            or not isinstance(val, (int, float))
            or not math.isfinite(val)
            or not ok(val)
        ):
            raise ProblemError(
                f"must be a finite number {what}, got {val!r}", problem.source, f"plan.{name}"
            )
    if grid_points is not None and (
        isinstance(grid_points, bool) or not isinstance(grid_points, int) or grid_points < 2
    ):
        raise ProblemError(
            f"must be an integer >= 2, got {grid_points!r}", problem.source, "plan.grid_points"
        )
    if servo_ripple is None:
        servo_ripple = (1.0,)
    try:
        servo_ripple = tuple(float(r) for r in servo_ripple)
    except (TypeError, ValueError):
        servo_ripple = ()
    if not servo_ripple or not all(math.isfinite(r) and r > 0 for r in servo_ripple):
        raise ProblemError(
            "must be a non-empty sequence of finite factors > 0", key="servo_ripple"
        )
    if ripple_offset is not None and (
        len(ripple_offset) != len(servo_ripple)
        or not all(math.isfinite(x) for x in ripple_offset)
    ):
        raise ProblemError(
            "must give one finite time (s) per servo_ripple factor", key="ripple_offset"
        )
    sides = problem.plan.polygon_sides if polygon_sides is None else int(polygon_sides)
    if sides < 8:
        raise ProblemError(f"must be >= 8, got {sides!r}", problem.source, "plan.polygon_sides")

    t0 = time.perf_counter()
    disc = discretise(
        problem,
        grid_step=grid_step,
        grid_points=grid_points,
        grid_tolerance=grid_tolerance,
        friction_margin=friction_margin,
        servo_ripple=servo_ripple,
        ripple_offset=ripple_offset,
        reference_speed=reference_speed,
        grid=grid,
    )
    t_disc = time.perf_counter() - t0
    if not periodic:
        for name, v, i in (("v_start", vs, 0), ("v_end", ve, disc.n_stages)):
            v_max, what = max_speed_at(disc, i)
            if v > v_max * (1 + 1e-9) + 1e-12:
                raise InfeasibleError(
                    f"{name} = {v:.4g} m/s exceeds the {v_max:.4g} m/s that {what} allows at "
                    f"s = {disc.s[i]:.4g} m",
                    s=float(disc.s[i]),
                    constraint=what,
                )
    options = {"polygon_sides": sides, "warm_start": warm_start}
    try:
        x, _, info = BACKENDS[backend](disc, vs * vs, ve * ve, periodic, options)
    except InfeasibleError as err:
        if err.s is not None or backend == "toppra":
            raise
        # Locate the cause with reachability analysis, which says where and what.
        try:
            BACKENDS["toppra"](disc, vs * vs, ve * ve, periodic, options)
        except InfeasibleError as located:
            raise InfeasibleError(
                f"{located} ({backend}: {err})", s=located.s, constraint=located.constraint
            ) from None
        raise SolverError(
            f"{backend} reported the problem infeasible, but TOPP-RA found a profile: {err}"
        ) from None
    t_post = time.perf_counter()
    result = build_plan(
        problem,
        disc,
        x,
        backend=backend,
        build_time=t_disc + info.get("build_time", 0.0),
        solve_time=info.get("solve_time", 0.0),
        periodic=periodic,
        extras=info,
    )
    timings = dict(info.get("timings", {}))
    timings["discretise"] = t_disc
    timings["postprocess"] = time.perf_counter() - t_post
    result.extras["timings"] = timings
    return result
