"""The kinematic conformance model produces what conformed grasps would measure."""

import math

import numpy as np
import pytest
from conftest import random_pose

import estimator
from estimator import se3
from planning.paper_grasps import paper_grasps
from sim.errors import SimError
from sim.kinematic import (
    KinematicConfig,
    draw_errors,
    free_part,
    simulate_grasps,
    simulate_trials,
)

NOISE_FREE = KinematicConfig(noise_translation=0.0, noise_rotation=0.0)


def test_free_part_has_no_pinned_components(rng):
    for _ in range(100):
        xi = se3.log(free_part(se3.exp(rng.normal(scale=0.3, size=6))))
        np.testing.assert_allclose(xi[list(estimator.PINNED)], 0.0, atol=1e-15)


@pytest.mark.parametrize("obj", ["l_bar", "diamond_l"])
def test_noise_free_grasps_sit_exactly_on_the_true_object(obj, rng):
    for _ in range(20):
        trial = simulate_grasps(paper_grasps(obj), rng, T_ref_object_placed=random_pose(rng),
                                config=NOISE_FREE)
        r = [estimator.grasp_residual(trial.T_ref_object_true, o) for o in trial.observations]
        np.testing.assert_allclose(r, 0.0, atol=1e-9)


def test_grasp_one_is_position_controlled_and_the_object_conforms(rng):
    trial = simulate_grasps(paper_grasps("l_bar"), rng, config=NOISE_FREE)
    T_cmd = trial.T_ref_object_assumed @ paper_grasps("l_bar")[0]
    np.testing.assert_allclose(trial.T_ref_grasp_true[0], T_cmd, atol=1e-15)
    # The object moved only in the pinned coordinates of grasp 1: spin and slide are kept.
    T_og = paper_grasps("l_bar")[0]
    before = se3.inverse(T_cmd) @ trial.T_ref_object_placed @ T_og
    after = se3.inverse(T_cmd) @ trial.T_ref_object_true @ T_og
    np.testing.assert_allclose(free_part(before), free_part(after), atol=1e-12)
    assert np.abs(se3.log(after)[list(estimator.PINNED)]).max() < 1e-12


def test_admittance_grasps_tilt_onto_the_true_axis_and_slide_along_it(rng):
    grasps = paper_grasps("diamond_l")
    trial = simulate_grasps(grasps, rng, config=NOISE_FREE)
    for k in (1, 2):
        n_true = (trial.T_ref_object_true @ grasps[k])[:3, 1]
        real, cmd = trial.T_ref_grasp_true[k], trial.T_ref_grasp_commanded[k]
        np.testing.assert_allclose(real[:3, 1], n_true, atol=1e-12)
        dp = real[:3, 3] - cmd[:3, 3]
        np.testing.assert_allclose(np.cross(dp, n_true), 0.0, atol=1e-15)
        # The tilt is the smallest one: no spin about the jaw axis.
        spin = se3.log(se3.inverse(cmd) @ real)[:3] @ np.array([0.0, 1.0, 0.0])
        assert abs(spin) < 1e-3 * np.linalg.norm(se3.log(se3.inverse(cmd) @ real)[:3]) + 1e-12


def test_measurement_noise_is_the_residual_at_the_truth(rng):
    cfg = KinematicConfig(noise_translation=2e-4, noise_rotation=math.radians(0.1))
    r = []
    for _ in range(2000):
        trial = simulate_grasps(paper_grasps("l_bar"), rng, config=cfg)
        r.extend(estimator.grasp_residual(trial.T_ref_object_true, o) for o in trial.observations)
    r = np.array(r)
    np.testing.assert_allclose(r.mean(axis=0), 0.0, atol=0.05)
    np.testing.assert_allclose(r.std(axis=0), 1.0, atol=0.03)


def test_same_seed_same_trial():
    a = simulate_grasps(paper_grasps("l_bar"), np.random.default_rng(7))
    b = simulate_grasps(paper_grasps("l_bar"), np.random.default_rng(7))
    for oa, ob in zip(a.observations, b.observations, strict=True):
        np.testing.assert_array_equal(oa.T_ref_grasp, ob.T_ref_grasp)


def test_arms_alternate():
    trial = simulate_grasps(paper_grasps("l_bar"), np.random.default_rng(0))
    assert [o.arm for o in trial.observations] == ["a", "b", "a"]


def test_config_rejects_negative_noise():
    with pytest.raises(ValueError, match="noise_rotation must be >= 0, got -1"):
        KinematicConfig(noise_rotation=-1)


