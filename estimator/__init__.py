"""Object pose from conformed flat-pad grasps.

Feed it the jaw poses your robot measured (:class:`GraspObservation`, one per grasp, all in one
reference frame) and get a :class:`PoseEstimate` back::

    import estimator
    est = estimator.estimate(observations, method="gtsam")
    est.T_ref_object                  # (4, 4) pose of the object in the reference frame
    est.covariance                    # (6, 6) body [omega, v] covariance
    est.diagnostics.flagged           # grasps that look slipped (computed on first access)

Methods: ``"paper"`` (the paper's closed form, eqs. 3–17), ``"exact"`` (an exact closed form
for any non-parallel triplet or more), ``"gtsam"`` (factor graph, maximum likelihood, prior and
robust kernels) and ``"casadi"`` (the same maximum likelihood in CasADi).

When the arms carried the object between grasps and their readings are noisy in all six
coordinates, :func:`estimate_handover` estimates from the raw per-arm readings
(:class:`MeasuredGrasp`) on one factor graph, and :func:`calibrate_handover_bias` calibrates an
arm's base from several such sequences; :func:`chain_handovers` + :func:`estimate` is exact only
when the readings' free coordinates are noise-free (its covariance is then optimistic).

Many trials at once (Monte Carlo): :func:`estimate_batch` runs the exact closed form or the
maximum-likelihood solve with covariance on arrays of trials, equal per trial to ``"gtsam"`` /
``"casadi"`` to 1e-9.

Back ends are registered by name (:func:`register_backend`) and imported on first use:
``import estimator`` imports neither GTSAM nor CasADi.
"""

import importlib as _importlib

from estimator import se3
from estimator.api import METHODS, estimate
from estimator.backends import (
    Backend,
    finish_estimate,
    register_backend,
    registered_backends,
    unregister_backend,
)
from estimator.batch import BatchEstimate, estimate_batch, estimate_batch_arrays
from estimator.chaining import MeasuredGrasp, chain_handovers
from estimator.closed_form import estimate_exact, estimate_paper
from estimator.diagnostics import Diagnostics, diagnose
from estimator.errors import (
    ConvergenceError,
    DegenerateGraspsError,
    EstimatorError,
    IllConditionedError,
    ImplausibleUnitsError,
    InvalidCriterionError,
    InvalidObservationError,
    InvalidOptionError,
    InvalidPoseError,
    InvalidPriorError,
    LogFormatError,
    LogFormatWarning,
    UnattributableOutlierError,
    UnknownMethodError,
    UnknownRobustKernelError,
    UnobservableError,
)
from estimator.geometry import check_spanning
from estimator.handover_symmetry import resolve_handover_symmetry
from estimator.information import (
    criterion_score,
    information_matrix,
    rank_candidates,
    triplet_information,
)
from estimator.logfile import RegraspLog, dump_log, dumps_log, load_log, loads_log, log_schema
from estimator.measurement import PINNED, commanded_poses, grasp_error, grasp_residual
from estimator.observability import describe_twist
from estimator.observation_arrays import observations_from_arrays
from estimator.problem import PosePrior
from estimator.reliability import STATES, Reliability
from estimator.robust import ROBUST_KERNELS
from estimator.symmetry import FLIP, resolve_symmetry
from estimator.types import EstimateInfo, GraspObservation, PoseEstimate

#: Public names that live in modules importing GTSAM or CasADi: imported on first access.
_LAZY = {
    "estimate_gtsam": "estimator.gtsam_backend",
    "estimate_casadi": "estimator.casadi_backend",
    "estimate_handover": "estimator.handover_graph",
    "calibrate_handover_bias": "estimator.handover_graph",
    **dict.fromkeys(
        ("CalibrationError", "CalibrationResult", "InconsistentBiasModelError",
         "UnobservableBiasError", "apply_arm_bias", "calibrate_arm_bias", "correct_arm_bias"),
        "estimator.calibration",
    ),
}


def __getattr__(name: str) -> object:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'estimator' has no attribute {name!r}")
    value = getattr(_importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "FLIP",
    "METHODS",
    "PINNED",
    "ROBUST_KERNELS",
    "STATES",
    "Backend",
    "BatchEstimate",
    "CalibrationError",
    "CalibrationResult",
    "ConvergenceError",
    "DegenerateGraspsError",
    "Diagnostics",
    "EstimateInfo",
    "EstimatorError",
    "GraspObservation",
    "IllConditionedError",
    "ImplausibleUnitsError",
    "InconsistentBiasModelError",
    "InvalidCriterionError",
    "InvalidObservationError",
    "InvalidOptionError",
    "InvalidPoseError",
    "InvalidPriorError",
    "LogFormatError",
    "LogFormatWarning",
    "MeasuredGrasp",
    "PoseEstimate",
    "PosePrior",
    "RegraspLog",
    "Reliability",
    "UnattributableOutlierError",
    "UnknownMethodError",
    "UnknownRobustKernelError",
    "UnobservableBiasError",
    "UnobservableError",
    "apply_arm_bias",
    "calibrate_arm_bias",
    "calibrate_handover_bias",
    "chain_handovers",
    "check_spanning",
    "commanded_poses",
    "correct_arm_bias",
    "criterion_score",
    "describe_twist",
    "diagnose",
    "dump_log",
    "dumps_log",
    "estimate",
    "estimate_batch",
    "estimate_batch_arrays",
    "estimate_casadi",
    "estimate_exact",
    "estimate_gtsam",
    "estimate_handover",
    "estimate_paper",
    "finish_estimate",
    "grasp_error",
    "grasp_residual",
    "information_matrix",
    "load_log",
    "loads_log",
    "log_schema",
    "observations_from_arrays",
    "rank_candidates",
    "register_backend",
    "registered_backends",
    "resolve_handover_symmetry",
    "resolve_symmetry",
    "se3",
    "triplet_information",
    "unregister_backend",
]
