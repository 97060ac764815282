"""Closed forms against ground truth from the kinematic conformance model."""

import math

import numpy as np
import pytest
from conftest import pose_error, random_pose, random_triplet
from scipy.spatial.transform import Rotation

import estimator
from estimator import DegenerateGraspsError, UnknownMethodError, se3
from planning.paper_grasps import jaw_frame, paper_grasps
from sim.kinematic import KinematicConfig, simulate_grasps

NOISE_FREE = KinematicConfig(noise_translation=0.0, noise_rotation=0.0)


def _trial(grasps, rng, config=NOISE_FREE):
    return simulate_grasps(grasps, rng, T_ref_object_placed=random_pose(rng), config=config)


@pytest.mark.parametrize("obj", ["l_bar", "diamond_l"])
def test_exact_recovers_the_truth_on_paper_objects(obj, rng):
    for _ in range(50):
        trial = _trial(paper_grasps(obj), rng)
        est = estimator.estimate(trial.observations, method="exact")
        dp, dr = pose_error(trial.T_ref_object_true, est.T_ref_object)
        assert dp < 1e-9 and dr < 1e-9
        assert np.abs(est.residuals).max() < 1e-6  # whitened: 1e-6 sigma is 2e-10 m
        assert est.covariance is None and est.method == "exact"


def test_exact_recovers_the_truth_on_random_triplets_down_to_30_deg(rng):
    for _ in range(300):
        trial = _trial(random_triplet(rng, min_angle_deg=30.0), rng)
        est = estimator.estimate(trial.observations, method="exact")
        dp, dr = pose_error(trial.T_ref_object_true, est.T_ref_object)
        assert dp < 1e-9 and dr < 1e-9


def test_exact_takes_more_than_three_grasps(rng):
    grasps = np.concatenate([paper_grasps("l_bar"), random_triplet(rng)[:2]])
    trial = _trial(grasps, rng)
    est = estimator.estimate(trial.observations, method="exact")
    dp, dr = pose_error(trial.T_ref_object_true, est.T_ref_object)
    assert dp < 1e-9 and dr < 1e-9
    assert est.residuals.shape == (5, 3)


def test_exact_with_noise_is_close_but_not_exact(rng):
    trial = _trial(paper_grasps("l_bar"), rng, KinematicConfig())
    est = estimator.estimate(trial.observations, method="exact")
    dp, dr = pose_error(trial.T_ref_object_true, est.T_ref_object)
    assert 1e-7 < dp < 2e-3 and 1e-7 < dr < math.radians(1.0)


def test_paper_is_exact_on_the_square_l(rng):
    for _ in range(50):
        trial = _trial(paper_grasps("l_bar"), rng)
        est = estimator.estimate(trial.observations, method="paper")
        dp, dr = pose_error(trial.T_ref_object_true, est.T_ref_object)
        assert dp < 1e-9 and dr < 1e-9


def test_paper_eq17_as_printed_returns_eps_cos_squared_on_the_diamond(rng):
    """DESIGN claim: the printed eq. (17) gives eps cos^2(n3, d); (n3 . dp)/(n3 . d) is exact."""
    for _ in range(20):
        trial = _trial(paper_grasps("diamond_l"), rng)
        obs = trial.observations
        printed = estimator.estimate(obs, method="paper")
        corrected = estimator.estimate(obs, method="paper", eq17="corrected")
        # The diamond's grasps 1 and 2 are orthogonal, so only eq. (17) errs.
        dp, dr = pose_error(trial.T_ref_object_true, corrected.T_ref_object)
        assert dp < 1e-9 and dr < 1e-9
        n1, n2, n3 = (o.T_ref_grasp[:3, 1] for o in obs)
        d = np.cross(n1, n2) / np.linalg.norm(np.cross(n1, n2))
        dp3 = trial.T_ref_grasp_true[2, :3, 3] - trial.T_ref_grasp_commanded[2, :3, 3]
        eps_true = (n3 @ dp3) / (n3 @ d)
        c2 = (n3 @ d) ** 2
        assert math.isclose(c2, math.cos(math.radians(15.0)) ** 2, rel_tol=1e-6)
        np.testing.assert_allclose(d @ dp3, eps_true * c2, atol=1e-13)
        np.testing.assert_allclose(
            printed.T_ref_object[:3, 3] - trial.T_ref_object_true[:3, 3],
            (c2 - 1.0) * eps_true * d,
            atol=1e-12,
        )
        # Rotation is not affected by eq. (17).
        assert pose_error(trial.T_ref_object_true, printed.T_ref_object)[1] < 1e-9


