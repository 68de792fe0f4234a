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

is banded with two sub-diagonals: a Newton step is one banded Cholesky solve, O(N).

**Convexity.** T is convex (``1/(sqrt(a) + sqrt(b))``: one over a concave positive
function), the cones and rows are convex, so without rates the problem is convex and
the barrier method's iterates approach its optimum with a gap of at most ``m / t`` (m
slacks). A rate constraint ``tau_i - |y_i| >= 0`` has ``tau_i`` convex: its slack is not
concave, the problem is not convex, and the barrier's Hessian can be indefinite; it is
then regularised (``H + delta I`` until the Cholesky factorisation succeeds), which
gives a descent direction, so the method converges to a local optimum, as IPOPT does on
the same problem; the tests compare the two.

**Start.** A strictly feasible point: the jerk-free optimum scaled by ``lambda < 1``.
Cones and rows are homogeneous in (u, x), so scaling makes them strict; the rates
scale as ``lambda^(3/2)`` (u by lambda, the stage times by ``lambda^(-1/2)``), so lambda
is chosen to bring every rate under its limit. This needs the ends at rest (or a
periodic lap, which this module does not take: its cyclic coupling is not banded); the
caller falls back to a general solver otherwise.

**Stopping.** t grows by :data:`T_GROWTH` per centring until ``m / t`` is below
``gap`` times the traversal time; each centring runs Newton steps with a backtracking
line search on ``phi_t`` until the Newton decrement is below :data:`NEWTON_TOL`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slipplan.errors import SolverError
from slipplan.planning.discretisation import Discretisation

__all__ = ["solve_barrier", "BarrierResult", "feasible_start", "T_GROWTH", "NEWTON_TOL"]

#: Factor by which the barrier parameter grows from one centring to the next.
T_GROWTH = 20.0
#: A centring stops when half the squared Newton decrement is below this.
NEWTON_TOL = 1e-9
#: Newton steps per centring, at most.
MAX_NEWTON = 80
#: Armijo fraction of the line search.
ARMIJO = 0.25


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
        self.D = D
        self.fixed = fixed
        self.ub = disc.v2_upper
        # number of slacks (the barrier's duality-gap bound is m / t)
        self.m = (len(P) + 2 * len(p)) * n + 2 * int((~fixed).sum()) + 2 * len(self.ra) * (n + 1)


