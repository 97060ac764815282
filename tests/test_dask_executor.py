"""A Monte Carlo sweep on a local Dask cluster gives the local numbers to the last digit."""

import dataclasses

import numpy as np
import pytest

from sim.studies.experiments import MonteCarloConfig, run_monte_carlo, sweep_noise

distributed = pytest.importorskip("distributed")


def _numbers(result):
    # Run times are the only thing allowed to differ between executors.
    return [
        {k: v for k, v in dataclasses.asdict(s).items() if k != "runtime_median"}
        for s in result.stats
    ]


def test_dask_sweep_equals_local_sweep():
    config = MonteCarloConfig(n_trials=12, chunk_size=4, seed=11)
    local = sweep_noise("diamond_l", scales=(0.0, 1.0), config=config)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        remote = sweep_noise("diamond_l", scales=(0.0, 1.0), config=config,
                             executor=client.get_executor())
        single = run_monte_carlo("l_bar", config, executor=client.get_executor())
    for a, b in zip(local.results, remote.results, strict=True):
        np.testing.assert_equal(_numbers(a), _numbers(b))  # exact, NaN == NaN
    np.testing.assert_equal(_numbers(single), _numbers(run_monte_carlo("l_bar", config)))
