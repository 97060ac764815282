"""SE(3) and measurement-model kernels in numpy, batched over any leading axes.

Every function takes stacks: a pose is ``(..., 4, 4)``, a tangent ``(..., 6)`` ``[omega, v]``
(rad, m), in GTSAM's ``Pose3`` conventions (body perturbation ``T @ exp(xi)``), so the closed
forms, the batched solver and the single-estimate helpers of :mod:`estimator.se3` share one
implementation and none of them needs GTSAM. Tests check each against GTSAM and against central
differences.

Small angles: every coefficient whose closed form loses digits near zero (``(t - sin t)/t^3``
and the like) switches to its Taylor series below ``t^2 < 1e-2`` (rad^2), with enough terms that
the truncation is below 1e-16 relative there.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "NEAR_PI",
    "cross",
    "exact_pose",
    "exp_coefficients",
    "free_part",
    "information_rows",
    "inverse",
    "log_coefficient",
    "pinned_residuals",
    "se3_adjoint",
    "se3_exp",
    "se3_log",
    "se3_log_derivative",
    "skew",
    "so3_log",
]

#: Squared angle (rad^2) below which the series are used.
_SERIES = 1e-2
#: Cosine of the rotation angle below which the logarithm reads the axis from ``R + R^T``.
NEAR_PI = -0.99

# Taylor coefficients in t^2 of the functions below (their closed forms lose digits near 0).
_SIN_T = (1.0, -1 / 6, 1 / 120, -1 / 5040, 1 / 362880)  # sin t / t
_COS_T2 = (0.5, -1 / 24, 1 / 720, -1 / 40320, 1 / 3628800)  # (1 - cos t) / t^2
_T_SIN_T3 = (1 / 6, -1 / 120, 1 / 5040, -1 / 362880, 1 / 39916800)  # (t - sin t) / t^3
_K_LOG = (1 / 12, 1 / 720, 1 / 30240, 1 / 1209600, 1 / 47900160)  # (1 - t/(2 tan(t/2))) / t^2
_Q2 = (1 / 24, -1 / 720, 1 / 40320, -1 / 3628800, 1 / 479001600)  # (t^2 + 2 cos t - 2) / (2 t^4)
_Q3 = (1 / 120, -1 / 2520, 1 / 120960, -1 / 9979200, 1 / 1245404160)  # (2t-3sin t+t cos t)/2t^5


def _q_coefficients(t2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The three coefficients of Barfoot's ``Q`` (translation block of the SE(3) Jacobian)."""
    c1 = _series_or(t2, _T_SIN_T3, lambda t: (t - np.sin(t)) / t**3)
    c2 = _series_or(t2, _Q2, lambda t: (t**2 + 2.0 * np.cos(t) - 2.0) / (2.0 * t**4))
    c3 = _series_or(t2, _Q3, lambda t: (2.0 * t - 3.0 * np.sin(t) + t * np.cos(t)) / (2.0 * t**5))
    return c1, c2, c3
#: Indices of the pinned components ``omega_x, omega_z, v_y`` (as :data:`estimator.PINNED`).
_PINNED = [0, 2, 4]
#: ``vee(R - R^T) = R[_VEE_A] - R[_VEE_B]`` (index pairs of ``(2,1), (0,2), (1,0)`` and their
#: transposes).
_VEE_A = (np.array([2, 0, 1]), np.array([1, 2, 0]))
_VEE_B = (np.array([1, 2, 0]), np.array([2, 0, 1]))


