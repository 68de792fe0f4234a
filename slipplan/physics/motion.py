"""The robot's motion a replay drives the rig with, from a plan or a run.

A :class:`TrayMotion` holds, for every rig step, the step-mean acceleration and speed of
the reference point, the yaw rate and the yaw acceleration: the four inputs of
:func:`slipplan.slipmodel.rigid_acceleration` (Eq. 10), as the simulator's
:class:`~slipplan.tracking.objects.ObjectBank` takes them.

- **A plan** (a :class:`~slipplan.planning.result.Plan`, or its CSV) is read exactly
  (the ``--dt`` CSV to within a row: a stage may end between two rows): speed and
  acceleration from its stages, the curvature and its derivative from the course at the
  arc length reached, so that ``omega = kappa v`` and
  ``d omega/dt = kappa' v^2 + kappa a``.
- **A run** (a :class:`~slipplan.tracking.run.Run`, or its CSV) is read from its speed
  and yaw rate at the control instants; within each control period each wheel follows
  the simulator's servo (first-order lag, saturated) from one recorded speed to the
  next, so the acceleration peaks at the start of a period as it did in the run.

``time_scale = K`` drives the same path K times faster: speeds and the yaw rate times
K, accelerations times K^2, durations over K.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from slipplan.course import Course
from slipplan.errors import ProblemError

__all__ = [
    "TrayMotion",
    "PLAN_COLUMNS",
    "RUN_COLUMNS",
    "from_plan",
    "from_run",
    "from_plan_table",
    "from_run_table",
    "read_csv",
    "servo_settings",
]

#: Columns a plan CSV must have (``slipplan plan --csv``, with or without ``--dt``).
PLAN_COLUMNS = ("t_s", "s_m", "v_mps", "a_mps2")
#: Columns a run CSV must have (``slipplan simulate --csv``).
RUN_COLUMNS = ("t_s", "v_mps", "omega_radps", "cross_track_m")
#: Most rig steps a replay may take (half an hour of motion at 0.5 ms).
MAX_STEPS = 3_600_000


@dataclass(frozen=True, eq=False)
class TrayMotion:
    """Step means of the robot's motion, one entry per rig step.

    Attributes
    ----------
    dt : float
        Step, s.
    dvdt, v, omega, domega : ndarray, shape (n,)
        Acceleration (m/s^2) and speed (m/s) of the reference point, yaw rate (rad/s)
        and yaw acceleration (rad/s^2).
    source : str
        ``"plan"`` or ``"run"``.
    time_scale : float
        K: the source driven K times faster.
    """

    dt: float
    dvdt: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    domega: np.ndarray
    source: str
    time_scale: float

    @property
    def duration(self) -> float:
        """Length of the motion, s."""
        return self.dt * self.dvdt.size


def _check_scale(time_scale: float) -> float:
    k = float(time_scale)
    if not (math.isfinite(k) and k > 0):
        raise ProblemError(f"must be a positive number, got {time_scale!r}", key="time_scale")
    return k


def _step(dt: float | None) -> float:
    from slipplan.physics.rig import TIMESTEP  # constants only: no mujoco import

    return TIMESTEP if dt is None else float(dt)


def _mid_times(duration: float, dt: float, k: float) -> np.ndarray:
    """Source times (s) at the midpoints of the rig steps covering ``duration / k``."""
    n = int(math.ceil(duration / (k * dt) - 1e-9))
    if n > MAX_STEPS:
        raise ProblemError(f"the motion takes {n} steps of {dt:g} s, more than {MAX_STEPS}",
                           key="time_scale")
    return np.minimum(k * dt * (np.arange(n) + 0.5), duration)


def _course_motion(course: Course, s, v, a, k: float, dt: float, source: str) -> TrayMotion:
    pts = course.evaluate(s)
    kappa, dkappa = np.asarray(pts.kappa, float), np.asarray(pts.dkappa, float)
    return TrayMotion(
        dt=dt,
        dvdt=k * k * a,
        v=k * v,
        omega=k * kappa * v,
        domega=k * k * (dkappa * v * v + kappa * a),
        source=source,
        time_scale=k,
    )


def from_plan(plan, time_scale: float = 1.0, dt: float | None = None) -> TrayMotion:
    """The motion of a plan (:meth:`~slipplan.planning.result.Plan.sample`, exact).

    Parameters
    ----------
    plan : Plan
    time_scale : float
        K > 0.
    dt : float, optional
        Rig step, s (default :data:`slipplan.physics.rig.TIMESTEP`).
    """
    k = _check_scale(time_scale)
    dt = _step(dt)
    times = _mid_times(float(plan.traversal_time), dt, k)
    smp = plan.sample(times)
    v = np.maximum(np.asarray(smp.v, float), 0.0)
    return _course_motion(plan.problem.course, np.asarray(smp.s, float), v,
                          np.asarray(smp.a, float), k, dt, "plan")


def from_plan_table(course: Course, t, s, v, a, time_scale: float = 1.0,
                    dt: float | None = None) -> TrayMotion:
    """The motion of a plan given as rows (a plan CSV): within each row's interval,
    ``v = v_i + a_i tau`` and ``s = s_i + v_i tau + a_i tau^2 / 2``.

    Parameters
    ----------
    course : Course
        The course the plan drives (curvature and its derivative).
    t, s, v, a : array_like
        Time (s, increasing), arc length (m), speed (m/s) and the acceleration from
        each row on (m/s^2).
    time_scale, dt : float
        As in :func:`from_plan`.
    """
    k = _check_scale(time_scale)
    dt = _step(dt)
    t, s, v, a = (np.asarray(x, dtype=float) for x in (t, s, v, a))
    times = _mid_times(float(t[-1] - t[0]), dt, k) + t[0]
    i = np.clip(np.searchsorted(t, times, side="right") - 1, 0, t.size - 2)
    tau = times - t[i]
    vel = np.maximum(v[i] + a[i] * tau, 0.0)
    arc = s[i] + v[i] * tau + 0.5 * a[i] * tau * tau
    lo, hi = np.minimum(s[i], s[i + 1]), np.maximum(s[i], s[i + 1])
    arc = np.clip(arc, lo, hi)
    if not course.closed:
        arc = np.clip(arc, 0.0, course.length)
    return _course_motion(course, arc, vel, a[i], k, dt, "plan")


#: Substeps per control period at which a run's wheel servos are reconstructed.
SERVO_SUBSTEPS = 20


def _servo_series(t, v, omega, tread: float, tau: float, a_max: float):
    """Wheel speeds within each control period, exact for the simulator's servo.

    Each wheel followed a held command through a first-order lag (time constant tau,
    saturated at a_max, :func:`~slipplan.tracking.actuation.servo_step`); the command
    that takes it from one recorded speed to the next
    (:func:`~slipplan.tracking.actuation.servo_command`) gives its speed within the
    period. Returns fine times (s), speed (m/s) and yaw rate (rad/s).
    """
    from slipplan.tracking.actuation import servo_command, servo_step

    wheels = (v - 0.5 * tread * omega, v + 0.5 * tread * omega)
    n = t.size - 1
    times = np.empty(n * SERVO_SUBSTEPS + 1)
    speeds = np.empty((2, times.size))
    for w, series in enumerate(wheels):
        out = speeds[w]
        for j in range(n):
            h = float(t[j + 1] - t[j])
            d = h / SERVO_SUBSTEPS
            decay = math.exp(-d / tau)
            x = float(series[j])
            cmd = servo_command(x, float(series[j + 1]), h, tau, a_max)
            k0 = j * SERVO_SUBSTEPS
            out[k0] = x
            times[k0] = t[j]
            for k in range(1, SERVO_SUBSTEPS):
                x = servo_step(x, cmd, d, tau, a_max, decay)
                out[k0 + k] = x
                times[k0 + k] = t[j] + k * d
        out[-1] = series[-1]
    times[-1] = t[-1]
    left, right = speeds
    return times, 0.5 * (left + right), (right - left) / tread


def from_run_table(t, v, omega, time_scale: float = 1.0, dt: float | None = None, *,
                   tread: float | None = None, servo_time_constant: float = 0.0,
                   servo_max_accel: float = math.inf) -> TrayMotion:
    """The motion of a run given by its speed and yaw rate at control instants.

    With ``tread`` and a ``servo_time_constant``, the speeds within each control period
    are those of the simulator's wheel servos (:func:`_servo_series`; the servo's
    acceleration peaks at the start of a period); otherwise linear in between.

    Parameters
    ----------
    t, v, omega : array_like
        Control instants (s, increasing), speed (m/s), yaw rate (rad/s).
    time_scale, dt : float
        As in :func:`from_plan`.
    tread : float, optional
        m.
    servo_time_constant, servo_max_accel : float
        The servos' lag (s) and saturation (m/s^2).
    """
    k = _check_scale(time_scale)
    dt = _step(dt)
    t, v, omega = (np.asarray(x, dtype=float) for x in (t, v, omega))
    if tread is not None and servo_time_constant > 0.0:
        t, v, omega = _servo_series(t, v, omega, float(tread), float(servo_time_constant),
                                    float(servo_max_accel))
    n = _mid_times(float(t[-1] - t[0]), dt, k).size
    edges = np.minimum(t[0] + k * dt * np.arange(n + 1), t[-1])
    v_e = np.interp(edges, t, v)
    w_e = np.interp(edges, t, omega)
    span = k * dt
    return TrayMotion(
        dt=dt,
        dvdt=k * k * np.diff(v_e) / span,
        v=k * 0.5 * (v_e[1:] + v_e[:-1]),
        omega=k * 0.5 * (w_e[1:] + w_e[:-1]),
        domega=k * k * np.diff(w_e) / span,
        source="run",
        time_scale=k,
    )


def servo_settings(problem, settings=None) -> dict:
    """The keyword arguments of :func:`from_run_table` for a problem's robot and servos
    (``settings``: the run's :class:`~slipplan.problem.TrackingSettings`, default the
    file's)."""
    st = problem.tracking if settings is None else settings
    cap = st.servo_max_accel if math.isfinite(st.servo_max_accel) else (
        problem.robot.max_wheel_accel)
    return {"tread": problem.robot.tread, "servo_time_constant": st.servo_time_constant,
            "servo_max_accel": cap}


def from_run(run, time_scale: float = 1.0, dt: float | None = None) -> TrayMotion:
    """The motion of a simulated run (:class:`~slipplan.tracking.run.Run`), with its
    servos (:func:`from_run_table`)."""
    return from_run_table(run.t, run.v, run.omega, time_scale, dt,
                          **servo_settings(run.problem, run.settings))


def _read_table(path: str | Path, required: tuple[str, ...], what: str) -> dict[str, np.ndarray]:
    """Numeric columns of a CSV, checked: every required column, finite numbers, at least
    two rows, time increasing."""
    name = str(path)
    try:
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError) as err:
        raise ProblemError(f"cannot read it: {err}", source=name) from None
    if not rows:
        raise ProblemError(f"is empty, expected {what}", source=name)
    header = [c.strip() for c in rows[0]]
    missing = [c for c in required if c not in header]
    if missing:
        raise ProblemError(f"is not {what}: no column {', '.join(map(repr, missing))}",
                           source=name)
    body = [r for r in rows[1:] if r]
    if len(body) < 2:
        raise ProblemError(f"has {len(body)} data row(s), {what} needs at least 2", source=name)
    out = {}
    for col in required:
        j = header.index(col)
        values = np.empty(len(body))
        for n, row in enumerate(body):
            cell = row[j] if j < len(row) else ""
            try:
                values[n] = float(cell)
            except ValueError:
                values[n] = math.nan
            if not math.isfinite(values[n]):
                raise ProblemError(f"row {n + 1}: expected a finite number, got {cell!r}",
                                   source=name, key=col)
        out[col] = values
    bad = np.flatnonzero(np.diff(out["t_s"]) <= 0)
    if bad.size:
        n = int(bad[0]) + 2
        raise ProblemError(f"row {n}: time must increase, got {out['t_s'][n - 1]!r} after "
                           f"{out['t_s'][n - 2]!r}", source=name, key="t_s")
    if "v_mps" in out and (out["v_mps"] < 0).any():
        n = int(np.argmax(out["v_mps"] < 0)) + 1
        raise ProblemError(f"row {n}: a speed must not be negative, got {out['v_mps'][n - 1]!r}",
                           source=name, key="v_mps")
    return out


