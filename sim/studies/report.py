"""Plain-text tables of a Monte Carlo run and of a sweep (mm, deg, µs).

Each table ends with the range that sampling noise alone gives its ratios and NEES at its
number of trials, so that a reader does not take 0.88 at 40 trials for an estimator beating the
Cramér–Rao bound.
"""

from __future__ import annotations

import math

from estimator.stats import chi2_ppf
from sim.studies.monte_carlo import MonteCarloResult
from sim.studies.sweeps import Sweep

__all__ = ["format_sweep", "format_table", "sampling_ranges"]

_NO_COVARIANCE = "-"


def sampling_ranges(n_trials: int, level: float = 0.95) -> tuple[tuple[float, float],
                                                                  tuple[float, float]]:
    """Central ranges of RMSE/CRLB and of mean NEES for an efficient estimator at ``n_trials``.

    The squared position (or rotation) error of an estimator at the bound is a sum of three
    squared Gaussians, taken here as isotropic (chi-square, 3 dof; an anisotropic covariance
    gives a somewhat wider range); the NEES of a consistent one is chi-square with 6 dof.

    Args:
        n_trials: Trials averaged (> 0).
        level: Probability mass of the central range.

    Returns:
        ``((ratio_low, ratio_high), (nees_low, nees_high))``.
    """
    tail = (1.0 - level) / 2.0
    k = 3 * n_trials
    ratio = (math.sqrt(chi2_ppf(tail, k) / k), math.sqrt(chi2_ppf(1.0 - tail, k) / k))
    d = 6 * n_trials
    nees = (chi2_ppf(tail, d) / n_trials, chi2_ppf(1.0 - tail, d) / n_trials)
    return ratio, nees


def _sampling_note(n_trials: int) -> str:
    (r_lo, r_hi), (n_lo, n_hi) = sampling_ranges(n_trials)
    return (f"sampling noise at {n_trials} trials (95 %, estimator at the bound): RMSE/CRLB in "
            f"[{r_lo:.2f}, {r_hi:.2f}], NEES in [{n_lo:.2f}, {n_hi:.2f}]; "
            f"NEES '{_NO_COVARIANCE}': the method reports no covariance")


def _nees(value: float) -> str:
    return f"{_NO_COVARIANCE:>6}" if math.isnan(value) else f"{value:>6.2f}"


def format_table(result: MonteCarloResult, title: str = "") -> str:
    """Plain-text table of a run (mm, deg, µs)."""
    head = (f"{'method':<8} {'ok':>5} {'fail':>5} {'RMSE mm':>9} {'RMSE deg':>9} {'pos/CRLB':>9} "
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
            f"{s.ratio_rotation:>9.3f} {_nees(s.nees_mean)} {s.runtime_median * 1e6:>9.0f}"
        )
    lines.append(_sampling_note(c.n_trials))
    return "\n".join(lines)


def format_sweep(sweep: Sweep, title: str = "") -> str:
    """Plain-text table of a sweep: per value and method, RMSE (mm, deg), ratios, NEES, rates."""
    lines = [title] if title else []
    head = (f"{'series':<9} {sweep.parameter:>16} {'method':<8} {'RMSE mm':>9} {'RMSE deg':>9} "
            f"{'pos/CRLB':>9} {'NEES':>6} {'detect':>7} {'ident':>6}")
    lines += [head, "-" * len(head)]
    for v, var, res in zip(sweep.values, sweep.variant, sweep.results, strict=True):
        for s in res.stats:
            lines.append(
                f"{var:<9} {v:>16.4g} {s.method:<8} {s.rmse_position * 1e3:>9.4f} "
                f"{math.degrees(s.rmse_rotation):>9.4f} {s.ratio_position:>9.3f} "
                f"{_nees(s.nees_mean)} {s.detection_rate:>7.2f} {s.identification_rate:>6.2f}"
            )
    trials = {res.config.n_trials for res in sweep.results}
    lines += [_sampling_note(n) for n in sorted(trials)]
    return "\n".join(lines)
