"""Issue 11, class 2: a jaw reported turned 180 deg about its approach axis is the same grasp."""

import itertools

import numpy as np
import pytest

import estimator
from estimator import se3
from estimator.symmetry import FLIP, resolve_symmetry
from planning.paper_grasps import paper_grasps
from sim.kinematic import KinematicConfig, simulate_grasps
from sim.studies.outlier_study import grasp_set


def _turned(observations, flips):
    return [estimator.GraspObservation(
        o.T_object_grasp, o.T_ref_grasp @ FLIP if f else o.T_ref_grasp,
        T_ref_grasp_commanded=o.T_ref_grasp_commanded, sigma_translation=o.sigma_translation,
        sigma_rotation=o.sigma_rotation) for o, f in zip(observations, flips, strict=True)]


def _distance(A, B):
    return float(np.abs(se3.log(se3.inverse(A) @ B)).max())


@pytest.mark.parametrize("obj", ["l_bar", "diamond_l"])
def test_every_method_gives_the_same_pose_whichever_way_each_jaw_was_reported(obj):
    rng = np.random.default_rng(11)
    for _ in range(3):
        trial = simulate_grasps(paper_grasps(obj), rng)  # placement error and noise
        reference = {m: estimator.estimate(trial.observations, method=m).T_ref_object
                     for m in ("paper", "exact", "gtsam", "casadi")}
        for flips in itertools.product((False, True), repeat=3):
            obs = _turned(trial.observations, flips)
            assert resolve_symmetry(obs)[1] == tuple(np.flatnonzero(flips))
            for method, T in reference.items():
                est = estimator.estimate(obs, method=method)
                assert _distance(T, est.T_ref_object) < 1e-9, (flips, method)
            batch = estimator.estimate_batch([obs, trial.observations])
            assert _distance(batch.T_ref_object[0], batch.T_ref_object[1]) < 1e-9
            for robust in ("huber", "gnc"):
                est = estimator.estimate(obs, method="gtsam", robust=robust)
                assert _distance(reference["gtsam"], est.T_ref_object) < 1e-6


def test_the_truth_is_recovered_with_turned_readings_and_more_grasps():
    rng = np.random.default_rng(12)
    for n in (4, 6):
        T_true = se3.exp(rng.normal(size=6))
        obs = [estimator.GraspObservation(T, T_true @ T @ se3.exp(
            np.r_[0.0, rng.normal(scale=0.1), 0.0, rng.normal(scale=3e-3), 0.0,
                  rng.normal(scale=3e-3)])) for T in grasp_set(n)]
        flips = rng.integers(0, 2, size=n).astype(bool)
        for method in ("exact", "gtsam", "casadi"):
            est = estimator.estimate(_turned(obs, flips), method=method)
            assert _distance(T_true, est.T_ref_object) < 1e-9, (n, method)
            assert est.method == method
        assert estimator.estimate(_turned(obs, flips), method="gtsam").diagnostics.state == \
            "consistent"


def test_pinned_coordinates_alone_cannot_tell_the_turned_readings_of_an_orthogonal_triplet():
    """Why the free coordinates are needed: with two of three orthogonal readings turned, the
    object turned 180 deg about the third axis explains the pad planes exactly."""
    trial = simulate_grasps(paper_grasps("l_bar"), np.random.default_rng(1),
                            config=KinematicConfig(noise_translation=0.0, noise_rotation=0.0))
    obs = list(trial.observations)
    axes_obj = np.array([o.axis_object for o in obs])
    axes_ref = np.array([o.axis_ref for o in obs])
    assert np.allclose(np.abs(axes_obj @ axes_obj.T), np.eye(3), atol=1e-12)  # orthogonal
    R = trial.T_ref_object_true[:3, :3]
    # Turn readings 0 and 1: their jaw axes flip sign; rotating the object by 180 deg about
    # the third jaw axis (object frame) maps every planned axis onto the turned readings.
    flip = np.array([-1.0, -1.0, 1.0])
    a2 = axes_obj[2]
    R_alt = R @ (2.0 * np.outer(a2, a2) - np.eye(3))
    np.testing.assert_allclose(axes_obj @ R_alt.T, flip[:, None] * axes_ref, atol=1e-9)
    # The rough object rotations of the turned readings disagree by 180 deg: that decides.
    turned = _turned(obs, (True, True, False))
    assert resolve_symmetry(turned)[1] == (0, 1)


def test_an_explicit_commanded_pose_is_turned_with_its_reading():
    trial = simulate_grasps(paper_grasps("l_bar"), np.random.default_rng(5))
    cmd = estimator.commanded_poses(trial.observations)
    obs = [estimator.GraspObservation(o.T_object_grasp, o.T_ref_grasp,
                                      T_ref_grasp_commanded=c if c is not None else None)
           for o, c in zip(trial.observations, cmd, strict=True)]
    ref = estimator.estimate(obs, method="paper").T_ref_object
    turned = [estimator.GraspObservation(o.T_object_grasp, o.T_ref_grasp @ FLIP,
                                         T_ref_grasp_commanded=o.T_ref_grasp_commanded)
              if k == 1 else o for k, o in enumerate(obs)]
    assert _distance(ref, estimator.estimate(turned, method="paper").T_ref_object) < 1e-9
