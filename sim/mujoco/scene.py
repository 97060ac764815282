"""MuJoCo scenes as MJCF text: the two-arm cell, and a floating hand for contact studies.

The robot comes from :mod:`planning.robot_description` (the same XML pinocchio loads), placed
as in :class:`planning.dual_arm.DualArmCell`; the object is a free body made of the convex
parts of :func:`sim.mujoco.convex.convex_parts`, with the mass properties of the *whole* mesh (the
parts may overlap, so their own inertias would not add up).

Collision filtering (``contype``/``conaffinity``): the object collides with the pads, the hand
bodies and the table; pads and hands collide with the object and the table; arm links collide
with nothing (the planner checks them). Two grippers never collide with each other: a plan
that makes them touch is the planner's error, not a physics event to simulate.

Contact settings are chosen by measurement (``docs/simulation.md``): elliptic friction cones,
``impratio`` 10, ``noslip_iterations`` 2 (removes the creep of a held object), pads with
``condim`` 4 (sliding and torsional friction, so an off-centre hold does not spin). Not 6: a
pad touches a flat face at several contact points, whose normal forces already resist rolling;
MuJoCo's per-point rolling friction shares the elliptic cone with the sliding friction, and with
``mu_roll = 1e-4 m`` the rolling moments of a held object saturated the cone of every pad contact,
leaving the grasp in a sliding state in which a second, compliant hand slowly spun the object
(``docs/simulation.md``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import mujoco
import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from estimator import se3
from planning.dual_arm import DualArmCell
from planning.gripper import HandE
from planning.robot_description import FINGER_JOINTS, arm_body, arm_sensors, joint_names
from sim.errors import SceneError
from sim.mujoco.contact import ContactSettings
from sim.mujoco.convex import ConvexDecomposition, convex_parts

__all__ = [
    "ObjectModel",
    "SceneIndex",
    "body_pose",
    "cell_xml",
    "floating_hand_xml",
    "object_model",
    "site_pose",
]

_OBJECT_BITS = (1, 1 | 2)  # contype, conaffinity of object geoms
_ROBOT_BITS = (2, 1)  # pads and hand bodies: touch the object and the table only
_TABLE_BITS = (1, 2)


#: MuJoCo's integrators (``mjtIntegrator``), as the MJCF ``integrator`` attribute spells them.


@dataclass(frozen=True, eq=False)
class ObjectModel:
    """The object as the simulator sees it.

    Attributes:
        mesh: Watertight mesh, metres, object frame.
        decomposition: Its convex parts (object frame).
        mass: kg.
        com: ``(3,)`` centre of mass, object frame, m.
        inertia: ``(3, 3)`` inertia about the centre of mass, object-frame axes, kg·m².
    """

    mesh: trimesh.Trimesh
    decomposition: ConvexDecomposition
    mass: float
    com: np.ndarray
    inertia: np.ndarray


def object_model(mesh: trimesh.Trimesh, *, density: float = 2700.0,
                 decomposition: str = "auto") -> ObjectModel:
    """Convex parts and mass properties of a watertight mesh (metres) at ``density`` kg/m³.

    Mass, centre of mass and inertia are integrated over the mesh itself (trimesh), not over
    the convex parts, which may overlap (CoACD) or, summed, count shared volume twice.
    ``decomposition`` is the method of :func:`sim.mujoco.convex.convex_parts`.
    """
    if not (np.isfinite(density) and density > 0):
        raise SceneError(f"density {density!r} kg/m^3 must be positive")
    decomposition = convex_parts(mesh, method=decomposition)
    m = mesh.copy()
    m.density = density
    return ObjectModel(mesh=mesh, decomposition=decomposition, mass=float(m.mass),
                       com=np.asarray(m.center_mass, float),
                       inertia=np.asarray(m.moment_inertia, float))


def _fmt(values: object) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _set_pose(el: ET.Element, T: np.ndarray) -> None:
    el.set("pos", _fmt(T[:3, 3]))
    el.set("quat", _fmt(Rotation.from_matrix(T[:3, :3]).as_quat(scalar_first=True)))


def _contact_attrs(el: ET.Element, s: ContactSettings, bits: tuple[int, int], *,
                   pad: bool) -> None:
    el.set("contype", str(bits[0]))
    el.set("conaffinity", str(bits[1]))
    el.set("condim", str(s.pad_condim))
    el.set("friction", _fmt(s.friction if pad else s.object_friction))
    el.set("solref", _fmt(s.solref))
    el.set("solimp", _fmt(s.solimp))


def _header(model: str, s: ContactSettings) -> tuple[ET.Element, ET.Element, ET.Element]:
    root = ET.Element("mujoco", model=model)
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    option = ET.SubElement(
        root, "option", timestep=repr(s.timestep), integrator=s.integrator, cone=s.cone,
        impratio=repr(s.impratio), noslip_iterations=str(s.noslip_iterations),
        iterations=str(s.solver_iterations), tolerance="1e-10",
    )
    if not s.native_ccd:
        ET.SubElement(option, "flag", nativeccd="disable")
    visual = ET.SubElement(root, "visual")
    ET.SubElement(visual, "quality", shadowsize="1024")
    ET.SubElement(visual, "global", offwidth="1280", offheight="960")
    asset = ET.SubElement(root, "asset")
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", pos="0.4 0 1.5", dir="0 0 -1", directional="true")
    return root, asset, world


def _object_body(parent: ET.Element, asset: ET.Element, obj: ObjectModel, s: ContactSettings,
                 T_world_object: np.ndarray) -> None:
    body = ET.SubElement(parent, "body", name="object")
    _set_pose(body, T_world_object)
    ET.SubElement(body, "freejoint", name="object_free")
    # Principal axes of the inertia, so that MuJoCo gets it exactly (fullinertia is re-diagonalised
    # by the compiler anyway, but this keeps the XML readable).
    ET.SubElement(body, "inertial", pos=_fmt(obj.com), mass=repr(obj.mass),
                  fullinertia=_fmt(obj.inertia[[0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]]))
    for k, part in enumerate(obj.decomposition.parts):
        name = f"object_part{k}"
        ET.SubElement(asset, "mesh", name=name, vertex=_fmt(part.vertices),
                      face=" ".join(str(int(i)) for i in np.ravel(part.faces)))
        geom = ET.SubElement(body, "geom", name=name, type="mesh", mesh=name,
                             rgba="0.3 0.5 0.9 1", mass="0")
        # Mass comes from the explicit inertial; a massless geom keeps the compiler from
        # adding the (overlapping) parts' volumes.
        _contact_attrs(geom, s, _OBJECT_BITS, pad=False)
    ET.SubElement(body, "site", name="object_frame", size="0.004")


def _robotise(body: ET.Element, prefix: str, s: ContactSettings) -> None:
    """Contact bits of one arm: pads and hand body touch the object, links touch nothing."""
    for geom in body.iter("geom"):
        name = geom.get("name", "")
        if name in (prefix + "finger_left_pad", prefix + "finger_right_pad",
                    prefix + "hand_body"):
            _contact_attrs(geom, s, _ROBOT_BITS, pad=True)
        else:
            geom.set("contype", "0")
            geom.set("conaffinity", "0")


def _couple_fingers(root: ET.Element, prefix: str) -> None:
    """The Hand-E's fingers are geared together: right travel = left travel."""
    equality = root.find("equality")
    if equality is None:
        equality = ET.SubElement(root, "equality")
    left, right = (prefix + j for j in FINGER_JOINTS)
    ET.SubElement(equality, "joint", joint1=right, joint2=left, polycoef="0 1 0 0 0",
                  solref="0.002 1")


