"""Exceptions of the planning package: one root, one named subclass per kind of failure.

Every exception is a :class:`ValueError` through :class:`PlanningError`, so a caller that only
wants "the planner rejected this input" catches one class.
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "MeshError",
    "MeshNotWatertightError",
    "MeshScaleError",
    "MeshVolumeError",
    "MeshWindingError",
    "NoGraspError",
    "NoTripletError",
    "PlanningError",
    "UnknownObjectError",
]


class PlanningError(ValueError):
    """Root of every error raised by :mod:`planning`."""


class ConfigError(PlanningError):
    """A configuration value is out of its valid range."""


class MeshError(PlanningError):
    """An object mesh cannot be used for grasp planning."""


class MeshNotWatertightError(MeshError):
    """The mesh has open (boundary) edges, so inside/outside is undefined."""


class MeshWindingError(MeshError):
    """Neighbouring faces are wound in opposite directions."""


class MeshVolumeError(MeshError):
    """The enclosed volume is not positive (inverted normals or a degenerate mesh)."""


class MeshScaleError(MeshError):
    """The mesh extent is implausible for metres (typically a file in millimetres)."""


class NoGraspError(PlanningError):
    """No antipodal grasp survived the planner's filters; the message gives the counts."""


class NoTripletError(PlanningError):
    """No three grasp groups have axes that span 3-D."""


class UnknownObjectError(PlanningError):
    """A built-in object name that does not exist."""
