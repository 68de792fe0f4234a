"""The plan: a velocity profile along the course and everything derived from it."""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from slipplan import slipmodel as sm
from slipplan.errors import ProblemError, SolverError
from slipplan.outputs import write_text
from slipplan.planning.backend import Solution
from slipplan.planning.blend import Blend
from slipplan.planning.discretisation import Discretisation, constraints_at, grid_knots
from slipplan.planning.sampling import (
    PlanSamples,
    arc_length_query,
    sample_times,
    stage_index,
    uniform_times,
)
from slipplan.problem import PlanSettings, Problem

__all__ = [
    "Plan",
    "build_plan",
    "binding_labels",
    "stage_utilisation",
    "friction_budget_used",
    "max_violation",
    "CSV_BASE_COLUMNS",
    "BINDING_THRESHOLD",
    "LOAD_CONSTRAINT_PREFIXES",
    "FEASIBILITY_TOL",
    "INTERIOR_TOL",
    "InteriorCheck",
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
#: Largest utilisation a returned profile may have anywhere along the course, inside its
#: stages included (relative, on top of 1; :class:`InteriorCheck`).
INTERIOR_TOL = 1e-6
#: Interior points per stage at which the interior check evaluates the constraints, at
#: least; with the two ends, a parabola through each three neighbours gives the peak
#: between them ...
INTERIOR_POINTS = 1
#: ... and, inside the stages, one more point per this much of the local length
#: ``ell = 1 / max(|kappa|, sqrt|kappa'|)`` (taken from the course's fine probe,
#: :meth:`slipplan.course.Course.rate_profile`, so that a feature narrower than a stage
#: is seen).
INTERIOR_SPAN = 0.01
#: Stages that span at most this much of ``ell`` (with their neighbours) take the
#: constraints inside interpolated from the grid points' (:class:`InteriorCheck`); the
#: others are evaluated on the course. The cubic through four grid points misses about
#: ``0.023 (Delta / ell)^4`` of a coefficient's scale (the probe's ``ell`` includes
#: the curvature's derivatives up to the fourth), 6e-8 here; the parabolas through
#: samples ``INTERIOR_SPAN ell`` apart about ``0.064 INTERIOR_SPAN^3``, 6e-8 too:
#: together well inside ``INTERIOR_TOL``.
INTERPOLATE_SPAN = 0.04
#: Most points at which the check evaluates the course inside the stages; a grid that
#: needs more (stages far longer than the course's local length) is refused.
INTERIOR_MAX_SAMPLES = 400_000
#: How many times the stages that exceed a constraint inside are tightened and the
#: problem solved again before the planner gives up.
INTERIOR_ROUNDS = 6
#: Largest factor by which one round tightens a stage's constraints (a guard only).
MAX_TIGHTENING = 1e6


@dataclass(frozen=True, eq=False)
class Plan:
    """A time-optimal velocity profile along a course.

    Every array has one entry per grid point (N+1). Without a jerk limit the path
    acceleration is constant on each stage, so ``a[i]`` is the acceleration leaving
    sample i (the last sample repeats the last stage's). With one, the plan is its
    time-domain profile (:attr:`profile`, :mod:`~slipplan.planning.jerk_profile`), whose
    acceleration is continuous and piecewise linear in time: ``profile.alpha[i]`` is
    the acceleration at sample i (the CSV's ``a_mps2`` column, what :meth:`sample`
    reads), and ``a`` keeps the grid's stage accelerations of the plan's speeds,
    ``(v_{i+1}^2 - v_i^2) / (2 Delta_i)``.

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
        When the robot has a jerk limit: the path jerk ``da/dt`` of the profile leaving
        each sample (arriving at the last), m/s^3, the true derivative of ``a(t)``
        (:attr:`profile`). None otherwise.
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
    interior_utilisation : float
        The largest utilisation of any of the plan's constraints anywhere along the
        course, inside the stages included (:class:`InteriorCheck`; with the planning
        margin, like the backends' constraints), at most ``1 + INTERIOR_TOL``; NaN for
        a plan made with ``check_interior=False``.
    interior_rounds : int
        How many times stages that exceeded a constraint inside were tightened and the
        problem solved again (0: the first solution held everywhere).
    interior_time : float
        Wall time of the interior check and of those solves, s.
    settings : PlanSettings or None
        The effective ``[plan]`` settings, the file's with the overrides applied (None
        for a plan assembled outside :func:`slipplan.plan`).
    setting_sources : dict of str to str
        Where each effective ``[plan]`` setting came from: ``"override"``, ``"file"``,
        ``"problem"`` or ``"default"`` (:mod:`slipplan.overrides`).
    blend : Blend or None
        With ``curvature_jump = "blend"`` on a course with curvature jumps that matter:
        the clothoid transitions planned on and the largest deviation from the drawn
        course (:mod:`slipplan.planning.blend`); :attr:`problem` then holds the blended
        course.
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
    interior_utilisation: float = 0.0
    interior_rounds: int = 0
    interior_time: float = 0.0
    settings: PlanSettings | None = field(repr=False, default=None)
    setting_sources: dict = field(repr=False, default_factory=dict)
    blend: Blend | None = field(repr=False, default=None)
    #: A jerk-limited plan's time-domain profile (:class:`~slipplan.planning.
    #: jerk_profile.JerkProfile`): acceleration continuous and piecewise linear in time,
    #: what :meth:`sample` reads; None without a jerk limit.
    profile: object = field(repr=False, default=None)
    #: What holding the jerk limit in time did (:func:`~slipplan.planning.jerk_time.
    #: hold_jerk_in_time`): ``rounds`` (solves again), ``slowdown`` (the final
    #: ``lambda``), ``peak_jerk_ratio``, ``peak_load`` and ``time_s``; None without a jerk
    #: limit.
    jerk_check: dict | None = field(repr=False, default=None)

    # The per-sample utilisations and labels are derived on first use: planning online
    # (replanning in the loop, sweeps) needs the profile and its check, not these.
    @cached_property
    def _utilisations(self) -> tuple[dict, dict, dict]:
        return sample_utilisations(self.problem, self.discretisation, self.v, self.a[:-1],
                                   self.periodic,
                                   accel=None if self.profile is None else self.profile.alpha)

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
        """The constraint that binds at each sample (``"friction:cup"``, ...) or ``"none"``.

        A jerk-limited plan labels ``"jerk"`` the samples where nothing else binds and
        the profile's jerk on either side is within ``BINDING_THRESHOLD`` of the limit."""
        x = self.v**2
        if self.profile is None:
            return binding_labels(self.discretisation, self.a[:-1], x, self.stage_util)
        u = np.diff(x) / (2.0 * self.discretisation.deltas)
        labels = binding_labels(self.discretisation, u, x, self.stage_util)
        limit = float(self.problem.robot.max_jerk)
        if math.isfinite(limit):
            j1, j2 = self.profile.half_jerks
            jerk = np.zeros(len(x))
            jerk[:-1] = np.abs(j1)
            jerk[1:] = np.maximum(jerk[1:], np.abs(j2))
            labels = np.where((labels == "none") & (jerk >= BINDING_THRESHOLD * limit), "jerk",
                              labels)
        return labels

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
    def peak_utilisations(self) -> dict[str, float | None]:
        """The largest utilisation of each load constraint, over objects and samples.

        ``friction`` (translation, Eq. 23), ``rotation`` (rotational slip, Eq. 14/18) and
        ``tipping``, each against the nominal limits (no margin); None for a constraint no
        object has (no footprint, no height). 1 = at the limit.
        """
        def peak(util: dict) -> float | None:
            return max((float(np.max(u)) for u in util.values()), default=None)

        return {"friction": self.max_friction_utilisation, "rotation": peak(self.rot_util),
                "tipping": peak(self.tip_util)}

    @property
    def margins_achieved(self) -> dict[str, float | None]:
        """``1 / peak`` of each load constraint (:attr:`peak_utilisations`): the factor by
        which the nominal friction (``friction``, ``rotation``) or the footprint's
        half-width over the height (``tipping``) could shrink before it binds; ``inf``
        where the plan does not load it, None where no object has it."""
        return {k: None if u is None else (math.inf if u <= 0 else 1.0 / u)
                for k, u in self.peak_utilisations.items()}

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
        extra = {} if self.jerk_check is None else {"jerk_in_time": self.jerk_check["time_s"]}
        return {"discretise": self.discretise_time, **self.solution.timings,
                "interior": self.interior_time, **extra, "assemble": self.assemble_time}

    @property
    def peak_jerk(self) -> float | None:
        """Largest ``|da/dt|`` of a jerk-limited plan anywhere in time, m/s^3 (its
        :attr:`profile`'s); None without a jerk limit."""
        return None if self.profile is None else float(self.profile.peak_jerk)

    @property
    def total_time(self) -> float:
        """End-to-end planning time: build, solve, the interior check (with any solves
        it asked for) and assembling the plan, s."""
        jerk = 0.0 if self.jerk_check is None else self.jerk_check["time_s"]
        return (self.build_time + self.solve_time + self.interior_time + jerk
                + self.assemble_time)

    def speed_at(self, s) -> np.ndarray:
        """Planned speed at arc length(s) ``s`` (m), m/s; exact for constant u per stage
        (and for a jerk-limited plan's time-domain profile, :attr:`profile`).

        On a periodic lap, ``s`` is taken modulo the lap length.

        Raises
        ------
        ProblemError
            For an arc length outside ``[0, L]`` on a plan that is not periodic.
        """
        s = arc_length_query(self, s)
        if self.profile is not None:
            return self.profile.state_at_s(s)[0]
        i = stage_index(self.s, s)
        x = self.v[i] ** 2 + 2.0 * self.a[i] * (s - self.s[i])
        return np.sqrt(np.maximum(x, 0.0))

    def acceleration_at(self, s) -> np.ndarray:
        """Planned path acceleration at arc length(s) ``s`` (m), m/s^2.

        That of the stage ``s`` falls in (the stage that starts there at a grid point);
        a jerk-limited plan's is its time-domain profile's there (continuous); periodic
        laps and the range as :meth:`speed_at`.
        """
        s = arc_length_query(self, s)
        if self.profile is not None:
            return self.profile.state_at_s(s)[1]
        return self.a[stage_index(self.s, s)]

    def sample(self, t) -> PlanSamples:
        """The plan at times ``t`` (s from its start), exact for its constant-acceleration
        stages, or for a jerk-limited plan's time-domain profile (:attr:`profile`)
        (:func:`slipplan.planning.sampling.sample_times`).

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
        if self.profile is not None:
            cols["a_mps2"] = self.profile.alpha  # the acceleration at the sample itself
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
        ``friction_margin`` (planned with), ``margin_achieved`` (friction's; null if
        unlimited), ``peak_utilisations`` and ``margins_achieved`` (``friction``,
        ``rotation``, ``tipping``: :attr:`margins_achieved`, null where unlimited or not
        checked), ``settings`` (:meth:`settings_record`),
        ``peak_utilisation`` (per object: ``friction``, ``tipping``, ``rotation``, null
        where not checked), ``binding_share`` (:meth:`binding_share`),
        ``load_limited_share``, ``stops_m``, ``peak_jerk_mps3``, ``jerk_solver`` (the
        native backend's: ``"barrier"``, or ``"casadi"`` where it handed the problem to
        IPOPT) and ``max_jerk_mps3`` (null without a jerk limit), ``grid``
        (``points``, ``min_step_m``, ``max_step_m``), ``solve_time_s``,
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
            "peak_utilisations": {k: num(v) for k, v in self.peak_utilisations.items()},
            "margins_achieved": {k: num(v) for k, v in self.margins_achieved.items()},
            "settings": self.settings_record(),
            "curvature_blend": self.blend.record() if self.blend is not None else None,
            "peak_utilisation": peaks,
            "binding_share": self.binding_share(),
            "load_limited_share": self.load_limited_share,
            "stops_m": [float(x) for x in self.stops],
            "peak_jerk_mps3": num(self.peak_jerk),
            "jerk_solver": getattr(self.solution, "jerk_solver", "") or None,
            "max_jerk_mps3": num(self.problem.robot.max_jerk),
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

    def settings_record(self, override_label: str | None = None) -> dict:
        """Every effective ``[plan]`` setting with its source: ``{key: {"value": v,
        "source": s}}`` (:mod:`slipplan.overrides`; ``override_label`` renames the
        ``"override"`` source, as the CLI's ``"command line"``)."""
        if self.settings is None:
            return {}
        out = {}
        for name, source in self.setting_sources.items():
            value = getattr(self.settings, name)
            if isinstance(value, float) and not math.isfinite(value):
                value = None
            if override_label is not None and source == "override":
                source = override_label
            out[name] = {"value": value, "source": source}
        return out

    def json_text(self) -> str:
        """:meth:`record` as a JSON document."""
        import json

        return json.dumps(self.record(), indent=2, allow_nan=False) + "\n"

    def summary(self, override_label: str | None = None) -> str:
        """One line: traversal time, peak speed, the peak utilisation and the margin
        achieved of each load constraint (:attr:`margins_achieved`), the friction margin
        planned with and its source (:meth:`settings_record`; ``override_label`` names an
        override's), backend, timing."""
        peaks, margins = self.peak_utilisations, self.margins_achieved
        kinds = [k for k in ("friction", "rotation", "tipping") if peaks[k] is not None]
        util = ", ".join(f"{k} {peaks[k]:.4f}" for k in kinds)
        achieved = ", ".join(f"{k} {margins[k]:#.3g} x" for k in kinds)
        source = self.settings_record(override_label).get("friction_margin", {}).get("source")
        planned = f"friction margin {self.friction_margin:g}" + (
            f" ({source})" if source else "")
        txt = (
            f"{self.backend}: traversal time {self.traversal_time:.4f} s over "
            f"{self.s[-1]:.4g} m, peak speed {np.max(self.v):.4g} m/s, peak utilisation "
            f"{util} (margin achieved {achieved} nominal), planned with {planned}, "
            f"{self.n_points} points, planned in {1e3 * self.total_time:.1f} ms"
        )
        if self.peak_jerk is not None:
            limit = float(self.problem.robot.max_jerk)
            txt += f", peak jerk {self.peak_jerk:.4g} m/s^3" + (
                f" (limit {limit:.4g})" if math.isfinite(limit) else "")
            if getattr(self.solution, "jerk_solver", "") == "casadi" and self.backend == "native":
                # no silent fallback: the native backend handed the problem to IPOPT
                txt += f", jerk-limited problem solved by IPOPT ({self.solution.jerk_note})"
        if self.periodic:
            txt += ", periodic lap"
        if self.blend is not None and self.blend.transitions:
            lengths = ", ".join(f"{ln:.3g}" for _, ln in self.blend.transitions)
            txt += (f", {len(self.blend.transitions)} curvature jump(s) blended by "
                    f"clothoids of {lengths} m (largest deviation from the drawn course "
                    f"{1e3 * self.blend.deviation:.1f} mm)")
        if self.blend is not None and self.blend.note:
            txt += f" ({self.blend.note})"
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


def friction_budget_used(plan: Plan, name: str, margin: float = 1.0) -> np.ndarray:
    """The friction utilisation a plan budgets for one object at its grid points.

    What the plan's own friction cones of ``name`` (with their servo ripple budget) state
    at both ends of every stage, the larger of the stage arriving and the stage leaving
    each point, divided by ``margin`` (the plan's friction margin, to read it against the
    nominal mu). Dimensionless, shape (N+1,). For comparing with what a simulated object
    feels.
    """
    disc = plan.discretisation
    x = plan.v**2
    u = np.diff(x) / (2.0 * np.diff(plan.s))
    (c0, _, _), (c1, _, _) = stage_utilisation(disc, u, x)
    cols = [j for j, lab in enumerate(disc.start.cone_label) if lab == f"friction:{name}"]
    util = np.zeros(len(plan.s))
    util[:-1] = c0[:, cols].max(axis=1)
    util[1:] = np.maximum(util[1:], c1[:, cols].max(axis=1))
    return util / margin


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
    upper = disc.v2_upper
    stop = upper <= 0.0
    if stop.any():
        with np.errstate(divide="ignore", invalid="ignore"):
            speed = np.where(stop, np.where(v2 > 0, np.inf, 0.0), v2 / upper)
    else:
        speed = v2 / upper
    i = int(speed.argmax())
    if speed[i] > worst:
        worst, where, what = float(speed[i]), i, "speed"
    return worst, where, what


def _probe_intervals(course) -> tuple[np.ndarray, np.ndarray]:
    """The course's probe points (m) and the larger rate at the ends of each interval
    between them (1/m; :meth:`slipplan.course.Course.rate_profile`)."""
    cached = course.__dict__.get("_probe_intervals")  # once per course, as the profile
    if cached is None:
        ps, pr = course.rate_profile()
        r_int = np.maximum(pr[:-1], pr[1:])
        r_int.flags.writeable = False
        cached = course.__dict__["_probe_intervals"] = (ps, r_int)
    return cached


def stage_rates(course, disc: Discretisation) -> np.ndarray:
    """The largest rate ``max(|kappa|, sqrt|kappa'|)`` (1/m) over each stage of ``disc``.

    Taken from the course's probe (:meth:`slipplan.course.Course.rate_profile`, which
    resolves features narrower than any stage) and from the stage's two ends (both
    one-sided limits; a grid finer than the probe). Shape (N,).
    """
    ps, r_int = _probe_intervals(course)
    a = np.searchsorted(ps, disc.s, side="right") - 1
    np.minimum(np.maximum(a, 0, out=a), r_int.size - 1, out=a)  # np.clip costs twice this
    # the probe intervals a_i .. a_{i+1} touch stage i
    inner = np.maximum(np.maximum.reduceat(r_int, a[:-1]), r_int[a[1:]])
    ends = np.maximum(
        np.maximum(np.abs(disc.right.kappa[:-1]), np.sqrt(np.abs(disc.right.dkappa[:-1]))),
        np.maximum(np.abs(disc.left.kappa[1:]), np.sqrt(np.abs(disc.left.dkappa[1:]))),
    )
    return np.maximum(inner, ends)


def _fractions(span: float) -> np.ndarray:
    """Equally spaced fractions of a stage that ``span`` s of the local length, at most
    :data:`INTERIOR_SPAN` of it apart (ends included), at least :data:`INTERIOR_POINTS`
    and an odd number (the middle is one)."""
    n = max(INTERIOR_POINTS, math.ceil(span / INTERIOR_SPAN - 1e-9) - 1)
    n += 1 - n % 2
    return np.arange(1, n + 1) / (n + 1.0)


class InteriorCheck:
    """The constraints inside every stage, and the profile's peak utilisation there.

    A backend meets every constraint at both ends of each stage. Inside a stage the
    acceleration u is constant and ``v^2`` linear in s, while the curvature and its
    rate (so every constraint's coefficients) change: a profile at the limit at both
    ends can exceed it in between, most where the stage is long against the length over
    which the curvature changes (at a bend's apex the speed limit is convex in s, and
    the chord of ``v^2`` lies above it). The check takes every constraint of the
    discretisation (its margin and servo budget) at points inside every stage, once per
    plan, and estimates each stage's peak by the largest value of the parabola through
    each three neighbouring samples (ends included): exact for a utilisation quadratic
    in s, and otherwise off by the third derivative's share, an order of the sample
    spacing smaller than the excess.

    How long a stage is against the course is read from the course's probe
    (:func:`stage_rates`), not from the grid points alone: a near-cusp of a waypoint
    spline between two grid points (a curvature of 100 1/m over a few mm) would
    otherwise pass unseen.

    - A stage that spans, with its neighbours, at most :data:`INTERPOLATE_SPAN` of the
      local length ``ell`` inside one piece between the course's joints (three stages
      or more) takes its constraints from the cubic through the coefficients of four
      grid points around it (:func:`slipplan.slipmodel.path_constraints` gave them, and
      they are smooth there: error of order ``(Delta / ell)^4``), and the speed bound
      that of the curvature interpolated the same way (:func:`slipplan.slipmodel.
      speed_cap`), at equally spaced fractions.
    - Every other stage is evaluated on the course itself
      (:func:`.discretisation.constraints_at`) at :data:`INTERIOR_POINTS` points and
      one more per :data:`INTERIOR_SPAN` of the local length, placed where the probe
      says the curvature changes (denser at a spike).

    :func:`slipplan.plan` tightens the stages whose peak exceeds ``1 + INTERIOR_TOL``
    (:meth:`tightened`) and solves again, so that no returned profile exceeds a
    constraint anywhere along the course.

    Parameters
    ----------
    problem : Problem
    disc : Discretisation
        The discretisation the profiles are checked against.

    Raises
    ------
    ProblemError
        If the course changes faster than its probe resolves (a cusp), or the grid's
        stages are so long against the course that the check would need more than
        :data:`INTERIOR_MAX_SAMPLES` points (a finer grid is then needed).
    """

    def __init__(self, problem: Problem, disc: Discretisation):
        self.disc = disc
        s = disc.s
        N = disc.n_stages
        course = problem.course
        try:
            rate = stage_rates(course, disc)
        except ProblemError as err:
            raise ProblemError(err.detail, problem.source, err.key) from None
        span = disc.deltas * rate
        near = span.copy()  # with the neighbours: the interpolation's window
        near[1:] = np.maximum(near[1:], span[:-1])
        near[:-1] = np.maximum(near[:-1], span[1:])
        # the four grid points of one smooth piece (between the course's joints) around
        # each stage: as centred as the piece allows
        knots = grid_knots(course)
        idx = np.minimum(np.searchsorted(s, knots), N)
        hit = idx[np.abs(s[idx] - knots) <= 1e-9 * max(s[-1], 1.0)]
        where = np.unique(np.concatenate([[0, N], hit]))  # the joints' grid indices
        # stage i lies between the joints first[i] <= i < last[i]
        gaps = np.diff(where)
        first = np.repeat(where[:-1], gaps)
        last = np.repeat(where[1:], gaps)
        smooth = (last - first >= 3) & (near <= INTERPOLATE_SPAN)
        self._smooth = np.flatnonzero(smooth)
        self._exact = np.flatnonzero(~smooth)
        self.fractions = _fractions(float(span[self._smooth].max(initial=0.0)))
        self._robot = problem.robot
        self._kernel = None
        o = self._smooth
        window = np.minimum(np.maximum(o - 1, first[o]), last[o] - 3)
        if _compiled_kernel_loaded():
            from slipplan.planning import interior_kernel

            self._kernel = interior_kernel.interpolated_peaks
            self._speed_kernel = interior_kernel.speed_peaks
            self._window = np.ascontiguousarray(window, dtype=np.int64)
            self._stages = np.ascontiguousarray(self._smooth, dtype=np.int64)
            self._coeffs = tuple(
                np.ascontiguousarray(a, dtype=float) for pc, pts in
                ((disc.start, disc.right), (disc.end, disc.left)) for a in
                (pc.cone_accel_coef, pc.cone_v2_coef, pc.row_accel_coef,
                 pc.row_v2_coef, pts.kappa))
            self._bounds = tuple(np.ascontiguousarray(a, dtype=float) for a in (
                disc.start.cone_radius, disc.start.row_bound, disc.start.v2_upper,
                disc.end.v2_upper))
            self._cap2_in = None  # the speed bounds inside, at the first profile
        elif self._smooth.size:
            self.inner = _interpolated(disc, self._smooth, window, self.fractions,
                                       problem.robot)
        if self._exact.size:
            self._sample_exact(problem, disc, course)

    def _sample_exact(self, problem: Problem, disc: Discretisation, course) -> None:
        """Points inside the stages evaluated on the course, and how to gather them.

        Stage i gets ``n_i`` points equally spaced in the coordinate
        ``G(s) = (INTERIOR_POINTS + 1) g(s) + int_0^s r(s') ds' / INTERIOR_SPAN``
        (``g`` the grid index, linear over each stage, ``r`` the probe's rate): at least
        :data:`INTERIOR_POINTS`, and denser where the curvature changes.
        """
        s = disc.s
        ex = self._exact
        ps, r_int = _probe_intervals(course)
        phi = np.concatenate([[0.0], np.cumsum(r_int * np.diff(ps))]) / INTERIOR_SPAN
        nodes = np.union1d(ps, s)
        G = np.interp(nodes, ps, phi) + (INTERIOR_POINTS + 1) * np.interp(
            nodes, s, np.arange(s.size, dtype=float))
        g0 = np.interp(s[ex], nodes, G)
        total = np.interp(s[ex + 1], nodes, G) - g0
        n = np.maximum(np.ceil(total - 1e-9).astype(int) - 1, INTERIOR_POINTS)
        if int(n.sum()) > INTERIOR_MAX_SAMPLES:
            worst = int(ex[np.argmax(n)])
            raise ProblemError(
                f"the course changes too fast for its grid to be checked between grid "
                f"points ({int(n.sum())} points needed, at most {INTERIOR_MAX_SAMPLES}; "
                f"most in the stage at s = {s[worst]:.6g} m, where the curvature changes "
                f"over {disc.deltas[worst] / (total.max() * INTERIOR_SPAN):.3g} m): plan "
                "on a finer grid, or make the course smoother there",
                problem.source, "plan.grid_points",
            )
        owner = np.repeat(np.arange(ex.size), n)  # exact-stage index of every point
        k = np.arange(owner.size) - np.repeat(np.cumsum(n) - n, n) + 1.0
        at = np.interp(g0[owner] + total[owner] * k / (n[owner] + 1.0), G, nodes)
        i = ex[owner]
        at = np.clip(at, s[i], s[i + 1])
        pos = (at - s[i]) / disc.deltas[i]
        self.exact = constraints_at(problem, disc, at)
        # rows of every exact stage in order: its start, its points, its end
        m = ex.size
        seg = np.cumsum(np.concatenate([[0], n[:-1] + 2]))
        rows = int(n.sum()) + 2 * m
        gather = np.empty(rows, dtype=int)  # into [starts (m); points; ends (m)]
        f = np.empty(rows)
        gather[seg] = np.arange(m)
        f[seg] = 0.0
        gather[seg + n + 1] = m + owner.size + np.arange(m)
        f[seg + n + 1] = 1.0
        inside = np.ones(rows, dtype=bool)
        inside[seg] = inside[seg + n + 1] = False
        gather[inside] = m + np.arange(owner.size)
        f[inside] = pos
        self._ex_owner, self._ex_pos = owner, pos
        self._ex_seg, self._ex_gather, self._ex_f = seg, gather, f
        self._ex_row_stage = np.repeat(np.arange(m), n + 2)
        stage_of = self._ex_row_stage
        self._ex_same = stage_of[:-2] == stage_of[2:]  # rows k-1, k+1 in one stage

    def peaks(self, v2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each stage's peak utilisation of the load and wheel constraints, and of speed.

        Parameters
        ----------
        v2 : ndarray, shape (N+1,)
            Squared speeds at the grid points, (m/s)^2.

        Returns
        -------
        load : ndarray, shape (N,)
            The largest utilisation of any cone or row over each stage, its ends
            included, dimensionless.
        ratio : ndarray, shape (N,)
            That constraint's peak over its larger value at the stage's two ends (>= 1).
        speed : ndarray, shape (N,)
            The largest speed utilisation over each stage.

        The profile's utilisations at the stages' ends (:func:`stage_utilisation`)
        are kept in ``last``, with the squared speeds they are for, for
        :func:`build_plan`.
        """
        disc = self.disc
        x = np.maximum(np.asarray(v2, dtype=float), 0.0)
        N = disc.n_stages
        u = (x[1:] - x[:-1]) / (2.0 * disc.deltas)
        load = np.zeros(N)
        ratio = np.ones(N)
        speed = np.zeros(N)
        o = self._smooth
        if self._kernel is not None:
            # the stages' ends and the interpolated stages' insides in one compiled loop
            F = len(self.fractions)
            M = o.size
            C, R = disc.start.cone_radius.size, disc.start.row_bound.size
            c0, c1, r0, r1 = np.empty((N, C)), np.empty((N, C)), np.empty((N, R)), np.empty((N, R))
            sp0, sp1 = np.empty(N), np.empty(N)
            lo, ra, kin = np.empty(M), np.empty(M), np.empty(F * M)
            self._kernel(disc.s, x, u, self._stages, self._window, self.fractions,
                         *self._coeffs, *self._bounds, c0, r0, sp0, c1, r1, sp1, lo, ra, kin)
            util = ((c0, r0, sp0), (c1, r1, sp1))
            if M:
                load[o], ratio[o] = lo, ra
                if self._cap2_in is None:
                    self._cap2_in = sm.speed_cap(kin, self._robot) ** 2
                self._speed_kernel(x, self._stages, self.fractions, self._cap2_in, sp0, sp1,
                                   lo)
                speed[o] = lo
        else:
            util = stage_utilisation(disc, u, x)
        self.last = (x, util)
        (c0, r0, sp0), (c1, r1, sp1) = util
        e = self._exact
        if e.size or (o.size and self._kernel is None):
            ends0 = np.concatenate([c0, r0], axis=1)  # (N, n): every cone and row
            ends1 = np.concatenate([c1, r1], axis=1)
        if o.size and self._kernel is None:
            F = len(self.fractions)
            M = o.size
            xi = (x[o, None] + (x[o + 1] - x[o])[:, None] * self.fractions[None, :]).T.ravel()
            cones, rows, sp = self.inner.utilisation(np.tile(u[o], F), xi)
            mid = np.concatenate([cones, rows], axis=1).reshape(F, M, -1).transpose(1, 2, 0)
            f = np.concatenate([[0.0], self.fractions, [1.0]])
            if mid.shape[1]:
                vals = np.concatenate([ends0[o, :, None], mid, ends1[o, :, None]], axis=2)
                # the parabolas of each stage's most utilised constraint (the others'
                # peaks rise above their samples by as little, and stay below it)
                j = np.argmax(vals.max(axis=2), axis=1)
                pick = vals[np.arange(M), j]
                load[o] = parabola_peak(pick, f)
                ratio[o] = _ratio(load[o], np.maximum(pick[:, 0], pick[:, -1]))
            spv = np.concatenate([sp0[o, None], sp.reshape(F, M).T, sp1[o, None]], axis=1)
            speed[o] = parabola_peak(spv, f)
        if e.size:
            i = e[self._ex_owner]
            xi = x[i] + (x[i + 1] - x[i]) * self._ex_pos
            cones, rows, sp = self.exact.utilisation(u[i], xi)
            g, seg, same = self._ex_gather, self._ex_seg, self._ex_same
            vals = np.concatenate([ends0[e], np.concatenate([cones, rows], axis=1),
                                   ends1[e]])[g]
            if vals.shape[1]:
                j = np.argmax(np.maximum.reduceat(vals, seg, axis=0), axis=1)
                pick = vals[np.arange(len(g)), j[self._ex_row_stage]]
                load[e] = _segmented_peak(pick, self._ex_f, seg, same)
                m = e.size
                ends = np.maximum(pick[seg], pick[np.concatenate([seg[1:], [len(g)]]) - 1])
                ratio[e] = _ratio(load[e], ends[:m])
            spv = np.concatenate([sp0[e], sp, sp1[e]])[g]
            speed[e] = _segmented_peak(spv, self._ex_f, seg, same)
        return load, ratio, speed

    def tightened(self, disc: Discretisation, v2: np.ndarray, load: np.ndarray,
                  ratio: np.ndarray, speed: np.ndarray, periodic: bool = False
                  ) -> Discretisation:
        """``disc`` with every stage that exceeds a constraint inside tightened, so that
        solving it again brings that stage within its constraints.

        Every constraint is homogeneous in ``(u, v^2)``. A stage whose ``load`` peak
        exceeds 1 has every cone and row at both its ends scaled by ``ratio`` (the
        exceeding constraint's peak over its value at the ends), or by the peak itself
        where that is larger (a backend's profile a hair over a bound at a grid point):
        were the stage's shape kept, its peak would then meet the bound. A stage whose
        ``speed`` peak ``p`` exceeds 1 has the squared speed at both its ends bounded by
        ``v2 / p^2`` (the speed's utilisation depends on ``v2`` alone). The peaks are those of
        :meth:`peaks` for the profile ``v2``; ``disc`` may already be a tightened one,
        and the factors multiply. On a ``periodic`` lap the seam's two ends are one point.
        """
        N = disc.n_stages
        grow = np.minimum(np.maximum(ratio, load), MAX_TIGHTENING) * (1.0 + 0.1 * INTERIOR_TOL)
        grow = np.where(load > 1.0, grow, 1.0)
        start = scaled_constraints(disc.start, np.concatenate([grow, [1.0]]))
        end = scaled_constraints(disc.end, np.concatenate([[1.0], grow]))
        x = np.maximum(np.asarray(v2, dtype=float), 0.0)
        over = np.flatnonzero(speed > 1.0)
        shrink = np.ones(N + 1)
        factor = (speed[over] * (1.0 + 0.1 * INTERIOR_TOL)) ** 2
        np.maximum.at(shrink, over, factor)
        np.maximum.at(shrink, over + 1, factor)
        cap = np.where((shrink > 1.0) & (x > 0.0), x / shrink, np.inf)
        if periodic:  # the seam is one point
            cap[0] = cap[-1] = min(cap[0], cap[-1])
        return dataclasses.replace(disc, start=start, end=end,
                                   v2_upper=np.minimum(disc.v2_upper, cap))


def scaled_constraints(pc: sm.PathConstraints, factor: np.ndarray) -> sm.PathConstraints:
    """``pc`` with every cone and row at point p scaled by ``factor[p]`` (the same as
    dividing its bound by it)."""
    return dataclasses.replace(
        pc,
        cone_accel_coef=pc.cone_accel_coef * factor[:, None, None],
        cone_v2_coef=pc.cone_v2_coef * factor[:, None, None],
        row_accel_coef=pc.row_accel_coef * factor[:, None],
        row_v2_coef=pc.row_v2_coef * factor[:, None],
    )


def _lagrange_weights(s: np.ndarray, stages: np.ndarray, window: np.ndarray,
                      fractions: np.ndarray) -> np.ndarray:
    """Weights of the cubic through grid points ``window .. window+3`` at
    ``s_i + f Delta_i`` for every stage i of ``stages``, shape (F, len(stages), 4)."""
    nodes = s[window[:, None] + np.arange(4)]  # (M, 4)
    at = s[stages, None] + (s[stages + 1] - s[stages])[:, None] * fractions[None, :]  # (M, F)
    gap = at[:, :, None] - nodes[:, None, :]  # (M, F, 4), never 0 inside a stage
    diff = nodes[:, :, None] - nodes[:, None, :]  # (M, 4, 4)
    diff[:, np.arange(4), np.arange(4)] = 1.0
    w = np.prod(gap, axis=-1, keepdims=True) / gap / np.prod(diff, axis=-1)[:, None, :]
    return w.transpose(1, 0, 2)


def _interpolated(disc: Discretisation, stages: np.ndarray, window: np.ndarray,
                  fractions: np.ndarray, robot) -> sm.PathConstraints:
    """The constraints inside ``stages`` at ``fractions``, fraction-major, from the cubic
    through the grid points ``window .. window+3`` of each (one smooth piece)."""
    w = _lagrange_weights(disc.s, stages, window, fractions)  # (F, M, 4)
    # a node up to the stage's start carries the piece on its right (right limits), one
    # from the stage's end on its left (left limits): index [right; left] stacked
    nodes = window[:, None] + np.arange(4)  # (M, 4)
    pick = nodes + (disc.n_stages + 1) * (nodes > stages[:, None])

    # every coefficient array (and the curvature) as columns of one block, so that one
    # gather and one product interpolate them all
    st, en = disc.start, disc.end
    names = ("cone_accel_coef", "cone_v2_coef", "row_accel_coef", "row_v2_coef")
    shapes = [getattr(st, n).shape[1:] for n in names]
    n1 = disc.n_stages + 1

    def block(pc, pts):
        cols = [getattr(pc, n).reshape(n1, -1) for n in names]
        return np.concatenate(cols + [np.asarray(pts.kappa, dtype=float)[:, None]], axis=1)

    both = np.concatenate([block(st, disc.right), block(en, disc.left)])[pick]  # (M, 4, C)
    out = np.einsum("fmk,mkc->fmc", w, both)
    out = out.reshape(out.shape[0] * out.shape[1], out.shape[2])
    parts, at = {}, 0
    for n, shape in zip(names, shapes, strict=True):
        size = int(np.prod(shape))
        parts[n] = out[:, at:at + size].reshape((out.shape[0],) + shape)
        at += size
    cap = sm.speed_cap(out[:, at], robot) ** 2
    return sm.PathConstraints(
        cone_accel_coef=parts["cone_accel_coef"], cone_v2_coef=parts["cone_v2_coef"],
        cone_radius=st.cone_radius, cone_label=st.cone_label,
        row_accel_coef=parts["row_accel_coef"], row_v2_coef=parts["row_v2_coef"],
        row_bound=st.row_bound, row_label=st.row_label,
        v2_upper=cap, v2_upper_label=np.full(cap.shape, "", dtype=object),
    )


def _joined(a: sm.PathConstraints, b: sm.PathConstraints, F: int) -> sm.PathConstraints:
    """Two fraction-major sets of constraints, joined fraction by fraction."""

    def join(x, y):
        x = x.reshape((F, x.shape[0] // F) + x.shape[1:])
        y = y.reshape((F, y.shape[0] // F) + y.shape[1:])
        out = np.concatenate([x, y], axis=1)
        return out.reshape((out.shape[0] * out.shape[1],) + out.shape[2:])

    return dataclasses.replace(
        a,
        cone_accel_coef=join(a.cone_accel_coef, b.cone_accel_coef),
        cone_v2_coef=join(a.cone_v2_coef, b.cone_v2_coef),
        row_accel_coef=join(a.row_accel_coef, b.row_accel_coef),
        row_v2_coef=join(a.row_v2_coef, b.row_v2_coef),
        v2_upper=join(np.asarray(a.v2_upper, dtype=float), np.asarray(b.v2_upper, dtype=float)),
        v2_upper_label=join(np.asarray(a.v2_upper_label, dtype=object),
                            np.asarray(b.v2_upper_label, dtype=object)),
    )


def parabola_peak(values: np.ndarray, f: np.ndarray) -> np.ndarray:
    """The largest value over ``[f[0], f[-1]]`` of the samples ``values[..., k]`` at
    ``f[k]``, with the parabola through every three neighbours between them."""
    peak = values.max(axis=-1)
    for k in range(1, len(f) - 1):
        f0, f1, f2 = f[k - 1], f[k], f[k + 1]
        y0, y1, y2 = values[..., k - 1], values[..., k], values[..., k + 1]
        # divided differences: p(t) = y0 + d01 (t - f0) + c (t - f0)(t - f1)
        d01 = (y1 - y0) / (f1 - f0)
        d12 = (y2 - y1) / (f2 - f1)
        c = (d12 - d01) / (f2 - f0)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.clip(0.5 * (f0 + f1) - d01 / (2.0 * c), f0, f2)
        top = y0 + d01 * (t - f0) + c * (t - f0) * (t - f1)
        peak = np.maximum(peak, np.where(c < 0, top, peak))
    return peak


def _segmented_peak(values: np.ndarray, f: np.ndarray, seg: np.ndarray,
                    same: np.ndarray) -> np.ndarray:
    """:func:`parabola_peak` of every segment of rows: ``values`` and their positions
    ``f`` in one array, the segments starting at ``seg``; ``same[k]`` says whether rows
    ``k`` and ``k + 2`` lie in one segment (a parabola through rows ``k .. k + 2``)."""
    y0, y1, y2 = values[:-2], values[1:-1], values[2:]
    f0, f1, f2 = f[:-2], f[1:-1], f[2:]
    with np.errstate(divide="ignore", invalid="ignore"):
        d01 = (y1 - y0) / (f1 - f0)
        d12 = (y2 - y1) / (f2 - f1)
        c = (d12 - d01) / (f2 - f0)
        t = np.clip(0.5 * (f0 + f1) - d01 / (2.0 * c), f0, f2)
        top = y0 + d01 * (t - f0) + c * (t - f0) * (t - f1)
    best = values.copy()
    best[1:-1] = np.where(same & (c < 0) & (top > y1), top, y1)
    return np.maximum.reduceat(best, seg)


def _compiled_kernel_loaded() -> bool:
    """Whether this process runs the native backend's compiled kernel (numba is then
    loaded, and the check's compiled loop costs no start-up)."""
    import sys

    return "slipplan.planning.native_kernel" in sys.modules


def _ratio(peak: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """A constraint's peak over its larger value at the stage's ends (>= 1; infinite
    where it is zero at both)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(ends > 0, np.maximum(peak / ends, 1.0), np.inf)


def build_plan(
    problem: Problem,
    disc: Discretisation,
    solution: Solution,
    *,
    backend: str,
    periodic: bool,
    discretise_time: float = 0.0,
    interior: tuple[float, int, float] = (0.0, 0, 0.0),
    util=None,
    settings: PlanSettings | None = None,
    setting_sources: dict | None = None,
    blend: Blend | None = None,
    profile=None,
    jerk_check: dict | None = None,
) -> Plan:
    """Assemble a :class:`Plan` from a backend's solution (squared speeds on the grid).

    The stage accelerations are taken from the squared speeds themselves,
    ``u_i = (v2_{i+1} - v2_i) / (2 Delta_i)``, so that the plan is exactly consistent;
    the constraints are then checked on that profile. ``interior`` is what the interior
    check found (:class:`InteriorCheck`): the peak utilisation, the tightening rounds
    and the time it took, s; ``util`` the check's :func:`stage_utilisation` of this
    very profile, when it has one.

    Raises
    ------
    SolverError
        If the solution violates a constraint by more than :data:`FEASIBILITY_TOL`
        at a grid point: a plan is never returned silently wrong.
    """
    t0 = time.perf_counter()
    x = np.maximum(np.asarray(solution.v2, dtype=float), 0.0)
    s = disc.s
    deltas = disc.deltas
    u = (x[1:] - x[:-1]) / (2.0 * deltas)
    if util is None:
        util = stage_utilisation(disc, u, x)
    worst, where, what = max_violation(disc, u, x, util)
    if not np.isfinite(x).all() or not np.isfinite(u).all() or worst > 1 + FEASIBILITY_TOL:
        raise SolverError(
            f"{backend} returned a profile that violates {what} by "
            f"{100 * (worst - 1):.3g} % at s = {s[where]:.4g} m; refusing it"
        )
    v = np.sqrt(x)
    vsum = v[:-1] + v[1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        dt = np.where(vsum > 0, 2.0 * deltas / vsum, np.inf)
    if not np.all(np.isfinite(dt)):
        i = int(np.argmin(np.isfinite(dt)))
        raise SolverError(f"{backend} returned a profile at rest on the stage at s = {s[i]:.4g} m")
    t = np.concatenate([[0.0], np.cumsum(dt)])
    a = np.concatenate([u, u[-1:]])
    jerk = None
    if profile is not None:
        # a jerk-limited plan is its time-domain profile (:mod:`.jerk_profile`), whose
        # jerk :func:`.jerk_time.hold_jerk_in_time` has checked on every piece
        t, v, jerk = profile.t, profile.v, profile.point_jerk
        u = np.diff(v * v) / (2.0 * deltas)  # the grid's stage accelerations of these speeds
        a = np.concatenate([u, u[-1:]])
    elif disc.rates is not None:
        jerk = _check_rates(disc, u, x, periodic, backend)
    pts = disc.right
    omega = sm.yaw_rate(pts.kappa, v)
    v_left, v_right = sm.wheel_speeds(pts.kappa, v, problem.robot.tread)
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
        interior_utilisation=float(interior[0]),
        interior_rounds=int(interior[1]),
        interior_time=float(interior[2]),
        settings=settings,
        setting_sources=dict(setting_sources or {}),
        blend=blend,
        profile=profile,
        jerk_check=jerk_check,
    )


def sample_utilisations(problem: Problem, disc: Discretisation, v: np.ndarray, u: np.ndarray,
                        periodic: bool, accel: np.ndarray | None = None
                        ) -> tuple[dict, dict, dict]:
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
    accel : ndarray, shape (N+1,), optional
        The acceleration at each sample itself (a jerk-limited plan's, continuous in
        time): used on both sides instead of the stages'.

    Returns
    -------
    slip, tip, rot : dict of str to ndarray, shape (N+1,)
        By object name; ``tip`` for objects that can tip, ``rot`` for objects with a
        footprint (dimensionless, 1 at the limit).
    """
    a_in = np.concatenate([u[-1:] if periodic else u[:1], u])
    a_out = np.concatenate([u, u[:1] if periodic else u[-1:]])
    if accel is not None:
        a_in = a_out = np.asarray(accel, dtype=float)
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
