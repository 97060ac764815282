"""``regrasp demo``: the README's demo — one regrasp of a paper object, truth vs every estimate.

By default one MuJoCo episode (plan, pick by position control, two handovers under admittance,
jaw poses from the joint encoders); ``--kinematic`` uses the fast kinematic conformance model
instead (with measurement noise unless ``--noise-free``). ``python -m sim.demo`` is the same.
"""

from __future__ import annotations

import argparse
import math
from typing import IO

import numpy as np

import estimator
from estimator import se3
from planning.paper_grasps import PAPER_OBJECTS, paper_grasps
from sim.cli.common import format_pose
from sim.kinematic import KinematicConfig, simulate_grasps

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the ``demo`` subcommand."""
    p = sub.add_parser(
        "demo",
        help="one regrasp of a paper object: MuJoCo's true pose beside every estimate",
        description="Plan the paper's triplet, pick the object, hand it over twice under "
        "admittance in MuJoCo, and print the object's true pose in the reference frame next to "
        "every estimator's, with its error. --kinematic uses the fast kinematic conformance "
        "model instead. Exit code 3 if the episode ended in a named failure.",
    )
    p.add_argument("--object", choices=PAPER_OBJECTS, default="l_bar", help="the object")
    p.add_argument("--seed", type=int, default=0, help="seed of the placement and the noise")
    p.add_argument("--kinematic", action="store_true",
                   help="use the kinematic conformance model instead of MuJoCo")
    p.add_argument("--noise-free", action="store_true",
                   help="kinematic model: no measurement noise")
    p.set_defaults(run=run)


def _write_estimates(out: IO[str], T_true: np.ndarray,
                     estimates: dict[str, estimator.PoseEstimate]) -> None:
    for method, est in estimates.items():
        dp, dr = se3.relative_error(T_true, est.T_ref_object)
        out.write(f"{method:>14}  {format_pose(est.T_ref_object, like=T_true)}   "
                  f"error {dp * 1e3:.4f} mm {math.degrees(dr):.4f} deg\n")


def _mujoco(obj: str, seed: int, out: IO[str]) -> int:
    from sim.mujoco.episode import Outcome, run_episode

    out.write(f"MuJoCo episode: object {obj}, seed {seed} (two UR3e arms, Hand-E grippers)\n")
    result = run_episode(obj, seed=seed)
    out.write(f"outcome {result.outcome.name}{': ' + result.message if result.message else ''}; "
              f"simulated {result.sim_time:.1f} s in {result.wall_time:.1f} s\n")
    if result.outcome is not Outcome.SUCCESS:
        return 3
    T_true = result.T_ref_object_true
    out.write("object pose in the reference frame (arm a's jaw at grasp 1, chained through the "
              "handovers; docs/simulation.md):\n")
    out.write(f"{'truth':>14}  {format_pose(T_true)}\n")
    _write_estimates(out, T_true, result.estimates)
    return 0


def run(args: argparse.Namespace, out: IO[str]) -> int:
    """Run the subcommand; returns 0, or 3 if the MuJoCo episode ended in a named failure."""
    if not args.kinematic:
        return _mujoco(args.object, args.seed, out)
    rng = np.random.default_rng(args.seed)
    config = KinematicConfig(
        noise_translation=0.0 if args.noise_free else 2e-4,
        noise_rotation=0.0 if args.noise_free else math.radians(0.1),
    )
    T_placed = se3.make_pose(np.eye(3), [0.4, 0.0, 0.02])
    trial = simulate_grasps(paper_grasps(args.object), rng, T_ref_object_placed=T_placed,
                            config=config)
    out.write(f"object {args.object}, seed {args.seed}, "
              f"{'noise-free' if args.noise_free else 'noise 0.2 mm / 0.1 deg'}\n")
    T_true = trial.T_ref_object_true
    out.write(f"{'assumed':>14}  {format_pose(trial.T_ref_object_assumed, like=T_true)}\n")
    out.write(f"{'truth':>14}  {format_pose(T_true)}\n")
    _write_estimates(out, T_true, {method: estimator.estimate(trial.observations, method=method)
                                   for method in estimator.METHODS})
    return 0
