"""``method="casadi"``: the same maximum-likelihood problem, in CasADi symbolics.

The residual of :func:`estimator.grasp_residual` and the exact closed form are CasADi SX
expressions (:mod:`estimator.casadi_expressions`). One ``casadi.Function`` per number of grasps
maps ``(T_ref_object, xi, grasps)`` to the stacked whitened residual of ``T_ref_object @
exp(xi)`` and its Jacobian in ``xi``; it is built once per ``N`` and cached
(:func:`stacked_function`). The general solver (a prior, an initial pose) is
Levenberg–Marquardt in the tangent space at the current estimate (``xi = 0``), retracting by
``T @ exp(dx)``.

The fast path (no prior): one compiled ``casadi.Function`` per number of grasps
(:func:`solve_function`) takes the exact closed form and runs three Gauss–Newton steps, then
returns the pose, the residuals and Jacobian there, the size of the last step and the covariance
``inv(J^T J)`` of the column-scaled normal equations, all in one call on numpy memory. That
covariance is used when the plan's scaled information is well conditioned
(:attr:`estimator.grasp_stack.PlannedGeometry.well_conditioned`, where it loses no digit);
otherwise numpy's column-scaled QR computes it (unscaled, CasADi's symbolic 6x6 inverse loses
three digits). From the exact start the third step is below ``step_tol`` (1e-12) on every trial
we have seen; if it is not, Levenberg–Marquardt continues from there, so the answer is the same
either way. The function is evaluated by CasADi's virtual machine until its C twin, compiled in
the background and cached on disk, is ready (:mod:`estimator.casadi_compile`): the same
operations in the same order, several times faster.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Sequence

import casadi as ca
import numpy as np

from estimator import se3
from estimator.backends import finish_estimate
from estimator.casadi_expressions import (
    StackEvaluator,
    exact_start_expr,
    se3_exp,
    se3_log,
    stacked_function,
)
from estimator.closed_form import exact_pose
from estimator.diagnostics import DEFAULT_CONFIDENCE
from estimator.errors import ConvergenceError, check_number
from estimator.geometry import MIN_AXIS_ANGLE_DEG
from estimator.grasp_stack import grasp_stack
from estimator.observability import RANK_TOL
from estimator.problem import PosePrior, prepare
from estimator.types import GraspObservation, PoseEstimate

__all__ = ["estimate_casadi", "se3_exp", "se3_log", "solve_function", "stacked_function"]

#: Gauss-Newton steps of :func:`solve_function`.
SOLVE_STEPS = 3


@functools.cache
def solve_function(n: int, steps: int = SOLVE_STEPS) -> ca.Function:
    """The whole least-squares solve of ``n`` grasps as one compiled function, built once per n.

    Inputs: ``T_og``, ``T_rg`` ``(4, 4 n)`` and ``w`` ``(3, n)`` as :func:`stacked_function`.
    Outputs: ``T`` ``(4, 4)`` after the exact closed form (in the function) and ``steps``
    Gauss–Newton steps ``T <- T exp(dx)``, ``dx = -(J^T J)^-1 J^T r``; ``r`` ``(3 n,)`` and
    ``J`` ``(3 n, 6)`` there; ``step`` the largest component of the last ``dx`` (rad, m);
    ``C`` ``(6, 6)`` ``inv(J^T J)`` from the column-scaled normal equations.
    """
    return _solve_function(stacked_function(n), n, steps)


def _solve_function(f: ca.Function, n: int, steps: int) -> ca.Function:
    T_og = ca.SX.sym("T_og", 4, 4 * n)
    T_rg = ca.SX.sym("T_rg", 4, 4 * n)
    w = ca.SX.sym("w", 3, n)
    R0, p0, _ = exact_start_expr(T_og, T_rg, w, n)
    T = ca.vertcat(ca.horzcat(R0, p0), ca.horzcat(0, 0, 0, 1))
    zero = ca.SX.zeros(6)
    for _ in range(steps):
        r, J = f(T, zero, T_og, T_rg, w)
        dx = -ca.solve(J.T @ J, J.T @ r)
        dR, dp = se3_exp(dx)
        T = ca.vertcat(ca.horzcat(T[:3, :3] @ dR, T[:3, :3] @ dp + T[:3, 3]),
                       ca.horzcat(0, 0, 0, 1))
    r, J = f(T, zero, T_og, T_rg, w)
    # inv(J^T J) with unit columns (estimator.conditioning.scaled_covariance's normal
    # equations): used when the plan is well conditioned, where it loses no digit.
    A = J.T @ J
    d = 1 / ca.sqrt(ca.diag(A))
    D = d @ d.T
    C = ca.inv(A * D) * D
    return ca.Function(
        f"grasp_solve_{n}", [T_og, T_rg, w],
        [T, r, ca.densify(J), ca.mmax(ca.fabs(dx)), 0.5 * (C + C.T)],
        ["T_og", "T_rg", "w"], ["T", "r", "J", "step", "C"],
    )


_SOLVERS: dict[int, StackEvaluator] = {}


def _solve(f: ca.Function, observations: Sequence[GraspObservation]) -> tuple[np.ndarray, ...]:
    """``(T, r, J, step, C)`` of :func:`solve_function` on the grasps.

    ``f`` is their :func:`stacked_function`.
    """
    n = len(observations)
    solver = _SOLVERS.get(n)  # one per number of grasps and process (its buffers are reused)
    if solver is None:
        solver = _SOLVERS[n] = StackEvaluator(_solve_function(f, n, SOLVE_STEPS), n)
    T, r, J, step, C = solver(observations)
    return (T.reshape(4, 4, order="F"), r, J.reshape(3 * n, 6, order="F"), float(step[0]),
            C.reshape(6, 6))


def _pack(observations: Sequence[GraspObservation]) -> tuple[np.ndarray, ...]:
    T_og = np.hstack([o.T_object_grasp for o in observations])
    T_rg = np.hstack([o.T_ref_grasp for o in observations])
    w = np.array([o.sqrt_information for o in observations]).T
    return T_og, T_rg, w


class _Evaluator:
    """``stacked_function(n)`` on one set of grasps and an optional prior, at a pose ``T``.

    CasADi's ordinary call converts every argument and result between numpy and ``DM`` (about
    60 µs for three grasps, ten times the evaluation itself); a ``FunctionBuffer`` evaluates
    on numpy memory in place. Arguments and results are dense column-major 1-D arrays kept
    alive here as long as the buffer that points at them. One per estimate: not thread-safe.
    """

    def __init__(
        self, f: ca.Function, observations: Sequence[GraspObservation], prior: PosePrior | None
    ) -> None:
        n = len(observations)
        self._prior = prior
        self._buffer, self._eval = f.buffer()
        self._T = np.zeros(16)
        self._args = [self._T, np.zeros(6), *(a.ravel(order="F") for a in _pack(observations))]
        self._r = np.zeros(3 * n)
        self._J = np.zeros(18 * n)
        for i, a in enumerate(self._args):
            self._buffer.set_arg(i, a)
        self._buffer.set_res(0, self._r)
        self._buffer.set_res(1, self._J)
        self._T_view = self._T.reshape(4, 4, order="F")
        self._J_view = self._J.reshape(3 * n, 6, order="F")

    def __call__(self, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Whitened residuals ``(3N [+6],)`` at ``T`` and their ``(3N [+6], 6)`` Jacobian."""
        self._T_view[...] = T
        self._eval()
        r, J = self._r.copy(), self._J_view.copy()
        if self._prior is not None:
            rp, Jp = self._prior.residual(T)
            r, J = np.concatenate([r, rp]), np.vstack([J, Jp])
        return r, J


