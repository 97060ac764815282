"""Exceptions of the planning package: one root, one named subclass per kind of failure.

Every exception is a :class:`PlanningError`. By meaning, bad input (a configuration value, a mesh
that cannot be used, an unknown name) is also a :class:`ValueError`; a plan that does not exist
for valid input (no grasp, no spanning triplet, no two-arm plan, an unreachable pose) is also a
:class:`RuntimeError`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from planning.plan import RegraspPlan


__all__ = [
    "ConfigError",
    "MeshDuplicateFacesError",
    "MeshError",
    "MeshNotWatertightError",
    "MeshScaleError",
    "MeshSelfIntersectionError",
    "MeshVolumeError",
    "MeshWindingError",
    "NoGraspError",
    "NoHandoverPlanError",
    "NoTripletError",
    "PlanningError",
    "UncertifiedPlanError",
    "UnknownObjectError",
    "UnreachablePoseError",
]


class PlanningError(Exception):
    """Root of every error raised by :mod:`planning`."""


class ConfigError(PlanningError, ValueError):
    """A configuration value is out of its valid range."""


class MeshError(PlanningError, ValueError):
    """An object mesh cannot be used for grasp planning."""


class MeshNotWatertightError(MeshError):
    """The mesh has open (boundary) edges, so inside/outside is undefined."""


class MeshDuplicateFacesError(MeshNotWatertightError):
    """Faces repeat other faces' vertices: their edges are shared by four faces, not two."""


class MeshSelfIntersectionError(MeshError):
    """The surface passes through itself, or its shells overlap or are separate pieces.

    Signed volume (and the simulated mass) is wrong for such a mesh even when it reads as
    watertight and consistently wound.
    """


class MeshWindingError(MeshError):
    """Neighbouring faces are wound in opposite directions."""


class MeshVolumeError(MeshError):
    """The enclosed volume is not positive (inverted normals or a degenerate mesh)."""


class MeshScaleError(MeshError):
    """The mesh extent is implausible for metres (typically a file in millimetres)."""


class NoGraspError(PlanningError, RuntimeError):
    """No antipodal grasp survived the planner's filters; the message gives the counts."""


class NoTripletError(PlanningError, RuntimeError):
    """No three grasp groups have axes that span 3-D."""


class UnknownObjectError(PlanningError, ValueError):
    """A built-in object name that does not exist."""


class NoHandoverPlanError(PlanningError, RuntimeError):
    """No triplet gave a feasible plan; ``counts`` says how many nodes failed at which stage.

    Attributes:
        counts: Stage name to number of failed nodes: ``"ik"`` (no IK branch in the limits),
            ``"collision"`` (every branch of a single arm collides), ``"arms"`` (the two arms or
            the object between them collide), ``"motion"`` (an interpolated motion collides),
            ``"subtree"`` (a first grasp's subtree budget ran out) and, for four-grasp plans,
            ``"fourth"`` (a three-grasp prefix for which no fourth grasp was feasible).
    """

    def __init__(self, message: str, counts: dict[str, int]) -> None:
        super().__init__(message)
        self.counts = dict(counts)


class UncertifiedPlanError(NoHandoverPlanError):
    """Plans exist, but none reaches the requested success probability under the belief.

    Raised before any motion. ``best`` is the most probable plan found (its
    ``step_probabilities`` and ``certificate`` say how far it falls short).

    Attributes:
        best: The best :class:`RegraspPlan` found.
        requested: The requested plan success probability.
    """

    def __init__(self, message: str, best: RegraspPlan, requested: float) -> None:
        super().__init__(message, dict(best.failures))
        self.best = best
        self.requested = requested


class UnreachablePoseError(PlanningError, RuntimeError):
    """No IK solution exists for a pose (out of reach, or only outside the joint limits)."""