def read_csv(path: str | Path, kind: str, problem, time_scale: float = 1.0,
             dt: float | None = None) -> TrayMotion:
    """The motion of a plan CSV (``kind = "plan"``) or a run CSV (``kind = "run"``, with
    the problem file's servo settings: a run CSV does not record overrides).

    Raises
    ------
    ProblemError
        Naming the file, the column and the row, when the file is not such a CSV.
    """
    course = problem.course
    if kind == "plan":
        cols = _read_table(path, PLAN_COLUMNS, "a plan CSV (slipplan plan --csv)")
        s = cols["s_m"]
        slack = 1e-6 * max(course.length, 1.0)
        if not course.closed and ((s < -slack).any() or (s > course.length + slack).any()):
            n = int(np.argmax((s < -slack) | (s > course.length + slack))) + 1
            raise ProblemError(f"row {n}: the arc length {s[n - 1]!r} m lies off the course "
                               f"(0 .. {course.length:g} m): a plan for another problem?",
                               source=str(path), key="s_m")
        return from_plan_table(course, cols["t_s"], s, cols["v_mps"], cols["a_mps2"],
                               time_scale, dt)
    if kind == "run":
        cols = _read_table(path, RUN_COLUMNS, "a run CSV (slipplan simulate --csv)")
        return from_run_table(cols["t_s"], cols["v_mps"], cols["omega_radps"], time_scale, dt,
                              **servo_settings(problem))
    raise ProblemError(f"must be 'plan' or 'run', got {kind!r}", key="kind")
