"""The handover factor graph against a carried-object simulation of its own generative model."""

from __future__ import annotations

import math

import gtsam
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import estimator
from estimator import se3
from estimator.calibration import calibrate_arm_bias
from estimator.chaining import MeasuredGrasp, chain_handovers
from estimator.errors import InconsistentBiasModelError
from estimator.handover_graph import (
    _jaw_key,
    _object_key,
    _trial_graph,
    calibrate_handover_bias,
    estimate_handover,
)
from planning.paper_grasps import jaw_frame, paper_grasps
from sim.kinematic import KinematicConfig, simulate_handover_readings

TRIPLET = paper_grasps("l_bar")
#: Arms a, b, a, b: the L bar's triplet and a fourth grasp by b along grasp 1's axis.
QUAD = np.concatenate([TRIPLET, [jaw_frame([0.0, -0.03, 0.0125], [1, 0, 0], [0, 0, -1])]])
WORKSPACE = np.array([0.4, 0.0, 0.3])
_AXIS = np.array([0.5, 0.3, 1.0]) / np.linalg.norm([0.5, 0.3, 1.0])
#: 0.5 deg and 2 mm on arm b's base: T_world_base_believed[b] = T_BIAS @ T_world_base_true[b].
T_BIAS = se3.exp(np.r_[math.radians(0.5) * _AXIS, 0.002 * np.array([2.0, -2.0, 1.0]) / 3.0])
BASES_TRUE = {
    "a": se3.make_pose(np.eye(3), [0.0, 0.3, 0.0]),
    "b": se3.make_pose(Rotation.from_euler("z", 180, degrees=True).as_matrix(), [0.0, -0.3, 0.0]),
}
SIG_T, SIG_R = 2e-4, math.radians(0.1)


def _simulate(grasps, rng, *, noise=True, bias=None):
    """One carried-object trial from the estimator's generative model (sim.kinematic).

    Returns the log, the believed bases, the true world poses of the object ``(N, 4, 4)`` and of
    the jaws ``(N, 4, 4)``.
    """
    s = 1.0 if noise else 0.0
    R = Rotation.random(random_state=rng).as_matrix()
    sim = simulate_handover_readings(
        grasps, rng, BASES_TRUE, T_world_object_placed=se3.make_pose(R, WORKSPACE),
        config=KinematicConfig(noise_translation=SIG_T * s, noise_rotation=SIG_R * s),
        reading_sigma_translation=SIG_T * s, reading_sigma_rotation=SIG_R * s,
        bias=None if bias is None else ("b", bias),
    )
    return list(sim.measured), sim.T_world_base, sim.T_world_objects, sim.T_world_jaws


def _pose_err(T_true, T_est):
    d = se3.log(se3.inverse(T_true) @ T_est)
    return float(np.linalg.norm(d[:3])), float(np.linalg.norm(T_est[:3, 3] - T_true[:3, 3]))


def test_noise_free_carried_bias_is_recovered_and_the_static_model_is_not(rng):
    sims = [_simulate(QUAD, rng, noise=False, bias=T_BIAS) for _ in range(10)]
    bases_hat = sims[0][1]
    res = calibrate_handover_bias([s[0] for s in sims], bases_hat, arm="b")
    rot, trans = _pose_err(T_BIAS, res.T_bias)
    assert res.observable and res.consistent
    assert rot < 1e-6 and trans < 1e-6
    for T_est, (_, _, objects, _) in zip(res.T_ref_objects, sims, strict=True):
        r, t = _pose_err(objects[0], T_est)
        assert r < 1e-8 and t < 1e-8
    assert res.total_chi2 < 1e-12

    # The defect: the static-object model on chained observations is biased on exact data ...
    chained = [chain_handovers(s[0], bases_hat) for s in sims]
    old = calibrate_arm_bias(chained, arm="b", on_unobservable="flag", on_inconsistent="flag")
    old_rot, old_trans = _pose_err(T_BIAS, old.T_bias)
    assert old_rot > math.radians(0.1) and old_trans > 1e-3
    assert old.cost > 10.0 and not old.consistent
    # ... and now says so by default.
    with pytest.raises(InconsistentBiasModelError, match="static-object bias model"):
        calibrate_arm_bias(chained, arm="b", on_unobservable="flag")



