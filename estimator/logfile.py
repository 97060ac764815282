"""The regrasp log: a versioned JSON file of what a robot measured, for ``estimate`` offline.

The format is documented in ``docs/log_format.md`` with a JSON Schema beside it. Two layouts:

- ``"frame": "ref"`` — every jaw pose already in one reference frame in which the object did
  not move (``T_ref_grasp``, optionally ``T_ref_grasp_commanded``);
- ``"frame": "arm_base"`` — poses as each arm measured them in its own base frame
  (``T_base_grasp``), with each arm's ``T_world_base`` and, for every grasp after the first, the
  holding hand's pose ``T_base_holder`` when the grasp was measured; the loader chains them
  (:func:`estimator.chain_handovers`).

Every malformed file raises :class:`LogFormatError` naming the field, the grasp and the line.
"""

from __future__ import annotations

import json
import json.decoder
import json.scanner
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from estimator.chaining import MeasuredGrasp, chain_handovers
from estimator.errors import EstimatorError
from estimator.se3 import validate_pose
from estimator.types import DEFAULT_SIGMA_ROTATION, DEFAULT_SIGMA_TRANSLATION, GraspObservation

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "LogFormatError",
    "RegraspLog",
    "dump_log",
    "dumps_log",
    "load_log",
    "loads_log",
]

FORMAT_NAME = "bimanual-regrasp-log"
FORMAT_VERSION = 1


class LogFormatError(EstimatorError):
    """A regrasp log file is malformed; the message names the field and the line."""


@dataclass(frozen=True, eq=False)
class RegraspLog:
    """The content of a regrasp log.

    Attributes:
        observations: The grasps in one reference frame (chained if the file was per-arm).
        T_ref_object_true: ``(4, 4)`` ground truth in the reference frame, when known
            (simulation), else ``None``.
        metadata: Free-form information (object name, robot, date, seed...).
        measured: For an ``"arm_base"`` file, the raw per-arm readings as
            :class:`estimator.MeasuredGrasp` (for :func:`estimator.estimate_handover`), else
            ``None``.
        T_world_base: For an ``"arm_base"`` file, each arm's ``(4, 4)`` base pose, else ``None``.
        reading_sigmas: For an ``"arm_base"`` file, the 6-DoF std of every jaw reading
            ``(translation m, rotation rad)`` if the file gives it (``"reading_sigma"``), else
            ``None``.
    """

    observations: tuple[GraspObservation, ...]
    T_ref_object_true: np.ndarray | None = None
    metadata: dict[str, Any] = field(default_factory=dict)
    measured: tuple[MeasuredGrasp, ...] | None = None
    T_world_base: dict[str, np.ndarray] | None = None
    reading_sigmas: tuple[float, float] | None = None


class _Obj(dict):
    """A JSON object that remembers the line it starts on."""

    line = 0


def _parse_object(s_and_end, strict, scan_once, object_hook, object_pairs_hook, memo=None):
    s, end = s_and_end
    pairs, new_end = json.decoder.JSONObject(s_and_end, strict, scan_once, None, None, memo)
    obj = _Obj(pairs)
    obj.line = s.count("\n", 0, end) + 1
    return obj, new_end


def _decode(text: str) -> Any:
    decoder = json.JSONDecoder()
    decoder.parse_object = _parse_object
    decoder.scan_once = json.scanner.py_make_scanner(decoder)
    try:
        return decoder.decode(text)
    except json.JSONDecodeError as exc:
        raise LogFormatError(
            f"not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})"
        ) from exc


def _where(obj: Any, path: str) -> str:
    line = getattr(obj, "line", 0)
    return f"{path} (line {line})" if line else path


def _get(obj: dict, key: str, path: str, *, required: bool = True) -> Any:
    if key not in obj:
        if required:
            raise LogFormatError(f"{_where(obj, path)}: missing field {key!r}")
        return None
    return obj[key]


