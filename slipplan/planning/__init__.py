"""Time-optimal, slip-free velocity profiles along a course.

:func:`plan` discretises the problem once (:mod:`.discretisation`) and hands it to a
backend from the registry :data:`BACKENDS` (:mod:`.backend`): ``"native"`` (the
default: TOPP-RA's passes with exact friction circles in a numba kernel, certified
optimal for the discretised problem; jerk limits by an elastic barrier method from
the jerk-free optimum), ``"toppra"`` (reachability analysis with the toppra package,
friction circles as inscribed polygons) or ``"casadi"`` (direct transcription with
exact second-order-cone friction circles, solved by IPOPT; jerk limits from the
jerk-free optimum, and native's fallback for them). Every solution is checked against
every constraint before it is returned as a :class:`Plan`.
"""

from __future__ import annotations

import copy
import math
import time
from typing import Any

import numpy as np

from slipplan.errors import InfeasibleError, ProblemError, SolverError
from slipplan.overrides import setting_sources
from slipplan.planning.backend import BACKENDS, Backend, Solution
from slipplan.planning.blend import blended
from slipplan.planning.diagnose import max_speeds_at
from slipplan.planning.discretisation import (
    Discretisation,
    ServoBudget,
    discretise,
    jump_matters,
)
from slipplan.planning.result import (
    INTERIOR_ROUNDS,
    INTERIOR_TOL,
    InteriorCheck,
    Plan,
    build_plan,
)
from slipplan.problem import PlanSettings, Problem
from slipplan.progress import activity
from slipplan.settings import specs, unknown_key_message
from slipplan.slipmodel import rate_values

__all__ = ["plan", "BACKENDS", "Backend", "Plan", "ServoBudget", "Solution"]


def _needs_rates(problem: Problem) -> bool:
    """Whether the problem has constraints between stages (a jerk limit)."""
    robot = problem.robot
    return math.isfinite(robot.max_jerk) or math.isfinite(robot.max_wheel_jerk)


def _choose_backend(problem: Problem, backend: str | None) -> str:
    """The backend asked for, or the first one of the registry that handles the problem.

    A backend that cannot impose the constraints between stages (jerk limits) is refused
    for a problem that has them: it would silently ignore them.
    """
    name = backend if backend is not None else problem.plan.backend
    rates = _needs_rates(problem)
    if name is None:
        return next(n for n in BACKENDS if BACKENDS[n].rate_constraints or not rates)
    cls = BACKENDS.get_checked(name, "plan.backend")
    if rates and not cls.rate_constraints:
        able = ", ".join(n for n in BACKENDS if BACKENDS[n].rate_constraints)
        key = "robot.max_jerk" if math.isfinite(problem.robot.max_jerk) else (
            "robot.max_wheel_jerk")
        raise ProblemError(
            f"the {name} backend cannot impose a jerk limit (a constraint between stages); "
            f"plan it with {able}, or unset the limit",
            problem.source, key,
        )
    return name


def _split_overrides(
    problem: Problem, backend: str, overrides: dict[str, Any]
) -> tuple[PlanSettings, Any]:
    """The plan settings and the backend's options with the keyword overrides applied."""
    cls = BACKENDS.get_checked(backend, "backend")
    plan_keys, option_keys = specs(PlanSettings), specs(cls.Options)
    for name in overrides:
        if name not in plan_keys and name not in option_keys:
            raise ProblemError(
                unknown_key_message(name, list(plan_keys) + list(option_keys)),
                problem.source, f"plan.{name}",
            )
    plan_over = {k: v for k, v in overrides.items() if k in plan_keys}
    option_over = {k: v for k, v in overrides.items() if k in option_keys}
    try:  # settings are immutable and checked: replace (and check) only what changes
        settings = problem.plan
        if plan_over or settings.backend != backend:
            settings = settings.replace(backend=backend, **plan_over)
        options = problem.options_for(backend)
        if option_over:
            options = options.replace(**option_over)
    except ProblemError as err:
        raise ProblemError(err.detail, problem.source, err.key) from None
    problem.check_plan_settings(settings)
    return settings, options


def _check_end_speeds(disc: Discretisation, v_start: float, v_end: float) -> None:
    """Refuse end speeds above what the constraints allow there, saying which one."""
    ends = tuple(
        end for end in (("v_start", v_start, 0), ("v_end", v_end, disc.n_stages)) if end[1] > 0
    )
    if not ends:  # rest is always allowed
        return
    limits = max_speeds_at(disc, [i for _, _, i in ends])
    for (name, v, i), (v_max, what) in zip(ends, limits, strict=True):
        if v > v_max * (1 + 1e-9) + 1e-12:
            raise InfeasibleError(
                f"{name} = {v:.4g} m/s exceeds the {v_max:.4g} m/s that {what} allows at "
                f"s = {disc.s[i]:.4g} m",
                s=float(disc.s[i]),
                constraint=what,
            )


