"""The state estimator: the pose and wheel speeds the controllers see, from the sensors.

Two parts, run once per control period (:class:`PoseEstimator`):

- **Wheels**, a model-based tracking filter per wheel on its travel and speed. The
  controller knows the command it held and the servo model it inverts
  (:func:`~slipplan.tracking.actuation.servo_step`), so it predicts each wheel's travel
  over the period and its speed at the end; the difference between the encoder's
  cumulative count and the predicted travel corrects the travel with the gain
  :data:`TRAVEL_GAIN` and the speed with :data:`SPEED_GAIN` (an alpha-beta filter
  around the servo model, critically damped). No speed is a difference of raw counts,
  the travel has a resolution finer than a count, and its error stays bounded (the
  count is cumulative); a servo that does not behave as modelled is followed within
  about ``1 / TRAVEL_GAIN`` periods.
- **Pose**, an extended Kalman filter on ``(x, y, theta, b, c)`` with b the gyro's bias
  (rad/s) and c the odometric yaw bias (1/m: the wheels' radius errors turn the
  encoders' yaw by ``c ds``): the encoders' mean travel and their difference over the
  tread plus ``c ds`` propagate it along the arc of each period (Eq. 2), and the gyro's
  yaw change over the period, ``c ds + b dt`` more than the encoders', is fused as a
  measurement (b is seen at rest, c in motion): the heading has the encoders' low
  jitter without their drift; an absolute fix corrects it when it arrives, at the instant it
  was measured: the filter keeps the last periods' states, covariances and inputs, and
  propagates again from the corrected state to now (a fix ``fix_latency`` old is used
  exactly, not as if it were new). A fix whose innovation is beyond :data:`GATE_CHI2`
  (chi-square, 3 degrees of freedom) is rejected as an outlier.

What the controllers see is the filter's pose plus an offset that takes up each
correction's jump and returns to zero over :data:`BLEND_DISTANCE` of travel, critically
damped. The estimate is continuous, so a fix moves the guidance target gradually, not
by a step in one period (a 1 mm step of the lateral estimate would step the guidance
circle's curvature by ``2 mm / L^2``, 0.2 1/m at L = 0.1 m); and its slope is
continuous too (an offset that decayed exponentially would put a kink in the estimated
path at every fix, which the guidance turns into a yaw-acceleration impulse: paper_sec62
braking into its bend asked 5 % more friction of the block from that alone). Over
distance, not time: a correction taken up at a rate ``de/dt`` changes the place the
``plan`` command reads its plan at, so braking to a stop at ``v`` asks ``(1 + (de/dt) /
v)`` times the plan's deceleration; taken up with the travel, ``(de/dt) / v`` stays
bounded down to rest. The filter's own state, which the offset converges to, is
:attr:`PoseEstimator.filter_pose`.

No library is used: the filter has five states and two measurement models, the
delayed-fix replay needs access to its history, and filterpy (the one well-known Python
Kalman library) is unmaintained since 2018 and offers neither; numpy is enough.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from slipplan.tracking.actuation import servo_step
from slipplan.tracking.sensing import Fix, SensorFigures

__all__ = ["PoseEstimator", "TRAVEL_GAIN", "SPEED_GAIN", "BLEND_DISTANCE", "GATE_CHI2"]

#: Gain of each wheel's filter on the error of its travel against the encoder's count.
TRAVEL_GAIN = 0.1
#: Gain on the speed, per period (Benedict-Bordner: ``alpha^2 / (2 - alpha)``).
SPEED_GAIN = TRAVEL_GAIN ** 2 / (2.0 - TRAVEL_GAIN)
#: Travel over which a correction of the pose filter reaches the controllers, m.
BLEND_DISTANCE = 0.3
#: Fixes whose squared Mahalanobis innovation exceeds this are rejected (chi^2, 3 dof,
#: p = 1e-4).
GATE_CHI2 = 21.1
#: Random walk of the gyro bias in the filter, rad/s/sqrt(s).
BIAS_WALK = 1e-5
#: Random walk of the odometric yaw bias in the filter, 1/m per sqrt(m) of travel.
C_WALK = 1e-5
#: Sub-steps of the observer's prediction of a wheel's travel over a period.
_TRAVEL_STEPS = 8
#: Smallest standard deviations the filter assumes (m, rad), so that an exact sensor
#: (``noise_scale = 0``) does not make its covariance singular.
_SIGMA_FLOOR = (1e-6, 1e-7)


class PoseEstimator:
    """EKF on pose and gyro bias, and wheel-speed observers (see the module docstring).

    Parameters
    ----------
    figures : SensorFigures
        The sensors' figures (what the filter assumes of them).
    pose : (x, y, theta)
        The start pose, known, m, m, rad.
    tread : float
        m.
    control_period : float
        s.
    servo_time_constant, servo_accel : float
        The servo model the controller inverts, s and m/s^2 (inf: no saturation).
    """

    def __init__(self, figures: SensorFigures, pose, tread: float, control_period: float,
                 servo_time_constant: float, servo_accel: float):
        self.fig = figures
        self.tread = float(tread)
        self.dt = float(control_period)
        self.tau = float(servo_time_constant)
        self.a_servo = float(servo_accel)
        k = figures.noise_scale
        self._var_scale = (k * figures.wheel_radius_error) ** 2
        # the filtered travel's noise: a count's uniform error through the filter
        self._var_count = figures.encoder_step ** 2 / 12.0 * TRAVEL_GAIN / (2.0 - TRAVEL_GAIN)
        self._var_yaw = max((k * figures.gyro_noise) ** 2 * self.dt, _SIGMA_FLOOR[1] ** 2)
        self._var_enc_yaw = 2.0 * self._var_count / (self.tread * self.tread)
        self._var_bias = BIAS_WALK ** 2 * self.dt
        self.X = np.array([*map(float, pose), 0.0, 0.0])
        c_prior = math.sqrt(2.0) * k * figures.wheel_radius_error / self.tread
        self.P = np.diag([1e-8, 1e-8, 1e-10, max(k * figures.gyro_bias, 1e-6) ** 2,
                          max(c_prior, 1e-6) ** 2])
        self.t = 0.0
        depth = int(math.ceil(figures.fix_latency / self.dt)) + 3
        self._hist: deque = deque(maxlen=depth)  # (t, X, P, input that led here)
        self._hist.append((0.0, self.X.copy(), self.P.copy(), None))
        self.offset = np.zeros(3)
        self._offset_slope = np.zeros(3)  # d offset / d travel, 1 and rad/m
        self.wheels = (0.0, 0.0)
        self._travel = [0.0, 0.0]  # each wheel's filtered travel, m
        self.fixes_used = 0
        self.fixes_rejected = 0

    # ------------------------------------------------------------------ outputs
    @property
    def pose(self) -> tuple[float, float, float]:
        """The pose the controllers see (filter + blending offset), m, m, rad."""
        x, y, th = self.X[:3] + self.offset
        return float(x), float(y), float(th)

    @property
    def filter_pose(self) -> tuple[float, float, float]:
        """The filter's own pose estimate, m, m, rad."""
        return float(self.X[0]), float(self.X[1]), float(self.X[2])

    @property
    def speed(self) -> float:
        """Estimated speed of the axle midpoint, m/s (Eq. 1)."""
        return 0.5 * (self.wheels[0] + self.wheels[1])

    # ------------------------------------------------------------------ steps
    def _wheel(self, k: int, v0: float, cmd: float, counted: float) -> tuple[float, float]:
        """Wheel ``k``'s filter: the period's travel (m) and the speed now (m/s)."""
        h = self.dt / _TRAVEL_STEPS
        decay = math.exp(-h / self.tau)
        v, travel = v0, 0.0
        for _ in range(_TRAVEL_STEPS):
            v1 = servo_step(v, cmd, h, self.tau, self.a_servo, decay)
            travel += 0.5 * (v + v1) * h
            v = v1
        error = counted - (self._travel[k] + travel)
        travel += TRAVEL_GAIN * error
        self._travel[k] += travel
        return travel, v + SPEED_GAIN * error / self.dt

    def predict(self, encoders: tuple[float, float], gyro_rate: float,
                commands: tuple[float, float]) -> None:
        """Advance one control period.

        Parameters
        ----------
        encoders : (left, right)
            The encoders' cumulative travel now, m.
        gyro_rate : float
            The gyro's mean yaw rate over the period, rad/s.
        commands : (left, right)
            The wheel commands held over the period, m/s.
        """
        dl, vl = self._wheel(0, self.wheels[0], commands[0], float(encoders[0]))
        dr, vr = self._wheel(1, self.wheels[1], commands[1], float(encoders[1]))
        self.wheels = (vl, vr)
        u = (0.5 * (dl + dr), float(gyro_rate), (dr - dl) / self.tread, abs(dl) + abs(dr))
        self.X, self.P = self._propagate(self.X, self.P, u)
        self.t += self.dt
        self._hist.append((self.t, self.X.copy(), self.P.copy(), u))
        # critically damped over the travel: the offset returns to 0 with no step in
        # its slope, so the estimated path has no kink where a fix came in
        ds = abs(u[0])
        decay = math.exp(-ds / BLEND_DISTANCE)
        lead = self._offset_slope + self.offset / BLEND_DISTANCE
        self.offset = (self.offset + lead * ds) * decay
        self._offset_slope = (self._offset_slope - lead * ds / BLEND_DISTANCE) * decay

    def _propagate(self, X: np.ndarray, P: np.ndarray, u) -> tuple[np.ndarray, np.ndarray]:
        """One period: the encoders' arc (Eq. 2), then the gyro's yaw change fused."""
        ds, rate, enc_yaw, wheel_travel = u
        dt = self.dt
        x, y, th, b, c_bias = X
        # The yaw change is the encoders' difference over the tread plus c ds, c the
        # odometric yaw bias (the wheels' radius error, 1/m): the encoders' jitter is a
        # count's, far below the gyro's.
        dth = enc_yaw + c_bias * ds
        mid = th + 0.5 * dth
        co, si = math.cos(mid), math.sin(mid)
        Xn = np.array([x + ds * co, y + ds * si, th + dth, b, c_bias])
        F = np.eye(5)
        F[0, 2], F[1, 2] = -ds * si, ds * co
        F[0, 4], F[1, 4] = -0.5 * ds * ds * si, 0.5 * ds * ds * co
        F[2, 4] = ds
        var_ds = self._var_scale * ds * ds + self._var_count
        Q = np.zeros((5, 5))
        Q[0, 0], Q[0, 1], Q[1, 1] = var_ds * co * co, var_ds * co * si, var_ds * si * si
        Q[1, 0] = Q[0, 1]
        Q[2, 2] = self._var_enc_yaw
        Q[3, 3] = self._var_bias
        Q[4, 4] = (C_WALK ** 2) * abs(ds)
        P = F @ P @ F.T + Q
        # The gyro measures the same yaw change: rate dt - enc_yaw = c ds + b dt + noise,
        # which makes b and c observable (b at rest, c in motion).
        H = np.array([0.0, 0.0, 0.0, dt, ds])
        r = self._var_yaw + self._var_enc_yaw
        innov = rate * dt - enc_yaw - (c_bias * ds + b * dt)
        # Only the biases take the correction (the pose keeps the encoders' low jitter;
        # a gain on the heading would pass the gyro's white noise into it every period);
        # the Joseph form keeps the covariance right for that gain.
        PH = P @ H
        S = float(H @ PH) + r
        if S > 0.0:
            K = PH / S
            K[:3] = 0.0
            Xn = Xn + K * innov
            IKH = np.eye(5) - np.outer(K, H)
            P = IKH @ P @ IKH.T + r * np.outer(K, K)
        return Xn, P

    def correct(self, fix: Fix) -> bool:
        """Fuse a fix at the instant it was measured and propagate to now.

        Returns
        -------
        bool
            Whether the fix was used (False: older than the kept history, or rejected
            by the gate).
        """
        hist = self._hist
        idx = next((i for i, h in enumerate(hist) if abs(h[0] - fix.t_measured) < 0.5 * self.dt),
                   None)
        if idx is None:
            self.fixes_rejected += 1
            return False
        _, X, P, _ = hist[idx]
        z = np.array([fix.x, fix.y, fix.theta])
        innov = z - X[:3]
        innov[2] = math.remainder(innov[2], 2.0 * math.pi)
        sig = max(fix.sigma, _SIGMA_FLOOR[0]), max(fix.heading_sigma, _SIGMA_FLOOR[1])
        R = np.diag([sig[0] ** 2, sig[0] ** 2, sig[1] ** 2])
        S = P[:3, :3] + R
        S_inv = np.linalg.inv(S)
        if float(innov @ S_inv @ innov) > GATE_CHI2:
            self.fixes_rejected += 1
            return False
        K = P[:, :3] @ S_inv
        X = X + K @ innov
        IKH = np.eye(5)
        IKH[:, :3] -= K
        P = IKH @ P @ IKH.T + K @ R @ K.T  # Joseph form
        entries = list(hist)
        entries[idx] = (entries[idx][0], X, P, entries[idx][3])
        for j in range(idx + 1, len(entries)):
            X, P = self._propagate(X, P, entries[j][3])
            entries[j] = (entries[j][0], X, P, entries[j][3])
        hist.clear()
        hist.extend(entries)
        before = self.X[:3] + self.offset
        self.X, self.P = X, P
        jump = before - self.X[:3]
        jump[2] = math.remainder(jump[2], 2.0 * math.pi)
        self.offset = jump  # the output is continuous; its slope is kept
        self.fixes_used += 1
        return True
