"""Issue 11, class 8: over fresh seeds, is any SUCCESS episode far off MuJoCo's truth?

Runs MuJoCo episodes (one process) and prints, per seed, the outcome, the post-episode checks
(:mod:`sim.mujoco.episode_checks`: width errors, the holder's sensed slide), MuJoCo's true slip in
hand b and the gtsam estimate's error against the truth; then the outcome counts, the error
distribution of the SUCCESS episodes and how many are beyond the limits (default 0.3 mm /
0.15 deg: must be 0).

Run: ``python benchmarks/episode_checks_study.py --object l_bar --sigma-mm 5 --sigma-deg 5
--first-seed 400000 --episodes 50`` (about 5-15 s per episode on a quiet 2-core machine).
"""

from __future__ import annotations

import argparse
import collections
import math

import numpy as np

from estimator import se3
from planning.parts import part_names
from sim.mujoco.episode import Outcome, run_episode


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--object", choices=part_names(), default="l_bar")
    parser.add_argument("--sigma-mm", type=float, default=2.0, help="placement std, mm")
    parser.add_argument("--sigma-deg", type=float, default=1.5, help="placement yaw std, deg")
    parser.add_argument("--first-seed", type=int, default=400000)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--limit-mm", type=float, default=0.3)
    parser.add_argument("--limit-deg", type=float, default=0.15)
    args = parser.parse_args()
    outcomes: collections.Counter = collections.Counter()
    errors = []
    print(f"{'seed':>7} {'outcome':<26} {'width err mm':<22} {'slide mm':>9} "
          f"{'true slip mm':>12} {'error mm / deg':>16}")
    for seed in range(args.first_seed, args.first_seed + args.episodes):
        r = run_episode(args.object, seed, placement_sigma_position=args.sigma_mm * 1e-3,
                        placement_sigma_yaw=math.radians(args.sigma_deg))
        outcomes[r.outcome.name] += 1
        width = slide = ""
        if r.checks is not None:
            width = " ".join(f"{w * 1e3:+.3f}" for w in r.checks.width_error)
            slide = f"{r.checks.holder_slide[-1] * 1e3:.4f}"
        error = ""
        if r.outcome is Outcome.SUCCESS:
            d, a = se3.relative_error(r.T_ref_object_true, r.estimates["gtsam"].T_ref_object)
            errors.append((d * 1e3, math.degrees(a)))
            error = f"{d * 1e3:.4f} / {math.degrees(a):.4f}"
        print(f"{seed:>7} {r.outcome.name:<26} {width:<22} {slide:>9} "
              f"{r.slip[0] * 1e3:>12.4f} {error:>16}", flush=True)
    print("outcomes:", dict(outcomes))
    if errors:
        e = np.array(errors)
        far = int(np.count_nonzero((e[:, 0] > args.limit_mm) | (e[:, 1] > args.limit_deg)))
        print(f"SUCCESS {len(e)}: error median {np.median(e[:, 0]):.4f} mm / "
              f"{np.median(e[:, 1]):.4f} deg, max {e[:, 0].max():.4f} mm / "
              f"{e[:, 1].max():.4f} deg; beyond {args.limit_mm} mm / {args.limit_deg} deg: {far}")


if __name__ == "__main__":
    main()
