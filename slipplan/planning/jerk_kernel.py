"""The compiled inner loops of the jerk-limited barrier method (:mod:`.barrier`).

One Newton step of the log-barrier method on the squared speeds needs the barrier's
gradient and its banded Hessian (two sub-diagonals: a rate couples three neighbouring
points), a banded LDL^T solve, the longest step that keeps the linear and quadratic
constraints strict, and a backtracking line search. numpy spends most of its time here
in temporaries and in the Python loop of the line search (0.68 s at 1000 stages); these
functions do the same arithmetic in one compiled pass each (numba, cached on disk like
:mod:`.native_kernel`). The problem, the start and the stopping rule are in
:mod:`.barrier`'s docstring; this module is its arithmetic only.

Arrays (``N`` stages, ``nb`` balls, ``nr`` rows, ``nq`` rates, all divided by their
bounds): ``P, Q`` (nb, N, 2) with ``|P x_i + Q x_{i+1}| <= 1`` and ``PS = P + Q``, so
that the value is formed as ``PS x_i + Q (x_{i+1} - x_i)`` without cancellation; ``p,
q, ps`` (nr, N) likewise for ``|p x_i + q x_{i+1}| <= 1``; ``ra, rb, rs`` (nq, N) for
the stage quantity ``ra x_i + rb x_{i+1}``, ``rw`` (nq, N+1) a weight on each point's
rate (1: the bound itself); ``D`` (N,) stage lengths, m; ``free``
(N+1,) the points that vary; ``ub`` (N+1,) caps on x, (m/s)^2. In the elastic mode
(``rho > 0``) ``slack`` (nq, N+1) holds each rate constraint's slack, s, at its point.
``zc`` (nb, N) holds each cone's multiplier: its Hessian terms are the primal-dual ones
(:mod:`.barrier`'s docstring), the gradient and ``Phi_t`` the primal barrier's.

The line search compares ``Phi_t(x + a dx) - Phi_t(x)`` computed as a sum of exactly
formed differences (``sqrt``-sum differences through ``(x' - x) / (v' + v)``, slack
ratios through ``log1p``), not as the difference of two large values: ``t T`` reaches
about 1e11 while the decrease a step must show is of order 1e-9.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "barrier_run",
    "OK",
    "NO_PROGRESS",
    "NOT_FACTORISED",
    "MAX_STEPS_REACHED",
    "CENTRING_STALLED",
]

_JIT = {"cache": True, "error_model": "numpy", "nogil": True}

#: Status codes of :func:`barrier_run`.
OK = 0
NO_PROGRESS = 1
NOT_FACTORISED = 2
MAX_STEPS_REACHED = 3
CENTRING_STALLED = 4


@njit(inline="always", **_JIT)
def _pair(s, b, j, k, x):
    """Row j's two-point form ``a x_k + b x_{k+1}`` of stage k, formed as
    ``s x_k + b (x_{k+1} - x_k)`` with ``s = a + b`` (no cancellation): a row's value,
    or a rate's stage quantity."""
    return s[j, k] * x[k] + b[j, k] * (x[k + 1] - x[k])


@njit(inline="always", **_JIT)
def _pair_step(a, b, j, k, dx):
    """The change of row j's two-point form of stage k along dx, ``a dx_k + b dx_{k+1}``."""
    return a[j, k] * dx[k] + b[j, k] * dx[k + 1]


@njit(inline="always", **_JIT)
def _cone(PS, Q, j, k, x):
    """Cone j's point ``e = P x_k + Q x_{k+1}`` of stage k, formed as :func:`_pair` does."""
    d = x[k + 1] - x[k]
    return PS[j, k, 0] * x[k] + Q[j, k, 0] * d, PS[j, k, 1] * x[k] + Q[j, k, 1] * d


@njit(inline="always", **_JIT)
def _cone_step(P, Q, j, k, dx):
    """The change of cone j's point of stage k along dx, ``P dx_k + Q dx_{k+1}``."""
    return (
        P[j, k, 0] * dx[k] + Q[j, k, 0] * dx[k + 1],
        P[j, k, 1] * dx[k] + Q[j, k, 1] * dx[k + 1],
    )


