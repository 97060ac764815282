"""UR3e description and kinematics: MJCF = DH (pinocchio and MuJoCo), analytic IK round trips."""

from __future__ import annotations

import numpy as np
import pytest

from planning.errors import PlanningError, UnreachablePoseError
from planning.gripper import HandE
from planning.robot_description import (
    ARM_JOINTS,
    UR3E,
    arm_mjcf,
    joint_names,
)
from planning.ur_kinematics import URKinematics, closest_equivalent, dh_fk, ur_ik, wrap_to_pi


def _dh_reference(q: np.ndarray) -> np.ndarray:
    """The textbook DH product, written out independently of the library."""
    T = np.eye(4)
    for i in range(6):
        ct, st = np.cos(q[i]), np.sin(q[i])
        ca, sa = np.cos(UR3E.alpha[i]), np.sin(UR3E.alpha[i])
        A = np.array([
            [ct, -st * ca, st * sa, UR3E.a[i] * ct],
            [st, ct * ca, -ct * sa, UR3E.a[i] * st],
            [0.0, sa, ca, UR3E.d[i]],
            [0.0, 0.0, 0.0, 1.0],
        ])
        T = T @ A
    return T


@pytest.fixture(scope="module")
def kin() -> URKinematics:
    return URKinematics(gripper=HandE())


def _random_q(rng: np.random.Generator, n: int) -> np.ndarray:
    lower, upper = np.array(UR3E.lower), np.array(UR3E.upper)
    return rng.uniform(lower, upper, size=(n, 6))


def test_dh_fk_matches_textbook_product(rng):
    q = _random_q(rng, 50)
    T = dh_fk(q)
    for k in range(len(q)):
        np.testing.assert_allclose(T[k], _dh_reference(q[k]), atol=1e-12)


def test_pinocchio_model_from_mjcf_equals_dh_chain(kin, rng):
    assert kin.model.nq == 6
    assert [kin.model.names[i] for i in range(1, 7)] == list(ARM_JOINTS)
    T_flange_grasp = HandE().T_flange_grasp
    for q in _random_q(rng, 200):
        T_ref = _dh_reference(q)
        np.testing.assert_allclose(kin.fk_pinocchio(q, frame="flange"), T_ref, atol=1e-9)
        np.testing.assert_allclose(kin.fk_pinocchio(q, frame="grasp"), T_ref @ T_flange_grasp,
                                   atol=1e-9)


def test_pinocchio_model_limits_and_efforts(kin):
    np.testing.assert_allclose(kin.model.lowerPositionLimit, UR3E.lower)
    np.testing.assert_allclose(kin.model.upperPositionLimit, UR3E.upper)
    assert kin.model.upperPositionLimit[2] == pytest.approx(np.pi)
    np.testing.assert_allclose(kin.model.effortLimit, [56, 56, 28, 12, 12, 12])
    masses = [kin.model.inertias[i].mass for i in range(1, 7)]
    # The hand (body + two fingers, locked) is lumped into wrist 3 by the reduced model.
    np.testing.assert_allclose(masses[:5], UR3E.masses[:5])
    assert masses[5] == pytest.approx(UR3E.masses[5] + 0.86 + 2 * 0.038)


