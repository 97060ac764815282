"""Observability of the pose from the planned grasps: the whitened Jacobian and its rank.

Observability is a property of the planned grasps: it is judged on the Jacobian at zero
residual, ``J_k = -W_k P Ad(inv(T_object_grasp_k))`` (``P`` the pinned rows, ``W_k`` the
whitening), whose singular values (a prior adds its whitener) are reported. The Jacobian at an
estimate differs by terms of the size of the residual rotations (1e-3), which would hide a
structural degeneracy behind a small but nonzero singular value. A singular value below
``rank_tol`` times the largest marks an unobservable direction; its right singular vector is a
body twist, described in words ("translation along object z", "rotation about object x
through [0, -70, 12.5] mm").

This module is below both :mod:`estimator.problem` (which refuses unobservable problems before
a solve) and :mod:`estimator.diagnostics` (which reports the singular values), so that neither
imports the other.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from estimator import kernels
from estimator.errors import UnobservableError
from estimator.measurement import grasp_residual
from estimator.types import GraspObservation

if TYPE_CHECKING:
    from estimator.problem import PosePrior

__all__ = [
    "RANK_TOL",
    "Observability",
    "checked_observability",
    "describe_twist",
    "information_jacobian",
    "observability",
    "require_observable",
    "stacked_jacobian",
    "unobservable_error",
]

#: Relative singular value of the whitened Jacobian below which a direction is unobservable.
RANK_TOL = 1e-9
_AXES = ("x", "y", "z")


def information_jacobian(
    observations: Sequence[GraspObservation], prior: PosePrior | None = None
) -> np.ndarray:
    """Whitened ``(3N [+6], 6)`` Jacobian at zero residual: it depends on the planned grasps only.

    ``J^T J`` is the Fisher information of the body perturbation ``[omega, v]`` of the pose.
    """
    J0 = kernels.information_rows(np.array([o.sqrt_information for o in observations]),
                                  np.array([o.adjoint_grasp_object for o in observations]))
    return J0 if prior is None else np.vstack([J0, prior.whitener])


def stacked_jacobian(
    T_ref_object: np.ndarray,
    observations: Sequence[GraspObservation],
    prior: PosePrior | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Whitened residuals and Jacobian of all grasps (then the prior) at ``T_ref_object``.

    Returns:
        ``(3N [+6],) float`` residuals and their ``(3N [+6], 6)`` Jacobian with respect to the
        body perturbation ``T_ref_object @ exp(xi)``, ``xi = [omega, v]``.
    """
    n = len(observations)
    m = 3 * n + (6 if prior is not None else 0)
    r_all, J_all = np.empty(m), np.empty((m, 6))
    for k, o in enumerate(observations):
        r_all[3 * k : 3 * k + 3], J_all[3 * k : 3 * k + 3] = grasp_residual(
            T_ref_object, o, jacobian=True
        )
    if prior is not None:
        r_all[3 * n :], J_all[3 * n :] = prior.residual(T_ref_object)
    return r_all, J_all


def _axis_words(u: np.ndarray) -> str:
    u = u / np.linalg.norm(u)
    k = int(np.argmax(np.abs(u)))
    if abs(u[k]) > 0.999:
        return f"object {_AXES[k]}"
    u = u * np.sign(u[k])
    order = np.argsort(-np.abs(u))
    terms = [f"{u[i]:+.3f} object {_AXES[i]}" for i in order if abs(u[i]) >= 0.01]
    return "(" + " ".join(terms).lstrip("+") + ")"


def describe_twist(xi: np.ndarray) -> str:
    """A body twist ``[omega, v]`` (object frame) in words.

    A pure translation reads "translation along object z"; a twist with rotation reads
    "rotation about object x through [x, y, z] mm", the axis of the screw, with its pitch when
    the motion also slides along the axis. Axes that are not an object axis are given by their
    dominant components, e.g. "(0.707 object x +0.707 object y)".
    """
    xi = np.asarray(xi, dtype=float)
    w, v = xi[:3], xi[3:]
    nw = float(np.linalg.norm(w))
    if nw <= 1e-6 * float(np.linalg.norm(xi)):
        return f"translation along {_axis_words(v)}"
    text = f"rotation about {_axis_words(w)}"
    # Points p with velocity w x p + v parallel to w: q = w x v / |w|^2, pitch (w . v)/|w|^2.
    q = np.cross(w, v) / nw**2
    pitch = float(w @ v) / nw**2
    if np.linalg.norm(q) > 1e-6:
        text += " through [" + ", ".join(f"{c * 1e3:.4g}" for c in q) + "] mm"
    if abs(pitch) > 1e-9:
        text += f" with {pitch * 1e3:.4g} mm/rad translation along it"
    return text


