"""How much an estimate can be trusted: observability of the pose and a slip test per grasp.

Everything here works on the linearised, whitened problem at an estimate: the stacked
``(3N, 6)`` Jacobian ``J`` of :func:`estimator.grasp_residual` (body perturbation
``[omega, v]``, object frame) and the residuals ``r`` (dimensionless).

Observability (the rank of the whitened Jacobian at zero residual, and the unobservable
directions in words) is :mod:`estimator.observability`'s; the diagnostics report it.

Slip test. At a least-squares optimum the residuals are ``r = (I - H) n`` with the hat matrix
``H = J (J^T J)^-1 J^T`` (``J`` at the estimate), so a grasp's own residual has fewer than 3
degrees of freedom (with 3 grasps the offsets along the jaw axes have none: 3 offsets fix the
3 position unknowns). The per-grasp statistic used here is the leave-one-out innovation
chi-square

    q_k = r_k^T (I - H_kk)^+ r_k,    dof_k = rank(I - H_kk),

which equals the chi-square of grasp ``k``'s residual predicted by the fit to the other grasps,
in its own (known) covariance: ``chi2(dof_k)`` under the model, whatever ``N``. It has no dof
(cannot test) in the directions the other grasps cannot predict. Grasps are flagged by iterative
data snooping (Baarda): the grasp with the smallest p-value is flagged if it is below the
Šidák level ``1 - confidence^(1/m)`` (``m`` testable grasps, so that a consistent set is
flagged with probability ``1 - confidence``), removed (the fit is updated linearly) while the
rest stays observable, and the test repeats. A slip is attributed reliably only if at least
three grasps see it: with the paper's three orthogonal grasps each rotation is seen by two, so
a tilt slip fails the global test but is blamed on either of the two with equal odds. The
global test is the total chi-square with ``3N - 6`` dof (``3N`` with a prior).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from estimator import se3
from estimator.conditioning import scaled_covariance
from estimator.errors import UnattributableOutlierError, check_number
from estimator.geometry import check_observations
from estimator.observability import (
    RANK_TOL,
    Observability,
    describe_twist,
    information_jacobian,
    observability,
    stacked_jacobian,
)
from estimator.problem import PosePrior
from estimator.stats import chi2_sf
from estimator.types import GraspObservation, frozen_array

__all__ = ["DEFAULT_CONFIDENCE", "Diagnostics", "diagnose"]

#: Default confidence of the per-grasp slip test and of the global test.
DEFAULT_CONFIDENCE = 0.99
#: Eigenvalue of ``I - H_kk`` below which a residual direction of a grasp has no redundancy.
_REDUNDANCY_TOL = 1e-6



@dataclass(frozen=True, eq=False)
class Diagnostics:
    """Observability, consistency and solver figures of one estimate.

    Attributes:
        singular_values: ``(6,) float``, descending, of the whitened Jacobian at zero residual
            (with the prior's rows), see :func:`information_jacobian`.
        condition_number: Largest over smallest singular value (``inf`` if rank deficient).
        rank: Numerical rank of the whitened Jacobian.
        null_space: ``(6, 6 - rank) float``, unobservable body twists ``[omega, v]``.
        unobservable: The unobservable directions in words, one per column of ``null_space``.
        chi2: ``(N,) float``, per-grasp squared whitened residual (raw, not a test statistic).
        loo_chi2: ``(N,) float``, leave-one-out innovation chi-square of each grasp.
        loo_dof: ``(N,) int``, its degrees of freedom (0: the grasp cannot be tested).
        p_values: ``(N,) float``, ``P(chi2(loo_dof) > loo_chi2)`` (1 where ``loo_dof == 0``).
        redundancy: ``(N, 3) float``, diagonal of ``I - H``: how much of each residual component
            ``[omega_x, omega_z, v_y]`` the other grasps check (0: none, 1: fully).
        flagged: Indices of grasps flagged as slipped by data snooping, in the order found.
        confidence: Confidence of the tests.
        total_chi2: Sum of squared whitened residuals (grasps and prior).
        total_dof: Its degrees of freedom, ``3N - 6`` (``3N`` with a prior).
        total_p_value: ``P(chi2(total_dof) > total_chi2)``.
        iterations: Solver iterations, or ``None`` for a standalone diagnosis.
        final_cost: The solver's final objective (robust if a kernel was used; else
            ``total_chi2 / 2``).
        solve_time: Wall time of the solve in seconds, or ``None``.
        rejected: Grasps a robust kernel rejected (empty for least squares).
    """

    singular_values: np.ndarray
    condition_number: float
    rank: int
    null_space: np.ndarray
    unobservable: tuple[str, ...]
    chi2: np.ndarray
    loo_chi2: np.ndarray
    loo_dof: np.ndarray
    p_values: np.ndarray
    redundancy: np.ndarray
    flagged: tuple[int, ...]
    confidence: float
    total_chi2: float
    total_dof: int
    total_p_value: float
    iterations: int | None
    final_cost: float
    solve_time: float | None
    rejected: tuple[int, ...] = ()

    @property
    def reliability(self) -> Any:
        """The :class:`estimator.Reliability` of the estimate (computed on first access).

        Redundancy numbers, minimal detectable biases and separability of the grasps, and the
        attribution of an inconsistency (:attr:`state`), see :mod:`estimator.reliability`.
        ``None`` if the pose is unobservable.
        """
        # Not dataclass fields: (T_ref_object, observations, J0, prior), set by diagnose_linearised.
        context = self.__dict__.get("_context")
        if "_reliability" not in self.__dict__ and context is not None and self.rank == 6:
            from estimator.reliability import assess

            T_ref_object, obs, J0, prior = context
            object.__setattr__(self, "_reliability", assess(
                T_ref_object, obs, J0=J0, total_chi2=self.total_chi2, total_dof=self.total_dof,
                confidence=self.confidence, prior=prior, rejected=self.rejected))
        return self.__dict__.get("_reliability")

    @property
    def state(self) -> str:
        """One of :data:`estimator.reliability.STATES` (``"unobservable"`` if rank < 6)."""
        rel = self.reliability
        return "unobservable" if rel is None else rel.state

    def require_trusted(self) -> None:
        """Raise :class:`estimator.UnattributableOutlierError` unless the state is trusted.

        Trusted: ``"consistent"`` or ``"rejected_identified"``.
        """
        rel = self.reliability
        if rel is None:
            raise UnattributableOutlierError("the pose is unobservable: nothing can be checked")
        rel.require_trusted()

    @property
    def observable(self) -> bool:
        """Whether all six pose coordinates are observable."""
        return self.rank == 6

    @property
    def consistent(self) -> bool:
        """Whether the global chi-square test passes at ``confidence``."""
        return self.total_p_value >= 1.0 - self.confidence


def _information_inverse(J: np.ndarray, A_prior: np.ndarray) -> np.ndarray:
    """``inv(J^T J + A_prior)``; by column-scaled QR if the plain inverse is singular."""
    try:
        return np.linalg.inv(J.T @ J + A_prior)
    except np.linalg.LinAlgError:  # issue 11: badly scaled, well posed (module conditioning)
        pass
    if A_prior.any():
        J = np.vstack([J, np.linalg.cholesky(A_prior).T])
    return scaled_covariance(J)


def _scaled_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``A x = b`` for a symmetric positive-definite ``A``, Jacobi-scaled if singular as it is."""
    try:
        return np.linalg.solve(A, b)
    except np.linalg.LinAlgError:
        pass
    d = 1.0 / np.sqrt(np.diag(A))
    return d * np.linalg.lstsq(A * d[:, None] * d[None, :], d * b, rcond=None)[0]


