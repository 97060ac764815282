"""Many grasp observations from arrays: the checks and the derived fields in array operations.

A Monte Carlo study or a log replay builds thousands of :class:`estimator.GraspObservation`;
one at a time, each validates its three poses and derives its inverses and adjoint in Python,
about 30 µs. :func:`observations_from_arrays` does the same checks (the criteria of
:func:`estimator.se3.validate_pose`, with the same errors) and derivations once per stack.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from estimator import kernels
from estimator.errors import InvalidObservationError
from estimator.se3 import validate_poses
from estimator.types import DEFAULT_SIGMA_ROTATION, DEFAULT_SIGMA_TRANSLATION, GraspObservation

__all__ = ["observations_from_arrays"]


def _frozen(A: np.ndarray) -> np.ndarray:
    A = np.ascontiguousarray(A)
    A.setflags(write=False)
    return A


def _poses(T: object, name: str) -> np.ndarray:
    try:
        return _frozen(validate_poses(T, name))
    except ValueError as exc:  # InvalidPoseError: named as an observation's, as one at a time
        raise InvalidObservationError(str(exc)) from exc


def _sigmas(value: object, name: str, shape: tuple[int, int]) -> list[list[float]]:
    try:
        sig = np.broadcast_to(np.asarray(value, dtype=float), shape)
    except (TypeError, ValueError) as exc:
        raise InvalidObservationError(
            f"{name} must be a positive number or an array of shape {shape}, got {value!r}"
        ) from exc
    bad = ~(np.isfinite(sig) & (sig > 0))
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        raise InvalidObservationError(
            f"{name} must be a positive finite number, got {float(sig[index])!r} at {list(index)}"
        )
    return sig.tolist()


def observations_from_arrays(
    T_object_grasp: np.ndarray,
    T_ref_grasp: np.ndarray,
    T_ref_grasp_commanded: np.ndarray | None = None,
    *,
    sigma_translation: float | np.ndarray = DEFAULT_SIGMA_TRANSLATION,
    sigma_rotation: float | np.ndarray = DEFAULT_SIGMA_ROTATION,
    arms: Sequence[str | None] | None = None,
) -> tuple[tuple[GraspObservation, ...], ...]:
    """``B`` trials of ``n`` :class:`estimator.GraspObservation` each, from stacked poses.

    Every observation is the one ``GraspObservation(...)`` would build from the same values
    (derived fields equal to rounding), and a bad input raises the error it would raise, with
    the index of the offending pose. The observations' arrays are read-only views into shared
    stacks (the planned grasps' arrays and derived fields are shared by every trial).

    Args:
        T_object_grasp: ``(n, 4, 4)`` planned jaw poses shared by every trial, or
            ``(B, n, 4, 4)`` per trial; object frame, m.
        T_ref_grasp: ``(B, n, 4, 4)`` measured jaw poses, each trial's reference frame, m.
        T_ref_grasp_commanded: ``(B, n, 4, 4)`` jaw poses before conforming, or ``None``.
        sigma_translation: Offset std, m: a number or ``(B, n)``.
        sigma_rotation: Tilt std, rad: a number or ``(B, n)``.
        arms: ``n`` arm names (``None`` entries allowed), one per grasp, or ``None``.

    Returns:
        ``B`` tuples of ``n`` observations.

    Raises:
        InvalidObservationError: Shapes that do not match, a pose that is not a rigid
            transform (named ``T_ref_grasp[b, k]``), a sigma that is not positive and finite,
            an arm that is not a string.
    """
    T_rg = _poses(T_ref_grasp, "T_ref_grasp")
    if T_rg.ndim != 4:
        raise InvalidObservationError(f"T_ref_grasp must be (B, n, 4, 4), got {T_rg.shape}")
    B, n = T_rg.shape[:2]
    T_og = _poses(T_object_grasp, "T_object_grasp")
    shared = T_og.shape == (n, 4, 4)
    if not shared and T_og.shape != T_rg.shape:
        raise InvalidObservationError(
            f"T_object_grasp must be (n, 4, 4) or (B, n, 4, 4) = {T_rg.shape}, got {T_og.shape}"
        )
    T_cmd = None
    if T_ref_grasp_commanded is not None:
        T_cmd = _poses(T_ref_grasp_commanded, "T_ref_grasp_commanded")
        if T_cmd.shape != T_rg.shape:
            raise InvalidObservationError(
                f"T_ref_grasp_commanded must have the shape of T_ref_grasp {T_rg.shape}, got "
                f"{T_cmd.shape}"
            )
    sig_t = _sigmas(sigma_translation, "sigma_translation", (B, n))
    sig_r = _sigmas(sigma_rotation, "sigma_rotation", (B, n))
    arm_names = [None] * n if arms is None else list(arms)
    if len(arm_names) != n or not all(a is None or isinstance(a, str) for a in arm_names):
        raise InvalidObservationError(
            f"arms must be {n} strings or None, one per grasp, got {arms!r}"
        )
    T_go = _frozen(kernels.inverse(T_og))
    adjoint_go = _frozen(kernels.se3_adjoint(T_go))
    T_gr = _frozen(kernels.inverse(T_rg))
    w_rotation = 1.0 / np.asarray(sig_r)
    sqrt_information = _frozen(np.stack(
        [w_rotation, w_rotation, 1.0 / np.asarray(sig_t)], axis=-1))

    def grasp(b: int, k: int) -> GraspObservation:
        i = k if shared else (b, k)
        return GraspObservation._assemble({
            "T_object_grasp": T_og[i],
            "T_ref_grasp": T_rg[b, k],
            "T_ref_grasp_commanded": None if T_cmd is None else T_cmd[b, k],
            "sigma_translation": sig_t[b][k],
            "sigma_rotation": sig_r[b][k],
            "arm": arm_names[k],
            "T_grasp_object": T_go[i],
            "T_grasp_ref": T_gr[b, k],
            "adjoint_grasp_object": adjoint_go[i],
            "sqrt_information": sqrt_information[b, k],
        })

    return tuple(tuple(grasp(b, k) for k in range(n)) for b in range(B))
