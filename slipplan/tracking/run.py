"""The result of a simulated run: time series, per-object records and metrics.

:meth:`Run.metrics` gives the JSON record of a run. Its keys:

- ``controller``; ``load_intact`` (bool: no object was lost) and ``objects_lost``
  (names of the objects lost: over the tray outline's edge, or, without an outline,
  further than ``[tracking] max_slip_distance`` from where they stood; see
  :mod:`slipplan.tracking.objects`); ``completed`` (bool: the robot reached the end,
  whatever became of its load); ``completion_time_s`` (s, null unless completed; on a
  closed course the time at which the last lap ends);
- ``rms_cross_track_m``, ``max_cross_track_m``: the true distance of the robot's axle
  midpoint from the course, over the control instants of the run;
- ``slip_events``: the number of intervals in which some object slipped (translation
  or rotation), summed over the objects; ``first_slip_time_s`` (null when none);
  ``slip_distance_m``: the largest distance slid by an object (path length on the
  tray);
- ``max_friction_utilisation``: the largest ``|f*| / (mu_s m g)`` of an object over
  the run, at sim-step resolution (above 1 at a break-away);
  ``max_tipping_utilisation``: the same for tipping
  (:func:`~slipplan.slipmodel.tipping_ratio`, above 1 where an object tipped; null when
  no object has a ``height``);
- ``d_negative_events``: the number of contiguous intervals in which the limiter had
  no slip-free acceleration (D < 0 of Eq. 25, or objects' intervals that do not
  intersect), recorded whether or not the limiter is on; ``d_negative_intervals_s``
  gives their start and end times;
- on a closed course ``lap_times_s`` (s, one per completed lap), ``laps`` and
  ``reference_lap_time_s``; on an open course ``end_distance_m``, how far from the end
  point the robot was when the run ended;
- ``reference_time_s``: the traversal time over the run of the nominal plans, those
  ``slipplan plan`` makes for the file (open course: rest to rest; closed course: the
  standing-start lap into the periodic lap, then ``laps - 1`` periodic laps), s, and
  ``time_ratio`` (completion over reference); on a closed course
  ``reference_lap_time_s`` (the nominal periodic lap, what ``slipplan plan`` prints) and
  ``lap_time_ratios`` (each lap after the first over it);
- ``tracked_time_s`` (and ``tracked_lap_time_s``): the same for the plans the ``plan``
  controller tracked, planned for the robot (:mod:`slipplan.tracking.tracked_plan`);
  ``tracking_margin``: the ``plan`` controller's extra friction margin (1.0: none;
  null for the other controllers); ``plan_friction_margin``: the total margin the
  tracked plans were planned with;
- and ``limiter``, ``epsilon_mps2``,
  ``d_negative_mode``, ``guidance``, ``lookahead_m``, ``lookahead_gain_s2pm``,
  ``end`` (``"completed"``, ``"stopped"`` or ``"time_limit"``), ``simulated_time_s``,
  ``time_limit_s``, ``limiter_active_time_s``, ``wall_time_s``, ``fell_off`` (names of
  the objects lost over the outline's edge), ``replan_calls``, ``replan_time_median_s``
  and ``replan_time_max_s`` (the ``replan`` controller's replannings and their wall time
  per call, s; 0 and null for the other controllers), ``max_slip_distance_m`` (null when a tray
  outline decides), the provenance ``slipplan_version``, ``input_path``, ``input_sha256``
  (:mod:`slipplan.provenance`), and ``objects``: one record per object (start position,
  whether a region object was simulated at its centroid, slip intervals, distance and
  rotation slid, final displacement, fall-off time, whether, when and why it was lost,
  peak friction, rotational and tipping utilisations; for a region object those of its
  worst placement, ``placement`` naming it and ``placements`` summarising each).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from slipplan.errors import ProblemError
from slipplan.outputs import write_text
from slipplan.problem import Problem, TrackingSettings
from slipplan.provenance import provenance
from slipplan.tracking.objects import STATE_NAMES

__all__ = [
    "Run",
    "RunList",
    "ObjectTrace",
    "METRIC_KEYS",
    "RUN_CSV_COLUMNS",
    "INTERVAL_KINDS",
    "comparison_table",
    "intervals",
]

#: The keys every metrics record has (the issue's list, plus ``completed``).
METRIC_KEYS = (
    "controller",
    "load_intact",
    "objects_lost",
    "completed",
    "completion_time_s",
    "rms_cross_track_m",
    "max_cross_track_m",
    "slip_events",
    "first_slip_time_s",
    "slip_distance_m",
    "max_friction_utilisation",
    "max_tipping_utilisation",
    "d_negative_events",
)

#: CSV columns of a run, with their Run attribute; per-object columns follow.
RUN_CSV_COLUMNS = (
    ("t_s", "t"),
    ("x_m", "x"),
    ("y_m", "y"),
    ("theta_rad", "theta"),
    ("s_m", "s"),
    ("cross_track_m", "cross_track"),
    ("v_mps", "v"),
    ("omega_radps", "omega"),
    ("v_desired_mps", "v_desired"),
    ("v_command_mps", "v_command"),
    ("accel_request_mps2", "accel_request"),
    ("accel_command_mps2", "accel_command"),
    ("accel_max_mps2", "accel_max"),
    ("accel_min_mps2", "accel_min"),
    ("discriminant_m2ps4", "discriminant"),
    ("kappa_c_radpm", "kappa_c"),
    ("r_c_m", "r_c"),
    ("lookahead_m", "lookahead"),
    ("limiter_active", "limiter_active"),
    ("d_negative", "d_negative"),
)


def _num(value: float | None, digits: int = 9) -> float | None:
    """A JSON-safe float: None for None, NaN or infinity."""
    if value is None:
        return None
    value = float(value)
    if not math.isfinite(value):
        return None
    return float(f"{value:.{digits}g}")


#: What :meth:`Run.intervals` can report.
INTERVAL_KINDS = ("limiter", "d_negative", "slip")


def intervals(flags, t) -> list[tuple[float, float]]:
    """Start and end times (s) of the runs of True in ``flags``, sampled at times ``t`` (s)."""
    flags = np.asarray(flags, dtype=bool)
    if not flags.any():
        return []
    f = np.concatenate([[False], flags, [False]]).astype(np.int8)
    starts = np.flatnonzero(np.diff(f) == 1)
    ends = np.flatnonzero(np.diff(f) == -1) - 1
    return [(float(t[a]), float(t[b])) for a, b in zip(starts, ends, strict=True)]


@dataclass(frozen=True, eq=False)
class ObjectTrace:
    """One carried object over a run.

    Attributes
    ----------
    name : str
    start : tuple of float
        Where it stood at the start, robot frame, m.
    at_centroid : bool
        True when the numbers are those of a region object's centroid (a region object
        is simulated at its centroid and every hull vertex; the worst is reported).
    state : ndarray of int8
        State code at each control instant (:data:`~slipplan.tracking.objects.STATE_NAMES`).
    displacement_x, displacement_y : ndarray
        Displacement from the start, robot frame, m, at each control instant.
    utilisation : ndarray
        Largest ``|f*| / (mu_s m g)`` over the control period that ends at each instant.
    slip_intervals : tuple of (float, float or None)
        Start and end of each slip, s (end None if it still slipped when the run ended
        or it fell off before sticking).
    slip_distance : float
        Path length slid on the tray, m.
    slip_rotation : float
        Angle turned relative to the robot, rad.
    fell_off_time : float or None
        When it left the tray outline, s.
    lost_time : float or None
        When it was lost (over the outline's edge, or further than
        ``max_slip_distance`` from its place without an outline), s.
    lost_reason : str or None
        ``"fell_off"``, ``"slid_too_far"`` or ``"tipped"``
        (:data:`~slipplan.tracking.objects.LOSS_REASONS`).
    max_utilisation : float
        Peak friction utilisation at sim-step resolution.
    max_rotational_utilisation : float or None
        Peak ``|d omega/dt| / rotational limit`` (objects with a footprint).
    max_tipping_utilisation : float or None
        Peak tipping utilisation (objects with a ``height``).
    placement : str
        Which placement the numbers are of: ``"position"``, or for a region object
        ``"centroid"`` or ``"vertex_k"`` (:func:`~slipplan.tracking.objects.object_placements`).
    placements : tuple of dict
        Every placement's summary (label, start, slide, loss, peak utilisations).
    """

    name: str
    start: tuple[float, float]
    at_centroid: bool
    state: np.ndarray = field(repr=False)
    displacement_x: np.ndarray = field(repr=False)
    displacement_y: np.ndarray = field(repr=False)
    utilisation: np.ndarray = field(repr=False)
    slip_intervals: tuple[tuple[float, float | None], ...]
    slip_distance: float
    slip_rotation: float
    fell_off_time: float | None
    max_utilisation: float
    max_rotational_utilisation: float | None
    lost_time: float | None = None
    lost_reason: str | None = None
    max_tipping_utilisation: float | None = None
    placement: str = "position"
    placements: tuple[dict, ...] = ()

    @property
    def lost(self) -> bool:
        """Whether the object was lost during the run."""
        return self.lost_time is not None

    @property
    def displacement(self) -> np.ndarray:
        """``|displacement|`` at each control instant, m."""
        return np.hypot(self.displacement_x, self.displacement_y)

    @property
    def final_displacement(self) -> tuple[float, float]:
        """Displacement at the end of the run (or when it fell off), robot frame, m."""
        return float(self.displacement_x[-1]), float(self.displacement_y[-1])

    def record(self) -> dict:
        """The object's part of the metrics (JSON-safe)."""
        return {
            "name": self.name,
            "start_position_m": [_num(c) for c in self.start],
            "simulated_at_region_centroid": self.at_centroid,
            "slip_events": len(self.slip_intervals),
            "slip_intervals_s": [[_num(a), _num(b)] for a, b in self.slip_intervals],
            "slip_distance_m": _num(self.slip_distance),
            "slip_rotation_rad": _num(self.slip_rotation),
            "final_displacement_m": [_num(c) for c in self.final_displacement],
            "fell_off": self.fell_off_time is not None,
            "fell_off_time_s": _num(self.fell_off_time),
            "lost": self.lost,
            "lost_time_s": _num(self.lost_time),
            "lost_reason": self.lost_reason,
            "max_friction_utilisation": _num(self.max_utilisation, 6),
            "max_rotational_utilisation": _num(self.max_rotational_utilisation, 6),
            "max_tipping_utilisation": _num(self.max_tipping_utilisation, 6),
            "placement": self.placement,
            "placements": [
                {
                    "placement": p["placement"],
                    "start_position_m": [_num(c) for c in p["start"]],
                    "slip_distance_m": _num(p["distance"]),
                    "slip_rotation_rad": _num(p["rotation"]),
                    "first_slip_time_s": _num(p["intervals"][0][0] if p["intervals"] else None),
                    "lost_time_s": _num(p["lost_time"]),
                    "lost_reason": p["lost_reason"],
                    "max_friction_utilisation": _num(p["util_max"], 6),
                    "max_tipping_utilisation": (
                        _num(p["tip_util_max"], 6)
                        if self.max_tipping_utilisation is not None else None
                    ),
                }
                for p in self.placements
            ],
        }


