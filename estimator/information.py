"""Fisher information of grasps and the choice of the next grasp by optimal design.

The information of a set of grasps about the object pose is ``J^T J`` of the stacked whitened
residual of :mod:`estimator.measurement`, ``J`` its derivative with respect to the body
perturbation ``T_ref_object @ exp(xi)``, ``xi = [omega (rad), v (m)]``. For a measured grasp
``J`` is taken at its measurement; for a planned grasp (a ``(4, 4) T_object_grasp`` with no
measurement yet) at zero error, the predicted ``T_ref_grasp = T_ref_object @ T_object_grasp``,
where it reduces to ``-W P Ad(inv(T_object_grasp))`` (``P`` picks ``omega_x, omega_z, v_y``): in
the object's body frame the information of a planned grasp does not depend on where the object
is.

Singular information. One or two grasps pin at most 5 of 6 coordinates. The criteria then
return their limit — log det ``-inf`` (D), trace of covariance ``+inf`` (A), smallest eigenvalue
``0`` (E) — rather than a number dominated by round-off; a rank is "full" when the smallest
eigenvalue exceeds ``1e-12`` times the largest. Pass ``prior_information`` (e.g. the inverse of
the placement covariance) to rank candidates meaningfully with fewer than three grasps.

Units: the A and E criteria mix rad² and m²; ``length_scale`` (m) measures translations in units
of a characteristic length (e.g. the object's size) so that a 1 mm error on a 0.1 m object
weighs like 0.01 rad. The D criterion is unit-free up to a constant.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np

from estimator import se3
from estimator.errors import InvalidCriterionError, InvalidObservationError
from estimator.measurement import PINNED, grasp_residual
from estimator.types import DEFAULT_SIGMA_ROTATION, DEFAULT_SIGMA_TRANSLATION, GraspObservation

__all__ = ["criterion_score", "information_matrix", "rank_candidates", "triplet_information"]

#: Eigenvalue ratio below which an information matrix counts as singular.
SINGULAR_RTOL = 1e-12

Criterion = Literal["d", "a", "e"]


def _planned_jacobian(
    T_object_grasp: np.ndarray, sigma_translation: float, sigma_rotation: float
) -> np.ndarray:
    w = np.array([1.0 / sigma_rotation, 1.0 / sigma_rotation, 1.0 / sigma_translation])
    return -w[:, None] * se3.adjoint(se3.inverse(T_object_grasp))[list(PINNED)]


def information_matrix(
    T_ref_object: np.ndarray,
    observations_or_planned: Sequence[GraspObservation | np.ndarray] | np.ndarray,
    *,
    sigma_translation: float = DEFAULT_SIGMA_TRANSLATION,
    sigma_rotation: float = DEFAULT_SIGMA_ROTATION,
) -> np.ndarray:
    """Fisher information ``J^T J`` of grasps about the object pose.

    Args:
        T_ref_object: ``(4, 4) float``, object pose in the reference frame, metres (where the
            measured grasps are linearised).
        observations_or_planned: Measured grasps (:class:`GraspObservation`, their own sigmas)
            and/or planned ones (``(4, 4) T_object_grasp``, object frame, metres; an
            ``(N, 4, 4)`` array is N planned grasps), in any mix.
        sigma_translation: Std of a planned grasp's offset along its jaw axis, m.
        sigma_rotation: Std of each of a planned grasp's two tilts, rad.

    Returns:
        ``(6, 6) float`` information of the body perturbation ``[omega (rad), v (m)]``.

    Raises:
        InvalidPoseError: A pose is malformed.
        InvalidObservationError: A sigma is not positive.
    """
    if not (sigma_translation > 0 and sigma_rotation > 0):
        raise InvalidObservationError(
            f"sigmas must be positive, got sigma_translation={sigma_translation!r}, "
            f"sigma_rotation={sigma_rotation!r}"
        )
    T = se3.validate_pose(T_ref_object, "T_ref_object")
    items = observations_or_planned
    if isinstance(items, np.ndarray):
        items = list(items.reshape(-1, 4, 4))
    info = np.zeros((6, 6))
    for k, item in enumerate(items):
        if isinstance(item, GraspObservation):
            _, J = grasp_residual(T, item, jacobian=True)
        else:
            T_og = se3.validate_pose(item, f"planned grasp [{k}]")
            J = _planned_jacobian(T_og, sigma_translation, sigma_rotation)
        info += J.T @ J
    return info


def _scaled(info: np.ndarray, length_scale: float | None) -> np.ndarray:
    if length_scale is None:
        return info
    d = np.r_[np.ones(3), np.full(3, float(length_scale))]
    return info * np.outer(d, d)


def criterion_score(
    information: np.ndarray, criterion: Criterion = "d", *, length_scale: float | None = None
) -> float:
    """Score of a ``(6, 6)`` information matrix under an optimal-design criterion.

    Args:
        information: ``(6, 6)`` information of ``[omega, v]``.
        criterion: ``"d"``: log det (maximise); ``"a"``: trace of the covariance (minimise);
            ``"e"``: smallest eigenvalue (maximise).
        length_scale: Characteristic length, m, for the A and E criteria (module docstring);
            ``None`` keeps SI units.

    Returns:
        The score; ``-inf`` / ``+inf`` / ``0.0`` for singular information (module docstring).

    Raises:
        InvalidCriterionError: Unknown ``criterion``.
    """
    if criterion not in ("d", "a", "e"):
        raise InvalidCriterionError(f"criterion must be 'd', 'a' or 'e', got {criterion!r}")
    info = _scaled(0.5 * (information + information.T), length_scale)
    evals = np.linalg.eigvalsh(info)
    singular = evals[0] <= SINGULAR_RTOL * max(evals[-1], 0.0) or evals[-1] <= 0.0
    if criterion == "d":
        return -math.inf if singular else float(np.sum(np.log(evals)))
    if criterion == "a":
        return math.inf if singular else float(np.sum(1.0 / evals))
    return 0.0 if singular else float(evals[0])


def rank_candidates(
    T_ref_object: np.ndarray,
    observations: Sequence[GraspObservation],
    candidates: Sequence[np.ndarray] | np.ndarray,
    *,
    criterion: Criterion = "d",
    sigma_translation: float = DEFAULT_SIGMA_TRANSLATION,
    sigma_rotation: float = DEFAULT_SIGMA_ROTATION,
    prior_information: np.ndarray | None = None,
    length_scale: float | None = None,
) -> list[tuple[int, float]]:
    """Rank candidate next grasps by the information they would add.

    Args:
        T_ref_object: ``(4, 4)``, current object pose estimate in the reference frame, metres.
        observations: The grasps made so far (may be empty).
        candidates: ``(4, 4) T_object_grasp`` per candidate, object frame, metres.
        criterion: ``"d"`` (log det of information), ``"a"`` (trace of covariance) or ``"e"``
            (smallest eigenvalue of information).
        sigma_translation: Expected offset std of a candidate, m.
        sigma_rotation: Expected tilt std of a candidate, rad.
        prior_information: ``(6, 6)`` information already known (e.g. inverse placement
            covariance), added to every candidate's total.
        length_scale: See :func:`criterion_score`.

    Returns:
        ``(candidate index, score)`` pairs, best first (ties keep the candidates' order).

    Raises:
        InvalidCriterionError: Unknown ``criterion``.
        InvalidPoseError: A pose is malformed.
    """
    if criterion not in ("d", "a", "e"):
        raise InvalidCriterionError(f"criterion must be 'd', 'a' or 'e', got {criterion!r}")
    base = information_matrix(T_ref_object, list(observations))
    if prior_information is not None:
        base = base + np.asarray(prior_information, dtype=float).reshape(6, 6)
    scores = []
    for k, T_og in enumerate(list(np.asarray(candidates, dtype=float).reshape(-1, 4, 4))):
        added = information_matrix(
            T_ref_object, [T_og], sigma_translation=sigma_translation,
            sigma_rotation=sigma_rotation,
        )
        scores.append((k, criterion_score(base + added, criterion, length_scale=length_scale)))
    sign = 1.0 if criterion == "a" else -1.0
    return sorted(scores, key=lambda ks: sign * ks[1])


def triplet_information(
    T_object_grasps: np.ndarray,
    *,
    sigma_translation: float = DEFAULT_SIGMA_TRANSLATION,
    sigma_rotation: float = DEFAULT_SIGMA_ROTATION,
) -> float:
    """Log det of the information of a planned set of grasps, for ranking triplets.

    Pose-independent (body frame) and invariant to the choice of the object frame's origin
    and orientation (a change of frame multiplies the information by an adjoint, det 1).

    Args:
        T_object_grasps: ``(N, 4, 4) float``, planned jaw poses in the object frame, metres.
        sigma_translation: Offset std, m.
        sigma_rotation: Tilt std, rad.

    Returns:
        ``log det`` of the ``(6, 6)`` information (units of ``[omega, v]`` in rad, m), ``-inf``
        when the grasps do not pin all six coordinates.
    """
    info = information_matrix(
        np.eye(4), np.asarray(T_object_grasps, dtype=float).reshape(-1, 4, 4),
        sigma_translation=sigma_translation, sigma_rotation=sigma_rotation,
    )
    return criterion_score(info, "d")
