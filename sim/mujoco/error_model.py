"""Error sources of a real two-arm cell, for the MuJoCo episode: encoders, bases, F/T, fingers.

:class:`ErrorModel` (frozen, SI, every field zero by default = the perfect simulation) is passed
as ``sim.run_episode(obj, seed, errors=ErrorModel(...))``. The episode builds the scene with the
*true* base poses (:meth:`ErrorModel.true_cell`) while planning, forward kinematics and the
estimators use the modelled ones, and every sensor reading passes through one
:class:`Sensors` object: the joint encoders (:meth:`Sensors.joints`), the finger encoders
(:meth:`Sensors.fingers`) and the wrist wrench (:meth:`Sensors.wrench`). With all fields zero
the readings are returned unchanged and no random number is drawn, so episodes are bit-identical
to those without an error model.

:func:`reading_covariance` gives the covariance of a jaw-pose reading caused by the encoder
noise, through the arm's TCP Jacobian (pinocchio model of :mod:`planning.ur_kinematics`) at the
grasp configuration: the sigmas the estimators declare follow from the error model, not from a
hand-tuned number.

Datasheet numbers (:meth:`ErrorModel.datasheet`), each with its source and conversion:

* **Joint encoders** (Universal Robots, *UR3e technical specifications*): the datasheet gives
  no encoder noise, only the *pose repeatability* ±0.03 mm (ISO 9283). ISO 9283 defines it as
  ``RP = mean(l) + 3 std(l)`` of the distances ``l`` of repeated TCP positions from their mean;
  for an isotropic 3-D Gaussian of per-axis std ``s``, ``l`` is Maxwell-distributed,
  ``mean(l) = 1.596 s`` and ``std(l) = 0.674 s``, so ``RP = 3.617 s`` and ``s = 8.3 µm``. The
  encoder std is the ``sigma_q`` for which white joint noise gives that per-axis TCP std at a
  representative configuration (:func:`encoder_sigma_from_repeatability`): ``3.0e-5`` rad at
  the receiving arm's configuration of a typical handover of the default cell. Repeatability
  also contains the controller's positioning scatter, so this is an *upper bound* of the
  encoder noise.
* **Finger encoders** (Robotiq, *Hand-E instruction manual*): the position register is one
  byte over the 50 mm stroke, so a reading is quantised to ``0.05 / 255 = 0.196`` mm; uniform
  quantisation error has std ``0.196 / sqrt(12) = 0.057`` mm.
* **Wrist force/torque** (Universal Robots, *UR3e technical specifications*, built-in F/T
  sensor, the sensor of the paper's cell): force range 30 N, *precision* 1.0 N, *accuracy*
  3.5 N; torque range 10 N·m, precision 0.1 N·m, accuracy 0.1 N·m. "Precision" is a
  repeatability (a band, not a std): taken as a ±2-sigma band, so ``sigma = precision / 2`` =
  0.5 N and 0.05 N·m per axis. "Accuracy" bounds the systematic error of an uncompensated
  reading; the sensor is zeroed before each closing in the episode (the real cell does the
  same with "zero F/T sensor"), so the datasheet model has no bias (``ft_bias`` is for
  studies of a drifted or mis-zeroed sensor).
* **Base poses and joint zero offsets** are installation errors, on no datasheet: zero in the
  datasheet model (``docs/error_model.md`` studies a 2 mm / 0.5 deg base error).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

from planning.dual_arm import DualArmCell
from planning.ur_kinematics import URKinematics
from sim.errors import SimConfigError

__all__ = [
    "DATASHEET",
    "ErrorModel",
    "Sensors",
    "encoder_sigma_from_repeatability",
    "grasp_jacobian",
    "reading_covariance",
]

#: ISO 9283 repeatability over per-axis std of an isotropic 3-D Gaussian: mean + 3 std of a
#: Maxwell distribution, ``2 sqrt(2/pi) + 3 sqrt(3 - 8/pi)``.
_RP_OVER_SIGMA = 2.0 * math.sqrt(2.0 / math.pi) + 3.0 * math.sqrt(3.0 - 8.0 / math.pi)

#: The datasheet numbers (SI) with their sources; see the module docstring for the conversions.
DATASHEET = {
    "ur3e_pose_repeatability": 0.03e-3,   # m, UR3e technical specifications (ISO 9283)
    "hande_stroke": 0.05,                 # m, Robotiq Hand-E instruction manual
    "hande_position_steps": 255,          # one-byte position register, Hand-E manual
    "ur3e_ft_force_precision": 1.0,       # N, UR3e technical specifications
    "ur3e_ft_force_accuracy": 3.5,        # N, same
    "ur3e_ft_torque_precision": 0.1,      # N·m, same
    "ur3e_ft_torque_accuracy": 0.1,       # N·m, same
}


def grasp_jacobian(kin: URKinematics, q: np.ndarray) -> np.ndarray:
    """Body Jacobian of the jaw (TCP) frame in GTSAM's order.

    Args:
        kin: The arm's kinematics (pinocchio model, TCP frame).
        q: ``(6,)`` joint angles, rad.

    Returns:
        ``(6, 6)`` ``J`` with ``T_base_grasp(q + dq) ≈ T_base_grasp(q) @ Exp(J @ dq)``, the tangent
        ``[omega (rad), v (m)]`` in the TCP frame (pinocchio's LOCAL ``[v, omega]`` reordered).
    """
    data = kin.model.createData()
    q = np.asarray(q, dtype=float)
    pin.computeJointJacobians(kin.model, data, q)
    pin.framesForwardKinematics(kin.model, data, q)
    J = pin.getFrameJacobian(kin.model, data, kin.grasp_frame, pin.ReferenceFrame.LOCAL)
    return np.vstack([J[3:], J[:3]])


def reading_covariance(kin: URKinematics, q: np.ndarray, encoder_sigma: float) -> np.ndarray:
    """``(6, 6)`` covariance of a jaw-pose reading from white encoder noise at ``q``.

    ``Sigma = sigma_q^2 J J^T`` with ``J`` = :func:`grasp_jacobian`: body perturbation
    ``[omega (rad), v (m)]`` of the reading in the TCP frame (the convention of
    ``estimator``'s readings). Full rank away from singularities; strongly correlated between
    rotation and translation (a shoulder error moves the jaw by its lever arm).
    """
    J = grasp_jacobian(kin, q)
    return float(encoder_sigma) ** 2 * (J @ J.T)


def encoder_sigma_from_repeatability(kin: URKinematics, q: np.ndarray,
                                     repeatability: float) -> float:
    """Joint noise std (rad) whose TCP position scatter at ``q`` has ISO 9283 ``repeatability``.

    Per-axis TCP std ``s = repeatability / 3.617`` (module docstring); with white joint noise
    the mean per-axis position variance is ``sigma_q^2 trace(J_v J_v^T) / 3``.
    """
    J = grasp_jacobian(kin, q)
    s = repeatability / _RP_OVER_SIGMA
    return float(s / math.sqrt(np.trace(J[3:] @ J[3:].T) / 3.0))


def _pose(T: object, what: str) -> np.ndarray:
    A = np.asarray(T, dtype=float)
    if A.shape != (4, 4) or not np.all(np.isfinite(A)):
        raise SimConfigError(f"{what} must be a finite (4, 4) pose, got {T!r}")
    R = A[:3, :3]
    if (np.abs(R.T @ R - np.eye(3)).max() > 1e-9 or abs(np.linalg.det(R) - 1) > 1e-9
            or np.abs(A[3] - [0, 0, 0, 1]).max() > 0):
        raise SimConfigError(f"{what} is not a rigid transform: {np.round(A, 6).tolist()}")
    return A


def _vector(v: object, n: int, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise SimConfigError(f"{what} must be {n} finite values, got {v!r}")
    return a


@dataclass(frozen=True)
class ErrorModel:
    """The error sources of the simulated cell (SI; all zero = the perfect simulation).

    Attributes:
        encoder_sigma: Std of the white noise on every joint reading, rad.
        joint_offset: ``{arm: (6,)}`` fixed zero-offset error of each joint encoder, rad: the
            encoder reads ``q_true + offset`` and the servo drives the *reading* to its target.
        base_bias: ``{arm: (4, 4)}`` the true base pose relative to the modelled one,
            ``T_world_base_true[arm] = T_world_base_model[arm] @ base_bias[arm]`` (m). The
            robots are simulated at the true pose; planning, FK and estimation use the model.
        ft_force_sigma: Std of the wrist force noise per axis, N (sensor frame).
        ft_torque_sigma: Std of the wrist torque noise per axis, N·m (sensor frame).
        ft_bias: ``{arm: (6,)}`` constant wrist wrench offset ``[torque N·m, force N]`` in the
            sensor frame.
        finger_sigma: Std of the pad-distance reading (finger encoders), m.
    """

    encoder_sigma: float = 0.0
    joint_offset: Mapping[str, np.ndarray] = field(default_factory=dict)
    base_bias: Mapping[str, np.ndarray] = field(default_factory=dict)
    ft_force_sigma: float = 0.0
    ft_torque_sigma: float = 0.0
    ft_bias: Mapping[str, np.ndarray] = field(default_factory=dict)
    finger_sigma: float = 0.0

    def __post_init__(self) -> None:
        for name in ("encoder_sigma", "ft_force_sigma", "ft_torque_sigma", "finger_sigma"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise SimConfigError(f"ErrorModel.{name} must be a finite number >= 0, got {v!r}")
            object.__setattr__(self, name, float(v))
        for name, check in (("joint_offset", lambda v, w: _vector(v, 6, w)),
                            ("base_bias", _pose),
                            ("ft_bias", lambda v, w: _vector(v, 6, w))):
            m = getattr(self, name)
            if not isinstance(m, Mapping):
                raise SimConfigError(f"ErrorModel.{name} must map arm names to arrays, got {m!r}")
            checked = {str(arm): check(v, f"ErrorModel.{name}[{arm!r}]") for arm, v in m.items()}
            for a in checked.values():
                a.setflags(write=False)
            object.__setattr__(self, name, checked)

    @classmethod
    def datasheet(cls, *, cell: DualArmCell | None = None, q: np.ndarray | None = None,
                  **overrides: object) -> ErrorModel:
        """The sensor noise of the paper's cell from the datasheets (module docstring).

        Args:
            cell: The cell whose kinematics convert the UR3e repeatability into an encoder
                std; default :class:`planning.dual_arm.DualArmCell`.
            q: ``(6,)`` configuration of that conversion, rad; default the receiving arm's
                configuration at a typical handover (shoulder, elbow at mid range).
            **overrides: Fields to set instead (e.g. ``base_bias``).

        Returns:
            ``encoder_sigma`` from the UR3e pose repeatability, ``finger_sigma`` from the
            Hand-E's position register, ``ft_force_sigma``/``ft_torque_sigma`` from the UR3e
            F/T precision; no bias or offset.
        """
        cell = cell or DualArmCell()
        q = _HANDOVER_Q if q is None else _vector(q, 6, "q")
        fields = {
            "encoder_sigma": encoder_sigma_from_repeatability(
                cell.kinematics, q, DATASHEET["ur3e_pose_repeatability"]),
            "finger_sigma": DATASHEET["hande_stroke"] / DATASHEET["hande_position_steps"]
            / math.sqrt(12.0),
            "ft_force_sigma": DATASHEET["ur3e_ft_force_precision"] / 2.0,
            "ft_torque_sigma": DATASHEET["ur3e_ft_torque_precision"] / 2.0,
        }
        fields.update(overrides)
        return cls(**fields)  # type: ignore[arg-type]

    @property
    def is_zero(self) -> bool:
        """Whether every source is off (the episode is then the perfect simulation)."""
        return (self.encoder_sigma == 0 and self.ft_force_sigma == 0
                and self.ft_torque_sigma == 0 and self.finger_sigma == 0
                and not any(np.any(v) for v in self.joint_offset.values())
                and not any(np.any(v) for v in self.ft_bias.values())
                and all(np.array_equal(T, np.eye(4)) for T in self.base_bias.values()))

    def true_cell(self, cell: DualArmCell) -> DualArmCell:
        """The cell as it really is: each biased arm's base at ``T_model @ base_bias``."""
        named = set(self.base_bias) | set(self.joint_offset) | set(self.ft_bias)
        unknown = sorted(named - set(cell.arms))
        if unknown:
            raise SimConfigError(f"ErrorModel names arm(s) {unknown}; the cell has "
                                 f"{list(cell.arms)}")
        if not self.base_bias:
            return cell
        bases = {a: T @ self.base_bias[a] if a in self.base_bias else T
                 for a, T in cell.T_world_base.items()}
        return replace(cell, T_world_base=bases)

    def sensors(self, rng: np.random.Generator) -> Sensors:
        """The sensor reading functions of one episode, drawing noise from ``rng``."""
        return Sensors(self, rng)


#: Receiving-arm configuration of a typical handover of the default cell (rad), used to convert
#: the UR3e's Cartesian repeatability into an encoder std.
_HANDOVER_Q = np.array([3.039, -1.169, -0.912, -2.632, 1.571, -1.674])


class Sensors:
    """What each sensor reads, given the true state: one object per episode.

    Args:
        model: The error model.
        rng: Source of the white noise (drawn only for non-zero sigmas).
    """

    def __init__(self, model: ErrorModel, rng: np.random.Generator) -> None:
        self.model, self.rng = model, rng

    def joints(self, arm: str, q_true: np.ndarray) -> np.ndarray:
        """``(6,)`` joint encoder reading of ``arm`` at true angles ``q_true`` (rad)."""
        m = self.model
        q = q_true
        if arm in m.joint_offset:
            q = q + m.joint_offset[arm]
        if m.encoder_sigma > 0:
            q = q + m.encoder_sigma * self.rng.normal(size=6)
        return q

    def servo_joints(self, arm: str, q_true: np.ndarray) -> np.ndarray:
        """What the joint servo closes its loop on: the reading without its white noise, rad.

        A real controller drives the encoder *reading* to its target, so a zero offset ``o``
        makes it settle at ``q_true = q_target - o``. The white noise is left out of the loop:
        fed back at every 0.5 ms physics step it shakes the simulated arm (measured once: with
        2e-4 rad in the loop the admittance did not come to rest; without it, every planned
        episode of the 1e-4 rad study converged), while a real drive filters it far above
        the arm's bandwidth.
        """
        offset = self.model.joint_offset.get(arm)
        return q_true if offset is None else q_true + offset

    def fingers(self, width_true: float) -> float:
        """Pad-distance reading, m, of the true pad distance ``width_true``."""
        if self.model.finger_sigma > 0:
            return float(width_true + self.model.finger_sigma * self.rng.normal())
        return width_true

    def wrench(self, arm: str, wrench_grasp: np.ndarray, R_sensor_grasp: np.ndarray,
               p_sensor_grasp: np.ndarray) -> np.ndarray:
        """Wrist reading at the TCP: the true wrench plus the sensor's noise and bias.

        Args:
            arm: The arm.
            wrench_grasp: ``(6,)`` true ``[torque N·m, force N]`` at the TCP, TCP frame.
            R_sensor_grasp: ``(3, 3)`` TCP orientation in the sensor frame.
            p_sensor_grasp: ``(3,)`` TCP position in the sensor frame, m.

        Returns:
            ``(6,)`` the reading, moved from the sensor to the TCP like the true wrench (the
            sensor-frame force error also adds a moment ``-p × df`` about the TCP).
        """
        m = self.model
        err = np.array(m.ft_bias[arm]) if arm in m.ft_bias else np.zeros(6)
        noisy = m.ft_force_sigma > 0 or m.ft_torque_sigma > 0
        if noisy:
            err = err + np.r_[m.ft_torque_sigma * self.rng.normal(size=3),
                              m.ft_force_sigma * self.rng.normal(size=3)]
        if not noisy and arm not in m.ft_bias:
            return wrench_grasp
        dt, df = err[:3], err[3:]
        dt_grasp = dt - np.cross(p_sensor_grasp, df)
        return wrench_grasp + np.r_[R_sensor_grasp.T @ dt_grasp, R_sensor_grasp.T @ df]
