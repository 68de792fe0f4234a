r"""Compiled kernel of the ``native`` backend: TOPP-RA's passes in closed form.

Everything here works on plain float arrays; :mod:`.native_backend` turns a
:class:`~slipplan.planning.discretisation.Discretisation` into them and the results
back into plans and errors.

The per-stage problem
---------------------
Stage ``i`` joins grid points ``s_i`` and ``s_{i+1}`` (length ``Delta``); its path
acceleration ``u`` is constant, so ``x_{i+1} = x + 2 Delta u`` with ``x = x_i = v_i^2``.
Every constraint of :mod:`.discretisation` is imposed at both ends, so in the plane
``(u, x)`` the stage sees

- each cone (friction circle, disc tipping) twice: ``|a u + b x| <= r`` with ``(a, b)``
  the ``cone_accel_coef`` and ``cone_v2_coef`` at the right limit of ``s_i``, and,
  substituting ``x_{i+1}``, ``(a' + 2 Delta b', b')`` from those at the left limit of
  ``s_{i+1}``;
- each row (wheel acceleration, rotational slip, rectangle tipping) twice:
  ``|alpha u + beta x| <= gamma``, at the end again with ``alpha' + 2 Delta beta'``;
- ``0 <= x <= v2_upper_i``;
- the next set: ``lo_{i+1} <= x + 2 Delta u <= hi_{i+1}``, where ``K_{i+1} = [lo_{i+1},
  hi_{i+1}]`` is the controllable set of the next point (backward pass) or the set the
  forward pass must land in.

All of these are convex in ``(u, x)``, so the stage's feasible set ``F`` is convex.

At a fixed x every constraint is an interval of u
-------------------------------------------------
*Cone.* ``|a u + b x|^2 = |a|^2 u^2 + 2 (a.b) x u + |b|^2 x^2 <= r^2`` is a quadratic in
u. With ``|a|^2 |b|^2 - (a.b)^2 = (a x b)^2`` (``a x b = a_1 b_2 - a_2 b_1``) its roots are

    u = c x -/+ s(x),   c = -(a.b) / |a|^2,   s(x) = sqrt(w^2 - q^2 x^2),
    w = r / |a|,   q = |a x b| / |a|^2.

Geometrically: ``u`` can cancel the part of ``b x`` along ``a`` (the centre ``c x``), not
the part across it; the interval is empty above ``x = w / q = r |a| / |a x b|`` (the
cone's maximum-velocity point, where the interval shrinks to ``u = c x`` and ``s`` has
a vertical tangent). ``s`` is evaluated as ``sqrt((w - q x)(w + q x))``, which keeps its
relative accuracy near that point.

*Row.* ``alpha != 0``: ``u = c x -/+ w`` with ``c = -beta/alpha`` and ``w = gamma /
|alpha|``: a cone with ``q = 0``. Both families are therefore stored as one triple
``(c, w, q)`` per constraint; this module calls them "bands".

*x-only constraints.* ``|a| = 0`` (an object at the instantaneous centre of rotation, or
an end-of-stage ``a' = 0``) leaves ``|b| x <= r``, and ``alpha = 0`` (rotational slip
and tipping rows on a straight line) leaves ``|beta| x <= gamma``: they do not involve
u and become caps on x. Below ``|a| <= COEFF_TINY`` (and ``|alpha| <= COEFF_TINY``) a
constraint is treated as x-only. That is exact at 0 and otherwise conservative by at
most ``COEFF_TINY u_max / r`` relative in x (with ``u_max`` the largest acceleration
any other constraint allows), about 1e-8 on any physical problem, while it keeps
``c, w, q`` (which grow like ``1 / |a|^2``) finite.

*Next set.* ``(lo' - x) / (2 Delta) <= u <= (hi' - x) / (2 Delta)``: linear in x.

The feasible x form an interval, found by scalar root finding
--------------------------------------------------------------
Let ``H(x)`` be the smallest upper end and ``L(x)`` the largest lower end of these
intervals. Each upper end ``c x + s(x)`` is concave (``s`` is the square root of a
concave non-negative quadratic) and each lower end ``c x - s(x)`` convex; the next-set
ends are linear. So ``H`` is concave, ``L`` convex and

    g(x) = H(x) - L(x)

is concave on ``[0, X]``, where ``X`` is the smallest of ``v2_upper_i``, the x-only caps
and the cones' maximum-velocity points. ``K_i = {x in [0, X] : g(x) >= 0}`` (the
projection of the convex ``F``) is an interval ``[lo_i, hi_i]``. Its ends are found as
follows (:func:`_stage_set`):

1. ``g(X) >= 0`` gives ``hi_i = X``; ``g(0) >= 0`` gives ``lo_i = 0`` (known without
   evaluation when ``lo' <= 0 <= hi'``: ``u = 0`` then satisfies every constraint at
   ``x = 0``, the usual case).
2. If neither end is feasible, a feasible point is looked for: first the midpoint of
   ``K_{i+1}`` (a good guess on fine grids), then the cutting-plane method of Kelley on
   the concave ``g``: the tangents at the two ends of the bracket bound ``g`` from
   above; their intersection is the next trial point, and if the bound there is
   negative the stage is proven infeasible.
3. Each remaining end is a root of ``g`` between a feasible point ``a`` and an
   infeasible one ``b``, found by :func:`_root`. For a concave function a tangent lies
   above the graph, so a Newton step from ``b`` lands between the root and ``b``: it
   converges monotonically from the outside, quadratically where ``g`` is smooth and in
   finitely many steps where the root sits at a kink (a change of the active
   constraint, where any one-sided derivative is a supergradient and the argument still
   holds). A chord between ``a`` and ``b`` lies below the graph, so its zero is
   feasible: a secant step moves ``a`` to within about one Newton step of the root and
   certifies the returned end. Safeguards: at a cone's maximum-velocity point ``s``
   has a vertical tangent (``g' = -inf``) and the Newton step from ``b`` is empty; the
   step is then taken from ``a`` (which overshoots to the outside, again by concavity),
   or at the next-set value ``hi'`` (or ``lo'``), a good guess, or by bisection. Every
   trial point is classified by the sign of ``g``, so the bracket ``[a, b]`` always
   holds the root whatever the step, and the iteration count is capped
   (``MAX_ROOT_ITER``).

The end returned is always the feasible side ``a``: the sets are inner approximations,
so a profile built on them never needs more than the constraints allow.

The passes
----------
*Backward* (:func:`backward_pass`): ``K_N = [x_end, x_end]``, then ``K_i`` from
``K_{i+1}`` for ``i = N-1 ... 0``; an empty ``K_i`` stops the pass (the problem cannot
be driven from ``s_i`` on and still end at ``x_end``).

*Forward* (:func:`forward_pass`): from ``x_0`` in ``K_0``, ``u_i = H(x_i)``, the largest
acceleration that keeps ``x_{i+1}`` in ``K_{i+1}`` (the greedy step of TOPP-RA, which is
time-optimal for this discretisation): a closed-form interval intersection, one
evaluation of the bands per stage.

*Periodic laps* (:func:`periodic_seam`): the largest seam value ``t`` with ``t`` in
``K_0`` when ``K_N = {t}``. The set ``S`` of pairs ``(x_0, x_N)`` joined by a feasible
profile is convex (all constraints are jointly convex), so the seam values that close a
lap form an interval. Testing ``t`` with a point target ``K_N = {t}`` costs a backward
pass per trial, and above the seam that pass usually meets an empty set somewhere on
the lap (the exit of the last bend cannot reach ``t``), which gives no value to
interpolate: bisection, about 30 passes. Instead, one backward pass with a free end
``K_N = [0, v2_upper_N]`` is made, and a trial ``t`` costs one forward pass of the
*reachable sets* on those sets (:func:`_reach_value`): from ``R_0 = {t}``, ``R_{i+1}``
is the union over ``x`` in ``R_i`` of ``[x + 2 Delta L(x), x + 2 Delta H(x)]``, that is
``[min l, max m]`` with ``l`` convex and ``m`` concave, attained at the ends of ``R_i``
except where the slope of ``m`` (``l``) changes sign inside, which is bisected. The end
values reachable from ``t`` form the interval ``R_N`` (a projection of ``S``), so ``t``
closes a lap iff ``r_lo_N(t) <= t <= r_hi_N(t)``, and ``h(t) = min(r_hi_N(t) - t, t -
r_lo_N(t))`` is concave and finite on the whole search range. Its right root is found
with the derivative-free form of the two-sided scheme: the line through two infeasible
points right of the root lies above a concave ``h`` at the root, so its zero is
infeasible or the root itself (a secant from the outside, superlinear), and the chord
from a feasible point to an infeasible one gives a feasible point; every trial is
classified by its sign, so the bracket is always valid. (The greedy profile's end value
is not ``r_hi_N``: see the next paragraph.)
The seam found is then certified by one backward pass with ``K_N = {t}``, whose sets the
final forward pass uses (so the lap closes exactly); at the root itself the lap closes
only tangentially and the inner approximations of the sets may miss it, so ``t`` is
lowered by 1e-10 to 1e-8 (relative) until the certificate holds; should it still fail,
the point-target bisection above is the fallback. Cost: two backward passes and about
five reachable-set passes.

*The greedy step is not always optimal on this discretisation.* TOPP-RA's greedy
profile is the time-optimal one when the stage sets have the lattice property: the
next value the greedy step reaches, ``m(x) = x + 2 Delta H(x)``, does not decrease with
``x``. Here the end-of-stage constraints act on ``(u_i, x_{i+1})``, and ``m`` decreases
where ``H' < -1 / (2 Delta)``: just below a cone's maximum-velocity point (vertical
tangent of ``H``), and for a row whose end-of-stage coefficient ``alpha' + 2 Delta
beta'`` has the opposite sign of ``alpha'`` (for the wheel-acceleration rows: the
curvature changes by more than about ``2 / T`` within one stage). There a slightly
slower ``x_i`` gives a faster ``x_{i+1}``, and the exact optimum (CasADi) trades the
two, together with the braking before it.
The forward pass flags every stage where ``1 + 2 Delta H'(x_i) < 0`` (``conflicts``;
the backend reports their number as ``greedy_conflicts``). Where there is none on an
open course, ``m`` is nondecreasing on ``[lo_i, x_i]`` (it is concave), so by induction
the greedy profile lies above every feasible profile and is the optimum (proven, up to
the sets' resolution). Where there are conflicts (and for every periodic lap, whose
seam argument needs the lattice property everywhere), :func:`envelope_pass` bounds
every feasible profile from above and so the optimum from below, and
:mod:`.native_polish` solves the problem exactly when that bound is not within the
asked tolerance. Without that step, on 200 random problems on coarse uniform grids
(60 to 120 points) 25 greedy profiles were slower than the optimum by more than 5e-4,
the worst by 14.8 % (a lap whose seam sits where the curvature falls from 42 to 2 1/m
within one stage: the greedy lap stops there, the optimum picks a lower seam and passes
at 0.1 m/s); the TOPP-RA backend has the same greedy step (27 of the same 200). The
gap shrinks under refinement faster than the discretisation error (one case: 1.6e-3 at
88 points, 3e-4 at 352, 3e-5 at 704, 1e-8 at 1408), so on the automatic grids the
envelope alone usually certifies the greedy profile (the bundled problems: within
2.6e-7 where it does).

*Braking* (:func:`braking_pass`): ``u_i = L(x_i)`` without the next set, for error
messages: where does braking as hard as allowed from a too fast start fail?

Tolerances
----------
- A trial point is feasible when ``g >= -eps`` with ``eps = G_RTOL (|H| + |L| + 2 x /
  (2 Delta)) + G_ATOL``: ``g`` is a difference of terms of those sizes (the next-set
  bound ``(hi' - x) / (2 Delta)`` loses absolute accuracy ``~ 1e-16 x / Delta``), and
  without this slack single-point sets such as ``K_N = {x_end}``, where ``g = 0``
  exactly in theory, would be rejected by rounding. The slack admits constraint
  violations of about 1e-12 relative, far below the 1e-4 at which
  :func:`~slipplan.planning.result.build_plan` refuses a profile.
- Roots are resolved to ``XTOL_REL x + XTOL_ABS``: 1e-11 relative in ``x = v^2``, which
  moves the traversal time by ~5e-12 relative, for at most one more Newton step.
- The periodic seam is resolved to ``SEAM_RTOL`` (1e-9 relative in x).

Why numba, and when it is not used
----------------------------------
The passes are sequential (stage i needs ``K_{i+1}``, stage i+1 needs ``x_i``), so they
cannot be vectorised with numpy, and interpreted Python costs about 100 times more per
stage than compiled code. numba compiles this module's plain-array functions on first
use, installs from wheels with no compiler on the user's machine, and caches the
machine code on disk (``cache=True``: next to this file, or in the user's cache
directory when the package directory is read-only). Cython, mypyc and cffi would need a
C compiler at install time for slipplan's source install (or a wheel build per
platform, which the project does not have).

The cache removes the compile time (several seconds, once per installation and kernel
version) but not numba's own start-up in each process: importing numba and the first
call of any cached function cost about 0.35 s together, more than the interpreted
kernel needs for a whole plan of a few thousand stages (tens of ms). So this file is
also loaded a second time, with :data:`INTERPRETED` set and ``njit`` a no-op: the same
functions run by the interpreter, one copy of the algorithm.
:mod:`.native_backend` picks the interpreted module while a process's interpreted
kernel time stays below numba's start-up cost and the compiled one after (a one-shot
``slipplan plan`` never imports numba; a sweep or a control loop switches after a few
plans). numba is imported only here, so ``import slipplan`` never pays for it.
"""

