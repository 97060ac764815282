"""An episode's estimates with sigmas declared from the error model, and the raw-reading graph.

:func:`sim.mujoco.episode.run_episode` hands its grasp records here once three grasps are done:

* :func:`measured_grasps` turns the records into the raw per-arm readings
  (:class:`estimator.MeasuredGrasp`, each jaw pose in its arm's *modelled* base frame) that a
  real cell logs;
* :func:`reading_covariances` gives each reading's ``(6, 6)`` covariance from the encoder noise
  through the TCP Jacobian at the read configuration
  (:func:`sim.mujoco.error_model.reading_covariance`);
* :func:`declare_observation_sigmas` sets the static-frame observations' pinned sigmas to the
  contact sigma plus the reading noise that the chaining carries into each grasp's pinned
  components (their correlations are still ignored: that is what those methods assume);
* :func:`handover_estimate` runs :func:`estimator.estimate_handover` and reports it in the
  episode's reference frame ``ref = J1(t2)`` (measured), with an honest covariance.

Why a covariance computed here. ``estimate_handover`` weights every reading with one diagonal
noise (a rotation and a translation std), while encoder noise gives each reading a full,
configuration-dependent covariance correlated between rotation and translation. The graph's own
marginal is then not the covariance of its estimate. Without changing ``estimator``, the
covariance of the estimate is obtained by first-order propagation through the estimator itself
("sandwich"): the reported pose ``f(z)`` is differentiated numerically with respect to every
reading's body perturbation and every grasp's pinned contact error, and
``Cov = sum_k S_k Sigma_k S_k^T``. The graph's scalar reading sigmas are the RMS of the reading
covariances (a sensible weighting, not the optimal one); its own marginal is kept in
``info["graph_covariance"]``. With a per-reading covariance argument in ``estimate_handover``
(a ``gtsam.noiseModel.Gaussian.Covariance`` per reading factor), the graph would be the maximum
likelihood and its marginal would be this covariance: see ``docs/error_model.md``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

import estimator
from estimator import CalibrationResult, GraspObservation, MeasuredGrasp, PoseEstimate, se3
from planning.dual_arm import DualArmCell
from planning.plan import RegraspPlan
from sim.mujoco.episode_types import GraspRecord
from sim.mujoco.error_model import ErrorModel, reading_covariance

__all__ = [
    "apply_calibration",
    "arm_base_truth",
    "declare_observation_sigmas",
    "handover_estimate",
    "measured_grasps",
    "reading_covariances",
]

#: Floor of the graph's reading sigmas (m, rad) when the encoders are exact: the graph needs a
#: positive std; 1 µm / 1 µrad makes the readings exact at the scale of the contact errors
#: without making LM's systems ill-conditioned.
_FLOOR = 1e-6
#: Finite-difference step of the sandwich, in units of each perturbation (m or rad).
_STEP = 1e-7


def apply_calibration(records: Sequence[GraspRecord], calibration: CalibrationResult
                      ) -> list[GraspRecord]:
    """Records with the calibrated arm's measured world poses corrected by its bias.

    ``estimator``'s convention: the believed base is ``T_bias @`` the true one, so every world
    pose of that arm read through the believed base becomes ``inv(T_bias) @ T``. Commanded and
    true poses are left as they are.
    """
    arm, B_inv = calibration.arm, se3.inverse(calibration.T_bias)
    out = []
    for r in records:
        changes = {}
        if r.arm == arm:
            changes["T_world_grasp"] = B_inv @ r.T_world_grasp
        if r.holder == arm and r.T_world_holder is not None:
            changes["T_world_holder"] = B_inv @ r.T_world_holder
        out.append(dataclasses.replace(r, **changes) if changes else r)
    return out


def measured_grasps(records: Sequence[GraspRecord], plan: RegraspPlan, cell: DualArmCell, *,
                    sigma_translation: float, sigma_rotation: float) -> list[MeasuredGrasp]:
    """The records as raw readings in each arm's modelled base frame.

    Args:
        records: The three grasp records (world poses through the modelled bases).
        plan: The executed plan (planned jaw poses on the object).
        cell: The modelled cell.
        sigma_translation: Contact std along the jaw axis, m.
        sigma_rotation: Contact tilt std, rad.
    """
    base_inv = {a: se3.inverse(T) for a, T in cell.T_world_base.items()}
    out = []
    for r, step in zip(records, plan.steps, strict=False):
        out.append(MeasuredGrasp(
            T_object_grasp=step.grasp.T_object_grasp, arm=r.arm,
            T_base_grasp=base_inv[r.arm] @ r.T_world_grasp,
            T_base_holder=None if r.holder is None else base_inv[r.holder] @ r.T_world_holder,
            T_base_grasp_commanded=base_inv[r.arm] @ r.T_world_grasp_commanded,
            sigma_translation=sigma_translation, sigma_rotation=sigma_rotation))
    return out


def arm_base_truth(records: Sequence[GraspRecord]) -> np.ndarray | None:
    """MuJoCo's object pose in the frame an ``"arm_base"`` estimate is in, or ``None``.

    :func:`estimator.estimate_handover` reports ``W_0``, the object in the world at grasp 1 as
    hand ``a`` holds it when grasp 2 closes (the static-frame methods' ``J1(t2)``, moved to
    where that hand was at grasp 1): ``T_world_a(t1) @ inv(T_world_a(t2)) @ T_world_object(t2)``,
    all of MuJoCo's truth. ``None`` before grasp 2 completed.

    Args:
        records: The episode's grasp records.

    Returns:
        ``(4, 4)`` world (at grasp 1) object pose, m.
    """
    if len(records) < 2 or records[1].T_world_holder_true is None:
        return None
    g1, g2 = records[0], records[1]
    return (g1.T_world_grasp_true @ se3.inverse(g2.T_world_holder_true)
            @ g2.T_world_object_true)


def reading_covariances(grasps: Sequence[MeasuredGrasp], cell: DualArmCell,
                        errors: ErrorModel, plan: RegraspPlan | None = None
                        ) -> list[tuple[np.ndarray, np.ndarray | None]]:
    """Per grasp the ``(6, 6)`` covariances of its grasp reading and of its holder reading.

    The configuration of each reading is recovered from the reading itself (analytic IK), on
    the branch nearest the planned configuration (``plan``: the grasp's ``q_grasp`` and the
    holder's ``q_holder``; without a plan, the branch nearest the commanded pose's). The
    Jacobian at the read rather than the true angles differs by the encoder noise, a
    second-order effect; the branch matters (a wrong one gives another Jacobian).
    """
    kin = cell.kinematics
    out = []
    for k, g in enumerate(grasps):
        if plan is not None:
            q_ref, qh_ref = plan.steps[k].q_grasp, plan.steps[k].q_holder
        else:
            q_ref = kin.ik_grasp_single(g.T_base_grasp_commanded)[0]
            qh_ref = None
        q = _nearest(kin.ik_grasp_single(g.T_base_grasp), q_ref)
        S = reading_covariance(kin, q, errors.encoder_sigma)
        H = None
        if g.T_base_holder is not None:
            qh = _nearest(kin.ik_grasp_single(g.T_base_holder), qh_ref)
            H = reading_covariance(kin, qh, errors.encoder_sigma)
        out.append((S, H))
    return out


def _nearest(branches: np.ndarray, q_ref: np.ndarray | None) -> np.ndarray:
    if q_ref is None:
        return branches[0]
    d = np.abs(np.angle(np.exp(1j * (branches - q_ref)))).max(axis=1)
    return branches[int(np.argmin(d))]


def scalar_sigmas(covs: Sequence[tuple[np.ndarray, np.ndarray | None]]) -> tuple[float, float]:
    blocks = [c for pair in covs for c in pair if c is not None]
    rot = float(np.sqrt(np.mean([np.trace(c[:3, :3]) / 3 for c in blocks])))
    trans = float(np.sqrt(np.mean([np.trace(c[3:, 3:]) / 3 for c in blocks])))
    return max(trans, _FLOOR), max(rot, _FLOOR)


def _perturbed(g: MeasuredGrasp, field: str, xi: np.ndarray) -> MeasuredGrasp:
    return dataclasses.replace(g, **{field: getattr(g, field) @ se3.exp(xi)})


def declare_observation_sigmas(
    observations: Sequence[GraspObservation], grasps: Sequence[MeasuredGrasp],
    covs: Sequence[tuple[np.ndarray, np.ndarray | None]], cell: DualArmCell,
) -> list[GraspObservation]:
    """The observations with pinned sigmas = contact sigma ⊕ chained reading noise.

    The chained pose of grasp ``k`` depends on the readings of grasps ``0..k`` and holders
    ``1..k``; the variance of its pinned components ``[omega_x, omega_z, v_y]`` is propagated
    numerically through :func:`estimator.chain_handovers`. Each observation then declares
    ``sigma_rotation^2 = s_rot^2 + mean(var omega_x, var omega_z)`` and
    ``sigma_translation^2 = s_trans^2 + var v_y``.
    """
    base = estimator.chain_handovers(grasps, cell.T_world_base)
    var = np.zeros((len(grasps), 3))
    for j, (g, (S, H)) in enumerate(zip(grasps, covs, strict=True)):
        for field, C in (("T_base_grasp", S), ("T_base_holder", H)):
            if C is None or not np.any(C):
                continue
            D = np.zeros((len(grasps), 3, 6))
            for i in range(6):
                xi = np.zeros(6)
                xi[i] = _STEP
                trial = list(grasps)
                trial[j] = _perturbed(g, field, xi)
                chained = estimator.chain_handovers(trial, cell.T_world_base)
                for k, (o0, o1) in enumerate(zip(base, chained, strict=True)):
                    D[k, :, i] = se3.log(se3.inverse(o0.T_ref_grasp) @ o1.T_ref_grasp)[
                        [0, 2, 4]] / _STEP
            var += np.einsum("kai,ij,kaj->ka", D, C, D)
    out = []
    for o, v in zip(observations, var, strict=True):
        out.append(dataclasses.replace(
            o, sigma_rotation=float(np.sqrt(o.sigma_rotation**2 + 0.5 * (v[0] + v[1]))),
            sigma_translation=float(np.sqrt(o.sigma_translation**2 + v[2]))))
    return out


def _reported(grasps: Sequence[MeasuredGrasp], cell: DualArmCell, sigmas: tuple[float, float],
              initial: np.ndarray | None) -> tuple[np.ndarray, PoseEstimate]:
    """The graph's estimate as the episode reports it: ``inv(J1(t2)) @ W_1`` (measured J1)."""
    est = estimator.estimate_handover(
        grasps, cell.T_world_base, reading_sigma_translation=sigmas[0],
        reading_sigma_rotation=sigmas[1], initial=initial)
    J1_t2 = cell.T_world_base[grasps[0].arm] @ grasps[1].T_base_holder
    return se3.inverse(J1_t2) @ est.info["T_world_objects"][1], est