#: Gauss-Newton steps below this (rad, m) are taken without a cost-decrease test: their decrease
#: (the square of the step in sigmas) is below the rounding of the cost.
_ROUNDING_STEP = 1e-8


def _levenberg_marquardt(
    evaluate: _Evaluator, T: np.ndarray, max_iterations: int, step_tol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    r, J = evaluate(T)
    cost = float(r @ r)
    lam = 1e-9
    for it in range(1, max_iterations + 1):
        A = J.T @ J
        g = J.T @ r
        # Convergence is judged on the undamped (Gauss-Newton) step: a damped step shrinks with
        # the damping and would read "converged" wherever the damping has grown.
        dx_gn = -np.linalg.solve(A, g)
        if float(np.max(np.abs(dx_gn))) < step_tol:
            return T, r, J, it
        dx = -np.linalg.solve(A + lam * np.diag(np.diag(A)), g)
        T_new = T @ se3.exp(dx)
        r_new, J_new = evaluate(T_new)
        cost_new = float(r_new @ r_new)
        if cost_new <= cost:
            T, r, J, cost = T_new, r_new, J_new, cost_new
            lam = max(lam / 10, 1e-12)
        elif float(np.max(np.abs(dx_gn))) < _ROUNDING_STEP:
            # The cost decrease of so small a step is below its rounding: take the
            # Gauss-Newton step, which is exact on the locally quadratic cost.
            T = T @ se3.exp(dx_gn)
            r, J = evaluate(T)
            return T, r, J, it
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
    min_angle_deg: float = MIN_AXIS_ANGLE_DEG,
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
        min_angle_deg: Without a prior, reject grasps whose axes are this close to parallel
            (or to one plane), as :func:`estimator.check_spanning` does for the closed forms.

    Returns:
        The estimate (:func:`estimator.finish_estimate`), ``method="casadi"``, with covariance,
        ``iterations``, ``timings`` (wall seconds of the phases ``"start"``, ``"solve"``,
        ``"covariance"``, and ``"diagnostics"`` once computed) and ``diagnostics`` (computed on
        first access; also ``info["diagnostics"]``, with ``info["iterations"]``,
        ``info["solve_time"]`` (s, solve and covariance) and ``info["timings"]``).

    Raises:
        InvalidObservationError: If an item is not a :class:`estimator.GraspObservation`.
        InvalidPoseError: If ``initial`` (or the prior mean) is not a rigid transform.
        InvalidPriorError: If ``prior`` is malformed.
        DegenerateGraspsError: Fewer than 3 grasps and no prior.
        UnobservableError: If a pose direction is unobservable, named in the message.
        ConvergenceError: If the solver hits ``max_iterations``.
    """
    t_start = time.perf_counter()
    check_number("step_tol", step_tol, low=0.0)
    problem = prepare(observations, initial=initial, prior=prior, rank_tol=rank_tol,
                      min_angle_deg=min_angle_deg, confidence=confidence,
                      max_iterations=max_iterations, start=False)
    obs, pr, T0 = problem.observations, problem.prior, problem.T_start

    t0 = time.perf_counter()
    f = stacked_function(len(obs))
    if T0 is None and max_iterations < SOLVE_STEPS:
        T0 = exact_pose(obs, checked=True)
    covariance = None
    if T0 is None:  # no prior, no initial: the compiled solve, closed form included
        T, r, J, step, C = _solve(f, obs)
        iterations = SOLVE_STEPS
        if grasp_stack(obs).plan.well_conditioned:  # else QR in finish_estimate
            covariance = C
        if not step < step_tol:
            covariance = None
            # Not converged (or a reflected polar factor): LM from the numpy closed form.
            evaluate = _Evaluator(f, obs, pr)
            T, r, J, iterations = _levenberg_marquardt(
                evaluate, exact_pose(obs, checked=True), max_iterations, step_tol)
    else:
        evaluate = _Evaluator(f, obs, pr)
        T, r, J, iterations = _levenberg_marquardt(evaluate, T0, max_iterations, step_tol)
    return finish_estimate(problem, T, method="casadi", iterations=iterations,
                           times=(t_start, t0, time.perf_counter()), confidence=confidence,
                           rank_tol=rank_tol, linearisation=(r, J), covariance=covariance)
