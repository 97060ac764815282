"""Handover chaining and the regrasp log format: round trips and named errors."""

import json

import numpy as np
import pytest
from conftest import random_pose

import estimator
from estimator import se3
from estimator.chaining import MeasuredGrasp, chain_handovers
from estimator.errors import LogFormatError
from estimator.logfile import dump_log, dumps_log, load_log, loads_log
from planning.paper_grasps import paper_grasps
from sim.kinematic import simulate_grasps


def _carried_log(rng):
    """A trial in the reference frame, re-expressed as a two-arm robot logs it while carrying."""
    trial = simulate_grasps(paper_grasps("l_bar"), rng, T_ref_object_placed=random_pose(rng))
    bases = {"a": random_pose(rng), "b": random_pose(rng)}
    motion = np.eye(4)  # world motion of the object since grasp 1
    measured = []
    for k, o in enumerate(trial.observations):
        arm = "ab"[k % 2]
        holder = None
        if k > 0:
            motion = random_pose(rng) @ motion  # the holding hand carries the object
            prev_arm = "ab"[(k - 1) % 2]
            holder = se3.inverse(bases[prev_arm]) @ motion @ trial.observations[k - 1].T_ref_grasp
        measured.append(MeasuredGrasp(
            T_object_grasp=o.T_object_grasp, arm=arm,
            T_base_grasp=se3.inverse(bases[arm]) @ motion @ o.T_ref_grasp,
            T_base_holder=holder,
        ))
    return trial, bases, measured


def test_chaining_undoes_the_carrying(rng):
    for _ in range(10):
        trial, bases, measured = _carried_log(rng)
        obs = chain_handovers(measured, bases)
        for a, b in zip(obs, trial.observations, strict=True):
            np.testing.assert_allclose(a.T_ref_grasp, b.T_ref_grasp, atol=1e-12)
        # ... and the derived commanded poses are those the robot used.
        for a, b in zip(estimator.commanded_poses(obs)[1:], trial.T_ref_grasp_commanded[1:],
                        strict=True):
            np.testing.assert_allclose(a, b, atol=1e-12)


def test_chaining_needs_the_holder_pose(rng):
    _, bases, measured = _carried_log(rng)
    broken = [measured[0],
              MeasuredGrasp(measured[1].T_object_grasp, "b", measured[1].T_base_grasp)]
    with pytest.raises(estimator.InvalidObservationError, match=r"grasps\[1\].T_base_holder"):
        chain_handovers(broken, bases)
    with pytest.raises(estimator.InvalidObservationError, match="arm 'b' has no base pose"):
        chain_handovers(measured, {"a": bases["a"]})


def test_reference_frame_log_round_trips_exactly(rng, tmp_path):
    trial = simulate_grasps(paper_grasps("diamond_l"), rng, T_ref_object_placed=random_pose(rng))
    path = tmp_path / "log.json"
    dump_log(path, trial.observations, T_ref_object_true=trial.T_ref_object_true,
             metadata={"object": "diamond_l"})
    log = load_log(path)
    for a, b in zip(log.observations, trial.observations, strict=True):
        np.testing.assert_array_equal(a.T_ref_grasp, b.T_ref_grasp)
        np.testing.assert_array_equal(a.T_ref_grasp_commanded, b.T_ref_grasp_commanded)
        assert (a.arm, a.sigma_translation, a.sigma_rotation) == (
            b.arm, b.sigma_translation, b.sigma_rotation)
    np.testing.assert_array_equal(log.T_ref_object_true, trial.T_ref_object_true)
    assert log.metadata == {"object": "diamond_l"}
    a = estimator.estimate(log.observations).T_ref_object
    np.testing.assert_array_equal(a, estimator.estimate(trial.observations).T_ref_object)


def test_arm_base_log_is_chained_on_load(rng):
    trial, bases, measured = _carried_log(rng)
    doc = {
        "format": "bimanual-regrasp-log", "version": 1, "frame": "arm_base",
        "arms": {n: {"T_world_base": T.tolist()} for n, T in bases.items()},
        "grasps": [
            {"arm": g.arm, "T_object_grasp": g.T_object_grasp.tolist(),
             "T_base_grasp": g.T_base_grasp.tolist(),
             **({} if g.T_base_holder is None else {"T_base_holder": g.T_base_holder.tolist()})}
            for g in measured
        ],
    }
    log = loads_log(json.dumps(doc, indent=1))
    for a, b in zip(log.observations, trial.observations, strict=True):
        np.testing.assert_allclose(a.T_ref_grasp, b.T_ref_grasp, atol=1e-12)


def _good_text(rng):
    trial = simulate_grasps(paper_grasps("l_bar"), rng)
    return dumps_log(trial.observations)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda d: d.pop("version"), "unsupported version None"),
        (lambda d: d.update(version=2), "unsupported version 2"),
        (lambda d: d.update(format="csv"), "field 'format' must be"),
        (lambda d: d.update(frame="world"), "field 'frame' must be 'ref' or 'arm_base'"),
        (lambda d: d.update(grasps=[]), "'grasps' must be a non-empty list"),
        (lambda d: d["grasps"][1].pop("T_ref_grasp"),
         r"grasps\[1\] \(line \d+\): missing field 'T_ref_grasp'"),
        (lambda d: d["grasps"][2].update(T_object_grasp=[[1, 2], [3, 4]]),
         r"grasps\[2\] \(line \d+\): field 'T_object_grasp'.*shape \(4, 4\)"),
        (lambda d: d["grasps"][0].update(T_ref_grasp="eye"), "must be a 4x4 array of numbers"),
        (lambda d: d["grasps"][0]["T_ref_grasp"][0].__setitem__(0, 2.0), "not orthonormal"),
        (lambda d: d["grasps"][0].update(sigma_rotation=-1), "'sigma_rotation' must be a positive"),
        (lambda d: d["grasps"][0].update(arm=3), "'arm' must be a string"),
    ],
)
def test_malformed_logs_name_the_field_and_line(rng, edit, match):
    doc = json.loads(_good_text(rng))
    edit(doc)
    with pytest.raises(LogFormatError, match=match):
        loads_log(json.dumps(doc, indent=1))


def test_broken_json_gives_the_line():
    with pytest.raises(LogFormatError, match=r"not valid JSON.*line 3"):
        loads_log('{\n "format": "bimanual-regrasp-log",\n "version": ,\n}')


def test_line_numbers_are_right(rng):
    doc = json.loads(_good_text(rng))
    del doc["grasps"][2]["T_ref_grasp"]
    text = json.dumps(doc, indent=1)
    # With indent=1 each grasp object opens on a line of its own, indented by two spaces.
    opening = [i + 1 for i, line in enumerate(text.splitlines()) if line == "  {"]
    with pytest.raises(LogFormatError, match=rf"grasps\[2\] \(line {opening[2]}\)"):
        loads_log(text)
