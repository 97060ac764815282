"""Bad input across the public API: every case raises the package's named error, with the value.

Each case is (name, callable, expected error class, a regex the message must match). The count
of cases is reported in the issue note; a case passes only with the named error *and* a message
that names the offending field or value.
"""

import math

import numpy as np
import pytest
import trimesh

import estimator
import planning
from planning.dual_arm import DualArmCell, yaw_pose
from planning.errors import UnreachablePoseError
from planning.paper_grasps import jaw_frame, paper_grasps
from sim.errors import SimError
from sim.kinematic import KinematicConfig, simulate_grasps
from sim.studies.monte_carlo import MonteCarloConfig

TRIAL = simulate_grasps(paper_grasps("l_bar"), np.random.default_rng(0))
OBS = list(TRIAL.observations)


def _with(T_bad, field="T_ref_grasp"):
    kwargs = {"T_object_grasp": np.eye(4), "T_ref_grasp": np.eye(4), field: T_bad}
    return lambda: estimator.GraspObservation(**kwargs)


def _nan_pose():
    T = np.eye(4)
    T[1, 3] = np.nan
    return T


def _parallel_triplet():
    g = paper_grasps("l_bar").copy()
    g[2] = jaw_frame([0, 0, 0.05], [1, 1e-4, 0], [0, 0, 1])
    return [estimator.GraspObservation(T, T) for T in g]


def _coplanar_triplet():
    g = [jaw_frame([0, 0, 0], [math.cos(a), math.sin(a), 0], [0, 0, 1]) for a in (0, 1, 2)]
    return [estimator.GraspObservation(T, T) for T in g]


def _open_mesh():
    m = trimesh.creation.box([0.05, 0.05, 0.05])
    m.faces = m.faces[:-2]
    return m


def _inverted_mesh():
    m = trimesh.creation.box([0.05, 0.05, 0.05])
    m.invert()
    return m


def _coplanar_gtsam():
    return estimator.estimate(_coplanar_triplet(), method="gtsam")


