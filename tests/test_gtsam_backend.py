"""method="gtsam" (and its agreement with method="casadi") on kinematic-model ground truth."""

import dataclasses
import math

import numpy as np
import pytest

import estimator
from estimator import (
    METHODS,
    DegenerateGraspsError,
    InvalidPoseError,
    InvalidPriorError,
    UnknownRobustKernelError,
    UnobservableError,
    estimate,
    se3,
)
from estimator.measurement import PINNED
from estimator.observability import stacked_jacobian
from planning.paper_grasps import jaw_frame, paper_grasps
from sim.kinematic import KinematicConfig, simulate_grasps

NOISE_FREE = KinematicConfig(noise_translation=0.0, noise_rotation=0.0)
#: The L bar's triplet plus a second grasp across the long arm's thickness (jaw axis x).
L_BAR_4 = np.concatenate(
    [paper_grasps("l_bar"), jaw_frame([0.0, -0.10, 0.0125], [1, 0, 0], [0, 0, -1])[None]]
)


def _body_error(T_true, T_est):
    return se3.log(se3.inverse(T_true) @ T_est)


def _slip(observations, k, xi):
    obs = list(observations)
    obs[k] = dataclasses.replace(obs[k], T_ref_grasp=obs[k].T_ref_grasp @ se3.exp(xi))
    return obs


def _noise_free_copy(trial):
    """The trial's observations with the pinned noise removed (free coordinates kept)."""
    out = []
    for o in trial.observations:
        T_contact = trial.T_ref_object_true @ o.T_object_grasp
        xi = se3.log(se3.inverse(T_contact) @ o.T_ref_grasp)
        xi[list(PINNED)] = 0.0
        out.append(dataclasses.replace(o, T_ref_grasp=T_contact @ se3.exp(xi)))
    return out


@pytest.mark.parametrize("method", ["gtsam", "casadi"])
@pytest.mark.parametrize("obj", ["l_bar", "diamond_l"])
def test_noise_free_recovers_truth_from_closed_form_and_far_start(method, obj):
    rng = np.random.default_rng(3)
    for _ in range(4):
        placed = se3.exp(np.r_[rng.normal(size=3), rng.normal(size=3) * 0.3])
        trial = simulate_grasps(paper_grasps(obj), rng, T_ref_object_placed=placed,
                                config=NOISE_FREE)
        axis = rng.normal(size=3)
        direction = rng.normal(size=3)
        offset = np.r_[math.radians(20) * axis / np.linalg.norm(axis),
                       0.05 * direction / np.linalg.norm(direction)]
        for initial in (None, trial.T_ref_object_true @ se3.exp(offset)):
            est = estimate(trial.observations, method=method, initial=initial)
            err = _body_error(trial.T_ref_object_true, est.T_ref_object)
            assert np.abs(err[:3]).max() < 1e-8
            assert np.abs(err[3:]).max() < 1e-8
            assert est.covariance.shape == (6, 6)
            assert est.info["diagnostics"].iterations >= 1


def test_monte_carlo_efficiency_consistency_and_backend_agreement():
    """500 noisy trials, 3 grasps: both optimised methods reach the CRLB and agree to 1e-6."""
    rng = np.random.default_rng(2024)
    grasps = paper_grasps("l_bar")
    placed = se3.make_pose(np.eye(3), [0.4, 0.0, 0.02])
    n_trials = 500
    errors = {"gtsam": [], "casadi": []}
    nees = {"gtsam": [], "casadi": []}
    crlb_diag, whitened = [], {"gtsam": [], "casadi": []}
    for _ in range(n_trials):
        trial = simulate_grasps(grasps, rng, T_ref_object_placed=placed)
        _, J = stacked_jacobian(trial.T_ref_object_true, _noise_free_copy(trial))
        F = J.T @ J
        crlb_diag.append(np.diag(np.linalg.inv(F)))
        ests = {m: estimate(trial.observations, method=m) for m in ("gtsam", "casadi")}
        for m, est in ests.items():
            d = _body_error(trial.T_ref_object_true, est.T_ref_object)
            errors[m].append(d)
            nees[m].append(d @ np.linalg.solve(est.covariance, d))
            whitened[m].append(d @ F @ d)
        gap = _body_error(ests["gtsam"].T_ref_object, ests["casadi"].T_ref_object)
        assert np.abs(gap).max() < 1e-6
        np.testing.assert_allclose(ests["casadi"].covariance, ests["gtsam"].covariance,
                                   rtol=1e-6, atol=1e-6 * np.abs(ests["gtsam"].covariance).max())
    crlb = np.mean(crlb_diag, axis=0)
    for m in ("gtsam", "casadi"):
        e = np.array(errors[m])
        per_component = np.sqrt(np.mean(e**2, axis=0) / crlb)
        # Fisher-weighted trace: E[d^T F d] = 6 for an efficient estimator.
        trace_ratio = math.sqrt(np.mean(whitened[m]) / 6.0)
        assert trace_ratio <= 1.05, (m, trace_ratio)
        # Per component the Monte Carlo error of 500 trials is ~3 %: allow 3 sigma.
        assert np.all(per_component <= 1.10), (m, per_component)
        assert 5.5 <= np.mean(nees[m]) <= 6.5, (m, np.mean(nees[m]))


