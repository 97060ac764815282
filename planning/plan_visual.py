"""3-D snapshot of a handover plan: arms, grippers, object and table as a trimesh scene / GLB."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from planning.dual_arm import DualArmCell
from planning.errors import ConfigError
from planning.plan import RegraspPlan
from planning.robot_description import LINK_BODIES, link_capsules
from planning.ur_kinematics import dh_link_frames

__all__ = ["export_plan_glb", "plan_figure", "plan_scene", "plot_plan_png"]

_COLORS = {"a": (40, 110, 200, 255), "b": (200, 90, 40, 255)}
_OBJECT_COLOR = (60, 170, 80, 255)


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
    """The cell at the moment grasp ``step`` (0 .. ``len(plan.steps) - 1``) closes on the object.

    Args:
        plan: The plan.
        cell: The cell it was planned in.
        mesh: The object mesh, metres, object frame.
        step: Which grasp.

    Returns:
        A scene in world coordinates (metres): table, object, both arms with their grippers.
    """
    n = len(plan.steps)
    if isinstance(step, bool) or not isinstance(step, int) or not 0 <= step < n:
        raise ConfigError(f"step must be an integer 0 .. {n - 1} (the plan has {n} grasps), "
                          f"got {step!r}")
    s = plan.steps[step]
    scene = trimesh.Scene()
    table = trimesh.creation.box(extents=2.0 * np.asarray(cell.table_half_extents))
    table.apply_translation((*cell.table_center_xy, cell.table_top_z - cell.table_half_extents[2]))
    table.visual.face_colors = (190, 190, 180, 255)
    scene.add_geometry(table, geom_name="table")
    obj = mesh.copy()
    obj.apply_transform(s.T_world_object)
    obj.visual.face_colors = _OBJECT_COLOR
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
    """Write every grasp moment of the plan side by side (along world ``-y``) to one GLB file.

    Args:
        plan: The plan.
        cell: The cell.
        mesh: Object mesh, metres, object frame.
        path: Output ``.glb`` file.
        spacing: Distance between the snapshots, m.

    Returns:
        The path written.
    """
    scene = trimesh.Scene()
    for step in range(len(plan.steps)):
        shift = trimesh.transformations.translation_matrix((0.0, -spacing * step, 0.0))
        for name, geom in plan_scene(plan, cell, mesh, step=step).geometry.items():
            g = geom.copy()
            g.apply_transform(shift)
            scene.add_geometry(g, geom_name=f"step{step + 1}_{name}")
    path = Path(path)
    path.write_bytes(scene.export(file_type="glb"))
    return path


def plan_figure(plan: RegraspPlan, cell: DualArmCell, mesh: trimesh.Trimesh):
    """Every grasp moment of the plan (three, or four for a calibration sequence) as a figure.

    No display and no pyplot state.

    Each panel is the scene of :func:`plan_scene` for one grasp without the table (whose top is
    the bottom of the axes), in world coordinates (mm); a legend names the colours: arm ``a``
    blue, arm ``b`` orange, the object green.

    Args:
        plan: The plan.
        cell: The cell.
        mesh: Object mesh, metres, object frame.

    Returns:
        A ``matplotlib.figure.Figure`` with an Agg canvas.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    n = len(plan.steps)
    fig = Figure(figsize=(5 * n, 5.2))
    FigureCanvasAgg(fig)
    for step in range(n):
        ax = fig.add_subplot(1, n, step + 1, projection="3d")
        scene = plan_scene(plan, cell, mesh, step=step)
        # One collection, so that matplotlib depth-sorts every polygon against every other.
        tris, colors = [], []
        for name, geom in scene.geometry.items():
            if name == "table":
                continue  # a 1 m slab hides everything behind it in matplotlib's sorting
            T, _ = scene.graph[name]
            tris.append(trimesh.transform_points(geom.vertices, T)[geom.faces] * 1e3)
            colors.append(np.asarray(geom.visual.face_colors, float) / 255.0)
        tri = np.concatenate(tris)
        ax.add_collection3d(Poly3DCollection(tri, facecolors=np.concatenate(colors),
                                             linewidths=0))
        lo, hi = tri.reshape(-1, 3).min(0), tri.reshape(-1, 3).max(0)
        lo[2] = cell.table_top_z * 1e3
        center, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo))
        for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), center, strict=True):
            setter(c - half, c + half)
        ax.set_box_aspect((1, 1, 1))
        s = plan.steps[step]
        holder = "table" if s.holder is None else f"arm {s.holder}"
        ax.set_title(f"grasp {step + 1}: arm {s.arm} (object held by {holder})")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_zlabel("z (mm)")
    legend = [Patch(color=np.asarray(_COLORS[arm], float) / 255.0, label=f"arm {arm}")
              for arm in sorted(_COLORS)]
    legend.append(Patch(color=np.asarray(_OBJECT_COLOR, float) / 255.0, label="object"))
    fig.legend(handles=legend, loc="lower center", ncol=len(legend), frameon=False)
    fig.tight_layout(rect=(0.0, 0.05, 1.0, 1.0))
    return fig


def plot_plan_png(plan: RegraspPlan, cell: DualArmCell, mesh: trimesh.Trimesh,
                  path: str | Path, *, dpi: int = 110) -> Path:
    """Write :func:`plan_figure` as a PNG file.

    Args:
        plan: The plan.
        cell: The cell.
        mesh: Object mesh, metres, object frame.
        path: Output ``.png`` file.
        dpi: Resolution.

    Returns:
        The path written.
    """
    out = Path(path)
    plan_figure(plan, cell, mesh).savefig(out, dpi=dpi)
    return out
