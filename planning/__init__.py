"""Grasp and regrasp planning: object meshes, antipodal grasps, axis groups, ranked triplets.

Modules added later add their public names to ``_LAZY`` and ``__all__`` (kept sorted, as
ruff's RUF022 asks).
"""

from planning.errors import (
    ConfigError,
    MeshDuplicateFacesError,
    MeshError,
    MeshNotWatertightError,
    MeshScaleError,
    MeshSelfIntersectionError,
    MeshVolumeError,
    MeshWindingError,
    NoGraspError,
    NoHandoverPlanError,
    NoTripletError,
    PlanningError,
    UnknownObjectError,
    UnreachablePoseError,
)

#: The public names of the submodules, by submodule: imported on first use, so that ``import
#: planning`` (and ``planning.errors``, which every package's errors derive from) does not load
#: trimesh, coal and pinocchio (1.7 s) for a user who needs none of them.
_LAZY = {
    **dict.fromkeys(("AntipodalConfig", "finger_sweep_boxes", "make_ray_intersector",
                     "plan_grasps"), "antipodal"),
    **dict.fromkeys(("ArmState", "DualArmCell", "ObjectCollider", "yaw_pose"), "dual_arm"),
    **dict.fromkeys(("Box", "HandE"), "gripper"),
    **dict.fromkeys(("canonical_axis", "group_by_axis"), "grouping"),
    **dict.fromkeys(("GraspStep", "HandoverConfig", "Motion", "RegraspPlan", "check_motion",
                     "handover_poses", "plan_handover"), "handover"),
    **dict.fromkeys(("check_mesh", "diamond_l", "l_bar", "load_mesh"), "objects"),
    **dict.fromkeys(("BUILTIN_PARTS", "Part", "get_part", "load_part", "part_from_mesh",
                     "part_names", "part_triplet", "resolve_part"), "parts"),
    **dict.fromkeys(("export_plan_glb", "plan_scene"), "plan_visual"),
    **dict.fromkeys(("UR3E", "URParameters", "arm_actuators", "arm_body", "arm_mjcf",
                     "arm_sensors", "joint_names"), "robot_description"),
    **dict.fromkeys(("rank_triplets", "triplet_score"), "triplets"),
    **dict.fromkeys(("Grasp", "GraspGroup", "Triplet"), "types"),
    **dict.fromkeys(("URKinematics", "dh_fk", "ur_ik"), "ur_kinematics"),
    **dict.fromkeys(("export_grasps_glb", "plot_grasps_png"), "visualize"),
}


def __getattr__(name: str) -> object:
    import importlib

    module = _LAZY.get(name)
    if module is not None:
        return getattr(importlib.import_module(f"planning.{module}"), name)
    try:  # a submodule, as planning.<name> was before the names became lazy
        return importlib.import_module(f"planning.{name}")
    except ModuleNotFoundError as exc:
        if exc.name != f"planning.{name}":
            raise
    raise AttributeError(f"module 'planning' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)


__all__ = [
    "BUILTIN_PARTS",
    "UR3E",
    "AntipodalConfig",
    "ArmState",
    "Box",
    "ConfigError",
    "DualArmCell",
    "Grasp",
    "GraspGroup",
    "GraspStep",
    "HandE",
    "HandoverConfig",
    "MeshDuplicateFacesError",
    "MeshError",
    "MeshNotWatertightError",
    "MeshScaleError",
    "MeshSelfIntersectionError",
    "MeshVolumeError",
    "MeshWindingError",
    "Motion",
    "NoGraspError",
    "NoHandoverPlanError",
    "NoTripletError",
    "ObjectCollider",
    "Part",
    "PlanningError",
    "RegraspPlan",
    "Triplet",
    "URKinematics",
    "URParameters",
    "UnknownObjectError",
    "UnreachablePoseError",
    "arm_actuators",
    "arm_body",
    "arm_mjcf",
    "arm_sensors",
    "canonical_axis",
    "check_mesh",
    "check_motion",
    "dh_fk",
    "diamond_l",
    "export_grasps_glb",
    "export_plan_glb",
    "finger_sweep_boxes",
    "get_part",
    "group_by_axis",
    "handover_poses",
    "joint_names",
    "l_bar",
    "load_mesh",
    "load_part",
    "make_ray_intersector",
    "part_from_mesh",
    "part_names",
    "part_triplet",
    "plan_grasps",
    "plan_handover",
    "plan_scene",
    "plot_grasps_png",
    "rank_triplets",
    "resolve_part",
    "triplet_score",
    "ur_ik",
    "yaw_pose",
]
