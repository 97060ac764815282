"""Calibration of an arm's base pose in the loop: choose episodes, run them, calibrate, apply.

A base-pose error of one arm (installation) biases every reading of that arm by one rigid
transform of the world. :func:`estimator.calibrate_handover_bias` estimates it from the raw
readings of several handover sequences, if their geometry makes every direction of the bias
observable. This module closes the loop in MuJoCo:

* :func:`calibration_episodes` plans many candidate four-grasp handovers a-b-a-b (several
  handover centres, grasp-sampling seeds and directions of the fourth jaw axis), predicts
  from each plan's *commanded* readings how much it tells about the bias (the information
  matrix of the bias, i.e. the inverse of the covariance that
  :func:`estimator.calibrate_handover_bias` gives on those noise-free readings), picks the
  ``n`` plans greedily by D-optimality (largest ``log det`` of the summed information) and runs
  them;
* :func:`calibrate_arm_base` calibrates from the results' raw readings;
* ``sim.run_episode(..., calibration=result)`` then corrects that arm's readings before
  estimating (:func:`sim.mujoco.handover_estimates.apply_calibration`).

Why four grasps: with three, the three jaw-axis offsets fix the object position with no
redundancy, so any translation of one arm's readings is absorbed by it and the base
translation is never observable; only the tilts are redundant, and they see the rotation. A
fourth grasp by arm b whose jaw axis is parallel to one arm a measured (planning.plan.
HandoverConfig.n_grasps) adds one redundant offset equation that compares arm b's reading with
arm a's: it pins the translation along that jaw axis in the world. Why the choice matters:
one sequence pins one translation direction, so the chosen sequences must point their fourth
jaw axes along three independent world directions, and the rotation needs handovers at several
places and orientations. The selection is by information, not by luck: the returned episodes
come with the predicted bias standard deviations (:func:`predicted_bias_std`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import trimesh

import estimator
from estimator import CalibrationResult, MeasuredGrasp, se3
from planning.dual_arm import DualArmCell
from planning.errors import PlanningError
from planning.parts import resolve_part
from planning.plan import RegraspPlan
from sim.errors import SimConfigError
from sim.mujoco.episode import run_episode
from sim.mujoco.episode_setup import plan_episode
from sim.mujoco.episode_types import EpisodeConfig, EpisodeResult, Outcome
from sim.mujoco.error_model import ErrorModel
from sim.mujoco.handover_estimates import measured_grasps, reading_covariances, scalar_sigmas

__all__ = [
    "CALIBRATION_SLIDE",
    "CalibrationPlan",
    "bias_information",
    "calibrate_arm_base",
    "calibration_episodes",
    "calibration_rejection",
    "candidate_plans",
    "choose_calibration_plans",
    "true_bias",
]

#: Reading sigmas (m, rad) of the first, rough calibration solve (see calibrate_arm_base).
_ROUGH = (1e-4, 1e-3)

#: Handover-centre offsets (world, m) of the candidate plans: the cell's centre and a spread of
#: +-8 cm sideways and in height, +-6 cm in depth.
_OFFSETS = ((0, 0, 0), (0, 0.08, 0), (0, -0.08, 0), (0, 0, 0.08), (0, 0, -0.06),
            (0.06, 0, 0), (-0.06, 0, 0), (0, 0.06, 0.06))
#: Handover-centre offsets of the four-grasp candidates: the cell's centre only. Measured
#: (l_bar, planning seeds 0 and 1, fourth jaw axis along the world y, the line between the
#: bases, which needs arm a to carry the object after grasp 3): at the centre 4 of 4 MuJoCo
#: episodes succeeded; 8 cm toward arm b the object slid ~4 mm in hand a during that carry
#: (3 of 3 SLIPPED); 8 cm toward arm a and 8 cm up the search ran out of budget (minutes each).
_OFFSETS_FOUR = ((0, 0, 0),)
#: Planning seeds of the four-grasp candidates (more seeds, more grasp geometries at one centre).
_SEEDS_FOUR = (0, 1, 2)

#: Fourth jaw axes (world) of the candidate four-grasp plans: each pins the translation of arm
#: b's base along itself.
_AXES = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

#: Largest slide of the object along a holding hand's pads between two readings (the pad
#: sensor, :attr:`sim.mujoco.episode_checks.EpisodeChecks.holder_slide`) of an episode used
#: for calibration, m. The calibration takes every hold between readings as rigid; the
#: episode checks allow 0.25 mm (``check_slide_tolerance``), which is far more than a
#: calibration can absorb. Measured (docs/error_model.md, calibration seeds 7800-7809): the
#: episodes the rigid holds fit sensed 0.004-0.021 mm; the one that sensed 0.066 mm (its
#: object turned 0.24 deg in hand a between grasps 3 and 4) made most of the bias
#: translation error (0.43 mm, 0.08 mm with that hold made rigid from MuJoCo's truth).
CALIBRATION_SLIDE = 5e-5


@dataclasses.dataclass(frozen=True, eq=False)
class CalibrationPlan:
    """A candidate handover for calibration.

    Attributes:
        plan: The plan.
        T_world_object_assumed: ``(4, 4)`` its assumed table pose, m.
        handover_center: ``(3,)`` the handover centre it was planned for, world, m.
        seed: The planning seed.
    """

    plan: RegraspPlan
    T_world_object_assumed: np.ndarray
    handover_center: np.ndarray
    seed: int


def true_bias(errors: ErrorModel, cell: DualArmCell, arm: str) -> np.ndarray:
    """The ``estimator`` bias ``T_bias`` (world frame) that ``errors.base_bias[arm]`` causes.

    ``T_world_base_true = T_model @ base_bias`` and ``estimator``'s ``T_world_base_true =
    inv(T_bias) @ T_model`` give ``T_bias = T_model @ inv(base_bias) @ inv(T_model)``.
    """
    T = cell.T_world_base[arm]
    B = errors.base_bias.get(arm, np.eye(4))
    return T @ se3.inverse(B) @ se3.inverse(T)


def candidate_plans(obj: str | trimesh.Trimesh, *, cell: DualArmCell | None = None,
                    seeds: Sequence[int] | None = None, offsets: Sequence | None = None,
                    samples: int = 600, clearance: float = 2e-3, n_grasps: int = 4,
                    jaw_axes: Sequence[Sequence[float]] | None = _AXES
                    ) -> list[CalibrationPlan]:
    """Plans at several handover centres, planning seeds and fourth jaw axes (failures skipped).

    ``n_grasps=4`` (default) plans the calibration sequence a-b-a-b
    (:attr:`planning.plan.HandoverConfig.n_grasps`): with three grasps a base translation is
    never observable. Each such sequence pins the translation along its fourth jaw axis (in the
    world), so the candidates are planned once per direction of ``jaw_axes``
    (:attr:`planning.plan.HandoverConfig.fourth_jaw_axis`; default the world axes; ``None``:
    the planner's own order, which for the default cell never points the fourth jaw axis along
    the line between the bases, leaving that translation unobservable). ``offsets``: the
    handover-centre offsets, world, m; default ``_OFFSETS`` for three grasps and
    ``_OFFSETS_FOUR`` for four; ``seeds``: the planning seeds, default ``(0, 1)`` and
    ``_SEEDS_FOUR``.
    """
    part = resolve_part(obj)
    cell = cell or DualArmCell()
    axes = [None] if n_grasps == 3 or jaw_axes is None else list(jaw_axes)
    if offsets is None:
        offsets = _OFFSETS if n_grasps == 3 else _OFFSETS_FOUR
    if seeds is None:
        seeds = (0, 1) if n_grasps == 3 else _SEEDS_FOUR
    out = []
    for off in offsets:
        center = np.asarray(cell.handover_center, dtype=float) + np.asarray(off, dtype=float)
        variant = dataclasses.replace(cell, handover_center=tuple(center))
        for s in seeds:
            for axis in axes:
                extra = {} if axis is None else {"fourth_jaw_axis": tuple(axis)}
                try:
                    # One try per candidate: a candidate without a plan is skipped, the
                    # others span the geometry (no second try with more grasps).
                    plan, T = plan_episode(part.mesh, variant, np.random.default_rng(s),
                                           samples=samples, clearance=clearance,
                                           T_table_object=part.T_table_object,
                                           more_samples=(), n_grasps=n_grasps, **extra)
                except PlanningError:
                    continue
                out.append(CalibrationPlan(plan, T, center, int(s)))
    return out


def calibration_rejection(result: EpisodeResult, max_slide: float = CALIBRATION_SLIDE) -> str:
    """Why an episode's readings cannot calibrate a base, in words ("" if they can).

    Args:
        result: The episode.
        max_slide: Largest sensed slide along the holding pads between two readings, m
            (:data:`CALIBRATION_SLIDE`).

    Raises:
        SimConfigError: ``max_slide`` is not a finite number >= 0.
    """
    if isinstance(max_slide, bool) or not (isinstance(max_slide, int | float)
                                           and math.isfinite(max_slide) and max_slide >= 0):
        raise SimConfigError(f"max_slide must be a finite number >= 0 (m), got {max_slide!r}")
    if result.outcome is not Outcome.SUCCESS:
        return f"outcome {result.outcome.value}"
    slide = np.zeros(0) if result.checks is None else np.asarray(result.checks.holder_slide)
    if len(slide) and float(slide.max()) > max_slide:
        k = int(np.argmax(slide))
        return (f"the pads of arm {result.grasps[k].holder!r} sensed the object sliding "
                f"{slide[k] * 1e3:.4f} mm between the readings of grasps {k} and {k + 1} "
                f"(more than {max_slide * 1e3:.4f} mm): the calibration takes that hold as "
                f"rigid")
    return ""


def _planned_trial(plan: RegraspPlan, cell: DualArmCell, sigma_translation: float,
                   sigma_rotation: float) -> list[MeasuredGrasp]:
    """The noise-free readings a plan commands (FK of its planned configurations)."""
    kin = cell.kinematics
    out = []
    for k, step in enumerate(plan.steps):
        holder = None if k == 0 else kin.fk_grasp(step.q_holder)
        out.append(MeasuredGrasp(step.grasp.T_object_grasp, step.arm, kin.fk_grasp(step.q_grasp),
                                 holder, sigma_translation=sigma_translation,
                                 sigma_rotation=sigma_rotation))
    return out


def bias_information(trials: Sequence[Sequence[MeasuredGrasp]], cell: DualArmCell, arm: str,
                     reading_sigmas: tuple[float, float]) -> np.ndarray:
    """``(6, 6)`` information matrix of ``arm``'s bias (body ``[omega, v]``) from ``trials``."""
    res = estimator.calibrate_handover_bias(
        trials, cell.T_world_base, arm=arm, reading_sigma_translation=reading_sigmas[0],
        reading_sigma_rotation=reading_sigmas[1], on_unobservable="flag",
        max_std_rotation=None, max_std_translation=None)
    return np.linalg.inv(res.covariance)


