"""The regrasp log: a versioned JSON file of what a robot measured, for ``estimate`` offline.

The format is documented in ``docs/log_format.md`` with a JSON Schema beside it. Two layouts:

- ``"frame": "ref"`` — every jaw pose already in one reference frame in which the object did
  not move (``T_ref_grasp``, optionally ``T_ref_grasp_commanded``);
- ``"frame": "arm_base"`` — poses as each arm measured them in its own base frame
  (``T_base_grasp``), with each arm's ``T_world_base`` and, for every grasp after the first, the
  holding hand's pose ``T_base_holder`` when the grasp was measured; the loader chains them
  (:func:`estimator.chain_handovers`).

Every malformed file raises :class:`LogFormatError` naming the field, the grasp and the line.
After the checks that give those messages, the whole document is validated against the format's
JSON Schema (``estimator/log_format.schema.json``, with the :mod:`jsonschema` package): numbers
given as strings or booleans, misspelt or unknown fields (every object but ``metadata`` has a
closed set) are refused; ``strict=False`` turns unknown fields into a :class:`LogFormatWarning`.
Rotations rounded in print (``max|R^T R - I|`` up to ``rotation_tol``, 1e-4 by default: five
decimals give about 1e-5) are projected onto the nearest rotation; beyond that they are refused.
"""

from __future__ import annotations

import functools
import importlib.resources
import json
import json.decoder
import json.scanner
import math
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from estimator.chaining import MeasuredGrasp, chain_handovers
from estimator.errors import EstimatorError, LogFormatError, LogFormatWarning
from estimator.se3 import ORTHONORMAL_TOL, validate_pose
from estimator.types import DEFAULT_SIGMA_ROTATION, DEFAULT_SIGMA_TRANSLATION, GraspObservation

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "ROTATION_TOL",
    "RegraspLog",
    "dump_log",
    "dumps_log",
    "load_log",
    "loads_log",
    "log_schema",
]

FORMAT_NAME = "bimanual-regrasp-log"
FORMAT_VERSION = 1

#: Largest ``max|R^T R - I|`` of a logged rotation that is projected onto the nearest rotation
#: (a pose printed with five decimals is off by about 1e-5); larger ones are refused.
ROTATION_TOL = 1e-4


@functools.cache
def log_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of the log format, as a dict."""
    text = importlib.resources.files("estimator").joinpath("log_format.schema.json").read_text(
        encoding="utf-8")
    return json.loads(text)


@functools.cache
def _validator() -> Any:
    # jsonschema costs ~0.1 s to import: only logs pay it, not ``import estimator``.
    import jsonschema

    schema = log_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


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
        outcome: How the recorded episode ended (``"SUCCESS"``, ``"SLIPPED"``, ...), from the
            field ``outcome`` (or ``metadata.outcome`` in first-release logs), else ``None``.
    """

    observations: tuple[GraspObservation, ...]
    T_ref_object_true: np.ndarray | None = None
    metadata: dict[str, Any] = field(default_factory=dict)
    measured: tuple[MeasuredGrasp, ...] | None = None
    T_world_base: dict[str, np.ndarray] | None = None
    reading_sigmas: tuple[float, float] | None = None
    outcome: str | None = None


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
    # Editors on Windows start UTF-8 files with a byte-order mark; it is not part of the JSON.
    text = text.removeprefix("\ufeff")
    try:
        # The C parser first: it is the reference grammar. The pure-Python scanner that records
        # line numbers accepts non-ASCII digits ('\U000114d0') inside numbers.
        json.loads(text)
        return decoder.decode(text)
    except json.JSONDecodeError as exc:
        raise LogFormatError(
            f"not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})"
        ) from exc
    except RecursionError as exc:
        raise LogFormatError("not a regrasp log: arrays or objects nested too deeply") from exc
    except ValueError as exc:  # an integer literal longer than Python converts
        raise LogFormatError(f"not a regrasp log: {exc}") from exc


def _where(obj: Any, path: str) -> str:
    line = getattr(obj, "line", 0)
    return f"{path} (line {line})" if line else path


def _get(obj: dict, key: str, path: str, *, required: bool = True) -> Any:
    if key not in obj:
        if required:
            raise LogFormatError(f"{_where(obj, path)}: missing field {key!r}")
        return None
    return obj[key]


