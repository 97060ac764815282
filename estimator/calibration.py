"""Multi-trial calibration of one arm's fixed pose bias from regrasp observations.

Convention. The reference frame ``ref`` is the frame of the unbiased arm (arm ``a``'s base,
say). The biased arm reports its jaw poses through a believed base pose ``T_ref_base_hat``
while the true one is ``T_ref_base``; every jaw pose it reports is therefore

    T_ref_grasp_measured = T_bias @ T_ref_grasp_true,   T_bias = T_ref_base_hat @ inv(T_ref_base),

a left (reference-frame) transform, the same for every grasp of that arm in every trial. The
corrected base pose is ``T_ref_base = inv(T_bias) @ T_ref_base_hat``. Note that ``T_bias``'s
rotation is about the origin of ``ref``: a small rotation there moves jaws in the workspace by
``omega x p``, so the translation part is correlated with the rotation part whenever the grasps
are far from the origin.

What the data pins (the physics). Within one trial the object pose is unknown (6 dof) and each
grasp pins 3 of its coordinates. For a paper triplet ``a, b, a`` the position is exactly
determined by the three jaw offsets, so *any* translation of arm ``b`` is absorbed into the
object position: the translation of the bias is never observable from triplets, however many
trials. The tilts are over-determined (6 for 3 rotations): each trial pins the bias rotation
perpendicular to arm ``b``'s jaw axis (in ``ref``), so the rotation becomes observable once
arm ``b``'s jaw axes point in different ref-frame directions over the trials. With a fourth grasp
(``a, b, a, b``) the offsets are redundant by one and each trial pins one translation
direction; varying the object's orientation in ``ref`` (rotate the whole triplet, change the
grasp order or the object) between trials makes the full bias observable. If each arm grasps a
spanning set within a trial, one trial suffices.

Observability is checked explicitly (GTSAM's LM returns quietly on a rank-deficient system and
``Marginals`` throws): the bias block of the whitened Jacobian is reduced by the object poses
(Schur complement), column-scaled, and its singular values are compared with ``rtol``; and the
marginal standard deviations are compared with ``max_std_rotation`` / ``max_std_translation``.
Directions that fail are described in words; by default :class:`UnobservableBiasError` is raised.

Static-object model. Each trial's object must be static in its reference frame, with
independent noise on the grasps' pinned components. Observations chained through a carrying
hand (:func:`estimator.chain_handovers`) violate both: a base bias then enters conjugated by the
carrying motion and through the holder readings, and the chained noise is correlated. After the
fit the total chi-square is tested against its dof; below ``min_p_value`` (1e-6)
:class:`InconsistentBiasModelError` is raised (``on_inconsistent="flag"`` returns the result with
``consistent == False``). For carried objects use :func:`estimator.calibrate_handover_bias`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Literal

import gtsam
import numpy as np
from scipy import special

from estimator import se3
from estimator.closed_form import estimate_exact
from estimator.errors import (
    CalibrationError,
    InconsistentBiasModelError,
    InvalidOptionError,
    UnobservableBiasError,
    check_number,
    named_solver_errors,
)
from estimator.geometry import check_observations
from estimator.gtsam_backend import lm_params
from estimator.measurement import PINNED
from estimator.types import GraspObservation

__all__ = [
    "CalibrationResult",
    "apply_arm_bias",
    "assess_bias",
    "bias_residual",
    "calibrate_arm_bias",
    "correct_arm_bias",
]

_PINNED = list(PINNED)


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """The estimated bias of one arm, its uncertainty and how well the trials pinned it.

    Attributes:
        T_bias: ``(4, 4) float``, metres: ``T_ref_grasp_measured = T_bias @ T_ref_grasp_true``
            for the biased arm's grasps (reference frame on both sides).
        covariance: ``(6, 6) float`` covariance of the body perturbation ``[omega (rad), v (m)]``
            of ``T_bias`` (``T_bias @ exp(xi)``); huge along unobservable directions.
        T_ref_objects: ``(T, 4, 4) float``, the estimated object pose of every trial, metres.
        arm: Name of the biased arm.
        singular_values: ``(6,)`` singular values of the column-scaled whitened Jacobian of the
            bias after eliminating the object poses, descending (dimensionless).
        unobservable: Sentences naming each unobservable or poorly determined direction.
        residuals: Per trial the ``(N_t, 3)`` whitened residuals at the solution.
        iterations: Levenberg–Marquardt iterations.
        cost: Final least-squares cost (half the sum of squared whitened residuals).
        total_chi2: Sum of squared whitened residuals of every factor at the solution.
        total_dof: Its degrees of freedom (residuals minus fitted unknowns).
        total_p_value: ``P(chi2(total_dof) > total_chi2)``: tiny when the data do not fit the
            model (see :attr:`consistent`).
        rejected: Sentences naming each trial the caller left out of the calibration and why
            (empty: every trial given was used).
    """

    T_bias: np.ndarray
    covariance: np.ndarray
    T_ref_objects: np.ndarray
    arm: str
    singular_values: np.ndarray
    unobservable: tuple[str, ...]
    residuals: tuple[np.ndarray, ...]
    iterations: int
    cost: float
    total_chi2: float
    total_dof: int
    total_p_value: float
    rejected: tuple[str, ...] = ()

    @property
    def consistent(self) -> bool:
        """Whether the global chi-square test passes at p >= 1e-6."""
        return self.total_p_value >= 1e-6

    @property
    def observable(self) -> bool:
        """Whether every bias direction is pinned within the tolerances."""
        return not self.unobservable

    @property
    def std_rotation(self) -> np.ndarray:
        """``(3,) float``, rad: marginal std of the bias rotation about the ref axes."""
        return np.sqrt(np.diag(self.covariance)[:3])

    @property
    def std_translation(self) -> np.ndarray:
        """``(3,) float``, m: marginal std of the bias translation along the ref axes."""
        return np.sqrt(np.diag(self.covariance)[3:])


def apply_arm_bias(
    observations: Sequence[GraspObservation], T_bias: np.ndarray, arm: str
) -> tuple[GraspObservation, ...]:
    """Observations as an arm with base-pose bias ``T_bias`` would report them.

    ``T_ref_grasp`` of every grasp with ``obs.arm == arm`` becomes ``T_bias @ T_ref_grasp``.
    Commanded poses are left as given: they are what the planner asked for in the believed frame.
    The pinned components are exactly those of the biased world; the free ones (slide, spin)
    differ at the order of the bias, which no estimator sees.

    Args:
        observations: The grasps of one trial.
        T_bias: ``(4, 4)`` bias, reference frame (see the module docstring).
        arm: Name of the biased arm.

    Returns:
        The observations with the bias applied, in the same order.
    """
    B = se3.validate_pose(T_bias, "T_bias")
    return tuple(
        replace(o, T_ref_grasp=B @ o.T_ref_grasp) if o.arm == arm else o
        for o in check_observations(observations)
    )


def correct_arm_bias(
    observations: Sequence[GraspObservation], T_bias: np.ndarray, arm: str
) -> tuple[GraspObservation, ...]:
    """Remove a calibrated bias: ``T_ref_grasp -> inv(T_bias) @ T_ref_grasp`` for ``arm``."""
    return apply_arm_bias(observations, se3.inverse(se3.validate_pose(T_bias, "T_bias")), arm)


def bias_residual(
    T_ref_object: np.ndarray, T_bias: np.ndarray, obs: GraspObservation
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Whitened residual of a biased arm's grasp and its Jacobians on both poses.

    The residual is the pinned part of ``log(inv(T_ref_object @ T_object_grasp) @ G)`` with the
    corrected measurement ``G = inv(T_bias) @ T_ref_grasp``, whitened as in
    :func:`estimator.grasp_residual`.

    Returns:
        ``(3,)`` residual, ``(3, 6)`` derivative with respect to ``T_ref_object @ exp(xi)`` and
        ``(3, 6)`` derivative with respect to ``T_bias @ exp(eta)``.
    """
    G = se3.inverse(T_bias) @ obs.T_ref_grasp
    E = se3.inverse(T_ref_object @ obs.T_object_grasp) @ G
    e = se3.log(E)
    w = obs.sqrt_information
    Jinv = se3.log_derivative(e)
    G_inv = se3.inverse(G)
    # inv(X exp(xi) T_og) G = E exp(-Ad(inv(G) X) xi);  exp(-eta) inv(B) T = G exp(-Ad(inv(G)) eta)
    H_object = -Jinv @ se3.adjoint(G_inv @ T_ref_object)
    H_bias = -Jinv @ se3.adjoint(G_inv)
    return w * e[_PINNED], w[:, None] * H_object[_PINNED], w[:, None] * H_bias[_PINNED]