def choose_calibration_plans(candidates: Sequence[CalibrationPlan], n: int, *,
                             cell: DualArmCell | None = None, arm: str = "b",
                             reading_sigmas: tuple[float, float] = (2e-5, 1e-4),
                             sigma_translation: float = 2e-5, sigma_rotation: float = 1e-4,
                             given: Sequence[CalibrationPlan] = ()
                             ) -> tuple[list[CalibrationPlan], np.ndarray]:
    """Greedy D-optimal choice of ``n`` plans; returns them and the predicted bias covariance.

    Each round adds the candidate that maximises ``log det`` of the bias information of the
    chosen set (``log det`` does not depend on the units of rotation and translation); a
    candidate may be chosen more than once. ``given``: plans already run, whose information
    counts but which are not returned.
    """
    if not candidates:
        raise SimConfigError("no candidate calibration plan")
    if not (isinstance(n, int) and n >= 1):
        raise SimConfigError(f"n must be a positive integer, got {n!r}")
    cell = cell or DualArmCell()
    trials = [_planned_trial(c.plan, cell, sigma_translation, sigma_rotation)
              for c in candidates]
    done = [_planned_trial(c.plan, cell, sigma_translation, sigma_rotation) for c in given]
    chosen: list[int] = []
    info = np.zeros((6, 6))
    for _ in range(n):
        best, best_score, best_info = -1, -math.inf, info
        # A plan may be chosen again: a repeat (new placement, new noise) adds information.
        for i in range(len(candidates)):
            I_i = bias_information([*done, *(trials[j] for j in [*chosen, i])], cell, arm,
                                   reading_sigmas)
            score = float(np.linalg.slogdet(I_i)[1])
            if score > best_score:
                best, best_score, best_info = i, score, I_i
        chosen.append(best)
        info = best_info
    return [candidates[i] for i in chosen], np.linalg.inv(info)


