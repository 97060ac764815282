"""CasADi expressions of the measurement model and the exact closed form, and their evaluation.

The residual of :func:`estimator.grasp_residual` as a CasADi SX expression (``pinocchio.casadi``
is not in the PyPI wheel): SE(3) exp and log in GTSAM's conventions, with the small-angle
branches guarded by ``if_else`` and Taylor series, so that the expression and its automatic
derivative are exact at a zero error rotation (which is where the optimum of noise-free data
sits); the exact closed form (Kabsch by a polar iteration, then the offsets); and
:class:`StackEvaluator`, which evaluates a function of the grasps on a
:class:`estimator.grasp_stack.GraspStack` in place on numpy memory, by CasADi's virtual machine
until the function's compiled twin is ready (:mod:`estimator.casadi_compile`).
:mod:`estimator.casadi_backend` solves with these; :func:`estimator.estimate_exact` evaluates
:func:`exact_function` (it imports this module, and CasADi, on its first call).
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Sequence

import casadi as ca
import numpy as np

from estimator.casadi_compile import compiled
from estimator.grasp_stack import PlannedGeometry, grasp_stack
from estimator.measurement import PINNED
from estimator.types import GraspObservation

__all__ = [
    "POLAR_STEPS",
    "BufferEvaluator",
    "StackEvaluator",
    "check_outputs_expr",
    "exact_evaluator",
    "exact_function",
    "exact_start_expr",
    "grasp_residual_expr",
    "linearised_evaluator",
    "linearised_function",
    "se3_exp",
    "se3_log",
    "stacked_function",
]

#: Newton steps of the polar decomposition in :func:`solve_function`'s exact start (quadratic
#: convergence: enough for a condition number of 1e6 of the axes' moment matrix).
POLAR_STEPS = 10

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


def grasp_residual_expr(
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
            grasp_residual_expr(R, p, T_og[:, 4 * k : 4 * k + 4], T_rg[:, 4 * k : 4 * k + 4],
                                 w[:, k])
            for k in range(n)
        )
    )
    # Dense J: the zero-copy evaluation (_Evaluator) reads the outputs as dense column-major.
    return ca.Function(
        f"grasp_residuals_{n}", [T, xi, T_og, T_rg, w], [r, ca.densify(ca.jacobian(r, xi))],
        ["T", "xi", "T_og", "T_rg", "w"], ["r", "J"],
    )


def exact_start_expr(
    T_og: ca.SX, T_rg: ca.SX, w: ca.SX, n: int
) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The exact closed form (:func:`estimator.kernels.exact_pose`) as an expression.

    The Kabsch rotation is the orthogonal polar factor of ``B = sum_k w_k b_k a_k^T`` (for
    ``det B > 0``), by :data:`POLAR_STEPS` scaled Newton steps ``X <- (g X + X^-T / g) / 2``; also
    returns the largest change of an entry in the last step (converged: below 1e-9; a
    reflected ``B`` gives NaN): an unconverged or reflected start makes its callers start over
    from the numpy closed form.
    """
    B = ca.SX.zeros(3, 3)
    for k in range(n):
        wr = w[0, k] ** 2  # 1 / sigma_rot^2
        B += wr * (T_rg[:3, 4 * k + 1] @ T_og[:3, 4 * k + 1].T)
    X = previous = B
    for _ in range(POLAR_STEPS):
        g = ca.det(X) ** (-1.0 / 3.0)
        X, previous = 0.5 * (g * X + ca.inv(X).T / g), X
    R = X
    rows, rhs, wt = [], [], []
    for k in range(n):
        n_k = R @ T_og[:3, 4 * k + 1]
        rows.append(n_k.T)
        rhs.append(ca.dot(n_k, T_rg[:3, 4 * k + 3] - R @ T_og[:3, 4 * k + 3]))
        wt.append(w[2, k] ** 2)  # 1 / sigma_t^2
    N, b = ca.vertcat(*rows), ca.vertcat(*rhs)
    if n == 3:
        p = ca.solve(N, b)
    else:
        Nw = N.T @ ca.diag(ca.vertcat(*wt))
        p = ca.solve(Nw @ N, Nw @ b)
    return R, p, ca.mmax(ca.fabs(X - previous))



