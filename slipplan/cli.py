"""The ``slipplan`` command line.

Exit codes: 0 ok, 1 internal error, 2 bad input, 3 infeasible problem, 4 solver failure,
5 load lost (``simulate`` or ``compare``: a run lost an object; its outputs are written
and its summary says which and why). Every error is one line on stderr, without a
traceback, and no output file is written unless the whole command succeeded.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence

from slipplan.errors import (
    InfeasibleError,
    ProblemError,
    SlipplanError,
    SolverError,
    printable,
)
from slipplan.outputs import text_writer, write_all
from slipplan.overrides import COMMAND_LINE
from slipplan.provenance import VERSION
from slipplan.settings import add_arguments, overrides_from_args, specs

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_INFEASIBLE = 3
EXIT_SOLVER = 4
#: An outcome, not an error: a simulated run lost load (an object fell off the tray or
#: slid further than [tracking] max_slip_distance). Given after every output is written.
EXIT_LOAD_LOST = 5


def _outcome(runs) -> int:
    """:data:`EXIT_LOAD_LOST` if any of ``runs`` lost an object, else :data:`EXIT_OK`."""
    lost = any(o.lost for run in runs for o in run.objects)
    return EXIT_LOAD_LOST if lost else EXIT_OK


class _UsageError(Exception):
    """A command-line usage error (argparse would otherwise print two lines)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # noqa: D401 - argparse API
        raise _UsageError(f"{self.prog}: {message}")


def _cmd_check(args: argparse.Namespace) -> int:
    from slipplan.problem import load_problem
    from slipplan.validation import validate

    problem = load_problem(args.problem)
    # the one validation (slipplan.validation): what `plan` refuses, check refuses too,
    # with the same message and exit code
    result = validate(problem)
    print(f"ok: {problem.summary()}; plans in {result.traversal_time:.4f} s "
          f"({result.backend})")
    return EXIT_OK


#: An output path that means standard output (``--csv -``, ``--json -``).
STDOUT = "-"
#: The outputs that may go to standard output (text); ``--plot`` needs a file.
_STDOUT_FLAGS = ("--csv", "--json", "--plan-csv")


def _check_output(path: str | None, flag: str) -> None:
    """Refuse an output path whose directory does not exist, before any work is done."""
    if path is None or path == STDOUT:
        return
    import os

    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise ProblemError(f"the directory {parent!r} does not exist", key=flag)
    if os.path.isdir(path):
        raise ProblemError(f"{path!r} is a directory", key=flag)


def _same_file(a: str, b: str) -> bool:
    import os

    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)  # hard links, case-insensitive file systems
    except OSError:
        return False


def _check_outputs(args: argparse.Namespace, flags: Sequence[str]) -> None:
    """``_check_output`` for every given output flag; no file named twice, ``-`` (standard
    output) only for text outputs and only once."""
    seen: list[tuple[str, str]] = []
    for flag in flags:
        path = getattr(args, flag.lstrip("-").replace("-", "_"))
        if path is None:
            continue
        if path == STDOUT and flag not in _STDOUT_FLAGS:
            raise ProblemError("standard output ('-') takes only text: give a file name",
                               key=flag)
        _check_output(path, flag)
        for other_flag, other in seen:
            if (path == STDOUT) != (other == STDOUT):
                continue
            if path == STDOUT or _same_file(path, other):
                where = "standard output" if path == STDOUT else repr(path)
                raise ProblemError(f"{where} is also the {other_flag} output: give each "
                                   "output its own path", key=flag)
        seen.append((flag, path))


def _emit(outputs: list, summary: str) -> int:
    """Write every output, then print the summary and what was written.

    ``outputs`` are ``(path, payload)`` pairs, the payload a text or a figure. Files are
    written all or nothing (:func:`slipplan.outputs.write_all`), then the text for
    standard output (path ``-``) is printed. When an output goes to standard output, the
    summary and the list of files go to standard error, so that standard output holds
    only the data.
    """
    files = [(p, _figure_writer(x) if not isinstance(x, str) else text_writer(x))
             for p, x in outputs if p != STDOUT]
    piped = [x for p, x in outputs if p == STDOUT]
    write_all(files)
    for text in piped:
        sys.stdout.write(text)
        sys.stdout.flush()
    report = sys.stderr if piped else sys.stdout
    print(summary, file=report)
    for path, _ in files:
        print(f"wrote {path}", file=report)
    return EXIT_OK


def _figure_writer(fig):
    def writer(tmp: str) -> None:
        import matplotlib.pyplot as plt

        try:
            fig.savefig(tmp, dpi=110, format="png")
        finally:
            plt.close(fig)

    return writer