def _barrier(x, t, terms: _Terms, rest_start: bool, rest_end: bool, derivs: bool):
    """phi_t(x), and its gradient and banded Hessian (lower form, 3 rows) if asked.

    Returns ``(inf, None, None, T)`` when x is not strictly feasible.
    """
    D, fixed = terms.D, terms.fixed
    n1 = len(x)
    v = np.sqrt(np.maximum(x, 0.0))
    ssum = v[:-1] + v[1:]
    T = float(np.sum(2.0 * D / ssum))
    free = ~fixed
    xa, xb = x[:-1], x[1:]
    # feasibility first (cheap), then the value
    e = terms.P * xa[None, :, None] + terms.Q * xb[None, :, None]
    hc = 1.0 - np.sum(e * e, axis=-1)
    lr = terms.p * xa + terms.q * xb
    hr_up, hr_lo = 1.0 - lr, 1.0 + lr
    lo, hi = x[free], terms.ub[free] - x[free]
    half = D / ssum
    # rates at interior points i = 1..N-1 and the rest ends
    qk = terms.ra * xa + terms.rb * xb  # (n_rates, N)
    y = qk[:, 1:] - qk[:, :-1]
    tau = half[:-1] + half[1:]
    h_in_p, h_in_m = tau - y, tau + y
    ends = []
    if rest_start:
        ends.append((0, 1, qk[:, 0], half[0], 0))
    if rest_end:
        ends.append((n1 - 2, n1 - 1, -qk[:, -1], half[-1], n1 - 2))
    slacks = [hc, hr_up, hr_lo, lo, hi, h_in_p, h_in_m]
    for _, _, ye, te, _ in ends:
        slacks += [te - ye, te + ye]
    for s_ in slacks:
        if s_.size and not np.all(s_ > 0.0):
            return math.inf, None, None, T
    val = t * T - sum(float(np.sum(np.log(s_))) for s_ in slacks if s_.size)
    if not derivs:
        return val, None, None, T

    g = np.zeros(n1)
    H = np.zeros((3, n1))
    with np.errstate(divide="ignore", invalid="ignore"):
        vp = np.where(free, 0.5 / v, 0.0)
        vpp = np.where(free, -0.25 / v**3, 0.0)
    # objective: f(v_a, v_b) = 2 D / (v_a + v_b)
    fv, fvv = -2.0 * D / ssum**2, 4.0 * D / ssum**3
    g[:-1] += t * fv * vp[:-1]
    g[1:] += t * fv * vp[1:]
    H[0, :-1] += t * (fvv * vp[:-1] ** 2 + fv * vpp[:-1])
    H[0, 1:] += t * (fvv * vp[1:] ** 2 + fv * vpp[1:])
    H[1, :-1] += t * fvv * vp[:-1] * vp[1:]
    # cones: -log(1 - |e|^2)
    if hc.size:
        da = -2.0 * np.sum(terms.P * e, axis=-1)
        db = -2.0 * np.sum(terms.Q * e, axis=-1)
        g[:-1] -= np.sum(da / hc, axis=0)
        g[1:] -= np.sum(db / hc, axis=0)
        H[0, :-1] += np.sum(da * da / hc**2 + 2.0 * terms.PP / hc, axis=0)
        H[0, 1:] += np.sum(db * db / hc**2 + 2.0 * terms.QQ / hc, axis=0)
        H[1, :-1] += np.sum(da * db / hc**2 + 2.0 * terms.PQ / hc, axis=0)
    # rows: -log(1 -/+ l)
    if lr.size:
        w1 = 1.0 / hr_up - 1.0 / hr_lo
        w2 = 1.0 / hr_up**2 + 1.0 / hr_lo**2
        g[:-1] += np.sum(terms.p * w1, axis=0)
        g[1:] += np.sum(terms.q * w1, axis=0)
        H[0, :-1] += np.sum(terms.p**2 * w2, axis=0)
        H[0, 1:] += np.sum(terms.q**2 * w2, axis=0)
        H[1, :-1] += np.sum(terms.p * terms.q * w2, axis=0)
    # bounds
    g[free] += -1.0 / lo + 1.0 / hi
    H[0, free] += 1.0 / lo**2 + 1.0 / hi**2
    # rates: -log(tau -/+ y); tau_i = half_{i-1} + half_i, half_k = D_k / (v_k + v_{k+1})
    if y.size:
        hv, hvv = -D / ssum**2, 2.0 * D / ssum**3  # d half / dv (both), d2 (all four)
        i = np.arange(1, n1 - 1)
        VP = np.stack([vp[i - 1], vp[i], vp[i + 1]])
        VPP = np.stack([vpp[i - 1], vpp[i], vpp[i + 1]])
        dtv = np.stack([hv[:-1], hv[:-1] + hv[1:], hv[1:]])
        dtau = dtv * VP  # (3, N-1)
        # Hessian of tau in x: (3, 3, N-1)
        Ht = np.zeros((3, 3, len(i)))
        Ht[0:2, 0:2] += hvv[:-1]
        Ht[1:3, 1:3] += hvv[1:]
        Ht *= VP[:, None, :] * VP[None, :, :]
        Ht[[0, 1, 2], [0, 1, 2]] += dtv * VPP
        # y_i = q_i - q_{i-1}: coefficients on x_{i-1}, x_i, x_{i+1}, shape (n_rates, 3, N-1)
        cy = np.stack([-terms.ra[:, :-1], terms.ra[:, 1:] - terms.rb[:, :-1], terms.rb[:, 1:]],
                      axis=1)
        for sign, h in ((1.0, h_in_p), (-1.0, h_in_m)):
            dh = dtau[None] - sign * cy  # (n_rates, 3, N-1)
            gr = -np.sum(dh / h[:, None, :], axis=0)
            HH = np.sum(dh[:, :, None, :] * dh[:, None, :, :] / h[:, None, None, :] ** 2
                        - Ht[None] / h[:, None, None, :], axis=0)
            for r in range(3):
                g[i - 1 + r] += gr[r]
                H[0, i - 1 + r] += HH[r, r]
            H[1, i - 1] += HH[1, 0]
            H[1, i] += HH[2, 1]
            H[2, i - 1] += HH[2, 0]
        for k0, k1, ye, te, hk in ends:
            ca_, cb_ = (terms.ra[:, 0], terms.rb[:, 0]) if hk == 0 else (
                -terms.ra[:, -1], -terms.rb[:, -1])
            d0t, d1t = hv[hk] * vp[k0], hv[hk] * vp[k1]
            h00 = hvv[hk] * vp[k0] ** 2 + hv[hk] * vpp[k0]
            h11 = hvv[hk] * vp[k1] ** 2 + hv[hk] * vpp[k1]
            h01 = hvv[hk] * vp[k0] * vp[k1]
            for sign in (1.0, -1.0):
                h = te - sign * ye
                d0, d1 = d0t - sign * ca_, d1t - sign * cb_
                g[k0] -= np.sum(d0 / h)
                g[k1] -= np.sum(d1 / h)
                H[0, k0] += np.sum(d0 * d0 / h**2 - h00 / h)
                H[0, k1] += np.sum(d1 * d1 / h**2 - h11 / h)
                H[1, k0] += np.sum(d0 * d1 / h**2 - h01 / h)
    return val, g, H, T


