"""Turned jaw readings in a carried-object handover log (per-arm :class:`MeasuredGrasp` data).

A parallel jaw turned 180 deg about its approach axis (``T @ FLIP``, :mod:`estimator.symmetry`)
is the same physical grasp, and a wrist can report either frame. In a handover log each arm
reading can be turned on its own: the grasp reading ``T_base_grasp`` of grasp ``k`` and the
holder reading ``T_base_holder`` of grasp ``k`` (the hand of grasp ``k - 1``, read when grasp
``k`` closes).

Why the static-frame resolution is not enough. Chaining puts every grasp in the frame of the
world at grasp 1 through grasp 1's reading, so a turned *first* reading turns the whole chain
with it: every chained grasp agrees with every other and :func:`estimator.resolve_symmetry`
sees nothing, while the pose comes out 180 deg off. In the raw-reading graph the same holds:
the object pose at grasp 1 is ``G_0 inv(H_1) W_1`` and no residual depends on which of ``G_0``'s
two frames was read. So the readings are resolved here, from what each moment of the log
shows:

* a grasp reading with a commanded pose: the frame of the two that is closer in rotation to the
  command (the plan's frame; the jaw conformed within a few degrees of it);
* at the moment grasp ``k >= 1`` closes, two hands hold the object: the rough object rotation
  from the holder reading (``R_world_holder @ R_grasp_object[k - 1]``) and from the grasp
  reading (``R_world_grasp @ R_grasp_object[k]``) must agree (within 60 deg). Of the four
  combinations of the two readings' frames only the right one does when the two approach axes
  (in the object frame) are more than 30 deg apart: turning both readings rotates the two rough
  poses against each other by twice that angle;
* where that leaves a choice (the first grasp's reading without a command, which nothing at
  its own moment shows: the table holds the object; two hands approaching along parallel axes,
  as grasps 2 and 3 of the paper's triplets do), the assignment in which each arm reports all
  its readings in one frame (a wrist with one convention) is taken when there is exactly one;
  otherwise the log cannot say which reading is turned and that is an
  :class:`~estimator.errors.InvalidObservationError` asking for the commanded poses.

The limit, stated: without commanded poses, a reading turned against the other readings of its
own arm where both hands approach along parallel axes gives a log that a consistent
assignment explains exactly; it cannot be seen (the position differs, which three grasps do
not over-determine). Log the commanded poses.

A log whose readings already agree at every handover, and with their commands, is returned as
it is.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from estimator import se3
from estimator.errors import InvalidObservationError
from estimator.symmetry import FLIP

if TYPE_CHECKING:
    from estimator.chaining import MeasuredGrasp

__all__ = ["resolve_handover_symmetry"]

_F3 = FLIP[:3, :3]
#: Two rough object rotations "agree" within 60 deg (cos > 0.5): the conformed spin and slide
#: of a grasp move them by degrees; a turned reading by 180 deg, or by twice the angle between
#: two approach axes when both readings are turned.
_AGREE = 0.5
_log = logging.getLogger(__name__)


def _axis_angle(g0: MeasuredGrasp, g1: MeasuredGrasp) -> float:
    """Angle between two grasps' approach axes as lines (object frame), deg."""
    c = abs(float(np.asarray(g0.T_object_grasp)[:3, 2] @ np.asarray(g1.T_object_grasp)[:3, 2]))
    return float(np.degrees(np.arccos(min(c, 1.0))))


def _cos(A: np.ndarray, B: np.ndarray) -> float:
    """``cos`` of the rotation angle between ``A`` and ``B``."""
    return 0.5 * (float(np.trace(A.T @ B)) - 1.0)


def _turn_closer(R: np.ndarray, R_command: np.ndarray) -> bool:
    """Whether ``R @ F`` is closer in rotation to ``R_command`` than ``R`` is."""
    return _cos(R @ _F3, R_command) > _cos(R, R_command)


