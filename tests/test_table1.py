import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimator import se3
from planning.dual_arm import DualArmCell
from sim.cli import main
from sim.errors import SimConfigError
from sim.mujoco.episode import Outcome, run_episode
from sim.studies.table1 import Table1, format_table1, run_table1, table1_row

SEED = 1
# The short episode of tests/test_episode.py.
FAST = {"joint_speed": 2.5, "settle_time": 0.1, "min_motion_time": 0.2}


@pytest.fixture(scope="module")
def table():
    return run_table1(seeds=(SEED,), objects=("l_bar",), **FAST)


def _split(T_a, T_b):
    D = se3.inverse(T_a) @ T_b
    return D[:3, 3], Rotation.from_matrix(D[:3, :3]).as_rotvec()


def test_rows_and_numbers_come_from_the_episode(table):
    assert [r.label for r in table.rows] == ["L1"]
    row = table.rows[0]
    assert row.ok and row.seed == SEED and row.object == "l_bar", row.message
    r = row.result
    # Displacement by admittance, recomputed from the world-frame grasp records (the row uses
    # the reference-frame observations: the two must agree).
    for g, moved in zip(r.grasps[1:], (row.grasp2, row.grasp3), strict=True):
        dp, dw = _split(g.T_world_grasp_commanded, g.T_world_grasp)
        np.testing.assert_allclose(moved.position, dp, atol=1e-12)
        np.testing.assert_allclose(moved.rotation, dw, atol=1e-10)
        # Admittance moved the jaw (mm scale), but not absurdly.
        assert 1e-5 < np.linalg.norm(dp) < 0.02
    assert set(row.errors) == set(r.estimates) == set(table.methods)
    for m, e in row.errors.items():
        dp, dw = _split(r.T_ref_object_true, r.estimates[m].T_ref_object)
        np.testing.assert_allclose(e.position, dp, atol=1e-12)
        np.testing.assert_allclose(e.rotation, dw, atol=1e-12)
    mean, std, n = table.statistics("l_bar", "exact")
    assert n == 1 and np.all(np.isnan(std))
    np.testing.assert_allclose(mean, np.r_[row.errors["exact"].position,
                                           row.errors["exact"].rotation])


def test_markdown_has_the_papers_columns_and_the_row_values(table):
    text = format_table1(table)
    lines = text.splitlines()
    header = next(line for line in lines if line.startswith("| task | seed | g2"))
    cols = [c.strip() for c in header.strip("|").split("|")]
    assert len(cols) == 2 + 18
    assert cols[2:5] == ["g2 Δp mm x", "g2 Δp mm y", "g2 Δp mm z"]
    assert cols[8:11] == ["object Δp mm x", "object Δp mm y", "object Δp mm z"]
    assert cols[-1] == "object Δw deg z"
    row = table.rows[0]
    l1 = next(line for line in lines if line.startswith("| L1 |"))
    cells = [c.strip() for c in l1.strip("|").split("|")]
    assert cells[2] == f"{row.grasp2.position[0] * 1e3:.3f}"
    assert cells[10] == f"{row.errors['exact'].position[2] * 1e3:.3f}"
    assert cells[16] == f"{math.degrees(row.grasp3.rotation[2]):.3f}"
    assert cells[-1] == f"{math.degrees(row.errors['exact'].rotation[2]):.4f}"
    assert any(line.startswith("| Mean | n=1 |") for line in lines)
    assert any(line.startswith("| Std | n=1 |") for line in lines)
    norms = next(line for line in lines if line.startswith("| task | seed | paper"))
    assert all(m in norms for m in ("paper", "exact", "casadi", "gtsam"))


def test_a_failed_task_shows_its_outcome(table):
    cell = DualArmCell()
    moved = dict(cell.T_world_base)
    moved["b"] = moved["b"].copy()
    moved["b"][1, 3] -= 0.03
    plan = (table.rows[0].result.plan, table.rows[0].result.T_world_object_assumed)
    failed = run_episode("l_bar", seed=2, plan=plan, cell=DualArmCell(T_world_base=moved))
    assert failed.outcome is Outcome.IK_FAILED
    row = table1_row(failed, obj="l_bar", label="L2", seed=2)
    assert row.grasp2 is None and row.errors == {}
    both = Table1(rows=(table.rows[0], row))
    text = format_table1(both)
    l2 = next(line for line in text.splitlines() if line.startswith("| L2 |"))
    cells = [c.strip() for c in l2.strip("|").split("|")]
    assert cells[:3] == ["L2", "2", "IK_FAILED"] and set(cells[3:]) == {""}
    assert f"- L2 (seed 2): IK_FAILED: {failed.message}" in text
    assert both.statistics("l_bar", "exact")[2] == 1


def test_bad_arguments_are_rejected(table):
    with pytest.raises(SimConfigError, match="cube"):
        run_table1(objects=("cube",))
    with pytest.raises(SimConfigError, match="method"):
        format_table1(table, method="kalman")


def test_main_writes_the_markdown(tmp_path, capsys):
    out = tmp_path / "t.md"
    assert main(["table1", "--out", str(out), "--seeds", str(SEED), "--objects", "diamond_l"]) == 0
    text = out.read_text(encoding="utf-8")
    assert "| TL1 | 1 |" in text and text == capsys.readouterr().out
