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
    write_all(outputs)
    print(result.summary())
    for path, _ in outputs:
        print(f"wrote {path}")
    return EXIT_OK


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
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except _UsageError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ProblemError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except InfeasibleError as err:
        print(f"infeasible: {err}", file=sys.stderr)
        return EXIT_INFEASIBLE
    except SolverError as err:
        print(f"solver failed: {err}", file=sys.stderr)
        return EXIT_SOLVER
    except SlipplanError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
