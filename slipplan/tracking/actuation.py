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
- :func:`inverted_horizon` is the horizon of Eq. 26/28 for a controller that inverts the
  servo: ``(v_h - v0) / h_inv`` is the acceleration at the start of the period, the
  largest the objects feel, with ``h_inv = h / r = tau (1 - e^{-h/tau})``.
"""

from __future__ import annotations

import math

__all__ = ["servo_step", "servo_command", "inverted_horizon"]

#: Bisection steps for a partly saturated period (relative accuracy 2^-60).
_BISECTION_STEPS = 60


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
