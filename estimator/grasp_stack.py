"""The grasps of one estimate as stacked arrays; what depends only on the plan, cached by content.

Every estimate checks its grasps (:func:`estimator.geometry.check_observations`), then the closed
form, the optimisers and the residuals read the same per-grasp arrays. :class:`GraspStack`
stacks them once per call. What depends only on the *planned* geometry, ``T_object_grasp`` and
the sigmas, is a :class:`PlannedGeometry`, cached under the bytes of those numbers (never under
the identity of an object): the inverse jaw poses, the jaw axes, the whitening weights, the
information Jacobian at zero residual (observability), the planned jaw separations (the unit
check) and which checks the plan has passed (spanning at an angle threshold, full rank at a
rank tolerance). A plan executed trial after trial is looked up; a new plan costs one miss,
about as much as the checks did before. The measured poses are never cached.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from estimator import kernels
from estimator.conditioning import NORMAL_EQUATIONS_COND, scaled_condition
from estimator.plausibility import check_sigmas, separations
from estimator.types import GraspObservation, frozen_array

__all__ = [
    "EXACT_CHECKS",
    "GraspStack",
    "PlannedGeometry",
    "grasp_stack",
    "planned_geometry",
    "stack_measured",
]

#: Plans kept by :func:`planned_geometry` (the cache is cleared when full).
CACHE_SIZE = 1024


class PlannedGeometry:
    """What the planned jaw poses and the sigmas of a set of grasps determine (read-only).

    Attributes:
        n: Number of grasps.
        T_object_grasp: ``(n, 4, 4)`` planned jaw poses, object frame, m.
        T_grasp_object: ``(n, 4, 4)`` their inverses.
        R_grasp_object: ``(n, 3, 3)`` the rotations of ``T_grasp_object``.
        R_grasp_object_padded: ``(n, 4, 4)`` those rotations padded with zeros: ``T_ref_grasp @
            R_grasp_object_padded`` is the rough object rotations padded with zeros
            (:func:`estimator.symmetry.readings_agree`).
        sigma_rotation: ``(n,)`` tilt stds, rad.
        sigma_translation: ``(n,)`` offset stds, m.
        sqrt_information: ``(n, 3)`` whitening weights ``[1/sr, 1/sr, 1/st]``.
        information_jacobian: ``(3n, 6)`` whitened Jacobian at zero residual
            (:func:`estimator.observability.information_jacobian`, no prior).
        separation: ``(mean, largest)`` distance between two planned jaw centres, m.
        axes: The planned jaw axes ``T_object_grasp[k, :3, 1]`` as ``n`` lists of 3 floats.
        centres: The planned jaw centres ``T_object_grasp[k, :3, 3]``, ``n`` lists of 3 floats.
        weights: ``sqrt_information`` as ``n`` lists of 3 floats.
        w_rotation: ``1 / sigma_rotation_k^2`` per grasp (floats), 1/rad^2.
        w_translation: ``1 / sigma_translation_k^2`` per grasp (floats), 1/m^2.
        passed: The checks this plan has passed, e.g. ``("spanning", 1.0)`` or
            ``("full rank", 1e-9)``: a check that raises is never recorded, so it raises again.
        memo: Objects a back end derives from the plan alone, by name (e.g. GTSAM's noise
            models of the grasp factors).
    """

    __slots__ = (
        "R_grasp_object",
        "R_grasp_object_padded",
        "T_grasp_object",
        "T_object_grasp",
        "_well_conditioned",
        "axes",
        "centres",
        "information_jacobian",
        "memo",
        "n",
        "passed",
        "separation",
        "sigma_rotation",
        "sigma_translation",
        "sqrt_information",
        "w_rotation",
        "w_translation",
        "weights",
    )

    def __init__(self, observations: Sequence[GraspObservation]) -> None:
        n = len(observations)
        self.n = n
        self.T_object_grasp = frozen_array(
            [o.T_object_grasp for o in observations]).reshape(n, 4, 4)
        self.T_grasp_object = frozen_array(
            [o.T_grasp_object for o in observations]).reshape(n, 4, 4)
        self.R_grasp_object = frozen_array(self.T_grasp_object[:, :3, :3])
        padded = np.zeros((n, 4, 4))
        padded[:, :3, :3] = self.R_grasp_object
        self.R_grasp_object_padded = frozen_array(padded)
        self.sigma_rotation = frozen_array([o.sigma_rotation for o in observations])
        self.sigma_translation = frozen_array([o.sigma_translation for o in observations])
        self.sqrt_information = frozen_array(
            [o.sqrt_information for o in observations]).reshape(n, 3)
        self.information_jacobian = frozen_array(kernels.information_rows(
            self.sqrt_information, np.array([o.adjoint_grasp_object for o in observations])))
        self.axes = self.T_object_grasp[:, :3, 1].tolist()
        self.centres = self.T_object_grasp[:, :3, 3].tolist()
        self.separation = separations(self.centres)
        self.weights = self.sqrt_information.tolist()
        self.w_rotation = (1.0 / self.sigma_rotation**2).tolist()
        self.w_translation = (1.0 / self.sigma_translation**2).tolist()
        self.passed: set[tuple] = set()
        self.memo: dict[str, object] = {}
        self._well_conditioned: bool | None = None

    @property
    def well_conditioned(self) -> bool:
        """Whether the covariance may come from the normal equations (computed once).

        True when the column-scaled information Jacobian has a condition number below half of
        :data:`estimator.conditioning.NORMAL_EQUATIONS_COND`: the Jacobian at an estimate
        differs from this one by terms of the size of the residual rotations (1e-3).
        """
        if self._well_conditioned is None:
            self._well_conditioned = (self.n >= 3 and scaled_condition(self.information_jacobian)
                                      < 0.5 * NORMAL_EQUATIONS_COND)
        return self._well_conditioned


_PLANS: dict[tuple, PlannedGeometry] = {}

#: The compiled closed forms by number of grasps, once :mod:`estimator.closed_form` has one
#: (:class:`estimator.casadi_expressions.StackEvaluator` of
#: :func:`~estimator.casadi_expressions.exact_function`): its outputs include the numbers of the
#: unit and symmetry tests, so :func:`estimator.geometry.check_observations` runs them there and
#: keeps the closed form in :attr:`GraspStack.exact`. Empty until then (and without a C
#: compiler): the checks run in Python.
EXACT_CHECKS: dict[int, object] = {}


def _key(observations: Sequence[GraspObservation]) -> tuple:
    return tuple([(o.T_object_grasp.tobytes(), o.sigma_rotation, o.sigma_translation)
                  for o in observations])


def planned_geometry(observations: Sequence[GraspObservation]) -> PlannedGeometry:
    """The :class:`PlannedGeometry` of the grasps, from the cache when their plan was seen.

    The key is the content: the bytes of every ``T_object_grasp`` and the sigma values.

    Raises:
        InvalidObservationError: A sigma outside :data:`estimator.types.SIGMA_RANGE`
            (:func:`estimator.plausibility.check_sigmas`; a plan that fails is not cached).
    """
    key = _key(observations)
    plan = _PLANS.get(key)
    if plan is None:
        check_sigmas(observations)
        plan = PlannedGeometry(observations)
        if len(_PLANS) >= CACHE_SIZE:
            _PLANS.clear()
        _PLANS[key] = plan
    return plan


class GraspStack:
    """The grasps of one estimate: the plan's :class:`PlannedGeometry` and the measured poses.

    Attributes:
        plan: The :class:`PlannedGeometry`.
        T_ref_grasp: ``(n, 4, 4)`` measured jaw poses, reference frame, m (read-only).
        exact: The outputs of the compiled closed form
            (:func:`estimator.casadi_expressions.exact_function`) on these grasps if the checks
            evaluated it (:data:`EXACT_CHECKS`), else ``None``.
    """

    __slots__ = ("T_ref_grasp", "_rows", "exact", "plan")

    def __init__(self, plan: PlannedGeometry, T_ref_grasp: np.ndarray) -> None:
        self.plan = plan
        T_ref_grasp.setflags(write=False)
        self.T_ref_grasp = T_ref_grasp
        self._rows: list | None = None
        self.exact: list[np.ndarray] | None = None

    @property
    def rows(self) -> list:
        """``T_ref_grasp`` as nested lists ``[k][row][col]`` (for the scalar code), made once."""
        if self._rows is None:
            self._rows = self.T_ref_grasp.tolist()
        return self._rows


def stack_measured(observations: Sequence[GraspObservation]) -> np.ndarray:
    """``(n, 4, 4)`` fresh array of the measured jaw poses."""
    return np.array([o.T_ref_grasp for o in observations]).reshape(len(observations), 4, 4)


def grasp_stack(observations: Sequence[GraspObservation]) -> GraspStack:
    """The :class:`GraspStack` of the grasps: the one the check made, else a new one.

    Grasps that did not pass :func:`estimator.geometry.check_observations` get their plan from
    the cache if it is there, else an uncached one (no sigma check: this is not the check).
    """
    stack = getattr(observations, "stack", None)
    if stack is None:
        plan = _PLANS.get(_key(observations))
        if plan is None:
            plan = PlannedGeometry(observations)
        stack = GraspStack(plan, stack_measured(observations))
    return stack
