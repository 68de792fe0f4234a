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
  circle, at both stage ends;
- ``|alpha u + beta x| <= gamma`` rows at both ends; ``0 <= x_i <= x_upper_i``;
- ``x_0, x_N`` fixed, or ``x_0 = x_N`` for a periodic lap.

Convexity matters in practice: with the speeds themselves as variables the Hessian is
indefinite and IPOPT's inertia corrections made large grids (N = 4000) a hundred times
slower.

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
}
_CACHE_SIZE = 8
_SOLVERS: OrderedDict = OrderedDict()


def _build_solver(N: int, n_cones: int, n_rows: int, periodic: bool, n_rates: int = 0,
                  rest_start: bool = False, rest_end: bool = False):
    """The IPOPT solver of one problem structure (see the module docstring).

    ``n_rates > 0`` adds the constraints between stages (:class:`~slipplan.slipmodel.
    RateConstraints`): ``|q_i - q_{i-1}| <= bound tau_i`` with ``tau_i`` the time between
    the stages' midpoints, written with ``c``, and then ``c_i^2 = x_i`` (an equality:
    with ``c`` only bounded by ``sqrt(x)``, lowering c would lengthen tau and loosen the
    constraint without the profile becoming any slower). That problem is no longer
    convex; it is started from the jerk-free optimum.
    """
    import casadi as ca

    x = ca.SX.sym("x", N + 1)  # squared speeds
    u = ca.SX.sym("u", N)  # stage accelerations
    c = ca.SX.sym("c", N + 1)  # c_i <= sqrt(x_i): keeps the problem convex
    delta = ca.SX.sym("delta", N)
    cone = ca.SX.sym("cone", N, 8 * n_cones)
    row = ca.SX.sym("row", N, 4 * n_rows)
    x0 = x[:-1]
    x1 = x[1:]
    g = [x1 - x0 - 2 * delta * u]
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
    n_rate_g = 0
    if n_rates:
        half = delta / (c[:-1] + c[1:])  # half of each stage's time
        xm = 0.5 * (x0 + x1)
        for j in range(n_rates):
            q = rate[:, 2 * j] * u + rate[:, 2 * j + 1] * xm  # already divided by the bound
            diffs = [q[1:] - q[:-1]]
            taus = [half[:-1] + half[1:]]
            if periodic:
                diffs.append(q[0] - q[N - 1])
                taus.append(half[N - 1] + half[0])
            if rest_start and not periodic:
                diffs.append(q[0])
                taus.append(half[0])
            if rest_end and not periodic:
                diffs.append(-q[N - 1])
                taus.append(half[N - 1])
            dq, tau = ca.vertcat(*diffs), ca.vertcat(*taus)
            g += [dq - tau, -dq - tau]
            n_rate_g += 2 * dq.shape[0]
    f = ca.sum1(2 * delta / (c[:-1] + c[1:]))
    nlp = {
        "x": ca.vertcat(x, u, c),
        "p": ca.vertcat(delta, ca.vec(cone), ca.vec(row), ca.vec(rate)),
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
        [np.zeros(N), np.ones(n_cone_g), np.ones(n_row_g), np.zeros(N + 1), np.zeros(n_per),
         np.zeros(n_rate_g)]
    )
    return solver, lbg, ubg


def _solver(N: int, n_cones: int, n_rows: int, periodic: bool, n_rates: int = 0,
            rest_start: bool = False, rest_end: bool = False):
    key = (N, n_cones, n_rows, periodic, n_rates, rest_start, rest_end)
    if key in _SOLVERS:
        _SOLVERS.move_to_end(key)
        return _SOLVERS[key], True
    built = _build_solver(*key)
    _SOLVERS[key] = built
    if len(_SOLVERS) > _CACHE_SIZE:
        _SOLVERS.popitem(last=False)
    return built, False


def _parameters(disc: Discretisation) -> np.ndarray:
    N = disc.n_stages
    st, en = disc.start, disc.end
    n_cones = len(st.cone_radius)
    n_rows = len(st.row_bound)
    cone = np.empty((N, 8 * n_cones))
    for j in range(n_cones):
        r = st.cone_radius[j]
        cone[:, 8 * j + 0 : 8 * j + 2] = st.cone_accel_coef[:-1, j] / r
        cone[:, 8 * j + 2 : 8 * j + 4] = st.cone_v2_coef[:-1, j] / r
        cone[:, 8 * j + 4 : 8 * j + 6] = en.cone_accel_coef[1:, j] / r
        cone[:, 8 * j + 6 : 8 * j + 8] = en.cone_v2_coef[1:, j] / r
    row = np.empty((N, 4 * n_rows))
    for j in range(n_rows):
        gam = st.row_bound[j]
        row[:, 4 * j + 0] = st.row_accel_coef[:-1, j] / gam
        row[:, 4 * j + 1] = st.row_v2_coef[:-1, j] / gam
        row[:, 4 * j + 2] = en.row_accel_coef[1:, j] / gam
        row[:, 4 * j + 3] = en.row_v2_coef[1:, j] / gam
    rates = disc.rates
    n_rates = 0 if rates is None else rates.n_rows
    rate = np.empty((N, 2 * n_rates))
    for j in range(n_rates):
        rate[:, 2 * j] = rates.accel_coef[:, j] / rates.bound[j]
        rate[:, 2 * j + 1] = rates.v2_coef[:, j] / rates.bound[j]
    # casadi's vec() stacks columns (column-major)
    return np.concatenate([disc.deltas, cone.ravel(order="F"), row.ravel(order="F"),
                           rate.ravel(order="F")])


