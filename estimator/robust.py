"""Robust estimation: kernel names and defaults, and a truncated-least-squares GNC loop.

GTSAM's ``GncLMOptimizer`` cannot clone a Python ``CustomFactor``, so graduated
non-convexity is written here, independent of the back end: the back end only solves a weighted
least-squares problem. The loop is GNC-TLS of Yang, Antonante, Tzoumas and Carlone, "Graduated
Non-Convexity for Robust Spatial Perception" (RA-L 2020): each grasp ``k`` has a weight
``w_k in [0, 1]`` on its whitened residual; starting from the least-squares fit, the surrogate
parameter ``mu`` grows from ``c^2 / (2 max r_k^2 - c^2)`` by ``mu_factor`` per outer iteration,
and with it the cost tends to the truncated quadratic ``min(r_k^2, c^2)``. The weights end
binary: 1 for inliers, 0 for rejected grasps.
"""

from __future__ import annotations

import logging
import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from estimator.errors import InvalidOptionError, UnknownRobustKernelError

__all__ = [
    "DEFAULT_THRESHOLD",
    "ROBUST_KERNELS",
    "GncResult",
    "check_robust",
    "gnc_tls",
]

#: Robust kernels by name. The m-estimators act on a grasp's whitened residual norm (GTSAM's
#: block reweighting); ``"gnc"`` is the truncated-least-squares loop :func:`gnc_tls`.
ROBUST_KERNELS = ("cauchy", "gnc", "huber", "tukey")

#: Default kernel threshold on the norm of a grasp's whitened 3-vector residual: the 99 %
#: quantile of a chi distribution with 3 dof (3.368). A grasp's residual *at the fit* has fewer
#: than 3 dof (the fit absorbs part of it), so an inlier reaches it less often than 1 % of the
#: time, and a slip must be correspondingly larger to be down-weighted.
DEFAULT_THRESHOLD = math.sqrt(11.344866730144373)  # scipy.stats.chi2.ppf(0.99, 3), tested

_log = logging.getLogger(__name__)


def check_robust(robust: object, threshold: object = None) -> tuple[str | None, float]:
    """Validate a kernel name and threshold; return ``(name or None, threshold)``.

    Raises:
        UnknownRobustKernelError: If ``robust`` is not ``None`` or one of :data:`ROBUST_KERNELS`.
        InvalidOptionError: If ``threshold`` is not a positive finite number.
    """
    if robust is None and threshold is None:  # plain least squares: every default estimate
        return None, DEFAULT_THRESHOLD
    if robust is not None and robust not in ROBUST_KERNELS:
        raise UnknownRobustKernelError(
            f"unknown robust kernel {robust!r}; known kernels: {', '.join(ROBUST_KERNELS)} "
            "(or None for plain least squares)"
        )
    k = DEFAULT_THRESHOLD if threshold is None else threshold
    # numpy scalars are numbers.Real; booleans (Python's or numpy's) are not thresholds.
    if (isinstance(k, bool | np.bool_) or not isinstance(k, numbers.Real)
            or not math.isfinite(k) or k <= 0):
        raise InvalidOptionError(
            f"robust_threshold must be a positive finite number, got {threshold!r}"
        )
    return robust, float(k)  # type: ignore[return-value]


@dataclass(frozen=True, eq=False)
class GncResult:
    """Outcome of :func:`gnc_tls`.

    Attributes:
        T_ref_object: ``(4, 4) float``, the final weighted least-squares estimate, metres.
        weights: ``(N,) float`` in ``[0, 1]``, the final per-grasp weights (binary on success).
        outer_iterations: Number of weight updates.
        inner_iterations: Total iterations of the weighted solves.
        converged: Whether the weights became binary before ``max_iterations``.
    """

    T_ref_object: np.ndarray
    weights: np.ndarray
    outer_iterations: int
    inner_iterations: int
    converged: bool


#: A weighted solve: ``(weights (N,), start pose (4, 4)) -> (pose (4, 4), per-grasp squared
#: whitened residual (N,) at that pose, iterations)``.
WeightedSolve = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, int]]


def _tls_weights(r2: np.ndarray, c2: float, mu: float) -> np.ndarray:
    w = np.empty_like(r2)
    lo, hi = mu / (mu + 1.0) * c2, (mu + 1.0) / mu * c2
    inner = r2 <= lo
    outer = r2 >= hi
    mid = ~inner & ~outer
    w[inner] = 1.0
    w[outer] = 0.0
    w[mid] = np.sqrt(c2 * mu * (mu + 1.0) / r2[mid]) - mu
    return np.clip(w, 0.0, 1.0)


def gnc_tls(
    solve: WeightedSolve,
    T_start: np.ndarray,
    n: int,
    *,
    threshold: float = DEFAULT_THRESHOLD,
    mu_factor: float = 1.4,
    max_iterations: int = 100,
    weight_tol: float = 1e-6,
) -> GncResult:
    """Graduated non-convexity with a truncated least-squares cost.

    Args:
        solve: The back end's weighted least-squares solve (see :data:`WeightedSolve`).
        T_start: ``(4, 4)`` start pose of the first, unweighted solve.
        n: Number of grasps.
        threshold: ``c``, the whitened residual norm beyond which a grasp costs a constant.
        mu_factor: Growth of the surrogate parameter per outer iteration (> 1).
        max_iterations: Limit on outer iterations.
        weight_tol: The weights count as binary when ``sum w (1 - w)`` is below this.

    Returns:
        The :class:`GncResult`.
    """
    c2 = threshold**2
    w = np.ones(n)
    T, r2, inner = solve(w, T_start)
    r2_max = float(np.max(r2))
    if r2_max <= c2:
        return GncResult(T, w, 0, inner, True)
    mu = c2 / (2.0 * r2_max - c2)
    for it in range(1, max_iterations + 1):
        w = _tls_weights(r2, c2, mu)
        T, r2, k = solve(w, T)
        inner += k
        if float(np.sum(w * (1.0 - w))) < weight_tol:
            w = np.round(w)
            return GncResult(T, w, it, inner, True)
        mu *= mu_factor
    _log.warning("GNC-TLS: weights not binary after %d iterations: %s", max_iterations, w)
    return GncResult(T, w, max_iterations, inner, False)
