"""CasADi backend: direct transcription with exact friction circles, solved by IPOPT.

Decision variables are the squared speeds ``x_i = v_i^2`` at the grid points, the
path accelerations ``u_i`` of the stages and auxiliary ``c_i <= sqrt(x_i)``. The problem
is the same discretisation TOPP-RA solves (:mod:`.discretisation`), with the friction
and disc-tipping circles kept exact as second-order cones, and it is convex (the
formulation of Verscheure et al. and Lipp and Boyd for time-optimal path following):

- minimise ``sum 2 Delta_i / (c_i + c_{i+1})`` (at the optimum ``c = sqrt(x)``, and this
  is the traversal time of constant-u stages);
- ``c_i^2 <= x_i``, ``x_{i+1} = x_i + 2 Delta_i u_i``;
- ``|A_u u_i + A_x x_i|^2 <= r^2`` and ``|A_u' u_i + A_x' x_{i+1}|^2 <= r^2`` for each
  circle, at both stage ends (squared: smooth where the norm is not; with the norm,
  measured with u substituted, IPOPT took 71 iterations on the benchmark problem
  against 32);
- ``|alpha u + beta x| <= gamma`` rows at both ends; ``0 <= x_i <= x_upper_i``;
- ``x_0, x_N`` fixed, or ``x_0 = x_N`` for a periodic lap.

Convexity matters in practice: with the speeds themselves as variables the Hessian is
indefinite and IPOPT's inertia corrections made large grids (N = 4000) a hundred times
slower. Keeping ``u`` as a variable matters too: with ``u`` substituted by its
expression in ``x`` the NLP is smaller (about a fifth less time per iteration) but IPOPT's
inertia corrections then diverged on a friction budget of 0.0025 m/s^2, where the
bound on ``u`` (below) keeps the barrier's curvature.

**Scaling.** IPOPT's tolerances are absolute (constraint violation, the relaxation of
variable bounds by 1e-8), so the NLP is written in characteristic units: squared speeds
over ``X`` (:func:`characteristic_v2`, the largest squared speed of the start profile),
``u`` over ``X`` too (1/m), ``c`` over ``sqrt(X)``, every circle and row divided by its
bound and the objective by ``L / (sqrt(N) sqrt(X))`` (over the whole course's time
``L / sqrt(X)``, the barrier's duality gap, about the number of constraints times its
final mu, left the optimum 4e-6 high at N = 16000; over a stage's time, ``sqrt(N)``
smaller, IPOPT took 108 iterations on paper_round against 39); and the start
profile's accelerations are held below what every constraint allows
(:func:`accel_scale`), so that ``X`` is of the optimum's order. Every number IPOPT
sees is then of order one whatever the problem's units: a wheel-speed limit of 1 mm/s,
a friction budget of 0.01 m/s^2 or an object 14 m from the axle converge in 15 to 50
iterations like the bundled problems (unscaled, they ended 0.2 % over a bound, in
IPOPT's restoration phase, or ran for minutes; ``tests/test_casadi_backend.py``).

The coefficients are NLP *parameters*, so the IPOPT solver built for one problem
structure (N, number of circles and rows, periodic or not) is cached and reused: a
re-plan of a changed problem only re-solves. The start point is a previous plan
(``warm_start``) or a profile below the maximum-velocity curve, ramped at the ends.
New constraints that TOPP-RA cannot take (jerk, on differences of ``u``) belong in
:func:`_build_solver`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import OrderedDict

import numpy as np

from slipplan.errors import InfeasibleError, SolverError
from slipplan.planning.backend import BACKENDS, Backend, Solution
from slipplan.planning.discretisation import Discretisation

__all__ = ["CasadiBackend", "solve_casadi", "IPOPT_OPTIONS"]

#: IPOPT options (documented in the IPOPT manual); tolerances are tight so that the
#: two backends can be compared to well below their 0.5 % agreement target.
IPOPT_OPTIONS = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
    "ipopt.tol": 1e-9,
    "ipopt.constr_viol_tol": 1e-9,
    "ipopt.acceptable_tol": 1e-7,
    "ipopt.max_iter": 3000,
    # Measured on the bundled problems and the benchmark (convex formulation): the
    # adaptive barrier update needs about 40 % fewer iterations than the monotone one.
    "ipopt.mu_strategy": "adaptive",
    # The start profile is strictly inside its bounds already (a fraction of the
    # speed cap); IPOPT's default push of 1e-2 moves it further from the optimum, at the
    # cap (measured: 1e-4 saves 5-10 iterations of 31 on the benchmark problem).
    "ipopt.bound_push": 1e-4,
    "ipopt.bound_frac": 1e-4,
    # The problem is convex: the adaptive update's fall-back to monotone mode only
    # costs iterations (21 instead of 27 on the benchmark, 20-40 % fewer on four of the
    # six bundled problems, none failing on the extreme inputs of the tests), and the
    # residual checks after each linear solve cost 10 % of the time and never refined.
    "ipopt.adaptive_mu_globalization": "never-monotone-mode",
    "ipopt.fast_step_computation": "yes",
}
_CACHE_SIZE = 8
_SOLVERS: OrderedDict = OrderedDict()


def _build_solver(
    N: int,
    n_cones: int,
    n_rows: int,
    periodic: bool,
    n_rates: int = 0,
    rest_start: bool = False,
    rest_end: bool = False,
):
    """The IPOPT solver of one problem structure (see the module docstring).

    The variables are the scaled ``x / X``, ``u / X`` (1/m) and ``c / sqrt(X)``; the
    parameters carry the scale (:func:`_parameters`): ``tw = 2 Delta sqrt(N) / L``,
    ``d = 1 / (2 Delta)`` (1/m; the stage equation is ``d (x_{i+1} - x_i) = u``, in
    units of ``u``), the circles' and rows' coefficients divided by their bounds and
    multiplied by ``X``, and ``sqrt(X)``.

    ``n_rates > 0`` adds the constraints between stages (:class:`~slipplan.slipmodel.
    RateConstraints`): ``|q_i - q_{i-1}| <= bound tau_i`` with ``tau_i`` the time between
    the stages' midpoints, written with ``c``, and then ``c_i^2 = x_i`` (an equality:
    with ``c`` only bounded by ``sqrt(x)``, lowering c would lengthen tau and loosen the
    constraint without the profile becoming any slower). That problem is no longer
    convex; it is started from the jerk-free optimum.
    """
    import casadi as ca

    x = ca.SX.sym("x", N + 1)  # squared speeds / X
    c = ca.SX.sym("c", N + 1)  # c_i <= sqrt(x_i): keeps the problem convex
    tw = ca.SX.sym("tw", N)  # 2 Delta_i sqrt(N) / L
    d = ca.SX.sym("d", N)  # 1 / (2 Delta_i), 1/m
    root = ca.SX.sym("root")  # sqrt(X), m/s
    cone = ca.SX.sym("cone", N, 8 * n_cones)
    row = ca.SX.sym("row", N, 4 * n_rows)
    x0 = x[:-1]
    x1 = x[1:]
    u = ca.SX.sym("u", N)  # the stage's path acceleration / X, 1/m
    g = [d * (x1 - x0) - u]
    for j in range(n_cones):
        cj = cone[:, 8 * j : 8 * j + 8]
        for off, xx in ((0, x0), (4, x1)):
            ex = cj[:, off] * u + cj[:, off + 2] * xx
            ey = cj[:, off + 1] * u + cj[:, off + 3] * xx
            g.append(ex * ex + ey * ey)
    for j in range(n_rows):
        r = row[:, 4 * j : 4 * j + 4]
        g.append(r[:, 0] * u + r[:, 1] * x0)
        g.append(r[:, 2] * u + r[:, 3] * x1)
    g.append(c * c - x)
    if periodic:
        g.append(x[0] - x[N])
    rate = ca.SX.sym("rate", N, 2 * n_rates)
    pw = ca.SX.sym("pw", N + 1, n_rates)  # each point's weight (RateConstraints.point_scale)
    n_rate_g = 0
    if n_rates:
        half = 1.0 / (2.0 * d * root * (c[:-1] + c[1:]))  # half of each stage's time, s
        xm = 0.5 * (x0 + x1)
        for j in range(n_rates):
            q = rate[:, 2 * j] * u + rate[:, 2 * j + 1] * xm  # already divided by the bound
            diffs = [(q[1:] - q[:-1]) * pw[1:N, j]]
            taus = [half[:-1] + half[1:]]
            if periodic:
                diffs.append((q[0] - q[N - 1]) * pw[0, j])
                taus.append(half[N - 1] + half[0])
            if rest_start and not periodic:
                diffs.append(q[0] * pw[0, j])
                taus.append(half[0])
            if rest_end and not periodic:
                diffs.append(-q[N - 1] * pw[N, j])
                taus.append(half[N - 1])
            dq, tau = ca.vertcat(*diffs), ca.vertcat(*taus)
            g += [dq - tau, -dq - tau]
            n_rate_g += 2 * dq.shape[0]
    f = ca.sum1(tw / (c[:-1] + c[1:]))  # traversal time / (L / sqrt(N X))
    nlp = {
        "x": ca.vertcat(x, u, c),
        "p": ca.vertcat(tw, d, root, ca.vec(cone), ca.vec(row), ca.vec(rate), ca.vec(pw)),
        "f": f,
        "g": ca.vertcat(*g),
    }
    solver = ca.nlpsol("slipplan_topp", "ipopt", nlp, IPOPT_OPTIONS)
    n_cone_g = 2 * n_cones * N
    n_row_g = 2 * n_rows * N
    n_per = 1 if periodic else 0
    lbg = np.concatenate(
        [
            np.zeros(N),
            np.full(n_cone_g, -np.inf),
            -np.ones(n_row_g),
            # c^2 - x: <= 0 (convex), or = 0 with constraints between stages
            np.zeros(N + 1) if n_rates else np.full(N + 1, -np.inf),
            np.zeros(n_per),
            np.full(n_rate_g, -np.inf),
        ]
    )
    ubg = np.concatenate(
        [
            np.zeros(N),
            np.ones(n_cone_g),
            np.ones(n_row_g),
            np.zeros(N + 1),
            np.zeros(n_per),
            np.zeros(n_rate_g),
        ]
    )
    return solver, lbg, ubg


def _solver(
    N: int,
    n_cones: int,
    n_rows: int,
    periodic: bool,
    n_rates: int = 0,
    rest_start: bool = False,
    rest_end: bool = False,
):
    key = (N, n_cones, n_rows, periodic, n_rates, rest_start, rest_end)
    if key in _SOLVERS:
        _SOLVERS.move_to_end(key)
        return _SOLVERS[key], True
    built = _build_solver(*key)
    _SOLVERS[key] = built
    if len(_SOLVERS) > _CACHE_SIZE:
        _SOLVERS.popitem(last=False)
    return built, False


def _parameters(disc: Discretisation, scale: float) -> np.ndarray:
    """The NLP's parameters for ``disc`` in the units of ``scale`` = X, (m/s)^2."""
    N = disc.n_stages
    st, en = disc.start, disc.end
    n_cones = len(st.cone_radius)
    n_rows = len(st.row_bound)
    cone = np.empty((N, 8 * n_cones))
    for j in range(n_cones):
        r = st.cone_radius[j] / scale
        cone[:, 8 * j + 0 : 8 * j + 2] = st.cone_accel_coef[:-1, j] / r
        cone[:, 8 * j + 2 : 8 * j + 4] = st.cone_v2_coef[:-1, j] / r
        cone[:, 8 * j + 4 : 8 * j + 6] = en.cone_accel_coef[1:, j] / r
        cone[:, 8 * j + 6 : 8 * j + 8] = en.cone_v2_coef[1:, j] / r
    row = np.empty((N, 4 * n_rows))
    for j in range(n_rows):
        gam = st.row_bound[j] / scale
        row[:, 4 * j + 0] = st.row_accel_coef[:-1, j] / gam
        row[:, 4 * j + 1] = st.row_v2_coef[:-1, j] / gam
        row[:, 4 * j + 2] = en.row_accel_coef[1:, j] / gam
        row[:, 4 * j + 3] = en.row_v2_coef[1:, j] / gam
    rates = disc.rates
    n_rates = 0 if rates is None else rates.n_rows
    rate = np.empty((N, 2 * n_rates))
    for j in range(n_rates):
        rate[:, 2 * j] = rates.accel_coef[:, j] * scale / rates.bound[j]
        rate[:, 2 * j + 1] = rates.v2_coef[:, j] * scale / rates.bound[j]
    pw = np.ones((N + 1, n_rates))
    if rates is not None and rates.point_scale is not None:
        pw[:] = rates.point_scale
    deltas = disc.deltas
    # casadi's vec() stacks columns (column-major)
    return np.concatenate(
        [
            2.0 * deltas * math.sqrt(N) / disc.s[-1],
            0.5 / deltas,
            [math.sqrt(scale)],
            cone.ravel(order="F"),
            row.ravel(order="F"),
            rate.ravel(order="F"),
            pw.ravel(order="F"),
        ]
    )


