"""``slipplan verify``: replay a plan or a run in MuJoCo and measure what the load did.

Every object is a rigid body of its footprint, height and mass
(:func:`~slipplan.physics.rig.body_for`), at its position or, for a region object, at
its region's centroid and every hull vertex (:func:`~slipplan.tracking.objects.
object_placements`), on a tray driven by the motion's inertial forces
(:mod:`slipplan.physics.rig`). Per body it reports:

- ``max_slide_m``: the largest horizontal displacement of the centre of its base from
  where it settled, measured while it stands flat (tilt under :data:`FLAT_TILT_DEG`: on
  an edge its base moves by pivoting, and after it fell as it rolls);
- ``max_yaw_deg``: the largest yaw relative to the tray;
- ``max_tilt_deg``: the largest tilt of its vertical axis;
- ``tipped``: it fell over: its tilt passed the angle at which its centre of mass
  stands over the nearest edge of its footprint, ``atan(b / h)``
  (:attr:`~slipplan.physics.rig.Body.topple_angle`), from where gravity alone brings it
  down. A held body tilts by hundredths of a degree on MuJoCo's soft contact; one that
  lifts an edge and rocks back shows in ``max_tilt_deg`` only;
- ``first_slip_time_s``: when it started to slide, s of the replay: the last instant
  before its base first passed :data:`SLIP_DISTANCE` at which the base moved slower than
  :data:`CREEP_SPEED` (contacts in MuJoCo are soft: a held object creeps by hundredths
  of a millimetre per second); null when it never slid that far.

After the motion the robot rests for :data:`TAIL_TIME` (a sliding object comes to rest,
a lifted one falls or settles back). MuJoCo has one friction coefficient; the rig gives
each body ``mu_static`` while it sticks and ``mu_kinetic`` from Coulomb's break-away
while it slides (:meth:`~slipplan.physics.rig.Rig.step`). The slide past the onset is
MuJoCo's soft friction, up to a few per cent longer than Coulomb's (``docs/verify.md``).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field

import numpy as np

from slipplan.errors import ProblemError
from slipplan.outputs import write_text
from slipplan.physics.motion import TrayMotion, from_plan, from_run
from slipplan.problem import Problem
from slipplan.provenance import provenance

__all__ = [
    "SLIP_DISTANCE",
    "CREEP_SPEED",
    "FLAT_TILT_DEG",
    "TAIL_TIME",
    "RECORD_PERIOD",
    "INSTALL_HINT",
    "BodyResult",
    "Verification",
    "verify",
    "verify_motion",
    "require_mujoco",
]

#: A body has slid once its base moved this far from where it settled, m.
SLIP_DISTANCE = 5e-4
#: Its slide started at the last instant before that with a base speed under this, m/s.
CREEP_SPEED = 5e-5
#: Slide and yaw are measured while a body tilts less than this, deg (on an edge its
#: base moves by pivoting: at 2 deg a bottle's by 0.02 mm).
FLAT_TILT_DEG = 2.0
#: The robot rests this long after the motion, s.
TAIL_TIME = 0.5
#: The bodies are measured every this many rig steps (the base speed is over that span).
MEASURE_EVERY = 10
#: The time series (plot) are kept every this many seconds.
RECORD_PERIOD = 0.01
#: What to do without mujoco.
INSTALL_HINT = 'verify needs MuJoCo: pip install "slipplan[physics]"'


def require_mujoco() -> None:
    """Raise a :class:`ProblemError` that says how to install MuJoCo when it is missing."""
    try:
        import mujoco  # noqa: F401
    except (ImportError, OSError) as err:  # not installed, or its library does not load
        detail = "" if isinstance(err, ImportError) else f" (it failed to load: {err})"
        raise ProblemError(INSTALL_HINT + detail) from None


@dataclass(frozen=True)
class BodyResult:
    """What one object at one placement did in the replay (module docstring)."""

    name: str
    max_slide_m: float
    max_yaw_deg: float
    max_tilt_deg: float
    tipped: bool
    first_slip_time_s: float | None

    @property
    def object_name(self) -> str:
        """The problem's object name (without ``@placement``)."""
        return self.name.split("@", 1)[0]

    def record(self) -> dict:
        """The JSON record: exactly the six keys of the module docstring."""
        return {
            "name": self.name,
            "max_slide_m": float(f"{self.max_slide_m:.6g}"),
            "max_yaw_deg": float(f"{self.max_yaw_deg:.6g}"),
            "max_tilt_deg": float(f"{self.max_tilt_deg:.6g}"),
            "tipped": bool(self.tipped),
            "first_slip_time_s": (None if self.first_slip_time_s is None
                                  else float(f"{self.first_slip_time_s:.6g}")),
        }


