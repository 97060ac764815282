"""Every ``regrasp`` subcommand runs on built-in data and its output is checked."""

import io
import json
import math

import numpy as np
import pytest
from conftest import pose_error

import estimator
from planning.paper_grasps import paper_grasps
from sim.cli import main
from sim.kinematic import simulate_grasps


def _run(capsys, *argv):
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture
def log_path(tmp_path, rng):
    trial = simulate_grasps(paper_grasps("diamond_l"), rng)
    path = tmp_path / "log.json"
    estimator.dump_log(path, trial.observations, T_ref_object_true=trial.T_ref_object_true)
    return path, trial


def test_estimate_json_equals_the_python_api(capsys, log_path):
    path, trial = log_path
    for method in ("exact", "gtsam"):
        code, out, _ = _run(capsys, "estimate", str(path), "--method", method, "--json")
        assert code == 0
        doc = json.loads(out)
        (est,) = doc["estimates"]
        api = estimator.estimate(trial.observations, method=method)
        np.testing.assert_array_equal(np.array(est["T_ref_object"]), api.T_ref_object)
        dp, dr = pose_error(trial.T_ref_object_true, api.T_ref_object)
        assert est["error"]["position_m"] == pytest.approx(dp, abs=1e-15)
        assert dp < 2e-3 and dr < math.radians(1.0)
    assert np.array(est["covariance"]).shape == (6, 6)


def test_estimate_text_lists_every_method(capsys, log_path):
    code, out, _ = _run(capsys, "estimate", str(log_path[0]), "--method", "all")
    assert code == 0
    for method in estimator.METHODS:
        assert f"method {method}" in out
    assert out.count("error vs truth") == len(estimator.METHODS)


def test_bad_log_is_one_line_on_stderr_with_exit_2(capsys, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "bimanual-regrasp-log", "version": 1, "frame": "ref",\n'
                   ' "grasps": [{"T_object_grasp": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]}')
    code, out, err = _run(capsys, "estimate", str(bad))
    assert code == 2 and out == ""
    assert "grasps[0] (line 2): missing field 'T_ref_grasp'" in err
    assert "Traceback" not in err


def test_compare_on_simulated_trials_is_near_the_bound(capsys):
    code, out, _ = _run(capsys, "compare", "--trials", "50", "--workers", "0", "--json")
    assert code == 0
    doc = json.loads(out)
    stats = {m["method"]: m for m in doc["stats"]}
    assert set(stats) == set(estimator.METHODS)
    for method in ("exact", "gtsam", "casadi"):
        assert 0.7 < stats[method]["ratio_position"] < 1.3
        assert stats[method]["n_ok"] == 50


def test_compare_on_a_log(capsys, log_path):
    code, out, _ = _run(capsys, "compare", "--log", str(log_path[0]), "--json")
    assert code == 0
    assert [e["method"] for e in json.loads(out)["estimates"]] == list(estimator.METHODS)


