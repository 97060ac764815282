"""Value objects of the grasp planner: a grasp, a group of grasps sharing a jaw axis, a triplet."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Grasp", "GraspGroup", "Triplet"]


@dataclass(frozen=True, eq=False)
class Grasp:
    """One antipodal flat-pad grasp on an object.

    Attributes:
        T_object_grasp: ``(4, 4) float``, jaw frame in the object frame, metres. Column 2 (y) is
            the jaw opening axis, column 3 (z) the approach direction.
        width: Distance between the two contact faces along the jaw axis, m.
        contact_area: Area of the pad footprint that lies on the faces, m^2 (the smaller of the
            two pads).
        faces: Indices of the two mesh faces (or facets) the pads rest on, ``(-y pad, +y pad)``.
    """

    T_object_grasp: np.ndarray
    width: float
    contact_area: float = 0.0
    faces: tuple[int, int] = (-1, -1)

    @property
    def axis(self) -> np.ndarray:
        """``(3,) float``: jaw opening axis in the object frame (unit vector)."""
        return self.T_object_grasp[:3, 1]


@dataclass(frozen=True, eq=False)
class GraspGroup:
    """Grasps whose jaw axes agree up to sign.

    Attributes:
        axis: ``(3,) float``, unit representative jaw axis of the group, object frame.
        grasps: The grasps of the group.
    """

    axis: np.ndarray
    grasps: tuple[Grasp, ...]


@dataclass(frozen=True, eq=False)
class Triplet:
    """Three grasp groups whose axes span 3-D, scored by eq. (1) of the paper.

    Attributes:
        groups: The three groups, in execution order.
        score: ``|vi·vj| + |vi·vk| + |vj·vk|``; 0 for mutually orthogonal axes.
    """

    groups: tuple[GraspGroup, GraspGroup, GraspGroup]
    score: float
