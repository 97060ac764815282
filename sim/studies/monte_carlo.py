"""Monte Carlo comparison of every estimator on kinematic-model regrasp sequences.

Each trial simulates a regrasp sequence with the kinematic model (random object pose in the
workspace, random placement error, measurement noise), runs every method of
:data:`estimator.METHODS` on it and records the error against the truth. ``"exact"`` runs on
a chunk of trials at once (:func:`estimator.estimate_batch`, the same numbers as the single-trial
method); with ``batched_ml`` so do ``"gtsam"`` and ``"casadi"`` (their maximum likelihood, equal
per trial to 1e-9), otherwise they run one trial at a time, as a user calls them. Per method
the result gives the RMSE of position (m) and rotation (rad), its ratio to the Cramér–Rao
bound (CRLB: the inverse Fisher information at the truth,
:func:`estimator.information.information_matrix` with the true noise), the mean NEES for
methods that give a covariance (6 when consistent), the median run time, and for slip
experiments the detection and identification rates.

Reproducibility: trials run in chunks of ``chunk_size``; chunk ``i`` draws from
``np.random.SeedSequence(seed).spawn(n_chunks)[i]``, so the numbers (not the run times) are the
same in-process and on any ``concurrent.futures.Executor``.

The sweeps over one parameter are in :mod:`sim.studies.sweeps`, the text tables in
:mod:`sim.studies.report` and the full comparison with its CLI in :mod:`sim.studies.experiments`.
"""

from __future__ import annotations

import concurrent.futures
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

import estimator
from estimator import kernels, se3
from estimator.measurement import stacked_residuals
from estimator.stats import chi2_sf
from planning.paper_grasps import jaw_frame, paper_grasps
from sim.errors import SimConfigError
from sim.kinematic import KinematicConfig, draw_errors, simulate_trials

__all__ = [
    "MethodStats",
    "MonteCarloConfig",
    "MonteCarloResult",
    "resolve_grasps",
    "run_monte_carlo",
    "synthetic_grasps",
]

_LOG = logging.getLogger(__name__)
_DEFAULT_SIGMA_T = 2e-4
_DEFAULT_SIGMA_R = math.radians(0.1)


@dataclass(frozen=True)
class MonteCarloConfig:
    """What one Monte Carlo run simulates.

    Attributes:
        n_trials: Number of simulated regrasp sequences.
        noise_translation: Std of the measured jaw offset, m (0: noise-free).
        noise_rotation: Std of each measured pad tilt, rad (0: noise-free).
        placement_sigma_position: Std of the planner's object position error, m.
        placement_sigma_rotation: Std of the planner's object rotation error, rad.
        workspace_center: ``(3,)`` centre of the random object positions, m, reference frame.
        workspace_half_width: Object positions are uniform in a cube of this half width, m.
        methods: Method names to run; ``None``: every method in :data:`estimator.METHODS`.
        slip_index: Grasp whose measurement slips, or ``None``.
        slip_rotation: Tilt of the slip about the jaw's x axis, rad.
        slip_translation: Offset of the slip along the jaw axis (y), m.
        confidence: Confidence of the fallback chi-square slip test.
        chunk_size: Trials per chunk (the unit of parallel work, of seeding and of a batch).
        seed: Root seed.
        batched_ml: Run ``"gtsam"`` and ``"casadi"`` as one batched maximum-likelihood solve
            per chunk (:func:`estimator.estimate_batch`) instead of one call per trial; a trial
            the batch does not converge on falls back to the single-trial ``"gtsam"``.
    """

    n_trials: int = 100
    noise_translation: float = _DEFAULT_SIGMA_T
    noise_rotation: float = _DEFAULT_SIGMA_R
    placement_sigma_position: float = 0.005
    placement_sigma_rotation: float = math.radians(3.0)
    workspace_center: tuple[float, float, float] = (0.4, 0.0, 0.3)
    workspace_half_width: float = 0.1
    methods: tuple[str, ...] | None = None
    slip_index: int | None = None
    slip_rotation: float = 0.0
    slip_translation: float = 0.0
    confidence: float = 0.99
    chunk_size: int = 25
    seed: int = 0
    batched_ml: bool = False

    def __post_init__(self) -> None:
        if self.n_trials < 1 or self.chunk_size < 1:
            raise SimConfigError(
                f"n_trials and chunk_size must be >= 1, got {self.n_trials}, {self.chunk_size}"
            )
        if self.noise_translation < 0 or self.noise_rotation < 0:
            raise SimConfigError(
                f"noise must be >= 0, got {self.noise_translation!r}, {self.noise_rotation!r}"
            )
        if (self.noise_translation == 0) != (self.noise_rotation == 0):
            # The estimators need positive declared sigmas: with one noise at zero the declared
            # value, the NEES and the bound of that component would mean nothing.
            raise SimConfigError(
                "noise_translation and noise_rotation must both be 0 (noise-free) or both "
                f"positive, got {self.noise_translation!r} m and {self.noise_rotation!r} rad"
            )


