"""Native backend: TOPP-RA's passes with exact friction circles, compiled with numba.

The same discretisation as the other backends (:mod:`.discretisation`), solved by the
backward controllable-set pass and the forward greedy pass of TOPP-RA, but without LPs
and without polygons: every constraint of a stage is, at a fixed squared speed, an
interval of accelerations in closed form, and the ends of each controllable set are
roots of a concave scalar function. The derivation, the safeguards and the tolerances
are in :mod:`.native_kernel`'s docstring; this module turns a
:class:`~slipplan.planning.discretisation.Discretisation` into the kernel's arrays and
its status codes into plans and errors.

Friction circles and disc tipping are exact second-order cones (as in the CasADi
backend), so the result is the optimum of the discretised problem to about 1e-11 in x,
not that of an inscribed polygon.

Infeasible problems raise the errors of :mod:`.diagnose` with the same words, ``s`` and
``constraint`` as the TOPP-RA backend.
"""

from __future__ import annotations

import math
import time

import numpy as np

from slipplan.errors import SolverError
from slipplan.planning import diagnose
from slipplan.planning.discretisation import Discretisation

__all__ = ["solve_native", "START_RTOL"]

#: Relative slack on a given start speed (in x) against the controllable set.
START_RTOL = 1e-9


def _plain(a: np.ndarray) -> np.ndarray:
    """A C-contiguous, writable float64 array (one numba specialisation for all)."""
    if a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable:
        return a  # the usual case; np.require costs ~3 us per call
    return np.require(a, dtype=np.float64, requirements=["C", "W"])


def kernel_arrays(disc: Discretisation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The kernel's per-stage bands, caps on x and stage lengths of a discretisation.

    Returns
    -------
    bands : ndarray, shape (N, M, 3)
        ``(c, w, q)`` per constraint (see :func:`.native_kernel.stage_bands`).
    x_cap : ndarray, shape (N,)
        (m/s)^2.
    deltas : ndarray, shape (N,)
        m.
    """
    from slipplan.planning import native_kernel as nk

    st, en = disc.start, disc.end
    deltas = _plain(disc.deltas)
    bands, x_cap = nk.stage_bands(
        _plain(st.cone_Au),
        _plain(st.cone_Ax),
        _plain(en.cone_Au),
        _plain(en.cone_Ax),
        _plain(st.cone_radius),
        _plain(st.row_alpha),
        _plain(st.row_beta),
        _plain(en.row_alpha),
        _plain(en.row_beta),
        _plain(st.row_bound),
        _plain(disc.x_upper),
        deltas,
    )
    return bands, x_cap, deltas


def solve_native(
    disc: Discretisation,
    *,
    x_start: float | None,
    x_end: float | None,
    periodic: bool,
) -> tuple[np.ndarray, np.ndarray, dict]:
    """Solve the discretised problem with the native reachability kernel.

    Parameters
    ----------
    disc : Discretisation
    x_start, x_end : float or None
        Squared speeds at the ends, (m/s)^2 (ignored when ``periodic``).
    periodic : bool
        Find the fastest lap with equal speed at both ends: the largest seam value
        ``x0`` with ``x0`` in ``K_0`` when ``K_N = {x0}``, TOPP-RA's definition, found
        from one free-end backward pass and a few forward reachable-set passes and
        certified by one backward pass to ``{x0}`` (:func:`.native_kernel.periodic_seam`).

    Returns
    -------
    x : ndarray, shape (N+1,)
        Squared speeds, (m/s)^2.
    u : ndarray, shape (N,)
        Path accelerations, m/s^2.
    info : dict
        ``build_time`` (the kernel's arrays, s), ``solve_time`` (the passes, s),
        ``timings`` (``bands``, ``backward``, ``forward``), ``evaluations`` (band
        evaluations), ``backward_passes``, ``forward_passes``, ``controllable_sets``
        (N+1, 2), ``greedy_conflicts`` (stages where the greedy step is not proven
        time-optimal; 0 means the profile is the optimum of the discretised problem,
        see :mod:`.native_kernel`), and ``x_periodic`` for periodic plans.

    Raises
    ------
    InfeasibleError
        If no profile satisfies the constraints, with where and which constraint.
    SolverError
        If the forward pass leaves the controllable sets (a numerical failure).
    """
    t0 = time.perf_counter()
    from slipplan.planning import native_kernel as nk

    bands, x_cap, deltas = kernel_arrays(disc)
    t1 = time.perf_counter()
    N = disc.n_stages
    K = np.empty((N + 1, 2))
    count = np.zeros(3, dtype=np.int64)
    info: dict = {}
    if periodic:
        status, seam, bad = nk.periodic_seam(
            bands, x_cap, deltas, float(disc.x_upper[-1]), K, count
        )
        if status == nk.SEAM_EMPTY_SET:
            raise diagnose.empty_set_error(disc, int(bad), 0.0)
        if status == nk.SEAM_NOT_FROM_REST:
            raise diagnose.no_periodic_lap_error()
        x_start = x_end = float(seam)
        info["x_periodic"] = x_start
    else:
        count[1] += 1
        bad = nk.backward_pass(bands, x_cap, deltas, x_end, x_end, K, count)
        if bad >= 0:
            raise diagnose.empty_set_error(disc, int(bad), x_end)
        lo, hi = float(K[0, 0]), float(K[0, 1])
        slack = START_RTOL * max(hi, x_start) + nk.XTOL_ABS
        if x_start > hi + slack:
            xs = np.empty(N + 1)
            failed = nk.braking_pass(bands, x_cap, deltas, float(x_start), xs)
            braking = diagnose.explain_braking(disc, xs, None if failed < 0 else int(failed))
            raise diagnose.start_too_fast_error(x_start, x_end, hi, braking)
        if x_start < lo - slack:
            raise diagnose.start_too_slow_error(disc, x_start, x_end, lo)
    t2 = time.perf_counter()
    x = np.empty(N + 1)
    u = np.empty(N)
    conflicts = np.empty(N, dtype=np.bool_)
    bad = nk.forward_pass(bands, deltas, K, float(x_start), x, u, conflicts)
    t3 = time.perf_counter()
    if bad >= 0:
        raise SolverError(
            f"native: the forward pass left the controllable sets at s = {disc.s[bad]:.4g} m "
            f"(v = {math.sqrt(max(x[bad], 0.0)):.4g} m/s)"
        )
    info.update(
        build_time=t1 - t0,
        solve_time=t3 - t1,
        timings={"bands": t1 - t0, "backward": t2 - t1, "forward": t3 - t2},
        evaluations=int(count[0]),
        backward_passes=int(count[1]),
        forward_passes=int(count[2]) + 1,
        controllable_sets=K,
        greedy_conflicts=int(np.count_nonzero(conflicts)),
    )
    return x, u, info
