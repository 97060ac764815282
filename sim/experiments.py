"""Monte Carlo comparison of every estimator, and sweeps over noise, geometry and slips.

Each trial simulates a regrasp sequence with the kinematic model (random object pose in the
workspace, random placement error, measurement noise), runs every method of
:data:`estimator.METHODS` on it and records the error against the truth. Per method the result
gives the RMSE of position (m) and rotation (rad), its ratio to the Cramér–Rao bound (CRLB: the
inverse Fisher information at the truth, :func:`estimator.information.information_matrix` with
the true noise), the mean NEES for methods that give a covariance (6 when consistent), the
median run time, and for slip experiments the detection and identification rates.

Reproducibility: trials run in chunks of ``chunk_size``; chunk ``i`` draws from
``np.random.SeedSequence(seed).spawn(n_chunks)[i]``, so the numbers (not the run times) are the
same in-process and on any ``concurrent.futures.Executor``.

Run ``python -m sim.experiments --out out/compare`` for the table and figures.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import logging
import math
import multiprocessing
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy import stats
from scipy.spatial.transform import Rotation

import estimator
from estimator import se3
from estimator.information import information_matrix
from planning.paper_grasps import PAPER_OBJECTS, jaw_frame, paper_grasps
from sim.errors import SimConfigError
from sim.kinematic import KinematicConfig, simulate_grasps

__all__ = [
    "ComparisonReport",
    "MethodStats",
    "MonteCarloConfig",
    "MonteCarloResult",
    "Sweep",
    "format_sweep",
    "format_table",
    "main",
    "resolve_grasps",
    "run_comparison",
    "run_monte_carlo",
    "sweep_noise",
    "sweep_non_orthogonality",
    "sweep_slip",
    "synthetic_grasps",
]

_LOG = logging.getLogger(__name__)
_DEFAULT_SIGMA_T = 2e-4
_DEFAULT_SIGMA_R = math.radians(0.1)
#: Sweep points of :func:`run_comparison`: noise scales, axis angles, slip sizes x {3, 4 grasps}.
_NOISE_SCALES = (0.0, 0.5, 1.0, 2.0, 4.0)
_AXIS_ANGLES = (90.0, 75.0, 60.0, 45.0, 30.0, 20.0)
_SLIP_SIZES = (0.0, 0.5, 1.0, 2.0, 4.0)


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
        chunk_size: Trials per chunk (the unit of parallel work and of seeding).
        seed: Root seed.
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

    def __post_init__(self) -> None:
        if self.n_trials < 1 or self.chunk_size < 1:
            raise SimConfigError(
                f"n_trials and chunk_size must be >= 1, got {self.n_trials}, {self.chunk_size}"
            )
        if self.noise_translation < 0 or self.noise_rotation < 0:
            raise SimConfigError(
                f"noise must be >= 0, got {self.noise_translation!r}, {self.noise_rotation!r}"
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
        runtime_median: Median wall time of one estimate, s.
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


@dataclass(frozen=True)
class Sweep:
    """Monte Carlo runs over one parameter.

    Attributes:
        parameter: What varies, with its unit (``"noise scale"``, ``"axis angle (deg)"``...).
        values: The parameter values.
        results: One :class:`MonteCarloResult` per value (per ``variant`` if any).
        variant: Label of the series the run belongs to (e.g. ``"3 grasps"``), one per result.
    """

    parameter: str
    values: tuple[float, ...]
    results: tuple[MonteCarloResult, ...]
    variant: tuple[str, ...]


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


def _detect(est: estimator.PoseEstimate, slip_index: int, confidence: float) -> tuple[bool, bool]:
    diag = est.info.get("diagnostics")
    if diag is not None:
        flagged = tuple(diag.flagged)
        return bool(flagged), slip_index in flagged
    chi2 = est.chi2
    dof = 3 * chi2.size - 6
    if dof <= 0:
        return False, False
    detected = bool(stats.chi2.sf(float(np.sum(chi2)), dof) < 1.0 - confidence)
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
    crlb: list[tuple[float, float]] = []
    raw: dict[str, dict[str, list]] = {
        m: {"dp": [], "dr": [], "nees": [], "time": [], "det": [], "ident": [], "fail": []}
        for m in methods
    }
    for _ in range(n):
        R = Rotation.random(random_state=rng).as_matrix()
        p = center + rng.uniform(-config.workspace_half_width, config.workspace_half_width, 3)
        trial = simulate_grasps(grasps, rng, T_ref_object_placed=se3.make_pose(R, p), config=kin)
        obs = list(trial.observations)
        if config.slip_index is not None:
            k = config.slip_index
            slip = se3.exp([config.slip_rotation, 0, 0, 0, config.slip_translation, 0])
            obs[k] = replace(obs[k], T_ref_grasp=obs[k].T_ref_grasp @ slip)
        T_true = trial.T_ref_object_true
        # The Fisher information at the truth, with the free (slide, spin) parts each grasp
        # actually had: they move the linearisation point of the pinned residual.
        crlb.append(_crlb_at_truth(T_true, trial.observations, config))
        for m in methods:
            out = raw[m]
            t0 = time.perf_counter()
            try:
                est = estimator.METHODS[m](obs)
            except (estimator.EstimatorError, np.linalg.LinAlgError) as exc:
                # A crash of one method on one trial is a result to count, not a reason to
                # lose the run; it is logged so that it gets fixed.
                if not isinstance(exc, estimator.EstimatorError):
                    _LOG.warning("method %r raised %s: %s", m, type(exc).__name__, exc)
                out["fail"].append(1)
                continue
            out["time"].append(time.perf_counter() - t0)
            out["dp"].append(est.position - T_true[:3, 3])
            out["dr"].append(Rotation.from_matrix(T_true[:3, :3].T @ est.rotation).as_rotvec())
            if est.covariance is not None:
                xi = se3.log(se3.inverse(est.T_ref_object) @ T_true)
                out["nees"].append(float(xi @ np.linalg.lstsq(est.covariance, xi, rcond=None)[0]))
            if config.slip_index is not None:
                det, ident = _detect(est, config.slip_index, config.confidence)
                out["det"].append(det)
                out["ident"].append(ident)
    out = {
        m: {k: np.array(v, dtype=float).reshape(len(v), 3 if k in ("dp", "dr") else 1)
            for k, v in d.items()}
        for m, d in raw.items()
    }
    return {"crlb": np.array(crlb).reshape(-1, 2)}, out


def _crlb_at_truth(
    T_true: np.ndarray, observations: Sequence[estimator.GraspObservation],
    config: MonteCarloConfig,
) -> tuple[float, float]:
    """``trace`` of the translation and rotation blocks of the CRLB of one trial (m², rad²)."""
    if config.noise_translation == 0 or config.noise_rotation == 0:
        return 0.0, 0.0
    cov = np.linalg.inv(information_matrix(T_true, observations))  # declared sigmas = noise
    return float(np.trace(cov[3:, 3:])), float(np.trace(cov[:3, :3]))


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
        n_ok = len(d["time"])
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


def sweep_noise(
    obj: str | np.ndarray,
    scales: Sequence[float] = _NOISE_SCALES,
    config: MonteCarloConfig | None = None,
    *,
    executor: concurrent.futures.Executor | None = None,
    progress: Callable[[int], None] | None = None,
) -> Sweep:
    """Monte Carlo at noise ``scale * (config.noise_translation, config.noise_rotation)``."""
    cfg = config or MonteCarloConfig()
    results = tuple(
        run_monte_carlo(obj, replace(cfg, noise_translation=s * cfg.noise_translation,
                                     noise_rotation=s * cfg.noise_rotation), executor=executor,
                        progress=progress)
        for s in scales
    )
    return Sweep("noise scale", tuple(float(s) for s in scales), results, ("",) * len(scales))


def sweep_non_orthogonality(
    angles_deg: Sequence[float] = _AXIS_ANGLES,
    config: MonteCarloConfig | None = None,
    *,
    executor: concurrent.futures.Executor | None = None,
    progress: Callable[[int], None] | None = None,
) -> Sweep:
    """Monte Carlo on :func:`synthetic_grasps` triplets whose axes 2 and 3 are ``alpha`` apart."""
    cfg = config or MonteCarloConfig()
    results = tuple(run_monte_carlo(synthetic_grasps(a), cfg, executor=executor,
                                    progress=progress)
                    for a in angles_deg)
    return Sweep("axis angle (deg)", tuple(float(a) for a in angles_deg), results,
                 ("",) * len(angles_deg))


def sweep_slip(
    sizes_mm: Sequence[float] = _SLIP_SIZES,
    *,
    deg_per_mm: float = 0.5,
    slip_index: int = 1,
    config: MonteCarloConfig | None = None,
    executor: concurrent.futures.Executor | None = None,
    progress: Callable[[int], None] | None = None,
) -> Sweep:
    """One slipped grasp of growing size, on the synthetic orthogonal triplet, with a 4th or not.

    A slip of size ``s`` mm offsets grasp ``slip_index`` by ``s`` mm along its jaw axis and tilts
    it by ``deg_per_mm * s`` degrees about the jaw x axis. With three grasps the offsets have no
    redundancy (they fix the position), so only the tilt is detectable.
    """
    cfg = config or MonteCarloConfig()
    results, values, variant = [], [], []
    for fourth in (False, True):
        grasps = synthetic_grasps(90.0, fourth=fourth)
        for s in sizes_mm:
            run = replace(cfg, slip_index=slip_index, slip_translation=1e-3 * s,
                          slip_rotation=math.radians(deg_per_mm * s))
            results.append(run_monte_carlo(grasps, run, executor=executor, progress=progress))
            values.append(float(s))
            variant.append(f"{len(grasps)} grasps")
    return Sweep("slip size (mm)", tuple(values), tuple(results), tuple(variant))


def format_table(result: MonteCarloResult, title: str = "") -> str:
    """Plain-text table of a run (mm, deg, µs)."""
    head = (f"{'method':<8} {'ok':>5} {'fail':>5} {'pos mm':>9} {'rot deg':>9} {'pos/CRLB':>9} "
            f"{'rot/CRLB':>9} {'NEES':>6} {'time µs':>9}")
    lines = [title] if title else []
    c = result.config
    lines.append(f"{c.n_trials} trials, noise {c.noise_translation * 1e3:.3g} mm / "
                 f"{math.degrees(c.noise_rotation):.3g} deg; CRLB "
                 f"{result.stats[0].crlb_position * 1e3:.4g} mm / "
                 f"{math.degrees(result.stats[0].crlb_rotation):.4g} deg")
    lines += [head, "-" * len(head)]
    for s in result.stats:
        lines.append(
            f"{s.method:<8} {s.n_ok:>5} {s.n_failed:>5} {s.rmse_position * 1e3:>9.4f} "
            f"{math.degrees(s.rmse_rotation):>9.4f} {s.ratio_position:>9.3f} "
            f"{s.ratio_rotation:>9.3f} {s.nees_mean:>6.2f} {s.runtime_median * 1e6:>9.0f}"
        )
    return "\n".join(lines)


def format_sweep(sweep: Sweep, title: str = "") -> str:
    """Plain-text table of a sweep: per value and method, RMSE (mm, deg), ratios, NEES, rates."""
    lines = [title] if title else []
    head = (f"{'series':<9} {sweep.parameter:>16} {'method':<8} {'pos mm':>9} {'rot deg':>9} "
            f"{'pos/CRLB':>9} {'NEES':>6} {'detect':>7} {'ident':>6}")
    lines += [head, "-" * len(head)]
    for v, var, res in zip(sweep.values, sweep.variant, sweep.results, strict=True):
        for s in res.stats:
            lines.append(
                f"{var:<9} {v:>16.4g} {s.method:<8} {s.rmse_position * 1e3:>9.4f} "
                f"{math.degrees(s.rmse_rotation):>9.4f} {s.ratio_position:>9.3f} "
                f"{s.nees_mean:>6.2f} {s.detection_rate:>7.2f} {s.identification_rate:>6.2f}"
            )
    return "\n".join(lines)


@dataclass(frozen=True)
class ComparisonReport:
    """Everything :func:`run_comparison` computed, and the text it wrote.

    Attributes:
        comparison: The run at the nominal noise on the chosen object.
        noise: Sweep over noise scale on the same object.
        orthogonality: Sweep over the angle between jaw axes (synthetic triplets).
        slip: Sweep over the size of one slipped grasp, 3 and 4 grasps.
        table: The text report.
        files: Paths written (empty without ``out_dir``).
    """

    comparison: MonteCarloResult
    noise: Sweep
    orthogonality: Sweep
    slip: Sweep
    table: str
    files: tuple[Path, ...]


def comparison_trial_count(n_trials: int, sweep_trials: int) -> int:
    """How many trials :func:`run_comparison` simulates (for a progress bar's total)."""
    points = len(_NOISE_SCALES) + len(_AXIS_ANGLES) + 2 * len(_SLIP_SIZES)
    return n_trials + sweep_trials * points


def run_comparison(
    out_dir: str | Path | None = None,
    *,
    obj: str | np.ndarray = "diamond_l",
    n_trials: int = 100,
    sweep_trials: int = 40,
    seed: int = 0,
    executor: concurrent.futures.Executor | None = None,
    progress: Callable[[int], None] | None = None,
) -> ComparisonReport:
    """The comparison and the three sweeps; with ``out_dir``, write ``table.txt`` and figures.

    Args:
        out_dir: Directory for ``table.txt`` and the PNG figures (created), or ``None``.
        obj: Paper object name or ``(N, 4, 4)`` grasps for the comparison and noise sweep.
        n_trials: Trials of the comparison run.
        sweep_trials: Trials per sweep point.
        seed: Root seed.
        executor: See :func:`run_monte_carlo`.
        progress: See :func:`run_monte_carlo`; called for every chunk of every run.

    Returns:
        The :class:`ComparisonReport`.
    """
    base = MonteCarloConfig(n_trials=n_trials, seed=seed)
    sweep_cfg = replace(base, n_trials=sweep_trials)
    comparison = run_monte_carlo(obj, base, executor=executor, progress=progress)
    noise = sweep_noise(obj, config=sweep_cfg, executor=executor, progress=progress)
    ortho = sweep_non_orthogonality(config=sweep_cfg, executor=executor, progress=progress)
    slip = sweep_slip(config=sweep_cfg, executor=executor, progress=progress)
    name = obj if isinstance(obj, str) else f"{len(obj)} grasps"
    table = "\n\n".join([
        format_table(comparison, f"== Comparison on {name} =="),
        format_sweep(noise, f"== Noise sweep on {name} =="),
        format_sweep(ortho, "== Non-orthogonality sweep (synthetic triplets) =="),
        format_sweep(slip, "== Slip sweep (synthetic, grasp 2 slips) =="),
    ])
    files: list[Path] = []
    if out_dir is not None:
        from sim.figures import write_figures

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "table.txt").write_text(table + "\n")
        files = [out / "table.txt", *write_figures(out, noise=noise, orthogonality=ortho,
                                                   slip=slip)]
    return ComparisonReport(comparison, noise, ortho, slip, table, tuple(files))


def main(argv: Sequence[str] | None = None) -> int:
    """CLI: ``python -m sim.experiments --out out/compare [--object diamond_l] [--workers 2]``."""
    parser = argparse.ArgumentParser(prog="python -m sim.experiments", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("out/compare"))
    parser.add_argument("--object", choices=PAPER_OBJECTS, default="diamond_l")
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--sweep-trials", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=0,
                        help="processes (spawn); 0 runs in-process")
    args = parser.parse_args(argv)
    kwargs = dict(obj=args.object, n_trials=args.trials, sweep_trials=args.sweep_trials,
                  seed=args.seed)
    if args.workers > 0:
        with concurrent.futures.ProcessPoolExecutor(
            args.workers, mp_context=multiprocessing.get_context("spawn")
        ) as pool:
            report = run_comparison(args.out, executor=pool, **kwargs)
    else:
        report = run_comparison(args.out, **kwargs)
    sys.stdout.write(report.table + "\n\nwrote " + ", ".join(map(str, report.files)) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
