"""``method="casadi"``: the same maximum-likelihood problem, in CasADi symbolics.

The residual of :func:`estimator.grasp_residual` is written here as a CasADi SX expression
(``pinocchio.casadi`` is not in the PyPI wheel): SE(3) exp and log in GTSAM's conventions, with
the small-angle branches guarded by ``if_else`` and Taylor series, so that the expression and its
automatic derivative are exact at a zero error rotation (which is where the optimum of noise-free
data sits). One ``casadi.Function`` per number of grasps maps ``(T_ref_object, xi, grasps)`` to the
stacked whitened residual of ``T_ref_object @ exp(xi)`` and its Jacobian in ``xi``; it is built
once per ``N`` and cached (:func:`stacked_function`). The solver is Levenberg–Marquardt in the
tangent space at the current estimate (``xi = 0``), retracting by ``T @ exp(dx)``.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Sequence

import casadi as ca
import numpy as np

from estimator import se3
from estimator.diagnostics import DEFAULT_CONFIDENCE, RANK_TOL, diagnose, require_observable
from estimator.errors import ConvergenceError
from estimator.geometry import check_observations
from estimator.measurement import PINNED
from estimator.problem import PosePrior, initial_pose, parse_prior, require_grasp_count
from estimator.types import GraspObservation, PoseEstimate

__all__ = ["estimate_casadi", "se3_exp", "se3_log", "stacked_function"]

#: Squared rotation angle (rad^2) below which the Taylor branches are used. Their truncation
#: error there is below 1e-13 relative; the closed forms lose no precision above it.
_SMALL = 1e-4


def _hat(w: ca.SX) -> ca.SX:
    return ca.vertcat(
        ca.horzcat(0, -w[2], w[1]), ca.horzcat(w[2], 0, -w[0]), ca.horzcat(-w[1], w[0], 0)
    )


def se3_exp(xi: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Exponential of a body twist ``xi = [omega, v]`` as ``(R (3, 3), p (3,))`` expressions."""
    w, v = xi[:3], xi[3:]
    t2 = ca.dot(w, w)
    small = t2 < _SMALL
    t = ca.sqrt(ca.if_else(small, 1.0, t2))  # a safe angle: the untaken branch must stay finite
    a = ca.if_else(small, 1 - t2 / 6 + t2**2 / 120, ca.sin(t) / t)
    b = ca.if_else(small, 0.5 - t2 / 24 + t2**2 / 720, (1 - ca.cos(t)) / t**2)
    c = ca.if_else(small, 1.0 / 6 - t2 / 120 + t2**2 / 5040, (t - ca.sin(t)) / t**3)
    W = _hat(w)
    W2 = W @ W
    R = ca.SX.eye(3) + a * W + b * W2
    V = ca.SX.eye(3) + b * W + c * W2
    return R, V @ v


def se3_log(R: ca.SX, p: ca.SX) -> ca.SX:
    """Logarithm ``[omega, v]`` of the rigid transform ``(R (3, 3), p (3,))`` as an expression.

    The angle is ``atan2(|s|, c)`` with ``s = vee(R - R^T) / 2``, accurate at every angle below
    pi (``acos`` of the trace loses half the digits near zero). Near zero the series in
    ``|s|^2`` are used, which are smooth, so derivatives stay exact at the identity.
    """
    s = 0.5 * ca.vertcat(R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1])
    cos_t = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1)
    s2 = ca.dot(s, s)
    small = ca.logic_and(s2 < _SMALL, cos_t > 0)
    s2_safe = ca.if_else(small, 1.0, s2)
    sin_t = ca.sqrt(s2_safe)
    t = ca.atan2(sin_t, cos_t)
    # theta / sin(theta) = asin(s)/s for a small angle.
    ratio = ca.if_else(small, 1 + s2 / 6 + 3 * s2**2 / 40, t / sin_t)
    w = ratio * s
    # V^-1 = I - W/2 + k W^2, k = 1/t^2 - sin t / (2 t (1 - cos t)) = 1/12 + t^2/720 + t^4/30240.
    one_minus_cos = ca.if_else(small, 1.0, 1 - cos_t)
    k = ca.if_else(
        small,
        1.0 / 12 + s2 / 720 + s2**2 / 2016,
        1 / t**2 - sin_t / (2 * t * one_minus_cos),
    )
    W = _hat(w)
    V_inv = ca.SX.eye(3) - 0.5 * W + k * (W @ W)
    return ca.vertcat(w, V_inv @ p)


