"""Can a set of grasps pin a pose? Checks on the planned jaw axes, with precise diagnostics."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from estimator.errors import DegenerateGraspsError, InvalidObservationError, check_number
from estimator.grasp_stack import EXACT_CHECKS, GraspStack, planned_geometry, stack_measured
from estimator.plausibility import check_separations, maybe_implausible, separations
from estimator.symmetry import maybe_turned, readings_agree, resolve_symmetry
from estimator.types import GraspObservation

__all__ = [
    "axis_angle_deg",
    "check_observations",
    "check_spanning",
    "check_trials",
    "spanning_margin_deg",
]

#: Default smallest angle (deg) between two jaw axes, and of any axis out of the plane of the
#: others, below which a set of grasps is rejected as degenerate.
MIN_AXIS_ANGLE_DEG = 1.0


def axis_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between two axes with the sign ignored, degrees in ``[0, 90]``."""
    c = abs(float(np.dot(a, b))) / (np.linalg.norm(a) * np.linalg.norm(b))
    return math.degrees(math.acos(min(1.0, c)))


class _CheckedObservations(list):
    """The list :func:`check_observations` returns: passing it again skips the checks.

    Every estimate checks its input twice (:func:`estimator.estimate`, then the back end); the
    list is the one made here, so it has not changed since. ``stack`` is its
    :class:`estimator.grasp_stack.GraspStack`, the arrays every method then reads.
    """

    stack: GraspStack | None = None


def check_observations(observations: object) -> list[GraspObservation]:
    """``observations`` as a list, checked, with turned jaw readings turned back.

    Raises if an item is not a :class:`GraspObservation`. A reading reported 180 deg about its
    approach axis (the same physical grasp) is replaced by the one the plan meant
    (:func:`estimator.symmetry.resolve_symmetry`), so that every method sees the same grasps.
    The checks run on the grasps stacked once (:mod:`estimator.grasp_stack`); what depends on
    the plan alone is computed once per plan.

    Raises:
        InvalidObservationError: If an item is not a :class:`GraspObservation`, or a sigma is
            outside :data:`estimator.types.SIGMA_RANGE`.
        ImplausibleUnitsError: If the plan and the measurements cannot both be in metres
            (:func:`estimator.plausibility.check_units`).
    """
    if type(observations) is _CheckedObservations:
        return observations
    if isinstance(observations, GraspObservation):
        raise InvalidObservationError(
            "expected a sequence of GraspObservation, got a single GraspObservation"
        )
    try:
        obs = list(observations)  # type: ignore[call-overload]
    except TypeError as exc:
        raise InvalidObservationError(
            f"expected a sequence of GraspObservation, got {type(observations).__name__}"
        ) from exc
    for k, o in enumerate(obs):
        if type(o) is not GraspObservation and not isinstance(o, GraspObservation):
            raise InvalidObservationError(
                f"observations[{k}] is a {type(o).__name__}, not a GraspObservation"
            )
    plan = planned_geometry(obs)  # the sigma check, on a plan not seen before
    T_rg = stack_measured(obs)
    exact = None
    if len(obs) >= 2:
        # estimator.plausibility.check_units and the agreement test of resolve_symmetry on the
        # stacked arrays; only a set with a turned reading takes the full resolution. Once the
        # closed form is compiled, its call computes both tests' numbers (and the closed form,
        # kept for the estimate); an agreement near the threshold is decided by the test itself.
        evaluator = EXACT_CHECKS.get(len(obs))
        if evaluator is not None:
            exact = evaluator.evaluate(plan, T_rg)
            sep = exact[3]
            check_separations(plan.separation, (float(sep[0]), float(sep[1])))
            if not exact[4][0] > -1e-12 + 1e-9:  # NaN too
                exact = None  # near the threshold: readings_agree decides
        else:
            check_separations(plan.separation, separations(T_rg[:, :3, 3]))
        if exact is None and not readings_agree(T_rg, plan.R_grasp_object_padded):
            obs = resolve_symmetry(obs)[0]
            T_rg = stack_measured(obs)
    out = _CheckedObservations(obs)
    out.stack = GraspStack(plan, T_rg)
    out.stack.exact = exact
    return out