def _loo(r: np.ndarray, J: np.ndarray, A_prior: np.ndarray, active: np.ndarray) -> tuple:
    """Leave-one-out statistics of the active grasps of a linearised fit.

    All grasps are handled at once as an ``(n, 3, 3)`` stack; inactive ones are zeroed after.
    """
    n = len(active)
    every = bool(active.all())
    Ja = J if every else J[np.repeat(active, 3)]
    P = _information_inverse(Ja, A_prior)
    Jk = J.reshape(n, 3, 6)
    S = np.eye(3) - Jk @ P @ Jk.transpose(0, 2, 1)
    lam, U = np.linalg.eigh(0.5 * (S + S.transpose(0, 2, 1)))
    keep = lam > _REDUNDANCY_TOL
    if not every:
        keep &= active[:, None]
    # z_k = U_k^T r_k; components without redundancy (or inactive grasps) do not count.
    z = (U.transpose(0, 2, 1) @ r.reshape(n, 3, 1))[..., 0]
    stat = np.where(keep, z**2 / np.where(keep, lam, 1.0), 0.0).sum(axis=1)
    dof = keep.sum(axis=1)
    # np.clip's dispatch costs more than the rest of this line.
    red = np.minimum(np.maximum(np.diagonal(S, axis1=1, axis2=2), 0.0), 1.0)
    if not every:
        red[~active] = 0.0
    p = np.ones(n)
    testable = dof > 0
    p[testable] = chi2_sf(dof[testable], stat[testable])
    return stat, dof, p, red


