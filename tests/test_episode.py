import math
import os

# The GL back end is read when mujoco is first imported; egl works headless.
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import estimator
from estimator import se3
from planning.dual_arm import DualArmCell
from planning.objects import l_bar
from sim.mujoco.episode import EpisodeConfig, Outcome, plan_episode, run_episode
from sim.mujoco.episode_setup import part_of

SEED = 1
# A shorter episode than the default: faster joints, shorter settling.
FAST = {"joint_speed": 2.5, "settle_time": 0.1, "min_motion_time": 0.2}


@pytest.fixture(scope="module")
def plan():
    return plan_episode(l_bar(), DualArmCell(), np.random.default_rng(SEED))


@pytest.fixture(scope="module")
def admittance_run(plan):
    return run_episode("l_bar", seed=SEED, plan=plan, **FAST)


def _error(T_true, T_est):
    E = se3.inverse(T_true) @ T_est
    return float(np.linalg.norm(E[:3, 3])), float(Rotation.from_matrix(E[:3, :3]).magnitude())


def test_l_bar_episode_succeeds_and_exact_estimate_matches_truth(admittance_run):
    r = admittance_run
    assert r.outcome is Outcome.SUCCESS, r.message
    assert len(r.observations) == 3
    assert set(r.estimates) == set(estimator.METHODS) | {"handover_graph"}
    dp, dr = _error(r.T_ref_object_true, r.estimates["exact"].T_ref_object)
    assert dp < 0.2e-3 and dr < math.radians(0.1), (dp * 1e3, math.degrees(dr))


def test_measured_jaw_poses_come_from_encoders_and_match_mujoco(admittance_run):
    for g in admittance_run.grasps:
        assert np.abs(g.T_world_grasp - g.T_world_grasp_true).max() < 1e-9
        assert g.converged


def test_observations_are_chained_in_the_first_jaw_frame(admittance_run):
    r = admittance_run
    obs = r.observations
    np.testing.assert_allclose(obs[0].T_ref_grasp, np.eye(4))
    g1, g2 = r.grasps[0], r.grasps[1]
    expected = se3.inverse(g2.T_world_holder) @ g2.T_world_grasp
    np.testing.assert_allclose(obs[1].T_ref_grasp, expected, atol=1e-12)
    # The truth is consistent with the pinned grasp-1 relation: jaw 1 holds the object.
    e = estimator.grasp_error(r.T_ref_object_true, obs[0])
    assert np.abs(e[list(estimator.PINNED)]).max() < 5e-4
    assert g1.mode == "position" and g2.mode == "admittance"


def test_same_seed_gives_the_same_result(plan, admittance_run):
    again = run_episode("l_bar", seed=SEED, plan=plan, **FAST)
    assert again.outcome is admittance_run.outcome
    for a, b in zip(again.observations, admittance_run.observations, strict=True):
        np.testing.assert_array_equal(a.T_ref_grasp, b.T_ref_grasp)
    np.testing.assert_array_equal(again.T_ref_object_true, admittance_run.T_ref_object_true)


def test_admittance_disturbs_the_held_object_less_than_position_control(plan, admittance_run):
    stiff = run_episode("l_bar", seed=SEED, plan=plan, admittance=False, **FAST)
    # Same plan, same placement: only the receiving hand's control differs.
    adm3, pos3 = admittance_run.grasps[2], stiff.grasps[2]
    assert pos3.holder_disturbance[0] > 3 * adm3.holder_disturbance[0]
    assert pos3.holder_disturbance[1] > 3 * adm3.holder_disturbance[1]
    assert pos3.peak_force > 1.5 * adm3.peak_force
    # The push moves the object in the holding hand, which corrupts the chained grasp 3.
    assert stiff.slip[0] > 10 * admittance_run.slip[0]
    if stiff.outcome is Outcome.SUCCESS:
        err_stiff = _error(stiff.T_ref_object_true, stiff.estimates["exact"].T_ref_object)
        err_adm = _error(admittance_run.T_ref_object_true,
                         admittance_run.estimates["exact"].T_ref_object)
        assert err_stiff[0] > err_adm[0] and err_stiff[1] > err_adm[1]
    else:
        # The push moved the object in b (SLIPPED) or tilted it in b's pads, which then hold
        # it wider than planned at grasp 3's reading (OFF_FACE, issue 11's width check).
        assert stiff.outcome in (Outcome.SLIPPED, Outcome.OFF_FACE)