def _locate(err: InfeasibleError, backend: str, disc, v2_start, v2_end, periodic, problem):
    """Ask a backend that diagnoses infeasibility where and why; re-raise with that."""
    diagnoser = next(
        (n for n in BACKENDS if BACKENDS[n].diagnoses_infeasibility and n != backend), None
    )
    if diagnoser is None:  # pragma: no cover - native and TOPP-RA diagnose
        raise err
    cls = BACKENDS[diagnoser]
    try:
        cls().solve(disc, v2_start=v2_start, v2_end=v2_end, periodic=periodic,
                    options=problem.options_for(diagnoser))
    except InfeasibleError as located:
        raise InfeasibleError(
            f"{located} ({backend}: {err})", s=located.s, constraint=located.constraint
        ) from None
    raise SolverError(
        f"{backend} reported the problem infeasible, but {diagnoser} found a profile: {err}"
    ) from None


def plan(
    problem: Problem,
    backend: str | None = None,
    *,
    warm_start: Plan | None = None,
    servo: ServoBudget | None = None,
    grid=None,
    check_interior: bool = True,
    **overrides: Any,
) -> Plan:
    """The fastest velocity profile along the course that keeps every object in place.

    Constraints, all at once: every object's friction circle (Eq. 23 in path form),
    rotational slip (Eq. 14/18) for objects with a footprint, tipping for objects with
    a height, wheel-speed and wheel-acceleration limits, the speed limit, the speeds
    at both ends, and stops at curvature jumps (see :mod:`.discretisation`).

    Parameters
    ----------
    problem : Problem
    backend : str, optional
        A name of :data:`BACKENDS`; default ``[plan] backend``.
    warm_start : Plan, optional
        A previous plan of a similar problem, for backends that can start from one
        (CasADi).
    servo : ServoBudget, optional
        What the wheel servos do to the objects' accelerations within a control period,
        budgeted where it acts (:mod:`slipplan.tracking.tracked_plan` plans with it);
        default none: the plan's own accelerations, what ``slipplan plan`` plans.
    grid : array_like, optional
        The grid itself, m (the course's ends, jumps and joints are added); overrides
        ``grid_step``, ``grid_points`` and ``grid_tolerance``.
    check_interior : bool, optional
        Check the profile inside every stage, and tighten and solve again where it
        exceeds a constraint there (:class:`~slipplan.planning.result.InteriorCheck`),
        so that it holds anywhere along the course to ``1 + INTERIOR_TOL`` (default).
        False returns the optimum of the discretised problem itself, which holds at the
        grid points only (to compare backends on one discretisation).
    **overrides
        Any ``[plan]`` key (:class:`~slipplan.problem.PlanSettings`: ``v_start``,
        ``v_end``, ``periodic``, ``friction_margin``, ``grid_step``, ``grid_points``,
        ``grid_tolerance``, ``curvature_jump``) or an option of the chosen backend
        (``polygon_sides`` for TOPP-RA, ``kernel`` for native), checked like the file's
        values; ``None`` restores a key's default.

    Returns
    -------
    Plan

    Raises
    ------
    ProblemError
        For an unknown backend or key, or a bad value.
    InfeasibleError
        If no profile satisfies the constraints; says where and which constraint.
    SolverError
        If the backend fails or returns a profile that violates a constraint.
    """
    given = tuple(overrides) + (("backend",) if backend is not None else ())
    name = _choose_backend(problem, backend or overrides.pop("backend", None))
    settings, options = _split_overrides(problem, name, overrides)
    closed = problem.course.closed
    periodic = settings.periodic
    if periodic is None:
        periodic = closed and settings.v_start is None and settings.v_end is None
    if periodic and not closed:
        raise ProblemError("a periodic plan needs a closed course", problem.source,
                           "plan.periodic")
    vs = settings.v_start or 0.0
    ve = settings.v_end or 0.0
    # curvature_jump = "blend": plan on the course with its jumps replaced by clothoids
    # (slipplan.planning.blend); the plan's problem is that course's, with the report
    blend, t_blend = None, time.perf_counter()
    if (settings.curvature_jump == "blend" and problem.course.curvature_jumps
            and jump_matters(problem)):
        blend = blended(problem, settings)
        if blend.course is not problem.course:
            problem = problem.replace(course=blend.course)
    t_blend = time.perf_counter() - t_blend  # counted with the grid's time

    # A status line (on a terminal or in Jupyter, after a couple of seconds) says which
    # step a long plan is in: a fine grid takes minutes.
    with activity(f"planning {problem.label} ({name})") as status:
        status.step("grid and constraints")
        t0 = time.perf_counter()
        disc = discretise(problem, settings, servo=servo, grid=grid)
        if disc.rates is not None:
            # a jerk-limited plan grades the grid next to every point at rest
            from slipplan.planning.jerk_time import graded_grid

            rest = [*disc.stops, *([0.0] if not periodic and vs == 0 else []),
                    *([float(disc.s[-1])] if not periodic and ve == 0 else [])]
            if rest:
                disc = discretise(problem, settings, servo=servo,
                                  grid=graded_grid(disc.s, rest, float(np.min(disc.rates.bound))))
        t_disc = time.perf_counter() - t0 + t_blend
        if not periodic:
            _check_end_speeds(disc, vs, ve)
        cls = BACKENDS[name]
        status.step(f"{name}, {disc.n_stages} stages")
        try:
            solution = cls().solve(disc, v2_start=vs * vs, v2_end=ve * ve, periodic=periodic,
                                   options=options, warm_start=warm_start)
        except InfeasibleError as err:
            if err.s is not None or cls.diagnoses_infeasibility:
                raise
            _locate(err, name, disc, vs * vs, ve * ve, periodic, problem)
        interior, util = (math.nan, 0, 0.0), None
        if check_interior:
            status.step("checking the profile inside the stages")
            solution, interior, util = _hold_inside_stages(
                problem, disc, solution, cls, options, vs, ve, periodic, warm_start
            )
        solution, interior, util = _hold_rates(disc, solution, vs, ve, periodic, interior,
                                               util)
        profile = jerk_check = None
        if disc.rates is not None:
            # the time-domain profile, corrected until its own jerk keeps the limit
            from slipplan.planning.jerk_time import hold_jerk_in_time

            status.step("holding the jerk limit in time")

            def again(d, previous):
                # every round from the caller's warm start: restarting native's barrier
                # method from the round before saved Newton steps but lost convergence
                # on waiter_tray and paper_sec62 at max_jerk 10 (IPOPT then took minutes)
                return cls().solve(d, v2_start=vs * vs, v2_end=ve * ve, periodic=periodic,
                                   options=options, warm_start=warm_start)

            solution, profile, jerk_check = hold_jerk_in_time(
                problem, disc, solution, again, periodic,
                scalable=periodic or (vs == 0.0 and ve == 0.0))
            util = None
        status.step("checking the profile")
        sources = setting_sources(settings, problem.file_keys, given)
        if sources["backend"] == "problem" and problem.plan.backend is None:
            sources["backend"] = "default"  # chosen by the registry's order
        return build_plan(problem, disc, solution, backend=name, periodic=periodic,
                          discretise_time=t_disc, interior=interior, util=util,
                          settings=settings, setting_sources=sources, blend=blend,
                          profile=profile, jerk_check=jerk_check)


