"""Exceptions of the simulation package: one root, one named subclass per kind of failure.

Every exception is a :class:`SimError`; all of them are bad input or broken models, so they are
also a :class:`ValueError`. A failed *episode* (the object dropped, a grasp never closed) is not
an exception: it is the ``outcome`` of the :class:`sim.EpisodeResult`.
"""

from __future__ import annotations

from planning.errors import UnknownObjectError as _PlanningUnknownObjectError

__all__ = [
    "AdmittanceParameterError",
    "CalibrationFileError",
    "SceneError",
    "SimConfigError",
    "SimError",
    "UnknownObjectError",
    "VideoError",
]


class SimError(Exception):
    """Root of every error raised by :mod:`sim`."""


class AdmittanceParameterError(SimError, ValueError):
    """Admittance inertia, damping or stiffness is malformed (shape, symmetry, definiteness)."""


class SceneError(SimError, ValueError):
    """A MuJoCo scene cannot be built from the given parts (bad object, missing body)."""


class SimConfigError(SimError, ValueError):
    """An episode or controller configuration value is out of its valid range."""


class VideoError(SimError, ValueError):
    """A video cannot be written: an unknown file suffix, or no frames."""


class CalibrationFileError(SimError, ValueError):
    """A calibration file is malformed or does not fit the log; the message names the field."""


class UnknownObjectError(SimConfigError, _PlanningUnknownObjectError):
    """A part name the registry does not know, given to the simulation.

    The same error as the planner's :class:`planning.UnknownObjectError` (it is one), and a
    :class:`SimConfigError` like every bad episode input: either ``except`` clause catches it.
    """