def initial_profile(
    disc: Discretisation, v2_start: float, v2_end: float, periodic: bool
) -> np.ndarray:
    """A start point for IPOPT: speeds below the maximum-velocity curve, slope-limited.

    ``0.8`` of the maximum-velocity curve, ramped down to the end speeds and to every
    forced stop, and everywhere limited to a path acceleration of magnitude ``a0`` (a
    fraction of the smallest friction budget): a profile whose u are small is close to
    feasible where the curve has narrow dips. Measured on the benchmark problem (sine
    course, two objects, 1000 stages) this halves IPOPT's iterations (89 to 40).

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
    a0 = 0.3 * float(np.min(disc.start.cone_radius)) if len(disc.start.cone_radius) else 1.0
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
    x = np.minimum(np.minimum.accumulate(x - ramp) + ramp,
                   np.minimum.accumulate((x + ramp)[::-1])[::-1] - ramp)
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
    (solver, lbg, ubg), reused = _solver(N, n_cones, n_rows, periodic, n_rates,
                                         rest_start and n_rates > 0, rest_end and n_rates > 0)
    t_nlp = time.perf_counter()
    p = _parameters(disc)
    ub_x = disc.v2_upper.copy()
    lb_x = np.zeros(N + 1)
    if not periodic:
        lb_x[0] = ub_x[0] = v2_start
        lb_x[-1] = ub_x[-1] = v2_end
    # |u_i| <= (ub_i + ub_{i+1}) / (2 Delta_i) holds for every profile within the speed
    # bounds, so it cuts nothing; as a bound it gives IPOPT's barrier curvature in u,
    # which otherwise has none, and saves inertia corrections (40 -> 31 iterations on
    # the benchmark problem).
    u_cap = (ub_x[:-1] + ub_x[1:]) / (2 * disc.deltas)
    lbz = np.concatenate([lb_x, -u_cap, np.zeros(N + 1)])
    ubz = np.concatenate([ub_x, u_cap, np.sqrt(ub_x)])
    args: dict = {}
    if warm_start is not None:
        v0 = np.asarray(warm_start.speed_at(disc.s), dtype=float)
        lam = warm_start.solution.warm_data if warm_start.backend == "casadi" else None
        if (
            lam is not None
            and len(warm_start.s) == len(disc.s)
            and np.allclose(warm_start.s, disc.s)
        ):
            args["lam_x0"], args["lam_g0"] = lam
    elif start_v2 is not None:
        v0 = np.sqrt(np.maximum(start_v2, 0.0))
    else:
        v0 = initial_profile(disc, v2_start or 0.0, v2_end or 0.0, periodic)
    x_init = np.clip(v0**2, lb_x, ub_x)
    u_init = np.diff(x_init) / (2 * disc.deltas)
    c_init = np.sqrt(x_init)
    t1 = time.perf_counter()
    sol = solver(
        x0=np.concatenate([x_init, u_init, c_init]), p=p, lbx=lbz, ubx=ubz, lbg=lbg, ubg=ubg, **args
    )
    t2 = time.perf_counter()
    stats = solver.stats()
    status = stats.get("return_status", "unknown")
    z = np.asarray(sol["x"]).ravel()
    x = np.maximum(z[: N + 1], 0.0)
    u = np.diff(x) / (2 * disc.deltas)
    info = {
        "build_time": t1 - t0,
        "solve_time": t2 - t1,
        "return_status": status,
        "iterations": stats.get("iter_count"),
        "solver_reused": reused,
        "timings": {"nlp_setup": t_nlp - t0, "parameters": t1 - t_nlp, "ipopt_solve": t2 - t1},
        "casadi_multipliers": (np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel()),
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
            helper = next((BACKENDS[n] for n in BACKENDS
                           if BACKENDS[n].exact and n != self.name), None)
            if helper is None:
                start_v2 = solve_casadi(free, v2_start=v2_start, v2_end=v2_end,
                                        periodic=periodic)[0]
            else:
                start_v2 = helper().solve(free, v2_start=v2_start, v2_end=v2_end,
                                          periodic=periodic, options=helper.Options()).v2
        t_free = time.perf_counter() - t0
        x, _, info = solve_casadi(
            disc, v2_start=v2_start, v2_end=v2_end, periodic=periodic, warm_start=warm_start,
            start_v2=start_v2,
        )
        if start_v2 is not None:
            info["build_time"] += t_free
            info["timings"] = {"jerk_free_start": t_free, **info["timings"]}
        status = info["return_status"]
        return Solution(
            v2=x, build_time=info["build_time"], solve_time=info["solve_time"],
            timings=info["timings"], iterations=info["iterations"],
            status="acceptable" if status == "Solved_To_Acceptable_Level" else "optimal",
            periodic_v2=float(x[0]) if periodic else None,
            warm_data=info["casadi_multipliers"],
        )