def _pose(obj: dict, key: str, path: str, *, required: bool = True) -> np.ndarray | None:
    value = _get(obj, key, path, required=required)
    if value is None:
        return None
    where = f"{_where(obj, path)}: field {key!r}"
    try:
        A = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise LogFormatError(f"{where} must be a 4x4 array of numbers, got {value!r}") from exc
    try:
        return validate_pose(A, key)
    except EstimatorError as exc:
        raise LogFormatError(f"{where}: {exc}") from exc


def _positive(obj: dict, key: str, path: str, default: float) -> float:
    value = obj.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float) or not (
        math.isfinite(value) and value > 0
    ):
        raise LogFormatError(
            f"{_where(obj, path)}: field {key!r} must be a positive number, got {value!r}"
        )
    return float(value)


def loads_log(text: str) -> RegraspLog:
    """Parse a regrasp log from a JSON string.

    Raises:
        LogFormatError: Invalid JSON, wrong format name or version, a missing or malformed
            field (the message names it, with the grasp index and the line).
    """
    root = _decode(text)
    if not isinstance(root, dict):
        raise LogFormatError(f"the log must be a JSON object, got {type(root).__name__}")
    if root.get("format") != FORMAT_NAME:
        raise LogFormatError(
            f"{_where(root, 'log')}: field 'format' must be {FORMAT_NAME!r}, "
            f"got {root.get('format')!r}"
        )
    version = root.get("version")
    if type(version) is not int or version != FORMAT_VERSION:  # True == 1 in Python
        raise LogFormatError(
            f"{_where(root, 'log')}: unsupported version {version!r}; this library reads "
            f"version {FORMAT_VERSION}"
        )
    units = root.get("units", {"length": "m", "angle": "rad"})
    if units != {"length": "m", "angle": "rad"}:
        raise LogFormatError(
            f"{_where(root, 'log')}: field 'units' must be {{\"length\": \"m\", \"angle\": "
            f"\"rad\"}} (convert the poses to metres and radians), got {units!r}"
        )
    frame = _get(root, "frame", "log")
    raw: tuple[tuple[MeasuredGrasp, ...], dict[str, np.ndarray]] | None = None
    reading_sigmas: tuple[float, float] | None = None
    grasps = _get(root, "grasps", "log")
    if not isinstance(grasps, list) or not grasps:
        raise LogFormatError(f"{_where(root, 'log')}: field 'grasps' must be a non-empty list")
    for k, g in enumerate(grasps):
        if not isinstance(g, dict):
            raise LogFormatError(f"grasps[{k}] must be an object, got {g!r}")

    def sigmas(g: dict, path: str) -> dict[str, float]:
        return {
            "sigma_translation": _positive(g, "sigma_translation", path,
                                           DEFAULT_SIGMA_TRANSLATION),
            "sigma_rotation": _positive(g, "sigma_rotation", path, DEFAULT_SIGMA_ROTATION),
        }

    def arm(g: dict, path: str, *, required: bool) -> str | None:
        name = _get(g, "arm", path, required=required)
        if name is not None and not isinstance(name, str):
            raise LogFormatError(f"{_where(g, path)}: field 'arm' must be a string, got {name!r}")
        return name

    if frame == "ref":
        observations = []
        for k, g in enumerate(grasps):
            path = f"grasps[{k}]"
            observations.append(GraspObservation(
                T_object_grasp=_pose(g, "T_object_grasp", path),
                T_ref_grasp=_pose(g, "T_ref_grasp", path),
                T_ref_grasp_commanded=_pose(g, "T_ref_grasp_commanded", path, required=False),
                arm=arm(g, path, required=False),
                **sigmas(g, path),
            ))
    elif frame == "arm_base":
        arms = _get(root, "arms", "log")
        if not isinstance(arms, dict) or not arms:
            raise LogFormatError(f"{_where(root, 'log')}: field 'arms' must be a non-empty object")
        bases = {}
        for name, a in arms.items():
            if not isinstance(a, dict):
                raise LogFormatError(f"arms[{name!r}] must be an object, got {a!r}")
            bases[name] = _pose(a, "T_world_base", f"arms[{name!r}]")
        measured = []
        for k, g in enumerate(grasps):
            path = f"grasps[{k}]"
            name = arm(g, path, required=True)
            if name not in bases:
                raise LogFormatError(
                    f"{_where(g, path)}: arm {name!r} is not in 'arms' ({sorted(bases)})"
                )
            measured.append(MeasuredGrasp(
                T_object_grasp=_pose(g, "T_object_grasp", path),
                arm=name,
                T_base_grasp=_pose(g, "T_base_grasp", path),
                T_base_holder=_pose(g, "T_base_holder", path, required=k > 0),
                T_base_grasp_commanded=_pose(g, "T_base_grasp_commanded", path, required=False),
                **sigmas(g, path),
            ))
        observations = chain_handovers(measured, bases)
        raw = (tuple(measured), bases)
        sigma = root.get("reading_sigma")
        if sigma is not None:
            if not isinstance(sigma, dict):
                raise LogFormatError(f"field 'reading_sigma' must be an object, got {sigma!r}")
            reading_sigmas = (_positive(sigma, "translation", "reading_sigma", 0.0),
                              _positive(sigma, "rotation", "reading_sigma", 0.0))
    else:
        raise LogFormatError(
            f"{_where(root, 'log')}: field 'frame' must be 'ref' or 'arm_base', got {frame!r}"
        )
    truth = root.get("truth")
    T_true = None
    if truth is not None:
        if not isinstance(truth, dict):
            raise LogFormatError(f"field 'truth' must be an object, got {truth!r}")
        T_true = _pose(truth, "T_ref_object", "truth")
    metadata = root.get("metadata", {})
    if not isinstance(metadata, dict):
        raise LogFormatError(f"field 'metadata' must be an object, got {metadata!r}")
    return RegraspLog(tuple(observations), T_true, dict(metadata),
                      measured=None if raw is None else raw[0],
                      T_world_base=None if raw is None else raw[1],
                      reading_sigmas=reading_sigmas)