@dataclass(frozen=True)
class MethodStats:
    """One method's figures over a Monte Carlo run (SI units; NaN where undefined).

    Attributes:
        method: Method name.
        n_ok: Trials the method solved.
        n_failed: Trials it raised an :class:`estimator.EstimatorError` on.
        rmse_position: RMSE of the object origin, m.
        rmse_rotation: RMSE of the rotation angle, rad.
        crlb_position: Bound on ``rmse_position``: ``sqrt`` of the trial mean of the trace of
            the CRLB's translation block, m.
        crlb_rotation: The same for rotation, rad.
        ratio_position: ``rmse_position / crlb_position`` (NaN when the bound is 0).
        ratio_rotation: ``rmse_rotation / crlb_rotation``.
        nees_mean: Mean normalised estimation error squared (6 dof), or NaN without covariance.
        runtime_median: Median wall time of one estimate, s; for a method run batched, the
            median over chunks of the batch's wall time per trial.
        detection_rate: Fraction of trials in which a slip was detected.
        identification_rate: Fraction in which the slipped grasp was the one flagged.
    """

    method: str
    n_ok: int
    n_failed: int
    rmse_position: float
    rmse_rotation: float
    crlb_position: float
    crlb_rotation: float
    ratio_position: float
    ratio_rotation: float
    nees_mean: float
    runtime_median: float
    detection_rate: float
    identification_rate: float


@dataclass(frozen=True)
class MonteCarloResult:
    """A Monte Carlo run: its configuration and one :class:`MethodStats` per method."""

    config: MonteCarloConfig
    stats: tuple[MethodStats, ...]

    def __getitem__(self, method: str) -> MethodStats:
        """The statistics of ``method``."""
        for s in self.stats:
            if s.method == method:
                return s
        raise KeyError(f"no method {method!r} in this result: {[s.method for s in self.stats]}")


def synthetic_grasps(alpha_deg: float = 90.0, *, fourth: bool = False) -> np.ndarray:
    """Jaw frames on a generic ~0.15 m object: axes z, x, and one at ``alpha_deg`` from x.

    Grasp 1's axis is orthogonal to the others (as the paper's sequential derivation assumes);
    grasps 2 and 3 are ``alpha_deg`` apart (90: orthogonal triplet; the diamond L is 75). The
    optional fourth grasp has the oblique axis ``(1, 1, 1)/sqrt(3)``, so that every grasp's
    offset is checked by the others.

    Returns:
        ``(3, 4, 4)`` or ``(4, 4, 4) float``, ``T_object_grasp``, object frame, metres.

    Raises:
        ValueError: ``alpha_deg`` outside ``(0, 90]``.
    """
    if not 0.0 < alpha_deg <= 90.0:
        raise SimConfigError(f"alpha_deg must be in (0, 90], got {alpha_deg!r}")
    a = math.radians(alpha_deg)
    grasps = [
        jaw_frame([0.0, -0.07, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]),
        jaw_frame([0.0, 0.0, 0.07], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]),
        jaw_frame([0.03, 0.03, 0.03], [math.cos(a), math.sin(a), 0.0], [0.0, 0.0, -1.0]),
    ]
    if fourth:
        grasps.append(jaw_frame([0.0, -0.03, 0.02], [1.0, 1.0, 1.0], [1.0, -1.0, 0.0]))
    return np.array(grasps)


