"""``regrasp simulate``: one MuJoCo regrasp episode -> log, estimates, wrench plot, video."""

from __future__ import annotations

import argparse
import json
import os
from typing import IO

import numpy as np

import estimator
from planning.errors import NoHandoverPlanError
from sim.cli.common import (
    add_improve_argument,
    add_part_arguments,
    out_dir,
    part_from_args,
    part_name,
    with_suggestion,
)
from sim.cli.estimate_cmd import format_estimate
from sim.cli.serialize import estimate_to_dict, to_jsonable

__all__ = ["add_parser", "run"]

#: Exit code of an episode that ended in a named failure (dropped, slipped, ...).
EXIT_EPISODE_FAILED = 3


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the ``simulate`` subcommand."""
    p = sub.add_parser(
        "simulate",
        help="run one MuJoCo two-arm regrasp episode and estimate the pose",
        description="On a built-in part (--object) or your mesh (--mesh, as for 'regrasp "
        "plan'): plan and execute a three-grasp handover with two simulated UR3e arms "
        "(grasp 1 by position control, grasps 2 and 3 under admittance), record the jaw poses "
        "from the joint encoders, and estimate the object pose with every method. Writes "
        "log.json (the measured jaw poses and MuJoCo's truth, readable by 'regrasp estimate'), "
        "log_arm_base.json (the raw readings in each arm's base frame, as a real cell logs "
        "them: for 'regrasp calibrate' and 'estimate --method handover_graph'), wrench.png, and "
        "with --video an MP4 or GIF.",
    )
    add_part_arguments(p)
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the plan, the placement error and the sensor noise")
    p.add_argument("--clearance-mm", type=float, default=2.0,
                   help="margin by which the planned gripper motions clear the part, mm "
                   "(default 2; smaller parts may need less)")
    p.add_argument("--density", type=float, default=2700.0,
                   help="part density for its mass and inertia, kg/m^3 (default 2700, "
                   "aluminium)")
    p.add_argument("--prune", action="store_true",
                   help="plan with the pruned handover search (docs/planner.md)")
    add_improve_argument(p)
    p.add_argument("--out", default="out/simulate", help="output directory")
    p.add_argument("--video", default=None, metavar="FILE",
                   help="write a video of the episode (.mp4 or .gif) into the output directory")
    p.add_argument("--position-control", action="store_true",
                   help="close grasps 2 and 3 by position control instead of admittance")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(run=run)


def run(args: argparse.Namespace, out: IO[str]) -> int:
    """Run the subcommand; returns 0, or 3 if the episode ended in a named failure."""
    if args.video:
        # Read by mujoco at import: EGL renders headless.
        os.environ.setdefault("MUJOCO_GL", "egl")
    from planning.dual_arm import DualArmCell
    from sim.mujoco.arm_base_log import dump_arm_base_log
    from sim.mujoco.contact import ContactSettings
    from sim.mujoco.episode import EpisodeConfig, Outcome, plan_episode, run_episode
    from sim.mujoco.handover_estimates import arm_base_truth, measured_grasps
    from sim.mujoco.render import (
        FrameRecorder,
        gl_available,
        plot_wrenches,
        save_video,
    )

    part = part_from_args(args)
    contact = ContactSettings(object_density=args.density)
    cell = DualArmCell()
    # Planned here, not inside the episode, so that a part that cannot be done is a named
    # error (exit 2) with the planner's counts rather than an episode outcome.
    # The episode's own planning options (belief, openings, samples), so that the plan is the
    # one run_episode would make.
    config = {"admittance": not args.position_control,
              "planning_clearance": args.clearance_mm * 1e-3, "contact": contact,
              "prune_search": args.prune, "plan_improve_expansions": args.improve_expansions}
    try:
        plan = plan_episode(part.mesh, cell, np.random.default_rng(args.seed),
                            T_table_object=part.T_table_object,
                            **EpisodeConfig(**config).plan_options())
    except NoHandoverPlanError as exc:
        raise with_suggestion(exc, f"try another resting face (--rest 1, 2, ...), another "
                              f"--seed, or a smaller --clearance-mm (now {args.clearance_mm:g})"
                              ) from exc
    directory = out_dir(args.out)
    recorder = None
    if args.video:
        if not gl_available():
            raise OSError("--video needs an offscreen GL back end: install libegl1 and "
                          "libgl1-mesa-dri (or libosmesa6 with MUJOCO_GL=osmesa)")
        recorder = FrameRecorder(fps=25, width=640, height=480)
    result = run_episode(part, seed=args.seed, cell=cell, plan=plan, on_step=recorder, **config)
    files = []
    if recorder is not None:
        recorder.close()
        files.append(save_video(recorder.frames, directory / args.video, fps=25))
    if result.grasps:
        files.append(plot_wrenches(result, directory / "wrench.png"))
    if result.observations:
        log = directory / "log.json"
        estimator.dump_log(log, result.observations, T_ref_object_true=result.T_ref_object_true,
                           metadata={"source": "regrasp simulate", "object": part_name(args),
                                     "seed": args.seed},
                           outcome=result.outcome.name)
        files.insert(0, log)
    if result.observations and result.plan is not None:
        # What a real cell logs: each reading in its arm's base frame, for `regrasp calibrate`
        # and the raw-reading graph (`estimate --method handover_graph`).
        defaults = EpisodeConfig()
        graph = result.estimates.get("handover_graph")
        raw = directory / "log_arm_base.json"
        dump_arm_base_log(
            raw, measured_grasps(result.grasps, result.plan, cell,
                                 sigma_translation=defaults.sigma_translation,
                                 sigma_rotation=defaults.sigma_rotation),
            cell.T_world_base,
            reading_sigmas=None if graph is None else tuple(graph.info["reading_sigmas"]),
            T_ref_object_true=arm_base_truth(result.grasps),
            metadata={"source": "regrasp simulate", "object": part_name(args), "seed": args.seed},
            outcome=result.outcome.name)
        files.insert(1, raw)
    if args.json:
        doc = {
            "outcome": result.outcome.name, "message": result.message,
            "T_ref_object_true": result.T_ref_object_true,
            "estimates": [estimate_to_dict(e, result.T_ref_object_true)
                          for e in result.estimates.values()],
            "sim_time_s": result.sim_time, "wall_time_s": result.wall_time,
            "files": [str(f) for f in files],
        }
        out.write(json.dumps(to_jsonable(doc), indent=1) + "\n")
    else:
        out.write(f"{part_name(args)}, seed {args.seed}: {result.outcome.name}"
                  f"{' - ' + result.message if result.message else ''}\n")
        out.write(f"simulated {result.sim_time:.1f} s in {result.wall_time:.1f} s "
                  f"(real-time factor {result.sim_time / max(result.wall_time, 1e-9):.1f})\n")
        for est in result.estimates.values():
            out.write(format_estimate(est, result.T_ref_object_true) + "\n")
        out.write("wrote " + ", ".join(map(str, files)) + "\n")
    return 0 if result.outcome is Outcome.SUCCESS else EXIT_EPISODE_FAILED