def test_marginal_covariance_is_inverse_information_at_the_estimate():
    trial = simulate_grasps(L_BAR_4, np.random.default_rng(4))
    est = estimate(trial.observations, method="gtsam")
    _, J = stacked_jacobian(est.T_ref_object, trial.observations)
    np.testing.assert_allclose(est.covariance, np.linalg.inv(J.T @ J), rtol=1e-8,
                               atol=1e-10 * np.abs(est.covariance).max())


@pytest.mark.parametrize("n_extra", [1, 3])
def test_more_than_three_grasps_and_agreement_with_casadi(n_extra):
    rng = np.random.default_rng(5)
    extra = [jaw_frame([0.0, -0.02 * (k + 2), 0.0125], [1, 0, 1 + k], [0, 1, 0])
             for k in range(n_extra)]
    grasps = np.concatenate([paper_grasps("diamond_l"), np.array(extra)])
    trial = simulate_grasps(grasps, rng)
    g = estimate(trial.observations, method="gtsam")
    c = estimate(trial.observations, method="casadi")
    assert g.residuals.shape == (3 + n_extra, 3)
    assert g.info["diagnostics"].total_dof == 3 * (3 + n_extra) - 6
    assert np.abs(_body_error(g.T_ref_object, c.T_ref_object)).max() < 1e-9
    err = _body_error(trial.T_ref_object_true, g.T_ref_object)
    assert np.all(np.abs(err) < 5 * np.sqrt(np.diag(g.covariance)))


def test_prior_makes_a_coplanar_set_observable():
    rng = np.random.default_rng(6)
    G = paper_grasps("l_bar")
    coplanar = np.array([G[0], G[1], jaw_frame([0.0, -0.05, 0.0125], [1, 0, 1], [0, 1, 0])])
    trial = simulate_grasps(coplanar, rng)
    with pytest.raises(UnobservableError, match="translation along object y") as info:
        estimate(trial.observations, method="gtsam")
    np.testing.assert_allclose(np.abs(info.value.directions[:, 0]), [0, 0, 0, 0, 1, 0],
                               atol=1e-9)
    sigma_prior = np.r_[[0.05] * 3, [0.01] * 3]
    prior = (trial.T_ref_object_assumed, np.diag(sigma_prior**2))
    for method in ("gtsam", "casadi"):
        est = estimate(trial.observations, method=method, prior=prior)
        sigma = np.sqrt(np.diag(est.covariance))
        # Object y is known only through the prior; the rest through the grasps.
        assert sigma[4] == pytest.approx(sigma_prior[4], rel=0.05)
        assert np.all(sigma[[0, 1, 2, 3, 5]] < 0.1 * sigma_prior[[0, 1, 2, 3, 5]])
        assert est.info["diagnostics"].rank == 6


def test_two_grasps_need_a_prior():
    rng = np.random.default_rng(7)
    trial = simulate_grasps(paper_grasps("l_bar")[:2], rng)
    with pytest.raises(DegenerateGraspsError, match="2 grasp"):
        estimate(trial.observations, method="gtsam")
    prior = (trial.T_ref_object_assumed, np.diag([0.05] * 3 + [0.01] * 3) ** 2)
    est = estimate(trial.observations, method="gtsam", prior=prior)
    assert est.covariance[4, 4] == pytest.approx(0.01**2, rel=0.05)


def test_bad_input_raises_named_errors():
    trial = simulate_grasps(paper_grasps("l_bar"), np.random.default_rng(8))
    obs = trial.observations
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(InvalidPoseError, match="initial"):
        estimate(obs, method="gtsam", initial=bad)
    with pytest.raises(InvalidPoseError, match="initial"):
        estimate(obs, method="gtsam", initial=np.eye(3))
    with pytest.raises(UnknownRobustKernelError, match="'welsch'"):
        estimate(obs, method="gtsam", robust="welsch")
    with pytest.raises(InvalidPriorError, match="positive definite"):
        estimate(obs, method="gtsam", prior=(np.eye(4), -np.eye(6)))
    with pytest.raises(InvalidPriorError, match="pair"):
        estimate(obs, method="gtsam", prior=np.eye(4))
    with pytest.raises(ValueError, match="robust_threshold"):
        estimate(obs, method="gtsam", robust="huber", robust_threshold=-1.0)


