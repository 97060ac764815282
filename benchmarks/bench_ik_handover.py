"""IK throughput (analytic numpy vs pinocchio damped least squares) and handover search time.

Run from the repository root: ``python benchmarks/bench_ik_handover.py``. Both IK methods solve
the same random reachable jaw poses (FK of random joint angles) in the same run; a solve
succeeds when its FK is within 1e-9 (analytic) / 1e-6 (iterative, its stopping tolerance) of the
target. The plan search uses the real grasp planner on the L bar at random table placements.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin

from planning import HandE, group_by_axis, l_bar, plan_grasps, rank_triplets
from planning.dual_arm import DualArmCell, yaw_pose
from planning.handover import plan_handover
from planning.robot_description import UR3E
from planning.ur_kinematics import URKinematics


def clik(kin: URKinematics, T_target: np.ndarray, q0: np.ndarray, *, iters: int = 500,
         damping: float = 1e-3, step: float = 0.5,
         tol: float = 1e-6) -> tuple[np.ndarray, bool]:
    """Damped least squares on the body-frame log error of the TCP (pinocchio's CLIK example)."""
    model, data, frame = kin.model, kin.model.createData(), kin.grasp_frame
    target = pin.SE3(T_target)
    q = q0.copy()
    for _ in range(iters):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacement(model, data, frame)
        iMd = data.oMf[frame].actInv(target)
        err = pin.log6(iMd).vector
        if np.linalg.norm(err) < tol:
            return q, True
        J = pin.computeFrameJacobian(model, data, q, frame, pin.ReferenceFrame.LOCAL)
        J = -pin.Jlog6(iMd.inverse()) @ J
        dq = -J.T @ np.linalg.solve(J @ J.T + damping * np.eye(6), err)
        q = np.clip(pin.integrate(model, q, step * dq), model.lowerPositionLimit,
                    model.upperPositionLimit)
    return q, False


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--poses", type=int, default=5000)
    parser.add_argument("--clik-poses", type=int, default=300)
    parser.add_argument("--plans", type=int, default=10)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    kin = URKinematics(gripper=HandE())
    q = rng.uniform(UR3E.lower, UR3E.upper, size=(args.poses, 6))
    T = kin.fk_grasp(q)

    kin.ik_grasp(T[:10])
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        sol, valid = kin.ik_grasp(T)
        best = min(best, time.perf_counter() - t0)
    err = np.abs(kin.fk_grasp(sol) - T[:, None]).max(axis=(-1, -2))
    ok = (valid & (err < 1e-9)).any(axis=1)
    analytic_rate = args.poses / best
    branches = valid.sum(axis=1).mean()

    n1 = min(args.clik_poses, args.poses)
    t0 = time.perf_counter()
    for k in range(n1):
        kin.ik_grasp(T[k])
    single_rate = n1 / (time.perf_counter() - t0)

    q_home = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
    t0 = time.perf_counter()
    clik_ok = 0
    for k in range(n1):
        _, success = clik(kin, T[k], q_home)
        clik_ok += success
    clik_rate = n1 / (time.perf_counter() - t0)
    # The baseline's favourable case: targets within 0.5 rad per joint of its seed.
    T_near = kin.fk_grasp(q_home + rng.uniform(-0.5, 0.5, size=(n1, 6)))
    t0 = time.perf_counter()
    near_ok = sum(clik(kin, T_near[k], q_home)[1] for k in range(n1))
    near_rate = n1 / (time.perf_counter() - t0)

    print("IK of random reachable UR3e jaw poses")
    print(f"{'method':<38}{'poses/s':>12}{'us/pose':>10}{'success':>9}{'vs CLIK':>9}")
    rows = [
        ("analytic, batched numpy (8 branches)", analytic_rate, ok.mean()),
        ("analytic, one pose per call", single_rate, ok[:n1].mean()),
        ("pinocchio DLS from home (baseline)", clik_rate, clik_ok / n1),
        ("pinocchio DLS, targets near home", near_rate, near_ok / n1),
    ]
    for name, rate, succ in rows:
        print(f"{name:<38}{rate:>12.0f}{1e6 / rate:>10.1f}{100 * succ:>8.1f}%"
              f"{rate / clik_rate:>8.0f}x")
    print(f"valid branches per pose (analytic): {branches:.2f}; "
          f"max FK error of a valid branch: {err[valid].max():.1e} m")

    mesh = l_bar()
    t0 = time.perf_counter()
    grasps = plan_grasps(mesh, HandE(), rng)
    triplets = rank_triplets(group_by_axis(grasps))
    t_grasps = time.perf_counter() - t0
    cell = DualArmCell()
    times, expansions = [], []
    for _ in range(args.plans):
        x, y = np.asarray(cell.pick_center[:2]) + rng.uniform(-0.03, 0.03, size=2)
        T_table = yaw_pose(x, y, cell.table_top_z, rng.uniform(-np.pi, np.pi))
        t0 = time.perf_counter()
        plan = plan_handover(triplets, mesh, T_table, cell, rng)
        times.append(time.perf_counter() - t0)
        expansions.append(plan.expansions)
    print()
    print(f"Handover search, L bar ({len(grasps)} grasps, {len(triplets)} triplets, grasp "
          f"planning {t_grasps:.2f} s), {args.plans} random table placements:")
    print(f"{'':<16}{'mean':>10}{'max':>10}{'target':>10}")
    print(f"{'search time s':<16}{np.mean(times):>10.3f}{np.max(times):>10.3f}{5.0:>10.1f}")
    print(f"{'expansions':<16}{np.mean(expansions):>10.1f}{np.max(expansions):>10.0f}")


if __name__ == "__main__":
    main()
