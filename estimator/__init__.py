"""Object pose from conformed flat-pad grasps.

Feed it the jaw poses your robot measured (:class:`GraspObservation`, one per grasp, all in one
reference frame) and get a :class:`PoseEstimate` back::

    import estimator
    est = estimator.estimate(observations, method="gtsam")
    est.T_ref_object                  # (4, 4) pose of the object in the reference frame
    est.covariance                    # (6, 6) body [omega, v] covariance
    est.info["diagnostics"].flagged   # grasps that look slipped

Methods: ``"paper"`` (the paper's closed form, eqs. 3–17), ``"exact"`` (an exact closed form
for any non-parallel triplet or more), ``"gtsam"`` (factor graph, maximum likelihood, prior and
robust kernels) and ``"casadi"`` (the same maximum likelihood in CasADi).

When the arms carried the object between grasps and their readings are noisy in all six
coordinates, :func:`estimate_handover` estimates from the raw per-arm readings
(:class:`MeasuredGrasp`) on one factor graph, and :func:`calibrate_handover_bias` calibrates an
arm's base from several such sequences; :func:`chain_handovers` + :func:`estimate` is exact only
when the readings' free coordinates are noise-free (its covariance is then optimistic).
"""

from estimator import se3
from estimator.api import METHODS, estimate
from estimator.calibration import (
    CalibrationError,
    CalibrationResult,
    InconsistentBiasModelError,
    UnobservableBiasError,
    apply_arm_bias,
    calibrate_arm_bias,
    correct_arm_bias,
)
from estimator.casadi_backend import estimate_casadi
from estimator.chaining import MeasuredGrasp, chain_handovers
from estimator.closed_form import estimate_exact, estimate_paper
from estimator.diagnostics import Diagnostics, describe_twist, diagnose
from estimator.errors import (
    ConvergenceError,
    DegenerateGraspsError,
    EstimatorError,
    InvalidObservationError,
    InvalidOptionError,
    InvalidPoseError,
    InvalidPriorError,
    UnknownMethodError,
    UnknownRobustKernelError,
    UnobservableError,
)
from estimator.geometry import check_spanning
from estimator.gtsam_backend import estimate_gtsam
from estimator.handover_graph import calibrate_handover_bias, estimate_handover
from estimator.information import (
    InvalidCriterionError,
    criterion_score,
    information_matrix,
    rank_candidates,
    triplet_information,
)
from estimator.logfile import LogFormatError, RegraspLog, dump_log, dumps_log, load_log, loads_log
from estimator.measurement import PINNED, commanded_poses, grasp_error, grasp_residual
from estimator.problem import PosePrior
from estimator.robust import ROBUST_KERNELS
from estimator.types import GraspObservation, PoseEstimate

__all__ = [
    "METHODS",
    "PINNED",
    "ROBUST_KERNELS",
    "CalibrationError",
    "CalibrationResult",
    "ConvergenceError",
    "DegenerateGraspsError",
    "Diagnostics",
    "EstimatorError",
    "GraspObservation",
    "InconsistentBiasModelError",
    "InvalidCriterionError",
    "InvalidObservationError",
    "InvalidOptionError",
    "InvalidPoseError",
    "InvalidPriorError",
    "LogFormatError",
    "MeasuredGrasp",
    "PoseEstimate",
    "PosePrior",
    "RegraspLog",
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
    "estimate_casadi",
    "estimate_exact",
    "estimate_gtsam",
    "estimate_handover",
    "estimate_paper",
    "grasp_error",
    "grasp_residual",
    "information_matrix",
    "load_log",
    "loads_log",
    "rank_candidates",
    "se3",
    "triplet_information",
]