from __future__ import annotations

import math

import numpy as np

#: True in the interpreted copy of this module: :mod:`.native_backend` sets it in the
#: copy's namespace before running it (see "Why numba"); the compiled module is the one
#: ``import slipplan.planning.native_kernel`` gives.
INTERPRETED = bool(globals().get("INTERPRETED", False))

if INTERPRETED:

    def njit(*args, **kwargs):
        """No-op stand-in for numba.njit: the functions run interpreted."""
        return lambda function: function

else:
    from numba import njit

__all__ = [
    "INTERPRETED",
    "stage_bands",
    "stage_bands_vectorised",
    "backward_pass",
    "forward_pass",
    "braking_pass",
    "periodic_seam",
    "envelope_pass",
    "reach_interval",
    "reachable_end",
    "solve_tridiagonal",
    "solve_cyclic",
    "profile_time",
    "barrier_solve",
    "barrier_strictly_feasible",
    "COEFF_TINY",
    "G_RTOL",
    "G_ATOL",
    "XTOL_REL",
    "XTOL_ABS",
    "SEAM_RTOL",
    "MAX_ROOT_ITER",
]

#: |a| (cones) or |alpha| (rows) at or below which a constraint is treated as x-only.
COEFF_TINY = 1e-9
#: Relative slack on g = H - L when deciding whether a trial x is feasible.
G_RTOL = 1e-12
#: Absolute slack on g, m/s^2.
G_ATOL = 1e-15
#: Relative resolution of the ends of the controllable sets, in x = v^2.
XTOL_REL = 1e-11
#: Absolute resolution of the ends of the controllable sets, (m/s)^2.
XTOL_ABS = 1e-15
#: Relative resolution of the periodic seam value, in x.
SEAM_RTOL = 1e-9
#: Relative reductions of the seam value tried in turn by its certificate.
SEAM_BACKOFF = (0.0, 1e-10, 1e-9, 1e-8)
#: Relative margin on ``1 + 2 Delta H' < 0`` before a stage counts as a lattice conflict.
LATTICE_RTOL = 1e-9
#: Smallest fraction of the bracket a non-tangent (model) step must cut off.
MIN_CUT = 0.01
#: Iteration caps of the scalar searches (the usual count is 2-6).
MAX_ROOT_ITER = 100
MAX_SEAM_ITER = 200

_INF = math.inf
_NAN = math.nan

#: Status codes of periodic_seam.
SEAM_OK = 0
SEAM_EMPTY_SET = 1
SEAM_NOT_FROM_REST = 2

_JIT = {"cache": True, "error_model": "numpy", "nogil": True}


