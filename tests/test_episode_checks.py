"""Issue 11, class 8: MuJoCo episodes that once ended SUCCESS with the estimate far off.

The two reproducers, each checked against MuJoCo's truth (what moved) and against the
post-episode checks (which see it from the finger encoders and the pads' contacts, never the
object's pose). The rate over fresh seeds is measured in ``docs/simulation.md``.
"""

import dataclasses
import math

import numpy as np

from planning.dual_arm import DualArmCell
from planning.objects import l_bar
from sim.mujoco.contact import ContactSettings
from sim.mujoco.episode import EpisodeConfig, Outcome, plan_episode, run_episode
from sim.mujoco.episode_setup import part_of

FIVE_MM = {"placement_sigma_position": 0.005, "placement_sigma_yaw": math.radians(5)}
#: The episode options of 2026-12-23 that have new defaults since: the first plan found, 9 mm
#: receiving openings, the carry from the table at the motions' speed.
OF_2026_12_23 = {"plan_improve_expansions": 0, "handover_opening": 0.009,
                 "first_carry_speed": 1.5}


def _plan_of_2026_12_23(obj: str, seed: int, **config):
    """The plan ``run_episode(obj, seed, **config)`` made with the belief samples of that day.

    The belief's samples are whitened since 2026-12-24, which changes the plans at these seeds;
    the reproducers keep the plans they were found with.
    """
    options = EpisodeConfig(**config).plan_options()
    options["belief"] = dataclasses.replace(options["belief"], whiten=False)
    part = part_of(obj)
    return plan_episode(part.mesh, DualArmCell(), np.random.default_rng(seed),
                        T_table_object=part.T_table_object, **options)


def test_a_grasp_closed_on_the_edges_ends_off_face():
    # L bar, seed 100030, 5 mm / 5 deg: the table yaw was 13.8 deg, grasp 1 closed on the
    # bar's edges. It used to end SUCCESS with every estimate 1.0 mm / 12.6 deg off. With the
    # pad friction of 1.0 it was made with: at the default 0.5 the bar seats and the episode
    # succeeds (docs/simulation.md, "Why parts stayed pinched and turned in the holder").
    # Its grasp 3 was approached at the 50 mm of grasp 1 (the executor's opening of that day),
    # the receiving opening that gives now.
    config = {**FIVE_MM, **OF_2026_12_23, "handover_opening": 0.0125,
              "contact": ContactSettings(friction=(1.0, 0.008, 1e-4))}
    r = run_episode("l_bar", 100030, plan=_plan_of_2026_12_23("l_bar", 100030, **config),
                    **config)
    assert r.outcome is Outcome.OFF_FACE and "grasp 1" in r.message
    assert r.checks.width_error[0] > 2e-3 and r.checks.width_error[2] > 4e-3
    assert abs(r.checks.width_error[1]) < 1e-4  # grasp 2 conformed on its faces
    assert r.estimates == {}
    # The truth: grasp 1's pads are turned 13.8 deg about the approach axis on the object.
    g = r.grasps[0]
    R_obj_jaw = g.T_world_object_true[:3, :3].T @ g.T_world_grasp_true[:3, :3]
    R_planned = r.plan.steps[0].grasp.T_object_grasp[:3, :3]
    turn = math.degrees(math.acos(np.clip((np.trace(R_planned.T @ R_obj_jaw) - 1) / 2, -1, 1)))
    assert turn > 10.0


def test_a_slide_in_the_holding_hand_between_readings_ends_slipped():
    # Found on the diamond L (seed 100043, no placement error, planner of 2026-12-15): hand b
    # crept 0.58 mm along its pads while carrying the object to handover 3, and the episode
    # ended SUCCESS with the estimate 0.47 mm off. That plan is no longer the one the search
    # finds first, so the same creep is made here on purpose: pad friction 0.08 (0.5 is the
    # default) on the L bar's seed-1 plan lets hand b creep between grasps 2 and 3 by less than
    # the 1 mm at which MuJoCo's truth would call it a slip, and only the pads sense it.
    cell = DualArmCell()
    plan = plan_episode(l_bar(), cell, np.random.default_rng(1))
    creep = ContactSettings(friction=(0.08, 4e-3, 1e-6), object_friction=(0.08, 4e-3, 1e-6))
    # The closings at the speed of that day (0.05 m/s; now 0.025 on a held part) push hand b's
    # part as they did then.
    r = run_episode("l_bar", seed=1, plan=plan, contact=creep, joint_speed=2.5,
                    settle_time=0.1, min_motion_time=0.2, handover_finger_speed=0.05)
    assert r.outcome is Outcome.SLIPPED and "sensed" in r.message
    assert r.checks.holder_slide[2] > 2.5e-4 and np.all(np.abs(r.checks.width_error) < 1e-4)
    assert 0.5e-3 < r.slip[0] < 1e-3  # MuJoCo's truth: moved, below the 1 mm truth threshold


def test_a_turn_in_the_holding_hand_the_slide_sensor_misses_ends_slipped():
    # Diamond L, seed 500014, 5 mm / 5 deg (2026-12-23): hand a's closing of grasp 3 turned the
    # part 0.38 deg in hand b's pads about the contact centre. The mean slide at the contacts
    # stayed at 0.04 mm, the episode ended SUCCESS and the estimate was 0.69 mm / 0.19 deg off.
    # That closing ran at 0.05 m/s, kept here to make the turn (the default, 0.025 m/s on a
    # held part, does not turn it: the next test).
    config = {**FIVE_MM, **OF_2026_12_23, "handover_finger_speed": 0.05}
    r = run_episode("diamond_l", 500014, plan=_plan_of_2026_12_23("diamond_l", 500014, **config),
                    **config)
    assert r.outcome is Outcome.SLIPPED and "turning" in r.message, r.message
    assert r.checks.holder_slide[2] < 2.5e-4  # the slide sensor alone passes it
    # The sensor reads what MuJoCo's truth says the part did in hand b during that closing.
    truth = r.grasps[2].holder_disturbance[1]
    assert truth > math.radians(0.3)
    assert abs(r.checks.holder_turn[2] - truth) < 0.05 * truth


def test_closing_slowly_on_a_held_part_does_not_turn_it():
    # The episode above at the default handover_finger_speed: the first pad's push no longer
    # turns the part in hand b, and the estimate is at the usual accuracy.
    config = {**FIVE_MM, **OF_2026_12_23}
    r = run_episode("diamond_l", 500014, plan=_plan_of_2026_12_23("diamond_l", 500014, **config),
                    **config)
    assert r.outcome is Outcome.SUCCESS, r.message
    assert r.grasps[2].holder_disturbance[1] < math.radians(0.03)  # 0.38 deg at 0.05 m/s
    D = np.linalg.inv(r.T_ref_object_true) @ r.estimates["gtsam"].T_ref_object
    assert np.linalg.norm(D[:3, 3]) < 1e-4
