"""``regrasp plan``: grasps, groups, ranked triplets and a two-arm handover plan for a mesh."""

from __future__ import annotations

import argparse
import json
import math
from typing import IO, TYPE_CHECKING, Any

import numpy as np

import estimator
import planning
from planning.errors import NoHandoverPlanError
from sim.cli.common import add_part_arguments, out_dir, part_from_args, with_suggestion
from sim.cli.serialize import to_jsonable

if TYPE_CHECKING:
    from planning.dual_arm import DualArmCell
    from planning.handover import RegraspPlan
    from planning.parts import Part

__all__ = ["add_parser", "plan_summary", "run", "table_pose"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the ``plan`` subcommand."""
    p = sub.add_parser(
        "plan",
        help="plan antipodal grasps, grasp triplets and a two-arm handover for an object",
        description="Plan flat-pad antipodal grasps on a mesh (a built-in part or your "
        "STL/OBJ/PLY/GLB/STEP file), group them by jaw axis, rank triplets by eq. (1) (or by the "
        "predicted information), and search a two-arm UR3e handover plan from a table "
        "placement. Writes plan.json, grasps.glb, grasps.png, plan.glb and plan.png.",
    )
    add_part_arguments(p)
    p.add_argument("--rank", choices=("eq1", "information"), default="eq1",
                   help="order triplets by eq. (1) or by predicted log-det information")
    p.add_argument("--yaw-deg", type=float, default=None,
                   help="yaw of the object on the table (default: random from --seed)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the grasp sampler and the handover search order")
    p.add_argument("--out", default="out/plan", help="output directory")
    p.add_argument("--no-handover", action="store_true", help="stop after the triplets")
    p.set_defaults(run=run)


def table_pose(part: Part, cell: DualArmCell, yaw: float) -> np.ndarray:
    """``(4, 4)`` object pose on the table at the cell's pick area (world frame, metres).

    The part rests as its :attr:`planning.parts.Part.T_table_object` says (a built-in part on
    its own ``z = 0`` face, a user's mesh on a stable pose), turned by ``yaw`` about the
    vertical.
    """
    from planning.dual_arm import yaw_pose

    x, y, _ = cell.pick_center
    return yaw_pose(x, y, cell.table_top_z, yaw) @ part.T_table_object


def plan_summary(
    groups: list[planning.GraspGroup], triplets: list[planning.Triplet],
    plan: RegraspPlan | None, n_grasps: int,
) -> dict[str, Any]:
    """JSON-ready description of a planning run (metres, radians)."""
    doc: dict[str, Any] = {
        "grasps": n_grasps,
        "groups": [{"axis": g.axis, "grasps": len(g.grasps)} for g in groups],
        "triplets": [
            {"groups": [groups.index(g) for g in t.groups], "score": t.score,
             "information": t.information}
            for t in triplets[:20]
        ],
    }
    if plan is not None:
        doc["plan"] = {
            "T_world_object_table": plan.T_world_object_table,
            "group_order": plan.group_order,
            "planning_time_s": plan.planning_time,
            "expansions": plan.expansions,
            "steps": [
                {"arm": s.arm, "holder": s.holder, "T_object_grasp": s.grasp.T_object_grasp,
                 "width": s.grasp.width, "T_world_object": s.T_world_object,
                 "q_approach": s.q_approach, "q_grasp": s.q_grasp, "q_retreat": s.q_retreat,
                 "q_holder": s.q_holder}
                for s in plan.steps
            ],
        }
    return to_jsonable(doc)


def run(args: argparse.Namespace, out: IO[str]) -> int:
    """Run the subcommand; returns the exit code."""
    # The cell (pinocchio, coal) and the mesh code (trimesh) are imported here, not with the
    # CLI: every other subcommand starts without them.
    from planning.dual_arm import DualArmCell
    from planning.handover import plan_handover
    from planning.plan_visual import export_plan_glb, plot_plan_png

    rng = np.random.default_rng(args.seed)
    part = part_from_args(args)
    mesh = part.mesh
    gripper = planning.HandE()
    grasps = planning.plan_grasps(mesh, gripper, rng)
    groups = planning.group_by_axis(grasps)
    information = estimator.triplet_information if args.rank == "information" else None
    triplets = planning.rank_triplets(groups, information=information)
    directory = out_dir(args.out)
    files = [
        planning.export_grasps_glb(directory / "grasps.glb", mesh, groups, triplet=triplets[0]),
        planning.plot_grasps_png(directory / "grasps.png", mesh, groups, triplet=triplets[0]),
    ]
    plan = None
    if not args.no_handover:
        cell = DualArmCell()
        yaw = math.radians(args.yaw_deg) if args.yaw_deg is not None else rng.uniform(-np.pi,
                                                                                     np.pi)
        try:
            plan = plan_handover(triplets, mesh, table_pose(part, cell, yaw), cell, rng)
        except NoHandoverPlanError as exc:
            raise with_suggestion(exc, "try another resting face (--rest 1, 2, ...), another "
                                  "--yaw-deg or --seed, or --no-handover for the grasps alone"
                                  ) from exc
        files.append(export_plan_glb(plan, cell, mesh, directory / "plan.glb"))
        files.append(plot_plan_png(plan, cell, mesh, directory / "plan.png"))
    summary = plan_summary(groups, triplets, plan, len(grasps))
    (directory / "plan.json").write_text(json.dumps(summary, indent=1) + "\n")
    files.insert(0, directory / "plan.json")
    out.write(f"{len(grasps)} grasps in {len(groups)} groups; {len(triplets)} triplets, best "
              f"score {triplets[0].score:.4f} (eq. 1: sum of |cos| between the jaw axes; "
              f"0 = mutually orthogonal, lower is better)\n")
    for i, g in enumerate(groups):
        out.write(f"  group {i}: axis {np.round(g.axis, 4).tolist()}, {len(g.grasps)} grasps\n")
    if plan is not None:
        out.write(f"handover plan: groups {list(plan.group_order)}, arms "
                  f"{[s.arm for s in plan.steps]}, found in {plan.planning_time:.2f} s "
                  f"({plan.expansions} nodes)\n")
    out.write("wrote " + ", ".join(map(str, files)) + "\n")
    return 0
