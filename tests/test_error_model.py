import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from estimator import se3
from planning.dual_arm import DualArmCell
from planning.objects import l_bar
from sim.errors import SimConfigError
from sim.mujoco.episode import Outcome, plan_episode, run_episode
from sim.mujoco.error_model import (
    _RP_OVER_SIGMA,
    ErrorModel,
    encoder_sigma_from_repeatability,
    grasp_jacobian,
    reading_covariance,
)

SEED = 1
FAST = {"joint_speed": 2.5, "settle_time": 0.1, "min_motion_time": 0.2}
Q = np.array([3.039, -1.169, -0.912, -2.632, 1.571, -1.674])


def test_grasp_jacobian_matches_finite_differences_of_the_fk():
    kin = DualArmCell().kinematics
    J = grasp_jacobian(kin, Q)
    T0 = kin.fk_grasp(Q)
    h = 1e-7
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = h
        col = se3.log(se3.inverse(T0) @ kin.fk_grasp(Q + dq)) / h
        np.testing.assert_allclose(J[:, i], col, atol=1e-6)


def test_reading_covariance_is_sigma_squared_j_jt():
    kin = DualArmCell().kinematics
    J = grasp_jacobian(kin, Q)
    C = reading_covariance(kin, Q, 1e-4)
    np.testing.assert_allclose(C, 1e-8 * J @ J.T, rtol=1e-12)
    assert np.linalg.eigvalsh(C).min() > 0


def test_iso9283_repeatability_factor_matches_sampling():
    rng = np.random.default_rng(5)
    p = rng.normal(size=(200_000, 3))
    d = np.linalg.norm(p - p.mean(axis=0), axis=1)
    assert d.mean() + 3 * d.std() == pytest.approx(_RP_OVER_SIGMA, rel=5e-3)


def test_datasheet_numbers_and_their_conversion():
    cell = DualArmCell()
    em = ErrorModel.datasheet(cell=cell)
    assert em.finger_sigma == pytest.approx(0.05 / 255 / math.sqrt(12))
    assert (em.ft_force_sigma, em.ft_torque_sigma) == (0.5, 0.05)
    J = grasp_jacobian(cell.kinematics, Q)
    per_axis = em.encoder_sigma * math.sqrt(np.trace(J[3:] @ J[3:].T) / 3)
    assert per_axis * _RP_OVER_SIGMA == pytest.approx(0.03e-3)
    assert em.encoder_sigma == encoder_sigma_from_repeatability(cell.kinematics, Q, 0.03e-3)
    assert not em.base_bias and not em.joint_offset
    assert ErrorModel().is_zero and not em.is_zero


@pytest.mark.parametrize("kwargs", [
    {"encoder_sigma": -1.0}, {"finger_sigma": float("nan")},
    {"joint_offset": {"a": np.zeros(5)}}, {"base_bias": {"b": np.eye(3)}},
    {"base_bias": {"b": np.diag([1.0, 1.0, 2.0, 1.0])}}, {"ft_bias": [1, 2]},
])
def test_bad_error_model_is_a_named_error(kwargs):
    with pytest.raises(SimConfigError):
        ErrorModel(**kwargs)


def test_unknown_arm_is_rejected():
    with pytest.raises(SimConfigError, match="'c'"):
        ErrorModel(base_bias={"c": np.eye(4)}).true_cell(DualArmCell())


def test_sensors_pass_readings_through_exactly_when_zero_and_draw_nothing():
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    s = ErrorModel().sensors(rng)
    q = np.arange(6.0)
    assert s.joints("a", q) is q
    assert s.fingers(0.01) == 0.01
    w = np.arange(6.0)
    assert s.wrench("a", w, np.eye(3), np.ones(3)) is w
    assert rng.bit_generator.state == state


