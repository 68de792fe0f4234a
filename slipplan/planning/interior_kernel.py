"""Compiled inner loop of :class:`~slipplan.planning.result.InteriorCheck` (numba).

The check's interpolated stages (those short against the course, inside one piece
between joints) take every cone and row at fractions of the stage from the cubic
through the coefficients of four grid points around it, evaluate its utilisation at
the stage's state ``(u_i, x_i + f (x_{i+1} - x_i))``, and keep the parabola peak of the
stage's most utilised constraint. In numpy that is a dozen array passes with their
temporaries (about 2 ms at 1000 stages, more than the whole plan); compiled, one loop
over the stages. The same loop first takes every constraint at both ends of every
stage (:func:`~slipplan.planning.result.stage_utilisation`, which the check's samples
include and :func:`~slipplan.planning.result.build_plan` reuses), so that one pass over
the coefficients serves both. The numbers are those of the numpy path up to rounding
(the Lagrange weights and sums are formed in another order; tests/test_native_tiers.py
compares the two).

The constraint form is the discretisation's (a cone ``|a u + b x| <= r``, a row
``|alpha u + beta x| <= gamma``, :mod:`slipplan.slipmodel`); the physics that gives the
coefficients is not repeated here. The speed bound inside a stage, a function of the
curvature (:func:`slipplan.slipmodel.speed_cap`), stays in numpy: this loop returns the
interpolated curvature for it, once per check, and :func:`speed_peaks` takes the speed's
utilisation against it (:func:`slipplan.slipmodel.speed_utilisation`, ``sqrt(v^2 /
v2_upper)``).

This module imports numba, so it is imported only by a process that already runs the
compiled native kernel (:mod:`.native_backend`, "Why numba").
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["interpolated_peaks", "speed_peaks"]


@njit(cache=True, error_model="numpy", nogil=True, inline="always")
def _row_peak(y, f, inv):  # pragma: no cover - compiled
    """The largest value over ``[f[0], f[-1]]`` of samples ``y`` at ``f``, with the
    parabola through every three neighbours (:func:`~slipplan.planning.result.
    parabola_peak` for one row); ``inv`` from :func:`_samples` for ``f``."""
    K = y.shape[0]
    peak = y[0]
    for k in range(1, K):
        if y[k] > peak:
            peak = y[k]
    for k in range(1, K - 1):
        f0 = f[k - 1]
        f1 = f[k]
        d01 = (y[k] - y[k - 1]) * inv[0, k - 1]
        d12 = (y[k + 1] - y[k]) * inv[0, k]
        cc = (d12 - d01) * inv[1, k - 1]
        if cc < 0.0:
            t = min(max(0.5 * (f0 + f1) - d01 / (2.0 * cc), f0), f[k + 1])
            v = y[k - 1] + d01 * (t - f0) + cc * (t - f0) * (t - f1)
            if v > peak:
                peak = v
    return peak


@njit(cache=True, error_model="numpy", nogil=True)
def _samples(fractions):  # pragma: no cover - compiled
    """A stage's sample positions ``f`` (0, the fractions, 1), and ``1 / (f[k+1] -
    f[k])`` and ``1 / (f[k+2] - f[k])`` as the rows of ``inv`` (the same for every
    stage: :func:`_row_peak` multiplies instead of dividing)."""
    F = fractions.shape[0]
    f = np.empty(F + 2)
    f[0] = 0.0
    f[F + 1] = 1.0
    for q in range(F):
        f[q + 1] = fractions[q]
    K = F + 2
    inv = np.zeros((2, K))
    for k in range(K - 1):
        inv[0, k] = 1.0 / (f[k + 1] - f[k])
    for k in range(K - 2):
        inv[1, k] = 1.0 / (f[k + 2] - f[k])
    return f, inv


@njit(cache=True, error_model="numpy", nogil=True, inline="always")
def _speed_util(x, upper):  # pragma: no cover - compiled
    """:func:`slipplan.slipmodel.speed_utilisation` of one point: ``sqrt(x / upper)``,
    0 at rest, infinite above a zero bound (a stop)."""
    if upper <= 0.0:
        return math.inf if x > 0.0 else 0.0
    return math.sqrt(max(x, 0.0) / upper)


@njit(cache=True, error_model="numpy", nogil=True)
def _gather(k, p, ui, kap, ca, cv, ra, rv, gk, gc, gr):  # pragma: no cover - compiled
    """Grid point p's curvature and coefficients (those of one side, the stage's u
    applied to the u terms) as the k-th of a stage's four points."""
    gk[k] = kap[p]
    for j in range(gc.shape[1]):
        gc[k, j, 0] = ca[p, j, 0] * ui
        gc[k, j, 1] = ca[p, j, 1] * ui
        gc[k, j, 2] = cv[p, j, 0]
        gc[k, j, 3] = cv[p, j, 1]
    for j in range(gr.shape[1]):
        gr[k, j, 0] = ra[p, j] * ui
        gr[k, j, 1] = rv[p, j]


