import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from estimator import InvalidPoseError, se3

# Rotation angles below pi, so that log is single-valued.
tangents = arrays(
    np.float64,
    6,
    elements=st.floats(-1.5, 1.5, allow_nan=False, allow_infinity=False),
)


@settings(max_examples=200, deadline=None)
@given(tangents)
def test_log_inverts_exp(xi):
    np.testing.assert_allclose(se3.log(se3.exp(xi)), xi, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(tangents)
def test_exp_is_a_valid_pose_and_inverse_cancels(xi):
    T = se3.validate_pose(se3.exp(xi))
    np.testing.assert_allclose(T @ se3.inverse(T), np.eye(4), atol=1e-14)
    np.testing.assert_allclose(se3.inverse(T), np.linalg.inv(T), atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(tangents, tangents)
def test_adjoint_moves_a_perturbation_across(xi, d):
    T = se3.exp(xi)
    np.testing.assert_allclose(T @ se3.exp(d), se3.exp(se3.adjoint(T) @ d) @ T, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(tangents, arrays(np.float64, 6, elements=st.floats(-1e-6, 1e-6)))
def test_log_derivative_is_the_inverse_right_jacobian(xi, d):
    lhs = se3.log(se3.exp(xi) @ se3.exp(d))
    np.testing.assert_allclose(lhs, xi + se3.log_derivative(xi) @ d, atol=1e-11)


def test_exp_of_a_pure_rotation_matches_rodrigues():
    T = se3.exp([0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(T[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (np.eye(3), r"shape \(4, 4\), got \(3, 3\)"),
        (np.full((4, 4), np.nan), "non-finite"),
        (np.diag([1.0, 1.0, 1.0 + 1e-3, 1.0]), "not orthonormal"),
        (np.diag([1.0, 1.0, -1.0, 1.0]), "reflection"),
        (np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]], float), "last row"),
        ("not a pose", "not a numeric array"),
    ],
)
def test_validate_pose_names_the_problem(bad, match):
    with pytest.raises(InvalidPoseError, match=match):
        se3.validate_pose(bad, "T_ref_grasp[1]")


def test_validate_pose_puts_the_name_and_value_in_the_message():
    T = np.eye(4)
    T[0, 3] = np.inf
    with pytest.raises(InvalidPoseError, match=r"T_ref_grasp\[1\].*\[\[0, 3\]\]"):
        se3.validate_pose(T, "T_ref_grasp[1]")


def test_validate_pose_accepts_tolerance_level_noise():
    T = np.eye(4)
    T[0, 1] = 1e-8
    se3.validate_pose(T)


def test_relative_error_matches_scipy_from_tiny_angles_to_a_half_turn():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(31)
    for angle in (0.0, 1e-12, 1e-9, 1e-6, 0.3, 2.0, np.pi - 1e-6, np.pi):
        for _ in range(20):
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            T_a = se3.exp(rng.normal(size=6))
            T_b = T_a @ se3.exp(np.r_[axis * angle, rng.normal(size=3)])
            dp, dr = se3.relative_error(T_a, T_b)
            assert abs(dp - np.linalg.norm(T_b[:3, 3] - T_a[:3, 3])) < 1e-15
            expected = Rotation.from_matrix(T_a[:3, :3].T @ T_b[:3, :3]).magnitude()
            assert abs(dr - expected) < 1e-9 * max(1.0, angle) + 1e-15
            assert abs(dr - angle) < 1e-7


def test_random_rotation_is_scipys_draw_without_scipy():
    from scipy.spatial.transform import Rotation

    for seed in range(300):
        a, b = np.random.default_rng(seed), np.random.default_rng(seed)
        R = se3.random_rotation(a)
        np.testing.assert_allclose(R, Rotation.random(random_state=b).as_matrix(), atol=2e-15)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-15)
        assert np.linalg.det(R) > 0
        assert a.normal() == b.normal()  # the same draws consumed


@pytest.mark.parametrize(("index", "value", "message"), [
    ((2, 1, 0, 3), np.nan, r"T\[2, 1\] has non-finite entries at \[\[0, 3\]\]"),
    ((0, 2, 3, 0), 0.1, r"T\[0, 2\] last row must be \[0, 0, 0, 1\]"),
    ((4, 0, 0, 0), 2.0, r"T\[4, 0\] rotation is not orthonormal"),
    ((1, 1, 2, 2), -1.0, r"T\[1, 1\] rotation is a reflection"),
])
def test_validate_poses_raises_validate_poses_error_of_the_first_bad_pose(index, value, message):
    T = np.tile(np.eye(4), (5, 3, 1, 1))
    np.testing.assert_array_equal(se3.validate_poses(T), T)
    T[index] = value
    with pytest.raises(InvalidPoseError, match=message):
        se3.validate_poses(T)
    with pytest.raises(InvalidPoseError, match=r"shape \(\.\.\., 4, 4\), got \(3, 3\)"):
        se3.validate_poses(np.eye(3))


def test_validate_poses_accepts_what_validate_pose_accepts_at_the_tolerance(rng):
    # Rotations perturbed to just inside and just outside the tolerance: the stack check
    # agrees with the single check on every one.
    for _ in range(200):
        T = se3.exp(rng.normal(size=6))
        T[:3, :3] += rng.choice([0.45e-6, 0.55e-6]) * rng.choice([-1.0, 1.0], size=(3, 3))
        try:
            se3.validate_pose(T)
            single = True
        except InvalidPoseError:
            single = False
        try:
            se3.validate_poses(T[None])
            stacked = True
        except InvalidPoseError:
            stacked = False
        assert single == stacked
