"""A parallel gripper is symmetric: which of a jaw's two readings is the one the plan meant.

The grasp frame turned 180 deg about its approach axis, ``T_ref_grasp @ FLIP`` with
``FLIP = diag(-1, -1, 1, 1)``, is the same physical grasp: the two pad planes swap, the set of
planes does not change. A wrist can report either. The pinned coordinates alone cannot always
tell them apart: for three orthogonal jaw axes, turning two of the three readings gives another
set of planes that a rotated object fits exactly (the jaw axes only fix the rotation up to the
signs of the axes). The free coordinates can: each reading gives a rough object pose
``T_ref_grasp @ inv(T_object_grasp)`` (exact up to the in-plane slide and the spin the jaw
conformed by, a few mm and degrees), and of the two readings of a grasp the turned one puts the
object 180 deg away from where the other grasps put it. This is the planned relative pose
between grasps (the commanded pose of the paper's authors) doing its job.

:func:`resolve_symmetry` picks, for every grasp, the reading whose rough object rotation agrees
with the others, before any estimator runs (:func:`estimator.geometry.check_observations` calls
it, so every method sees the same readings); an explicit commanded pose is turned with it when
that brings it closer. A set whose rough rotations already agree (within 90 deg of one another)
is returned as it is, which is the common case and costs one small matrix product.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence

import numpy as np

from estimator.types import GraspObservation

__all__ = ["FLIP", "maybe_turned", "readings_agree", "resolve_symmetry"]

#: ``T @ FLIP`` is the grasp frame turned 180 deg about its approach (z) axis: the same grasp.
FLIP = np.diag([-1.0, -1.0, 1.0, 1.0])
FLIP.setflags(write=False)
_F3 = FLIP[:3, :3]

_log = logging.getLogger(__name__)


def _cos_angles(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``cos`` of the rotation angle between each ``A[i]`` and ``B[j]``, ``(tr(A^T B) - 1) / 2``."""
    return 0.5 * (A.reshape(len(A), 9) @ B.reshape(len(B), 9).T - 1.0)


def readings_agree(R_ref_grasp: np.ndarray, R_grasp_object: np.ndarray) -> bool:
    """Whether the rough object rotations of the readings are all within 90 deg of one another.

    Args:
        R_ref_grasp: ``(n, 3, 3)`` measured jaw rotations, reference frame; or the ``(n, 4, 4)``
            measured jaw poses, with ``R_grasp_object`` then padded.
        R_grasp_object: ``(n, 3, 3)`` rotations of ``inv(T_object_grasp)``; or those
            rotations padded with zeros to ``(n, 4, 4)``
            (:attr:`estimator.grasp_stack.PlannedGeometry.R_grasp_object_padded`), whose
            product with the poses is the rough rotations padded with zeros: a product of
            contiguous arrays, what :func:`estimator.geometry.check_observations` passes.

    Then no turned reading can fit better and :func:`resolve_symmetry` changes nothing: the
    common case, one small matrix product.
    """
    rough = R_ref_grasp @ R_grasp_object
    flat = rough.reshape(len(rough), -1)
    # cos = (tr(A^T B) - 1) / 2 is increasing in the trace: the smallest trace decides.
    return 0.5 * (float((flat @ flat.T).min()) - 1.0) > -1e-12  # NaN: False


def maybe_turned(R_ref_grasp: np.ndarray, R_grasp_object: np.ndarray) -> np.ndarray:
    """``(B,)`` bool: which of ``B`` reading sets :func:`readings_agree` might reject.

    The many-trial form of the agreement test (:func:`estimator.geometry.check_trials`), with
    a margin of 1e-9 so that a set near the threshold is decided by the single-set test.

    Args:
        R_ref_grasp: ``(B, n, 3, 3)`` measured jaw rotations.
        R_grasp_object: ``(n, 3, 3)`` rotations of ``inv(T_object_grasp)``.
    """
    B, n = R_ref_grasp.shape[:2]
    flat = (R_ref_grasp @ R_grasp_object).reshape(B, n, 9)
    cos = 0.5 * (flat @ np.swapaxes(flat, 1, 2) - 1.0)
    return ~(cos.reshape(B, -1).min(axis=1) > -1e-12 + 1e-9)


def resolve_symmetry(
    observations: Sequence[GraspObservation],
) -> tuple[list[GraspObservation], tuple[int, ...]]:
    """The readings the plan meant, turning jaws reported 180 deg about their approach axis.

    Args:
        observations: The grasps (checked :class:`GraspObservation` items).

    Returns:
        The grasps, with ``T_ref_grasp`` replaced by ``T_ref_grasp @ FLIP`` where that reading
        agrees with the others (see the module docstring), and the indices of those grasps.
    """
    obs = list(observations)
    n = len(obs)
    if n < 2:
        return obs, ()
    R_rg = np.array([o.T_ref_grasp[:3, :3] for o in obs])
    R_go = np.array([o.T_grasp_object[:3, :3] for o in obs])
    if readings_agree(R_rg, R_go):
        return obs, ()
    rough = R_rg @ R_go  # rough object rotations, one per reading as given
    turned = R_rg @ _F3 @ R_go
    candidates = np.concatenate([rough, turned])  # index k: as given, n + k: turned
    c = _cos_angles(candidates, candidates)
    best_score, best_flips = -np.inf, None
    for anchor in range(2 * n):
        # Each grasp takes the reading closer to the anchor's rough rotation.
        flips = c[anchor, n:] > c[anchor, :n]
        chosen = np.where(flips, np.arange(n) + n, np.arange(n))
        score = float(np.sum(c[np.ix_(chosen, chosen)]))
        if score > best_score + 1e-12:
            best_score, best_flips = score, flips
    flipped = tuple(int(k) for k in np.flatnonzero(best_flips))
    if not flipped:
        return obs, ()
    out = list(obs)
    for k in flipped:
        o = obs[k]
        T = o.T_ref_grasp @ FLIP
        commanded = o.T_ref_grasp_commanded
        if commanded is not None:
            alt = commanded @ FLIP
            if np.trace(alt[:3, :3].T @ T[:3, :3]) > np.trace(commanded[:3, :3].T @ T[:3, :3]):
                commanded = alt
        out[k] = dataclasses.replace(o, T_ref_grasp=T, T_ref_grasp_commanded=commanded)
    _log.info("grasps %s were reported turned 180 deg about their approach axis: turned back",
              list(flipped))
    return out, flipped