def _table(world: ET.Element, cell: DualArmCell, s: ContactSettings) -> None:
    half = np.asarray(cell.table_half_extents, dtype=float)
    geom = ET.SubElement(world, "geom", name="table", type="box", size=_fmt(half),
                         pos=_fmt([*cell.table_center_xy, cell.table_top_z - half[2]]),
                         rgba="0.75 0.7 0.6 1")
    _contact_attrs(geom, s, _TABLE_BITS, pad=False)


def cell_xml(
    obj: ObjectModel,
    T_world_object: np.ndarray,
    *,
    cell: DualArmCell | None = None,
    settings: ContactSettings | None = None,
) -> str:
    """The two-arm cell with its table and a free object, as MJCF text.

    Each arm ``<arm>`` (``cell.arms``) gets the prefix ``"<arm>_"``, torque motors on its six
    joints and force motors on its two fingers (named ``<prefix><joint>_motor``; the
    controllers of :mod:`sim.mujoco.controller` compute the torques), and the wrist sensors
    ``<prefix>ft_force``/``<prefix>ft_torque`` at the site ``<prefix>ft`` (flange, between the
    arm and the hand), and a joint equality that gears its two fingers together.

    Args:
        obj: The object (see :func:`object_model`).
        T_world_object: ``(4, 4)`` initial object pose in the world, m.
        cell: Base placements, table; default :class:`planning.dual_arm.DualArmCell`.
        settings: Solver and contact settings; default :class:`ContactSettings`.

    Returns:
        MJCF text.
    """
    cell = cell or DualArmCell()
    s = settings or ContactSettings()
    root, asset, world = _header("dual_ur3e_hande", s)
    _table(world, cell, s)
    actuator = ET.Element("actuator")
    sensor = ET.Element("sensor")
    for arm in cell.arms:
        prefix = f"{arm}_"
        body = arm_body(prefix=prefix, gripper=cell.gripper, params=cell.params)
        _set_pose(body, cell.T_world_base[arm])
        _robotise(body, prefix, s)
        world.append(body)
        for j, limit in zip(joint_names(prefix), cell.params.efforts, strict=True):
            ET.SubElement(actuator, "motor", name=j + "_motor", joint=j,
                          ctrlrange=_fmt((-limit, limit)))
        for j in FINGER_JOINTS:
            ET.SubElement(actuator, "motor", name=prefix + j + "_motor", joint=prefix + j,
                          ctrlrange=_fmt((-cell.gripper.max_force, cell.gripper.max_force)))
        sensor.extend(arm_sensors(prefix=prefix))
        _couple_fingers(root, prefix)
    _object_body(world, asset, obj, s, T_world_object)
    root.append(actuator)
    root.append(sensor)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


