"""The ``regrasp`` command line, one subcommand per task and per study.

Subcommands: demo, plan, simulate, estimate, calibrate, compare, sweep, table1, robustness.
Every subcommand that draws random numbers takes ``--seed``; every one that writes files takes
``--out``. Errors of the library (bad logs, degenerate grasps, unreachable plans) are printed as
one line on standard error with exit code 2, never as a traceback; a simulated episode that ends
in a named failure (dropped, slipped, ...) exits with code 3.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import logging
import os
import sys
from collections.abc import Sequence

from estimator import EstimatorError
from planning import PlanningError
from sim.cli import (
    calibrate_cmd,
    closed_forms_cmd,
    compare_cmd,
    demo_cmd,
    estimate_cmd,
    plan_cmd,
    robustness_cmd,
    simulate_cmd,
    sweep_cmd,
    table1_cmd,
)
from sim.cli.checks import check_args
from sim.errors import SimError

__all__ = ["build_parser", "check_argv", "main", "version"]

SUBCOMMANDS = (demo_cmd, plan_cmd, simulate_cmd, estimate_cmd, calibrate_cmd, compare_cmd,
               sweep_cmd, table1_cmd, robustness_cmd, closed_forms_cmd)


class _Parser(argparse.ArgumentParser):
    """A usage error is one line on standard error (exit 2), like the library's errors."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


class _SubcommandParser(_Parser):
    """Every subcommand's ``--help`` shows the default of each option."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", argparse.ArgumentDefaultsHelpFormatter)
        super().__init__(*args, **kwargs)


def version() -> str:
    """The installed distribution's name and version, as ``regrasp --version`` prints it."""
    try:
        return f"bimanual-regrasp {importlib.metadata.version('bimanual-regrasp')}"
    except importlib.metadata.PackageNotFoundError:
        # Run from a source tree that was never installed.
        return "bimanual-regrasp (not installed)"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = _Parser(
        prog="regrasp",
        description="Reduce an object's pose uncertainty by bimanual regrasping: plan grasp "
        "triplets, simulate handovers, estimate the pose from measured jaw poses.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress (INFO)")
    parser.add_argument("--version", action="version", version=version())
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=_SubcommandParser)
    for module in SUBCOMMANDS:
        module.add_parser(sub)
    return parser


def check_argv(argv: Sequence[str]) -> int:
    """Parse and check ``argv`` as :func:`main` does, without running the subcommand.

    Returns:
        0 if the subcommand would run, 2 after writing the one-line error to standard error
        (``--help`` and ``--version`` print and return 0).
    """
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        check_args(args)
    except (EstimatorError, PlanningError, SimError) as exc:
        sys.stderr.write(f"regrasp {args.command}: error: {exc}\n")
        return 2
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``regrasp`` console script; returns the exit code.

    The arguments are checked (:func:`sim.cli.checks.check_args`) before the subcommand runs.
    """
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        check_args(args)
        return args.run(args, sys.stdout)
    except BrokenPipeError:
        # The reader went away (``regrasp ... | head``): not an error of ours. Point stdout at
        # devnull so that the interpreter's final flush does not raise again.
        sys.stdout = open(os.devnull, "w")
        return 0
    except (EstimatorError, PlanningError, SimError, OSError) as exc:
        sys.stderr.write(f"regrasp {args.command}: error: {exc}\n")
        return 2