def test_handover_readings_are_the_carried_sequence_of_the_trial(rng):
    from scipy.spatial.transform import Rotation

    import estimator
    from sim.kinematic import simulate_handover_readings

    bases = {"a": se3.make_pose(np.eye(3), [0.0, 0.3, 0.0]),
             "b": se3.make_pose(Rotation.from_euler("z", 180, degrees=True).as_matrix(),
                                [0.0, -0.3, 0.0])}
    exact = simulate_handover_readings(paper_grasps("l_bar"), rng, bases, config=NOISE_FREE,
                                       reading_sigma_translation=0.0,
                                       reading_sigma_rotation=0.0)
    # Chaining undoes the carrying: the observations are the trial's, in the world at grasp 1.
    for o, t in zip(estimator.chain_handovers(exact.measured, exact.T_world_base),
                    exact.trial.observations, strict=True):
        np.testing.assert_allclose(o.T_ref_grasp, t.T_ref_grasp, atol=1e-12)
    np.testing.assert_allclose(exact.T_world_objects[0], exact.trial.T_ref_object_true,
                               atol=1e-15)
    # The object moved between grasps, rigidly with the holding hand.
    assert np.abs(exact.T_world_objects[1] - exact.T_world_objects[0]).max() > 1e-2
    est = estimator.estimate_handover(exact.measured, exact.T_world_base)
    xi = se3.log(se3.inverse(exact.T_world_objects[0]) @ est.T_ref_object)
    assert np.abs(xi).max() < 1e-9
    # A bias is on the believed base only.
    T_bias = se3.exp([0.0, 0.0, 0.01, 0.002, 0.0, 0.0])
    biased = simulate_handover_readings(paper_grasps("l_bar"), rng, bases, bias=("b", T_bias))
    np.testing.assert_allclose(biased.T_world_base["b"], T_bias @ bases["b"])
    np.testing.assert_array_equal(biased.T_world_base_true["b"], bases["b"])
    with pytest.raises(SimError, match="arms \\['b'\\] have no base pose"):
        simulate_handover_readings(paper_grasps("l_bar"), rng, {"a": bases["a"]})


@pytest.mark.parametrize("obj", ["l_bar", "diamond_l"])
def test_the_batch_is_the_single_trial_model_on_the_same_draws(obj, rng):
    grasps, cfg = paper_grasps(obj), KinematicConfig()
    seeds = rng.integers(2**32, size=40)
    singles = [simulate_grasps(grasps, np.random.default_rng(s), T_ref_object_placed=P,
                               config=cfg)
               for s, P in zip(seeds, [random_pose(rng) for _ in seeds], strict=True)]
    draws = [draw_errors(np.random.default_rng(s), len(grasps), cfg) for s in seeds]
    placed = np.array([t.T_ref_object_placed for t in singles])
    assumed = np.array([P @ se3.exp(xi) for P, (xi, _) in zip(placed, draws, strict=True)])
    batch = simulate_trials(grasps, placed, assumed, np.array([n for _, n in draws]),
                            config=cfg)
    assert len(batch) == len(singles)
    sigma = [cfg.sigma_rotation, cfg.sigma_rotation, cfg.sigma_translation]
    for a, b, (_, noise) in zip(singles, batch, draws, strict=True):
        for name in ("T_ref_object_true", "T_ref_object_assumed", "T_ref_grasp_true",
                     "T_ref_grasp_commanded"):
            np.testing.assert_allclose(getattr(b, name), getattr(a, name), atol=1e-14,
                                       err_msg=name)
        for oa, ob in zip(a.observations, b.observations, strict=True):
            np.testing.assert_allclose(ob.T_ref_grasp, oa.T_ref_grasp, atol=1e-14)
            np.testing.assert_allclose(ob.T_ref_grasp_commanded, oa.T_ref_grasp_commanded,
                                       atol=1e-14)
            assert (ob.arm, ob.sigma_translation) == (oa.arm, oa.sigma_translation)
        # The drawn noise is the (whitened) residual at the truth, as for one trial.
        r = [estimator.grasp_residual(b.T_ref_object_true, o) for o in b.observations]
        np.testing.assert_allclose(np.array(r) * sigma, noise, atol=1e-12)


def test_draw_errors_draws_in_the_single_trial_order():
    cfg = KinematicConfig()
    a, b = np.random.default_rng(3), np.random.default_rng(3)
    xi, noise = draw_errors(a, 3, cfg)
    ref = np.concatenate([b.normal(scale=cfg.placement_sigma_rotation, size=3),
                          b.normal(scale=cfg.placement_sigma_position, size=3)])
    np.testing.assert_array_equal(xi, ref)
    std = [cfg.noise_rotation, cfg.noise_rotation, cfg.noise_translation]
    np.testing.assert_array_equal(noise, [b.normal(size=3) * std for _ in range(3)])
    assert draw_errors(a, 2, cfg, placement=False)[0] is None


def test_simulate_trials_names_a_bad_input():
    grasps = paper_grasps("l_bar")
    placed = np.tile(np.eye(4), (4, 1, 1))
    noise = np.zeros((4, 3, 3))
    bad = placed.copy()
    bad[2, 0, 0] = 1.1
    with pytest.raises(estimator.InvalidPoseError, match=r"T_ref_object_assumed\[2\] rotation"):
        simulate_trials(grasps, placed, bad, noise)
    with pytest.raises(SimError, match=r"noise of shape \(4, 3, 3\), got 4 and \(4, 2, 3\)"):
        simulate_trials(grasps, placed, placed, noise[:, :2])
    with pytest.raises(SimError, match=r"T_ref_object_placed must have shape \(B, 4, 4\)"):
        simulate_trials(grasps, np.eye(4), placed, noise)
