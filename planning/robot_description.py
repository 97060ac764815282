"""One UR3e arm with a Hand-E gripper, as MJCF text: the single robot description.

Pinocchio (``planning.ur_kinematics``) and MuJoCo (``sim/``) both load the XML produced here, so
the two can never disagree about a joint frame or a link. This module only writes text with
:mod:`xml.etree`; it does not import MuJoCo.

Kinematic structure (standard DH, UR convention): the body of joint ``i`` sits at
``A_{i-1} = Tz(d) Tx(a) Rx(alpha)`` of the previous joint and rotates about its own ``z``, so the
frame of body ``i`` is ``F_{i-1} Rz(q_i)`` and the product of the six reproduces
``prod_i Rz(q_i) A_i`` once the hand body is placed at ``A_6``. The hand body frame *is* the
flange (DH tool frame of joint 6); the site ``<prefix>ft`` sits at its origin for a wrist
force/torque sensor and ``<prefix>grasp`` at the grasp frame ``T_flange_grasp``.

Pinocchio caveat: ``pin.buildModelFromMJCF`` reads only the first top-level body and ignores the
pose of a jointless root body, so :func:`arm_mjcf` wraps the arm in the root body
``<prefix>base`` at identity; a cell places that body (or its pinocchio frame) by itself.

Finger joints: two slide joints whose value is the travel of one pad from the closed position,
``[0, stroke/2]`` m each, so the opening width is the sum of the two.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial.transform import Rotation

from planning.gripper import HandE

__all__ = [
    "ARM_JOINTS",
    "FINGER_JOINTS",
    "LINK_BODIES",
    "UR3E",
    "Capsule",
    "URParameters",
    "arm_actuators",
    "arm_body",
    "arm_mjcf",
    "arm_sensors",
    "joint_names",
    "link_capsules",
]

ARM_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
FINGER_JOINTS = ("finger_left_joint", "finger_right_joint")
LINK_BODIES = (
    "base",
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
    "hand",
)


@dataclass(frozen=True)
class URParameters:
    """Standard DH parameters and joint data of a UR-type arm.

    Attributes:
        d: ``(6,)`` link offsets along the previous ``z``, m.
        a: ``(6,)`` link lengths along the new ``x``, m.
        alpha: ``(6,)`` link twists about the new ``x``, rad.
        masses: ``(6,)`` link masses, kg (shoulder to wrist 3).
        efforts: ``(6,)`` joint torque limits, N·m.
        lower: ``(6,)`` joint lower limits, rad.
        upper: ``(6,)`` joint upper limits, rad.
        radii: ``(8,)`` collision capsule radii of :data:`LINK_BODIES` (the hand entry unused), m.
        shoulder_offset: Upper-arm beam offset along the shoulder-lift axis, m.
        elbow_offset: Forearm beam offset along the elbow axis, m (``< d[3]``).
    """

    d: tuple[float, ...]
    a: tuple[float, ...]
    alpha: tuple[float, ...]
    masses: tuple[float, ...]
    efforts: tuple[float, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    radii: tuple[float, ...]
    shoulder_offset: float
    elbow_offset: float

    @cached_property
    def A_all(self) -> np.ndarray:
        """``(6, 4, 4) float``: :meth:`A` of every joint (computed once)."""
        return np.stack([self.A(i) for i in range(6)])

    def A(self, i: int) -> np.ndarray:
        """``(4, 4) float``: constant ``Tz(d_i) Tx(a_i) Rx(alpha_i)`` of joint ``i`` (0-based)."""
        ca, sa = np.cos(self.alpha[i]), np.sin(self.alpha[i])
        # Snap the cosines of ±pi/2 to exact zeros so the XML and the numpy FK share one matrix.
        ca = 0.0 if abs(ca) < 1e-15 else ca
        return np.array(
            [
                [1.0, 0.0, 0.0, self.a[i]],
                [0.0, ca, -sa, 0.0],
                [0.0, sa, ca, self.d[i]],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )


UR3E = URParameters(
    d=(0.15185, 0.0, 0.0, 0.13105, 0.08535, 0.0921),
    a=(0.0, -0.24355, -0.2132, 0.0, 0.0, 0.0),
    alpha=(np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0),
    masses=(1.98, 3.4445, 1.437, 0.871, 0.805, 0.261),
    efforts=(56.0, 56.0, 28.0, 12.0, 12.0, 12.0),
    lower=(-2 * np.pi, -2 * np.pi, -np.pi, -2 * np.pi, -2 * np.pi, -2 * np.pi),
    upper=(2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi),
    radii=(0.045, 0.045, 0.040, 0.035, 0.032, 0.032, 0.032, 0.0),
    shoulder_offset=0.120,
    elbow_offset=0.027,
)
"""The UR3e (DH from Universal Robots' published table; capsule sizes measured off drawings)."""


@dataclass(frozen=True)
class Capsule:
    """A collision/visual capsule of one arm link, in that link's body frame.

    Attributes:
        body: Body name without prefix (one of :data:`LINK_BODIES`).
        radius: m.
        p_from: ``(3,) float``, first segment end point, m, body frame.
        p_to: ``(3,) float``, second segment end point, m, body frame.
    """

    body: str
    radius: float
    p_from: tuple[float, float, float]
    p_to: tuple[float, float, float]


def link_capsules(params: URParameters = UR3E) -> tuple[Capsule, ...]:
    """The arm's link capsules (not the gripper), each in its body frame.

    The DH chain puts the whole lateral offset ``d4`` at wrist 1; the real arm spreads it over
    the shoulder, elbow and wrist-1 housings, so the beams sit at ``shoulder_offset`` and
    ``elbow_offset`` along the (parallel) lift axes, which keeps a folded elbow collision-free.
    """
    d, a, r = params.d, params.a, params.radii
    so, eo = params.shoulder_offset, params.elbow_offset
    return (
        Capsule("base", r[0], (0.0, 0.0, 0.0), (0.0, 0.0, 0.05)),
        Capsule("shoulder_link", r[1], (0.0, 0.0, 0.05), (0.0, 0.0, d[0])),
        Capsule("upper_arm_link", r[1], (0.0, 0.0, 0.0), (0.0, 0.0, so)),
        Capsule("upper_arm_link", r[2], (0.0, 0.0, so), (a[1], 0.0, so)),
        Capsule("forearm_link", r[3], (0.0, 0.0, eo), (0.0, 0.0, so)),
        Capsule("forearm_link", r[3], (0.0, 0.0, eo), (a[2], 0.0, eo)),
        Capsule("wrist_1_link", r[4], (0.0, 0.0, eo), (0.0, 0.0, d[3])),
        Capsule("wrist_2_link", r[5], (0.0, 0.0, -0.02), (0.0, 0.0, d[4])),
        Capsule("wrist_3_link", r[6], (0.0, 0.0, -0.02), (0.0, 0.0, d[5] - r[6])),
    )


def joint_names(prefix: str, *, fingers: bool = False) -> tuple[str, ...]:
    """Prefixed joint names of one arm, shoulder to wrist 3 (then the two fingers if asked)."""
    names = ARM_JOINTS + (FINGER_JOINTS if fingers else ())
    return tuple(prefix + n for n in names)


def _fmt(values: np.ndarray | tuple[float, ...] | list[float]) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _pose_attrs(el: ET.Element, T: np.ndarray) -> None:
    el.set("pos", _fmt(T[:3, 3]))
    q = Rotation.from_matrix(T[:3, :3]).as_quat(scalar_first=True)
    if not np.allclose(q, [1.0, 0.0, 0.0, 0.0], atol=0.0):
        el.set("quat", _fmt(q))


def _cylinder_inertial(parent: ET.Element, mass: float, cap: Capsule) -> None:
    p0, p1 = np.asarray(cap.p_from), np.asarray(cap.p_to)
    length = float(np.linalg.norm(p1 - p0))
    axis = int(np.argmax(np.abs(p1 - p0)))
    i_axial = 0.5 * mass * cap.radius**2
    i_perp = mass * (3 * cap.radius**2 + length**2) / 12.0
    diag = np.full(3, i_perp)
    diag[axis] = i_axial
    inertial = ET.SubElement(parent, "inertial", pos=_fmt(0.5 * (p0 + p1)), mass=repr(mass))
    inertial.set("diaginertia", _fmt(diag))


def _box_inertial(parent: ET.Element, mass: float, half: np.ndarray, pos: np.ndarray) -> None:
    size = 2.0 * np.asarray(half)
    diag = mass / 12.0 * np.array(
        [size[1] ** 2 + size[2] ** 2, size[0] ** 2 + size[2] ** 2, size[0] ** 2 + size[1] ** 2]
    )
    ET.SubElement(parent, "inertial", pos=_fmt(pos), mass=repr(mass), diaginertia=_fmt(diag))


def _capsule_geom(parent: ET.Element, name: str, cap: Capsule) -> None:
    ET.SubElement(
        parent,
        "geom",
        name=name,
        type="capsule",
        size=repr(cap.radius),
        fromto=_fmt(cap.p_from + cap.p_to),
        rgba="0.6 0.65 0.7 1",
    )


def _hand(parent: ET.Element, prefix: str, gripper: HandE, T_wrist3_flange: np.ndarray) -> None:
    hand = ET.SubElement(parent, "body", name=prefix + "hand")
    _pose_attrs(hand, T_wrist3_flange)
    T_flange_grasp = gripper.T_flange_grasp
    boxes = {b.name: b for b in gripper.boxes(0.0)}
    body = boxes["body"]
    T_flange_body = T_flange_grasp @ body.T_grasp_box
    _box_inertial(hand, gripper.body_mass, body.half_extents, T_flange_body[:3, 3])
    ET.SubElement(hand, "site", name=prefix + "ft", pos="0 0 0", size="0.01")
    ET.SubElement(hand, "site", name=prefix + "flange", pos="0 0 0", size="0.005")
    grasp = ET.SubElement(hand, "site", name=prefix + "grasp", size="0.005")
    _pose_attrs(grasp, T_flange_grasp)
    geom = ET.SubElement(
        hand, "geom", name=prefix + "hand_body", type="box", size=_fmt(body.half_extents),
        rgba="0.2 0.2 0.2 1",
    )
    _pose_attrs(geom, T_flange_body)
    for finger, joint, sign in (("finger_left", FINGER_JOINTS[0], -1.0),
                                ("finger_right", FINGER_JOINTS[1], 1.0)):
        box = boxes[finger]
        el = ET.SubElement(hand, "body", name=prefix + finger)
        _pose_attrs(el, T_flange_grasp @ box.T_grasp_box)
        _box_inertial(el, gripper.finger_mass, box.half_extents, np.zeros(3))
        ET.SubElement(
            el, "joint", name=prefix + joint, type="slide", axis=_fmt((0.0, sign, 0.0)),
            range=_fmt((0.0, 0.5 * gripper.stroke)), limited="true", damping="5",
            actuatorfrcrange=_fmt((-gripper.max_force, gripper.max_force)),
        )
        ET.SubElement(
            el, "geom", name=prefix + finger + "_pad", type="box", size=_fmt(box.half_extents),
            rgba="0.8 0.5 0.2 1",
        )


def arm_body(*, prefix: str, gripper: HandE, params: URParameters = UR3E) -> ET.Element:
    """The arm's body subtree, rooted at the jointless body ``<prefix>base`` at identity.

    Embed it in a scene by setting ``pos``/``quat`` on the returned element (MuJoCo) or by
    composing the base placement outside (pinocchio).

    Args:
        prefix: Prepended to every body, joint, geom and site name (e.g. ``"a_"``).
        gripper: The gripper whose boxes, masses and TCP offset are used.
        params: DH parameters and link data.

    Returns:
        The ``<body>`` element.
    """
    capsules = link_capsules(params)
    root = ET.Element("body", name=prefix + "base")
    for k, cap in enumerate(c for c in capsules if c.body == "base"):
        _capsule_geom(root, f"{prefix}base_geom{k}", cap)
    parent, T_parent_child = root, np.eye(4)
    for i in range(6):
        link = LINK_BODIES[i + 1]
        body = ET.SubElement(parent, "body", name=prefix + link)
        _pose_attrs(body, T_parent_child)
        caps = [c for c in capsules if c.body == link]
        _cylinder_inertial(body, params.masses[i], caps[-1])
        ET.SubElement(
            body, "joint", name=prefix + ARM_JOINTS[i], type="hinge", axis="0 0 1",
            range=_fmt((params.lower[i], params.upper[i])), limited="true",
            armature="0.01", damping="1",
            actuatorfrcrange=_fmt((-params.efforts[i], params.efforts[i])),
        )
        for k, cap in enumerate(caps):
            _capsule_geom(body, f"{prefix}{link}_geom{k}", cap)
        parent, T_parent_child = body, params.A(i)
    _hand(parent, prefix, gripper, T_parent_child)
    return root


def arm_actuators(*, prefix: str, gripper: HandE, params: URParameters = UR3E) -> list[ET.Element]:
    """Torque motors for the six arm joints and force motors for the two fingers.

    Each motor's ``ctrlrange`` is the joint's effort limit (N·m) or the gripper's maximum force
    (N); the simulation's controllers compute the torques.
    """
    out = []
    for name, limit in zip(ARM_JOINTS, params.efforts, strict=True):
        out.append(ET.Element("motor", name=prefix + name.replace("_joint", "_motor"),
                              joint=prefix + name, ctrlrange=_fmt((-limit, limit)),
                              ctrllimited="true"))
    for name in FINGER_JOINTS:
        out.append(ET.Element("motor", name=prefix + name.replace("_joint", "_motor"),
                              joint=prefix + name,
                              ctrlrange=_fmt((-gripper.max_force, gripper.max_force)),
                              ctrllimited="true"))
    return out


def arm_sensors(*, prefix: str) -> list[ET.Element]:
    """Wrist force and torque sensors at the site ``<prefix>ft`` (between flange and hand)."""
    return [
        ET.Element("force", name=prefix + "ft_force", site=prefix + "ft"),
        ET.Element("torque", name=prefix + "ft_torque", site=prefix + "ft"),
    ]


def arm_mjcf(*, prefix: str, gripper: HandE, params: URParameters = UR3E) -> str:
    """One arm with its gripper as a self-contained MJCF model (fixed base at the origin).

    Args:
        prefix: Name prefix of every element of the arm.
        gripper: The gripper.
        params: DH parameters and link data.

    Returns:
        The XML text of a ``<mujoco>`` model that both MuJoCo and pinocchio load.
    """
    root = ET.Element("mujoco", model=f"{prefix}ur3e_hande")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(root, "option", integrator="implicitfast", cone="elliptic")
    world = ET.SubElement(root, "worldbody")
    world.append(arm_body(prefix=prefix, gripper=gripper, params=params))
    actuator = ET.SubElement(root, "actuator")
    actuator.extend(arm_actuators(prefix=prefix, gripper=gripper, params=params))
    sensor = ET.SubElement(root, "sensor")
    sensor.extend(arm_sensors(prefix=prefix))
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")