def handover_estimate(grasps: Sequence[MeasuredGrasp],
                      covs: Sequence[tuple[np.ndarray, np.ndarray | None]],
                      cell: DualArmCell) -> PoseEstimate:
    """:func:`estimator.estimate_handover` in the episode's frame, with the honest covariance.

    Returns:
        ``method="handover_graph"``: ``T_ref_object`` the object in the measured ``J1(t2)``
        frame (the frame of the static-frame methods); ``covariance`` the ``(6, 6)`` body
        ``[omega, v]`` covariance propagated from every reading's covariance and every grasp's
        contact sigmas (module docstring); ``info`` the graph's, plus ``"graph_covariance"``
        (the graph's own marginal of ``W_0``, world frame at grasp 1), ``"reading_sigmas"``
        (the scalar ``(m, rad)`` the graph weighted with) and ``"T_world_object"`` (``W_0``).
    """
    sigmas = scalar_sigmas(covs)
    T0, est = _reported(grasps, cell, sigmas, None)
    W0 = est.T_ref_object
    T0_inv = se3.inverse(T0)
    cov = np.zeros((6, 6))

    def column(trial: list[MeasuredGrasp]) -> np.ndarray:
        T1, _ = _reported(trial, cell, sigmas, W0)
        return se3.log(T0_inv @ T1) / _STEP

    for j, (g, (S, H)) in enumerate(zip(grasps, covs, strict=True)):
        for field, C in (("T_base_grasp", S), ("T_base_holder", H)):
            if C is None or not np.any(C):
                continue
            D = np.zeros((6, 6))
            for i in range(6):
                xi = np.zeros(6)
                xi[i] = _STEP
                trial = list(grasps)
                trial[j] = _perturbed(g, field, xi)
                D[:, i] = column(trial)
            cov += D @ C @ D.T
        # The contact error moves the true jaw on the object: T_object_grasp @ Exp(e_pinned).
        sig = np.array([g.sigma_rotation, g.sigma_rotation, g.sigma_translation])
        for i, axis in enumerate((0, 2, 4)):
            xi = np.zeros(6)
            xi[axis] = _STEP
            trial = list(grasps)
            trial[j] = _perturbed(g, "T_object_grasp", xi)
            d = column(trial)
            cov += sig[i] ** 2 * np.outer(d, d)
    info = dict(est.info)
    info.update(graph_covariance=est.covariance, reading_sigmas=sigmas, T_world_object=W0)
    return PoseEstimate(T0, "handover_graph", est.residuals, covariance=0.5 * (cov + cov.T),
                        info=info)