def _grasp_residual_expr(
    R_ro: ca.SX, p_ro: ca.SX, T_og: ca.SX, T_rg: ca.SX, sqrt_info: ca.SX
) -> ca.SX:
    """Whitened pinned part of ``log(inv(T_ref_object @ T_object_grasp) @ T_ref_grasp)``."""
    R_rp = R_ro @ T_og[:3, :3]
    p_rp = R_ro @ T_og[:3, 3] + p_ro
    R_e = R_rp.T @ T_rg[:3, :3]
    p_e = R_rp.T @ (T_rg[:3, 3] - p_rp)
    e = se3_log(R_e, p_e)
    return sqrt_info * ca.vertcat(*(e[i] for i in PINNED))


@functools.cache
def stacked_function(n: int) -> ca.Function:
    """The compiled residual and Jacobian of ``n`` grasps, built on first use for each ``n``.

    Inputs: ``T`` ``(4, 4)`` the linearisation pose; ``xi`` ``(6,)`` body twist; ``T_og``
    ``(4, 4 n)`` and ``T_rg`` ``(4, 4 n)`` the planned and measured jaw poses side by side;
    ``w`` ``(3, n)`` the whitening weights. Outputs: ``r`` ``(3 n,)`` the whitened residuals at
    ``T @ exp(xi)``, and ``J`` ``(3 n, 6)`` their derivative in ``xi``.

    A pure cache (``functools.cache``): ``stacked_function.cache_info().misses`` counts builds.
    """
    T = ca.SX.sym("T", 4, 4)
    xi = ca.SX.sym("xi", 6)
    T_og = ca.SX.sym("T_og", 4, 4 * n)
    T_rg = ca.SX.sym("T_rg", 4, 4 * n)
    w = ca.SX.sym("w", 3, n)
    dR, dp = se3_exp(xi)
    R = T[:3, :3] @ dR
    p = T[:3, :3] @ dp + T[:3, 3]
    r = ca.vertcat(
        *(
            _grasp_residual_expr(R, p, T_og[:, 4 * k : 4 * k + 4], T_rg[:, 4 * k : 4 * k + 4],
                                 w[:, k])
            for k in range(n)
        )
    )
    return ca.Function(
        f"grasp_residuals_{n}", [T, xi, T_og, T_rg, w], [r, ca.jacobian(r, xi)],
        ["T", "xi", "T_og", "T_rg", "w"], ["r", "J"],
    )


def _pack(observations: Sequence[GraspObservation]) -> tuple[np.ndarray, ...]:
    T_og = np.hstack([o.T_object_grasp for o in observations])
    T_rg = np.hstack([o.T_ref_grasp for o in observations])
    w = np.array([o.sqrt_information for o in observations]).T
    return T_og, T_rg, w


def _evaluate(
    f: ca.Function, data: tuple[np.ndarray, ...], T: np.ndarray, prior: PosePrior | None
) -> tuple[np.ndarray, np.ndarray]:
    r, J = f(T, np.zeros(6), *data)
    r, J = np.asarray(r).ravel(), np.asarray(J)
    if prior is not None:
        rp, Jp = prior.residual(T)
        r, J = np.concatenate([r, rp]), np.vstack([J, Jp])
    return r, J


