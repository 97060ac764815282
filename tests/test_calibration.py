"""Multi-trial arm-bias calibration against simulated biased arms."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimator import se3
from estimator.calibration import (
    apply_arm_bias,
    bias_residual,
    calibrate_arm_bias,
    correct_arm_bias,
)
from estimator.errors import CalibrationError, InconsistentBiasModelError, UnobservableBiasError
from planning.paper_grasps import jaw_frame, paper_grasps
from sim.kinematic import KinematicConfig, simulate_grasps

#: The L bar's triplet (arms a, b, a) and a fourth grasp by arm b along grasp 1's axis.
TRIPLET = paper_grasps("l_bar")
QUAD = np.concatenate([TRIPLET, [jaw_frame([0.0, -0.03, 0.0125], [1, 0, 0], [0, 0, -1])]])
#: Six grasps (a, b, a, b, a, b): each arm grasps along all three axes.
HEX = np.concatenate([QUAD, [jaw_frame([0.0, -0.05, 0.0125], [0, 0, 1], [-1, 0, 0]),
                             jaw_frame([0.0, 0.0, 0.04], [0, 1, 0], [-1, 0, 0])]])
WORKSPACE = np.array([0.4, 0.0, 0.3])
_AXIS = np.array([0.5, 0.3, 1.0]) / np.linalg.norm([0.5, 0.3, 1.0])
#: 0.5 deg and 2 mm.
T_BIAS = se3.exp(np.r_[math.radians(0.5) * _AXIS, 0.002 * np.array([2.0, -2.0, 1.0]) / 3.0])


def _trials(grasps, n, rng, *, vary, noise=1.0, placement=True):
    cfg = KinematicConfig(
        noise_translation=2e-4 * noise,
        noise_rotation=math.radians(0.1) * noise,
        placement_sigma_position=0.005 if placement else 0.0,
        placement_sigma_rotation=math.radians(3.0) if placement else 0.0,
    )
    out = []
    for _ in range(n):
        R = Rotation.random(random_state=rng).as_matrix() if vary else np.eye(3)
        trial = simulate_grasps(
            grasps, rng, T_ref_object_placed=se3.make_pose(R, WORKSPACE), config=cfg
        )
        out.append(apply_arm_bias(trial.observations, T_BIAS, "b"))
    return out


def _errors(T_est):
    d = se3.log(se3.inverse(T_BIAS) @ T_est)
    return math.degrees(np.linalg.norm(d[:3])), float(np.linalg.norm(T_est[:3, 3] - T_BIAS[:3, 3]))


def test_bias_jacobians_match_finite_differences(rng):
    trial = simulate_grasps(QUAD, rng, T_ref_object_placed=se3.make_pose(np.eye(3), WORKSPACE))
    obs = apply_arm_bias(trial.observations, T_BIAS, "b")[1]
    X = trial.T_ref_object_true @ se3.exp(rng.normal(scale=0.01, size=6))
    B = T_BIAS @ se3.exp(rng.normal(scale=0.01, size=6))
    _, J_object, J_bias = bias_residual(X, B, obs)
    h = 1e-7
    for k, e in enumerate(np.eye(6)):
        num_o = (bias_residual(X @ se3.exp(h * e), B, obs)[0]
                 - bias_residual(X @ se3.exp(-h * e), B, obs)[0]) / (2 * h)
        num_b = (bias_residual(X, B @ se3.exp(h * e), obs)[0]
                 - bias_residual(X, B @ se3.exp(-h * e), obs)[0]) / (2 * h)
        np.testing.assert_allclose(J_object[:, k], num_o, atol=1e-6 * np.abs(J_object).max())
        np.testing.assert_allclose(J_bias[:, k], num_b, atol=1e-6 * np.abs(J_bias).max())


def test_apply_then_correct_is_identity(rng):
    obs = simulate_grasps(QUAD, rng).observations
    back = correct_arm_bias(apply_arm_bias(obs, T_BIAS, "b"), T_BIAS, "b")
    for o, b in zip(obs, back, strict=True):
        np.testing.assert_allclose(b.T_ref_grasp, o.T_ref_grasp, atol=1e-14)
    assert not np.allclose(apply_arm_bias(obs, T_BIAS, "b")[1].T_ref_grasp, obs[1].T_ref_grasp)
    np.testing.assert_array_equal(apply_arm_bias(obs, T_BIAS, "b")[0].T_ref_grasp,
                                  obs[0].T_ref_grasp)


def test_recovers_bias_noise_free_varied_geometry(rng):
    res = calibrate_arm_bias(_trials(QUAD, 10, rng, vary=True, noise=0.0))
    rot_deg, trans_m = _errors(res.T_bias)
    assert res.observable
    assert rot_deg < 1e-6 and trans_m < 1e-8
    assert res.singular_values.shape == (6,) and res.singular_values[-1] > 1e-3


def _workspace_error(T_est):
    p = np.r_[WORKSPACE, 1.0]
    return float(np.linalg.norm((T_est @ p - T_BIAS @ p)[:3]))


def test_noisy_bias_is_consistent_with_its_covariance(rng):
    # 0.2 mm / 0.1 deg noise, 10 trials of four grasps (a, b, a, b), object orientation varied:
    # the error is of the order of 10 % and within the reported covariance.
    res = calibrate_arm_bias(_trials(QUAD, 10, rng, vary=True), on_unobservable="flag")
    rot_deg, _ = _errors(res.T_bias)
    assert rot_deg < 0.25 * 0.5
    assert _workspace_error(res.T_bias) < 0.5 * 0.002
    d = se3.log(se3.inverse(res.T_bias) @ T_BIAS)
    assert d @ np.linalg.solve(res.covariance, d) < 22.5  # chi2(6) 99.9 %
    for T_est, trial_res in zip(res.T_ref_objects, res.residuals, strict=True):
        assert T_est.shape == (4, 4) and trial_res.shape == (4, 3)


def test_noisy_bias_within_ten_percent_with_enough_data(rng):
    # Each arm grasps along all three axes, 40 trials: rotation within 10 % of 0.5 deg and the
    # bias's displacement of the workspace centre within 10 % of 2 mm.
    res = calibrate_arm_bias(_trials(HEX, 40, rng, vary=True))
    rot_deg, _ = _errors(res.T_bias)
    assert rot_deg < 0.1 * 0.5
    assert _workspace_error(res.T_bias) < 0.1 * 0.002


def test_triplets_never_pin_the_translation(rng):
    # A triplet's three offsets determine the object position exactly: arm b's translation is
    # absorbed into it, however varied the geometry. Its rotation is pinned.
    with pytest.raises(UnobservableBiasError) as info:
        calibrate_arm_bias(_trials(TRIPLET, 10, rng, vary=True, noise=0.0))
    assert info.value.directions == ("translation of arm b in every direction is unobservable",)
    rot_deg, _ = _errors(info.value.result.T_bias)
    assert rot_deg < 1e-6


def test_identical_geometry_is_reported_structurally_unobservable(rng):
    trials = _trials(QUAD, 10, rng, vary=False, noise=0.0, placement=False)
    with pytest.raises(UnobservableBiasError, match="translation of arm b in the plane normal to"):
        calibrate_arm_bias(trials)
    res = calibrate_arm_bias(trials, on_unobservable="flag")
    assert not res.observable
    # Arm b's grasps have jaw axes x and z (ref = object frame here): each trial pins the
    # translation along one fixed direction; the plane normal to it stays free.
    assert res.singular_values[-1] < 1e-6 * res.singular_values[0]


def test_nearly_identical_geometry_is_reported_poorly_determined(rng):
    # Only the 3 deg placement error varies the geometry: the fit runs, the flag names the
    # translations it could not pin, with their standard deviations.
    res = calibrate_arm_bias(_trials(QUAD, 10, rng, vary=False), on_unobservable="flag")
    assert not res.observable
    assert any("translation of arm b along" in d and "poorly determined" in d
               for d in res.unobservable)
    assert res.std_translation.max() > 5e-4


def test_bad_input_raises_named_errors(rng):
    with pytest.raises(CalibrationError, match="at least one trial"):
        calibrate_arm_bias([])
    trials = _trials(QUAD, 2, rng, vary=True)
    with pytest.raises(CalibrationError, match="no grasp of arm 'c'"):
        calibrate_arm_bias(trials, arm="c")
    with pytest.raises(CalibrationError, match="on_unobservable"):
        calibrate_arm_bias(trials, on_unobservable="ignore")


def test_data_that_do_not_fit_the_static_model_raise_unless_flagged(rng):
    # A 2 deg pad-tilt slip of one grasp (the tilts are redundant, unlike a triplet's
    # offsets) in noisy trials: far beyond 0.1 deg of noise.
    trials = [list(t) for t in _trials(QUAD, 10, rng, vary=True)]
    o = trials[3][2]
    slip = se3.exp(np.r_[math.radians(2.0), 0.0, 0.0, 0.0, 0.0, 0.0])
    trials[3][2] = replace(o, T_ref_grasp=o.T_ref_grasp @ slip)
    with pytest.raises(InconsistentBiasModelError, match="static-object bias model") as info:
        calibrate_arm_bias(trials)
    assert info.value.result.total_p_value < 1e-6
    res = calibrate_arm_bias(trials, on_inconsistent="flag")
    assert not res.consistent and res.total_dof == 3 * 40 - 6 * 10 - 6
    with pytest.raises(CalibrationError, match="on_inconsistent"):
        calibrate_arm_bias(trials, on_inconsistent="ignore")


def test_consistent_data_pass_the_global_test(rng):
    res = calibrate_arm_bias(_trials(QUAD, 10, rng, vary=True))
    assert res.consistent and res.total_dof == 54
    assert res.total_chi2 == pytest.approx(2.0 * res.cost)


def test_bias_covariance_falls_back_to_the_svd_when_gtsam_refuses_the_marginal():
    from estimator.calibration import assess_bias

    rng = np.random.default_rng(5)
    J_o, J_b = rng.normal(size=(60, 12)), rng.normal(size=(60, 6)) * [1, 1, 1, 1e3, 1e3, 1e3]
    schur = J_b.T @ J_b - J_b.T @ J_o @ np.linalg.solve(J_o.T @ J_o, J_o.T @ J_b)

    def refuse():
        raise RuntimeError("Indeterminate linear system detected")

    kw = dict(rtol=1e-6, max_std_rotation=None, max_std_translation=None,
              on_unobservable="raise", T_ref_objects=np.eye(4)[None], residuals=(),
              iterations=1, total_chi2=0.0, total_dof=1)
    res = assess_bias(J_o, J_b, np.eye(4), "b", refuse, **kw)
    np.testing.assert_allclose(res.covariance, np.linalg.inv(schur), rtol=1e-8)
