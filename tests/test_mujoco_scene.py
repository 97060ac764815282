import dataclasses

import mujoco
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from estimator import se3
from planning.dual_arm import DualArmCell
from planning.gripper import HandE
from planning.objects import diamond_l, l_bar
from planning.paper_grasps import paper_grasps
from planning.ur_kinematics import URKinematics
from sim.errors import SceneError
from sim.mujoco.contact import ContactSettings
from sim.mujoco.controller import JointServo, external_wrench
from sim.mujoco.convex import convex_parts
from sim.mujoco.scene import (
    SceneIndex,
    body_pose,
    cell_xml,
    floating_hand_xml,
    object_model,
    site_pose,
)


@pytest.fixture(scope="module")
def lbar_model():
    return object_model(l_bar())


@pytest.mark.parametrize("make", [l_bar, diamond_l])
def test_builtin_objects_split_exactly_into_convex_parts(make):
    mesh = make()
    dec = convex_parts(mesh)
    assert dec.exact
    assert len(dec.parts) <= 3
    assert sum(p.volume for p in dec.parts) == pytest.approx(mesh.volume, rel=1e-9)
    for p in dec.parts:
        assert p.is_watertight
        assert p.convex_hull.volume == pytest.approx(p.volume, rel=1e-6)
    # The union covers the notch correctly: points in the notch are outside every part.
    notch = np.array([[0.0, -0.05, 0.06]])
    assert not any(trimesh.convex.hull_points(p) is None or p.contains(notch)[0]
                   for p in dec.parts)


def test_l_bar_parts_are_the_two_boxes():
    bounds = sorted(np.round(p.bounds, 6).tolist() for p in convex_parts(l_bar()).parts)
    assert bounds == [[[-0.0125, -0.1125, 0.0], [0.0125, 0.0125, 0.025]],
                      [[-0.0125, -0.0125, 0.025], [0.0125, 0.0125, 0.1]]]


def test_smooth_mesh_falls_back_to_coacd():
    torus = trimesh.creation.torus(0.05, 0.015)
    dec = convex_parts(torus)
    assert dec.method == "coacd" and not dec.exact
    assert len(dec.parts) >= 4  # a ring needs several convex pieces around its hole
    for p in dec.parts:
        assert p.is_watertight and p.volume > 0
        assert p.convex_hull.volume == pytest.approx(p.volume, rel=1e-6)
    # Convex hulls of the pieces cover the ring and do not fill its hole.
    assert sum(p.volume for p in dec.parts) == pytest.approx(torus.volume, rel=0.15)
    assert not any(p.contains([[0.0, 0.0, 0.0]])[0] for p in dec.parts)
    with pytest.raises(SceneError, match="exact plane cuts cannot split"):
        convex_parts(torus, method="exact")


def test_coacd_on_a_polyhedron_approximates_the_exact_parts():
    mesh = l_bar()
    exact, approx = convex_parts(mesh), convex_parts(mesh, method="coacd")
    assert exact.method == "exact" and approx.method == "coacd"
    assert sum(p.volume for p in approx.parts) == pytest.approx(mesh.volume, rel=2e-3)
    notch = np.array([[0.0, -0.05, 0.06]])
    assert not any(p.contains(notch)[0] for p in approx.parts)


def test_unknown_decomposition_method_is_named():
    with pytest.raises(SceneError, match="'voxel'"):
        convex_parts(l_bar(), method="voxel")


def test_open_mesh_is_rejected():
    box = trimesh.creation.box()
    box.faces = box.faces[:-1]
    with pytest.raises(SceneError, match="watertight"):
        convex_parts(box)


def test_pinocchio_and_mujoco_forward_kinematics_agree(lbar_model):
    cell = DualArmCell()
    model = mujoco.MjModel.from_xml_string(cell_xml(lbar_model, np.eye(4), cell=cell))
    data = mujoco.MjData(model)
    kin = URKinematics(gripper=cell.gripper, params=cell.params)
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(20):
        for arm in cell.arms:
            ix = SceneIndex.of(model, arm + "_")
            q = rng.uniform(-np.pi, np.pi, size=6)
            data.qpos[ix.qpos] = q
            mujoco.mj_kinematics(model, data)
            T_pin = cell.T_world_base[arm] @ kin.fk_pinocchio(q, frame="grasp")
            worst = max(worst, float(np.max(np.abs(T_pin - site_pose(model, data,
                                                                        ix.grasp_site)))))
            assert np.allclose(cell.fk_grasp(arm, q), T_pin, atol=1e-12)
    assert worst < 1e-9


def test_scene_has_object_mass_and_coupled_fingers(lbar_model):
    model = mujoco.MjModel.from_xml_string(cell_xml(lbar_model, np.eye(4)))
    assert model.body("object").mass[0] == pytest.approx(2700 * 125e-6)
    assert model.neq == 2
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC


