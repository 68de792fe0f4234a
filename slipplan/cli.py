"""The ``slipplan`` command line.

Exit codes: 0 ok, 1 internal error, 2 bad input, 3 infeasible problem, 4 solver failure.
Every error is one line on stderr, without a traceback, and no output file is written
unless the whole command succeeded.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from slipplan.errors import InfeasibleError, ProblemError, SlipplanError, SolverError
from slipplan.outputs import write_all
from slipplan.settings import add_arguments, overrides_from_args, specs

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_INFEASIBLE = 3
EXIT_SOLVER = 4


class _UsageError(Exception):
    """A command-line usage error (argparse would otherwise print two lines)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # noqa: D401 - argparse API
        raise _UsageError(f"{self.prog}: {message}")


def _cmd_check(args: argparse.Namespace) -> int:
    from slipplan.problem import load_problem

    problem = load_problem(args.problem)
    print(f"ok: {problem.summary()}")
    return EXIT_OK


def _check_output(path: str | None, flag: str) -> None:
    """Refuse an output path whose directory does not exist, before any work is done."""
    if path is None:
        return
    import os

    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise ProblemError(f"the directory {parent!r} does not exist", key=flag)
    if os.path.isdir(path):
        raise ProblemError(f"{path!r} is a directory", key=flag)


def _emit(outputs: list, summary: str) -> int:
    """Write every output (all or nothing), then print the summary and what was written."""
    write_all(outputs)
    print(summary)
    for path, _ in outputs:
        print(f"wrote {path}")
    return EXIT_OK


def _text_writer(text: str):
    def writer(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)

    return writer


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

    _check_outputs(args, ("--csv", "--plot"))
    problem = load_problem(args.problem)
    robot = overrides_from_args(args, Robot, _ROBOT)
    if robot:
        problem = problem.with_robot(**robot)
    overrides = overrides_from_args(args, PlanSettings, _PLAN)
    result = plan(problem, overrides.pop("backend", None), **overrides)
    return _emit(_outputs(args, result), result.summary())


def _outputs(args: argparse.Namespace, result) -> list:
    """The asked-for outputs of a plan or a run: (path, writer) pairs, nothing written yet.

    ``--csv`` and ``--json`` take the result's ``csv_text()`` and ``json_text()``,
    ``--plot`` its ``plot()``.
    """
    outputs: list = []
    for flag, make in (("csv", "csv_text"), ("json", "json_text")):
        path = getattr(args, flag, None)
        if path:
            outputs.append((path, _text_writer(getattr(result, make)())))
    if getattr(args, "plot", None):
        outputs.append((args.plot, _figure_writer(result.plot())))
    return outputs


def _check_outputs(args: argparse.Namespace, flags: Sequence[str]) -> None:
    """``_check_output`` for every given output flag, and no file named twice."""
    import os

    seen: dict[str, str] = {}
    for flag in flags:
        path = getattr(args, flag.lstrip("-").replace("-", "_"))
        _check_output(path, flag)
        if path is not None:
            key = os.path.abspath(path)
            if key in seen:
                raise ProblemError(f"{path!r} is also the {seen[key]} file", key=flag)
            seen[key] = flag


def _cmd_simulate(args: argparse.Namespace) -> int:
    from slipplan.problem import TrackingSettings, load_problem
    from slipplan.tracking import simulate

    _check_outputs(args, ("--csv", "--plot", "--json"))
    problem = load_problem(args.problem)
    overrides = overrides_from_args(args, TrackingSettings, _TRACKING)
    run = simulate(problem, overrides.pop("controller", None), **overrides)
    return _emit(_outputs(args, run), run.summary())


def _cmd_compare(args: argparse.Namespace) -> int:
    from slipplan.problem import TrackingSettings, load_problem
    from slipplan.tracking import compare

    _check_outputs(args, ("--json",))
    problem = load_problem(args.problem)
    runs = compare(problem, **overrides_from_args(args, TrackingSettings, _TRACKING))
    return _emit(_outputs(args, runs), runs.table())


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
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("check", help="validate a problem file")
    p.add_argument("problem", help="problem file (TOML)")
    p.set_defaults(func=_cmd_check)

    p = sub.add_parser("plan", help="plan the fastest slip-free velocity profile")
    p.add_argument("problem", help="problem file (TOML)")
    p.add_argument("--csv", metavar="OUT.csv", help="write the profile as CSV")
    p.add_argument("--plot", metavar="OUT.png", help="draw the profile as PNG")
    add_arguments(p, PlanSettings, dest_prefix=_PLAN)
    add_arguments(p, Robot, dest_prefix=_ROBOT)
    p.set_defaults(func=_cmd_plan)

    p = sub.add_parser("simulate", help="drive the course in closed loop and simulate the load")
    p.add_argument("problem", help="problem file (TOML)")
    add_arguments(p, TrackingSettings, dest_prefix=_TRACKING)
    p.add_argument("--csv", metavar="OUT.csv", help="write the time series as CSV")
    p.add_argument("--plot", metavar="OUT.png", help="draw the run as PNG")
    p.add_argument("--json", metavar="OUT.json", help="write the run's metrics as JSON")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("compare", help="run every speed command on equal terms")
    p.add_argument("problem", help="problem file (TOML)")
    shared = [n for n, s in specs(TrackingSettings).items() if s.cli and n != "controller"]
    add_arguments(p, TrackingSettings, shared, dest_prefix=_TRACKING)
    p.add_argument("--json", metavar="OUT.json", help="write a list of the runs' metrics")
    p.set_defaults(func=_cmd_compare)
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
    """Run the command line; returns the exit code."""
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except tuple(kind for kind, _, _ in _FAILURES) as err:
        for kind, prefix, code in _FAILURES:
            if isinstance(err, kind):
                print(f"{prefix}: {err}", file=sys.stderr)
                return code
        raise  # pragma: no cover - every listed type matched above


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