def characteristic_v2(v2: np.ndarray) -> float:
    """The squared speed the NLP is scaled by: the start profile's largest, (m/s)^2.

    Falls back to 1 (m/s)^2 where the start profile has no finite positive value.
    """
    finite = v2[np.isfinite(v2) & (v2 > 0)]
    return float(np.max(finite)) if finite.size else 1.0


#: The start profile's path acceleration, as a fraction of :func:`accel_scale`.
START_ACCEL_FRACTION = 0.3


def accel_scale(disc: Discretisation) -> float:
    """The largest path acceleration every constraint allows at rest, everywhere, m/s^2.

    At ``x = 0`` a circle allows ``|u| <= r / |A_u|`` and a row ``|u| <= gamma /
    |alpha|``; this is the smallest of these over every constraint, both stage ends and
    the whole grid (1 m/s^2 where no constraint bounds u).
    """
    bounds = [np.inf]
    for pc in (disc.start, disc.end):
        if len(pc.cone_radius):
            norm = np.linalg.norm(pc.cone_accel_coef, axis=-1)  # (N+1, n_cones)
            with np.errstate(divide="ignore"):
                bounds.append(float(np.min(np.asarray(pc.cone_radius) / norm)))
        if len(pc.row_bound):
            with np.errstate(divide="ignore"):
                bounds.append(float(np.min(np.asarray(pc.row_bound) / np.abs(pc.row_accel_coef))))
    a = min(bounds)
    return a if math.isfinite(a) and a > 0 else 1.0


