"""The wheel servos: a first-order lag under a held command, and its exact inverse.

Each wheel follows its speed command ``c`` through a first-order lag of time constant
tau, ``dv/dt = (c - v) / tau``, saturated at ``|dv/dt| <= a_max``; the controller holds
``c`` for a control period h (zero-order hold). Without saturation the wheel's speed
over the period is ``v(t) = c + (v0 - c) exp(-t/tau)`` (physics.md, "Actuation").

- :func:`servo_step` integrates that exactly over a step (the simulator's servo).
- :func:`servo_command` inverts it over one control period: the command that brings the
  wheel from ``v0`` to a wanted speed exactly at the end of the period,
  ``c = (v_h - v0 e^{-h/tau}) / (1 - e^{-h/tau})`` without saturation. The mean
  acceleration over the period is then ``(v_h - v0)/h``; the instantaneous one starts
  at r times that and ends at ``r e^{-h/tau}`` times
  (:func:`slipplan.slipmodel.servo_ripple`). With saturation the wheel is driven at
  ``a_max`` for as long as it takes, and no ripple exceeds ``a_max``.
- :func:`servo_evidence` reads one period of a wheel's measured response to its held
  command against the model: a response short of the model's is a servo that saturates
  lower, at the acceleration that explains it (:func:`servo_step` inverted in
  ``a_max``); a response that is the model's shows a saturation at least its peak
  acceleration (``ReplanCommand``'s servo estimate, :mod:`slipplan.tracking.replan`).
- :func:`inverted_horizon` is the horizon of Eq. 26/28 for a controller that inverts the
  servo: ``(v_h - v0) / h_inv`` is the acceleration at the start of the period, the
  largest the objects feel, with ``h_inv = h / r = tau (1 - e^{-h/tau})``.
"""

from __future__ import annotations

import math

__all__ = [
    "SATURATION_RTOL",
    "servo_step",
    "servo_command",
    "servo_evidence",
    "inverted_horizon",
]

#: Bisection steps for a partly saturated period (relative accuracy 2^-60).
_BISECTION_STEPS = 60
#: A wheel's measured speed change over a period that falls short of the servo model's
#: by more than this fraction of the model's change is a saturation (plus an absolute
#: 1e-9 m/s, for a wheel asked to hold its speed).
SATURATION_RTOL = 0.01


def servo_step(v: float, cmd: float, dt: float, tau: float, a_max: float, decay: float) -> float:
    """Exact step of a first-order lag ``dv/dt = (cmd - v)/tau``, saturated at ``a_max``.

    Parameters
    ----------
    v : float
        Wheel speed at the start of the step, m/s.
    cmd : float
        Held command, m/s.
    dt : float
        Step, s.
    tau : float
        Time constant, s (> 0).
    a_max : float
        Saturation of ``|dv/dt|``, m/s^2 (inf: none).
    decay : float
        ``exp(-dt/tau)``.

    Returns
    -------
    float
        Wheel speed at the end of the step, m/s.
    """
    err = cmd - v
    if abs(err) <= a_max * tau:
        return cmd - err * decay
    sign = 1.0 if err > 0 else -1.0
    t_sat = (abs(err) - a_max * tau) / a_max  # time spent saturated
    if t_sat >= dt:
        return v + sign * a_max * dt
    edge = cmd - sign * a_max * tau
    return cmd - (cmd - edge) * math.exp(-(dt - t_sat) / tau)


def servo_command(v0: float, target: float, period: float, tau: float, a_max: float) -> float:
    """The held command that brings a wheel from ``v0`` to ``target`` in one period.

    Inverts :func:`servo_step` over ``period``. Without saturation
    ``c = v0 + (target - v0) / (1 - exp(-h/tau))``. When that would saturate the servo,
    the command is the one for which the saturated response still ends at ``target``
    (found by bisection: the response is increasing in the command); when even a servo
    saturated for the whole period cannot get there, the command keeps it saturated for
    the whole period (it gets as close as it can).

    Parameters
    ----------
    v0 : float
        Wheel speed now, m/s.
    target : float
        Wanted wheel speed at the end of the period, m/s.
    period : float
        Control period h, s.
    tau : float
        Servo time constant, s (0: no lag, the command is the target).
    a_max : float
        Servo saturation, m/s^2 (inf: none).

    Returns
    -------
    float
        Command, m/s.
    """
    if tau <= 0.0:
        return target
    lag = -math.expm1(-period / tau)  # 1 - exp(-h/tau)
    cmd = v0 + (target - v0) / lag
    if not math.isfinite(a_max) or abs(cmd - v0) <= a_max * tau:
        return cmd
    sign = 1.0 if target > v0 else -1.0
    reach = a_max * period  # the change a saturated servo makes in one period
    if abs(target - v0) >= reach:
        return v0 + sign * (a_max * (tau + period))
    decay = math.exp(-period / tau)
    lo, hi = a_max * tau, a_max * (tau + period)  # |cmd - v0| between these
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        end = servo_step(v0, v0 + sign * mid, period, tau, a_max, decay)
        if sign * (end - target) < 0.0:
            lo = mid
        else:
            hi = mid
    return v0 + sign * 0.5 * (lo + hi)