class BufferEvaluator:
    """A CasADi function evaluated in place on numpy memory, compiled once that is ready.

    CasADi's ordinary call converts every argument and result between numpy and ``DM`` (tens
    of µs for three grasps, more than the evaluation); a ``FunctionBuffer`` evaluates on numpy
    memory in place. Evaluated by CasADi's virtual machine until the compiled twin of the
    function is ready (:func:`estimator.casadi_compile.compiled`), then by the compiled code,
    on the same arrays. One per function and process; a lock serialises the calls (threads
    share the buffers).

    Args:
        function: The function; its inputs and outputs are dense.
    """

    def __init__(self, function: ca.Function) -> None:
        self._function = function
        self._in = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        # The outputs side by side in one array: a call copies it once and hands out views.
        ends = np.cumsum([function.nnz_out(i) for i in range(function.n_out())]).tolist()
        self._slices = [slice(a, b) for a, b in zip([0, *ends[:-1]], ends, strict=True)]
        self._flat = np.zeros(ends[-1])
        self._out = [self._flat[k] for k in self._slices]
        self._buffer, self._eval = self._bind(function)
        self._compiled = False
        self._lock = threading.Lock()

    def _bind(self, function: ca.Function) -> tuple:
        buffer, evaluate = function.buffer()
        for i, a in enumerate(self._in):
            buffer.set_arg(i, a)
        for i, a in enumerate(self._out):
            buffer.set_res(i, a)
        return buffer, evaluate

    @property
    def native(self) -> bool:
        """Whether the evaluations run the compiled twin (bound here once it is ready)."""
        return self._compiled or self._bind_native()

    def _bind_native(self) -> bool:
        with self._lock:
            if not self._compiled:
                native = compiled(self._function)
                if native is not None:
                    self._buffer, self._eval = self._bind(native)
                    self._compiled = True
        return self._compiled

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        """The outputs on the inputs ``args`` (1-D or 2-D arrays in the function's shapes).

        Each output is a dense column-major 1-D array, a view of one copy that is the caller's
        own.
        """
        if not self._compiled:
            self._bind_native()
        with self._lock:
            for buffer, a in zip(self._in, args, strict=True):
                buffer.reshape(a.shape[::-1])[...] = a.T  # column-major
            self._eval()
            return self._results()

    def _results(self) -> list[np.ndarray]:
        flat = self._flat.copy()
        return [flat[k] for k in self._slices]


class StackEvaluator(BufferEvaluator):
    """A function of the grasps ``(T_og (4, 4 n), T_rg (4, 4 n), w (3, n))`` on a grasp stack.

    A :class:`BufferEvaluator` whose planned inputs are copied once per plan.

    Args:
        function: The function; its outputs are dense.
        n: Number of grasps.
    """

    def __init__(self, function: ca.Function, n: int) -> None:
        super().__init__(function)
        self._n = n
        self._plan: object = None

    def __call__(  # type: ignore[override]
        self, observations: Sequence[GraspObservation]
    ) -> list[np.ndarray]:
        """The outputs, each a dense column-major 1-D array (a copy: the caller's own)."""
        stack = grasp_stack(observations)
        return self.evaluate(stack.plan, stack.T_ref_grasp)

    def evaluate(self, plan: PlannedGeometry, T_ref_grasp: np.ndarray) -> list[np.ndarray]:
        """:meth:`__call__` on a plan and its ``(n, 4, 4)`` measured jaw poses, m."""
        if not self._compiled:
            self._bind_native()
        n = self._n
        with self._lock:
            # Column-major (4, 4 n) side by side is each pose's transpose, one after another.
            if plan is not self._plan:  # the planned poses and weights: once per plan
                self._in[0].reshape(n, 4, 4)[...] = plan.T_object_grasp.transpose(0, 2, 1)
                self._in[2].reshape(n, 3)[...] = plan.sqrt_information
                self._plan = plan
            self._in[1].reshape(n, 4, 4)[...] = T_ref_grasp.transpose(0, 2, 1)
            self._eval()
            return self._results()


def check_outputs_expr(T_og: ca.SX, T_rg: ca.SX, n: int) -> tuple[ca.SX, ca.SX]:
    """The numbers of :func:`estimator.geometry.check_observations`' two stacked tests.

    Returns ``sep`` ``(2,)``: the mean and largest distance between two measured jaw centres, m
    (:func:`estimator.plausibility.separations`); and ``agree``: the smallest cosine
    ``(tr(A_i^T A_j) - 1) / 2`` between two rough object rotations ``A_k = R_rg_k R_go_k``
    (:func:`estimator.symmetry.readings_agree`), 1 for fewer than two grasps.
    """
    centres = [T_rg[:3, 4 * k + 3] for k in range(n)]
    rough = [T_rg[:3, 4 * k : 4 * k + 3] @ T_og[:3, 4 * k : 4 * k + 3].T for k in range(n)]
    total, largest, agree = ca.SX(0.0), ca.SX(0.0), ca.SX(1.0)
    for i in range(n):
        for j in range(i + 1, n):
            d = ca.sqrt(ca.sumsqr(centres[j] - centres[i]))
            total += d
            largest = ca.fmax(largest, d)
            agree = ca.fmin(agree, 0.5 * (ca.dot(ca.vec(rough[i]), ca.vec(rough[j])) - 1.0))
    mean = 2.0 * total / (n * (n - 1)) if n >= 2 else ca.SX(0.0)
    return ca.vertcat(mean, largest), agree


