import json
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import estimator
from estimator import se3
from planning.paper_grasps import jaw_frame, paper_grasps
from sim.calibration_file import (
    calibrate_log,
    dumps_calibration,
    load_calibration,
    loads_calibration,
)
from sim.cli import main
from sim.errors import CalibrationFileError
from sim.kinematic import KinematicConfig, simulate_handover_readings
from sim.mujoco.arm_base_log import dump_arm_base_log, dumps_arm_base_log

TRIPLET = paper_grasps("l_bar")
#: Arms a, b, a, b. Three grasps never pin a base *translation* (their three offsets have no
#: redundancy, the object position absorbs it); the fourth grasp along grasp 1's axis does.
QUAD = np.concatenate([TRIPLET, [jaw_frame([0.0, -0.03, 0.0125], [1, 0, 0], [0, 0, -1])]])
BASES = {"a": se3.make_pose(np.eye(3), [0.0, 0.3, 0.0]),
         "b": se3.make_pose(Rotation.from_euler("z", 180, degrees=True).as_matrix(),
                            [0.0, -0.3, 0.0])}
AXIS = np.array([0.5, 0.3, 1.0]) / np.linalg.norm([0.5, 0.3, 1.0])
T_BIAS = se3.exp(np.r_[math.radians(0.5) * AXIS, 0.002 * np.array([2.0, -2.0, 1.0]) / 3.0])


ST, SR = 2e-5, math.radians(0.01)


def _trial(seed, grasps=QUAD):
    rng = np.random.default_rng(seed)
    R = Rotation.random(random_state=rng).as_matrix()
    return simulate_handover_readings(
        grasps, rng, BASES, T_world_object_placed=se3.make_pose(R, [0.4, 0.0, 0.3]),
        config=KinematicConfig(noise_translation=ST, noise_rotation=SR),
        reading_sigma_translation=ST, reading_sigma_rotation=SR, bias=("b", T_BIAS))


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("logs")
    paths = []
    for i in range(11):
        t = _trial(300 + i)
        p = d / f"run{i}.json"
        dump_arm_base_log(p, t.measured, t.T_world_base, reading_sigmas=(ST, SR),
                          T_ref_object_true=t.T_world_objects[0])
        paths.append(p)
    return paths


def test_arm_base_log_round_trips_exactly():
    t = _trial(1)
    log = estimator.loads_log(dumps_arm_base_log(t.measured, t.T_world_base,
                                                 reading_sigmas=(1e-5, 2e-5)))
    assert log.reading_sigmas == (1e-5, 2e-5)
    for a, b in zip(log.measured, t.measured, strict=True):
        np.testing.assert_array_equal(a.T_base_grasp, b.T_base_grasp)
        assert a.arm == b.arm
    for a in BASES:
        np.testing.assert_array_equal(log.T_world_base[a], t.T_world_base[a])


def test_calibration_file_round_trips_and_rejects_bad_files():
    trials = [_trial(400 + i) for i in range(6)]
    res = estimator.calibrate_handover_bias([t.measured for t in trials], trials[0].T_world_base,
                                            arm="b", reading_sigma_translation=ST,
                                            reading_sigma_rotation=SR)
    cal = loads_calibration(dumps_calibration(res, trials=6))
    np.testing.assert_array_equal(cal.T_bias, res.T_bias)
    np.testing.assert_array_equal(cal.covariance, res.covariance)
    assert cal.arm == "b" and cal.unobservable == ()
    doc = json.loads(dumps_calibration(res, trials=6))
    for change, match in (({"version": 2}, "version"), ({"format": "x"}, "format"),
                          ({"arm": 3}, "arm"), ({"T_bias": [[1, 0], [0, 1]]}, "T_bias"),
                          ({"T_bias": (2 * np.eye(4)).tolist()}, "T_bias"),
                          # Validated against the shipped JSON Schema: typos, types, values.
                          ({"covarience": doc["covariance"]}, r"unknown field\(s\) 'covarience'"),
                          ({"units": {"length": "mm", "angle": "rad"}}, r"units.length.*'m'"),
                          ({"T_bias": [[True, 0, 0, 0], *np.eye(4)[1:].tolist()]},
                           r"T_bias\[0\]\[0\].*not of type 'number'"),
                          ({"trials": 0}, r"trials.*minimum of 1"),
                          ({"unobservable": "x"}, r"unobservable.*not of type 'array'"),
                          ({"covariance": [[float("nan")] * 6] * 6}, "finite")):
        with pytest.raises(CalibrationFileError, match=match):
            loads_calibration(json.dumps({**doc, **change}))
    with pytest.raises(CalibrationFileError, match="JSON"):
        loads_calibration("{")


