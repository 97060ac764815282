"""A factor graph over the raw per-arm readings of a carried-object handover sequence.

:func:`estimator.chain_handovers` brings every grasp into one static reference frame by
composing readings; the reading errors of earlier grasps and of the holding hand then enter
every later chained grasp, all six components of them, so the chained observations carry
correlated noise that the static-frame estimators (which assume independent noise on each
grasp's pinned components) do not model. This module keeps the readings apart instead.

Model. The world frame is the frame the arms' base poses ``T_world_base`` are given in. Grasp
``k`` (``0 .. N-1``, in execution order, made by arm ``a_k``) is measured at time ``t_k``. Its
unknowns are

* ``W_k``: the object pose in the world at ``t_k`` (``W_0`` is the returned ``T_ref_object``:
  the reference frame is the world at grasp 1, as for ``chain_handovers``);
* ``G_k``: the true conformed jaw pose of grasp ``k`` in the world.

The measurements, each with its own independent noise, are

* the grasp reading ``Z_k = T_base_grasp[k]``: ``Z_k = inv(T_world_base_true[a_k]) G_k exp(n)``,
  ``n ~ N(0, diag(s_r^2 I3, s_t^2 I3))`` (``reading_sigma_rotation``/``_translation``; body
  perturbation of the reading);
* the holder reading ``Y_k = T_base_holder[k]`` (``k > 0``) of the hand that made grasp ``k-1``
  and holds the object, rigidly, from ``t_{k-1}`` to ``t_k``: its jaw is then
  ``H_k = W_k inv(W_{k-1}) G_{k-1}`` (the object-in-jaw pose did not change), and
  ``Y_k = inv(T_world_base_true[a_{k-1}]) H_k exp(n')`` with ``n'`` distributed as ``n``;
* the conformance of grasp ``k``: the pinned components ``[omega_x, omega_z, v_y]`` of
  ``log(inv(W_k T_object_grasp[k]) G_k)`` are ``N(0, diag(s_rot^2, s_rot^2, s_trans^2))`` with the
  grasp's own ``sigma_rotation``/``sigma_translation`` (the shared model of
  :mod:`estimator.measurement`); the free components are unconstrained.

Why these variables. The reading ``Z_{k-1}`` tells both where grasp ``k-1`` is on the object
(its conformance factor) and where the carry starts. Writing the carry as a relative-motion
factor between ``W_{k-1}`` and ``W_k`` built from ``Z_{k-1}`` and ``Y_k`` would use ``Z_{k-1}``'s
noise twice. With the true jaw ``G_{k-1}`` a variable, ``Z_{k-1}`` enters once (its unary reading
factor), the conformance factor and the holder factor share the *variable* ``G_{k-1}``, and the
rigid attachment is exact: it is eliminated by writing the holder jaw as ``W_k inv(W_{k-1})
G_{k-1}``. Every factor then has independent noise, and the weighted least squares is the
maximum likelihood. Per trial: ``12N`` unknowns, ``6N + 6(N-1) + 3N`` residuals, so ``3N - 6``
redundant (as for a static object).

Optional bias of one arm ``b`` (``calibrate_handover_bias``): the believed base pose is off,
``T_world_base_true[b] = inv(T_bias) @ T_world_base[b]``, i.e. ``T_bias = T_world_base[b] @
inv(T_world_base_true[b])`` (world frame on both sides, the convention of
:mod:`estimator.calibration` with ``ref`` the world): every reading of arm ``b`` (grasp and
holder) brought to the world through the believed base is ``T_bias @ (true world pose) @
exp(n)``. One ``Pose3`` variable shared by all trials; the other arms' bases are the gauge
(trusted).

Every factor is a ``gtsam.CustomFactor`` composed of GTSAM's ``Pose3`` operations with their
Jacobians (chain rule written out); the noise models are GTSAM diagonal models. The rank of the
whitened Jacobian is checked at the solution before ``Marginals`` (which throws on a singular
system while LM returns quietly).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import gtsam
import numpy as np
from scipy import special

from estimator import se3
from estimator.calibration import CalibrationResult, assess_bias, check_calibration_options
from estimator.chaining import MeasuredGrasp, chain_handovers
from estimator.closed_form import exact_pose
from estimator.errors import (
    CalibrationError,
    ConvergenceError,
    InvalidObservationError,
    InvalidOptionError,
    check_number,
    named_solver_errors,
)
from estimator.geometry import check_observations
from estimator.gtsam_backend import lm_params
from estimator.handover_symmetry import resolve_handover_symmetry
from estimator.measurement import PINNED
from estimator.observability import RANK_TOL, observability, unobservable_error
from estimator.types import (
    DEFAULT_SIGMA_ROTATION,
    DEFAULT_SIGMA_TRANSLATION,
    SIGMA_RANGE,
    PoseEstimate,
)

__all__ = [
    "DEFAULT_READING_SIGMA_ROTATION",
    "DEFAULT_READING_SIGMA_TRANSLATION",
    "calibrate_handover_bias",
    "estimate_handover",
]

#: Default std of each rotation component of a base-frame jaw reading, rad (0.1 deg).
DEFAULT_READING_SIGMA_ROTATION = DEFAULT_SIGMA_ROTATION
#: Default std of each translation component of a base-frame jaw reading, m (0.2 mm).
DEFAULT_READING_SIGMA_TRANSLATION = DEFAULT_SIGMA_TRANSLATION

_PINNED = list(PINNED)
_BIAS_KEY = gtsam.symbol("b", 0)


def _object_key(trial: int, k: int) -> int:
    return gtsam.symbol("w", 1000 * trial + k)


def _jaw_key(trial: int, k: int) -> int:
    return gtsam.symbol("g", 1000 * trial + k)


def _jac() -> np.ndarray:
    return np.empty((6, 6), order="F")


class _ReadingError:
    """``log(inv(B G) M)``: a reading ``M`` (in the believed world) of the jaw ``G`` [, bias B]."""

    def __init__(self, T_world_reading: np.ndarray, biased: bool) -> None:
        self._M = gtsam.Pose3(T_world_reading)
        self._biased = biased

    def __call__(self, this: gtsam.CustomFactor, values: gtsam.Values, H: list | None):
        keys = this.keys()
        G = values.atPose3(keys[-1])
        if H is None:
            P = values.atPose3(keys[0]).compose(G) if self._biased else G
            return gtsam.Pose3.Logmap(P.between(self._M))
        if self._biased:
            HB, HG = _jac(), _jac()
            P = values.atPose3(keys[0]).compose(G, HB, HG)
        else:
            P, HG = G, np.eye(6)
        HP, HL = _jac(), _jac()
        e = gtsam.Pose3.Logmap(P.between(self._M, HP, None), HL)
        D = HL @ HP
        if self._biased:
            H[0] = D @ HB
        H[-1] = D @ HG
        return e


class _HolderError:
    """``log(inv(B W_k inv(W_{k-1}) G_{k-1}) M)``: the holding hand's reading at grasp ``k``.

    Keys ``[W_{k-1}, W_k, G_{k-1}]`` (then the bias).
    """

    def __init__(self, T_world_reading: np.ndarray, biased: bool) -> None:
        self._M = gtsam.Pose3(T_world_reading)
        self._biased = biased

    def __call__(self, this: gtsam.CustomFactor, values: gtsam.Values, H: list | None):
        keys = this.keys()
        W0, W1, G = (values.atPose3(k) for k in keys[:3])
        if H is None:
            P = W1.compose(W0.inverse()).compose(G)
            if self._biased:
                P = values.atPose3(keys[3]).compose(P)
            return gtsam.Pose3.Logmap(P.between(self._M))
        Hi, Ha, Hb, Hc, Hd = _jac(), _jac(), _jac(), _jac(), _jac()
        Q = W1.compose(W0.inverse(Hi), Ha, Hb).compose(G, Hc, Hd)
        if self._biased:
            HB, HQ = _jac(), _jac()
            P = values.atPose3(keys[3]).compose(Q, HB, HQ)
        else:
            P, HQ = Q, np.eye(6)
        HP, HL = _jac(), _jac()
        e = gtsam.Pose3.Logmap(P.between(self._M, HP, None), HL)
        D = HL @ HP
        DQ = D @ HQ
        H[0] = DQ @ Hc @ Hb @ Hi
        H[1] = DQ @ Hc @ Ha
        H[2] = DQ @ Hd
        if self._biased:
            H[3] = D @ HB
        return e


class _ConformanceError:
    """Pinned part of ``log(inv(W T_object_grasp) G)``, keys ``[W, G]`` (unwhitened)."""

    def __init__(self, T_object_grasp: np.ndarray) -> None:
        self._T_og = gtsam.Pose3(T_object_grasp)

    def __call__(self, this: gtsam.CustomFactor, values: gtsam.Values, H: list | None):
        keys = this.keys()
        W, G = values.atPose3(keys[0]), values.atPose3(keys[1])
        if H is None:
            return gtsam.Pose3.Logmap(W.compose(self._T_og).between(G))[_PINNED]
        HW, HP, HG, HL = _jac(), _jac(), _jac(), _jac()
        P = W.compose(self._T_og, HW, None)
        e = gtsam.Pose3.Logmap(P.between(G, HP, HG), HL)
        H[0] = (HL @ HP @ HW)[_PINNED]
        H[1] = (HL @ HG)[_PINNED]
        return e[_PINNED]


def _positive(value: object, name: str) -> float:
    ok = isinstance(value, int | float | np.floating | np.integer) and not isinstance(value, bool)
    if not ok or not math.isfinite(value) or value <= 0:
        raise InvalidOptionError(f"{name} must be a positive finite number, got {value!r}")
    # Issue 11: the range of GraspObservation's sigmas (SIGMA_RANGE), same reasons.
    low, high = SIGMA_RANGE["sigma_translation" if "translation" in name else "sigma_rotation"]
    if not low <= value <= high:
        raise InvalidOptionError(f"{name}={value!r} is outside the supported range "
                                 f"[{low:g}, {high:g}]")
    return float(value)


@dataclass(frozen=True)
class _TrialGraph:
    """One trial's factors, start values and factor labels (``"reading[k]"``, ...)."""

    graph: gtsam.NonlinearFactorGraph
    values: gtsam.Values
    labels: tuple[str, ...]
    n_grasps: int
    turned: tuple[str, ...] = ()