def test_noisy_carried_bias_is_within_its_covariance(rng):
    # 0.2 mm / 0.1 deg on every reading and on the pinned components, 10 trials a, b, a, b.
    sims = [_simulate(QUAD, rng, bias=T_BIAS) for _ in range(10)]
    res = calibrate_handover_bias([s[0] for s in sims], sims[0][1], arm="b",
                                  on_unobservable="flag")
    d = se3.log(se3.inverse(res.T_bias) @ T_BIAS)
    assert d @ np.linalg.solve(res.covariance, d) < 22.5  # chi2(6) 99.9 %
    assert res.consistent and res.total_dof == 10 * 6 - 6
    rot, _ = _pose_err(T_BIAS, res.T_bias)
    assert rot < math.radians(0.5) * 0.25

def _crlb(log, bases, objects, jaws):
    """Covariance of W_0 from the graph's information at the truth."""
    sig = np.r_[[SIG_R] * 3, [SIG_T] * 3]
    tg = _trial_graph(log, bases, 0, sig, None, np.eye(4), None)
    truth = gtsam.Values()
    for k in range(len(log)):
        truth.insert(_object_key(0, k), gtsam.Pose3(objects[k]))
        truth.insert(_jaw_key(0, k), gtsam.Pose3(jaws[k]))
    return gtsam.Marginals(tg.graph, truth).marginalCovariance(_object_key(0, 0))


def test_monte_carlo_nees_is_six_and_error_meets_the_crlb(rng):
    nees, nees_chain, chi2, ratio = [], [], [], []
    for _ in range(300):
        log, bases, objects, jaws = _simulate(TRIPLET, rng)
        est = estimate_handover(log, bases, reading_sigma_translation=SIG_T,
                                reading_sigma_rotation=SIG_R)
        xi = se3.log(se3.inverse(est.T_ref_object) @ objects[0])
        nees.append(xi @ np.linalg.solve(est.covariance, xi))
        chi2.append(est.info["total_chi2"])
        crlb = _crlb(log, bases, objects, jaws)
        ratio.append(xi**2 / np.diag(crlb))
        old = estimator.estimate(chain_handovers(log, bases), method="gtsam")
        xo = se3.log(se3.inverse(old.T_ref_object) @ objects[0])
        nees_chain.append(xo @ np.linalg.solve(old.covariance, xo))
    rmse_over_crlb = np.sqrt(np.mean(ratio, axis=0))
    assert 5.5 < np.mean(nees) < 6.5, np.mean(nees)
    assert 2.5 < np.mean(chi2) < 3.5  # 3N - 6 = 3 dof
    np.testing.assert_array_less(np.abs(rmse_over_crlb - 1.0), 0.15)
    # The defect: the chained observations' correlated noise makes gtsam overconfident.
    assert np.mean(nees_chain) > 10.0, np.mean(nees_chain)


def test_every_factor_jacobian_matches_central_differences(rng):
    log, bases, _, _ = _simulate(QUAD, rng, bias=T_BIAS)
    sig = np.r_[[SIG_R] * 3, [SIG_T] * 3]
    tg = _trial_graph(log, bases, 0, sig, "b", np.eye(4), None)
    values = gtsam.Values(tg.values)
    values.insert(gtsam.symbol("b", 0), gtsam.Pose3(se3.exp(rng.normal(scale=0.01, size=6))))
    # Away from the solution: every residual nonzero.
    for key in list(tg.values.keys()):
        values.update(key, values.atPose3(key).retract(rng.normal(scale=0.01, size=6)))
    kinds = set()
    h = 1e-6
    for i in range(tg.graph.size()):
        factor = tg.graph.at(i)
        kinds.add((tg.labels[i].split("[")[0], len(factor.keys())))
        A, _ = factor.linearize(values).jacobian()
        for j, key in enumerate(factor.keys()):
            num = np.empty((A.shape[0], 6))
            for c, e in enumerate(np.eye(6)):
                plus, minus = gtsam.Values(values), gtsam.Values(values)
                plus.update(key, values.atPose3(key).retract(h * e))
                minus.update(key, values.atPose3(key).retract(-h * e))
                num[:, c] = (factor.whitenedError(plus) - factor.whitenedError(minus)) / (2 * h)
            block = A[:, 6 * j:6 * j + 6]
            np.testing.assert_allclose(block, num, atol=1e-6 * np.abs(block).max(),
                                       err_msg=f"{tg.labels[i]} key {j}")
    # Readings and holders with and without the bias, and the conformance factor.
    assert kinds == {("reading", 1), ("reading", 2), ("holder", 3), ("holder", 4), ("grasp", 2)}