@functools.cache
def exact_function(n: int) -> ca.Function:
    """The exact closed form of ``n`` grasps, its whitened residuals and the stacked checks.

    Inputs as :func:`stacked_function` (``T_og``, ``T_rg``, ``w``). Outputs: ``T`` ``(4, 4)``,
    ``r`` ``(3 n,)`` the whitened residuals there, ``change`` the last change of the polar
    iteration (:func:`exact_start_expr`), the numbers of the unit and symmetry tests, ``sep``
    and ``agree`` (:func:`check_outputs_expr`), ``xi`` ``(6, n)``: per grasp
    ``log(inv(T) T_rg_k inv(T_og_k))``, the pose that makes grasp ``k`` exact relative to
    ``T`` (GTSAM's ``Logmap``), and ``cost``, half the squared residual. Once compiled, the
    checks of every estimate run in the call that also gives the start
    (:func:`estimator.geometry.check_observations`).
    """
    T_og = ca.SX.sym("T_og", 4, 4 * n)
    T_rg = ca.SX.sym("T_rg", 4, 4 * n)
    w = ca.SX.sym("w", 3, n)
    R, p, change = exact_start_expr(T_og, T_rg, w, n)
    T = ca.vertcat(ca.horzcat(R, p), ca.horzcat(0, 0, 0, 1))
    r = ca.vertcat(*(grasp_residual_expr(R, p, T_og[:, 4 * k : 4 * k + 4],
                                         T_rg[:, 4 * k : 4 * k + 4], w[:, k])
                     for k in range(n)))
    sep, agree = check_outputs_expr(T_og, T_rg, n)
    # Per grasp the object pose that makes it exact, M_k = T_rg_k inv(T_og_k), relative to the
    # closed form: log(inv(T) M_k), the means of the GTSAM priors of the relative graph.
    twists = []
    for k in range(n):
        R_og, p_og = T_og[:3, 4 * k : 4 * k + 3], T_og[:3, 4 * k + 3]
        R_rg, p_rg = T_rg[:3, 4 * k : 4 * k + 3], T_rg[:3, 4 * k + 3]
        R_m = R_rg @ R_og.T
        p_m = p_rg - R_m @ p_og
        twists.append(se3_log(R.T @ R_m, R.T @ (p_m - p)))
    return ca.Function(f"grasp_exact_{n}", [T_og, T_rg, w],
                       [T, r, change, sep, agree, ca.horzcat(*twists), 0.5 * ca.sumsqr(r)],
                       ["T_og", "T_rg", "w"],
                       ["T", "r", "change", "sep", "agree", "xi", "cost"])


@functools.cache
def linearised_function(n: int) -> ca.Function:
    """Residuals, cost and covariance at a Gauss–Newton solution of ``n`` Pose3 prior factors.

    Inputs: ``Ab`` ``(6 n, 7)``, the augmented whitened Jacobian ``[A | b]`` of the last
    linearisation (GTSAM's ``augmentedJacobian``: one 6-row block per ``PriorFactorPose3``,
    whose last three rows carry no information), and ``dx`` ``(6,)``, the step taken from there
    to the solution. At the solution ``b`` is ``b - A dx`` (exact to first order in the step,
    below rounding after a converged step). Outputs: ``r`` ``(3 n,)`` minus the first three rows
    of every block (the whitened grasp residuals), ``cost`` half the squared error, and ``C``
    ``(6, 6)`` ``inv(A^T A)`` from the column-scaled normal equations (valid for a well-
    conditioned plan, :attr:`estimator.grasp_stack.PlannedGeometry.well_conditioned`).
    """
    Ab = ca.SX.sym("Ab", 6 * n, 7)
    dx = ca.SX.sym("dx", 6)
    A = Ab[:, :6]
    b = Ab[:, 6] - A @ dx
    r = ca.vertcat(*(-b[6 * k : 6 * k + 3] for k in range(n)))
    H = A.T @ A
    d = 1 / ca.sqrt(ca.diag(H))
    D = d @ d.T
    C = ca.inv(H * D) * D
    return ca.Function(f"grasp_linearised_{n}", [Ab, dx], [r, 0.5 * ca.sumsqr(b), 0.5 * (C + C.T)],
                       ["Ab", "dx"], ["r", "cost", "C"])


_LINEARISED: dict[int, BufferEvaluator] = {}


def linearised_evaluator(n: int) -> BufferEvaluator:
    """The :class:`BufferEvaluator` of :func:`linearised_function`, one per number of grasps."""
    evaluator = _LINEARISED.get(n)
    if evaluator is None:
        evaluator = _LINEARISED[n] = BufferEvaluator(linearised_function(n))
    return evaluator


_EXACT: dict[int, StackEvaluator] = {}


def exact_evaluator(n: int) -> StackEvaluator:
    """The :class:`StackEvaluator` of :func:`exact_function`, one per number of grasps."""
    evaluator = _EXACT.get(n)
    if evaluator is None:
        evaluator = _EXACT[n] = StackEvaluator(exact_function(n), n)
    return evaluator
