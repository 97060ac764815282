"""SE(3) helpers on 4x4 homogeneous matrices, in GTSAM's Pose3 conventions.

Tangent vectors are body (right) perturbations ``T = T_hat @ exp(xi)`` with
``xi = [omega (rad), v (m)]``, rotation first. The exponential, logarithm and its derivative are
GTSAM's (``gtsam.Pose3.Expmap`` / ``Logmap`` / ``LogmapDerivative``), computed in numpy by
:mod:`estimator.kernels` (tests check them against GTSAM), so that every back end shares them and
none needs GTSAM imported.
"""

from __future__ import annotations

import math

import numpy as np

from estimator import kernels
from estimator.errors import InvalidPoseError

__all__ = [
    "adjoint",
    "exp",
    "inverse",
    "log",
    "log_components",
    "log_derivative",
    "make_pose",
    "orthonormalized",
    "random_rotation",
    "relative_error",
    "rotation_angle",
    "skew",
    "validate_pose",
    "validate_poses",
]

#: Default tolerance on ``max|R^T R - I|`` for a rotation to count as orthonormal.
ORTHONORMAL_TOL = 1e-6


def validate_pose(T: object, name: str = "T", *, tol: float = ORTHONORMAL_TOL) -> np.ndarray:
    """Check that ``T`` is a rigid transform and return it as a float array.

    Args:
        T: Candidate ``(4, 4)`` homogeneous transform (any array-like).
        name: Name used in error messages (``"T_ref_grasp[2]"``).
        tol: Tolerance on ``max|R^T R - I|`` and on the last row.

    Returns:
        ``(4, 4) float64`` copy of ``T``.

    Raises:
        InvalidPoseError: If the shape is not (4, 4), an entry is not finite, the rotation block
            is not orthonormal with determinant +1 within ``tol``, or the last row is not
            ``[0, 0, 0, 1]``.
    """
    try:
        A = np.array(T, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidPoseError(f"{name} is not a numeric array: {T!r}") from exc
    if A.shape != (4, 4):
        raise InvalidPoseError(f"{name} must have shape (4, 4), got {A.shape}")
    # Scalar arithmetic: this runs on every pose of every observation.
    rows = A.tolist()
    if not all(math.isfinite(x) for row in rows for x in row):
        bad = np.argwhere(~np.isfinite(A)).tolist()
        raise InvalidPoseError(f"{name} has non-finite entries at {bad}: {rows}")
    l0, l1, l2, l3 = rows[3]
    if max(abs(l0), abs(l1), abs(l2), abs(l3 - 1.0)) > tol:
        raise InvalidPoseError(f"{name} last row must be [0, 0, 0, 1], got {rows[3]}")
    (a, b, c, _), (d, e, f, _), (g, h, i, _) = rows[:3]
    # R^T R - I, its six distinct entries (columns (a d g), (b e h), (c f i)).
    err = max(abs(a * a + d * d + g * g - 1.0), abs(b * b + e * e + h * h - 1.0),
              abs(c * c + f * f + i * i - 1.0), abs(a * b + d * e + g * h),
              abs(a * c + d * f + g * i), abs(b * c + e * f + h * i))
    if err > tol:
        R = A[:3, :3]
        raise InvalidPoseError(
            f"{name} rotation is not orthonormal: max|R^T R - I| = {err:.3g} > {tol:.1g}; "
            f"R = {R.tolist()}"
        )
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if det < 0:
        raise InvalidPoseError(
            f"{name} rotation is a reflection (det = {det:.6g}): {A[:3, :3].tolist()}"
        )
    return A


def validate_poses(T: object, name: str = "T", *, tol: float = ORTHONORMAL_TOL) -> np.ndarray:
    """:func:`validate_pose` on a stack: the same checks in array operations.

    Args:
        T: Candidate ``(..., 4, 4)`` homogeneous transforms (any array-like).
        name: Name used in error messages; a bad pose is named with its index
            (``"T_ref_grasp[12, 2]"``).
        tol: Tolerance on ``max|R^T R - I|`` and on the last row.

    Returns:
        ``(..., 4, 4) float64`` copy of ``T``.

    Raises:
        InvalidPoseError: :func:`validate_pose`'s error for the first pose that fails it.
    """
    try:
        A = np.array(T, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidPoseError(f"{name} is not a numeric array: {exc}") from exc
    if A.ndim < 2 or A.shape[-2:] != (4, 4):
        raise InvalidPoseError(f"{name} must have shape (..., 4, 4), got {A.shape}")
    R = A[..., :3, :3]
    with np.errstate(invalid="ignore", over="ignore"):
        err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-2, -1))
        row = np.abs(A[..., 3, :] - [0.0, 0.0, 0.0, 1.0]).max(axis=-1)
        ok = ((err <= tol) & (row <= tol) & (np.linalg.det(R) > 0.0)
              & np.isfinite(A).all(axis=(-2, -1)))
    # The scalar check decides (and words the error): a pose at the tolerance may round to the
    # other side in the array arithmetic.
    for index in np.argwhere(~ok):
        validate_pose(A[tuple(index)], f"{name}[{', '.join(map(str, index))}]", tol=tol)
    return A


