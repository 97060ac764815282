"""Value objects of the estimator: what a grasp measured, and what an estimator concluded."""

from __future__ import annotations

import math
import time
import types
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from estimator.errors import InvalidObservationError
from estimator.se3 import adjoint, inverse, validate_pose

__all__ = ["EstimateInfo", "GraspObservation", "PoseEstimate"]

#: Default std of the jaw's offset along its own axis, m (0.2 mm).
DEFAULT_SIGMA_TRANSLATION = 2e-4
#: Default std of each of the two pad-tilt angles, rad (0.1 deg).
DEFAULT_SIGMA_ROTATION = math.radians(0.1)
#: Range of each sigma (m; rad) the estimators accept (:func:`estimator.geometry.
#: check_observations`): wide enough for any sensor, narrow enough that the column-scaled
#: whitened problem stays within double precision (tests/test_extreme_input.py).
SIGMA_RANGE = {"sigma_translation": (1e-9, 1e3), "sigma_rotation": (1e-9, 10.0)}


def frozen_array(A: object, dtype: type = float) -> np.ndarray:
    """A read-only copy of ``A`` as an array of ``dtype``: what value objects hold."""
    A = np.array(A, dtype=dtype)
    A.setflags(write=False)
    return A


def _freeze(A: np.ndarray) -> np.ndarray:
    """``A`` (a fresh array nobody else holds) made read-only in place."""
    A.setflags(write=False)
    return A


@dataclass(frozen=True, eq=False)
class GraspObservation:
    """One conformed grasp: where the jaw was planned on the object and where it was measured.

    Attributes:
        T_object_grasp: ``(4, 4) float``, planned jaw pose in the object frame (metres). Its y
            axis (``T_object_grasp[:3, 1]``) is the jaw opening axis.
        T_ref_grasp: ``(4, 4) float``, measured jaw pose after conforming, in the reference frame
            (metres): the frame in which the object did not move between grasps.
        T_ref_grasp_commanded: ``(4, 4) float`` or ``None``, jaw pose before conforming, in the
            reference frame. ``None`` means the planned relative pose to the previous grasp,
            ``T_ref_grasp[k-1] @ inv(T_object_grasp[k-1]) @ T_object_grasp[k]``
            (see :func:`estimator.commanded_poses`); only the paper's closed form uses it.
        sigma_translation: Std of the measured offset along the jaw axis, m. Default 0.2 mm.
        sigma_rotation: Std of each of the two pad-tilt angles, rad. Default 0.1 deg.
        arm: Name of the arm that made the grasp (``"a"``, ``"b"``, ...), or ``None``. The
            multi-trial calibration uses it to know which grasps carry an arm's bias.
        T_grasp_object: ``(4, 4) float``, ``inv(T_object_grasp)`` (derived, read-only).
        T_grasp_ref: ``(4, 4) float``, ``inv(T_ref_grasp)`` (derived, read-only).
        adjoint_grasp_object: ``(6, 6) float``, adjoint of ``T_grasp_object`` in the
            ``[omega, v]`` order (derived, read-only).
        sqrt_information: ``(3,) float``, whitening weights of ``[omega_x, omega_z, v_y]``:
            ``[1/sigma_rotation, 1/sigma_rotation, 1/sigma_translation]`` (1/rad, 1/m; derived,
            read-only).

    Raises:
        InvalidObservationError: If a pose is malformed or a sigma is not positive and finite.
            (The estimators also refuse sigmas outside :data:`SIGMA_RANGE`.)
    """

    T_object_grasp: np.ndarray
    T_ref_grasp: np.ndarray
    T_ref_grasp_commanded: np.ndarray | None = None
    sigma_translation: float = DEFAULT_SIGMA_TRANSLATION
    sigma_rotation: float = DEFAULT_SIGMA_ROTATION
    arm: str | None = None
    # Derived once here because every residual evaluation needs them (estimator.measurement);
    # read-only arrays, documented below.
    T_grasp_object: np.ndarray = field(init=False, repr=False)
    T_grasp_ref: np.ndarray = field(init=False, repr=False)
    adjoint_grasp_object: np.ndarray = field(init=False, repr=False)
    sqrt_information: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        try:
            for name in ("T_object_grasp", "T_ref_grasp", "T_ref_grasp_commanded"):
                value = getattr(self, name)
                if value is None and name == "T_ref_grasp_commanded":
                    continue
                # validate_pose returns a fresh copy: freeze it in place.
                object.__setattr__(self, name, _freeze(validate_pose(value, name)))
        except InvalidObservationError:
            raise
        except ValueError as exc:
            raise InvalidObservationError(str(exc)) from exc
        for name in ("sigma_translation", "sigma_rotation"):
            value = getattr(self, name)
            ok = type(value) is float or (
                isinstance(value, int | float | np.floating | np.integer)
                and not isinstance(value, bool))
            if not ok or not math.isfinite(value) or value <= 0:
                raise InvalidObservationError(
                    f"{name} must be a positive finite number, got {value!r}"
                )
            object.__setattr__(self, name, float(value))
        if self.arm is not None and not isinstance(self.arm, str):
            raise InvalidObservationError(f"arm must be a string or None, got {self.arm!r}")
        T_grasp_object = _freeze(inverse(self.T_object_grasp))
        object.__setattr__(self, "T_grasp_object", T_grasp_object)
        object.__setattr__(self, "T_grasp_ref", _freeze(inverse(self.T_ref_grasp)))
        object.__setattr__(self, "adjoint_grasp_object", _freeze(adjoint(T_grasp_object)))
        w_rotation = 1.0 / self.sigma_rotation
        object.__setattr__(self, "sqrt_information", _freeze(np.array(
            [w_rotation, w_rotation, 1.0 / self.sigma_translation])))

    @classmethod
    def _assemble(cls, fields: dict[str, Any]) -> GraspObservation:
        """An observation from every field, init and derived, already checked and frozen.

        No check here: for :func:`estimator.observation_arrays.observations_from_arrays`,
        which checks and derives a whole stack at once.
        """
        obs = object.__new__(cls)
        obs.__dict__.update(fields)
        return obs

    @property
    def axis_object(self) -> np.ndarray:
        """``(3,) float``: planned jaw axis in the object frame."""
        return self.T_object_grasp[:3, 1]

    @property
    def axis_ref(self) -> np.ndarray:
        """``(3,) float``: measured jaw axis in the reference frame."""
        return self.T_ref_grasp[:3, 1]