@njit(**_JIT)
def stage_bands(
    cone_accel_start,
    cone_v2_start,
    cone_accel_end,
    cone_v2_end,
    cone_radius,
    row_accel_start,
    row_v2_start,
    row_accel_end,
    row_v2_end,
    row_bound,
    v2_upper,
    deltas,
):
    """Per-stage bands ``u in [c x - s(x), c x + s(x)]`` and caps on x.

    Parameters
    ----------
    cone_accel_start, cone_v2_start : ndarray, shape (N+1, n_cones, 2)
        Cone coefficients at the right limits (applied to ``(u_i, x_i)``).
    cone_accel_end, cone_v2_end : ndarray, shape (N+1, n_cones, 2)
        Cone coefficients at the left limits (applied to ``(u_i, x_{i+1})``).
    cone_radius : ndarray, shape (n_cones,)
        m/s^2.
    row_accel_start, row_v2_start, row_accel_end, row_v2_end : ndarray, (N+1, n_rows)
    row_bound : ndarray, shape (n_rows,)
    v2_upper : ndarray, shape (N+1,)
        (m/s)^2.
    deltas : ndarray, shape (N,)
        Stage lengths, m.

    Returns
    -------
    bands : ndarray, shape (N, 2 (n_cones + n_rows), 3)
        ``(c, w, q)`` of every constraint of every stage; ``(0, inf, 0)`` for an
        x-only constraint (which no longer limits u).
    x_cap : ndarray, shape (N,)
        ``X_i``: the smallest of ``v2_upper_i``, the x-only caps and the cones'
        maximum-velocity points, (m/s)^2.
    """
    N = deltas.shape[0]
    nc = cone_radius.shape[0]
    nr = row_bound.shape[0]
    M = 2 * (nc + nr)
    bands = np.empty((N, M, 3))
    x_cap = np.empty(N)
    for i in range(N):
        two_d = 2.0 * deltas[i]
        cap = v2_upper[i]
        k = 0
        for j in range(nc):
            r = cone_radius[j]
            for side in range(2):
                if side == 0:
                    a0 = cone_accel_start[i, j, 0]
                    a1 = cone_accel_start[i, j, 1]
                    b0 = cone_v2_start[i, j, 0]
                    b1 = cone_v2_start[i, j, 1]
                else:
                    b0 = cone_v2_end[i + 1, j, 0]
                    b1 = cone_v2_end[i + 1, j, 1]
                    a0 = cone_accel_end[i + 1, j, 0] + two_d * b0
                    a1 = cone_accel_end[i + 1, j, 1] + two_d * b1
                na2 = a0 * a0 + a1 * a1
                na = math.sqrt(na2)
                if na <= COEFF_TINY:
                    nb = math.sqrt(b0 * b0 + b1 * b1)
                    if nb > 0.0:
                        cap = min(cap, r / nb)
                    bands[i, k, 0] = 0.0
                    bands[i, k, 1] = _INF
                    bands[i, k, 2] = 0.0
                else:
                    cross = abs(a0 * b1 - a1 * b0)
                    w = r / na
                    q = cross / na2
                    bands[i, k, 0] = -(a0 * b0 + a1 * b1) / na2
                    bands[i, k, 1] = w
                    bands[i, k, 2] = q
                    if q > 0.0:
                        cap = min(cap, w / q)
                k += 1
        for j in range(nr):
            gam = row_bound[j]
            for side in range(2):
                if side == 0:
                    al = row_accel_start[i, j]
                    be = row_v2_start[i, j]
                else:
                    be = row_v2_end[i + 1, j]
                    al = row_accel_end[i + 1, j] + two_d * be
                if abs(al) <= COEFF_TINY:
                    if be != 0.0:
                        cap = min(cap, gam / abs(be))
                    bands[i, k, 0] = 0.0
                    bands[i, k, 1] = _INF
                    bands[i, k, 2] = 0.0
                else:
                    bands[i, k, 0] = -be / al
                    bands[i, k, 1] = gam / abs(al)
                    bands[i, k, 2] = 0.0
                k += 1
        x_cap[i] = max(cap, 0.0)
    return bands, x_cap


def stage_bands_vectorised(
    cone_accel_start,
    cone_v2_start,
    cone_accel_end,
    cone_v2_end,
    cone_radius,
    row_accel_start,
    row_v2_start,
    row_accel_end,
    row_v2_end,
    row_bound,
    v2_upper,
    deltas,
):
    """:func:`stage_bands` in numpy over the stages: the interpreted kernel's version.

    The same arithmetic in the same order, on whole arrays (the result is identical,
    which tests/test_native.py checks); interpreted, the per-stage loop costs about a
    hundred times more. Parameters and returns as :func:`stage_bands`.
    """
    N = deltas.shape[0]
    nc = cone_radius.shape[0]
    nr = row_bound.shape[0]
    two_d = 2.0 * deltas
    cap = v2_upper[:N].copy()
    parts = []
    with np.errstate(divide="ignore", invalid="ignore"):
        if nc:
            # (N, nc, 2 sides, 2): side 0 applies to (u_i, x_i), side 1 to (u_i, x_{i+1})
            b_end = cone_v2_end[1:]
            a_end = cone_accel_end[1:] + two_d[:, None, None] * b_end
            a = np.stack([cone_accel_start[:N], a_end], axis=2)
            b = np.stack([cone_v2_start[:N], b_end], axis=2)
            a0, a1, b0, b1 = a[..., 0], a[..., 1], b[..., 0], b[..., 1]
            na2 = a0 * a0 + a1 * a1
            na = np.sqrt(na2)
            r = cone_radius[None, :, None]
            flat = na <= COEFF_TINY
            nb = np.sqrt(b0 * b0 + b1 * b1)
            w = r / na
            q = np.abs(a0 * b1 - a1 * b0) / na2
            c = -(a0 * b0 + a1 * b1) / na2
            cone_cap = np.where(flat, np.where(nb > 0.0, r / nb, _INF),
                                np.where(q > 0.0, w / q, _INF))
            cap = np.minimum(cap, cone_cap.reshape(N, -1).min(axis=1))
            band = np.stack([np.where(flat, 0.0, c), np.where(flat, _INF, w),
                             np.where(flat, 0.0, q)], axis=-1)
            parts.append(band.reshape(N, 2 * nc, 3))
        if nr:
            be_end = row_v2_end[1:]
            al = np.stack([row_accel_start[:N], row_accel_end[1:] + two_d[:, None] * be_end],
                          axis=2)
            be = np.stack([row_v2_start[:N], be_end], axis=2)
            gam = row_bound[None, :, None]
            flat = np.abs(al) <= COEFF_TINY
            row_cap = np.where(flat & (be != 0.0), gam / np.abs(be), _INF)
            cap = np.minimum(cap, row_cap.reshape(N, -1).min(axis=1))
            band = np.stack([np.where(flat, 0.0, -be / al),
                             np.where(flat, _INF, gam / np.abs(al)), np.zeros_like(al)],
                            axis=-1)
            parts.append(band.reshape(N, 2 * nr, 3))
    bands = np.concatenate(parts, axis=1) if parts else np.empty((N, 0, 3))
    return bands, np.maximum(cap, 0.0)


if INTERPRETED:
    stage_bands = stage_bands_vectorised  # noqa: F811 - the interpreted tier's version


@njit(inline="always", **_JIT)
def _ends(bands, i, x, lo_next, hi_next, inv2d):
    """``H, dH, L, dL`` at x: the u-interval's ends and their (super/sub)gradients.

    Also returns whether the next set's bound is the active upper and lower end.
    """
    H = (hi_next - x) * inv2d
    dH = -inv2d
    L = (lo_next - x) * inv2d
    dL = -inv2d
    up_next = True
    low_next = True
    for k in range(bands.shape[1]):
        c = bands[i, k, 0]
        w = bands[i, k, 1]
        q = bands[i, k, 2]
        cx = c * x
        if q == 0.0:
            s = w
            ds = 0.0
        else:
            p = w - q * x
            if p <= 0.0:
                s = 0.0
                ds = -_INF
            else:
                s = math.sqrt(p * (w + q * x))
                ds = -q * q * x / s
        up = cx + s
        if up < H:
            H = up
            dH = c + ds
            up_next = False
        low = cx - s
        if low > L:
            L = low
            dL = c - ds
            low_next = False
    return H, dH, L, dL, up_next, low_next


@njit(inline="always", **_JIT)
def _evaluate(bands, i, x, lo_next, hi_next, inv2d):
    """``g = H - L`` at x, a supergradient of g, H and L."""
    H, dH, L, dL, _, _ = _ends(bands, i, x, lo_next, hi_next, inv2d)
    return H - L, dH - dL, H, L