@njit(inline="always", **_JIT)
def _around(values, i, n):
    """The sum of a per-stage value over the stages on either side of point i."""
    total = 0.0
    if i >= 1:
        total += values[i - 1]
    if i <= n - 1:
        total += values[i]
    return total


@njit(inline="always", **_JIT)
def _stop(stats, status, steps, t, convex_steps, T):
    """Record where :func:`barrier_run` stopped and return its status code."""
    stats[0], stats[1], stats[2], stats[3] = steps, t, convex_steps, T
    return status


@njit(inline="always", **_JIT)
def _rate_at(r, i, n, x, ra, rb, rs, rw):
    """Rate constraint r at point i as a term on (x_b, x_b+1, x_b+2): (b, y, c0, c1, c2).

    ``y`` (divided by the bound, times the point's weight ``rw[r, i]``) is ``q_i -
    q_{i-1}`` at an interior point, ``q_0`` at a rest start (i = 0) and ``-q_{N-1}`` at
    a rest end (i = N); ``c`` its coefficients. Its time is ``half_{i-1} + half_i``
    inside, ``half_0`` and ``half_{N-1}`` at the ends. A weight above 1 tightens the
    bound at that point (the planner's correction of the time-domain profile's jerk,
    :mod:`slipplan.planning.jerk_time`).
    """
    w = rw[r, i]
    if i == 0:
        return 0, w * _pair(rs, rb, r, 0, x), w * ra[r, 0], w * rb[r, 0], 0.0
    if i == n:
        return (n - 2, -w * _pair(rs, rb, r, n - 1, x), 0.0, -w * ra[r, n - 1],
                -w * rb[r, n - 1])
    y = _pair(rs, rb, r, i, x) - _pair(rs, rb, r, i - 1, x)
    return (i - 1, w * y, -w * ra[r, i - 1], w * (ra[r, i] - rb[r, i - 1]), w * rb[r, i])


@njit(inline="always", **_JIT)
def _rate_points(n, rest_start, rest_end):
    """First and one-past-last point carrying a rate constraint."""
    return (0 if rest_start else 1), (n + 1 if rest_end else n)


@njit(**_JIT)
def _speeds(x, free, D):
    """Speeds, d v/dx, d2 v/dx2, half stage times and their first and second derivatives."""
    n1 = x.shape[0]
    n = n1 - 1
    v = np.empty(n1)
    vp = np.zeros(n1)
    vpp = np.zeros(n1)
    for k in range(n1):
        v[k] = math.sqrt(max(x[k], 0.0))
        if free[k]:
            vp[k] = 0.5 / v[k]
            vpp[k] = -0.25 / (v[k] * v[k] * v[k])
    half = np.empty(n)
    ga = np.empty(n)  # d half_k / d x_k
    gb = np.empty(n)  # d half_k / d x_{k+1}
    haa = np.empty(n)
    hab = np.empty(n)
    hbb = np.empty(n)
    for k in range(n):
        s = v[k] + v[k + 1]
        half[k] = D[k] / s
        hv = -D[k] / (s * s)
        hvv = 2.0 * D[k] / (s * s * s)
        ga[k] = hv * vp[k]
        gb[k] = hv * vp[k + 1]
        haa[k] = hvv * vp[k] * vp[k] + hv * vpp[k]
        hab[k] = hvv * vp[k] * vp[k + 1]
        hbb[k] = hvv * vp[k + 1] * vp[k + 1] + hv * vpp[k + 1]
    return v, half, ga, gb, haa, hab, hbb