#: Excess over a bound inside the stages (relative) up to which :func:`_hold_inside_stages`
#: scales the profile rather than tightening the stages and solving again.
SCALE_EXCESS = 1e-3


def _hold_rates(disc: Discretisation, solution: Solution, vs: float, ve: float,
                periodic: bool, interior: tuple, util):
    """Scale a profile whose rates (jerk) exceed their limits by a solver's tolerance.

    An interior-point solver (IPOPT) meets the constraints between stages to its
    tolerance in its own units, and the check recomputes the jerk from differences of
    the stage accelerations over the time between stage middles, which amplifies that:
    waiter_tray at max_jerk 2 came back 1.2e-4 over, above the check's
    ``FEASIBILITY_TOL``. Where the profile may be scaled (at rest at both ends, or a
    periodic lap), an excess of at most :data:`SCALE_EXCESS` is removed by ``v^2 -> f
    v^2``: the path jerk and each wheel's scale by ``f^1.5`` (u by f, the times by
    ``f^-0.5``), every load utilisation by f and the speed's by ``sqrt f`` (so the
    interior peak reported is scaled by ``sqrt f``, an upper bound); it costs ``1 - sqrt
    f`` of the time (4e-5 for that case). A larger excess is left to the check, which
    refuses it.
    """
    rates = disc.rates
    if rates is None or not (periodic or (vs == 0.0 and ve == 0.0)):
        return solution, interior, util
    x = np.maximum(np.asarray(solution.v2, dtype=float), 0.0)
    u = np.diff(x) / (2.0 * disc.deltas)
    values = rate_values(rates, u, x, disc.deltas, rest_start=not periodic and x[0] == 0.0,
                         rest_end=not periodic and x[-1] == 0.0, periodic=periodic)
    peak = float(np.max(np.abs(values) / rates.bound, initial=0.0))
    if not 1.0 + 0.5 * INTERIOR_TOL < peak <= 1.0 + SCALE_EXCESS:
        return solution, interior, util
    f = ((1.0 - 0.25 * INTERIOR_TOL) / peak) ** (2.0 / 3.0)
    solution, util = _scaled(solution, util, f)
    return solution, (interior[0] * math.sqrt(f), *interior[1:]), util


