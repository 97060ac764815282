"""The grasp triplets of the paper's two objects, as numbers.

The planned jaw frames of three grasps on the L bar (square 25 mm section, arms 125/100 mm) and
on the L with a diamond (rhombus) section of 75 deg acute angle, in the object frames of the
project's meshes (:func:`planning.l_bar`, :func:`planning.diamond_l`, in the frame of the
authors' ``lshape.stl``): the long arm along y (``y`` in ``[-112.5, 12.5]`` mm), the short arm
along z (``z`` in ``[0, 100]`` mm), 25 mm thick. Each is a grasp the planner accepts on that
mesh (a test checks it), fixed here so the estimator and its demo need no mesh.

Grasp frame: the y axis (``T[:3, 1]``) the opening axis, the z axis (``T[:3, 2]``) the approach
direction, x = y × z.
"""

from __future__ import annotations

import math

import numpy as np

from planning.errors import UnknownObjectError

__all__ = ["PAPER_OBJECTS", "jaw_frame", "paper_grasps"]

#: Names of the paper's two objects, the parts with a triplet here. Every built-in part (these
#: and the others) is in :data:`planning.parts.BUILTIN_PARTS`.
PAPER_OBJECTS = ("l_bar", "diamond_l")


def jaw_frame(center: np.ndarray, axis: np.ndarray, approach: np.ndarray) -> np.ndarray:
    """``(4, 4)`` grasp frame at ``center`` with opening ``axis`` and ``approach`` direction.

    Args:
        center: ``(3,) float``, metres, the point midway between the pads.
        axis: ``(3,) float``, the opening axis (normalised here).
        approach: ``(3,) float``, the approach direction; its component along ``axis`` is removed.

    Returns:
        ``(4, 4) float`` with columns ``[y × z, y, z]`` and origin ``center``.
    """
    y = np.asarray(axis, dtype=float)
    y = y / np.linalg.norm(y)
    z = np.asarray(approach, dtype=float)
    z = z - (z @ y) * y
    z = z / np.linalg.norm(z)
    T = np.eye(4)
    T[:3, 0] = np.cross(y, z)
    T[:3, 1] = y
    T[:3, 2] = z
    T[:3, 3] = center
    return T


def _l_bar() -> np.ndarray:
    return np.array(
        [
            # 1: across the long arm's thickness (jaw axis x), from above.
            jaw_frame([0.0, -0.07, 0.0125], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]),
            # 2: top and bottom faces of the long arm (jaw axis z), from the side.
            jaw_frame([0.0, -0.09, 0.0125], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]),
            # 3: across the short arm (jaw axis y), from the side.
            jaw_frame([0.0, 0.0, 0.07], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]),
        ]
    )


def _diamond_l() -> np.ndarray:
    # The section's centroid sits at x = -thickness / (2 tan 75deg) in both arms
    # (planning.objects.diamond_l); the short arm's side normals are +-y and
    # +-(sin 75, -cos 75, 0), 75 deg apart with the sign ignored.
    a = math.radians(75.0)
    x_c = -0.5 * 0.025 / math.tan(a)
    short_arm_center = [x_c, 0.0, 0.07]
    return np.array(
        [
            # 1: top and bottom faces of the long arm (jaw axis z), from the side.
            jaw_frame([x_c, -0.07, 0.0125], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]),
            # 2 and 3: the two pairs of side faces of the short arm, from above.
            jaw_frame(short_arm_center, [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]),
            jaw_frame(short_arm_center, [math.sin(a), -math.cos(a), 0.0], [0.0, 0.0, -1.0]),
        ]
    )


def paper_grasps(obj: str) -> np.ndarray:
    """The paper's grasp triplet on a built-in object.

    Args:
        obj: ``"l_bar"`` (orthogonal triplet) or ``"diamond_l"`` (axes 90, 90 and 75 deg apart).

    Returns:
        ``(3, 4, 4) float``: ``T_object_grasp`` of grasps 1, 2, 3 in execution order (metres).

    Raises:
        planning.errors.UnknownObjectError: For an unknown object name.
    """
    if obj == "l_bar":
        return _l_bar()
    if obj == "diamond_l":
        return _diamond_l()
    raise UnknownObjectError(
        f"no paper triplet for object {obj!r}; the paper's objects: {', '.join(PAPER_OBJECTS)} "
        f"(other parts: planning.parts.part_triplet plans one)"
    )