def initial_profile(
    disc: Discretisation, v2_start: float, v2_end: float, periodic: bool
) -> np.ndarray:
    """A start point for IPOPT: speeds below the maximum-velocity curve, slope-limited.

    ``0.8`` of the maximum-velocity curve, ramped down to the end speeds and to every
    forced stop, and everywhere limited to a path acceleration of magnitude ``a0``
    (``START_ACCEL_FRACTION`` of :func:`accel_scale`): a profile whose u are small is
    close to feasible where the curve has narrow dips. Measured on the benchmark problem
    (sine course, two objects, 1000 stages) this halves IPOPT's iterations (89 to 40);
    with ``a0`` from the friction budgets alone, a wheel-acceleration limit of 1e-3 m/s^2
    or an object 14 m from the axle (whose circles bound u far below mu g) took 150 to
    200 iterations.

    Returns
    -------
    ndarray, shape (N+1,)
        Speeds, m/s.
    """
    s = disc.s
    x_cap = disc.v2_upper.copy()
    for pc in (disc.start, disc.end):
        mvc = pc.v2_limits()
        for key in ("friction", "tipping", "rows"):
            x_cap = np.minimum(x_cap, mvc[key])
    a0 = START_ACCEL_FRACTION * accel_scale(disc)
    rests = [float(s[i]) for i in np.flatnonzero(disc.v2_upper == 0.0)]
    x = 0.8 * x_cap
    if not periodic:
        x = np.minimum(x, v2_start + 2 * a0 * s)
        x = np.minimum(x, v2_end + 2 * a0 * (s[-1] - s))
    for r in rests:
        x = np.minimum(x, 2 * a0 * np.abs(s - r))
    # |u| <= a0: x_i <= x_j + 2 a0 |s_i - s_j| for all j, i.e. running minima of
    # x - 2 a0 s forward and of x + 2 a0 s backward.
    ramp = 2.0 * a0 * s
    x = np.minimum(
        np.minimum.accumulate(x - ramp) + ramp, np.minimum.accumulate((x + ramp)[::-1])[::-1] - ramp
    )
    v = np.sqrt(np.maximum(x, 0.0))
    if not periodic:
        v[0], v[-1] = math.sqrt(v2_start), math.sqrt(v2_end)
    return v


