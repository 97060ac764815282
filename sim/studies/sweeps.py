"""Monte Carlo sweeps over one parameter: noise scale, angle between jaw axes, slip size.

Each point of a :class:`Sweep` is one :func:`sim.studies.monte_carlo.run_monte_carlo` run; the
default points are those of :func:`sim.studies.experiments.run_comparison`. A sweep is about the
statistics, not the run times: it runs ``"gtsam"`` and ``"casadi"`` as one batched
maximum-likelihood solve per chunk (``MonteCarloConfig.batched_ml``, equal per trial to 1e-9).
"""

from __future__ import annotations

import concurrent.futures
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from sim.studies.monte_carlo import (
    MonteCarloConfig,
    MonteCarloResult,
    run_monte_carlo,
    synthetic_grasps,
)

__all__ = ["Sweep", "sweep_noise", "sweep_non_orthogonality", "sweep_slip"]

#: Default sweep points (those of :func:`sim.studies.experiments.run_comparison`): noise scales,
#: axis angles, slip sizes x {3, 4 grasps}.
NOISE_SCALES = (0.0, 0.5, 1.0, 2.0, 4.0)
AXIS_ANGLES = (90.0, 75.0, 60.0, 45.0, 30.0, 20.0)
SLIP_SIZES = (0.0, 0.5, 1.0, 2.0, 4.0)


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


def sweep_noise(
    obj: str | np.ndarray,
    scales: Sequence[float] = NOISE_SCALES,
    config: MonteCarloConfig | None = None,
    *,
    executor: concurrent.futures.Executor | None = None,
    progress: Callable[[int], None] | None = None,
) -> Sweep:
    """Monte Carlo at noise ``scale * (config.noise_translation, config.noise_rotation)``."""
    cfg = replace(config or MonteCarloConfig(), batched_ml=True)
    results = tuple(
        run_monte_carlo(obj, replace(cfg, noise_translation=s * cfg.noise_translation,
                                     noise_rotation=s * cfg.noise_rotation), executor=executor,
                        progress=progress)
        for s in scales
    )
    return Sweep("noise scale", tuple(float(s) for s in scales), results, ("",) * len(scales))


def sweep_non_orthogonality(
    angles_deg: Sequence[float] = AXIS_ANGLES,
    config: MonteCarloConfig | None = None,
    *,
    executor: concurrent.futures.Executor | None = None,
    progress: Callable[[int], None] | None = None,
) -> Sweep:
    """Monte Carlo on synthetic triplets whose axes 2 and 3 are ``alpha`` apart.

    The triplets are :func:`~sim.studies.monte_carlo.synthetic_grasps` at each angle.
    """
    cfg = replace(config or MonteCarloConfig(), batched_ml=True)
    results = tuple(run_monte_carlo(synthetic_grasps(a), cfg, executor=executor,
                                    progress=progress)
                    for a in angles_deg)
    return Sweep("axis angle (deg)", tuple(float(a) for a in angles_deg), results,
                 ("",) * len(angles_deg))


def sweep_slip(
    sizes_mm: Sequence[float] = SLIP_SIZES,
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
    cfg = replace(config or MonteCarloConfig(), batched_ml=True)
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