def _pose(obj: dict, key: str, path: str, *, required: bool = True,
          rotation_tol: float = ROTATION_TOL) -> np.ndarray | None:
    value = _get(obj, key, path, required=required)
    where = f"{_where(obj, path)}: field {key!r}"
    if value is None:
        if key in obj:  # written as null: not the same as leaving an optional field out
            raise LogFormatError(f"{where} must be a 4x4 array of numbers, got null")
        return None
    try:
        A = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise LogFormatError(
            f"{where} must be a 4x4 array of numbers, got {_short(value)}") from exc
    if A.shape == (4, 4) and np.all(np.isfinite(A)):
        A = _rounded_rotation_repaired(A, rotation_tol)
    try:
        return validate_pose(A, key)
    except EstimatorError as exc:
        raise LogFormatError(f"{where}: {exc}") from exc


def _short(value: Any, limit: int = 120) -> str:
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def _rounded_rotation_repaired(A: np.ndarray, tol: float) -> np.ndarray:
    """``A`` with its rotation block projected onto SO(3) if it is off by at most ``tol``."""
    R = A[:3, :3]
    err = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if err <= ORTHONORMAL_TOL:
        return A  # a rotation to working precision: left bit for bit as written
    if err > tol or np.linalg.det(R) <= 0.0:
        return A  # validate_pose names what is wrong
    U, _, Vt = np.linalg.svd(R)
    out = A.copy()
    out[:3, :3] = U @ Vt  # the nearest rotation in the Frobenius norm (det > 0 checked above)
    if float(np.max(np.abs(A[3] - [0.0, 0.0, 0.0, 1.0]))) <= tol:
        out[3] = [0.0, 0.0, 0.0, 1.0]
    return out


def _build(cls: type, where: str, **fields: Any) -> Any:
    """``cls(**fields)`` with the estimator's own refusals reported as log errors."""
    try:
        return cls(**fields)
    except LogFormatError:
        raise
    except EstimatorError as exc:
        raise LogFormatError(f"{where}: {exc}") from exc


def _line_of(root: Any, path: Sequence[Any]) -> str:
    """``"grasps[1] (line 12)"`` for a jsonschema error path, the deepest object's line."""
    node, parts, line = root, [], getattr(root, "line", 0)
    for key in path:
        try:
            node = node[key]
        except (KeyError, IndexError, TypeError):
            break
        parts.append(f"[{key}]" if isinstance(key, int) else f".{key}")
        line = getattr(node, "line", line)
    where = "".join(parts).lstrip(".") or "log"
    return f"{where} (line {line})" if line else where


def _check_schema(root: Any, *, strict: bool) -> None:
    """Validate against the JSON Schema; unknown fields warn instead when not ``strict``."""
    unknown, problems = [], []
    for err in sorted(_validator().iter_errors(root), key=lambda e: list(map(str, e.path))):
        if err.validator == "additionalProperties":
            extra = sorted(set(err.instance) - set(err.schema.get("properties", {})))
            known = ", ".join(sorted(err.schema.get("properties", {})))
            unknown.append(f"{_line_of(root, err.absolute_path)}: unknown field(s) "
                           f"{', '.join(map(repr, extra))} (known: {known})")
        else:
            problems.append(f"{_line_of(root, err.absolute_path)}: {err.message}")
    if strict:
        problems += unknown
    elif unknown:
        warnings.warn("; ".join(unknown), LogFormatWarning, stacklevel=3)
    if problems:
        raise LogFormatError("; ".join(problems))


def _positive(obj: dict, key: str, path: str, default: float) -> float:
    value = obj.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float) or not (
        # A Python int may be too large for a float: compare before converting.
        (value < 1e300 if isinstance(value, int) else math.isfinite(value)) and value > 0
    ):
        raise LogFormatError(
            f"{_where(obj, path)}: field {key!r} must be a positive number, got {value!r}"
        )
    return float(value)