def solve_casadi(
    disc: Discretisation,
    *,
    v2_start: float | None,
    v2_end: float | None,
    periodic: bool,
    warm_start=None,
    start_v2: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, dict]:
    """Solve the discretised problem with IPOPT.

    Parameters
    ----------
    disc : Discretisation
    v2_start, v2_end : float or None
        Squared end speeds, (m/s)^2 (ignored when periodic).
    periodic : bool
    warm_start : Plan, optional
        Start from this plan's speeds (and its multipliers when it came from CasADi on
        the same grid).
    start_v2 : ndarray, optional
        Start from these squared speeds at the grid points, (m/s)^2 (for constraints
        between stages: the jerk-free optimum).

    Returns
    -------
    x, u, info
        As :func:`slipplan.planning.toppra_backend.solve_toppra`; ``info`` also holds
        IPOPT's ``return_status``, ``iterations`` and whether the solver was reused.
    """
    t0 = time.perf_counter()
    N = disc.n_stages
    n_cones = len(disc.start.cone_radius)
    n_rows = len(disc.start.row_bound)
    n_rates = 0 if disc.rates is None else disc.rates.n_rows
    rest_start = not periodic and v2_start == 0.0
    rest_end = not periodic and v2_end == 0.0
    (solver, lbg, ubg), reused = _solver(
        N, n_cones, n_rows, periodic, n_rates, rest_start and n_rates > 0, rest_end and n_rates > 0
    )
    t_nlp = time.perf_counter()
    ub_x = disc.v2_upper.copy()
    lb_x = np.zeros(N + 1)
    if not periodic:
        lb_x[0] = ub_x[0] = v2_start
        lb_x[-1] = ub_x[-1] = v2_end
    args: dict = {}
    scale = None
    if warm_start is not None:
        v0 = np.asarray(warm_start.speed_at(disc.s), dtype=float)
        lam = warm_start.solution.warm_data if warm_start.backend == "casadi" else None
        if (
            lam is not None
            and len(warm_start.s) == len(disc.s)
            and np.allclose(warm_start.s, disc.s)
            and len(lam) == 3
            and len(lam[0]) == 3 * N + 2
        ):
            # the multipliers belong to the units that plan was solved in
            args["lam_x0"], args["lam_g0"], scale = lam
    elif start_v2 is not None:
        v0 = np.sqrt(np.maximum(start_v2, 0.0))
    else:
        v0 = initial_profile(disc, v2_start or 0.0, v2_end or 0.0, periodic)
    x_init = np.clip(v0**2, lb_x, ub_x)
    if scale is None:
        scale = characteristic_v2(x_init)
    p = _parameters(disc, scale)
    # |u_i| <= (ub_i + ub_{i+1}) / (2 Delta_i) holds for every profile within the speed
    # bounds, so it cuts nothing; as a bound it gives IPOPT's barrier curvature in u,
    # which otherwise has none, and saves inertia corrections.
    u_cap = (ub_x[:-1] + ub_x[1:]) / (2 * disc.deltas * scale)
    x_s = x_init / scale
    lbz = np.concatenate([lb_x / scale, -u_cap, np.zeros(N + 1)])
    ubz = np.concatenate([ub_x / scale, u_cap, np.sqrt(ub_x / scale)])
    t1 = time.perf_counter()
    sol = solver(
        x0=np.concatenate([x_s, np.diff(x_s) / (2 * disc.deltas), np.sqrt(x_s)]),
        p=p,
        lbx=lbz,
        ubx=ubz,
        lbg=lbg,
        ubg=ubg,
        **args,
    )
    t2 = time.perf_counter()
    stats = solver.stats()
    status = stats.get("return_status", "unknown")
    z = np.asarray(sol["x"]).ravel()
    # x within its bounds (IPOPT relaxes them by a relative 1e-8)
    x = np.clip(z[: N + 1] * scale, lb_x, ub_x)
    u = np.diff(x) / (2 * disc.deltas)
    info = {
        "build_time": t1 - t0,
        "solve_time": t2 - t1,
        "return_status": status,
        "iterations": stats.get("iter_count"),
        "solver_reused": reused,
        "timings": {"nlp_setup": t_nlp - t0, "parameters": t1 - t_nlp, "ipopt_solve": t2 - t1},
        "scale_v2": scale,
        "casadi_multipliers": (
            np.asarray(sol["lam_x"]).ravel(),
            np.asarray(sol["lam_g"]).ravel(),
            scale,
        ),
    }
    if status in ("Infeasible_Problem_Detected", "Restoration_Failed"):
        raise InfeasibleError(f"IPOPT reports the problem infeasible ({status})")
    if not stats.get("success", False) and status != "Solved_To_Acceptable_Level":
        raise SolverError(f"IPOPT failed: {status} after {stats.get('iter_count')} iterations")
    return x, u, info


