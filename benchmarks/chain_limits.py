"""Upper-bound estimates of success over the whole grasp chain, beside the grasp-1 limit.

The robustness report's physical limit (:func:`sim.studies.robustness.physical_limit`) asks
only that *some first grasp* fits a placement. A plan needs three grasps, and each has at most
the stroke's opening, so this script estimates two more numbers per object and placement level,
with the same checks (:mod:`planning.uncertainty`, fingers open to the full stroke at every
step, no arm, IK or gripper-gripper constraint):

- **any chain**: the probability that, for a placement, *some* chain fits it (grasp 1, the
  handover grasps after its conformance, ...). This is what a planner that knew the placement
  could reach.
- **best fixed chain**: the largest probability that *one* chain fits. This is what a planner
  that fixes its grasps before it knows the placement could reach, as ours does.

Both are taken over the ``--triplets`` best ranked triplets, their six group orders and
``--grasps`` grasps spread over each group, not over every grasp. So they are estimates from
below of these bounds: the best fixed chain rose from 0.940 to 0.968 between 4 and 16 grasps
per group on the L bar at 5 mm / 5 deg. The placement samples are the belief's (seed 1; the
grasp-1 limit uses seed 0), so two numbers of one row differ by sampling too (binomial standard
error about 1 point at 400 samples).

Run: ``python benchmarks/chain_limits.py [--objects l_bar diamond_l] [--levels 5:5 7:10]
[--samples 400] [--grasps 16] [--triplets 4]``.
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from estimator import kernels
from planning.antipodal import plan_grasps
from planning.dual_arm import DualArmCell
from planning.grouping import group_by_axis
from planning.parts import resolve_part
from planning.triplets import rank_triplets
from planning.uncertainty import PlacementBelief, RobustChecker, first_step, next_step
from sim.studies.levels import Level
from sim.studies.robustness import physical_limit


def spread(items: list, k: int) -> list:
    """``k`` items spread evenly over ``items`` (all of them if there are fewer)."""
    if not items:
        return []
    return [items[i] for i in np.unique(np.linspace(0, len(items) - 1, k).astype(int))]


def chain_limits(obj: str, level: Level, *, samples: int, grasps: int, triplets: int,
                 cell: DualArmCell) -> tuple[float, float]:
    """``(any chain, best fixed chain)`` probabilities at ``level``."""
    mesh = resolve_part(obj).mesh
    belief = PlacementBelief(level.sigma_position, level.sigma_yaw, n_samples=samples, seed=1)
    inv_err = kernels.inverse(belief.errors())
    checker = RobustChecker(mesh, cell.gripper, approach_distance=0.06)
    groups = group_by_axis(plan_grasps(mesh, cell.gripper, np.random.default_rng(0),
                                       n_samples=600))
    stroke = cell.gripper.stroke
    table = float(mesh.bounds[0, 2])
    chains = []
    for triplet in rank_triplets(groups)[:triplets]:
        for order in itertools.permutations(range(3)):
            members = [triplet.groups[i].grasps for i in order]
            firsts = [g for g in members[0] if checker.clears_table(g, stroke, table)]
            chains.append([spread(firsts, grasps), *(spread(m, grasps) for m in members[1:])])
    fits = np.zeros(samples, dtype=bool)
    best = 0.0
    for g1s, g2s, g3s in chains:
        for g1 in g1s:
            c1 = first_step(checker, g1, inv_err, stroke)
            ok1 = np.flatnonzero(c1.ok)
            for g2 in g2s:
                # Only chains that can still matter: a sample not yet fitted, or a better P.
                if fits[ok1].all() and len(ok1) / samples <= best:
                    break
                c2 = next_step(checker, g1, c1.free[c1.ok], g2, stroke)
                ok2 = ok1[c2.ok]
                for g3 in g3s:
                    if fits[ok2].all() and len(ok2) / samples <= best:
                        break
                    c3 = next_step(checker, g2, c2.free[c2.ok], g3, stroke)
                    fits[ok2[c3.ok]] = True
                    best = max(best, c3.ok.sum() / samples)
    return float(fits.mean()), best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--objects", nargs="+", default=["l_bar", "diamond_l"])
    ap.add_argument("--levels", nargs="+", default=["5:5", "7:10"], metavar="MM:DEG")
    ap.add_argument("--samples", type=int, default=400)
    ap.add_argument("--grasps", type=int, default=16, help="grasps per group")
    ap.add_argument("--triplets", type=int, default=4, help="best ranked triplets")
    args = ap.parse_args()
    cell = DualArmCell()
    print(f"{'object':<10} {'level':<14} {'grasp 1':>8} {'any chain':>10} {'best fixed':>11} "
          f"{'s':>5}")
    for obj in args.objects:
        for text in args.levels:
            level = Level.parse(text)
            t = time.perf_counter()
            first = physical_limit(obj, level, samples=args.samples, cell=cell)
            anyc, fixed = chain_limits(obj, level, samples=args.samples, grasps=args.grasps,
                                       triplets=args.triplets, cell=cell)
            print(f"{obj:<10} {level.label:<14} {first:8.3f} {anyc:10.3f} {fixed:11.3f} "
                  f"{time.perf_counter() - t:5.0f}", flush=True)


if __name__ == "__main__":
    main()
