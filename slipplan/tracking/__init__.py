"""Online tracking: the paper's guidance and limiter, the speed commands, a simulator.

- :mod:`.guidance` -- the arc guidance of Sec. 4 (target point D_t, circle, Eq. 21-22);
- :mod:`.limiter` -- the acceleration limiter of Sec. 5 (Eq. 25-29);
- :mod:`.controllers` -- the registry of speed commands (:data:`SPEED_COMMANDS`):
  ``plan`` (track the time-optimal plan), ``greedy`` (the paper's online method) and
  ``curvature`` (the pure-pursuit baseline);
- :mod:`.replan` -- the ``replan`` speed command: the plan made again in the loop;
- :mod:`.objects` -- stick-slip dynamics of the carried objects (Eq. 13-20);
- :mod:`.simulator` -- the closed loop: :func:`simulate` and :func:`compare`;
- :mod:`.run` -- the :class:`Run` result, its metrics and views, and :class:`RunList`;
- :mod:`.plotting` -- figures of runs (matplotlib imported on use).

>>> import slipplan
>>> problem = slipplan.load_problem("problems/paper_sine.toml")
>>> run = slipplan.simulate(problem, controller="greedy", limiter=False, stop_time=8.0)
>>> run.first_slip_time                                       # doctest: +SKIP
"""

from slipplan.tracking.controllers import SPEED_COMMANDS, SpeedCommand, TrackedPlans
from slipplan.tracking.objects import ObjectBank
from slipplan.tracking.replan import ReplanCommand
from slipplan.tracking.run import METRIC_KEYS, ObjectTrace, Run, RunList
from slipplan.tracking.simulator import Simulation, compare, simulate, tracked_plans

__all__ = [
    "METRIC_KEYS",
    "SPEED_COMMANDS",
    "ObjectBank",
    "ObjectTrace",
    "Run",
    "ReplanCommand",
    "RunList",
    "Simulation",
    "SpeedCommand",
    "TrackedPlans",
    "compare",
    "simulate",
    "tracked_plans",
]