def resolve_grasps(obj: str | np.ndarray) -> np.ndarray:
    """``(N, 4, 4)`` planned grasps from a paper object name or an array of jaw frames."""
    if isinstance(obj, str):
        return paper_grasps(obj)
    grasps = np.asarray(obj, dtype=float)
    if grasps.ndim != 3 or grasps.shape[1:] != (4, 4):
        raise SimConfigError(f"grasps must have shape (N, 4, 4), got {grasps.shape}")
    return grasps


def _declared(noise: float, default: float) -> float:
    return noise if noise > 0 else default


def _detect(
    flagged: tuple[int, ...] | None, T: np.ndarray, observations: list, slip_index: int,
    confidence: float,
) -> tuple[bool, bool]:
    if flagged is not None:
        return bool(flagged), slip_index in flagged
    chi2 = np.sum(stacked_residuals(T, observations) ** 2, axis=1)
    dof = 3 * chi2.size - 6
    if dof <= 0:
        return False, False
    detected = bool(chi2_sf(dof, float(np.sum(chi2))) < 1.0 - confidence)
    return detected, detected and int(np.argmax(chi2)) == slip_index


def _run_chunk(
    grasps: np.ndarray, config: MonteCarloConfig, n: int, seed: np.random.SeedSequence
) -> tuple[dict[str, np.ndarray], dict[str, dict[str, np.ndarray]]]:
    """Simulate ``n`` trials and run every method on each (top level: picklable)."""
    rng = np.random.default_rng(seed)
    methods = config.methods or tuple(estimator.METHODS)
    kin = KinematicConfig(
        placement_sigma_position=config.placement_sigma_position,
        placement_sigma_rotation=config.placement_sigma_rotation,
        noise_translation=config.noise_translation,
        noise_rotation=config.noise_rotation,
        sigma_translation=_declared(config.noise_translation, _DEFAULT_SIGMA_T),
        sigma_rotation=_declared(config.noise_rotation, _DEFAULT_SIGMA_R),
    )
    center = np.asarray(config.workspace_center, dtype=float)
    raw: dict[str, dict[str, list]] = {
        m: {"dp": [], "dr": [], "nees": [], "time": [], "det": [], "ident": [], "fail": []}
        for m in methods
    }
    placed, errors, noises = [], [], []
    for _ in range(n):
        R = se3.random_rotation(rng)  # drawn before the position: the order fixes the numbers
        p = center + rng.uniform(-config.workspace_half_width, config.workspace_half_width, 3)
        placed.append(se3.make_pose(R, p))
        xi, noise = draw_errors(rng, len(grasps), kin)
        errors.append(xi)
        noises.append(noise)
    T_placed = np.array(placed)
    simulated = simulate_trials(grasps, T_placed, T_placed @ kernels.se3_exp(np.array(errors)),
                                np.array(noises), config=kin)
    trials, truths = [], []
    for trial in simulated:
        obs = list(trial.observations)
        if config.slip_index is not None:
            k = config.slip_index
            slip = se3.exp([config.slip_rotation, 0, 0, 0, config.slip_translation, 0])
            obs[k] = replace(obs[k], T_ref_grasp=obs[k].T_ref_grasp @ slip)
        trials.append((obs, trial.observations))
        truths.append(trial.T_ref_object_true)
    T_true = np.array(truths)
    # The Fisher information at the truth, with the free (slide, spin) parts each grasp
    # actually had: they move the linearisation point of the pinned residual.
    crlb = _crlb_at_truth(T_true, [t[1] for t in trials], config)
    observations = [t[0] for t in trials]
    batched = {"exact"} | ({"gtsam", "casadi"} & set(methods) if config.batched_ml else set())
    for m in methods:
        if m in batched:
            ests, seconds = _run_batched(m, observations, config)
        else:
            ests, seconds = _run_single(m, observations, config.slip_index is not None)
        _record(raw[m], ests, seconds, T_true, observations, config)
    out = {
        m: {k: np.array(v, dtype=float).reshape(len(v), 3 if k in ("dp", "dr") else 1)
            for k, v in d.items()}
        for m, d in raw.items()
    }
    return {"crlb": crlb}, out


#: One trial's outcome: ``(T_ref_object, covariance or None, flagged grasps or None)``, or
#: ``None`` for a failure.
_Outcome = tuple[np.ndarray, np.ndarray | None, tuple[int, ...] | None] | None


