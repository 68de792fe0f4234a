"""Compiled inner loop of :class:`~slipplan.planning.result.InteriorCheck` (numba).

The check's interpolated stages (those short against the course, inside one piece
between joints) take every cone and row at fractions of the stage from the cubic
through the coefficients of four grid points around it, evaluate its utilisation at
the stage's state ``(u_i, x_i + f (x_{i+1} - x_i))``, and keep the parabola peak of the
stage's most utilised constraint. In numpy that is a dozen array passes with their
temporaries (about 2 ms at 1000 stages, more than the whole plan); compiled, one loop
over the stages. The numbers are those of the numpy path up to rounding (the Lagrange
weights and sums are formed in another order; tests/test_native_tiers.py compares the
two).

The constraint form is the discretisation's (a cone ``|a u + b x| <= r``, a row
``|alpha u + beta x| <= gamma``, :mod:`slipplan.slipmodel`); the physics that gives the
coefficients is not repeated here. The speed bound, a function of the curvature
(:func:`slipplan.slipmodel.speed_cap`), stays in numpy: this loop returns the
interpolated curvature for it.

This module imports numba, so it is imported only by a process that already runs the
compiled native kernel (:mod:`.native_backend`, "Why numba").
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["interpolated_peaks", "parabola_peaks"]


@njit(cache=True, error_model="numpy", nogil=True, inline="always")
def _row_peak(y, f):  # pragma: no cover - compiled
    """The largest value over ``[f[0], f[-1]]`` of samples ``y`` at ``f``, with the
    parabola through every three neighbours (:func:`~slipplan.planning.result.
    _parabola_peak` for one row)."""
    K = y.shape[0]
    peak = y[0]
    for k in range(1, K):
        if y[k] > peak:
            peak = y[k]
    for k in range(1, K - 1):
        f0 = f[k - 1]
        f1 = f[k]
        f2 = f[k + 1]
        d01 = (y[k] - y[k - 1]) / (f1 - f0)
        d12 = (y[k + 1] - y[k]) / (f2 - f1)
        cc = (d12 - d01) / (f2 - f0)
        if cc < 0.0:
            t = min(max(0.5 * (f0 + f1) - d01 / (2.0 * cc), f0), f2)
            v = y[k - 1] + d01 * (t - f0) + cc * (t - f0) * (t - f1)
            if v > peak:
                peak = v
    return peak


@njit(cache=True, error_model="numpy", nogil=True)
def interpolated_peaks(s, x, u, stages, window, fractions, ca_r, cv_r, ra_r, rv_r, kap_r,
                       ca_l, cv_l, ra_l, rv_l, kap_l, radius, bound, ends0, ends1,
                       load, ratio, kappa_in):  # pragma: no cover - compiled
    """Peak utilisation of the cones and rows inside every interpolated stage.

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
    ends0, ends1 : (N, C+R) float
        Every cone's and row's utilisation at the stage's start and end.
    load, ratio : (M,) float, out
        The parabola peak of each stage's most utilised constraint (samples, ends
        included) and its ratio to that constraint's larger end value (infinite when
        both ends are 0).
    kappa_in : (F M,) float, out
        The interpolated curvature, fraction-major.
    """
    M = stages.shape[0]
    F = fractions.shape[0]
    C = radius.shape[0]
    R = bound.shape[0]
    n = C + R
    if n == 0:
        load[:] = 0.0
        ratio[:] = 1.0
    vals = np.empty((n, F + 2))
    w = np.empty(4)
    f = np.empty(F + 2)
    f[0] = 0.0
    f[F + 1] = 1.0
    for q in range(F):
        f[q + 1] = fractions[q]
    den = np.empty(4)
    for m in range(M if n else 0):
        i = stages[m]
        w0 = window[m]
        d = s[i + 1] - s[i]
        ui = u[i]
        for c in range(n):
            vals[c, 0] = ends0[i, c]
            vals[c, F + 1] = ends1[i, c]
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
            kap = 0.0
            for k in range(4):
                p = w0 + k
                kap += w[k] * (kap_r[p] if p <= i else kap_l[p])
            kappa_in[q * M + m] = kap
            for j in range(C):
                a0 = 0.0
                a1 = 0.0
                b0 = 0.0
                b1 = 0.0
                for k in range(4):
                    p = w0 + k
                    ca = ca_r if p <= i else ca_l  # the stage leaving p, or arriving
                    cv = cv_r if p <= i else cv_l
                    wk = w[k]
                    a0 += wk * ca[p, j, 0]
                    a1 += wk * ca[p, j, 1]
                    b0 += wk * cv[p, j, 0]
                    b1 += wk * cv[p, j, 1]
                e0 = a0 * ui + b0 * xi
                e1 = a1 * ui + b1 * xi
                vals[j, q + 1] = math.sqrt(e0 * e0 + e1 * e1) / radius[j]
            for j in range(R):
                a = 0.0
                b = 0.0
                for k in range(4):
                    p = w0 + k
                    ra = ra_r if p <= i else ra_l
                    rv = rv_r if p <= i else rv_l
                    a += w[k] * ra[p, j]
                    b += w[k] * rv[p, j]
                vals[C + j, q + 1] = abs(a * ui + b * xi) / bound[j]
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
        peak = _row_peak(vals[jb], f)
        load[m] = peak
        ends = max(vals[jb, 0], vals[jb, F + 1])
        ratio[m] = max(peak / ends, 1.0) if ends > 0.0 else math.inf


@njit(cache=True, error_model="numpy", nogil=True)
def parabola_peaks(values, f, out):  # pragma: no cover - compiled
    """:func:`slipplan.planning.result._parabola_peak` of every row of ``values``
    (shape (M, K), samples at the positions ``f``) into ``out`` (shape (M,))."""
    for m in range(values.shape[0]):
        out[m] = _row_peak(values[m], f)
