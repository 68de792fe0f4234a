"""Parameter sweeps: many plans or simulations, run in parallel with joblib.

Every study that runs many cases (the sensitivity and comparison notebooks, the
headline script) goes through :func:`sweep`. It is a thin layer over
:class:`joblib.Parallel`, so it runs on local worker processes by default (joblib's
``loky`` backend, one worker per core) and on any other joblib backend when asked:

>>> with on_dask("tcp://scheduler:8786"):            # doctest: +SKIP
...     times = sweep(traversal_time, problems)         # runs on the Dask cluster

(:func:`on_dask` connects a ``dask.distributed.Client`` and selects joblib's ``dask``
backend; ``pip install "slipplan[dask]"``.) The function and its cases must be
picklable; problems and plans are.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["sweep", "on_dask", "default_jobs", "traversal_time", "run_metrics"]

#: Environment variable that caps the number of workers (e.g. on a shared CI machine).
JOBS_ENV = "SLIPPLAN_JOBS"
#: The start of loky's message when it replaces a worker (see :func:`sweep`).
LOKY_RESTART_WARNING = "A worker stopped while some jobs were given to the executor"
#: Seconds to wait for a Dask scheduler to answer.
DASK_CONNECT_TIMEOUT = 10.0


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
    desc: str = "sweep",
    **parallel_kwargs: Any,
) -> list[Any]:
    """Evaluate ``func(case)`` for every case, in parallel; results in the cases' order.

    A progress bar (:func:`slipplan.progress.progress`) counts the finished cases when
    the sweep runs longer than a couple of seconds on a terminal or in Jupyter.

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
        active one, which is ``loky`` unless a ``joblib.parallel_config`` (or
        :func:`on_dask`) says otherwise.
    desc : str
        Label of the progress bar.
    **parallel_kwargs
        Passed to :class:`joblib.Parallel` (``verbose``, ``batch_size``, ...).

    Returns
    -------
    list
        ``[func(case) for case in cases]``.
    """
    from joblib import Parallel, delayed

    from slipplan.progress import progress

    cases = list(cases)
    jobs = default_jobs() if n_jobs is None else n_jobs
    out: list[Any] = []
    with progress(total=len(cases), desc=desc, unit="case") as bar:
        if jobs == 1 or len(cases) <= 1:
            for case in cases:
                out.append(func(case))
                bar.update()
            return out
        parallel = Parallel(n_jobs=jobs, backend=backend, return_as="generator",
                            **parallel_kwargs)
        with warnings.catch_warnings():
            # loky replaces a worker whose memory grew by 300 MB since its first task and
            # warns that "a worker stopped while some jobs were given to the executor".
            # Here that growth is by design, not a leak: a worker keeps the CasADi solvers
            # it built (cached per problem structure) and the heap their set-up needed (a
            # multi-object problem's solver takes about 300 MB to build). The replacement
            # is harmless (no task is lost, a new worker takes over), so the warning is
            # noise for the user of a sweep; it is silenced for the sweep only.
            warnings.filterwarnings("ignore", message=LOKY_RESTART_WARNING,
                                    category=UserWarning)
            for result in parallel(delayed(func)(c) for c in cases):
                out.append(result)
                bar.update()
    return out


@contextmanager
def on_dask(address: str | Any) -> Iterator[Any]:
    """Run the sweeps (and batches) inside the ``with`` block on a Dask cluster.

    Parameters
    ----------
    address : str or dask.distributed.Client
        The scheduler's address (``"tcp://host:8786"``), or a ``Client`` to use.

    Yields
    ------
    dask.distributed.Client

    Raises
    ------
    ProblemError
        When ``dask.distributed`` is not installed (``pip install "slipplan[dask]"``) or
        the scheduler cannot be reached.
    """
    import joblib

    from slipplan.errors import ProblemError

    try:
        from dask.distributed import Client
    except ImportError:
        raise ProblemError(
            "needs dask.distributed: pip install 'slipplan[dask]'", key="dask"
        ) from None
    own = not isinstance(address, Client)
    if own:
        try:
            client = Client(address, timeout=DASK_CONNECT_TIMEOUT)
        except (OSError, TimeoutError) as err:
            raise ProblemError(f"cannot reach the Dask scheduler {address!r}: {err}",
                               key="dask") from None
    else:
        client = address
    try:
        with joblib.parallel_config(backend="dask"):
            yield client
    finally:
        if own:
            client.close()


def traversal_time(problem, backend: str | None = None) -> float:
    """Traversal time of the plan of ``problem``, s; ``nan`` when it is infeasible.

    A ready-made sweep function: ``sweep(traversal_time, problems)``. ``backend``:
    default the problem's ``[plan] backend``, else the registry's default (native), as
    :func:`slipplan.plan` and ``slipplan plan``.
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
