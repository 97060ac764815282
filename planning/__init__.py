"""Grasp and regrasp planning: object meshes, antipodal grasps, axis groups, ranked triplets.

Modules added later append their imports after this block and their names to ``__all__``
(kept sorted, as ruff's RUF022 asks).
"""

from planning.antipodal import (
    AntipodalConfig,
    finger_sweep_boxes,
    make_ray_intersector,
    plan_grasps,
)
from planning.dual_arm import ArmState, DualArmCell, ObjectCollider, yaw_pose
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
from planning.gripper import Box, HandE
from planning.grouping import canonical_axis, group_by_axis
from planning.handover import (
    GraspStep,
    HandoverConfig,
    Motion,
    RegraspPlan,
    check_motion,
    handover_poses,
    plan_handover,
)
from planning.objects import check_mesh, diamond_l, l_bar, load_mesh
from planning.parts import (
    BUILTIN_PARTS,
    Part,
    get_part,
    load_part,
    part_from_mesh,
    part_names,
    part_triplet,
    resolve_part,
)
from planning.plan_visual import export_plan_glb, plan_scene
from planning.robot_description import (
    UR3E,
    URParameters,
    arm_actuators,
    arm_body,
    arm_mjcf,
    arm_sensors,
    joint_names,
)
from planning.triplets import rank_triplets, triplet_score
from planning.types import Grasp, GraspGroup, Triplet
from planning.ur_kinematics import URKinematics, dh_fk, ur_ik
from planning.visualize import export_grasps_glb, plot_grasps_png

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