@njit(**_JIT)
def assemble(
    x,
    t,
    P,
    Q,
    PS,
    p,
    q,
    ps,
    ra,
    rb,
    rs,
    rw,
    D,
    free,
    ub,
    rest_start,
    rest_end,
    g,
    H,
    C,
    rho,
    slack,
    sgs,
    shs,
    shz,
    zc,
):
    """Gradient ``g`` and banded Hessian of ``Phi_t`` at x, in place; returns T(x), s.

    With ``rho > 0`` the slacks are eliminated: ``g`` and ``H`` are the reduced ones
    (Schur complement), and ``sgs``, ``shs``, ``shz`` (nq, N+1[, 3]) receive each
    slack's gradient, its diagonal Hessian and its coupling to its three points, for
    the back-substitution ``ds = -(sgs + shz . dx) / shs``.

    ``H`` (3, N+1) holds the convex part (diagonal, first and second sub-diagonal),
    ``C`` the rates' ``-Hess(tau) / h`` terms (negative semidefinite: ``tau`` is convex),
    so that ``H + C`` is the exact Hessian and ``H`` alone a positive definite
    approximation (the Hessian of the barrier with every ``tau`` replaced by its
    tangent at x, the convex-concave procedure's model).

    ``zc`` (nb, N) holds the cones' multipliers for the primal-dual weights of their
    Hessian terms (:func:`cone_duals`); an empty array gives the primal barrier's.
    """
    n1 = x.shape[0]
    n = n1 - 1
    g[:] = 0.0
    H[:, :] = 0.0
    C[:, :] = 0.0
    v, half, ga, gb, haa, hab, hbb = _speeds(x, free, D)
    T = 0.0
    # objective: 2 D / (v_a + v_b) = 2 half
    for k in range(n):
        T += 2.0 * half[k]
        g[k] += t * 2.0 * ga[k]
        g[k + 1] += t * 2.0 * gb[k]
        H[0, k] += t * 2.0 * haa[k]
        H[0, k + 1] += t * 2.0 * hbb[k]
        H[1, k] += t * 2.0 * hab[k]
    # cones: -log(1 - |e|^2), e = P x_a + Q x_b
    pd = zc.shape[0] > 0
    for j in range(P.shape[0]):
        for k in range(n):
            e0, e1 = _cone(PS, Q, j, k, x)
            h = 1.0 - e0 * e0 - e1 * e1
            da = -2.0 * (P[j, k, 0] * e0 + P[j, k, 1] * e1)
            db = -2.0 * (Q[j, k, 0] * e0 + Q[j, k, 1] * e1)
            pp = P[j, k, 0] * P[j, k, 0] + P[j, k, 1] * P[j, k, 1]
            pq = P[j, k, 0] * Q[j, k, 0] + P[j, k, 1] * Q[j, k, 1]
            qq = Q[j, k, 0] * Q[j, k, 0] + Q[j, k, 1] * Q[j, k, 1]
            g[k] -= da / h
            g[k + 1] -= db / h
            # the primal barrier's weights are 1 / h^2 and 1 / h; the primal-dual
            # ones z / h and z, with z the cone's multiplier (module docstring)
            z = zc[j, k] if pd else 1.0 / h
            w = z / h
            H[0, k] += w * da * da + 2.0 * z * pp
            H[0, k + 1] += w * db * db + 2.0 * z * qq
            H[1, k] += w * da * db + 2.0 * z * pq
    # rows: -log(1 - l) - log(1 + l)
    for j in range(p.shape[0]):
        for k in range(n):
            lr = _pair(ps, q, j, k, x)
            up, lo = 1.0 - lr, 1.0 + lr
            w1 = 1.0 / up - 1.0 / lo
            w2 = 1.0 / (up * up) + 1.0 / (lo * lo)
            g[k] += p[j, k] * w1
            g[k + 1] += q[j, k] * w1
            H[0, k] += p[j, k] * p[j, k] * w2
            H[0, k + 1] += q[j, k] * q[j, k] * w2
            H[1, k] += p[j, k] * q[j, k] * w2
    # bounds
    for k in range(n1):
        if free[k]:
            lo, hi = x[k], ub[k] - x[k]
            g[k] += -1.0 / lo + 1.0 / hi
            H[0, k] += 1.0 / (lo * lo) + 1.0 / (hi * hi)
    # rates: -log(tau_i + s -/+ y_i) on (x_b, x_b+1, x_b+2); s is the elastic slack
    # (0 and no terms when rho = 0), eliminated from the Newton system by its Schur
    # complement (a rank-one update of the 3 x 3 block: the band stays)
    dt = np.empty(3)
    cy = np.empty(3)
    dp = np.empty(3)
    dm = np.empty(3)
    Ht = np.zeros((3, 3))
    i0, i1 = _rate_points(n, rest_start, rest_end)
    for r in range(ra.shape[0]):
        for i in range(i0, i1):
            b, y, cy[0], cy[1], cy[2] = _rate_at(r, i, n, x, ra, rb, rs, rw)
            Ht[:, :] = 0.0
            dt[:] = 0.0
            tau = 0.0
            if i >= 1:  # the stage before: half_{i-1} on (x_{i-1}, x_i)
                o = i - 1 - b
                tau += half[i - 1]
                dt[o] += ga[i - 1]
                dt[o + 1] += gb[i - 1]
                Ht[o, o] += haa[i - 1]
                Ht[o, o + 1] += hab[i - 1]
                Ht[o + 1, o + 1] += hbb[i - 1]
            if i <= n - 1:  # the stage after: half_i on (x_i, x_{i+1})
                o = i - b
                tau += half[i]
                dt[o] += ga[i]
                dt[o + 1] += gb[i]
                Ht[o, o] += haa[i]
                Ht[o, o + 1] += hab[i]
                Ht[o + 1, o + 1] += hbb[i]
            # the two sides h+ = tau + s - y, h- = tau + s + y and their gradients
            sl = slack[r, i] if rho > 0.0 else 0.0
            hp, hm = tau + sl - y, tau + sl + y
            wp, wm = 1.0 / (hp * hp), 1.0 / (hm * hm)
            for a in range(3):
                dp[a] = dt[a] - cy[a]
                dm[a] = dt[a] + cy[a]
            if rho > 0.0:
                # the slack eliminated (Schur complement), in forms without cancellation:
                # where a side is nearly active and the slack loose, w+ d+ d+' and
                # hz hz' / hss (and the two gradient terms) nearly cancel, and their
                # rounding could make the reduced Hessian indefinite (a safeguard: the
                # bundled problems take the same Newton steps either way)
                ws = 1.0 / (sl * sl)
                hss = ws + wp + wm
                cp = (t * rho + (tau - y) * ws - 2.0 * y * wm) / hss
                cm = (t * rho + (tau + y) * ws + 2.0 * y * wp) / hss
                for a in range(3):
                    g[b + a] -= wp * cp * dp[a] + wm * cm * dm[a]
                    shz[r, i, a] = wp * dp[a] + wm * dm[a]
                sgs[r, i] = t * rho - 1.0 / sl - 1.0 / hp - 1.0 / hm
                shs[r, i] = hss
                # w+ d+ d+' + w- d- d-' - hz hz' / hss
                #   = (ws (w+ d+ d+' + w- d- d-') + w+ w- (d+ - d-)(d+ - d-)') / hss
                hp2, hm2, hc = ws * wp / hss, ws * wm / hss, 4.0 * wp * (wm / hss)
            else:
                for a in range(3):
                    g[b + a] -= dp[a] / hp + dm[a] / hm
                hp2, hm2, hc = wp, wm, 0.0
            inv = 1.0 / hp + 1.0 / hm
            for a in range(3):
                for c in range(a, 3):
                    H[c - a, b + a] += (
                        hp2 * dp[a] * dp[c] + hm2 * dm[a] * dm[c] + hc * cy[a] * cy[c]
                    )
                    C[c - a, b + a] -= Ht[a, c] * inv
    # fixed points: identity rows, no coupling
    for k in range(n1):
        if not free[k]:
            g[k] = 0.0
            H[0, k] = 1.0
            C[0, k] = 0.0
            for M in (H, C):
                M[1, k] = 0.0
                M[2, k] = 0.0
                if k >= 1:
                    M[1, k - 1] = 0.0
                if k >= 2:
                    M[2, k - 2] = 0.0
    return T


