"""Many independent estimates at once, as array operations: the Monte Carlo path.

:func:`estimate_batch` takes ``B`` trials of ``n`` grasps each and returns every trial's exact
closed form (``method="exact"``) or maximum-likelihood estimate with covariance
(``method="ml"``) as stacked arrays. The maximum-likelihood solve is Gauss–Newton in the tangent
space at the current estimate, ``T <- T @ exp(dx)``, from the exact closed form, on the analytic
Jacobian of the pinned residual (:func:`estimator.kernels.pinned_residuals`), all trials at once;
a trial stops when its largest step component is below ``step_tol``. From the exact start it
takes 2–4 steps. It has no damping: a trial whose step does not converge within
``max_iterations`` is reported in ``converged`` (the single-trial ``"gtsam"`` Levenberg–Marquardt
is the fallback for it). The covariance is ``inv(J^T J)`` at the solution, GTSAM's marginal.

Per trial the numbers equal those of ``method="gtsam"`` and ``"casadi"`` to 1e-9 (tests).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from estimator import kernels
from estimator.conditioning import scaled_covariance, scaled_gauss_newton_step
from estimator.errors import InvalidObservationError, InvalidOptionError, check_number
from estimator.geometry import MIN_AXIS_ANGLE_DEG, CheckedTrials, check_spanning
from estimator.types import DEFAULT_SIGMA_ROTATION, DEFAULT_SIGMA_TRANSLATION, GraspObservation

__all__ = ["BatchEstimate", "estimate_batch", "estimate_batch_arrays"]


@dataclass(frozen=True, eq=False)
class BatchEstimate:
    """The estimates of ``B`` trials of ``n`` grasps.

    Attributes:
        method: ``"exact"`` or ``"ml"``.
        T_ref_object: ``(B, 4, 4) float``, object poses in each trial's reference frame, m.
        residuals: ``(B, n, 3) float``, whitened residuals (as :attr:`PoseEstimate.residuals`).
        covariance: ``(B, 6, 6) float`` body ``[omega, v]`` covariances (rad, m), or ``None``
            for ``"exact"``.
        iterations: ``(B,) int``, Gauss–Newton steps (0 for ``"exact"``).
        converged: ``(B,) bool``, whether each trial met ``step_tol`` (all true for
            ``"exact"``).
    """

    method: str
    T_ref_object: np.ndarray
    residuals: np.ndarray
    covariance: np.ndarray | None
    iterations: np.ndarray
    converged: np.ndarray

    def __len__(self) -> int:
        return len(self.T_ref_object)


def _stack(
    trials: Sequence[Sequence[GraspObservation]], min_angle_deg: float
) -> tuple[np.ndarray, ...]:
    """``T_object_grasp, T_ref_grasp (B, n, 4, 4)``, sigmas ``(B, n, 2)`` of checked trials."""
    if len(trials) == 0:
        raise InvalidObservationError("estimate_batch needs at least one trial")
    # Every trial through the single-trial checks: sigma ranges, unit plausibility and turned
    # jaw readings (estimator.symmetry) must be what the single-trial methods see. The checks
    # stack the measured poses per plan (estimator.geometry.CheckedTrials).
    checked = CheckedTrials.of(trials)
    n = checked.groups[0][0].n  # the plan of trial 0
    bad = sorted((b, plan.n) for plan, index, *_ in checked.groups if plan.n != n for b in index)
    if bad:
        raise InvalidObservationError(
            f"every trial of a batch needs the same number of grasps: trial 0 has {n}, "
            f"trials {[b for b, _ in bad[:5]]} have {[k for _, k in bad[:5]]}"
        )
    for _plan, _, lists, _ in checked.groups:
        # Spanning depends on the planned axes only: checked once per plan (and cached).
        check_spanning(lists[0], min_angle_deg=min_angle_deg)
    if len(checked.groups) == 1:
        plan, _, _, T_rg = checked.groups[0]
        T_og = np.broadcast_to(plan.T_object_grasp, T_rg.shape)
        sig = np.broadcast_to(np.stack([plan.sigma_rotation, plan.sigma_translation], axis=-1),
                              (*T_rg.shape[:2], 2))
    else:
        B = len(trials)
        T_rg, T_og, sig = np.empty((B, n, 4, 4)), np.empty((B, n, 4, 4)), np.empty((B, n, 2))
        for plan, index, _, T_group in checked.groups:
            T_rg[index], T_og[index] = T_group, plan.T_object_grasp
            sig[index] = np.stack([plan.sigma_rotation, plan.sigma_translation], axis=-1)
    return T_og, T_rg, sig


def estimate_batch(
    trials: Sequence[Sequence[GraspObservation]],
    *,
    method: Literal["exact", "ml"] = "ml",
    max_iterations: int = 20,
    step_tol: float = 1e-12,
    min_angle_deg: float = MIN_AXIS_ANGLE_DEG,
) -> BatchEstimate:
    """Estimate the object pose of many independent trials with array operations.

    Args:
        trials: ``B`` trials, each the ``n`` grasps of one regrasp sequence (same ``n`` for all),
            each trial in its own reference frame. No prior, no robust kernel (use the
            single-trial methods for those).
        method: ``"exact"`` (:func:`estimator.estimate_exact` per trial) or ``"ml"`` (the
            maximum likelihood of ``"gtsam"``/``"casadi"``, with covariance).
        max_iterations: Gauss–Newton step limit of ``"ml"``.
        step_tol: A trial has converged when its largest step component is below this (rad, m).
        min_angle_deg: Degeneracy threshold, see :func:`estimator.check_spanning`.

    Returns:
        The :class:`BatchEstimate`.

    Raises:
        InvalidObservationError: An item is not a :class:`GraspObservation`, or the trials have
            different numbers of grasps.
        DegenerateGraspsError: A trial's grasps do not span 3-D (as the single-trial methods).
        InvalidOptionError: Unknown ``method`` or an option out of range.
    """
    _check_options(method, max_iterations, step_tol, min_angle_deg)
    T_og, T_rg, sig = _stack(trials, min_angle_deg)
    return _solve(T_og, T_rg, sig[..., 0], sig[..., 1], method, max_iterations, step_tol)


def estimate_batch_arrays(
    T_object_grasp: np.ndarray,
    T_ref_grasp: np.ndarray,
    *,
    sigma_translation: float | np.ndarray = DEFAULT_SIGMA_TRANSLATION,
    sigma_rotation: float | np.ndarray = DEFAULT_SIGMA_ROTATION,
    method: Literal["exact", "ml"] = "ml",
    max_iterations: int = 20,
    step_tol: float = 1e-12,
    min_angle_deg: float = MIN_AXIS_ANGLE_DEG,
) -> BatchEstimate:
    """:func:`estimate_batch` on arrays: no :class:`GraspObservation` objects to build.

    Args:
        T_object_grasp: ``(n, 4, 4)`` planned jaw poses shared by every trial, or
            ``(B, n, 4, 4)`` per trial; object frame, m.
        T_ref_grasp: ``(B, n, 4, 4)`` measured jaw poses, each trial's reference frame, m.
        sigma_translation: Offset std, m: a number or ``(B, n)``.
        sigma_rotation: Tilt std, rad: a number or ``(B, n)``.
        method: As :func:`estimate_batch`.
        max_iterations: As :func:`estimate_batch`.
        step_tol: As :func:`estimate_batch`.
        min_angle_deg: As :func:`estimate_batch`.

    Returns:
        The :class:`BatchEstimate`.

    Raises:
        InvalidObservationError: Shapes that do not match, non-finite poses, sigmas that are
            not positive.
        InvalidPoseError: A planned jaw pose that is not a rigid transform.
        DegenerateGraspsError: Planned grasps that do not span 3-D.
        InvalidOptionError: As :func:`estimate_batch`.
    """
    _check_options(method, max_iterations, step_tol, min_angle_deg)
    T_rg = np.asarray(T_ref_grasp, dtype=float)
    T_og = np.asarray(T_object_grasp, dtype=float)
    if T_rg.ndim != 4 or T_rg.shape[2:] != (4, 4):
        raise InvalidObservationError(f"T_ref_grasp must be (B, n, 4, 4), got {T_rg.shape}")
    B, n = T_rg.shape[:2]
    if T_og.shape == (n, 4, 4):
        T_og = np.broadcast_to(T_og, T_rg.shape)
    if T_og.shape != T_rg.shape:
        raise InvalidObservationError(
            f"T_object_grasp must be (n, 4, 4) or (B, n, 4, 4) = {T_rg.shape}, got {T_og.shape}"
        )
    if not (np.all(np.isfinite(T_rg)) and np.all(np.isfinite(T_og))):
        raise InvalidObservationError("jaw poses must be finite")
    sig_r = np.broadcast_to(np.asarray(sigma_rotation, dtype=float), (B, n))
    sig_t = np.broadcast_to(np.asarray(sigma_translation, dtype=float), (B, n))
    if not (np.all(sig_r > 0) and np.all(sig_t > 0) and np.all(np.isfinite(sig_r))
            and np.all(np.isfinite(sig_t))):
        raise InvalidObservationError("sigmas must be positive and finite")
    seen: set[bytes] = set()
    for b in range(1 if T_og.strides[0] == 0 else B):
        key = T_og[b].tobytes()
        if key not in seen:
            seen.add(key)
            check_spanning([GraspObservation(T, T) for T in T_og[b]],
                           min_angle_deg=min_angle_deg)
    return _solve(T_og, T_rg, sig_r, sig_t, method, max_iterations, step_tol)


def _check_options(method: str, max_iterations: int, step_tol: float,
                   min_angle_deg: float) -> None:
    if method not in ("exact", "ml"):
        raise InvalidOptionError(f"method must be 'exact' or 'ml', got {method!r}")
    check_number("max_iterations", max_iterations, low=1, integer=True, low_open=False)
    check_number("step_tol", step_tol, low=0.0)
    check_number("min_angle_deg", min_angle_deg, low=0.0, high=90.0)


def _solve(
    T_og: np.ndarray, T_rg: np.ndarray, sig_r: np.ndarray, sig_t: np.ndarray, method: str,
    max_iterations: int, step_tol: float,
) -> BatchEstimate:
    """The batched closed form and Gauss-Newton on checked ``(B, n, ...)`` arrays."""
    B, n = T_og.shape[:2]
    T = kernels.exact_pose(T_og[..., :3, 1], T_rg[..., :3, 1], T_og[..., :3, 3],
                           T_rg[..., :3, 3], sig_r, sig_t)
    T_go = kernels.inverse(T_og)
    w = np.empty((B, n, 3))
    w[..., 0] = w[..., 1] = 1.0 / sig_r
    w[..., 2] = 1.0 / sig_t
    iterations = np.zeros(B, dtype=int)
    if method == "exact":
        r = kernels.pinned_residuals(T, T_go, T_rg, w)
        return BatchEstimate("exact", T, r, None, iterations, np.ones(B, dtype=bool))
    active = np.arange(B)
    for _ in range(max_iterations):
        every = len(active) == B  # slices, not copies, while every trial is still moving
        sel = slice(None) if every else active
        r, J = kernels.pinned_residuals(T[sel], T_go[sel], T_rg[sel], w[sel], jacobian=True)
        J = J.reshape(len(active), 3 * n, 6)
        # Column-scaled (issue 11): equal to the plain normal equations where those succeed.
        dx = scaled_gauss_newton_step(J, r.reshape(len(active), 3 * n))
        T[sel] = T[sel] @ kernels.se3_exp(dx)
        iterations[sel] += 1
        active = active[np.max(np.abs(dx), axis=-1) >= step_tol]
        if len(active) == 0:
            break
    converged = np.ones(B, dtype=bool)
    converged[active] = False
    r, J = kernels.pinned_residuals(T, T_go, T_rg, w, jacobian=True)
    J = J.reshape(B, 3 * n, 6)
    cov = scaled_covariance(J)
    return BatchEstimate("ml", T, r, cov, iterations, converged)
