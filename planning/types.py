"""Value objects of the grasp planner: a grasp, a group of grasps sharing a jaw axis, a triplet."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Grasp", "GraspGroup", "Triplet"]


@dataclass(frozen=True, eq=False)
class Grasp:
    """One antipodal flat-pad grasp on an object.

    Attributes:
        T_object_grasp: ``(4, 4) float``, grasp frame in the object frame, metres. Its y axis
            (``T[:3, 1]``) is the jaw opening axis, its z axis (``T[:3, 2]``) the approach.
        width: Distance between the two contact faces along the jaw axis, m.
        contact_area: Area of the pad footprint that lies on the faces, m^2 (the smaller of the
            two pads), estimated on the planner's footprint grid.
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

    @property
    def contacts(self) -> np.ndarray:
        """``(2, 3) float``: centres of the ``-y`` and ``+y`` pads, metres, object frame."""
        y, c = self.T_object_grasp[:3, 1], self.T_object_grasp[:3, 3]
        return np.stack([c - 0.5 * self.width * y, c + 0.5 * self.width * y])


@dataclass(frozen=True, eq=False)
class GraspGroup:
    """Grasps whose jaw axes agree up to sign.

    Attributes:
        axis: ``(3,) float``, unit representative jaw axis of the group, object frame.
        grasps: The grasps of the group.
    """

    axis: np.ndarray
    grasps: tuple[Grasp, ...]

    @property
    def representative(self) -> Grasp:
        """The grasp whose axis is closest to the group axis (the first of equals)."""
        cos = [abs(float(g.axis @ self.axis)) for g in self.grasps]
        return self.grasps[int(np.argmax(cos))]


@dataclass(frozen=True, eq=False)
class Triplet:
    """Three grasp groups whose axes span 3-D, scored by eq. (1) of the paper.

    Attributes:
        groups: The three groups, in execution order.
        score: ``|vi·vj| + |vi·vk| + |vj·vk|``; 0 for mutually orthogonal axes.
        abs_det: ``|det([vi vj vk])|``, 1 for orthogonal axes, 0 when they do not span 3-D.
        information: Value of the caller's information criterion on the groups'
            representative poses (larger is better), or ``None`` when ranked by score alone.
    """

    groups: tuple[GraspGroup, GraspGroup, GraspGroup]
    score: float
    abs_det: float = float("nan")
    information: float | None = None

    @property
    def axes(self) -> np.ndarray:
        """``(3, 3) float``: the three group axes as columns, object frame."""
        return np.column_stack([g.axis for g in self.groups])
