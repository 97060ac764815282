"""Issue 11, class 1: outliers the grasps cannot identify are reported as such, never trusted."""

import math

import numpy as np
import pytest

import estimator
from estimator import se3
from estimator.errors import UnattributableOutlierError
from estimator.reliability import LAMBDA0, geometry_reliability
from sim.studies.outlier_study import grasp_set, outlier_trial

RNG_SEED = 20261215


def _observations(n, rng, *, bad=None, shift=0.0, tilt=0.0, noise=True):
    T_true = se3.exp(np.r_[rng.normal(scale=0.5, size=3), rng.normal(scale=0.2, size=3)])
    obs = []
    for k, T in enumerate(grasp_set(n)):
        xi = np.zeros(6)
        if noise:
            xi[[0, 2]] = rng.normal(scale=math.radians(0.1), size=2)
            xi[4] = rng.normal(scale=2e-4)
        if k == bad:
            xi[4] += shift
            xi[0] += tilt
        obs.append(estimator.GraspObservation(T, T_true @ T @ se3.exp(xi)))
    return T_true, obs


@pytest.mark.parametrize("n", [3, 4, 5, 6])
def test_redundancy_numbers_sum_to_the_redundancy_and_mdb_has_noncentrality_lambda0(n):
    _, obs = _observations(n, np.random.default_rng(RNG_SEED), noise=False)
    J0 = estimator.observability.information_jacobian(obs)
    sig = np.array([[o.sigma_rotation, o.sigma_rotation, o.sigma_translation] for o in obs])
    red, mdb, ext, sep = geometry_reliability(J0, sig, n)
    assert red.sum() == pytest.approx(3 * n - 6, abs=1e-9)
    if n == 3:
        np.testing.assert_array_equal(mdb[:, 2], np.inf)  # offsets are not checked at all
    # Brute force: a bias of one MDB on component i gives residual Q e_i b; its w-test
    # non-centrality (Q e_i b)_i^2 / Q_ii equals lambda0.
    Q = np.eye(3 * n) - J0 @ np.linalg.pinv(J0)
    for i in np.flatnonzero(red.reshape(-1) > 1e-6):
        b = mdb.reshape(-1)[i] / sig.reshape(-1)[i]
        assert (Q[i, i] * b) ** 2 / Q[i, i] == pytest.approx(LAMBDA0, rel=1e-9)
        # External reliability: the pose shift (information norm) of that bias.
        shift = np.linalg.pinv(J0) @ (np.eye(3 * n)[i] * b)
        assert math.sqrt(shift @ J0.T @ J0 @ shift) == pytest.approx(ext.reshape(-1)[i])
    assert np.all((sep >= 0) & (sep <= 1))


def test_four_grasps_offsets_are_inseparable_six_are_separable():
    for n, expect in ((4, True), (6, False)):
        _, obs = _observations(n, np.random.default_rng(RNG_SEED), noise=False)
        J0 = estimator.observability.information_jacobian(obs)
        sig = np.array([[o.sigma_rotation, o.sigma_rotation, o.sigma_translation] for o in obs])
        sep = geometry_reliability(J0, sig, n)[3]
        off = sep[~np.eye(n, dtype=bool)]
        assert (off.min() > 0.999) == expect, (n, sep)


def test_three_clean_grasps_are_unchecked_and_more_are_consistent():
    for n, state in ((3, "unchecked"), (4, "consistent"), (6, "consistent")):
        _, obs = _observations(n, np.random.default_rng(RNG_SEED + n))
        d = estimator.estimate(obs, method="gtsam").diagnostics
        assert d.state == state, (n, d.reliability.message)
    three = _observations(3, np.random.default_rng(1))[1]
    message = estimator.estimate(three, method="gtsam").diagnostics.reliability.message
    assert "nothing checks v_y of grasp 0" in message


@pytest.mark.parametrize("robust", [None, "huber", "cauchy", "tukey", "gnc"])
def test_four_grasps_with_a_5cm_offset_outlier_are_never_trusted(robust):
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(3):
        _, obs = _observations(4, rng, bad=int(rng.integers(4)), shift=0.05)
        try:
            est = estimator.estimate(obs, method="gtsam", robust=robust)
        except estimator.EstimatorError:
            continue  # a named error is honest too
        d = est.diagnostics
        assert d.state in ("unattributable", "rejected_unattributable"), d.reliability.message
        assert "cannot be told from" in d.reliability.message
        assert "add a grasp on an axis like" in d.reliability.message
        with pytest.raises(UnattributableOutlierError, match="cannot be told"):
            d.require_trusted()


def test_six_grasps_with_a_5cm_offset_outlier_gnc_identifies_it():
    rng = np.random.default_rng(RNG_SEED)
    identified = 0
    for _ in range(5):
        bad = int(rng.integers(6))
        T_true, obs = _observations(6, rng, bad=bad, shift=0.05)
        est = estimator.estimate(obs, method="gtsam", robust="gnc")
        d = est.diagnostics
        if d.state != "rejected_identified":  # GNC also rejected a good grasp: said so
            assert not d.reliability.trusted, d.reliability.message
            continue
        identified += 1
        assert d.reliability.suspects == (bad,) and d.rejected == (bad,)
        d.require_trusted()
        err = se3.log(se3.inverse(T_true) @ est.T_ref_object)
        assert err @ np.linalg.solve(est.covariance, err) < 33.1
        # Least squares sees the same inconsistency and names the same grasp.
        assert estimator.estimate(obs, method="gtsam").diagnostics.state == "identified"
    assert identified >= 3


def test_a_tilt_outlier_is_identified_with_four_grasps():
    rng = np.random.default_rng(RNG_SEED)
    _, obs = _observations(4, rng, bad=2, tilt=math.radians(10))
    d = estimator.estimate(obs, method="gtsam").diagnostics
    assert d.state == "identified" and d.reliability.suspects == (2,)
    assert estimator.estimate(obs, method="gtsam", robust="gnc").diagnostics.state == \
        "rejected_identified"


def test_outlier_study_small_has_no_confident_wrong_answer():
    """The study of benchmarks/bench_outliers.py in small: 4 and 6 grasps, 2 sizes of each kind."""
    rng = np.random.default_rng(RNG_SEED)
    outcomes = {}
    for n in (4, 6):
        for kind, size in (("translation", 2e-3), ("translation", 0.05),
                           ("rotation", math.radians(10))):
            for _ in range(2):
                for trial in outlier_trial(n, kind, size, rng,
                                           configurations=(("ls", None), ("gnc", "gnc"))):
                    outcomes.setdefault(trial.outcome, []).append((n, kind, size, trial))
    assert "confident wrong" not in outcomes, outcomes.get("confident wrong")
    assert len(outcomes["correct"]) >= 6
