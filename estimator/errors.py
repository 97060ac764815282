"""The estimator's exceptions: one root, a named subclass per kind of failure.

Classes by meaning: bad input (a malformed pose, an option out of range, grasps that cannot pin
the pose) is also a :class:`ValueError`; a solve that fails on valid input (no convergence, a
numerically indeterminate system, an inconsistency no grasp can be blamed for) is also a
:class:`RuntimeError`. :class:`EstimatorError` catches both.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, ParamSpec, TypeVar

if TYPE_CHECKING:
    from estimator.calibration import CalibrationResult
    from estimator.reliability import Reliability

P = ParamSpec("P")
R = TypeVar("R")

__all__ = [
    "CalibrationError",
    "ConvergenceError",
    "DegenerateGraspsError",
    "EstimatorError",
    "IllConditionedError",
    "ImplausibleUnitsError",
    "InconsistentBiasModelError",
    "InvalidCriterionError",
    "InvalidObservationError",
    "InvalidOptionError",
    "InvalidPoseError",
    "InvalidPriorError",
    "LogFormatError",
    "LogFormatWarning",
    "UnattributableOutlierError",
    "UnknownMethodError",
    "UnknownRobustKernelError",
    "UnobservableBiasError",
    "UnobservableError",
    "check_number",
    "named_solver_errors",
]


class EstimatorError(Exception):
    """Root of every error raised by :mod:`estimator`."""


class InvalidPoseError(EstimatorError, ValueError):
    """A 4x4 pose is malformed: wrong shape, not finite, rotation not orthonormal, bad last row."""


class InvalidObservationError(EstimatorError, ValueError):
    """A grasp observation is malformed (bad sigma, bad pose, wrong type)."""


class InvalidPriorError(EstimatorError, ValueError):
    """A pose prior is malformed: not a pair, or a covariance that is not symmetric PD (6, 6)."""


class DegenerateGraspsError(EstimatorError, ValueError):
    """The grasps cannot pin the pose: too few, parallel jaw axes, or axes that do not span 3-D."""


class UnobservableError(DegenerateGraspsError):
    """The whitened measurement Jacobian is rank deficient: some pose directions are unobservable.

    The message names them in words; ``directions`` holds them as ``(6, k)`` body twists
    ``[omega, v]`` (object frame), one column per direction.
    """

    def __init__(self, message: str, directions: object = None) -> None:
        super().__init__(message)
        self.directions = directions


class InvalidOptionError(EstimatorError, ValueError):
    """A keyword option of an estimator is out of its valid range (confidence, threshold...)."""


class UnknownMethodError(EstimatorError, ValueError):
    """``estimate(method=...)`` was given a name it does not know."""


class UnknownRobustKernelError(EstimatorError, ValueError):
    """``robust=...`` was given a kernel name that is not known."""


class IllConditionedError(EstimatorError, RuntimeError):
    """A solver found its linear system indeterminate: unobservable, or too badly scaled.

    Raised where GTSAM's elimination throws ``RuntimeError: Indeterminate linear system`` on a
    problem the estimator could not rescale (:func:`named_solver_errors`).
    """


def named_solver_errors(function: Callable[P, R]) -> Callable[P, R]:
    """Turn GTSAM's "Indeterminate linear system" inside ``function`` into an estimator error.

    Issue 11: a public entry point raises the package's named errors only.
    """
    import functools

    @functools.wraps(function)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        try:
            return function(*args, **kwargs)
        except RuntimeError as exc:
            if "Indeterminate linear system" not in str(exc):
                raise
            raise IllConditionedError(
                f"{function.__name__}: the solver's linear system is indeterminate (a pose "
                "direction is unobservable, or the sigmas and poses are so badly scaled that "
                "it cannot be solved in double precision); check the sigmas and units"
            ) from exc

    return wrapper


class ConvergenceError(EstimatorError, RuntimeError):
    """An iterative estimator stopped at its iteration limit without meeting its tolerances."""


def check_number(name: str, value: object, *, low: float, high: float = float("inf"),
                 integer: bool = False, low_open: bool = True) -> None:
    """Raise :class:`InvalidOptionError` unless ``value`` is a number in ``(low, high)``.

    Args:
        name: The option's name, for the message.
        value: The value given.
        low: Lower bound (exclusive unless ``low_open=False``).
        high: Upper bound (exclusive).
        integer: Require an ``int``.
        low_open: Whether ``low`` itself is excluded.
    """
    if (type(value) is float and not integer) or type(value) is int:
        # The common case without the abstract-class checks below (this runs on every call).
        if (value > low if low_open else value >= low) and value < high:
            return
    import math
    import numbers

    # numpy scalars are numbers.Integral / numbers.Real too; booleans are not numbers here.
    kinds = numbers.Integral if integer else numbers.Real
    ok = isinstance(value, kinds) and not isinstance(value, bool) and (
        type(value).__name__ not in ("bool_", "bool"))
    if ok:
        v = float(value)  # type: ignore[arg-type]
        ok = math.isfinite(v) and (v > low if low_open else v >= low) and v < high
    if not ok:
        kind = "an integer" if integer else "a number"
        lo = "(" if low_open else "["
        raise InvalidOptionError(f"{name} must be {kind} in {lo}{low}, {high}), got {value!r}")


class CalibrationError(EstimatorError, ValueError):
    """The calibration's input is unusable (no grasp of the biased arm, no trials, ...)."""


class UnobservableBiasError(CalibrationError):
    """The trials do not pin some components of the bias.

    Attributes:
        directions: One sentence per unobservable or poorly determined direction.
        result: The :class:`CalibrationResult` computed anyway (gauge-fixed at ``initial`` in
            the unobservable directions), for inspection.
    """

    def __init__(self, message: str, directions: tuple[str, ...], result: CalibrationResult):
        super().__init__(message)
        self.directions = directions
        self.result = result


class InconsistentBiasModelError(CalibrationError):
    """The fitted bias leaves residuals far beyond their noise: the data do not fit the model.

    Attributes:
        result: The :class:`CalibrationResult` computed anyway, for inspection.
    """

    def __init__(self, message: str, result: CalibrationResult):
        super().__init__(message)
        self.result = result


class UnattributableOutlierError(EstimatorError, RuntimeError):
    """The grasps are inconsistent and the data cannot say which grasp is wrong.

    ``reliability`` holds the :class:`Reliability` that concluded it.
    """

    def __init__(self, message: str, reliability: Reliability | None = None) -> None:
        super().__init__(message)
        self.reliability = reliability


class ImplausibleUnitsError(InvalidObservationError):
    """The grasps' geometry says that poses are in different (or wrong) units."""


class InvalidCriterionError(EstimatorError, ValueError):
    """An optimal-design criterion name that is not ``"d"``, ``"a"`` or ``"e"``."""


class LogFormatError(EstimatorError, ValueError):
    """A regrasp log file is malformed; the message names the field and the line."""


class LogFormatWarning(UserWarning):
    """A log was read with ``strict=False`` and has fields the format does not define."""