@njit(inline="always", **_JIT)
def _slack(H, L, x, inv2d):
    """Rounding slack of g at x (see the module docstring), m/s^2."""
    return G_RTOL * (abs(H) + abs(L) + 2.0 * abs(x) * inv2d) + G_ATOL


@njit(inline="always", **_JIT)
def _feasible(bands, i, x, lo_next, hi_next, inv2d):
    g, dg, H, L = _evaluate(bands, i, x, lo_next, hi_next, inv2d)
    ok = g >= -_slack(H, L, x, inv2d) if g < 0.0 else True
    return ok, g, dg


@njit(**_JIT)
def _relaxed_trial(bands, i, lo_next, hi_next, inv2d, upper):
    """First trial point of a root search: a Newton step of the next-set relaxation.

    For the upper end (``upper``) the relaxation keeps only the next set's upper bound
    and the bands' lower ends, ``g~(x) = (hi' - x) / (2 Delta) - L_bands(x) >= g(x)``;
    it is concave, so its Newton step from ``x = hi'`` lands where ``g~ <= 0``, hence
    ``g <= 0``: outside ``K_i``, within O(Delta^2) of the end when braking into the
    next set binds (``x ~ hi' - 2 Delta L_bands(hi')``). The lower end likewise, with
    ``H_bands(x) - (lo' - x) / (2 Delta)`` from ``x = lo'``. NaN if not defined.
    """
    if upper:
        xg = hi_next
        if not (xg >= 0.0 and math.isfinite(xg)):
            return _NAN
        _, _, L, dL, _, _ = _ends(bands, i, xg, -_INF, _INF, inv2d)
        gt = -L
        st = -inv2d - dL
    else:
        xg = lo_next
        if not (xg >= 0.0 and math.isfinite(xg)):
            return _NAN
        H, dH, _, _, _, _ = _ends(bands, i, xg, -_INF, _INF, inv2d)
        gt = H
        st = dH + inv2d
    if not (math.isfinite(gt) and math.isfinite(st)) or st == 0.0:
        return _NAN
    return xg - gt / st


@njit(**_JIT)
def _root(bands, i, lo_next, hi_next, inv2d, a, ga, sa, b, gb, sb, count):
    """The end of ``{g >= 0}`` between feasible ``a`` and infeasible ``b`` (either order).

    ``b > a`` looks for the upper end, ``b < a`` for the lower. ``ga`` may be NaN (not
    evaluated yet), ``sa`` and ``sb`` NaN or infinite (unknown or vertical tangent).
    ``count[0]`` is incremented per evaluation. Returns the feasible end.
    """
    count[0] += 1
    y = _relaxed_trial(bands, i, lo_next, hi_next, inv2d, b > a)
    tangent = True  # y comes from a tangent: it lies at the root or beyond it
    last_inside = False
    for _ in range(MAX_ROOT_ITER):
        lo_ab = min(a, b)
        hi_ab = max(a, b)
        tol = XTOL_REL * hi_ab + XTOL_ABS
        if hi_ab - lo_ab <= tol:
            break
        if not (lo_ab < y < hi_ab):
            y = _NAN
        # Newton from the infeasible side: lands between the root and b (concavity).
        newton = _NAN
        if math.isnan(y) and math.isfinite(sb) and sb != 0.0:
            newton = b - gb / sb
            if (newton - a) * (b - a) <= 0.0:
                # It lands on a (or beyond, by rounding): a is the root.
                return a
            if abs(b - newton) <= tol or not (lo_ab < newton < hi_ab):
                # b is within one step of the root: certify a feasible end with the
                # chord from a, whose zero is feasible (concavity). If rounding puts
                # it on an end (or g(a) = 0), the root is within about tol of b and
                # b - tol (towards a) is feasible.
                if math.isnan(ga):
                    count[0] += 1
                    _, ga, sa = _feasible(bands, i, a, lo_next, hi_next, inv2d)
                y = a + ga * (b - a) / (ga - gb)
                tangent = False
                if not (lo_ab < y < hi_ab) or abs(y - a) <= tol:
                    y = b - tol if a < b else b + tol
                    if not (lo_ab < y < hi_ab):
                        y = 0.5 * (a + b)
        # b at or near a vertical tangent (a cone's maximum-velocity point): there
        # g ~ g(b) + C sqrt(|b - x|) and Newton crawls; fit C through a and step to
        # the model's zero when that step is much longer than Newton's.
        if math.isnan(y) and (
            math.isinf(sb) or (not math.isnan(newton) and abs(b - newton) < 1e-3 * (hi_ab - lo_ab))
        ):
            if math.isnan(ga):
                count[0] += 1
                _, ga, sa = _feasible(bands, i, a, lo_next, hi_next, inv2d)
            if last_inside and math.isfinite(sa) and sa != 0.0:
                # the model's last point fell inside: its tangent gives an outside point
                y = a - ga / sa
                tangent = True
                if not (lo_ab < y < hi_ab):
                    y = _NAN
            if math.isnan(y) and ga > gb:
                ratio = gb / (ga - gb)
                model = b + (a - b) * ratio * ratio
                # a model step must cut the bracket by a real fraction (it is not
                # a tangent step, so nothing else guarantees progress), else bisect
                margin = MIN_CUT * (hi_ab - lo_ab)
                if (lo_ab + margin < model < hi_ab - margin) and (
                    math.isnan(newton) or abs(b - model) > 1e3 * abs(b - newton)
                ):
                    y = model
                    tangent = False
        if math.isnan(y) and not math.isnan(newton):
            y = newton
            tangent = True
        # Newton from the feasible side overshoots to the outside (also concavity).
        if math.isnan(y) and math.isfinite(sa) and sa != 0.0 and not math.isnan(ga):
            y = a - ga / sa
            tangent = True
            if not (lo_ab < y < hi_ab):
                y = _NAN
        if math.isnan(y):
            y = 0.5 * (a + b)
            tangent = False
        count[0] += 1
        ok, gy, sy = _feasible(bands, i, y, lo_next, hi_next, inv2d)
        if ok:
            if tangent:
                # A tangent point is never inside the set; feasible means at the root.
                return y
            a, ga, sa = y, gy, sy
            last_inside = True
        else:
            b, gb, sb = y, gy, sy
            last_inside = False
        y = _NAN
    return a


@njit(**_JIT)
def _find_feasible(bands, i, X, lo_next, hi_next, inv2d, g0, s0, gX, sX, count):
    """A feasible x in (0, X) when neither end is feasible, else NaN (stage infeasible).

    Tries the midpoint of the next set, then Kelley's cutting planes on concave g.
    """
    lft, gl, sl = 0.0, g0, s0
    rgt, gr, sr = X, gX, sX
    p = 0.5 * (lo_next + hi_next)
    if 0.0 < p < X:
        found, lft, gl, sl, rgt, gr, sr = _bracket_trial(
            bands, i, p, lo_next, hi_next, inv2d, lft, gl, sl, rgt, gr, sr, count
        )
        if found != 0:
            return p if found > 0 else _NAN
    for _ in range(MAX_ROOT_ITER):
        if not (sl > 0.0) or not (sr < 0.0):
            return _NAN  # g is monotone on [lft, rgt] and negative at both ends
        tol = XTOL_REL * rgt + XTOL_ABS
        if rgt - lft <= tol:
            return _NAN
        if math.isfinite(sl) and math.isfinite(sr):
            y = (gr - gl + sl * lft - sr * rgt) / (sl - sr)
            bound = gl + sl * (y - lft)
        elif math.isfinite(sl):
            y = 0.5 * (lft + rgt)
            bound = gl + sl * (rgt - lft)
        elif math.isfinite(sr):
            y = 0.5 * (lft + rgt)
            bound = gr + sr * (lft - rgt)
        else:
            y = 0.5 * (lft + rgt)
            bound = _INF
        if bound < -G_ATOL and bound < -G_RTOL * (abs(gl) + abs(gr)):
            return _NAN  # the tangents prove max g < 0
        if not (lft < y < rgt):
            y = 0.5 * (lft + rgt)
        found, lft, gl, sl, rgt, gr, sr = _bracket_trial(
            bands, i, y, lo_next, hi_next, inv2d, lft, gl, sl, rgt, gr, sr, count
        )
        if found != 0:
            return y if found > 0 else _NAN
    return _NAN


