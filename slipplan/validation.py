"""One validation of a problem, the same for every command and the API.

A problem file is valid exactly when it plans: the loader checks every key and range,
and :func:`slipplan.plan` checks what only the course, the robot and the settings
together decide (a curvature jump with ``curvature_jump = "error"``, a jerk limit a
backend cannot impose, end speeds the constraints do not allow, a profile that does
not exist). :func:`validate` is that plan, made with the file's ``[plan]`` settings;
``slipplan check`` prints its verdict, and ``simulate`` and ``compare`` compare their
runs with the plan it returns, so that every command refuses exactly what ``plan``
refuses, with the same message and exit code.

A run starts at the file's ``[plan] v_start`` (default 0: from rest) and, on an open
course, ends at ``v_end`` (default 0: at rest); :func:`start_speed` and
:func:`end_speed` read them for the closed loop.
"""

from __future__ import annotations

from typing import Any

from slipplan.problem import Problem

__all__ = ["validate", "start_speed", "end_speed"]


def validate(problem: Problem, backend: str | None = None, **overrides: Any):
    """The plan ``slipplan plan`` makes of ``problem``: the verdict of every command.

    Parameters
    ----------
    problem : Problem
    backend : str, optional
        Default ``[plan] backend``.
    **overrides
        ``[plan]`` keys, as for :func:`slipplan.plan`.

    Returns
    -------
    Plan

    Raises
    ------
    ProblemError
        Bad input (exit 2 from the command line).
    InfeasibleError
        No profile keeps every object in place (exit 3).
    SolverError
        A solver failed (exit 4).
    """
    from slipplan.planning import plan

    return plan(problem, backend, **overrides)


def start_speed(problem: Problem) -> float:
    """The speed a run starts at, m/s: ``[plan] v_start`` (default 0, from rest)."""
    return float(problem.plan.v_start or 0.0)


def end_speed(problem: Problem) -> float:
    """The speed an open course's run ends at, m/s: ``[plan] v_end`` (default 0).

    A run that ends above rest is complete when its progress reaches the course's
    length; one that ends at rest when the robot rests near the end.
    """
    return float(problem.plan.v_end or 0.0)
