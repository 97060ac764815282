"""``method="gtsam"``: the maximum-likelihood pose as a GTSAM factor graph.

One ``Pose3`` variable ``X`` (the object in the reference frame); one factor per grasp; an
optional ``PriorFactorPose3``. Levenberg–Marquardt from the exact closed form, one final
Gauss–Newton step, and the marginal covariance from ``gtsam.Marginals`` in GTSAM's body
``[omega, v]`` convention. The grasp factor comes in two formulations (``grasp_factors``):

- ``"pose3"`` (default for least squares): GTSAM's own C++ ``PriorFactorPose3``. With
  ``M = T_ref_grasp @ inv(T_object_grasp)`` (the object pose that makes the grasp exact) the
  grasp error is
  ``log(inv(X T_og) T_rg) = -Ad(inv(T_og)) log(inv(M) X)``, so a prior on ``X`` at ``M`` whose
  square-root information is ``-W P Ad(inv(T_og))`` (``P`` the pinned rows, ``W`` the whitening;
  three zero rows: the free components carry no information) has exactly the whitened grasp
  residual as its error. No Python runs inside the optimiser.
- ``"custom"``: a ``gtsam.CustomFactor`` per grasp whose error is :func:`estimator.grasp_residual`
  with its analytic Jacobian (noise model ``Unit(3)``): the form to copy for a measurement that
  GTSAM's factors cannot express, at the price of a Python call per factor per linearisation
  (default with a robust kernel, see :func:`estimate_gtsam`).

LM stops on the relative decrease of the cost, which resolves the optimum only to ~1e-8 in
whitened residual (~1e-11 m); the final Gauss–Newton step (in GTSAM, on the same graph) lands on
it to machine precision, so both formulations give the same estimate to rounding (1e-12).

Plain least squares from the exact closed form ``T0`` (no prior, no robust kernel, no
``initial``) skips LM: undamped Gauss–Newton converges from there in two or three steps, and is
kept if it ends at a cost no larger than ``T0``'s (else LM runs). With ``"pose3"`` factors it
solves for ``inv(T0) X`` (priors at ``inv(T0) M``, the same errors and body Jacobians) from the
identity, so that no ``Values`` is built per call; when the checks evaluated the compiled closed
form (:func:`estimator.closed_form.exact_start`), the priors are the exponentials of the
logarithms it computed, and its cost at ``T0`` is the start's. The residuals, cost and marginal
covariance at the solution come from the last linearisation (:func:`_at_solution`): for a
well-conditioned plan, its products and the 6 x 6 inverse of the column-scaled normal equations
run in one compiled CasADi function once it is built in the background
(:func:`estimator.casadi_expressions.linearised_function`), in numpy and LAPACK before.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Sequence
from typing import NamedTuple

import gtsam
import numpy as np

from estimator import se3
from estimator.backends import finish_estimate
from estimator.closed_form import COMPILED_MAX_GRASPS, exact_start
from estimator.conditioning import scaled_covariance, scaled_gauss_newton_step
from estimator.diagnostics import DEFAULT_CONFIDENCE
from estimator.errors import ConvergenceError, InvalidOptionError, UnobservableError
from estimator.geometry import MIN_AXIS_ANGLE_DEG
from estimator.measurement import PINNED, grasp_residual, stacked_residuals
from estimator.observability import RANK_TOL, require_observable
from estimator.problem import PosePrior, prepare
from estimator.robust import check_robust, gnc_tls
from estimator.types import GraspObservation, PoseEstimate

__all__ = ["estimate_gtsam"]

_KEY = gtsam.symbol("x", 0)
_PINNED = list(PINNED)


class _GraspFactorError:
    """The error of one grasp's ``CustomFactor``: :func:`estimator.grasp_residual` on Pose3s.

    The same expression as ``grasp_residual``, ``log(inv(T_og) inv(X) T_rg)`` and its Jacobian
    ``-Jr^-1(e) Ad(inv(T_rg) X)``, composed with GTSAM's own ``Pose3`` operations on poses
    converted once per graph: 2-4x faster than the numpy path in the callback that LM calls
    most (a test proves the two equal to 1e-12).
    """

    def __init__(self, obs: GraspObservation, scale: float) -> None:
        self._grasp_object = gtsam.Pose3(obs.T_grasp_object)
        self._ref_grasp = gtsam.Pose3(obs.T_ref_grasp)
        self._grasp_ref = self._ref_grasp.inverse()
        self._w = scale * obs.sqrt_information

    def __call__(self, this: gtsam.CustomFactor, values: gtsam.Values, H: list) -> np.ndarray:
        X = values.atPose3(_KEY)
        E = self._grasp_object.compose(X.inverse()).compose(self._ref_grasp)
        if H is None:
            return self._w * gtsam.Pose3.Logmap(E)[_PINNED]
        J_log = np.empty((6, 6), order="F")
        e = gtsam.Pose3.Logmap(E, J_log)
        # ndarray.dot, not @: the matmul ufunc costs several times as much on a 6 x 6.
        H[0] = -self._w[:, None] * J_log.dot(self._grasp_ref.compose(X).AdjointMap())[_PINNED]
        return self._w * e[_PINNED]


def _mestimator(robust: str, k: float) -> gtsam.noiseModel.mEstimator.Base:
    m = gtsam.noiseModel.mEstimator
    return {"huber": m.Huber, "cauchy": m.Cauchy, "tukey": m.Tukey}[robust].Create(k)


#: Grasp-factor formulations of :func:`estimate_gtsam`.
GRASP_FACTORS = ("pose3", "custom")


#: ``scales`` of :func:`_pose3_factors` for unweighted least squares (all ones).
_UNIT_SCALES = np.ones(0)

#: Noise models by their square-root information: a plan's grasps come back trial after trial.
_NOISE_MODELS: dict[bytes, gtsam.noiseModel.Gaussian] = {}
_NOISE_MODELS_MAX = 4096


def _sqrt_information_model(S: np.ndarray) -> gtsam.noiseModel.Gaussian:
    """``noiseModel.Gaussian.SqrtInformation(S)``, shared between calls with the same ``S``.

    A noise model is immutable in GTSAM; the cache is bounded (cleared when full).
    """
    key = S.tobytes()
    model = _NOISE_MODELS.get(key)
    if model is None:
        if len(_NOISE_MODELS) >= _NOISE_MODELS_MAX:
            _NOISE_MODELS.clear()
        model = _NOISE_MODELS[key] = gtsam.noiseModel.Gaussian.SqrtInformation(S, False)
    return model


def _pose3_factors(
    observations: Sequence[GraspObservation], scales: np.ndarray, mestimator: object | None,
    J0: np.ndarray | None = None, graph: gtsam.NonlinearFactorGraph | None = None,
    T_start: np.ndarray | None = None, twists: np.ndarray | None = None,
) -> list[gtsam.PriorFactorPose3]:
    """The grasps as C++ ``PriorFactorPose3`` factors (module docstring).

    Rows ``[0:3]`` of a factor's whitened error are the grasp's whitened residual (scaled by
    ``scales[k]``), rows ``[3:6]`` zero. ``J0`` is the information Jacobian of the grasps if the
    caller has it: its rows ``3k:3k+3`` are the square-root information. With ``graph`` the
    factors are added to it in C++ (``addPriorPose3``) and the list is empty. With ``T_start``
    the variable is ``inv(T_start) X`` (priors at ``inv(T_start) M``): the same errors and
    body Jacobians, for a solve that starts at the identity; ``twists`` ``(n, 6)``, if the
    caller has them, are those priors' logarithms (:func:`estimator.closed_form.exact_start`),
    and the priors are their exponentials (``Pose3.Expmap``: a third of the cost of a
    ``Pose3`` from a matrix, and the same pose to rounding).
    """
    n = len(observations)
    unit = scales is _UNIT_SCALES
    stack = getattr(observations, "stack", None)
    plain = stack is not None and mestimator is None and (unit or bool(np.all(scales == 1.0)))
    models = stack.plan.memo.get("gtsam noise") if plain else None
    if models is None:
        if unit:
            scales = np.ones(n)
        if J0 is None:
            from estimator.observability import information_jacobian

            J0 = information_jacobian(observations)
        S = np.zeros((n, 6, 6))
        S[:, :3] = J0[: 3 * n].reshape(n, 3, 6) * scales[:, None, None]
        models = [_sqrt_information_model(S[k]) for k in range(n)]
        if mestimator is not None:
            models = [gtsam.noiseModel.Robust.Create(mestimator, m) for m in models]
        if plain:  # the plan's own models, reused for every trial of the plan
            stack.plan.memo["gtsam noise"] = models
    if twists is not None and graph is not None:
        for k in range(n):
            graph.addPriorPose3(_KEY, gtsam.Pose3.Expmap(twists[k]), models[k])
        return []
    if stack is not None:
        M = stack.T_ref_grasp @ stack.plan.T_grasp_object
    else:
        M = (np.array([o.T_ref_grasp for o in observations])
             @ np.array([o.T_grasp_object for o in observations]))
    if T_start is not None:
        M = se3.inverse(T_start) @ M
    if graph is not None:
        for k in range(n):
            graph.addPriorPose3(_KEY, gtsam.Pose3(M[k]), models[k])
        return []
    return [gtsam.PriorFactorPose3(_KEY, gtsam.Pose3(M[k]), models[k]) for k in range(n)]


def _graph(
    observations: Sequence[GraspObservation],
    prior: PosePrior | None,
    weights: np.ndarray | None = None,
    robust: str | None = None,
    threshold: float = 1.0,
    factors: str = "custom",
    J0: np.ndarray | None = None,
    T_start: np.ndarray | None = None,
    twists: np.ndarray | None = None,
) -> gtsam.NonlinearFactorGraph:
    """The graph: one factor per grasp of positive weight (in order), then the prior.

    ``J0``: the grasps' information Jacobian, if the caller has it (``"pose3"`` reuses it).
    ``T_start``: plain least squares with ``"pose3"`` factors and no prior only, the graph of
    ``inv(T_start) X`` (:func:`_pose3_factors`), with ``twists`` the logarithms of its priors
    if the caller has them.
    """
    graph = gtsam.NonlinearFactorGraph()
    if weights is None and robust is None and factors == "pose3":
        # Plain least squares, every grasp (each estimate): no weights to apply.
        _pose3_factors(observations, _UNIT_SCALES, None, J0, graph, T_start, twists)
        if prior is not None:
            graph.add(_prior_factor(prior))
        return graph
    m = None if robust is None else _mestimator(robust, threshold)
    w = np.ones(len(observations)) if weights is None else np.asarray(weights, dtype=float)
    keep = np.flatnonzero(w > 0.0)
    if factors == "pose3":
        if J0 is not None and len(keep) < len(observations):
            J0 = J0.reshape(-1, 3, 6)[keep].reshape(-1, 6)
        kept = observations if len(keep) == len(observations) else [observations[k]
                                                                    for k in keep]
        for f in _pose3_factors(kept, np.sqrt(w[keep]), m, J0):
            graph.add(f)
    else:
        noise = gtsam.noiseModel.Unit.Create(3)
        if m is not None:
            noise = gtsam.noiseModel.Robust.Create(m, noise)
        for k in keep:
            graph.add(gtsam.CustomFactor(noise, [_KEY],
                                         _GraspFactorError(observations[k], np.sqrt(w[k]))))
    if prior is not None:
        graph.add(_prior_factor(prior))
    return graph


def _prior_factor(prior: PosePrior) -> gtsam.PriorFactorPose3:
    return gtsam.PriorFactorPose3(_KEY, gtsam.Pose3(prior.T_ref_object),
                                  gtsam.noiseModel.Gaussian.Covariance(prior.covariance))


def _linearised(
    graph: gtsam.NonlinearFactorGraph,
    values: gtsam.Values,
    n_grasps: int,
    weights: np.ndarray | None,
    r_all: np.ndarray,
    J_all: np.ndarray,
) -> gtsam.GaussianFactorGraph:
    """``graph.linearize(values)`` of a least-squares :func:`_graph`, from ``r_all, J_all``.

    ``r_all, J_all`` are :func:`estimator.observability.stacked_jacobian` at ``values``, which the
    diagnostics need anyway; the grasp factors would compute exactly these numbers again (the
    covariance is bit for bit that of ``gtsam.Marginals(graph, values)``). Not for robust
    kernels, which reweight the system inside GTSAM.
    """
    linear = gtsam.GaussianFactorGraph()
    unit = gtsam.noiseModel.Unit.Create(3)
    for k in range(n_grasps):
        w = 1.0 if weights is None else float(weights[k])
        if w <= 0.0:
            continue
        scale = np.sqrt(w)
        r, J = r_all[3 * k : 3 * k + 3], J_all[3 * k : 3 * k + 3]
        if scale != 1.0:
            r, J = scale * r, scale * J
        linear.add(gtsam.JacobianFactor(_KEY, J, -r, unit))
    for i in range(linear.size(), graph.size()):  # the prior: linearised by GTSAM itself
        linear.add(graph.at(i).linearize(values))
    return linear


def lm_params(
    max_iterations: int, *, relative_tol: float = 1e-12, absolute_tol: float = 1e-20
) -> gtsam.LevenbergMarquardtParams:
    """Levenberg-Marquardt parameters for the estimator's graphs: tight stopping tolerances.

    GTSAM's defaults (1e-5) stop micrometres short on noise-free data, where the cost at the
    optimum is zero.
    """
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(max_iterations)
    params.setRelativeErrorTol(relative_tol)
    params.setAbsoluteErrorTol(absolute_tol)
    params.setErrorTol(0.0)
    return params


def _optimise(
    graph: gtsam.NonlinearFactorGraph, T_start: np.ndarray, max_iterations: int
) -> tuple[np.ndarray, int, float]:
    T, iterations, cost, _ = _optimise_values(graph, T_start, max_iterations)
    return T, iterations, cost


@functools.cache
def _cached_lm_params(max_iterations: int) -> gtsam.LevenbergMarquardtParams:
    # Building the parameters costs as much as a small solve; LM only reads them.
    return lm_params(max_iterations)


def _optimise_values(
    graph: gtsam.NonlinearFactorGraph, T_start: np.ndarray, max_iterations: int
) -> tuple[np.ndarray, int, float, gtsam.Values]:
    values = gtsam.Values()
    values.insert(_KEY, gtsam.Pose3(T_start))
    optimizer = gtsam.LevenbergMarquardtOptimizer(graph, values,
                                                  _cached_lm_params(max_iterations))
    result = optimizer.optimize()
    iterations = int(optimizer.iterations())
    # The optimiser's error is graph.error(result), already evaluated: no Python factor calls.
    cost = float(optimizer.error())
    if iterations >= max_iterations:
        raise ConvergenceError(
            f"Levenberg-Marquardt reached max_iterations={max_iterations} with cost "
            f"{cost:.6g}; raise max_iterations or give a better initial pose"
        )
    return result.atPose3(_KEY).matrix(), iterations, cost, result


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
    weights = np.array([m.weight(e) for e in norms])
    _require_kept_observable(observations, weights, norms, prior, rank_tol,
                             f"robust kernel {robust!r} (threshold {threshold:.4g})",
                             "raise robust_threshold, or use robust='gnc'")


def _require_kept_observable(
    observations: Sequence[GraspObservation],
    weights: np.ndarray,
    norms: Sequence[float],
    prior: PosePrior | None,
    rank_tol: float,
    who: str,
    hint: str,
) -> None:
    """Raise, saying what dropped them, if the grasps of weight > 0 cannot pin the pose."""
    kept = [o for o, w in zip(observations, weights, strict=True) if w > 0.0]
    if len(kept) == len(observations):
        return
    try:
        require_observable(kept, prior, rank_tol=rank_tol)
    except UnobservableError as exc:
        dropped = [int(k) for k in np.flatnonzero(np.asarray(weights) == 0.0)]
        raise UnobservableError(
            f"{who} gives weight 0 to grasps {dropped} (whitened residual norms "
            f"{np.round(norms, 3).tolist()}), and the rest cannot pin the pose: {exc}; {hint}",
            directions=exc.directions,
        ) from exc


def _scaled_step(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values) -> gtsam.VectorValues:
    """The Gauss-Newton step of ``graph`` at ``values`` by column-scaled normal equations.

    For the problems GTSAM's elimination calls indeterminate although they are well posed
    (observability is checked before): sigmas of very different sizes.
    """
    Ab = graph.linearize(values).augmentedJacobian()
    A, b = Ab[:, :6], Ab[:, 6]
    delta = gtsam.VectorValues()
    delta.insert(_KEY, scaled_gauss_newton_step(A, -b))
    return delta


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
    min_angle_deg: float = MIN_AXIS_ANGLE_DEG,
    grasp_factors: str | None = None,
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
            weight 0). The diagnostics of a robust estimate are those of the plain
            least-squares problem at the robust solution: a rejected grasp still counts in the
            global chi-square and is flagged (it is the one that slipped), so ``consistent`` is
            false after a correct rejection; the weights say which grasps the pose rests on.
        robust_threshold: The kernel's threshold on a grasp's whitened residual norm; default
            :data:`estimator.robust.DEFAULT_THRESHOLD` (3.368, the 99 % point of chi(3)).
        confidence: Confidence of the slip tests in the diagnostics.
        max_iterations: LM iteration limit (per weighted solve for ``"gnc"``). The reported
            ``iterations`` of a least-squares estimate count the final Gauss-Newton step.
        rank_tol: Relative singular value below which a direction counts as unobservable.
        min_angle_deg: Without a prior, reject grasps whose axes are this close to parallel
            (or to one plane), as :func:`estimator.check_spanning` does for the closed forms.
        grasp_factors: ``"pose3"`` (GTSAM's C++ ``PriorFactorPose3`` with a rank-3 square-root
            information) or ``"custom"`` (a Python ``CustomFactor`` per grasp), see the module
            docstring. Default: ``"pose3"`` for least squares, where both give the same
            estimate to rounding; ``"custom"`` with a robust kernel, whose estimate is where
            LM stops (no final Gauss-Newton step applies to a reweighted cost), which the
            formulations' rounding moves by ~1e-8 of a sigma.

    Returns:
        The estimate, ``method="gtsam"``, with the ``(6, 6)`` marginal covariance of the body
        ``[omega, v]`` (:func:`estimator.finish_estimate`): ``iterations``, ``timings`` (wall
        seconds of the phases ``"start"``, ``"solve"``, ``"covariance"``, and ``"diagnostics"``
        once computed), ``diagnostics`` (:class:`estimator.Diagnostics`, computed on first
        access); ``info`` shows these under ``"diagnostics"``, ``"iterations"``,
        ``"solve_time"`` (s, solve and covariance) and ``"timings"``, and holds ``"robust"``;
        with ``robust="gnc"`` also
        ``"weights"`` (``(N,)`` in ``[0, 1]``) and ``"rejected"`` (indices of weight-0 grasps).

    Raises:
        InvalidObservationError: If an item is not a :class:`estimator.GraspObservation`.
        InvalidPoseError: If ``initial`` (or the prior mean) is not a rigid transform.
        InvalidPriorError: If ``prior`` is malformed.
        UnknownRobustKernelError: If ``robust`` is not a known kernel name.
        InvalidOptionError: If ``grasp_factors`` is not one of :data:`GRASP_FACTORS`, or a
            numeric option is out of range.
        DegenerateGraspsError: Fewer than 3 grasps and no prior.
        UnobservableError: If the grasps (and prior) leave a pose direction unobservable,
            named in the message; also if GNC rejects grasps until the rest cannot pin the pose.
        ConvergenceError: If LM hits ``max_iterations``.
    """
    t_start = time.perf_counter()
    if grasp_factors is None:
        grasp_factors = "pose3" if robust is None else "custom"
    if grasp_factors not in GRASP_FACTORS:
        raise InvalidOptionError(
            f"grasp_factors must be one of {', '.join(GRASP_FACTORS)}, got {grasp_factors!r}"
        )
    robust, threshold = check_robust(robust, robust_threshold)
    problem = prepare(observations, initial=initial, prior=prior, rank_tol=rank_tol,
                      min_angle_deg=min_angle_deg, confidence=confidence,
                      max_iterations=max_iterations)
    obs, pr, T0 = problem.observations, problem.prior, problem.T_start
    stack = getattr(obs, "stack", None)
    normal_equations = pr is None and stack is not None and stack.plan.well_conditioned

    t0 = time.perf_counter()
    weights = None
    solved = None  # Gauss-Newton's (values, steps, last step, _AtSolution) when it ran
    extra: dict[str, object] = {}
    fac, J0 = grasp_factors, problem.information_jacobian
    if robust == "gnc":
        def solve(w: np.ndarray, T_start: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
            T, its, _ = _optimise(_graph(obs, pr, w, factors=fac, J0=J0), T_start,
                                  max_iterations)
            r2 = np.sum(stacked_residuals(T, obs) ** 2, axis=1)
            return T, r2, its

        gnc = gnc_tls(solve, T0, len(obs), threshold=threshold)
        weights = gnc.weights
        norms = np.linalg.norm(stacked_residuals(gnc.T_ref_object, obs), axis=1)
        _require_kept_observable(obs, weights, norms, pr, rank_tol,
                                 f"robust='gnc' (threshold {threshold:.4g})",
                                 "add grasps so that the inliers alone pin the pose, or use "
                                 "robust='huber', which never gives weight 0")
        graph = _graph(obs, pr, weights, factors=fac, J0=J0)
        T, its, cost, values = _optimise_values(graph, gnc.T_ref_object, max_iterations)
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
            T0, its, _ = _optimise(_graph(obs, pr, robust="huber", threshold=threshold,
                                          factors=fac, J0=J0), T0, max_iterations)
        if robust is None and pr is None and initial is None and fac == "pose3":
            # From the exact closed form, within the noise of the optimum: Gauss-Newton, on
            # the graph of inv(T0) X from the identity (a Values made once: building one per
            # call costs as much as a Gauss-Newton step).
            start = exact_start(obs)  # the checks' closed form: its cost and relative priors
            graph = _graph(obs, pr, factors=fac, J0=J0, T_start=T0,
                           twists=None if start is None else start[1])
            solved = _gauss_newton(graph, None, min(max_iterations, GAUSS_NEWTON_STEPS),
                                   None if start is None else start[0],
                                   normal_equations=normal_equations, n=len(obs))
        elif robust is None and pr is None and initial is None:
            solved = _gauss_newton(_graph(obs, pr, factors=fac, J0=J0), T0,
                                   min(max_iterations, GAUSS_NEWTON_STEPS), rows=3,
                                   normal_equations=normal_equations, n=len(obs))
        if solved is not None:
            values, iterations, delta, at = solved
            extra["polish_step"] = delta
        else:
            graph = _graph(obs, pr, robust=robust, threshold=threshold, factors=fac, J0=J0)
            T, iterations, cost, values = _optimise_values(graph, T0, max_iterations)
        iterations += its
        if robust is not None:
            _require_weighted_observable(T, obs, pr, robust, threshold, rank_tol)
            # Issue 11: what the kernel treats as outliers, for the reliability state.
            norms = np.linalg.norm(stacked_residuals(T, obs), axis=1)
            extra["rejected"] = tuple(int(k) for k in np.flatnonzero(norms > threshold))
    if robust is None and solved is None:
        # LM stops on the relative decrease of a quadratic cost, which cannot resolve the optimum
        # below ~1e-6 of a sigma (the decrease is the square of that); one Gauss-Newton step
        # lands on it to machine precision. GTSAM takes it on its own graph.
        delta = _step(graph, values)
        values = values.retract(delta)
        extra["polish_step"] = delta.at(_KEY)
        iterations += 1  # the polishing step is a Gauss-Newton iteration too
    T = values.atPose3(_KEY).matrix()
    if solved is not None and fac == "pose3":
        # The solve was of inv(T0) X. ndarray.dot: numpy's matmul ufunc costs four times as
        # much on a 4 x 4 (2.4 against 0.6 µs).
        T = T0.dot(T)
    t_solved = time.perf_counter()
    if solved is None:
        at = _at_solution(graph.linearize(values).augmentedJacobian(), _ZERO_STEP,
                          6 if fac == "pose3" else 3, normal_equations,
                          len(obs) if robust is None else None)
    else:
        t_solved -= at.seconds  # computed in the solve: timed as the covariance phase
    covariance = at.covariance
    residuals = None
    if robust is None:
        residuals = at.residuals
        cost = at.cost
    return finish_estimate(
        problem, T, method="gtsam", iterations=iterations,
        times=(t_start, t0, t_solved), confidence=confidence, rank_tol=rank_tol,
        covariance=lambda: covariance, residuals=residuals, final_cost=cost,
        extras={"robust": robust, **extra},
    )


#: Gauss-Newton steps from the exact closed form before :func:`estimate_gtsam` falls back to
#: Levenberg-Marquardt: it needs three (steps of 1e-4, 1e-8, below 1e-12 of rad or m).
GAUSS_NEWTON_STEPS = 6
#: Largest component of a Gauss-Newton step (rad, m) at which the solve has converged.
STEP_TOL = 1e-12


def _step(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values) -> gtsam.VectorValues:
    """The Gauss-Newton step of ``graph`` at ``values``, by GTSAM's dense solve."""
    return _linear_step(graph, values)[0]


def _linear_step(
    graph: gtsam.NonlinearFactorGraph, values: gtsam.Values
) -> tuple[gtsam.VectorValues, gtsam.GaussianFactorGraph, list[float]]:
    """The Gauss-Newton step of ``graph`` at ``values``, the linear system it solved, the step.

    One variable: ``optimizeDensely`` solves the same linear system as the elimination of
    ``optimize`` at half its cost. The last item is the step ``[omega, v]`` as a list.
    """
    linear = graph.linearize(values)
    try:
        delta = linear.optimizeDensely()
    except RuntimeError:  # issue 11: badly scaled, well posed
        delta = _scaled_step(graph, values)
        return delta, linear, delta.at(_KEY).tolist()
    dx = delta.at(_KEY).tolist()
    if not math.isfinite(sum(dx)):  # a singular dense system
        delta = _scaled_step(graph, values)
        dx = delta.at(_KEY).tolist()
    return delta, linear, dx


#: The identity at ``_KEY``, where :func:`_gauss_newton` starts a relative graph; never mutated
#: (``retract`` returns new ``Values``).
_IDENTITY = gtsam.Values()
_IDENTITY.insert(_KEY, gtsam.Pose3())
_ZERO_STEP = (0.0,) * 6


def _gauss_newton(
    graph: gtsam.NonlinearFactorGraph, T_start: np.ndarray | None, steps: int,
    start_cost: float | None = None, *, rows: int = 6, normal_equations: bool = False,
    n: int | None = None,
) -> tuple[gtsam.Values, int, np.ndarray, _AtSolution] | None:
    """Undamped Gauss-Newton on ``graph`` from ``T_start`` (``None``: the identity).

    Accepted when a step falls below :data:`STEP_TOL` (a stationary point) at a cost no larger
    than the start's (``start_cost`` if the caller knows it, else ``graph.error`` there): the
    cost is read from the last linearisation, so no step evaluates it.

    Args:
        graph: One variable at ``_KEY``; its factors have ``rows`` rows each.
        T_start: The start, or ``None`` for the identity.
        steps: Most steps.
        start_cost: The cost at the start, if known.
        rows: Rows per factor (6 for ``PriorFactorPose3``, 3 for the custom factors).
        normal_equations: Whether the covariance may come from the normal equations.
        n: The number of grasp factors, whose residuals the result holds (:func:`_at_solution`).

    Returns:
        ``(values, steps, last step, at)``: the solution, the steps taken, the last (below
        :data:`STEP_TOL`) step and :class:`_AtSolution` from the last linearisation, taken that
        step before. ``None`` if no step fell below :data:`STEP_TOL` within ``steps`` or the
        cost grew (the caller then runs Levenberg-Marquardt).
    """
    if T_start is None:
        values = _IDENTITY
    else:
        values = gtsam.Values()
        values.insert(_KEY, gtsam.Pose3(T_start))
    if start_cost is None:
        start_cost = graph.error(values)
    for it in range(1, steps + 1):
        delta, linear, dx = _linear_step(graph, values)
        values = values.retract(delta)
        if max(map(abs, dx)) < STEP_TOL:
            at = _at_solution(linear.augmentedJacobian(), dx, rows, normal_equations, n)
            # Rounding of the two costs (1e-16 relative) must not send a noise-free estimate,
            # whose costs are both ~1e-30, to Levenberg-Marquardt.
            if not at.cost <= start_cost * (1.0 + 1e-9) + 1e-24:
                return None
            return values, it, np.array(dx), at
    return None


class _AtSolution(NamedTuple):
    """What the last linearisation gives at the solution (:func:`_at_solution`)."""

    residuals: np.ndarray | None  # (n, 3) whitened grasp residuals
    cost: float  # half the squared whitened error
    covariance: np.ndarray  # (6, 6) inv(A^T A), body [omega, v]
    seconds: float  # wall time of this computation


def _at_solution(
    Ab: np.ndarray, dx: Sequence[float], rows: int, normal_equations: bool, n: int | None
) -> _AtSolution:
    """Residuals, cost and covariance from a linearisation ``[A | b]`` a step ``dx`` away.

    ``Ab`` has ``rows`` rows per grasp factor, the ``n`` grasps first (``None``: the residuals
    are not wanted, and are ``None``), then a prior's six if there is one.

    The graph linearised at the solution: its whitened Jacobian is the information of the one
    variable, whose inverse is GTSAM's marginal covariance (``gtsam.Marginals``); ``b`` is minus
    the whitened error, so the grasp residuals are its first rows per factor. A linearisation
    a Gauss-Newton step below :data:`STEP_TOL` from the solution has the solution's Jacobian to
    that order, and its ``b`` moves by ``A @ dx`` exactly to first order (the second-order
    term, ~1e-24, is below rounding): that saves linearising once more. For ``PriorFactorPose3``
    factors of a well-conditioned plan the products and the 6 x 6 inverse run in one compiled
    function when it is ready (:func:`estimator.casadi_expressions.linearised_function`, the
    same column-scaled normal equations), else in numpy.
    """
    t0 = time.perf_counter()
    if rows == 6 and normal_equations and n is not None and len(Ab) == 6 * n and (
            3 <= n <= COMPILED_MAX_GRASPS):
        evaluator = _linearised_evaluator(n)
        if evaluator is not None:
            r, cost, C = evaluator(Ab, np.asarray(dx))
            return _AtSolution(r.reshape(n, 3), float(cost[0]), C.reshape(6, 6),
                               time.perf_counter() - t0)
    A = Ab[:, :6]
    b = Ab[:, 6] - A @ np.asarray(dx)
    residuals = None if n is None else -b[: rows * n].reshape(n, rows)[:, :3]
    return _AtSolution(residuals, 0.5 * float(b @ b),
                       scaled_covariance(A, normal_equations=normal_equations),
                       time.perf_counter() - t0)


@functools.cache
def _linearised_evaluators() -> Callable[[int], object]:
    """:func:`estimator.casadi_expressions.linearised_evaluator`, importing CasADi on first use.

    A function, not an import statement in :func:`_linearised_evaluator`: that costs
    microseconds on every estimate even when the module is loaded.
    """
    from estimator.casadi_expressions import linearised_evaluator

    return linearised_evaluator


def _linearised_evaluator(n: int) -> object | None:
    """:func:`estimator.casadi_expressions.linearised_evaluator` once compiled, else ``None``.

    Compiled in the background on first use (:mod:`estimator.casadi_compile`); in CasADi's
    virtual machine it would be slower than numpy, so it is not used until then.
    """
    evaluator = _linearised_evaluators()(n)
    return evaluator if evaluator.native else None  # type: ignore[attr-defined]