def check_trials(trials: Sequence[object]) -> list[list[GraspObservation]]:
    """:func:`check_observations` of many trials, the stacked checks run on all trials at once.

    Trials that share a plan (the Monte Carlo case) have their measured poses stacked in one
    array and the unit and symmetry tests run on all of them together
    (:func:`estimator.plausibility.maybe_implausible`, :func:`estimator.symmetry.maybe_turned`);
    a trial they flag takes the single-trial checks, which decide and name the error.

    Raises:
        As :func:`check_observations`, for the first trial that fails a check (the sigma
        and type checks in trial order, then the unit checks).
    """
    checked = CheckedTrials.of(trials)
    out: list = [None] * len(trials)
    for b, obs in checked.single.items():
        out[b] = obs
    for plan, index, lists, T_rg in checked.groups:
        for i, (b, obs) in enumerate(zip(index, lists, strict=True)):
            if out[b] is None:
                out[b] = _CheckedObservations(obs)
                out[b].stack = GraspStack(plan, T_rg[i])
    return out


class CheckedTrials:
    """Many trials after the checks of :func:`check_trials`, as stacked arrays per plan.

    What :mod:`estimator.batch` reads: the measured poses of the trials that share a plan in
    one array, with no per-trial objects for the trials that passed the stacked tests.

    Attributes:
        groups: Per distinct plan ``(plan, trial indices, trials, T_ref_grasp (b, n, 4, 4))``,
            in order of first appearance; the rows of a trial in ``single`` are its checked
            (for a turned reading: resolved) measurements.
        single: The trials that took :func:`check_observations`, by index: the checked lists.
    """

    __slots__ = ("groups", "single")

    def __init__(self, groups: list, single: dict) -> None:
        self.groups = groups
        self.single = single

    @classmethod
    def of(cls, trials: Sequence[object]) -> CheckedTrials:
        """Check ``trials`` (:func:`check_trials`' checks and errors)."""
        single: dict[int, list[GraspObservation]] = {}
        groups: dict[int, tuple] = {}
        for b, t in enumerate(trials):
            if type(t) is _CheckedObservations:
                obs = single[b] = t  # checked before; its plan's group still stacks it
                plan = t.stack.plan if t.stack is not None else planned_geometry(t)
            else:
                if isinstance(t, GraspObservation):
                    check_observations(t)  # raises the named error
                try:
                    obs = list(t)  # type: ignore[call-overload]
                except TypeError:
                    check_observations(t)  # raises the named error
                for o in obs:
                    if type(o) is not GraspObservation and not isinstance(o, GraspObservation):
                        check_observations(obs)  # raises the named error
                plan = planned_geometry(obs)
            group = groups.get(id(plan))
            if group is None:
                group = groups[id(plan)] = (plan, [], [])
            group[1].append(b)
            group[2].append(obs)
        out = []
        for plan, index, lists in groups.values():
            n = plan.n
            T_rg = np.array([[o.T_ref_grasp for o in obs] for obs in lists]).reshape(
                len(lists), n, 4, 4)
            units = maybe_implausible(plan.separation, T_rg[:, :, :3, 3])
            turned = maybe_turned(T_rg[:, :, :3, :3], plan.R_grasp_object) if n >= 2 else units
            for i in np.flatnonzero(units | turned).tolist():
                obs = single[index[i]] = check_observations(lists[i])  # decides, names the error
                T_rg[i] = obs.stack.T_ref_grasp
            T_rg.setflags(write=False)
            out.append((plan, index, lists, T_rg))
        return cls(out, single)


def _clearly_spanning(axes: np.ndarray, min_angle_deg: float) -> bool:
    """A sufficient test, in scalar arithmetic, that three axes pass :func:`check_spanning`.

    Pairs: every ``|cos|`` below ``cos(min_angle)``. Plane: the sine of axis ``k`` out of the
    plane of the other two is ``|det| / (|a_i x a_j| |a_k|) >= |det| / (|a_i| |a_j| |a_k|)``.
    Anything near a threshold (or failing) returns ``False`` and gets the exact test with its
    message.
    """
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = axes.tolist()
    gaa = a0 * a0 + a1 * a1 + a2 * a2
    gbb = b0 * b0 + b1 * b1 + b2 * b2
    gcc = c0 * c0 + c1 * c1 + c2 * c2
    cos_max = math.cos(math.radians(min_angle_deg)) - 1e-9
    for gij, gi, gj in ((a0 * b0 + a1 * b1 + a2 * b2, gaa, gbb),
                        (a0 * c0 + a1 * c1 + a2 * c2, gaa, gcc),
                        (b0 * c0 + b1 * c1 + b2 * c2, gbb, gcc)):
        if abs(gij) > cos_max * math.sqrt(gi * gj):
            return False
    det = a0 * (b1 * c2 - b2 * c1) - a1 * (b0 * c2 - b2 * c0) + a2 * (b0 * c1 - b1 * c0)
    sine = abs(det) / math.sqrt(gaa * gbb * gcc)
    return sine > math.sin(math.radians(min_angle_deg) + 1e-9)