def skew(w: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)`` matrices ``[w]x`` of ``(..., 3)`` vectors."""
    W = np.zeros((*w.shape[:-1], 3, 3))
    W[..., 0, 1], W[..., 0, 2] = -w[..., 2], w[..., 1]
    W[..., 1, 0], W[..., 1, 2] = w[..., 2], -w[..., 0]
    W[..., 2, 0], W[..., 2, 1] = -w[..., 1], w[..., 0]
    return W


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` over the last axis of two arrays of one shape.

    ``np.cross`` costs ten times more on small stacks.
    """
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(a.shape)  # callers pass equal shapes
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def inverse(T: np.ndarray) -> np.ndarray:
    """Inverses of rigid transforms ``(..., 4, 4)``."""
    out = np.zeros(T.shape)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -(Rt @ T[..., :3, 3:])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def free_part(E: np.ndarray) -> np.ndarray:
    """The motions ``(..., 4, 4)`` a flat-pad grasp cannot see in relative jaw poses ``E``.

    ``E`` is the jaw (or object) motion in the grasp frame, metres. The result keeps the
    rotation about the jaw axis y and the translation in the pad plane (x, z): its logarithm has
    ``omega_x = omega_z = v_y = 0`` exactly, and ``E`` minus it is what the pads remove.
    """
    phi = np.arctan2(E[..., 0, 2] - E[..., 2, 0], E[..., 0, 0] + E[..., 2, 2])
    c, s = np.cos(phi), np.sin(phi)
    F = np.zeros(E.shape)
    F[..., 0, 0], F[..., 0, 2], F[..., 2, 0], F[..., 2, 2] = c, s, -s, c
    F[..., 1, 1] = F[..., 3, 3] = 1.0
    F[..., 0, 3], F[..., 2, 3] = E[..., 0, 3], E[..., 2, 3]
    return F


def _series_or(t2: np.ndarray, series: tuple[float, ...], closed) -> np.ndarray:
    """``sum series[i] t2^i`` where ``t2 < _SERIES``, else ``closed(t)`` (t = sqrt(t2))."""
    small = t2 < _SERIES
    out = np.zeros(t2.shape)
    for c in reversed(series):
        out = out * t2 + c
    out = np.array(out, dtype=float)
    if not small.all():
        big = ~small
        out[big] = closed(np.sqrt(t2[big]))
    return out


