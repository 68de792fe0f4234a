"""The margins a plan reserves for the loop that drives it: ``friction_margin = "auto"``.

A plan that holds the friction at exactly its limit has no robustness: a real robot's
estimate of its pose and speed is never exact, so the loop asks the load for a little
more than the plan here and there, and a contact whose kinetic friction is below its
static one does not stop sliding once it starts. ``[plan] friction_margin = "auto"``
reserves what the loop needs, in two factors:

- **friction uncertainty**, analytic: the file states how far the true friction may lie
  below its values (``[plan] friction_uncertainty = u``), and a plan at ``mu (1 - u)``
  holds there: the factor ``1 / (1 - u)``.
- **sensing**, measured: the peak utilisation the closed loop adds over the plan's, as
  a fraction, with the sensors of ``[tracking] sensing`` and the estimator of
  :mod:`slipplan.tracking.estimator`, is :data:`SENSING_ALLOWANCE` for each preset at
  its own figures: 2 % for ``amr`` and 2.5 % for ``amr-jumps``, just above the
  smallest margin at which ``benchmarks/noise_sweep.py --margin M`` found no slip on
  any bundled problem or made-up course (seeded, ``mu_kinetic = 0.8 mu_static``:
  every run slip-free at 1.02, and at 1.01 all but one, paper_sec62 with jump
  fixes; with the true friction 10 % below the file's the chicane needed 0.5 % more).
  Figures changed in ``[tracking.sensing]``
  scale it by the largest ratio of a noise figure (``fix_sigma``,
  ``fix_heading_sigma``, ``gyro_noise``, ``wheel_radius_error``, the encoder step) to
  the preset's, and by ``noise_scale`` (a proportional model: conservative at large
  noise, where the sweep's added utilisation grows more slowly than the noise).
  ``sensing = "ideal"`` needs none (the raw ``pose_noise`` keys are not covered: they
  feed the controllers an unfiltered fix).

The friction margin is the product of both; the tipping margin (``tipping_margin =
"auto"``, or unset with an auto friction margin) the sensing factor only: tipping does
not depend on the friction. An unset tipping margin with a numeric friction margin is 1
(the plans of before). Cost: a few arithmetic operations, no run is simulated when
a plan is made.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    from slipplan.problem import PlanSettings, Problem

__all__ = ["SENSING_ALLOWANCE", "AutoMargins", "auto_margins", "plan_margins"]

#: The added peak utilisation of each sensing preset at its own figures (a fraction).
SENSING_ALLOWANCE = {"ideal": 0.0, "amr": 0.02, "amr-jumps": 0.025}
#: The figures whose ratio to the preset's scales the allowance.
_NOISE_FIGURES = ("fix_sigma", "fix_heading_sigma", "gyro_noise", "wheel_radius_error")


@dataclass(frozen=True)
class AutoMargins:
    """The auto margins and their factors (dimensionless, each >= 1).

    Attributes
    ----------
    friction, tipping : float
        The margins a plan uses.
    sensing : float
        ``1 + allowance`` of the sensing.
    uncertainty : float
        ``1 / (1 - friction_uncertainty)``.
    """

    friction: float
    tipping: float
    sensing: float
    uncertainty: float


def auto_margins(problem: Problem, settings: PlanSettings | None = None) -> AutoMargins:
    """The margins ``"auto"`` gives ``problem`` (see the module docstring)."""
    settings = problem.plan if settings is None else settings
    tracking = problem.tracking
    preset = tracking.sensing
    allowance = SENSING_ALLOWANCE[preset]
    uncertainty = 1.0 / (1.0 - settings.friction_uncertainty)
    if preset == "ideal" and problem.sensing is None:
        # a perfect measurement needs nothing: planning alone does not import the loop
        return AutoMargins(uncertainty, 1.0, 1.0, uncertainty)
    from slipplan.tracking.sensing import PRESETS, sensor_figures

    figures = sensor_figures(preset, problem.sensing, tracking.control_period, problem.source)
    if figures is not None:
        base = PRESETS[preset]
        ratios = [getattr(figures, k) / base[k] for k in _NOISE_FIGURES if base[k] > 0]
        # the encoder's step (m per count) against the preset's
        step = figures.wheel_radius / figures.encoder_counts
        ratios.append(step / (base["wheel_radius"] / base["encoder_counts"]))
        allowance *= max(ratios) * figures.noise_scale
    sensing = 1.0 + allowance
    return AutoMargins(sensing * uncertainty, sensing, sensing, uncertainty)


def plan_margins(problem: Problem, settings: PlanSettings | None = None) -> tuple[float, float]:
    """The friction and tipping margins a plan of ``problem`` uses, numbers >= 1."""
    settings = problem.plan if settings is None else settings
    fm, tm = settings.friction_margin, settings.tipping_margin
    auto = None
    if fm == "auto" or tm == "auto" or (tm is None and fm == "auto"):
        auto = auto_margins(problem, settings)
    friction = auto.friction if fm == "auto" else float(fm)
    if tm is None:  # today's plans: a numeric friction margin leaves tipping alone
        tipping = auto.tipping if fm == "auto" else 1.0
    else:
        tipping = auto.tipping if tm == "auto" else float(tm)
    return friction, tipping


def with_tipping_margin(problem: Problem, margin: float) -> Problem:
    """``problem`` with every tipping limit ``g b / h`` divided by ``margin``.

    The objects' heights are multiplied by it (height enters the physics only through
    the tipping limit); the copy is what the planner imposes, not a file's values.
    """
    import copy

    if margin == 1.0 or not any(o.can_tip for o in problem.objects):
        return problem
    objects = []
    for o in problem.objects:
        if o.can_tip:
            o = copy.copy(o)  # a frozen dataclass: set the one field on the copy
            object.__setattr__(o, "height", o.height * margin)
        objects.append(o)
    return problem.replace(objects=tuple(objects))
