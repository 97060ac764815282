"""The printed tables say what their columns are and how much of a number is sampling noise."""

from dataclasses import replace

import numpy as np
import pytest

from sim.studies.experiments import MonteCarloConfig, format_table, run_monte_carlo
from sim.studies.report import sampling_ranges


def test_sampling_ranges_cover_95_percent_of_efficient_runs():
    # An estimator at the bound with isotropic errors: RMSE^2 / CRLB^2 is chi2(3n) / 3n and
    # the mean NEES of n consistent trials is chi2(6n) / n.
    rng = np.random.default_rng(2024)
    n, reps = 40, 4000
    (r_lo, r_hi), (n_lo, n_hi) = sampling_ranges(n)
    ratio = np.sqrt((rng.standard_normal((reps, n, 3)) ** 2).sum(axis=(1, 2)) / (3 * n))
    nees = (rng.standard_normal((reps, n, 6)) ** 2).sum(axis=2).mean(axis=1)
    for values, lo, hi in ((ratio, r_lo, r_hi), (nees, n_lo, n_hi)):
        inside = np.mean((values >= lo) & (values <= hi))
        assert 0.935 < inside < 0.965
    assert r_lo < 1.0 < r_hi and n_lo < 6.0 < n_hi
    # More trials, a narrower range.
    (wide_lo, wide_hi), _ = sampling_ranges(10)
    assert wide_lo < r_lo and wide_hi > r_hi


def test_table_names_rmse_and_marks_methods_without_covariance():
    res = run_monte_carlo("l_bar", replace(MonteCarloConfig(n_trials=20, chunk_size=10, seed=5),
                                           methods=("exact", "gtsam")))
    lines = format_table(res).splitlines()
    head = next(line for line in lines if line.startswith("method"))
    assert "RMSE mm" in head and "RMSE deg" in head and "pos mm" not in head
    exact = next(line for line in lines if line.startswith("exact"))
    gtsam = next(line for line in lines if line.startswith("gtsam"))
    assert "nan" not in exact and " - " in exact
    assert "nan" not in gtsam
    assert lines[-1].startswith("sampling noise at 20 trials (95 %")


def test_chi2_ppf_is_scipys_quantile():
    from scipy.stats import chi2

    from estimator.stats import chi2_ppf, chi2_sf

    for q, k in [(0.025, 30000), (0.975, 60000), (0.5, 6), (0.99, 3), (1e-6, 1)]:
        assert chi2_ppf(q, k) == pytest.approx(chi2.ppf(q, k), rel=1e-12)
        assert chi2_sf(k, chi2_ppf(q, k)) == pytest.approx(1.0 - q, rel=1e-9)