def _coefficients_exp(t2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``sin t / t``, ``(1 - cos t) / t^2``, ``(t - sin t) / t^3``."""
    a = _series_or(t2, _SIN_T, lambda t: np.sin(t) / t)
    b = _series_or(t2, _COS_T2, lambda t: 2.0 * np.sin(0.5 * t) ** 2 / t**2)
    c = _series_or(t2, _T_SIN_T3, lambda t: (t - np.sin(t)) / t**3)
    return a, b, c


def _horner(t2: float, series: tuple[float, ...]) -> float:
    # Five terms unrolled (this is on the path of every scalar logarithm); the same
    # evaluation order as the loop of _series_or.
    c0, c1, c2, c3, c4 = series
    return (((c4 * t2 + c3) * t2 + c2) * t2 + c1) * t2 + c0


def exp_coefficients(t2: float) -> tuple[float, float, float]:
    """``sin t / t``, ``(1 - cos t) / t^2``, ``(t - sin t) / t^3`` of one ``t2 = t^2``.

    The scalar twin of the coefficients of :func:`se3_exp` (same series, same closed forms).
    """
    if t2 < _SERIES:
        return _horner(t2, _SIN_T), _horner(t2, _COS_T2), _horner(t2, _T_SIN_T3)
    t = math.sqrt(t2)
    s = math.sin(t)
    return s / t, 2.0 * math.sin(0.5 * t) ** 2 / t2, (t - s) / (t2 * t)


def log_coefficient(t2: float) -> float:
    """``k`` of :func:`se3_log` (``V^-1 = I - W/2 + k W^2``) of one ``t2 = t^2``."""
    if t2 < _SERIES:
        return _horner(t2, _K_LOG)
    t = math.sqrt(t2)
    return (1.0 - t * math.sin(t) / (4.0 * math.sin(0.5 * t) ** 2)) / t2


def _k_log(t2: np.ndarray) -> np.ndarray:
    """``(1 - t / (2 tan(t/2))) / t^2``: ``V^-1 = I - W/2 + k W^2``, ``Jr^-1 = I + W/2 + k W^2``."""
    return _series_or(
        t2, _K_LOG, lambda t: (1.0 - t * np.sin(t) / (4.0 * np.sin(0.5 * t) ** 2)) / t**2,
    )


def se3_exp(xi: np.ndarray) -> np.ndarray:
    """Exponentials ``(..., 4, 4)`` of body twists ``(..., 6)`` ``[omega, v]``."""
    xi = np.asarray(xi, dtype=float)
    w, v = xi[..., :3], xi[..., 3:]
    t2 = np.sum(w * w, axis=-1)
    a, b, c = _coefficients_exp(t2)
    W = skew(w)
    W2 = W @ W
    eye = np.eye(3)
    T = np.zeros((*xi.shape[:-1], 4, 4))
    T[..., :3, :3] = eye + a[..., None, None] * W + b[..., None, None] * W2
    V = eye + b[..., None, None] * W + c[..., None, None] * W2
    T[..., :3, 3] = (V @ v[..., None])[..., 0]
    T[..., 3, 3] = 1.0
    return T


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vectors ``(..., 3)`` of rotations ``(..., 3, 3)``, angle in ``[0, pi]``.

    The angle is ``atan2(|s|, c)`` with ``s = vee(R - R^T) / 2``, ``c = (tr R - 1) / 2``,
    accurate at every angle; near pi (``c < -0.99``) the axis comes from ``R + R^T``, whose
    largest column is well conditioned there, with the sign of ``s``.
    """
    s = 0.5 * (R[..., _VEE_A[0], _VEE_A[1]] - R[..., _VEE_B[0], _VEE_B[1]])
    c = 0.5 * (R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1.0)
    sn = np.sqrt(np.sum(s * s, axis=-1))
    theta = np.arctan2(sn, c)
    positive = sn > 0.0
    ratio = np.divide(theta, sn, out=np.ones(sn.shape), where=positive)
    w = ratio[..., None] * s
    near_pi = c < NEAR_PI
    if near_pi.any():
        Rn, cn, sn_, tn = R[near_pi], c[near_pi], s[near_pi], theta[near_pi]
        S = 0.5 * (Rn + np.swapaxes(Rn, -1, -2)) - cn[:, None, None] * np.eye(3)
        j = np.argmax(np.diagonal(S, axis1=-2, axis2=-1), axis=-1)
        col = S[np.arange(len(j)), :, j]
        u = col / np.linalg.norm(col, axis=-1, keepdims=True)
        sign = np.where(np.sum(u * sn_, axis=-1) < 0.0, -1.0, 1.0)
        w[near_pi] = (sign * tn)[:, None] * u
    return w


def se3_log(T: np.ndarray) -> np.ndarray:
    """Logarithms ``(..., 6)`` ``[omega, v]`` of rigid transforms ``(..., 4, 4)``."""
    w = so3_log(T[..., :3, :3])
    p = T[..., :3, 3]
    k = _k_log(np.sum(w * w, axis=-1))[..., None]
    wxp = cross(w, p)
    out = np.empty((*w.shape[:-1], 6))
    out[..., :3] = w
    out[..., 3:] = p - 0.5 * wxp + k * cross(w, wxp)
    return out


def se3_log_derivative(xi: np.ndarray) -> np.ndarray:
    """``(..., 6, 6)`` inverse right Jacobians: ``log(exp(xi) exp(d)) = xi + J d + O(d^2)``.

    ``J = [[A, 0], [-A Q A, A]]`` with ``A = Jr^-1(omega) = I + W/2 + k W^2`` and ``Q`` the
    translation block of the right Jacobian of SE(3), Barfoot's ``Q(-omega, -v)``.
    """
    xi = np.asarray(xi, dtype=float)
    w, v = -xi[..., :3], -xi[..., 3:]
    t2 = np.sum(w * w, axis=-1)
    W, V = skew(w), skew(v)
    W2 = W @ W
    k = _k_log(t2)[..., None, None]
    A = np.eye(3) - 0.5 * W + k * W2  # Jr^-1(omega) = I + [omega]/2 + k [omega]^2, W = -[omega]
    c1, c2, c3 = _q_coefficients(t2)
    WV, VW = W @ V, V @ W
    WVW = WV @ W
    Q = (0.5 * V + c1[..., None, None] * (WV + VW + WVW)
         + c2[..., None, None] * (W @ WV + VW @ W - 3.0 * WVW)
         + c3[..., None, None] * (WVW @ W + W @ WVW))
    J = np.zeros((*xi.shape[:-1], 6, 6))
    J[..., :3, :3] = A
    J[..., 3:, 3:] = A
    J[..., 3:, :3] = -A @ Q @ A
    return J


def se3_adjoint(T: np.ndarray) -> np.ndarray:
    """``(..., 6, 6)`` adjoints in ``[omega, v]`` order: ``T exp(xi) = exp(Ad xi) T``."""
    R = T[..., :3, :3]
    Ad = np.zeros((*T.shape[:-2], 6, 6))
    Ad[..., :3, :3] = R
    Ad[..., 3:, 3:] = R
    Ad[..., 3:, :3] = skew(T[..., :3, 3]) @ R
    return Ad


def information_rows(sqrt_information: np.ndarray, adjoint_grasp_object: np.ndarray) -> np.ndarray:
    """``(3n, 6)`` whitened Jacobian at zero residual: rows ``-W_k P Ad(inv(T_object_grasp_k))``.

    Args:
        sqrt_information: ``(n, 3)`` whitening weights ``[1/sr, 1/sr, 1/st]``.
        adjoint_grasp_object: ``(n, 6, 6)`` adjoints of ``inv(T_object_grasp)``.
    """
    w = sqrt_information.reshape(-1, 3)
    Ad = adjoint_grasp_object.reshape(-1, 6, 6)
    return (-w[:, :, None] * Ad[:, _PINNED]).reshape(-1, 6)


def pinned_residuals(
    T_ref_object: np.ndarray,
    T_grasp_object: np.ndarray,
    T_ref_grasp: np.ndarray,
    sqrt_information: np.ndarray,
    *,
    jacobian: bool = False,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Whitened grasp residuals of :func:`estimator.grasp_residual`, for stacks of problems.

    Args:
        T_ref_object: ``(..., 4, 4)`` candidate object poses, reference frame, m.
        T_grasp_object: ``(..., n, 4, 4)`` inverses of the planned jaw poses
            ``inv(T_object_grasp)``, m (broadcast against the leading axes).
        T_ref_grasp: ``(..., n, 4, 4)`` measured jaw poses, reference frame, m.
        sqrt_information: ``(..., n, 3)`` whitening weights ``[1/sr, 1/sr, 1/st]``.
        jacobian: Also return the derivative with respect to ``T_ref_object @ exp(xi)``.

    Returns:
        ``(..., n, 3)`` whitened residuals; with ``jacobian=True`` also ``(..., n, 3, 6)``.
    """
    X = T_ref_object[..., None, :, :]
    E = T_grasp_object @ inverse(X) @ T_ref_grasp
    e = se3_log(E)
    r = sqrt_information * e[..., _PINNED]
    if not jacobian:
        return r
    # inv(X exp(d) T_og) T_rg = E exp(-Ad(inv(T_rg) X) d): d log / d d = -Jr^-1(e) Ad(.)
    return r, sqrt_information[..., None] * _pinned_jacobian(e, inverse(T_ref_grasp) @ X)


def _pinned_jacobian(e: np.ndarray, A: np.ndarray) -> np.ndarray:
    """The pinned rows of ``-se3_log_derivative(e) @ se3_adjoint(A)``, ``(..., 3, 6)``.

    Only three rows of ``Jr^-1(e) = [[M, 0], [-M Q M, M]]`` are needed (``omega_x``,
    ``omega_z``, ``v_y``), and ``Q`` enters through one row, ``u^T Q`` with ``u = M[1]``: a row
    vector times the skew matrices ``W = [-omega]x``, ``V = [-v]x`` is a cross product
    (``x^T [a]x = x × a``), so no 3x3 product is formed but the last one. The adjoint has the
    structure ``[[R, 0], [[t]x R, R]]``. Tested against the full product.
    """
    w, v = -e[..., :3], -e[..., 3:]
    t2 = np.sum(w * w, axis=-1)
    k = _k_log(t2)
    c1, c2, c3 = _q_coefficients(t2)
    # M = I - W/2 + k W^2 with W^2 = w w^T - |w|^2 I.
    M = (k[..., None, None] * w[..., :, None] * w[..., None, :]
         + (1.0 - k * t2)[..., None, None] * np.eye(3) - 0.5 * skew(w))
    u = M[..., 1, :]
    uW, uV = cross(u, w), cross(u, v)
    uWW, uWV, uVW = cross(uW, w), cross(uW, v), cross(uV, w)
    uWVW = cross(uWV, w)
    uWWV, uVWW = cross(uWW, v), cross(uVW, w)
    q = (0.5 * uV + c1[..., None] * (uWV + uVW + uWVW)
         + c2[..., None] * (uWWV + uVWW - 3.0 * uWVW)
         + c3[..., None] * (cross(uWVW, w) + cross(uWWV, w)))
    # alpha = -(q^T M) = -(q + (q^T W) (-1/2) + k (q^T W) W).
    qW = cross(q, w)
    alpha = -(q - 0.5 * qW + k[..., None] * (cross(qW, w)))
    R, p = A[..., :3, :3], A[..., :3, 3]
    G = np.empty((*e.shape[:-1], 3, 3))
    G[..., 0, :] = M[..., 0, :]
    G[..., 1, :] = M[..., 2, :]
    G[..., 2, :] = alpha + cross(u, p)
    H = np.zeros((*e.shape[:-1], 3, 6))
    H[..., :3] = -(G @ R)
    H[..., 2, 3:] = -(u[..., None, :] @ R)[..., 0, :]
    return H


def exact_pose(
    axes_object: np.ndarray,
    axes_ref: np.ndarray,
    p_object_grasp: np.ndarray,
    p_ref_grasp: np.ndarray,
    sigma_rotation: np.ndarray,
    sigma_translation: np.ndarray,
) -> np.ndarray:
    """The exact closed form of :func:`estimator.estimate_exact` for stacks of grasp sets.

    Rotation: weighted Kabsch (Wahba) on the jaw axes, ``R = argmin sum w_k |b_k - R a_k|^2``
    with ``w_k = 1/sigma_rot_k^2``, from the SVD of ``B = sum w_k b_k a_k^T``. Position: the
    offsets along the rotated axes ``n_k = R a_k``, ``n_k . p = n_k . (p_ref_grasp_k - R
    p_object_grasp_k)``, by weighted least squares (normal equations, weights ``1/sigma_t``).

    Args:
        axes_object: ``(..., n, 3)`` planned jaw axes, object frame.
        axes_ref: ``(..., n, 3)`` measured jaw axes, reference frame.
        p_object_grasp: ``(..., n, 3)`` planned jaw origins, object frame, m.
        p_ref_grasp: ``(..., n, 3)`` measured jaw origins, reference frame, m.
        sigma_rotation: ``(..., n)`` tilt stds, rad.
        sigma_translation: ``(..., n)`` offset stds, m.

    Returns:
        ``(..., 4, 4)`` object poses in the reference frame, m. The caller checks that the axes
        span 3-D (:func:`estimator.check_spanning`).
    """
    w_rot = 1.0 / sigma_rotation**2
    B = np.swapaxes(axes_ref * w_rot[..., None], -1, -2) @ axes_object
    U, _, Vt = np.linalg.svd(B)
    D = np.ones((*B.shape[:-2], 3))
    D[..., 2] = np.sign(np.linalg.det(U @ Vt))
    R = (U * D[..., None, :]) @ Vt
    n = axes_object @ np.swapaxes(R, -1, -2)
    rhs = np.sum(n * (p_ref_grasp - p_object_grasp @ np.swapaxes(R, -1, -2)), axis=-1)
    w2 = (1.0 / sigma_translation**2)[..., None]
    Nw = np.swapaxes(n * w2, -1, -2)
    p = np.linalg.solve(Nw @ n, (Nw @ rhs[..., None]))[..., 0]
    T = np.zeros((*R.shape[:-2], 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T