def calibration_episodes(obj: str | trimesh.Trimesh, n: int, *, errors: ErrorModel | None = None,
                         seed: int = 0, arm: str = "b", cell: DualArmCell | None = None,
                         candidates: Sequence[CalibrationPlan] | None = None,
                         max_slide: float = CALIBRATION_SLIDE,
                         **config: object) -> list[EpisodeResult]:
    """Run ``n`` handover episodes chosen to make every direction of ``arm``'s bias observable.

    Args:
        obj: The object (as for :func:`sim.run_episode`).
        n: Number of episodes (<= 10 is enough for the default cell: docs/error_model.md).
            They are four-grasp episodes (the default :func:`candidate_plans`).
        errors: The cell's error model (the bias to calibrate is in it).
        seed: Seeds the episodes ``seed, seed + 1, ...`` (placement error and sensor noise).
        arm: The arm whose base will be calibrated.
        cell: The modelled cell.
        candidates: Candidate plans; default :func:`candidate_plans` of ``obj``.
        max_slide: An episode whose pads sensed a larger slide is not used
            (:func:`calibration_rejection`), m.
        **config: Fields of :class:`sim.mujoco.episode_types.EpisodeConfig`.

    The choice is sequential: each episode is the candidate that adds most information
    (D-optimal, :func:`choose_calibration_plans`) to the usable episodes so far; a candidate
    whose episode failed or was not usable (:func:`calibration_rejection`) is not chosen again
    (measured: some plans fail on most placements, e.g. an object sliding in hand a while it
    carries it before grasp 4, and a fixed choice then lost most of its episodes).

    Returns:
        The ``n`` episodes' results in the order run (failed ones included, with their
        outcome); fewer if every candidate failed.
    """
    cell = cell or DualArmCell()
    errors = errors or ErrorModel()
    cfg = EpisodeConfig(**config)  # type: ignore[arg-type]
    if candidates is None:
        candidates = candidate_plans(obj, cell=cell, samples=cfg.planner_samples,
                                     clearance=cfg.planning_clearance)
    sig = _planned_sigmas(errors, cell, candidates, cfg)
    if not (isinstance(n, int) and n >= 1):
        raise SimConfigError(f"n must be a positive integer, got {n!r}")
    remaining, succeeded, results = list(candidates), [], []
    for i in range(n):
        if not remaining:
            break
        (c,), _ = choose_calibration_plans(remaining, 1, cell=cell, arm=arm,
                                           reading_sigmas=sig,
                                           sigma_translation=cfg.sigma_translation,
                                           sigma_rotation=cfg.sigma_rotation, given=succeeded)
        r = run_episode(obj, seed + i, cell=cell, plan=(c.plan, c.T_world_object_assumed),
                        errors=errors, **config)
        results.append(r)
        if not calibration_rejection(r, max_slide):
            succeeded.append(c)
        else:
            remaining = [x for x in remaining if x is not c]
    return results


