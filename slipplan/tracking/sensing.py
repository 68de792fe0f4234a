"""What a robot measures: wheel encoders, a yaw-rate gyro and absolute position fixes.

``[tracking] sensing`` picks a preset; a ``[tracking.sensing]`` table sets any figure
(its ``preset`` key picks the preset it starts from, default ``"amr"``):

- ``"ideal"`` -- the simulator's perfect measurement (pose and wheel speeds exact), the
  behaviour before sensing was modelled. The raw ``[tracking] pose_noise`` and
  ``heading_noise`` add white noise to that pose, which the controllers use directly.
- ``"amr"`` -- a warehouse robot's sensors (:data:`PRESETS`): wheel encoders of
  131072 counts per wheel revolution on 0.1 m wheels whose true radii differ from the
  believed one by a seeded error of standard deviation 0.2 %; a MEMS yaw gyro with
  white noise of 0.0005 rad/s/sqrt(Hz) and a constant seeded bias of standard deviation
  0.002 rad/s (0.11 deg/s); and absolute fixes, as a lidar localiser gives indoors, at
  10 Hz, 50 ms old when they arrive, with a standard deviation of 1 cm on x and y and
  0.5 deg on the heading.
- ``"amr-jumps"`` -- the same sensors, but the fixes come the way an AMCL-style
  particle filter publishes them: only after the robot has moved 0.25 m or turned
  0.2 rad since the last one, each a jump to a new estimate.

The robot never sees the truth: :class:`Sensors` turns the simulated motion into these
measurements, and :class:`~slipplan.tracking.estimator.PoseEstimator` fuses them into
the pose and wheel speeds that guidance, speed commands and limiter see.

``noise_scale`` multiplies every standard deviation and the encoders' step (a sweep
over sensor quality, ``benchmarks/noise_sweep.py``): 0 is exact odometry, gyro and
fixes (still through the estimator), 2 twice the preset's noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slipplan.errors import ProblemError
from slipplan.settings import Settings, setting

__all__ = [
    "PRESETS",
    "PRESET_NAMES",
    "SensingSettings",
    "SensorFigures",
    "Sensors",
    "Fix",
    "sensor_figures",
]

#: The presets of ``[tracking] sensing``.
PRESET_NAMES = ("ideal", "amr", "amr-jumps")


@dataclass(frozen=True)
class SensorFigures:
    """The figures of one robot's sensors (a preset with the table's changes).

    Attributes
    ----------
    preset : str
    wheel_radius : float
        Believed wheel radius, m.
    encoder_counts : int
        Encoder counts per wheel revolution.
    wheel_radius_error : float
        Standard deviation of each wheel's true radius over the believed one, minus 1
        (drawn once per run from the seed), dimensionless.
    gyro_noise : float
        White-noise density of the yaw gyro, rad/s/sqrt(Hz).
    gyro_bias : float
        Standard deviation of its constant bias (drawn once per run), rad/s.
    fix_rate : float
        Absolute fixes per second, Hz (periodic fixes).
    fix_latency : float
        Age of a fix when it arrives, s.
    fix_sigma : float
        Standard deviation of a fix's x and y, m.
    fix_heading_sigma : float
        Standard deviation of a fix's heading, rad.
    fix_distance, fix_angle : float
        Jump fixes (``fix_mode = "jumps"``): a fix after this much travel (m) or turn
        (rad) since the last one.
    fix_mode : str
        ``"periodic"`` or ``"jumps"``.
    noise_scale : float
        Factor on every standard deviation and on the encoder step.
    """

    preset: str
    wheel_radius: float
    encoder_counts: int
    wheel_radius_error: float
    gyro_noise: float
    gyro_bias: float
    fix_rate: float
    fix_latency: float
    fix_sigma: float
    fix_heading_sigma: float
    fix_distance: float
    fix_angle: float
    fix_mode: str
    noise_scale: float = 1.0

    @property
    def encoder_step(self) -> float:
        """Wheel travel per encoder count, m (times ``noise_scale``)."""
        return 2.0 * math.pi * self.wheel_radius / self.encoder_counts * self.noise_scale


_AMR = dict(
    wheel_radius=0.1, encoder_counts=131072, wheel_radius_error=0.002,
    gyro_noise=5e-4, gyro_bias=2e-3, fix_rate=10.0, fix_latency=0.05,
    fix_sigma=0.01, fix_heading_sigma=math.radians(0.5),
    fix_distance=0.25, fix_angle=0.2,
)
#: The figures of each real preset (``"ideal"`` has none: the truth).
PRESETS: dict[str, dict] = {
    "amr": {**_AMR, "fix_mode": "periodic"},
    "amr-jumps": {**_AMR, "fix_mode": "jumps"},
}


@dataclass(frozen=True)
class SensingSettings(Settings):
    """The ``[tracking.sensing]`` table: a preset and the figures it changes.

    Every figure is unset by default (the preset's value, :data:`PRESETS`).
    """

    TABLE = "tracking.sensing"

    preset: str = setting("amr", choices=PRESET_NAMES,
                          doc="the preset the table's figures change")
    wheel_radius: float | None = setting(None, "float", unit="m", gt=0, le=10.0,
                                         doc="believed wheel radius")
    encoder_counts: int | None = setting(None, "int", unit="counts/rev", ge=1, le=2**40,
                                         doc="encoder counts per wheel revolution")
    wheel_radius_error: float | None = setting(
        None, "float", unit="-", ge=0, le=0.1,
        doc="std. dev. of each wheel's true radius / believed radius - 1 (seeded)")
    gyro_noise: float | None = setting(None, "float", unit="rad/s/sqrt(Hz)", ge=0, le=1.0,
                                       doc="white-noise density of the yaw gyro")
    gyro_bias: float | None = setting(None, "float", unit="rad/s", ge=0, le=1.0,
                                      doc="std. dev. of the gyro's constant bias (seeded)")
    fix_rate: float | None = setting(None, "float", unit="Hz", gt=0, le=1e4,
                                     doc="absolute fixes per second (at most the control rate)")
    fix_latency: float | None = setting(None, "float", unit="s", ge=0, le=1.0,
                                        doc="age of a fix when it arrives")
    fix_sigma: float | None = setting(None, "float", unit="m", ge=0, le=1.0,
                                      doc="std. dev. of a fix's x and y")
    fix_heading_sigma: float | None = setting(None, "float", unit="rad", ge=0, le=1.0,
                                              doc="std. dev. of a fix's heading")
    fix_mode: str | None = setting(None, "str", choices=("periodic", "jumps"),
                                   doc="fixes at fix_rate, or after fix_distance/fix_angle")
    fix_distance: float | None = setting(None, "float", unit="m", gt=0, le=1e3,
                                         doc="jump fixes: a fix after this much travel")
    fix_angle: float | None = setting(None, "float", unit="rad", gt=0, le=10.0,
                                      doc="jump fixes: a fix after this much turn")
    noise_scale: float = setting(1.0, unit="-", ge=0, le=100.0,
                                 doc="factor on every standard deviation and the encoder step")


def sensor_figures(preset: str, table: SensingSettings | None, control_period: float,
                   source: str | None = None) -> SensorFigures | None:
    """The sensors of ``preset`` with the table's figures; None for ``"ideal"``.

    Raises
    ------
    ProblemError
        For a fix rate above the control rate (``tracking.sensing.fix_rate``) or a
        table with figures on the ``"ideal"`` preset. (A table on another preset is not
        used while ``[tracking] sensing`` is ``"ideal"``.)
    """
    if table is not None and table.preset == "ideal" and any(
        getattr(table, k) is not None for k in PRESETS["amr"]
    ):
        raise ProblemError(
            "the 'ideal' preset measures exactly and has no figures to set: pick "
            "preset = 'amr' or 'amr-jumps'", source, "tracking.sensing.preset")
    if preset == "ideal":
        return None
    values = dict(PRESETS[preset])
    scale = 1.0
    if table is not None:
        for key in values:
            given = getattr(table, key)
            if given is not None:
                values[key] = given
        scale = table.noise_scale
    figures = SensorFigures(preset=preset, noise_scale=scale, **values)
    if figures.fix_mode == "periodic" and figures.fix_rate * control_period > 1.0 + 1e-9:
        raise ProblemError(
            f"must be at most the control rate 1 / control_period = "
            f"{1.0 / control_period:g} Hz, got {figures.fix_rate!r} Hz",
            source, "tracking.sensing.fix_rate")
    return figures


@dataclass(frozen=True)
class Fix:
    """An absolute pose fix as it arrives.

    Attributes
    ----------
    t_measured : float
        When it was measured, s (a control instant).
    x, y, theta : float
        m, m, rad.
    sigma, heading_sigma : float
        Its standard deviations, m and rad.
    """

    t_measured: float
    x: float
    y: float
    theta: float
    sigma: float
    heading_sigma: float


class Sensors:
    """The measurements of one run, from the simulated motion (seeded).

    Parameters
    ----------
    figures : SensorFigures
    tread : float
        The robot's tread, m.
    control_period : float
        s.
    rng : numpy.random.Generator
        The run's generator (the per-run errors are drawn from it first).
    """

    def __init__(self, figures: SensorFigures, tread: float, control_period: float,
                 rng: np.random.Generator):
        self.fig = figures
        self.tread = tread
        self.dt = control_period
        self.rng = rng
        k = figures.noise_scale
        #: Each wheel's true radius over the believed one (left, right).
        self.radius_ratio = tuple(
            1.0 + k * figures.wheel_radius_error * float(rng.standard_normal())
            for _ in range(2)
        )
        #: The gyro's constant bias, rad/s.
        self.bias = k * figures.gyro_bias * float(rng.standard_normal())
        self._gyro_sigma = k * figures.gyro_noise / math.sqrt(control_period)
        self._travel = [0.0, 0.0]  # true travel of each wheel's contact, m
        self._pending: list[tuple[float, Fix]] = []  # (arrival time, fix)
        self._next_fix = 0.0
        self._last_fix_pose: tuple[float, float, float] | None = None
        self._turned = 0.0

    def advance(self, d_left: float, d_right: float) -> None:
        """Add one control period's true wheel travel, m (left, right)."""
        self._travel[0] += d_left
        self._travel[1] += d_right

    def encoders(self) -> tuple[float, float]:
        """Each wheel's travel as its encoder counts it, m (quantised, radius error)."""
        step = self.fig.encoder_step
        out = []
        for travel, ratio in zip(self._travel, self.radius_ratio, strict=True):
            believed = travel / ratio
            out.append(math.floor(believed / step) * step if step > 0 else believed)
        return out[0], out[1]

    def gyro(self, yaw_change: float) -> float:
        """The gyro's mean yaw rate over the last period, rad/s, from the true change (rad)."""
        return yaw_change / self.dt + self.bias + self._gyro_sigma * float(
            self.rng.standard_normal())

    def fix(self, t: float, x: float, y: float, theta: float, yaw_change: float) -> Fix | None:
        """Take a fix of the true pose at ``t`` if one is due; return the one that
        arrives now (the oldest due), if any."""
        fig, k = self.fig, self.fig.noise_scale
        self._turned += abs(yaw_change)
        if fig.fix_mode == "periodic":
            due = t >= self._next_fix - 1e-9
            if due:
                while self._next_fix <= t + 1e-9:
                    self._next_fix += 1.0 / fig.fix_rate
        else:
            last = self._last_fix_pose
            due = last is None or (
                math.hypot(x - last[0], y - last[1]) >= fig.fix_distance
                or self._turned >= fig.fix_angle
            )
        if due:
            self._last_fix_pose = (x, y, theta)
            self._turned = 0.0
            s, sh = k * fig.fix_sigma, k * fig.fix_heading_sigma
            rng = self.rng
            fix = Fix(t, x + s * float(rng.standard_normal()), y + s * float(rng.standard_normal()),
                      theta + sh * float(rng.standard_normal()), s, sh)
            self._pending.append((t + fig.fix_latency, fix))
        if self._pending and self._pending[0][0] <= t + 1e-9:
            return self._pending.pop(0)[1]
        return None
