"""Batch planning: many problem files (a fleet's routes times its loads) in one run.

:func:`batch` plans every file, on local worker processes or a Dask cluster
(:func:`slipplan.sweep.sweep`, :func:`slipplan.sweep.on_dask`), and writes into one
directory

- ``<stem>.csv``: the profile of each problem that was planned (the plan's CSV, or
  with ``dt`` the time-sampled one of ``slipplan plan --dt``);
- ``summary.csv``: one row per problem, in the order given (:data:`SUMMARY_COLUMNS`).

A bad file (it cannot be read, or a key is wrong), an infeasible problem or a solver
failure does not stop the batch: it is reported in its row (``status``, ``error``) and
the other problems are planned. Each file is read once, here, and its bytes are sent to
the workers, so a cluster's workers need no shared file system. The outputs are
written together at the end, all or nothing (:mod:`slipplan.outputs`).
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from slipplan.errors import InfeasibleError, ProblemError, SolverError
from slipplan.outputs import text_writer, write_all
from slipplan.overrides import OVERRIDE
from slipplan.provenance import VERSION, sha256_of

__all__ = [
    "batch",
    "plan_bytes",
    "problem_files",
    "BatchItem",
    "BatchResult",
    "SUMMARY_COLUMNS",
    "STATUSES",
    "SUMMARY_NAME",
]

#: The outcomes of one problem.
STATUSES = ("planned", "infeasible", "bad_input", "solver_failed")
#: The summary file's name in the output directory.
SUMMARY_NAME = "summary.csv"
#: Columns of the summary CSV, in order (units in the names).
SUMMARY_COLUMNS = (
    "problem",                     # the file, as given
    "name",                        # the problem's name (or its file's stem)
    "status",                      # one of STATUSES
    "traversal_time_s",
    "peak_friction_utilisation",   # nominal mu, largest over objects and grid
    "margin_achieved",             # 1 / peak_friction_utilisation
    "rotation_margin_achieved",    # 1 / peak rotational-slip utilisation (empty: unchecked)
    "tipping_margin_achieved",     # 1 / peak tipping utilisation (empty: unchecked)
    "friction_margin",             # planned with: the file's, or the override's ...
    "friction_margin_source",      # ... "command line"/"override", "file" or "default"
    "load_limited_share",          # share of the traversal time a load constraint binds
    "most_binding",                # the constraint that binds longest ...
    "most_binding_share",          # ... and its share of the traversal time
    "points",
    "backend",
    "solve_time_s",
    "profile",                     # the profile's file name in the output directory
    "input_sha256",
    "slipplan_version",
    "error",                       # the one-line message when not planned
)


@dataclass(frozen=True)
class BatchItem:
    """The outcome of one problem of a batch (one summary row).

    Attributes
    ----------
    problem : str
        The file, as given.
    status : str
        One of :data:`STATUSES`.
    error : str or None
        The message of the error (not planned).
    record : dict
        The plan's figures for the summary (planned), else empty.
    profile_text : str or None
        The profile's CSV text (planned).
    input_sha256 : str or None
        Digest of the file's bytes (when it could be read).
    """

    problem: str
    status: str
    error: str | None = None
    record: dict[str, Any] = field(default_factory=dict)
    profile_text: str | None = field(default=None, repr=False)
    input_sha256: str | None = None


def problem_files(paths: Iterable[str | Path]) -> list[str]:
    """The problem files named by ``paths``: a directory stands for its ``*.toml`` files
    (sorted), anything else for itself (a missing file is reported by the batch).

    Raises
    ------
    ProblemError
        For a directory without ``*.toml`` files, or no path at all.
    """
    out: list[str] = []
    for p in paths:
        path = Path(p)
        if path.is_dir():
            found = sorted(str(f) for f in path.glob("*.toml") if f.is_file())
            if not found:
                raise ProblemError(f"the directory {str(path)!r} has no *.toml file",
                                   key="problems")
            out.extend(found)
        else:
            out.append(str(p))
    if not out:
        raise ProblemError("no problem file given", key="problems")
    return out


def plan_bytes(case: tuple[str, bytes | None, str | None, str | None, dict, float | None]
               ) -> BatchItem:
    """Plan one problem file from its bytes: the function each worker runs.

    ``case = (path, raw, read_error, backend, overrides, dt)``: ``raw`` the file's bytes,
    or ``read_error`` the message of why it could not be read; ``backend`` and
    ``overrides`` as for :func:`slipplan.plan`; ``dt`` (s) samples the profile in time.
    """
    from slipplan.planning import plan
    from slipplan.problem import problem_from_bytes
    from slipplan.robot import Robot
    from slipplan.settings import specs

    path, raw, read_error, backend, overrides, dt = case
    if raw is None:
        return BatchItem(problem=path, status="bad_input", error=read_error)
    digest = sha256_of(raw)
    try:
        problem = problem_from_bytes(raw, path)
        robot = {k: v for k, v in overrides.items() if k in specs(Robot)}
        if robot:  # [robot] keys (max_jerk, ...) replace the file's, as in `plan`
            problem = problem.with_robot(**robot)
        result = plan(problem, backend,
                      **{k: v for k, v in overrides.items() if k not in robot})
        profile = (result.csv_text() if dt is None else
                   result.sample_uniform(dt).csv_text())
    except ProblemError as err:
        return BatchItem(problem=path, status="bad_input", error=str(err), input_sha256=digest)
    except InfeasibleError as err:
        return BatchItem(problem=path, status="infeasible", error=f"{path}: {err}",
                         input_sha256=digest)
    except SolverError as err:
        return BatchItem(problem=path, status="solver_failed", error=f"{path}: {err}",
                         input_sha256=digest)
    shares = result.binding_share()
    bound = {k: v for k, v in shares.items() if k != "none"}
    most = max(bound, key=bound.get) if bound else "none"
    record = {
        "name": problem.label,
        "traversal_time_s": result.traversal_time,
        "peak_friction_utilisation": result.max_friction_utilisation,
        "margin_achieved": result.margin_achieved,
        "rotation_margin_achieved": result.margins_achieved["rotation"],
        "tipping_margin_achieved": result.margins_achieved["tipping"],
        "friction_margin": result.friction_margin,
        "friction_margin_source": result.setting_sources.get("friction_margin"),
        "load_limited_share": result.load_limited_share,
        "most_binding": most,
        "most_binding_share": shares.get(most, 0.0),
        "points": result.n_points,
        "backend": result.backend,
        "solve_time_s": result.solve_time,
    }
    return BatchItem(problem=path, status="planned", record=record, profile_text=profile,
                     input_sha256=digest)


@dataclass(frozen=True)
class BatchResult:
    """What :func:`batch` did.

    Attributes
    ----------
    items : tuple of BatchItem
        One per problem, in the order given.
    out_dir : Path
        Where the profiles and the summary were written.
    profiles : dict of str to str
        Problem file -> the profile's file name in ``out_dir`` (planned problems).
    """

    items: tuple[BatchItem, ...]
    out_dir: Path
    profiles: dict[str, str]

    def count(self, status: str) -> int:
        """How many problems ended with ``status`` (:data:`STATUSES`)."""
        return sum(1 for it in self.items if it.status == status)

    @property
    def summary_path(self) -> Path:
        """The summary CSV."""
        return self.out_dir / SUMMARY_NAME

    def rows(self) -> list[dict[str, Any]]:
        """The summary rows (:data:`SUMMARY_COLUMNS`), numbers as numbers."""
        out = []
        for it in self.items:
            row = {c: None for c in SUMMARY_COLUMNS}
            row.update(it.record)
            row.update(problem=it.problem, status=it.status, error=it.error,
                       profile=self.profiles.get(it.problem),
                       input_sha256=it.input_sha256, slipplan_version=VERSION)
            out.append(row)
        return out

    def summary_text(self) -> str:
        """The summary CSV as text (empty cells for what does not apply)."""
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(SUMMARY_COLUMNS)
        for row in self.rows():
            writer.writerow(["" if row[c] is None else _cell(row[c]) for c in SUMMARY_COLUMNS])
        return buf.getvalue()


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return "inf" if math.isinf(value) else f"{value:.9g}"
    return str(value)


def _read(path: str) -> tuple[bytes | None, str | None]:
    """The file's bytes, or the one-line message of why it cannot be read."""
    try:
        with open(path, "rb") as fh:
            return fh.read(), None
    except FileNotFoundError:
        return None, str(ProblemError("no such file", path))
    except IsADirectoryError:
        return None, str(ProblemError("is a directory, not a problem file", path))
    except OSError as err:
        return None, str(ProblemError(f"cannot read file ({err.strerror})", path))


