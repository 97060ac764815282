"""Fuzz the planning and simulation entry points and the CLI (issue 11): a correct result or
the package's named error, never another exception, never a wrong result without a word.

The cases and the oracle are in ``tests/fuzz_input_cases.py``; ``benchmarks/fuzz_table.py``
counts the outcomes over more cases (the bad-input table). No episode is simulated: a valid
episode configuration is checked through ``EpisodeConfig`` only, and ``main`` runs only on
argument lists that must be refused.
"""

from fuzz_input_cases import (
    classify_cli,
    classify_episode_config,
    classify_grasps,
    classify_mesh,
    cli_cases,
    episode_config_cases,
    grasp_cases,
    mesh_cases,
)
from hypothesis import HealthCheck, given, settings

FAST = settings(max_examples=80, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@FAST
@given(mesh_cases())
def test_load_mesh_of_known_solids_with_known_defects(case):
    outcome, detail = classify_mesh(case)
    assert outcome in ("correct", "named"), detail


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(grasp_cases())
def test_plan_grasps_with_any_mesh_gripper_generator_and_option(case):
    outcome, detail = classify_grasps(case)
    assert outcome in ("correct", "named"), detail


@FAST
@given(episode_config_cases())
def test_run_episode_config_is_refused_before_any_simulation_or_is_valid(case):
    outcome, detail = classify_episode_config(case)
    assert outcome in ("correct", "named"), detail


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(cli_cases())
def test_every_subcommand_exits_0_or_2_with_one_line(argv):
    outcome, detail = classify_cli(argv)
    assert outcome in ("correct", "named"), detail
