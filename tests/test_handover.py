"""Handover regrasp search on the L bar with the real grasp planner, verified independently."""

from __future__ import annotations

import dataclasses

import coal
import numpy as np
import pytest
import trimesh

from estimator import se3
from planning import HandE, group_by_axis, l_bar, plan_grasps, rank_triplets
from planning.dual_arm import ArmState, DualArmCell, ObjectCollider, yaw_pose
from planning.errors import ConfigError, NoHandoverPlanError, PlanningError
from planning.handover import check_motion, plan_handover
from planning.plan_visual import export_plan_glb, plan_figure, plot_plan_png


@pytest.fixture(scope="module")
def setup():
    mesh = l_bar()
    rng = np.random.default_rng(7)
    grasps = plan_grasps(mesh, HandE(), rng)
    triplets = rank_triplets(group_by_axis(grasps))
    return mesh, triplets, DualArmCell()


def _coal_box(half: np.ndarray, T: np.ndarray) -> tuple[coal.Box, coal.Transform3s]:
    return coal.Box(*(2 * half)), coal.Transform3s(T[:3, :3].copy(), T[:3, 3].copy())


def _hand_boxes(cell: DualArmCell, arm: str, q: np.ndarray, width: float, shrink: float):
    T_world_grasp = cell.fk_grasp(arm, q)
    return [_coal_box(b.half_extents - shrink, T_world_grasp @ b.T_grasp_box)
            for b in cell.gripper.boxes(width)]


def _collide(a, b) -> bool:
    return coal.collide(a[0], a[1], b[0], b[1], coal.CollisionRequest(),
                        coal.CollisionResult()) > 0


def _verify(plan, mesh, cell):
    """Independent checks: exact grasp kinematics, a consistent object chain, free motions."""
    steps = plan.steps
    assert [s.arm for s in steps] == ["a", "b", "a"]
    assert sorted(plan.group_order) == [0, 1, 2]
    for k, s in enumerate(steps):
        assert s.grasp in plan.triplet.groups[plan.group_order[k]].grasps
        T_world_grasp = s.T_world_object @ s.grasp.T_object_grasp
        np.testing.assert_allclose(cell.fk_grasp(s.arm, s.q_grasp), T_world_grasp, atol=1e-9)
        T_approach = T_world_grasp.copy()
        T_approach[:3, 3] -= 0.06 * T_world_grasp[:3, 2]
        np.testing.assert_allclose(cell.fk_grasp(s.arm, s.q_approach), T_approach, atol=1e-9)
        if k > 0:
            # The holder really holds the object where the receiver expects it.
            prev = steps[k - 1].grasp
            np.testing.assert_allclose(cell.fk_grasp(s.holder, s.q_holder),
                                       s.T_world_object @ prev.T_object_grasp, atol=1e-9)
        # The two hands at the grasp moment, by direct coal calls on HandE boxes.
        if s.holder is not None:
            mine = _hand_boxes(cell, s.arm, s.q_grasp, s.width_open, 0.0)
            theirs = _hand_boxes(cell, s.holder, s.q_holder, steps[k - 1].grasp.width, 0.0)
            assert not any(_collide(a, b) for a in mine for b in theirs)
    np.testing.assert_allclose(steps[0].T_world_object, plan.T_world_object_table)
    lifted = cell.fk_grasp("a", steps[0].q_retreat) @ se3.inverse(steps[0].grasp.T_object_grasp)
    assert lifted[2, 3] - plan.T_world_object_table[2, 3] == pytest.approx(0.10, abs=1e-9)
    # Motions chain: each arm starts where it last stopped; every sample is collision free.
    last = {arm: q.copy() for arm, q in plan.q_home.items()}
    collider = ObjectCollider.from_mesh(mesh)
    for m in plan.motions:
        np.testing.assert_allclose(m.q_from, last[m.arm], atol=1e-12)
        np.testing.assert_allclose(m.q_other, last[m.other], atol=1e-12)
        last[m.arm] = m.q_to
        assert check_motion(cell, collider, m, max_joint_step=0.05) is None, m.label
    # The object never sinks into the table.
    for s in steps[1:]:
        z = trimesh.transform_points(mesh.vertices, s.T_world_object)[:, 2]
        assert z.min() > cell.table_top_z


