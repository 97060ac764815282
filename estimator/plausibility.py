"""Unit mix-ups caught from geometry that is known before any estimate (issue 11, class 3).

Three grasps have no redundancy: a plan in millimetres with measurements in metres gives a pose
47 m off that fits perfectly. Two things are known whatever the estimate:

- **Separations.** The distance between two jaw centres is the same in the plan (object frame)
  and in the measurement (reference frame), up to the in-pad-plane slides the jaws conformed by
  (millimetres). Their ratio says when one side is in other units: 1000 for m against mm, 100
  for m against cm, 10 for cm against mm.
- **Size.** Jaw centres more than :data:`MAX_SPAN` (10 m) apart on one object held by a parallel
  gripper are not a plan in metres: both sides are then probably in millimetres.

:func:`check_units` raises :class:`ImplausibleUnitsError` naming the likely unit. It runs in
:func:`estimator.geometry.check_observations`, so before every method.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from estimator.errors import ImplausibleUnitsError, InvalidObservationError
from estimator.types import SIGMA_RANGE, GraspObservation

__all__ = [
    "MAX_SPAN",
    "check_separations",
    "check_sigmas",
    "check_units",
    "maybe_implausible",
    "separations",
]

#: Largest distance between two jaw centres of one plan accepted as metres, m.
MAX_SPAN = 10.0
#: Separation ratio (measured / planned, or its inverse) beyond which the units differ.
_RATIO = 4.0
#: ... provided the mean separations differ by more than this, m (slides are millimetres).
_SLACK = 0.02
_UNITS = {1: ("m", "dm"), 2: ("m", "cm"), 3: ("m", "mm")}


#: Above this many points, :func:`separations` uses array operations.
_SCALAR_MAX = 8


def separations(points: Sequence[Sequence[float]] | np.ndarray) -> tuple[float, float]:
    """Mean and largest distance between two of ``n`` points ``(n, 3)``, m (zeros below 2).

    This runs before every estimate: a few points in scalar arithmetic, more as arrays.
    """
    n = len(points)
    if n < 2:
        return 0.0, 0.0
    if n > _SCALAR_MAX:
        p = np.asarray(points, dtype=float)
        diff = p[:, None, :] - p[None, :, :]
        d = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
        return float(d.sum() / (n * (n - 1))), float(d.max())
    pts = points.tolist() if isinstance(points, np.ndarray) else points
    if n == 3:  # every estimate of a triplet: the three distances written out
        (x0, y0, z0), (x1, y1, z1), (x2, y2, z2) = pts
        d01 = math.sqrt((x1 - x0) ** 2 + (y1 - y0) ** 2 + (z1 - z0) ** 2)
        d02 = math.sqrt((x2 - x0) ** 2 + (y2 - y0) ** 2 + (z2 - z0) ** 2)
        d12 = math.sqrt((x2 - x1) ** 2 + (y2 - y1) ** 2 + (z2 - z1) ** 2)
        return 2.0 * (d01 + d02 + d12) / 6.0, max(d01, d02, d12)
    total, largest = 0.0, 0.0
    for i in range(n):
        x0, y0, z0 = pts[i]
        for j in range(i + 1, n):
            x1, y1, z1 = pts[j]
            d = math.sqrt((x1 - x0) ** 2 + (y1 - y0) ** 2 + (z1 - z0) ** 2)
            total += d
            largest = max(largest, d)
    return 2.0 * total / (n * (n - 1)), largest


def maybe_implausible(planned: tuple[float, float], points: np.ndarray) -> np.ndarray:
    """``(B,)`` bool: which of ``B`` measured point sets :func:`check_separations` might reject.

    The many-trial form of the unit check (:func:`estimator.geometry.check_trials`): the
    separations of every set at once, compared with the thresholds widened by 1e-9 relative,
    so that a set near a threshold is flagged and decided by :func:`check_separations` itself.

    Args:
        planned: The planned ``(mean, largest)`` separation.
        points: ``(B, n, 3)`` measured jaw centres, m.
    """
    B, n = points.shape[:2]
    if n < 2:
        return np.zeros(B, dtype=bool)
    diff = points[:, :, None, :] - points[:, None, :, :]
    meas = np.sqrt(np.einsum("bijk,bijk->bij", diff, diff)).sum(axis=(1, 2)) / (n * (n - 1))
    plan, plan_max = planned
    margin = 1.0 + 1e-9
    return ((np.abs(meas - plan) * margin > _SLACK)
            & (np.maximum(meas, plan) * margin > _RATIO * np.minimum(meas, plan))
            | (plan_max * margin > MAX_SPAN))


def _unit_pair(ratio: float) -> str:
    decades = round(math.log10(ratio))
    if decades in _UNITS:
        big, small = _UNITS[decades]
        return f"a factor {10**decades}: {big} against {small}"
    return f"a factor {ratio:.3g}"


def check_units(observations: Sequence[GraspObservation]) -> None:
    """Raise if the planned and measured jaw poses cannot be in the same unit (metres).

    Raises:
        ImplausibleUnitsError: The measured jaw centres are (on average) a factor 4 or more
            closer together or farther apart than the planned ones, by more than 2 cm, naming
            the likely units; or the plan spans more than :data:`MAX_SPAN`.
    """
    if len(observations) < 2:
        return
    check_separations(separations([o.T_object_grasp[:3, 3] for o in observations]),
                      separations([o.T_ref_grasp[:3, 3] for o in observations]))


def check_separations(planned: tuple[float, float], measured: tuple[float, float]) -> None:
    """:func:`check_units` on the :func:`separations` of the planned and measured jaw centres.

    Raises:
        ImplausibleUnitsError: As :func:`check_units`.
    """
    (plan, plan_max), (meas, meas_max) = planned, measured
    if abs(meas - plan) > _SLACK and max(meas, plan) > _RATIO * min(meas, plan):
        if meas > plan:
            which = ("the measured jaw poses look like millimetres (or the plan like metres "
                     "of a smaller unit)")
            ratio = meas / plan if plan > 0 else math.inf
        else:
            which = "the planned jaw poses (T_object_grasp) look like millimetres"
            ratio = plan / meas if meas > 0 else math.inf
        factor = _unit_pair(ratio) if math.isfinite(ratio) else "an unbounded factor"
        raise ImplausibleUnitsError(
            f"the jaw centres are {meas:.4g} m apart on average as measured (T_ref_grasp) but "
            f"{plan:.4g} m as planned (T_object_grasp): {factor}; {which}. Both must be in "
            "metres (the in-pad slides of conforming jaws change separations by millimetres)"
        )
    if plan_max > MAX_SPAN:
        raise ImplausibleUnitsError(
            f"the planned jaw centres are up to {plan_max:.4g} m apart (measured: "
            f"{meas_max:.4g} m): no parallel gripper's plan spans more than {MAX_SPAN:g} m on "
            f"one object; the poses are probably in millimetres ({plan_max:.4g} mm = "
            f"{plan_max / 1000:.4g} m): convert them, and their sigmas, to metres"
        )


def check_sigmas(observations: Sequence[GraspObservation]) -> None:
    """Raise unless every sigma is within :data:`estimator.types.SIGMA_RANGE`.

    Raises:
        InvalidObservationError: Naming the grasp, the sigma and the range.
    """
    for k, o in enumerate(observations):
        for name, unit in (("sigma_translation", "m"), ("sigma_rotation", "rad")):
            value = getattr(o, name)
            low, high = SIGMA_RANGE[name]
            if not low <= value <= high:
                raise InvalidObservationError(
                    f"grasps[{k}].{name}={value!r} {unit} is outside the supported range "
                    f"[{low:g}, {high:g}] {unit}: no jaw measures to a nanometre or a "
                    "nanoradian, and an offset sigma of a kilometre or a tilt sigma past 10 rad "
                    "says nothing (beyond these the whitened problem leaves double precision)"
                )
