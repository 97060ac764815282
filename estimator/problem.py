"""Inputs of the optimised estimators, validated once for every back end: prior and start pose."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from estimator import se3
from estimator.closed_form import exact_pose
from estimator.errors import DegenerateGraspsError, InvalidPriorError, check_number
from estimator.geometry import check_observations, check_spanning
from estimator.grasp_stack import grasp_stack
from estimator.observability import checked_observability, observability
from estimator.types import GraspObservation, frozen_array

__all__ = [
    "PosePrior",
    "PreparedProblem",
    "initial_pose",
    "parse_prior",
    "prepare",
    "require_grasp_count",
]



@dataclass(frozen=True, eq=False)
class PosePrior:
    """A Gaussian prior on the object pose, in GTSAM's ``PriorFactorPose3`` convention.

    The prior residual is ``log(inv(T_ref_object_prior) @ T_ref_object)``, a body tangent
    ``[omega, v]`` (rad, m) at the prior mean, with covariance ``covariance``.

    Attributes:
        T_ref_object: ``(4, 4) float``, prior mean of the object pose in the reference frame, m.
        covariance: ``(6, 6) float``, symmetric positive definite, body ``[omega, v]`` (rad, m).
        whitener: ``(6, 6) float``, derived: ``W`` with ``W @ covariance @ W.T = I``.

    Raises:
        InvalidPoseError: If the mean is not a rigid transform.
        InvalidPriorError: If the covariance is not a finite symmetric positive-definite (6, 6).
    """

    T_ref_object: np.ndarray
    covariance: np.ndarray
    whitener: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        T = se3.validate_pose(self.T_ref_object, "prior T_ref_object")
        try:
            C = np.array(self.covariance, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InvalidPriorError(
                f"prior covariance is not numeric: {self.covariance!r}"
            ) from exc
        if C.shape != (6, 6) or not np.all(np.isfinite(C)):
            raise InvalidPriorError(
                f"prior covariance must be a finite (6, 6) array, got shape {C.shape}: "
                f"{C.tolist()}"
            )
        if np.max(np.abs(C - C.T)) > 1e-9 * max(1.0, float(np.max(np.abs(C)))):
            raise InvalidPriorError(f"prior covariance is not symmetric: {C.tolist()}")
        try:
            L = np.linalg.cholesky(0.5 * (C + C.T))
        except np.linalg.LinAlgError as exc:
            raise InvalidPriorError(
                f"prior covariance is not positive definite (eigenvalues "
                f"{np.linalg.eigvalsh(0.5 * (C + C.T)).tolist()})"
            ) from exc
        object.__setattr__(self, "T_ref_object", frozen_array(T))
        object.__setattr__(self, "covariance", frozen_array(0.5 * (C + C.T)))
        # W = inv(L): W C W^T = I, so W @ log(...) is the whitened prior residual.
        object.__setattr__(self, "whitener", frozen_array(np.linalg.inv(L)))

    def residual(self, T_ref_object: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Whitened ``(6,)`` prior residual at ``T_ref_object`` and its ``(6, 6)`` Jacobian.

        The Jacobian is with respect to the body perturbation ``T_ref_object @ exp(xi)``.
        """
        e = se3.log(se3.inverse(self.T_ref_object) @ T_ref_object)
        return self.whitener @ e, self.whitener @ se3.log_derivative(e)


def parse_prior(prior: object) -> PosePrior | None:
    """Turn ``None``, a :class:`PosePrior` or a ``(T_ref_object, covariance)`` pair into a prior.

    Raises:
        InvalidPriorError: If ``prior`` is none of these, or its covariance is malformed.
        InvalidPoseError: If the prior mean is not a rigid transform.
    """
    if prior is None or isinstance(prior, PosePrior):
        return prior
    if not isinstance(prior, tuple | list) or len(prior) != 2:
        raise InvalidPriorError(
            f"prior must be a PosePrior or a (T_ref_object, covariance) pair, got {prior!r}"
        )
    return PosePrior(prior[0], prior[1])


def require_grasp_count(observations: Sequence[GraspObservation], prior: PosePrior | None) -> None:
    """Raise unless there are 3+ grasps, or at least one grasp and a prior.

    Raises:
        DegenerateGraspsError: Too few grasps for the pose to be observable.
    """
    n = len(observations)
    if prior is None and n < 3:
        raise DegenerateGraspsError(
            f"{n} grasp(s) given: at least 3 with non-parallel jaw axes are needed to pin all "
            "six pose coordinates (each grasp pins 3), or give a prior"
        )
    if n < 1:
        raise DegenerateGraspsError("no grasps given")