@dataclass(frozen=True, eq=False)
class Run:
    """A simulated run (:func:`slipplan.simulate`).

    The time series have one entry per control instant, from t = 0 to the end of the
    run; the pose and cross-track error are the true ones (the controller may see a
    noisy pose).

    Attributes
    ----------
    problem : Problem
    controller : str
    settings : TrackingSettings
        The tracking settings the run used (file and overrides).
    limiter : bool
        Whether the limiter acted.
    epsilon : float
        Its Eq. 27 epsilon, m/s^2.
    laps : int or None
        Laps asked for (closed course).
    t : ndarray
        Time, s.
    x, y, theta : ndarray
        Pose of the axle midpoint, m, m, rad.
    s : ndarray
        Progress along the course (projected arc length, counted on over laps), m.
    cross_track : ndarray
        Signed distance from the course, m (positive to the left).
    v, omega : ndarray
        Speed (m/s) and yaw rate (rad/s).
    v_desired : ndarray
        V_0d of the speed command (capped), m/s.
    v_command : ndarray
        The speed sent to the wheels after the limiter (Eq. 28), m/s.
    accel_request, accel_command : ndarray
        Eq. 26 before and Eq. 27 after the limiter, m/s^2.
    accel_max, accel_min : ndarray
        The limiter's bounds dV/dt_max, dV/dt_min (after the D < 0 handling), m/s^2.
    discriminant : ndarray
        Smallest discriminant over the objects (the paper's D of Eq. 25), (m/s^2)^2.
    kappa_c : ndarray
        Guidance circle curvature, 1/m.
    lookahead : ndarray
        Look-ahead L, m.
    limiter_active, d_negative : ndarray of bool
        Whether the limiter changed the command; whether no acceleration avoided slip.
    objects : tuple of ObjectTrace
    completed : bool
    completion_time : float or None
        s.
    lap_times : tuple of float
        s, closed course.
    end_reason : str
        ``"completed"``, ``"stopped"`` or ``"time_limit"``.
    simulated_time, time_limit : float
        s.
    reference_time : float or None
        Traversal time of the tracked plans over the run, s.
    reference_lap_time : float or None
        The periodic lap's traversal time, s (closed course).
    plan_friction_margin : float or None
        The friction margin the tracked plans were planned with (``[plan]``'s times the
        tracking margin).
    horizon : float
        h of Eq. 26/28, s.
    wall_time : float
        s spent simulating.
    tracked_time, tracked_lap_time : float or None
        Traversal time of the tracked plans over the run, and of their periodic lap
        (closed course), s.
    tracking_margin : float or None
        The ``plan`` controller's extra friction margin on top of ``[plan]``'s
        (``[tracking].plan_friction_margin``); None for the other controllers.
    replan_times : tuple of float
        Wall time of each replanning of the ``replan`` controller, s (empty otherwise).
    """

    problem: Problem = field(repr=False)
    controller: str
    settings: TrackingSettings = field(repr=False)
    limiter: bool
    epsilon: float
    laps: int | None
    t: np.ndarray = field(repr=False)
    x: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    theta: np.ndarray = field(repr=False)
    s: np.ndarray = field(repr=False)
    cross_track: np.ndarray = field(repr=False)
    v: np.ndarray = field(repr=False)
    omega: np.ndarray = field(repr=False)
    v_desired: np.ndarray = field(repr=False)
    v_command: np.ndarray = field(repr=False)
    accel_request: np.ndarray = field(repr=False)
    accel_command: np.ndarray = field(repr=False)
    accel_max: np.ndarray = field(repr=False)
    accel_min: np.ndarray = field(repr=False)
    discriminant: np.ndarray = field(repr=False)
    kappa_c: np.ndarray = field(repr=False)
    lookahead: np.ndarray = field(repr=False)
    limiter_active: np.ndarray = field(repr=False)
    d_negative: np.ndarray = field(repr=False)
    objects: tuple[ObjectTrace, ...] = field(repr=False)
    completed: bool
    completion_time: float | None
    lap_times: tuple[float, ...]
    end_reason: str
    simulated_time: float
    time_limit: float
    reference_time: float | None
    reference_lap_time: float | None
    plan_friction_margin: float | None
    horizon: float
    wall_time: float
    tracked_time: float | None = None
    tracked_lap_time: float | None = None
    tracking_margin: float | None = None
    replan_times: tuple[float, ...] = ()

    # ------------------------------------------------------------------ derived
    @property
    def r_c(self) -> np.ndarray:
        """Radius of the guidance circle ``1 / kappa_c``, m (inf on a straight)."""
        with np.errstate(divide="ignore"):
            return np.where(self.kappa_c != 0, 1.0 / self.kappa_c, np.inf)

    @property
    def slip_intervals(self) -> list[tuple[str, float, float | None]]:
        """Every slip of every object: ``(name, start, end)``, s, by start time."""
        out = [(o.name, a, b) for o in self.objects for a, b in o.slip_intervals]
        return sorted(out, key=lambda e: e[1])

    @property
    def first_slip_time(self) -> float | None:
        """When the first object started to slip, s (None when none did)."""
        starts = [a for o in self.objects for a, _ in o.slip_intervals]
        return min(starts) if starts else None

    @property
    def d_negative_intervals(self) -> list[tuple[float, float]]:
        """Start and end of each interval without a slip-free acceleration, s."""
        return intervals(self.d_negative, self.t)

    def intervals(self, kind: str) -> list[tuple[float, float | None]]:
        """Time intervals of one kind of event, s, by start.

        Parameters
        ----------
        kind : {"limiter", "d_negative", "slip"}
            ``"limiter"``: the limiter changed the command; ``"d_negative"``: no
            acceleration avoided slip (D < 0 of Eq. 25); ``"slip"``: some object slipped
            (end None if it still slipped when the run ended).
        """
        if kind == "limiter":
            return intervals(self.limiter_active, self.t)
        if kind == "d_negative":
            return self.d_negative_intervals
        if kind == "slip":
            return [(a, b) for _, a, b in self.slip_intervals]
        raise ProblemError(
            f"must be one of {', '.join(map(repr, INTERVAL_KINDS))}, got {kind!r}", key="kind"
        )

    def progress_at(self, t):
        """Progress along the course at time(s) ``t``, m (linear between control instants).

        Parameters
        ----------
        t : float or array_like
            Times within the run, s.

        Returns
        -------
        float or ndarray
            Like :attr:`s`, counted on over laps; a float for a scalar ``t``.

        Raises
        ------
        ProblemError
            For a time outside ``[0, t_end]``.
        """
        times = np.asarray(t, dtype=float)
        t_end = float(self.t[-1])
        if times.size and not (np.all(times >= 0) and np.all(times <= t_end)):
            raise ProblemError(f"must lie in the run's 0 .. {t_end:g} s, got {t!r}", key="t")
        out = np.interp(times, self.t, self.s)
        return float(out) if out.ndim == 0 else out

    def time_at(self, s: float) -> float | None:
        """The first control instant at which the progress had reached ``s`` (m), s.

        None when the run never got that far.
        """
        reached = np.flatnonzero(self.s >= s)
        return float(self.t[reached[0]]) if reached.size else None

    def lap_metrics(self) -> list[dict]:
        """One record per completed lap of a closed course (none on an open course).

        Lap k runs from the end of lap k - 1 (s) up to, not including, its own end.

        Returns
        -------
        list of dict
            ``lap`` (from 1), ``start_s``, ``lap_time_s``, ``max_speed_mps``,
            ``slip_starts`` (slips of any object that began in the lap),
            ``sliding_at_end`` (an object was still slipping when the lap ended),
            ``objects_lost`` (names of the objects lost before the lap ended; a lost
            object no longer slips), ``d_negative_starts`` (D < 0 intervals that began
            in the lap) and ``limiter_active_time_s``.
        """
        ends = np.cumsum(self.lap_times, dtype=float)
        starts = np.concatenate([[0.0], ends])[:-1]
        dt = float(self.t[1] - self.t[0]) if len(self.t) > 1 else 0.0
        slips = self.intervals("slip")
        d_negative = self.d_negative_intervals
        out = []
        for k, (a, b) in enumerate(zip(starts, ends, strict=True)):
            inside = (self.t >= a) & (self.t < b)
            out.append({
                "lap": k + 1,
                "start_s": float(a),
                "lap_time_s": float(self.lap_times[k]),
                "max_speed_mps": float(np.max(self.v[inside])) if inside.any() else 0.0,
                "slip_starts": sum(a <= t0 < b for t0, _ in slips),
                "sliding_at_end": any(t0 < b and (t1 is None or t1 >= b) for t0, t1 in slips),
                "objects_lost": [o.name for o in self.objects
                                 if o.lost_time is not None and o.lost_time < b],
                "d_negative_starts": sum(a <= t0 < b for t0, _ in d_negative),
                "limiter_active_time_s": float(np.count_nonzero(self.limiter_active[inside]))
                * dt,
            })
        return out

    def plot(self):
        """The run's figure (:func:`slipplan.tracking.plotting.run_figure`)."""
        from slipplan.tracking.plotting import run_figure

        return run_figure(self)

    # ------------------------------------------------------------------ metrics
    def metrics(self) -> dict:
        """The JSON record of the run (see the module docstring for every key)."""
        t = self.t
        d = np.abs(self.cross_track)
        slips = [o.slip_intervals for o in self.objects]
        first = self.first_slip_time
        ratio = (
            self.completion_time / self.reference_time
            if self.completion_time is not None and self.reference_time
            else None
        )
        lost = [o.name for o in self.objects if o.lost]
        tips = [o.max_tipping_utilisation for o in self.objects
                if o.max_tipping_utilisation is not None]
        out = {
            "controller": self.controller,
            "load_intact": not lost,
            "objects_lost": lost,
            "completed": bool(self.completed),
            "completion_time_s": _num(self.completion_time),
            "rms_cross_track_m": _num(float(np.sqrt(np.mean(d * d)))),
            "max_cross_track_m": _num(float(np.max(d))),
            "slip_events": int(sum(len(s) for s in slips)),
            "first_slip_time_s": _num(first),
            "slip_distance_m": _num(max(o.slip_distance for o in self.objects)),
            "max_friction_utilisation": _num(max(o.max_utilisation for o in self.objects), 6),
            "max_tipping_utilisation": _num(max(tips), 6) if tips else None,
            "d_negative_events": len(self.d_negative_intervals),
        }
        course = self.problem.course
        if not course.closed:
            end = course.evaluate(course.length)
            out["end_distance_m"] = _num(
                math.hypot(float(self.x[-1] - end.x), float(self.y[-1] - end.y))
            )
        if self.laps is not None:
            out["lap_times_s"] = [_num(x) for x in self.lap_times]
            out["laps"] = self.laps
            out["reference_lap_time_s"] = _num(self.reference_lap_time)
            out["lap_time_ratios"] = (
                [_num(x / self.reference_lap_time, 6) for x in self.lap_times[1:]]
                if self.reference_lap_time
                else []
            )
            out["tracked_lap_time_s"] = _num(self.tracked_lap_time)
        dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
        st = self.settings
        out.update(
            {
                "problem": self.problem.label,
                "reference_time_s": _num(self.reference_time),
                "time_ratio": _num(ratio, 6),
                "tracked_time_s": _num(self.tracked_time),
                "tracking_margin": _num(self.tracking_margin),
                "plan_friction_margin": _num(self.plan_friction_margin),
                "limiter": bool(self.limiter),
                "epsilon_mps2": _num(self.epsilon),
                "d_negative_mode": st.d_negative,
                "d_negative_intervals_s": [
                    [_num(a), _num(b)] for a, b in self.d_negative_intervals
                ],
                "guidance": st.guidance,
                "lookahead_m": _num(st.lookahead),
                "lookahead_gain_s2pm": _num(st.lookahead_gain),
                "end": self.end_reason,
                "simulated_time_s": _num(self.simulated_time),
                "time_limit_s": _num(self.time_limit),
                "limiter_active_time_s": _num(float(np.count_nonzero(self.limiter_active)) * dt),
                "limiter_intervals_s": [[_num(a), _num(b)] for a, b in self.intervals("limiter")],
                "wall_time_s": _num(self.wall_time, 4),
                "replan_calls": len(self.replan_times),
                "replan_time_median_s": (
                    _num(float(np.median(self.replan_times)), 6) if self.replan_times else None
                ),
                "replan_time_max_s": (
                    _num(float(np.max(self.replan_times)), 6) if self.replan_times else None
                ),
                "fell_off": [o.name for o in self.objects if o.fell_off_time is not None],
                "max_slip_distance_m": (
                    None if self.problem.tray is not None else _num(st.max_slip_distance)
                ),
                **provenance(self.problem),
                "objects": [o.record() for o in self.objects],
            }
        )
        return out

    def json_text(self) -> str:
        """The metrics as a JSON document."""
        return json.dumps(self.metrics(), indent=2, allow_nan=False) + "\n"

    # ------------------------------------------------------------------ CSV
    def columns(self) -> dict[str, np.ndarray]:
        """The CSV columns, in order (units in the names)."""
        cols = {name: np.asarray(getattr(self, attr)) for name, attr in RUN_CSV_COLUMNS}
        for o in self.objects:
            cols[f"state_{o.name}"] = np.array([STATE_NAMES[int(c)] for c in o.state])
            cols[f"disp_x_{o.name}_m"] = o.displacement_x
            cols[f"disp_y_{o.name}_m"] = o.displacement_y
            cols[f"util_{o.name}"] = o.utilisation
        return cols

    def csv_text(self) -> str:
        """The time series as CSV text: a header row, one row per control instant."""
        cols = self.columns()
        formatted = []
        for arr in cols.values():
            if arr.dtype == bool:
                formatted.append([str(int(b)) for b in arr])
            elif arr.dtype.kind in "US":
                formatted.append([str(s) for s in arr])
            else:
                formatted.append([f"{v:.9g}" for v in arr])
        lines = [",".join(cols)]
        lines.extend(",".join(row) for row in zip(*formatted, strict=True))
        return "\n".join(lines) + "\n"

    def to_csv(self, path: str | Path) -> None:
        """Write :meth:`csv_text` atomically."""
        write_text(path, self.csv_text())

    def load_status(self) -> str:
        """``"load intact"``, or ``"LOAD LOST: <name> (<why> at <t> s), ..."``."""
        lost = [o for o in self.objects if o.lost]
        if not lost:
            return "load intact"
        why = {"fell_off": "fell off the tray", "slid_too_far": "slid more than "
               f"{1e3 * self.settings.max_slip_distance:.0f} mm from its place",
               "tipped": "tipped"}
        return "LOAD LOST: " + ", ".join(
            f"{o.name} ({why.get(o.lost_reason, o.lost_reason)} at {o.lost_time:.2f} s)"
            for o in lost
        )

    def summary(self) -> str:
        """One line: whether the load is intact, then controller, completion, cross-track,
        slips, D < 0 events."""
        m = self.metrics()
        if self.completed:
            done = f"completed in {self.completion_time:.3f} s"
            if self.reference_time:
                pct = 100 * (m["time_ratio"] - 1)
                done += f" ({pct:+.1f} % vs plan {self.reference_time:.3f} s)"
                if self.tracking_margin is not None and self.tracking_margin != 1.0:
                    done += f", tracking margin {self.tracking_margin:g}"
        else:
            done = f"NOT completed ({self.end_reason} at {self.simulated_time:.2f} s)"
        slip = (
            f"{m['slip_events']} slip event(s), first at {m['first_slip_time_s']:.3f} s, "
            f"up to {1e3 * m['slip_distance_m']:.1f} mm"
            if m["slip_events"]
            else "no slip"
        )
        tip = ("" if m["max_tipping_utilisation"] is None
               else f", tipping {m['max_tipping_utilisation']:.3f}")
        laps = ""
        if self.lap_times:
            laps = ", laps " + " / ".join(f"{x:.3f}" for x in self.lap_times) + " s"
        return (
            f"{self.load_status()}; "
            f"{self.controller} (limiter {'on' if self.limiter else 'off'}): {done}{laps}; "
            f"cross-track rms {1e3 * m['rms_cross_track_m']:.1f} mm, max "
            f"{1e3 * m['max_cross_track_m']:.1f} mm; {slip}; peak friction utilisation "
            f"{m['max_friction_utilisation']:.3f}{tip}; {m['d_negative_events']} D<0 event(s)"
        )


