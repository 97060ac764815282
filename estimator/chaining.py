"""Chain jaw poses measured while the object is carried into one reference frame.

Between handovers the object moves with the hand that holds it. The estimator needs every jaw
pose in one frame in which the object does not move. Because the object is rigidly held by the
hand that made the previous grasp, the motion of that hand since its own grasp is exactly the
object's motion, and undoing it brings the new grasp into the reference frame:

    T_ref_grasp[k] = T_ref_grasp[k-1] @ inv(T_world_holder[k]) @ T_world_grasp[k]

where ``T_world_holder[k]`` is the holding hand's jaw pose when grasp ``k`` is measured and
``T_ref_grasp[0] = T_world_grasp[0]`` (the reference frame is the world frame at grasp 1).
The same holds for commanded poses. Poses measured in each arm's own base frame are first
brought to the world frame with that arm's base pose.

Noise. Every chained pose composes the previous chained pose with the holder reading, so the
reading errors of all earlier grasps and holder readings, all six components of them (the free
slide and spin of one grasp land in the pinned components of the next), enter every later
observation: the chained observations carry correlated noise, which the static-frame
estimators (independent noise on each grasp's pinned components) ignore. When the readings'
noise matters, use :func:`estimator.estimate_handover` (and
:func:`estimator.calibrate_handover_bias` for an arm's base bias) on the raw readings: measured
with 0.2 mm / 0.1 deg per reading axis, the chain + ``gtsam`` path has NEES ~29 instead of 6. A
bias of one arm's base pose does not survive the chaining as the static left transform that
:func:`estimator.calibrate_arm_bias` fits either.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from estimator import se3
from estimator.errors import InvalidObservationError
from estimator.handover_symmetry import resolve_handover_symmetry
from estimator.types import DEFAULT_SIGMA_ROTATION, DEFAULT_SIGMA_TRANSLATION, GraspObservation

__all__ = ["MeasuredGrasp", "chain_handovers"]


@dataclass(frozen=True, eq=False)
class MeasuredGrasp:
    """One grasp as a two-arm robot logs it, in an arm's base frame.

    Attributes:
        T_object_grasp: ``(4, 4)``, planned jaw pose in the object frame, metres.
        arm: Name of the arm that grasps.
        T_base_grasp: ``(4, 4)``, the conformed jaw pose in that arm's base frame (encoders + FK).
        T_base_holder: ``(4, 4)`` or ``None``: the jaw pose of the hand holding the object (the
            arm of the previous grasp), in *its* base frame, when this grasp is measured. Needed
            for every grasp but the first.
        T_base_grasp_commanded: ``(4, 4)`` or ``None``, the commanded jaw pose in the grasping
            arm's base frame.
        sigma_translation: Std of the offset along the jaw axis, m.
        sigma_rotation: Std of each pad-tilt angle, rad.
    """

    T_object_grasp: np.ndarray
    arm: str
    T_base_grasp: np.ndarray
    T_base_holder: np.ndarray | None = None
    T_base_grasp_commanded: np.ndarray | None = None
    sigma_translation: float = DEFAULT_SIGMA_TRANSLATION
    sigma_rotation: float = DEFAULT_SIGMA_ROTATION


def chain_handovers(
    grasps: Sequence[MeasuredGrasp],
    T_world_base: Mapping[str, np.ndarray] | None = None,
) -> list[GraspObservation]:
    """Turn a logged handover sequence into observations in one reference frame.

    Readings reported turned 180 deg about the approach axis are turned back first
    (:func:`estimator.handover_symmetry.resolve_handover_symmetry`).

    Args:
        grasps: The grasps in execution order; grasp ``k > 0`` is held by ``grasps[k-1].arm``.
        T_world_base: ``(4, 4)`` pose of each arm's base in the world frame, by arm name;
            ``None`` when every pose is already in one world frame.

    Returns:
        One :class:`GraspObservation` per grasp, in the world frame at the time of grasp 1. Their
        noise is correlated across grasps (module docstring): for carried objects with noisy
        readings prefer :func:`estimator.estimate_handover`.

    Raises:
        InvalidObservationError: A grasp after the first without ``T_base_holder``, an arm with
            no base pose, or a malformed pose (named by grasp index and field).
    """
    bases = {name: se3.validate_pose(T, f"T_world_base[{name!r}]")
             for name, T in (T_world_base or {}).items()}
    grasps = list(grasps)
    out = _chain(grasps, bases, T_world_base is not None)  # validates every reading
    # Issue 11: a turned first reading turns the whole chain, which the static-frame check
    # cannot see; the per-arm readings can tell (estimator.handover_symmetry).
    resolved, turned = resolve_handover_symmetry(grasps, bases if T_world_base is not None
                                                 else None)
    return _chain(resolved, bases, T_world_base is not None) if turned else out


def _chain(grasps: Sequence[MeasuredGrasp], bases: Mapping[str, np.ndarray],
           with_bases: bool) -> list[GraspObservation]:
    def to_world(arm: str, T: np.ndarray, what: str) -> np.ndarray:
        T = se3.validate_pose(T, what)
        if not with_bases:
            return T
        if not isinstance(arm, str) or arm not in bases:  # issue 11: unhashable arms too
            raise InvalidObservationError(
                f"{what}: arm {arm!r} has no base pose; known arms: {sorted(bases)}"
            )
        return bases[arm] @ T

    out: list[GraspObservation] = []
    for k, g in enumerate(grasps):
        T_world_grasp = to_world(g.arm, g.T_base_grasp, f"grasps[{k}].T_base_grasp")
        T_world_cmd = (
            None if g.T_base_grasp_commanded is None
            else to_world(g.arm, g.T_base_grasp_commanded, f"grasps[{k}].T_base_grasp_commanded")
        )
        if k == 0:
            T_ref_world = np.eye(4)
        else:
            if g.T_base_holder is None:
                raise InvalidObservationError(
                    f"grasps[{k}].T_base_holder is missing: the pose of the holding hand "
                    f"(arm {grasps[k - 1].arm!r}) is needed to chain grasp {k} into the "
                    "reference frame"
                )
            T_world_holder = to_world(grasps[k - 1].arm, g.T_base_holder,
                                      f"grasps[{k}].T_base_holder")
            T_ref_world = out[-1].T_ref_grasp @ se3.inverse(T_world_holder)
        out.append(
            GraspObservation(
                T_object_grasp=g.T_object_grasp,
                T_ref_grasp=T_ref_world @ T_world_grasp,
                T_ref_grasp_commanded=None if T_world_cmd is None else T_ref_world @ T_world_cmd,
                sigma_translation=g.sigma_translation,
                sigma_rotation=g.sigma_rotation,
                arm=g.arm,
            )
        )
    return out