CASES = [
    # --- estimator: poses and observations
    ("NaN in a pose", _with(_nan_pose()), estimator.InvalidObservationError,
     r"T_ref_grasp has non-finite entries at \[\[1, 3\]\]"),
    ("inf in the plan", _with(np.full((4, 4), np.inf), "T_object_grasp"),
     estimator.InvalidObservationError, "T_object_grasp has non-finite"),
    ("3x3 instead of 4x4", _with(np.eye(3)), estimator.InvalidObservationError,
     r"shape \(4, 4\), got \(3, 3\)"),
    ("non-orthonormal rotation", _with(np.diag([1, 1, 1.01, 1])), estimator.InvalidObservationError,
     "not orthonormal"),
    ("reflection", _with(np.diag([1, 1, -1, 1.0])), estimator.InvalidObservationError,
     "reflection"),
    ("bad last row", _with(np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [1, 0, 0, 1.0]])),
     estimator.InvalidObservationError, "last row"),
    ("string pose", _with("identity"), estimator.InvalidObservationError, "not a numeric array"),
    ("zero sigma", lambda: estimator.GraspObservation(np.eye(4), np.eye(4), sigma_rotation=0.0),
     estimator.InvalidObservationError, "sigma_rotation must be a positive finite number, got 0.0"),
    ("NaN sigma", lambda: estimator.GraspObservation(np.eye(4), np.eye(4),
                                                     sigma_translation=math.nan),
     estimator.InvalidObservationError, "sigma_translation.*nan"),
    ("arrays instead of observations", lambda: estimator.estimate([np.eye(4)] * 3),
     estimator.InvalidObservationError, r"observations\[0\] is a ndarray"),
    ("a single observation", lambda: estimator.estimate(OBS[0]),
     estimator.InvalidObservationError, "single GraspObservation"),
    ("no observations", lambda: estimator.estimate([]), estimator.DegenerateGraspsError,
     "0 grasp"),
    ("two grasps", lambda: estimator.estimate(OBS[:2], method="gtsam"),
     estimator.DegenerateGraspsError, "2 grasp"),
    # --- estimator: geometry
    ("parallel triplet (exact)", lambda: estimator.estimate(_parallel_triplet()),
     estimator.DegenerateGraspsError, r"grasps 0 and 2 are parallel: 0\.0057"),
    ("parallel triplet (paper)", lambda: estimator.estimate(_parallel_triplet(), method="paper"),
     estimator.DegenerateGraspsError, "parallel"),
    ("parallel triplet (gtsam)", lambda: estimator.estimate(_parallel_triplet(), method="gtsam"),
     estimator.DegenerateGraspsError, "parallel|unobservable|not observable"),
    ("parallel triplet (casadi)",
     lambda: estimator.estimate(_parallel_triplet(), method="casadi"),
     estimator.DegenerateGraspsError, "parallel|unobservable|not observable"),
    ("coplanar axes (gtsam)", _coplanar_gtsam, estimator.DegenerateGraspsError,
     "translation along object z"),
    # --- estimator: options
    ("unknown method", lambda: estimator.estimate(OBS, method="ekf"),
     estimator.UnknownMethodError, "'ekf'"),
    ("unknown robust kernel", lambda: estimator.estimate(OBS, method="gtsam", robust="l1"),
     estimator.UnknownRobustKernelError, "'l1'"),
    ("negative robust threshold",
     lambda: estimator.estimate(OBS, method="gtsam", robust="huber", robust_threshold=-1.0),
     estimator.InvalidOptionError, "robust_threshold.*-1.0"),
    ("NaN initial guess", lambda: estimator.estimate(OBS, method="gtsam", initial=_nan_pose()),
     estimator.InvalidPoseError, "non-finite"),
    ("3x3 initial guess", lambda: estimator.estimate(OBS, method="casadi", initial=np.eye(3)),
     estimator.InvalidPoseError, r"shape \(4, 4\)"),
    ("prior with a non-SPD covariance",
     lambda: estimator.estimate(OBS, method="gtsam", prior=(np.eye(4), -np.eye(6))),
     estimator.InvalidPriorError, "positive"),
    ("prior with a 3x3 covariance",
     lambda: estimator.estimate(OBS, method="gtsam", prior=(np.eye(4), np.eye(3))),
     estimator.InvalidPriorError, r"\(6, 6\)"),
    ("unknown information criterion",
     lambda: estimator.rank_candidates(np.eye(4), OBS, [np.eye(4)], criterion="z"),
     estimator.InvalidCriterionError, "'z'"),
    ("calibration with identical geometry",
     lambda: estimator.calibrate_arm_bias([OBS, OBS]), estimator.UnobservableBiasError,
     "arm b"),
    ("chaining without the holder pose",
     lambda: estimator.chain_handovers([
         estimator.MeasuredGrasp(np.eye(4), "a", np.eye(4)),
         estimator.MeasuredGrasp(np.eye(4), "b", np.eye(4))]),
     estimator.InvalidObservationError, r"grasps\[1\].T_base_holder is missing"),
    ("log with a missing field",
     lambda: estimator.loads_log('{"format": "bimanual-regrasp-log", "version": 1, '
                                 '"frame": "ref", "grasps": [{"T_ref_grasp": 0}]}'),
     estimator.LogFormatError, "missing field 'T_object_grasp'"),
    ("log of a newer version",
     lambda: estimator.loads_log('{"format": "bimanual-regrasp-log", "version": 9}'),
     estimator.LogFormatError, "unsupported version 9"),
    ("log that is not JSON", lambda: estimator.loads_log("grasps: 3"), estimator.LogFormatError,
     "not valid JSON"),
    ("an option the method does not take",
     lambda: estimator.estimate(OBS, method="exact", robust="huber"),
     estimator.InvalidOptionError, "'exact' takes no option 'robust'"),
    ("confidence outside (0, 1)", lambda: estimator.estimate(OBS, method="gtsam", confidence=1.5),
     estimator.InvalidOptionError, "confidence.*1.5"),
    ("negative step tolerance", lambda: estimator.estimate(OBS, method="casadi", step_tol=-1.0),
     estimator.InvalidOptionError, "step_tol.*-1.0"),
    ("negative degeneracy angle",
     lambda: estimator.estimate(OBS, method="gtsam", min_angle_deg=-1.0),
     estimator.InvalidOptionError, "min_angle_deg.*-1.0"),
    ("zero iterations", lambda: estimator.estimate(OBS, method="casadi", max_iterations=0),
     estimator.InvalidOptionError, "max_iterations.*0"),
    ("unknown eq. (17) variant", lambda: estimator.estimate(OBS, method="paper", eq17="x"),
     estimator.InvalidOptionError, "eq17.*'x'"),
    ("diagnosing a non-pose", lambda: estimator.diagnose(np.ones((4, 4)), OBS),
     estimator.InvalidPoseError, "T_ref_object last row"),
    ("log in millimetres",
     lambda: estimator.loads_log('{"format": "bimanual-regrasp-log", "version": 1, '
                                 '"units": {"length": "mm", "angle": "deg"}}'),
     estimator.LogFormatError, "'units' must be.*'mm'"),
    ("log version true", lambda: estimator.loads_log('{"format": "bimanual-regrasp-log", '
                                                     '"version": true}'),
     estimator.LogFormatError, "unsupported version True"),
    # --- planning: meshes
    ("millimetre mesh", lambda: planning.load_mesh(trimesh.creation.box([125.0, 25.0, 25.0])),
     planning.MeshScaleError, "millimetres"),
    ("non-watertight mesh", lambda: planning.load_mesh(_open_mesh()),
     planning.MeshNotWatertightError, "edges"),
    ("inverted winding", lambda: planning.load_mesh(_inverted_mesh()), planning.MeshError,
     "volume|winding|inverted"),
    ("missing mesh file", lambda: planning.load_mesh("/nonexistent/part.stl"),
     planning.MeshError, "does not exist"),
    ("negative scale", lambda: planning.load_mesh(planning.l_bar(), scale=-1.0),
     planning.MeshScaleError, "-1.0"),
    # --- planning: grasps, groups, triplets, robot
    ("no antipodal grasp on a sphere",
     lambda: planning.plan_grasps(trimesh.creation.icosphere(radius=0.02), planning.HandE(),
                                  np.random.default_rng(0)),
     planning.NoGraspError, r"\d+"),
    ("cube wider than the stroke",
     lambda: planning.plan_grasps(trimesh.creation.box([0.08] * 3), planning.HandE(),
                                  np.random.default_rng(0)),
     planning.NoGraspError, "stroke"),
    ("empty grasp set", lambda: planning.group_by_axis([]), planning.NoGraspError,
     r"0 grasps given"),
    ("two groups only", lambda: planning.rank_triplets(planning.group_by_axis(
        planning.plan_grasps(planning.l_bar(), planning.HandE(), np.random.default_rng(0))[:1])),
     planning.NoTripletError, "1"),
    ("gripper with a negative stroke", lambda: planning.HandE(stroke=-0.01),
     planning.ConfigError, "stroke.*-0.01"),
    ("grasp width beyond the stroke", lambda: planning.HandE().boxes(0.08),
     planning.ConfigError, "0.08"),
    ("unknown built-in object", lambda: paper_grasps("cube"), planning.UnknownObjectError,
     "'cube'"),
    ("pose out of reach",
     lambda: DualArmCell().kinematics.ik_grasp_single(yaw_pose(3.0, 0.0, 0.3, 0.0)),
     UnreachablePoseError, "reach"),
    ("plan that no arm can reach",
     lambda: _unreachable_plan(), planning.NoHandoverPlanError, "ik"),
    # --- sim
    ("negative kinematic noise", lambda: KinematicConfig(noise_translation=-1e-3),
     SimError, "noise_translation.*-0.001"),
    ("zero declared sigma", lambda: KinematicConfig(sigma_rotation=0.0), SimError,
     "sigma_rotation.*0.0"),
    ("Monte Carlo with one noise at zero",
     lambda: MonteCarloConfig(noise_translation=0.0, noise_rotation=1e-3), SimError,
     "both be 0 .*or both positive"),
    ("unknown episode object", lambda: _episode("cube"), SimError, "cube"),
    # One error for an unknown part, whichever package is asked: the planner's class.
    ("unknown episode object is the planner's error too", lambda: _episode("cube"),
     planning.UnknownObjectError, "'cube'.*l_bar, diamond_l"),
    ("unknown episode option", lambda: _episode("l_bar", grip=3.0), SimError, "grip"),
    ("integer slip threshold below zero", lambda: _episode("l_bar", slip_position=-1),
     SimError, "slip_position.*-1"),
    ("string episode seed", lambda: _episode("l_bar", seed="1"), SimError, "seed.*'1'"),
    ("float episode seed", lambda: _episode("l_bar", seed=1.5), SimError, "seed.*1.5"),
    ("negative episode seed", lambda: _episode("l_bar", seed=-3), SimError, "seed.*-3"),
    ("contact settings as a dict", lambda: _episode("l_bar", contact={"timestep": 1e-3}),
     SimError, "contact.*ContactSettings.*dict"),
    ("bool where a stiffness belongs", lambda: _episode("l_bar", stiffness=True), SimError,
     "stiffness.*True"),
    ("NaN settle time", lambda: _episode("l_bar", settle_time=math.nan), SimError,
     "settle_time.*nan"),
    ("overlapping boxes", lambda: planning.load_mesh(_overlapping_boxes()),
     planning.MeshSelfIntersectionError, "overlapping shells.*counting the overlap twice"),
    ("duplicated faces", lambda: planning.load_mesh(_duplicated_faces()),
     planning.MeshDuplicateFacesError, "12 of 24 faces are duplicates"),
    ("centimetre mesh", lambda: planning.load_mesh(trimesh.creation.box([12.5, 2.5, 2.5])),
     planning.MeshScaleError, "probably in centimetres"),
]


