"""Least-squares algebra that survives badly scaled but well-posed problems (issue 11).

The whitened Jacobian's columns are rotations (lever arm / sigma) and translations (1 / sigma):
with sigmas of very different sizes (1e-9 m beside 10 rad) their norms differ by 1e10 and more,
``J^T J`` has a condition number beyond 1e20 and a plain solve or Cholesky (GTSAM's
``Marginals``) fails although the problem is well posed. Here the columns are scaled to unit
norm (Jacobi), which removes the part of the conditioning due to units, and the scaled system is
solved by QR, which does not square what remains (the normal equations would); the scaling is
undone on the result.

Every function is batched over leading axes.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

__all__ = [
    "NORMAL_EQUATIONS_COND",
    "scaled_condition",
    "scaled_covariance",
    "scaled_gauss_newton_step",
]


def _column_scale(J: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(J, axis=-2)
    return 1.0 / np.where(d > 0, d, 1.0)


def scaled_gauss_newton_step(J: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``(..., k)`` step ``dx`` minimising ``|r + J dx|``, by column-scaled QR.

    Args:
        J: ``(..., m, k)`` Jacobian.
        r: ``(..., m)`` residual.
    """
    D = _column_scale(J)
    Q, R = np.linalg.qr(J * D[..., None, :])
    y = -np.linalg.solve(R, np.swapaxes(Q, -1, -2) @ r[..., None])[..., 0]
    return D * y


#: Column-scaled condition number below which :func:`scaled_covariance` may square it.
NORMAL_EQUATIONS_COND = 30.0


def scaled_condition(J: np.ndarray) -> float:
    """Condition number of ``J`` with unit columns (``inf`` if rank deficient)."""
    s = np.linalg.svd(J * _column_scale(J)[..., None, :], compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


@functools.cache
def _lapack() -> Any:
    """``scipy.linalg.lapack``, imported on first use (``import estimator`` does not load it)."""
    from scipy.linalg import lapack

    return lapack


def _spd_inverse(H: np.ndarray) -> np.ndarray | None:
    """Symmetric ``inv(H)`` of one ``(k, k)`` positive-definite matrix by Cholesky, else ``None``.

    LAPACK directly: for the 6 x 6 of a single estimate the call overhead of ``np.linalg.inv``
    is most of the covariance's cost. With ``H = U^T U`` (``potrf``, the lower triangle zeroed)
    and ``V = inv(U)`` (``trtri``, upper triangular), ``inv(H) = V V^T``: one product, whose
    entries ``(i, j)`` and ``(j, i)`` are the same dot product, so it is symmetric as computed
    (tested) without the triangle copy that ``potri`` needs.
    """
    lapack = _lapack()
    U, info = lapack.dpotrf(H, 0, 1)  # upper, the other triangle zeroed
    if info != 0:
        return None
    V, info = lapack.dtrtri(U, 0)
    if info != 0:
        return None
    return V @ V.T


def scaled_covariance(J: np.ndarray, *, normal_equations: bool = False) -> np.ndarray:
    """``(..., k, k)`` symmetric ``inv(J^T J)`` by column-scaled QR.

    Args:
        J: ``(..., m, k)`` whitened Jacobian of full column rank.
        normal_equations: The caller knows that the column-scaled ``J`` has a condition number
            below :data:`NORMAL_EQUATIONS_COND` (e.g. from the planned grasps, see
            :attr:`estimator.grasp_stack.PlannedGeometry.well_conditioned`): invert the scaled
            normal matrix instead of a QR factor, which squares that condition number (below
            1e3: an error below 1e-13 relative) at a third of the cost.
    """
    if normal_equations:
        A = np.swapaxes(J, -1, -2) @ J
        if A.ndim == 2:
            # Cholesky needs no explicit scaling: without pivoting, its rounding errors (and
            # those of the triangular inverse) are bounded relative to sqrt(A_ii A_jj), the
            # same bound for any diagonal scaling of A (van der Sluis), so it succeeds and is
            # accurate whenever it would be on the column-scaled matrix.
            C = _spd_inverse(A)
            if C is not None:
                return C
        # The column norms are the square roots of the normal matrix's diagonal.
        d = 1.0 / np.sqrt(np.diagonal(A, axis1=-2, axis2=-1))
        DD = d[..., :, None] * d[..., None, :]
        C = np.linalg.inv(A * DD) * DD
    else:
        D = _column_scale(J)
        R_inv = np.linalg.inv(np.linalg.qr(J * D[..., None, :], mode="r"))
        C = (R_inv @ np.swapaxes(R_inv, -1, -2)) * D[..., :, None] * D[..., None, :]
    return 0.5 * (C + np.swapaxes(C, -1, -2))
