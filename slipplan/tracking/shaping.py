"""Bounded command changes: what keeps sensing error from reaching the wheels amplified.

With real sensing (:mod:`.sensing`) the wheel speeds the controller aims for at the end
of each control period move by at most the robot's ``max_wheel_accel`` times the period
from the wheels' estimated speeds (:func:`limit_wheel_targets`), whatever the estimate
does: a bounded estimation error gives a bounded command change. A plan already keeps
each wheel's mean acceleration within that limit, so the bound acts only where the loop
would otherwise have asked more.
"""

from __future__ import annotations

import math

__all__ = ["limit_wheel_targets"]


def limit_wheel_targets(
    wheels: tuple[float, float], targets: tuple[float, float], max_accel: float,
    period: float,
) -> tuple[float, float]:
    """Each wheel's target speed moved at most ``max_accel * period`` from its speed now.

    Parameters
    ----------
    wheels, targets : (left, right)
        The wheels' (estimated) speeds now and their wanted speeds at the end of the
        period, m/s.
    max_accel : float
        The robot's wheel-acceleration limit, m/s^2 (inf: none).
    period : float
        Control period, s.

    Returns
    -------
    (left, right)
        m/s.
    """
    if not math.isfinite(max_accel):
        return targets
    reach = max_accel * period
    return tuple(min(max(t, w - reach), w + reach) for w, t in zip(wheels, targets, strict=True))