def comparison_table(runs) -> str:
    """A text table, one row per run (``slipplan compare``).

    Parameters
    ----------
    runs : sequence of Run

    Returns
    -------
    str
        A title line, a header row and one row per run.
    """
    runs = list(runs)
    head = (
        "load", "controller", "limiter", "completed", "time [s]", "vs plan", "rms xt [mm]",
        "max xt [mm]", "slips", "1st slip [s]", "slid [mm]", "peak util", "peak tip", "D<0",
    )
    rows = []
    for r in runs:
        m = r.metrics()
        lost = m["objects_lost"]
        rows.append(
            (
                "intact" if not lost else f"LOST {len(lost)}/{len(r.objects)}",
                r.controller,
                "on" if r.limiter else "off",
                "yes" if r.completed else f"no ({r.end_reason})",
                "-" if r.completion_time is None else f"{r.completion_time:.3f}",
                "-" if m["time_ratio"] is None else f"{100 * (m['time_ratio'] - 1):+.1f} %",
                f"{1e3 * m['rms_cross_track_m']:.1f}",
                f"{1e3 * m['max_cross_track_m']:.1f}",
                str(m["slip_events"]),
                "-" if m["first_slip_time_s"] is None else f"{m['first_slip_time_s']:.3f}",
                f"{1e3 * m['slip_distance_m']:.1f}",
                f"{m['max_friction_utilisation']:.3f}",
                "-" if m["max_tipping_utilisation"] is None
                else f"{m['max_tipping_utilisation']:.3f}",
                str(m["d_negative_events"]),
            )
        )
    widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(head)]

    def line(cells) -> str:
        return "  ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)).rstrip()

    first = runs[0] if runs else None
    title = ""
    if first is not None:
        name = first.problem.label
        ref = first.reference_time
        title = f"{name}: " + (
            f"nominal plan {ref:.3f} s, tracked plan {first.tracked_time:.3f} s (friction "
            f"margin {first.plan_friction_margin:.3g}); times vs the nominal plan"
            if ref is not None
            else "no plan"
        )
        if first.laps is not None:
            title += f", {first.laps} laps"
    return "\n".join([title, line(head), *(line(r) for r in rows)])


class RunList(list):
    """The runs of :func:`~slipplan.tracking.compare`: a list of :class:`Run` with views."""

    def table(self) -> str:
        """The comparison table (:func:`comparison_table`)."""
        return comparison_table(self)

    def metrics(self) -> list[dict]:
        """Every run's metrics record."""
        return [r.metrics() for r in self]

    def json_text(self) -> str:
        """The metrics of every run as a JSON list."""
        return json.dumps(self.metrics(), indent=2, allow_nan=False) + "\n"

    def by_controller(self) -> dict[str, Run]:
        """The runs by controller name (the last one wins if a name repeats)."""
        return {r.controller: r for r in self}
