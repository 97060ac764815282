"""``regrasp robustness``: MuJoCo success rate and estimate error versus placement uncertainty."""

from __future__ import annotations

import argparse
from typing import IO

from planning.parts import Part, part_names
from sim.cli.common import (
    add_executor_arguments,
    add_improve_argument,
    add_mesh_arguments,
    make_executor,
    mesh_part_from_args,
    out_dir,
    progress_bar,
)
from sim.errors import SimConfigError
from sim.studies.levels import DEFAULT_LEVELS, Level

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the ``robustness`` subcommand."""
    p = sub.add_parser(
        "robustness",
        help="success rate and estimate error vs placement uncertainty, in MuJoCo",
        description="Run EPISODES MuJoCo regrasp episodes per object and placement level "
        "(seeds SEED .. SEED+EPISODES-1 at every level), compute each level's physical limit, "
        "and write table.md, episodes.json and PNG figures into OUT.",
    )
    src = p.add_mutually_exclusive_group()
    src.add_argument("--objects", nargs="+", choices=part_names(),
                     default=["l_bar", "diamond_l"],
                     help="built-in parts to study (docs/objects.md)")
    add_mesh_arguments(p, src)
    p.add_argument("--levels", nargs="+", type=_level,
                   default=list(DEFAULT_LEVELS), metavar="MM:DEG",
                   help="Gaussian placement sigmas, x/y in mm and yaw in deg "
                   "(default: 0:0 2:1.5 5:5 7:10 10:15)")
    p.add_argument("--episodes", type=int, default=50, help="episodes per object and level")
    p.add_argument("--seed", type=int, default=0, help="first episode seed")
    p.add_argument("--limit-samples", type=int, default=200,
                   help="placement samples of each physical limit")
    p.add_argument("--min-plan-probability", type=float, default=0.0,
                   help="requested plan success probability (below it: outcome uncertified)")
    p.add_argument("--prune", action="store_true",
                   help="plan with the pruned handover search (bounded planning time on the "
                   "L objects; worse plans on some parts: docs/planner.md)")
    add_improve_argument(p)
    p.add_argument("--append", action="store_true",
                   help="add to the episodes already in OUT/episodes.json (same object, level "
                   "and seed: replaced) and write the report over all of them")
    p.add_argument("--out", default="out/robustness", help="output directory")
    add_executor_arguments(p)
    p.set_defaults(run=run)


def _level(text: str) -> Level:
    try:
        return Level.parse(text)
    except SimConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def run(args: argparse.Namespace, out: IO[str]) -> int:
    """Run the subcommand; returns the exit code."""
    # MuJoCo and the planner's cell are imported here, not with the CLI.
    from sim.studies.robustness import (
        load_rows,
        merge_rows,
        physical_limit,
        run_study,
        write_report,
    )

    part = mesh_part_from_args(args)
    objects: list[str | Part] = list(args.objects) if part is None else [part]
    total = len(objects) * len(args.levels) * args.episodes
    with make_executor(args) as executor, progress_bar(total, "robustness") as advance:
        rows = run_study(objects, args.levels, episodes=args.episodes, seed=args.seed,
                         executor=executor, progress=advance,
                         min_plan_probability=args.min_plan_probability,
                         prune_search=args.prune,
                         plan_improve_expansions=args.improve_expansions)
    folder = out_dir(args.out)
    if args.append:
        rows = merge_rows(load_rows(folder / "episodes.json"), rows)
    # A row of an earlier run on another mesh (--append) has no part to compute a limit for.
    known = {o if isinstance(o, str) else o.name: o for o in objects}
    known |= {n: n for n in part_names() if n not in known}
    pairs = sorted({(r.obj, (r.sigma_position, r.sigma_yaw)) for r in rows if r.obj in known})
    limits = {(o, Level(*lv).label): physical_limit(known[o], Level(*lv),
                                                    samples=args.limit_samples)
              for o, lv in pairs}
    table, files = write_report(folder, rows, limits)
    out.write(table + "\n\nwrote " + ", ".join(map(str, files)) + "\n")
    return 0
