"""Planning time and failures of the uncertainty-aware handover planner, over many seeds.

For each object and belief level, plans ``--seeds`` episodes exactly as
:func:`sim.mujoco.episode.run_episode` does (grasp sampling, triplet ranking, handover search with
the belief of the level) and prints the failure counts by kind (search budget, no plan,
uncertified), how many plans needed the second try with more grasps (``retried``: the grasps of
600 samples gave no plan, by budget or by exhausting the search; see
:func:`sim.mujoco.episode_setup.plan_episode`), and the time distribution (median, 95th
percentile, max) of the handover search (of the try that planned) and of the whole planning.
Baseline, in the same run: the same search without a belief and with
the 6 mm approach opening per side of before issue 10 (the subtree budget and the motion-check
order of issue 10 included) on the first ``--baseline-seeds`` seeds. Each belief level is
planned twice on the same seeds, with the default search and with the pruned one
(``HandoverConfig(prune=True)``, ``EpisodeConfig.prune_search``), so their times compare in one
run; ``--searches`` keeps one of them.

Run: ``python benchmarks/bench_plan_robust.py [--seeds 100] [--first-seed 50000]
[--levels nominal 5mm] [--searches default pruned]``.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from planning.dual_arm import DualArmCell
from planning.errors import PlanningError, UncertifiedPlanError
from planning.parts import resolve_part
from planning.uncertainty import PlacementBelief
from sim.mujoco.episode_setup import plan_episode
from sim.mujoco.episode_types import EpisodeConfig


def run(obj: str, seeds: range, belief: PlacementBelief | None, cell: DualArmCell, *,
        prune: bool = False) -> dict:
    part = resolve_part(obj)
    mesh = part.mesh
    # The belief levels plan exactly as run_episode does (EpisodeConfig.plan_options); the
    # baseline with the planner's own defaults and no belief.
    kw = (EpisodeConfig(placement_sigma_position=belief.sigma_position,
                        placement_sigma_yaw=belief.sigma_yaw, prune_search=prune).plan_options()
          if belief is not None else {})
    kw["T_table_object"] = part.T_table_object
    search, total, fails, probs = [], [], {"budget": 0, "no plan": 0, "uncertified": 0}, []
    retried = 0
    for seed in seeds:
        t = time.perf_counter()
        try:
            plan, _ = plan_episode(mesh, cell, np.random.default_rng(seed), **kw)
        except UncertifiedPlanError:
            fails["uncertified"] += 1
            continue
        except PlanningError as exc:
            fails["budget" if "budget" in str(exc) else "no plan"] += 1
            total.append(time.perf_counter() - t)
            continue
        total.append(time.perf_counter() - t)
        search.append(plan.planning_time)
        retried += plan.grasp_samples != 600
        if plan.success_probability is not None:
            probs.append(plan.success_probability)
    return {"search": np.array(search), "total": np.array(total), "fails": fails,
            "p": np.array(probs), "retried": retried}


def row(name: str, r: dict, n: int) -> str:
    def dist(v: np.ndarray) -> str:
        if not len(v):
            return "-"
        return f"{np.median(v):5.2f} {np.percentile(v, 95):5.2f} {v.max():5.2f}"
    f = r["fails"]
    p = f"{r['p'].mean():.3f}" if len(r["p"]) else "  -  "
    return (f"{name:<42} {n:>5} {f['budget']:>6} {f['no plan']:>7} {f['uncertified']:>5} "
            f"{r['retried']:>7} {dist(r['search']):>17} {dist(r['total']):>17} {p:>6}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--baseline-seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=50000)
    ap.add_argument("--objects", nargs="+", default=["l_bar", "diamond_l"])
    ap.add_argument("--searches", nargs="+", choices=("default", "pruned"),
                    default=["default", "pruned"],
                    help="the handover searches to time at each belief level")
    ap.add_argument("--levels", nargs="+", choices=("nominal", "5mm"),
                    default=["nominal", "5mm"], help="the belief levels to plan at")
    args = ap.parse_args()
    cell = DualArmCell()
    levels = [(name, belief) for key, name, belief in (
        ("nominal", "nominal (exact belief)", PlacementBelief(0.0, 0.0)),
        ("5mm", "belief 5 mm / 5 deg", PlacementBelief(5e-3, math.radians(5))))
        if key in args.levels]
    print(f"{'object / planner':<42} {'plans':>5} {'budget':>6} {'no plan':>7} {'uncert':>5} "
          f"{'retried':>7} {'search med p95 max s':>17} {'total med p95 max s':>17} "
          f"{'mean P':>6}")
    for obj in args.objects:
        seeds = range(args.first_seed, args.first_seed + args.seeds)
        base = range(args.first_seed, args.first_seed + args.baseline_seeds)
        print(row(f"{obj}: baseline (nominal, 6 mm)", run(obj, base, None, cell), len(base)),
              flush=True)
        for name, belief in levels:
            for search in args.searches:
                label = f"{obj}: {name}" + (", pruned" if search == "pruned" else "")
                print(row(label, run(obj, seeds, belief, cell, prune=search == "pruned"),
                          len(seeds)), flush=True)


if __name__ == "__main__":
    main()
