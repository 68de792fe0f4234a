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
backend), not inscribed polygons, and the plan is certified: its traversal time is
within ``[plan.native] optimality_gap`` (default 1e-5, relative) of the optimum of the
discretised problem, the same problem CasADi solves. The default is a hundredth of the
default grid tolerance (the plan's accuracy against the continuous problem): a tighter
gap costs a barrier solve (1-10 ms at 1000 stages) on problems whose greedy profile is
already within about 1e-6 but cannot be certified that close cheaply; the gap actually
certified (usually far smaller) is reported either way. TOPP-RA's greedy profile is that
optimum where the stage sets have the lattice property (:mod:`.native_kernel`: then the
gap is 0); elsewhere a lower bound of the optimum from the envelope of every feasible
profile certifies it or, when the bound is not close enough, a log-barrier Newton
solve with a tridiagonal Hessian (:mod:`.native_polish`) finds the optimum with a
certified gap. The solution reports the gap, the bound and what was done
(:class:`NativeSolution`); ``status`` is ``"acceptable"`` should the solve stop above
the gap asked for.

Infeasible problems raise the errors of :mod:`.diagnose` with the same words, ``s`` and
``constraint`` as the TOPP-RA backend.

Jerk limits (constraints between stages, :class:`~slipplan.slipmodel.RateConstraints`)
are not a stage-wise property, so the passes cannot impose them; the backend solves the
jerk-free problem first and then the jerk-limited one from it with the elastic barrier
method of :mod:`.barrier` (banded Newton steps, compiled in :mod:`.jerk_kernel`), which
reaches IPOPT's local optimum from the same start on the bundled problems, 50 times
faster at 1000 stages (``benchmarks/README.md``). It needs both ends at rest and an
open course; a periodic lap or a moving end, and a barrier solve that does not
converge, are solved by IPOPT (:mod:`.casadi_backend`) from the same jerk-free optimum
instead, and :attr:`NativeSolution.jerk_solver` and ``jerk_note`` say so. The profile
is checked against every limit, the rates included, like every backend's.

The kernel runs compiled (numba) or interpreted, the same source either way
(:mod:`.native_kernel`, "Why numba"). ``[plan.native] kernel`` (or the ``kernel=``
override of :func:`slipplan.plan`) chooses: ``compiled``, ``interpreted`` or ``auto``;
unset, the environment variable ``SLIPPLAN_NATIVE_KERNEL`` decides, and without it
``auto``: interpreted while the interpreted kernel time of the process, this plan's
estimate included, stays below numba's start-up cost (:data:`COMPILED_STARTUP`),
compiled from then on, and at once when the compiled kernel is already loaded. That is
the rent-or-buy rule: no process pays more than twice what the better choice in
hindsight would have cost.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

import numpy as np

from slipplan.errors import ProblemError, SolverError
from slipplan.planning import diagnose, native_polish
from slipplan.planning.backend import BACKENDS, Backend, Solution
from slipplan.planning.discretisation import Discretisation
from slipplan.settings import Settings, setting

__all__ = [
    "NativeBackend",
    "NativeOptions",
    "NativeSolution",
    "solve_native",
    "max_end_speed",
    "kernel_module",
    "requested_kernel",
    "START_RTOL",
    "COMPILED_STARTUP",
    "INTERPRETED_COST",
    "KERNEL_ENV",
]

#: Relative slack on a given start speed (in x) against the controllable set.
START_RTOL = 1e-9
#: numba's cost in a process that first uses the compiled kernel (import and first call,
#: warm disk cache), s. Measured 1.4 s on the shared 2-core machine at load 8 (import
#: 0.6 s, first call 0.76 s); idle, the import alone took 0.17 s, so about 0.35 s is
#: the idle estimate. The rule below needs only its ratio to INTERPRETED_COST.
COMPILED_STARTUP = 0.35
#: Interpreted kernel time per constraint band and band evaluation, s: measured 3 us at
#: load 8 (2.5-3.5 us over the bundled problems), scaled like COMPILED_STARTUP.
INTERPRETED_COST = 0.75e-6
#: Interpreted barrier-solve time per Newton step, stage and constraint, s: measured
#: 10 us at load 7, scaled like COMPILED_STARTUP.
INTERPRETED_NEWTON_COST = 2.5e-6
#: Newton steps the estimate assumes (measured 20-90, median 33).
NEWTON_STEPS = 40
#: Band evaluations per stage assumed by the estimate: open course (backward and
#: forward passes; measured 1-6) and periodic lap (seam search; measured 30).
EVALUATIONS_OPEN = 5.0
EVALUATIONS_PERIODIC = 30.0
#: The environment variable that chooses the kernel: auto, compiled or interpreted.
KERNEL_ENV = "SLIPPLAN_NATIVE_KERNEL"

_COMPILED_NAME = "slipplan.planning.native_kernel"
_INTERPRETED_NAME = "slipplan.planning.native_kernel_interpreted"
_interpreted: ModuleType | None = None
_interpreted_seconds = 0.0  # interpreted kernel time spent by this process, s


def _interpreted_kernel() -> ModuleType:
    """native_kernel.py loaded a second time, with njit a no-op (never imports numba)."""
    global _interpreted
    if _interpreted is None:
        path = Path(__file__).with_name("native_kernel.py")
        spec = importlib.util.spec_from_file_location(_INTERPRETED_NAME, path)
        module = importlib.util.module_from_spec(spec)
        module.INTERPRETED = True  # read by the module: njit becomes a no-op
        spec.loader.exec_module(module)
        _interpreted = module
    return _interpreted


#: The kernel choices of ``[plan.native] kernel`` and ``SLIPPLAN_NATIVE_KERNEL``.
KERNEL_CHOICES = ("auto", "compiled", "interpreted")


def requested_kernel(kernel: str | None) -> str:
    """``kernel``, or ``SLIPPLAN_NATIVE_KERNEL`` (default ``"auto"``) when it is None.

    Raises
    ------
    ProblemError
        If ``SLIPPLAN_NATIVE_KERNEL`` is not auto, compiled or interpreted.
    """
    if kernel is not None:
        return kernel
    mode = os.environ.get(KERNEL_ENV, "auto").strip().lower()
    if mode not in KERNEL_CHOICES:
        raise ProblemError(f"must be auto, compiled or interpreted, got {mode!r}", key=KERNEL_ENV)
    return mode


def kernel_module(
    n_stages: int, n_bands: int, periodic: bool, kernel: str | None = None, work: float = 0.0
) -> ModuleType:
    """The kernel to run a plan (or its barrier solve) with (module docstring).

    Parameters
    ----------
    n_stages, n_bands : int
        Stages N and constraint bands per stage of the plan.
    periodic : bool
    kernel : str, optional
        ``"auto"``, ``"compiled"`` or ``"interpreted"``; None: :func:`requested_kernel`.
    work : float, optional
        The interpreted time the step asks for instead of the passes' estimate, s
        (the barrier solve: :data:`INTERPRETED_NEWTON_COST` per Newton step, stage and
        constraint).

    Raises
    ------
    ProblemError
        If ``SLIPPLAN_NATIVE_KERNEL`` is not auto, compiled or interpreted.
    """
    mode = requested_kernel(kernel)
    if mode == "auto":
        if not work:
            evaluations = EVALUATIONS_PERIODIC if periodic else EVALUATIONS_OPEN
            work = INTERPRETED_COST * n_stages * (n_bands + 1) * evaluations
        if _COMPILED_NAME in sys.modules or _interpreted_seconds + work > COMPILED_STARTUP:
            mode = "compiled"
        else:
            mode = "interpreted"
    if mode == "compiled":
        from slipplan.planning import native_kernel

        return native_kernel
    return _interpreted_kernel()


def _plain(a: np.ndarray) -> np.ndarray:
    """A C-contiguous, writable float64 array (one numba specialisation for all)."""
    if a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable:
        return a  # the usual case; np.require costs ~3 us per call
    return np.require(a, dtype=np.float64, requirements=["C", "W"])


def kernel_arrays(
    disc: Discretisation, nk: ModuleType | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The kernel's per-stage bands, caps on x and stage lengths of a discretisation.

    ``nk`` is the kernel module (default: the compiled one).

    Returns
    -------
    bands : ndarray, shape (N, M, 3)
        ``(c, w, q)`` per constraint (see :func:`.native_kernel.stage_bands`).
    x_cap : ndarray, shape (N,)
        (m/s)^2.
    deltas : ndarray, shape (N,)
        m.
    """
    if nk is None:
        from slipplan.planning import native_kernel as nk

    st, en = disc.start, disc.end
    deltas = _plain(disc.deltas)
    bands, x_cap = nk.stage_bands(
        _plain(st.cone_accel_coef),
        _plain(st.cone_v2_coef),
        _plain(en.cone_accel_coef),
        _plain(en.cone_v2_coef),
        _plain(st.cone_radius),
        _plain(st.row_accel_coef),
        _plain(st.row_v2_coef),
        _plain(en.row_accel_coef),
        _plain(en.row_v2_coef),
        _plain(st.row_bound),
        _plain(disc.v2_upper),
        deltas,
    )
    return bands, x_cap, deltas


def solve_native(
    disc: Discretisation,
    *,
    v2_start: float | None,
    v2_end: float | None,
    periodic: bool,
    kernel: str | None = None,
    optimality_gap: float = 1e-5,
) -> tuple[np.ndarray, np.ndarray, dict]:
    """Solve the discretised problem with the native reachability kernel.

    Parameters
    ----------
    disc, v2_start, v2_end
        As :meth:`slipplan.planning.backend.Backend.solve`.
    periodic : bool
        Find the fastest lap with equal speed at both ends: the largest seam value
        ``x0`` with ``x0`` in ``K_0`` when ``K_N = {x0}``, TOPP-RA's definition, found
        from one free-end backward pass and a few forward reachable-set passes and
        certified by one backward pass to ``{x0}`` (:func:`.native_kernel.periodic_seam`).
    kernel : str, optional
        ``"auto"``, ``"compiled"`` or ``"interpreted"`` (:func:`kernel_module`).
    optimality_gap : float
        Relative gap in traversal time to the optimum to certify (module docstring);
        ``inf``: return the greedy profile without a certificate.

    Returns
    -------
    x : ndarray, shape (N+1,)
        Squared speeds, (m/s)^2.
    u : ndarray, shape (N,)
        Path accelerations, m/s^2.
    info : dict
        ``build_time`` (the kernel's arrays, s), ``solve_time`` (the rest, s),
        ``timings`` (``bands``, ``backward``, ``forward``, and ``envelope`` and
        ``polish`` when they ran), ``evaluations`` (band evaluations),
        ``backward_passes``, ``forward_passes``, ``controllable_sets`` (N+1, 2),
        ``greedy_conflicts`` (stages where the greedy step is not proven time-optimal,
        see :mod:`.native_kernel`), ``greedy_time`` (its traversal time, s),
        ``lower_bound`` (of the optimum, s), ``certified_gap``, ``newton_steps``,
        ``polished`` (whether x is the barrier solve's), ``kernel`` (``"compiled"`` or
        ``"interpreted"``), and ``v2_periodic`` for periodic plans.

    Raises
    ------
    InfeasibleError
        If no profile satisfies the constraints, with where and which constraint.
    SolverError
        If the forward pass leaves the controllable sets (a numerical failure).
    """
    global _interpreted_seconds
    t0 = time.perf_counter()
    n_bands = 2 * (len(disc.start.cone_radius) + len(disc.start.row_bound))
    kernel = requested_kernel(kernel)
    nk = kernel_module(disc.n_stages, n_bands, periodic, kernel)
    interpreted = nk.__name__ != _COMPILED_NAME
    with np.errstate(all="ignore"):  # the interpreted kernel divides like numba's
        try:
            x, u, info = _solve(disc, nk, v2_start, v2_end, periodic, optimality_gap, kernel,
                                t0)
        finally:
            if interpreted:
                _interpreted_seconds += time.perf_counter() - t0
    info["kernel"] = "interpreted" if interpreted else "compiled"
    return x, u, info


def max_end_speed(disc: Discretisation, v_start: float, kernel: str | None = None) -> float:
    """The fastest speed at the end of the course reachable from ``v_start``, m/s.

    The upper end of the exact reachable set at the last grid point
    (:func:`.native_kernel.reachable_end`) inside the controllable sets of a free end
    (``K_N = [0, v2_upper_N]``): exact friction circles, where TOPP-RA's
    (:func:`.toppra_backend.max_end_speed`) are inscribed polygons. 0 if the course
    cannot be driven from ``v_start`` at all.

    Parameters
    ----------
    disc : Discretisation
    v_start : float
        Speed at the first grid point, m/s.
    kernel : str, optional
        ``"auto"``, ``"compiled"`` or ``"interpreted"`` (:func:`kernel_module`).
    """
    n_bands = 2 * (len(disc.start.cone_radius) + len(disc.start.row_bound))
    nk = kernel_module(disc.n_stages, n_bands, False, requested_kernel(kernel))
    with np.errstate(all="ignore"):  # the interpreted kernel divides like numba's
        bands, x_cap, deltas = kernel_arrays(disc, nk)
        K = np.empty((disc.n_stages + 1, 2))
        count = np.zeros(3, dtype=np.int64)
        x0 = float(v_start) ** 2
        bad = nk.backward_pass(bands, x_cap, deltas, 0.0, float(disc.v2_upper[-1]), K, count)
        slack = START_RTOL * max(K[0, 1], x0) + nk.XTOL_ABS
        if bad >= 0 or not K[0, 0] - slack <= x0 <= K[0, 1] + slack:
            return 0.0
        _, top = nk.reachable_end(bands, deltas, K, min(max(x0, K[0, 0]), K[0, 1]), count)
    return math.sqrt(top) if math.isfinite(top) and top > 0.0 else 0.0


def _solve(
    disc: Discretisation, nk: ModuleType, v2_start, v2_end, periodic: bool, gap_rtol: float,
    kernel: str, t0: float,
):
    """:func:`solve_native` with the kernel module ``nk`` chosen."""
    bands, x_cap, deltas = kernel_arrays(disc, nk)
    t1 = time.perf_counter()
    N = disc.n_stages
    K = np.empty((N + 1, 2))
    count = np.zeros(3, dtype=np.int64)
    info: dict = {}
    if periodic:
        status, seam, bad = nk.periodic_seam(
            bands, x_cap, deltas, float(disc.v2_upper[-1]), K, count
        )
        if status == nk.SEAM_EMPTY_SET:
            raise diagnose.empty_set_error(disc, int(bad), 0.0)
        if status == nk.SEAM_NOT_FROM_REST:
            raise diagnose.no_periodic_lap_error()
        v2_start = v2_end = float(seam)
        info["v2_periodic"] = v2_start
    else:
        count[1] += 1
        bad = nk.backward_pass(bands, x_cap, deltas, v2_end, v2_end, K, count)
        if bad >= 0:
            raise diagnose.empty_set_error(disc, int(bad), v2_end)
        lo, hi = float(K[0, 0]), float(K[0, 1])
        slack = START_RTOL * max(hi, v2_start) + nk.XTOL_ABS
        if v2_start > hi + slack:
            xs = np.empty(N + 1)
            failed = nk.braking_pass(bands, x_cap, deltas, float(v2_start), xs)
            braking = diagnose.explain_braking(disc, xs, None if failed < 0 else int(failed))
            raise diagnose.start_too_fast_error(v2_start, v2_end, hi, braking)
        if v2_start < lo - slack:
            raise diagnose.start_too_slow_error(disc, v2_start, v2_end, lo)
    t2 = time.perf_counter()
    x = np.empty(N + 1)
    u = np.empty(N)
    conflicts = np.empty(N, dtype=np.bool_)
    bad = nk.forward_pass(bands, deltas, K, float(v2_start), x, u, conflicts)
    t3 = time.perf_counter()
    timings = {"bands": t1 - t0, "backward": t2 - t1, "forward": t3 - t2}
    if bad >= 0:
        raise SolverError(
            f"native: the forward pass left the controllable sets at s = {disc.s[bad]:.4g} m "
            f"(v = {math.sqrt(max(x[bad], 0.0)):.4g} m/s)"
        )
    n_conflicts = int(np.count_nonzero(conflicts))
    # the profile's time: compiled where the kernel is (numpy's seven passes cost more)
    profile_time = (nk.profile_time if nk.__name__ == _COMPILED_NAME
                    else native_polish.traversal_time)
    T_greedy = profile_time(x, deltas)
    lower, steps, polished = T_greedy, 0, False
    if (periodic or n_conflicts) and math.isfinite(gap_rtol):
        # The greedy profile is not proven optimal: bound the optimum from below by the
        # envelope of every feasible profile, and solve exactly if that is not enough.
        if periodic:
            box = np.empty_like(K)
            count[1] += 1
            nk.backward_pass(bands, x_cap, deltas, 0.0, v2_start, box, count)
            box[0, 1] = min(box[0, 1], v2_start)
        else:
            box = K
        z = np.empty(N + 1)
        nk.envelope_pass(bands, deltas, box, float(v2_start), z, count)
        lower = min(profile_time(z, deltas), T_greedy)
        t4 = time.perf_counter()
        timings["envelope"] = t4 - t3
        if T_greedy - lower > gap_rtol * lower:
            # every feasible profile lies in its controllable sets and below z
            box = np.stack([box[:, 0], np.minimum(box[:, 1], z)], axis=1)
            fixed = disc.v2_upper <= 0.0
            fixed |= box[:, 1] <= 0.0
            if not periodic:
                fixed[0] = fixed[-1] = True
            # the barrier solve costs far more per stage than the passes: a process on
            # the interpreted kernel may switch to the compiled one for it
            work = INTERPRETED_NEWTON_COST * NEWTON_STEPS * N * bands.shape[1]
            nk_solve = nk if nk.__name__ == _COMPILED_NAME else kernel_module(
                N, bands.shape[1], periodic, kernel, work + time.perf_counter() - t0
            )
            info["solve_kernel"] = "compiled" if nk_solve.__name__ == _COMPILED_NAME else (
                "interpreted")
            result = native_polish.barrier_polish(
                nk_solve, disc, bands, x, fixed, K, box, periodic, T_greedy - lower, gap_rtol
            )
            steps = result.newton_steps
            lower = max(lower, result.lower_bound)
            if result.time < T_greedy:
                x = result.x
                polished = True
            timings["polish"] = time.perf_counter() - t4
        t3 = time.perf_counter()
    T_x = profile_time(x, deltas) if polished else T_greedy
    info.update(
        build_time=t1 - t0,
        solve_time=t3 - t1,
        timings=timings,
        evaluations=int(count[0]),
        backward_passes=int(count[1]),
        forward_passes=int(count[2]) + 1,
        controllable_sets=K,
        greedy_conflicts=n_conflicts,
        greedy_time=T_greedy,
        lower_bound=lower,
        certified_gap=max(T_x / lower - 1.0, 0.0) if lower > 0 else math.inf,
        newton_steps=steps,
        polished=polished,
    )
    return x, np.diff(x) / (2.0 * deltas), info


@dataclass(frozen=True)
class NativeOptions(Settings):
    """The ``[plan.native]`` table: options of the native backend."""

    TABLE = "plan.native"
    kernel: str | None = setting(
        None, "str", choices=KERNEL_CHOICES, applies_to="native",
        doc="run the kernel compiled (numba), interpreted, or auto (interpreted until "
        "numba's start-up pays for itself); unset: SLIPPLAN_NATIVE_KERNEL, else auto",
    )
    optimality_gap: float = setting(
        1e-5, unit="-", ge=1e-9, allow_inf=True, applies_to="native",
        doc="relative gap in traversal time to the optimum of the discretised problem "
        "that the plan is certified within (inf: TOPP-RA's greedy profile, uncertified)",
    )


@dataclass(frozen=True)
class NativeSolution(Solution):
    """A :class:`~slipplan.planning.backend.Solution` with what the native backend knows.

    Attributes
    ----------
    kernel : str
        ``"compiled"`` or ``"interpreted"``.
    greedy_conflicts : int
        Stages where TOPP-RA's greedy step is not proven optimal (:mod:`.native_kernel`).
    controllable_sets : ndarray, shape (N+1, 2)
        ``K_i = [lo_i, hi_i]`` of the backward pass, (m/s)^2.
    evaluations : int
        Evaluations of a stage's constraint bands.
    greedy_time : float
        Traversal time of TOPP-RA's greedy profile, s.
    lower_bound : float
        A certified lower bound of the optimal traversal time of the discretised
        problem, s (:mod:`.native_polish`).
    certified_gap : float
        ``T / lower_bound - 1`` for the returned profile's traversal time T.
    newton_steps : int
        Newton steps of the barrier solve (0 when the greedy profile was certified).
    polished : bool
        Whether the profile is the barrier solve's rather than the greedy one.
    solve_kernel : str
        The kernel the barrier solve ran on (``""`` when there was none); a process on
        the interpreted kernel switches to the compiled one for it when its estimated
        interpreted cost exceeds numba's start-up (``kernel = "auto"``).
    jerk_solver : str
        With rate constraints (jerk limits): ``"barrier"`` (the elastic barrier method
        of :mod:`.barrier`), or ``"casadi"`` where IPOPT solved it instead (a periodic
        lap, an end not at rest, or the barrier method not converging; ``jerk_note``
        says which); ``""`` without.
    jerk_note : str
        Why CasADi solved the jerk-limited problem (``""`` when it did not).
    """

    kernel: str = "compiled"
    greedy_conflicts: int = 0
    controllable_sets: np.ndarray | None = field(default=None, repr=False)
    evaluations: int = 0
    greedy_time: float = math.nan
    lower_bound: float = math.nan
    certified_gap: float = math.nan
    newton_steps: int = 0
    polished: bool = False
    solve_kernel: str = ""
    jerk_solver: str = ""
    jerk_note: str = ""


@BACKENDS.register
class NativeBackend(Backend):
    """TOPP-RA's passes with exact friction circles, compiled with numba (module docstring).

    Exact (no polygons), locates infeasibility like TOPP-RA. Constraints between stages
    (jerk limits) are solved from the jerk-free optimum by the elastic barrier method
    of :mod:`.barrier` (compiled, :mod:`.jerk_kernel`) on a course from rest to rest;
    a periodic lap or an end speed above 0 (the barrier method's start needs both ends
    at rest), or a barrier solve that does not converge, is handed to the CasADi
    backend from the same jerk-free optimum, and the solution says so
    (:attr:`NativeSolution.jerk_solver`).
    """

    name = "native"
    Options = NativeOptions
    diagnoses_infeasibility = True
    exact = True
    rate_constraints = True

    def solve(self, disc, *, v2_start, v2_end, periodic, options, warm_start=None) -> Solution:
        """See :meth:`slipplan.planning.backend.Backend.solve`.

        ``warm_start`` is used by the jerk-limited barrier method only, and only when it
        is a previous solution of the same grid (``v2``): the barrier method then starts
        from it instead of the jerk-free optimum (``slipplan.plan`` does not pass one:
        benchmarks/README.md, issue 23)."""
        if disc.rates is not None:
            start = getattr(warm_start, "v2", None)
            if start is not None and len(start) != len(disc.s):
                start = None
            return self._solve_rates(disc, v2_start, v2_end, periodic, options, start)
        gap = options.optimality_gap
        x, _, info = solve_native(
            disc, v2_start=v2_start, v2_end=v2_end, periodic=periodic, kernel=options.kernel,
            optimality_gap=gap,
        )
        certified = info["certified_gap"] <= gap
        return NativeSolution(
            v2=x, build_time=info["build_time"], solve_time=info["solve_time"],
            timings=info["timings"], periodic_v2=info.get("v2_periodic"),
            status="optimal" if certified or not math.isfinite(gap) else "acceptable",
            iterations=info["newton_steps"] if info["polished"] else None,
            kernel=info["kernel"], greedy_conflicts=info["greedy_conflicts"],
            controllable_sets=info["controllable_sets"], evaluations=info["evaluations"],
            greedy_time=info["greedy_time"], lower_bound=info["lower_bound"],
            certified_gap=info["certified_gap"], newton_steps=info["newton_steps"],
            polished=info["polished"], solve_kernel=info.get("solve_kernel", ""),
        )

    def _solve_rates(self, disc, v2_start, v2_end, periodic, options, start=None) -> Solution:
        """The jerk-limited problem: the jerk-free optimum, then the barrier method (from
        ``start``, squared speeds, when given)."""
        from slipplan.planning import barrier
        from slipplan.planning.casadi_backend import solve_casadi

        t0 = time.perf_counter()
        # the barrier solve is compiled, so the jerk-free passes are too
        x_free, _, info = solve_native(
            dataclasses.replace(disc, rates=None), v2_start=v2_start, v2_end=v2_end,
            periodic=periodic, kernel="compiled", optimality_gap=options.optimality_gap,
        )
        t1 = time.perf_counter()
        note = ""
        if periodic:
            note = "a periodic lap"
        elif v2_start != 0.0 or v2_end != 0.0:
            note = "an end speed above 0"
        result = None
        ran = not note  # the barrier runs (and may not converge)
        if ran:
            try:
                result = barrier.solve_jerk_limited(disc, x_free if start is None else start)
            except SolverError as err:
                note = f"the barrier method did not converge ({err})"
        t2 = time.perf_counter()
        timings = {"jerk_free_start": t1 - t0}
        if ran:
            timings["barrier"] = t2 - t1
        if result is not None:
            return NativeSolution(
                v2=result.v2, build_time=t1 - t0, solve_time=t2 - t1, timings=timings,
                iterations=result.newton_steps, kernel="compiled",
                controllable_sets=info["controllable_sets"],
                newton_steps=result.newton_steps, jerk_solver="barrier",
            )
        try:
            x, _, cinfo = solve_casadi(disc, v2_start=v2_start, v2_end=v2_end,
                                       periodic=periodic, start_v2=x_free)
        except SolverError as err:
            raise SolverError(
                f"the native backend handed the jerk-limited problem to IPOPT ({note}), "
                f"which failed too: {err}"
            ) from None
        t3 = time.perf_counter()
        timings["ipopt"] = t3 - t2
        status = cinfo["return_status"]
        return NativeSolution(
            v2=x, build_time=t1 - t0, solve_time=t3 - t1, timings=timings,
            status="acceptable" if status == "Solved_To_Acceptable_Level" else "optimal",
            iterations=cinfo["iterations"], periodic_v2=float(x[0]) if periodic else None,
            kernel="compiled", controllable_sets=info["controllable_sets"],
            jerk_solver="casadi", jerk_note=note,
        )
