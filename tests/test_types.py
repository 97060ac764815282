import dataclasses
import math

import numpy as np
import pytest

from estimator import GraspObservation, InvalidObservationError, PoseEstimate


def test_defaults_are_documented_values():
    o = GraspObservation(np.eye(4), np.eye(4))
    assert o.sigma_translation == pytest.approx(2e-4)
    assert o.sigma_rotation == pytest.approx(math.radians(0.1))
    assert o.T_ref_grasp_commanded is None and o.arm is None


def test_observation_is_frozen_and_its_arrays_read_only():
    T = np.eye(4)
    o = GraspObservation(T, T)
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.sigma_rotation = 1.0
    with pytest.raises(ValueError, match="read-only"):
        o.T_ref_grasp[0, 3] = 1.0
    T[0, 3] = 5.0  # the caller's array is copied, not aliased
    assert o.T_object_grasp[0, 3] == 0.0


@pytest.mark.parametrize("value", [0.0, -1e-3, math.nan, math.inf, "0.1", True])
@pytest.mark.parametrize("name", ["sigma_translation", "sigma_rotation"])
def test_sigmas_must_be_positive_finite_numbers(name, value):
    with pytest.raises(InvalidObservationError, match=f"{name} must be a positive"):
        GraspObservation(np.eye(4), np.eye(4), **{name: value})


def test_bad_pose_is_an_invalid_observation_naming_the_field():
    T = np.eye(4)
    T[:3, :3] *= 2
    with pytest.raises(InvalidObservationError, match="T_ref_grasp rotation is not orthonormal"):
        GraspObservation(np.eye(4), T)
    with pytest.raises(InvalidObservationError, match="T_ref_grasp_commanded must have shape"):
        GraspObservation(np.eye(4), np.eye(4), T_ref_grasp_commanded=np.eye(3))


def test_arm_must_be_a_string():
    with pytest.raises(InvalidObservationError, match="arm must be a string"):
        GraspObservation(np.eye(4), np.eye(4), arm=2)


def test_estimate_chi2_and_cost():
    est = PoseEstimate(np.eye(4), "exact", np.array([[1.0, 2.0, 2.0], [0.0, 0.0, 1.0]]))
    np.testing.assert_allclose(est.chi2, [9.0, 1.0])
    assert est.cost == 5.0
    np.testing.assert_array_equal(est.position, [0, 0, 0])


def test_observations_from_arrays_are_the_observations_built_one_at_a_time(rng):
    from conftest import random_pose

    from estimator import observations_from_arrays

    B, n = 6, 3
    T_og = np.array([random_pose(rng) for _ in range(n)])
    T_rg = np.array([[random_pose(rng) for _ in range(n)] for _ in range(B)])
    T_cmd = np.array([[random_pose(rng) for _ in range(n)] for _ in range(B)])
    sig_t = rng.uniform(1e-4, 1e-3, size=(B, n))
    trials = observations_from_arrays(T_og, T_rg, T_cmd, sigma_translation=sig_t,
                                      sigma_rotation=0.002, arms=["a", "b", None])
    assert len(trials) == B and all(len(t) == n for t in trials)
    for b in range(B):
        for k in range(n):
            got = trials[b][k]
            ref = GraspObservation(T_og[k], T_rg[b, k], T_cmd[b, k],
                                   sigma_translation=sig_t[b, k], sigma_rotation=0.002,
                                   arm=["a", "b", None][k])
            for f in dataclasses.fields(GraspObservation):
                a, r = getattr(got, f.name), getattr(ref, f.name)
                if isinstance(r, np.ndarray):
                    np.testing.assert_allclose(a, r, atol=1e-15, err_msg=f.name)
                    assert not a.flags.writeable, f.name
                else:
                    assert a == r and type(a) is type(r), f.name
    # Per-trial planned grasps, and no commanded poses.
    per_trial = observations_from_arrays(np.broadcast_to(T_og, T_rg.shape), T_rg)
    assert per_trial[3][1].T_ref_grasp_commanded is None
    np.testing.assert_array_equal(per_trial[3][1].T_object_grasp, T_og[1])


def test_observations_from_arrays_names_the_bad_input():
    from estimator import observations_from_arrays

    T = np.tile(np.eye(4), (2, 3, 1, 1))
    bad = T.copy()
    bad[1, 2, 0, 3] = np.inf
    with pytest.raises(InvalidObservationError, match=r"T_ref_grasp\[1, 2\] has non-finite"):
        observations_from_arrays(T[0], bad)
    with pytest.raises(InvalidObservationError, match=r"T_object_grasp must be \(n, 4, 4\)"):
        observations_from_arrays(T[0, :2], T)
    with pytest.raises(InvalidObservationError, match=r"T_ref_grasp must be \(B, n, 4, 4\)"):
        observations_from_arrays(T[0], T[0])
    with pytest.raises(InvalidObservationError,
                       match=r"sigma_rotation must be a positive finite number, got -1.0 at"):
        observations_from_arrays(T[0], T, sigma_rotation=[[1.0, -1.0, 1.0]] * 2)
    with pytest.raises(InvalidObservationError, match="sigma_translation must be a positive"):
        observations_from_arrays(T[0], T, sigma_translation=np.ones(5))
    with pytest.raises(InvalidObservationError, match=r"arms must be 3 strings or None"):
        observations_from_arrays(T[0], T, arms=["a", 1, "b"])
    with pytest.raises(InvalidObservationError, match="T_ref_grasp_commanded must have"):
        observations_from_arrays(T[0], T, T[:1])