def test_sweep_writes_the_table_and_figures(capsys, tmp_path):
    code, out, _ = _run(capsys, "sweep", "--trials", "10", "--sweep-trials", "5", "--workers",
                        "0", "--out", str(tmp_path))
    assert code == 0 and "table.txt" in out
    assert "Noise sweep" in (tmp_path / "table.txt").read_text()
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert len(pngs) == 4
    for p in tmp_path.glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plan_writes_grasps_triplets_and_a_checked_handover(capsys, tmp_path):
    code, out, _ = _run(capsys, "plan", "--object", "l_bar", "--seed", "1",
                        "--out", str(tmp_path))
    assert code == 0 and "3 groups" in out
    doc = json.loads((tmp_path / "plan.json").read_text())
    assert len(doc["groups"]) == 3 and doc["triplets"][0]["score"] == pytest.approx(0.0, abs=1e-9)
    from planning.dual_arm import DualArmCell

    cell = DualArmCell()
    for step in doc["plan"]["steps"]:
        T_expected = np.array(step["T_world_object"]) @ np.array(step["T_object_grasp"])
        T_fk = cell.fk_grasp(step["arm"], np.array(step["q_grasp"]))
        np.testing.assert_allclose(T_fk, T_expected, atol=1e-9)
    import trimesh

    for name in ("grasps.glb", "plan.glb"):
        assert len(trimesh.load(tmp_path / name).geometry) > 3
    for name in ("grasps.png", "plan.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plan_rejects_a_millimetre_mesh_clearly(capsys, tmp_path):
    import trimesh

    path = tmp_path / "box_mm.stl"
    trimesh.creation.box([200.0, 25.0, 25.0]).export(path)
    code, _, err = _run(capsys, "plan", "--mesh", str(path), "--out", str(tmp_path))
    assert code == 2
    assert "millimetres" in err and "scale" in err


def test_help_of_every_subcommand(capsys):
    for cmd in ("plan", "estimate", "compare", "sweep"):
        with pytest.raises(SystemExit) as info:
            main([cmd, "--help"])
        assert info.value.code == 0
        assert "--" in capsys.readouterr().out


def test_broken_pipe_is_not_an_error(monkeypatch, log_path):
    class Closed(io.StringIO):
        def write(self, s):
            raise BrokenPipeError

    monkeypatch.setattr("sys.stdout", Closed())
    assert main(["estimate", str(log_path[0])]) == 0


def test_simulate_then_estimate_gives_the_api_estimate(capsys, tmp_path):
    code, out, _ = _run(capsys, "simulate", "--object", "l_bar", "--seed", "1", "--out",
                        str(tmp_path), "--json")
    assert code == 0
    sim = json.loads(out)
    assert sim["outcome"] == "SUCCESS"
    log = tmp_path / "log.json"
    assert (tmp_path / "wrench.png").exists()
    code, out, _ = _run(capsys, "estimate", str(log), "--method", "all", "--json")
    assert code == 0
    from_log = {e["method"]: e for e in json.loads(out)["estimates"]}
    # The reference-frame log reproduces the static-frame methods; the episode's
    # handover_graph needs the raw per-arm readings, which that layout does not carry.
    assert set(from_log) == {e["method"] for e in sim["estimates"]} - {"handover_graph"}
    for est in (e for e in sim["estimates"] if e["method"] != "handover_graph"):
        np.testing.assert_array_equal(est["T_ref_object"],
                                      from_log[est["method"]]["T_ref_object"])
    # ... and close to MuJoCo's truth (no sensor noise added in simulation).
    err = from_log["gtsam"]["error"]
    assert err["position_m"] < 0.2e-3 and err["rotation_rad"] < math.radians(0.1)
    # The same log through the Python API.
    api = estimator.estimate(estimator.load_log(log).observations, method="gtsam")
    np.testing.assert_array_equal(api.T_ref_object, from_log["gtsam"]["T_ref_object"])
    # The per-arm log carries the raw readings: the raw-reading graph from it has the episode's
    # error, against the truth written in the log's own frame (the world at grasp 1).
    raw = tmp_path / "log_arm_base.json"
    raw_log = estimator.load_log(raw)
    assert raw_log.measured is not None and raw_log.outcome == "SUCCESS"
    code, out, _ = _run(capsys, "estimate", str(raw), "--method", "handover_graph", "--json")
    assert code == 0
    graph = json.loads(out)["estimates"][0]
    episode = next(e for e in sim["estimates"] if e["method"] == "handover_graph")
    for key in ("position_m", "rotation_rad"):
        assert abs(graph["error"][key] - episode["error"][key]) < 1e-9, key


def test_table1_prints_the_papers_layout(capsys, tmp_path):
    out_file = tmp_path / "t1.md"
    code, out, _ = _run(capsys, "table1", "--objects", "l_bar", "--seeds", "2", "--out",
                        str(out_file))
    assert code == 0
    assert out == out_file.read_text()
    assert "L1" in out and "TL1" not in out
    for method in estimator.METHODS:
        assert method in out


def test_robust_kernel_with_a_method_without_kernels_is_an_error(capsys, log_path):
    code, _, err = _run(capsys, "estimate", str(log_path[0]), "--method", "exact",
                        "--robust", "gnc")
    assert code == 2 and "--robust gnc needs --method gtsam" in err


def test_negative_noise_is_reported_in_the_units_typed(capsys):
    code, _, err = _run(capsys, "compare", "--noise-mm", "-1", "--workers", "0")
    assert code == 2 and "--noise-mm must be >= 0, got -1.0" in err


def test_estimate_handover_graph_on_an_arm_base_log(capsys, tmp_path, rng):
    from test_handover_graph import TRIPLET, _simulate

    measured, bases, objects, _ = _simulate(TRIPLET, rng)
    doc = {
        "format": "bimanual-regrasp-log", "version": 1, "frame": "arm_base",
        "reading_sigma": {"translation": 2e-4, "rotation": math.radians(0.1)},
        "arms": {n: {"T_world_base": T.tolist()} for n, T in bases.items()},
        "grasps": [
            {"arm": g.arm, "T_object_grasp": g.T_object_grasp.tolist(),
             "T_base_grasp": g.T_base_grasp.tolist(),
             **({} if g.T_base_holder is None else {"T_base_holder": g.T_base_holder.tolist()})}
            for g in measured
        ],
    }
    path = tmp_path / "arm_base.json"
    path.write_text(json.dumps(doc))
    code, out, _ = _run(capsys, "estimate", str(path), "--method", "handover_graph", "--json")
    assert code == 0
    (est,) = json.loads(out)["estimates"]
    api = estimator.estimate_handover(measured, bases)
    np.testing.assert_allclose(est["T_ref_object"], api.T_ref_object, atol=1e-12)
    dp, dr = pose_error(objects[0], api.T_ref_object)
    assert dp < 2e-3 and dr < math.radians(1.0)
    code, _, err = _run(capsys, "estimate", str(path), "--method", "all")
    assert code == 0
    ref_log = tmp_path / "ref.json"
    estimator.dump_log(ref_log, estimator.chain_handovers(measured, bases))
    code, _, err = _run(capsys, "estimate", str(ref_log), "--method", "handover_graph")
    assert code == 2 and "arm_base" in err


def test_robustness_writes_table_figures_and_appends(capsys, tmp_path):
    args = ("robustness", "--objects", "l_bar", "--levels", "0:0", "--episodes", "1",
            "--seed", "3", "--workers", "0", "--limit-samples", "8", "--out", str(tmp_path))
    code, out, _ = _run(capsys, *args)
    assert code == 0 and "| l_bar | 0 mm / 0 deg | 1/1 (100%) | 100.0% | 1.00 |" in out
    for name in ("episodes.json", "table.md", "success_vs_uncertainty.png",
                 "uncertainty_reduction.png"):
        assert (tmp_path / name).is_file()
    rows = json.loads((tmp_path / "episodes.json").read_text())["episodes"]
    assert [r["seed"] for r in rows] == [3] and rows[0]["outcome"] == "success"
    assert rows[0]["error_position"] < 3e-4


def test_robustness_and_simulate_take_a_prune_flag():
    from sim.cli import build_parser

    for cmd in ("robustness", "simulate"):
        assert build_parser().parse_args([cmd]).prune is False
        assert build_parser().parse_args([cmd, "--prune"]).prune is True


def test_robustness_and_simulate_take_the_improving_search_budget(capsys):
    from sim.cli import build_parser
    from sim.mujoco.episode_types import EpisodeConfig

    for cmd in ("robustness", "simulate"):
        args = build_parser().parse_args([cmd])
        assert args.improve_expansions == EpisodeConfig().plan_improve_expansions
        assert build_parser().parse_args([cmd, "--improve-expansions", "0"]).improve_expansions == 0
        code, _, err = _run(capsys, cmd, "--improve-expansions", "-1")
        assert code == 2 and "--improve-expansions must be >= 0, got -1" in err


def test_robustness_rejects_a_malformed_level(capsys):
    with pytest.raises(SystemExit) as info:
        main(["robustness", "--levels", "5mm", "--episodes", "1"])
    assert info.value.code == 2 and "MM:DEG" in capsys.readouterr().err


def test_closed_forms_prints_the_table_of_the_docs(capsys, tmp_path):
    out_file = tmp_path / "closed_forms.md"
    code, out, _ = _run(capsys, "closed-forms", "--trials", "3", "--out", str(out_file))
    assert code == 0
    assert out.startswith("| triplet | noise | method | median mm |")
    assert out_file.read_text(encoding="utf-8") == out
    # Noise-free, `exact` is exact: every noise-free exact row is at floating-point level.
    exact_free = [line for line in out.splitlines() if "| none | exact |" in line]
    assert exact_free and all(float(line.split("|")[5]) < 1e-9 for line in exact_free)
    code, _, err = _run(capsys, "closed-forms", "--trials", "0")
    assert code == 2 and "--trials must be at least 1, got 0" in err