def servo_evidence(
    v0: float,
    cmd: float,
    v1: float,
    period: float,
    tau: float,
    a_model: float,
    rtol: float = SATURATION_RTOL,
    atol: float = 1e-9,
) -> tuple[bool, float]:
    """What one period of a wheel's measured response says about its servo's saturation.

    The wheel was at ``v0`` and held the command ``cmd`` for ``period``; it is measured
    at ``v1`` (wheel odometry). The servo model (:func:`servo_step` with ``tau`` and
    ``a_model``) predicts ``v_model``.

    - ``v1`` short of ``v_model`` by more than ``rtol`` of the model's change (the wheel
      moved less far towards its command than the model says): the servo saturates
      below ``a_model``, at the ``a`` for which ``servo_step(v0, cmd, period, tau, a) =
      v1`` (exact for this servo, also when it saturated for part of the period only:
      the response is increasing in ``a`` up to ``|cmd - v0| / tau``, above which it no
      longer depends on it; found by bisection; ``|v1 - v0| / period`` when saturated
      throughout);
    - otherwise the response is the model's, and the servo delivered its peak
      acceleration, ``min(|cmd - v0| / tau, a_model)`` at the start of the period: its
      saturation is at least that. A command below the cap says nothing more.

    Parameters
    ----------
    v0, cmd, v1 : float
        Wheel speed at the period's start, the held command and the wheel speed at its
        end, m/s.
    period : float
        Control period, s.
    tau : float
        Servo time constant, s (> 0).
    a_model : float
        The model's saturation, m/s^2 (finite).
    rtol : float
        Relative shortfall that counts as a saturation (:data:`SATURATION_RTOL`).
    atol : float
        Absolute shortfall, m/s, added to it (what the wheel-speed measurement's own
        error explains; 1e-9 for exact odometry).

    Returns
    -------
    saturated : bool
        Whether the response fell short of the model's.
    accel : float
        Saturated: the saturation that explains the response, m/s^2 (0 when the wheel
        did not move towards its command at all). Otherwise: the peak acceleration it
        delivered, a lower bound of its saturation, m/s^2.
    """
    decay = math.exp(-period / tau)
    model = servo_step(v0, cmd, period, tau, a_model, decay)
    sign = 1.0 if model >= v0 else -1.0
    short = sign * (model - v1)
    if short <= rtol * abs(model - v0) + atol:
        return False, min(abs(cmd - v0) / tau, a_model)
    moved = sign * (v1 - v0)
    if moved <= 0.0:
        return True, 0.0
    lo, hi = 0.0, min(a_model, abs(cmd - v0) / tau)
    if moved <= hi * period * (1.0 + 1e-12):
        # saturated throughout at the a that covers ``moved`` in the period, unless the
        # lag takes over within it (then the bisection below)
        a = moved / period
        if abs(cmd - v0) - a * tau >= a * period:
            return True, a
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        if sign * (servo_step(v0, cmd, period, tau, mid, decay) - v1) < 0.0:
            lo = mid
        else:
            hi = mid
    return True, 0.5 * (lo + hi)


def inverted_horizon(control_period: float, tau: float) -> float:
    """Horizon h of Eq. 26/28 for a speed command that inverts the servo, s.

    With the exact inversion the wheel's acceleration at the start of the period is
    ``(v_h - v0) / (tau (1 - exp(-h/tau)))``, the largest of the period; the limiter
    bounds that. Without lag (tau = 0) the paper's control period.

    Parameters
    ----------
    control_period : float
        h, s.
    tau : float
        Servo time constant, s.
    """
    if tau <= 0.0:
        return control_period
    return -tau * math.expm1(-control_period / tau)