@njit(**_JIT)
def ldl_solve(d0, d1, d2, b, out, huge_pivots):
    """Solve a symmetric pentadiagonal system by LDL^T; False if it is not positive definite.

    ``d0`` diagonal, ``d1[k] = A[k+1, k]``, ``d2[k] = A[k+2, k]``. With
    ``huge_pivots`` (for a matrix positive definite in exact arithmetic), a pivot that
    rounding made tiny or negative is replaced by a huge one, which sets that component
    of the step to about zero: the barrier Hessian's ill-conditioning near the optimum
    is benign, and this is how primal-dual codes keep its Cholesky factorisation going
    (Wright, "Modified Cholesky factorizations in interior-point algorithms for linear
    programming", SIAM J. Optim. 9, 1999).
    """
    n = d0.shape[0]
    d = np.empty(n)
    l1 = np.zeros(n)  # L[k, k-1]
    l2 = np.zeros(n)  # L[k, k-2]
    for k in range(n):
        if k >= 2:
            l2[k] = d2[k - 2] / d[k - 2]
        if k >= 1:
            c = d1[k - 1]
            if k >= 2:
                c -= l2[k] * d[k - 2] * l1[k - 1]
            l1[k] = c / d[k - 1]
        dk = d0[k]
        if k >= 1:
            dk -= l1[k] * l1[k] * d[k - 1]
        if k >= 2:
            dk -= l2[k] * l2[k] * d[k - 2]
        if not (dk > 1e-15 * abs(d0[k])):
            if not huge_pivots:
                return False
            dk = 1e128
        d[k] = dk
    z = out
    for k in range(n):
        zk = b[k]
        if k >= 1:
            zk -= l1[k] * z[k - 1]
        if k >= 2:
            zk -= l2[k] * z[k - 2]
        z[k] = zk
    for k in range(n):
        z[k] /= d[k]
    for k in range(n - 1, -1, -1):
        zk = z[k]
        if k + 1 < n:
            zk -= l1[k + 1] * z[k + 1]
        if k + 2 < n:
            zk -= l2[k + 2] * z[k + 2]
        z[k] = zk
    return True