def floating_hand_xml(
    obj: ObjectModel,
    T_world_object: np.ndarray,
    T_world_grasp: np.ndarray,
    *,
    gripper: HandE | None = None,
    settings: ContactSettings | None = None,
    gravity: bool = True,
) -> str:
    """One gripper on a mocap body (an infinitely stiff arm) and a free object, as MJCF text.

    The hand of :func:`planning.robot_description.arm_body` (prefix ``"h_"``) hangs from the mocap
    body ``h_mount`` placed so that its grasp frame is at ``T_world_grasp``; its fingers have force
    motors and it carries the wrist sensors. No table: the object floats until gripped (or
    falls, with ``gravity``).

    Args:
        obj: The object.
        T_world_object: ``(4, 4)`` initial object pose, m.
        T_world_grasp: ``(4, 4)`` initial jaw pose, m.
        gripper: The gripper; default :class:`planning.gripper.HandE`.
        settings: Solver and contact settings.
        gravity: Whether gravity acts.

    Returns:
        MJCF text.
    """
    gripper = gripper or HandE()
    s = settings or ContactSettings()
    root, asset, world = _header("floating_hande", s)
    if not gravity:
        root.find("option").set("gravity", "0 0 0")
    arm = arm_body(prefix="h_", gripper=gripper)
    hand = next(b for b in arm.iter("body") if b.get("name") == "h_hand")
    mount = ET.SubElement(world, "body", name="h_mount", mocap="true")
    _set_pose(mount, T_world_grasp @ se3.inverse(gripper.T_flange_grasp))
    hand.attrib.pop("pos", None)
    hand.attrib.pop("quat", None)
    # The sensors measure between the hand and its parent, so the hand needs a parent that is
    # not the world: a massless weld-free mount link.
    mount.append(hand)
    _robotise(mount, "h_", s)
    actuator = ET.SubElement(root, "actuator")
    for j in FINGER_JOINTS:
        ET.SubElement(actuator, "motor", name="h_" + j + "_motor", joint="h_" + j,
                      ctrlrange=_fmt((-gripper.max_force, gripper.max_force)))
    _couple_fingers(root, "h_")
    _object_body(world, asset, obj, s, T_world_object)
    sensor = ET.SubElement(root, "sensor")
    sensor.extend(arm_sensors(prefix="h_"))
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


