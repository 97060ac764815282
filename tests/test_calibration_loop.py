import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimator import se3
from planning.dual_arm import DualArmCell
from planning.paper_grasps import jaw_frame, paper_grasps
from sim.errors import SimConfigError
from sim.kinematic import KinematicConfig, simulate_handover_readings
from sim.mujoco.calibration_loop import bias_information, calibrate_arm_base, true_bias
from sim.mujoco.episode_types import EpisodeResult, Outcome
from sim.mujoco.error_model import ErrorModel

TRIPLET = paper_grasps("l_bar")
QUAD = np.concatenate([TRIPLET, [jaw_frame([0.0, -0.03, 0.0125], [1, 0, 0], [0, 0, -1])]])


def test_true_bias_is_the_estimator_convention_of_the_error_model_bias():
    cell = DualArmCell()
    B = se3.exp(np.r_[0.01, -0.02, 0.005, 0.002, -0.001, 0.003])
    T_bias = true_bias(ErrorModel(base_bias={"b": B}), cell, "b")
    # estimator: T_world_base_true = inv(T_bias) @ T_world_base (believed = modelled).
    np.testing.assert_allclose(se3.inverse(T_bias) @ cell.T_world_base["b"],
                               cell.T_world_base["b"] @ B, atol=1e-12)


def _trials(grasps, n, seed):
    cell = DualArmCell()
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        R = Rotation.random(random_state=rng).as_matrix()
        sim = simulate_handover_readings(
            grasps, rng, cell.T_world_base, T_world_object_placed=se3.make_pose(R, [0.4, 0, 0.3]),
            config=KinematicConfig(noise_translation=0.0, noise_rotation=0.0),
            reading_sigma_translation=0.0, reading_sigma_rotation=0.0)
        out.append(list(sim.measured))
    return cell, out


def test_three_grasps_never_inform_the_base_translation_four_do():
    cell, three = _trials(TRIPLET, 6, 11)
    info3 = bias_information(three, cell, "b", (2e-5, 1e-4))
    w = np.linalg.eigvalsh(info3[3:, 3:] - info3[3:, :3] @ np.linalg.solve(info3[:3, :3],
                                                                           info3[:3, 3:]))
    # Only the 100 m prior of the solver (information 1e-4 per m^2) is left in translation.
    assert w.max() < 1e-3
    assert np.linalg.eigvalsh(info3[:3, :3]).min() > 1e5
    cell, four = _trials(QUAD, 6, 12)
    info4 = bias_information(four, cell, "b", (2e-5, 1e-4))
    assert np.linalg.eigvalsh(info4).min() > 1e4


def test_calibrate_arm_base_needs_a_successful_episode():
    T = np.eye(4)
    failed = EpisodeResult(Outcome.PLAN_FAILED, "x", [], None, {}, [], np.zeros(2), T, T, None)
    with pytest.raises(SimConfigError, match="plan_failed"):
        calibrate_arm_base([failed])


