"""MuJoCo episodes on the built-in parts: success rate and gtsam error against MuJoCo's truth.

For each part, ``--seeds`` episodes (seeded placement error and plan), each estimated with
gtsam; the table gives the outcome counts, the median and worst position / rotation error of the
successful episodes against MuJoCo's true object pose, and how many are within the issue's
0.2 mm / 0.1 deg. ``--decompositions auto coacd`` adds a run with CoACD collision parts
instead of the exact plane cuts (the comparison of docs/objects.md). Baseline for the times:
the same run's median episode wall time per part.

Run: ``python benchmarks/bench_parts.py [--parts t_bar hex_prism] [--seeds 20] [--first 100]
[--decompositions auto coacd] [--workers 1] [--json out.json]``.
"""

from __future__ import annotations

import argparse
import collections
import concurrent.futures
import json
import math
import multiprocessing
import sys
import time

import numpy as np

from estimator import se3

NEW_PARTS = ("t_bar", "hex_prism", "z_bracket", "stepped_block", "rounded_bracket")


def one_episode(name: str, seed: int, decomposition: str) -> dict:
    from sim.mujoco.contact import ContactSettings
    from sim.mujoco.episode import run_episode

    t = time.perf_counter()
    r = run_episode(name, seed=seed, contact=ContactSettings(object_decomposition=decomposition))
    row = {"part": name, "seed": seed, "decomposition": decomposition,
           "outcome": r.outcome.name, "message": r.message,
           "wall_s": time.perf_counter() - t}
    if r.estimates:
        dp, dr = se3.relative_error(r.T_ref_object_true, r.estimates["gtsam"].T_ref_object)
        row["dp_mm"], row["dr_deg"] = dp * 1e3, math.degrees(dr)
        # The chain of grasp 3 assumes the object did not move in hand b: its slip there, and
        # each closing's disturbance of the holder, are what an error over the bound is checked
        # against (docs/objects.md).
        row["slip_mm"] = float(r.slip[0] * 1e3)
        row["slip_deg"] = math.degrees(float(r.slip[1]))
        row["disturbance_deg"] = [math.degrees(float(g.holder_disturbance[1]))
                                  for g in r.grasps]
        row["width_mm"] = [float(g.width * 1e3) for g in r.grasps]
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--parts", nargs="+", default=list(NEW_PARTS))
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--first", type=int, default=100, help="first seed (not used in tests)")
    parser.add_argument("--decompositions", nargs="+", default=["auto"],
                        choices=("auto", "exact", "coacd"))
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--json", default=None, help="also write every episode's row here")
    args = parser.parse_args()
    jobs = [(p, s, d) for d in args.decompositions for p in args.parts
            for s in range(args.first, args.first + args.seeds)]
    rows = []

    def done(row: dict) -> None:
        rows.append(row)
        print(f"  {row['part']} ({row['decomposition']}) seed {row['seed']}: {row['outcome']} "
              f"{row.get('dp_mm', math.nan):.4f} mm {row.get('dr_deg', math.nan):.4f} deg "
              f"slip in b {row.get('slip_mm', math.nan):.3f} mm "
              f"{row.get('slip_deg', math.nan):.3f} deg {row['message'][:160]}",
              file=sys.stderr, flush=True)

    if args.workers > 0:
        ctx = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(args.workers, mp_context=ctx) as pool:
            for f in concurrent.futures.as_completed([pool.submit(one_episode, *j)
                                                      for j in jobs]):
                done(f.result())
    else:
        for j in jobs:
            done(one_episode(*j))
    rows.sort(key=lambda r: (args.decompositions.index(r["decomposition"]),
                             args.parts.index(r["part"]), r["seed"]))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    print(f"seeds {args.first}..{args.first + args.seeds - 1}, gtsam against MuJoCo's truth")
    print(f"{'part':16s} {'parts':>6s} {'ok':>5s} {'median mm':>10s} {'max mm':>8s} "
          f"{'median deg':>11s} {'max deg':>8s} {'<=0.2mm&0.1deg':>15s} {'wall s':>7s}  failures")
    for dec, part in ((d, p) for d in args.decompositions for p in args.parts):
        mine = [r for r in rows if r["part"] == part and r["decomposition"] == dec]
        ok = [r for r in mine if r["outcome"] == "SUCCESS"]
        dp = np.array([r["dp_mm"] for r in ok]) if ok else np.full(1, np.nan)
        dr = np.array([r["dr_deg"] for r in ok]) if ok else np.full(1, np.nan)
        within = sum(r["dp_mm"] <= 0.2 and r["dr_deg"] <= 0.1 for r in ok)
        fails = collections.Counter(r["outcome"] for r in mine if r["outcome"] != "SUCCESS")
        wall = float(np.median([r["wall_s"] for r in mine]))
        print(f"{part:16s} {dec:>6s} {len(ok):2d}/{len(mine):<2d} {np.median(dp):10.4f} "
              f"{dp.max():8.4f} {np.median(dr):11.4f} {dr.max():8.4f} "
              f"{within:>9d}/{len(mine):<5d} {wall:7.1f}  "
              f"{dict(fails) or ''}")


if __name__ == "__main__":
    main()
