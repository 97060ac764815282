"""Closed-form estimates from conformed grasps: the paper's sequence and an exact solution."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import Literal

import numpy as np

from estimator import kernels, se3
from estimator.errors import DegenerateGraspsError, InvalidOptionError
from estimator.geometry import MIN_AXIS_ANGLE_DEG, check_observations, check_spanning
from estimator.grasp_stack import EXACT_CHECKS, grasp_stack
from estimator.measurement import commanded_poses, stacked_residuals
from estimator.types import GraspObservation, PoseEstimate

__all__ = ["estimate_exact", "estimate_paper"]


def estimate_exact(
    observations: Sequence[GraspObservation], *, min_angle_deg: float = MIN_AXIS_ANGLE_DEG
) -> PoseEstimate:
    """Exact closed form for three or more grasps whose jaw axes span 3-D.

    The jaw axes alone fix the rotation: the planned axes ``a_k`` (object frame) and the
    measured ones ``b_k`` (reference frame) satisfy ``b_k = R a_k``, a Wahba problem solved by
    Kabsch (the SVD of ``sum_k w_k b_k a_k^T``, weighted by ``w_k = 1/sigma_rot^2``).
    Each grasp then gives the offset of the object along its jaw axis ``n_k = R a_k``,
    ``n_k · p = n_k · (p_ref_grasp_k - R p_object_grasp_k)``: a linear system in the position,
    solved by weighted least squares (exact for three grasps).

    On noise-free data the estimate is exact to floating-point precision for any non-parallel,
    spanning set of grasps, orthogonal or not. With noise it is consistent but not the
    maximum-likelihood estimate (see ``method="gtsam"`` / ``"casadi"``); no covariance is given.

    Args:
        observations: Three or more grasps.
        min_angle_deg: Degeneracy threshold, see :func:`estimator.geometry.check_spanning`.

    Returns:
        The estimate, ``method="exact"``, ``covariance=None``.

    Raises:
        DegenerateGraspsError: Fewer than three grasps, or axes that do not span 3-D.
    """
    observations = check_observations(observations)  # issue 11: also the jaw symmetry
    check_spanning(observations, min_angle_deg=min_angle_deg)
    compiled = _compiled_exact(observations)
    if compiled is not None:
        return PoseEstimate(compiled[0], "exact", compiled[1])
    T = exact_pose(observations, min_angle_deg=min_angle_deg, checked=True)
    return PoseEstimate(T, "exact", stacked_residuals(T, observations))


#: Largest number of grasps for which the compiled CasADi functions are evaluated (the closed
#: form, and gtsam's solution quantities): numpy is as fast above.
COMPILED_MAX_GRASPS = 8


@functools.cache
def _exact_evaluator() -> Callable:
    """:func:`estimator.casadi_expressions.exact_evaluator`, importing CasADi on first use.

    A function, not an import statement in :func:`_compiled_exact`: that costs microseconds on
    every estimate even when the module is loaded.
    """
    from estimator.casadi_expressions import exact_evaluator

    return exact_evaluator


def _compiled_exact(
    observations: Sequence[GraspObservation],
) -> tuple[np.ndarray, np.ndarray] | None:
    """``(T (4, 4), residuals (n, 3))`` of the closed form as one CasADi function, or ``None``.

    :func:`estimator.casadi_expressions.exact_function`, compiled to C when a compiler is
    found: a few µs instead of tens in Python. ``None`` above :data:`COMPILED_MAX_GRASPS` grasps
    (numpy is as fast there) and for a reflected or unconverged polar start (NaN, or a last
    change above 1e-9), which the numpy closed form then handles.
    """
    n = len(observations)
    if not 3 <= n <= COMPILED_MAX_GRASPS:
        return None
    stack = grasp_stack(observations)
    out = stack.exact  # evaluated by the checks
    if out is None:
        evaluator = _exact_evaluator()(n)
        out = evaluator.evaluate(stack.plan, stack.T_ref_grasp)
        if evaluator.native:  # from now on the checks evaluate it (geometry.check_observations)
            EXACT_CHECKS[n] = evaluator
    T, r, change = out[:3]
    if not change[0] < _POLAR_DONE:  # NaN too
        return None
    return T.reshape(4, 4, order="F"), r.reshape(n, 3)


def exact_start(observations: Sequence[GraspObservation]) -> tuple[float, np.ndarray] | None:
    """What the checks computed at :func:`exact_pose`'s pose ``T``, if they did.

    Known when the checks evaluated the compiled closed form on these grasps
    (:attr:`estimator.grasp_stack.GraspStack.exact`) and its polar iteration converged, which is
    when :func:`exact_pose` returns that pose; else ``None``.

    Returns:
        ``(cost, xi)``: half the squared whitened residual at ``T``, and ``(n, 6)`` per grasp
        ``log(inv(T) T_ref_grasp_k inv(T_object_grasp_k))`` (body ``[omega, v]``, rad and m).
    """
    out = getattr(getattr(observations, "stack", None), "exact", None)
    if out is None or not out[2][0] < _POLAR_DONE:
        return None
    return float(out[6][0]), out[5].reshape(-1, 6)


def exact_pose(
    observations: Sequence[GraspObservation], *, min_angle_deg: float = MIN_AXIS_ANGLE_DEG,
    checked: bool = False, compiled: bool = True,
) -> np.ndarray:
    """The ``(4, 4)`` pose of :func:`estimate_exact` without its residuals (the optimisers' start).

    ``checked=True`` skips :func:`check_spanning` for a caller that has just run it.
    ``compiled=False`` skips the CasADi function: the numpy (scalar for three grasps) closed
    form, which differs from it in the last bits.

    Raises:
        DegenerateGraspsError: As :func:`estimate_exact`.
    """
    if not checked:
        check_spanning(observations, min_angle_deg=min_angle_deg)
    fast = _compiled_exact(observations) if compiled else None
    if fast is not None:
        return fast[0]
    if len(observations) == 3:
        T = _exact_pose_three(observations)
        if T is not None:
            return T
    stack = grasp_stack(observations)
    T_og, T_rg = stack.plan.T_object_grasp, stack.T_ref_grasp
    return kernels.exact_pose(T_og[:, :3, 1], T_rg[:, :3, 1], T_og[:, :3, 3], T_rg[:, :3, 3],
                              stack.plan.sigma_rotation, stack.plan.sigma_translation)


#: Newton iterations of the polar decomposition in :func:`_exact_pose_three` before it gives up.
_POLAR_ITERATIONS = 40
#: Largest change of an entry of the polar iterate at which it has converged (see the loop).
_POLAR_DONE = 1e-9


def _exact_pose_three(observations: Sequence[GraspObservation]) -> np.ndarray | None:
    """:func:`kernels.exact_pose` for three grasps, in scalar arithmetic.

    This is the start of every optimised estimate, where numpy's per-call overhead would be
    most of the time. The Kabsch rotation ``U V^T`` of ``B = sum w_k b_k a_k^T`` is the
    orthogonal polar factor of ``B`` when ``det B > 0``, found by Newton's iteration
    ``X <- (g X + X^-T / g) / 2`` (scaled by ``g = |det X|^(-1/3)``), quadratically convergent
    (the error after a step is about the square of its change: a change below 1e-9 ends it);
    three offsets fix the position by Cramer's rule. Returns ``None`` (the caller uses the SVD)
    if ``det B <= 0`` or the iteration has not converged.
    """
    stack = grasp_stack(observations)
    plan, rows = stack.plan, stack.rows
    # B = sum_k w_k b_k a_k^T with a_k the planned axis, b_k = rows[k][i][1] the measured one.
    B = [[0.0] * 3 for _ in range(3)]
    for k in range(3):
        w = plan.w_rotation[k]
        a0, a1, a2 = plan.axes[k]
        for i in range(3):
            wb = w * rows[k][i][1]
            row = B[i]
            row[0] += wb * a0
            row[1] += wb * a1
            row[2] += wb * a2
    X = B
    for _ in range(_POLAR_ITERATIONS):
        (a, b, c), (d, e, f), (p, q, r) = X
        # Cofactors: X^-T = cof(X) / det(X).
        c00, c01, c02 = e * r - f * q, f * p - d * r, d * q - e * p
        c10, c11, c12 = c * q - b * r, a * r - c * p, b * p - a * q
        c20, c21, c22 = b * f - c * e, c * d - a * f, a * e - b * d
        det = a * c00 + b * c01 + c * c02
        if not det > 0.0:
            return None
        gam = 0.5 * det ** (-1.0 / 3.0)
        h = 0.25 / (gam * det)
        X = [[gam * a + h * c00, gam * b + h * c01, gam * c + h * c02],
             [gam * d + h * c10, gam * e + h * c11, gam * f + h * c12],
             [gam * p + h * c20, gam * q + h * c21, gam * r + h * c22]]
        (A, Bb, C), (D, E, F), (P, Q, S) = X
        # The iteration maps each singular value s to (g s + 1 / (g s)) / 2: a change below
        # _POLAR_DONE (X near unit scale) leaves an error below its square, under rounding.
        if (abs(A - a) < _POLAR_DONE and abs(Bb - b) < _POLAR_DONE and abs(C - c) < _POLAR_DONE
                and abs(D - d) < _POLAR_DONE and abs(E - e) < _POLAR_DONE
                and abs(F - f) < _POLAR_DONE and abs(P - p) < _POLAR_DONE
                and abs(Q - q) < _POLAR_DONE and abs(S - r) < _POLAR_DONE):
            break
    else:
        return None
    R = X
    # n_k = R a_k; n_k . p = n_k . (p_ref_grasp_k - R p_object_grasp_k).
    N, rhs = [], []
    for k in range(3):
        a_k, po, pr = plan.axes[k], plan.centres[k], [v[3] for v in rows[k][:3]]
        n_k = [R[i][0] * a_k[0] + R[i][1] * a_k[1] + R[i][2] * a_k[2] for i in range(3)]
        d_k = [pr[i] - (R[i][0] * po[0] + R[i][1] * po[1] + R[i][2] * po[2]) for i in range(3)]
        N.append(n_k)
        rhs.append(n_k[0] * d_k[0] + n_k[1] * d_k[1] + n_k[2] * d_k[2])
    (a, b, c), (d, e, f), (p, q, r) = N
    c00, c01, c02 = e * r - f * q, f * p - d * r, d * q - e * p
    c10, c11, c12 = c * q - b * r, a * r - c * p, b * p - a * q
    c20, c21, c22 = b * f - c * e, c * d - a * f, a * e - b * d
    det = a * c00 + b * c01 + c * c02
    # p = N^-1 rhs = adj(N) rhs / det, adj = cof^T.
    pos = [(c00 * rhs[0] + c10 * rhs[1] + c20 * rhs[2]) / det,
           (c01 * rhs[0] + c11 * rhs[1] + c21 * rhs[2]) / det,
           (c02 * rhs[0] + c12 * rhs[1] + c22 * rhs[2]) / det]
    return np.array([[*R[0], pos[0]], [*R[1], pos[1]], [*R[2], pos[2]], [0.0, 0.0, 0.0, 1.0]])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    (a0, a1, a2), (b0, b1, b2) = a.tolist(), b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def estimate_paper(
    observations: Sequence[GraspObservation],
    *,
    eq17: Literal["printed", "corrected"] = "printed",
    min_angle_deg: float = MIN_AXIS_ANGLE_DEG,
) -> PoseEstimate:
    """The paper's closed form, eqs. (3)–(17), with its frames made consistent.

    Needs exactly three grasps. Grasp 1 gives the "ideal" pose (eqs. 3–4); the rotation of
    grasp 2 relative to its commanded pose gives the spin about grasp 1's jaw axis (eqs. 7–8);
    grasp 2's measured position gives the position up to a slide along
    ``d = n1 × n2 / |n1 × n2|`` (eqs. 9–16); the displacement of grasp 3 from its commanded pose
    gives that slide (eq. 17).

    Deviations from the printed text, each needed for the equations to mean one thing:

    - Eq. (7) takes ``R_diff = R_sim^T R_real`` (grasp 2's own frame) and measures its angle
      about ``r_g1,2``, a reference-frame axis. Here the difference is taken in the reference
      frame, ``R_diff = R_real R_sim^T``, and the angle is the projection of its rotation vector
      on ``r_g1,2``. (Equivalently: the body difference about ``R_sim^T r_g1,2``.)
    - Eqs. (6) and (8) right-multiply ``exp(theta [r_g1,2]x)``, a rotation about a
      reference-frame axis, onto the object's orientation, which applies it about the object-frame
      axis of the same coordinates: degrees of error whenever the object frame is not aligned with
      the reference frame. Here it left-multiplies: ``R_real = exp(theta [r]x) R_ideal``.
    - Eq. (9) needs the object's "simulated" pose relative to grasp 2. The commanded grasp 2 is the
      planned relative pose to the hand holding the object, so this is ``inv(T_object_grasp[1])``;
      it is used directly, which also holds when ``T_ref_grasp_commanded`` is given explicitly.
    - With ``eq17="corrected"`` the printed projection ``eps = d · Δp3`` (which returns
      ``eps cos²(n3, d)`` because admittance moves the third jaw along its own axis ``n3``) is
      replaced by ``eps = (n3 · Δp3) / (n3 · d)``. The default is the printed form.

    What remains approximate by construction: eq. (7) assumes the whole rotation difference of
    grasp 2 is a spin about grasp 1's axis, and eqs. (13)–(16) assume grasp 2's in-plane
    position error lies in grasp 1's pad plane. Both hold only when jaw axes 1 and 2 are
    orthogonal; ``method="exact"`` has neither assumption.

    Args:
        observations: Exactly three grasps; grasps 2 and 3 use their commanded poses
            (explicit, or derived as in :func:`estimator.commanded_poses`).
        eq17: ``"printed"`` (the paper) or ``"corrected"``.
        min_angle_deg: Degeneracy threshold, see :func:`estimator.geometry.check_spanning`.

    Returns:
        The estimate, ``method="paper"``, ``covariance=None``.

    Raises:
        DegenerateGraspsError: Not exactly three grasps, or axes that do not span 3-D.
        InvalidOptionError: If ``eq17`` is not one of the two names.
    """
    if len(observations) != 3:
        raise DegenerateGraspsError(
            f"the paper's closed form takes exactly 3 grasps, got {len(observations)}; "
            "use method='exact' or an optimised method for other counts"
        )
    if eq17 not in ("printed", "corrected"):
        raise InvalidOptionError(f"eq17 must be 'printed' or 'corrected', got {eq17!r}")
    observations = check_observations(observations)  # issue 11: also the jaw symmetry
    check_spanning(observations, min_angle_deg=min_angle_deg)
    o1, o2, o3 = observations
    _, T_ref_g2_cmd, T_ref_g3_cmd = commanded_poses(observations)
    assert T_ref_g2_cmd is not None and T_ref_g3_cmd is not None  # k > 0 always derivable

    # ndarray.dot, not @: numpy 2.4's matmul costs 2.4 µs on a 3 x 3, dot 0.6.
    # (3)-(4): the object pose if grasp 1 had moved nothing.
    T_g1_object_sim = se3.inverse(o1.T_object_grasp)
    T_ref_object_ideal1 = o1.T_ref_grasp.dot(T_g1_object_sim)
    r_g1 = o1.T_ref_grasp[:3, :3]

    # (7): the spin about grasp 1's jaw axis (its y axis), from grasp 2's rotation difference.
    R_ref_g2 = o2.T_ref_grasp[:3, :3]
    R_diff = R_ref_g2.dot(T_ref_g2_cmd[:3, :3].T)
    theta = float(se3.log(se3.make_pose(R_diff, np.zeros(3)))[:3].dot(r_g1[:, 1]))
    # (5), (6), (8): R_err about a reference-frame axis, composed on the left.
    R_err = se3.exp([*(theta * r_g1[:, 1]).tolist(), 0.0, 0.0, 0.0])[:3, :3]  # np.r_: 40 µs
    R_ref_object = R_err.dot(T_ref_object_ideal1[:3, :3])

    # (9): the object's planned pose relative to grasp 2.
    T_g2_object_sim = se3.inverse(o2.T_object_grasp)
    # (12), (11): the relative position corrected with the identified rotation.
    R_g2_object_real = R_ref_g2.T.dot(R_ref_object)
    p_g2_object_real = R_g2_object_real.dot(T_g2_object_sim[:3, :3].T.dot(T_g2_object_sim[:3, 3]))
    # (10): the object position if grasp 2 had moved nothing in its pad plane.
    p_ref_object_ideal2 = o2.T_ref_grasp[:3, 3] + R_ref_g2.dot(p_g2_object_real)

    # (15): the one direction allowed by both pad planes.
    n1 = _cross(r_g1[:, 0], r_g1[:, 2])
    n2 = _cross(R_ref_g2[:, 0], R_ref_g2[:, 2])
    d = _cross(n1, n2)
    d /= math.sqrt(float(d.dot(d)))

    # (17): the slide from grasp 3's displacement by admittance.
    dp3 = o3.T_ref_grasp[:3, 3] - T_ref_g3_cmd[:3, 3]
    if eq17 == "printed":
        eps = float(d.dot(dp3))
    else:
        n3 = o3.T_ref_grasp[:3, 1]
        eps = float(n3.dot(dp3)) / float(n3.dot(d))
    # (16)
    p_ref_object = p_ref_object_ideal2 + eps * d
    T = se3.make_pose(R_ref_object, p_ref_object)
    return PoseEstimate(T, "paper", stacked_residuals(T, observations), info={"eq17": eq17})
