"""The planner's uncertainty model: belief samples, conformance propagation, robust checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from estimator import kernels, se3
from planning import HandE, group_by_axis, l_bar, plan_grasps, rank_triplets
from planning.dual_arm import DualArmCell
from planning.errors import ConfigError, UncertifiedPlanError
from planning.handover import plan_handover
from planning.plan import HandoverConfig
from planning.shapes import extrude_profile
from planning.types import Grasp
from planning.uncertainty import (
    PlacementBelief,
    RobustChecker,
    conform,
    placement_error,
    propagate,
    step_check,
)
from sim.kinematic import free_part


def _top_grasp(y: float = -0.06, z: float = 0.0125) -> Grasp:
    """Top-down grasp across the L bar's long arm: jaw y = object x, approach = object -z."""
    T = np.eye(4)
    T[:3, :3] = np.column_stack([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    T[:3, 3] = [0.0, y, z]
    return Grasp(T, 0.025)


@pytest.fixture(scope="module")
def checker():
    return RobustChecker(l_bar(), HandE(), approach_distance=0.06)


def test_a_top_grasp_clears_the_table_and_one_from_below_does_not(checker):
    top = _top_grasp()
    assert checker.clears_table(top, 0.05, z_table=0.0)
    T = top.T_object_grasp.copy()
    T[:3, :3] = np.column_stack([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    assert not checker.clears_table(Grasp(T, 0.025), 0.05, z_table=0.0)
    # The same grasp from above clears a table far below and not one above the object.
    assert not checker.clears_table(top, 0.05, z_table=0.02)


def test_physical_limit_is_one_at_no_placement_error_and_falls_with_it():
    from sim.studies.levels import Level
    from sim.studies.robustness import physical_limit

    assert physical_limit("l_bar", Level(0.0, 0.0), samples=8) == 1.0
    wide = physical_limit("l_bar", Level(0.03, math.radians(20)), samples=64)
    assert 0.0 < wide < 0.9


def test_gaussian_belief_is_antithetic_and_box_contains_its_corners():
    g = PlacementBelief(0.002, 0.01, n_samples=40).unit_samples()
    np.testing.assert_allclose(g.mean(axis=0), 0.0, atol=1e-15)
    # Whitened: the spread along every direction of [x, y, yaw] is the belief's.
    np.testing.assert_allclose(g.T @ g / len(g), np.eye(3), atol=1e-12)
    np.testing.assert_array_equal(g, PlacementBelief(0.002, 0.01, n_samples=40).unit_samples())
    assert len(PlacementBelief(0.002, 0.01, n_samples=3).unit_samples()) == 3
    plain = PlacementBelief(0.002, 0.01, n_samples=40, whiten=False).unit_samples()
    assert np.abs(plain.T @ plain / len(plain) - np.eye(3)).max() > 0.05  # the draws as drawn
    b = PlacementBelief(0.002, 0.01, kind="box", n_samples=10).unit_samples()
    assert len(b) == 24 and np.abs(b).max() <= 1.0
    assert {tuple(c) for c in b[:8]} == {(x, y, z) for x in (-1, 1) for y in (-1, 1)
                                          for z in (-1, 1)}
    E = PlacementBelief(0.002, 0.01, kind="box").errors(scale=2.0)
    assert np.abs(E[:, :2, 3]).max() == pytest.approx(0.004)
    np.testing.assert_allclose(E[:, 2, 3], 0.0)  # the table pins z


@pytest.mark.parametrize("bad", [{"sigma_position": -1.0}, {"kind": "uniform"},
                                 {"n_samples": 0}, {"sigma_yaw": math.nan}, {"whiten": "yes"}])
def test_bad_belief_is_a_named_error(bad):
    with pytest.raises(ConfigError, match=next(iter(bad))):
        PlacementBelief(**bad)


def test_conform_is_the_batch_free_part_and_removes_exactly_the_pinned_part():
    rng = np.random.default_rng(3)
    D = np.stack([se3.exp(rng.normal(scale=[0.2] * 3 + [0.01] * 3)) for _ in range(20)])
    F = conform(D)
    for d, f in zip(D, F, strict=True):
        np.testing.assert_allclose(f, free_part(d), atol=1e-15)
        xi = se3.log(f)
        np.testing.assert_allclose(xi[[0, 2, 4]], 0.0, atol=1e-12)  # omega_x, omega_z, v_y
    # A motion that is already free is left as it is.
    free = np.stack([se3.exp(np.array([0.0, w, 0.0, x, 0.0, z])) for w, x, z in
                     rng.normal(scale=[0.1, 0.01, 0.01], size=(5, 3))])
    np.testing.assert_allclose(conform(free), free, atol=1e-15)


def test_propagate_is_the_relative_pose_through_the_holding_hand():
    rng = np.random.default_rng(4)
    G1, G2 = (se3.exp(rng.normal(scale=0.5, size=6)) for _ in range(2))
    F1 = conform(np.stack([se3.exp(rng.normal(scale=0.05, size=6))]))
    # Holder at H, object at H inv(F1) inv(G1); receiver commanded at H inv(G1) G2.
    H = se3.exp(rng.normal(size=6))
    T_world_object = H @ se3.inverse(F1[0]) @ se3.inverse(G1)
    J_cmd = H @ se3.inverse(G1) @ G2
    want = se3.inverse(T_world_object @ G2) @ J_cmd
    np.testing.assert_allclose(propagate(F1, G1, G2)[0], want, atol=1e-12)
    np.testing.assert_allclose(propagate(np.eye(4)[None], G1, G2)[0], np.eye(4), atol=1e-12)


def test_a_placement_beyond_the_opening_margin_is_caught_before_the_fingers_land(checker):
    g = _top_grasp()
    shift = placement_error(np.array([[0.0, 0.0, 0.0], [0.005, 0.0, 0.0], [0.014, 0.0, 0.0]]))
    delta = propagate(kernels.inverse(shift), np.eye(4), g.T_object_grasp)
    # 37 mm opening around a 25 mm bar: 6 mm per side; 50 mm: 12.5 mm per side.
    narrow = step_check(checker, g, delta, 0.037)
    wide = step_check(checker, g, delta, 0.050)
    assert narrow.approach_clear.tolist() == [True, True, False]
    assert wide.approach_clear.tolist() == [True, True, False]
    mid = step_check(checker, g, propagate(kernels.inverse(placement_error(
        np.array([[0.009, 0.0, 0.0]]))), np.eye(4), g.T_object_grasp), 0.050)
    assert bool(mid.ok[0]) and not bool(step_check(
        checker, g, propagate(kernels.inverse(placement_error(np.array([[0.009, 0.0, 0.0]]))),
                              np.eye(4), g.T_object_grasp), 0.037).ok[0])
    # The slide across the jaw is pinned: nothing of it is left after conformance.
    np.testing.assert_allclose(narrow.free[:, 1, 3], 0.0, atol=1e-15)


def test_the_approach_margin_rejects_a_finger_that_would_graze_the_object():
    g = _top_grasp()
    # 37 mm opening around the 25 mm bar: 6 mm per side; slides of 5.5 and 4.5 mm across it.
    shifts = placement_error(np.array([[0.0055, 0.0, 0.0], [0.0045, 0.0, 0.0]]))
    delta = propagate(kernels.inverse(shifts), np.eye(4), g.T_object_grasp)
    bare = RobustChecker(l_bar(), HandE(), approach_distance=0.06)
    margin = RobustChecker(l_bar(), HandE(), approach_distance=0.06, approach_margin=1e-3)
    assert step_check(bare, g, delta, 0.037).approach_clear.tolist() == [True, True]
    # 0.5 mm of clearance is under the 1 mm margin; 1.5 mm is over it.
    assert step_check(margin, g, delta, 0.037).approach_clear.tolist() == [False, True]
    for bad in (-1e-3, math.nan):
        with pytest.raises(ConfigError, match="approach_margin"):
            RobustChecker(l_bar(), HandE(), approach_distance=0.06, approach_margin=bad)
    with pytest.raises(ConfigError, match="approach_margin"):
        HandoverConfig(approach_margin=-1e-3)


def test_pads_off_their_faces_fail_the_contact_fraction(checker):
    g = _top_grasp()
    # Slides along the jaw's approach (pad plane): 5 mm up keeps 16/21 of the pad on the
    # 25 mm face (pad spans 2..23 mm -> 7..28 mm), 14 mm up keeps 8.5/21 < 0.6.
    delta = np.stack([se3.exp(np.array([0, 0, 0, 0, 0, dz])) for dz in (0.0, -0.005, -0.014)])
    res = step_check(checker, g, delta, 0.050)
    assert res.pads_on_faces.tolist() == [True, True, False]


def _concave_step(rise_deg: float = 21.0):
    """A 20 mm plate whose +y face folds out by ``rise_deg`` at z = 0, and a grasp beside it.

    Profile (y, z), extruded 40 mm along x: the +y face is the plane y = 10 mm below z = 0 and
    rises into +y above it (a concave edge, as the diamond L's inner corner). The grasp grips
    y = -+10 mm from +x (jaw x = object z), its pads spanning z = -22.5..-1.5 mm: 1.5 mm short
    of the edge.
    """
    t = math.tan(math.radians(rise_deg))
    mesh = extrude_profile(np.array([[-0.01, -0.03], [0.01, -0.03], [0.01, 0.0],
                                     [0.01 + 0.03 * t, 0.03], [-0.01, 0.03]]), 0.04)
    n, c = mesh.face_normals, mesh.triangles_center
    minus = int(np.flatnonzero(n[:, 1] < -0.999)[0])
    plus = int(np.flatnonzero((n[:, 1] > 0.999) & (c[:, 2] < 0))[0])
    T = np.eye(4)
    T[:3, :3] = np.column_stack([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    T[:3, 3] = [0.0, 0.0, -0.012]
    return mesh, Grasp(T, 0.020, faces=(minus, plus))


def test_the_seat_test_rejects_a_pad_that_reaches_past_a_concave_edge():
    mesh, g = _concave_step()
    # Free slides along jaw x (= object z): none, 4 mm over the edge, 4 mm away from it.
    delta = np.tile(np.eye(4), (3, 1, 1))
    delta[:, 0, 3] = [0.0, 0.004, -0.004]
    bare = RobustChecker(mesh, HandE(), approach_distance=0.06)
    seat = RobustChecker(mesh, HandE(), approach_distance=0.06, seat_margin=1e-3)
    # The grid alone passes the pad whose corner rests on the rising facet: 6 of its 7
    # columns of cells still hit the planned face (0.86 >= 0.6).
    assert step_check(bare, g, delta, 0.032).pads_on_faces.tolist() == [True, True, True]
    res = step_check(seat, g, delta, 0.032)
    assert res.pads_on_faces.tolist() == [True, False, True]
    assert res.ok.tolist() == [True, False, True]
    T = g.T_object_grasp @ delta
    assert seat.pads_seated(g, T).tolist() == [True, False, True]
    # The broad phase (one box around the batch) decides as the samples one by one.
    assert [bool(seat.pads_seated(g, T[[i, 2]])[0]) for i in range(3)] == [True, False, True]
    assert seat.pads_seated(g, T[[0, 2]]).tolist() == [True, True]
    # The margin reaches over the edge: 1 mm short of it (0.5 mm with the pad's 1.5 mm) fails.
    near = np.eye(4)
    near[0, 3] = 0.001
    assert not seat.pads_seated(g, (g.T_object_grasp @ near)[None])[0]
    assert bare.pads_seated(g, (g.T_object_grasp @ near)[None])[0]  # no margin: no test


def test_the_seat_test_passes_pads_flat_on_their_faces(checker):
    g = _top_grasp()
    # The slides of the contact-fraction test above, on the L bar's flat faces.
    delta = np.stack([se3.exp(np.array([0, 0, 0, 0, 0, dz])) for dz in (0.0, -0.005, -0.014)])
    seat = RobustChecker(l_bar(), HandE(), approach_distance=0.06, seat_margin=1e-3)
    assert seat.pads_seated(g, g.T_object_grasp @ delta).tolist() == [True, True, True]
    assert step_check(seat, g, delta, 0.050).pads_on_faces.tolist() == [True, True, False]


@pytest.mark.parametrize("bad", [{"seat_margin": -1e-3}, {"seat_margin": math.nan},
                                 {"seat_tolerance": 0.0}, {"seat_tolerance": math.inf}])
def test_bad_seat_parameters_are_named_errors(bad):
    name = next(iter(bad))
    with pytest.raises(ConfigError, match=name):
        RobustChecker(l_bar(), HandE(), approach_distance=0.06, **bad)
    with pytest.raises(ConfigError, match=name):
        HandoverConfig(**bad)
    assert HandoverConfig(seat_margin=None).seat_margin is None


@pytest.fixture(scope="module")
def triplets():
    mesh = l_bar()
    return mesh, rank_triplets(group_by_axis(plan_grasps(mesh, HandE(), np.random.default_rng(7))))


def test_robust_plan_reports_probabilities_and_a_certificate(triplets):
    mesh, trip = triplets
    T = np.eye(4)
    T[:3, 3] = DualArmCell().pick_center
    belief = PlacementBelief(0.002, math.radians(1.5), n_samples=16)
    plan = plan_handover(trip, mesh, T, DualArmCell(), np.random.default_rng(1), belief=belief,
                         pick_clearance=0.0125)
    assert len(plan.step_probabilities) == 3 and plan.success_probability == pytest.approx(
        np.prod(plan.step_probabilities))
    assert plan.success_probability == 1.0  # some plan passes every sample at 2 mm / 1.5 deg
    assert all(c >= 1.0 for c in plan.certificate)
    assert plan.certificate[0] >= plan.certificate[1] >= plan.certificate[2]


def test_no_plan_at_the_requested_probability_is_a_named_error_with_the_best(triplets):
    mesh, trip = triplets
    T = np.eye(4)
    T[:3, 3] = DualArmCell().pick_center
    belief = PlacementBelief(0.03, math.radians(30), n_samples=8)
    with pytest.raises(UncertifiedPlanError, match=r"0\.990") as info:
        plan_handover(trip[:1], mesh, T, DualArmCell(), np.random.default_rng(1),
                      belief=belief, min_success_probability=0.99, permute_groups=False)
    best = info.value.best
    assert best.success_probability < 0.99 and best.certificate[-1] < 1.0


def test_improving_search_returns_a_more_probable_plan_within_its_budget(triplets):
    # At 10 mm / 10 deg the first plan found is not the most probable one: the branch and
    # bound pass finds a better one, and spends no more than its budget of expansions.
    mesh, trip = triplets
    T = np.eye(4)
    T[:3, 3] = DualArmCell().pick_center
    belief = PlacementBelief(0.01, math.radians(10), n_samples=16)
    plans = {imp: plan_handover(trip, mesh, T, DualArmCell(), np.random.default_rng(1),
                                belief=belief, pick_clearance=0.0125, finger_clearance=0.0125,
                                improve_expansions=imp)
             for imp in (0, 1500)}
    first, better = plans[0], plans[1500]
    assert better.success_probability > first.success_probability
    assert better.success_probability == pytest.approx(np.prod(better.step_probabilities))
    assert first.expansions < better.expansions <= first.expansions + 1500 + 1
    with pytest.raises(ConfigError, match="improve_expansions"):
        HandoverConfig(improve_expansions=-1)
