"""``regrasp compare``: every estimator on a log, or on simulated trials against the truth."""

from __future__ import annotations

import argparse
import json
import math
from typing import IO

import numpy as np

from planning.parts import part_triplet
from sim.cli import estimate_cmd
from sim.cli.common import (
    add_executor_arguments,
    add_part_arguments,
    make_executor,
    mesh_part_from_args,
    out_dir,
    part_name,
    progress_bar,
)
from sim.cli.serialize import to_jsonable
from sim.studies.experiments import MonteCarloConfig, format_table, run_monte_carlo

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the ``compare`` subcommand."""
    p = sub.add_parser(
        "compare",
        help="run every estimator on a log or on simulated trials",
        description="With --log: every estimator on the logged grasps (and the error if the "
        "log holds the truth). Without: N simulated regrasp sequences of a part (--object, or "
        "--mesh with the part's own planned triplet; kinematic model), per method RMSE, "
        "RMSE / Cramer-Rao bound, NEES and run time.",
    )
    p.add_argument("--log", default=None, help="a regrasp log (docs/log_format.md)")
    add_part_arguments(p)
    p.add_argument("--trials", type=int, default=200,
                   help="Monte Carlo trials of the kinematic model")
    p.add_argument("--noise-mm", type=float, default=0.2, help="offset noise std, mm")
    p.add_argument("--noise-deg", type=float, default=0.1, help="pad tilt noise std, deg")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the placements and the measurement noise")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.add_argument("--out", default=None,
                   help="also write the table (compare.txt) and the numbers (compare.json) "
                   "into this directory")
    add_executor_arguments(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace, out: IO[str]) -> int:
    """Run the subcommand; returns the exit code."""
    if args.log is not None:
        # Every estimator on a log is `regrasp estimate LOG --method all`: one code path.
        return estimate_cmd.report_log(args.log, out, method="all", as_json=args.json)
    config = MonteCarloConfig(
        n_trials=args.trials, seed=args.seed,
        noise_translation=args.noise_mm * 1e-3, noise_rotation=math.radians(args.noise_deg),
    )
    # The paper's triplet for the paper's objects (by name: no mesh is built, nor trimesh
    # imported), else the part's best planned triplet.
    part = mesh_part_from_args(args)
    grasps = part_triplet(args.object if part is None else part, np.random.default_rng(args.seed))
    # No MuJoCo, no rendering: forked workers (Linux) start with this process's modules.
    with make_executor(args, fork=True) as executor, \
            progress_bar(args.trials, "compare") as advance:
        result = run_monte_carlo(grasps, config, executor=executor, progress=advance)
    # format_table's first line gives the trials, the noise and the bound: not repeated here.
    table = format_table(result, f"{part_name(args)}, seed {args.seed}")
    numbers = json.dumps(to_jsonable(result), indent=1)
    if args.out:
        directory = out_dir(args.out)
        (directory / "compare.txt").write_text(table + "\n", encoding="utf-8")
        (directory / "compare.json").write_text(numbers + "\n", encoding="utf-8")
    out.write((numbers if args.json else table) + "\n")
    return 0
