"""The calibration file: one arm's base-pose bias, versioned JSON, and applying it to a log.

``regrasp calibrate LOG...`` writes it, ``regrasp estimate LOG --calibration FILE`` reads it.
The format (``docs/calibration_format.md``; JSON Schema ``sim/calibration.schema.json``, shipped in
the package and checked with :mod:`jsonschema` on every read)::

    {"format": "bimanual-regrasp-calibration", "version": 1,
     "units": {"length": "m", "angle": "rad"},
     "arm": "b",
     "T_bias": [[...4x4...]],          # world frame: T_world_base_true = inv(T_bias) @ T_world_base
     "covariance": [[...6x6...]],      # body [omega, v] of T_bias, rad and m
     "observable": true, "unobservable": [],
     "total_chi2": 12.3, "total_dof": 21, "trials": 8,
     "metadata": {...}}

:func:`corrected_bases` turns believed base poses into calibrated ones; :func:`calibrate_log`
applies a calibration to an ``"arm_base"`` :class:`estimator.RegraspLog` (bases corrected, the
grasps chained again through them).
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.resources
import json
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

import estimator
from estimator import CalibrationResult, RegraspLog, se3
from sim.errors import CalibrationFileError

__all__ = [
    "CALIBRATION_FORMAT",
    "CALIBRATION_VERSION",
    "Calibration",
    "calibrate_log",
    "calibration_schema",
    "corrected_bases",
    "dumps_calibration",
    "load_calibration",
    "loads_calibration",
]

CALIBRATION_FORMAT = "bimanual-regrasp-calibration"
CALIBRATION_VERSION = 1


@dataclasses.dataclass(frozen=True, eq=False)
class Calibration:
    """A stored calibration.

    Attributes:
        arm: The calibrated arm.
        T_bias: ``(4, 4)`` bias in the world frame, m (``estimator``'s convention).
        covariance: ``(6, 6)`` covariance of its body ``[omega, v]``, rad and m.
        unobservable: Sentences naming the directions the trials did not pin.
        metadata: Free-form (logs used, date...).
    """

    arm: str
    T_bias: np.ndarray
    covariance: np.ndarray
    unobservable: tuple[str, ...] = ()
    metadata: dict[str, Any] = dataclasses.field(default_factory=dict)


def _matrix(doc: Mapping, key: str, shape: tuple[int, int]) -> np.ndarray:
    if key not in doc:
        raise CalibrationFileError(f"missing field {key!r}")
    try:
        A = np.asarray(doc[key], dtype=float)
    except (TypeError, ValueError) as exc:
        raise CalibrationFileError(f"field {key!r} must be a {shape} array of numbers, got "
                                   f"{doc[key]!r}") from exc
    if A.shape != shape or not np.all(np.isfinite(A)):
        raise CalibrationFileError(f"field {key!r} must be a finite {shape} array, got shape "
                                   f"{A.shape}")
    return A


def dumps_calibration(result: CalibrationResult, *, trials: int,
                      metadata: Mapping[str, Any] | None = None) -> str:
    """Serialise a :class:`estimator.CalibrationResult` (floats at ``repr`` precision)."""
    doc = {
        "format": CALIBRATION_FORMAT, "version": CALIBRATION_VERSION,
        "units": {"length": "m", "angle": "rad"},
        "arm": result.arm,
        "T_bias": np.asarray(result.T_bias, dtype=float).tolist(),
        "covariance": np.asarray(result.covariance, dtype=float).tolist(),
        "observable": bool(result.observable),
        "unobservable": list(result.unobservable),
        "total_chi2": float(result.total_chi2), "total_dof": int(result.total_dof),
        "trials": int(trials),
        "metadata": dict(metadata or {}),
    }
    return json.dumps(doc, indent=1)


@functools.cache
def calibration_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of the calibration file, as a dict."""
    text = importlib.resources.files("sim").joinpath("calibration.schema.json").read_text(
        encoding="utf-8")
    return json.loads(text)


@functools.cache
def _validator() -> Any:
    import jsonschema

    schema = calibration_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def _check_schema(doc: dict) -> None:
    """Every violation of the schema, each with its field path, in one error."""
    problems = []
    for err in sorted(_validator().iter_errors(doc), key=lambda e: list(map(str, e.path))):
        where = "".join(f"[{k}]" if isinstance(k, int) else f".{k}" for k in err.absolute_path)
        where = where.lstrip(".") or "file"
        if err.validator == "additionalProperties":
            known = ", ".join(sorted(err.schema.get("properties", {})))
            extra = sorted(set(err.instance) - set(err.schema.get("properties", {})))
            problems.append(f"{where}: unknown field(s) {', '.join(map(repr, extra))} "
                            f"(known: {known})")
        else:
            problems.append(f"field {where!r}: {err.message}")
    if problems:
        raise CalibrationFileError("; ".join(problems))


def loads_calibration(text: str) -> Calibration:
    """Parse a calibration file's text.

    Raises:
        CalibrationFileError: Not JSON, another format or version, a missing or malformed field,
            a ``T_bias`` that is not a rigid transform.
    """
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CalibrationFileError(f"not valid JSON: {exc.msg} (line {exc.lineno})") from exc
    if not isinstance(doc, dict):
        raise CalibrationFileError(f"a calibration file is a JSON object, got {type(doc).__name__}")
    if doc.get("format") != CALIBRATION_FORMAT:
        raise CalibrationFileError(f"field 'format' must be {CALIBRATION_FORMAT!r}, got "
                                   f"{doc.get('format')!r}")
    if doc.get("version") != CALIBRATION_VERSION:
        raise CalibrationFileError(f"unsupported version {doc.get('version')!r}; this library "
                                   f"reads version {CALIBRATION_VERSION}")
    _check_schema(doc)
    # What a schema cannot say: finite numbers, a rigid transform.
    try:
        T = se3.validate_pose(_matrix(doc, "T_bias", (4, 4)), "T_bias")
    except estimator.InvalidPoseError as exc:
        raise CalibrationFileError(f"field 'T_bias': {exc}") from exc
    C = _matrix(doc, "covariance", (6, 6))
    return Calibration(doc["arm"], T, C, tuple(doc.get("unobservable", [])),
                       doc.get("metadata", {}))


def load_calibration(path: str | os.PathLike[str]) -> Calibration:
    """Read a calibration file; errors name the file."""
    with open(path, encoding="utf-8") as f:
        text = f.read()
    try:
        return loads_calibration(text)
    except CalibrationFileError as exc:
        raise CalibrationFileError(f"{os.fspath(path)}: {exc}") from exc


def corrected_bases(T_world_base: Mapping[str, np.ndarray], calibration: Calibration
                    ) -> dict[str, np.ndarray]:
    """Base poses with the calibrated arm's replaced by ``inv(T_bias) @ T_world_base``."""
    if calibration.arm not in T_world_base:
        raise CalibrationFileError(f"the calibration is for arm {calibration.arm!r}; the log "
                                   f"has arms {sorted(T_world_base)}")
    out = {a: np.asarray(T, dtype=float) for a, T in T_world_base.items()}
    out[calibration.arm] = se3.inverse(calibration.T_bias) @ out[calibration.arm]
    return out


def calibrate_log(log: RegraspLog, calibration: Calibration) -> RegraspLog:
    """The log as read through the calibrated bases (``"arm_base"`` logs only).

    Raises:
        CalibrationFileError: The log has the reference-frame layout (its poses went through
            unknown bases: a base calibration cannot be applied), or no such arm.
    """
    if log.measured is None or log.T_world_base is None:
        raise CalibrationFileError(
            "a base calibration applies to per-arm logs (\"frame\": \"arm_base\"); this log has "
            "the reference-frame layout")
    bases = corrected_bases(log.T_world_base, calibration)
    observations = tuple(estimator.chain_handovers(log.measured, bases))
    return dataclasses.replace(log, observations=observations, T_world_base=bases)
