"""Log files are read strictly: JSON types, closed field sets, encodings, rounded rotations."""

import json
import warnings

import numpy as np
import pytest

from estimator import se3
from estimator.errors import LogFormatError, LogFormatWarning
from estimator.logfile import dumps_log, load_log, loads_log, log_schema
from planning.paper_grasps import paper_grasps
from sim.kinematic import simulate_grasps


@pytest.fixture(scope="module")
def doc():
    trial = simulate_grasps(paper_grasps("l_bar"), np.random.default_rng(21))
    return json.loads(dumps_log(trial.observations, T_ref_object_true=trial.T_ref_object_true,
                                metadata={"object": "l_bar", "anything": [1, "x"]}))


def _text(doc, edit=None):
    d = json.loads(json.dumps(doc))
    if edit is not None:
        edit(d)
    return json.dumps(d, indent=1)


def test_the_shipped_schema_is_a_valid_draft_2020_12_schema():
    import jsonschema

    schema = log_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema["properties"]["grasps"]["items"]["additionalProperties"] is False


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        # A number written as a string or a boolean is a type error, not a conversion.
        (lambda d: d["grasps"][0]["T_ref_grasp"][0].__setitem__(3, "0.1"),
         r"grasps\[0\]\.T_ref_grasp\[0\]\[3\] \(line \d+\): '0.1' is not of type 'number'"),
        (lambda d: d["grasps"][1]["T_object_grasp"][3].__setitem__(3, True),
         r"grasps\[1\]\.T_object_grasp\[3\]\[3\] \(line \d+\): True is not of type 'number'"),
        (lambda d: d["grasps"][2].update(sigma_translation=True), "'sigma_translation' must be"),
        # A misspelt field would leave the default sigma in force: refused, with the line.
        (lambda d: d["grasps"][1].update(sigma_translaton=1e-3),
         r"grasps\[1\] \(line \d+\): unknown field\(s\) 'sigma_translaton' \(known: .*"
         r"sigma_translation"),
        (lambda d: d.update(grasp=[]), r"log \(line 1\): unknown field\(s\) 'grasp'"),
        (lambda d: d["truth"].update(T_ref_objet=[]), r"truth \(line \d+\): unknown field"),
        (lambda d: d.update(outcome=3), r"outcome .*: 3 is not of type 'string'"),
    ],
)
def test_wrong_types_and_unknown_fields_are_refused(doc, edit, match):
    with pytest.raises(LogFormatError, match=match):
        loads_log(_text(doc, edit))


def test_unknown_fields_only_warn_when_not_strict(doc):
    text = _text(doc, lambda d: d["grasps"][1].update(sigma_translaton=1e-3))
    with pytest.warns(LogFormatWarning, match="sigma_translaton"):
        log = loads_log(text, strict=False)
    assert log.observations[1].sigma_translation == doc["grasps"][1]["sigma_translation"]
    # Type errors stay errors.
    bad = _text(doc, lambda d: d["grasps"][0]["T_ref_grasp"][0].__setitem__(3, "0.1"))
    with pytest.raises(LogFormatError, match="not of type 'number'"):
        loads_log(bad, strict=False)


def test_metadata_is_free_form_and_a_good_log_reads_without_warning(doc):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        log = loads_log(_text(doc))
    assert log.metadata == {"object": "l_bar", "anything": [1, "x"]}
    assert log.outcome is None


def test_outcome_round_trips_and_is_read_from_first_release_metadata(doc):
    trial_obs = loads_log(_text(doc)).observations
    assert loads_log(dumps_log(trial_obs, outcome="SLIPPED")).outcome == "SLIPPED"
    old = _text(doc, lambda d: d["metadata"].update(outcome="DROPPED"))
    assert loads_log(old).outcome == "DROPPED"


def test_byte_order_mark_is_accepted_and_other_encodings_are_named(doc, tmp_path):
    text = _text(doc)
    reference = loads_log(text).observations[0].T_ref_grasp
    path = tmp_path / "bom.json"
    path.write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
    np.testing.assert_array_equal(load_log(path).observations[0].T_ref_grasp, reference)
    np.testing.assert_array_equal(loads_log("\ufeff" + text).observations[0].T_ref_grasp,
                                  reference)
    latin = tmp_path / "latin1.json"
    latin.write_bytes(text.replace('"l_bar"', '"l_bär"').encode("latin-1"))
    with pytest.raises(LogFormatError, match=r"latin1.json: not UTF-8 text \(byte 0xe4 at "):
        load_log(latin)


def test_pathological_json_is_a_named_error():
    with pytest.raises(LogFormatError, match="nested too deeply"):
        loads_log("[" * 100_000 + "]" * 100_000)
    with pytest.raises(LogFormatError, match="not a regrasp log"):
        loads_log('{"format": ' + "9" * 5000 + "}")
    with pytest.raises(LogFormatError, match="a log is JSON text"):
        loads_log(b'{"format": 1}')


def test_huge_number_in_a_pose_is_a_named_error(doc):
    text = _text(doc).replace('"T_ref_grasp": [\n    [\n', '"T_ref_grasp": [\n    [\n' +
                              "1" * 400 + ",\n", 1)
    with pytest.raises(LogFormatError, match="T_ref_grasp"):
        loads_log(text)


def _rounded(doc, decimals):
    def edit(d):
        for g in d["grasps"]:
            g["T_ref_grasp"] = np.round(np.array(g["T_ref_grasp"]), decimals).tolist()
    return _text(doc, edit)


def test_rotations_rounded_in_print_are_projected_onto_so3(doc):
    exact = loads_log(_text(doc))
    rounded = loads_log(_rounded(doc, 5))
    for a, b in zip(exact.observations, rounded.observations, strict=True):
        R = b.T_ref_grasp[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) > 0
        # The projection stays within the rounding of the printed numbers.
        assert np.max(np.abs(b.T_ref_grasp - a.T_ref_grasp)) < 2e-5
        assert np.linalg.norm(se3.log(se3.inverse(a.T_ref_grasp) @ b.T_ref_grasp)) < 3e-5


def test_rotations_rounded_too_far_are_refused_and_the_tolerance_is_an_option(doc):
    with pytest.raises(LogFormatError, match="not orthonormal"):
        loads_log(_rounded(doc, 2))
    with pytest.raises(LogFormatError, match="not orthonormal"):
        loads_log(_rounded(doc, 5), rotation_tol=1e-7)
    with pytest.raises(LogFormatError, match="rotation_tol"):
        loads_log(_text(doc), rotation_tol=-1.0)