def test_feasible_plans_from_random_table_placements(setup, tmp_path):
    mesh, triplets, cell = setup
    rng = np.random.default_rng(11)
    for trial in range(3):
        x, y = np.asarray(cell.pick_center[:2]) + rng.uniform(-0.03, 0.03, size=2)
        T_table = yaw_pose(x, y, cell.table_top_z, rng.uniform(-np.pi, np.pi))
        plan = plan_handover(triplets, mesh, T_table, cell, rng)
        _verify(plan, mesh, cell)
        assert plan.planning_time < 5.0
        if trial == 0:
            path = export_plan_glb(plan, cell, mesh, tmp_path / "plan.glb")
            scene = trimesh.load(path)
            assert len(scene.geometry) == 3 * (2 + 2 * 12)
            fig = plan_figure(plan, cell, mesh)
            labels = [t.get_text() for t in fig.legends[0].get_texts()]
            assert labels == ["arm a", "arm b", "object"]
            assert [ax.get_title().split(":")[0] for ax in fig.axes] == [
                "grasp 1", "grasp 2", "grasp 3"]
            assert plot_plan_png(plan, cell, mesh, tmp_path / "plan.png").stat().st_size > 0


def test_out_of_reach_object_names_the_failing_stage(setup):
    mesh, triplets, cell = setup
    T_far = yaw_pose(3.0, 0.0, cell.table_top_z, 0.0)
    with pytest.raises(NoHandoverPlanError, match=r"ik=\d+") as info:
        plan_handover(triplets, mesh, T_far, cell, np.random.default_rng(0),
                      permute_groups=False)
    assert isinstance(info.value, PlanningError)
    assert info.value.counts["ik"] > 0
    assert info.value.counts["collision"] == 0


def test_bad_configuration_is_rejected(setup):
    mesh, triplets, cell = setup
    with pytest.raises(ConfigError, match="approach_distance"):
        plan_handover(triplets, mesh, np.eye(4), cell, np.random.default_rng(0),
                      approach_distance=-0.01)
    with pytest.raises(ConfigError, match="at least one triplet"):
        plan_handover([], mesh, np.eye(4), cell, np.random.default_rng(0))


def test_collision_model_detects_the_obvious(setup):
    _, _, cell = setup
    home = {arm: ArmState(cell.q_home[arm], 0.05) for arm in cell.arms}
    assert cell.collision(home) is None
    # Two arms mounted 5 cm apart in the same pose overlap; 1.5 m apart they do not.
    for dy, expected in ((0.05, "arms"), (1.5, None)):
        close = DualArmCell(T_world_base={"a": yaw_pose(0.1, dy, 0.0, np.pi),
                                          "b": yaw_pose(0.1, 0.0, 0.0, np.pi)},
                            q_home={"a": cell.q_home["a"], "b": cell.q_home["a"]})
        same = {arm: ArmState(cell.q_home["a"], 0.05) for arm in close.arms}
        assert close.collision(same) == expected
    # The upper arm pointing straight down goes through the table.
    q = cell.q_home["a"].copy()
    q[1] = np.pi / 2
    assert cell.collision({"a": ArmState(q, 0.05)}) == "table:a"
    # A hand buried inside a large object: its surfaces alone would miss it.
    T_world_grasp = cell.fk_grasp("a", cell.q_home["a"])
    block = trimesh.creation.box(extents=(0.5, 0.5, 0.5))
    T_world_block = T_world_grasp.copy()
    T_world_block[:3, 3] -= 0.08 * T_world_grasp[:3, 2]
    big = ObjectCollider.from_mesh(block)
    state = {"a": ArmState(cell.q_home["a"], 0.0)}
    label = cell.collision(state, T_world_object=T_world_block, object_collider=big)
    assert label == "object:a"
    T_world_block[:3, 3] += (0.0, 0.0, 0.6)
    assert cell.collision(state, T_world_object=T_world_block, object_collider=big) is None