class EstimateInfo(Mapping[str, Any]):
    """The read-only ``info`` mapping of a :class:`PoseEstimate`.

    Holds the method-specific extras (``"robust"``, ``"weights"``, ``"eq17"``...) and, for the
    optimised methods, the typed fields of the estimate under their historical keys
    (``"diagnostics"``, ``"iterations"``, ``"solve_time"``, ``"timings"``). ``"diagnostics"`` is
    computed on first access (and then kept): most callers of an estimator never read it, and it
    costs as much as the solve.
    """

    def __init__(
        self, items: Mapping[str, Any], diagnose: Callable[[], Any] | None = None
    ) -> None:
        self._items = dict(items)
        self.diagnose_linearised = diagnose

    @property
    def diagnosed(self) -> bool:
        """Whether ``"diagnostics"`` has been computed (or was given)."""
        return self.diagnose_linearised is None

    def __getitem__(self, key: str) -> Any:
        if key == "diagnostics" and self.diagnose_linearised is not None:
            diagnose, self.diagnose_linearised = self.diagnose_linearised, None
            self._items["diagnostics"] = diagnose()
        return self._items[key]

    def __iter__(self) -> Iterator[str]:
        if self.diagnose_linearised is not None:
            yield "diagnostics"
        yield from self._items

    def __len__(self) -> int:
        return len(self._items) + (self.diagnose_linearised is not None)

    def __contains__(self, key: object) -> bool:
        return (key == "diagnostics" and self.diagnose_linearised is not None) or key in self._items

    def __getstate__(self) -> dict[str, Any]:
        self.get("diagnostics")
        items = {k: dict(v) if isinstance(v, types.MappingProxyType) else v
                 for k, v in self._items.items()}
        return {"_items": items, "diagnose_linearised": None}

    def __repr__(self) -> str:
        shown = {k: ("<computed on access>" if k == "diagnostics" and not self.diagnosed
                     else self._items[k]) for k in self}
        return f"EstimateInfo({shown!r})"


