"""The grasp-plane measurement model that every estimator shares.

A flat-pad grasp pins three of the six coordinates of the jaw relative to the object: the two
tilts of the jaw axis and the offset along it. With the grasp frame's y axis (``T[:3, 1]``) the
opening axis, these are the components ``omega_x, omega_z, v_y`` of the body error

    e = log(inv(T_ref_object @ T_object_grasp) @ T_ref_grasp),   e = [omega, v].

The free components (spin ``omega_y`` about the jaw axis and the slide ``v_x, v_z`` in the pad
plane) are exactly zero-cost: a spin about y with a slide in the xz plane has ``omega_x =
omega_z = v_y = 0`` in its logarithm, so the residual vanishes on the whole set of poses a grasp
cannot tell apart.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from estimator import kernels, se3
from estimator.grasp_stack import grasp_stack
from estimator.types import GraspObservation

__all__ = [
    "PINNED",
    "commanded_poses",
    "grasp_error",
    "grasp_residual",
    "stacked_residuals",
]

#: Indices of the pinned components ``omega_x, omega_z, v_y`` in a ``[omega, v]`` tangent.
PINNED = (0, 2, 4)
_PINNED = list(PINNED)
#: Largest number of grasps for which :func:`stacked_residuals` loops over the grasps.
_SCALAR_MAX = 8


def grasp_error(T_ref_object: np.ndarray, obs: GraspObservation) -> np.ndarray:
    """``(6,)`` body error ``[omega, v]`` of the measured jaw relative to the predicted one."""
    return se3.log(_error_pose(T_ref_object, obs))


def _error_pose(T_ref_object: np.ndarray, obs: GraspObservation) -> np.ndarray:
    """``inv(T_ref_object @ T_object_grasp) @ T_ref_grasp``."""
    return se3.inverse(T_ref_object @ obs.T_object_grasp) @ obs.T_ref_grasp


def grasp_residual(
    T_ref_object: np.ndarray, obs: GraspObservation, *, jacobian: bool = False
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Whitened residual of one grasp at a candidate object pose.

    Args:
        T_ref_object: ``(4, 4) float``, candidate object pose in the reference frame, metres.
        obs: The grasp.
        jacobian: Also return the derivative with respect to a body perturbation
            ``T_ref_object @ exp(xi)``.

    Returns:
        ``(3,)`` whitened ``[omega_x/sigma_rot, omega_z/sigma_rot, v_y/sigma_trans]``, and with
        ``jacobian=True`` also its ``(3, 6)`` derivative with respect to ``xi = [omega, v]``.
    """
    e = se3.log(_error_pose(T_ref_object, obs))
    w = obs.sqrt_information
    if not jacobian:
        return w * e[_PINNED]
    J_log = se3.log_derivative(e)
    # inv(X exp(xi) T_og) T_rg = E exp(-Ad(inv(T_rg) X) xi), so d log / d xi = -Jr^-1(e) Ad(.)
    H6 = -J_log @ se3.adjoint(obs.T_grasp_ref @ T_ref_object)
    return w * e[_PINNED], w[:, None] * H6[_PINNED]


def stacked_residuals(
    T_ref_object: np.ndarray, observations: Sequence[GraspObservation]
) -> np.ndarray:
    """``(N, 3)`` whitened residuals of every grasp at ``T_ref_object``.

    A few grasps one by one (scalar logarithm), more as one stack (:mod:`estimator.kernels`):
    below ~10 grasps numpy's per-call overhead outweighs the stacking. The arrays come from the
    grasps' :class:`estimator.grasp_stack.GraspStack` (made by the checks).
    """
    stack = grasp_stack(observations)
    plan = stack.plan
    T = np.asarray(T_ref_object, dtype=float)
    if plan.n > _SCALAR_MAX:
        return kernels.pinned_residuals(T, plan.T_grasp_object, stack.T_ref_grasp,
                                        plan.sqrt_information)
    E = plan.T_grasp_object @ se3.inverse(T) @ stack.T_ref_grasp
    out = []
    for k, (rows, (w0, w1, w2)) in enumerate(zip(E[:, :3].tolist(), plan.weights, strict=True)):
        e = se3.log_components(rows)
        if e is None:  # near a half turn
            e = kernels.se3_log(E[k]).tolist()
        out.append([w0 * e[0], w1 * e[2], w2 * e[4]])
    return np.array(out).reshape(-1, 3)


def commanded_poses(observations: Sequence[GraspObservation]) -> list[np.ndarray | None]:
    """The jaw pose each grasp was commanded to before it conformed, in the reference frame.

    An explicit ``T_ref_grasp_commanded`` wins. Otherwise grasp ``k > 0`` was commanded at the
    planned relative pose to the hand holding the object (the previous grasp), as the paper's
    authors do: ``T_ref_grasp[k-1] @ inv(T_object_grasp[k-1]) @ T_object_grasp[k]``. The first
    grasp has no predecessor: ``None`` unless given.

    Returns:
        One ``(4, 4)`` pose (or ``None`` for an unknown first command) per observation.
    """
    out: list[np.ndarray | None] = []
    for k, obs in enumerate(observations):
        if obs.T_ref_grasp_commanded is not None:
            out.append(np.array(obs.T_ref_grasp_commanded))
        elif k == 0:
            out.append(None)
        else:
            prev = observations[k - 1]
            out.append(prev.T_ref_grasp @ se3.inverse(prev.T_object_grasp) @ obs.T_object_grasp)
    return out