def test_clearance_keeps_the_grippers_away_from_the_object():
    mesh = l_bar()
    cell = DualArmCell()
    groups = group_by_axis(plan_grasps(mesh, cell.gripper, np.random.default_rng(0)))
    T_table = yaw_pose(*cell.pick_center[:2], cell.table_top_z, 0.3)
    plan = plan_handover(rank_triplets(groups), mesh, T_table, cell, np.random.default_rng(0),
                         clearance=2e-3, max_joint_step=0.02)
    # Independent check: along every approach, the open gripper grown by 1.9 mm (fingers
    # included, not shrunk) stays off the object.
    grown = dataclasses.replace(cell, gripper=cell.gripper.inflated(1.9e-3),
                                finger_margin=-1.9e-3)
    collider = ObjectCollider.from_mesh(mesh)
    for step in plan.steps:
        for s in np.linspace(0.0, 1.0, 60):
            q = step.q_approach + s * (step.q_grasp - step.q_approach)
            assert grown.collision({step.arm: ArmState(q, step.width_open)},
                                   object_collider=collider, T_world_object=step.T_world_object,
                                   object_on_table=step.holder is None, check_self=False,
                                   check_table=False) is None
    with pytest.raises(PlanningError, match="clearance must be >= 0"):
        plan_handover(rank_triplets(groups), mesh, T_table, cell, np.random.default_rng(0),
                      clearance=-1.0)


@pytest.mark.parametrize("n", [1, 2, 3, 5, 7, 16, 33, 100])
def test_motion_samples_are_visited_coarse_to_fine_each_once(n):
    from planning.handover import _coarse_to_fine  # the order the oracle must follow

    order = _coarse_to_fine(n)
    assert sorted(order.tolist()) == list(range(n + 1))
    assert order[0] == 0 and order[1] == n  # both ends first, then the middle
    assert n < 2 or order[2] == n // 2


def test_a_subtree_budget_moves_the_search_on_instead_of_failing(setup):
    mesh, triplets, cell = setup
    T = yaw_pose(0.35, 0.25, 0.0, 0.0)
    # Each first grasp may expand only a few nodes: subtrees are abandoned, counted, and the
    # search still ends with a named error (never an uncaught exhaustion) or a valid plan.
    try:
        plan = plan_handover(triplets[:1], mesh, T, cell, np.random.default_rng(0),
                             subtree_budget=3, permute_groups=False)
    except NoHandoverPlanError as exc:
        assert exc.counts["subtree"] > 0 and "all 1 triplets tried" in str(exc)
    else:
        _verify(plan, mesh, cell)


def _per_sample_motion_check(cell, collider, motion, max_joint_step):
    """The definition check_motion implements: DualArmCell.collision at every sample."""
    from planning.handover import _coarse_to_fine  # the order the oracle must follow

    n = max(1, int(np.ceil(np.max(np.abs(motion.q_to - motion.q_from)) / max_joint_step)))
    holder = motion.arm if motion.carrying is not None else (
        motion.other if motion.other_holds is not None else None)
    for s in _coarse_to_fine(n) / n:
        q = (1.0 - s) * motion.q_from + s * motion.q_to
        T_obj = motion.T_world_object
        if motion.carrying is not None:
            T_obj = cell.fk_grasp(motion.arm, q) @ se3.inverse(motion.carrying.T_object_grasp)
        label = cell.collision(
            {motion.arm: ArmState(q, motion.width),
             motion.other: ArmState(motion.q_other, motion.width_other)},
            T_world_object=T_obj, object_collider=collider, holder=holder,
            object_on_table=motion.on_table)
        if label is not None:
            return label
    return None


def test_batched_motion_check_equals_the_check_at_every_sample():
    from planning.plan import Motion

    cell, mesh = DualArmCell(), l_bar()
    collider = ObjectCollider.from_mesh(mesh)
    grasps = plan_grasps(mesh, HandE(), np.random.default_rng(0))
    rng = np.random.default_rng(7)
    T_obj = yaw_pose(*cell.handover_center, 0.3)
    labels = []
    for k in range(60):
        arm, other = ("a", "b") if k % 2 else ("b", "a")
        q0 = cell.q_home[arm] + rng.normal(scale=0.6, size=6)
        q1 = cell.q_home[arm] + rng.normal(scale=0.6, size=6)
        carrying = grasps[k % len(grasps)] if k % 3 == 0 else None
        other_holds = grasps[(k + 1) % len(grasps)] if k % 3 == 1 else None
        motion = Motion("m", arm, q0, q1, 0.04, carrying, other,
                        cell.q_home[other] + rng.normal(scale=0.4, size=6), 0.03, other_holds,
                        T_obj, on_table=k % 5 == 0)
        expected = _per_sample_motion_check(cell, collider, motion, 0.05)
        assert check_motion(cell, collider, motion, max_joint_step=0.05) == expected
        labels.append(expected)
    # The cases cover free motions and several kinds of collision.
    assert None in labels and len(set(labels)) >= 4, labels