def test_calibrate_then_estimate_with_the_calibration_removes_the_bias(logs, tmp_path, capsys):
    cal_path = tmp_path / "cal.json"
    assert main(["calibrate", *map(str, logs[:10]), "--out", str(cal_path)]) == 0
    cal = load_calibration(cal_path)
    err = se3.log(se3.inverse(T_BIAS) @ cal.T_bias)
    assert np.linalg.norm(err[3:]) < 5e-5 and np.linalg.norm(err[:3]) < 5e-5
    capsys.readouterr()
    held_out = str(logs[10])
    assert main(["estimate", held_out, "--method", "handover_graph", "--json"]) == 0
    before = json.loads(capsys.readouterr().out)["estimates"][0]["error"]
    assert main(["estimate", held_out, "--method", "handover_graph", "--json",
                 "--calibration", str(cal_path)]) == 0
    after = json.loads(capsys.readouterr().out)["estimates"][0]["error"]
    # Measured: 8.8 mm / 0.56 deg before, 0.044 mm / 0.046 deg after (the reading noise).
    assert before["position_m"] > 5e-3 and before["rotation_rad"] > 5e-3
    assert after["position_m"] < 1e-4 and after["rotation_rad"] < 1.5e-3


def test_three_grasp_logs_name_the_unobservable_translation(tmp_path, capsys):
    paths = []
    for i in range(4):
        t = _trial(500 + i, TRIPLET)
        paths.append(tmp_path / f"t{i}.json")
        dump_arm_base_log(paths[-1], t.measured, t.T_world_base, reading_sigmas=(ST, SR))
    assert main(["calibrate", *map(str, paths), "--out", str(tmp_path / "c.json")]) == 2
    assert "translation of arm b" in capsys.readouterr().err
    assert main(["calibrate", *map(str, paths), "--out", str(tmp_path / "c.json"),
                 "--allow-unobservable"]) == 0
    assert "NOT PINNED: translation" in capsys.readouterr().out
    assert load_calibration(tmp_path / "c.json").unobservable


def test_calibration_of_a_reference_frame_log_is_a_named_error(tmp_path, capsys):
    t = _trial(2)
    ref = tmp_path / "ref.json"
    estimator.dump_log(ref, estimator.chain_handovers(t.measured, t.T_world_base))
    assert main(["calibrate", str(ref)]) == 2
    assert "arm_base" in capsys.readouterr().err
    res = estimator.calibrate_handover_bias(
        [_trial(5, TRIPLET).measured, _trial(6, TRIPLET).measured], t.T_world_base, arm="b",
        on_unobservable="flag")
    assert any("translation" in u for u in res.unobservable)
    cal = tmp_path / "c.json"
    cal.write_text(dumps_calibration(res, trials=2))
    with pytest.raises(CalibrationFileError, match="reference-frame"):
        calibrate_log(estimator.load_log(ref), load_calibration(cal))


def test_the_schema_names_what_the_writer_writes():
    from sim.calibration_file import calibration_schema

    schema = calibration_schema()
    trials = [_trial(600 + i) for i in range(3)]
    res = estimator.calibrate_handover_bias([t.measured for t in trials], trials[0].T_world_base,
                                            arm="b", on_unobservable="flag")
    doc = json.loads(dumps_calibration(res, trials=3))
    assert set(schema["required"]) <= set(doc) <= set(schema["properties"])
    assert doc["format"] == schema["properties"]["format"]["const"]
    assert doc["version"] == schema["properties"]["version"]["const"]
