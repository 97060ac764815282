"""The main demo: regrasp the paper's L bar with two simulated arms and compare every estimator.

``python -m sim.demo`` runs one MuJoCo episode (plan, pick by position control, two handovers
under admittance, jaw poses from the joint encoders) and prints MuJoCo's true object pose next to
every estimate. ``--kinematic`` uses the fast kinematic conformance model instead (with
measurement noise unless ``--noise-free``). Options: ``--object diamond_l``, ``--seed 3``.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

import estimator
from estimator import se3
from planning.paper_grasps import PAPER_OBJECTS, paper_grasps
from sim.kinematic import KinematicConfig, simulate_grasps

__all__ = ["main", "pose_difference"]


def pose_difference(T_true: np.ndarray, T_est: np.ndarray) -> tuple[float, float]:
    """Position error (m) and rotation error (rad) of ``T_est`` against ``T_true``."""
    dp = float(np.linalg.norm(T_est[:3, 3] - T_true[:3, 3]))
    # The rotation vector's norm, not acos of the trace (which floors at ~1e-8 rad).
    angle = float(Rotation.from_matrix(T_true[:3, :3].T @ T_est[:3, :3]).magnitude())
    return dp, angle


def _format_pose(T: np.ndarray) -> str:
    rotvec = se3.log(T)[:3]
    p = T[:3, 3] * 1e3
    r = np.degrees(rotvec)
    return (f"p = [{p[0]:9.4f} {p[1]:9.4f} {p[2]:9.4f}] mm   "
            f"rotvec = [{r[0]:8.4f} {r[1]:8.4f} {r[2]:8.4f}] deg")


def _mujoco(obj: str, seed: int) -> int:
    from sim.episode import Outcome, run_episode

    out = sys.stdout
    out.write(f"MuJoCo episode: object {obj}, seed {seed} (two UR3e arms, Hand-E grippers)\n")
    result = run_episode(obj, seed=seed)
    out.write(f"outcome {result.outcome.name}{': ' + result.message if result.message else ''}; "
              f"simulated {result.sim_time:.1f} s in {result.wall_time:.1f} s\n")
    if result.outcome is not Outcome.SUCCESS:
        return 3
    T_true = result.T_ref_object_true
    out.write("object pose in the reference frame (arm a's jaw at grasp 1, chained through the "
              "handovers; docs/simulation.md):\n")
    out.write(f"{'truth':>8}  {_format_pose(T_true)}\n")
    for method, est in result.estimates.items():
        dp, dr = pose_difference(T_true, est.T_ref_object)
        out.write(f"{method:>8}  {_format_pose(est.T_ref_object)}   "
                  f"error {dp * 1e3:.4f} mm {math.degrees(dr):.4f} deg\n")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the demo and print truth vs estimates; returns the process exit code."""
    parser = argparse.ArgumentParser(prog="python -m sim.demo", description=__doc__)
    parser.add_argument("--object", choices=PAPER_OBJECTS, default="l_bar")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--kinematic", action="store_true",
                        help="use the kinematic conformance model instead of MuJoCo")
    parser.add_argument("--noise-free", action="store_true",
                        help="kinematic model: no measurement noise")
    args = parser.parse_args(argv)
    if not args.kinematic:
        return _mujoco(args.object, args.seed)

    rng = np.random.default_rng(args.seed)
    config = KinematicConfig(
        noise_translation=0.0 if args.noise_free else 2e-4,
        noise_rotation=0.0 if args.noise_free else math.radians(0.1),
    )
    T_placed = se3.make_pose(np.eye(3), [0.4, 0.0, 0.02])
    trial = simulate_grasps(paper_grasps(args.object), rng, T_ref_object_placed=T_placed,
                            config=config)
    out = sys.stdout
    out.write(f"object {args.object}, seed {args.seed}, "
              f"{'noise-free' if args.noise_free else 'noise 0.2 mm / 0.1 deg'}\n")
    out.write(f"{'assumed':>8}  {_format_pose(trial.T_ref_object_assumed)}\n")
    out.write(f"{'truth':>8}  {_format_pose(trial.T_ref_object_true)}\n")
    for method in estimator.METHODS:
        est = estimator.estimate(trial.observations, method=method)
        dp, dr = pose_difference(trial.T_ref_object_true, est.T_ref_object)
        out.write(f"{method:>8}  {_format_pose(est.T_ref_object)}   "
                  f"error {dp * 1e3:.4f} mm {math.degrees(dr):.4f} deg\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