def loads_log(text: str, *, strict: bool = True, rotation_tol: float = ROTATION_TOL
              ) -> RegraspLog:
    """Parse a regrasp log from a JSON string.

    Args:
        text: The JSON document (a leading byte-order mark is ignored).
        strict: Refuse fields the format does not define (a misspelt ``sigma_translation``
            would otherwise silently leave the default in force); ``False`` warns instead
            (:class:`LogFormatWarning`).
        rotation_tol: Rotation blocks with ``max|R^T R - I|`` up to this are projected onto the
            nearest rotation (poses printed with a few decimals); larger ones are refused.

    Raises:
        LogFormatError: Invalid JSON, wrong format name or version, a missing, malformed or
            (strict) unknown field, a value of the wrong JSON type (the message names it, with
            the grasp index and the line).
    """
    if not isinstance(text, str):
        raise LogFormatError(f"a log is JSON text (str), got {type(text).__name__}")
    if isinstance(rotation_tol, bool) or not isinstance(rotation_tol, int | float) or not (
            0.0 <= rotation_tol < 0.1):
        raise LogFormatError(f"rotation_tol must be a number in [0, 0.1), got {rotation_tol!r}")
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
            observations.append(_build(
                GraspObservation, _where(g, path),
                T_object_grasp=_pose(g, "T_object_grasp", path, rotation_tol=rotation_tol),
                T_ref_grasp=_pose(g, "T_ref_grasp", path, rotation_tol=rotation_tol),
                T_ref_grasp_commanded=_pose(g, "T_ref_grasp_commanded", path, required=False,
                                             rotation_tol=rotation_tol),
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
            bases[name] = _pose(a, "T_world_base", f"arms[{name!r}]",
                                rotation_tol=rotation_tol)
        measured = []
        for k, g in enumerate(grasps):
            path = f"grasps[{k}]"
            name = arm(g, path, required=True)
            if name not in bases:
                raise LogFormatError(
                    f"{_where(g, path)}: arm {name!r} is not in 'arms' ({sorted(bases)})"
                )
            measured.append(_build(
                MeasuredGrasp, _where(g, path),
                T_object_grasp=_pose(g, "T_object_grasp", path, rotation_tol=rotation_tol),
                arm=name,
                T_base_grasp=_pose(g, "T_base_grasp", path, rotation_tol=rotation_tol),
                T_base_holder=_pose(g, "T_base_holder", path, required=k > 0,
                                    rotation_tol=rotation_tol),
                T_base_grasp_commanded=_pose(g, "T_base_grasp_commanded", path,
                                             required=False, rotation_tol=rotation_tol),
                **sigmas(g, path),
            ))
        try:
            observations = chain_handovers(measured, bases)
        except EstimatorError as exc:
            raise LogFormatError(f"the per-arm grasps cannot be chained: {exc}") from exc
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
        T_true = _pose(truth, "T_ref_object", "truth", rotation_tol=rotation_tol)
    metadata = root.get("metadata", {})
    if not isinstance(metadata, dict):
        raise LogFormatError(f"field 'metadata' must be an object, got {metadata!r}")
    _check_schema(root, strict=strict)
    outcome = root.get("outcome", metadata.get("outcome"))
    if outcome is not None and not isinstance(outcome, str):
        raise LogFormatError(f"field 'metadata.outcome' must be a string, got {outcome!r}")
    return RegraspLog(tuple(observations), T_true, dict(metadata),
                      measured=None if raw is None else raw[0],
                      T_world_base=None if raw is None else raw[1],
                      reading_sigmas=reading_sigmas, outcome=outcome)


def load_log(path: str | os.PathLike[str], **options: Any) -> RegraspLog:
    """Read a regrasp log file (UTF-8; options as :func:`loads_log`)."""
    with open(path, "rb") as f:
        data = f.read()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise LogFormatError(
            f"{os.fspath(path)}: not UTF-8 text (byte {data[exc.start]:#04x} at offset "
            f"{exc.start}); a regrasp log is a JSON file"
        ) from exc
    try:
        return loads_log(text, **options)
    except LogFormatError as exc:
        raise LogFormatError(f"{os.fspath(path)}: {exc}") from exc


def dumps_log(
    observations: Sequence[GraspObservation],
    *,
    T_ref_object_true: np.ndarray | None = None,
    metadata: dict[str, Any] | None = None,
    outcome: str | None = None,
) -> str:
    """Serialise observations (reference-frame layout) as a version-1 log, exactly.

    Floats are written with ``repr`` precision, so :func:`loads_log` returns identical arrays.
    ``outcome`` records how the episode ended (``"SUCCESS"``, ``"SLIPPED"``, ...).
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
    if outcome is not None:
        root["outcome"] = str(outcome)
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