@dataclass(frozen=True, eq=False)
class Verification:
    """The result of :func:`verify`.

    Attributes
    ----------
    problem : Problem
    source : str
        ``"plan"`` or ``"run"``.
    time_scale : float
    duration : float
        Length of the driven motion, s (the rest after it not included).
    objects : tuple of BodyResult
        One per object and placement, in the problem's order.
    t : ndarray
        Times of the series, s.
    slide, tilt : ndarray, shape (n_bodies, len(t))
        Base slide (m) and tilt (deg) of each body.
    wall_time : float
        s.
    """

    problem: Problem = field(repr=False)
    source: str
    time_scale: float
    duration: float
    objects: tuple[BodyResult, ...]
    t: np.ndarray = field(repr=False)
    slide: np.ndarray = field(repr=False)
    tilt: np.ndarray = field(repr=False)
    wall_time: float

    def by_name(self) -> dict[str, BodyResult]:
        """The bodies by name."""
        return {o.name: o for o in self.objects}

    def record(self) -> dict:
        """The JSON record: ``objects`` (one per object and placement), the replay's
        ``source``, ``time_scale``, ``duration_s``, the rig's settings and provenance."""
        from slipplan.physics import rig

        return {
            "objects": [o.record() for o in self.objects],
            "source": self.source,
            "time_scale": self.time_scale,
            "duration_s": float(f"{self.duration:.9g}"),
            "rig": {
                "engine": "mujoco",
                "timestep_s": rig.TIMESTEP,
                "impratio": rig.IMPRATIO,
                "contact_solref": list(rig.CONTACT_SOLREF),
                "cone": "elliptic",
                "friction": "mu_static",
                "slip_distance_m": SLIP_DISTANCE,
                "tipped": "tilt > atan(b / h)",
                "tail_time_s": TAIL_TIME,
            },
            "wall_time_s": float(f"{self.wall_time:.4g}"),
            **provenance(self.problem),
        }

    def json_text(self) -> str:
        """:meth:`record` as a JSON document."""
        return json.dumps(self.record(), indent=2, allow_nan=False) + "\n"

    def to_json(self, path) -> None:
        """Write :meth:`json_text` atomically."""
        write_text(path, self.json_text())

    def table(self) -> str:
        """One line per body: slide (mm), yaw and tilt (deg), tipped, first slip (s)."""
        head = ("object", "slide [mm]", "yaw [deg]", "tilt [deg]", "tipped", "1st slip [s]")
        rows = [(o.name, f"{1e3 * o.max_slide_m:.2f}", f"{o.max_yaw_deg:.2f}",
                 f"{o.max_tilt_deg:.2f}", "TIPPED" if o.tipped else "no",
                 "-" if o.first_slip_time_s is None else f"{o.first_slip_time_s:.3f}")
                for o in self.objects]
        widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
        lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
                 for r in (head, *rows)]
        return "\n".join(lines)

    def summary(self) -> str:
        """A title line (source, time scale, verdict) and :meth:`table`."""
        tipped = [o.name for o in self.objects if o.tipped]
        slid = [o.name for o in self.objects if o.first_slip_time_s is not None]
        verdict = "load held" if not (tipped or slid) else "; ".join(
            part for part in (
                f"TIPPED: {', '.join(tipped)}" if tipped else "",
                f"SLID: {', '.join(slid)}" if slid else "",
            ) if part)
        title = (f"{self.problem.label}: {self.source} replayed in MuJoCo at time scale "
                 f"{self.time_scale:g} ({self.duration:.3f} s): {verdict}")
        return title + "\n" + self.table()

    def plot(self):
        """Slide and tilt of every body against time (matplotlib figure)."""
        from slipplan.plotting import pyplot

        plt = pyplot()

        fig, (ax_s, ax_t) = plt.subplots(2, 1, sharex=True, figsize=(8, 5.5))
        for k, o in enumerate(self.objects):
            ax_s.plot(self.t, 1e3 * self.slide[k], label=o.name)
            ax_t.plot(self.t, self.tilt[k], label=o.name)
        ax_s.axhline(1e3 * SLIP_DISTANCE, color="0.5", ls=":", lw=1)
        ax_t.axvline(self.duration, color="0.7", ls="--", lw=1)
        ax_s.axvline(self.duration, color="0.7", ls="--", lw=1)
        ax_s.set_ylabel("slide of the base [mm]")
        ax_t.set_ylabel("tilt [deg]")
        ax_t.set_xlabel("time [s] (dashed: the robot stops)")
        ax_s.set_title(f"{self.problem.label}: {self.source} in MuJoCo, time scale "
                       f"{self.time_scale:g}")
        ax_s.legend(fontsize=8)
        fig.tight_layout()
        return fig


