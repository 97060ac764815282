"""Plain-text tables of a Monte Carlo run and of a sweep (mm, deg, µs)."""

from __future__ import annotations

import math

from sim.monte_carlo import MonteCarloResult
from sim.sweeps import Sweep

__all__ = ["format_sweep", "format_table"]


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
