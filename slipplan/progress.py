"""Progress bars for work that takes more than a couple of seconds.

:func:`progress` wraps :mod:`tqdm` (``tqdm.auto``: a text bar on a terminal, a widget in
Jupyter). It shows nothing

- when the output is not a terminal and not a Jupyter kernel (a pipe, a log file, CI),
- until the work has run for :data:`PROGRESS_DELAY` seconds (short work stays quiet),
- when ``SLIPPLAN_PROGRESS=0`` is set (``SLIPPLAN_PROGRESS=1`` forces it on, to stderr).

In a Jupyter kernel without ``ipywidgets`` the text bar is used (``tqdm.auto`` would
warn there). The bar writes to standard error, so that data sent to standard output
(``--csv -``) stays clean. Sweeps (:func:`slipplan.sweep.sweep`), ``compare``, the batch
planner and fine planning grids use it; a study can too:

>>> from slipplan.progress import progress
>>> for case in progress(cases, desc="cases"):    # doctest: +SKIP
...     run(case)
"""

from __future__ import annotations

import importlib.util
import os
import sys
from collections.abc import Iterable
from typing import Any

__all__ = ["progress", "progress_enabled", "PROGRESS_DELAY", "PROGRESS_ENV"]

#: Seconds of work before a bar appears.
PROGRESS_DELAY = 2.0
#: Environment variable: "0" hides every bar, "1" shows them even without a terminal.
PROGRESS_ENV = "SLIPPLAN_PROGRESS"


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
    options: dict[str, Any] = {"delay": PROGRESS_DELAY, "leave": False, "file": sys.stderr,
                               "dynamic_ncols": True}
    options.update(kwargs)
    return tqdm(iterable, total=total, desc=desc, unit=unit,
                disable=not progress_enabled(), **options)
