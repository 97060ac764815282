"""Real-time factor of a MuJoCo regrasp episode and the control loop's cost per physics step.

Baseline: ``mj_step`` alone on the same scene (arms parked, servos off), measured in the same
run. Run: ``python benchmarks/bench_episode.py [--object l_bar] [--steps 3000]``.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from planning.dual_arm import DualArmCell
from planning.parts import get_part, part_names
from sim.mujoco.episode import plan_episode, run_episode
from sim.mujoco.scene import cell_xml, object_model


def bare_step_time(mesh, cell: DualArmCell, steps: int) -> float:
    T = np.eye(4)
    T[:3, 3] = cell.pick_center
    model = mujoco.MjModel.from_xml_string(cell_xml(object_model(mesh), T, cell=cell))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    t = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(model, data)
    return (time.perf_counter() - t) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--object", choices=part_names(), default="l_bar")
    parser.add_argument("--steps", type=int, default=3000)
    args = parser.parse_args()
    part = get_part(args.object)
    mesh = part.mesh
    cell = DualArmCell()
    t = time.perf_counter()
    plan = plan_episode(mesh, cell, np.random.default_rng(0), T_table_object=part.T_table_object)
    t_plan = time.perf_counter() - t
    bare = bare_step_time(mesh, cell, args.steps)
    result = run_episode(part, seed=0, plan=plan, cell=cell)
    per_step = result.wall_time / max(result.steps, 1)
    rows = [
        ("mj_step alone (baseline)", bare, 1e-3 / bare, 1.0),
        ("episode step (control + mj_step)", per_step, result.sim_time / result.wall_time,
         per_step / bare),
    ]
    print(f"object {args.object}, outcome {result.outcome.name}, {result.steps} steps, "
          f"{result.sim_time:.2f} s simulated, planning {t_plan:.2f} s")
    print(f"{'':36s} {'us/step':>9s} {'RTF':>7s} {'x baseline':>11s}")
    for name, dt, rtf, ratio in rows:
        print(f"{name:36s} {dt * 1e6:9.1f} {rtf:7.1f} {ratio:11.2f}")
    print(f"{'control overhead per step':36s} {(per_step - bare) * 1e6:9.1f}")


if __name__ == "__main__":
    main()