def test_too_low_friction_is_reported_as_a_failure(plan):
    from sim.mujoco.contact import ContactSettings

    slippery = ContactSettings(friction=(0.02, 1e-4, 1e-6), object_friction=(0.02, 1e-4, 1e-6))
    r = run_episode("l_bar", seed=SEED, plan=plan, contact=slippery, **FAST)
    assert r.outcome in (Outcome.DROPPED, Outcome.SLIPPED)
    assert r.estimates == {}
    assert r.message


def test_bad_object_is_rejected():
    from sim.errors import SimConfigError

    with pytest.raises(SimConfigError, match="obj"):
        run_episode("cube")


def test_render_video_and_wrench_plot(plan, admittance_run, tmp_path):
    from sim.mujoco.render import FrameRecorder, gl_available, plot_wrenches, save_video

    png = plot_wrenches(admittance_run, tmp_path / "wrench.png")
    assert png.stat().st_size > 1000
    if not gl_available():
        pytest.skip("no offscreen GL back end (set MUJOCO_GL=egl or osmesa)")
    rec = FrameRecorder(fps=4, width=160, height=120)
    run_episode("l_bar", seed=SEED, plan=plan, on_step=rec, **FAST)
    rec.close()
    assert len(rec.frames) > 10
    assert rec.frames[0].shape == (120, 160, 3) and rec.frames[0].std() > 1
    gif = save_video(rec.frames, tmp_path / "episode.gif", fps=4)
    assert gif.stat().st_size > 1000
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return
    mp4 = save_video(rec.frames, tmp_path / "episode.mp4", fps=4)
    assert mp4.stat().st_size > 1000


def test_a_plan_for_another_cell_ends_in_ik_failed(plan):
    # Arm b's base 3 cm further out: the plan's joint configurations no longer reach its grasps.
    cell = DualArmCell()
    moved = dict(cell.T_world_base)
    moved["b"] = moved["b"].copy()
    moved["b"][1, 3] -= 0.03
    r = run_episode("l_bar", seed=SEED, plan=plan, cell=DualArmCell(T_world_base=moved), **FAST)
    assert r.outcome is Outcome.IK_FAILED
    assert "grasp 2" in r.message and "'b'" in r.message and "30.0" in r.message
    assert r.steps == 0 and r.estimates == {} and r.plan is plan[0]


def test_joint_solver_reports_a_target_it_cannot_reach():
    from planning.ur_kinematics import URKinematics
    from sim.mujoco.admittance import AdmittanceLaw, AdmittanceParams
    from sim.mujoco.controller import CartesianAdmittance

    cell = DualArmCell()
    kin = URKinematics(gripper=cell.gripper, params=cell.params)
    law = AdmittanceLaw(AdmittanceParams.from_natural(
        mass=2.0, inertia=0.01, stiffness=200.0, stiffness_rotation=2.0), 1e-3)
    adm = CartesianAdmittance(kin, law)
    q = cell.q_home["a"]
    adm.start(q)
    adm.update(np.r_[0.0, 0.0, 0.0, 0.0, 0.0, 5.0], np.eye(3))
    assert adm.residual < 1e-9
    far = kin.fk_grasp(q)
    far[:3, 3] += [2.0, 0.0, 0.0]  # 2 m away: beyond the UR3e's 0.5 m reach
    adm.start(q, far)
    adm.update(np.zeros(6), np.eye(3))
    assert adm.residual > 0.1


def test_diamond_l_grasps_conform_and_the_estimate_matches_truth():
    # Seed 1 used to spin in the holding hand while grasp 2 closed (rolling friction saturated
    # the pads' friction cones) and never converged.
    r = run_episode("diamond_l", seed=1, **FAST)
    assert r.outcome is Outcome.SUCCESS, r.message
    assert all(g.converged for g in r.grasps)
    dp, dr = _error(r.T_ref_object_true, r.estimates["exact"].T_ref_object)
    assert dp < 0.5e-3 and dr < math.radians(0.2), (dp * 1e3, math.degrees(dr))


