"""The straight jaw line of an approach (planning.straight_line) and its use in the episode."""

import numpy as np
import pytest

from estimator import se3
from planning.dual_arm import DualArmCell
from planning.errors import ConfigError
from planning.straight_line import straight_line_waypoints


@pytest.fixture(scope="module")
def cell() -> DualArmCell:
    return DualArmCell()


def _approach_pair(cell: DualArmCell, arm: str, rng: np.random.Generator
                   ) -> tuple[np.ndarray, np.ndarray]:
    """A reachable grasp pose, downward jaw, and the pose 60 mm back along its approach axis."""
    p = cell.T_world_base[arm][:3, 3]
    for _ in range(100):
        yaw = rng.uniform(-np.pi, np.pi)
        c, s = np.cos(yaw), np.sin(yaw)
        R = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])  # z down
        target = p + np.array([rng.uniform(-0.35, 0.35), rng.uniform(-0.35, 0.35), 0.0])
        target[2] = rng.uniform(0.05, 0.25)
        T_grasp = se3.make_pose(R, target)
        T_back = T_grasp @ se3.make_pose(np.eye(3), np.array([0.0, 0.0, -0.06]))
        q, ok = cell.ik_grasp(arm, np.stack([T_grasp, T_back]))
        both = ok[0] & ok[1]
        if both.any():
            k = int(np.flatnonzero(both)[0])
            return q[1, k], q[0, k]
    raise AssertionError("no reachable approach found")


def test_every_waypoint_is_on_the_line_and_the_ends_are_the_given_angles(cell):
    rng = np.random.default_rng(20261223)
    for arm in cell.arms:
        for _ in range(5):
            q_from, q_to = _approach_pair(cell, arm, rng)
            path = straight_line_waypoints(cell, arm, q_from, q_to)
            assert path is not None
            np.testing.assert_array_equal(path[0], q_from)
            np.testing.assert_array_equal(path[-1], q_to)
            T0, T1 = cell.fk_grasp(arm, q_from), cell.fk_grasp(arm, q_to)
            T = cell.fk_grasp(arm, path)
            d = T1[:3, 3] - T0[:3, 3]
            rel = T[:, :3, 3] - T0[:3, 3]
            off_line = np.linalg.norm(rel - np.outer(rel @ d / (d @ d), d), axis=1)
            assert off_line.max() < 1e-9
            along = rel @ d / np.linalg.norm(d)
            assert np.all(np.diff(along) > 0) and np.diff(along).max() <= 1e-3 + 1e-12
            # Same rotation at both ends: every waypoint keeps it.
            assert np.abs(T[:, :3, :3] - T0[:3, :3]).max() < 1e-9
            # The joint-space interpolation it replaces leaves the line by millimetres.
            u = np.linspace(0.0, 1.0, 61)[:, None]
            Tj = cell.fk_grasp(arm, q_from + u * (q_to - q_from))
            relj = Tj[:, :3, 3] - T0[:3, 3]
            assert np.linalg.norm(relj - np.outer(relj @ d / (d @ d), d), axis=1).max() > 1e-5


def test_no_motion_is_one_segment_and_a_jump_between_branches_gives_none(cell):
    arm = cell.arms[0]
    q_from, _ = _approach_pair(cell, arm, np.random.default_rng(5))
    path = straight_line_waypoints(cell, arm, q_from, q_from)
    assert path is not None and len(path) == 2
    # A far motion whose waypoints cannot stay within a tiny joint step: None, not a jump.
    q_end = q_from + np.array([0.0, 0.5, -0.5, 0.0, 0.0, 0.0])
    assert straight_line_waypoints(cell, arm, q_from, q_end, max_joint_step=1e-4) is None
    assert straight_line_waypoints(cell, arm, q_from, q_end) is not None


@pytest.mark.parametrize("kwargs", [{"spacing": 0.0}, {"spacing": float("nan")},
                                    {"max_joint_step": -1.0}, {"spacing": True}])
def test_bad_settings_are_named(cell, kwargs):
    q = np.zeros(6)
    with pytest.raises(ConfigError, match=next(iter(kwargs))):
        straight_line_waypoints(cell, cell.arms[0], q, q, **kwargs)


def test_bad_angle_shapes_are_named(cell):
    with pytest.raises(ConfigError, match=r"shape \(6,\)"):
        straight_line_waypoints(cell, cell.arms[0], np.zeros(5), np.zeros(6))


def test_a_straight_approach_keeps_the_open_finger_off_a_part_placed_off_centre():
    """stepped_block seed 604: placed 3.4 mm off along grasp 1's jaw axis (40 mm part, 50 mm
    opening). In joint space the jaw's path left the line by 2.6 mm and the open finger hit the
    face and pushed the part out of the jaws; on the straight line it seats."""
    from sim.mujoco.episode import Outcome, run_episode

    straight = run_episode("stepped_block", 604)
    assert straight.outcome is Outcome.SUCCESS, straight.message
    curved = run_episode("stepped_block", 604, straight_approach=False)
    assert curved.outcome is Outcome.NO_CONTACT
    assert "arm 'a'" in curved.message and "1 pad(s)" in curved.message
