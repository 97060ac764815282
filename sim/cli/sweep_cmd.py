"""``regrasp sweep``: the noise-robustness study, as a table and figures."""

from __future__ import annotations

import argparse
from typing import IO

from planning.paper_grasps import PAPER_OBJECTS
from sim.cli.common import add_executor_arguments, make_executor, out_dir, progress_bar
from sim.studies.experiments import comparison_trial_count, run_comparison

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the ``sweep`` subcommand."""
    p = sub.add_parser(
        "sweep",
        help="noise-robustness study: comparison, noise, non-orthogonality and slip sweeps",
        description="Monte Carlo over the kinematic model: a comparison of every estimator, "
        "a sweep over noise level, over the angle between jaw axes, and over the size of one "
        "slipped grasp with and without a 4th grasp. Writes table.txt and PNG figures.",
    )
    p.add_argument("--object", choices=PAPER_OBJECTS, default="diamond_l",
                   help="paper object whose triplet the study uses")
    p.add_argument("--trials", type=int, default=100, help="trials of the comparison")
    p.add_argument("--sweep-trials", type=int, default=40, help="trials per sweep point")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of every trial (chunks are seeded from it)")
    p.add_argument("--out", default="out/sweep", help="output directory")
    add_executor_arguments(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace, out: IO[str]) -> int:
    """Run the subcommand; returns the exit code."""
    total = comparison_trial_count(args.trials, args.sweep_trials)
    with make_executor(args) as executor, progress_bar(total, "sweep") as advance:
        report = run_comparison(out_dir(args.out), obj=args.object, n_trials=args.trials,
                                sweep_trials=args.sweep_trials, seed=args.seed,
                                executor=executor, progress=advance)
    out.write(report.table + "\n\nwrote " + ", ".join(map(str, report.files)) + "\n")
    return 0
