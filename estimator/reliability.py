"""Which outliers the grasps can identify, and what an inconsistency can honestly be blamed on.

Reliability in the sense of geodesy (Baarda, "A testing procedure for use in geodetic
networks", 1968; Teunissen, "Testing theory", 2000), on the whitened linearised problem
``r = J xi + n``, ``n ~ N(0, I)`` (``J`` the ``(3N [+6], 6)`` Jacobian of
:func:`estimator.observability.information_jacobian`, rows ``[omega_x, omega_z, v_y]`` per grasp):

- **Redundancy numbers** ``r_i = (I - H)_ii``, ``H = J (J^T J)^-1 J^T``: the share of a bias on
  component ``i`` that shows in its own residual. They sum to the redundancy ``3N - 6``. Three
  grasps: ``r = 0`` for every offset ``v_y`` (three offsets fix the three position unknowns).
- **Minimal detectable bias** ``MDB_i = sigma_i sqrt(lambda0 / r_i)``: the smallest bias on
  component ``i`` that its one-dimensional test (level ``alpha0``) detects with power ``beta``
  (defaults 0.001 and 0.8: ``lambda0 = 17.07``). ``inf`` where ``r_i = 0``.
- **External reliability** ``sqrt(lambda0 (1 - r_i) / r_i)``: how far (in sigmas of the pose,
  Mahalanobis) a bias of one MDB moves the estimate. This is what an undetected outlier costs.
- **Separability** of grasps ``i`` and ``j``: the largest canonical correlation between their
  residual blocks, ``rho_ij = ||(Q_ii^+)^(1/2) Q_ij (Q_jj^+)^(1/2)||_2`` with ``Q = I - H``.
  ``rho_ij = 1``: some bias on grasp ``i`` leaves exactly the residuals of some bias on grasp
  ``j``, so no test can tell which grasp is wrong. Four grasps: every pair of offsets has
  ``rho = 1`` (one redundant offset equation); a translational slip is detectable but cannot be
  attributed.

Attribution uses the data as well as the geometry. When the set is inconsistent (global
chi-square test at ``confidence``, the test of :class:`estimator.Diagnostics`), every
single-grasp hypothesis "grasp ``j`` is the outlier" is fitted (the others only, Gauss-Newton
from the estimate) and kept as *admissible* if the others are then consistent, or if they cannot
pin the pose without it (then nothing can speak against it). Exactly one admissible grasp: it is
identified. Several: the inconsistency cannot be attributed. None: more than one grasp is wrong,
or the model is.

The reported :attr:`Reliability.state` is one of :data:`STATES`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from estimator import kernels, se3
from estimator.errors import UnattributableOutlierError
from estimator.observability import information_jacobian, observability
from estimator.stats import chi2_sf
from estimator.types import GraspObservation, frozen_array

__all__ = [
    "LAMBDA0",
    "SEPARABLE_MAX_CORRELATION",
    "STATES",
    "Reliability",
    "assess",
    "geometry_reliability",
]

#: Non-centrality of a one-dimensional test of level 0.001 with power 0.8 (Baarda's
#: ``lambda0``): ``(z(1 - 0.001/2) + z(0.8))^2``.
LAMBDA0 = (3.2905267314918945 + 0.8416212335729143) ** 2
#: Canonical correlation above which two grasps count as inseparable.
SEPARABLE_MAX_CORRELATION = 0.99

#: Redundancy number below which a component counts as unchecked (its MDB is above 130 sigma).
MIN_REDUNDANCY = 1e-3

#: What :func:`assess` can conclude:
#:
#: - ``"consistent"``: the global test passes, no grasp was rejected, and every component of
#:   every grasp is checked by the others (redundancy >= :data:`MIN_REDUNDANCY`).
#: - ``"unchecked"``: the global test passes but some components have no redundancy (three
#:   grasps: the offsets), so an outlier there cannot show (:attr:`Reliability.unchecked`).
#: - ``"identified"``: inconsistent; exactly one grasp explains it (:attr:`Reliability.suspects`),
#:   but the pose still contains it (least squares; or an m-estimator that only down-weighted
#:   it): re-estimate without it.
#: - ``"unattributable"``: inconsistent; several grasps explain it equally, none can be blamed.
#: - ``"inconsistent"``: no single grasp explains it (several outliers, or a wrong model).
#: - ``"rejected_identified"``: a robust kernel rejected exactly the one grasp that explains the
#:   inconsistency, the others agree, and the pose is that of the others (within their 99 %
#:   fit within one sigma).
#: - ``"rejected_unattributable"``: a robust kernel rejected something, but the data cannot
#:   confirm that it rejected the right grasp: the pose is not to be trusted.
STATES = ("consistent", "unchecked", "identified", "unattributable", "inconsistent",
          "rejected_identified", "rejected_unattributable")
#: How far (squared Mahalanobis, in the information of the fit without the rejected grasp) a
#: robust pose may sit from that fit and still count as the inliers' pose: one sigma. An
#: m-estimator that only down-weights an outlier leaves the pose pulled by it.
_PULL_CHI2 = 1.0

#: States in which the returned pose can be used as it is (error within its covariance).
TRUSTED_STATES = ("consistent", "rejected_identified")

#: Candidate axes (object frame) for the suggestion of where to add a grasp.
_CANDIDATES = np.array(
    [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, 0, 1], [0, 1, 1], [1, -1, 0], [1, 0, -1],
     [0, 1, -1], [1, 1, 1], [1, 1, -1], [1, -1, 1], [-1, 1, 1]], dtype=float)
_CANDIDATES /= np.linalg.norm(_CANDIDATES, axis=1, keepdims=True)
_AXES = ("x", "y", "z")


@dataclass(frozen=True, eq=False)
class Reliability:
    """What the grasps can check, and what the estimate's inconsistency is attributed to.

    Attributes:
        redundancy: ``(N, 3) float``, redundancy numbers of ``[omega_x, omega_z, v_y]``.
        mdb: ``(N, 3) float``, minimal detectable bias of each component (rad, rad, m),
            ``inf`` where it has no redundancy.
        external: ``(N, 3) float``, pose shift (Mahalanobis, pose sigmas) of a bias of one MDB.
        separability: ``(N, N) float``, largest canonical correlation between two grasps'
            residual blocks (1: inseparable; the diagonal is 1).
        state: One of :data:`STATES`.
        suspects: Grasps that each alone explain the inconsistency (admissible hypotheses).
        rejected: Grasps a robust kernel rejected (empty for least squares).
        unchecked: ``(grasp, component)`` pairs without redundancy (``component`` 0, 1, 2 for
            ``omega_x, omega_z, v_y``): an outlier there cannot be detected.
        message: The conclusion in words, naming grasps and what would help.
    """

    redundancy: np.ndarray
    mdb: np.ndarray
    external: np.ndarray
    separability: np.ndarray
    state: str
    suspects: tuple[int, ...]
    rejected: tuple[int, ...]
    unchecked: tuple[tuple[int, int], ...]
    message: str

    @property
    def bias_bound(self) -> float:
        """Largest pose shift (Mahalanobis, pose sigmas) an undetected outlier can cause.

        The largest external reliability over the checked components: an outlier of one MDB
        on that component goes unnoticed with probability 0.2 and moves the pose this far. A
        trusted estimate's error is within its covariance region widened by this much.
        """
        finite = self.external[self.redundancy >= MIN_REDUNDANCY]
        return float(np.max(finite)) if finite.size else math.inf

    @property
    def trusted(self) -> bool:
        """Whether the state says the pose can be used as it is (see :data:`TRUSTED_STATES`)."""
        return self.state in TRUSTED_STATES

    def require_trusted(self) -> None:
        """Raise :class:`UnattributableOutlierError` unless :attr:`trusted`."""
        if not self.trusted:
            raise UnattributableOutlierError(self.message, self)


def _psd_inv_sqrt(S: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    lam, U = np.linalg.eigh(0.5 * (S + S.T))
    keep = lam > tol
    return (U[:, keep] / np.sqrt(lam[keep])) @ U[:, keep].T


def geometry_reliability(
    J0: np.ndarray, sigmas: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Redundancy, MDB, external reliability and separability of a whitened design.

    Args:
        J0: ``(3N [+6], 6)`` whitened Jacobian (grasp rows first, then a prior's).
        sigmas: ``(N, 3)`` stds of ``[omega_x, omega_z, v_y]`` (rad, rad, m).
        n: Number of grasps ``N``.

    Returns:
        ``redundancy (N, 3)``, ``mdb (N, 3)``, ``external (N, 3)``, ``separability (N, N)``.
    """
    # Column scaling: the whitened columns differ by the ratio of lever arm to sigma (1e3 and
    # more); the projector does not depend on it, the conditioning of J^T J does.
    scale = np.linalg.norm(J0, axis=0)
    scale[scale == 0] = 1.0
    Js = J0 / scale
    Uq, s, _ = np.linalg.svd(Js, full_matrices=False)
    Uq = Uq[:, s > 1e-12 * s[0]]
    Q = np.eye(len(J0)) - Uq @ Uq.T
    Qg = Q[: 3 * n, : 3 * n]
    red = np.clip(np.diag(Qg), 0.0, 1.0).reshape(n, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        ok = red > 1e-9
        mdb = np.where(ok, sigmas * np.sqrt(LAMBDA0 / np.where(ok, red, 1.0)), np.inf)
        ext = np.where(ok, np.sqrt(LAMBDA0 * (1.0 - red) / np.where(ok, red, 1.0)), np.inf)
    blocks = [Qg[3 * k : 3 * k + 3, 3 * k : 3 * k + 3] for k in range(n)]
    half = [_psd_inv_sqrt(B) for B in blocks]
    sep = np.eye(n)
    for i in range(n):
        for j in range(i + 1, n):
            C = half[i] @ Qg[3 * i : 3 * i + 3, 3 * j : 3 * j + 3] @ half[j]
            rho = float(np.linalg.norm(C, 2)) if C.any() else 0.0
            sep[i, j] = sep[j, i] = min(rho, 1.0)
    return red, mdb, ext, sep


def _fit_without(
    T: np.ndarray, observations: Sequence[GraspObservation], keep: np.ndarray, prior: object,
    iterations: int = 3,
) -> tuple[float, np.ndarray, np.ndarray]:
    """Chi-square of the grasps in ``keep`` (and the prior) at their own Gauss-Newton fit.

    Returns:
        The chi-square, the fitted ``(4, 4)`` pose and the ``(6, 6)`` whitened information.
    """
    obs = [o for o, k in zip(observations, keep, strict=True) if k]
    Tgo = np.array([o.T_grasp_object for o in obs])
    Trg = np.array([o.T_ref_grasp for o in obs])
    w = np.array([o.sqrt_information for o in obs])
    chi2, info = math.inf, np.eye(6)
    for _ in range(iterations + 1):
        r, J = kernels.pinned_residuals(T, Tgo, Trg, w, jacobian=True)
        r, J = r.reshape(-1), J.reshape(-1, 6)
        if prior is not None:
            rp, Jp = prior.residual(T)
            r, J = np.concatenate([r, rp]), np.vstack([J, Jp])
        chi2, info = float(r @ r), J.T @ J
        scale = np.linalg.norm(J, axis=0)
        scale[scale == 0] = 1.0
        delta, *_ = np.linalg.lstsq(J / scale, -r, rcond=None)
        T_fit = T
        T = T @ se3.exp(delta / scale)
    return chi2, T_fit, info


def _axis_words(u: np.ndarray) -> str:
    k = int(np.argmax(np.abs(u)))
    if abs(u[k]) > 0.999:
        return f"object {_AXES[k]}"
    return "[" + ", ".join(f"{c:.3g}" for c in u * np.sign(u[k])) + "] (object frame)"


def _suggest_axis(
    observations: Sequence[GraspObservation], suspects: Sequence[int], prior_whitener: object
) -> np.ndarray:
    """The candidate jaw axis whose added grasp best separates the suspects from one another."""
    centre = np.mean([o.T_object_grasp[:3, 3] for o in observations], axis=0)
    sig_t = float(np.median([o.sigma_translation for o in observations]))
    sig_r = float(np.median([o.sigma_rotation for o in observations]))
    J_obs = information_jacobian(observations)
    best, best_rho = _CANDIDATES[0], math.inf
    for axis in _CANDIDATES:
        approach = np.cross(axis, [0.3, 0.5, 0.7])
        approach /= np.linalg.norm(approach)
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = np.cross(axis, approach), axis, approach, centre
        extra = GraspObservation(T, T, sigma_translation=sig_t, sigma_rotation=sig_r)
        J = np.vstack([J_obs, information_jacobian([extra])])
        if prior_whitener is not None:
            J = np.vstack([J, prior_whitener])
        n = len(observations) + 1
        sig = np.array([[o.sigma_rotation, o.sigma_rotation, o.sigma_translation]
                        for o in [*observations, extra]])
        sep = geometry_reliability(J, sig, n)[3]
        rho = max((sep[i, j] for i in suspects for j in suspects if i < j), default=0.0)
        if rho < best_rho - 1e-9:
            best, best_rho = axis, rho
    return best


def assess(
    T_ref_object: np.ndarray,
    observations: Sequence[GraspObservation],
    *,
    J0: np.ndarray,
    total_chi2: float,
    total_dof: int,
    confidence: float,
    prior: object = None,
    rejected: Sequence[int] | None = None,
) -> Reliability:
    """Reliability of the grasps and the attribution of an inconsistency (module docstring).

    Args:
        T_ref_object: ``(4, 4)`` the estimate, reference frame, m.
        observations: The grasps.
        J0: ``(3N [+6], 6)`` whitened Jacobian at zero residual (with the prior's rows).
        total_chi2: The least-squares chi-square of all grasps (and prior) at the estimate.
        total_dof: Its degrees of freedom.
        confidence: Confidence of the global tests (of the whole set and of each hypothesis).
        prior: The :class:`estimator.PosePrior` of the estimate, or ``None``.
        rejected: Grasps a robust kernel rejected (``None`` or empty: least squares).

    Returns:
        The :class:`Reliability`.
    """
    n = len(observations)
    sigmas = np.array([[o.sigma_rotation, o.sigma_rotation, o.sigma_translation]
                       for o in observations])
    red, mdb, ext, sep = geometry_reliability(J0, sigmas, n)
    rejected = tuple(sorted(int(k) for k in (rejected or ())))
    alpha = 1.0 - confidence
    consistent = total_dof <= 0 or float(chi2_sf(total_dof, total_chi2)) >= alpha

    suspects: list[int] = []
    if not consistent or rejected:
        prior_rows = len(J0) - 3 * n
        for j in range(n):
            keep = np.ones(n, dtype=bool)
            keep[j] = False
            rows = np.concatenate([np.repeat(keep, 3), np.ones(prior_rows, dtype=bool)])
            if observability(J0[rows], 1e-9, equilibrate=True)[1] < 6:
                suspects.append(j)  # the others cannot pin the pose: nothing contradicts j
                continue
            dof = 3 * (n - 1) + prior_rows - 6
            chi2 = _fit_without(np.asarray(T_ref_object, float), observations, keep, prior)[0]
            if dof <= 0 or float(chi2_sf(dof, chi2)) >= alpha:
                suspects.append(j)

    def confounded(k: int) -> list[int]:
        return [j for j in range(n) if j != k and sep[k, j] >= SEPARABLE_MAX_CORRELATION]

    def advice(group: Sequence[int]) -> str:
        axis = _suggest_axis(observations, group, None if prior is None else prior.whitener)
        return f"add a grasp on an axis like {_axis_words(axis)}"

    unchecked = tuple((int(k), int(c)) for k, c in zip(*np.nonzero(red < MIN_REDUNDANCY),
                                                       strict=True))
    if consistent and not rejected and not unchecked:
        state, message = "consistent", f"the {n} grasps are consistent"
    elif consistent and not rejected:
        names = ("omega_x", "omega_z", "v_y")
        state = "unchecked"
        message = (f"consistent, but with these {n} grasps nothing checks "
                   + ", ".join(f"{names[c]} of grasp {k}" for k, c in unchecked)
                   + f": an outlier there cannot show; {advice(sorted({k for k, _ in unchecked}))}")
    elif rejected:
        pulled = 0.0
        if len(suspects) == 1 and tuple(suspects) == rejected:
            keep = np.ones(n, dtype=bool)
            keep[list(rejected)] = False
            _, T_clean, info = _fit_without(np.asarray(T_ref_object, float), observations,
                                            keep, prior)
            xi = se3.log(se3.inverse(T_clean) @ np.asarray(T_ref_object, float))
            pulled = float(xi @ info @ xi)
        if len(suspects) == 1 and tuple(suspects) == rejected and pulled > _PULL_CHI2:
            state = "identified"
            message = (f"inconsistent; grasp {suspects[0]} alone explains it, and the robust "
                       f"kernel down-weighted it, but the pose is still pulled "
                       f"{math.sqrt(pulled):.3g} sigma away from the fit without it: "
                       "estimate again without it")
        elif len(suspects) == 1 and tuple(suspects) == rejected:
            state = "rejected_identified"
            message = (f"rejected grasp {suspects[0]}, identified: it alone explains the "
                       f"inconsistency and the other {n - 1} grasps agree")
        else:
            state = "rejected_unattributable"
            others = [j for j in suspects if j not in rejected]
            if others:
                reason = (f"with these {n} grasps, grasp(s) {list(rejected)} cannot be told "
                          f"from grasp(s) {others}: each alone explains the inconsistency; "
                          f"{advice(sorted(set(suspects) | set(rejected)))}")
            elif not suspects:
                reason = "no single grasp explains the inconsistency (more than one is off)"
            else:
                reason = (f"grasp(s) {suspects} alone explain the inconsistency, not the "
                          f"set {list(rejected)}")
            message = (f"inconsistent; a robust kernel rejected grasp(s) {list(rejected)} "
                       f"but cannot be sure: {reason}")
    elif len(suspects) == 1:
        state = "identified"
        message = (f"inconsistent; grasp {suspects[0]} alone explains it (estimate again "
                   "without it, or with a robust kernel)")
    elif suspects:
        state = "unattributable"
        k = suspects[0]
        message = (f"inconsistent; with these {n} grasps grasp {k} cannot be told from "
                   f"grasp(s) {[j for j in suspects if j != k]}: each alone explains the "
                   f"inconsistency; {advice(suspects)}")
    else:
        state = "inconsistent"
        message = (f"inconsistent; no single grasp of the {n} explains it: more than one is "
                   "off, or the sigmas are too small")
    if state in ("unattributable", "rejected_unattributable") and suspects:
        pairs = {j for k in suspects for j in confounded(k)}
        if pairs:
            message += (f" (grasps {sorted(pairs)} have perfectly correlated tests: "
                        "separability 1 by geometry)")
    return Reliability(
        redundancy=frozen_array(red), mdb=frozen_array(mdb), external=frozen_array(ext),
        separability=frozen_array(sep), state=state, suspects=tuple(suspects), rejected=rejected,
        unchecked=unchecked, message=message,
    )
