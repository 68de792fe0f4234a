"""Jerk limits that hold in continuous time: the planner's correction of the grid profile.

The discretised problem limits the jerk between stage midpoints with the stage
accelerations (:class:`~slipplan.slipmodel.RateConstraints`). What a jerk-limited plan
delivers is the time-domain profile of :mod:`.jerk_profile`: acceleration continuous and
piecewise linear in time through the grid's speeds, whose ``da/dt`` differs from the
discrete rate where the acceleration bends (up to about 1.35 times on a line near the
ends of the ramps) and at a rest end (the S-curve's ramp from rest is 4/9 of the
discrete rate there). :func:`hold_jerk_in_time` corrects that, in rounds:

1. build the profile from the solution and evaluate its jerk ``j`` on every piece;
2. at every grid point whose discrete rate is active, or whose profile jerk exceeds
   the limit, multiply the point's weight (``RateConstraints.point_scale``) by
   ``|j| / J`` (its square root where it relaxes), and tighten the cones and rows of
   every stage whose profile exceeds a load limit inside by the excess; solve again;

for at most :data:`ROUNDS` rounds, until the profile keeps the limits within
:data:`JERK_RTOL` and a round gains less than :data:`SETTLED`. The profile is checked on
every stage at its ends and at :data:`CHECK_FRACTIONS` of its time against every
object's friction, tipping and rotational-slip limits and the speed limits, with
:mod:`slipplan.slipmodel` evaluated at the profile's own ``s, v, a``; the best round's
profile is then run ``lambda`` times slower (``t -> lambda t``: jerk over
``lambda^3``, every acceleration utilisation over ``lambda^2``, speeds over ``lambda``)
with the smallest ``lambda >= 1`` that brings the peak jerk and every checked
utilisation within its limit. The plan's traversal time is then the duration of a
profile that keeps every limit in continuous time; it cannot be shorter than the
continuous optimum (docs/jerk.md).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from slipplan import slipmodel as sm
from slipplan.errors import InfeasibleError, SolverError
from slipplan.planning.jerk_profile import JerkProfile, reconstruct

__all__ = ["hold_jerk_in_time", "stage_utilisation", "graded_grid", "ROUNDS", "JERK_RTOL",
           "CHECK_FRACTIONS", "GRADING"]

#: Re-solves at most with corrected point weights.
ROUNDS = 12
#: The rounds also stop once a round shortens the (slowed-down) profile by less than
#: this fraction: the relaxation of the points where the profile's jerk is below the
#: limit (the ramps next to a rest end) has settled.
SETTLED = 2e-4
#: Relative excess of the profile's peak jerk at which the rounds stop (the rest is
#: removed by running the profile slower, which costs a third of it in time).
JERK_RTOL = 3e-3
#: A discrete rate this close to its bound (relative) counts as active.
ACTIVE_RTOL = 1e-3
#: Where in each stage (fractions of its time) the profile's utilisations are checked,
#: besides the grid points; on each half stage (one linear piece of the acceleration)
#: the parabola through every three neighbouring samples bounds the peak between them.
CHECK_FRACTIONS = (0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875)
#: Relative margin the final slow-down leaves under every limit.
SAFETY = 1e-9


#: Graded grid next to a point at rest: the first stage is split so that its stages take
#: about 1/GRADING of the time a jerk-limited start needs to cover it.
GRADING = 8


def graded_grid(s: np.ndarray, rest: list[float], jerk: float) -> np.ndarray:
    """The grid ``s`` with graded points added next to every point at rest, m.

    A jerk-limited start covers ``j t^3 / 6`` in time t, so a uniform grid's first
    stage (``Delta``) takes ``(6 Delta / j)^(1/3)``, tens of stages' worth of time, and
    the discrete jerk there is a poor model of the time-domain one. The added points
    ``c k^3`` (``c = Delta / GRADING^3``) make the stages next to the rest take about
    equal times, up to where the grid's own spacing is finer.
    """
    s = np.asarray(s, dtype=float)
    extra = []
    L = s[-1]
    for r in rest:
        for side in (1.0, -1.0):
            i = int(np.searchsorted(s, r))
            nb = s[i + 1] if side > 0 and i + 1 < len(s) else (s[i - 1] if i >= 1 else None)
            if nb is None or not (0.0 <= r <= L):
                continue
            delta = abs(nb - r)
            c = delta / GRADING**3
            k = np.arange(1, int(np.sqrt(GRADING**3 / 3.0)) + 1, dtype=float)
            pts = c * k**3
            pts = pts[pts < delta * (GRADING**1.5 / 5.0)]
            extra.append(r + side * pts)
    if not extra:
        return s
    out = np.concatenate([s, *extra])
    out = out[(out >= 0.0) & (out <= L)]
    return np.unique(out)


def _path_rows(disc) -> np.ndarray:
    """Indices of the path-jerk rows of the rate constraints."""
    return np.array([j for j, lab in enumerate(disc.rates.label) if lab == "jerk"], dtype=int)


def point_jerk_ratio(profile: JerkProfile, bound: float) -> np.ndarray:
    """The largest ``|da/dt| / bound`` on the pieces on either side of each grid point."""
    j1, j2 = profile.half_jerks
    r = np.zeros(len(profile.s))
    r[:-1] = np.abs(j1)
    r[1:] = np.maximum(r[1:], np.abs(j2))
    return r / bound


def stage_utilisation(problem, profile: JerkProfile, margin: float,
                      fractions=CHECK_FRACTIONS) -> tuple[np.ndarray, np.ndarray]:
    """The profile's peak load utilisation and peak speed utilisation on every stage.

    Load: every object's friction, tipping and rotational slip (with the planning
    ``margin`` on mu), evaluated by :mod:`slipplan.slipmodel` at both ends of every stage
    and at ``fractions`` of its time, from the profile's own ``s, v, a``, with the
    parabola through every three neighbouring samples on each half stage. Speed: the
    speed over ``max_speed`` and each wheel's over ``max_wheel_speed``. Each of shape (N,).
    """
    tk = profile.t
    frac = np.concatenate([[0.0], np.asarray(fractions, dtype=float), [1.0]])
    t = tk[:-1, None] + frac[None, :] * profile.h[:, None]
    t[:, -1] = tk[1:]
    s, v, a, _, _ = profile.at(t.ravel())
    # the ends of a stage belong to it: its own side of a curvature jump
    side_left = np.zeros(t.shape, dtype=bool)
    side_left[:, -1] = True
    side_left = side_left.ravel()
    course = problem.course
    right = course.evaluate(s, side=1)
    left = course.evaluate(s, side=-1)
    kappa = np.where(side_left, left.kappa, right.kappa)
    dkappa = np.where(side_left, left.dkappa, right.dkappa)
    g = problem.g
    load = np.zeros(len(s))
    for obj in problem.objects:
        load = np.maximum(load, sm.friction_utilisation(obj, kappa, dkappa, v, a, g))
        if obj.can_tip:
            load = np.maximum(load, sm.tipping_utilisation(obj, kappa, dkappa, v, a, g))
        if obj.has_footprint:
            load = np.maximum(load, sm.rotational_utilisation(obj, kappa, dkappa, v, a, g))
    robot = problem.robot
    speed = np.zeros(len(s))
    if robot.max_speed is not None and np.isfinite(robot.max_speed):
        speed = v / robot.max_speed
    if robot.max_wheel_speed is not None and np.isfinite(robot.max_wheel_speed):
        vl, vr = sm.wheel_speeds(kappa, v, robot.tread)
        speed = np.maximum(speed, np.maximum(np.abs(vl), np.abs(vr)) / robot.max_wheel_speed)
    from slipplan.planning.result import parabola_peak

    shape = t.shape
    half = int(np.searchsorted(frac, 0.5))
    out = []
    for values in (load * margin, speed):
        values = values.reshape(shape)
        if frac[half] == 0.5:  # each linear piece on its own
            peak = np.maximum(parabola_peak(values[:, :half + 1], frac[:half + 1]),
                              parabola_peak(values[:, half:], frac[half:]))
        else:
            peak = values.max(axis=1)
        out.append(peak)
    return out[0], out[1]


def hold_jerk_in_time(problem, disc, solution, solve, periodic: bool, scalable: bool = True):
    """Correct the grid profile until its time-domain profile keeps the jerk limit.

    Parameters
    ----------
    problem : Problem
    disc : Discretisation
        With rate constraints.
    solution : Solution
        The backend's solution of ``disc``.
    solve : callable
        ``solve(disc, previous) -> Solution``: solves a discretisation (the same
        backend), ``previous`` the round before's solution (a possible start).
    periodic : bool
    scalable : bool
        Whether the profile may be run slower at the end: not where an end speed above 0
        is given (slowing down would change it); there the rounds' residual excess (at
        most :data:`JERK_RTOL` of the jerk when they converge) stays, and ``info``
        reports it (``peak_jerk_ratio``, ``peak_load``).

    Returns
    -------
    solution, profile, info
        The last solution, its time-domain profile (run slower where needed) and a dict:
        ``rounds``, ``slowdown`` (lambda), ``peak_jerk_ratio``, ``peak_load`` and ``time_s``.

    Raises
    ------
    SolverError
        If no time-domain profile can be built from a solution.
    """
    t0 = time.perf_counter()
    from slipplan.planning.result import scaled_constraints

    rows = _path_rows(disc)
    rates = disc.rates
    n1 = disc.n_stages + 1
    scale = (np.ones((n1, rates.n_rows)) if rates.point_scale is None
             else np.array(rates.point_scale, dtype=float))
    margin = disc.friction_margin
    best = None
    rounds = 0
    for rounds in range(ROUNDS + 1):
        v = np.sqrt(np.maximum(np.asarray(solution.v2, dtype=float), 0.0))
        try:
            profile = reconstruct(disc.s, v, periodic)
        except ValueError as err:
            if best is not None:
                break
            raise SolverError(f"no time-domain profile for the jerk-limited plan: {err}") from None
        peak = 0.0
        ratios = []
        for j in rows:
            r = point_jerk_ratio(profile, float(rates.bound[j]))
            ratios.append(r)
            peak = max(peak, float(r.max(initial=0.0)))
        load, speed = stage_utilisation(problem, profile, margin)
        peak_load = float(load.max(initial=0.0))
        lam = max(1.0, peak ** (1.0 / 3.0), peak_load ** 0.5, float(speed.max(initial=0.0)))
        total = profile.duration * lam
        gain = 1.0 - total / (best[1].duration * best[2]) if best is not None else 1.0
        if best is None or gain > 0:
            best = (solution, profile, lam, peak, rounds, peak_load)
        # done when the limits hold and relaxing the slack points no longer pays
        if (lam <= 1.0 + JERK_RTOL / 3.0 and gain < SETTLED) or rounds == ROUNDS:
            break
        u = np.diff(v * v) / (2.0 * disc.deltas)
        cur = dataclasses.replace(rates, point_scale=scale)
        disc_vals = np.abs(sm.rate_values(
            cur, u, v * v, disc.deltas, rest_start=not periodic and v[0] == 0.0,
            rest_end=not periodic and v[-1] == 0.0, periodic=periodic)) / rates.bound
        # stops inside the course and their neighbours are only ever tightened: there
        # the discrete rate couples both sides of the stop, the profile's two ramps do not
        stop = np.zeros(n1, dtype=bool)
        stop[1:-1] = v[1:-1] == 0.0
        moving = ~stop
        moving[1:] &= ~stop[:-1]
        moving[:-1] &= ~stop[1:]
        for k, j in enumerate(rows):
            r = ratios[k]
            # an excess is corrected in full, a slack active point relaxed by half
            # (in logarithm): relaxing in full makes neighbours take turns to exceed
            active = (disc_vals[:, j] >= 1.0 - ACTIVE_RTOL) & (r > 0) & moving
            f = np.where(r > 1.0, r, np.where(active, np.sqrt(np.maximum(r, 1e-300)), 1.0))
            scale[:, j] *= f
        new = dataclasses.replace(rates, point_scale=scale.copy())
        # a stage whose profile exceeds a load limit inside has its cones and rows
        # tightened by the excess (every one is homogeneous in (u, v^2))
        grow = np.where(load > 1.0, load * (1.0 + 1e-6), 1.0)
        if np.any(grow > 1.0):
            disc = dataclasses.replace(
                disc, rates=new,
                start=scaled_constraints(disc.start, np.concatenate([grow, [1.0]])),
                end=scaled_constraints(disc.end, np.concatenate([[1.0], grow])))
        else:
            disc = dataclasses.replace(disc, rates=new)
        try:
            solution = solve(disc, solution)
        except (SolverError, InfeasibleError):
            break  # the best round so far stands (a tightened round may not solve)
    solution, profile, lam, peak, rounds, peak_load = best
    lam = lam * (1.0 + SAFETY) if scalable else 1.0
    if lam > 1.0:
        profile = profile.scaled(lam)
    info = {"rounds": rounds, "slowdown": lam, "peak_jerk_ratio": peak / lam**3,
            "peak_load": peak_load / lam**2, "time_s": time.perf_counter() - t0}
    return solution, profile, info
