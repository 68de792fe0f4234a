r"""The exact optimum of the discretised problem where the greedy step is not optimal.

TOPP-RA's greedy profile (:mod:`.native_kernel`) is the optimum of the discretised
problem when the stage sets have the lattice property; where they do not, this module
certifies how far from the optimum it is and, when that is more than asked for,
solves the problem itself. Both steps rest on the problem being convex.

The problem
-----------
In the squared speeds ``x = (x_0, ..., x_N)`` alone (``u_i = (x_{i+1} - x_i) / (2
Delta_i)``), minimise the traversal time

    T(x) = sum_i 2 Delta_i / (sqrt(x_i) + sqrt(x_{i+1}))

(``1 / (sqrt a + sqrt b)`` is convex: ``1/t`` is convex and decreasing, ``sqrt a +
sqrt b`` concave) subject to, for every stage i and every constraint k of it (cones
and rows at both stage ends, :mod:`.discretisation`),

    h_ik(x) = 1 - |P_ik x_i + Q_ik x_{i+1}|^2 >= 0,

a unit ball after dividing by the radius (a row is a cone whose second component is
zero), and ``0 <= x_i <= v2_upper_i``, with ``x_0`` and ``x_N`` fixed (or ``x_0 =
x_N`` for a periodic lap) and ``x_i = 0`` at the stops. Every constraint couples only
``x_i`` and ``x_{i+1}``.

A certificate from the envelope (no solve)
------------------------------------------
:func:`.native_kernel.envelope_pass` computes ``z`` with ``y <= z`` for every feasible
profile y: ``z_0`` bounds ``x_0``, and ``z_{i+1}`` is the largest value reachable from
any ``x <= z_i`` in the controllable set, the maximum of a concave function. Since T
decreases in every ``x_i``, ``T(z) <= T(y)`` for every feasible y, so ``T(z)`` is a
lower bound of the optimum, and the greedy profile ``x^g`` (feasible) is within
``T(x^g) / T(z) - 1`` of it. Without lattice conflicts on an open course ``z`` is the
greedy profile itself (gap 0). For a periodic lap, ``z_0`` is the largest seam value
(no feasible lap has a larger one) and the sets are those controllable to ``[0, z_0]``.

The barrier solve (when the envelope's gap is too large)
--------------------------------------------------------
A primal log-barrier method (Boyd and Vandenberghe, Convex Optimization, Sec. 11.3)
on the free ``x_i``: minimise ``Phi_t(x) = t T(x) - sum log h_ik(x) - sum log x_i -
sum log(v2_upper_i - x_i)`` by Newton's method for an increasing ``t``. Every term
couples at most two neighbours, so the Hessian is tridiagonal (cyclic for a periodic
lap) and each Newton step is O(N) (:func:`.native_kernel.solve_tridiagonal`, positive
definite, no pivoting). Steps stay strictly inside the constraints (the largest
feasible step along the Newton direction is the smallest root of a quadratic per
cone) and are backtracked on ``Phi_t``, evaluated as a sum of exactly computed
differences (``t`` reaches 1e10, and ``Phi_t`` itself would lose the decrease to
rounding).

*Start.* The greedy profile lies on the boundary. The constraints are homogeneous in
``(x_i, x_{i+1})`` and ``v2_upper`` is a cap, so ``lambda x^g`` (``lambda < 1``) is
strictly feasible wherever both ends of a stage are free or fixed at 0. Next to a
fixed end speed ``c > 0`` it is strictly feasible if the neighbour stays inside the
interval the fixed end allows it (from ``x_0 = c`` the reachable ``[c + 2 Delta L(c),
c + 2 Delta H(c)]``; before ``x_N = c`` the controllable set ``K_{N-1}``), which
bounds lambda from below; where that interval is a single point the neighbour is
forced and fixed too. A free point where the greedy profile is at rest (it braked to a
stop that a slower profile avoids) is raised to a small value at which its stages stay
strictly feasible. ``1 - lambda`` is ten times the known relative gap (within 1e-4 and
1e-2): a nearly optimal greedy profile starts nearly at the optimum. The first ``t`` is
``0.1 m / (T(x_0) - B)`` with ``B`` the known lower bound (m: the number of barrier
terms), a tenth of the start's own gap, and t grows 32-fold once an iterate is centred
(Newton decrement ``lambda^2 / 2 <= 0.5``). Measured: 15-90 Newton steps (median 33 on
the random problems of ``tests/test_native.py``), 1-7 ms at 1000 stages compiled.

The Newton steps run in the kernel (:func:`.native_kernel.barrier_solve`, compiled or
interpreted like the passes); this module prepares the arrays and the start.

*Certificate.* At any strictly feasible x, with ``lambda_ik = 1 / (t h_ik)`` (and
likewise for the bounds) and ``r = grad Phi_t(x) / t``, convexity of T and of every
``-h`` gives for every feasible y (Lagrangian lower bound, each ``-h`` and T above its
tangent at x)

    T(y) >= T(x) - m / t + r . (y - x) >= T(x) - m / t - sum_i max(r_i (x_i - lo_i),
                                                             r_i (x_i - hi_i)),

with ``[lo_i, hi_i]`` any interval that holds every feasible ``y_i``: the controllable
set capped by the envelope z, widened by the sets' resolution (without the cap, a
point next to a stop whose barrier Hessian is huge keeps a residual that the width of
its whole set would turn into a loose bound). The right-hand side is a rigorous lower bound of
the optimum at any iterate (exact centring is not needed: the residual ``r`` pays for
it), so the method stops as soon as the relative gap to it is below the tolerance;
the profile returned is strictly feasible. The bound is exact up to rounding in the
evaluation of T and of the bounds (relative 1e-15 per term) and the resolution of the
controllable sets (1e-11 relative in x).
"""