def _cmd_plan(args: argparse.Namespace) -> int:
    from slipplan.planning import plan
    from slipplan.problem import PlanSettings, load_problem
    from slipplan.robot import Robot

    _check_outputs(args, ("--csv", "--json", "--plot"))
    if args.dt is not None and not args.csv:
        raise ProblemError("samples the CSV in time: give --csv too", key="--dt")
    problem = load_problem(args.problem)
    robot = overrides_from_args(args, Robot, _ROBOT)
    if robot:
        problem = problem.with_robot(**robot)
    overrides = overrides_from_args(args, PlanSettings, _PLAN)
    given = dict(overrides)
    result = plan(problem, overrides.pop("backend", None), **overrides)
    outputs = _outputs(args, result)
    if args.dt is not None and args.csv:
        outputs[0] = (args.csv, result.sample_uniform(args.dt).csv_text())
    if args.json:
        # the command line's [plan] options too, so that the JSON says how it was planned,
        # and every effective setting with its source (slipplan.overrides)
        record = {**result.record(), "options": given,
                  "settings": result.settings_record(COMMAND_LINE)}
        outputs = [(p, json.dumps(record, indent=2, allow_nan=False) + "\n")
                   if p == args.json else (p, x) for p, x in outputs]
    return _emit(outputs, result.summary(COMMAND_LINE))


def _outputs(args: argparse.Namespace, result) -> list:
    """The asked-for outputs of a plan or a run: (path, text or figure), nothing written.

    ``--csv`` and ``--json`` take the result's ``csv_text()`` and ``json_text()``,
    ``--plot`` its ``plot()``; ``--csv`` comes first.
    """
    outputs: list = []
    for flag, make in (("csv", "csv_text"), ("json", "json_text")):
        path = getattr(args, flag, None)
        if path:
            outputs.append((path, getattr(result, make)()))
    if getattr(args, "plot", None):
        outputs.append((args.plot, result.plot()))
    return outputs


def _checked_number(convert, what: str, ok, rule: str):
    """An argparse type: ``convert(text)`` (else "expected <what>"), then ``ok(value)``
    (else "<rule>")."""

    def parse(text: str):
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not ok(value):
            raise argparse.ArgumentTypeError(f"{rule}, got {text!r}")
        return value

    return parse


#: ``--dt``: a positive, finite number of seconds.
_time_step = _checked_number(float, "a number of seconds",
                             lambda v: math.isfinite(v) and v > 0,
                             "must be a positive number of seconds")
#: ``--jobs``: a worker count (negative: all cores but |N| - 1, as joblib counts).
_jobs = _checked_number(int, "an integer", lambda v: v != 0, "must not be 0")


def _cmd_simulate(args: argparse.Namespace) -> int:
    from slipplan.problem import TrackingSettings, load_problem
    from slipplan.tracking import simulate, tracked_plans
    from slipplan.tracking.tracked_plan import tracked_plan_csv

    _check_outputs(args, ("--csv", "--plot", "--json", "--plan-csv"))
    problem = load_problem(args.problem)
    overrides = overrides_from_args(args, TrackingSettings, _TRACKING)
    controller = overrides.pop("controller", None)
    plans = None
    if args.plan_csv:
        name = problem.tracking.controller if controller is None else controller
        if name not in ("plan", "replan"):
            raise ProblemError(
                f"only the plan and replan controllers track a plan, this run uses {name!r}",
                key="--plan-csv",
            )
        plans = tracked_plans(problem.with_tracking(**overrides))
    run = simulate(problem, controller, plans=plans, **overrides)
    outputs = _outputs(args, run)
    if args.plan_csv:
        outputs.insert(1 if args.csv else 0, (args.plan_csv, tracked_plan_csv(plans)))
    _emit(outputs, run.summary())
    return _outcome([run])


def _cmd_compare(args: argparse.Namespace) -> int:
    from slipplan.problem import TrackingSettings, load_problem
    from slipplan.tracking import compare

    _check_outputs(args, ("--json",))
    problem = load_problem(args.problem)
    runs = compare(problem, controllers=args.controllers,
                   **overrides_from_args(args, TrackingSettings, _TRACKING))
    _emit(_outputs(args, runs), runs.table())
    return _outcome(runs)


def _compared_by_default() -> list[str]:
    from slipplan.tracking.controllers import SPEED_COMMANDS

    return [c for c in SPEED_COMMANDS if SPEED_COMMANDS[c].compared_by_default]


def _controller_list(text: str) -> tuple[str, ...]:
    """``compare --controllers``: names of the registry, comma-separated, none twice."""
    from slipplan.tracking.controllers import SPEED_COMMANDS

    names = tuple(n.strip() for n in text.split(","))
    known = list(SPEED_COMMANDS)
    for n in names:
        if n not in known:
            raise argparse.ArgumentTypeError(
                f"unknown controller {n!r} (known: {', '.join(known)}), got {text!r}")
    if len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"a controller is named twice, got {text!r}")
    return names