@BACKENDS.register
class CasadiBackend(Backend):
    """Exact second-order-cone transcription solved by IPOPT (module docstring)."""

    name = "casadi"
    exact = True
    rate_constraints = True

    def solve(self, disc, *, v2_start, v2_end, periodic, options, warm_start=None) -> Solution:
        """See :meth:`slipplan.planning.backend.Backend.solve`.

        With constraints between stages (jerk limits) and no ``warm_start``, IPOPT starts
        from the jerk-free optimum, computed first by the fastest other exact backend
        (native) on the problem without them (or by this one without them).
        """
        start_v2 = None
        t0 = time.perf_counter()
        if disc.rates is not None and warm_start is None:
            free = dataclasses.replace(disc, rates=None)
            helper = next(
                (BACKENDS[n] for n in BACKENDS if BACKENDS[n].exact and n != self.name), None
            )
            if helper is None:
                start_v2 = solve_casadi(free, v2_start=v2_start, v2_end=v2_end, periodic=periodic)[
                    0
                ]
            else:
                start_v2 = (
                    helper()
                    .solve(
                        free,
                        v2_start=v2_start,
                        v2_end=v2_end,
                        periodic=periodic,
                        options=helper.Options(),
                    )
                    .v2
                )
        t_free = time.perf_counter() - t0
        x, _, info = solve_casadi(
            disc,
            v2_start=v2_start,
            v2_end=v2_end,
            periodic=periodic,
            warm_start=warm_start,
            start_v2=start_v2,
        )
        if start_v2 is not None:
            info["build_time"] += t_free
            info["timings"] = {"jerk_free_start": t_free, **info["timings"]}
        status = info["return_status"]
        return Solution(
            v2=x,
            build_time=info["build_time"],
            solve_time=info["solve_time"],
            timings=info["timings"],
            iterations=info["iterations"],
            status="acceptable" if status == "Solved_To_Acceptable_Level" else "optimal",
            periodic_v2=float(x[0]) if periodic else None,
            warm_data=info["casadi_multipliers"],
        )
