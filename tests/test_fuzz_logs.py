"""Fuzzing the log reader: any text, and any mutation of a good log, is a log or a named error."""

import json

import jsonschema
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from estimator.errors import LogFormatError
from estimator.logfile import RegraspLog, dumps_log, loads_log, log_schema
from planning.paper_grasps import paper_grasps
from sim.kinematic import simulate_grasps

SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])

_TRIAL = simulate_grasps(paper_grasps("l_bar"), np.random.default_rng(4))
GOOD = json.loads(dumps_log(_TRIAL.observations, T_ref_object_true=_TRIAL.T_ref_object_true,
                            metadata={"object": "l_bar"}, outcome="SUCCESS"))

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(10**400), 10**400)
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=6), inner,
                                                                max_size=4),
    max_leaves=12,
)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


ALL_PATHS = list(_paths(GOOD))[1:]


def _mutate(doc, path, action, value):
    parent = doc
    for key in path[:-1]:
        parent = parent[key]
    last = path[-1]
    if action == "replace":
        parent[last] = value
    elif action == "delete":
        del parent[last]
    elif isinstance(parent, dict):
        parent[f"{last}_x"] = value  # a near-miss field name
    else:
        parent.append(value)
    return doc


def _check(text):
    try:
        log = loads_log(text)
    except LogFormatError:
        return None
    assert isinstance(log, RegraspLog)
    # Accepted only if the document is what the schema describes (no "0.5" for 0.5, no field
    # the format does not define).
    jsonschema.validate(json.loads(text.removeprefix("\ufeff")), log_schema())
    for obs in log.observations:
        for T in (obs.T_object_grasp, obs.T_ref_grasp):
            assert np.all(np.isfinite(T))
            np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-6)
        assert obs.sigma_translation > 0 and obs.sigma_rotation > 0
    return log


@SETTINGS
@given(st.lists(st.tuples(st.sampled_from(ALL_PATHS),
                          st.sampled_from(["replace", "delete", "add"]), json_values),
                min_size=1, max_size=3))
def test_any_mutation_of_a_good_log_is_a_log_or_a_log_format_error(edits):
    doc = json.loads(json.dumps(GOOD))
    for path, action, value in edits:
        try:
            doc = _mutate(doc, path, action, value)
        except (KeyError, IndexError, TypeError):
            continue  # an earlier edit removed the path
    _check(json.dumps(doc))


@SETTINGS
@given(st.integers(1, 5000), st.sampled_from(["[", "{\"a\": "]))
def test_deep_nesting_is_a_log_format_error(depth, opener):
    closer = "]" if opener == "[" else "}"
    _check(opener * depth + "0" + closer * depth)


@SETTINGS
@given(st.text(max_size=200))
def test_any_text_is_a_log_or_a_log_format_error(text):
    _check(text)


@SETTINGS
@given(st.integers(0, len(json.dumps(GOOD))), st.text(max_size=4))
def test_any_splice_into_a_good_log_is_a_log_or_a_log_format_error(at, junk):
    text = json.dumps(GOOD)
    _check(text[:at] + junk + text[at:])