def feasible_start(disc: Discretisation, v2_free: np.ndarray, rate_values: np.ndarray,
                   margin: float = 0.9) -> np.ndarray:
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


def solve_barrier(disc: Discretisation, v2_start: float, v2_end: float,
                  v2_init: np.ndarray, gap: float = 1e-7) -> BarrierResult:
    """Minimise the traversal time from a strictly feasible start (module docstring).

    Parameters
    ----------
    disc : Discretisation
        An open course (not a periodic lap).
    v2_start, v2_end : float
        Squared end speeds, (m/s)^2; constraints between stages need both 0.
    v2_init : ndarray, shape (N+1,)
        A strictly feasible start (:func:`feasible_start`).
    gap : float
        Stop when ``m / t`` is below ``gap`` times the traversal time.

    Raises
    ------
    SolverError
        If the start is not strictly feasible or a step cannot make progress.
    """
    from scipy.linalg import LinAlgError, solveh_banded

    fixed = disc.v2_upper <= 0.0
    fixed[0] = fixed[-1] = True
    x = np.array(v2_init, dtype=float)
    x[fixed] = 0.0
    x[0], x[-1] = v2_start, v2_end
    rest_start, rest_end = v2_start == 0.0, v2_end == 0.0
    terms = _Terms(disc, fixed)
    val, _, _, T = _barrier(x, 1.0, terms, rest_start, rest_end, False)
    if not math.isfinite(val):
        raise SolverError("the barrier method's start point is not strictly feasible")
    t = terms.m / T
    steps = 0
    mask1 = fixed[:-1] | fixed[1:]
    mask2 = fixed[:-2] | fixed[2:]
    while True:
        for _ in range(MAX_NEWTON):
            val, g, H, T = _barrier(x, t, terms, rest_start, rest_end, True)
            g[fixed] = 0.0
            H[0, fixed] = 1.0
            H[1, :-1][mask1] = 0.0
            H[2, :-2][mask2] = 0.0
            delta = 0.0
            scale = float(np.max(np.abs(H[0])))
            while True:
                try:
                    Hd = H.copy()
                    Hd[0] += delta
                    dx = solveh_banded(Hd, -g, lower=True, check_finite=False)
                    break
                except LinAlgError:
                    delta = max(1e-10 * scale, 10.0 * delta)
                    if delta > 1e6 * scale:
                        raise SolverError("the barrier method's Newton system is singular") \
                            from None
            dx[fixed] = 0.0
            steps += 1
            dec = -float(np.dot(g, dx))
            if 0.5 * dec < NEWTON_TOL:
                break
            step = 1.0
            while step > 1e-14:
                trial = x + step * dx
                v_new = _barrier(trial, t, terms, rest_start, rest_end, False)[0]
                if v_new <= val - ARMIJO * step * dec:
                    break
                step *= 0.5
            else:
                break
            x = trial
        if terms.m / t < gap * T:
            break
        t *= T_GROWTH
    return BarrierResult(v2=x, newton_steps=steps, gap=terms.m / t)