def initial_pose(
    observations: Sequence[GraspObservation],
    initial: object = None,
    prior: PosePrior | None = None,
) -> np.ndarray:
    """The pose an optimiser starts from.

    An explicit ``initial`` wins. Otherwise the exact closed form
    (:func:`estimator.estimate_exact`) when the jaw axes span 3-D; else the prior mean; else the
    pose that makes grasp 0 exact, ``T_ref_grasp[0] @ inv(T_object_grasp[0])`` (the observability
    check then names what cannot be estimated).

    Args:
        observations: The grasps.
        initial: ``(4, 4)`` start pose in the reference frame, metres, or ``None``.
        prior: The prior, if any.

    Returns:
        ``(4, 4) float`` start pose.

    Raises:
        InvalidPoseError: If ``initial`` is given and is not a rigid transform.
    """
    if initial is not None:
        return se3.validate_pose(initial, "initial")
    try:
        return exact_pose(observations)
    except DegenerateGraspsError:
        pass
    if prior is not None:
        return np.array(prior.T_ref_object)
    o = observations[0]
    return o.T_ref_grasp @ se3.inverse(o.T_object_grasp)


@dataclass(frozen=True, eq=False)
class PreparedProblem:
    """The validated inputs of an optimised estimate.

    Attributes:
        observations: The grasps, checked.
        prior: The parsed prior, or ``None``.
        information_jacobian: ``(3N [+6], 6)`` whitened Jacobian at zero residual
            (:func:`estimator.observability.information_jacobian`): rows ``3k:3k+3`` are
            ``-W_k P Ad(inv(T_object_grasp_k))``.
        T_start: ``(4, 4)`` start pose of the solver, metres (``None``: see :func:`prepare`).
        rank_tol: The rank tolerance the observability was checked with.
    """

    observations: list[GraspObservation]
    prior: PosePrior | None
    information_jacobian: np.ndarray
    T_start: np.ndarray | None
    rank_tol: float
    _observability: list = field(default_factory=list, repr=False)

    @property
    def observability(self) -> tuple:
        """``(J0, singular values, rank, null space)`` for the diagnostics, computed once."""
        if not self._observability:
            J0 = self.information_jacobian
            self._observability.append((J0, *observability(J0, self.rank_tol, equilibrate=True)))
        return self._observability[0]


#: Option values (``rank_tol, min_angle_deg, confidence, max_iterations``, exactly ``float``
#: and ``int``) that passed :func:`prepare`'s range checks: a set seen before skips them. Values
#: of other types are checked on every call.
_PASSED_OPTIONS: set[tuple[float, float, float, int]] = set()
_PASSED_OPTIONS_MAX = 256


def prepare(
    observations: object,
    *,
    initial: object,
    prior: object,
    rank_tol: float,
    min_angle_deg: float,
    confidence: float,
    max_iterations: int,
    start: bool = True,
) -> PreparedProblem:
    """Validate the inputs every optimised back end takes, in the order that names errors best.

    ``start=False``: a back end that computes the exact closed form itself (the compiled CasADi
    solve) gets ``T_start=None`` when there is neither ``initial`` nor a prior.

    Raises:
        InvalidObservationError: If an item is not a :class:`estimator.GraspObservation`.
        InvalidPriorError: If ``prior`` is malformed.
        DegenerateGraspsError: Too few grasps, or (without a prior) axes closer than
            ``min_angle_deg`` to parallel or to one plane.
        UnobservableError: If a pose direction is unobservable, named in words.
        InvalidPoseError: If ``initial`` is not a rigid transform.
        InvalidOptionError: If a numeric option is out of range.
    """
    options = (rank_tol, min_angle_deg, confidence, max_iterations)
    if not (type(rank_tol) is type(min_angle_deg) is type(confidence) is float
            and type(max_iterations) is int and options in _PASSED_OPTIONS):
        check_number("rank_tol", rank_tol, low=0.0, high=1.0)
        check_number("min_angle_deg", min_angle_deg, low=0.0, high=90.0)
        check_number("confidence", confidence, low=0.0, high=1.0)
        check_number("max_iterations", max_iterations, low=1, integer=True, low_open=False)
        if len(_PASSED_OPTIONS) < _PASSED_OPTIONS_MAX:
            _PASSED_OPTIONS.add(options)
    obs = check_observations(observations)
    pr = parse_prior(prior)
    require_grasp_count(obs, pr)
    # LM returns quietly on an indeterminate system and Marginals throws: check the rank first.
    # Smallest over largest eigenvalue of the information far above rank_tol^2 and the rounding
    # of eigvalsh (1e-16) proves full rank without the SVD; anything else gets the SVD check,
    # which names the unobservable directions.
    plan = grasp_stack(obs).plan
    J0 = plan.information_jacobian if pr is None else np.vstack(
        [plan.information_jacobian, pr.whitener])
    full_rank = ("full rank", float(rank_tol))
    if pr is not None or full_rank not in plan.passed:  # without a prior: once per plan
        lam = np.linalg.eigvalsh(J0.T @ J0)
        if not lam[0] > max(1e-12, rank_tol**2) * lam[-1]:
            checked_observability(obs, pr, rank_tol)
        if pr is None:
            plan.passed.add(full_rank)
    if pr is None:
        # Full rank is not enough: axes 0.01 deg apart are observable with metres of std.
        check_spanning(obs, min_angle_deg=min_angle_deg)
        if initial is not None:
            T_start = se3.validate_pose(initial, "initial")
        else:
            T_start = exact_pose(obs, checked=True) if start else None
    else:
        T_start = initial_pose(obs, initial, pr)
    return PreparedProblem(obs, pr, J0, T_start, rank_tol)