def test_paper_sequence_is_biased_when_the_first_two_axes_are_not_orthogonal(rng):
    """DESIGN claim: eqs. (7) and (13)-(16) assume jaw axes 1 and 2 orthogonal."""
    errors = []
    for _ in range(50):
        grasps = np.array(
            [
                jaw_frame([0, 0, 0], [1, 0, 0], [0, 0, 1]),
                jaw_frame([0, 0.02, 0], [math.cos(1.0), math.sin(1.0), 0], [0, 0, 1]),
                jaw_frame([0, 0, 0.03], [0, 0, 1], [1, 0, 0]),
            ]
        )
        trial = _trial(grasps, rng)
        est = estimator.estimate(trial.observations, method="paper", eq17="corrected")
        errors.append(pose_error(trial.T_ref_object_true, est.T_ref_object))
        exact = estimator.estimate(trial.observations, method="exact")
        assert pose_error(trial.T_ref_object_true, exact.T_ref_object)[0] < 1e-9
    dp = np.array(errors)[:, 0]
    assert np.median(dp) > 1e-5  # tens of micrometres at least, for mm-level placement error


def test_eq8_as_printed_right_multiplication_errs_by_degrees(rng):
    """DESIGN claim: eq. (8) literally (R_ideal @ exp(theta [r]x)) is wrong for a rotated object."""
    worst = 0.0
    for _ in range(20):
        trial = _trial(paper_grasps("l_bar"), rng)
        o1, o2, _ = trial.observations
        a = o1.T_ref_grasp[:3, 1]
        R_ideal = (o1.T_ref_grasp @ se3.inverse(o1.T_object_grasp))[:3, :3]
        R_diff = o2.T_ref_grasp[:3, :3] @ trial.T_ref_grasp_commanded[1, :3, :3].T
        theta = Rotation.from_matrix(R_diff).as_rotvec() @ a
        R_err = Rotation.from_rotvec(theta * a).as_matrix()
        R_true = trial.T_ref_object_true[:3, :3]
        literal = Rotation.from_matrix(R_true.T @ R_ideal @ R_err).magnitude()
        consistent = Rotation.from_matrix(R_true.T @ R_err @ R_ideal).magnitude()
        assert consistent < 1e-9
        worst = max(worst, literal)
    assert math.degrees(worst) > 1.0


def test_commanded_poses_follow_the_holding_hand(rng):
    trial = _trial(paper_grasps("diamond_l"), rng)
    bare = [
        estimator.GraspObservation(o.T_object_grasp, o.T_ref_grasp) for o in trial.observations
    ]
    derived = estimator.commanded_poses(bare)
    assert derived[0] is None
    for k in (1, 2):
        np.testing.assert_allclose(derived[k], trial.T_ref_grasp_commanded[k], atol=1e-15)
    # The paper's method gives the same answer from derived or explicit commanded poses.
    a = estimator.estimate(bare, method="paper").T_ref_object
    b = estimator.estimate(trial.observations, method="paper").T_ref_object
    np.testing.assert_allclose(a, b, atol=1e-15)


def _observations(grasps):
    return [estimator.GraspObservation(T, T) for T in grasps]


def test_two_parallel_jaw_axes_are_named_with_their_angle():
    grasps = paper_grasps("l_bar").copy()
    grasps[2] = jaw_frame([0, 0, 0.05], [math.cos(1e-3), math.sin(1e-3), 0], [0, 0, 1])
    with pytest.raises(DegenerateGraspsError, match=r"grasps 0 and 2 are parallel: 0\.0573 deg"):
        estimator.estimate(_observations(grasps), method="exact")


def test_coplanar_axes_are_rejected_with_the_plane():
    grasps = np.array(
        [jaw_frame([0, 0, 0], [math.cos(a), math.sin(a), 1e-4], [0, 0, 1]) for a in (0, 1, 2)]
    )
    for method in ("exact", "paper"):
        with pytest.raises(DegenerateGraspsError, match=r"do not span 3-D.*plane normal to"):
            estimator.estimate(_observations(grasps), method=method)


@pytest.mark.parametrize("n", [0, 1, 2])
def test_too_few_grasps(n):
    with pytest.raises(DegenerateGraspsError, match=f"{n} grasp"):
        estimator.estimate(_observations(paper_grasps("l_bar")[:n]), method="exact")


def test_paper_needs_exactly_three(rng):
    grasps = np.concatenate([paper_grasps("l_bar"), random_triplet(rng)[:1]])
    with pytest.raises(DegenerateGraspsError, match="exactly 3 grasps, got 4"):
        estimator.estimate(_observations(grasps), method="paper")


def test_unknown_method_lists_the_known_ones():
    with pytest.raises(UnknownMethodError, match=r"'kalman'.*exact.*paper"):
        estimator.estimate(_observations(paper_grasps("l_bar")), method="kalman")


def test_observations_must_be_grasp_observations():
    with pytest.raises(estimator.InvalidObservationError, match=r"observations\[1\] is a ndarray"):
        estimator.estimate([_observations(paper_grasps("l_bar"))[0], np.eye(4)])
