"""The planner backends' common interface and their registry.

A backend is a class registered in :data:`BACKENDS` with

- ``name``: what ``plan(..., backend=name)``, ``[plan] backend`` and the command line's
  ``--backend`` call it (the command line reads its choices from the registry);
- ``Options``: a :class:`~slipplan.settings.Settings` type of its own options, read
  from the problem file's ``[plan.<name>]`` table and accepted as keyword overrides by
  :func:`slipplan.plan` (only by this backend);
- ``diagnoses_infeasibility``: whether its :class:`~slipplan.errors.InfeasibleError`
  says where along the course and which constraint; :func:`slipplan.plan` asks such a
  backend to locate the cause when another one only reports "infeasible";
- ``exact``: whether it solves the discretised problem exactly (no inner
  approximation of the friction circles);
- ``rate_constraints``: whether it imposes the constraints between stages
  (:class:`~slipplan.slipmodel.RateConstraints`: the jerk limits); :func:`slipplan.plan`
  refuses a problem with such constraints on a backend that does not, rather than
  ignoring them;
- :meth:`Backend.solve`: the discretised problem in, a :class:`Solution` out.

Every backend solves the same discretisation (:mod:`.discretisation`), and every
solution is checked against every constraint before a plan is returned
(:func:`slipplan.planning.result.build_plan`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from slipplan.registry import Registry
from slipplan.settings import Settings

if TYPE_CHECKING:  # pragma: no cover
    from slipplan.planning.discretisation import Discretisation
    from slipplan.planning.result import Plan

__all__ = ["Backend", "BACKENDS", "NoOptions", "Solution"]


@dataclass(frozen=True)
class NoOptions(Settings):
    """The options of a backend that has none."""


@dataclass(frozen=True)
class Solution:
    """What a backend returns.

    Attributes
    ----------
    v2 : ndarray, shape (N+1,)
        Squared speeds at the grid points, (m/s)^2. The stage accelerations follow from
        them (``u_i = (v2_{i+1} - v2_i) / (2 Delta_i)``).
    build_time : float
        Wall time spent setting the solver up (constraint arrays, solver objects), s.
    solve_time : float
        Wall time spent in the solver itself, s.
    timings : mapping of str to float
        A finer breakdown of ``build_time + solve_time``, s, by step.
    status : str
        ``"optimal"``, or ``"acceptable"`` when the solver stopped at its acceptable
        (looser) tolerance.
    iterations : int or None
        Solver iterations, where the backend iterates.
    periodic_v2 : float or None
        Squared seam speed of a periodic lap, (m/s)^2.
    warm_data : object
        What this backend can warm-start a later solve from (opaque to the caller).
    """

    v2: np.ndarray
    build_time: float
    solve_time: float
    timings: Mapping[str, float] = field(default_factory=dict)
    status: str = "optimal"
    iterations: int | None = None
    periodic_v2: float | None = None
    warm_data: Any = field(default=None, repr=False)


class Backend:
    """Base class of the planner backends (see the module docstring)."""

    name: ClassVar[str] = ""
    Options: ClassVar[type[Settings]] = NoOptions
    diagnoses_infeasibility: ClassVar[bool] = False
    exact: ClassVar[bool] = True
    rate_constraints: ClassVar[bool] = False

    def solve(
        self,
        disc: Discretisation,
        *,
        v2_start: float,
        v2_end: float,
        periodic: bool,
        options: Settings,
        warm_start: Plan | None = None,
    ) -> Solution:
        """Solve the discretised problem.

        Parameters
        ----------
        disc : Discretisation
        v2_start, v2_end : float
            Squared speeds at the ends, (m/s)^2 (ignored when ``periodic``).
        periodic : bool
            Find the fastest lap with equal speed at both ends (closed course).
        options : Settings
            An instance of this backend's ``Options``.
        warm_start : Plan, optional
            A previous plan of a similar problem; a backend that cannot use it ignores it.

        Raises
        ------
        InfeasibleError
            When no profile satisfies every constraint.
        SolverError
            When the solver fails on a problem it has not shown infeasible.
        """
        raise NotImplementedError


#: The bundled backends in the order the command line lists them; the first that
#: imposes every constraint of a problem is the default: native (exact, fastest), then
#: TOPP-RA, then CasADi (native and CasADi impose constraints between stages: jerk limits).
BUILTIN_ORDER = ("native", "toppra", "casadi")


def _load_builtin() -> None:
    """Import the bundled backends, which register themselves."""
    import slipplan.planning.native_backend  # noqa: F401, I001
    import slipplan.planning.toppra_backend  # noqa: F401
    import slipplan.planning.casadi_backend  # noqa: F401


#: Backend name -> backend class: the bundled ones in the order of :data:`BUILTIN_ORDER`
#: (the first that imposes every constraint of a problem is its default), then others
#: in registration order.
BACKENDS: Registry[type[Backend]] = Registry(
    "backend", "plan.backend", loader=_load_builtin, first=BUILTIN_ORDER
)