def _bodies(problem: Problem):
    from slipplan.physics.rig import body_for
    from slipplan.tracking.objects import object_placements

    bodies = []
    for obj in problem.objects:
        for label, pos in object_placements(obj):
            name = obj.name if label == "position" else f"{obj.name}@{label}"
            bodies.append(body_for(obj, pos, name))
    return bodies


def verify_motion(problem: Problem, motion: TrayMotion) -> Verification:
    """Replay a :class:`~slipplan.physics.motion.TrayMotion` with the problem's objects.

    Raises
    ------
    ProblemError
        Without MuJoCo (saying how to install it), or for a problem without objects.
    """
    require_mujoco()
    from slipplan.physics.rig import TIMESTEP, Rig

    if not problem.objects:
        raise ProblemError("has no objects: nothing to verify", key="objects")
    if abs(motion.dt - TIMESTEP) > 1e-15:
        raise ProblemError(f"must be the rig's step {TIMESTEP:g} s, got {motion.dt!r}",
                           key="dt")
    wall0 = time.perf_counter()
    bodies = _bodies(problem)
    rig = Rig(bodies, problem.g)
    rig.settle()
    n = len(bodies)
    dt = TIMESTEP
    n_motion = motion.dvdt.size
    n_total = n_motion + int(round(TAIL_TIME / dt))
    every = max(MEASURE_EVERY, int(round(RECORD_PERIOD / dt)))
    tipped_at = np.array([b.topple_angle for b in bodies])
    lifted = math.radians(FLAT_TILT_DEG)

    max_slide = np.zeros(n)
    max_tilt = np.zeros(n)
    max_yaw = np.zeros(n)
    tipped = np.zeros(n, dtype=bool)
    first_slip = np.full(n, math.nan)
    last_still = np.zeros(n)
    prev_base = rig.base_positions()
    frozen = (np.zeros(n), np.zeros(n))
    ts, slides, tilts = [0.0], [np.zeros(n)], [np.zeros(n)]
    rig.drive(motion.dvdt, motion.v, motion.omega, motion.domega)
    for i in range(n_total):
        if i < n_motion:
            rig.step(i)
        else:
            rig.rest()
        if (i + 1) % MEASURE_EVERY and i + 1 < n_total:
            continue
        t = (i + 1) * dt
        base, slide, tilt, yaw = rig.measure()
        step = base - prev_base
        speed = np.sqrt(step[:, 0] ** 2 + step[:, 1] ** 2) / (MEASURE_EVERY * dt)
        prev_base = base
        tipped |= tilt > tipped_at
        # A body on an edge moves its base by pivoting (R (1 - cos tilt)), and one that
        # fell turns as it rolls: slide and yaw count only while it stands flat.
        flat = (tilt < lifted) & ~tipped
        slide = np.where(flat, slide, frozen[0])
        yaw = np.where(flat, yaw, frozen[1])
        frozen = (slide, yaw)
        np.maximum(max_slide, slide, out=max_slide)
        np.maximum(max_tilt, tilt, out=max_tilt)
        np.maximum(max_yaw, yaw, out=max_yaw)
        last_still[speed < CREEP_SPEED] = t
        new = np.isnan(first_slip) & (slide > SLIP_DISTANCE)
        first_slip[new] = last_still[new]
        if (i + 1) % every == 0:
            ts.append(t)
            slides.append(slide)
            tilts.append(np.degrees(tilt))
    results = tuple(
        BodyResult(
            name=b.name,
            max_slide_m=float(max_slide[k]),
            max_yaw_deg=math.degrees(float(max_yaw[k])),
            max_tilt_deg=math.degrees(float(max_tilt[k])),
            tipped=bool(tipped[k]),
            first_slip_time_s=None if math.isnan(first_slip[k]) else float(first_slip[k]),
        )
        for k, b in enumerate(bodies)
    )
    return Verification(
        problem=problem,
        source=motion.source,
        time_scale=motion.time_scale,
        duration=motion.duration,
        objects=results,
        t=np.asarray(ts),
        slide=np.asarray(slides).T,
        tilt=np.asarray(tilts).T,
        wall_time=time.perf_counter() - wall0,
    )