@njit(**_JIT)
def max_step(x, dx, P, Q, PS, p, q, ps, free, ub, to_boundary):
    """The longest step along dx, at most 1, that keeps cones, rows and bounds strict.

    Exact for these (linear and quadratic in the step); the rates, which are not, are
    left to the line search. Returns ``to_boundary`` times the distance, at most 1.
    """
    n1 = x.shape[0]
    n = n1 - 1
    alpha = 1.0 / to_boundary
    for k in range(n1):
        if free[k]:
            if dx[k] < 0.0:
                alpha = min(alpha, x[k] / -dx[k])
            elif dx[k] > 0.0:
                alpha = min(alpha, (ub[k] - x[k]) / dx[k])
    for j in range(p.shape[0]):
        for k in range(n):
            lr = _pair(ps, q, j, k, x)
            dl = _pair_step(p, q, j, k, dx)
            if dl > 0.0:
                alpha = min(alpha, (1.0 - lr) / dl)
            elif dl < 0.0:
                alpha = min(alpha, (1.0 + lr) / -dl)
    for j in range(P.shape[0]):
        for k in range(n):
            e0, e1 = _cone(PS, Q, j, k, x)
            f0, f1 = _cone_step(P, Q, j, k, dx)
            A = f0 * f0 + f1 * f1
            if A > 0.0:
                B = e0 * f0 + e1 * f1
                Cc = 1.0 - e0 * e0 - e1 * e1
                # the positive root of A a^2 + 2 B a - C = 0, formed without cancellation
                disc = math.sqrt(B * B + A * Cc)
                root = Cc / (B + disc) if B > 0.0 else (disc - B) / A
                alpha = min(alpha, root)
    return min(1.0, to_boundary * alpha)