def _run_single(
    method: str, observations: list[list[estimator.GraspObservation]], diagnose: bool
) -> tuple[list[_Outcome], list[float]]:
    """``method`` on each trial in turn; per-trial outcomes and wall times (s).

    ``diagnose``: read the estimates' slip flags (computed on first access, after the timing).
    """
    fn = estimator.METHODS[method]
    ests: list[_Outcome] = []
    seconds: list[float] = []
    for obs in observations:
        t0 = time.perf_counter()
        try:
            est = fn(obs)
        except (estimator.EstimatorError, np.linalg.LinAlgError) as exc:
            # A crash of one method on one trial is a result to count, not a reason to
            # lose the run; it is logged so that it gets fixed.
            if not isinstance(exc, estimator.EstimatorError):
                _LOG.warning("method %r raised %s: %s", method, type(exc).__name__, exc)
            ests.append(None)
            continue
        seconds.append(time.perf_counter() - t0)
        ests.append((est.T_ref_object, est.covariance, _flagged(est) if diagnose else None))
    return ests, seconds


def _flagged(est: estimator.PoseEstimate) -> tuple[int, ...] | None:
    diag = est.diagnostics
    return None if diag is None else tuple(diag.flagged)


def _run_batched(
    method: str, observations: list[list[estimator.GraspObservation]],
    config: MonteCarloConfig,
) -> tuple[list[_Outcome], list[float]]:
    """``method`` on all trials at once; per-trial outcomes and the batch's time per trial."""
    t0 = time.perf_counter()
    try:
        batch = estimator.estimate_batch(observations,
                                         method="exact" if method == "exact" else "ml")
    except estimator.EstimatorError:
        # The planned grasps are shared: a degenerate set fails every trial.
        return [None] * len(observations), []
    ests: list[_Outcome] = []
    for i, obs in enumerate(observations):
        cov = None if batch.covariance is None else batch.covariance[i]
        T = batch.T_ref_object[i]
        if not batch.converged[i]:
            est = estimator.estimate_gtsam(obs)
            T, cov = est.T_ref_object, est.covariance
        flagged = None
        if config.slip_index is not None and method != "exact":
            flagged = tuple(estimator.diagnose(T, obs).flagged)
        ests.append((T, cov, flagged))
    return ests, [(time.perf_counter() - t0) / len(observations)]


def _record(
    out: dict[str, list], ests: list[_Outcome], seconds: list[float], T_true: np.ndarray,
    observations: list[list[estimator.GraspObservation]], config: MonteCarloConfig,
) -> None:
    """Errors against the truth (all trials at once), NEES and slip detection of one method."""
    ok = [i for i, e in enumerate(ests) if e is not None]
    out["fail"].extend([1] * (len(ests) - len(ok)))
    out["time"].extend(seconds)
    if not ok:
        return
    T = np.array([ests[i][0] for i in ok])
    Tt = T_true[ok]
    out["dp"].extend(T[:, :3, 3] - Tt[:, :3, 3])
    out["dr"].extend(kernels.so3_log(np.swapaxes(Tt[:, :3, :3], -1, -2) @ T[:, :3, :3]))
    with_cov = [j for j, i in enumerate(ok) if ests[i][1] is not None]
    if with_cov:
        cov = np.array([ests[ok[j]][1] for j in with_cov])
        xi = kernels.se3_log(kernels.inverse(T[with_cov]) @ Tt[with_cov])
        out["nees"].extend(np.sum(xi * np.linalg.solve(cov, xi[..., None])[..., 0], axis=-1))
    if config.slip_index is not None:
        for i in ok:
            det, ident = _detect(ests[i][2], ests[i][0], observations[i], config.slip_index,
                                 config.confidence)
            out["det"].append(det)
            out["ident"].append(ident)


