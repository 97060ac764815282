"""Joint waypoints that keep the jaw on a straight line (a robot's linear move, ``moveL``).

A motion interpolated in joint space moves the jaw along a curve: between a UR3e's approach
pose 60 mm above a grasp and the grasp, the curve left the straight line by up to 2.6 mm along
the jaw axis (measured on ``stepped_block`` plans, docs/simulation.md), half the 5 mm that a
40 mm part leaves each open finger of the 50 mm stroke. The planner's approach check
(:mod:`planning.uncertainty`) sweeps the open fingers along the straight line, so the motion
that executes it must follow that line too. The line is sampled every ``spacing`` metres and
solved by the analytic IK on the branch nearest the previous waypoint; a joint-space segment
between waypoints ``h`` apart leaves the line by about ``deviation * (h / length)**2``
(0.7 µm for the 60 mm approach at 1 mm).
"""

from __future__ import annotations

import math

import numpy as np

from estimator import se3
from planning.dual_arm import DualArmCell
from planning.errors import ConfigError

__all__ = ["straight_line_waypoints"]


def straight_line_waypoints(cell: DualArmCell, arm: str, q_from: np.ndarray, q_to: np.ndarray,
                            *, spacing: float = 1e-3, max_joint_step: float = 0.1,
                            ) -> np.ndarray | None:
    """Joint angles along the straight jaw line from ``fk(q_from)`` to ``fk(q_to)``.

    The jaw position moves linearly and its rotation at a constant rate about one axis (the
    geodesic), both in the world frame of ``cell``.

    Args:
        cell: The modelled cell (its FK and IK).
        arm: The moving arm.
        q_from: ``(6,)`` start angles, rad.
        q_to: ``(6,)`` end angles, rad (the last waypoint is exactly ``q_to``).
        spacing: Largest jaw travel between two waypoints, m (rotation counted at 0.1 m per rad).
        max_joint_step: Largest joint change between two waypoints, rad: a larger one means the
            line crosses a singularity or leaves the branch of ``q_to``.

    Returns:
        ``(K + 1, 6)`` angles, rad, from ``q_from`` to ``q_to``; ``None`` if some waypoint has
        no IK solution, or no branch continues within ``max_joint_step`` (the caller then moves
        in joint space).

    Raises:
        ConfigError: ``spacing`` or ``max_joint_step`` not a positive finite number, or angles
            not of shape ``(6,)``.
    """
    for name, v in (("spacing", spacing), ("max_joint_step", max_joint_step)):
        if isinstance(v, bool) or not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ConfigError(f"{name} must be a positive finite number, got {v!r}")
    q0, q1 = np.asarray(q_from, dtype=float), np.asarray(q_to, dtype=float)
    if q0.shape != (6,) or q1.shape != (6,):
        raise ConfigError(f"joint angles must have shape (6,), got {q0.shape} and {q1.shape}")
    T0, T1 = cell.fk_grasp(arm, q0), cell.fk_grasp(arm, q1)
    dR = T0[:3, :3].T @ T1[:3, :3]
    w = se3.log(se3.make_pose(dR, np.zeros(3)))[:3]  # rotation vector of dR (start frame)
    travel = float(np.linalg.norm(T1[:3, 3] - T0[:3, 3])) + 0.1 * float(np.linalg.norm(w))
    n = max(1, math.ceil(travel / spacing))
    u = np.arange(1, n) / n
    T = np.empty((len(u), 4, 4))
    for i, s in enumerate(u):
        T[i] = se3.make_pose(T0[:3, :3] @ se3.exp(np.concatenate([s * w, np.zeros(3)]))[:3, :3],
                             T0[:3, 3] + s * (T1[:3, 3] - T0[:3, 3]))
    path = [q0]
    if len(T):
        sols, valid = cell.ik_grasp(arm, T)
        for k in range(len(T)):
            if not valid[k].any():
                return None
            cand = sols[k][valid[k]]
            # The branch nearest the previous waypoint, angles compared modulo 2 pi.
            d = np.angle(np.exp(1j * (cand - path[-1])))
            j = int(np.argmin(np.abs(d).max(axis=1)))
            if np.abs(d[j]).max() > max_joint_step:
                return None
            path.append(path[-1] + d[j])
    if np.abs(q1 - path[-1]).max() > max_joint_step:
        return None
    path.append(q1)
    return np.array(path)
