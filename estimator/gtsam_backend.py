"""``method="gtsam"``: the maximum-likelihood pose as a GTSAM factor graph.

One ``Pose3`` variable; one ``gtsam.CustomFactor`` per grasp whose error is the already
whitened residual of :func:`estimator.grasp_residual` with its analytic Jacobian, so the noise
model is ``noiseModel.Unit.Create(3)`` (or a robust kernel on top of it); an optional
``PriorFactorPose3``. Levenberg–Marquardt from the exact closed form, and the marginal
covariance from ``gtsam.Marginals`` in GTSAM's body ``[omega, v]`` convention.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from functools import partial

import gtsam
import numpy as np

from estimator.diagnostics import (
    DEFAULT_CONFIDENCE,
    RANK_TOL,
    diagnose,
    require_observable,
)
from estimator.errors import ConvergenceError, UnobservableError
from estimator.geometry import check_observations
from estimator.measurement import grasp_residual, stacked_residuals
from estimator.problem import PosePrior, initial_pose, parse_prior, require_grasp_count
from estimator.robust import check_robust, gnc_tls
from estimator.types import GraspObservation, PoseEstimate

__all__ = ["estimate_gtsam"]

_KEY = gtsam.symbol("x", 0)


def _grasp_error(
    obs: GraspObservation, scale: float, this: gtsam.CustomFactor, values: gtsam.Values, H: list
) -> np.ndarray:
    T = values.atPose3(this.keys()[0]).matrix()
    if H is None:
        return scale * grasp_residual(T, obs)
    r, J = grasp_residual(T, obs, jacobian=True)
    H[0] = scale * J
    return scale * r


def _mestimator(robust: str, k: float) -> gtsam.noiseModel.mEstimator.Base:
    m = gtsam.noiseModel.mEstimator
    return {"huber": m.Huber, "cauchy": m.Cauchy, "tukey": m.Tukey}[robust].Create(k)


def _graph(
    observations: Sequence[GraspObservation],
    prior: PosePrior | None,
    weights: np.ndarray | None = None,
    robust: str | None = None,
    threshold: float = 1.0,
) -> gtsam.NonlinearFactorGraph:
    graph = gtsam.NonlinearFactorGraph()
    noise = gtsam.noiseModel.Unit.Create(3)
    if robust is not None:
        noise = gtsam.noiseModel.Robust.Create(_mestimator(robust, threshold), noise)
    for k, obs in enumerate(observations):
        w = 1.0 if weights is None else float(weights[k])
        if w > 0.0:
            graph.add(gtsam.CustomFactor(noise, [_KEY], partial(_grasp_error, obs, np.sqrt(w))))
    if prior is not None:
        graph.add(
            gtsam.PriorFactorPose3(
                _KEY,
                gtsam.Pose3(prior.T_ref_object),
                gtsam.noiseModel.Gaussian.Covariance(prior.covariance),
            )
        )
    return graph


def _optimise(
    graph: gtsam.NonlinearFactorGraph, T_start: np.ndarray, max_iterations: int
) -> tuple[np.ndarray, int, float]:
    values = gtsam.Values()
    values.insert(_KEY, gtsam.Pose3(T_start))
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(max_iterations)
    # Tight tolerances: LM's defaults (1e-5) stop micrometres short on noise-free data.
    params.setRelativeErrorTol(1e-12)
    params.setAbsoluteErrorTol(1e-20)
    params.setErrorTol(0.0)
    optimizer = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
    result = optimizer.optimize()
    iterations = int(optimizer.iterations())
    if iterations >= max_iterations:
        raise ConvergenceError(
            f"Levenberg-Marquardt reached max_iterations={max_iterations} with cost "
            f"{graph.error(result):.6g}; raise max_iterations or give a better initial pose"
        )
    return result.atPose3(_KEY).matrix(), iterations, float(graph.error(result))


def _require_weighted_observable(
    T: np.ndarray,
    observations: Sequence[GraspObservation],
    prior: PosePrior | None,
    robust: str,
    threshold: float,
    rank_tol: float,
) -> None:
    """Raise if the kernel's weights at ``T`` zero out enough grasps to lose observability."""
    m = _mestimator(robust, threshold)
    norms = [float(np.linalg.norm(grasp_residual(T, o))) for o in observations]
    kept = [o for o, e in zip(observations, norms, strict=True) if m.weight(e) > 0.0]
    if len(kept) < len(observations):
        try:
            require_observable(kept, prior, rank_tol=rank_tol)
        except UnobservableError as exc:
            dropped = [k for k, e in enumerate(norms) if m.weight(e) == 0.0]
            raise UnobservableError(
                f"robust kernel {robust!r} (threshold {threshold:.4g}) gives weight 0 to grasps "
                f"{dropped} (whitened residual norms {np.round(norms, 3).tolist()}): {exc}; "
                "raise robust_threshold, or use robust='gnc'",
                directions=exc.directions,
            ) from exc