def test_gnc_rejects_a_slipped_grasp_and_matches_the_fit_without_it():
    rng = np.random.default_rng(9)
    trial = simulate_grasps(L_BAR_4, rng)
    slipped = _slip(trial.observations, 0, np.r_[math.radians(3.0), 0, 0, 0, 0, 0])
    est = estimate(slipped, method="gtsam", robust="gnc")
    np.testing.assert_array_equal(est.info["weights"], [0, 1, 1, 1])
    assert est.info["rejected"] == (0,)
    without = estimate(slipped[1:], method="gtsam")
    assert np.abs(_body_error(without.T_ref_object, est.T_ref_object)).max() < 1e-9
    np.testing.assert_allclose(est.covariance, without.covariance,
                               atol=1e-9 * np.abs(without.covariance).max())
    clean = estimate(trial.observations, method="gtsam", robust="gnc")
    np.testing.assert_array_equal(clean.info["weights"], [1, 1, 1, 1])


@pytest.mark.parametrize("kernel", ["huber", "cauchy", "tukey"])
def test_m_estimators_reduce_the_damage_of_a_slip(kernel):
    rng = np.random.default_rng(10)
    trial = simulate_grasps(L_BAR_4, rng)
    slipped = _slip(trial.observations, 0, np.r_[math.radians(3.0), 0, 0, 0, 0, 0])
    plain = estimate(slipped, method="gtsam")
    robust = estimate(slipped, method="gtsam", robust=kernel)
    assert robust.info["robust"] == kernel
    e_plain = np.linalg.norm(_body_error(trial.T_ref_object_true, plain.T_ref_object)[:3])
    e_robust = np.linalg.norm(_body_error(trial.T_ref_object_true, robust.T_ref_object)[:3])
    assert e_robust < 0.5 * e_plain


def test_registered_and_in_the_demo(capsys):
    from sim import demo

    assert METHODS["gtsam"] is estimator.estimate_gtsam
    assert METHODS["casadi"] is estimator.estimate_casadi
    assert demo.main(["--seed", "1"]) == 0
    out = capsys.readouterr().out
    assert "gtsam" in out and "casadi" in out


@pytest.mark.parametrize("case", ["plain", "prior", "weights"])
def test_covariance_from_the_shared_linearisation_is_gtsams_marginal(case):
    import gtsam

    from estimator.gtsam_backend import _KEY, _graph, _linearised
    from estimator.problem import PosePrior

    rng = np.random.default_rng(17)
    for _ in range(5):
        trial = simulate_grasps(L_BAR_4, rng)
        obs = list(trial.observations)
        prior = PosePrior(trial.T_ref_object_true, np.diag([1e-4] * 3 + [1e-6] * 3)) \
            if case == "prior" else None
        weights = np.array([0.0, 0.3, 1.0, 0.8]) if case == "weights" else None
        T = estimate(obs, method="gtsam").T_ref_object
        graph = _graph(obs, prior, weights)
        values = gtsam.Values()
        values.insert(_KEY, gtsam.Pose3(T))
        r_all, J_all = stacked_jacobian(T, obs, prior)
        linear = _linearised(graph, values, len(obs), weights, r_all, J_all)
        # The graph's factors compose Pose3s in C++, the shortcut uses the numpy residual: the
        # same expression, equal to rounding (1e-13 relative).
        marginal = gtsam.Marginals(graph, values).marginalCovariance(_KEY)
        np.testing.assert_allclose(
            gtsam.Marginals(linear, values).marginalCovariance(_KEY), marginal,
            rtol=1e-11, atol=1e-12 * np.abs(marginal).max(),
        )


@pytest.mark.parametrize("seed", range(3))
def test_gnc_that_rejects_too_many_grasps_says_so(seed):
    # A threshold far below the noise: GNC gives weight 0 to every grasp it can, and the error
    # must say that the kernel dropped them, not only that the pose is unobservable.
    obs = simulate_grasps(L_BAR_4, np.random.default_rng(seed)).observations
    with pytest.raises(estimator.UnobservableError, match=r"robust='gnc' .* gives weight 0 to "
                       r"grasps \[[0-9, ]+\] .*the rest cannot pin the pose") as info:
        estimator.estimate(obs, method="gtsam", robust="gnc", robust_threshold=1e-3)
    assert "-0." not in str(info.value)
    assert info.value.directions.shape[0] == 6