def _overlapping_boxes():
    a = trimesh.creation.box([0.03, 0.03, 0.06])
    b = a.copy()
    b.apply_translation([0.01, 0.0, 0.0])
    return trimesh.util.concatenate([a, b])


def _duplicated_faces():
    m = trimesh.creation.box([0.03, 0.03, 0.06])
    return trimesh.Trimesh(m.vertices, np.vstack([m.faces, m.faces]), process=False)


def _unreachable_plan():
    from planning.handover import plan_handover

    mesh = planning.l_bar()
    groups = planning.group_by_axis(planning.plan_grasps(mesh, planning.HandE(),
                                                         np.random.default_rng(0)))
    return plan_handover(planning.rank_triplets(groups), mesh, yaw_pose(3.0, 0.0, 0.0, 0.0),
                         DualArmCell(), np.random.default_rng(0))


def _episode(obj, seed=0, **config):
    from sim.mujoco.episode import run_episode

    return run_episode(obj, seed, **config)


@pytest.mark.parametrize(("name", "call", "error", "match"), CASES, ids=[c[0] for c in CASES])
def test_bad_input_raises_the_named_error(name, call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_every_error_is_under_its_package_root_and_says_what_kind_it_is():
    # Bad input is a ValueError; a failure on valid input (no plan, no convergence) is a
    # RuntimeError; never both, never neither.
    for name, call, error, _ in CASES:
        with pytest.raises(error) as info:
            call()
        raised = type(info.value)
        assert issubclass(raised, estimator.EstimatorError | planning.PlanningError | SimError)
        assert issubclass(raised, ValueError) != issubclass(raised, RuntimeError), (name, raised)
    for failure in (estimator.ConvergenceError, planning.NoHandoverPlanError,
                    planning.errors.NoGraspError, planning.errors.NoTripletError):
        assert issubclass(failure, RuntimeError) and not issubclass(failure, ValueError)


def test_the_suite_is_not_trivially_small():
    assert len(CASES) >= 55