def test_sensors_add_offset_noise_and_move_the_wrench_error_to_the_grasp_frame():
    off = np.array([1e-3, 0, 0, 0, 0, -2e-3])
    s = ErrorModel(joint_offset={"b": off}, ft_bias={"a": [0, 0, 0, 1.0, 0, 0]}).sensors(
        np.random.default_rng(0))
    q = np.zeros(6)
    np.testing.assert_array_equal(s.joints("b", q), off)
    np.testing.assert_array_equal(s.servo_joints("b", q), off)
    # A 1 N sensor-frame force along x, TCP 0.15 m along the sensor's z: moment -p x f.
    w = s.wrench("a", np.zeros(6), np.eye(3), np.array([0, 0, 0.15]))
    np.testing.assert_allclose(w, [0, -0.15, 0, 1.0, 0, 0])
    noisy = ErrorModel(encoder_sigma=1e-3).sensors(np.random.default_rng(1))
    draws = np.array([noisy.joints("a", q) for _ in range(2000)])
    assert draws.std() == pytest.approx(1e-3, rel=0.05)


def test_true_cell_composes_the_bias_on_the_right():
    cell = DualArmCell()
    B = se3.exp(np.array([0, 0, 0.01, 0.002, 0, 0]))
    true = ErrorModel(base_bias={"b": B}).true_cell(cell)
    np.testing.assert_allclose(true.T_world_base["b"], cell.T_world_base["b"] @ B)
    np.testing.assert_array_equal(true.T_world_base["a"], cell.T_world_base["a"])
    assert ErrorModel().true_cell(cell) is cell


@pytest.fixture(scope="module")
def plan():
    return plan_episode(l_bar(), DualArmCell(), np.random.default_rng(SEED))


@pytest.fixture(scope="module")
def zero_runs(plan):
    return (run_episode("l_bar", seed=SEED, plan=plan, **FAST),
            run_episode("l_bar", seed=SEED, plan=plan, errors=ErrorModel(), **FAST))


def test_zero_error_model_is_bit_identical_to_no_error_model(zero_runs):
    a, b = zero_runs
    assert a.outcome is b.outcome is Outcome.SUCCESS
    assert a.steps == b.steps
    for ga, gb in zip(a.grasps, b.grasps, strict=True):
        np.testing.assert_array_equal(ga.T_world_grasp, gb.T_world_grasp)
        np.testing.assert_array_equal(ga.wrenches, gb.wrenches)
        assert ga.width == gb.width
    assert set(a.estimates) == set(b.estimates)
    for name in a.estimates:
        np.testing.assert_array_equal(a.estimates[name].T_ref_object,
                                      b.estimates[name].T_ref_object)


def test_handover_graph_is_in_every_success_and_agrees_with_gtsam_on_exact_readings(zero_runs):
    r = zero_runs[0]
    hg, gt = r.estimates["handover_graph"], r.estimates["gtsam"]
    # Exact encoders: the raw-reading graph reduces to the static problem; same frame, same pose.
    E = se3.log(se3.inverse(gt.T_ref_object) @ hg.T_ref_object)
    assert np.abs(E[3:]).max() < 1e-6 and np.abs(E[:3]).max() < 1e-5
    # Its propagated covariance (contact sigmas only) is gtsam's linear covariance.
    np.testing.assert_allclose(hg.covariance, gt.covariance, rtol=2e-2,
                               atol=1e-3 * np.abs(gt.covariance).max())


def test_base_bias_moves_the_simulated_arm_not_the_model(plan):
    B = se3.exp(np.array([0, 0, math.radians(0.5), 0.002, 0, 0]))
    r = run_episode("l_bar", seed=SEED, plan=plan, errors=ErrorModel(base_bias={"b": B}),
                    **FAST)
    assert r.outcome is Outcome.SUCCESS
    g = r.grasps[1]
    assert g.arm == "b"
    cell = DualArmCell()
    # The reading goes through the modelled base; MuJoCo's TCP sits at the true base.
    T_base_read = se3.inverse(cell.T_world_base["b"]) @ g.T_world_grasp
    T_base_true = se3.inverse(cell.T_world_base["b"] @ B) @ g.T_world_grasp_true
    np.testing.assert_allclose(T_base_read, T_base_true, atol=1e-9)
    err = se3.log(se3.inverse(r.T_ref_object_true) @ r.estimates["handover_graph"].T_ref_object)
    assert np.linalg.norm(err[3:]) > 5e-4