def _readable_null_space(N: np.ndarray) -> np.ndarray:
    """Rotate an orthonormal null-space basis so that it reads best.

    Pure translations separate out and, among them, object axes come first (any basis of the
    space is as correct).
    """
    if N.shape[1] == 0:
        return N
    _, s, Vt = np.linalg.svd(N[:3], full_matrices=True)
    N = N @ Vt.T
    n_rot = int(np.sum(s > 1e-6))
    trans = N[:, n_rot:]
    if trans.shape[1] > 0:
        V = trans[3:]
        P = V @ V.T
        picked: list[np.ndarray] = []
        for i in np.argsort(-np.diag(P)):
            u = P[:, i].copy()
            for b in picked:
                u -= (b @ u) * b
            if np.linalg.norm(u) > 1e-6 and len(picked) < V.shape[1]:
                picked.append(u / np.linalg.norm(u))
        trans = np.vstack([np.zeros((3, len(picked))), np.array(picked).T])
    return np.hstack([N[:, :n_rot], trans])


def observability(
    J: np.ndarray, rank_tol: float, *, equilibrate: bool = False
) -> tuple[np.ndarray, int, np.ndarray]:
    """Singular values, numerical rank and readable null space of ``J``.

    ``equilibrate=True`` is for the exact Jacobian at zero residual (structural zeros): a
    rank found deficient is checked again with unit rows and columns.
    """
    _, s, Vt = np.linalg.svd(J, full_matrices=True)
    s6 = np.zeros(6)
    s6[: len(s)] = s
    rank = int(np.sum(s6 > rank_tol * s6[0])) if s6[0] > 0 else 0
    if equilibrate and rank < 6 and s6[0] > 0 and _equilibrated_rank(J, rank_tol) == 6:
        # Issue 11: sigmas of very different sizes (1e-9 m beside 10 rad) make a well-posed
        # problem look rank deficient; rank is invariant to row and column scaling.
        rank = 6
    return s6, rank, _readable_null_space(Vt[rank:].T)


def _equilibrated_rank(J: np.ndarray, rank_tol: float) -> int:
    """Numerical rank of ``J`` with unit rows and then unit columns (same exact rank)."""
    rows = np.linalg.norm(J, axis=1)
    J = J[rows > 0] / rows[rows > 0, None]
    cols = np.linalg.norm(J, axis=0)
    if not np.all(cols > 0):
        return int(np.sum(cols > 0))
    s = np.linalg.svd(J / cols, compute_uv=False)
    return int(np.sum(s > rank_tol * s[0]))


def require_observable(
    observations: Sequence[GraspObservation],
    prior: PosePrior | None = None,
    *,
    rank_tol: float = RANK_TOL,
) -> None:
    """Raise unless the grasps (and prior) make all six pose coordinates observable.

    Raises:
        UnobservableError: Naming each unobservable direction in words; ``.directions`` holds
            them as ``(6, k)`` body twists.
    """
    checked_observability(observations, prior, rank_tol)


#: What :func:`checked_observability` found: ``(J0, singular values, rank, null space)``.
Observability = tuple[np.ndarray, np.ndarray, int, np.ndarray]


def checked_observability(
    observations: Sequence[GraspObservation], prior: PosePrior | None, rank_tol: float
) -> Observability:
    """:func:`require_observable`, returning what it computed (for the diagnostics).

    Raises:
        UnobservableError: As :func:`require_observable`.
    """
    J0 = information_jacobian(observations, prior)
    s, rank, N = observability(J0, rank_tol, equilibrate=True)
    if rank < 6:
        raise unobservable_error(
            f"the {len(observations)} grasps do not pin the pose", s, N,
            "add a grasp whose jaw axis breaks the degeneracy, or give a prior")
    return J0, s, rank, N


def unobservable_error(what: str, s: np.ndarray, N: np.ndarray, hint: str) -> UnobservableError:
    """The :class:`UnobservableError` of a rank-deficient problem, its directions in words.

    Args:
        what: What does not pin what, e.g. ``"the 3 grasps do not pin the pose"``.
        s: ``(6,) float``, the singular values (equilibrated, as :func:`observability` gives).
        N: ``(6, k) float``, the null space: one body twist per unobservable direction.
        hint: What would fix it, one clause.
    """
    words = "; ".join(describe_twist(N[:, i]) for i in range(N.shape[1]))
    # abs: a zero singular value from LAPACK can print as "-0.".
    values = np.array2string(np.abs(s), precision=3)
    return UnobservableError(
        f"{what}: {N.shape[1]} unobservable direction(s): {words} (singular values {values}); "
        f"{hint}",
        directions=N,
    )
