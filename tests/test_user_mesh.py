"""A user's own part end to end through the CLI: plan, simulate (MuJoCo), compare; STEP files.

These run the paths a new user runs first, in the CI venv, so that a lazily imported dependency
that is missing (networkx for the stable poses, coacd, cascadio) fails CI instead of the user.
"""

import json
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
import trimesh

import planning
from sim import Outcome
from sim.cli import main

ROOT = Path(__file__).resolve().parents[1]
# A 40 x 30 x 20 mm box, as a CAD export in millimetres would hold it (corner at the origin).
BOX_MM = (40.0, 30.0, 20.0)


def _run(capsys, *argv):
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture(scope="module")
def box_stl(tmp_path_factory):
    path = tmp_path_factory.mktemp("mesh") / "box_mm.stl"
    T = np.eye(4)
    T[:3, 3] = 0.5 * np.array(BOX_MM)
    trimesh.creation.box(extents=BOX_MM, transform=T).export(path)
    return path


@pytest.fixture(scope="module")
def box_step(tmp_path_factory):
    gmsh = pytest.importorskip("gmsh", reason="the test extra's gmsh writes the STEP file")
    path = tmp_path_factory.mktemp("step") / "box.step"
    gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.occ.addBox(0, 0, 0, *BOX_MM)  # STEP in millimetres
        gmsh.model.occ.synchronize()
        gmsh.write(str(path))
    finally:
        gmsh.finalize()
    return path


def test_lazy_dependencies_are_declared_runtime_dependencies():
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    names = {d.split(">")[0].split("<")[0].split("=")[0].split("[")[0].strip() for d in deps}
    for lazy in ("networkx", "coacd", "cascadio"):
        assert lazy in names, f"{lazy} is imported on a user path but is not a dependency"
        __import__(lazy)


def test_plan_mesh_in_millimetres_plans_a_handover(capsys, box_stl, tmp_path):
    code, out, err = _run(capsys, "plan", "--mesh", box_stl, "--scale", "0.001", "--seed", "0",
                          "--out", tmp_path)
    assert code == 0, err
    doc = json.loads((tmp_path / "plan.json").read_text())
    assert len(doc["groups"]) == 3
    assert "handover plan" in out
    # The box rests on its largest face (its most probable stable pose): the planned table pose
    # puts the 20 mm side vertical.
    T = np.array(doc["plan"]["T_world_object_table"])
    assert abs(T[:3, :3] @ np.array([0.0, 0.0, 1.0]) @ [0.0, 0.0, 1.0]) == pytest.approx(1.0)
    assert (tmp_path / "plan.glb").stat().st_size > 0


def test_simulate_mesh_runs_mujoco_on_the_users_part(capsys, box_stl, tmp_path):
    # 0 mm clearance: with the default 2 mm the planner finds no two-arm plan on so small a
    # box (tested below). The episode is the real MuJoCo one; on a 20 mm tall box under 21 mm
    # pads its outcome is physics (docs/objects.md), so both a success and a named failure
    # count here, but the run must be a complete, logged episode.
    code, out, err = _run(capsys, "simulate", "--mesh", box_stl, "--scale", "0.001",
                          "--clearance-mm", "0", "--seed", "0", "--out", tmp_path, "--json")
    doc = json.loads(out)
    assert (code, doc["outcome"] == "SUCCESS") in ((0, True), (3, False)), err
    assert doc["sim_time_s"] > 2.0  # at least the pick and the first handover were simulated
    if doc["outcome"] == "SUCCESS":
        T_true = np.array(doc["T_ref_object_true"])
        for est in doc["estimates"]:
            assert est["error"]["position_m"] < 2e-3
        log = json.loads((tmp_path / "log.json").read_text())
        assert log["metadata"]["object"] == str(box_stl)
        assert np.allclose(np.array(log["truth"]["T_ref_object"]), T_true)


def test_robustness_mesh_studies_the_users_part(capsys, box_stl, tmp_path):
    code, out, err = _run(capsys, "robustness", "--mesh", box_stl, "--scale", "0.001",
                          "--levels", "2:1.5", "--episodes", "1", "--seed", "0",
                          "--limit-samples", "10", "--out", tmp_path)
    assert code == 0, err
    assert "| box_mm | 2 mm / 1.5 deg | " in out
    rows = json.loads((tmp_path / "episodes.json").read_text())["episodes"]
    assert [(r["obj"], r["seed"]) for r in rows] == [("box_mm", 0)]
    assert rows[0]["outcome"] in {o.value for o in Outcome}
    assert (tmp_path / "success_vs_uncertainty.png").stat().st_size > 0


def test_robustness_scale_without_mesh_is_a_named_error(capsys, tmp_path):
    code, _, err = _run(capsys, "robustness", "--objects", "l_bar", "--scale", "0.001",
                        "--episodes", "1", "--out", tmp_path)
    assert code == 2 and "--scale applies to --mesh only" in err


