"""Four-grasp calibration sequences (a-b-a-b): the plan, the episode, what they pin."""

import math

import numpy as np
import pytest

from estimator import se3
from planning.dual_arm import DualArmCell
from planning.errors import ConfigError
from planning.parts import resolve_part
from planning.plan import HandoverConfig
from sim.mujoco.calibration_loop import _planned_trial, bias_information
from sim.mujoco.episode_setup import plan_episode, unreachable_steps

CELL = DualArmCell()
PART = resolve_part("l_bar")


def _plan(seed, **config):
    return plan_episode(PART.mesh, CELL, np.random.default_rng(seed),
                        T_table_object=PART.T_table_object, **config)


@pytest.fixture(scope="module")
def four():
    return _plan(0, n_grasps=4)


def test_a_four_grasp_plan_is_a_b_a_b_with_a_fourth_jaw_axis_arm_a_measured(four):
    plan, T = four
    assert [s.arm for s in plan.steps] == ["a", "b", "a", "b"]
    s1, s2, _, s4 = plan.steps
    # Grasp 1's group: parallel to a jaw axis arm a measured, on faces arm a does not hold.
    assert s4.holder == "a" and s4.group_index == s1.group_index != s2.group_index
    # Every configuration within the limits and every jaw where the plan puts it relative to
    # the holding hand (grasp 4 included).
    assert unreachable_steps(plan, T, CELL, 1e-6) == ""
    labels = [m.label for m in plan.motions]
    assert labels[-3:] == ["b: approach 4", "b: grasp 4", "a: release 4"]
    # The fourth jaw axis is parallel (in the object frame) to the one of its group's grasp.
    cos = s4.grasp.T_object_grasp[:3, 1] @ s1.grasp.T_object_grasp[:3, 1]
    assert abs(cos) > 1 - 1e-6


def test_the_fourth_jaw_axis_follows_the_requested_world_direction(along_axes):
    for axis, (plan, _) in enumerate(along_axes):
        s4 = plan.steps[3]
        n_world = (s4.T_world_object @ s4.grasp.T_object_grasp)[:3, 1]
        assert abs(n_world[axis]) > 0.99, (axis, n_world)


def test_the_next_calibration_plan_is_the_one_that_adds_the_missing_direction(along_axes):
    from sim.mujoco.calibration_loop import CalibrationPlan, choose_calibration_plans

    cands = [CalibrationPlan(p, T, np.asarray(CELL.handover_center), 0) for p, T in along_axes]
    for missing in range(3):
        given = [c for k, c in enumerate(cands) if k != missing]
        (chosen,), _ = choose_calibration_plans(cands, 1, given=given)
        assert chosen is cands[missing]


def test_three_grasp_default_is_unchanged_by_the_option():
    a, _ = _plan(1)
    b, _ = _plan(1, n_grasps=3)
    assert len(a.steps) == 3 and a.expansions == b.expansions
    for x, y in zip(a.steps, b.steps, strict=True):
        np.testing.assert_array_equal(x.q_grasp, y.q_grasp)


@pytest.mark.parametrize("config, match", [
    ({"n_grasps": 5}, "n_grasps must be 3 or 4, got 5"),
    ({"n_grasps": 2}, "got 2"),
    ({"n_grasps": True}, "got True"),
    ({"n_grasps": 4.0}, "got 4.0"),
    ({"fourth_jaw_axis": (0, 0, 1)}, "needs n_grasps=4"),
    ({"n_grasps": 4, "fourth_jaw_axis": (0, 0, 0)}, "non-zero finite 3-vector"),
    ({"n_grasps": 4, "fourth_jaw_axis": (0, 1)}, r"got \(0, 1\)"),
])
def test_bad_grasp_count_or_axis_is_a_named_error_with_the_value(config, match):
    with pytest.raises(ConfigError, match=match):
        HandoverConfig(**config)