def estimate_gtsam(
    observations: Sequence[GraspObservation],
    *,
    initial: np.ndarray | None = None,
    prior: PosePrior | tuple[np.ndarray, np.ndarray] | None = None,
    robust: str | None = None,
    robust_threshold: float | None = None,
    confidence: float = DEFAULT_CONFIDENCE,
    max_iterations: int = 100,
    rank_tol: float = RANK_TOL,
) -> PoseEstimate:
    """Maximum-likelihood object pose by Levenberg–Marquardt on a GTSAM factor graph.

    Any number of grasps >= 3 (or >= 1 with a prior). The cost is half the sum of squared
    whitened grasp residuals (:func:`estimator.grasp_residual`), plus the prior's.

    Args:
        observations: The grasps, all in one reference frame.
        initial: ``(4, 4)`` start pose in the reference frame, metres. Default: the exact closed
            form (:func:`estimator.estimate_exact`), or the prior mean if the axes do not span.
        prior: ``(T_ref_object_prior (4, 4), covariance (6, 6))`` or a
            :class:`estimator.PosePrior`: a ``PriorFactorPose3`` with that covariance of the
            body ``[omega, v]`` (rad, m).
        robust: ``None`` (least squares), ``"huber"``, ``"cauchy"``, ``"tukey"`` (GTSAM
            m-estimators with block reweighting, acting on each grasp's whitened residual
            norm; Tukey starts from the Huber solution) or ``"gnc"`` (truncated least squares
            by graduated non-convexity, :func:`estimator.robust.gnc_tls`; rejected grasps get
            weight 0).
        robust_threshold: The kernel's threshold on a grasp's whitened residual norm; default
            :data:`estimator.robust.DEFAULT_THRESHOLD` (3.368, the 99 % point of chi(3)).
        confidence: Confidence of the slip tests in the diagnostics.
        max_iterations: LM iteration limit (per weighted solve for ``"gnc"``).
        rank_tol: Relative singular value below which a direction counts as unobservable.

    Returns:
        The estimate, ``method="gtsam"``, with the ``(6, 6)`` marginal covariance of the body
        ``[omega, v]``; ``info`` holds ``"diagnostics"`` (:class:`estimator.Diagnostics`),
        ``"iterations"``, ``"solve_time"`` (s) and ``"robust"``; with ``robust="gnc"`` also
        ``"weights"`` (``(N,)`` in ``[0, 1]``) and ``"rejected"`` (indices of weight-0 grasps).

    Raises:
        InvalidObservationError: If an item is not a :class:`estimator.GraspObservation`.
        InvalidPoseError: If ``initial`` (or the prior mean) is not a rigid transform.
        InvalidPriorError: If ``prior`` is malformed.
        UnknownRobustKernelError: If ``robust`` is not a known kernel name.
        DegenerateGraspsError: Fewer than 3 grasps and no prior.
        UnobservableError: If the grasps (and prior) leave a pose direction unobservable,
            named in the message; also if GNC rejects grasps until the rest cannot pin the pose.
        ConvergenceError: If LM hits ``max_iterations``.
    """
    obs = check_observations(observations)
    pr = parse_prior(prior)
    robust, threshold = check_robust(robust, robust_threshold)
    require_grasp_count(obs, pr)
    # LM returns quietly on an indeterminate system and Marginals throws: check the rank first.
    require_observable(obs, pr, rank_tol=rank_tol)
    T0 = initial_pose(obs, initial, pr)

    t0 = time.perf_counter()
    weights = None
    extra: dict[str, object] = {}
    if robust == "gnc":
        def solve(w: np.ndarray, T_start: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
            T, its, _ = _optimise(_graph(obs, pr, w), T_start, max_iterations)
            r2 = np.array([float(np.sum(grasp_residual(T, o) ** 2)) for o in obs])
            return T, r2, its

        gnc = gnc_tls(solve, T0, len(obs), threshold=threshold)
        weights = gnc.weights
        inliers = [o for o, w in zip(obs, weights, strict=True) if w > 0]
        require_observable(inliers, pr, rank_tol=rank_tol)
        graph = _graph(obs, pr, weights)
        T, its, cost = _optimise(graph, gnc.T_ref_object, max_iterations)
        iterations = gnc.inner_iterations + its
        extra = {
            "weights": weights,
            "rejected": tuple(int(k) for k in np.flatnonzero(weights == 0)),
            "gnc_outer_iterations": gnc.outer_iterations,
            "gnc_converged": gnc.converged,
        }
    else:
        its = 0
        if robust == "tukey":
            # A redescending kernel needs a start near the inliers' optimum: Huber's first.
            T0, its, _ = _optimise(_graph(obs, pr, robust="huber", threshold=threshold), T0,
                                   max_iterations)
        graph = _graph(obs, pr, robust=robust, threshold=threshold)
        T, iterations, cost = _optimise(graph, T0, max_iterations)
        iterations += its
        if robust is not None:
            _require_weighted_observable(T, obs, pr, robust, threshold, rank_tol)
    values = gtsam.Values()
    values.insert(_KEY, gtsam.Pose3(T))
    covariance = gtsam.Marginals(graph, values).marginalCovariance(_KEY)
    solve_time = time.perf_counter() - t0

    diag = diagnose(
        T, obs, prior=pr, confidence=confidence, rank_tol=rank_tol,
        iterations=iterations, final_cost=cost, solve_time=solve_time,
    )
    est_info = {
        "diagnostics": diag,
        "iterations": iterations,
        "solve_time": solve_time,
        "robust": robust,
        **extra,
    }
    return PoseEstimate(
        T, "gtsam", stacked_residuals(T, obs), covariance=covariance, info=est_info
    )
