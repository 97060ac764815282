"""Simulation of bimanual regrasps: a kinematic conformance model and experiments.

The kinematic model (:func:`simulate_grasps`) produces the observations a real execution would,
with the truth beside them: the ground-truth generator for the estimator's tests and sweeps.
"""

from sim.experiments import (
    MethodStats,
    MonteCarloConfig,
    MonteCarloResult,
    Sweep,
    format_table,
    run_comparison,
    run_monte_carlo,
    sweep_noise,
    sweep_non_orthogonality,
    sweep_slip,
    synthetic_grasps,
)
from sim.kinematic import KinematicConfig, KinematicTrial, free_part, simulate_grasps

__all__ = [
    "KinematicConfig",
    "KinematicTrial",
    "MethodStats",
    "MonteCarloConfig",
    "MonteCarloResult",
    "Sweep",
    "format_table",
    "free_part",
    "run_comparison",
    "run_monte_carlo",
    "simulate_grasps",
    "sweep_noise",
    "sweep_non_orthogonality",
    "sweep_slip",
    "synthetic_grasps",
]
