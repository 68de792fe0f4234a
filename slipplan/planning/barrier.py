"""A primal log-barrier Newton method on the squared speeds, for constraints between stages.

The discretised problem (:mod:`.discretisation`) in the squared speeds ``x_i = v_i^2``
alone, with ``u_i = (x_{i+1} - x_i) / (2 Delta_i)`` linear in them:

    minimise  T(x) = sum_i 2 Delta_i / (sqrt(x_i) + sqrt(x_{i+1}))
    subject to, for every stage i:
      cones  |P_k x_i + Q_k x_{i+1}| <= 1      (each friction/tipping circle at each
                                               stage end, scaled by its radius)
      rows   |p_k x_i + q_k x_{i+1}| <= 1      (wheel accelerations, rotation, ...)
      bounds 0 < x_i < v2_upper_i              (points that are not fixed)
      rates  |y_i| <= tau_i                    (constraints between stages: jerk)

with ``y_i = (q_i - q_{i-1}) / J`` linear in ``x_{i-1}, x_i, x_{i+1}`` and ``tau_i`` the
time between the midpoints of stages i-1 and i (:class:`~slipplan.slipmodel.
RateConstraints`). Every cone, row and bound couples at most two neighbouring points and
every rate three, so the Hessian of the barrier function

    phi_t(x) = t T(x) - sum log(slack)

is banded with two sub-diagonals: a Newton step is one banded LDL^T solve, O(N).

**Convexity.** T is convex (``1/(sqrt(a) + sqrt(b))``: one over a concave positive
function), the cones and rows are convex, so without rates the problem is convex. A
rate constraint ``tau_i - |y_i| >= 0`` has ``tau_i`` convex: its slack is not concave,
the problem is not convex, and the barrier's exact Hessian ``H + C`` can be indefinite
(``C``: the ``-Hess(tau) / h`` terms, negative semidefinite). Where it is, the Newton
step uses ``H`` alone, the Hessian of the barrier with every ``tau`` replaced by its
tangent (the convex-concave procedure's model: positive definite), so every step
descends and the method converges to a local optimum, as IPOPT does on the same
problem; the tests compare the two.

**The jerk-limited solve** (:func:`solve_jerk_limited`, the native backend's jerk path).
Which local optimum depends on the start. A strictly feasible start, the jerk-free
optimum scaled until its rates fit (:func:`feasible_start`: the scale is
``(J / j_max)^(2/3)``, about 0.02 on waiter_tray, whose jerk-free profile has rate
spikes of 300 J at its switches), and a first centring at a small t forget the
jerk-free profile's shape: on waiter_tray (max_jerk 2) that ends 0.14 % slower than
IPOPT, which starts at the jerk-free optimum itself. So this solve is *elastic*: it
starts at the jerk-free optimum scaled by :data:`START_SCALE` (strictly inside its
cones, rows and bounds; its rates far outside), every rate constraint gains a slack
``|y_i| <= tau_i + s_i``, ``s_i > 0``, priced at :data:`RHO` seconds per second in the
objective (an exact penalty: above the rates' multipliers the slacks vanish at the
optimum) from the first centring, and the first t is ``m / (START_GAP T)`` (the
barrier's gap ``m / t`` equal to the start's traversal time).
Each slack couples only to its own three points, so it is eliminated from the Newton
system by its Schur complement (a rank-one update of a 3 x 3 block): the Hessian stays
banded. The slacks left at the end (below :data:`SLACK_TOL` of their time, or the
solve raises :class:`SolverError` and the backend falls back to CasADi) are removed by
scaling the profile, which keeps every other constraint strict. Measured on every
case of ``benchmarks/bench_jerk.py``'s sweep (every bundled problem that is not a
periodic lap, path-jerk limits 0.5-8, wheel-jerk limits 1-3): IPOPT's optimum within
2e-7 (relative; native at most 6e-8 slower) wherever the plan's check accepts IPOPT's
profile; on waiter_tray at max_jerk 0.5 (jerk-free rates 1600 times the limit) and 2
it refuses it (jerk 0.012-0.016 % over the limit). A
solve that does not converge is stopped early: a centring that takes
:data:`MAX_NEWTON` Newton steps (:data:`FIRST_NEWTON` at the first barrier parameter)
ends it, and :data:`MAX_STEPS` bounds the total.

**Why the first centring stalled, and the step rule.** The first centring starts far
from the central path (the start's rate slacks are up to 1600 times their time, the
Newton decrement 1e9-1e13). Its damped steps are cut at the nearest cone, and steps
that went 0.99 of the way there left friction circles' slacks ``h = 1 - |e|^2`` at
1e-10 to 1e-14 within a few dozen steps. A primal barrier then weights such a cone's
Hessian with ``1 / h^2`` and ``1 / h`` (its curvature ``2 P'P / h`` in every
direction), as if its multiplier were ``1 / h``: the Newton step can only slide along
the circle by ``sqrt(2 h)`` (the circle's curvature takes back in ``h`` what the
step's linear part gives), each full step lowers ``Phi_t`` by the same few units, and
the centring needs thousands of steps (measured on waiter_tray at max_jerk 0.5: the
decrement at 6 for 170 full steps, then the 300-step cap and the fallback; the same
crawl made the first barrier parameter and the slacks' price sensitive choices). Two
changes remove it. A step goes at most :data:`TO_BOUNDARY` = 0.6 of the way to a cone,
row or bound, so that no slack collapses in a few steps; and the cones carry
multipliers ``z`` of their own, stepped by Newton's method on ``z h = 1`` with their
own step length and kept within a factor :data:`KAPPA` of ``1 / h``
(:func:`.jerk_kernel.cone_duals`, IPOPT's rules: Wachter and Biegler 2006), whose
Hessian terms use ``z / h`` and ``z``: the primal-dual Hessian, positive definite as
the primal one is, on the same band. The gradient, the line search on ``Phi_t`` and
the decrement stay the primal barrier's (``Phi_t`` is the merit function, the
direction a descent one). Rows, bounds and rates are linear or not convex and keep the
primal weights. Measured on bench_jerk's sweep (30 cases) and on waiter_tray at
max_jerk 0.5 on grids of 80-1500 points: everything converges with the fraction 0.5-0.7
(the sweep alone also with 0.9 and 0.99; 0.3 loses a sweep case, 0.9 and above lose
the grids of 80-120 points), START_GAP 0.3-3 and KAPPA 1e6-1e10, at 0.5 also with the
slacks' price raised to RHO from 1 s/s per centring (the default prices them at RHO
from the start). With the primal weights (KAPPA = 0) the grids converge but the sweep
loses waiter_tray at max_jerk 2, and at fractions 0.3 or 0.7 two cases.

**Numerics.** Every slack is formed without cancellation: a cone's ``P x_i + Q
x_{i+1}`` (``P ~ -Q ~ 1/(2 Delta)``) as ``(P + Q) x_i + Q (x_{i+1} - x_i)``, where the
difference of neighbours is exact, else an active cone's slack is rounding (1e-14). The
line search compares ``Phi_t`` changes formed from exact differences and checks every
slack afresh at the trial point (:mod:`.jerk_kernel`). Near the optimum a run of
active rates makes ``H`` rank-one-dominated beyond double precision; tiny pivots are
then replaced by huge ones (Wright's modified Cholesky), and a centring also ends when
a full step no longer lowers the Newton decrement below rounding's floor.

**Start (plain mode).** A strictly feasible point: the jerk-free optimum scaled by
``lambda < 1``. Cones and rows are homogeneous in (u, x), so scaling makes them strict;
the rates scale as ``lambda^(3/2)`` (u by lambda, the stage times by
``lambda^(-1/2)``), so lambda is chosen to bring every rate under its limit. This
needs the ends at rest (or a periodic lap, which this module does not take: its cyclic
coupling is not banded); the caller falls back to a general solver otherwise.

**Stopping.** t grows by :data:`T_GROWTH` per centring until ``m / t`` is below
``gap`` times the traversal time; each centring runs Newton steps with a backtracking
line search on ``phi_t`` until the Newton decrement is below :data:`NEWTON_TOL`. The
inner loops run compiled (numba, :mod:`.jerk_kernel`): the plan at 1000 stages of the
benchmark problem takes 75 Newton steps and about 37 ms of CPU.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slipplan.errors import SolverError
from slipplan.planning.discretisation import Discretisation

__all__ = [
    "solve_barrier",
    "solve_jerk_limited",
    "BarrierResult",
    "JerkResult",
    "feasible_start",
    "elastic_slack",
    "point_times",
    "traversal",
    "T_GROWTH",
    "NEWTON_TOL",
]

#: Factor by which the barrier parameter grows from one centring to the next.
T_GROWTH = 20.0
#: A centring stops when half the squared Newton decrement is below this.
NEWTON_TOL = 1e-7
#: Newton steps per centring, at most; a centring that needs more stops the solve
#: (the caller falls back). A centring cut short leaves the next one off the central
#: path: on waiter_tray (max_jerk 2) going on after a cap of 80 cost 400 steps and a
#: +0.0008 % optimum (measured with the primal barrier). Every case of bench_jerk's
#: sweep (max_jerk 0.5-8, max_wheel_jerk 1-3) needs at most 161 in one centring.
MAX_NEWTON = 300
#: Newton steps per centring at the first barrier parameter, at most: these start at
#: the elastic start, far off the central path. On delivery_box_bottle at max_jerk 0.5
#: (its corner blended by clothoids, whose ends add jerk-free rate spikes of up to 2200
#: times the limit to the graded rest ends' 3100) the first centring takes 306 steps,
#: the later ones 7-11.
FIRST_NEWTON = 600
#: Armijo fraction of the line search.
ARMIJO = 0.25
#: Newton steps in all, at most (the sweep's cases need 65-201): bounds the time a
#: solve that does not converge costs before the caller falls back.
MAX_STEPS = 1000
#: Fraction of the distance to the nearest cone, row or bound a step may go: at most
#: 0.6, so that the far-off first centring cannot drive a slack to rounding level in a
#: few steps (module docstring; 0.5-0.7 measured equally robust, 0.99 lost the coarse
#: grids, 0.3 a sweep case).
TO_BOUNDARY = 0.6
#: The cones' multipliers stay within this factor of ``1 / h`` (IPOPT's kappa_Sigma;
#: 0 gives the primal barrier's weights, which lose waiter_tray at max_jerk 2). 1e6
#: takes the same steps on the sweep.
KAPPA = 1e10
#: Relative gap ``m / (t T)`` within which a point where rounding stopped the method
#: is still returned.
ACCEPT_GAP = 1e-5


@dataclass(frozen=True)
class BarrierResult:
    """What :func:`solve_barrier` returns.

    Attributes
    ----------
    v2 : ndarray, shape (N+1,)
        Squared speeds, (m/s)^2.
    newton_steps : int
    gap : float
        The final ``m / t``, s (a bound on the distance to the optimum for a convex
        problem).
    """

    v2: np.ndarray
    newton_steps: int
    gap: float
    convex_steps: int = 0


class _Terms:
    """The constraint data of a discretisation as stacked arrays (built once)."""

    def __init__(self, disc: Discretisation, fixed: np.ndarray):
        st, en = disc.start, disc.end
        D = disc.deltas
        k = (0.5 / D)[:, None]
        P, Q = [], []
        for j in range(len(st.cone_radius)):
            r = st.cone_radius[j]
            A0, B0 = st.cone_accel_coef[:-1, j] / r, st.cone_v2_coef[:-1, j] / r
            A1, B1 = en.cone_accel_coef[1:, j] / r, en.cone_v2_coef[1:, j] / r
            P += [B0 - A0 * k, -A1 * k]
            Q += [A0 * k, A1 * k + B1]
        n = len(D)
        self.P = np.array(P) if P else np.zeros((0, n, 2))
        self.Q = np.array(Q) if Q else np.zeros((0, n, 2))
        self.PP = np.sum(self.P * self.P, axis=-1)
        self.PQ = np.sum(self.P * self.Q, axis=-1)
        self.QQ = np.sum(self.Q * self.Q, axis=-1)
        p, q = [], []
        for j in range(len(st.row_bound)):
            g = st.row_bound[j]
            a0, b0 = st.row_accel_coef[:-1, j] / g, st.row_v2_coef[:-1, j] / g
            a1, b1 = en.row_accel_coef[1:, j] / g, en.row_v2_coef[1:, j] / g
            p += [b0 - a0 * k[:, 0], -a1 * k[:, 0]]
            q += [a0 * k[:, 0], a1 * k[:, 0] + b1]
        self.p = np.array(p) if p else np.zeros((0, n))
        self.q = np.array(q) if q else np.zeros((0, n))
        # rates: q_k = a_k x_k + b_k x_{k+1} (already divided by the limit)
        rates = disc.rates
        if rates is None:
            self.ra = self.rb = np.zeros((0, n))
        else:
            al = rates.accel_coef.T / rates.bound[:, None]
            be = rates.v2_coef.T / rates.bound[:, None]
            self.ra = be / 2 - al * k[:, 0]
            self.rb = be / 2 + al * k[:, 0]
        if rates is None or rates.point_scale is None:
            self.rw = np.ones((len(self.ra), n + 1))
        else:
            self.rw = np.asarray(rates.point_scale, dtype=float).T
        self.D = D
        self.fixed = fixed
        self.ub = disc.v2_upper
        # number of slacks (the barrier's duality-gap bound is m / t)
        self.m = (len(P) + 2 * len(p)) * n + 2 * int((~fixed).sum()) + 2 * len(self.ra) * (n + 1)

    def kernel_args(self, rest_start: bool, rest_end: bool) -> tuple:
        """The constraint data as :mod:`.jerk_kernel` takes it (its module docstring).

        One tuple ``(P, Q, PS, p, q, ps, ra, rb, rs, rw, D, free, ub, rest_start,
        rest_end)`` of C-contiguous float arrays (one numba specialisation), with the
        sums ``PS = P + Q`` (and ``ps``, ``rs``): the values are formed as ``(P + Q)
        x_a + Q (x_b - x_a)``, where ``x_b - x_a`` is exact for neighbours (Sterbenz)
        and ``P x_a + Q x_b`` with ``P ~ -Q ~ 1 / (2 Delta)`` would lose 1e-14 to
        cancellation, which is an active cone's whole slack.
        """
        arrays = (
            self.P,
            self.Q,
            self.P + self.Q,
            self.p,
            self.q,
            self.p + self.q,
            self.ra,
            self.rb,
            self.ra + self.rb,
            self.rw,
            self.D,
        )
        return (
            *(np.ascontiguousarray(a, dtype=float) for a in arrays),
            np.ascontiguousarray(~self.fixed),
            np.ascontiguousarray(self.ub, dtype=float),
            rest_start,
            rest_end,
        )


def feasible_start(
    disc: Discretisation, v2_free: np.ndarray, rate_values: np.ndarray, margin: float = 0.9
) -> np.ndarray:
    """The jerk-free optimum scaled to be strictly feasible (see the module docstring).

    Parameters
    ----------
    disc : Discretisation
    v2_free : ndarray
        The jerk-free optimum's squared speeds, (m/s)^2.
    rate_values : ndarray, shape (N+1, n_rates)
        Its rates (:func:`slipplan.slipmodel.rate_values`).
    margin : float
        The largest scale, and the fraction of the rate limits the start uses.
    """
    util = float(np.max(np.abs(rate_values) / disc.rates.bound)) if rate_values.size else 0.0
    lam = margin if util <= 0 else min(margin, (margin / util) ** (2.0 / 3.0))
    return lam * np.asarray(v2_free, dtype=float)


def point_times(disc: Discretisation, v2: np.ndarray) -> np.ndarray:
    """The time of each rate constraint: ``tau_i`` at every grid point, s.

    ``half_{i-1} + half_i`` inside, ``half_0`` and ``half_{N-1}`` at the (rest) ends.
    """
    v = np.sqrt(np.maximum(v2, 0.0))
    half = disc.deltas / (v[:-1] + v[1:])
    tau = np.empty(len(v))
    tau[1:-1] = half[:-1] + half[1:]
    tau[0], tau[-1] = half[0], half[-1]
    return tau


def solve_barrier(
    disc: Discretisation,
    v2_start: float,
    v2_end: float,
    v2_init: np.ndarray,
    gap: float = 1e-7,
    *,
    start_gap: float = 1.0,
    rho: float = 0.0,
    slack: np.ndarray | None = None,
    accept_gap: float = ACCEPT_GAP,
    trace: np.ndarray | None = None,
    rho_start: float | None = None,
    rho_growth: float = 10.0,
) -> BarrierResult:
    """Minimise the traversal time from a strictly feasible start (module docstring).

    Parameters
    ----------
    disc : Discretisation
        An open course (not a periodic lap).
    v2_start, v2_end : float
        Squared end speeds, (m/s)^2; constraints between stages need both 0.
    v2_init : ndarray, shape (N+1,)
        A strictly feasible start (:func:`feasible_start`), or with ``rho > 0`` one
        that is strictly feasible for all but the rates.
    gap : float
        Stop when ``m / t`` is below ``gap`` times the traversal time.
    start_gap : float
        The first barrier parameter is ``m / (start_gap T(v2_init))``, 1/s: a small
        ``start_gap`` keeps the first centring close to a good start.
    rho : float
        Elastic mode when positive: every rate constraint ``|y_i| <= tau_i + s_i`` gets a
        slack ``s_i > 0`` (s) charged ``rho`` seconds per second of slack.
    slack : ndarray, shape (n_rates, N+1), optional
        The slacks' start (strictly inside), s; updated in place. Needed with ``rho``.
    accept_gap : float
        When rounding stops the method (no progress in a line search, or a Newton
        system that does not factorise), the last centred point is returned if its
        ``m / t`` is within this fraction of its traversal time.
    trace : ndarray, shape (n, 5), optional
        Receives (t, decrement, step length, direction kind, price) of the first n
        Newton steps, for diagnosis.
    rho_start, rho_growth : float, optional
        Raise the slacks' price from ``rho_start`` by ``rho_growth`` per centring at the
        first barrier parameter, up to ``rho``, before t grows (default: ``rho`` from
        the first centring, as :func:`solve_jerk_limited` prices them).

    Raises
    ------
    SolverError
        If the start is not strictly feasible or the method stops before
        ``accept_gap``.
    """
    from slipplan.planning import jerk_kernel as jk

    fixed = disc.v2_upper <= 0.0
    fixed[0] = fixed[-1] = True
    x = np.array(v2_init, dtype=float)
    x[fixed] = 0.0
    x[0], x[-1] = v2_start, v2_end
    rest_start, rest_end = v2_start == 0.0, v2_end == 0.0
    terms = _Terms(disc, fixed)
    args = terms.kernel_args(rest_start, rest_end)
    n_rates = len(terms.ra)
    if rho > 0.0:
        if slack is None:
            raise ValueError("the elastic mode needs a start for the slacks")
        elastic = np.ascontiguousarray(slack, dtype=float)
        m = terms.m + n_rates * (len(x) - (0 if rest_start else 1) - (0 if rest_end else 1))
    else:
        elastic = np.zeros((n_rates, len(x)))
        m = terms.m
    zero = np.zeros_like(x)
    if not math.isfinite(
        jk.phi_change(x, zero, 0.0, 1.0, *args, rho, elastic, np.zeros_like(elastic))
    ):
        raise SolverError("the barrier method's start point is not strictly feasible")
    T = traversal(disc, x)
    stats = np.zeros(7)
    x_done = x.copy()
    status = jk.barrier_run(
        x,
        x_done,
        m / (start_gap * T),
        T_GROWTH,
        float(m),
        gap,
        NEWTON_TOL,
        MAX_NEWTON,
        FIRST_NEWTON,
        MAX_STEPS,
        ARMIJO,
        TO_BOUNDARY,
        args,
        rho,
        rho if rho_start is None else rho_start,
        rho_growth,
        elastic,
        stats,
        np.zeros((0, 5)) if trace is None else trace,
        KAPPA,
    )
    if slack is not None and elastic is not slack:
        slack[...] = elastic
    t_done = float(stats[6])
    if status != jk.OK:
        if not (t_done > 0 and m / t_done <= accept_gap * traversal(disc, x_done)):
            what = {
                jk.NO_PROGRESS: "its line search made no progress",
                jk.NOT_FACTORISED: "its Newton system is singular",
                jk.MAX_STEPS_REACHED: f"it took more than {MAX_STEPS} Newton steps",
                jk.CENTRING_STALLED: "a centring took more than "
                f"{MAX_NEWTON if t_done else FIRST_NEWTON} Newton steps",
            }
            raise SolverError(
                f"the jerk-limited barrier method did not converge: {what[status]} (after "
                f"{int(stats[0])} Newton steps, last centred gap "
                f"{m / t_done if t_done else math.inf:.3g} s)"
            )
        # rounding stopped it (an active constraint's slack is a difference of nearly
        # equal numbers): the last centred point is within accept_gap
        x, t_final = x_done, t_done
    else:
        t_final = float(stats[1])
    return BarrierResult(
        v2=x, newton_steps=int(stats[0]), gap=m / t_final, convex_steps=int(stats[2])
    )


def traversal(disc: Discretisation, v2: np.ndarray) -> float:
    """Traversal time of squared speeds v2 on the grid, s."""
    v = np.sqrt(np.maximum(v2, 0.0))
    return float(np.sum(2.0 * disc.deltas / (v[:-1] + v[1:])))


#: The elastic start: the jerk-free optimum scaled by START_SCALE (strictly inside its
#: cones), each rate's slack its excess plus SLACK_MARGIN of its time.
START_SCALE = 0.95
SLACK_MARGIN = 0.1
#: Price of a second of rate slack, s/s: above the rates' multipliers (exact penalty),
#: measured 1e2-1e4 all reach the same optimum on the bundled problems.
RHO = 1e3
#: First barrier parameter of the jerk-limited solve, as ``m / (START_GAP T)``: 1 makes
#: the first gap bound ``m / t`` the start's traversal time. Measured on bench_jerk's
#: sweep and the grids of the module docstring: 0.3 and 3 converge as 1 does (9 % more
#: and 2 % fewer Newton steps on the sweep). The primal barrier needed 0.1 (its crawl
#: along nearly active cones lost 0.03 and 0.3-1 on waiter_tray) and a price ramp.
START_GAP = 1.0
#: Relative gap m / (t T) at which the jerk-limited solve stops.
JERK_GAP = 1e-6
#: Largest slack, as a fraction of its time, for which the elastic solution counts as
#: converged (it is then scaled into the limits, which costs that fraction).
SLACK_TOL = 1e-6


@dataclass(frozen=True)
class JerkResult:
    """What :func:`solve_jerk_limited` returns.

    Attributes
    ----------
    v2 : ndarray, shape (N+1,)
        Squared speeds within every limit, (m/s)^2.
    newton_steps : int
    gap : float
        The final ``m / t``, s.
    slack : float
        The largest elastic slack before the final scaling, as a fraction of its time.
    scale : float
        The factor the elastic solution was scaled by to bring every rate within its
        bound (``1 - scale`` is at most about ``slack``).
    """

    v2: np.ndarray
    newton_steps: int
    gap: float
    slack: float
    scale: float


def solve_jerk_limited(
    disc: Discretisation, v2_free: np.ndarray, gap: float = JERK_GAP
) -> JerkResult:
    """The jerk-limited optimum of a rest-to-rest course from its jerk-free optimum.

    An elastic barrier solve (:func:`solve_barrier` with ``rho``): it starts at the
    jerk-free optimum scaled by :data:`START_SCALE`, whose rates may exceed their bounds
    many times over, with a slack on every rate constraint that the objective prices at
    :data:`RHO`; the slacks vanish as the solve converges (an exact penalty) and the
    profile stays in the basin of the jerk-free optimum, as IPOPT's does from the same
    start. The rates left above their bounds by the slacks (at most :data:`SLACK_TOL`
    of their time) are then removed by scaling the profile (rates scale as
    ``lambda^(3/2)``, the other constraints stay strict).

    Parameters
    ----------
    disc : Discretisation
        An open course with rate constraints, at rest at both ends.
    v2_free : ndarray, shape (N+1,)
        The jerk-free optimum, (m/s)^2.
    gap : float
        Stop when ``m / t`` is below this fraction of the traversal time.

    Raises
    ------
    SolverError
        If the solve does not converge or leaves a slack above :data:`SLACK_TOL`.
    """
    rates = disc.rates
    x0 = START_SCALE * np.asarray(v2_free, dtype=float)
    slack = elastic_slack(disc, x0)
    result = solve_barrier(disc, 0.0, 0.0, x0, gap, start_gap=START_GAP, rho=RHO, slack=slack)
    x = result.v2
    worst = float(np.max(slack / point_times(disc, x)))
    if worst > SLACK_TOL:
        raise SolverError(
            f"the jerk-limited barrier method left a rate {worst:.2g} of its time above its bound"
        )
    over = float(np.max(np.abs(_rates(disc, x)) / rates.bound))
    lam = min(1.0, over ** (-2.0 / 3.0) * (1.0 - 1e-12))
    return JerkResult(
        v2=lam * x, newton_steps=result.newton_steps, gap=result.gap, slack=worst, scale=lam
    )


def elastic_slack(disc: Discretisation, v2: np.ndarray, margin: float = SLACK_MARGIN) -> np.ndarray:
    """The elastic start's slacks at a rest-to-rest profile: each rate's excess plus margin.

    Parameters
    ----------
    disc : Discretisation
        With rate constraints.
    v2 : ndarray, shape (N+1,)
        Squared speeds, (m/s)^2.
    margin : float
        Added to each excess, as a fraction of the rate constraint's time.

    Returns
    -------
    ndarray, shape (n_rates, N+1)
        ``tau_i (max(|y_i| / bound - 1, 0) + margin)``, s, C-contiguous.
    """
    tau = point_times(disc, v2)
    util = np.abs(_rates(disc, v2)) / disc.rates.bound
    return np.ascontiguousarray((tau[:, None] * (np.maximum(util - 1.0, 0.0) + margin)).T)


def _rates(disc: Discretisation, v2: np.ndarray) -> np.ndarray:
    """The rates of a rest-to-rest profile at every grid point (N+1, n_rates)."""
    from slipplan import slipmodel as sm

    u = np.diff(v2) / (2.0 * disc.deltas)
    return sm.rate_values(
        disc.rates, u, v2, disc.deltas, rest_start=True, rest_end=True, periodic=False
    )
