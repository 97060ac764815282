"""3-D snapshot of a handover plan: arms, grippers, object and table as a trimesh scene / GLB."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from planning.dual_arm import DualArmCell
from planning.handover import RegraspPlan
from planning.robot_description import LINK_BODIES, link_capsules
from planning.ur_kinematics import dh_link_frames

__all__ = ["export_plan_glb", "plan_scene"]

_COLORS = {"a": (40, 110, 200, 255), "b": (200, 90, 40, 255)}


def _capsule(radius: float, p0: np.ndarray, p1: np.ndarray) -> trimesh.Trimesh:
    axis = p1 - p0
    length = float(np.linalg.norm(axis))
    mesh = trimesh.creation.capsule(height=length, radius=radius, count=[8, 8])
    T = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], axis / length)
    T[:3, 3] = 0.5 * (p0 + p1)
    mesh.apply_transform(T)
    return mesh


def _arm_meshes(cell: DualArmCell, arm: str, q: np.ndarray, width: float) -> list[trimesh.Trimesh]:
    frames = cell.T_world_base[arm] @ dh_link_frames(q, cell.params)
    out = []
    for cap in link_capsules(cell.params):
        T = frames[LINK_BODIES.index(cap.body)]
        p0 = T[:3, :3] @ np.asarray(cap.p_from) + T[:3, 3]
        p1 = T[:3, :3] @ np.asarray(cap.p_to) + T[:3, 3]
        out.append(_capsule(cap.radius, p0, p1))
    T_world_grasp = frames[LINK_BODIES.index("hand")] @ cell.gripper.T_flange_grasp
    for box in cell.gripper.boxes(min(max(width, 0.0), cell.gripper.stroke)):
        out.append(trimesh.creation.box(extents=2.0 * box.half_extents,
                                        transform=T_world_grasp @ box.T_grasp_box))
    for m in out:
        m.visual.face_colors = _COLORS.get(arm, (150, 150, 150, 255))
    return out


def plan_scene(plan: RegraspPlan, cell: DualArmCell, mesh: trimesh.Trimesh, *,
               step: int) -> trimesh.Scene:
    """The cell at the moment grasp ``step`` (0, 1, 2) closes on the object.

    Args:
        plan: The plan.
        cell: The cell it was planned in.
        mesh: The object mesh, metres, object frame.
        step: Which grasp.

    Returns:
        A scene in world coordinates (metres): table, object, both arms with their grippers.
    """
    if step not in (0, 1, 2):
        raise ValueError(f"step must be 0, 1 or 2, got {step!r}")
    s = plan.steps[step]
    scene = trimesh.Scene()
    table = trimesh.creation.box(extents=2.0 * np.asarray(cell.table_half_extents))
    table.apply_translation((*cell.table_center_xy, cell.table_top_z - cell.table_half_extents[2]))
    table.visual.face_colors = (190, 190, 180, 255)
    scene.add_geometry(table, geom_name="table")
    obj = mesh.copy()
    obj.apply_transform(s.T_world_object)
    obj.visual.face_colors = (60, 170, 80, 255)
    scene.add_geometry(obj, geom_name="object")
    poses = {s.arm: (s.q_grasp, s.grasp.width)}
    if s.holder is not None:
        holder_grasp = plan.steps[step - 1].grasp
        poses[s.holder] = (s.q_holder, holder_grasp.width)
    for arm in cell.arms:
        q, width = poses.get(arm, (plan.q_home[arm], cell.gripper.stroke))
        for k, m in enumerate(_arm_meshes(cell, arm, q, width)):
            scene.add_geometry(m, geom_name=f"{arm}_{k}")
    return scene


def export_plan_glb(plan: RegraspPlan, cell: DualArmCell, mesh: trimesh.Trimesh,
                    path: str | Path, *, spacing: float = 1.2) -> Path:
    """Write the three grasp moments side by side (along world ``-y``) to one GLB file.

    Args:
        plan: The plan.
        cell: The cell.
        mesh: Object mesh, metres, object frame.
        path: Output ``.glb`` file.
        spacing: Distance between the three snapshots, m.

    Returns:
        The path written.
    """
    scene = trimesh.Scene()
    for step in range(3):
        shift = trimesh.transformations.translation_matrix((0.0, -spacing * step, 0.0))
        for name, geom in plan_scene(plan, cell, mesh, step=step).geometry.items():
            g = geom.copy()
            g.apply_transform(shift)
            scene.add_geometry(g, geom_name=f"step{step + 1}_{name}")
    path = Path(path)
    path.write_bytes(scene.export(file_type="glb"))
    return path
