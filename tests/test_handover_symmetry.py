"""Issue 11, class 2 for per-arm handover logs: readings turned 180 deg about the approach axis.

Every reading of a handover log (grasp readings and holder readings) can be reported turned,
``T @ FLIP``. The truth comes from the estimator's own generative model (``sim.kinematic``):
noise-free trials are recovered exactly with every combination of turned readings.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import estimator
from estimator import FLIP, se3
from estimator.chaining import chain_handovers
from estimator.handover_graph import calibrate_handover_bias, estimate_handover
from estimator.handover_symmetry import resolve_handover_symmetry
from planning.paper_grasps import jaw_frame, paper_grasps
from sim.kinematic import KinematicConfig, simulate_handover_readings

TRIPLET = paper_grasps("l_bar")
QUAD = np.concatenate([TRIPLET, [jaw_frame([0.0, -0.03, 0.0125], [1, 0, 0], [0, 0, -1])]])
BASES = {
    "a": se3.make_pose(np.eye(3), [0.0, 0.3, 0.0]),
    "b": se3.make_pose(Rotation.from_euler("z", 180, degrees=True).as_matrix(), [0.0, -0.3, 0.0]),
}


def _trial(grasps, rng, *, noise=0.0, commanded=True):
    R = Rotation.random(random_state=rng).as_matrix()
    sim = simulate_handover_readings(
        grasps, rng, BASES, T_world_object_placed=se3.make_pose(R, [0.4, 0.0, 0.3]),
        config=KinematicConfig(noise_translation=2e-4 * noise,
                               noise_rotation=math.radians(0.1) * noise),
        reading_sigma_translation=2e-4 * noise, reading_sigma_rotation=math.radians(0.1) * noise)
    log = list(sim.measured)
    if commanded:
        # A command a few degrees and millimetres from where the jaw conformed, in the plan's
        # frame (not turned): what a planner commands.
        log = [dataclasses.replace(g, T_base_grasp_commanded=g.T_base_grasp @ se3.exp(
            np.r_[rng.normal(size=3) * math.radians(3), rng.normal(size=3) * 3e-3]))
            for g in log]
    return log, sim.T_world_base, sim.T_world_objects[0]


def _turn(log, flips):
    """``flips``: for grasp k, (turn T_base_grasp, turn T_base_holder)."""
    out = []
    for g, (fz, fy) in zip(log, flips, strict=True):
        changes = {}
        if fz:
            changes["T_base_grasp"] = g.T_base_grasp @ FLIP
        if fy:
            changes["T_base_holder"] = g.T_base_holder @ FLIP
        out.append(dataclasses.replace(g, **changes))
    return out


def _combinations(n):
    """Every way of turning the 2n - 1 readings of an n-grasp log."""
    for bits in itertools.product((False, True), repeat=2 * n - 1):
        yield [(bits[0], False)] + [(bits[2 * k - 1], bits[2 * k]) for k in range(1, n)]


def _err(T_true, T_est):
    d, a = se3.relative_error(T_true, T_est)
    return d, a


@pytest.mark.parametrize("grasps", [TRIPLET, QUAD], ids=["triplet", "four grasps"])
def test_every_combination_of_turned_readings_is_recovered_exactly(grasps):
    rng = np.random.default_rng(11)
    log, bases, T_true = _trial(grasps, rng)
    for flips in _combinations(len(grasps)):
        turned = _turn(log, flips)
        names = {f"grasps[{k}].T_base_grasp" for k, (fz, _) in enumerate(flips) if fz}
        names |= {f"grasps[{k}].T_base_holder" for k, (_, fy) in enumerate(flips) if fy}
        _, which = resolve_handover_symmetry(turned, bases)
        assert set(which) == names, flips
        est = estimate_handover(turned, bases)
        assert set(est.info["turned_readings"]) == names
        d, a = _err(T_true, est.T_ref_object)
        assert d < 1e-9 and a < 1e-9, (flips, d, a)
        exact = estimator.estimate(chain_handovers(turned, bases), method="exact")
        d, a = _err(T_true, exact.T_ref_object)
        assert d < 1e-9 and a < 1e-9, (flips, d, a)


def _one_frame_per_arm(flips, arms):
    per_arm = {}
    for k, (fz, fy) in enumerate(flips):
        per_arm.setdefault(arms[k], set()).add(fz)
        if k > 0:
            per_arm.setdefault(arms[k - 1], set()).add(fy)
    return all(len(v) == 1 for v in per_arm.values())


@pytest.mark.parametrize(("grasps", "arms"), [(TRIPLET, "aba"), (QUAD, "abab")],
                         ids=["triplet", "four grasps"])
def test_without_commands_each_arm_in_one_frame_is_recovered_and_the_rest_refused_or_unseen(
        grasps, arms):
    """No commanded poses. A wrist that reports all its readings in one frame is recovered
    exactly. Readings of one arm in different frames are refused where the log shows it; where
    it does not, the readings are explained exactly by another assignment (the stated limit:
    the pose is wrong and nothing in the data can show it)."""
    rng = np.random.default_rng(12)
    log, bases, T_true = _trial(grasps, rng, commanded=False)
    counts = {"recovered": 0, "refused": 0, "unseen": 0}
    for flips in _combinations(len(grasps)):
        turned = _turn(log, flips)
        try:
            est = estimate_handover(turned, bases)
        except estimator.InvalidObservationError as exc:
            assert not _one_frame_per_arm(flips, arms), flips
            assert "cannot tell which" in str(exc) and "commanded" in str(exc)
            counts["refused"] += 1
            continue
        d, a = _err(T_true, est.T_ref_object)
        if d < 1e-9 and a < 1e-9:
            counts["recovered"] += 1
            continue
        assert not _one_frame_per_arm(flips, arms), flips
        assert est.info["total_chi2"] < 1e-12  # the data fit exactly: nothing could show it
        counts["unseen"] += 1
    assert counts["recovered"] >= 4 and counts["refused"] > counts["unseen"]


def test_a_first_reading_turned_alone_without_a_command_is_what_the_static_check_misses():
    """Why the per-arm resolution needs the command for grasp 1: nothing else shows it."""
    rng = np.random.default_rng(13)
    log, bases, T_true = _trial(TRIPLET, rng, commanded=False)
    only_first = _turn(log, [(True, False), (False, False), (False, False)])
    chained = chain_handovers(only_first, bases)
    # Every chained grasp agrees with every other: the static-frame resolution sees nothing...
    assert estimator.resolve_symmetry(chained)[1] == ()
    assert _err(T_true, estimator.estimate(chained, method="exact").T_ref_object)[1] > 3.0
    # ...and with the command the reading is turned back.
    log, bases, T_true = _trial(TRIPLET, rng, commanded=True)
    only_first = _turn(log, [(True, False), (False, False), (False, False)])
    assert _err(T_true, estimate_handover(only_first, bases).T_ref_object)[1] < 1e-9


def test_noisy_turned_readings_give_the_estimate_of_the_readings_as_meant():
    rng = np.random.default_rng(14)
    for _ in range(5):
        log, bases, _ = _trial(QUAD, rng, noise=1.0)
        plain = estimate_handover(log, bases)
        flips = [(bool(b), bool(c) and k > 0) for k, (b, c) in
                 enumerate(rng.integers(0, 2, size=(4, 2)))]
        turned = estimate_handover(_turn(log, flips), bases)
        np.testing.assert_allclose(turned.T_ref_object, plain.T_ref_object, atol=1e-12)
        np.testing.assert_allclose(turned.covariance, plain.covariance, rtol=1e-6, atol=1e-18)


def test_the_bias_calibration_resolves_turned_readings_too():
    rng = np.random.default_rng(15)
    trials = [_trial(QUAD, rng)[0] for _ in range(10)]
    plain = calibrate_handover_bias(trials, BASES, arm="b")
    assert plain.observable
    turned = [_turn(t, [(True, False), (False, True), (True, False), (False, False)])
              for t in trials]
    again = calibrate_handover_bias(turned, BASES, arm="b")
    np.testing.assert_allclose(again.T_bias, plain.T_bias, atol=1e-10)


def test_untouched_logs_are_returned_as_they_are():
    log, bases, _ = _trial(TRIPLET, np.random.default_rng(16), noise=1.0)
    resolved, which = resolve_handover_symmetry(log, bases)
    assert which == () and all(a is b for a, b in zip(resolved, log, strict=True))