def _snoop(
    r: np.ndarray, J: np.ndarray, J0: np.ndarray, A_prior: np.ndarray, g_prior: np.ndarray,
    confidence: float, rank_tol: float, first: tuple,
) -> tuple[int, ...]:
    """Iterative data snooping on the linearised fit; returns the flagged grasps in order.

    ``first`` is :func:`_loo` of the full fit, which the caller has already computed.
    """
    n = len(r) // 3
    active = np.ones(n, dtype=bool)
    flagged: list[int] = []
    r = r.copy()
    loo = first
    while True:
        _, dof, p, _ = loo
        testable = int(np.sum(active & (dof > 0)))
        p = np.where(active, p, 1.0)
        k = int(np.argmin(p))
        if testable == 0 or p[k] >= 1.0 - confidence ** (1.0 / testable):
            break
        flagged.append(k)
        active[k] = False
        rows = np.repeat(active, 3)
        # Observability of the rest is structural: judge it at zero residual (module docstring).
        rows0 = np.concatenate([rows, np.ones(len(J0) - len(rows), dtype=bool)])
        if observability(J0[rows0], rank_tol, equilibrate=True)[1] < 6:
            break
        A = J[rows].T @ J[rows] + A_prior
        # Gauss-Newton step of the reduced fit from the full optimum (the problem is linear here).
        delta = -_scaled_solve(A, J[rows].T @ r[rows] + g_prior)
        r = r + J @ delta
        g_prior = g_prior + A_prior @ delta
        loo = _loo(r, J, A_prior, active)
    return tuple(flagged)


def diagnose(
    T_ref_object: np.ndarray,
    observations: Sequence[GraspObservation],
    *,
    prior: PosePrior | None = None,
    confidence: float = DEFAULT_CONFIDENCE,
    rank_tol: float = RANK_TOL,
    iterations: int | None = None,
    final_cost: float | None = None,
    solve_time: float | None = None,
    rejected: Sequence[int] = (),
) -> Diagnostics:
    """Diagnose an estimate of the object pose from its grasps (any method, or none).

    The slip tests assume ``T_ref_object`` is the least-squares optimum of the grasps (and
    prior); at another pose (e.g. a closed form) they are approximate.

    Args:
        T_ref_object: ``(4, 4) float``, estimated object pose in the reference frame, metres.
        observations: The grasps.
        prior: A prior that took part in the estimate, if any.
        confidence: Confidence of the slip and global tests, in ``(0, 1)``.
        rank_tol: Relative singular value below which a direction is unobservable.
        iterations: Solver iterations to record.
        final_cost: Solver objective to record (default: half the total chi-square).
        solve_time: Solve wall time in seconds to record.
        rejected: Grasps a robust estimator rejected (for :attr:`Diagnostics.state`).

    Returns:
        The :class:`Diagnostics`.

    Raises:
        InvalidPoseError: If ``T_ref_object`` is not a rigid transform.
        InvalidObservationError: If an item is not a :class:`estimator.GraspObservation`.
        InvalidOptionError: If ``confidence`` is not in ``(0, 1)`` or ``rank_tol`` not in
            ``(0, 1)``.
    """
    T_ref_object = se3.validate_pose(T_ref_object, "T_ref_object")
    observations = check_observations(observations)
    check_number("rank_tol", rank_tol, low=0.0, high=1.0)
    J0 = information_jacobian(observations, prior)
    found = (J0, *observability(J0, rank_tol, equilibrate=True))
    return diagnose_linearised(
        T_ref_object, observations, prior, confidence, rank_tol, found, None,
        iterations=iterations, final_cost=final_cost, solve_time=solve_time,
        rejected=rejected,
    )[0]


