"""The estimator's exceptions: one root, a named subclass per kind of bad input."""

from __future__ import annotations

__all__ = [
    "DegenerateGraspsError",
    "EstimatorError",
    "InvalidObservationError",
    "InvalidPoseError",
    "UnknownMethodError",
]


class EstimatorError(ValueError):
    """Root of every error raised by :mod:`estimator`."""


class InvalidPoseError(EstimatorError):
    """A 4x4 pose is malformed: wrong shape, not finite, rotation not orthonormal, bad last row."""


class InvalidObservationError(EstimatorError):
    """A grasp observation is malformed (bad sigma, bad pose, wrong type)."""


class DegenerateGraspsError(EstimatorError):
    """The grasps cannot pin the pose: too few, parallel jaw axes, or axes that do not span 3-D."""


class UnknownMethodError(EstimatorError):
    """``estimate(method=...)`` was given a name it does not know."""
