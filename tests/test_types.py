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