def _levenberg_marquardt(
    f: ca.Function,
    data: tuple[np.ndarray, ...],
    T: np.ndarray,
    prior: PosePrior | None,
    max_iterations: int,
    step_tol: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    r, J = _evaluate(f, data, T, prior)
    cost = float(r @ r)
    lam = 1e-9
    for it in range(1, max_iterations + 1):
        A = J.T @ J
        dx = -np.linalg.solve(A + lam * np.diag(np.diag(A)), J.T @ r)
        if float(np.max(np.abs(dx))) < step_tol:
            return T, r, J, it
        T_new = T @ se3.exp(dx)
        r_new, J_new = _evaluate(f, data, T_new, prior)
        cost_new = float(r_new @ r_new)
        if cost_new <= cost:
            T, r, J, cost = T_new, r_new, J_new, cost_new
            lam = max(lam / 10, 1e-12)
        else:
            lam *= 10
    raise ConvergenceError(
        f"Levenberg-Marquardt reached max_iterations={max_iterations} with cost {0.5 * cost:.6g}"
        "; raise max_iterations or give a better initial pose"
    )


def estimate_casadi(
    observations: Sequence[GraspObservation],
    *,
    initial: np.ndarray | None = None,
    prior: PosePrior | tuple[np.ndarray, np.ndarray] | None = None,
    confidence: float = DEFAULT_CONFIDENCE,
    max_iterations: int = 50,
    step_tol: float = 1e-12,
    rank_tol: float = RANK_TOL,
) -> PoseEstimate:
    """Maximum-likelihood object pose by tangent-space Levenberg–Marquardt on CasADi functions.

    Same cost, conventions and options as :func:`estimator.estimate_gtsam` (without robust
    kernels). The covariance is ``inv(J^T J)`` at the optimum (with the prior's information),
    body ``[omega, v]`` (rad, m), as GTSAM's marginal.

    Args:
        observations: The grasps, all in one reference frame; any number >= 3 (>= 1 with a
            prior).
        initial: ``(4, 4)`` start pose, metres; default the exact closed form (or prior mean).
        prior: ``(T_ref_object_prior (4, 4), covariance (6, 6))`` or a
            :class:`estimator.PosePrior`.
        confidence: Confidence of the slip tests in the diagnostics.
        max_iterations: Iteration limit.
        step_tol: Converged when the largest step component is below this (rad, m).
        rank_tol: Relative singular value below which a direction counts as unobservable.

    Returns:
        The estimate, ``method="casadi"``, with covariance; ``info`` holds ``"diagnostics"``,
        ``"iterations"`` and ``"solve_time"`` (s).

    Raises:
        InvalidObservationError: If an item is not a :class:`estimator.GraspObservation`.
        InvalidPoseError: If ``initial`` (or the prior mean) is not a rigid transform.
        InvalidPriorError: If ``prior`` is malformed.
        DegenerateGraspsError: Fewer than 3 grasps and no prior.
        UnobservableError: If a pose direction is unobservable, named in the message.
        ConvergenceError: If the solver hits ``max_iterations``.
    """
    obs = check_observations(observations)
    pr = parse_prior(prior)
    require_grasp_count(obs, pr)
    require_observable(obs, pr, rank_tol=rank_tol)
    T0 = initial_pose(obs, initial, pr)

    t0 = time.perf_counter()
    f = stacked_function(len(obs))
    T, r, J, iterations = _levenberg_marquardt(f, _pack(obs), T0, pr, max_iterations, step_tol)
    covariance = np.linalg.inv(J.T @ J)
    covariance = 0.5 * (covariance + covariance.T)
    solve_time = time.perf_counter() - t0

    diag = diagnose(
        T, obs, prior=pr, confidence=confidence, rank_tol=rank_tol,
        iterations=iterations, final_cost=0.5 * float(r @ r), solve_time=solve_time,
    )
    residuals = r[: 3 * len(obs)].reshape(-1, 3)
    return PoseEstimate(
        T, "casadi", residuals, covariance=covariance,
        info={"diagnostics": diag, "iterations": iterations, "solve_time": solve_time},
    )
