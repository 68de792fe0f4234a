"""Progress bars for work that takes more than a couple of seconds.

:func:`progress` wraps :mod:`tqdm` (``tqdm.auto``: a text bar on a terminal, a widget in
Jupyter). It shows nothing

- when the output is not a terminal and not a Jupyter kernel (a pipe, a log file, CI),
- until the work has run for :data:`PROGRESS_DELAY` seconds (short work stays quiet),
- when ``SLIPPLAN_PROGRESS=0`` is set (``SLIPPLAN_PROGRESS=1`` forces it on, to stderr).

In a Jupyter kernel without ``ipywidgets`` the text bar is used (``tqdm.auto`` would
warn there), on the cell's standard output (its standard error is for warnings). Elsewhere
the bar writes to standard error, so that data sent to standard output (``--csv -``)
stays clean. Sweeps (:func:`slipplan.sweep.sweep`), ``compare``, the batch
planner and fine planning grids use it; a study can too:

>>> from slipplan.progress import progress
>>> for case in progress(cases, desc="cases"):    # doctest: +SKIP
...     run(case)
"""

from __future__ import annotations

import contextvars
import importlib.util
import os
import sys
import threading
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import Any

__all__ = [
    "progress",
    "progress_enabled",
    "activity",
    "current_activity",
    "Activity",
    "PROGRESS_DELAY",
    "PROGRESS_ENV",
    "TICK_PERIOD",
]

#: Seconds of work before a bar appears.
PROGRESS_DELAY = 2.0
#: Environment variable: "0" hides every bar, "1" shows them even without a terminal.
PROGRESS_ENV = "SLIPPLAN_PROGRESS"
#: Seconds between two redraws of an :func:`activity` (its clock keeps running while a
#: solver works in one long call).
TICK_PERIOD = 0.5


def _in_jupyter() -> bool:
    shell = sys.modules.get("IPython")
    if shell is None:
        return False
    try:
        ip = shell.get_ipython()
    except Exception:  # pragma: no cover - an IPython without a shell
        return False
    return ip is not None and "IPKernelApp" in getattr(ip, "config", {})


def progress_enabled() -> bool:
    """Whether progress bars are shown here (see the module docstring)."""
    forced = os.environ.get(PROGRESS_ENV, "").strip()
    if forced in ("0", "1"):
        return forced == "1"
    stream = sys.stderr
    try:
        tty = bool(stream is not None and stream.isatty())
    except (AttributeError, ValueError):
        tty = False
    return tty or _in_jupyter()


def _bar_class():
    if _in_jupyter() and importlib.util.find_spec("ipywidgets") is None:
        from tqdm.std import tqdm
    else:
        from tqdm.auto import tqdm
    return tqdm


def progress(iterable: Iterable[Any] | None = None, *, total: int | None = None,
             desc: str = "", unit: str = "it", **kwargs: Any):
    """A progress bar over ``iterable`` (or with ``total`` steps and ``update()``).

    Parameters
    ----------
    iterable : iterable, optional
        What to iterate over.
    total : int, optional
        Number of steps (default ``len(iterable)`` when it has one).
    desc, unit : str
        The bar's label and the name of a step.
    **kwargs
        Passed to :class:`tqdm.tqdm`.

    Returns
    -------
    tqdm.tqdm
        Disabled (it shows nothing, but still iterates and counts) when
        :func:`progress_enabled` is false.
    """
    tqdm = _bar_class()
    # Standard error keeps a terminal's standard output clean for data (``--csv -``); in
    # Jupyter there is no such pipe, and its standard error is for warnings and errors.
    stream = sys.stdout if _in_jupyter() else sys.stderr
    options: dict[str, Any] = {"delay": PROGRESS_DELAY, "leave": False, "file": stream,
                               "dynamic_ncols": True}
    options.update(kwargs)
    return tqdm(iterable, total=total, desc=desc, unit=unit,
                disable=not progress_enabled(), **options)


class Activity:
    """A status line for one long piece of work made of steps (see :func:`activity`).

    :meth:`step` names the step under way; :meth:`count` reports progress inside it
    (``done`` of ``total`` units, for example TOPP-RA's stage LPs). A background thread
    redraws the line every :data:`TICK_PERIOD` seconds once :data:`PROGRESS_DELAY` has
    passed, so the elapsed time runs on while a solver works in one call.
    """

    def __init__(self, bar):
        self.bar = bar
        self._step = ""
        self._done = 0
        self._total: int | None = None
        self._start = time.monotonic()
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        if not bar.disable:
            self._thread = threading.Thread(target=self._tick, name="slipplan-progress",
                                            daemon=True)
            self._thread.start()

    @property
    def shown(self) -> bool:
        """Whether the line is drawn at all (reporting to a hidden one is wasted work)."""
        return not self.bar.disable

    def step(self, name: str, total: int | None = None) -> None:
        """Start the step ``name`` (with ``total`` units of work, if known)."""
        with self._lock:
            self._step, self._done, self._total = name, 0, total

    def count(self, done: int) -> None:
        """``done`` more units of the current step are finished."""
        self._done += done

    def text(self) -> str:
        """What the line says: the step and, when counted, how far it is."""
        with self._lock:
            if self._total:
                return f"{self._step} {min(self._done, self._total)}/{self._total}"
            return f"{self._step} {self._done}" if self._done else self._step

    def _tick(self) -> None:
        while not self._stop.wait(TICK_PERIOD):
            if time.monotonic() - self._start >= PROGRESS_DELAY:
                self.bar.set_postfix_str(self.text(), refresh=True)

    def close(self) -> None:
        """Stop the redraws and remove the line."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        self.bar.close()


class _Idle:
    """What :func:`current_activity` gives outside an activity: it ignores everything."""

    shown = False

    def step(self, name: str, total: int | None = None) -> None:
        pass

    def count(self, done: int) -> None:
        pass


_IDLE = _Idle()
_CURRENT: contextvars.ContextVar[Activity | None] = contextvars.ContextVar(
    "slipplan_activity", default=None)


@contextmanager
def activity(desc: str) -> Iterator[Activity]:
    """A status line ``desc: <elapsed>, <step>`` for one long piece of work.

    Quiet like :func:`progress` (no terminal, or shorter than :data:`PROGRESS_DELAY`).
    Code deeper down reports to it through :func:`current_activity`, without being
    handed it.
    """
    if not progress_enabled():  # nothing to draw: skip making a hidden bar (online use)
        yield _IDLE
        return
    bar = progress(total=None, desc=desc, unit="step",
                   bar_format="{desc}: {elapsed}{postfix}")
    act = Activity(bar)
    token = _CURRENT.set(act)
    try:
        yield act
    finally:
        _CURRENT.reset(token)
        act.close()


def current_activity() -> Activity | _Idle:
    """The :func:`activity` under way in this context, or one that ignores reports."""
    act = _CURRENT.get()
    return _IDLE if act is None else act