from __future__ import annotations

import math
from types import ModuleType

import numpy as np

from slipplan.planning.discretisation import Discretisation

__all__ = [
    "stage_balls",
    "traversal_time",
    "PolishResult",
    "barrier_polish",
    "start_point",
]

#: The start point ``lambda x^g`` has ``lambda = 1 - pull`` (where no fixed end speed
#: bounds it), ``pull = PULL_GAPS`` times the known relative gap, within these limits.
PULL_GAPS = 10.0
PULL_MIN = 1e-4
PULL_MAX = 1e-2
#: Scale of the first t against m / (the known gap).
T0_SCALE = 0.1
#: Relative widening of the controllable sets that bound every feasible x_i.
SET_RTOL = 1e-9
#: Absolute widening, (m/s)^2.
SET_ATOL = 1e-12


def stage_balls(disc: Discretisation) -> tuple[np.ndarray, np.ndarray]:
    """Every constraint of every stage as ``|P x_i + Q x_{i+1}| <= 1``.

    Returns
    -------
    P, Q : ndarray, shape (N, 2 (n_cones + n_rows), 2)
        In 1/(m/s)^2: cones at the stage's start, cones at its end, then rows at the
        start and at the end (second component 0), each divided by its radius or bound.
    """
    st, en = disc.start, disc.end
    w = (0.5 / disc.deltas)[:, None, None]
    r = st.cone_radius[None, :, None]
    a0, b0 = st.cone_accel_coef[:-1] / r, st.cone_v2_coef[:-1] / r
    a1, b1 = en.cone_accel_coef[1:] / r, en.cone_v2_coef[1:] / r
    # a u + b x_i with u = w (x_{i+1} - x_i); a' u + b' x_{i+1} likewise
    P = [b0 - w * a0, -w * a1]
    Q = [w * a0, w * a1 + b1]
    if len(st.row_bound):
        g = st.row_bound[None, :]
        wr = w[:, :, 0]
        al0, be0 = st.row_accel_coef[:-1] / g, st.row_v2_coef[:-1] / g
        al1, be1 = en.row_accel_coef[1:] / g, en.row_v2_coef[1:] / g
        zero = np.zeros_like(al0)
        P += [np.stack([be0 - wr * al0, zero], -1), np.stack([-wr * al1, zero], -1)]
        Q += [np.stack([wr * al0, zero], -1), np.stack([wr * al1 + be1, zero], -1)]
    return np.concatenate(P, axis=1), np.concatenate(Q, axis=1)


def traversal_time(x: np.ndarray, deltas: np.ndarray) -> float:
    """``sum 2 Delta_i / (sqrt x_i + sqrt x_{i+1})``, s (inf if a stage is at rest)."""
    v = np.sqrt(np.maximum(x, 0.0))
    vs = v[:-1] + v[1:]
    if (vs <= 0.0).any():
        return math.inf
    return float((2.0 * deltas / vs).sum())


class PolishResult:
    """What :func:`barrier_polish` found.

    Attributes
    ----------
    x : ndarray, shape (N+1,)
        The best profile found (strictly feasible), (m/s)^2.
    time : float
        Its traversal time ``T(x)``, s.
    lower_bound : float
        A certified lower bound of the optimum, s.
    newton_steps : int
    status : str
        ``"certified"`` (gap below the tolerance), ``"no_start"`` (no strictly feasible
        start point: x is the input) or ``"stalled"`` (Newton steps exhausted or no
        progress).
    """

    def __init__(self, x, time, lower_bound, newton_steps, status):
        self.x = x
        self.time = time
        self.lower_bound = lower_bound
        self.newton_steps = newton_steps
        self.status = status

    @property
    def gap(self) -> float:
        """Relative gap ``time / lower_bound - 1``."""
        return self.time / self.lower_bound - 1.0 if self.lower_bound > 0 else math.inf


