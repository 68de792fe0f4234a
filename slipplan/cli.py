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
    from slipplan.problem import load_problem

    _check_output(args.csv, "--csv")
    _check_output(args.plot, "--plot")
    problem = load_problem(args.problem)
    result = plan(problem, backend=args.backend)
    outputs: list = []
    if args.csv:
        outputs.append((args.csv, _text_writer(result.csv_text())))
    if args.plot:
        from slipplan.plotting import plan_figure

        outputs.append((args.plot, _figure_writer(plan_figure(result))))
    return _emit(outputs, result.summary())


def _positive_float(text: str) -> float:
    """argparse type: a finite number > 0 (the error names the value)."""
    import math

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def _positive_int(text: str) -> int:
    """argparse type: an integer >= 1 (the error names the value)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return value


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


def _tracking_options(args: argparse.Namespace, problem) -> dict:
    """The simulate/compare options shared by both commands, checked against the problem."""
    options: dict = {"lookahead": args.lookahead}
    if args.laps is not None:
        if not problem.course.closed:
            raise ProblemError(
                f"laps only apply to a closed course, this one is open (got {args.laps})",
                key="--laps",
            )
        options["laps"] = args.laps
    return options


def _cmd_simulate(args: argparse.Namespace) -> int:
    from slipplan.problem import load_problem, tracking_with
    from slipplan.tracking import simulate, tracked_plans
    from slipplan.tracking.tracked_plan import tracked_plan_csv

    _check_outputs(args, ("--csv", "--plot", "--json", "--plan-csv"))
    problem = load_problem(args.problem)
    options = _tracking_options(args, problem)
    if args.limiter is not None:
        options["limiter"] = args.limiter == "on"
    if args.stop_time is not None:
        if args.controller != "greedy":
            raise ProblemError(
                f"only the greedy controller has a stop command, got --controller "
                f"{args.controller} (and --stop-time {args.stop_time:g})",
                key="--stop-time",
            )
        options["stop_time"] = args.stop_time
    plans = None
    if args.plan_csv:
        plans = tracked_plans(problem, tracking_with(problem, **options))
    run = simulate(problem, args.controller, plans=plans, **options)
    outputs: list = []
    if args.csv:
        outputs.append((args.csv, _text_writer(run.csv_text())))
    if args.plan_csv:
        outputs.append((args.plan_csv, _text_writer(tracked_plan_csv(plans))))
    if args.json:
        outputs.append((args.json, _text_writer(run.json_text())))
    if args.plot:
        from slipplan.tracking.plotting import run_figure

        outputs.append((args.plot, _figure_writer(run_figure(run))))
    return _emit(outputs, run.summary())


def _cmd_compare(args: argparse.Namespace) -> int:
    import json

    from slipplan.problem import load_problem
    from slipplan.tracking import compare
    from slipplan.tracking.run import comparison_table

    _check_outputs(args, ("--json",))
    problem = load_problem(args.problem)
    runs = compare(problem, **_tracking_options(args, problem))
    outputs: list = []
    if args.json:
        text = json.dumps([r.metrics() for r in runs], indent=2, allow_nan=False) + "\n"
        outputs.append((args.json, _text_writer(text)))
    return _emit(outputs, comparison_table(runs))


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``slipplan`` command."""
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
    p.add_argument(
        "--backend", choices=("toppra", "casadi"), default="toppra", help="solver (default: toppra)"
    )
    p.set_defaults(func=_cmd_plan)

    p = sub.add_parser("simulate", help="drive the course in closed loop and simulate the load")
    p.add_argument("problem", help="problem file (TOML)")
    p.add_argument(
        "--controller",
        choices=("plan", "greedy", "curvature"),
        default="plan",
        help="speed command: track the plan, the paper's greedy ramp, or the "
        "curvature-regulated baseline (default: plan)",
    )
    p.add_argument(
        "--limiter",
        choices=("on", "off"),
        help="the acceleration limiter of Sec. 5 (default: on for plan and greedy unless "
        "the file's [tracking] says otherwise, off for curvature)",
    )
    _add_tracking_arguments(p)
    p.add_argument(
        "--stop-time",
        type=_positive_float,
        metavar="T",
        help="greedy: give the stop command at T s (the paper's 8.0 s of Sec. 6.1)",
    )
    p.add_argument("--csv", metavar="OUT.csv", help="write the time series as CSV")
    p.add_argument("--plot", metavar="OUT.png", help="draw the run as PNG")
    p.add_argument("--json", metavar="OUT.json", help="write the run's metrics as JSON")
    p.add_argument(
        "--plan-csv",
        metavar="OUT.csv",
        help="write the plan the plan controller tracks (planned for the robot, on the "
        "path its guidance drives) as CSV",
    )
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("compare", help="run the three speed commands on equal terms")
    p.add_argument("problem", help="problem file (TOML)")
    _add_tracking_arguments(p)
    p.add_argument("--json", metavar="OUT.json", help="write a list of the runs' metrics")
    p.set_defaults(func=_cmd_compare)
    return parser


def _add_tracking_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--lookahead",
        type=_positive_float,
        metavar="L",
        help="look-ahead L0 of the guidance, m (default: the file's [tracking].lookahead)",
    )
    p.add_argument(
        "--laps",
        type=_positive_int,
        metavar="N",
        help="laps on a closed course (default: the file's [tracking].laps, 2)",
    )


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
