"""The Monte Carlo harness: accuracy against the Cramér–Rao bound, sweeps, executors."""

from __future__ import annotations

import concurrent.futures
import math
import multiprocessing
from dataclasses import replace

import numpy as np
import pytest

from estimator.geometry import axis_angle_deg
from sim.studies.experiments import (
    MonteCarloConfig,
    format_sweep,
    format_table,
    run_comparison,
    run_monte_carlo,
    sweep_noise,
    sweep_slip,
    synthetic_grasps,
)

SMALL = MonteCarloConfig(n_trials=50, chunk_size=10, seed=3)


def test_exact_is_efficient_and_paper_is_biased_on_the_diamond():
    res = run_monte_carlo("diamond_l", replace(SMALL, methods=("paper", "exact")))
    exact, paper = res["exact"], res["paper"]
    assert exact.n_ok == 50 and exact.n_failed == 0
    for ratio in (exact.ratio_position, exact.ratio_rotation):
        assert math.isfinite(ratio) and 0.9 < ratio < 1.3
    # The printed eq. (17) on the 75 deg diamond: well above the bound.
    assert paper.ratio_position > 1.2 * exact.ratio_position
    assert math.isnan(exact.nees_mean) and exact.runtime_median > 0
    assert "exact" in format_table(res)


def test_noise_free_point_is_exact_and_nees_is_consistent():
    sweep = sweep_noise("l_bar", scales=(0.0, 1.0), config=replace(
        SMALL, n_trials=20, methods=("exact", "gtsam")))
    free, noisy = sweep.results
    assert free["exact"].rmse_position < 1e-9 and free["exact"].rmse_rotation < 1e-9
    assert free["exact"].crlb_position == 0.0 and math.isnan(free["exact"].ratio_position)
    assert 3.0 < noisy["gtsam"].nees_mean < 9.0
    assert "noise scale" in format_sweep(sweep)


def test_synthetic_grasps_have_the_requested_axis_angle():
    g = synthetic_grasps(35.0, fourth=True)
    assert g.shape == (4, 4, 4)
    assert axis_angle_deg(g[1, :3, 1], g[2, :3, 1]) == pytest.approx(35.0)
    assert axis_angle_deg(g[0, :3, 1], g[1, :3, 1]) == pytest.approx(90.0)
    with pytest.raises(ValueError, match="alpha_deg"):
        synthetic_grasps(0.0)


def test_slip_detection_needs_a_big_slip_and_a_fourth_grasp_identifies_it():
    sweep = sweep_slip((0.0, 4.0), config=replace(SMALL, n_trials=20, methods=("exact",)))
    rates = {(var, v): r["exact"] for var, v, r in
             zip(sweep.variant, sweep.values, sweep.results, strict=True)}
    assert rates[("3 grasps", 0.0)].detection_rate <= 0.1
    assert rates[("3 grasps", 4.0)].detection_rate == 1.0
    assert rates[("4 grasps", 4.0)].identification_rate >= 0.9


def test_same_numbers_in_process_and_on_a_spawn_pool():
    cfg = MonteCarloConfig(n_trials=12, chunk_size=4, seed=11, methods=("exact", "gtsam"))
    local = run_monte_carlo("diamond_l", cfg)
    with concurrent.futures.ProcessPoolExecutor(
        2, mp_context=multiprocessing.get_context("spawn")
    ) as pool:
        remote = run_monte_carlo("diamond_l", cfg, executor=pool)
    for a, b in zip(local.stats, remote.stats, strict=True):
        for field in ("rmse_position", "rmse_rotation", "crlb_position", "nees_mean", "n_ok"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    other_seed = run_monte_carlo("diamond_l", replace(cfg, seed=12))
    assert other_seed["exact"].rmse_position != local["exact"].rmse_position


def test_run_comparison_writes_table_and_figures(tmp_path):
    report = run_comparison(tmp_path, n_trials=4, sweep_trials=3)
    names = sorted(p.name for p in report.files)
    assert names == ["error_vs_axis_angle.png", "error_vs_noise.png", "nees_vs_noise.png",
                     "slip_detection.png", "table.txt"]
    assert all(p.stat().st_size > 1000 for p in report.files if p.suffix == ".png")
    assert "Comparison on diamond_l" in (tmp_path / "table.txt").read_text()
    assert np.isfinite(report.comparison["exact"].rmse_position)