def diagnose_linearised(
    T_ref_object: np.ndarray,
    observations: Sequence[GraspObservation],
    prior: PosePrior | None,
    confidence: float,
    rank_tol: float,
    found: Observability,
    linearisation: tuple[np.ndarray, np.ndarray] | None,
    *,
    iterations: int | None = None,
    final_cost: float | None = None,
    solve_time: float | None = None,
    rejected: Sequence[int] = (),
) -> tuple[Diagnostics, np.ndarray]:
    """:func:`diagnose` with the observability already computed (:func:`checked_observability`).

    ``linearisation`` is :func:`stacked_jacobian` at ``T_ref_object`` if the caller has it.

    Returns:
        The diagnostics, and the ``(N, 3)`` whitened grasp residuals at ``T_ref_object`` it
        computed on the way (the estimators report them).

    Raises:
        InvalidOptionError: If ``confidence`` is not in ``(0, 1)``.
    """
    check_number("confidence", confidence, low=0.0, high=1.0)
    n = len(observations)
    if linearisation is None:
        linearisation = stacked_jacobian(T_ref_object, observations, prior)
    r_all, J_all = linearisation
    J0, s, rank, N = found
    r, J = r_all[: 3 * n], J_all[: 3 * n]
    A_prior = np.zeros((6, 6))
    g_prior = np.zeros(6)
    if prior is not None:
        A_prior = J_all[3 * n :].T @ J_all[3 * n :]
        g_prior = J_all[3 * n :].T @ r_all[3 * n :]
    total = float(r_all @ r_all)
    total_dof = len(r_all) - 6
    chi2 = np.sum(r.reshape(n, 3) ** 2, axis=1)
    if rank == 6:
        loo = _loo(r, J, A_prior, np.ones(n, dtype=bool))
        T, dof, p, red = loo
        flagged = _snoop(r, J, J0, A_prior, g_prior, confidence, rank_tol, loo)
    else:
        T, dof, p, red = np.zeros(n), np.zeros(n, dtype=int), np.ones(n), np.zeros((n, 3))
        flagged = ()
    diagnostics = Diagnostics(
        singular_values=frozen_array(s),
        condition_number=float(s[0] / s[5]) if rank == 6 else float("inf"),
        rank=rank,
        null_space=frozen_array(N),
        unobservable=tuple(describe_twist(N[:, i]) for i in range(N.shape[1])),
        chi2=frozen_array(chi2),
        loo_chi2=frozen_array(T),
        loo_dof=frozen_array(dof, int),
        p_values=frozen_array(p),
        redundancy=frozen_array(red),
        flagged=flagged,
        confidence=float(confidence),
        total_chi2=total,
        total_dof=total_dof,
        total_p_value=float(chi2_sf(total_dof, total)) if total_dof > 0 else 1.0,
        iterations=iterations,
        final_cost=0.5 * total if final_cost is None else float(final_cost),
        solve_time=solve_time,
        rejected=tuple(int(k) for k in rejected),
    )
    object.__setattr__(diagnostics, "_context", (T_ref_object, tuple(observations), J0, prior))
    return diagnostics, r.reshape(n, 3)
