"""``regrasp closed-forms``: how far the closed forms are from the truth (docs/closed_forms.md)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import IO

import numpy as np

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the ``closed-forms`` subcommand."""
    p = sub.add_parser(
        "closed-forms",
        help="the closed-form accuracy table (paper eq. 17 printed and corrected, exact)",
        description="Median and maximum position / rotation error of 'paper' (eq. 17 as printed "
        "and corrected) and 'exact' against the truth, on the square L, the diamond L and random "
        "non-parallel triplets, noise-free (each method's own bias) and with 0.2 mm / 0.1 deg "
        "measurement noise, in the kinematic model. Prints a Markdown table.",
    )
    p.add_argument("--trials", type=int, default=300, help="trials per row")
    p.add_argument("--seed", type=int, default=0, help="root seed of the random triplets and noise")
    p.add_argument("--out", default=None, help="also write the Markdown table to this file")
    p.set_defaults(run=run)


def run(args: argparse.Namespace, out: IO[str]) -> int:
    """Run the subcommand; returns 0."""
    from sim.studies.closed_form_study import format_table, run_study

    text = format_table(run_study(args.trials, np.random.default_rng(args.seed))) + "\n"
    if args.out:
        path = Path(args.out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    out.write(text)
    return 0
