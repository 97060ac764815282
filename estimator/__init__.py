"""Object pose from conformed flat-pad grasps.

Feed it the jaw poses your robot measured (:class:`GraspObservation`, one per grasp, all in one
reference frame) and get a :class:`PoseEstimate` back::

    import estimator
    est = estimator.estimate(observations, method="exact")
    est.T_ref_object      # (4, 4) pose of the object in the reference frame

Methods: ``"paper"`` (the paper's closed form, eqs. 3–17) and ``"exact"`` (an exact closed form
for any non-parallel triplet or more).
"""

from estimator import se3
from estimator.api import METHODS, estimate
from estimator.chaining import MeasuredGrasp, chain_handovers
from estimator.closed_form import estimate_exact, estimate_paper
from estimator.errors import (
    DegenerateGraspsError,
    EstimatorError,
    InvalidObservationError,
    InvalidPoseError,
    UnknownMethodError,
)
from estimator.geometry import check_spanning
from estimator.logfile import LogFormatError, RegraspLog, dump_log, dumps_log, load_log, loads_log
from estimator.measurement import PINNED, commanded_poses, grasp_error, grasp_residual
from estimator.types import GraspObservation, PoseEstimate

__all__ = [
    "METHODS",
    "PINNED",
    "DegenerateGraspsError",
    "EstimatorError",
    "GraspObservation",
    "InvalidObservationError",
    "InvalidPoseError",
    "LogFormatError",
    "MeasuredGrasp",
    "PoseEstimate",
    "RegraspLog",
    "UnknownMethodError",
    "chain_handovers",
    "check_spanning",
    "commanded_poses",
    "dump_log",
    "dumps_log",
    "estimate",
    "estimate_exact",
    "estimate_paper",
    "grasp_error",
    "grasp_residual",
    "load_log",
    "loads_log",
    "se3",
]