def test_noise_free_estimate_is_exact_and_matches_the_chain_when_readings_are_exact(rng):
    log, bases, objects, _ = _simulate(QUAD, rng, noise=False)
    est = estimate_handover(log, bases)
    for T_true, T_est in zip(objects, est.info["T_world_objects"], strict=True):
        r, t = _pose_err(T_true, T_est)
        assert r < 1e-9 and t < 1e-9
    assert est.method == "handover_graph" and est.residuals.shape == (4, 3)
    # With (nearly) exact readings the graph is the static estimator on the chained poses.
    log, bases, _, _ = _simulate(QUAD, rng)
    tight = estimate_handover(log, bases, reading_sigma_translation=1e-9,
                              reading_sigma_rotation=1e-9)
    old = estimator.estimate(chain_handovers(log, bases), method="gtsam")
    r, t = _pose_err(old.T_ref_object, tight.T_ref_object)
    assert r < 1e-7 and t < 1e-7
    np.testing.assert_allclose(tight.covariance, old.covariance, rtol=1e-4, atol=1e-14)


def test_bad_input_raises_named_errors(rng):
    log, bases, _, _ = _simulate(TRIPLET, rng)
    no_holder = [log[0], MeasuredGrasp(log[1].T_object_grasp, "b", log[1].T_base_grasp), log[2]]
    with pytest.raises(estimator.InvalidObservationError, match=r"grasps\[1\].T_base_holder"):
        estimate_handover(no_holder, bases)
    wrong_arm = [log[0], log[1], MeasuredGrasp(log[2].T_object_grasp, "c", log[2].T_base_grasp,
                                               log[2].T_base_holder)]
    with pytest.raises(estimator.InvalidObservationError, match="arm 'c' has no base pose"):
        estimate_handover(wrong_arm, bases)
    not_pose = [log[0], MeasuredGrasp(log[1].T_object_grasp, "b", np.eye(3),
                                      log[1].T_base_holder), log[2]]
    with pytest.raises(estimator.InvalidPoseError, match=r"grasps\[1\].T_base_grasp"):
        estimate_handover(not_pose, bases)
    with pytest.raises(estimator.InvalidObservationError, match="MeasuredGrasp"):
        estimate_handover([log[0], "grasp", log[2]], bases)
    with pytest.raises(estimator.InvalidOptionError, match=r"reading_sigma_rotation.*-1"):
        estimate_handover(log, bases, reading_sigma_rotation=-1.0)
    with pytest.raises(estimator.CalibrationError, match="arm 'c' has no base pose"):
        calibrate_handover_bias([log], bases, arm="c")


def test_parallel_jaw_axes_are_named_unobservable(rng):
    same_axis = np.array([jaw_frame([0.0, 0.0, z], [1, 0, 0], [0, 0, -1])
                          for z in (0.0, 0.01, 0.02)])
    log, bases, objects, _ = _simulate(same_axis, rng, noise=False)
    with pytest.raises(estimator.UnobservableError,
                       match=r"3 unobservable direction.*rotation about object x") as exc:
        estimate_handover(log, bases, initial=objects[0])
    assert exc.value.directions.shape == (6, 3)