@njit(**_JIT)
def phi_change(
    x, dx, a, t, P, Q, PS, p, q, ps, ra, rb, rs, rw, D, free, ub, rest_start, rest_end, rho, slack,
    ds,
):
    """``Phi_t(x + a dx) - Phi_t(x)`` from exact differences; inf if not strictly feasible.

    Feasibility is checked twice: the slack plus its change, and the slack evaluated
    afresh at the new point as :func:`assemble` and :func:`max_step` evaluate it, so that
    rounding cannot walk an iterate out of a constraint that is active to 1e-16.
    """
    n1 = x.shape[0]
    n = n1 - 1
    v = np.empty(n1)
    dv = np.empty(n1)  # v' - v
    xn_ = np.empty(n1)
    for k in range(n1):
        v[k] = math.sqrt(max(x[k], 0.0))
        xn = x[k] + a * dx[k] if free[k] else x[k]
        xn_[k] = xn
        if free[k]:
            if not (xn > 0.0 and xn < ub[k]):
                return math.inf
            vn = math.sqrt(xn)
            dv[k] = a * dx[k] / (vn + v[k])
        else:
            dv[k] = 0.0
    dhalf = np.empty(n)
    half = np.empty(n)
    dT = 0.0
    for k in range(n):
        s = v[k] + v[k + 1]
        sn = s + dv[k] + dv[k + 1]
        if not (sn > 0.0):
            return math.inf
        half[k] = D[k] / s
        dhalf[k] = -D[k] * (dv[k] + dv[k + 1]) / (s * sn)
        dT += 2.0 * dhalf[k]
    total = t * dT
    for k in range(n1):
        if free[k]:
            total -= math.log1p(a * dx[k] / x[k]) + math.log1p(-a * dx[k] / (ub[k] - x[k]))
    for j in range(P.shape[0]):
        for k in range(n):
            e0, e1 = _cone(PS, Q, j, k, x)
            f0, f1 = _cone_step(P, Q, j, k, dx)
            f0, f1 = a * f0, a * f1
            h = 1.0 - e0 * e0 - e1 * e1
            dh = -(2.0 * (e0 * f0 + e1 * f1) + f0 * f0 + f1 * f1)
            g0, g1 = _cone(PS, Q, j, k, xn_)
            if not (h + dh > 0.0 and 1.0 - g0 * g0 - g1 * g1 > 0.0):
                return math.inf
            total -= math.log1p(dh / h)
    for j in range(p.shape[0]):
        for k in range(n):
            lr = _pair(ps, q, j, k, x)
            dl = a * _pair_step(p, q, j, k, dx)
            ln = _pair(ps, q, j, k, xn_)
            if not (1.0 - lr - dl > 0.0 and 1.0 + lr + dl > 0.0 and abs(ln) < 1.0):
                return math.inf
            total -= math.log1p(-dl / (1.0 - lr)) + math.log1p(dl / (1.0 + lr))
    i0, i1 = _rate_points(n, rest_start, rest_end)
    for r in range(ra.shape[0]):
        for i in range(i0, i1):
            b, y, c0, c1, c2 = _rate_at(r, i, n, x, ra, rb, rs, rw)
            yn = _rate_at(r, i, n, xn_, ra, rb, rs, rw)[1]
            dy = a * (c0 * dx[b] + c1 * dx[b + 1] + c2 * dx[b + 2])
            tau, dtau = _around(half, i, n), _around(dhalf, i, n)
            sl, dsl = 0.0, 0.0
            if rho > 0.0:
                sl, dsl = slack[r, i], a * ds[r, i]
                if not (sl + dsl > 0.0):
                    return math.inf
                total += t * rho * dsl - math.log1p(dsl / sl)
            for sgn in (1.0, -1.0):
                h = tau + sl - sgn * y
                dh = dtau + dsl - sgn * dy
                if not (h + dh > 0.0 and tau + dtau + sl + dsl - sgn * yn > 0.0):
                    return math.inf
                total -= math.log1p(dh / h)
    return total


@njit(**_JIT)
def cone_duals(x, dx, a, P, Q, PS, zc, dz, kappa, to_boundary):
    """Initialise (``a = 0``) or step (``a > 0``) the cones' multipliers, in place.

    Centring asks ``z h = 1`` for each cone's slack ``h = 1 - |e|^2``; its Newton step
    along the primal step dx is ``dz = 1 / h - z - (z / h) dh`` with ``dh`` the
    linear change of h along dx. The multipliers take their own step length, the
    longest (at most 1) that keeps every one above ``1 - to_boundary`` of its value,
    and are then kept within a factor ``kappa`` of ``1 / h`` at the new primal point
    x + a dx (Wachter and Biegler 2006, eqs. 15-16). ``a = 0`` sets ``z = 1 / h``.
    """
    n = x.shape[0] - 1
    az = 1.0
    for j in range(P.shape[0]):
        for k in range(n):
            e0, e1 = _cone(PS, Q, j, k, x)
            h = 1.0 - e0 * e0 - e1 * e1
            if a == 0.0:
                zc[j, k] = 1.0 / h
                continue
            f0, f1 = _cone_step(P, Q, j, k, dx)
            z = zc[j, k]
            d = 1.0 / h - z + z * 2.0 * (e0 * f0 + e1 * f1) / h
            dz[j, k] = d
            if d < 0.0:
                az = min(az, to_boundary * z / -d)
    if a == 0.0:
        return
    for j in range(P.shape[0]):
        for k in range(n):
            e0, e1 = _cone(PS, Q, j, k, x)
            f0, f1 = _cone_step(P, Q, j, k, dx)
            f0, f1 = a * f0, a * f1
            hn = 1.0 - e0 * e0 - e1 * e1 - (2.0 * (e0 * f0 + e1 * f1) + f0 * f0 + f1 * f1)
            zn = zc[j, k] + az * dz[j, k]
            zc[j, k] = min(max(zn, 1.0 / (kappa * hn)), kappa / hn)