def _plain_residual(
    T_ref_object: np.ndarray, obs: GraspObservation
) -> tuple[np.ndarray, np.ndarray]:
    E = se3.inverse(T_ref_object @ obs.T_object_grasp) @ obs.T_ref_grasp
    e = se3.log(E)
    w = obs.sqrt_information
    H = -se3.log_derivative(e) @ se3.adjoint(se3.inverse(obs.T_ref_grasp) @ T_ref_object)
    return w * e[_PINNED], w[:, None] * H[_PINNED]


def _factor(obs: GraspObservation, key_object: int, key_bias: int | None) -> gtsam.CustomFactor:
    # The residual is already whitened, so the factor's own noise model is the unit one.
    unit = gtsam.noiseModel.Unit.Create(3)
    if key_bias is None:

        def error(this: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> np.ndarray:
            r, J = _plain_residual(values.atPose3(this.keys()[0]).matrix(), obs)
            if H is not None:
                H[0] = J
            return r

        return gtsam.CustomFactor(unit, [key_object], error)

    def error_biased(this: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> np.ndarray:
        keys = this.keys()
        r, J_object, J_bias = bias_residual(
            values.atPose3(keys[0]).matrix(), values.atPose3(keys[1]).matrix(), obs
        )
        if H is not None:
            H[0] = J_object
            H[1] = J_bias
        return r

    return gtsam.CustomFactor(unit, [key_object, key_bias], error_biased)


def _describe_null(N: np.ndarray, arm: str) -> list[str]:
    """The span of unobservable bias twists ``N`` (6, k), ref frame, in words.

    The pure translations in the span are reported together (a line, a plane or every
    direction); the rest as rotations about axes (through a point when no translation is free).
    """
    N = N / np.linalg.norm(N, axis=0)
    _, sr, Wt = np.linalg.svd(N[:3], full_matrices=True)
    sr = np.r_[sr, np.zeros(N.shape[1] - sr.size)]
    free_t = sr < 1e-6
    out = []
    if np.any(free_t):
        U, _, _ = np.linalg.svd(N[3:] @ Wt[free_t].T, full_matrices=True)
        m = int(np.count_nonzero(free_t))
        if m >= 3:
            out.append(f"translation of arm {arm} in every direction is unobservable")
        elif m == 2:
            normal = np.round(U[:, 2], 3).tolist()
            out.append(f"translation of arm {arm} in the plane normal to {normal} (reference "
                       "frame) is unobservable")
        else:
            out.append(f"translation of arm {arm} along {np.round(U[:, 0], 3).tolist()} "
                       "(reference frame) is unobservable")
    for c in Wt[~free_t]:
        xi = N @ c
        w = xi[:3] / np.linalg.norm(xi[:3])
        text = f"rotation of arm {arm} about {np.round(w, 3).tolist()}"
        if not np.any(free_t):
            point = np.cross(xi[:3], xi[3:]) / float(xi[:3] @ xi[:3])
            text += f" through {np.round(point, 4).tolist()} m"
        out.append(text + " (reference frame) is unobservable")
    return out


def check_calibration_options(
    rtol: object, max_std_rotation: object, max_std_translation: object, min_p_value: object,
    max_iterations: object, *, has_p_value: bool = True,
) -> None:
    """Raise :class:`CalibrationError` for an option of the wrong kind or out of range."""
    # Issue 11: these reached GTSAM or a comparison unchecked (TypeError, RuntimeError).
    checks = [("rtol", rtol, {"low": 0.0, "high": 1.0}),
              ("max_iterations", max_iterations, {"low": 1, "integer": True, "low_open": False})]
    if has_p_value:
        checks.append(("min_p_value", min_p_value, {"low": 0.0, "high": 1.0}))
    checks += [(name, value, {"low": 0.0}) for name, value in
               (("max_std_rotation", max_std_rotation),
                ("max_std_translation", max_std_translation)) if value is not None]
    for name, value, bounds in checks:
        try:
            check_number(name, value, **bounds)
        except InvalidOptionError as exc:
            raise CalibrationError(str(exc)) from exc


@named_solver_errors
def calibrate_arm_bias(
    trials: Sequence[Sequence[GraspObservation]],
    *,
    arm: str = "b",
    initial: np.ndarray | None = None,
    rtol: float = 1e-6,
    max_std_rotation: float | None = math.radians(0.25),
    max_std_translation: float | None = 5e-4,
    on_unobservable: Literal["raise", "flag"] = "raise",
    on_inconsistent: Literal["raise", "flag"] = "raise",
    min_p_value: float = 1e-6,
    max_iterations: int = 100,
) -> CalibrationResult:
    """Estimate one arm's fixed pose bias from several regrasp trials (GTSAM factor graph).

    One ``Pose3`` per trial (the object) and one for the bias; one ``CustomFactor`` with
    analytic Jacobians per grasp; Levenberg–Marquardt from the exact closed form of every trial
    and ``initial`` for the bias. A prior of 100 m / 100 rad std on the bias keeps the linear
    systems definite without biasing any observable direction; the observability check below
    ignores it.

    Args:
        trials: Per trial, its grasps (any number, in one reference frame per trial). Grasps
            whose ``arm`` equals ``arm`` carry the bias; the others are exact.
        arm: Name of the biased arm.
        initial: ``(4, 4)`` initial bias (default identity); unobservable directions stay here.
        rtol: Singular values of the reduced, column-scaled Jacobian below ``rtol`` times the
            largest mark structurally unobservable directions.
        max_std_rotation: Marginal std (rad) above which a rotation direction is reported as
            poorly determined; ``None`` disables the check.
        max_std_translation: Same for translation, m.
        on_unobservable: ``"raise"`` :class:`UnobservableBiasError` (default) or ``"flag"``:
            return the result with :attr:`CalibrationResult.unobservable` filled in.
        on_inconsistent: ``"raise"`` :class:`InconsistentBiasModelError` (default) when the
            global chi-square test fails (p below ``min_p_value``), or ``"flag"``: return the
            result (its :attr:`CalibrationResult.total_p_value` tells).
        min_p_value: Level of that test. The model assumes each trial's object static in its
            reference frame with independent noise on the grasps' pinned components: data
            chained through a carrying hand do not fit it (a base bias then enters conjugated
            by the carrying motion and through the holder readings, and the chained noise is
            correlated); use :func:`estimator.calibrate_handover_bias` for those.
        max_iterations: LM iteration limit.

    Returns:
        The :class:`CalibrationResult`.

    Raises:
        CalibrationError: No trials, or no grasp of ``arm`` in any trial, or a bad option.
        UnobservableBiasError: Some bias direction is not pinned (``on_unobservable="raise"``).
        InconsistentBiasModelError: The fit fails the global chi-square test
            (``on_inconsistent="raise"``).
        DegenerateGraspsError: A trial's grasps cannot give an initial object pose.
    """
    trial_obs = [check_observations(t) for t in trials]
    if not trial_obs:
        raise CalibrationError("calibrate_arm_bias needs at least one trial, got none")
    if not isinstance(arm, str):
        raise CalibrationError(f"arm must be an arm's name (a string), got {arm!r}")
    if not any(o.arm == arm for t in trial_obs for o in t):
        arms = sorted({str(o.arm) for t in trial_obs for o in t})
        raise CalibrationError(f"no grasp of arm {arm!r} in any trial; arms present: {arms}")
    if not isinstance(on_unobservable, str) or on_unobservable not in ("raise", "flag"):
        raise CalibrationError(
            f"on_unobservable must be 'raise' or 'flag', got {on_unobservable!r}"
        )
    if not isinstance(on_inconsistent, str) or on_inconsistent not in ("raise", "flag"):
        raise CalibrationError(
            f"on_inconsistent must be 'raise' or 'flag', got {on_inconsistent!r}"
        )
    check_calibration_options(rtol, max_std_rotation, max_std_translation, min_p_value,
                               max_iterations)
    B0 = np.eye(4) if initial is None else se3.validate_pose(initial, "initial")

    key_bias = gtsam.symbol("b", 0)
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    values.insert(key_bias, gtsam.Pose3(B0))
    graph.add(gtsam.PriorFactorPose3(
        key_bias, gtsam.Pose3(B0), gtsam.noiseModel.Isotropic.Sigma(6, 100.0)))
    for t, obs in enumerate(trial_obs):
        key = gtsam.symbol("x", t)
        unbiased = [o if o.arm != arm else replace(o, T_ref_grasp=se3.inverse(B0) @ o.T_ref_grasp)
                    for o in obs]
        values.insert(key, gtsam.Pose3(estimate_exact(unbiased).T_ref_object))
        for o in obs:
            graph.add(_factor(o, key, key_bias if o.arm == arm else None))

    optimizer = gtsam.LevenbergMarquardtOptimizer(
        graph, values, lm_params(max_iterations, absolute_tol=1e-14))
    solution = optimizer.optimize()

    B = solution.atPose3(key_bias).matrix()
    X = np.array([solution.atPose3(gtsam.symbol("x", t)).matrix() for t in range(len(trial_obs))])
    rows_o, rows_b, residuals = [], [], []
    n_obj = 6 * len(trial_obs)
    for t, obs in enumerate(trial_obs):
        res_t = []
        for o in obs:
            Jo = np.zeros((3, n_obj))
            if o.arm == arm:
                r, Jo[:, 6 * t:6 * t + 6], Jb = bias_residual(X[t], B, o)
            else:
                r, Jo[:, 6 * t:6 * t + 6] = _plain_residual(X[t], o)
                Jb = np.zeros((3, 6))
            rows_o.append(Jo)
            rows_b.append(Jb)
            res_t.append(r)
        residuals.append(np.array(res_t))
    J_o, J_b = np.vstack(rows_o), np.vstack(rows_b)
    r_all = np.concatenate([np.ravel(r) for r in residuals])
    n_grasps = sum(len(t) for t in trial_obs)
    result = assess_bias(
        J_o, J_b, B, arm,
        lambda: gtsam.Marginals(graph, solution).marginalCovariance(key_bias),
        rtol=rtol, max_std_rotation=max_std_rotation, max_std_translation=max_std_translation,
        on_unobservable=on_unobservable, T_ref_objects=X, residuals=tuple(residuals),
        iterations=int(optimizer.iterations()), total_chi2=float(r_all @ r_all),
        total_dof=3 * n_grasps - 6 * len(trial_obs) - 6,
    )
    if result.total_p_value < min_p_value and on_inconsistent == "raise":
        raise InconsistentBiasModelError(
            f"the data do not fit the static-object bias model: total chi-square "
            f"{result.total_chi2:.4g} for {result.total_dof} dof (p = "
            f"{result.total_p_value:.3g} < {min_p_value:.3g}), bias of arm {arm!r} estimated "
            f"as {np.round(se3.log(B), 6).tolist()}. calibrate_arm_bias assumes the object is "
            "static in each trial's reference frame with independent noise on each grasp; "
            "observations chained through a carrying hand (chain_handovers) violate this: use "
            "calibrate_handover_bias on the raw per-arm readings. Or the sigmas are too small, "
            "or a grasp slipped. Pass on_inconsistent='flag' to get the result anyway.",
            result,
        )
    return result


def assess_bias(
    J_other: np.ndarray,
    J_bias: np.ndarray,
    T_bias: np.ndarray,
    arm: str,
    marginal: Callable[[], np.ndarray],
    *,
    rtol: float,
    max_std_rotation: float | None,
    max_std_translation: float | None,
    on_unobservable: str,
    T_ref_objects: np.ndarray,
    residuals: tuple[np.ndarray, ...],
    iterations: int,
    total_chi2: float,
    total_dof: int,
) -> CalibrationResult:
    """Observability and covariance of a solved bias; the :class:`CalibrationResult`.

    Shared by :func:`calibrate_arm_bias` and :func:`estimator.calibrate_handover_bias`.

    Args:
        J_other: ``(m, n)`` whitened Jacobian of every residual on the other variables.
        J_bias: ``(m, 6)`` whitened Jacobian on the bias (body perturbation of ``T_bias``).
        T_bias: ``(4, 4)`` solved bias.
        arm: The biased arm (for the messages).
        marginal: Returns the bias's ``(6, 6)`` marginal covariance (called only if observable).
        rtol: See :func:`calibrate_arm_bias`.
        max_std_rotation: See :func:`calibrate_arm_bias`.
        max_std_translation: See :func:`calibrate_arm_bias`.
        on_unobservable: ``"raise"`` or ``"flag"``.
        T_ref_objects: ``(T, 4, 4)`` object poses, for the result.
        residuals: Per trial whitened grasp residuals, for the result.
        iterations: Solver iterations, for the result.
        total_chi2: Sum of squared whitened residuals of every factor (no gauge prior).
        total_dof: Its degrees of freedom when the bias is observable.

    Raises:
        UnobservableBiasError: Some direction is not pinned and ``on_unobservable="raise"``.
    """
    B = T_bias
    # Eliminate the other variables: the part of the bias columns they cannot explain.
    J_red = J_bias - J_other @ np.linalg.lstsq(J_other, J_bias, rcond=None)[0]
    scale = np.linalg.norm(J_bias, axis=0)
    scale[scale == 0] = 1.0
    _, s, Vt = np.linalg.svd(J_red / scale, full_matrices=False)
    null = s < rtol * s[0] if s[0] > 0 else np.ones(6, bool)
    # Bias tangent is body at B; describe directions in the reference frame (spatial twist).
    Ad_B = se3.adjoint(B)
    directions = _describe_null(Ad_B @ (Vt[null] / scale).T, arm) if np.any(null) else []

    if np.any(null):
        # Marginals would throw: the pseudo-inverse on the pinned directions, and the 100 m /
        # 100 rad of the gauge prior on the others.
        V = Vt.T / scale[:, None]
        ok = ~null
        cov_pinned = (V[:, ok] / s[ok] ** 2) @ V[:, ok].T
        cov = cov_pinned.copy()
        for i in np.flatnonzero(null):
            u = V[:, i] / np.linalg.norm(V[:, i])
            cov += 1e4 * np.outer(u, u)
    else:
        try:
            cov = cov_pinned = marginal()
        except RuntimeError:
            # GTSAM's Cholesky refuses a well-determined but badly scaled system (measured:
            # ten four-grasp episodes with readings at 1 um / 1 urad and the 100 m gauge prior,
            # "indeterminate" near an object pose): the same covariance from the SVD above.
            V = Vt.T / scale[:, None]
            cov = cov_pinned = (V / s**2) @ V.T
    cov_spatial = Ad_B @ cov_pinned @ Ad_B.T
    for block, limit, kind, unit, k in (
        (cov_spatial[:3, :3], max_std_rotation, "rotation", "deg", math.degrees(1.0)),
        (cov_spatial[3:, 3:], max_std_translation, "translation", "mm", 1e3),
    ):
        if limit is None:
            continue
        evals, evecs = np.linalg.eigh(block)
        for ev, vec in zip(evals, evecs.T, strict=True):
            std = math.sqrt(max(ev, 0.0))
            if std > limit:
                where = "about" if kind == "rotation" else "along"
                directions.append(
                    f"{kind} of arm {arm} {where} {np.round(vec, 3).tolist()} (reference "
                    f"frame) is poorly determined: std {std * k:.3g} {unit} > "
                    f"{limit * k:.3g} {unit}"
                )
    # Unobservable bias directions are absorbed, not fitted: they add back to the dof.
    dof = int(total_dof + np.count_nonzero(null))
    result = CalibrationResult(
        T_bias=B,
        covariance=cov,
        T_ref_objects=T_ref_objects,
        arm=arm,
        singular_values=s,
        unobservable=tuple(directions),
        residuals=residuals,
        iterations=iterations,
        cost=0.5 * total_chi2,
        total_chi2=total_chi2,
        total_dof=dof,
        total_p_value=float(special.chdtrc(dof, total_chi2)) if dof > 0 else 1.0,
    )
    if directions and on_unobservable == "raise":
        raise UnobservableBiasError(
            f"the trials do not pin the bias of arm {arm!r}: " + "; ".join(directions)
            + ". Vary the grasp geometry between trials (object orientation relative to the "
            "hands, grasp order, a fourth grasp) or pass on_unobservable='flag'.",
            tuple(directions),
            result,
        )
    return result