@dataclass(frozen=True, eq=False)
class SceneIndex:
    """Addresses into ``MjData`` of one arm's joints, motors, sensors and sites.

    Attributes:
        qpos: ``(6,)`` qpos addresses of the arm joints.
        dof: ``(6,)`` dof addresses of the arm joints.
        finger_qpos: ``(2,)`` qpos addresses of the finger joints.
        finger_dof: ``(2,)`` dof addresses of the finger joints.
        ctrl: ``(6,)`` actuator ids of the arm motors.
        finger_ctrl: ``(2,)`` actuator ids of the finger motors.
        force: ``(3,)`` sensordata addresses of the wrist force.
        torque: ``(3,)`` sensordata addresses of the wrist torque.
        ft_site: Site id of the wrist sensor frame.
        grasp_site: Site id of the grasp frame.
        hand_body: Body id of the hand.
        pad_geoms: ``(2,)`` geom ids of the left and right pads.
        hand_mass: Mass of the hand subtree (hand and fingers), kg.
    """

    qpos: np.ndarray
    dof: np.ndarray
    finger_qpos: np.ndarray
    finger_dof: np.ndarray
    ctrl: np.ndarray
    finger_ctrl: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    ft_site: int
    grasp_site: int
    hand_body: int
    pad_geoms: np.ndarray
    hand_mass: float = field(default=0.0)

    @classmethod
    def of(cls, model: mujoco.MjModel, prefix: str, *, arm: bool = True) -> SceneIndex:
        """Look the addresses of the arm with ``prefix`` up in ``model``.

        Args:
            model: The compiled model.
            prefix: The arm's name prefix (``"a_"``).
            arm: ``False`` for a floating hand (no arm joints).

        Raises:
            SceneError: If a named element is missing.
        """
        def jid(name: str) -> int:
            i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if i < 0:
                raise SceneError(f"joint {name!r} is not in the model")
            return i

        def oid(kind: mujoco.mjtObj, name: str) -> int:
            i = mujoco.mj_name2id(model, kind, name)
            if i < 0:
                raise SceneError(f"{kind.name} {name!r} is not in the model")
            return i

        arm_joints = [jid(n) for n in joint_names(prefix)] if arm else []
        fingers = [jid(prefix + n) for n in FINGER_JOINTS]
        act = mujoco.mjtObj.mjOBJ_ACTUATOR
        sen = mujoco.mjtObj.mjOBJ_SENSOR
        f_id = oid(sen, prefix + "ft_force")
        t_id = oid(sen, prefix + "ft_torque")
        hand = oid(mujoco.mjtObj.mjOBJ_BODY, prefix + "hand")
        return cls(
            qpos=np.array([model.jnt_qposadr[j] for j in arm_joints], dtype=int),
            dof=np.array([model.jnt_dofadr[j] for j in arm_joints], dtype=int),
            finger_qpos=np.array([model.jnt_qposadr[j] for j in fingers], dtype=int),
            finger_dof=np.array([model.jnt_dofadr[j] for j in fingers], dtype=int),
            ctrl=np.array([oid(act, n + "_motor") for n in joint_names(prefix)] if arm else [],
                          dtype=int),
            finger_ctrl=np.array([oid(act, prefix + n + "_motor") for n in FINGER_JOINTS],
                                 dtype=int),
            force=model.sensor_adr[f_id] + np.arange(3),
            torque=model.sensor_adr[t_id] + np.arange(3),
            ft_site=oid(mujoco.mjtObj.mjOBJ_SITE, prefix + "ft"),
            grasp_site=oid(mujoco.mjtObj.mjOBJ_SITE, prefix + "grasp"),
            hand_body=hand,
            pad_geoms=np.array([oid(mujoco.mjtObj.mjOBJ_GEOM, prefix + f + "_pad")
                                for f in ("finger_left", "finger_right")], dtype=int),
            hand_mass=float(model.body_subtreemass[hand]),
        )


def site_pose(model: mujoco.MjModel, data: mujoco.MjData, site: int) -> np.ndarray:
    """``(4, 4)`` world pose of a site (MuJoCo ground truth, after ``mj_forward``/``mj_step``)."""
    T = np.eye(4)
    T[:3, :3] = data.site_xmat[site].reshape(3, 3)
    T[:3, 3] = data.site_xpos[site]
    return T


def body_pose(data: mujoco.MjData, body: int) -> np.ndarray:
    """``(4, 4)`` world pose of a body frame (MuJoCo ground truth)."""
    T = np.eye(4)
    T[:3, :3] = data.xmat[body].reshape(3, 3)
    T[:3, 3] = data.xpos[body]
    return T