@njit(**_JIT)
def _direction(H, C, S, g, rhs, dx):
    """The Newton direction: 0 exact Hessian, 1 its convex part, 2 with huge pivots.

    The exact Hessian ``H + C`` is used where it is positive definite and gives a
    descent direction; else the convex part ``H`` (positive definite in exact
    arithmetic); else ``H`` factorised with rounding's tiny pivots made huge
    (:func:`ldl_solve`), near the optimum where a run of active rate constraints makes
    ``H`` rank-one-dominated with a condition number beyond 1e16.
    """
    n1 = g.shape[0]
    for k in range(n1):
        rhs[k] = -g[k]
        for b in range(3):
            S[b, k] = H[b, k] + C[b, k]
    if ldl_solve(S[0], S[1], S[2], rhs, dx, False):
        dec = 0.0
        for k in range(n1):
            dec -= g[k] * dx[k]
        if dec >= 0.0:
            return 0
    if ldl_solve(H[0], H[1], H[2], rhs, dx, False):
        return 1
    ldl_solve(H[0], H[1], H[2], rhs, dx, True)
    return 2


#: Rounding floor of the Newton decrement: a centring also ends when half the decrement
#: is below STALL_DECREMENT and a full Newton step lowered it by less than STALL_RATIO
#: (in the quadratic phase it squares). At t ~ 1e11 the gradient's rounding keeps the
#: decrement at 1e-6 to 1e-3 (measured on waiter_tray), above any fixed tolerance.
STALL_DECREMENT = 1e-2
STALL_RATIO = 0.25