def start_point(nk: ModuleType, bands, deltas, x_g, fixed, K, periodic, balls, pull):
    """A strictly feasible start near the greedy profile (module docstring), or None.

    ``balls`` is :func:`stage_balls`' ``(P, Q)``. Returns the start point and the fixed
    mask (possibly with forced neighbours added).
    """
    fixed = fixed.copy()
    N = len(deltas)
    lam = 1.0 - pull
    if not periodic:
        # from x_0 = c > 0: x_1 must stay inside the interval reachable from c
        i = 0
        while i < N and x_g[i] > 0.0 and fixed[i] and not fixed[i + 1]:
            low, _ = nk.reach_interval(bands, deltas, i, float(x_g[i]))
            ratio = low / x_g[i + 1] if x_g[i + 1] > 0 else math.inf
            if ratio < 1.0 - 1e-9:
                lam = max(lam, 0.5 * (1.0 + max(ratio, 0.0)))
                break
            fixed[i + 1] = True  # forced: only one value is reachable
            i += 1
        # before x_N = c > 0: x_{N-1} must stay inside K_{N-1}
        i = N
        while i > 0 and x_g[i] > 0.0 and fixed[i] and not fixed[i - 1]:
            low = K[i - 1, 0]
            ratio = low / x_g[i - 1] if x_g[i - 1] > 0 else math.inf
            if ratio < 1.0 - 1e-9:
                lam = max(lam, 0.5 * (1.0 + max(ratio, 0.0)))
                break
            fixed[i - 1] = True
            i -= 1
    x0 = np.where(fixed, x_g, lam * x_g)
    if periodic:
        x0[-1] = x0[0]
    # A free point where the greedy profile is at rest (it braked to a stop a slower
    # profile would not need): its stages are strictly feasible at 0 (homogeneity), so
    # also at a small enough positive value.
    rest = np.flatnonzero(~fixed & (x0 <= 0.0))
    if periodic:
        rest = rest[rest < N]
    if len(rest):
        P, Q = balls
        eps = np.full(len(rest), 1e-6 * max(float(np.max(x_g)), 1e-12))
        for _ in range(60):
            x0[rest] = eps
            if periodic:
                x0[-1] = x0[0]
            z = P * x0[:-1, None, None] + Q * x0[1:, None, None]
            ok = np.all(np.sum(z * z, -1) < 1.0, axis=1)  # per stage
            bad = ~ok[np.maximum(rest - 1, 0)] | ~ok[np.minimum(rest, N - 1)]
            if periodic:
                bad |= ~ok[np.where(rest == 0, N - 1, rest - 1)]
            if not np.any(bad):
                break
            eps = np.where(bad, 0.25 * eps, eps)
        else:
            return None, fixed
    return x0, fixed


def barrier_polish(
    nk: ModuleType,
    disc: Discretisation,
    bands: np.ndarray,
    x_g: np.ndarray,
    fixed: np.ndarray,
    K_start: np.ndarray,
    box: np.ndarray,
    periodic: bool,
    known_gap: float,
    rtol: float,
) -> PolishResult:
    """Minimise the traversal time from the greedy profile (module docstring).

    Parameters
    ----------
    nk : module
        The kernel module (compiled or interpreted) that runs the Newton steps.
    disc : Discretisation
    bands : ndarray
        The kernel's bands (:func:`.native_kernel.stage_bands`).
    x_g : ndarray, shape (N+1,)
        A feasible profile (the greedy one), (m/s)^2.
    fixed : ndarray of bool, shape (N+1,)
        The values fixed by the problem (end speeds, stops).
    K_start : ndarray, shape (N+1, 2)
        The controllable sets the greedy profile was built on (start point).
    box : ndarray, shape (N+1, 2)
        Intervals that hold every feasible profile, (m/s)^2 (certificate).
    periodic : bool
    known_gap : float
        ``T(x_g)`` minus a known lower bound, s (sets the first t).
    rtol : float
        Relative gap to certify.
    """
    deltas = disc.deltas
    P, Q = stage_balls(disc)
    T_g = traversal_time(x_g, deltas)
    lb = T_g - known_gap
    # pull in by about the known gap: a nearly optimal greedy profile starts nearly there
    pull = min(PULL_MAX, max(PULL_MIN, PULL_GAPS * known_gap / T_g))
    x0, fixed = start_point(nk, bands, deltas, x_g, fixed, K_start, periodic, (P, Q), pull)
    free = ~fixed
    if periodic:
        free[-1] = False  # x_N is x_0
    upper = np.asarray(disc.v2_upper, dtype=float)
    if x0 is None or not nk.barrier_strictly_feasible(P, Q, x0, free, upper, periodic):
        return PolishResult(x_g, T_g, lb, 0, "no_start")
    lo = box[:, 0] * (1.0 - SET_RTOL) - SET_ATOL
    hi = box[:, 1] * (1.0 + SET_RTOL) + SET_ATOL
    # the start's own gap to the known bound sets the first t (pulling the profile in
    # made it slower than the greedy one)
    m = nk.barrier_terms(P, Q, free, upper, periodic)
    t = T0_SCALE * m / max(traversal_time(x0, deltas) - lb, rtol * T_g)
    best_x = np.array(x_g, dtype=float)
    best = np.array([T_g, lb])
    status, steps = nk.barrier_solve(
        P, Q, deltas, x0, free, upper, lo, hi, periodic, float(t), float(rtol), best_x, best
    )
    return PolishResult(
        best_x, float(best[0]), float(best[1]), int(steps),
        "certified" if status == nk.BARRIER_CERTIFIED else "stalled",
    )
