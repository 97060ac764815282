"""Figures of the Monte Carlo sweeps (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from sim.studies.sweeps import Sweep

__all__ = ["write_figures"]


def _series(sweep: Sweep, variant: str, method: str, attr: str, k: float = 1.0):
    xs, ys = [], []
    for v, var, res in zip(sweep.values, sweep.variant, sweep.results, strict=True):
        if var == variant:
            xs.append(v)
            ys.append(getattr(res[method], attr) * k)
    return xs, ys


def _methods(sweep: Sweep) -> list[str]:
    return [s.method for s in sweep.results[0].stats]


def write_figures(out: Path, *, noise: Sweep, orthogonality: Sweep, slip: Sweep) -> list[Path]:
    """Write error vs noise, NEES vs noise, error vs axis angle and slip detection PNGs.

    Returns:
        The paths written, in ``out``.
    """
    files = []
    deg = math.degrees(1.0)

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for m in _methods(noise):
        for ax, attr, k in ((axes[0], "rmse_position", 1e3), (axes[1], "rmse_rotation", deg)):
            ax.plot(*_series(noise, "", m, attr, k), marker="o", label=m)
    for ax, attr, k in ((axes[0], "crlb_position", 1e3), (axes[1], "crlb_rotation", deg)):
        ax.plot(*_series(noise, "", _methods(noise)[0], attr, k), "k--", label="CRLB")
        ax.set_xlabel("noise scale (1 = 0.2 mm / 0.1 deg)")
        ax.legend()
    axes[0].set_ylabel("position RMSE (mm)")
    axes[1].set_ylabel("rotation RMSE (deg)")
    files.append(_save(fig, out / "error_vs_noise.png"))

    fig, ax = plt.subplots(figsize=(5, 4))
    for m in _methods(noise):
        xs, ys = _series(noise, "", m, "nees_mean")
        if not all(math.isnan(y) for y in ys):
            ax.plot(xs, ys, marker="o", label=m)
    ax.axhline(6.0, color="k", ls="--", label="consistent (6)")
    ax.set_xlabel("noise scale")
    ax.set_ylabel("mean NEES")
    ax.legend()
    files.append(_save(fig, out / "nees_vs_noise.png"))

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for m in _methods(orthogonality):
        axes[0].plot(*_series(orthogonality, "", m, "rmse_position", 1e3), marker="o", label=m)
        axes[1].plot(*_series(orthogonality, "", m, "rmse_rotation", deg), marker="o", label=m)
    axes[0].plot(*_series(orthogonality, "", _methods(orthogonality)[0], "crlb_position", 1e3),
                 "k--", label="CRLB")
    axes[1].plot(*_series(orthogonality, "", _methods(orthogonality)[0], "crlb_rotation", deg),
                 "k--", label="CRLB")
    for ax in axes:
        ax.set_xlabel("angle between jaw axes 2 and 3 (deg)")
        ax.set_yscale("log")
        ax.invert_xaxis()
        ax.legend()
    axes[0].set_ylabel("position RMSE (mm)")
    axes[1].set_ylabel("rotation RMSE (deg)")
    files.append(_save(fig, out / "error_vs_axis_angle.png"))

    fig, ax = plt.subplots(figsize=(6, 4))
    for variant in dict.fromkeys(slip.variant):
        for m in _methods(slip):
            xs, ys = _series(slip, variant, m, "detection_rate")
            if not all(math.isnan(y) for y in ys):
                ax.plot(xs, ys, marker="o", label=f"{m}, {variant}")
    ax.set_xlabel("slip size (mm along the jaw axis, 0.5 deg tilt per mm)")
    ax.set_ylabel("detection rate")
    ax.set_ylim(-0.05, 1.05)
    ax.legend(fontsize="small")
    files.append(_save(fig, out / "slip_detection.png"))
    return files


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
