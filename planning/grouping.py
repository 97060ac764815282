"""Group grasps by jaw axis, sign ignored (section III of the paper)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planning.errors import ConfigError, NoGraspError
from planning.types import Grasp, GraspGroup

__all__ = ["canonical_axis", "group_by_axis"]


def canonical_axis(v: np.ndarray) -> np.ndarray:
    """The unit axis ``±v`` whose largest-magnitude component is positive.

    Args:
        v: ``(3,) float``, non-zero direction.

    Returns:
        ``(3,) float`` unit vector, one fixed sign per line through the origin.
    """
    v = np.asarray(v, dtype=float)
    v = v / np.linalg.norm(v)
    return v if v[np.argmax(np.abs(v))] > 0 else -v


def _sign_aligned_mean(axes: np.ndarray, reference: np.ndarray) -> np.ndarray:
    # Flip each axis onto the reference's side before averaging: a mean of absolute values
    # would turn (1, -1, 0) into (1, 1, 0).
    signs = np.where(axes @ reference < 0.0, -1.0, 1.0)
    return canonical_axis((signs[:, None] * axes).sum(axis=0))


def group_by_axis(
    grasps: Sequence[Grasp], angle_tol: float = np.deg2rad(2.0)
) -> list[GraspGroup]:
    """Group grasps whose jaw (opening) axes agree up to sign within ``angle_tol``.

    A greedy pass opens a group at each axis farther than ``angle_tol`` from every group so
    far; one refinement pass then moves each grasp to the nearest sign-aligned group mean.

    Args:
        grasps: Grasps on one object; their ``axis`` is in the object frame.
        angle_tol: Largest angle between two axes (sign ignored) of one group, rad, in
            ``(0, pi/4)``.

    Returns:
        Groups with unit axes of canonical sign (largest component positive), largest group
        first, equal sizes ordered by axis components; grasps keep their input order.

    Raises:
        ConfigError: ``angle_tol`` outside ``(0, pi/4)``.
        NoGraspError: ``grasps`` is empty.
    """
    if not (0.0 < angle_tol < 0.25 * np.pi):
        raise ConfigError(f"angle_tol {angle_tol!r} rad is outside (0, pi/4)")
    if len(grasps) == 0:
        raise NoGraspError("no grasps to group (0 grasps given)")
    axes = np.array([g.axis for g in grasps], dtype=float)
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    cos_tol = np.cos(angle_tol)
    refs: list[np.ndarray] = []
    label = np.empty(len(axes), dtype=int)
    for i, a in enumerate(axes):
        if refs:
            cos = np.abs(np.asarray(refs) @ a)
            j = int(np.argmax(cos))
            if cos[j] >= cos_tol:
                label[i] = j
                continue
        label[i] = len(refs)
        refs.append(a)
    means = np.array([_sign_aligned_mean(axes[label == j], refs[j]) for j in range(len(refs))])
    label = np.argmax(np.abs(axes @ means.T), axis=1)
    groups = []
    for j in np.unique(label):
        members = np.flatnonzero(label == j)
        groups.append(
            GraspGroup(
                axis=_sign_aligned_mean(axes[members], means[j]),
                grasps=tuple(grasps[i] for i in members),
            )
        )
    groups.sort(key=lambda g: (-len(g.grasps), *(-np.round(g.axis, 9))))
    return groups
