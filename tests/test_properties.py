"""Property-based tests (hypothesis) on the estimator's public entry points."""

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import estimator
from estimator import se3
from planning.paper_grasps import jaw_frame, paper_grasps
from sim.kinematic import KinematicConfig, simulate_grasps

NOISE_FREE = KinematicConfig(noise_translation=0.0, noise_rotation=0.0)
finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
poses = st.tuples(arrays(np.float64, 3, elements=st.floats(-3.0, 3.0)),
                  arrays(np.float64, 3, elements=finite)).map(
    lambda rp: se3.exp(np.r_[rp[0], rp[1]]))
anything = arrays(np.float64, (4, 4), elements=st.floats(allow_nan=True, allow_infinity=True,
                                                         width=64))
SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(poses, st.sampled_from(["l_bar", "diamond_l"]), st.integers(0, 2**32 - 1))
def test_noise_free_truth_is_recovered_by_every_exact_or_optimal_method(T_placed, obj, seed):
    trial = simulate_grasps(paper_grasps(obj), np.random.default_rng(seed),
                            T_ref_object_placed=T_placed, config=NOISE_FREE)
    for method in ("exact", "gtsam", "casadi"):
        T = estimator.estimate(trial.observations, method=method).T_ref_object
        xi = se3.log(se3.inverse(trial.T_ref_object_true) @ T)
        assert np.abs(xi).max() < 1e-8, (method, xi)


@SETTINGS
@given(anything, anything)
def test_any_4x4_array_is_an_observation_or_a_named_error(A, B):
    try:
        obs = estimator.GraspObservation(A, B)
    except estimator.InvalidObservationError:
        return
    # Accepted only if both are rigid transforms.
    for T in (obs.T_object_grasp, obs.T_ref_grasp):
        assert np.all(np.isfinite(T))
        np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-6)


axes = arrays(np.float64, (3, 3), elements=st.floats(-1.0, 1.0)).filter(
    lambda a: np.all(np.linalg.norm(a, axis=1) > 1e-3))


@SETTINGS
@given(axes, poses, st.sampled_from(["exact", "paper", "gtsam", "casadi"]))
def test_any_triplet_gives_a_pose_or_a_named_error(axes_, T_true, method):
    grasps = [jaw_frame(np.zeros(3), a, np.cross(a, [0.3, 0.5, 0.7]) + np.array([1e-3, 0, 0]))
              for a in axes_]
    obs = [estimator.GraspObservation(T, T_true @ T) for T in grasps]
    try:
        est = estimator.estimate(obs, method=method)
    except estimator.EstimatorError:
        return
    assert np.all(np.isfinite(est.T_ref_object))
    se3.validate_pose(est.T_ref_object)
    if method != "paper":  # the paper's sequence is biased off orthogonal triplets
        xi = se3.log(se3.inverse(T_true) @ est.T_ref_object)
        smallest = min(math.degrees(math.asin(min(1.0, abs(np.linalg.det(
            axes_ / np.linalg.norm(axes_, axis=1, keepdims=True)))))), 90.0)
        if smallest > 5.0:
            assert np.abs(xi).max() < 1e-6, (method, xi)