def test_colliding_grippers_make_every_configuration_pair_collide():
    """grippers_collide is configuration free: where it says the grippers hit, every pair of IK
    branches that puts the jaws at those poses collides ("arms"); the planner relies on it."""
    cell, mesh = DualArmCell(), l_bar()
    grasps = plan_grasps(mesh, HandE(), np.random.default_rng(0))
    rng = np.random.default_rng(3)
    T_obj = yaw_pose(*cell.handover_center, 0.4)
    verdicts, pairs_checked = [], 0
    for _ in range(60):
        g1, g2 = (grasps[i] for i in rng.choice(len(grasps), size=2, replace=False))
        w1, w2 = g1.width, min(cell.gripper.stroke, g2.width + 0.012)
        collide = cell.grippers_collide(g1.T_object_grasp, w1, g2.T_object_grasp, w2)
        # The frame does not matter: the same answer in the world.
        assert collide == cell.grippers_collide(T_obj @ g1.T_object_grasp, w1,
                                                T_obj @ g2.T_object_grasp, w2)
        verdicts.append(collide)
        if not collide:
            continue
        qa, va = cell.ik_grasp("a", (T_obj @ g1.T_object_grasp)[None])
        qb, vb = cell.ik_grasp("b", (T_obj @ g2.T_object_grasp)[None])
        for i in np.nonzero(va[0])[0]:
            for j in np.nonzero(vb[0])[0]:
                states = {"a": ArmState(qa[0, i], w1), "b": ArmState(qb[0, j], w2)}
                assert cell.collision(states, check_self=False, check_table=False) == "arms"
                pairs_checked += 1
    assert any(verdicts) and not all(verdicts), verdicts
    assert pairs_checked > 0
    # The batched form (one holder against many receivers) gives the same verdicts.
    held = grasps[0]
    others = grasps[1:80]
    widths = np.array([min(cell.gripper.stroke, g.width + 0.012) for g in others])
    batch = cell.grippers_collide(held.T_object_grasp, held.width,
                                  np.array([g.T_object_grasp for g in others]), widths)
    single = [cell.grippers_collide(held.T_object_grasp, held.width, g.T_object_grasp, w)
              for g, w in zip(others, widths, strict=True)]
    assert batch.tolist() == single and any(single) and not all(single)


def test_the_pruned_search_returns_valid_plans_and_is_off_by_default(setup):
    mesh, triplets, cell = setup
    T_table = yaw_pose(*cell.pick_center[:2], cell.table_top_z, -0.7)
    pruned = plan_handover(triplets, mesh, T_table, cell, np.random.default_rng(4), prune=True)
    _verify(pruned, mesh, cell)
    plain = plan_handover(triplets, mesh, T_table, cell, np.random.default_rng(4))
    _verify(plain, mesh, cell)
    # Pruning drops only receivers whose gripper hits the holder's: the nodes it skips are
    # counted as arm collisions, not expanded.
    assert pruned.expansions <= plain.expansions


def test_two_grown_grippers_keep_the_clearance_between_them_once():
    """Planning grows both grippers by the clearance c; between the two of them the cell then
    allows an overlap of c (``inflation``), so the real grippers must be c apart, not 2c."""
    c = 2e-3
    real = DualArmCell(finger_margin=0.0)
    grown = dataclasses.replace(real, gripper=real.gripper.inflated(c), finger_margin=-c,
                                inflation=c)
    doubled = dataclasses.replace(grown, inflation=0.0)
    # The second gripper faces the first: approach axis reversed, fingertips towards each other.
    flip = np.diag([1.0, -1.0, -1.0, 1.0])
    width = 0.02

    def facing(s: float) -> np.ndarray:
        T = flip.copy()
        T[2, 3] = s
        return T

    lo, hi = 0.0, 0.5  # the real grippers touch at the lo..hi boundary
    assert real.grippers_collide(np.eye(4), width, facing(lo), width)
    assert not real.grippers_collide(np.eye(4), width, facing(hi), width)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if real.grippers_collide(np.eye(4), width, facing(mid), width) \
            else (lo, mid)
    for gap, grown_hits, doubled_hits in ((0.5 * c, True, True), (1.5 * c, False, True),
                                          (2.5 * c, False, False)):
        T = facing(hi + gap)
        assert grown.grippers_collide(np.eye(4), width, T, width) == grown_hits, gap
        assert doubled.grippers_collide(np.eye(4), width, T, width) == doubled_hits, gap
    with pytest.raises(ConfigError, match="inflation must be >= 0"):
        DualArmCell(inflation=-1e-3)