@njit(inline="always", **_JIT)
def _bracket_trial(bands, i, y, lo_next, hi_next, inv2d, lft, gl, sl, rgt, gr, sr, count):
    """Evaluate y for :func:`_find_feasible`: 1 if feasible, -1 if g has its maximum
    there and is negative (stage infeasible), else 0 with y replacing the bracket end on
    its side of the maximum (by the sign of the supergradient)."""
    count[0] += 1
    ok, gy, sy = _feasible(bands, i, y, lo_next, hi_next, inv2d)
    if ok:
        return 1, lft, gl, sl, rgt, gr, sr
    if sy > 0.0:
        return 0, y, gy, sy, rgt, gr, sr
    if sy < 0.0:
        return 0, lft, gl, sl, y, gy, sy
    return -1, lft, gl, sl, rgt, gr, sr


@njit(**_JIT)
def _stage_set(bands, i, X, lo_next, hi_next, inv2d, count):
    """The controllable set ``[lo_i, hi_i]`` of stage i, or ``(nan, nan)`` if empty."""
    count[0] += 1
    okX, gX, sX = _feasible(bands, i, X, lo_next, hi_next, inv2d)
    if X <= 0.0:
        if okX:
            return 0.0, 0.0
        return _NAN, _NAN
    if lo_next <= 0.0 <= hi_next:
        ok0, g0, s0 = True, _NAN, _NAN  # u = 0 satisfies every constraint at x = 0
    else:
        count[0] += 1
        ok0, g0, s0 = _feasible(bands, i, 0.0, lo_next, hi_next, inv2d)
    if okX and ok0:
        return 0.0, X
    if ok0:
        hi = _root(bands, i, lo_next, hi_next, inv2d, 0.0, g0, s0, X, gX, sX, count)
        return 0.0, hi
    if okX:
        lo = _root(bands, i, lo_next, hi_next, inv2d, X, gX, sX, 0.0, g0, s0, count)
        return lo, X
    p = _find_feasible(bands, i, X, lo_next, hi_next, inv2d, g0, s0, gX, sX, count)
    if math.isnan(p):
        return _NAN, _NAN
    count[0] += 1
    _, gp, sp = _feasible(bands, i, p, lo_next, hi_next, inv2d)
    hi = _root(bands, i, lo_next, hi_next, inv2d, p, gp, sp, X, gX, sX, count)
    lo = _root(bands, i, lo_next, hi_next, inv2d, p, gp, sp, 0.0, g0, s0, count)
    return lo, hi


@njit(**_JIT)
def backward_pass(bands, x_cap, deltas, x_end_lo, x_end_hi, K, count):
    """Controllable sets ``K_i = [K[i, 0], K[i, 1]]`` backward from ``K_N``.

    Parameters
    ----------
    bands, x_cap : ndarray
        From :func:`stage_bands`.
    deltas : ndarray, shape (N,)
        m.
    x_end_lo, x_end_hi : float
        ``K_N``, (m/s)^2.
    K : ndarray, shape (N+1, 2)
        Output, (m/s)^2; rows below an empty set are left untouched.
    count : ndarray of int64, shape (1,)
        Incremented by the number of band evaluations.

    Returns
    -------
    int
        -1 if every set is non-empty, else the index i of the first empty ``K_i``
        (counting backward), whose row is set to NaN.
    """
    N = deltas.shape[0]
    K[N, 0] = x_end_lo
    K[N, 1] = x_end_hi
    for i in range(N - 1, -1, -1):
        inv2d = 0.5 / deltas[i]
        lo, hi = _stage_set(bands, i, x_cap[i], K[i + 1, 0], K[i + 1, 1], inv2d, count)
        K[i, 0] = lo
        K[i, 1] = hi
        if math.isnan(lo):
            return i
    return -1


@njit(**_JIT)
def forward_pass(bands, deltas, K, x_start, x, u, conflicts):
    """The greedy profile: from ``x_start``, the largest u that stays controllable.

    Parameters
    ----------
    bands : ndarray
        From :func:`stage_bands`.
    deltas : ndarray, shape (N,)
        m.
    K : ndarray, shape (N+1, 2)
        Controllable sets from :func:`backward_pass`, (m/s)^2.
    x_start : float
        (m/s)^2; should lie in ``K_0``.
    x : ndarray, shape (N+1,)
        Output squared speeds, (m/s)^2.
    u : ndarray, shape (N,)
        Output path accelerations, m/s^2.
    conflicts : ndarray of bool, shape (N,)
        Output: where the greedy step is not proven optimal, ``1 + 2 Delta H'(x_i) < 0``
        (the lattice property fails at the profile; module docstring).

    Returns
    -------
    int
        -1, or the first stage at which the bands were empty beyond the rounding slack
        (``x_i`` not controllable: a numerical failure).
    """
    N = deltas.shape[0]
    x[0] = x_start
    bad = -1
    for i in range(N):
        inv2d = 0.5 / deltas[i]
        lo_n = K[i + 1, 0]
        hi_n = K[i + 1, 1]
        H, dH, L, _, _, _ = _ends(bands, i, x[i], lo_n, hi_n, inv2d)
        if H - L < -_slack(H, L, x[i], inv2d) and bad < 0:
            bad = i
        conflicts[i] = dH < -inv2d * (1.0 + LATTICE_RTOL)
        xn = x[i] + 2.0 * deltas[i] * H
        xn = min(max(xn, lo_n), hi_n)
        x[i + 1] = max(xn, 0.0)
        u[i] = (x[i + 1] - x[i]) * inv2d
    return bad


@njit(**_JIT)
def braking_pass(bands, x_cap, deltas, x_start, x):
    """Brake as hard as the constraints allow from ``x_start``, ignoring the end speed.

    Returns
    -------
    int
        -1 if braking holds every constraint to the end, else the first stage i at which
        no acceleration satisfies every constraint at ``x[i]`` (``x[i+1:]`` undefined).
    """
    N = deltas.shape[0]
    x[0] = x_start
    for i in range(N):
        inv2d = 0.5 / deltas[i]
        xi = x[i]
        if xi > x_cap[i] * (1.0 + 1e-12) + XTOL_ABS:
            return i
        g, _, H, L = _evaluate(bands, i, xi, -_INF, _INF, inv2d)
        if g < -_slack(H, L, xi, 0.0):
            return i
        x[i + 1] = max(xi + 2.0 * deltas[i] * L, 0.0)
    return -1


@njit(**_JIT)
def _seam_value(bands, x_cap, deltas, t, K, count):
    """h(t) = min(hi_0 - t, t - lo_0) for K_N = {t}; -inf if a set is empty."""
    count[1] += 1
    bad = backward_pass(bands, x_cap, deltas, t, t, K, count)
    if bad >= 0:
        return -_INF, bad
    return min(K[0, 1] - t, t - K[0, 0]), -1


@njit(**_JIT)
def _reach_end(bands, i, p, q, lo_next, hi_next, inv2d, upper, count):
    """An end of the set reachable at s_{i+1} from ``x_i`` in ``[p, q]`` (inside K_i).

    From x the next value ranges over ``[x + 2 Delta L(x), x + 2 Delta H(x)]``, so the
    reachable set is ``[min l, max m]`` with ``l = x + 2 Delta L`` convex and ``m = x + 2
    Delta H`` concave. Their extremes lie at the interval's ends unless the slope
    ``1 + 2 Delta H'`` (``1 + 2 Delta L'``) changes sign inside; then the sign change
    is bisected.

    Returns
    -------
    best : float
        The extreme found (a value at a sampled point).
    bound : float
        For the upper end, an upper bound of the true maximum: the tangent at the
        bracket's left end lies above the concave m on the whole interval. For the
        lower end, ``best``.
    """
    two_d = 1.0 / inv2d  # 2 Delta
    y = q if upper else p
    H, dH, L, dL, _, _ = _ends(bands, i, y, lo_next, hi_next, inv2d)
    count[0] += 1
    best = y + two_d * (H if upper else L)
    slope = 1.0 + two_d * (dH if upper else dL)
    # upper: m is concave, its max is at q unless m' < 0 there; lower: l is convex,
    # its min is at p unless l' < 0 there.
    if slope >= 0.0 or q <= p:
        return best, best
    lft, rgt = p, q
    m_l = s_l = _NAN
    if upper:
        H, dH, _, _, _, _ = _ends(bands, i, p, lo_next, hi_next, inv2d)
        count[0] += 1
        m_l = p + two_d * H
        s_l = 1.0 + two_d * dH
        best = max(best, m_l)
        if s_l <= 0.0:
            return best, m_l  # m decreases on [p, q]
    for _ in range(MAX_ROOT_ITER):
        if rgt - lft <= XTOL_REL * rgt + XTOL_ABS:
            break
        y = 0.5 * (lft + rgt)
        H, dH, L, dL, _, _ = _ends(bands, i, y, lo_next, hi_next, inv2d)
        count[0] += 1
        if upper:
            best = max(best, y + two_d * H)
            slope = 1.0 + two_d * dH
        else:
            best = min(best, y + two_d * L)
            slope = 1.0 + two_d * dL
        if slope > 0.0 if upper else slope < 0.0:
            lft = y  # the extreme lies to the right of y
            if upper:
                m_l, s_l = y + two_d * H, slope
        else:
            rgt = y
    if upper:
        return best, m_l + s_l * (rgt - lft)
    return best, best


