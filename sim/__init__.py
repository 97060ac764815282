"""Simulation of bimanual regrasps: MuJoCo episodes, a kinematic conformance model, experiments.

:func:`run_episode` executes a planned three-grasp handover with two simulated UR3e arms in
MuJoCo; the kinematic model (:func:`simulate_grasps`) produces the observations a real execution
would, with the truth beside them, in microseconds: the ground-truth generator for the
estimator's tests and sweeps. The MuJoCo names are imported on first use, so that ``import sim``
does not load MuJoCo (whose GL back end is chosen at import through ``MUJOCO_GL``).
"""

from sim.errors import (
    AdmittanceParameterError,
    CalibrationFileError,
    SceneError,
    SimConfigError,
    SimError,
    UnknownObjectError,
    VideoError,
)
from sim.kinematic import (
    HandoverReadings,
    KinematicConfig,
    KinematicTrial,
    free_part,
    simulate_grasps,
    simulate_handover_readings,
)
from sim.moved import install as _install_moved_modules
from sim.studies.experiments import (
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

_install_moved_modules()

#: Names whose modules import MuJoCo or the planner, by module: loaded on first use.
_LAZY = {
    **dict.fromkeys(("EpisodeConfig", "EpisodeResult", "GraspRecord", "Outcome", "run_episode"),
                    "mujoco.episode"),
    **dict.fromkeys(("calibrate_arm_base", "calibration_episodes"), "mujoco.calibration_loop"),
    **dict.fromkeys(("Table1", "format_table1", "run_table1"), "studies.table1"),
    # No MuJoCo, but the planner's cell (trimesh, coal, pinocchio: 1.5 s to import).
    "ErrorModel": "mujoco.error_model",
}


def __getattr__(name: str) -> object:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f"sim.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'sim' has no attribute {name!r}")


__all__ = [
    "AdmittanceParameterError",
    "CalibrationFileError",
    "EpisodeConfig",
    "EpisodeResult",
    "ErrorModel",
    "GraspRecord",
    "HandoverReadings",
    "KinematicConfig",
    "KinematicTrial",
    "MethodStats",
    "MonteCarloConfig",
    "MonteCarloResult",
    "Outcome",
    "SceneError",
    "SimConfigError",
    "SimError",
    "Sweep",
    "Table1",
    "UnknownObjectError",
    "VideoError",
    "calibrate_arm_base",
    "calibration_episodes",
    "format_table",
    "format_table1",
    "free_part",
    "run_comparison",
    "run_episode",
    "run_monte_carlo",
    "run_table1",
    "simulate_grasps",
    "simulate_handover_readings",
    "sweep_noise",
    "sweep_non_orthogonality",
    "sweep_slip",
    "synthetic_grasps",
]