@njit(cache=True, error_model="numpy", nogil=True)
def interpolated_peaks(s, x, u, stages, window, fractions, ca_r, cv_r, ra_r, rv_r, kap_r,
                       ca_l, cv_l, ra_l, rv_l, kap_l, radius, bound, up_r, up_l,
                       c0, r0, sp0, c1, r1, sp1, load, ratio,
                       kappa_in):  # pragma: no cover - compiled
    """Every constraint's utilisation at both ends of every stage, and the peak
    utilisation of the cones and rows inside every interpolated stage.

    Parameters
    ----------
    s, x : (N+1,) float
        Grid arc lengths (m) and squared speeds ((m/s)^2).
    u : (N,) float
        Stage accelerations, m/s^2.
    stages, window : (M,) int
        The interpolated stages and the first of the four grid points of each one's cubic.
    fractions : (F,) float
        Where inside a stage, as fractions of it.
    ca_r, cv_r : (N+1, C, 2) float
        Cone coefficients of ``u`` and ``x`` at the right limits of the grid points
        (the stage leaving), ``ca_l, cv_l`` at the left limits.
    ra_r, rv_r, ra_l, rv_l : (N+1, R) float
        Row coefficients likewise.
    kap_r, kap_l : (N+1,) float
        Curvature at the right and left limits, 1/m.
    radius : (C,), bound : (R,) float
        Cone radii and row bounds.
    up_r, up_l : (N+1,) float
        Squared-speed bounds at the right and left limits, (m/s)^2.
    c0, r0, sp0 : (N, C), (N, R), (N,) float, out
        The cones', rows' and speed's utilisation at each stage's start ``(u_i, x_i)``
        (right limits), :func:`~slipplan.planning.result.stage_utilisation`'s ``start``.
    c1, r1, sp1 : float, out
        Likewise at each stage's end ``(u_i, x_{i+1})`` (left limits).
    load, ratio : (M,) float, out
        The parabola peak of each stage's most utilised constraint (samples, ends
        included) and its ratio to that constraint's larger end value (infinite when
        both ends are 0).
    kappa_in : (F M,) float, out
        The interpolated curvature, fraction-major.
    """
    N = u.shape[0]
    M = stages.shape[0]
    F = fractions.shape[0]
    C = radius.shape[0]
    R = bound.shape[0]
    n = C + R
    for i in range(N):  # the stages' ends
        ui = u[i]
        xa = x[i]
        xb = x[i + 1]
        for j in range(C):
            e0 = ca_r[i, j, 0] * ui + cv_r[i, j, 0] * xa
            e1 = ca_r[i, j, 1] * ui + cv_r[i, j, 1] * xa
            c0[i, j] = math.sqrt(e0 * e0 + e1 * e1) / radius[j]
            e0 = ca_l[i + 1, j, 0] * ui + cv_l[i + 1, j, 0] * xb
            e1 = ca_l[i + 1, j, 1] * ui + cv_l[i + 1, j, 1] * xb
            c1[i, j] = math.sqrt(e0 * e0 + e1 * e1) / radius[j]
        for j in range(R):
            r0[i, j] = abs(ra_r[i, j] * ui + rv_r[i, j] * xa) / bound[j]
            r1[i, j] = abs(ra_l[i + 1, j] * ui + rv_l[i + 1, j] * xb) / bound[j]
        sp0[i] = _speed_util(xa, up_r[i])
        sp1[i] = _speed_util(xb, up_l[i + 1])
    if n == 0:
        load[:] = 0.0
        ratio[:] = 1.0
    vals = np.empty((n, F + 2))
    w = np.empty(4)
    f, inv = _samples(fractions)
    den = np.empty(4)
    # each stage's four grid points' coefficients, the stage leaving a point up to the
    # stage's start (right limits), the stage arriving at one from its end (left limits)
    gc = np.empty((4, C, 4))
    gr = np.empty((4, R, 2))
    gk = np.empty(4)
    for m in range(M):
        i = stages[m]
        w0 = window[m]
        d = s[i + 1] - s[i]
        ui = u[i]
        for c in range(C):
            vals[c, 0] = c0[i, c]
            vals[c, F + 1] = c1[i, c]
        for c in range(R):
            vals[C + c, 0] = r0[i, c]
            vals[C + c, F + 1] = r1[i, c]
        for k in range(4):
            p = w0 + k
            if p <= i:
                _gather(k, p, ui, kap_r, ca_r, cv_r, ra_r, rv_r, gk, gc, gr)
            else:
                _gather(k, p, ui, kap_l, ca_l, cv_l, ra_l, rv_l, gk, gc, gr)
        for k in range(4):  # the Lagrange denominators: the stage's, not the fraction's
            dk = 1.0
            for ll in range(4):
                if ll != k:
                    dk *= s[w0 + k] - s[w0 + ll]
            den[k] = 1.0 / dk
        for q in range(F):
            at = s[i] + d * fractions[q]
            for k in range(4):
                num = 1.0
                for ll in range(4):
                    if ll != k:
                        num *= at - s[w0 + ll]
                w[k] = num * den[k]
            xi = x[i] + (x[i + 1] - x[i]) * fractions[q]
            kappa_in[q * M + m] = w[0] * gk[0] + w[1] * gk[1] + w[2] * gk[2] + w[3] * gk[3]
            for j in range(C):
                e0 = 0.0
                e1 = 0.0
                for k in range(4):
                    wk = w[k]
                    e0 += wk * (gc[k, j, 0] + gc[k, j, 2] * xi)
                    e1 += wk * (gc[k, j, 1] + gc[k, j, 3] * xi)
                vals[j, q + 1] = math.sqrt(e0 * e0 + e1 * e1) / radius[j]
            for j in range(R):
                a = 0.0
                for k in range(4):
                    a += w[k] * (gr[k, j, 0] + gr[k, j, 1] * xi)
                vals[C + j, q + 1] = abs(a) / bound[j]
        if n == 0:
            continue
        # the stage's most utilised constraint (the first of equals, as numpy's argmax)
        best = -math.inf
        jb = 0
        for c in range(n):
            top = vals[c, 0]
            for k in range(1, F + 2):
                if vals[c, k] > top:
                    top = vals[c, k]
            if top > best:
                best = top
                jb = c
        peak = _row_peak(vals[jb], f, inv)
        load[m] = peak
        ends = max(vals[jb, 0], vals[jb, F + 1])
        ratio[m] = max(peak / ends, 1.0) if ends > 0.0 else math.inf


@njit(cache=True, error_model="numpy", nogil=True)
def speed_peaks(x, stages, fractions, cap2_in, sp0, sp1, out):  # pragma: no cover
    """The parabola peak of the speed utilisation inside every interpolated stage.

    ``x`` (N+1,) squared speeds, ``stages`` (M,), ``fractions`` (F,), ``cap2_in`` (F M,)
    the squared-speed bound at the interpolated points (fraction-major, (m/s)^2),
    ``sp0, sp1`` (N,) the speed utilisation at the stages' ends; ``out`` (M,).
    """
    M = stages.shape[0]
    F = fractions.shape[0]
    y = np.empty(F + 2)
    f, inv = _samples(fractions)
    for m in range(M):
        i = stages[m]
        y[0] = sp0[i]
        y[F + 1] = sp1[i]
        for q in range(F):
            xi = x[i] + (x[i + 1] - x[i]) * fractions[q]
            y[q + 1] = _speed_util(xi, cap2_in[q * M + m])
        out[m] = _row_peak(y, f, inv)