#: ``--time-scale``: a positive, finite factor.
_time_scale = _checked_number(float, "a number", lambda v: math.isfinite(v) and v > 0,
                              "must be a positive number")


def _cmd_verify(args: argparse.Namespace) -> int:
    from slipplan.physics.verify import require_mujoco

    _check_outputs(args, ("--json", "--plot"))
    require_mujoco()  # before any work: says how to install it
    from slipplan.physics import read_csv, verify
    from slipplan.problem import load_problem

    problem = load_problem(args.problem)
    if args.plan_csv or args.run_csv:
        kind, path = ("plan", args.plan_csv) if args.plan_csv else ("run", args.run_csv)
        motion = read_csv(path, kind, problem, args.time_scale)
        if kind == "run":  # the friction the run simulated ([tracking] friction_scale)
            problem = problem.with_friction_scale(problem.tracking.friction_scale)
        result = verify(motion, problem)
    else:
        from slipplan.planning import plan

        result = verify(plan(problem), time_scale=args.time_scale)
    return _emit(_outputs(args, result), result.summary())


#: Exit code of a batch for each problem's status; the batch exits with the first one
#: of this order that occurred (bad input before solver failures before infeasible).
BATCH_EXIT = (("bad_input", EXIT_BAD_INPUT), ("solver_failed", EXIT_SOLVER),
              ("infeasible", EXIT_INFEASIBLE))
#: How each status is reported (one line per problem; failures on stderr).
_BATCH_PREFIX = {"bad_input": "error", "solver_failed": "solver failed",
                 "infeasible": "infeasible"}


def _cmd_batch(args: argparse.Namespace) -> int:
    from slipplan.batch import batch
    from slipplan.problem import PlanSettings
    from slipplan.robot import Robot

    overrides = overrides_from_args(args, PlanSettings, _PLAN)
    overrides.update(overrides_from_args(args, Robot, _ROBOT))  # --max-jerk, as in plan
    backend = overrides.pop("backend", None)
    result = batch(args.problems, args.out, backend, n_jobs=args.jobs, dask=args.dask,
                   dt=args.dt, override_label=COMMAND_LINE, **overrides)
    for item in result.items:
        if item.status == "planned":
            rec = item.record
            print(f"planned {item.problem}: {rec['traversal_time_s']:.4f} s, peak friction "
                  f"utilisation {rec['peak_friction_utilisation']:.4f}, friction margin "
                  f"{rec['friction_margin']:g} ({rec['friction_margin_source']}), "
                  f"{result.profiles[item.problem]}")
        else:
            print(f"{_BATCH_PREFIX[item.status]}: {item.error}", file=sys.stderr)
    counts = ", ".join(f"{result.count(s)} {s.replace('_', ' ')}" for s in
                       ("planned", "infeasible", "bad_input", "solver_failed") if result.count(s))
    print(f"{len(result.items)} problem(s): {counts}; wrote {result.summary_path}")
    for status, code in BATCH_EXIT:
        if result.count(status):
            return code
    return EXIT_OK