#: Default ``max|R^T R - I|`` that :func:`orthonormalized` repairs: a rotation printed to four
#: or five decimals (1e-5 after rounding), not a matrix that is not a rotation.
ROUNDED_TOL = 1e-4


def orthonormalized(T: object, tol: float = ROUNDED_TOL, name: str = "T") -> np.ndarray:
    """A ``(4, 4)`` pose whose rotation, rounded (printed, logged), is projected back onto SO(3).

    The explicit way to use a pose read from a printout: ``GraspObservation`` itself accepts
    ``max|R^T R - I|`` up to :data:`ORTHONORMAL_TOL` only. The projection is the nearest
    rotation in the Frobenius norm (SVD, determinant +1); the translation and last row are kept.

    Args:
        T: ``(4, 4)`` array-like.
        tol: Largest ``max|R^T R - I|`` repaired (default :data:`ROUNDED_TOL`, 1e-4).
        name: Name for the error message.

    Returns:
        ``(4, 4) float``, a rigid transform (checked by :func:`validate_pose`).

    Raises:
        InvalidPoseError: If ``T`` is not a finite (4, 4) array with last row ``[0, 0, 0, 1]``,
            or its rotation is further than ``tol`` from orthonormal (or a reflection).
    """
    try:
        A = np.array(T, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InvalidPoseError(f"{name} is not a numeric array: {exc}") from exc
    if A.shape == (4, 4) and np.all(np.isfinite(A)):
        R = A[:3, :3]
        err = float(np.max(np.abs(R.T @ R - np.eye(3))))
        if err <= tol and np.linalg.det(R) > 0:
            U, _, Vt = np.linalg.svd(R)
            A[:3, :3] = U @ Vt
    return validate_pose(A, name)


def make_pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Build ``(4, 4)`` from a ``(3, 3)`` rotation and a ``(3,)`` translation (metres)."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A ``(3, 3)`` rotation drawn uniformly from SO(3) (a normalised Gaussian quaternion).

    The same draws as ``scipy.spatial.transform.Rotation.random(random_state=rng)
    .as_matrix()`` (four normals, scalar last; equal to rounding), in a tenth of its time and
    without importing :mod:`scipy.spatial` (~0.4 s): Monte Carlo studies draw one per trial.
    """
    x, y, z, w = rng.normal(size=4).tolist()
    n = 1.0 / math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x * n, y * n, z * n, w * n
    return np.array([
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
        [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
        [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
    ])


def inverse(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform: ``inverse(T_a_b) = T_b_a``.

    In scalar arithmetic: it is on the path of every residual, where numpy's per-call overhead
    would be most of its time.
    """
    (r00, r01, r02, p0), (r10, r11, r12, p1), (r20, r21, r22, p2) = (
        np.asarray(T, dtype=float)[:3, :4].tolist())
    return np.array([[r00, r10, r20, -(r00 * p0 + r10 * p1 + r20 * p2)],
                     [r01, r11, r21, -(r01 * p0 + r11 * p1 + r21 * p2)],
                     [r02, r12, r22, -(r02 * p0 + r12 * p1 + r22 * p2)],
                     [0.0, 0.0, 0.0, 1.0]])


def rotation_angle(R: np.ndarray) -> float:
    """Angle of a rotation matrix, rad in ``[0, pi]``, accurate near 0 and near pi.

    The norm of :func:`estimator.kernels.so3_log` (an ``atan2`` form): unlike ``acos`` of the
    trace alone (which floors at ~1e-8 rad) it resolves angles down to the rounding of ``R``.
    """
    return float(np.linalg.norm(kernels.so3_log(np.asarray(R, dtype=float)[:3, :3])))


def relative_error(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """How far pose ``T_b`` is from ``T_a``: ``(position m, rotation rad)``.

    The position error is the distance between the two origins (in the common frame of both
    poses); the rotation error is the angle of ``R_a^T R_b`` (:func:`rotation_angle`). This is
    the error every table and test of the library reports for an estimate against its truth.

    Args:
        T_a: ``(4, 4)`` reference pose (e.g. the truth).
        T_b: ``(4, 4)`` pose compared with it (e.g. an estimate), same frame.
    """
    T_a, T_b = np.asarray(T_a, dtype=float), np.asarray(T_b, dtype=float)
    return (float(np.linalg.norm(T_b[:3, 3] - T_a[:3, 3])),
            rotation_angle(T_a[:3, :3].T @ T_b[:3, :3]))


def skew(w: np.ndarray) -> np.ndarray:
    """``(3, 3)`` matrix ``[w]x`` such that ``[w]x @ u = w × u``."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def exp(xi: np.ndarray) -> np.ndarray:
    """Exponential map: ``(6,)`` tangent ``[omega, v]`` to a ``(4, 4)`` transform.

    :func:`estimator.kernels.se3_exp` for one tangent, in scalar arithmetic (numpy's per-call
    overhead would be most of the time here).
    """
    w0, w1, w2, v0, v1, v2 = np.asarray(xi, dtype=float).reshape(6).tolist()
    a, b, c = kernels.exp_coefficients(w0 * w0 + w1 * w1 + w2 * w2)
    # W = [w]x, W2 = W @ W = w w^T - |w|^2 I.
    q00, q11, q22 = -(w1 * w1 + w2 * w2), -(w0 * w0 + w2 * w2), -(w0 * w0 + w1 * w1)
    q01, q02, q12 = w0 * w1, w0 * w2, w1 * w2
    V = ((1.0 + c * q00, -b * w2 + c * q01, b * w1 + c * q02),
         (b * w2 + c * q01, 1.0 + c * q11, -b * w0 + c * q12),
         (-b * w1 + c * q02, b * w0 + c * q12, 1.0 + c * q22))
    p = [r[0] * v0 + r[1] * v1 + r[2] * v2 for r in V]
    return np.array([
        [1.0 + b * q00, -a * w2 + b * q01, a * w1 + b * q02, p[0]],
        [a * w2 + b * q01, 1.0 + b * q11, -a * w0 + b * q12, p[1]],
        [-a * w1 + b * q02, a * w0 + b * q12, 1.0 + b * q22, p[2]],
        [0.0, 0.0, 0.0, 1.0],
    ])


def log(T: np.ndarray) -> np.ndarray:
    """Logarithm map: ``(4, 4)`` transform to its ``(6,)`` tangent ``[omega, v]``.

    :func:`estimator.kernels.se3_log` for one pose, in scalar arithmetic (near a half turn, where
    the axis is read from ``R + R^T``, the kernel itself).
    """
    T = np.asarray(T, dtype=float)
    out = log_components(T.reshape(4, 4)[:3].tolist())
    return kernels.se3_log(T.reshape(4, 4)) if out is None else np.array(out)


def log_components(rows: list) -> tuple[float, ...] | None:
    """:func:`log` of the top three rows ``[[r00, r01, r02, p0], ...]`` of a transform, as floats.

    The scalar arithmetic every few-grasp residual shares; ``None`` near a half turn
    (``cos < kernels.NEAR_PI``), where the caller takes :func:`estimator.kernels.se3_log`.
    """
    (r00, r01, r02, p0), (r10, r11, r12, p1), (r20, r21, r22, p2) = rows
    c = 0.5 * (r00 + r11 + r22 - 1.0)
    if c < kernels.NEAR_PI:
        return None
    s0, s1, s2 = 0.5 * (r21 - r12), 0.5 * (r02 - r20), 0.5 * (r10 - r01)
    sn = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
    ratio = math.atan2(sn, c) / sn if sn > 0.0 else 1.0
    w0, w1, w2 = ratio * s0, ratio * s1, ratio * s2
    k = kernels.log_coefficient(w0 * w0 + w1 * w1 + w2 * w2)
    x0, x1, x2 = w1 * p2 - w2 * p1, w2 * p0 - w0 * p2, w0 * p1 - w1 * p0  # w x p
    y0, y1, y2 = w1 * x2 - w2 * x1, w2 * x0 - w0 * x2, w0 * x1 - w1 * x0  # w x (w x p)
    return (w0, w1, w2, p0 - 0.5 * x0 + k * y0, p1 - 0.5 * x1 + k * y1,
            p2 - 0.5 * x2 + k * y2)


def log_derivative(xi: np.ndarray) -> np.ndarray:
    """``(6, 6)`` inverse right Jacobian: ``log(exp(xi) @ exp(d)) ≈ xi + J @ d``."""
    return kernels.se3_log_derivative(np.asarray(xi, dtype=float).reshape(6))


def adjoint(T: np.ndarray) -> np.ndarray:
    """``(6, 6)`` adjoint of ``T`` in ``[omega, v]`` order: ``T exp(xi) = exp(Ad xi) T``.

    ``[[R, 0], [[p]x R, R]]``, in scalar arithmetic (every observation computes one).
    """
    (r00, r01, r02, p0), (r10, r11, r12, p1), (r20, r21, r22, p2) = (
        np.asarray(T, dtype=float)[:3, :4].tolist())
    # [p]x R, row by row: [p]x = [[0, -p2, p1], [p2, 0, -p0], [-p1, p0, 0]].
    t00, t01, t02 = p1 * r20 - p2 * r10, p1 * r21 - p2 * r11, p1 * r22 - p2 * r12
    t10, t11, t12 = p2 * r00 - p0 * r20, p2 * r01 - p0 * r21, p2 * r02 - p0 * r22
    t20, t21, t22 = p0 * r10 - p1 * r00, p0 * r11 - p1 * r01, p0 * r12 - p1 * r02
    return np.array([[r00, r01, r02, 0.0, 0.0, 0.0], [r10, r11, r12, 0.0, 0.0, 0.0],
                     [r20, r21, r22, 0.0, 0.0, 0.0], [t00, t01, t02, r00, r01, r02],
                     [t10, t11, t12, r10, r11, r12], [t20, t21, t22, r20, r21, r22]])
