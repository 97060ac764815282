"""Fisher information of grasps and next-best-grasp ranking."""

from __future__ import annotations

import math

import numpy as np
import pytest

from estimator import GraspObservation, grasp_residual, se3
from estimator.errors import InvalidCriterionError
from estimator.information import (
    criterion_score,
    information_matrix,
    rank_candidates,
    triplet_information,
)
from planning.paper_grasps import jaw_frame, paper_grasps
from sim.kinematic import simulate_grasps

L_BAR = paper_grasps("l_bar")


def _fd_jacobian(T, obs, h=1e-6):
    return np.array([
        (grasp_residual(T @ se3.exp(h * e), obs) - grasp_residual(T @ se3.exp(-h * e), obs))
        / (2 * h)
        for e in np.eye(6)
    ]).T


def test_information_equals_finite_difference_jtj_of_the_residual(rng):
    trial = simulate_grasps(L_BAR, rng, T_ref_object_placed=se3.exp(rng.normal(size=6)))
    T = trial.T_ref_object_true @ se3.exp(rng.normal(scale=0.01, size=6))  # off the optimum
    J = np.vstack([_fd_jacobian(T, o) for o in trial.observations])
    info = information_matrix(T, trial.observations)
    np.testing.assert_allclose(info, J.T @ J, rtol=1e-6, atol=1e-6 * np.abs(info).max())


def test_planned_information_is_measured_information_at_zero_error(rng):
    T = se3.exp(rng.normal(size=6))
    exact = simulate_grasps(L_BAR, rng, T_ref_object_placed=T)
    obs = [GraspObservation(o.T_object_grasp, exact.T_ref_object_true @ o.T_object_grasp)
           for o in exact.observations]
    np.testing.assert_allclose(
        information_matrix(exact.T_ref_object_true, L_BAR),
        information_matrix(exact.T_ref_object_true, obs), rtol=1e-9, atol=1e-3)


def test_d_optimal_prefers_an_orthogonal_third_grasp(rng):
    first_two = L_BAR[:2]
    T = se3.exp(rng.normal(size=6))
    obs = [GraspObservation(g, T @ g) for g in first_two]
    center = L_BAR[2, :3, 3]
    near_parallel = jaw_frame(center, [math.sin(math.radians(10)), 0.0, math.cos(math.radians(10))],
                              [-1.0, 0.0, 0.0])
    candidates = [near_parallel, L_BAR[2]]
    ranking = rank_candidates(T, obs, candidates, criterion="d")
    assert [k for k, _ in ranking] == [1, 0]
    assert math.isfinite(ranking[0][1]) and ranking[0][1] > ranking[1][1]
    for crit in ("a", "e"):
        assert rank_candidates(T, obs, candidates, criterion=crit)[0][0] == 1


def test_a_optimal_score_is_trace_of_inverse_information():
    info = information_matrix(np.eye(4), paper_grasps("diamond_l"))
    assert criterion_score(info, "a") == pytest.approx(np.trace(np.linalg.inv(info)), rel=1e-9)
    assert criterion_score(info, "d") == pytest.approx(np.linalg.slogdet(info)[1], rel=1e-12)
    assert criterion_score(info, "e") == pytest.approx(np.linalg.eigvalsh(info)[0], rel=1e-9)
    g = paper_grasps("diamond_l")
    first_two = [GraspObservation(t, t) for t in g[:2]]  # object at the reference origin
    ranked = rank_candidates(np.eye(4), first_two, g[2:], criterion="a")
    assert ranked[0][1] == pytest.approx(np.trace(np.linalg.inv(info)), rel=1e-9)


def test_singular_information_has_limit_scores_and_a_prior_regularises():
    two = information_matrix(np.eye(4), L_BAR[:2])
    assert criterion_score(two, "d") == -math.inf
    assert criterion_score(two, "a") == math.inf
    assert criterion_score(two, "e") == 0.0
    assert triplet_information(L_BAR[:2]) == -math.inf
    prior = np.diag(np.r_[np.full(3, 1 / math.radians(3) ** 2), np.full(3, 1 / 0.005**2)])
    assert math.isfinite(rank_candidates(np.eye(4), [], L_BAR[:1], prior_information=prior)[0][1])


def test_triplet_information_orders_the_paper_objects_and_is_frame_invariant(rng):
    # Orthogonal L bar beats the 75 deg diamond at equal lever arms; invariant to object frame.
    T = se3.exp(rng.normal(size=6))
    moved = np.array([T @ g for g in L_BAR])
    assert triplet_information(moved) == pytest.approx(triplet_information(L_BAR), abs=1e-8)
    tilted = L_BAR.copy()
    tilted[2] = jaw_frame(L_BAR[2, :3, 3], [0.0, math.cos(math.radians(30)),
                                            math.sin(math.radians(30))], [-1.0, 0.0, 0.0])
    assert triplet_information(L_BAR) > triplet_information(tilted)


def test_unknown_criterion_is_named():
    with pytest.raises(InvalidCriterionError, match="'x'"):
        rank_candidates(np.eye(4), [], L_BAR, criterion="x")