#: Destination prefixes of the generated options (keeps the two tables apart).
_PLAN = "plan_"
_TRACKING = "tracking_"
_ROBOT = "robot_"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``slipplan`` command.

    The planning and tracking options, their choices (the registered backends and
    controllers) and their help texts are generated from the settings' declarations
    (:func:`slipplan.settings.add_arguments`).
    """
    from slipplan.problem import PlanSettings, TrackingSettings
    from slipplan.robot import Robot

    parser = _Parser(
        prog="slipplan",
        description="Fastest velocity profiles that keep a robot's load from slipping.",
    )
    parser.add_argument("--version", action="version", version=f"slipplan {VERSION}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("check", help="validate a problem file: refuses what plan refuses "
                       "(it plans the file, writing nothing)")
    p.add_argument("problem", help="problem file (TOML)")
    p.set_defaults(func=_cmd_check)

    p = sub.add_parser("plan", help="plan the fastest slip-free velocity profile")
    p.add_argument("problem", help="problem file (TOML)")
    p.add_argument("--csv", metavar="OUT.csv",
                   help="write the profile as CSV ('-': standard output)")
    p.add_argument("--dt", type=_time_step, metavar="DT",
                   help="with --csv: one row every DT seconds (s) instead of one per grid "
                        "point, and the traversal time as the last row")
    p.add_argument("--json", metavar="OUT.json",
                   help="write the plan's summary as JSON ('-': standard output)")
    p.add_argument("--plot", metavar="OUT.png", help="draw the profile as PNG")
    add_arguments(p, PlanSettings, dest_prefix=_PLAN)
    add_arguments(p, Robot, dest_prefix=_ROBOT)
    p.set_defaults(func=_cmd_plan)

    p = sub.add_parser("batch", help="plan many problem files: one profile each and a summary")
    p.add_argument("problems", nargs="+", metavar="PROBLEM",
                   help="problem files (TOML); a directory stands for its *.toml files")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output directory (made if missing): <stem>.csv per problem and "
                        "summary.csv")
    p.add_argument("--jobs", type=_jobs, metavar="N",
                   help="local worker processes (default: $SLIPPLAN_JOBS, else every core)")
    p.add_argument("--dask", metavar="ADDRESS",
                   help="plan on this Dask scheduler (tcp://host:8786) instead; needs "
                        "slipplan[dask]")
    p.add_argument("--dt", type=_time_step, metavar="DT",
                   help="write each profile sampled every DT seconds (s)")
    add_arguments(p, PlanSettings, dest_prefix=_PLAN)
    add_arguments(p, Robot, dest_prefix=_ROBOT)
    p.set_defaults(func=_cmd_batch)

    p = sub.add_parser("simulate", help="drive the course in closed loop and simulate the load")
    p.add_argument("problem", help="problem file (TOML)")
    add_arguments(p, TrackingSettings, dest_prefix=_TRACKING)
    p.add_argument("--csv", metavar="OUT.csv",
                   help="write the time series as CSV ('-': standard output)")
    p.add_argument("--plot", metavar="OUT.png", help="draw the run as PNG")
    p.add_argument("--json", metavar="OUT.json",
                   help="write the run's metrics as JSON ('-': standard output)")
    p.add_argument("--plan-csv", metavar="OUT.csv",
                   help="write the plan the plan controller tracks (planned for the robot, "
                        "on the path its guidance drives) as CSV ('-': standard output)")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("compare", help="run every speed command on equal terms")
    p.add_argument("problem", help="problem file (TOML)")
    shared = [n for n, s in specs(TrackingSettings).items() if s.cli and n != "controller"]
    add_arguments(p, TrackingSettings, shared, dest_prefix=_TRACKING)
    p.add_argument("--controllers", type=_controller_list, metavar="C1,C2,...",
                   help="the speed commands to compare, comma-separated (default: "
                   + ",".join(_compared_by_default()) + "; replan only when named); an "
                   "option of one controller needs that controller here")
    p.add_argument("--json", metavar="OUT.json",
                   help="write a list of the runs' metrics ('-': standard output)")
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser("verify", help="replay a plan or a run in MuJoCo (slipplan[physics])")
    p.add_argument("problem", help="problem file (TOML): the course and the objects")
    source = p.add_mutually_exclusive_group()
    source.add_argument("--plan-csv", metavar="FILE",
                        help="the plan to replay (slipplan plan --csv); default: plan the "
                             "file as slipplan plan does")
    source.add_argument("--run-csv", metavar="FILE",
                        help="a simulated run to replay (slipplan simulate --csv)")
    p.add_argument("--time-scale", type=_time_scale, default=1.0, metavar="K",
                   help="drive the same path K times faster (accelerations K^2; default 1)")
    p.add_argument("--json", metavar="OUT.json",
                   help="write the result per object and placement as JSON ('-': standard "
                        "output)")
    p.add_argument("--plot", metavar="OUT.png", help="draw slide and tilt against time as PNG")
    p.set_defaults(func=_cmd_verify)
    return parser


#: How each expected failure is reported: exception type, message prefix, exit code.
#: The first matching row wins (InfeasibleError and SolverError before SlipplanError).
_FAILURES = (
    (_UsageError, "error", EXIT_BAD_INPUT),
    (ProblemError, "error", EXIT_BAD_INPUT),
    (InfeasibleError, "infeasible", EXIT_INFEASIBLE),
    (SolverError, "solver failed", EXIT_SOLVER),
    (SlipplanError, "error", EXIT_BAD_INPUT),
    (OSError, "error: cannot write an output", EXIT_BAD_INPUT),
)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code.

    Floating-point warnings of numpy and the warnings of the solvers are kept off
    stderr (an overflow in an intermediate result is not an error of the command; the
    plan is checked against every constraint before it is returned), so that a failure
    is the one line of its error.
    """
    import warnings

    import numpy as np

    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        return _main(argv)


def _main(argv: Sequence[str] | None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except tuple(kind for kind, _, _ in _FAILURES) as err:
        for kind, prefix, code in _FAILURES:
            if isinstance(err, kind):
                print(f"{prefix}: {printable(str(err))}", file=sys.stderr)
                return code
        raise  # pragma: no cover - every listed type matched above


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
