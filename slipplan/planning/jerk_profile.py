"""The time-domain profile of a jerk-limited plan: acceleration piecewise linear in time.

A jerk-limited plan is delivered as a profile whose acceleration ``a(t)`` is continuous
and piecewise linear in time, with knots at every stage's midpoint in time (value
``mu_k``) and, at a rest end, at the end itself (value 0). At a grid point ``t_i`` the
acceleration ``alpha_i`` lies on the line between the knots on either side,

    alpha_i = (h_i mu_{i-1} + h_{i-1} mu_i) / (h_{i-1} + h_i),

so the jerk ``da/dt`` is constant from one midpoint to the next:

    j_i = (mu_i - mu_{i-1}) / ((h_{i-1} + h_i) / 2),   j_0 = mu_0 / (h_0 / 2) at rest.

Inside stage ``k`` (duration ``h_k``, from speed ``v_k`` to ``v_{k+1}`` over
``Delta_k``) the two linear pieces integrate exactly to

    v_{k+1} - v_k = h_k (alpha_k + 2 mu_k + alpha_{k+1}) / 4,
    Delta_k = h_k (v_k + v_{k+1}) / 2 + h_k^2 (alpha_k - alpha_{k+1}) / 12,

which :func:`reconstruct` solves for the ``mu_k`` and ``h_k`` given the grid's speeds: the
profile passes through every grid point's arc length and speed exactly, and ``s(t)``,
``v(t)``, ``a(t)`` and ``j(t)`` are read from it in closed form (:meth:`JerkProfile.at`).
Its jerk is the *true* ``da/dt`` of what is exported, at every instant, the ends and the
stages around ``v = 0`` included. The discretised problem's rate constraints
(:class:`~slipplan.slipmodel.RateConstraints`) use the stage accelerations ``u_k`` in
place of ``mu_k`` and the trapezoid stage times; the planner checks this profile's own
jerk and friction and corrects the difference (:func:`slipplan.planning.jerk_time`),
so the plan's traversal time is the duration of a profile that keeps every limit in
continuous time, and cannot undercut the continuous optimum (docs/jerk.md).

A stage at a rest end (or next to a stop inside the course) is the S-curve's ramp, one
linear piece from or to zero acceleration (:func:`reconstruct`). At a moving end (speed
above 0) the acceleration is held at the first (last) knot's value over the half stage
next to it: the plan's jerk is 0 there and its acceleration at the end is the one the
plan needs (the jerk limit applies from the first midpoint on).
On a periodic lap the knots wrap around.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_banded

__all__ = ["JerkProfile", "reconstruct"]

#: Fixed-point rounds of :func:`reconstruct` at most, and its relative tolerance on h.
MAX_ROUNDS = 60
H_RTOL = 1e-14


@dataclass(frozen=True, eq=False)
class JerkProfile:
    """A profile with acceleration piecewise linear in time (module docstring).

    Attributes
    ----------
    s : ndarray, shape (N+1,)
        Arc length of the grid points, m.
    t : ndarray, shape (N+1,)
        Time at the grid points, s.
    v : ndarray, shape (N+1,)
        Speed at the grid points, m/s.
    alpha : ndarray, shape (N+1,)
        Acceleration at the grid points, m/s^2.
    mu : ndarray, shape (N,)
        Acceleration at each stage's midpoint in time, m/s^2.
    h : ndarray, shape (N,)
        Stage durations, s.
    """

    s: np.ndarray
    t: np.ndarray
    v: np.ndarray
    alpha: np.ndarray
    mu: np.ndarray
    h: np.ndarray

    @property
    def duration(self) -> float:
        """Traversal time, s."""
        return float(self.t[-1])

    @property
    def point_jerk(self) -> np.ndarray:
        """``da/dt`` leaving each grid point (arriving at the last), m/s^3, shape (N+1,).

        Between two midpoints it is constant, so it is the same on both sides of a grid
        point except next to a rest end's ramp."""
        j1, j2 = self.half_jerks
        return np.concatenate([j1, j2[-1:]])

    @property
    def half_jerks(self) -> tuple[np.ndarray, np.ndarray]:
        """The jerk on the first and on the second half of every stage, m/s^3."""
        half = 0.5 * self.h
        return (self.mu - self.alpha[:-1]) / half, (self.alpha[1:] - self.mu) / half

    @property
    def peak_jerk(self) -> float:
        """Largest ``|da/dt|`` anywhere, m/s^3."""
        j1, j2 = self.half_jerks
        return float(max(np.max(np.abs(j1)), np.max(np.abs(j2)))) if len(j1) else 0.0

    def scaled(self, lam: float) -> JerkProfile:
        """The same path run ``lam`` times slower (``t -> lam t``): speeds divided by
        ``lam``, accelerations by ``lam^2`` (and jerks by ``lam^3``)."""
        return JerkProfile(self.s, self.t * lam, self.v / lam, self.alpha / lam**2,
                           self.mu / lam**2, self.h * lam)

    def state_at_s(self, s) -> tuple[np.ndarray, np.ndarray]:
        """``(v, a)`` at arc lengths ``s`` in ``[0, L]``: the time in the stage found by
        bisection on the profile's own ``s(t)`` (monotone), to rounding."""
        s = np.asarray(s, dtype=float)
        k = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.h) - 1)
        lo = self.t[k].copy()
        hi = self.t[k + 1].copy()
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            below = self.at(mid)[0] < s
            lo = np.where(below, mid, lo)
            hi = np.where(below, hi, mid)
        _, v, a, _, _ = self.at(0.5 * (lo + hi))
        return v, a

    def at(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(s, v, a, j, stage)`` at times ``t`` in ``[0, duration]``, exactly.

        ``j`` is the jerk of the piece the time falls in (at a knot, the piece that
        starts there); ``stage`` the index of the stage.
        """
        t = np.asarray(t, dtype=float)
        k = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.h) - 1)
        tau = np.clip(t - self.t[k], 0.0, self.h[k])
        half = 0.5 * self.h[k]
        a0, m, a1 = self.alpha[k], self.mu[k], self.alpha[k + 1]
        j1, j2 = (m - a0) / half, (a1 - m) / half
        first = tau < half
        # the second piece integrated from the stage's midpoint
        vm = self.v[k] + half * (a0 + m) / 2
        sm_ = self.s[k] + self.v[k] * half + half * half * (2 * a0 + m) / 6
        r = tau - half
        v = np.where(first, self.v[k] + a0 * tau + 0.5 * j1 * tau * tau,
                     vm + m * r + 0.5 * j2 * r * r)
        s = np.where(first, self.s[k] + self.v[k] * tau + 0.5 * a0 * tau**2 + j1 * tau**3 / 6,
                     sm_ + vm * r + 0.5 * m * r * r + j2 * r**3 / 6)
        a = np.where(first, a0 + j1 * tau, m + j2 * r)
        j = np.where(first, j1, j2)
        s = np.clip(s, self.s[k], self.s[k + 1])
        return s, np.maximum(v, 0.0), a, j, k


def _alpha(mu: np.ndarray, h: np.ndarray, first, last, periodic: bool) -> np.ndarray:
    """The grid points' accelerations from the midpoint knots (module docstring).

    ``first`` / ``last``: a fixed acceleration at that end (the ramp of a rest end), or
    None for a moving end (held at the nearest knot's value).
    """
    al = np.empty(len(mu) + 1)
    al[1:-1] = (h[1:] * mu[:-1] + h[:-1] * mu[1:]) / (h[:-1] + h[1:])
    if periodic:
        al[0] = al[-1] = (h[0] * mu[-1] + h[-1] * mu[0]) / (h[-1] + h[0])
    else:
        al[0] = mu[0] if first is None else first
        al[-1] = mu[-1] if last is None else last
    return al


def _solve_mu(h: np.ndarray, dv: np.ndarray, first, last, periodic: bool) -> np.ndarray:
    """The knots that give every stage its speed change, for fixed stage times.

    ``h_k (alpha_k + 2 mu_k + alpha_{k+1}) / 4 = dv_k`` with ``alpha`` linear in mu
    (:func:`_alpha`): tridiagonal (cyclic on a lap), diagonally dominant.
    """
    n = len(h)
    w_prev = np.zeros(n)  # weight of mu_{k-1} in alpha_k
    w_self_a = np.zeros(n)  # weight of mu_k in alpha_k
    w_self_b = np.zeros(n)  # weight of mu_k in alpha_{k+1}
    w_next = np.zeros(n)  # weight of mu_{k+1} in alpha_{k+1}
    rhs = np.array(dv, dtype=float)
    hs = h[:-1] + h[1:]
    w_prev[1:] = h[1:] / hs
    w_self_a[1:] = h[:-1] / hs
    w_self_b[:-1] = h[1:] / hs
    w_next[:-1] = h[:-1] / hs
    if periodic:
        hw = h[-1] + h[0]
        w_prev[0], w_self_a[0] = h[0] / hw, h[-1] / hw
        w_self_b[-1], w_next[-1] = h[0] / hw, h[-1] / hw
    else:
        if first is None:
            w_self_a[0] = 1.0
        else:
            rhs[0] -= h[0] * first / 4
        if last is None:
            w_self_b[-1] = 1.0
        else:
            rhs[-1] -= h[-1] * last / 4
    diag = (w_self_a + 2.0 + w_self_b) * h / 4
    lower = w_prev * h / 4  # coefficient of mu_{k-1} in row k
    upper = w_next * h / 4  # coefficient of mu_{k+1} in row k
    if n == 1 and not periodic:
        return rhs / diag
    if periodic:
        from scipy.sparse import diags
        from scipy.sparse.linalg import spsolve

        A = diags([lower[1:], diag, upper[:-1]], [-1, 0, 1], shape=(n, n), format="lil")
        A[0, n - 1] += lower[0]
        A[n - 1, 0] += upper[-1]
        return np.asarray(spsolve(A.tocsr(), rhs), dtype=float)
    ab = np.zeros((3, n))
    ab[0, 1:] = upper[:-1]
    ab[1] = diag
    ab[2, :-1] = lower[1:]
    return solve_banded((1, 1), ab, rhs)


def reconstruct(s: np.ndarray, v: np.ndarray, periodic: bool = False) -> JerkProfile:
    """The piecewise-linear-acceleration profile through the grid's speeds.

    A stop inside the course (a grid point at rest, at a curvature jump) divides it into
    pieces from rest to rest, each built as :func:`_reconstruct_piece` describes; the
    acceleration is 0 at the stop.
    """
    s = np.asarray(s, dtype=float)
    v = np.asarray(v, dtype=float)
    stops = np.flatnonzero(v[1:-1] == 0.0) + 1
    if not len(stops):
        return _reconstruct_piece(s, v, periodic)
    if periodic:
        raise ValueError("a periodic lap cannot stop inside")
    cuts = [0, *stops.tolist(), len(s) - 1]
    parts = [_reconstruct_piece(s[a:b + 1], v[a:b + 1], False)
             for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
    t0 = np.cumsum([0.0] + [p.duration for p in parts[:-1]])
    return JerkProfile(
        s=s.copy(),
        t=np.concatenate([parts[0].t[:1]] + [p.t[1:] + o for p, o in zip(parts, t0, strict=True)]),
        v=v.copy(),
        alpha=np.concatenate([parts[0].alpha[:1]] + [p.alpha[1:] for p in parts]),
        mu=np.concatenate([p.mu for p in parts]),
        h=np.concatenate([p.h for p in parts]),
    )


def _reconstruct_piece(s: np.ndarray, v: np.ndarray, periodic: bool = False) -> JerkProfile:
    """The piecewise-linear-acceleration profile through the grid's speeds, no stop inside.

    A stage that starts or ends at rest is one linear piece (the S-curve's ramp from or
    to zero acceleration: duration ``3 Delta / V``, acceleration ``2 V^2 / (3 Delta)``
    at its moving end, ``V`` the speed there); the other stages have their knot at
    their midpoint (module docstring).

    Parameters
    ----------
    s, v : ndarray, shape (N+1,)
        Grid arc lengths (m) and speeds (m/s); no stage at rest at both ends.
    periodic : bool
        A periodic lap (the knots wrap around).

    Returns
    -------
    JerkProfile

    Raises
    ------
    ValueError
        If no such profile exists for these speeds (a stage whose distance the speeds
        cannot cover with that shape).
    """
    s = np.asarray(s, dtype=float)
    v = np.asarray(v, dtype=float)
    D = np.diff(s)
    dv = np.diff(v)
    n = len(D)
    rest_start = not periodic and v[0] == 0.0
    rest_end = not periodic and v[-1] == 0.0
    lo = 1 if rest_start else 0
    hi = n - 1 if rest_end else n
    if hi - lo < 1 or (rest_start and v[1] <= 0) or (rest_end and v[-2] <= 0):
        raise ValueError("a jerk-limited profile needs a stage that is not at rest")
    h = np.empty(n)
    mu = np.empty(n)
    al = np.empty(n + 1)
    if rest_start:  # ramp from rest: s = j t^3 / 6, v = j t^2 / 2
        h[0] = 3.0 * D[0] / v[1]
        al[0], al[1] = 0.0, 2.0 * v[1] / h[0]
        mu[0] = 0.5 * al[1]
    if rest_end:
        h[-1] = 3.0 * D[-1] / v[-2]
        al[-1], al[-2] = 0.0, -2.0 * v[-2] / h[-1]
        mu[-1] = 0.5 * al[-2]
    inner = slice(lo, hi)
    Di, dvi = D[inner], dv[inner]
    w = 0.5 * (v[lo:hi] + v[lo + 1:hi + 1])
    hi_ = Di / w
    first = al[1] if rest_start else None
    last = al[-2] if rest_end else None
    for _ in range(MAX_ROUNDS):
        mui = _solve_mu(hi_, dvi, first, last, periodic)
        ali = _alpha(mui, hi_, first, last, periodic)
        c = (ali[:-1] - ali[1:]) / 12.0  # Delta = w h + c h^2
        disc = w * w + 4.0 * c * Di
        if not np.all(disc > 0):
            k = int(np.argmin(disc)) + lo
            raise ValueError(f"no piecewise-linear acceleration covers the stage at "
                             f"s = {s[k]:.6g} m with these speeds")
        h_new = 2.0 * Di / (w + np.sqrt(disc))
        change = float(np.max(np.abs(h_new - hi_) / h_new))
        hi_ = h_new
        if change <= H_RTOL:
            break
    mui = _solve_mu(hi_, dvi, first, last, periodic)
    ali = _alpha(mui, hi_, first, last, periodic)
    h[inner], mu[inner] = hi_, mui
    al[lo:hi + 1] = ali
    t = np.concatenate([[0.0], np.cumsum(h)])
    if not math.isfinite(t[-1]):
        raise ValueError("the profile's stage times are not finite")
    return JerkProfile(s=s.copy(), t=t, v=v.copy(), alpha=al, mu=mu, h=h)