@pytest.fixture(scope="module")
def along_axes(four):
    """Four-grasp plans of seed 0 whose fourth jaw axes point along world x, y and z."""
    return [_plan(0, n_grasps=4, fourth_jaw_axis=axis)
            for axis in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))]


def test_commanded_four_grasp_plans_along_the_world_axes_pin_all_six(along_axes):
    plans = [p for p, _ in along_axes]
    trials = [_planned_trial(p, CELL, 2e-5, 1e-4) for p in plans]
    info = bias_information(trials, CELL, "b", (2e-5, 1e-4))
    std = np.sqrt(np.diag(np.linalg.inv(info)))
    assert np.all(std[3:] < 2e-4), std
    assert np.all(std[:3] < math.radians(0.02)), std
    # Their first three grasps alone (three-grasp trials) leave the translation free.
    info3 = bias_information([t[:3] for t in trials], CELL, "b", (2e-5, 1e-4))
    assert np.sqrt(np.diag(np.linalg.inv(info3)))[3:].min() > 1.0


def test_a_four_grasp_mujoco_episode_gives_four_readings(four):
    from sim.mujoco.episode import Outcome, run_episode
    from sim.mujoco.handover_estimates import measured_grasps

    r = run_episode("l_bar", 0, plan=four, sigma_translation=2e-5, sigma_rotation=1e-4)
    assert r.outcome is Outcome.SUCCESS, r.message
    assert [g.arm for g in r.grasps] == ["a", "b", "a", "b"] and r.grasps[3].holder == "a"
    assert len(r.observations) == 4
    raw = measured_grasps(r.grasps, r.plan, CELL, sigma_translation=2e-5, sigma_rotation=1e-4)
    assert len(raw) == 4 and all(g.T_base_holder is not None for g in raw[1:])
    # The paper's closed form takes three grasps only; the others use all four.
    assert "paper" not in r.estimates and {"exact", "gtsam", "handover_graph"} <= set(r.estimates)
    for name in ("exact", "handover_graph"):
        p, a = se3.relative_error(r.T_ref_object_true, r.estimates[name].T_ref_object)
        assert p < 1e-4 and math.degrees(a) < 0.05, (name, p, a)


def test_every_carry_of_a_held_object_after_a_handover_is_a_slow_carry(along_axes):
    from sim.mujoco.episode import SLOW_CARRIES
    from sim.mujoco.episode_types import EpisodeConfig

    # The y-axis plan needs arm a to re-orient the object before grasp 4 (docs/error_model.md).
    labels = {m.label for p, _ in along_axes for m in p.motions}
    assert "a: carry to handover 4" in labels
    carries = {x for x in labels if "carry to handover" in x and not x.endswith(" 2")}
    assert carries <= set(SLOW_CARRIES), carries - set(SLOW_CARRIES)
    cfg = EpisodeConfig()
    assert {k: getattr(cfg, f) for k, f in SLOW_CARRIES.items()} == {
        "a: carry to handover 2": 0.5, "b: carry to handover 3": 0.1,
        "a: carry to handover 4": 0.1}
    assert max(cfg.first_carry_speed, cfg.carry_speed, cfg.fourth_carry_speed) < cfg.joint_speed


def test_the_plan_pictures_show_all_four_grasps(four, tmp_path):
    import trimesh

    from planning.plan_visual import export_plan_glb, plan_figure, plan_scene

    plan, _ = four
    scene = trimesh.load(export_plan_glb(plan, CELL, PART.mesh, tmp_path / "four.glb"))
    assert len(scene.geometry) == 4 * (2 + 2 * 12)
    fig = plan_figure(plan, CELL, PART.mesh)
    assert [ax.get_title() for ax in fig.axes][-1] == "grasp 4: arm b (object held by arm a)"
    assert len(fig.axes) == 4
    with pytest.raises(ConfigError, match=r"step must be an integer 0 \.\. 3 .*got 4"):
        plan_scene(plan, CELL, PART.mesh, step=4)