def test_an_episode_the_planner_cannot_certify_ends_before_any_motion():
    # Placed exactly, but planned for a 30 mm / 30 deg belief and asked for 99 %: no plan of
    # the L bar reaches it, so the episode must stop before the first motion and say why.
    r = run_episode("l_bar", seed=SEED, placement_sigma_position=0.0, placement_sigma_yaw=0.0,
                    plan_sigma_position=0.03, plan_sigma_yaw=math.radians(30),
                    plan_belief_samples=8, min_plan_probability=0.99)
    assert r.outcome is Outcome.UNCERTIFIED
    assert "0.990" in r.message and r.grasps == [] and r.steps == 0 and r.sim_time == 0.0
    assert r.plan is not None and r.plan.success_probability < 0.99


def test_prune_search_reaches_the_planner():
    # EpisodeConfig(prune_search=True) plans with HandoverConfig(prune=True): on this seed the
    # gripper pair test drops receivers before they are expanded.
    part = part_of("l_bar")
    plans = {flag: plan_episode(part.mesh, DualArmCell(), np.random.default_rng(SEED),
                                T_table_object=part.T_table_object,
                                **EpisodeConfig(prune_search=flag).plan_options())[0]
             for flag in (False, True)}
    assert EpisodeConfig().plan_options()["prune"] is False
    assert plans[True].expansions < plans[False].expansions
    assert plans[True].success_probability > 0


def test_robust_plan_at_the_default_placement_carries_probabilities(plan):
    # The default episode plans against its own placement model and reports it per step.
    r = run_episode("l_bar", seed=SEED, **FAST)
    assert r.outcome is Outcome.SUCCESS
    assert r.plan.belief.sigma_position == 0.002 and len(r.plan.step_probabilities) == 3
    assert 0.0 < r.plan.success_probability <= 1.0 and len(r.plan.certificate) == 3
    assert plan[0].step_probabilities is None  # the nominal planner reports none
    # The pick opens by approach_opening per side, each receiving hand by handover_opening.
    cfg, stroke = EpisodeConfig(**FAST), DualArmCell().gripper.stroke
    openings = [cfg.approach_opening, cfg.handover_opening, cfg.handover_opening]
    for step, extra in zip(r.plan.steps, openings, strict=True):
        assert step.width_open == pytest.approx(min(stroke, step.grasp.width + 2 * extra))
    # A caller that plans first with the configuration's options gets the episode's plan.
    part = part_of("l_bar")
    again, _ = plan_episode(part.mesh, DualArmCell(), np.random.default_rng(SEED),
                            T_table_object=part.T_table_object, **cfg.plan_options())
    assert [s.grasp.T_object_grasp.tolist() for s in again.steps] == [
        s.grasp.T_object_grasp.tolist() for s in r.plan.steps]
    np.testing.assert_array_equal(again.steps[2].q_grasp, r.plan.steps[2].q_grasp)


def test_each_hand_approaches_at_the_opening_the_planner_checked():
    # Receiving hands planned at 9 mm per side, the pick at 12.5: arm a must narrow from grasp
    # 1's opening to grasp 3's before it approaches grasp 3 (it once kept grasp 1's).
    from sim.mujoco.scene import SceneIndex

    cfg = {**FAST, "handover_opening": 0.009}
    seen: list[tuple[np.ndarray, float]] = []
    index: list[SceneIndex] = []

    def record(model, data):
        if not index:
            index.append(SceneIndex.of(model, "a_"))
        seen.append((data.qpos[index[0].qpos].copy(), 2.0 * data.qpos[index[0].finger_qpos].mean()))

    r = run_episode("l_bar", seed=SEED, on_step=record, **cfg)
    assert r.outcome is Outcome.SUCCESS, r.message
    s1, _, s3 = r.plan.steps
    assert s3.width_open < s1.width_open - 5e-3
    at_approach = [w for q, w in seen if np.max(np.abs(q - s3.q_approach)) < 2e-3]
    assert at_approach, "arm a never reached grasp 3's approach configuration"
    assert np.allclose(at_approach, s3.width_open, atol=3e-4)


def test_a_plan_without_the_executed_motions_is_a_named_error(plan):
    import dataclasses

    from sim.errors import SimConfigError

    plan_, T = plan
    cut = dataclasses.replace(plan_, motions=tuple(m for m in plan_.motions
                                                   if m.label != "a: release 2"))
    with pytest.raises(SimConfigError, match="a: release 2"):
        run_episode("l_bar", seed=SEED, plan=(cut, T), **FAST)