def _planned_sigmas(errors: ErrorModel, cell: DualArmCell,
                    candidates: Sequence[CalibrationPlan], cfg: EpisodeConfig
                    ) -> tuple[float, float]:
    if not candidates:
        raise SimConfigError("no candidate calibration plan: every planning attempt failed")
    trial = _planned_trial(candidates[0].plan, cell, cfg.sigma_translation, cfg.sigma_rotation)
    trial = [dataclasses.replace(g, T_base_grasp_commanded=g.T_base_grasp) for g in trial]
    return scalar_sigmas(reading_covariances(trial, cell, errors, candidates[0].plan))


def _pinned_part(result: CalibrationResult, T_world_base: np.ndarray) -> CalibrationResult:
    """The bias with its poorly determined directions removed (left at zero).

    Along a direction the episodes do not pin, the solver's value is whatever LM crept to
    (measured: 1.2 deg about an unpinned axis for a 0.5 deg bias), so applying it would make
    the estimate worse. The bias is written as the error of the base itself, ``B`` with
    ``T_world_base_true = T_world_base @ B`` (so that an unpinned translation means "the base
    origin is where the model says", not a translation of the world origin), its tangent is
    projected onto the directions whose std is within the estimator's default limits
    (0.25 deg, 0.5 mm), and ``T_bias`` is rebuilt; the covariance is kept as it is.
    """
    M = T_world_base
    B = se3.inverse(M) @ se3.inverse(result.T_bias) @ M
    # T_bias @ Exp(xi) -> B @ Exp(eta), eta = -Ad(inv(B)) Ad(inv(M)) xi.
    A = -se3.adjoint(se3.inverse(B)) @ se3.adjoint(se3.inverse(M))
    scale = np.r_[np.full(3, math.radians(0.25)), np.full(3, 5e-4)]
    C = A @ result.covariance @ A.T / np.outer(scale, scale)
    w, V = np.linalg.eigh(0.5 * (C + C.T))
    pinned = V[:, w <= 1.0]
    z = se3.log(B) / scale
    B_pinned = se3.exp(scale * (pinned @ (pinned.T @ z)))
    return dataclasses.replace(result, T_bias=M @ se3.inverse(B_pinned) @ se3.inverse(M))


