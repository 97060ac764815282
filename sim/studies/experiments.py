"""The full estimator comparison: one Monte Carlo run, three sweeps, a table and figures.

:func:`run_comparison` runs every method of :data:`estimator.METHODS` on kinematic-model trials
(:mod:`sim.studies.monte_carlo`: RMSE, RMSE / Cramér–Rao bound, NEES, run time), then the noise,
non-orthogonality and slip sweeps (:mod:`sim.studies.sweeps`), and writes the text tables
(:mod:`sim.studies.report`) and the figures (:mod:`sim.studies.figures`). The names of those
modules are re-exported here. Results do not depend on the executor (see
:mod:`sim.studies.monte_carlo`).

``regrasp sweep --out out/sweep`` runs it from the command line.
"""

from __future__ import annotations

import concurrent.futures
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from sim.studies.monte_carlo import (
    MethodStats,
    MonteCarloConfig,
    MonteCarloResult,
    resolve_grasps,
    run_monte_carlo,
    synthetic_grasps,
)
from sim.studies.report import format_sweep, format_table
from sim.studies.sweeps import (
    AXIS_ANGLES,
    NOISE_SCALES,
    SLIP_SIZES,
    Sweep,
    sweep_noise,
    sweep_non_orthogonality,
    sweep_slip,
)

__all__ = [
    "ComparisonReport",
    "MethodStats",
    "MonteCarloConfig",
    "MonteCarloResult",
    "Sweep",
    "format_sweep",
    "format_table",
    "resolve_grasps",
    "run_comparison",
    "run_monte_carlo",
    "sweep_noise",
    "sweep_non_orthogonality",
    "sweep_slip",
    "synthetic_grasps",
]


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
    points = len(NOISE_SCALES) + len(AXIS_ANGLES) + 2 * len(SLIP_SIZES)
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
        executor: See :func:`~sim.studies.monte_carlo.run_monte_carlo`.
        progress: See :func:`~sim.studies.monte_carlo.run_monte_carlo`; called for every chunk
            of every run.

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
        from sim.studies.figures import write_figures

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "table.txt").write_text(table + "\n")
        files = [out / "table.txt", *write_figures(out, noise=noise, orthogonality=ortho,
                                                   slip=slip)]
    return ComparisonReport(comparison, noise, ortho, slip, table, tuple(files))