@njit(**_JIT)
def barrier_run(
    x,
    x_done,
    t,
    t_growth,
    m,
    gap,
    newton_tol,
    max_newton,
    first_newton,
    max_steps,
    armijo,
    to_boundary,
    cons,
    rho,
    rho_start,
    rho_growth,
    slack,
    stats,
    trace,
    kappa,
):
    """Run the barrier method from a strictly feasible x (updated in place).

    ``cons`` is the constraint data of the module docstring as one tuple, ``(P, Q, PS,
    p, q, ps, ra, rb, rs, rw, D, free, ub, rest_start, rest_end)``, in the order
    :func:`assemble` and :func:`phi_change` take it.

    Centres ``Phi_t`` by damped Newton steps (exact Hessian where it is positive
    definite, else its convex part, :func:`assemble`; the cones' terms primal-dual)
    until half the squared Newton decrement is below ``newton_tol``, then multiplies t
    by ``t_growth``, until ``m / t`` is below ``gap`` times the traversal time. With
    ``rho > 0`` every rate constraint has an elastic slack (``slack``, (n_rates, N+1),
    updated in place, strictly positive) that the objective charges ``price`` per
    second: ``rho_start`` in the first centring, times ``rho_growth`` per centring at
    the first t, up to ``rho``; only then does t grow. A centring that takes
    ``max_newton`` steps (``first_newton`` at the first t, whose centrings start far off
    the central path) ends the run (:data:`CENTRING_STALLED`). ``x_done`` receives
    the last centred point at the full price; ``stats`` (Newton steps, final t, steps
    not on the exact Hessian, final T, last decrement, last direction kind, the t of
    ``x_done`` or 0); ``trace`` (rows: t, decrement, step, direction kind, price) the
    first ``len(trace)`` Newton steps. With ``kappa > 0`` the cones carry multipliers
    (:func:`cone_duals`, kept within a factor ``kappa`` of ``1 / h``) that weight their
    Hessian terms; 0 gives the primal barrier's weights. Returns a status code.
    """
    P, Q, PS, p, q, ps, ra, rb, rs, rw, D, free, ub, rest_start, rest_end = cons
    n1 = x.shape[0]
    n = n1 - 1
    nq = ra.shape[0]
    g = np.empty(n1)
    H = np.empty((3, n1))
    C = np.empty((3, n1))
    S = np.empty((3, n1))
    dx = np.empty(n1)
    rhs = np.empty(n1)
    sgs = np.zeros((nq, n1))
    shs = np.ones((nq, n1))
    shz = np.zeros((nq, n1, 3))
    ds = np.zeros((nq, n1))
    zc = np.empty((P.shape[0], n))  # the cones' multipliers (primal-dual weights)
    dzc = np.empty((P.shape[0], n))
    if kappa > 0.0:
        cone_duals(x, dx, 0.0, P, Q, PS, zc, dzc, kappa, to_boundary)
    else:
        zc = np.empty((0, n))
    i0, i1 = _rate_points(n, rest_start, rest_end)
    steps = 0
    convex_steps = 0
    T = 0.0
    stats[6] = 0.0
    price = min(rho_start, rho)  # the slacks' price now, s/s
    while True:
        prev = math.inf  # the decrement before the last full step
        centred = False
        for _ in range(max_newton if stats[6] > 0.0 else first_newton):
            T = assemble(
                x,
                t,
                *cons,
                g,
                H,
                C,
                price,
                slack,
                sgs,
                shs,
                shz,
                zc,
            )
            kind = _direction(H, C, S, g, rhs, dx)
            if kind < 0:
                return _stop(stats, NOT_FACTORISED, steps, t, convex_steps, T)
            if kind > 0:
                convex_steps += 1
            dec = 0.0
            for k in range(n1):
                dec -= g[k] * dx[k]
            a = max_step(x, dx, P, Q, PS, p, q, ps, free, ub, to_boundary)
            if rho > 0.0:
                # back-substitute the slacks' steps; the decrement gains g_s^2 / H_ss
                amax = 1.0 / to_boundary
                for r in range(nq):
                    for i in range(i0, i1):
                        b = i - 1 if 1 <= i <= n - 1 else (0 if i == 0 else n - 2)
                        hzdx = (
                            shz[r, i, 0] * dx[b]
                            + shz[r, i, 1] * dx[b + 1]
                            + shz[r, i, 2] * dx[b + 2]
                        )
                        ds[r, i] = -(sgs[r, i] + hzdx) / shs[r, i]
                        dec += sgs[r, i] * sgs[r, i] / shs[r, i]
                        if ds[r, i] < 0.0:
                            amax = min(amax, slack[r, i] / -ds[r, i])
                a = min(a, to_boundary * amax)
            if 0.5 * dec <= newton_tol:
                centred = True
                break
            if 0.5 * dec <= STALL_DECREMENT and dec > STALL_RATIO * prev:
                centred = True
                break  # rounding's floor: a full Newton step no longer lowers it
            accepted = False
            for _ls in range(60):
                change = phi_change(
                    x,
                    dx,
                    a,
                    t,
                    *cons,
                    price,
                    slack,
                    ds,
                )
                if change <= -armijo * a * dec:
                    accepted = True
                    break
                a *= 0.5
            if steps < trace.shape[0]:
                trace[steps, 0], trace[steps, 1], trace[steps, 2] = t, dec, a
                trace[steps, 3], trace[steps, 4] = kind, price
            steps += 1
            if not accepted:
                stats[4], stats[5] = dec, kind
                return _stop(stats, NO_PROGRESS, steps, t, convex_steps, T)
            prev = dec if a == 1.0 else math.inf
            if zc.shape[0] > 0:
                cone_duals(x, dx, a, P, Q, PS, zc, dzc, kappa, to_boundary)
            for k in range(n1):
                x[k] += a * dx[k]
            if rho > 0.0:
                for r in range(nq):
                    for i in range(i0, i1):
                        slack[r, i] += a * ds[r, i]
            if steps >= max_steps:
                return _stop(stats, MAX_STEPS_REACHED, steps, t, convex_steps, T)
        if not centred:  # max_newton steps did not centre it: the next would start off
            return _stop(stats, CENTRING_STALLED, steps, t, convex_steps, T)
        if price < rho:  # raise the slacks' price first, at the same t
            price = min(rho, price * rho_growth)
            continue
        stats[6] = t  # the last t whose centring finished, and its point
        x_done[:] = x
        if m / t <= gap * T:
            break
        t *= t_growth
    return _stop(stats, OK, steps, t, convex_steps, T)