def test_simulate_without_a_plan_is_one_line_exit_2_with_a_suggestion(capsys, box_stl,
                                                                       tmp_path):
    # With the uncertainty-aware search the box plans at the default 2 mm clearance; a 6 mm
    # clearance leaves no feasible plan for it.
    code, out, err = _run(capsys, "simulate", "--mesh", box_stl, "--scale", "0.001",
                          "--seed", "1", "--clearance-mm", "6", "--out", tmp_path)
    assert code == 2 and out == ""
    assert err.count("\n") == 1
    assert "no feasible handover plan" in err and "--clearance-mm" in err and "--rest" in err


def test_step_file_loads_in_metres_and_plans(capsys, box_step, tmp_path):
    mesh = planning.load_mesh(box_step)
    assert mesh.is_watertight
    assert np.allclose(mesh.extents, np.array(BOX_MM) * 1e-3, atol=1e-9)
    assert mesh.volume == pytest.approx(np.prod(BOX_MM) * 1e-9, rel=1e-6)
    code, out, err = _run(capsys, "plan", "--mesh", box_step, "--no-handover", "--out", tmp_path)
    assert code == 0, err
    assert "in 3 groups" in out
    # The habit of --scale 0.001 on a STEP file is caught with the reason.
    code, out, err = _run(capsys, "plan", "--mesh", box_step, "--scale", "0.001", "--out",
                          tmp_path)
    assert code == 2 and "STEP file carries its unit" in err


def test_compare_mesh_uses_the_parts_planned_triplet(capsys, box_stl):
    code, out, err = _run(capsys, "compare", "--mesh", box_stl, "--scale", "0.001",
                          "--trials", "30", "--workers", "0", "--json")
    assert code == 0, err
    doc = json.loads(out)
    gtsam = next(m for m in doc["stats"] if m["method"] == "gtsam")
    assert gtsam["n_ok"] == 30
    # An orthogonal box triplet: RMSE near the Cramer-Rao bound.
    assert 0.6 < gtsam["ratio_position"] < 1.5


_CYLINDER = (lambda: trimesh.creation.cylinder(radius=0.02, height=0.04, sections=64),
             r"too few grasp directions: 1 grasp group\(s\) \(axis \[0.0, 0.0, 1.0\]: \d+ "
             r"grasps\)")
_SPHERE = (lambda: trimesh.creation.icosphere(subdivisions=3, radius=0.02),
           r"no flat faces for the pads: none of the \d+ poses .* \(best \d+%\)")
_BIG_BOX = (lambda: trimesh.creation.box(extents=(0.08, 0.07, 0.06)),
            r"too big for the gripper: .*\(narrowest 60 mm\); a gripper with a stroke of at "
            r"least 60 mm")


@pytest.mark.parametrize(("make", "match"), [_CYLINDER, _SPHERE, _BIG_BOX])
@pytest.mark.parametrize("command", ["plan", "simulate"])
def test_parts_that_cannot_be_done_get_the_condition_and_numbers(capsys, tmp_path, make,
                                                                 match, command):
    path = tmp_path / "part.stl"
    make().export(path)
    code, out, err = _run(capsys, command, "--mesh", path, "--out", tmp_path / "out")
    assert code == 2 and out == ""
    assert err.count("\n") == 1
    assert re.search(match, err), err


def test_a_part_without_a_plan_among_few_grasps_is_planned_again_with_more():
    """plan_episode's fallback: when the grasps of ``samples`` leave no handover plan, it plans
    again with the grasps of each ``more_samples`` count; a part that plans at once is planned
    exactly as without it."""
    from planning import l_bar
    from planning.dual_arm import DualArmCell
    from planning.errors import NoHandoverPlanError
    from sim.mujoco.episode_setup import plan_episode

    cell = DualArmCell()
    box = trimesh.creation.box((0.04, 0.03, 0.02))
    # The grasps of 60 samples on the box leave no plan (every node tried), those of 600 one.
    with pytest.raises(NoHandoverPlanError) as few:
        plan_episode(box, cell, np.random.default_rng(1), samples=60, more_samples=())
    assert "surface samples" not in str(few.value)
    with pytest.raises(NoHandoverPlanError, match=r"grasps of 60, 30 surface samples"):
        plan_episode(box, cell, np.random.default_rng(1), samples=60, more_samples=(30,))
    again, _ = plan_episode(box, cell, np.random.default_rng(1), samples=60,
                            more_samples=(30, 61))
    assert [s.arm for s in again.steps] == ["a", "b", "a"] and again.grasp_samples == 61
    once, _ = plan_episode(l_bar(), cell, np.random.default_rng(3), samples=25)
    plain, _ = plan_episode(l_bar(), cell, np.random.default_rng(3), samples=25,
                            more_samples=())
    assert [s.grasp.T_object_grasp.tobytes() for s in once.steps] == \
        [s.grasp.T_object_grasp.tobytes() for s in plain.steps]
    assert once.grasp_samples == plain.grasp_samples == 25