@njit(**_JIT)
def reachable_end(bands, deltas, K_free, t, count):
    """``[r_lo_N, r_hi_N]``: the set reachable at the last grid point from ``R_0 = {t}``
    inside the sets ``K_free`` (exact reachable sets, :func:`_reach_end`), (m/s)^2."""
    count[2] += 1
    N = deltas.shape[0]
    p = t
    q = t
    for i in range(N):
        inv2d = 0.5 / deltas[i]
        lo_n = K_free[i + 1, 0]
        hi_n = K_free[i + 1, 1]
        q_next, _ = _reach_end(bands, i, p, q, lo_n, hi_n, inv2d, True, count)
        p_next, _ = _reach_end(bands, i, p, q, lo_n, hi_n, inv2d, False, count)
        q = min(max(q_next, lo_n), hi_n)
        p = min(max(p_next, lo_n), q)
    return p, q


@njit(**_JIT)
def _reach_value(bands, deltas, K_free, t, count):
    """min(r_hi_N(t) - t, t - r_lo_N(t)) with R_0 = {t}: the exact reachable sets."""
    p, q = reachable_end(bands, deltas, K_free, t, count)
    return min(q - t, t - p)


@njit(**_JIT)
def _point_target_search(bands, x_cap, deltas, t_top, K, best, count):
    """Largest t <= t_top with t in K_0 for K_N = {t}: backward passes only.

    The fallback of :func:`periodic_seam` (and its certificate). Returns the status,
    t and the empty set's index as :func:`periodic_seam`; ``K`` holds the sets of t.
    """
    hb, bad = _seam_value(bands, x_cap, deltas, t_top, K, count)
    if hb >= 0.0:
        return SEAM_OK, t_top, -1
    ha, bad = _seam_value(bands, x_cap, deltas, 0.0, K, count)
    if bad >= 0:
        return SEAM_EMPTY_SET, 0.0, bad
    if ha < 0.0:
        return SEAM_NOT_FROM_REST, 0.0, -1
    best[:] = K
    a = _seam_search(bands, x_cap, deltas, K, 0.0, ha, t_top, hb, False, K, best, count)
    K[:] = best
    return SEAM_OK, a, -1


@njit(**_JIT)
def _next_seam_trial(a, ha, b, hb, b2, hb2, last_inside):
    """Next trial of the right-root search of a concave h with a <= root < b.

    The secant through the two nearest infeasible points ``b < b2`` lies above h at the
    root (concavity), so its zero is an infeasible point between the root and b, or the
    root itself; the chord from the feasible ``a`` to ``b`` lies below h, so its zero is
    feasible. They are alternated (outside after an inside step and vice versa);
    bisection when neither is defined (values unknown, h = -inf at b).

    Returns
    -------
    y : float
        The trial point, or NaN when the outside secant lands on a: a is the root.
    outside : bool
        Whether y is an outside-secant point (feasible then means: the root).
    """
    outside = _NAN
    if math.isfinite(hb) and math.isfinite(hb2) and hb2 != hb:
        outside = b - hb * (b2 - b) / (hb2 - hb)
        if outside <= a:
            return _NAN, True
        if not (outside < b):
            outside = _NAN
    chord = _NAN
    if ha > 0.0 and math.isfinite(hb):
        chord = a + ha * (b - a) / (ha - hb)
        if not (a < chord < b):
            chord = _NAN
    if not math.isnan(outside) and (last_inside or math.isnan(chord)):
        return outside, True
    if not math.isnan(chord):
        return chord, False
    return 0.5 * (a + b), False


@njit(**_JIT)
def _seam_search(bands, x_cap, deltas, K_free, a, ha, b, hb, reach, K, best, count):
    """The right root in [a, b) of a concave seam function, by :func:`_next_seam_trial`.

    ``reach``: ``min(r_hi_N(t) - t, t - r_lo_N(t))`` from the reachable sets on
    ``K_free`` (:func:`_reach_value`); else ``h(t)`` of :func:`_seam_value`, whose
    controllable sets for the best t so far are copied to ``best``.
    """
    b2 = _NAN
    hb2 = _NAN
    last_inside = True
    for _ in range(MAX_SEAM_ITER):
        if b - a <= SEAM_RTOL * b:
            break
        y, outside = _next_seam_trial(a, ha, b, hb, b2, hb2, last_inside)
        if math.isnan(y):
            break
        if reach:
            hy = _reach_value(bands, deltas, K_free, y, count)
        else:
            hy, _ = _seam_value(bands, x_cap, deltas, y, K, count)
        if hy >= 0.0:
            a, ha = y, hy
            if not reach:
                best[:] = K
            if outside:
                break  # an outside point that is feasible is the root
            last_inside = True
        else:
            b2, hb2 = b, hb
            b, hb = y, hy
            last_inside = False
    return a


@njit(**_JIT)
def periodic_seam(bands, x_cap, deltas, v2_upper_end, K, count):
    """The largest seam value t with t in K_0 when K_N = {t} (module docstring).

    Parameters
    ----------
    bands, x_cap, deltas : ndarray
        As :func:`backward_pass`.
    v2_upper_end : float
        ``v2_upper_N``, (m/s)^2.
    K : ndarray, shape (N+1, 2)
        Output: the controllable sets for ``K_N = {t}`` of the returned t (or of the
        failing pass when the status is not 0).
    count : ndarray of int64, shape (3,)
        Incremented: band evaluations, backward passes, forward passes.

    Returns
    -------
    status : int
        0: found; 1: a set is empty even for t = 0 (``index`` says which); 2: the
        course cannot be driven from rest to rest.
    t : float
        The seam value, (m/s)^2.
    index : int
        The empty set's index for status 1, else -1.
    """
    best = np.empty_like(K)
    K_free = np.empty_like(K)
    count[1] += 1
    bad = backward_pass(bands, x_cap, deltas, 0.0, v2_upper_end, K_free, count)
    if bad >= 0 or K_free[0, 0] > 0.0:
        # Name the failure as the point-target search does (for K_N = {0}).
        return _point_target_search(bands, x_cap, deltas, 0.0, K, best, count)
    t_top = min(K_free[0, 1], v2_upper_end)
    ha = _reach_value(bands, deltas, K_free, 0.0, count)
    if ha < 0.0:
        return _point_target_search(bands, x_cap, deltas, 0.0, K, best, count)
    hb = _reach_value(bands, deltas, K_free, t_top, count)
    a = t_top
    if hb < 0.0:
        a = _seam_search(bands, x_cap, deltas, K_free, 0.0, ha, t_top, hb, True, K, best, count)
    # Certificate: the controllable sets for K_N = {t} must hold t at s = 0. At the
    # root itself the lap closes only tangentially, which the inner approximations of
    # the sets may miss: back off by a few units of the sets' resolution.
    for backoff in SEAM_BACKOFF:
        t = a * (1.0 - backoff)
        h, bad = _seam_value(bands, x_cap, deltas, t, K, count)
        if h >= 0.0:
            return SEAM_OK, t, -1
    return _point_target_search(bands, x_cap, deltas, a, K, best, count)


@njit(**_JIT)
def reach_interval(bands, deltas, i, x):
    """``[x + 2 Delta L(x), x + 2 Delta H(x)]``: the values stage i can reach from ``x_i = x``.

    The bands alone, without a next set; NaN, NaN when no acceleration is feasible at x.
    """
    inv2d = 0.5 / deltas[i]
    H, _, L, _, _, _ = _ends(bands, i, x, -_INF, _INF, inv2d)
    if H < L - _slack(H, L, x, 0.0):
        return _NAN, _NAN
    two_d = 2.0 * deltas[i]
    return x + two_d * min(L, H), x + two_d * H