def test_base_bias_of_the_issue_is_two_mm_and_half_a_degree():
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).parents[1] / "benchmarks" / "bench_error_sources.py"
    spec = importlib.util.spec_from_file_location("bench_error_sources", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    xi = se3.log(bench.BASE_BIAS)
    assert math.degrees(np.linalg.norm(xi[:3])) == pytest.approx(0.5)
    assert np.linalg.norm(bench.BASE_BIAS[:3, 3]) == pytest.approx(2e-3, rel=1e-3)


def test_unpinned_directions_of_a_flagged_calibration_are_left_at_zero():
    import estimator
    from sim.mujoco.calibration_loop import _pinned_part

    cell = DualArmCell()
    M = cell.T_world_base["b"]
    B_true = se3.exp(np.r_[np.radians([0.2, 0.1, -0.4]), 0.003, -0.001, 0.002])
    T_bias = M @ se3.inverse(B_true) @ se3.inverse(M)
    rng = np.random.default_rng(21)
    trials = []
    for _ in range(6):
        R = Rotation.random(random_state=rng).as_matrix()
        sim = simulate_handover_readings(
            TRIPLET, rng, cell.T_world_base, T_world_object_placed=se3.make_pose(R, [0.4, 0, 0.3]),
            config=KinematicConfig(noise_translation=2e-6, noise_rotation=2e-6),
            reading_sigma_translation=2e-6, reading_sigma_rotation=2e-6, bias=("b", T_bias))
        trials.append(list(sim.measured))
    res = estimator.calibrate_handover_bias(trials, sim.T_world_base, arm="b",
                                            reading_sigma_translation=1e-4,
                                            reading_sigma_rotation=1e-3, on_unobservable="flag")
    assert any("translation" in u for u in res.unobservable)
    B = se3.inverse(M) @ se3.inverse(_pinned_part(res, M).T_bias) @ M
    np.testing.assert_allclose(se3.log(B)[:3], se3.log(B_true)[:3], atol=2e-5)
    np.testing.assert_allclose(B[:3, 3], 0.0, atol=1e-12)


def test_four_grasp_trials_calibrate_the_base_translation_three_do_not():
    import estimator

    cell = DualArmCell()
    M = cell.T_world_base["b"]
    B_true = se3.exp(np.r_[np.radians([0.2, 0.1, -0.4]), 0.0015, -0.0012, 0.0007])
    T_bias = M @ se3.inverse(B_true) @ se3.inverse(M)
    rng = np.random.default_rng(22)
    trials = []
    for _ in range(6):
        R = Rotation.random(random_state=rng).as_matrix()
        sim = simulate_handover_readings(
            QUAD, rng, cell.T_world_base, T_world_object_placed=se3.make_pose(R, [0.4, 0, 0.3]),
            config=KinematicConfig(noise_translation=2e-6, noise_rotation=2e-6),
            reading_sigma_translation=2e-6, reading_sigma_rotation=2e-6, bias=("b", T_bias))
        trials.append(list(sim.measured))
    kw = {"reading_sigma_translation": 1e-5, "reading_sigma_rotation": 1e-5}
    four = estimator.calibrate_handover_bias(trials, sim.T_world_base, arm="b", **kw)
    assert four.observable
    err = se3.log(se3.inverse(T_bias) @ four.T_bias)
    assert np.linalg.norm(err[3:]) < 2e-5 and np.linalg.norm(err[:3]) < 2e-5
    three = estimator.calibrate_handover_bias([t[:3] for t in trials], sim.T_world_base,
                                              arm="b", on_unobservable="flag", **kw)
    assert any("translation" in u for u in three.unobservable)


def _result(outcome, slide, holders=(None, "a", "b", "a")):
    from sim.mujoco.episode_checks import EpisodeChecks
    from sim.mujoco.episode_types import GraspRecord

    T = np.eye(4)
    grasps = [GraspRecord("b" if h == "a" else "a", "admittance", T, T, T, T, np.zeros(1),
                          np.zeros((1, 6)), 0.02, np.zeros(2), True, holder=h) for h in holders]
    checks = EpisodeChecks(np.zeros(len(holders)), np.asarray(slide, dtype=float),
                           np.zeros(len(holders)), None, "")
    return EpisodeResult(outcome, "", [], T, {}, grasps, np.zeros(2), T, T, None, checks=checks)


def test_a_calibration_episode_with_a_sensed_slide_is_rejected_with_the_reason():
    from sim.mujoco.calibration_loop import CALIBRATION_SLIDE, calibration_rejection

    still = _result(Outcome.SUCCESS, [0.0, 0.0, 3e-6, 2.1e-5])
    slid = _result(Outcome.SUCCESS, [0.0, 0.0, 2e-6, 6.6e-5])
    assert calibration_rejection(still) == ""
    why = calibration_rejection(slid)
    assert "arm 'a'" in why and "0.0660 mm" in why and "grasps 3 and 4" in why, why
    assert calibration_rejection(slid, max_slide=1e-4) == ""
    assert calibration_rejection(still, max_slide=2e-5) != ""
    assert 2.1e-5 < CALIBRATION_SLIDE < 6.6e-5
    failed = _result(Outcome.SLIPPED, [0.0, 0.0, 0.0, 3e-3])
    assert calibration_rejection(failed) == "outcome slipped"


@pytest.mark.parametrize("bad", [-1e-5, math.nan, math.inf, "0.1", True])
def test_a_bad_slide_limit_is_a_named_error_with_the_value(bad):
    from sim.mujoco.calibration_loop import calibration_rejection

    with pytest.raises(SimConfigError, match="max_slide must be a finite number"):
        calibration_rejection(_result(Outcome.SUCCESS, [0.0] * 4), max_slide=bad)


def test_calibrate_arm_base_names_every_episode_it_leaves_out():
    slid = _result(Outcome.SUCCESS, [0.0, 0.0, 0.0, 8e-5])
    T = np.eye(4)
    failed = EpisodeResult(Outcome.NO_CONTACT, "x", [], None, {}, [], np.zeros(2), T, T, None)
    with pytest.raises(SimConfigError, match=r"episode 0: the pads of arm 'a' sensed .*0\.0800 "
                                             r"mm.*episode 1: outcome no_contact"):
        calibrate_arm_base([slid, failed])
