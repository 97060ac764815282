"""Grasp-planning time: L bar and a ~40k-triangle subdivision of it, embree vs pure python.

Run from the project root: ``python benchmarks/bench_planning.py``. The pure-python ray caster
is the baseline measured in the same run; the ratio column is baseline time / embree time.
``time s`` is the best warm call (trimesh's cached mesh properties, e.g. facets, already
computed); ``cold s`` is the first call on a fresh copy of the mesh, which pays for them.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import trimesh

from planning import HandE, group_by_axis, l_bar, plan_grasps, rank_triplets

TARGETS = {"l_bar": 0.3, "l_bar_40k": 2.0}


def fine_l_bar(target_faces: int = 40_000) -> trimesh.Trimesh:
    """The L bar split by repeated midpoint subdivision until it has ~target_faces faces."""
    coarse = l_bar()
    for max_edge in np.geomspace(5e-3, 1e-3, 40):
        vertices, faces = trimesh.remesh.subdivide_to_size(coarse.vertices, coarse.faces,
                                                           max_edge)
        if len(faces) >= target_faces:
            return trimesh.Trimesh(vertices, faces)
    raise RuntimeError("could not reach the target face count")


def best_time(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return min(times), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--samples", type=int, default=400)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    gripper = HandE()
    meshes = {"l_bar": l_bar(), "l_bar_40k": fine_l_bar()}
    header = (f"{'mesh':<10} {'faces':>6} {'engine':<7} {'samples':>7} {'grasps':>6} "
              f"{'groups':>6} {'best':>6} {'cold s':>7} {'time s':>7} {'py/embree':>9} "
              f"{'target s':>8} ok")
    print(header)
    print("-" * len(header))
    for name, mesh in meshes.items():
        results, cold = {}, {}
        for engine in ("embree", "python"):
            def run(engine=engine, mesh=mesh):
                return plan_grasps(mesh, gripper, np.random.default_rng(0),
                                   n_samples=args.samples, ray_engine=engine)
            fresh = mesh.copy()
            cold[engine] = best_time(lambda engine=engine, fresh=fresh: run(engine, fresh), 1)[0]
            repeats = args.repeats if engine == "embree" else 1
            results[engine] = best_time(run, repeats)
        base = results["python"][0]
        for engine, (seconds, grasps) in results.items():
            groups = group_by_axis(grasps)
            best = rank_triplets(groups)[0].score
            target = TARGETS[name] if engine == "embree" else float("nan")
            ok = "yes" if engine == "embree" and seconds < target else (
                "-" if engine == "python" else "NO")
            print(f"{name:<10} {len(mesh.faces):>6} {engine:<7} {args.samples:>7} "
                  f"{len(grasps):>6} {len(groups):>6} {best:>6.3f} {cold[engine]:>7.3f} "
                  f"{seconds:>7.3f} "
                  f"{base / seconds:>9.1f} {target:>8.1f} {ok}")


if __name__ == "__main__":
    main()