def _bases(T_world_base: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    if not isinstance(T_world_base, Mapping):
        raise InvalidObservationError(
            f"T_world_base must map arm names to (4, 4) base poses, got {T_world_base!r}"
        )
    return {name: se3.validate_pose(T, f"T_world_base[{name!r}]")
            for name, T in T_world_base.items()}


def _trial_graph(
    trial: Sequence[MeasuredGrasp],
    bases: Mapping[str, np.ndarray],
    index: int,
    reading_sigmas: np.ndarray,
    bias_arm: str | None,
    T_bias0: np.ndarray,
    initial: np.ndarray | None,
) -> _TrialGraph:
    """Factors and start values of one trial (keys offset by ``index``).

    The start: :func:`chain_handovers` through the bases corrected by ``T_bias0``, the exact
    closed form (or ``initial``) for ``W_0``, the corrected readings for the jaws and the chained
    motion for the later object poses.
    """
    trial = list(trial)
    for k, g in enumerate(trial):
        if not isinstance(g, MeasuredGrasp):
            raise InvalidObservationError(
                f"grasps[{k}] must be a MeasuredGrasp, got {type(g).__name__}: {g!r}"
            )
    if len(trial) < 3:
        raise InvalidObservationError(
            f"a handover trial needs at least 3 grasps to pin the pose, got {len(trial)}"
        )
    corrected = dict(bases)
    if bias_arm is not None:
        corrected[bias_arm] = se3.inverse(T_bias0) @ bases[bias_arm]
    obs = chain_handovers(trial, corrected)  # validates poses, holders and arm names
    # The factors use the raw readings: turn back the ones reported turned, as the chain did.
    trial, turned = resolve_handover_symmetry(trial, corrected)
    # The numpy closed form, not the CasADi one: the calibration's LM stops on a relative
    # decrease of 1e-14, which the last bits of its start decide on near-noise-free data.
    X0 = exact_pose(check_observations(obs), compiled=False) if initial is None else (
        se3.validate_pose(initial, "initial"))

    reading_noise = gtsam.noiseModel.Diagonal.Sigmas(reading_sigmas)
    graph, values, labels = gtsam.NonlinearFactorGraph(), gtsam.Values(), []
    for k, (g, o) in enumerate(zip(trial, obs, strict=True)):
        w_key, g_key = _object_key(index, k), _jaw_key(index, k)
        G0 = corrected[g.arm] @ g.T_base_grasp
        values.insert(g_key, gtsam.Pose3(G0))
        # W_k = C_k W_0 with C_k = G_k inv(T_ref_grasp[k]) the chained world motion.
        values.insert(w_key, gtsam.Pose3(G0 @ o.T_grasp_ref @ X0))
        biased = g.arm == bias_arm
        graph.add(gtsam.CustomFactor(
            reading_noise, [_BIAS_KEY, g_key] if biased else [g_key],
            _ReadingError(bases[g.arm] @ g.T_base_grasp, biased)))
        labels.append(f"reading[{k}]")
        pinned = gtsam.noiseModel.Diagonal.Sigmas(
            np.array([g.sigma_rotation, g.sigma_rotation, g.sigma_translation]))
        graph.add(gtsam.CustomFactor(pinned, [w_key, g_key], _ConformanceError(g.T_object_grasp)))
        labels.append(f"grasp[{k}]")
        if k > 0:
            holder = trial[k - 1].arm
            biased = holder == bias_arm
            keys = [_object_key(index, k - 1), w_key, _jaw_key(index, k - 1)]
            graph.add(gtsam.CustomFactor(
                reading_noise, [*keys, _BIAS_KEY] if biased else keys,
                _HolderError(bases[holder] @ g.T_base_holder, biased)))
            labels.append(f"holder[{k}]")
    return _TrialGraph(graph, values, tuple(labels), len(trial), turned)


def _optimise(
    graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, max_iterations: int
) -> tuple[gtsam.Values, int]:
    optimizer = gtsam.LevenbergMarquardtOptimizer(
        graph, values, lm_params(max_iterations, relative_tol=1e-14))
    result = optimizer.optimize()
    iterations = int(optimizer.iterations())
    if iterations >= max_iterations:
        raise ConvergenceError(
            f"Levenberg-Marquardt reached max_iterations={max_iterations} with cost "
            f"{optimizer.error():.6g}; raise max_iterations or give a better initial pose"
        )
    return result, iterations


def _whitened_jacobian(
    graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, ordering: Sequence[int]
) -> tuple[np.ndarray, np.ndarray]:
    """Dense whitened ``(m, 6 len(ordering))`` Jacobian and residual ``r`` (cost ``|r|^2/2``)."""
    col = {key: 6 * i for i, key in enumerate(ordering)}
    rows_A, rows_r = [], []
    for i in range(graph.size()):
        factor = graph.at(i)
        A, b = factor.linearize(values).jacobian()
        block = np.zeros((A.shape[0], 6 * len(ordering)))
        for j, key in enumerate(factor.keys()):
            block[:, col[key]:col[key] + 6] = A[:, 6 * j:6 * j + 6]
        rows_A.append(block)
        rows_r.append(-b)
    return np.vstack(rows_A), np.concatenate(rows_r)


def _chi2(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, labels: Sequence[str]):
    return {label: 2.0 * graph.at(i).error(values) for i, label in enumerate(labels)}


def _conformance_residuals(tg: _TrialGraph, values: gtsam.Values) -> np.ndarray:
    """``(N, 3)`` whitened pinned residuals of the trial's grasps at ``values``."""
    out = [tg.graph.at(i).whitenedError(values)
           for i, label in enumerate(tg.labels) if label.startswith("grasp[")]
    return np.array(out)


def _check_solver_options(max_iterations: object, rank_tol: object) -> None:
    # Issue 11: checked before GTSAM sees them (a float max_iterations was a TypeError there).
    check_number("max_iterations", max_iterations, low=1, integer=True, low_open=False)
    check_number("rank_tol", rank_tol, low=0.0, high=1.0)


def _reading_sigmas(sigma_translation: object, sigma_rotation: object) -> np.ndarray:
    st = _positive(sigma_translation, "reading_sigma_translation")
    sr = _positive(sigma_rotation, "reading_sigma_rotation")
    return np.array([sr, sr, sr, st, st, st])


@named_solver_errors
def estimate_handover(
    trial: Sequence[MeasuredGrasp],
    T_world_base: Mapping[str, np.ndarray],
    *,
    reading_sigma_translation: float = DEFAULT_READING_SIGMA_TRANSLATION,
    reading_sigma_rotation: float = DEFAULT_READING_SIGMA_ROTATION,
    initial: np.ndarray | None = None,
    max_iterations: int = 100,
    rank_tol: float = RANK_TOL,
) -> PoseEstimate:
    """Maximum-likelihood object pose of a carried-object handover from the raw readings.

    The graph of the module docstring, without bias: every base pose is trusted.

    Args:
        trial: The grasps in execution order (>= 3); grasp ``k > 0`` needs ``T_base_holder``.
        T_world_base: ``(4, 4)`` pose of each arm's base in the world frame, metres, by arm name.
        reading_sigma_translation: Std of each translation component of every base-frame jaw
            reading (grasp and holder), m.
        reading_sigma_rotation: Std of each rotation component of every reading, rad.
        initial: ``(4, 4)`` start for the object pose at grasp 1 in the world, metres; default
            the exact closed form on the chained observations.
        max_iterations: LM iteration limit.
        rank_tol: Relative singular value of the whitened Jacobian of ``W_0`` (the other
            variables eliminated) below which a direction counts as unobservable.

    Returns:
        ``method="handover_graph"``: ``T_ref_object`` is the object pose in the world at grasp 1
        (``W_0``); ``covariance`` its ``(6, 6)`` marginal of the body ``[omega, v]`` (rad, m);
        ``residuals`` the ``(N, 3)`` whitened conformance residuals. ``info``: ``"iterations"``,
        ``"cost"``, ``"chi2"`` (per factor, by label ``"reading[k]"``, ``"holder[k]"``,
        ``"grasp[k]"``), ``"total_chi2"``, ``"total_dof"`` (``3N - 6``), ``"total_p_value"``,
        ``"T_world_objects"`` (``(N, 4, 4)``, ``W_k``), ``"singular_values"`` (``(6,)`` of that
        reduced Jacobian, descending), ``"turned_readings"`` (the readings reported turned
        180 deg about their approach axis and turned back,
        :func:`estimator.handover_symmetry.resolve_handover_symmetry`) and
        ``"solve_time"`` (s).

    Raises:
        InvalidObservationError: Not a ``MeasuredGrasp``, fewer than 3 grasps, a missing holder
            reading, an arm without a base pose (named by grasp index and field).
        InvalidPoseError: A malformed pose.
        InvalidOptionError: A non-positive reading sigma.
        DegenerateGraspsError: Without ``initial``, the closed-form start fails (parallel or
            non-spanning jaw axes).
        UnobservableError: The grasps do not pin the object pose (directions named).
        ConvergenceError: LM hit ``max_iterations``.
    """
    t0 = time.perf_counter()
    sigmas = _reading_sigmas(reading_sigma_translation, reading_sigma_rotation)
    _check_solver_options(max_iterations, rank_tol)
    tg = _trial_graph(trial, _bases(T_world_base), 0, sigmas, None, np.eye(4), initial)
    values, iterations = _optimise(tg.graph, tg.values, max_iterations)
    ordering = [k for j in range(tg.n_grasps) for k in (_object_key(0, j), _jaw_key(0, j))]
    J, r = _whitened_jacobian(tg.graph, values, ordering)
    # Every jaw has its reading and every later W_k its holder reading, so only W_0 can be
    # unpinned: judge it on its columns with the other variables eliminated (Schur complement).
    J0, J_rest = J[:, :6], J[:, 6:]
    J_red = J0 - J_rest @ np.linalg.lstsq(J_rest, J0, rcond=None)[0]
    s, rank, null = observability(J_red, rank_tol)
    if rank < 6:
        raise unobservable_error(
            f"the {tg.n_grasps} grasps do not pin the object pose at grasp 1", s, null,
            "add a grasp whose jaw axis breaks the degeneracy")
    covariance = gtsam.Marginals(tg.graph, values).marginalCovariance(_object_key(0, 0))
    total = float(r @ r)
    dof = 3 * tg.n_grasps - 6
    info = {
        "iterations": iterations,
        "cost": 0.5 * total,
        "chi2": _chi2(tg.graph, values, tg.labels),
        "total_chi2": total,
        "total_dof": dof,
        "total_p_value": float(special.chdtrc(dof, total)) if dof > 0 else 1.0,
        "T_world_objects": np.array(
            [values.atPose3(_object_key(0, k)).matrix() for k in range(tg.n_grasps)]),
        "singular_values": s,
        "turned_readings": tg.turned,
        "solve_time": time.perf_counter() - t0,
    }
    return PoseEstimate(values.atPose3(_object_key(0, 0)).matrix(), "handover_graph",
                        _conformance_residuals(tg, values), covariance=covariance, info=info)


@named_solver_errors
def calibrate_handover_bias(
    trials: Sequence[Sequence[MeasuredGrasp]],
    T_world_base: Mapping[str, np.ndarray],
    *,
    arm: str = "b",
    reading_sigma_translation: float = DEFAULT_READING_SIGMA_TRANSLATION,
    reading_sigma_rotation: float = DEFAULT_READING_SIGMA_ROTATION,
    initial: np.ndarray | None = None,
    rtol: float = 1e-6,
    max_std_rotation: float | None = math.radians(0.25),
    max_std_translation: float | None = 5e-4,
    on_unobservable: Literal["raise", "flag"] = "raise",
    max_iterations: int = 100,
) -> CalibrationResult:
    """Estimate one arm's base-pose bias from carried-object handover trials (raw readings).

    All trials in one graph (module docstring) with one shared bias variable. Observability of
    the bias is judged as in :func:`estimator.calibrate_arm_bias`: its whitened Jacobian
    columns reduced by every other variable (Schur complement), column-scaled, against
    ``rtol``; then the marginal stds against ``max_std_rotation``/``max_std_translation``.

    Args:
        trials: Per trial, its grasps in execution order (as for :func:`estimate_handover`).
        T_world_base: Believed ``(4, 4)`` base pose of each arm in the world, metres.
        arm: The biased arm; every other arm's base is trusted (the gauge).
        reading_sigma_translation: Std of each translation component of every reading, m.
        reading_sigma_rotation: Std of each rotation component of every reading, rad.
        initial: ``(4, 4)`` initial bias (default identity).
        rtol: Relative singular value marking a structurally unobservable direction.
        max_std_rotation: Marginal std (rad) above which a direction is poorly determined.
        max_std_translation: Same for translation, m.
        on_unobservable: ``"raise"`` :class:`estimator.UnobservableBiasError` or ``"flag"``.
        max_iterations: LM iteration limit.

    Returns:
        A :class:`estimator.CalibrationResult`: ``T_bias`` in the world frame
        (``T_world_base_true[arm] = inv(T_bias) @ T_world_base[arm]``), its covariance,
        ``T_ref_objects`` the object pose in the world at grasp 1 of each trial, ``residuals``
        the whitened conformance residuals per trial, ``total_chi2`` over every factor with
        ``sum(3 N_t - 6) - 6`` dof.

    Raises:
        CalibrationError: No trials, no reading of ``arm``, an arm without a base pose, or a bad
            option.
        UnobservableBiasError: Some bias direction is not pinned (``on_unobservable="raise"``).
        InvalidObservationError, InvalidPoseError, InvalidOptionError: As
            :func:`estimate_handover`.
    """
    sigmas = _reading_sigmas(reading_sigma_translation, reading_sigma_rotation)
    check_calibration_options(rtol, max_std_rotation, max_std_translation, None,
                               max_iterations, has_p_value=False)
    bases = _bases(T_world_base)
    trials = [list(t) for t in trials]
    if not trials:
        raise CalibrationError("calibrate_handover_bias needs at least one trial, got none")
    if not isinstance(arm, str) or arm not in bases:
        raise CalibrationError(f"arm {arm!r} has no base pose; known arms: {sorted(bases)}")
    if not any(isinstance(g, MeasuredGrasp) and g.arm == arm for t in trials for g in t):
        raise CalibrationError(f"no grasp of arm {arm!r} in any trial")
    if not isinstance(on_unobservable, str) or on_unobservable not in ("raise", "flag"):
        raise CalibrationError(
            f"on_unobservable must be 'raise' or 'flag', got {on_unobservable!r}")
    B0 = np.eye(4) if initial is None else se3.validate_pose(initial, "initial")

    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    values.insert(_BIAS_KEY, gtsam.Pose3(B0))
    trial_graphs = []
    for t, trial in enumerate(trials):
        tg = _trial_graph(trial, bases, t, sigmas, arm, B0, None)
        graph.push_back(tg.graph)
        values.insert(tg.values)
        trial_graphs.append(tg)
    # A 100 m / 100 rad prior keeps LM's systems definite in unobservable directions without
    # biasing the observable ones (information 1e-4 against ~1e6 per reading).
    solve_graph = gtsam.NonlinearFactorGraph(graph)
    solve_graph.add(gtsam.PriorFactorPose3(
        _BIAS_KEY, gtsam.Pose3(B0), gtsam.noiseModel.Isotropic.Sigma(6, 100.0)))
    solution, iterations = _optimise(solve_graph, values, max_iterations)

    others = [k for t, tg in enumerate(trial_graphs) for j in range(tg.n_grasps)
              for k in (_object_key(t, j), _jaw_key(t, j))]
    J, r = _whitened_jacobian(graph, solution, [*others, _BIAS_KEY])
    B = solution.atPose3(_BIAS_KEY).matrix()
    dof = sum(3 * tg.n_grasps - 6 for tg in trial_graphs) - 6
    return assess_bias(
        J[:, :-6], J[:, -6:], B, arm,
        lambda: gtsam.Marginals(solve_graph, solution).marginalCovariance(_BIAS_KEY),
        rtol=rtol, max_std_rotation=max_std_rotation, max_std_translation=max_std_translation,
        on_unobservable=on_unobservable,
        T_ref_objects=np.array([solution.atPose3(_object_key(t, 0)).matrix()
                                for t in range(len(trials))]),
        residuals=tuple(_conformance_residuals(tg, solution) for tg in trial_graphs),
        iterations=iterations, total_chi2=float(r @ r), total_dof=dof,
    )