#: Above this many axes, :func:`spanning_margin_deg` uses the best-fit plane (O(N) memory).
_EXACT_MARGIN_MAX = 60


def spanning_margin_deg(axes: np.ndarray) -> float:
    """How far the axes are from lying in one plane, degrees: the spanning margin.

    The largest, over triples ``(i, j, k)``, of ``min(angle(a_i, a_j), angle of a_k out of the
    plane of a_i, a_j)``. It is zero for coplanar axes and, for three axes, the smaller of the
    closest pair's angle and the out-of-plane angle of the third: two axes 2 deg apart beside an
    orthogonal third give 2 deg (the largest out-of-plane angle from a best-fit plane would give
    1 deg and reject them at a 1 deg threshold). Above 60 axes: the largest out-of-plane angle
    from the best-fit plane.

    Args:
        axes: ``(N, 3)`` jaw axes (any norms, signs ignored).
    """
    a = np.asarray(axes, dtype=float)
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    if len(a) > _EXACT_MARGIN_MAX:
        normal = np.linalg.svd(a)[2][-1]
        return float(np.degrees(np.arcsin(np.clip(np.max(np.abs(a @ normal)), 0.0, 1.0))))
    c = np.cross(a[:, None, :], a[None, :, :])
    s_pair = np.linalg.norm(c, axis=-1)
    n = c / np.where(s_pair > 0, s_pair, 1.0)[..., None]
    s_out = np.abs(n @ a.T)  # (i, j, k): sine of a_k out of the plane of a_i, a_j
    margin = np.minimum(s_pair[..., None], s_out)
    return float(np.degrees(np.arcsin(np.clip(np.max(margin), 0.0, 1.0))))


def check_spanning(
    observations: Sequence[GraspObservation],
    *,
    min_angle_deg: float = MIN_AXIS_ANGLE_DEG,
    min_count: int = 3,
) -> None:
    """Raise unless the planned jaw axes of the grasps span 3-D.

    Args:
        observations: The grasps; their object-frame jaw axes are checked.
        min_angle_deg: Smallest acceptable angle between two axes of a triplet, and of the
            best axis out of the plane of two others at least this far apart, degrees: axes
            2 deg apart pass a 1 deg threshold (:func:`spanning_margin_deg`).
        min_count: Smallest number of grasps accepted.

    Raises:
        DegenerateGraspsError: Too few grasps; for three grasps, two axes closer than
            ``min_angle_deg`` (naming the pair and the angle); in general, a spanning margin
            below ``min_angle_deg`` (naming the best-fit plane's normal and the margin).
    """
    check_number("min_angle_deg", min_angle_deg, low=0.0, high=90.0)
    n = len(observations)
    if n < min_count:
        raise DegenerateGraspsError(
            f"{n} grasp(s) given: at least {min_count} with non-parallel jaw axes are needed "
            "to pin all six pose coordinates (each grasp pins 3)"
        )
    stack = getattr(observations, "stack", None)
    passed = ("spanning", float(min_angle_deg), min_count)
    if stack is not None and passed in stack.plan.passed:
        return  # the planned axes passed this test before
    axes = np.array([o.axis_object for o in observations])
    if n == 3 and _clearly_spanning(axes, min_angle_deg):
        if stack is not None:
            stack.plan.passed.add(passed)
        return
    if n == 3:
        # axis_angle_deg of every pair at once (this check runs before every estimate).
        norms = np.linalg.norm(axes, axis=1)
        cos = np.abs(axes @ axes.T) / np.outer(norms, norms)
        for i, j in itertools.combinations(range(3), 2):
            angle = math.degrees(math.acos(min(1.0, float(cos[i, j]))))
            if angle < min_angle_deg:
                raise DegenerateGraspsError(
                    f"jaw axes of grasps {i} and {j} are parallel: {angle:.4g} deg apart "
                    f"(< {min_angle_deg} deg), axes {axes[i].round(6).tolist()} and "
                    f"{axes[j].round(6).tolist()} in the object frame"
                )
    _, _, Vt = np.linalg.svd(axes)
    normal = Vt[-1]
    worst = spanning_margin_deg(axes)
    if worst < min_angle_deg:
        raise DegenerateGraspsError(
            f"jaw axes of grasps {list(range(n))} do not span 3-D: no axis is more than "
            f"{worst:.4g} deg (< {min_angle_deg} deg) out of the plane of two others (the "
            f"spanning margin); best-fit plane normal to {normal.round(6).tolist()} "
            "(object frame): translation along that normal is not observable"
        )
    if stack is not None:
        stack.plan.passed.add(passed)