@njit(**_JIT)
def envelope_pass(bands, deltas, K, z0, z, count):
    """Upper bounds ``z_i`` of every feasible profile with ``x_0 <= z0`` inside the sets K.

    ``z_{i+1}`` is the largest value reachable from any ``x`` in ``[lo_i, z_i]``, that
    is the maximum of the concave ``m(x) = x + 2 Delta H(x)`` there (H with the next
    set ``K_{i+1}``), so by induction every feasible profile lies below z (module
    docstring, "A certificate"). Where ``m`` increases at ``z_i`` (no lattice conflict)
    that is ``m(z_i)``, one evaluation; otherwise the sign change of the slope is
    bisected and the tangent at the bracket's left end bounds the maximum from above.

    Parameters
    ----------
    bands, deltas : ndarray
        As :func:`backward_pass`.
    K : ndarray, shape (N+1, 2)
        Sets that contain every feasible profile (the controllable sets), (m/s)^2.
    z0 : float
        Upper bound of ``x_0``, (m/s)^2.
    z : ndarray, shape (N+1,)
        Output, (m/s)^2.
    count : ndarray of int64
        ``count[0]`` is incremented by the band evaluations.
    """
    N = deltas.shape[0]
    z[0] = z0
    for i in range(N):
        inv2d = 0.5 / deltas[i]
        lo_n = K[i + 1, 0]
        hi_n = K[i + 1, 1]
        q = z[i]
        _, bound = _reach_end(bands, i, min(K[i, 0], q), q, lo_n, hi_n, inv2d, True, count)
        z[i + 1] = min(max(bound, lo_n), hi_n)


@njit(**_JIT)
def solve_tridiagonal(d, e, b, x):
    """Solve ``T x = b`` for a symmetric positive definite tridiagonal T (no pivoting).

    ``d`` (n,) is the diagonal, ``e`` (n-1,) the off-diagonal (``T[i, i+1]``); ``x``
    (n,) the output. LDL^T elimination, O(n), stable for positive definite T.
    """
    n = d.shape[0]
    w = np.empty(n)
    w[0] = d[0]
    x[0] = b[0]
    for i in range(1, n):
        lf = e[i - 1] / w[i - 1]
        w[i] = d[i] - lf * e[i - 1]
        x[i] = b[i] - lf * x[i - 1]
    x[n - 1] = x[n - 1] / w[n - 1]
    for i in range(n - 2, -1, -1):
        x[i] = (x[i] - e[i] * x[i + 1]) / w[i]


@njit(**_JIT)
def solve_cyclic(d, e, b, x):
    """Solve ``T x = b`` for a symmetric positive definite cyclic tridiagonal T.

    As :func:`solve_tridiagonal`, with ``e`` of shape (n,): ``e[n-1]`` couples rows
    n-1 and 0. Sherman-Morrison on the tridiagonal ``T' = T + w w^T / d_0`` with
    ``w = (d_0, 0, ..., 0, -e_{n-1})`` (T' has ``2 d_0`` and ``d_{n-1} + e_{n-1}^2 / d_0``
    on its corners' diagonal and no corner, and is positive definite since T is).
    """
    n = d.shape[0]
    corner = e[n - 1]
    g = -d[0]
    dp = d.copy()
    dp[0] -= g
    dp[n - 1] -= corner * corner / g
    y = np.empty(n)
    solve_tridiagonal(dp, e[: n - 1], b, y)
    uvec = np.zeros(n)
    uvec[0] = g
    uvec[n - 1] = corner
    qv = np.empty(n)
    solve_tridiagonal(dp, e[: n - 1], uvec, qv)
    vy = y[0] + y[n - 1] * corner / g
    vq = qv[0] + qv[n - 1] * corner / g
    f = vy / (1.0 + vq)
    for i in range(n):
        x[i] = y[i] - f * qv[i]


# ---------------------------------------------------------------------------
# The barrier solve of :mod:`.native_polish` (its docstring has the method)
# ---------------------------------------------------------------------------
#: Factor of t between centring steps.
BARRIER_T_FACTOR = 32.0
#: Newton steps at most (a solve needs 20-90).
BARRIER_MAX_NEWTON = 400
#: Newton decrement (lambda^2 / 2) at or below which an iterate counts as centred.
BARRIER_CENTRED = 0.5
#: Fraction of the largest strictly feasible step taken at most in the damped phase.
BARRIER_STEP_FRACTION = 0.9
#: Armijo constant of the backtracking line search.
BARRIER_ARMIJO = 0.1
#: Status codes of barrier_solve.
BARRIER_CERTIFIED = 0
BARRIER_STALLED = 1


@njit(**_JIT)
def profile_time(x, deltas):
    """``sum 2 Delta_i / (sqrt x_i + sqrt x_{i+1})``, s (inf if a stage is at rest)."""
    total = 0.0
    for i in range(deltas.shape[0]):
        vs = math.sqrt(max(x[i], 0.0)) + math.sqrt(max(x[i + 1], 0.0))
        if vs <= 0.0:
            return _INF
        total += 2.0 * deltas[i] / vs
    return total


@njit(inline="always", **_JIT)
def _free_end(free, i, N, periodic):
    """Whether the end ``i + 1`` of stage i is free (x_N is x_0 on a periodic lap)."""
    if periodic and i == N - 1:
        return free[0]
    return free[i + 1]


@njit(**_JIT)
def barrier_terms(P, Q, free, upper, periodic):
    """m: the number of barrier terms (constraints of stages with a free end, bounds)."""
    N = P.shape[0]
    m = 0
    for i in range(N):
        if free[i] or _free_end(free, i, N, periodic):
            m += P.shape[1]
    for i in range(N + 1):
        if free[i]:
            m += 1
            if math.isfinite(upper[i]):
                m += 1
    return m


@njit(**_JIT)
def barrier_strictly_feasible(P, Q, x, free, upper, periodic):
    """Whether x is strictly inside every barrier term's constraint."""
    N = P.shape[0]
    for i in range(N):
        if not (free[i] or _free_end(free, i, N, periodic)):
            continue
        for k in range(P.shape[1]):
            z0 = P[i, k, 0] * x[i] + Q[i, k, 0] * x[i + 1]
            z1 = P[i, k, 1] * x[i] + Q[i, k, 1] * x[i + 1]
            if not (z0 * z0 + z1 * z1 < 1.0):
                return False
    for i in range(N + 1):
        if free[i] and not (0.0 < x[i] < upper[i]):
            return False
    return True


@njit(**_JIT)
def barrier_derivatives(P, Q, deltas, x, free, upper, t, periodic, grad, diag, off):
    """Gradient, Hessian diagonal and off-diagonal of ``Phi_t`` in the free variables.

    ``off[i]`` couples ``x_i`` and ``x_{i+1}`` (``off[N-1]`` couples ``x_{N-1}`` and
    ``x_0`` on a periodic lap, whose ``x_N`` is folded into ``x_0``). Rows of fixed
    variables are identities with zero gradient.
    """
    N = deltas.shape[0]
    grad[:] = 0.0
    diag[:] = 0.0
    off[:] = 0.0
    for i in range(N):
        fi = free[i]
        fj = _free_end(free, i, N, periodic)
        if not (fi or fj):
            continue
        j = i + 1
        xi = x[i]
        xj = x[j]
        for k in range(P.shape[1]):
            p0 = P[i, k, 0]
            p1 = P[i, k, 1]
            q0 = Q[i, k, 0]
            q1 = Q[i, k, 1]
            z0 = p0 * xi + q0 * xj
            z1 = p1 * xi + q1 * xj
            inv = 1.0 / (1.0 - z0 * z0 - z1 * z1)
            inv2 = inv * inv
            gi = -2.0 * (z0 * p0 + z1 * p1)  # dh/dx_i of h = 1 - |z|^2
            gj = -2.0 * (z0 * q0 + z1 * q1)
            grad[i] -= gi * inv
            grad[j] -= gj * inv
            diag[i] += gi * gi * inv2 + 2.0 * (p0 * p0 + p1 * p1) * inv
            diag[j] += gj * gj * inv2 + 2.0 * (q0 * q0 + q1 * q1) * inv
            off[i] += gi * gj * inv2 + 2.0 * (p0 * q0 + p1 * q1) * inv
        # t T: f = 2 Delta / S, S = p + q, p = sqrt(x_i), q = sqrt(x_{i+1})
        d = deltas[i]
        p = math.sqrt(max(xi, 0.0))
        q = math.sqrt(max(xj, 0.0))
        S = p + q
        if fi:
            grad[i] -= t * d / (S * S * p)
            diag[i] += t * d * (1.0 / (S * S * S * p * p) + 0.5 / (S * S * p * p * p))
        if fj:
            grad[j] -= t * d / (S * S * q)
            diag[j] += t * d * (1.0 / (S * S * S * q * q) + 0.5 / (S * S * q * q * q))
        if fi and fj:
            off[i] += t * d / (S * S * S * p * q)
        else:
            off[i] = 0.0
    for i in range(N + 1):
        if free[i]:
            grad[i] -= 1.0 / x[i]
            diag[i] += 1.0 / (x[i] * x[i])
            if math.isfinite(upper[i]):
                slack = upper[i] - x[i]
                grad[i] += 1.0 / slack
                diag[i] += 1.0 / (slack * slack)
    if periodic:
        grad[0] += grad[N]
        diag[0] += diag[N]
    for i in range(N + 1):
        if not free[i] and not (periodic and i == N):
            grad[i] = 0.0
            diag[i] = 1.0


