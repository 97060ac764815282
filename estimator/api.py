"""``estimate(observations, method=...)``: one entry point for every estimator."""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterable
from typing import Any

from estimator.casadi_backend import estimate_casadi
from estimator.closed_form import estimate_exact, estimate_paper
from estimator.errors import InvalidOptionError, UnknownMethodError
from estimator.geometry import check_observations
from estimator.gtsam_backend import estimate_gtsam
from estimator.types import GraspObservation, PoseEstimate

__all__ = ["METHODS", "estimate"]

#: Estimators by name. Each takes a list of observations and keyword options.
METHODS: dict[str, Callable[..., PoseEstimate]] = {
    "paper": estimate_paper,
    "exact": estimate_exact,
    "gtsam": estimate_gtsam,
    "casadi": estimate_casadi,
}


def estimate(
    observations: Iterable[GraspObservation], method: str = "exact", **options: Any
) -> PoseEstimate:
    """Estimate the object pose in the reference frame from conformed grasps.

    Args:
        observations: The grasps, in execution order, all in one reference frame.
        method: One of :data:`METHODS` — ``"paper"`` (the paper's eqs. 3–17, three grasps),
            ``"exact"`` (Kabsch on jaw axes + linear offsets, any spanning set),
            ``"gtsam"`` (maximum likelihood on a GTSAM factor graph: marginal covariance,
            optional prior, robust kernels ``"huber"``/``"cauchy"``/``"tukey"``/``"gnc"``),
            ``"casadi"`` (the same maximum likelihood by tangent-space Levenberg–Marquardt on
            CasADi functions). Both optimised methods put a
            :class:`estimator.Diagnostics` in ``info["diagnostics"]``.
        **options: Passed to the method (see each method's docstring).

    Returns:
        The :class:`PoseEstimate`.

    Raises:
        UnknownMethodError: If ``method`` is not a known name.
        InvalidOptionError: If an option is not one the method takes, or is out of range.
        InvalidObservationError: If an item is not a :class:`GraspObservation`.
        DegenerateGraspsError: If the grasps cannot pin the pose (:class:`UnobservableError`
            from the optimised methods, naming the unobservable directions).
    """
    if method not in METHODS:
        raise UnknownMethodError(
            f"unknown method {method!r}; known methods: {', '.join(sorted(METHODS))}"
        )
    accepted = [
        name for name, p in inspect.signature(METHODS[method]).parameters.items()
        if p.kind is inspect.Parameter.KEYWORD_ONLY
    ]
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        raise InvalidOptionError(
            f"method {method!r} takes no option {', '.join(map(repr, unknown))}; its options: "
            f"{', '.join(accepted) or 'none'}"
        )
    return METHODS[method](check_observations(observations), **options)
