"""The plan: a velocity profile along the course and everything derived from it."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from slipplan import slipmodel as sm
from slipplan.errors import SolverError
from slipplan.outputs import write_text
from slipplan.planning.backend import Solution
from slipplan.planning.discretisation import Discretisation
from slipplan.planning.sampling import (
    PlanSamples,
    arc_length_query,
    sample_times,
    stage_index,
    uniform_times,
)
from slipplan.problem import Problem

__all__ = [
    "Plan",
    "build_plan",
    "binding_labels",
    "stage_utilisation",
    "max_violation",
    "CSV_BASE_COLUMNS",
    "BINDING_THRESHOLD",
    "LOAD_CONSTRAINT_PREFIXES",
    "FEASIBILITY_TOL",
]

#: The columns every CSV starts with, in this order (SI units in the names).
CSV_BASE_COLUMNS = (
    "t_s",
    "s_m",
    "x_m",
    "y_m",
    "theta_rad",
    "kappa_radpm",
    "v_mps",
    "a_mps2",
    "omega_radps",
    "v_left_mps",
    "v_right_mps",
)
#: Binding labels that belong to the load (not to the robot's own limits).
LOAD_CONSTRAINT_PREFIXES = ("friction:", "tipping:", "rotation:")
#: A constraint counts as binding at a sample when its utilisation is at least this.
BINDING_THRESHOLD = 0.995
#: Largest utilisation a backend's solution may show at the grid points before the
#: plan is rejected as wrong (relative, on top of 1).
FEASIBILITY_TOL = 1e-4


@dataclass(frozen=True, eq=False)
class Plan:
    """A time-optimal velocity profile along a course.

    Every array has one entry per grid point (N+1). The path acceleration is constant
    on each stage, so ``a[i]`` is the acceleration leaving sample i (the last sample
    repeats the last stage's).

    Attributes
    ----------
    s, t : ndarray
        Arc length (m) and time (s).
    x, y, theta, kappa : ndarray
        Course position (m), heading (rad) and signed curvature (1/m).
    v, a, omega : ndarray
        Speed (m/s), path acceleration (m/s^2) and yaw rate (rad/s).
    v_left, v_right : ndarray
        Wheel speeds, m/s.
    slip_util : dict of str to ndarray
        Friction utilisation ``|a|/(mu_static g)`` of each object (worst placement,
        nominal mu, worst of the two stages meeting at the sample).
    tip_util, rot_util : dict of str to ndarray
        Tipping and rotational-slip utilisation of objects that have them.
    binding : ndarray of str
        The constraint that binds at each sample (``"friction:cup"``,
        ``"wheel_speed"``, ...), or ``"none"``. These four are derived on first use
        (a plan made online is used for its profile), then kept.
    jerk : ndarray or None
        When the robot has a jerk limit: the path jerk at each sample, m/s^3, the change
        from the acceleration of the stage arriving to that of the stage leaving over the
        time between their midpoints (:class:`~slipplan.slipmodel.RateConstraints`); at a
        rest end, from or to zero acceleration over half a stage. None otherwise.
    traversal_time : float
        s.
    backend : str
        The backend that solved it.
    solution : Solution
        What the backend returned: its status (``"optimal"`` or ``"acceptable"``),
        timings and iterations.
    discretise_time, assemble_time : float
        Wall time spent building the grid and constraints, and checking the solution
        and deriving this plan from it, s.
    periodic : bool
        True for the periodic lap profile of a closed course.
    stops : tuple of float
        Arc lengths where the plan stops at a curvature jump, m.
    friction_margin : float
        The margin the plan was computed with.
    stage_util : tuple
        The constraint re-check: the utilisation of every constraint at both ends of
        every stage (:func:`stage_utilisation`).
    """

    problem: Problem = field(repr=False)
    discretisation: Discretisation = field(repr=False)
    s: np.ndarray = field(repr=False)
    t: np.ndarray = field(repr=False)
    x: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    theta: np.ndarray = field(repr=False)
    kappa: np.ndarray = field(repr=False)
    v: np.ndarray = field(repr=False)
    a: np.ndarray = field(repr=False)
    omega: np.ndarray = field(repr=False)
    v_left: np.ndarray = field(repr=False)
    v_right: np.ndarray = field(repr=False)
    jerk: np.ndarray | None = field(repr=False)
    traversal_time: float
    backend: str
    solution: Solution = field(repr=False)
    discretise_time: float
    assemble_time: float
    periodic: bool
    stops: tuple[float, ...]
    friction_margin: float
    #: The re-check's utilisation of every constraint at both ends of every stage
    #: (:func:`stage_utilisation`), kept for :attr:`binding`.
    stage_util: tuple = field(repr=False, default=None)

    # The per-sample utilisations and labels are derived on first use: planning online
    # (replanning in the loop, sweeps) needs the profile and its check, not these.
    @cached_property
    def _utilisations(self) -> tuple[dict, dict, dict]:
        return sample_utilisations(self.problem, self.discretisation, self.v, self.a[:-1],
                                   self.periodic)

    @cached_property
    def slip_util(self) -> dict[str, np.ndarray]:
        """Friction utilisation ``|a|/(mu_static g)`` of each object, by name.

        Worst placement, nominal mu, worst of the two stages meeting at the sample.
        """
        return self._utilisations[0]

    @cached_property
    def tip_util(self) -> dict[str, np.ndarray]:
        """Tipping utilisation of each object that can tip, by name."""
        return self._utilisations[1]

    @cached_property
    def rot_util(self) -> dict[str, np.ndarray]:
        """Rotational-slip utilisation of each object with a footprint, by name."""
        return self._utilisations[2]

    @cached_property
    def binding(self) -> np.ndarray:
        """The constraint that binds at each sample (``"friction:cup"``, ...) or ``"none"``."""
        x = self.v**2
        return binding_labels(self.discretisation, self.a[:-1], x, self.stage_util)

    @property
    def n_points(self) -> int:
        """Number of samples."""
        return len(self.s)

    @property
    def max_friction_utilisation(self) -> float:
        """Largest friction utilisation over objects and samples (nominal mu)."""
        return max(float(np.max(u)) for u in self.slip_util.values())

    @property
    def margin_achieved(self) -> float:
        """``1 / max_friction_utilisation``: the factor by which mu could drop, nominal."""
        peak = self.max_friction_utilisation
        return math.inf if peak <= 0 else 1.0 / peak

    @property
    def status(self) -> str:
        """The backend's status: ``"optimal"`` or ``"acceptable"`` (looser tolerance)."""
        return self.solution.status

    @property
    def build_time(self) -> float:
        """Wall time spent building the problem (grid, constraints, solver set-up), s."""
        return self.discretise_time + self.solution.build_time

    @property
    def solve_time(self) -> float:
        """Wall time spent in the backend's solver, s."""
        return self.solution.solve_time

    @property
    def timings(self) -> dict[str, float]:
        """Wall time of every step, s: ``discretise``, the backend's steps, ``assemble``."""
        return {"discretise": self.discretise_time, **self.solution.timings,
                "assemble": self.assemble_time}

    @property
    def total_time(self) -> float:
        """End-to-end planning time: build, solve and assembling the plan, s."""
        return self.build_time + self.solve_time + self.assemble_time

    def speed_at(self, s) -> np.ndarray:
        """Planned speed at arc length(s) ``s`` (m), m/s; exact for constant u per stage.

        On a periodic lap, ``s`` is taken modulo the lap length.

        Raises
        ------
        ProblemError
            For an arc length outside ``[0, L]`` on a plan that is not periodic.
        """
        s = arc_length_query(self, s)
        i = stage_index(self.s, s)
        x = self.v[i] ** 2 + 2.0 * self.a[i] * (s - self.s[i])
        return np.sqrt(np.maximum(x, 0.0))

    def acceleration_at(self, s) -> np.ndarray:
        """Planned path acceleration at arc length(s) ``s`` (m), m/s^2.

        That of the stage ``s`` falls in (the stage that starts there at a grid point);
        periodic laps and the range as :meth:`speed_at`.
        """
        s = arc_length_query(self, s)
        return self.a[stage_index(self.s, s)]

    def sample(self, t) -> PlanSamples:
        """The plan at times ``t`` (s from its start), exact for its constant-acceleration
        stages (:func:`slipplan.planning.sampling.sample_times`).

        Returns arc length, pose, curvature, speed, acceleration, yaw rate and wheel
        speeds, each of the shape of ``t``. A time outside ``[0, traversal_time]`` is a
        :class:`~slipplan.errors.ProblemError`; on a periodic lap ``t`` is taken modulo
        the lap time.
        """
        return sample_times(self, t)

    def sample_uniform(self, dt: float) -> PlanSamples:
        """The plan every ``dt`` seconds: ``t = 0, dt, 2 dt, ...`` and the traversal time
        as the last row (what ``slipplan plan --dt`` writes)."""
        return sample_times(self, uniform_times(self, dt))

    def limit_curves(self) -> dict[str, np.ndarray]:
        """Speed limits along the grid by constraint family, m/s
        (:func:`slipplan.plotting.limit_curves`)."""
        from slipplan.plotting import limit_curves

        return limit_curves(self)

    def load_speed_limit(self) -> np.ndarray:
        """The load's steady speed limit along the grid, m/s, shape (P,).

        At each grid point the smallest of the curves of :meth:`limit_curves` other
        than ``"wheel"`` (the robot's speed caps: wheel speed, ``max_speed``, yaw rate):
        friction, tipping and the ``"rows"`` of rotational slip. Above it no acceleration
        keeps every object in place (with the plan's friction margin; plan with
        ``friction_margin = 1`` for the load's own limit). ``inf`` where the load does
        not limit the speed. (A robot row that bounds v^2 alone, as ``max_yaw_accel``
        does where kappa = 0 but dkappa/ds is not, is counted in ``"rows"`` too.)
        """
        curves = self.limit_curves()
        return np.min([v for key, v in curves.items() if key != "wheel"], axis=0)

    def plot(self):
        """The plan's figure (:func:`slipplan.plotting.plan_figure`)."""
        from slipplan.plotting import plan_figure

        return plan_figure(self)

    def columns(self) -> dict[str, np.ndarray]:
        """The CSV columns, in order: the base columns, then per-object utilisations."""
        cols = dict(
            zip(
                CSV_BASE_COLUMNS,
                (
                    self.t,
                    self.s,
                    self.x,
                    self.y,
                    self.theta,
                    self.kappa,
                    self.v,
                    self.a,
                    self.omega,
                    self.v_left,
                    self.v_right,
                ),
                strict=True,
            )
        )
        if self.jerk is not None:
            cols["j_mps3"] = self.jerk
        for name, util in self.slip_util.items():
            cols[f"slip_util_{name}"] = util
        for name, util in self.tip_util.items():
            cols[f"tip_util_{name}"] = util
        for name, util in self.rot_util.items():
            cols[f"rot_util_{name}"] = util
        return cols

    def to_csv(self, path: str | Path) -> None:
        """Write the plan as CSV: a header row with SI units, one row per sample.

        The file is written to a temporary name and renamed, so a failure never leaves a
        half-written file. A last column ``binding`` names the binding constraint.
        """
        write_text(path, self.csv_text())

    def csv_text(self) -> str:
        """The CSV document as a string."""
        cols = self.columns()
        names = list(cols) + ["binding"]
        data = np.column_stack(list(cols.values()))
        lines = [",".join(names)]
        for row, bind in zip(data, self.binding, strict=True):
            lines.append(",".join(f"{v:.9g}" for v in row) + f",{bind}")
        return "\n".join(lines) + "\n"

    def binding_share(self) -> dict[str, float]:
        """Share of the traversal time in which each constraint binds, 0..1, by label.

        Each stage counts with the label of the sample it starts at
        (:attr:`binding`); ``"none"`` is the share in which nothing binds. The shares
        add up to 1 (a plan of zero duration has none).
        """
        dt = np.diff(self.t)
        total = float(dt.sum())
        if total <= 0:
            return {}
        labels = np.asarray(self.binding[:-1]).astype(str)
        shares = {str(lab): float(dt[labels == lab].sum() / total) for lab in np.unique(labels)}
        return dict(sorted(shares.items(), key=lambda kv: -kv[1]))

    @property
    def load_limited_share(self) -> float:
        """Share of the traversal time in which a constraint of the load (friction,
        tipping, rotational slip) binds, not one of the robot, 0..1."""
        return float(sum(v for k, v in self.binding_share().items()
                         if k.startswith(LOAD_CONSTRAINT_PREFIXES)))

    def record(self) -> dict:
        """The plan's summary as a JSON-safe dict (what ``slipplan plan --json`` writes).

        Keys: the provenance (``slipplan_version``, ``input_path``, ``input_sha256``),
        ``problem``, ``backend``, ``status``, ``periodic``, ``traversal_time_s``,
        ``length_m``, ``peak_speed_mps``, ``max_friction_utilisation`` (nominal mu),
        ``friction_margin`` (planned with), ``margin_achieved`` (null if unlimited),
        ``peak_utilisation`` (per object: ``friction``, ``tipping``, ``rotation``, null
        where not checked), ``binding_share`` (:meth:`binding_share`),
        ``load_limited_share``, ``stops_m``, ``grid`` (``points``, ``min_step_m``,
        ``max_step_m``), ``solve_time_s``,
        ``build_time_s``, ``total_time_s``, ``timings_s`` and ``iterations``.
        """
        from slipplan.provenance import provenance

        def num(value) -> float | None:
            value = None if value is None else float(value)
            return value if value is not None and math.isfinite(value) else None

        steps = np.diff(self.s)
        peaks = {
            o.name: {
                "friction": num(np.max(self.slip_util[o.name])),
                "tipping": num(np.max(self.tip_util[o.name])) if o.name in self.tip_util
                else None,
                "rotation": num(np.max(self.rot_util[o.name])) if o.name in self.rot_util
                else None,
            }
            for o in self.problem.objects
        }
        return {
            **provenance(self.problem),
            "problem": self.problem.label,
            "backend": self.backend,
            "status": self.status,
            "periodic": bool(self.periodic),
            "traversal_time_s": num(self.traversal_time),
            "length_m": num(self.s[-1]),
            "peak_speed_mps": num(np.max(self.v)),
            "max_friction_utilisation": num(self.max_friction_utilisation),
            "friction_margin": num(self.friction_margin),
            "margin_achieved": num(self.margin_achieved),
            "peak_utilisation": peaks,
            "binding_share": self.binding_share(),
            "load_limited_share": self.load_limited_share,
            "stops_m": [float(x) for x in self.stops],
            "grid": {
                "points": int(self.n_points),
                "min_step_m": num(steps.min()),
                "max_step_m": num(steps.max()),
            },
            "solve_time_s": num(self.solve_time),
            "build_time_s": num(self.build_time),
            "total_time_s": num(self.total_time),
            "timings_s": {k: num(v) for k, v in self.timings.items()},
            "iterations": self.solution.iterations,
        }

    def json_text(self) -> str:
        """:meth:`record` as a JSON document."""
        import json

        return json.dumps(self.record(), indent=2, allow_nan=False) + "\n"

    def summary(self) -> str:
        """One line: traversal time, peak speed, peak utilisation, backend, timing."""
        txt = (
            f"{self.backend}: traversal time {self.traversal_time:.4f} s over "
            f"{self.s[-1]:.4g} m, peak speed {np.max(self.v):.4g} m/s, peak friction "
            f"utilisation {self.max_friction_utilisation:.4f} (margin achieved "
            f"{self.margin_achieved:.3g} x nominal mu), {self.n_points} points, "
            f"planned in {1e3 * self.total_time:.1f} ms"
        )
        if self.periodic:
            txt += ", periodic lap"
        if self.stops:
            txt += f", stops at curvature jumps s = {', '.join(f'{s:.4g}' for s in self.stops)} m"
        return txt


def stage_utilisation(disc: Discretisation, u: np.ndarray, v2: np.ndarray):
    """Utilisation of every constraint at both ends of every stage.

    ``u`` are the stage accelerations (m/s^2), ``v2`` the squared speeds at the grid
    points ((m/s)^2).

    Returns
    -------
    start, end : tuple of (cones, rows, speed)
        ``start`` at ``(u_i, v2_i)`` with right limits, shape (N, ...); ``end`` at
        ``(u_i, v2_{i+1})`` with left limits.
    """
    N = disc.n_stages
    start = disc.start.take(slice(0, N)).utilisation(u, v2[:-1])
    end = disc.end.take(slice(1, N + 1)).utilisation(u, v2[1:])
    return start, end


def max_violation(
    disc: Discretisation, u: np.ndarray, v2: np.ndarray, util=None
) -> tuple[float, int, str]:
    """Largest utilisation over every constraint and stage end, with where and what.

    ``util`` is the result of :func:`stage_utilisation` when already computed.
    """
    (c0, r0, _), (c1, r1, _) = util if util is not None else stage_utilisation(disc, u, v2)
    worst, where, what = 0.0, 0, "none"
    for arr, labels, offset in (
        (c0, disc.start.cone_label, 0),
        (c1, disc.end.cone_label, 1),
        (r0, disc.start.row_label, 0),
        (r1, disc.end.row_label, 1),
    ):
        if arr.size:
            i, j = np.unravel_index(int(np.argmax(arr)), arr.shape)
            if arr[i, j] > worst:
                worst, where, what = float(arr[i, j]), int(i) + offset, labels[j]
    with np.errstate(divide="ignore", invalid="ignore"):
        speed = np.where(disc.v2_upper > 0, v2 / disc.v2_upper, np.where(v2 > 0, np.inf, 0.0))
    i = int(np.argmax(speed))
    if speed[i] > worst:
        worst, where, what = float(speed[i]), i, "speed"
    return worst, where, what


def build_plan(
    problem: Problem,
    disc: Discretisation,
    solution: Solution,
    *,
    backend: str,
    periodic: bool,
    discretise_time: float = 0.0,
) -> Plan:
    """Assemble a :class:`Plan` from a backend's solution (squared speeds on the grid).

    The stage accelerations are taken from the squared speeds themselves,
    ``u_i = (v2_{i+1} - v2_i) / (2 Delta_i)``, so that the plan is exactly consistent;
    the constraints are then checked on that profile.

    Raises
    ------
    SolverError
        If the solution violates a constraint by more than :data:`FEASIBILITY_TOL`
        at a grid point: a plan is never returned silently wrong.
    """
    t0 = time.perf_counter()
    x = np.maximum(np.asarray(solution.v2, dtype=float), 0.0)
    s = disc.s
    u = np.diff(x) / (2.0 * np.diff(s))
    util = stage_utilisation(disc, u, x)
    worst, where, what = max_violation(disc, u, x, util)
    if not np.all(np.isfinite(x)) or not np.all(np.isfinite(u)) or worst > 1 + FEASIBILITY_TOL:
        raise SolverError(
            f"{backend} returned a profile that violates {what} by "
            f"{100 * (worst - 1):.3g} % at s = {s[where]:.4g} m; refusing it"
        )
    v = np.sqrt(x)
    deltas = np.diff(s)
    vsum = v[:-1] + v[1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        dt = np.where(vsum > 0, 2.0 * deltas / vsum, np.inf)
    if not np.all(np.isfinite(dt)):
        i = int(np.argmin(np.isfinite(dt)))
        raise SolverError(f"{backend} returned a profile at rest on the stage at s = {s[i]:.4g} m")
    t = np.concatenate([[0.0], np.cumsum(dt)])
    a = np.concatenate([u, u[-1:]])
    pts = disc.right
    omega = sm.yaw_rate(pts.kappa, v)
    v_left, v_right = sm.wheel_speeds(pts.kappa, v, problem.robot.tread)
    jerk = None
    if disc.rates is not None:
        jerk = _check_rates(disc, u, x, periodic, backend)
    return Plan(
        problem=problem,
        discretisation=disc,
        s=s.copy(),
        t=t,
        x=np.asarray(pts.x, dtype=float),
        y=np.asarray(pts.y, dtype=float),
        theta=np.asarray(pts.theta, dtype=float),
        kappa=np.asarray(pts.kappa, dtype=float),
        v=v,
        a=a,
        omega=omega,
        v_left=v_left,
        v_right=v_right,
        jerk=jerk,
        traversal_time=float(t[-1]),
        backend=backend,
        solution=solution,
        discretise_time=float(discretise_time),
        assemble_time=time.perf_counter() - t0,
        periodic=periodic,
        stops=disc.stops,
        friction_margin=disc.friction_margin,
        stage_util=util,
    )


def sample_utilisations(problem: Problem, disc: Discretisation, v: np.ndarray, u: np.ndarray,
                        periodic: bool) -> tuple[dict, dict, dict]:
    """Friction, tipping and rotational-slip utilisation of every object at every sample.

    Each is the worst of the stage arriving (left limits, ``u_{i-1}``) and the stage
    leaving (right limits, ``u_i``). At the ends of an open course (or of a lap that is
    not periodic) only one stage meets the sample; on a periodic lap the last stage
    arrives at sample 0 and the first leaves sample N. Nominal mu (no margin), the
    plan's own accelerations (no servo budget).

    Parameters
    ----------
    problem : Problem
    disc : Discretisation
    v : ndarray, shape (N+1,)
        Speeds at the samples, m/s.
    u : ndarray, shape (N,)
        Stage accelerations, m/s^2.
    periodic : bool

    Returns
    -------
    slip, tip, rot : dict of str to ndarray, shape (N+1,)
        By object name; ``tip`` for objects that can tip, ``rot`` for objects with a
        footprint (dimensionless, 1 at the limit).
    """
    a_in = np.concatenate([u[-1:] if periodic else u[:1], u])
    a_out = np.concatenate([u, u[:1] if periodic else u[-1:]])
    pts = disc.right
    left_k, left_dk = disc.left.kappa.copy(), disc.left.dkappa.copy()
    right_k, right_dk = pts.kappa.copy(), pts.dkappa.copy()
    if not periodic:
        left_k[0], left_dk[0] = right_k[0], right_dk[0]
        right_k[-1], right_dk[-1] = left_k[-1], left_dk[-1]
    slip, tip, rot = {}, {}, {}
    g = problem.g
    for obj in problem.objects:

        def worst_of(fn, obj=obj):
            return np.maximum(
                fn(obj, left_k, left_dk, v, a_in, g), fn(obj, right_k, right_dk, v, a_out, g)
            )

        slip[obj.name] = worst_of(sm.friction_utilisation)
        if obj.can_tip:
            tip[obj.name] = worst_of(sm.tipping_utilisation)
        if obj.has_footprint:
            rot[obj.name] = worst_of(sm.rotational_utilisation)
    return slip, tip, rot


def _check_rates(disc: Discretisation, u: np.ndarray, v2: np.ndarray, periodic: bool,
                 backend: str) -> np.ndarray:
    """Check the constraints between stages; return the path jerk at every sample, m/s^3.

    Raises SolverError when a rate exceeds its bound by more than FEASIBILITY_TOL.
    """
    rest = dict(rest_start=not periodic and v2[0] == 0.0, rest_end=not periodic and v2[-1] == 0.0,
                periodic=periodic)
    rates = disc.rates
    values = sm.rate_values(rates, u, v2, disc.deltas, **rest)
    util = np.abs(values) / rates.bound
    i, j = np.unravel_index(int(np.argmax(util)), util.shape)
    if util[i, j] > 1 + FEASIBILITY_TOL:
        raise SolverError(
            f"{backend} returned a profile whose {rates.label[j]} exceeds its limit by "
            f"{100 * (util[i, j] - 1):.3g} % at s = {disc.s[i]:.4g} m; refusing it"
        )
    n = len(u)
    path = sm.RateConstraints(np.ones((n, 1)), np.zeros((n, 1)), np.array([np.inf]), ("jerk",))
    return sm.rate_values(path, u, v2, disc.deltas, **rest)[:, 0]


def binding_labels(disc: Discretisation, u: np.ndarray, v2: np.ndarray, util=None) -> np.ndarray:
    """Label of the most utilised constraint at each sample, ``"none"`` below threshold.

    ``u`` are the stage accelerations (m/s^2), ``v2`` the squared speeds at the grid
    points ((m/s)^2), ``util`` the result of :func:`stage_utilisation` if computed.
    """
    (c0, r0, sp0), (c1, r1, sp1) = (
        util if util is not None else stage_utilisation(disc, u, v2)
    )
    N = disc.n_stages
    labels = np.array(
        list(disc.start.cone_label) + list(disc.start.row_label) + ["speed"], dtype=object
    )

    def stack(c, r, sp):
        return np.concatenate([c, r, sp[:, None]], axis=1)

    leave = stack(c0, r0, sp0)  # samples 0..N-1
    arrive = stack(c1, r1, sp1)  # samples 1..N
    util = np.zeros((N + 1, leave.shape[1]))
    util[:N] = leave
    util[1:] = np.maximum(util[1:], arrive)
    j = np.argmax(util, axis=1)
    peak = util[np.arange(N + 1), j]
    out = labels[j].astype(object)
    speed_idx = leave.shape[1] - 1
    speed_label = np.asarray(disc.start.v2_upper_label).astype(object)
    out = np.where(j == speed_idx, speed_label, out)
    out = np.where(disc.v2_upper == 0.0, "stop", out)
    return np.where((peak >= BINDING_THRESHOLD) | (disc.v2_upper == 0.0), out, "none").astype(str)
