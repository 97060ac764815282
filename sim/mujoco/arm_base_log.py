"""Write per-arm (``"frame": "arm_base"``) regrasp logs: what a real cell logs, from simulation.

``estimator.dumps_log`` writes the reference-frame layout; a base calibration needs the raw
readings in each arm's base frame (``docs/log_format.md``, layout ``"arm_base"``), which
:func:`dumps_arm_base_log` writes for any :class:`estimator.MeasuredGrasp` sequence (``regrasp
simulate`` writes one per episode, ``log_arm_base.json``, from
:func:`sim.mujoco.handover_estimates.measured_grasps`). ``estimator.load_log`` reads them back
exactly (floats at ``repr`` precision).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from estimator import MeasuredGrasp
from estimator.logfile import FORMAT_NAME, FORMAT_VERSION

__all__ = ["dump_arm_base_log", "dumps_arm_base_log"]


def _pose(T: np.ndarray) -> list[list[float]]:
    return [[float(x) for x in row] for row in np.asarray(T)]


def dumps_arm_base_log(grasps: Sequence[MeasuredGrasp], T_world_base: Mapping[str, np.ndarray],
                       *, reading_sigmas: tuple[float, float] | None = None,
                       T_ref_object_true: np.ndarray | None = None,
                       metadata: Mapping[str, Any] | None = None,
                       outcome: str | None = None) -> str:
    """A version-1 ``"arm_base"`` log.

    Args:
        grasps: The readings in execution order.
        T_world_base: ``(4, 4)`` believed base pose of each arm, m.
        reading_sigmas: ``(translation m, rotation rad)`` std of each reading component.
        T_ref_object_true: ``(4, 4)`` truth in the log's reference frame (the world at grasp 1).
        metadata: Free-form.
        outcome: How the episode ended (``"SUCCESS"``, ``"SLIPPED"``, ...), or ``None``.
    """
    out = []
    for g in grasps:
        d: dict[str, Any] = {"arm": g.arm, "T_object_grasp": _pose(g.T_object_grasp),
                             "T_base_grasp": _pose(g.T_base_grasp)}
        if g.T_base_holder is not None:
            d["T_base_holder"] = _pose(g.T_base_holder)
        if g.T_base_grasp_commanded is not None:
            d["T_base_grasp_commanded"] = _pose(g.T_base_grasp_commanded)
        d["sigma_translation"] = g.sigma_translation
        d["sigma_rotation"] = g.sigma_rotation
        out.append(d)
    root: dict[str, Any] = {
        "format": FORMAT_NAME, "version": FORMAT_VERSION, "frame": "arm_base",
        "units": {"length": "m", "angle": "rad"},
        "arms": {a: {"T_world_base": _pose(T)} for a, T in T_world_base.items()},
        "grasps": out}
    if reading_sigmas is not None:
        root["reading_sigma"] = {"translation": float(reading_sigmas[0]),
                                 "rotation": float(reading_sigmas[1])}
    if T_ref_object_true is not None:
        root["truth"] = {"T_ref_object": _pose(T_ref_object_true)}
    if metadata:
        root["metadata"] = dict(metadata)
    if outcome is not None:
        root["outcome"] = str(outcome)
    return json.dumps(root, indent=1)


def dump_arm_base_log(path: str | os.PathLike[str], grasps: Sequence[MeasuredGrasp],
                      T_world_base: Mapping[str, np.ndarray], **kwargs: Any) -> None:
    """Write :func:`dumps_arm_base_log` to ``path``."""
    with open(path, "w", encoding="utf-8") as f:
        f.write(dumps_arm_base_log(grasps, T_world_base, **kwargs) + "\n")
