import numpy as np
import pytest

from sim.studies.error_study import StudyRun, format_study, summarize


def test_summary_of_honest_gaussian_errors_has_nees_six_and_rmse_at_the_covariance():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(6, 6)) * 1e-4
    P = A @ A.T + 1e-9 * np.eye(6)
    L = np.linalg.cholesky(P)
    runs = []
    for i in range(2000):
        e = L @ rng.normal(size=6)
        runs.append(StudyRun(i, "success", {"m": e}, {"m": P}, {"m": e[3:]},
                             {"m": 1e-9 if i == 0 else 0.5}))
    runs[0].errors["m"] = 100 * runs[0].errors["m"]  # an inconsistent episode, flagged
    runs.append(StudyRun(9999, "dropped"))
    s = summarize(runs)["m"]
    assert s.n == 2000 and s.n_consistent == 1999
    assert s.nees_ci[0] < s.nees_consistent < s.nees_ci[1]
    assert s.nees_mean > 10
    assert s.predicted_position == pytest.approx(np.sqrt(np.trace(P[3:, 3:])))
    assert "dropped" in format_study("t", runs, summarize(runs))