def _crlb_at_truth(
    T_true: np.ndarray, observations: Sequence[Sequence[estimator.GraspObservation]],
    config: MonteCarloConfig,
) -> np.ndarray:
    """``(B, 2)``: ``trace`` of the translation and rotation blocks of each trial's CRLB (m², rad²).

    The information is ``J^T J`` of the whitened residual at the truth (declared sigmas = noise),
    as :func:`estimator.information.information_matrix`, for all trials at once.
    """
    if config.noise_translation == 0 or config.noise_rotation == 0:
        return np.zeros((len(T_true), 2))
    flat = [o for obs in observations for o in obs]
    B, n = len(T_true), len(observations[0])
    _, J = kernels.pinned_residuals(
        T_true,
        np.array([o.T_grasp_object for o in flat]).reshape(B, n, 4, 4),
        np.array([o.T_ref_grasp for o in flat]).reshape(B, n, 4, 4),
        np.array([o.sqrt_information for o in flat]).reshape(B, n, 3),
        jacobian=True,
    )
    J = J.reshape(B, 3 * n, 6)
    cov = np.linalg.inv(np.swapaxes(J, -1, -2) @ J)
    return np.stack([np.trace(cov[:, 3:, 3:], axis1=1, axis2=2),
                     np.trace(cov[:, :3, :3], axis1=1, axis2=2)], axis=1)


def _ratio(a: float, b: float) -> float:
    return float(a / b) if b > 0 else math.nan


def _mean(a: np.ndarray) -> float:
    return float(np.mean(a)) if a.size else math.nan


def run_monte_carlo(
    obj: str | np.ndarray,
    config: MonteCarloConfig | None = None,
    *,
    executor: concurrent.futures.Executor | None = None,
    progress: Callable[[int], None] | None = None,
) -> MonteCarloResult:
    """Run every method on ``config.n_trials`` simulated regrasp sequences.

    Args:
        obj: A paper object name (``"l_bar"``, ``"diamond_l"``) or ``(N, 4, 4)`` planned grasps.
        config: What to simulate; default :class:`MonteCarloConfig`.
        executor: Runs the chunks (e.g. a ``ProcessPoolExecutor`` with the ``"spawn"`` context,
            or a Dask client's executor); ``None`` runs them in this process.
        progress: Called with the number of trials of each chunk as it finishes (for a
            progress bar); chunks may finish out of order, results are collected in order.

    Returns:
        The :class:`MonteCarloResult`; identical numbers (run times aside) for any executor.
    """
    cfg = config or MonteCarloConfig()
    grasps = resolve_grasps(obj)
    sizes = [cfg.chunk_size] * (cfg.n_trials // cfg.chunk_size)
    if cfg.n_trials % cfg.chunk_size:
        sizes.append(cfg.n_trials % cfg.chunk_size)
    seeds = np.random.SeedSequence(cfg.seed).spawn(len(sizes))
    if executor is None:
        chunks = []
        for n, s in zip(sizes, seeds, strict=True):
            chunks.append(_run_chunk(grasps, cfg, n, s))
            if progress is not None:
                progress(n)
    else:
        futures = [executor.submit(_run_chunk, grasps, cfg, n, s)
                   for n, s in zip(sizes, seeds, strict=True)]
        if progress is not None:
            for n, f in zip(sizes, futures, strict=True):
                f.add_done_callback(lambda _, n=n: progress(n))
        chunks = [f.result() for f in futures]
    crlb_p, crlb_r = np.sqrt(np.mean(np.concatenate([c[0]["crlb"] for c in chunks]), axis=0))
    chunks = [c[1] for c in chunks]
    out = []
    for m in chunks[0]:
        d = {k: np.concatenate([c[m][k] for c in chunks]) for k in chunks[0][m]}
        n_ok = len(d["dp"])
        rmse_p = math.sqrt(np.sum(d["dp"] ** 2) / n_ok) if n_ok else math.nan
        rmse_r = math.sqrt(np.sum(d["dr"] ** 2) / n_ok) if n_ok else math.nan
        out.append(MethodStats(
            method=m, n_ok=n_ok, n_failed=len(d["fail"]),
            rmse_position=rmse_p, rmse_rotation=rmse_r,
            crlb_position=float(crlb_p), crlb_rotation=float(crlb_r),
            ratio_position=_ratio(rmse_p, crlb_p), ratio_rotation=_ratio(rmse_r, crlb_r),
            nees_mean=_mean(d["nees"]),
            runtime_median=float(np.median(d["time"])) if n_ok else math.nan,
            detection_rate=_mean(d["det"]), identification_rate=_mean(d["ident"]),
        ))
    return MonteCarloResult(cfg, tuple(out))