def _scaled(solution: Solution, util, f: float):
    """``solution`` with its squared speeds times ``f``, and its stage-end utilisations
    ``util`` (:func:`~slipplan.planning.result.stage_utilisation`, or None) as they become:
    every constraint is homogeneous in ``(u, v^2)``, so cones and rows scale by ``f``,
    the speed utilisation by ``sqrt f``."""
    # a copy with two fields changed: dataclasses.replace would run __init__ over every
    # field of the backend's solution (30 us of a 2 ms plan); Solution has no checks
    solution = copy.copy(solution)
    object.__setattr__(solution, "v2", solution.v2 * f)
    if solution.periodic_v2 is not None:
        object.__setattr__(solution, "periodic_v2", solution.periodic_v2 * f)
    if util is not None:
        util = tuple((c * f, r * f, sp * math.sqrt(f)) for c, r, sp in util)
    return solution, util


def _hold_inside_stages(problem, disc, solution, cls, options, vs, ve, periodic,
                        warm_start=None):
    """Solve again, with the stages that exceed a constraint inside tightened, until
    none does (:class:`~slipplan.planning.result.InteriorCheck`).

    Returns the solution that holds, ``(peak utilisation, rounds, time in s)`` and the
    solution's utilisations at the stages' ends (:func:`~slipplan.planning.result.
    stage_utilisation`, which the check computed). The solves again start from
    ``warm_start`` where the backend can use one.

    Where the profile may be scaled (at rest at both ends, or a periodic lap), an
    excess of at most :data:`SCALE_EXCESS`, or one left after the rounds, is removed by
    scaling the squared speeds instead: every constraint is homogeneous in ``(u, v^2)``
    (the speed bounds in ``v^2``), so ``v^2 -> f v^2`` scales every load utilisation,
    inside the stages too, by ``f`` and every speed utilisation by ``sqrt f``, and the
    path jerk by ``f^1.5``. It costs ``(1 - sqrt f)`` of the traversal time (1e-4 of
    excess, 5e-5 of the time) and no solve, where tightening costs a solve and a check
    per round, and it ends the rounds where the peak moves from stage to stage (a
    curvature that changes within a few stages).

    Raises
    ------
    SolverError
        If a stage still exceeds a constraint inside by more than ``INTERIOR_TOL`` after
        ``INTERIOR_ROUNDS`` rounds: the plan is not returned silently wrong.
    """
    t0 = time.perf_counter()
    check = InteriorCheck(problem, disc)
    tight = disc
    for rounds in range(INTERIOR_ROUNDS + 1):
        load, ratio, speed = check.peaks(solution.v2)
        peak = float(max(load.max(initial=0.0), speed.max(initial=0.0)))
        if peak <= 1.0 + 0.5 * INTERIOR_TOL:
            return solution, (peak, rounds, time.perf_counter() - t0), check.last[1]
        scalable = periodic or (vs == 0.0 and ve == 0.0)
        if scalable and (peak <= 1.0 + SCALE_EXCESS or rounds == INTERIOR_ROUNDS):
            f = (1.0 - 0.25 * INTERIOR_TOL) / max(load.max(initial=0.0),
                                                  speed.max(initial=0.0) ** 2, 1.0)
            solution, util = _scaled(solution, check.last[1], f)
            # the peaks of the scaled profile, exactly: the check is homogeneous too
            # (its samples and its parabolas are linear in the utilisations)
            peak = float(max(f * load.max(initial=0.0),
                             math.sqrt(f) * speed.max(initial=0.0)))
            return solution, (peak, rounds, time.perf_counter() - t0), util
        if rounds == INTERIOR_ROUNDS:
            break
        tight = check.tightened(tight, solution.v2, load, ratio, speed, periodic)
        try:
            solution = cls().solve(tight, v2_start=vs * vs, v2_end=ve * ve,
                                   periodic=periodic, options=options, warm_start=warm_start)
        except InfeasibleError as err:
            raise InfeasibleError(
                f"{err} (with the stages where the profile exceeded a constraint between "
                "grid points tightened: the given end speeds leave no room there)",
                s=err.s, constraint=err.constraint,
            ) from None
    i = int(np.argmax(np.maximum(load, speed)))
    raise SolverError(
        f"the profile exceeds a constraint by {100 * (peak - 1):.3g} % inside the stage at "
        f"s = {disc.s[i]:.4g} m after {INTERIOR_ROUNDS} tightenings; plan on a finer grid "
        "(grid_tolerance, grid_step or grid_points)"
    )