def resolve_handover_symmetry(
    grasps: Sequence[MeasuredGrasp],
    T_world_base: Mapping[str, np.ndarray] | None = None,
) -> tuple[list[MeasuredGrasp], tuple[str, ...]]:
    """The handover readings the plan meant, turning those reported 180 deg about the approach.

    Args:
        grasps: The grasps in execution order (validated :class:`MeasuredGrasp` items; grasp
            ``k > 0`` with its ``T_base_holder``).
        T_world_base: ``(4, 4)`` base pose of each arm in the world frame, by arm name;
            ``None`` when every reading is already in one world frame.

    Returns:
        The grasps with turned readings replaced by ``T @ FLIP`` (a turned grasp reading's
        commanded pose is left as it is: it is the reference), and the names of the readings
        that were turned (``"grasps[k].T_base_grasp"``, ``"grasps[k].T_base_holder"``).

    Raises:
        InvalidObservationError: A turned reading that the log cannot attribute to one of
            the two hands (see the module docstring); the message names the grasp.
    """
    out = list(grasps)
    n = len(out)
    if n < 2:
        return out, ()

    def world(arm: str, T: np.ndarray) -> np.ndarray:
        return np.asarray(T, dtype=float)[:3, :3] if T_world_base is None else (
            np.asarray(T_world_base[arm], dtype=float)[:3, :3] @ np.asarray(T, dtype=float)[:3, :3])

    R_go = [se3.inverse(np.asarray(g.T_object_grasp, dtype=float))[:3, :3] for g in out]
    Z = [world(g.arm, g.T_base_grasp) for g in out]
    Y = [None] + [world(out[k - 1].arm, out[k].T_base_holder) for k in range(1, n)]
    if all(_cos(Y[k] @ R_go[k - 1], Z[k] @ R_go[k]) > _AGREE for k in range(1, n)) and all(
            g.T_base_grasp_commanded is None
            or not _turn_closer(Z[k], world(g.arm, g.T_base_grasp_commanded))
            for k, g in enumerate(out)):
        return out, ()  # the common case: nothing is turned

    fixed = [None if g.T_base_grasp_commanded is None
             else _turn_closer(Z[k], world(g.arm, g.T_base_grasp_commanded))
             for k, g in enumerate(out)]

    def agree(k: int, fy: bool, fz: bool) -> bool:
        A = Y[k] @ (_F3 if fy else np.eye(3)) @ R_go[k - 1]
        B = Z[k] @ (_F3 if fz else np.eye(3)) @ R_go[k]
        return _cos(A, B) > _AGREE

    # Every assignment of frames that makes both hands agree at every handover (a depth-first
    # search: at most two of the four choices agree at each handover).
    paths: list[list[tuple[bool, bool]]] = [
        [(False, fz0)] for fz0 in ((False, True) if fixed[0] is None else (fixed[0],))]
    for k in range(1, n):
        paths = [[*p, (fy, fz)] for p in paths for fy in (False, True)
                 for fz in ((False, True) if fixed[k] is None else (fixed[k],))
                 if agree(k, fy, fz)]
    if not paths:
        return out, ()  # nothing agrees: leave the readings to the estimator's consistency test

    def cost(path: list[tuple[bool, bool]]) -> tuple[int, int]:
        # Readings of one arm in different frames, then the number of turned readings.
        per_arm: dict[str, list[bool]] = {}
        for k, (fy, fz) in enumerate(path):
            per_arm.setdefault(out[k].arm, []).append(fz)
            if k > 0:
                per_arm.setdefault(out[k - 1].arm, []).append(fy)
        breaks = sum(min(sum(f), len(f) - sum(f)) for f in per_arm.values())
        return breaks, sum(fy + fz for fy, fz in path)

    costs = [cost(p) for p in paths]
    best = min(costs)
    if len(paths) > 1 and (best[0] > 0 or costs.count(best) > 1):
        # The data leave a choice and no single assignment has each arm in one frame.
        tied = [p for p, c in zip(paths, costs, strict=True) if c[0] == best[0]]
        k = next((k for k in range(n) if len({p[k] for p in tied}) > 1), 0)
        raise InvalidObservationError(
            f"grasps[{k}]: a reading is turned 180 deg about its approach axis and the log "
            f"cannot tell which: the grasp reading (T_base_grasp) or the holder reading "
            f"(T_base_holder), with the arms' readings in different frames; the approach axes "
            f"there are {_axis_angle(out[max(k - 1, 0)], out[k]):.0f} deg apart; log the "
            f"commanded pose (T_base_grasp_commanded) of each grasp"
        )
    chosen = paths[costs.index(best)]
    flip_y = [fy for fy, _ in chosen]
    flip_z = [fz for _, fz in chosen]
    turned: list[str] = []
    for k, g in enumerate(out):
        changes = {}
        if flip_z[k]:
            changes["T_base_grasp"] = np.asarray(g.T_base_grasp, dtype=float) @ FLIP
            turned.append(f"grasps[{k}].T_base_grasp")
        if flip_y[k]:
            changes["T_base_holder"] = np.asarray(g.T_base_holder, dtype=float) @ FLIP
            turned.append(f"grasps[{k}].T_base_holder")
        if changes:
            out[k] = dataclasses.replace(g, **changes)
    if turned:
        _log.info("handover readings %s were reported turned 180 deg about their approach "
                  "axis: turned back", turned)
    return out, tuple(turned)
