"""Parameter sweeps: many plans or simulations, run in parallel with joblib.

Every study that runs many cases (the sensitivity and comparison notebooks, the
headline script) goes through :func:`sweep`. It is a thin layer over
:class:`joblib.Parallel`, so it runs on local worker processes by default (joblib's
``loky`` backend, one worker per core) and on any other joblib backend when asked:

>>> import joblib
>>> with joblib.parallel_config(backend="dask"):      # doctest: +SKIP
...     times = sweep(traversal_time, problems)         # runs on the Dask cluster

(``dask.distributed`` registers its joblib backend once a ``Client`` exists.) The
function and its cases must be picklable; problems and plans are.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from typing import Any

__all__ = ["sweep", "default_jobs", "traversal_time", "run_metrics"]

#: Environment variable that caps the number of workers (e.g. on a shared CI machine).
JOBS_ENV = "SLIPPLAN_JOBS"


def default_jobs() -> int:
    """Workers for a sweep: ``$SLIPPLAN_JOBS`` if set, else every core (joblib's -1)."""
    value = os.environ.get(JOBS_ENV)
    if value is None:
        return -1
    try:
        jobs = int(value)
    except ValueError:
        raise ValueError(f"{JOBS_ENV} must be an integer, got {value!r}") from None
    if jobs == 0:
        raise ValueError(f"{JOBS_ENV} must not be 0")
    return jobs


def sweep(
    func: Callable[[Any], Any],
    cases: Iterable[Any],
    *,
    n_jobs: int | None = None,
    backend: str | None = None,
    **parallel_kwargs: Any,
) -> list[Any]:
    """Evaluate ``func(case)`` for every case, in parallel; results in the cases' order.

    Parameters
    ----------
    func : callable
        A picklable function of one argument (a module-level function, or one defined
        in a notebook: joblib pickles those with cloudpickle).
    cases : iterable
        The arguments, for example problems made with ``Problem.replace``.
    n_jobs : int, optional
        Number of workers; default :func:`default_jobs`. 1 runs in this process.
    backend : str, optional
        A joblib backend name (``"loky"``, ``"threading"``, ``"dask"``, ...). Default: the
        active one, which is ``loky`` unless a ``joblib.parallel_config`` says otherwise.
    **parallel_kwargs
        Passed to :class:`joblib.Parallel` (``verbose``, ``batch_size``, ...).

    Returns
    -------
    list
        ``[func(case) for case in cases]``.
    """
    from joblib import Parallel, delayed

    cases = list(cases)
    jobs = default_jobs() if n_jobs is None else n_jobs
    if jobs == 1 or len(cases) <= 1:
        return [func(c) for c in cases]
    parallel = Parallel(n_jobs=jobs, backend=backend, **parallel_kwargs)
    return list(parallel(delayed(func)(c) for c in cases))


def traversal_time(problem, backend: str = "toppra") -> float:
    """Traversal time of the plan of ``problem``, s; ``nan`` when it is infeasible.

    A ready-made sweep function: ``sweep(traversal_time, problems)``.
    """
    from slipplan.errors import InfeasibleError
    from slipplan.planning import plan

    try:
        return plan(problem, backend).traversal_time
    except InfeasibleError:
        return float("nan")


def run_metrics(case: tuple) -> dict:
    """Metrics of one simulation: ``case = (problem, controller, options)``.

    A ready-made sweep function for closed-loop studies:
    ``sweep(run_metrics, [(problem, "greedy", {"greedy_accel": a}) for a in accels])``.
    """
    from slipplan.tracking import simulate

    problem, controller, options = case
    return simulate(problem, controller=controller, **options).metrics()
