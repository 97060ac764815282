"""UR3e + Hand-E kinematics: pinocchio model from the MJCF description, DH FK, analytic IK.

All poses are in the arm's base frame (the body ``<prefix>base`` of
:mod:`planning.robot_description`); a cell composes the base placement outside. Joint vectors
are ``(6,)`` radians, shoulder pan to wrist 3.

The analytic IK is the closed form of UR-type arms with shoulder and wrist offsets (three
parallel lift joints, a spherical-free wrist): the shoulder pan has two solutions (left/right),
the wrist 2 angle two (wrist flip), the elbow two (up/down), so up to 8 per pose. It is
vectorised over poses: ``(N, 4, 4)`` in, ``(N, 8, 6)`` solutions and an ``(N, 8)`` mask out.
Branch index ``4 * shoulder + 2 * wrist + elbow``.

The pinocchio model keeps only the arm: the finger slide joints of the MJCF are locked at 0 with
``pin.buildReducedModel`` because the TCP and flange frames hang on the hand body, which the
fingers do not move.
"""

from __future__ import annotations

import os
import tempfile

import numpy as np
import pinocchio as pin

from estimator import se3
from planning.errors import UnreachablePoseError
from planning.gripper import HandE
from planning.robot_description import FINGER_JOINTS, UR3E, URParameters, arm_mjcf

__all__ = ["URKinematics", "closest_equivalent", "dh_fk", "dh_link_frames", "ur_ik", "wrap_to_pi"]

_TWO_PI = 2.0 * np.pi
# Slack on the arccos arguments: a pose generated exactly at a singular boundary (a stretched
# elbow, the shoulder cylinder r = d4) must not be rejected for a rounding error.
_ACOS_SLACK = 1e-10


def wrap_to_pi(q: np.ndarray) -> np.ndarray:
    """Angles wrapped into ``[-pi, pi)``, rad, any shape."""
    return np.mod(np.asarray(q) + np.pi, _TWO_PI) - np.pi


def _rz(theta: np.ndarray) -> np.ndarray:
    """``(..., 4, 4)`` rotations about z by ``theta`` (``(...)`` rad)."""
    c, s = np.cos(theta), np.sin(theta)
    T = np.zeros((*np.shape(theta), 4, 4))
    T[..., 0, 0], T[..., 0, 1], T[..., 1, 0], T[..., 1, 1] = c, -s, s, c
    T[..., 2, 2] = T[..., 3, 3] = 1.0
    return T


def dh_link_frames(q: np.ndarray, params: URParameters = UR3E) -> np.ndarray:
    """Body frames of base, the six links and the flange by the DH product.

    Args:
        q: ``(..., 6)`` joint angles, rad.
        params: DH parameters.

    Returns:
        ``(..., 8, 4, 4)``: poses in the base frame of the bodies of
        :data:`planning.robot_description.LINK_BODIES` (base, shoulder ... wrist 3, hand); the
        hand body frame is the flange.
    """
    q = np.asarray(q, dtype=float)
    out = np.empty((*q.shape[:-1], 8, 4, 4))
    out[..., 0, :, :] = np.eye(4)
    F = np.broadcast_to(np.eye(4), (*q.shape[:-1], 4, 4))
    Rz = _rz(q)
    A = params.A_all
    for i in range(6):
        body = F @ Rz[..., i, :, :]
        out[..., i + 1, :, :] = body
        F = body @ A[i]
    out[..., 7, :, :] = F
    return out


def dh_fk(q: np.ndarray, params: URParameters = UR3E) -> np.ndarray:
    """``(..., 4, 4)`` flange poses in the base frame for ``(..., 6)`` joint angles (rad)."""
    q = np.asarray(q, dtype=float)
    T = np.broadcast_to(np.eye(4), (*q.shape[:-1], 4, 4))
    Rz = _rz(q)
    A = params.A_all
    for i in range(6):
        T = T @ Rz[..., i, :, :] @ A[i]
    return T


def _inv_A(params: URParameters, i: int, theta: np.ndarray) -> np.ndarray:
    """``(..., 4, 4)``: inverse of joint ``i``'s transform ``Rz(theta) A_i``."""
    return se3.inverse(params.A(i)) @ _rz(-theta)


