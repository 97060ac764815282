"""The bad-input table of issue 11, per public entry point.

Draws cases from the fuzz strategies of ``tests/fuzz_estimator_cases.py`` and
``tests/fuzz_input_cases.py`` (random seeds, not the derandomised ones of the test suite) and
counts, per entry point, how many gave a correct result, a named error, a wrong result without
a warning (must be 0) and a crash, i.e. an exception that is not the package's named error, or
for the CLI a traceback, an exit code other than 0/2 or a message of more than one line (must
be 0). Crashes and wrong results are printed. No episode is simulated: the ``run_episode`` row
checks the configuration paths only, the CLI rows argument parsing and checking.

Run: ``python benchmarks/fuzz_table.py [--examples 1000]`` (from the repository root).
"""

from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from fuzz_estimator_cases import (
    ARM_BIAS_OPTIONS,
    HANDOVER_BIAS_OPTIONS,
    calibration_classifier,
    calibration_values,
    classify_estimate,
    classify_handover,
    classify_observation,
    estimate_cases,
    handover_cases,
    observation_cases,
)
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
from hypothesis import strategies as st


def count(strategy, classify, examples: int) -> tuple[collections.Counter, list[str]]:
    counts: collections.Counter = collections.Counter()
    bad: list[str] = []

    @settings(max_examples=examples, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(strategy)
    def run(case):
        outcome, detail = classify(case)
        counts[outcome] += 1
        if outcome in ("wrong", "crash"):
            bad.append(f"{outcome}: {detail}")

    run()
    return counts, bad


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--examples", type=int, default=1000)
    args = parser.parse_args()
    k = args.examples
    rows = [
        ("estimate (4 methods, any option)", estimate_cases(), classify_estimate, k),
        ("GraspObservation", observation_cases(), classify_observation, k),
        ("estimate_handover", handover_cases(), classify_handover, max(k // 5, 1)),
        ("calibrate_arm_bias (any option)",
         st.tuples(st.sampled_from(ARM_BIAS_OPTIONS), calibration_values),
         calibration_classifier(False), max(k // 5, 1)),
        ("calibrate_handover_bias (any option)",
         st.tuples(st.sampled_from(HANDOVER_BIAS_OPTIONS), calibration_values),
         calibration_classifier(True), max(k // 10, 1)),
        ("load_mesh (known defects)", mesh_cases(), classify_mesh, k),
        ("plan_grasps (any argument)", grasp_cases(), classify_grasps, max(k // 4, 1)),
        ("run_episode config (validation)", episode_config_cases(), classify_episode_config, k),
        ("regrasp CLI (every subcommand)", cli_cases(), classify_cli, k),
    ]
    print(f"{'entry point':<38} {'tried':>6} {'named':>6} {'correct':>8} {'wrong':>6} "
          f"{'crash':>6}")
    problems = []
    for label, strategy, classify, n in rows:
        c, bad = count(strategy, classify, n)
        tried = sum(c.values())
        print(f"{label:<38} {tried:>6} {c['named']:>6} {c['correct']:>8} {c['wrong']:>6} "
              f"{c['crash']:>6}")
        problems += [f"{label}: {b}" for b in bad]
    for p in problems:
        print(p)


if __name__ == "__main__":
    main()