def _profile_names(files: Sequence[str]) -> dict[str, str]:
    """``<stem>.csv`` for each file; two files of one stem are refused (they would
    overwrite each other's profile)."""
    names: dict[str, str] = {}
    seen: dict[str, str] = {}
    for f in files:
        name = f"{Path(f).stem}.csv"
        if name == SUMMARY_NAME:
            name = f"{Path(f).stem}_profile.csv"
        if name in seen and seen[name] != f:
            raise ProblemError(
                f"{seen[name]!r} and {f!r} would both write the profile {name!r}: rename "
                "one of them", key="problems")
        seen[name] = f
        names[f] = name
    return names


def batch(
    problems: Iterable[str | Path],
    out_dir: str | Path,
    backend: str | None = None,
    *,
    n_jobs: int | None = None,
    dask: Any = None,
    dt: float | None = None,
    override_label: str = OVERRIDE,
    **overrides: Any,
) -> BatchResult:
    """Plan many problem files and write one profile each plus a summary CSV.

    Parameters
    ----------
    problems : iterable of str or Path
        Problem files; a directory stands for its ``*.toml`` files. A file named twice
        is planned once.
    out_dir : str or Path
        Output directory (created if missing).
    backend : str, optional
        Planner backend for every problem (default: each file's ``[plan] backend``).
    n_jobs : int, optional
        Local worker processes (default :func:`slipplan.sweep.default_jobs`); ignored
        on a Dask cluster.
    dask : str or dask.distributed.Client, optional
        Plan on this Dask cluster (scheduler address or client) instead of locally.
    dt : float, optional
        Write the profiles sampled every ``dt`` seconds (as ``slipplan plan --dt``).
    override_label : str
        How the summary names the source of an override (``friction_margin_source``):
        ``"override"``, or ``"command line"`` from the CLI.
    **overrides
        ``[plan]`` keys (or backend options) applied to every problem, as for
        :func:`slipplan.plan`, and ``[robot]`` keys (``max_jerk``, ``max_wheel_jerk``,
        ...): each replaces the file's value (a ``friction_margin``
        of 1.2 plans a file of 1.25 with 1.2), the rule of every command
        (:mod:`slipplan.overrides`); the summary says which value each used and where
        it came from.

    Returns
    -------
    BatchResult

    Raises
    ------
    ProblemError
        Before any planning, for a directory without problem files, two files that
        would write the same profile, or an output directory that cannot be made; and
        when the outputs cannot be written. A bad problem file is not an exception: it
        is reported in its row.
    """
    from slipplan.sweep import on_dask, sweep

    files = list(dict.fromkeys(problem_files(problems)))
    names = _profile_names(files)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ProblemError(f"{str(out)!r} exists and is not a directory", key="out")
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as err:
        raise ProblemError(f"cannot make the directory {str(out)!r}: {err.strerror}",
                           key="out") from None
    if dt is not None:
        _check_dt(dt)
    cases = [(f, *_read(f), backend, dict(overrides), dt) for f in files]
    if dask is not None:
        with on_dask(dask):
            items = sweep(plan_bytes, cases, desc="batch")
    else:
        items = sweep(plan_bytes, cases, n_jobs=n_jobs, desc="batch")
    for it in items:
        if it.record and it.record.get("friction_margin_source") == OVERRIDE:
            it.record["friction_margin_source"] = override_label
    profiles = {it.problem: names[it.problem] for it in items if it.status == "planned"}
    result = BatchResult(items=tuple(items), out_dir=out, profiles=profiles)
    outputs = [(out / profiles[it.problem], text_writer(it.profile_text or "")) for it in items
               if it.status == "planned"]
    outputs.append((result.summary_path, text_writer(result.summary_text())))
    write_all(outputs)
    return result


def _check_dt(dt: float) -> None:
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not (
        math.isfinite(dt) and dt > 0
    ):
        raise ProblemError(f"must be a positive number of seconds, got {dt!r}", key="dt")