def test_gravity_compensated_wrench_is_zero_without_contact(lbar_model):
    cell = DualArmCell()
    T = np.eye(4)
    T[:3, 3] = cell.pick_center
    model = mujoco.MjModel.from_xml_string(cell_xml(lbar_model, T, cell=cell))
    data = mujoco.MjData(model)
    servos = {}
    for arm in cell.arms:
        ix = SceneIndex.of(model, arm + "_")
        data.qpos[ix.qpos] = cell.q_home[arm]
    mujoco.mj_forward(model, data)
    for arm in cell.arms:
        servos[arm] = JointServo(model, SceneIndex.of(model, arm + "_"))
        servos[arm].q_target = cell.q_home[arm].copy()
        servos[arm].tune(data)
    for _ in range(500):
        for s in servos.values():
            s.apply(data)
        mujoco.mj_step(model, data)
    for arm in cell.arms:
        ix = SceneIndex.of(model, arm + "_")
        raw = data.sensordata[ix.force]
        assert np.linalg.norm(raw) == pytest.approx(ix.hand_mass * 9.81, rel=1e-3)
        assert np.abs(external_wrench(model, data, ix)).max() < 1e-3
        assert np.abs(data.qpos[ix.qpos] - cell.q_home[arm]).max() < 1e-6


def _hold_creep(obj, settings, seconds=1.0, grip=40.0, start=0.0):
    """Object motion in a mocap hand from ``start`` to ``start + seconds`` after closing."""
    T_og = paper_grasps("l_bar")[0]
    model = mujoco.MjModel.from_xml_string(
        floating_hand_xml(obj, np.eye(4), T_og, settings=settings))
    data = mujoco.MjData(model)
    ix = SceneIndex.of(model, "h_", arm=False)
    body = model.body("object").id
    data.qpos[ix.finger_qpos] = 0.02
    n0 = round((0.4 + start) / settings.timestep)
    n1 = n0 + round(seconds / settings.timestep)
    rel = []
    for i in range(n1):
        data.ctrl[ix.finger_ctrl] = -grip
        mujoco.mj_step(model, data)
        if i in (n0 - 1, n1 - 1):
            rel.append(se3.inverse(body_pose(data, ix.hand_body)) @ body_pose(data, body))
    E = se3.inverse(rel[0]) @ rel[1]
    return np.linalg.norm(E[:3, 3]) * 1e3, np.degrees(Rotation.from_matrix(E[:3, :3]).magnitude())


def test_noslip_removes_the_creep_of_a_held_object(lbar_model):
    # The soft pad contacts settle by about a micrometre in the first second after closing;
    # creep is what continues after that (docs/simulation.md, "Contact settings, measured").
    chosen = ContactSettings()
    settle_mm, settle_deg = _hold_creep(lbar_model, chosen)
    creep_mm, creep_deg = _hold_creep(lbar_model, chosen, start=1.0)
    assert settle_mm < 2e-3 and settle_deg < 2e-3
    assert creep_mm < 5e-4 and creep_deg < 5e-4
    without = dataclasses.replace(chosen, noslip_iterations=0)
    bad_mm, bad_deg = _hold_creep(lbar_model, without, start=1.0)
    assert bad_mm > 0.02 and bad_deg > 0.01


def test_collision_back_end_is_native_by_default_and_libccd_on_request(lbar_model):
    T_og = paper_grasps("l_bar")[0]
    bit = int(mujoco.mjtDisableBit.mjDSBL_NATIVECCD)
    for native in (True, False):
        xml = floating_hand_xml(lbar_model, np.eye(4), T_og,
                                settings=ContactSettings(native_ccd=native))
        model = mujoco.MjModel.from_xml_string(xml)
        assert bool(model.opt.disableflags & bit) is (not native)
    assert ContactSettings().native_ccd


def test_bad_contact_settings_are_rejected():
    with pytest.raises(SceneError, match="cone"):
        ContactSettings(cone="round")
    with pytest.raises(SceneError, match="condim"):
        ContactSettings(pad_condim=5)


def _pinched_width(width, friction, yaw_deg=1.0, seconds=0.5):
    """Opening, m, of a mocap hand squeezing a box turned ``yaw_deg`` between its pads."""
    box = object_model(trimesh.creation.box((0.04, width, 0.02)))
    T_world_object = np.eye(4)
    T_world_object[:3, :3] = Rotation.from_euler("z", yaw_deg, degrees=True).as_matrix()
    settings = ContactSettings(friction=friction)
    model = mujoco.MjModel.from_xml_string(
        floating_hand_xml(box, T_world_object, np.eye(4), settings=settings, gravity=False))
    data = mujoco.MjData(model)
    ix = SceneIndex.of(model, "h_", arm=False)
    data.qpos[ix.finger_qpos] = 0.5 * width + 1.5e-3
    for _ in range(round(seconds / settings.timestep)):
        data.ctrl[ix.finger_ctrl] = -40.0
        mujoco.mj_step(model, data)
    return 2.0 * float(data.qpos[ix.finger_qpos].mean())


@pytest.mark.parametrize("width", [0.025, 0.03, 0.04])
def test_a_pinched_part_seats_only_below_the_pad_friction_limit(width):
    # Flat pads of width 2a closing on a part turned in their plane pinch it on two edges; it
    # turns flat only if the friction is below 2a/w (docs/simulation.md, "Why parts stayed
    # pinched and turned in the holder"). The default pad friction is below it for w <= 40 mm.
    limit = HandE().pad_width / width
    seated = _pinched_width(width, (limit - 0.05, 0.004, 1e-4))
    pinched = _pinched_width(width, (limit + 0.05, 0.004, 1e-4))
    assert abs(seated - width) < 3e-5
    assert pinched - width > 6e-5
    default = ContactSettings().friction
    assert default[0] < limit
    assert abs(_pinched_width(width, default) - width) < 3e-5