def calibrate_arm_base(results: Sequence[EpisodeResult], arm: str = "b", *,
                       errors: ErrorModel | None = None, cell: DualArmCell | None = None,
                       on_unobservable: str = "raise", max_slide: float = CALIBRATION_SLIDE,
                       **config: object) -> CalibrationResult:
    """Calibrate ``arm``'s base pose from the raw readings of usable episodes.

    Args:
        results: Episodes; failures and episodes whose pads sensed the object sliding more
            than ``max_slide`` are left out (:func:`calibration_rejection`), each named with
            its reason in the result's ``rejected``.
        arm: The biased arm; the other arm's base is the gauge.
        errors: The error model whose encoder noise sets the reading sigmas (default: exact
            encoders, readings weighted at 1 µm / 1 µrad).
        cell: The modelled cell the readings went through.
        on_unobservable: ``"raise"`` :class:`estimator.UnobservableBiasError` (its message
            names the direction) or ``"flag"`` it in the result's ``unobservable``.
        max_slide: Largest sensed slide along a holding hand's pads between two readings, m.
        **config: ``sigma_translation``/``sigma_rotation`` of the contact (as the episodes').

    Returns:
        The :class:`estimator.CalibrationResult` (``T_bias`` in the world frame; ``rejected``
        the episodes left out, by index in ``results``, with the reason). With
        ``on_unobservable="flag"`` and directions not pinned, ``T_bias`` keeps only the pinned
        part (:func:`_pinned_part`) and ``unobservable`` names the rest.

    Raises:
        SimConfigError: No usable episode (the reasons in the message).
    """
    cell = cell or DualArmCell()
    errors = errors or ErrorModel()
    cfg = EpisodeConfig(**config)  # type: ignore[arg-type]
    reasons = [calibration_rejection(r, max_slide) for r in results]
    ok = [r for r, why in zip(results, reasons, strict=True) if not why]
    rejected = tuple(f"episode {i}: {why}" for i, why in enumerate(reasons) if why)
    if not ok:
        raise SimConfigError(f"calibrate_arm_base needs successful episodes without a sensed "
                             f"slide; {'; '.join(rejected) or 'no episode given'}")
    trials, covs = [], []
    for r in ok:
        g = measured_grasps(r.grasps, r.plan, cell, sigma_translation=cfg.sigma_translation,
                            sigma_rotation=cfg.sigma_rotation)
        trials.append(g)
        covs.extend(reading_covariances(g, cell, errors, r.plan))
    st, sr = scalar_sigmas(covs)
    # Continuation: with near-exact readings (µm, µrad) and a start at the identity, LM's first
    # steps are so stiff that it stops at the start (measured: a 0.5 deg bias came back as
    # the identity); with loose readings and an unobservable direction it may creep along the
    # flat direction until max_iterations (measured: cost 0.04 after 100 iterations). Solve
    # with readings loosened to 0.1 mm / 1 mrad, then at the contact level, then as declared,
    # each from the previous solution; keep the last solve that converged.
    result, failure, start = None, None, None
    for s_t, s_r in ((max(st, _ROUGH[0]), max(sr, _ROUGH[1])),
                     (max(st, cfg.sigma_translation), max(sr, cfg.sigma_rotation)), (st, sr)):
        try:
            result = estimator.calibrate_handover_bias(
                trials, cell.T_world_base, arm=arm, reading_sigma_translation=s_t,
                reading_sigma_rotation=s_r, initial=start, on_unobservable="flag",
                max_iterations=300)
        except (estimator.ConvergenceError, estimator.IllConditionedError) as exc:
            failure = exc
            continue
        start = result.T_bias
    if result is None:
        raise SimConfigError(f"the base calibration did not converge: {failure}") from failure
    result = dataclasses.replace(result, rejected=rejected)
    if result.unobservable:
        result = _pinned_part(result, cell.T_world_base[arm])
    if result.unobservable and on_unobservable == "raise":
        raise estimator.UnobservableBiasError(
            f"the episodes do not pin the bias of arm {arm!r}: " + "; ".join(result.unobservable)
            + ". With three grasps per episode a base translation is never observable (the "
            "object position absorbs it): calibrate on four-grasp episodes (n_grasps=4, "
            "calibration_episodes) whose fourth jaw axes span the world directions; vary the "
            "handover orientation between episodes for the rotation; or pass "
            "on_unobservable='flag'.",
            result.unobservable, result)
    return result