@njit(**_JIT)
def barrier_max_step(P, Q, x, dx, free, upper, periodic):
    """Largest alpha with ``x + alpha dx`` strictly feasible (balls and bounds)."""
    N = P.shape[0]
    best = _INF
    for i in range(N):
        if not (free[i] or _free_end(free, i, N, periodic)):
            continue
        for k in range(P.shape[1]):
            z0 = P[i, k, 0] * x[i] + Q[i, k, 0] * x[i + 1]
            z1 = P[i, k, 1] * x[i] + Q[i, k, 1] * x[i + 1]
            d0 = P[i, k, 0] * dx[i] + Q[i, k, 0] * dx[i + 1]
            d1 = P[i, k, 1] * dx[i] + Q[i, k, 1] * dx[i + 1]
            a = d0 * d0 + d1 * d1
            if a <= 0.0:
                continue
            h = 1.0 - z0 * z0 - z1 * z1
            b = z0 * d0 + z1 * d1
            # |z + alpha dz|^2 = 1: the positive root, written without cancellation
            root = h / (b + math.sqrt(b * b + a * h))
            if 0.0 < root < best:
                best = root
    for i in range(N + 1):
        if free[i]:
            if dx[i] < 0.0:
                best = min(best, -x[i] / dx[i])
            elif dx[i] > 0.0 and math.isfinite(upper[i]):
                best = min(best, (upper[i] - x[i]) / dx[i])
    return best


@njit(**_JIT)
def barrier_change(P, Q, deltas, x, dx, alpha, t, free, upper, periodic):
    """``Phi_t(x + alpha dx) - Phi_t(x)``, summed from exactly computed differences."""
    N = deltas.shape[0]
    total = 0.0
    for i in range(N):
        fi = free[i]
        fj = _free_end(free, i, N, periodic)
        if not (fi or fj):
            continue
        for k in range(P.shape[1]):
            z0 = P[i, k, 0] * x[i] + Q[i, k, 0] * x[i + 1]
            z1 = P[i, k, 1] * x[i] + Q[i, k, 1] * x[i + 1]
            d0 = alpha * (P[i, k, 0] * dx[i] + Q[i, k, 0] * dx[i + 1])
            d1 = alpha * (P[i, k, 1] * dx[i] + Q[i, k, 1] * dx[i + 1])
            h = 1.0 - z0 * z0 - z1 * z1
            dh = -(2.0 * (z0 * d0 + z1 * d1) + d0 * d0 + d1 * d1)
            total -= math.log1p(dh / h)
        # sqrt(y) - sqrt(x) = (y - x) / (sqrt y + sqrt x)
        xi, xj = x[i], x[i + 1]
        yi, yj = xi + alpha * dx[i], xj + alpha * dx[i + 1]
        si, sj = math.sqrt(max(xi, 0.0)), math.sqrt(max(xj, 0.0))
        ri, rj = math.sqrt(max(yi, 0.0)), math.sqrt(max(yj, 0.0))
        dvi = (yi - xi) / (si + ri) if si + ri > 0.0 else 0.0
        dvj = (yj - xj) / (sj + rj) if sj + rj > 0.0 else 0.0
        S0 = si + sj
        S1 = ri + rj
        if S0 * S1 > 0.0:
            total -= t * 2.0 * deltas[i] * (dvi + dvj) / (S0 * S1)
    for i in range(N + 1):
        if free[i]:
            step = alpha * dx[i]
            total -= math.log1p(step / x[i])
            if math.isfinite(upper[i]):
                total -= math.log1p(-step / (upper[i] - x[i]))
    return total


@njit(**_JIT)
def barrier_gap(grad, x, t, m, free, lo, hi):
    """``T(x)`` minus the certified lower bound of :mod:`.native_polish`, s."""
    gap = m / t
    for i in range(x.shape[0]):
        if free[i]:
            r = grad[i] / t
            gap += max(r * (x[i] - lo[i]), r * (x[i] - hi[i]))
    return gap


@njit(**_JIT)
def barrier_solve(P, Q, deltas, x, free, upper, lo, hi, periodic, t, rtol, best_x, best):
    """The barrier method of :mod:`.native_polish` from the strictly feasible ``x``.

    ``best_x`` (a feasible profile) and ``best`` (``[T(best_x), lower bound]``) are
    updated in place with the fastest iterate and the best certified bound. Returns
    the status (:data:`BARRIER_CERTIFIED` or :data:`BARRIER_STALLED`) and the number
    of Newton steps. ``x`` is overwritten.
    """
    N = deltas.shape[0]
    n = N if periodic else N + 1
    m = barrier_terms(P, Q, free, upper, periodic)
    grad = np.empty(N + 1)
    diag = np.empty(N + 1)
    off = np.empty(N)
    dx = np.zeros(N + 1)
    step = np.empty(n)
    rhs = np.empty(n)
    steps = 0
    while steps < BARRIER_MAX_NEWTON:
        T_x = profile_time(x, deltas)
        barrier_derivatives(P, Q, deltas, x, free, upper, t, periodic, grad, diag, off)
        lb = T_x - barrier_gap(grad, x, t, m, free, lo, hi)
        if lb > best[1]:
            best[1] = lb
        if T_x < best[0]:
            best[0] = T_x
            best_x[:] = x
        if best[0] - best[1] <= rtol * best[1]:
            return BARRIER_CERTIFIED, steps
        for i in range(n):
            rhs[i] = -grad[i]
        if periodic:
            solve_cyclic(diag[:N], off, rhs, step)
        else:
            solve_tridiagonal(diag, off, rhs, step)
        decrement = 0.0  # lambda^2
        for i in range(n):
            dx[i] = step[i] if free[i] else 0.0
            decrement += rhs[i] * dx[i]
        if periodic:
            dx[N] = dx[0]
        steps += 1
        t_final = 4.0 * m / (rtol * max(best[1], 1e-300))
        if not (decrement >= 0.0) or not np.all(np.isfinite(dx)):
            break
        if 0.5 * decrement <= BARRIER_CENTRED and t < t_final:
            t = min(BARRIER_T_FACTOR * t, t_final)
            continue
        if decrement > 0.5:  # damped phase: keep off the boundary, backtrack on Phi_t
            alpha = min(1.0, BARRIER_STEP_FRACTION
                        * barrier_max_step(P, Q, x, dx, free, upper, periodic))
            while alpha > 1e-12 and barrier_change(
                P, Q, deltas, x, dx, alpha, t, free, upper, periodic
            ) > -BARRIER_ARMIJO * alpha * decrement:
                alpha *= 0.5
            if alpha <= 1e-12:
                break
        else:  # quadratic phase: the full step unless it would leave the constraints
            alpha = min(1.0, 0.99 * barrier_max_step(P, Q, x, dx, free, upper, periodic))
        for i in range(N + 1):
            x[i] += alpha * dx[i]
        if periodic:
            x[N] = x[0]
        if 0.5 * decrement <= 1e-20 and t >= t_final:
            break  # centred at the last t and still not certified: rounding
    return BARRIER_STALLED, steps