@dataclass(frozen=True, eq=False)
class PoseEstimate:
    """An estimator's answer: the object pose, its uncertainty and how well the grasps agree.

    Attributes:
        T_ref_object: ``(4, 4) float``, estimated object pose in the reference frame (metres).
        method: Name of the method that produced it (``"paper"``, ``"exact"``, ...).
        residuals: ``(N, 3) float``, dimensionless: per grasp the whitened pinned components
            ``[omega_x / sigma_rot, omega_z / sigma_rot, v_y / sigma_trans]`` of
            ``log(inv(T_ref_object @ T_object_grasp) @ T_ref_grasp)`` at the estimate.
        covariance: ``(6, 6) float`` covariance of the body perturbation ``[omega, v]``
            (rad, m) of ``T_ref_object``, or ``None`` for methods that give none.
        info: Method-specific extras (:class:`EstimateInfo`, read-only); for the optimised
            methods it also shows the typed fields below under the keys ``"diagnostics"``,
            ``"iterations"``, ``"solve_time"`` and ``"timings"``.
        iterations: Solver iterations, or ``None`` for a closed form.
        timings: Wall seconds of the phases of the call (``"start"``, ``"solve"``,
            ``"covariance"``; ``"diagnostics"`` once they have been computed), read-only;
            empty for a closed form.
        diagnose: Computes the :class:`estimator.Diagnostics` (see :attr:`diagnostics`), or
            ``None``; set by :func:`estimator.finish_estimate`.
    """

    T_ref_object: np.ndarray
    method: str
    residuals: np.ndarray
    covariance: np.ndarray | None = None
    info: Mapping[str, Any] = field(default_factory=dict)
    iterations: int | None = None
    timings: Mapping[str, float] = field(default_factory=dict)
    diagnose: Callable[[], Any] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "T_ref_object", frozen_array(self.T_ref_object))
        object.__setattr__(self, "residuals", frozen_array(self.residuals))
        if self.covariance is not None:
            object.__setattr__(self, "covariance", frozen_array(self.covariance))
        timings = dict(self.timings)
        object.__setattr__(self, "timings", types.MappingProxyType(timings))
        if isinstance(self.info, EstimateInfo) and self.diagnose is None:
            return
        self._settle_info(timings, dict(self.info))

    @classmethod
    def adopt(
        cls,
        T_ref_object: np.ndarray,
        method: str,
        residuals: np.ndarray,
        *,
        covariance: np.ndarray | None,
        info: dict[str, Any],
        iterations: int | None,
        timings: dict[str, float],
        diagnose: Callable[[], Any] | None,
    ) -> PoseEstimate:
        """The estimate of a back end that hands over what it made for it, frozen in place.

        The constructor copies the arrays and mappings it is given, whose owner may change them
        later. :func:`estimator.finish_estimate` hands over the residuals and covariance it made
        (float arrays nobody else holds) and its ``info`` and ``timings`` dicts: they are taken
        as they are and made read-only. The pose is copied (it can be the caller's ``initial``).
        """
        self = cls.__new__(cls)
        set_ = object.__setattr__
        set_(self, "T_ref_object", frozen_array(T_ref_object))
        set_(self, "method", method)
        set_(self, "residuals", _freeze(np.asarray(residuals, dtype=float)))
        set_(self, "covariance", None if covariance is None
             else _freeze(np.asarray(covariance, dtype=float)))
        set_(self, "iterations", iterations)
        set_(self, "timings", types.MappingProxyType(timings))
        set_(self, "diagnose", diagnose)
        self._settle_info(timings, info)
        return self

    def _settle_info(self, timings: dict[str, float], items: dict[str, Any]) -> None:
        """``info`` as an :class:`EstimateInfo` of ``items``, the typed fields and the diagnosis."""
        diagnose = None
        if self.diagnose is not None:
            run = self.diagnose

            def diagnose() -> Any:
                t0 = time.perf_counter()
                d = run()
                timings["diagnostics"] = time.perf_counter() - t0
                return d

        if self.iterations is not None:
            items = {"iterations": self.iterations,
                     "solve_time": timings.get("solve", 0.0) + timings.get("covariance", 0.0),
                     "timings": self.timings, **items}
        object.__setattr__(self, "info", EstimateInfo(items, diagnose))

    @property
    def diagnostics(self) -> Any:
        """The :class:`estimator.Diagnostics` of an optimised estimate, or ``None``.

        Computed on first access (for a method that gives none: ``None``).
        """
        return self.info.get("diagnostics")

    def __getstate__(self) -> dict[str, Any]:
        # The diagnosis is a closure: pickle its result instead.
        self.diagnostics  # noqa: B018
        state = dict(self.__dict__)
        state["diagnose"] = None
        state["timings"] = dict(self.timings)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        state["timings"] = types.MappingProxyType(state["timings"])
        self.__dict__.update(state)

    @property
    def chi2(self) -> np.ndarray:
        """``(N,) float``: per-grasp chi-square of the whitened residual (3 dof each)."""
        return np.sum(self.residuals**2, axis=1)

    @property
    def cost(self) -> float:
        """Half the total squared whitened residual (the least-squares cost)."""
        return 0.5 * float(np.sum(self.residuals**2))

    @property
    def position(self) -> np.ndarray:
        """``(3,) float``: estimated object origin in the reference frame, m."""
        return self.T_ref_object[:3, 3]

    @property
    def rotation(self) -> np.ndarray:
        """``(3, 3) float``: estimated object orientation in the reference frame."""
        return self.T_ref_object[:3, :3]
