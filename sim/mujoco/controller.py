"""Controllers of one simulated arm: joint servo, force-limited gripper, Cartesian admittance.

- :class:`JointServo`: what a UR controller does with a joint target: PD on the joint error plus
  the model's gravity and Coriolis torques (``qfrc_bias``, the robot's own dynamic model),
  clipped to the joint's effort limit.
- :class:`Gripper`: the Hand-E's two fingers are coupled (an equality constraint in the scene);
  the finger target moves at a bounded speed and the finger force is clipped to the grip force,
  so a closed gripper squeezes with exactly that force.
- :class:`CartesianAdmittance`: eq. (2) at the receiving hand's TCP. The wrist wrench is
  gravity-compensated (the hand's weight ``R_sᵀ(-m g)`` and its moment about the sensor are
  what the sensor reads with no contact), moved to the TCP, fed to
  :class:`sim.mujoco.admittance.AdmittanceLaw`, and the compliant TCP pose becomes a joint target by
  damped least squares on pinocchio's TCP Jacobian.

All poses here are in the arm's base frame unless named otherwise; wrenches are
``[torque (N·m), force (N)]``.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np
import pinocchio as pin

from planning.ur_kinematics import URKinematics
from sim.errors import SimConfigError
from sim.mujoco.admittance import AdmittanceLaw, AdmittanceState
from sim.mujoco.scene import SceneIndex

__all__ = ["CartesianAdmittance", "Gripper", "JointServo", "external_wrench"]


#: Joint stiffness of the servo, N·m/rad (shoulder to wrist 3).
_DEFAULT_STIFFNESS = (3000.0, 3000.0, 1500.0, 400.0, 400.0, 400.0)


class JointServo:
    """PD joint servo with model-based gravity compensation, clipped to the effort limits.

    Args:
        model: The compiled scene.
        index: The arm's addresses.
        stiffness: ``(6,)`` joint stiffness, N·m/rad.
        damping_ratio: Damping ratio of each joint against its own diagonal inertia at the
            configuration in ``data`` when :meth:`tune` is called.
        encoder: What the joint encoders read at the true angles (``(6,)`` rad in and out,
            e.g. :meth:`sim.mujoco.error_model.Sensors.joints`): the servo closes its loop on the
            reading, as a real controller does; ``None`` reads the true angles.

    Attributes:
        q_target: ``(6,)`` joint target, rad.
    """

    def __init__(self, model: mujoco.MjModel, index: SceneIndex, *,
                 stiffness: tuple[float, ...] = _DEFAULT_STIFFNESS,
                 damping_ratio: float = 1.0,
                 encoder: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        self.model, self.index = model, index
        self.encoder = encoder
        self.kp = np.asarray(stiffness, dtype=float)
        if self.kp.shape != (6,) or np.any(self.kp <= 0):
            raise SimConfigError(f"stiffness must be 6 positive values, got {stiffness!r}")
        self.damping_ratio = float(damping_ratio)
        self.kd = np.zeros(6)
        self.limit = model.actuator_ctrlrange[index.ctrl, 1].copy()
        self.q_target = np.zeros(6)

    def tune(self, data: mujoco.MjData) -> None:
        """Set the damping from the joint-space inertia at the current configuration."""
        M = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, data, M)
        diag = M[self.index.dof, self.index.dof]
        self.kd = 2.0 * self.damping_ratio * np.sqrt(self.kp * diag)

    def apply(self, data: mujoco.MjData) -> None:
        """Write the joint torques for the current state and target into ``data.ctrl``."""
        q = data.qpos[self.index.qpos]
        if self.encoder is not None:
            q = self.encoder(q)
        qd = data.qvel[self.index.dof]
        tau = self.kp * (self.q_target - q) - self.kd * qd + data.qfrc_bias[self.index.dof]
        data.ctrl[self.index.ctrl] = np.clip(tau, -self.limit, self.limit)


class Gripper:
    """Coupled-finger gripper: position target at bounded speed, force clipped to the grip force.

    Args:
        index: The arm's addresses.
        grip_force: Force limit of the closing finger, N (the squeeze of a closed grasp).
        speed: Finger target speed, m/s per finger.
        stiffness: Finger position gain, N/m.
        damping: Finger velocity gain, N·s/m.

    Attributes:
        travel_target: Finger travel the target moves towards, m (0 closed, stroke/2 open).
    """

    def __init__(self, index: SceneIndex, *, grip_force: float = 40.0, speed: float = 0.05,
                 stiffness: float = 5000.0, damping: float = 60.0) -> None:
        if not (grip_force > 0 and speed > 0 and stiffness > 0 and damping >= 0):
            raise SimConfigError(
                f"gripper needs grip_force, speed, stiffness > 0 and damping >= 0, got "
                f"{grip_force!r}, {speed!r}, {stiffness!r}, {damping!r}"
            )
        self.index = index
        self.grip_force, self.speed = float(grip_force), float(speed)
        self.kp, self.kd = float(stiffness), float(damping)
        self.travel_target = 0.0
        self._setpoint: float | None = None

    def set_width(self, width: float) -> None:
        """Move towards a pad distance ``width`` (m); 0 closes until the pads stop on the object."""
        self.travel_target = 0.5 * max(0.0, float(width))

    def apply(self, data: mujoco.MjData, dt: float) -> None:
        """Advance the setpoint by one step ``dt`` (s) and write the finger forces."""
        q = data.qpos[self.index.finger_qpos]
        if self._setpoint is None:
            self._setpoint = float(q.mean())
        step = self.speed * dt
        self._setpoint += float(np.clip(self.travel_target - self._setpoint, -step, step))
        qd = data.qvel[self.index.finger_dof]
        f = self.kp * (self._setpoint - q) - self.kd * qd
        data.ctrl[self.index.finger_ctrl] = np.clip(f, -self.grip_force, self.grip_force)

    def opening(self, data: mujoco.MjData) -> float:
        """Current pad distance, m (from the finger encoders)."""
        return float(2.0 * data.qpos[self.index.finger_qpos].mean())

    @property
    def setpoint_reached(self) -> bool:
        """The moving setpoint has arrived at the travel target (the fingers may still move)."""
        return self._setpoint is not None and abs(self._setpoint - self.travel_target) <= 1e-9

    def settled(self, data: mujoco.MjData, *, speed_tol: float = 1e-3) -> bool:
        """The setpoint has reached its target and the fingers have stopped."""
        if not self.setpoint_reached:
            return False
        return bool(np.all(np.abs(data.qvel[self.index.finger_dof]) < speed_tol))


def external_wrench(
    model: mujoco.MjModel, data: mujoco.MjData, index: SceneIndex
) -> np.ndarray:
    """Gravity-compensated external wrench on the hand, at the TCP, in the TCP frame.

    The wrist sensor measures what the arm exerts on the hand subtree (hand and fingers) in the
    sensor frame: with no contact and at rest that is ``R_sᵀ(-m g)`` and the moment of it about
    the sensor origin, ``c × R_sᵀ(-m g)`` with ``c`` the subtree's centre of mass in the sensor
    frame. The external (contact) wrench is what remains, with the sign flipped (force *on* the
    hand), moved from the sensor origin to the TCP. Quasi-static: the hand's own inertial forces
    are not removed, so use it while the hand moves slowly.

    Returns:
        ``(6,)`` ``[torque about the TCP (N·m), force (N)]`` in the TCP frame.
    """
    R_ws = data.site_xmat[index.ft_site].reshape(3, 3)
    p_ws = data.site_xpos[index.ft_site]
    f_s = data.sensordata[index.force]
    t_s = data.sensordata[index.torque]
    weight_s = R_ws.T @ (-index.hand_mass * model.opt.gravity)
    c_s = R_ws.T @ (data.subtree_com[index.hand_body] - p_ws)
    f_ext = -(f_s - weight_s)
    t_ext = -(t_s - np.cross(c_s, weight_s))
    R_wt = data.site_xmat[index.grasp_site].reshape(3, 3)
    R_st = R_ws.T @ R_wt
    p_st = R_ws.T @ (data.site_xpos[index.grasp_site] - p_ws)
    # Moment about the TCP: t_grasp = t_s - p_st × f.
    t_grasp = t_ext - np.cross(p_st, f_ext)
    return np.r_[R_st.T @ t_grasp, R_st.T @ f_ext]


class CartesianAdmittance:
    """Eq. (2) at the TCP, turned into joint targets by damped least squares.

    Args:
        kinematics: Pinocchio model of the arm (TCP frame), base frame.
        law: The discretised admittance law (its ``dt`` is the control period).
        damping: Damped-least-squares damping ``lambda`` (m, rad).
        iterations: DLS iterations per control period.

    Attributes:
        residual: Norm of ``log6`` (m and rad mixed) from the joint target's TCP to the
            compliant target after the last :meth:`update`: near zero while the target is
            reachable, large when the DLS cannot follow it (a singularity, out of reach).
    """

    def __init__(self, kinematics: URKinematics, law: AdmittanceLaw, *, damping: float = 1e-3,
                 iterations: int = 2) -> None:
        if not (damping > 0 and iterations >= 1):
            raise SimConfigError(
                f"DLS damping must be > 0 and iterations >= 1, got {damping!r}, {iterations!r}"
            )
        self.kin, self.law = kinematics, law
        self.damping, self.iterations = float(damping), int(iterations)
        self._data = kinematics.model.createData()
        self.state = AdmittanceState()
        self.T_base_desired = np.eye(4)
        self.q_command = np.zeros(6)
        self.residual = 0.0

    def start(self, q_command: np.ndarray, T_base_desired: np.ndarray | None = None) -> None:
        """Begin at rest at joint target ``q_command`` (rad); desired TCP = its FK by default."""
        self.q_command = np.asarray(q_command, dtype=float).copy()
        self.T_base_desired = (self.kin.fk_grasp(self.q_command) if T_base_desired is None
                               else np.asarray(T_base_desired, dtype=float))
        self.state = AdmittanceState()
        self.residual = 0.0

    def update(self, wrench_grasp: np.ndarray, R_desired_grasp: np.ndarray) -> np.ndarray:
        """One control period: new offset from the wrench, new joint target from the offset.

        Args:
            wrench_grasp: ``(6,)`` external wrench at the TCP in the current TCP frame.
            R_desired_grasp: ``(3, 3)`` current TCP orientation in the desired TCP frame (the
                wrench is rotated into the desired frame, where the law's offset lives).

        Returns:
            ``(6,)`` joint target, rad.
        """
        w = np.r_[R_desired_grasp @ wrench_grasp[:3], R_desired_grasp @ wrench_grasp[3:]]
        self.state = self.law.step(self.state, w)
        target = pin.SE3(self.T_base_desired @ self.state.T_desired_compliant)
        model, data, frame = self.kin.model, self._data, self.kin.grasp_frame
        q = self.q_command
        lam2 = self.damping**2
        # The last pass only measures what the iterations left (the residual).
        for i in range(self.iterations + 1):
            pin.framesForwardKinematics(model, data, q)
            err = pin.log6(data.oMf[frame].actInv(target)).vector
            if float(err @ err) < 1e-24 or i == self.iterations:
                break
            J = pin.computeFrameJacobian(model, data, q, frame, pin.ReferenceFrame.LOCAL)
            q = q + J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(6), err)
        self.residual = float(np.linalg.norm(err))
        self.q_command = q
        return q
