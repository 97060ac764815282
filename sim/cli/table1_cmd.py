"""``regrasp table1``: the paper's Table I (L1-L3, TL1-TL3) in MuJoCo."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import IO

import estimator
from planning.paper_grasps import PAPER_OBJECTS
from planning.parts import part_names

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the ``table1`` subcommand."""
    p = sub.add_parser(
        "table1",
        help="the paper's Table I in simulation (three placements per object)",
        description="Run three seeded random placements of each object (L1-L3 on the L bar, "
        "TL1-TL3 on the diamond L) as MuJoCo episodes and print the paper's Table I layout: "
        "second- and third-grasp displacement by admittance, and the object pose difference of "
        "the estimate against MuJoCo's truth, with mean and std rows; plus every method's "
        "error. Failed episodes show their outcome. Exit code 3 if any episode failed.",
    )
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2],
                   help="one episode (table row) per seed and object")
    p.add_argument("--objects", nargs="+", choices=part_names(), default=list(PAPER_OBJECTS),
                   help="built-in parts (default: the paper's two; the paper's reference "
                   "numbers exist for those only)")
    p.add_argument("--method", default="exact", choices=list(estimator.METHODS),
                   help="the estimator shown in the paper-layout columns (default: exact)")
    p.add_argument("--out", default=None, help="also write the Markdown table to this file")
    p.set_defaults(run=run)


def run(args: argparse.Namespace, out: IO[str]) -> int:
    """Run the subcommand; returns 0, or 3 if an episode ended in a named failure."""
    from sim.studies.table1 import format_table1, run_table1

    table = run_table1(seeds=args.seeds, objects=args.objects)
    text = format_table1(table, method=args.method)
    if args.out:
        path = Path(args.out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    out.write(text)
    return 0 if all(r.ok for r in table.rows) else 3