def verify(plan_or_run, problem: Problem | None = None, *, time_scale: float = 1.0
           ) -> Verification:
    """Replay a plan or a simulated run in MuJoCo (module docstring).

    Parameters
    ----------
    plan_or_run : Plan, Run or TrayMotion
        What to replay: a :class:`~slipplan.planning.result.Plan`, a
        :class:`~slipplan.tracking.run.Run`, or a motion read from a CSV
        (:func:`slipplan.physics.motion.read_csv`, with ``problem``).
    problem : Problem, optional
        The objects to carry; default that of the plan or run.
    time_scale : float
        K > 0: the same path driven K times faster (accelerations K^2).

    Returns
    -------
    Verification

    Raises
    ------
    ProblemError
        Without MuJoCo, for ``time_scale <= 0``, a problem without objects, or anything
        else than a plan, a run or a motion.
    """
    require_mujoco()
    if isinstance(plan_or_run, TrayMotion):
        if problem is None:
            raise ProblemError("a motion needs its problem: verify(motion, problem)",
                               key="problem")
        if time_scale != 1.0:
            raise ProblemError("give the time scale when the motion is read", key="time_scale")
        return verify_motion(problem, plan_or_run)
    from slipplan.planning.result import Plan
    from slipplan.tracking.run import Run

    if isinstance(plan_or_run, Plan):
        motion = from_plan(plan_or_run, time_scale)
    elif isinstance(plan_or_run, Run):
        motion = from_run(plan_or_run, time_scale)
        if problem is None:  # the friction the run simulated ([tracking] friction_scale)
            problem = plan_or_run.problem.with_friction_scale(
                plan_or_run.settings.friction_scale)
    else:
        raise ProblemError(f"must be a Plan, a Run or a TrayMotion, got "
                           f"{type(plan_or_run).__name__}", key="plan_or_run")
    return verify_motion(problem if problem is not None else plan_or_run.problem, motion)
