"""TOPP-RA backend: reachability analysis with the ``toppra`` package.

The constraints of :mod:`slipplan.planning.discretisation` are handed to toppra
through its :class:`toppra.constraint.LinearConstraint` interface and solved with its
Seidel LP solver:

- each friction circle (and disc-tipping circle) ``|A_u u + A_x x| <= r`` becomes the
  polygon with M sides inscribed in it (M = ``[plan.toppra] polygon_sides``, default 64). The
  polygon is conservative and gives away a factor ``cos(pi/M)`` of the friction budget
  (M = 64: 0.12 %; the speed where friction binds is then at most 0.06 % low). In each
  stage the acceleration is expressed in the frame that turns ``A_u`` onto the first
  axis, where ``x >= 0`` is the upper half plane: only the M/2 faces of the upper half
  can be active, so only they are handed to toppra;
- the absolute-value rows (wheel accelerations, rotational slip, rectangle tipping)
  become pairs of linear rows;
- the wheel-speed and speed limits, and the stops, are toppra's ``xbound``.

toppra's Seidel solver and its passes judge feasibility with absolute tolerances (a row
holds if it is exceeded by less than 1e-10, the squared speed of each step of the
forward pass is trimmed by ``min(1e-8, 1e-4 x)``), which in SI units are not small on
every problem a file may state: at a wheel acceleration of 1e-3 m/s^2 on 2 mm stages the
forward pass's trim alone changes a stage's acceleration by 3e-6 m/s^2, 0.3 % of the
limit. So toppra is handed the problem in scaled units (:func:`v2_scale`): squared speeds
and accelerations divided by ``X``, the median over the grid of the largest squared speed
each point allows (so the squared speeds a plan reaches are of order 1), and every
constraint row divided by its own bound (so each row reads ``... <= 1``, and the solver's
tolerances are relative to it). The forward pass
is slipplan's own (:func:`_forward_pass`): toppra's stage LPs, each step's squared speed
clamped into the next controllable set instead of trimmed; so is the backward pass
(:func:`_controllable_sets`), which takes a set whose ends cross by a rounding (at a
stop) for a point instead of an empty set.

toppra imports matplotlib when it is imported, so it is imported here lazily, when a
plan is computed, never by ``import slipplan``.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from slipplan.errors import SolverError
from slipplan.planning.backend import BACKENDS, Backend, Solution
from slipplan.planning.discretisation import Discretisation
from slipplan.progress import current_activity
from slipplan.settings import Settings, setting

__all__ = [
    "ToppraBackend",
    "ToppraOptions",
    "solve_toppra",
    "polygon_faces",
    "max_end_speed",
    "v2_scale",
]

#: Relative tolerance of the bisection for the periodic lap speed.
PERIODIC_RTOL = 1e-7
#: Relative reductions of the periodic seam speed tried in turn (see solve_toppra).
PERIODIC_BACKOFF = (1e-6, 1e-5, 1e-4, 1e-3, 1e-2)
#: Relative slack with which a given start speed (in x) counts as inside the controllable
#: set (the native backend's ``START_RTOL``); a start that close is moved onto the set.
START_RTOL = 1e-9
#: Relative reductions of a grid point's squared speed tried in turn when the forward
#: pass's stage LP finds none of its accelerations feasible (rounding at the edge of a
#: controllable set; see _forward_pass).
FORWARD_BACKOFF = (1e-12, 1e-10, 1e-8, 1e-6)


def polygon_faces(sides: int) -> np.ndarray:
    """Outward unit normals of the upper-half faces of the inscribed M-gon.

    The polygon has vertices at angles ``2 pi j / M`` (so 0 and pi are vertices and the
    polygon is symmetric about the first axis); its faces with both vertices in the
    upper half plane are returned, shape (M/2, 2). Each face lies at distance
    ``r cos(pi/M)`` from the centre.
    """
    if sides % 2:
        sides += 1
    mid = (np.arange(sides // 2) + 0.5) * (2.0 * math.pi / sides)
    return np.stack([np.cos(mid), np.sin(mid)], axis=1)


def _frames(A_u: np.ndarray, A_x: np.ndarray) -> np.ndarray:
    """Per-point orthogonal maps Q (P, 2, 2) with Q A_u on +e1 and Q A_x in the upper half."""
    nu = np.linalg.norm(A_u, axis=-1)
    e1 = A_u / np.where(nu > 0, nu, 1.0)[:, None]
    e1 = np.where((nu > 0)[:, None], e1, np.array([1.0, 0.0]))
    e2 = np.stack([-e1[:, 1], e1[:, 0]], axis=1)
    # reflect where A_x points to the lower half so that x >= 0 maps to v_2 >= 0
    flip = np.sum(A_x * e2, axis=1) < 0
    e2 = np.where(flip[:, None], -e2, e2)
    return np.stack([e1, e2], axis=1)


def _make_constraint_classes():
    """Define the toppra constraint class (needs toppra imported)."""
    from toppra.constraint import DiscretizationType, LinearConstraint

    class StageConstraint(LinearConstraint):
        """Precomputed canonical rows ``F (a u + b x) <= h`` of every stage, and x bounds.

        Used three ways by :func:`build_constraints`: one friction (or tipping) circle as
        the inscribed half-polygon at both stage ends, ``v = [Q_i a(s_i; u, x_i),
        Q'_{i+1} a(s_{i+1}; u, x_i + 2 Delta_i u)]``; the absolute-value rows at both
        ends; and (with ``a = None``) only the bounds ``0 <= x <= v2_upper``. ``F`` and
        ``h`` are the same at every stage (toppra's ``identical``), which keeps toppra's
        set-up vectorised.
        """

        def __init__(self, a, b, F, h, xbound=None):
            super().__init__()
            self.identical = True
            self.discretization_type = DiscretizationType.Collocation
            c = None if a is None else np.zeros_like(a)
            self._params = (a, b, c, F, h, None, xbound)

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            return self._params

    return StageConstraint


_CLASSES = None


def _classes():
    global _CLASSES
    if _CLASSES is None:
        _CLASSES = _make_constraint_classes()
    return _CLASSES


class _Interval:
    """The minimal geometric-path object toppra's algorithm asks for: its s-interval."""

    def __init__(self, length: float):
        self.path_interval = np.array([0.0, length])
        self._length = length

    def get_duration(self) -> float:
        return self._length


def v2_scale(disc: Discretisation) -> float:
    """``X``, (m/s)^2: the unit of squared speed (and of acceleration) toppra is given.

    From the largest squared speed any acceleration allows at each grid point (every
    constraint's :meth:`~slipplan.slipmodel.PathConstraints.v2_limits` and the speed
    bounds, both sides of each point): their median, or a thousandth of their largest
    if that is more (1 if none is finite and positive). The squared speeds a plan
    reaches are then near order 1 in toppra's units and at most 1e3, so that its
    absolute tolerances are relative to the problem's own speeds. Neither alone does:
    a speed bound that binds nowhere (100 m/s at the inflections of a slick sine) puts
    the reached speeds at 1e-7 of the largest, and a course that is mostly a sharp
    clothoid puts its straight's at 1e7 of the median. :func:`solve_toppra` scales again
    if the controllable sets end far from order 1 (:data:`SCALE_RANGE`).
    """
    limits = []
    for side in (disc.start, disc.end):
        fam = side.v2_limits()
        limits.append(np.minimum.reduce([np.asarray(v, dtype=float) for v in fam.values()]))
    mvc = np.minimum(*limits)
    mvc = mvc[np.isfinite(mvc) & (mvc > 0)]
    return max(float(np.median(mvc)), 1e-3 * float(mvc.max())) if mvc.size else 1.0


def build_constraints(disc: Discretisation, polygon_sides: int, scale: float = 1.0) -> list:
    """The toppra constraint objects of a discretised problem (vectorised over stages).

    In the scaled units of :func:`v2_scale`: toppra's ``x`` and ``u`` are the squared
    speed and the acceleration divided by ``scale``, (m/s)^2 and m/s^2, and every row is
    divided by its bound (the friction radius, the row's limit), so that it reads
    ``F (a u + b x) <= h`` with ``h`` the polygon's ``cos(pi/M)`` or 1.
    """
    Stage = _classes()
    N = disc.n_stages
    deltas = disc.deltas
    faces = polygon_faces(polygon_sides)
    nf = len(faces)
    cos_half = math.cos(math.pi / (2 * nf))
    F = np.zeros((2 * nf, 4))
    F[:nf, :2] = faces
    F[nf:, 2:] = faces
    out = []
    st, en = disc.start, disc.end
    for j in range(len(st.cone_radius)):
        a = np.empty((N + 1, 4))
        b = np.empty((N + 1, 4))
        Q0 = _frames(st.cone_accel_coef[:, j], st.cone_v2_coef[:, j])
        Q1 = _frames(en.cone_accel_coef[:, j], en.cone_v2_coef[:, j])
        a0 = np.einsum("pij,pj->pi", Q0, st.cone_accel_coef[:, j])
        b0 = np.einsum("pij,pj->pi", Q0, st.cone_v2_coef[:, j])
        a1 = np.einsum("pij,pj->pi", Q1, en.cone_accel_coef[:, j])
        b1 = np.einsum("pij,pj->pi", Q1, en.cone_v2_coef[:, j])
        a[:, :2], b[:, :2] = a0, b0
        a[:-1, 2:] = a1[1:] + 2.0 * deltas[:, None] * b1[1:]
        b[:-1, 2:] = b1[1:]
        a[-1, 2:], b[-1, 2:] = a0[-1], b0[-1]
        unit = scale / float(st.cone_radius[j])  # the circle's radius becomes 1
        h = np.full(2 * nf, cos_half)
        out.append(Stage(a * unit, b * unit, F, h))
    n_rows = len(st.row_bound)
    if n_rows:
        a = np.empty((N + 1, 2 * n_rows))
        b = np.empty((N + 1, 2 * n_rows))
        a[:, :n_rows], b[:, :n_rows] = st.row_accel_coef, st.row_v2_coef
        a[:-1, n_rows:] = en.row_accel_coef[1:] + 2.0 * deltas[:, None] * en.row_v2_coef[1:]
        b[:-1, n_rows:] = en.row_v2_coef[1:]
        a[-1, n_rows:], b[-1, n_rows:] = st.row_accel_coef[-1], st.row_v2_coef[-1]
        unit = np.tile(scale / np.asarray(st.row_bound, dtype=float), 2)  # bounds become 1
        eye = np.eye(2 * n_rows)
        Fr = np.vstack([eye, -eye])
        hr = np.ones(4 * n_rows)
        out.append(Stage(a * unit, b * unit, Fr, hr))
    xbound = np.stack([np.zeros(N + 1), np.asarray(disc.v2_upper, dtype=float) / scale], axis=1)
    out.append(Stage(None, None, None, None, xbound))
    return out


def _instance(disc: Discretisation, constraints: list):
    import toppra.algorithm as ta

    return ta.TOPPRA(
        constraints, _Interval(float(disc.s[-1])), gridpoints=disc.s, solver_wrapper="seidel"
    )


#: Stage LPs between two progress reports of the TOPP-RA passes.
PROGRESS_CHUNK = 2000


class _CountingSolver:
    """toppra's solver wrapper, counting the stage LPs for the progress line.

    toppra's algorithms call their wrapper's methods from Python, so this proxy sees
    every ``solve_stagewise_optim``; everything else is passed through unchanged.
    """

    def __init__(self, wrapper, status):
        self._wrapper = wrapper
        self._status = status
        self._pending = 0

    def solve_stagewise_optim(self, *args):
        self._pending += 1
        if self._pending >= PROGRESS_CHUNK:
            self._status.count(self._pending)
            self._pending = 0
        return self._wrapper.solve_stagewise_optim(*args)

    def __getattr__(self, name):
        return getattr(self._wrapper, name)


def _quiet_toppra():
    # toppra logs a warning for every uncontrollable instance; slipplan raises instead.
    logging.getLogger("toppra").setLevel(logging.ERROR)


def solve_toppra(
    disc: Discretisation,
    *,
    v2_start: float | None,
    v2_end: float | None,
    periodic: bool,
    polygon_sides: int = 64,
) -> tuple[np.ndarray, np.ndarray, dict]:
    """Solve the discretised problem with TOPP-RA.

    Parameters
    ----------
    disc : Discretisation
    v2_start, v2_end : float or None
        Squared speeds at the ends, (m/s)^2 (ignored when ``periodic``).
    periodic : bool
        Find the fastest lap with equal speed at both ends.
    polygon_sides : int
        M of the inscribed friction polygons.

    Returns
    -------
    x : ndarray, shape (N+1,)
        Squared speeds, (m/s)^2.
    u : ndarray, shape (N,)
        Stage accelerations ``(x_{i+1} - x_i) / (2 Delta_i)``, m/s^2.
    info : dict
        ``build_time`` (constraint objects and toppra set-up, s), ``solve_time``
        (the passes, s), ``v2_scale`` (toppra's unit of squared speed, (m/s)^2, see
        :func:`v2_scale`), ``v2_periodic`` for periodic plans.

    Raises
    ------
    InfeasibleError
        If no profile satisfies the constraints, with where and which constraint.
    """
    _quiet_toppra()
    t0 = time.perf_counter()
    X = v2_scale(disc)
    constraints = build_constraints(disc, polygon_sides, X)
    t_c = time.perf_counter()
    inst = _instance(disc, constraints)
    status = current_activity()
    shown = getattr(status, "shown", False)
    if shown:
        # two LPs per stage for the controllable sets, one for the forward pass; a
        # periodic lap repeats the backward pass while it bisects on the seam speed
        status.step(
            f"toppra, {disc.n_stages} stages: stage LPs", None if periodic else 3 * disc.n_stages
        )
        inst.solver_wrapper = _CountingSolver(inst.solver_wrapper, status)
    t1 = time.perf_counter()
    # The controllable sets say which squared speeds a plan can have (towards v_end, or
    # towards rest for a lap): if they are far from order 1 in these units, the problem
    # is handed over again in theirs.
    K = _controllable_sets(inst, 0.0 if periodic else v2_end / X)
    X_new = _rescaled(K, X)
    if X_new is not None:
        X, K = X_new, None
        inst = _instance(disc, build_constraints(disc, polygon_sides, X))
        if shown:
            inst.solver_wrapper = _CountingSolver(inst.solver_wrapper, status)
    info: dict = {}
    if periodic:
        x_star = _periodic_speed(inst, disc, X)
        # At x* itself the lap only just closes (the reachable set at s = L touches x*),
        # and the forward pass may miss a point it reaches tangentially by a rounding:
        # back off by a tiny relative amount until it lands (1e-6 in x costs 5e-7 of the
        # seam speed).
        for backoff in PERIODIC_BACKOFF:
            v2_start = v2_end = x_star * (1.0 - backoff)
            x, K_lap = _profile(inst, v2_start / X, v2_end / X)
            if x is not None:
                break
        info["v2_periodic"] = v2_start
        info["periodic_backoff"] = backoff
        K = K_lap
    else:
        x, K = _profile(inst, v2_start / X, v2_end / X, K)
    t2 = time.perf_counter()
    if x is None:
        _raise_infeasible(inst, disc, K, v2_start, v2_end, X)
    x = x * X
    u = np.diff(x) / (2.0 * disc.deltas)
    info["build_time"] = t1 - t0
    info["solve_time"] = t2 - t1
    info["timings"] = {"constraints": t_c - t0, "toppra_setup": t1 - t_c, "toppra_solve": t2 - t1}
    info["controllable_sets"] = K * X
    info["v2_scale"] = X
    return x, u, info


#: The controllable sets' largest squared speed, in toppra's units, outside which the
#: problem is scaled again to its own units (see _rescaled).
SCALE_RANGE = (1e-3, 1e3)


def _rescaled(K: np.ndarray, scale: float) -> float | None:
    """A better unit of squared speed than ``scale``, or None if it will do.

    ``K`` is a pass of controllable (or reachable) sets in units of ``scale``: its
    largest finite upper end is the largest squared speed a plan can have. Outside
    :data:`SCALE_RANGE` (an acceleration-limited straight far below its speed bound)
    toppra's tolerances become a large part of the profile, so that squared speed
    becomes the unit.
    """
    top = K[:, 1][np.isfinite(K[:, 1])]
    top = float(top.max()) if top.size else 0.0
    if top <= 0.0 or SCALE_RANGE[0] <= top <= SCALE_RANGE[1]:
        return None
    return top * scale


def _profile(
    inst, x_start: float, x_end: float, K: np.ndarray | None = None
) -> tuple[np.ndarray | None, np.ndarray]:
    """The time-optimal profile from ``x_start`` to ``x_end`` (scaled units, see
    :func:`v2_scale`): toppra's controllable sets (``K`` if given), then
    :func:`_forward_pass`.

    Returns ``(x, K)``; ``x`` is None if there is none (``K``, shape (N+1, 2), then says
    why: NaN where a controllable set is empty, or ``x_start`` outside ``K[0]``).
    """
    if K is None:
        K = _controllable_sets(inst, x_end)
    if np.isnan(K).any():
        return None, K
    lo, hi = float(K[0, 0]), float(K[0, 1])
    slack = START_RTOL * max(hi, x_start)
    if not (lo - slack <= x_start <= hi + slack):
        return None, K
    return _forward_pass(inst, K, min(max(x_start, lo), hi)), K


#: Largest excess of a controllable set's lower end over its upper end taken for a
#: rounding (and the set for the point where they meet), in toppra's units (of order 1).
EMPTY_TOL = 1e-12


def _controllable_sets(inst, x_end: float) -> np.ndarray:
    """toppra's backward pass: the controllable sets towards ``x_end`` at s = L.

    As ``compute_controllable_sets`` of toppra's algorithm (the two stage LPs of every
    grid point, from the end), except that a set whose ends cross by at most
    :data:`EMPTY_TOL` is taken as the single point where they meet: at a stop, where
    the next set is ``[0, 0]``, the LP's lower end came out as 7e-18 over its upper
    end, and the set before it empty (a false "infeasible").

    Returns
    -------
    ndarray, shape (N+1, 2)
        ``K[i] = (lowest, highest)`` squared speed at grid point i (toppra's units); NaN
        at the first grid point (counting backward) whose LPs find nothing, zeros
        before it.
    """
    sw = inst.solver_wrapper
    n = sw.get_no_stages()
    K = np.zeros((n + 1, 2))
    K[n] = (x_end, x_end)
    g_upper = np.array([1e-9, -1.0])  # toppra's: the highest x (a hair towards low u)
    g_lower = -g_upper
    sw.setup_solver()
    for i in range(n - 1, -1, -1):
        lo_next, hi_next = K[i + 1]
        hi = sw.solve_stagewise_optim(i, None, g_upper, np.nan, np.nan, lo_next, hi_next)[1]
        lo = sw.solve_stagewise_optim(i, None, g_lower, np.nan, np.nan, lo_next, hi_next)[1]
        lo = max(lo, 0.0)
        if lo > hi and lo - hi <= EMPTY_TOL * max(1.0, hi):
            lo = hi = max(hi, 0.0)
        if math.isnan(lo) or math.isnan(hi):
            K[i] = np.nan
            break
        K[i] = (lo, hi)  # crossed by more: empty, which the next stage's LPs find
    sw.close_solver()
    return K


def _forward_pass(inst, K: np.ndarray, x_start: float) -> np.ndarray | None:
    """The greedy forward pass of TOPP-RA through the controllable sets ``K``.

    At each grid point the largest acceleration whose next squared speed lies in the
    next controllable set (toppra's stage LP); the next squared speed is clamped into
    that set, which the LP meets up to its tolerance. toppra's own pass also trims it by
    ``min(1e-8, 1e-4 x)``, an absolute amount that is a large part of a stage's change of
    ``x`` on slow problems (module docstring). Where the stage LP finds nothing (a
    squared speed a rounding outside the set), it is lowered by
    :data:`FORWARD_BACKOFF` in turn.

    Returns the squared speeds, shape (N+1,), in ``K``'s units, or None if a stage still
    fails.
    """
    sw = inst.solver_wrapper
    deltas = np.asarray(sw.get_deltas(), dtype=float)
    n = len(deltas)
    xs = np.empty(n + 1)
    xs[0] = x_start
    g = np.array([0.0, -1.0])  # minimise -(x + 2 delta u) at fixed x: the fastest step
    for i in range(n):
        g[0] = -2.0 * deltas[i]
        x = xs[i]
        for backoff in (0.0, *FORWARD_BACKOFF):
            xi = x * (1.0 - backoff)
            res = sw.solve_stagewise_optim(i, None, g, xi, xi, K[i + 1, 0], K[i + 1, 1])
            if not math.isnan(res[0]):
                break
        else:
            return None
        xs[i] = xi
        xs[i + 1] = min(K[i + 1, 1], max(K[i + 1, 0], xi + 2.0 * deltas[i] * float(res[0])))
    return xs


@dataclass(frozen=True)
class ToppraOptions(Settings):
    """The ``[plan.toppra]`` table: options of the TOPP-RA backend."""

    TABLE = "plan.toppra"
    polygon_sides: int = setting(
        64,
        unit="sides",
        ge=8,
        le=4096,
        applies_to="toppra",
        doc="sides of the polygon inscribed in each friction circle (gives away cos(pi/M))",
    )


@BACKENDS.register
class ToppraBackend(Backend):
    """TOPP-RA with the ``toppra`` package (module docstring); it locates infeasibility."""

    name = "toppra"
    Options = ToppraOptions
    diagnoses_infeasibility = True
    exact = False

    def solve(self, disc, *, v2_start, v2_end, periodic, options, warm_start=None) -> Solution:
        """See :meth:`slipplan.planning.backend.Backend.solve`."""
        x, _, info = solve_toppra(
            disc,
            v2_start=v2_start,
            v2_end=v2_end,
            periodic=periodic,
            polygon_sides=options.polygon_sides,
        )
        return Solution(
            v2=x,
            build_time=info["build_time"],
            solve_time=info["solve_time"],
            timings=info["timings"],
            periodic_v2=info.get("v2_periodic"),
        )


def max_end_speed(disc: Discretisation, v_start: float, polygon_sides: int = 64) -> float:
    """The fastest speed at the end of the course reachable from ``v_start``, m/s.

    The upper end of TOPP-RA's reachable set at the last grid point (0 if the course
    cannot be driven from ``v_start`` at all).
    """
    _quiet_toppra()
    X = v2_scale(disc)
    inst = _instance(disc, build_constraints(disc, polygon_sides, X))
    L = inst.compute_reachable_sets(v_start / math.sqrt(X), v_start / math.sqrt(X))
    X_new = _rescaled(L, X)  # see solve_toppra
    if X_new is not None:
        X = X_new
        inst = _instance(disc, build_constraints(disc, polygon_sides, X))
        L = inst.compute_reachable_sets(v_start / math.sqrt(X), v_start / math.sqrt(X))
    top = float(L[-1, 1]) * X
    return math.sqrt(top) if math.isfinite(top) and top > 0 else 0.0


def _controllable_upper(inst, x_target: float) -> tuple[float, float]:
    K = _controllable_sets(inst, x_target)
    if np.isnan(K[0]).any():
        return -1.0, -1.0
    return float(K[0, 0]), float(K[0, 1])


def _periodic_speed(inst, disc: Discretisation, scale: float) -> float:
    """Largest x0 with a feasible profile from x0 at s = 0 back to x0 at s = L, (m/s)^2.

    The pointwise maximum of two feasible profiles is feasible, so the time-optimal
    periodic profile starts from the largest such x0. Feasibility of x0 is
    ``x0 in K_0(x0)`` (the controllable set at s = 0 for the target x_N = x0); it holds
    on an interval [0, x*] found by bisection, in toppra's scaled units (``scale``, see
    :func:`v2_scale`), where the squared speeds a lap reaches are of order 1.
    """
    eps = 1e-12  # of the scaled squared speed, of order 1
    hi = float(min(disc.v2_upper[0], disc.v2_upper[-1])) / scale
    lo_k, hi_k = _controllable_upper(inst, hi)
    if lo_k - eps <= hi <= hi_k + eps:
        return hi * scale
    lo = 0.0
    lo_k, hi_k = _controllable_upper(inst, lo)
    if not (lo_k <= eps):
        from slipplan.planning.diagnose import no_periodic_lap_error

        raise no_periodic_lap_error()
    while hi - lo > PERIODIC_RTOL * max(hi, eps):
        mid = 0.5 * (lo + hi)
        k_lo, k_hi = _controllable_upper(inst, mid)
        if k_lo - eps <= mid <= k_hi + eps:
            lo = mid
        else:
            hi = mid
    return lo * scale


def _raise_infeasible(
    inst, disc: Discretisation, K, v2_start: float, v2_end: float, scale: float
) -> None:
    """Locate why TOPP-RA found no profile and raise InfeasibleError.

    ``K`` is toppra's controllable sets in its scaled units (``scale``, see
    :func:`v2_scale`); the squared speeds are in (m/s)^2.
    """
    from slipplan.planning import diagnose

    if K is not None and np.isnan(K).any():
        # The controllable sets become empty at the first NaN stage (counting backward).
        bad = np.flatnonzero(np.isnan(K).any(axis=1))
        raise diagnose.empty_set_error(disc, int(bad.max()), v2_end)
    if K is not None:
        lo, hi = float(K[0, 0]) * scale, float(K[0, 1]) * scale
        if v2_start > hi * (1.0 + START_RTOL):
            braking = _first_unbrakeable(inst, disc, v2_start, scale)
            raise diagnose.start_too_fast_error(v2_start, v2_end, hi, braking)
        if v2_start < lo * (1.0 - START_RTOL):
            raise diagnose.start_too_slow_error(disc, v2_start, v2_end, lo)
    raise SolverError("TOPP-RA failed in its forward pass on a controllable problem")


def _first_unbrakeable(
    inst, disc: Discretisation, v2_start: float, scale: float
) -> tuple[str, float, str]:
    """Brake as hard as allowed from v2_start: where does it fail, and what limits it?"""
    from slipplan.planning.diagnose import explain_braking

    sw = inst.solver_wrapper
    sw.setup_solver()
    x = v2_start / scale
    deltas = disc.deltas
    g = np.array([1.0, 0.0])  # minimise u
    xs = [x]
    for i in range(disc.n_stages):
        res = sw.solve_stagewise_optim(i, None, g, x, x, np.nan, np.nan)
        if np.isnan(res[0]):
            return explain_braking(disc, np.asarray(xs) * scale, i)
        x = max(x + 2.0 * deltas[i] * float(res[0]), 0.0)
        xs.append(x)
    return explain_braking(disc, np.asarray(xs) * scale, None)