def _acos_valid(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.arccos(np.clip(x, -1.0, 1.0)), np.abs(x) <= 1.0 + _ACOS_SLACK


def ur_ik(T_base_flange: np.ndarray, params: URParameters = UR3E) -> tuple[np.ndarray, np.ndarray]:
    """Analytic IK of a UR-type arm, vectorised over poses.

    Args:
        T_base_flange: ``(N, 4, 4)`` (or ``(4, 4)``) flange poses in the base frame, metres.
        params: DH parameters and joint limits.

    Returns:
        ``(q, valid)``: ``(N, 8, 6)`` joint angles wrapped into ``[-pi, pi)`` (rad) and an
        ``(N, 8)`` bool mask of the branches that exist and lie inside the joint limits. Invalid
        entries hold finite garbage. At an exact wrist singularity (``sin q5 = 0``: wrist 3
        parallel to the lift axes) wrist 3 is set to 0; a pose that needs another wrist 3 angle
        there is then reported unreachable on that branch. Near it the accuracy degrades as
        ``1e-16 / |sin q5|`` rad (1e-9 at ``|q5| = 1e-7``).
    """
    T = np.asarray(T_base_flange, dtype=float)
    single = T.ndim == 2
    T = T.reshape(-1, 4, 4)
    d4, d6 = params.d[3], params.d[5]
    a2, a3 = params.a[1], params.a[2]
    R, p = T[:, :3, :3], T[:, :3, 3]
    p5 = p - d6 * R[:, :, 2]

    # Shoulder: the wrist centre must lie on the plane at distance d4 from the pan axis.
    r = np.hypot(p5[:, 0], p5[:, 1])
    psi, ok1 = _acos_valid(d4 / np.maximum(r, 1e-300))
    phi = np.arctan2(p5[:, 1], p5[:, 0])
    q1 = phi[:, None] + np.stack([psi, -psi], axis=1) + 0.5 * np.pi  # (N, 2)
    ok1 = np.repeat(ok1[:, None], 2, axis=1)
    s1, c1 = np.sin(q1), np.cos(q1)

    # Wrist 2: the angle between the flange z axis and the shoulder-plane normal
    # n = (s1, -c1, 0). atan2 of the cross and dot products keeps full precision near the wrist
    # singularity, where arccos of the cosine would lose half the digits.
    z6 = R[:, None, :, 2]
    n = np.stack([s1, -c1, np.zeros_like(s1)], axis=-1)
    t5 = np.arctan2(np.linalg.norm(np.cross(z6, n), axis=-1), np.sum(z6 * n, axis=-1))
    q5 = np.stack([t5, -t5], axis=2)  # (N, 2, 2)
    ok5 = np.ones(q5.shape, dtype=bool)
    s5 = np.sin(q5)

    # Wrist 3 from the base x/y axes seen in the flange frame; the sign of s5 picks the branch.
    sgn = np.where(s5 < 0.0, -1.0, 1.0)
    num = (-R[:, None, None, 0, 1] * s1[:, :, None] + R[:, None, None, 1, 1] * c1[:, :, None])
    den = (R[:, None, None, 0, 0] * s1[:, :, None] - R[:, None, None, 1, 0] * c1[:, :, None])
    singular = np.abs(s5) < 1e-12
    q6 = np.where(singular, 0.0, np.arctan2(sgn * num, sgn * den))

    # The planar 3R chain (joints 2-4) in frame 1.
    q1b = np.broadcast_to(q1[:, :, None], q5.shape)
    T14 = (
        _inv_A(params, 0, q1b) @ T[:, None, None] @ _inv_A(params, 5, q6) @ _inv_A(params, 4, q5)
    )
    px, py = T14[..., 0, 3], T14[..., 1, 3]
    c3 = (px**2 + py**2 - a2**2 - a3**2) / (2.0 * a2 * a3)
    t3, ok3 = _acos_valid(c3)
    q3 = np.stack([t3, -t3], axis=3)  # (N, 2, 2, 2)
    ok3 = np.repeat(ok3[..., None], 2, axis=3)
    q2 = np.arctan2(py, px)[..., None] - np.arctan2(a3 * np.sin(q3), a2 + a3 * np.cos(q3))
    phi234 = np.arctan2(T14[..., 1, 0], T14[..., 0, 0])
    q4 = phi234[..., None] - q2 - q3

    shape = q3.shape
    q = np.stack(
        [
            np.broadcast_to(q1[:, :, None, None], shape),
            q2,
            q3,
            q4,
            np.broadcast_to(q5[..., None], shape),
            np.broadcast_to(q6[..., None], shape),
        ],
        axis=-1,
    ).reshape(-1, 8, 6)
    q = wrap_to_pi(q)
    valid = (ok1[:, :, None, None] & ok5[..., None] & ok3).reshape(-1, 8)
    valid &= np.all((q >= np.asarray(params.lower)) & (q <= np.asarray(params.upper)), axis=-1)
    if single:
        return q[0], valid[0]
    return q, valid


def closest_equivalent(q: np.ndarray, q_ref: np.ndarray, params: URParameters = UR3E) -> np.ndarray:
    """Per joint, the angle ``q + 2 pi k`` nearest ``q_ref`` that stays inside the limits.

    Args:
        q: ``(..., 6)`` joint angles, rad, inside the limits.
        q_ref: ``(..., 6)`` (broadcastable) reference angles, rad.
        params: Joint limits.

    Returns:
        ``(..., 6)`` joint angles, rad, the same arm configuration as ``q``.
    """
    q = np.asarray(q, dtype=float)
    k = np.round((np.asarray(q_ref) - q) / _TWO_PI)
    out = q + _TWO_PI * k
    lower, upper = np.asarray(params.lower), np.asarray(params.upper)
    out = np.where(out > upper, out - _TWO_PI, out)
    out = np.where(out < lower, out + _TWO_PI, out)
    return np.where((out >= lower) & (out <= upper), out, q)


class URKinematics:
    """One UR arm with its gripper: pinocchio model, FK of flange and TCP, analytic IK.

    Args:
        gripper: The gripper (its ``T_flange_grasp`` defines the TCP = grasp frame).
        params: DH parameters and joint data.

    Attributes:
        gripper: The gripper.
        params: DH parameters.
        model: Pinocchio model of the arm only (fingers locked), 6 DoF, base frame = universe.
        grasp_frame: Pinocchio frame id of the site ``grasp`` (the grasp frame).
        flange_frame: Pinocchio frame id of the site ``flange``.
    """

    def __init__(self, *, gripper: HandE | None = None, params: URParameters = UR3E) -> None:
        self.gripper = gripper if gripper is not None else HandE()
        self.params = params
        self.model = _build_pinocchio_model(self.gripper, params)
        self._data = self.model.createData()
        self.grasp_frame = self.model.getFrameId("grasp")
        self.flange_frame = self.model.getFrameId("flange")
        self._T_flange_grasp = self.gripper.T_flange_grasp
        self._T_grasp_flange = se3.inverse(self._T_flange_grasp)

    def fk_flange(self, q: np.ndarray) -> np.ndarray:
        """``(..., 4, 4)`` flange poses (base frame, m) of ``(..., 6)`` joint angles (DH, numpy)."""
        return dh_fk(q, self.params)

    def fk_grasp(self, q: np.ndarray) -> np.ndarray:
        """``(..., 4, 4)`` grasp-frame poses (base frame, m) of ``(..., 6)`` joint angles."""
        return dh_fk(q, self.params) @ self._T_flange_grasp

    def fk_pinocchio(self, q: np.ndarray, *, frame: str = "grasp") -> np.ndarray:
        """``(4, 4)`` pose of a pinocchio frame (``"grasp"``, ``"flange"``, a body) at ``q``."""
        pin.framesForwardKinematics(self.model, self._data, np.asarray(q, dtype=float))
        return self._data.oMf[self.model.getFrameId(frame)].homogeneous.copy()

    def ik_flange(self, T_base_flange: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Analytic IK of flange poses; see :func:`ur_ik` for shapes."""
        return ur_ik(T_base_flange, self.params)

    def ik_grasp(self, T_base_grasp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Analytic IK of grasp-frame poses: ``(N, 4, 4)`` in, ``(N, 8, 6)`` and ``(N, 8)`` out."""
        return ur_ik(np.asarray(T_base_grasp) @ self._T_grasp_flange, self.params)

    def ik_grasp_single(self, T_base_grasp: np.ndarray) -> np.ndarray:
        """All valid IK branches of one grasp-frame pose.

        Args:
            T_base_grasp: ``(4, 4)`` grasp-frame pose in the base frame, metres.

        Returns:
            ``(k, 6)`` joint angles (rad) of the ``k >= 1`` valid branches.

        Raises:
            UnreachablePoseError: When no branch exists; the message gives the wrist-centre
                distance from the shoulder and the arm's reach.
        """
        T = np.asarray(T_base_grasp, dtype=float)
        q, valid = self.ik_grasp(T)
        if valid.any():
            return q[valid]
        T_flange = T @ self._T_grasp_flange
        p5 = T_flange[:3, 3] - self.params.d[5] * T_flange[:3, 2]
        dist = float(np.linalg.norm(p5 - np.array([0.0, 0.0, self.params.d[0]])))
        reach = float(np.hypot(abs(self.params.a[1]) + abs(self.params.a[2]), self.params.d[3]))
        raise UnreachablePoseError(
            f"no IK solution for the jaw pose at {np.round(T[:3, 3], 4).tolist()} m (base frame):"
            f" wrist centre {dist:.4f} m from the shoulder, reach {reach:.4f} m"
        )


def _build_pinocchio_model(gripper: HandE, params: URParameters) -> pin.Model:
    xml = arm_mjcf(prefix="", gripper=gripper, params=params)
    # pinocchio's MJCF parser takes a file name only.
    fd, path = tempfile.mkstemp(suffix=".xml")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(xml)
        full = pin.buildModelFromMJCF(path)
    finally:
        os.unlink(path)
    locked = [full.getJointId(name) for name in FINGER_JOINTS]
    return pin.buildReducedModel(full, locked, pin.neutral(full))