def test_mujoco_loads_the_same_kinematics(rng):
    mujoco = pytest.importorskip("mujoco")
    gripper = HandE()
    model = mujoco.MjModel.from_xml_string(arm_mjcf(prefix="r_", gripper=gripper))
    data = mujoco.MjData(model)
    assert model.nq == 8 and model.nu == 8 and model.nsensor == 2
    qadr = [model.joint(n).qposadr[0] for n in joint_names("r_")]
    tcp, ft = model.site("r_grasp").id, model.site("r_ft").id
    for q in _random_q(rng, 50):
        data.qpos[:] = 0.0
        data.qpos[qadr] = q
        mujoco.mj_kinematics(model, data)
        T_ref = _dh_reference(q)
        np.testing.assert_allclose(data.site_xpos[ft], T_ref[:3, 3], atol=1e-9)
        np.testing.assert_allclose(data.site_xmat[ft].reshape(3, 3), T_ref[:3, :3], atol=1e-9)
        T_grasp = T_ref @ gripper.T_flange_grasp
        np.testing.assert_allclose(data.site_xpos[tcp], T_grasp[:3, 3], atol=1e-9)
    # The finger slide joints open the pads symmetrically, half the width each.
    data.qpos[:] = 0.0
    for name in ("r_finger_left_joint", "r_finger_right_joint"):
        data.qpos[model.joint(name).qposadr[0]] = 0.02
    mujoco.mj_kinematics(model, data)
    left = data.xpos[model.body("r_finger_left").id]
    right = data.xpos[model.body("r_finger_right").id]
    gap = np.linalg.norm(right - left) - gripper.finger_thickness
    assert gap == pytest.approx(0.04, abs=1e-12)


def test_ik_round_trip_on_1000_reachable_poses(rng):
    q = _random_q(rng, 1000)
    T = dh_fk(q)
    sol, valid = ur_ik(T)
    assert sol.shape == (1000, 8, 6) and valid.shape == (1000, 8)
    assert valid.any(axis=1).all()
    err = np.abs(dh_fk(sol) - T[:, None]).max(axis=(-1, -2))
    assert err[valid].max() < 1e-10
    # The configuration that generated each pose is among the branches (up to 2 pi).
    found = np.abs(wrap_to_pi(sol - q[:, None])).max(axis=-1)
    found = np.where(valid, found, np.inf).min(axis=1)
    assert found.max() < 1e-8
    assert valid.sum() / valid.size > 0.7  # most poses have all 8 branches
    lower, upper = np.array(UR3E.lower), np.array(UR3E.upper)
    assert np.all((sol[valid] >= lower) & (sol[valid] <= upper))


def test_ik_agrees_with_pinocchio_fk(kin, rng):
    q = _random_q(rng, 40)
    T_grasp = kin.fk_grasp(q)
    sol, valid = kin.ik_grasp(T_grasp)
    for k in range(len(q)):
        for qq in sol[k][valid[k]]:
            np.testing.assert_allclose(kin.fk_pinocchio(qq, frame="grasp"), T_grasp[k], atol=1e-10)


def test_ik_exact_at_the_wrist_singularity(rng):
    q = _random_q(rng, 200)
    q[:, 4] = 0.0
    T = dh_fk(q)
    sol, valid = ur_ik(T)
    assert valid.any(axis=1).mean() > 0.9
    err = np.abs(dh_fk(sol) - T[:, None]).max(axis=(-1, -2))
    assert err[valid].max() < 1e-10


def test_single_pose_ik_and_unreachable_error(kin, rng):
    q = _random_q(rng, 1)[0]
    sols = kin.ik_grasp_single(kin.fk_grasp(q))
    assert sols.ndim == 2 and sols.shape[1] == 6 and len(sols) >= 1
    T = np.eye(4)
    T[:3, 3] = (3.0, 0.0, 0.2)
    with pytest.raises(UnreachablePoseError, match=r"from the shoulder, reach 0\.4") as info:
        kin.ik_grasp_single(T)
    assert isinstance(info.value, PlanningError)
    _, valid = kin.ik_grasp(T[None])
    assert not valid.any()


def test_closest_equivalent_keeps_the_configuration():
    q = np.array([3.0, -3.0, 3.0, 0.1, -0.1, 0.0])
    ref = np.array([-3.0, 3.0, -3.0, 6.0, -6.0, 4.0])
    out = closest_equivalent(q, ref)
    np.testing.assert_allclose(dh_fk(out), dh_fk(q), atol=1e-12)
    # Elbow (+-pi) and 0.1 + 2 pi (> 2 pi) have no nearer equivalent inside the limits.
    np.testing.assert_allclose(out, [3.0 - 2 * np.pi, -3.0 + 2 * np.pi, 3.0, 0.1, -0.1, 2 * np.pi])