def load_log(path: str | os.PathLike[str]) -> RegraspLog:
    """Read a regrasp log file (see :func:`loads_log`)."""
    with open(path, encoding="utf-8") as f:
        text = f.read()
    try:
        return loads_log(text)
    except LogFormatError as exc:
        raise LogFormatError(f"{os.fspath(path)}: {exc}") from exc


def dumps_log(
    observations: Sequence[GraspObservation],
    *,
    T_ref_object_true: np.ndarray | None = None,
    metadata: dict[str, Any] | None = None,
) -> str:
    """Serialise observations (reference-frame layout) as a version-1 log, exactly.

    Floats are written with ``repr`` precision, so :func:`loads_log` returns identical arrays.
    """
    def pose(T: np.ndarray) -> list[list[float]]:
        return [[float(x) for x in row] for row in np.asarray(T)]

    grasps = []
    for o in observations:
        g: dict[str, Any] = {"T_object_grasp": pose(o.T_object_grasp),
                             "T_ref_grasp": pose(o.T_ref_grasp)}
        if o.T_ref_grasp_commanded is not None:
            g["T_ref_grasp_commanded"] = pose(o.T_ref_grasp_commanded)
        if o.arm is not None:
            g["arm"] = o.arm
        g["sigma_translation"] = o.sigma_translation
        g["sigma_rotation"] = o.sigma_rotation
        grasps.append(g)
    root: dict[str, Any] = {"format": FORMAT_NAME, "version": FORMAT_VERSION, "frame": "ref",
                            "units": {"length": "m", "angle": "rad"}, "grasps": grasps}
    if T_ref_object_true is not None:
        root["truth"] = {"T_ref_object": pose(T_ref_object_true)}
    if metadata:
        root["metadata"] = metadata
    return json.dumps(root, indent=1)


def dump_log(path: str | os.PathLike[str], observations: Sequence[GraspObservation],
             **kwargs: Any) -> None:
    """Write a log file (see :func:`dumps_log`)."""
    with open(path, "w", encoding="utf-8") as f:
        f.write(dumps_log(observations, **kwargs) + "\n")
