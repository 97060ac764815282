"""Issue 14: the numpy kernels, the batched solve, the fast single-estimate paths (equal to the
old formulations), lazy imports, lazy diagnostics and the back-end registry."""

import dataclasses
import math
import pickle
import subprocess
import sys

import gtsam
import numpy as np
import pytest
from scipy import stats
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

import estimator
from estimator import (
    DegenerateGraspsError,
    GraspObservation,
    InvalidObservationError,
    InvalidOptionError,
    UnknownMethodError,
    estimate,
    kernels,
    se3,
)
from estimator.closed_form import _exact_pose_three, exact_pose
from estimator.geometry import _clearly_spanning, check_spanning
from estimator.measurement import grasp_residual
from estimator.problem import prepare
from estimator.robust import DEFAULT_THRESHOLD
from planning.paper_grasps import jaw_frame, paper_grasps
from sim.kinematic import simulate_grasps
from sim.studies.closed_form_study import random_triplet
from sim.studies.monte_carlo import MonteCarloConfig, run_monte_carlo


def _extra_grasps(rng, n):
    return np.array([jaw_frame(rng.uniform(-0.05, 0.05, 3), rng.normal(size=3),
                               rng.normal(size=3)) for _ in range(n)]).reshape(-1, 4, 4)


def _trials(rng, grasps, n):
    return [list(simulate_grasps(grasps, rng, T_ref_object_placed=se3.exp(rng.normal(size=6)))
                 .observations) for _ in range(n)]


# --- kernels against GTSAM and central differences ------------------------------------------

@pytest.mark.parametrize("scale", [3.0, 1.0, 0.2, 0.05, 1e-3, 1e-7, 0.0])
def test_kernels_equal_gtsam(scale):
    rng = np.random.default_rng(100)
    xi = rng.normal(size=(50, 6)) * scale
    norms = np.linalg.norm(xi[:, :3], axis=1, keepdims=True)
    xi[:, :3] *= np.minimum(1.0, 3.1 / np.maximum(norms, 1e-300))
    T = kernels.se3_exp(xi)
    J = kernels.se3_log_derivative(xi)
    for k in range(len(xi)):
        T_g = gtsam.Pose3.Expmap(xi[k]).matrix()
        np.testing.assert_allclose(T[k], T_g, atol=1e-14)
        np.testing.assert_allclose(kernels.se3_log(T_g), gtsam.Pose3.Logmap(gtsam.Pose3(T_g)),
                                   atol=1e-13)
        np.testing.assert_allclose(J[k], gtsam.Pose3.LogmapDerivative(xi[k]), atol=1e-13)


def test_log_near_pi_is_accurate():
    rng = np.random.default_rng(101)
    for _ in range(200):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        xi = np.r_[u * (math.pi - 10 ** rng.uniform(-12, -1)), rng.normal(size=3)]
        np.testing.assert_allclose(kernels.se3_log(se3.exp(xi)), xi, atol=1e-9)


@pytest.mark.parametrize("scale", [1.0, 0.05, 1e-4, 0.0])
def test_log_derivative_matches_central_differences(scale):
    rng = np.random.default_rng(102)
    h = 1e-6
    for _ in range(20):
        xi = rng.normal(size=6) * scale
        T = kernels.se3_exp(xi)
        num = np.array([(kernels.se3_log(T @ kernels.se3_exp(h * e))
                         - kernels.se3_log(T @ kernels.se3_exp(-h * e))) / (2 * h)
                        for e in np.eye(6)]).T
        np.testing.assert_allclose(kernels.se3_log_derivative(xi), num, atol=1e-7)


@pytest.mark.parametrize("error_scale", [0.5, 1e-3, 0.0])
def test_batched_residual_jacobian_matches_central_differences(error_scale):
    rng = np.random.default_rng(103)
    B, n, h = 4, 5, 1e-6
    X = kernels.se3_exp(rng.normal(size=(B, 6)))
    T_og = kernels.se3_exp(rng.normal(size=(B, n, 6)) * 0.3)
    T_rg = X[:, None] @ T_og @ kernels.se3_exp(rng.normal(size=(B, n, 6)) * error_scale)
    w = rng.uniform(1.0, 5000.0, size=(B, n, 3))
    T_go = kernels.inverse(T_og)
    r, J = kernels.pinned_residuals(X, T_go, T_rg, w, jacobian=True)
    for j, e in enumerate(np.eye(6)):
        d = (kernels.pinned_residuals(X @ kernels.se3_exp(h * e), T_go, T_rg, w)
             - kernels.pinned_residuals(X @ kernels.se3_exp(-h * e), T_go, T_rg, w)) / (2 * h)
        np.testing.assert_allclose(J[..., j], d, rtol=1e-6, atol=1e-6 * np.abs(J).max())
    # ... and they are the single-grasp model, grasp by grasp.
    for b in range(B):
        for k in range(n):
            o = GraspObservation(T_og[b, k], T_rg[b, k], sigma_translation=1 / w[b, k, 2],
                                 sigma_rotation=1 / w[b, k, 0])
            r_k, J_k = grasp_residual(X[b], o, jacobian=True)
            np.testing.assert_allclose(r[b, k, :2] / w[b, k, :2] * w[b, k, 0], r_k[:2],
                                       rtol=1e-10, atol=1e-10)
            np.testing.assert_allclose(J_k[2], J[b, k, 2], rtol=1e-10,
                                       atol=1e-10 * np.abs(J_k).max())


# --- fast single-estimate paths against the old formulations ---------------------------------

def _old_exact(observations):
    """The exact closed form as written before issue 14: scipy's Kabsch and numpy's lstsq."""
    a = np.array([o.axis_object for o in observations])
    b = np.array([o.axis_ref for o in observations])
    w_rot = np.array([1.0 / o.sigma_rotation**2 for o in observations])
    R = Rotation.align_vectors(b, a, weights=w_rot)[0].as_matrix()
    n = a @ R.T
    rhs = np.einsum("ij,ij->i", n, np.array(
        [o.T_ref_grasp[:3, 3] - R @ o.T_object_grasp[:3, 3] for o in observations]))
    w_pos = np.array([1.0 / o.sigma_translation for o in observations])
    p = np.linalg.lstsq(n * w_pos[:, None], rhs * w_pos, rcond=None)[0]
    return se3.make_pose(R, p)


@pytest.mark.parametrize("n_grasps", [3, 4, 6])
def test_exact_equals_the_old_scipy_formulation(n_grasps):
    rng = np.random.default_rng(104)
    for _ in range(30):
        grasps = np.concatenate([random_triplet(rng, 10.0), _extra_grasps(rng, n_grasps - 3)])
        obs = _trials(rng, grasps, 1)[0]
        np.testing.assert_allclose(estimator.estimate_exact(obs).T_ref_object, _old_exact(obs),
                                   atol=1e-12)


def test_scalar_three_grasp_start_equals_the_svd_kernel_and_falls_back():
    rng = np.random.default_rng(105)
    for _ in range(50):
        obs = _trials(rng, random_triplet(rng, 5.0), 1)[0]
        T_og = np.array([o.T_object_grasp for o in obs])
        T_rg = np.array([o.T_ref_grasp for o in obs])
        ref = kernels.exact_pose(T_og[:, :3, 1], T_rg[:, :3, 1], T_og[:, :3, 3], T_rg[:, :3, 3],
                                 np.array([o.sigma_rotation for o in obs]),
                                 np.array([o.sigma_translation for o in obs]))
        np.testing.assert_allclose(_exact_pose_three(obs), ref, atol=1e-13)
    # Every measured axis flipped makes det(B) < 0: the scalar path declines, the SVD answers.
    flip = np.diag([-1.0, -1.0, 1.0, 1.0])
    flipped = [dataclasses.replace(o, T_ref_grasp=o.T_ref_grasp @ flip) for o in obs]
    assert _exact_pose_three(flipped) is None
    T_rg = np.array([o.T_ref_grasp for o in flipped])
    ref = kernels.exact_pose(T_og[:, :3, 1], T_rg[:, :3, 1], T_og[:, :3, 3], T_rg[:, :3, 3],
                             np.array([o.sigma_rotation for o in obs]),
                             np.array([o.sigma_translation for o in obs]))
    np.testing.assert_allclose(exact_pose(flipped), ref, atol=1e-13)


def test_the_scalar_spanning_test_never_passes_what_the_full_test_rejects():
    rng = np.random.default_rng(106)
    for _ in range(400):
        axes = rng.normal(size=(3, 3))
        axes[2] = axes[0] * rng.normal() + axes[1] * rng.normal() + rng.normal(size=3) * \
            10 ** rng.uniform(-4, 0)
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        frames = [jaw_frame(np.zeros(3), a, rng.normal(size=3)) for a in axes]
        obs = [GraspObservation(T, T) for T in frames]
        angle = float(rng.uniform(0.5, 20.0))
        real_axes = np.array([o.axis_object for o in obs])
        if _clearly_spanning(real_axes, angle):
            check_spanning(obs, min_angle_deg=angle)  # must not raise


@pytest.mark.parametrize("kernel", [None, "huber", "gnc"])
def test_gtsam_cpp_factors_equal_the_python_factors(kernel):
    rng = np.random.default_rng(107)
    grasps = np.concatenate([paper_grasps("l_bar"), _extra_grasps(rng, 1)])
    # Least squares ends with a Gauss-Newton step: equal to rounding. A robust estimate is where
    # LM stops, ~1e-8 of a sigma from the optimum: equal to that.
    tol = 1e-12 if kernel is None else 1e-6
    for obs in _trials(rng, grasps, 8):
        a = estimator.estimate_gtsam(obs, robust=kernel, grasp_factors="pose3")
        b = estimator.estimate_gtsam(obs, robust=kernel, grasp_factors="custom")
        np.testing.assert_allclose(a.T_ref_object, b.T_ref_object, atol=tol)
        np.testing.assert_allclose(a.covariance, b.covariance, rtol=1e-9 if kernel is None else
                                   1e-4, atol=tol * np.abs(b.covariance).max())
        np.testing.assert_allclose(a.residuals, b.residuals, atol=1e-11 if kernel is None
                                   else 1e-4)
        if kernel is not None:
            default = estimator.estimate_gtsam(obs, robust=kernel)
            np.testing.assert_array_equal(default.T_ref_object, b.T_ref_object)
    with pytest.raises(InvalidOptionError, match="grasp_factors"):
        estimate(obs, method="gtsam", grasp_factors="nope")


def _scipy_ml(observations):
    T0 = _old_exact(observations)

    def fun(xi):
        T = T0 @ se3.exp(xi)
        return np.concatenate([grasp_residual(T, o) for o in observations])

    sol = least_squares(fun, np.zeros(6), method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    return T0 @ se3.exp(sol.x)


def test_compiled_casadi_solve_equals_its_lm_path_and_scipy():
    rng = np.random.default_rng(108)
    prior_free = estimator.PosePrior(np.eye(4), np.eye(6) * 1e12)  # forces the LM path
    for obs in _trials(rng, paper_grasps("diamond_l"), 10):
        fast = estimator.estimate_casadi(obs)
        lm = estimator.estimate_casadi(obs, prior=prior_free)
        np.testing.assert_allclose(fast.T_ref_object, lm.T_ref_object, atol=1e-10)
        np.testing.assert_allclose(fast.T_ref_object, _scipy_ml(obs), atol=1e-10)


# --- batched solve ---------------------------------------------------------------------------

@pytest.mark.parametrize("n_grasps", [3, 4, 5, 6])
def test_batched_ml_equals_single_trial_gtsam_and_casadi(n_grasps):
    rng = np.random.default_rng(109 + n_grasps)
    grasps = np.concatenate([random_triplet(rng, 20.0), _extra_grasps(rng, n_grasps - 3)])
    trials = _trials(rng, grasps, 12)
    batch = estimator.estimate_batch(trials)
    assert batch.converged.all() and len(batch) == 12
    exact = estimator.estimate_batch(trials, method="exact")
    for i, obs in enumerate(trials):
        for method in ("gtsam", "casadi"):
            est = estimate(obs, method=method)
            np.testing.assert_allclose(batch.T_ref_object[i], est.T_ref_object, atol=1e-9)
            np.testing.assert_allclose(batch.covariance[i], est.covariance, rtol=1e-9,
                                       atol=1e-9 * np.abs(est.covariance).max())
            np.testing.assert_allclose(batch.residuals[i], est.residuals, atol=1e-9)
        np.testing.assert_allclose(exact.T_ref_object[i],
                                   estimator.estimate_exact(obs).T_ref_object, atol=1e-12)


def test_batched_ml_on_random_triplets_each_its_own():
    rng = np.random.default_rng(113)
    trials = [_trials(rng, random_triplet(rng, 15.0), 1)[0] for _ in range(20)]
    batch = estimator.estimate_batch(trials)
    for i, obs in enumerate(trials):
        np.testing.assert_allclose(batch.T_ref_object[i],
                                   estimator.estimate_gtsam(obs).T_ref_object, atol=1e-9)


def test_batch_bad_input_raises_named_errors():
    rng = np.random.default_rng(114)
    trials = _trials(rng, paper_grasps("l_bar"), 2)
    with pytest.raises(InvalidObservationError, match="same number of grasps"):
        estimator.estimate_batch([trials[0], trials[1][:2] + trials[1]])
    with pytest.raises(InvalidObservationError, match="at least one trial"):
        estimator.estimate_batch([])
    with pytest.raises(InvalidOptionError, match="method"):
        estimator.estimate_batch(trials, method="gtsam")
    G = paper_grasps("l_bar")
    parallel = np.array([G[0], G[0], G[1]])
    with pytest.raises(DegenerateGraspsError, match="parallel"):
        estimator.estimate_batch(_trials(rng, parallel, 2))


def test_monte_carlo_batched_ml_gives_the_single_trial_statistics():
    cfg = MonteCarloConfig(n_trials=30, chunk_size=10, seed=5, methods=("gtsam", "casadi"))
    single = run_monte_carlo("diamond_l", cfg)
    batched = run_monte_carlo("diamond_l", dataclasses.replace(cfg, batched_ml=True))
    for m in ("gtsam", "casadi"):
        a, b = single[m], batched[m]
        assert a.n_ok == b.n_ok == 30
        for f in ("rmse_position", "rmse_rotation", "nees_mean", "crlb_position"):
            assert getattr(a, f) == pytest.approx(getattr(b, f), rel=1e-9), f


# --- lazy imports, lazy diagnostics ------------------------------------------------------------

def _fresh(code):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True).stdout.split()


def test_import_estimator_imports_neither_gtsam_nor_casadi():
    out = _fresh(
        "import sys, estimator, estimator.batch; "
        "print('gtsam' in sys.modules, 'casadi' in sys.modules, 'scipy' in sys.modules)"
    )
    assert out == ["False", "False", "False"]
    # An option error is raised before the back end is imported; the first use imports it.
    out = _fresh(
        "import sys, estimator\n"
        "try:\n    estimator.estimate([], method='gtsam', nope=1)\n"
        "except estimator.InvalidOptionError:\n    print('raised', 'gtsam' in sys.modules)\n"
        "estimator.estimate_casadi\nprint('casadi' in sys.modules)"
    )
    assert out == ["raised", "False", "True"]


def test_import_planning_imports_no_matplotlib():
    out = _fresh("import sys, planning; print('matplotlib' in sys.modules)")
    assert out == ["False"]


def test_the_cli_starts_without_the_mesh_the_cell_or_the_back_ends():
    # Every subcommand's parser is built at start: none may pull in trimesh (~1 s), MuJoCo,
    # pinocchio, GTSAM or scipy.stats; `regrasp compare` on a paper part needs none of them.
    heavy = ("trimesh", "mujoco", "pinocchio", "gtsam", "casadi", "scipy.stats", "scipy.spatial")
    out = _fresh(
        "import sys\nfrom sim.cli import build_parser\nbuild_parser()\n"
        "from planning.parts import part_triplet\nprint(part_triplet('diamond_l', None).shape)\n"
        f"print([m for m in {heavy!r} if m in sys.modules])"
    )
    assert out == ["(3,", "4,", "4)", "[]"]


def test_diagnostics_are_computed_on_first_access_and_survive_pickle():
    rng = np.random.default_rng(115)
    obs = _trials(rng, paper_grasps("l_bar"), 1)[0]
    est = estimate(obs, method="gtsam")
    assert not est.info.diagnosed and "diagnostics" not in est.timings
    assert "computed on access" in repr(est.info)
    assert list(est.info)[:4] == ["diagnostics", "iterations", "solve_time", "timings"]
    d = est.diagnostics
    assert est.info.diagnosed and est.info["diagnostics"] is d
    assert est.timings["diagnostics"] > 0 and est.iterations == est.info["iterations"] >= 1
    again = pickle.loads(pickle.dumps(estimate(obs, method="casadi")))
    assert again.diagnostics.rank == 6 and set(again.timings) >= {"start", "solve"}
    with pytest.raises(TypeError):
        est.timings["solve"] = 0.0  # read-only


def test_the_robust_threshold_constant_is_the_chi_quantile():
    assert DEFAULT_THRESHOLD == pytest.approx(math.sqrt(stats.chi2.ppf(0.99, 3)), rel=1e-15)


def test_prepare_finds_unobservable_sets_with_and_without_the_fast_rank_test():
    rng = np.random.default_rng(116)
    G = paper_grasps("l_bar")
    coplanar = np.array([G[0], G[1], jaw_frame([0.0, -0.05, 0.0125], [1, 0, 1], [0, 1, 0])])
    obs = _trials(rng, coplanar, 1)[0]
    with pytest.raises(estimator.UnobservableError, match="translation along object y"):
        prepare(obs, initial=None, prior=None, rank_tol=1e-9, min_angle_deg=1.0,
                confidence=0.99, max_iterations=10)


# --- the registry --------------------------------------------------------------------------

def test_registry_declares_the_options_of_each_function():
    import inspect

    for entry in estimator.registered_backends():
        params = inspect.signature(entry.load()).parameters
        taken = [n for n, p in list(params.items())[1:]
                 if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)]
        assert sorted(entry.options) == sorted(taken), entry.name
    assert list(estimator.METHODS) == ["paper", "exact", "gtsam", "casadi"]
    assert estimator.METHODS["casadi"] is estimator.estimate_casadi


def test_unknown_options_and_names_raise_named_errors():
    rng = np.random.default_rng(117)
    obs = _trials(rng, paper_grasps("l_bar"), 1)[0]
    with pytest.raises(InvalidOptionError, match=r"takes no option 'robust'.*step_tol"):
        estimate(obs, method="casadi", robust="huber")
    with pytest.raises(UnknownMethodError, match="known methods: casadi, exact, gtsam"):
        estimate(obs, method="ceres")
    with pytest.raises(InvalidOptionError, match="already registered"):
        estimator.register_backend("gtsam", "x:y", options=())
    with pytest.raises(InvalidOptionError, match="module:function"):
        estimator.register_backend("toy2", "no colon", options=())
    with pytest.raises(UnknownMethodError):
        estimator.unregister_backend("toy2")


def _toy_gauss_newton(observations, *, steps=4, confidence=0.99):
    """A toy back end: plain numpy Gauss-Newton on the shared residual, finished the one way."""
    import time

    t_start = time.perf_counter()
    problem = prepare(observations, initial=None, prior=None, rank_tol=1e-9,
                      min_angle_deg=1.0, confidence=confidence, max_iterations=steps)
    t0 = time.perf_counter()
    T = problem.T_start
    for _ in range(steps):
        r, J = estimator.observability.stacked_jacobian(T, problem.observations)
        T = T @ se3.exp(-np.linalg.solve(J.T @ J, J.T @ r))
    return estimator.finish_estimate(problem, T, method="toy", iterations=steps,
                                     times=(t_start, t0, time.perf_counter()),
                                     confidence=confidence, rank_tol=1e-9,
                                     extras={"note": "toy"})


def test_a_registered_toy_back_end_runs_end_to_end():
    rng = np.random.default_rng(118)
    estimator.register_backend("toy", _toy_gauss_newton, options=("steps", "confidence"),
                               summary="test")
    try:
        assert "toy" in estimator.METHODS
        obs = _trials(rng, paper_grasps("diamond_l"), 1)[0]
        est = estimate(obs, method="toy", steps=5)
        ref = estimate(obs, method="gtsam")
        np.testing.assert_allclose(est.T_ref_object, ref.T_ref_object, atol=1e-12)
        np.testing.assert_allclose(est.covariance, ref.covariance, rtol=1e-9,
                                   atol=1e-12 * np.abs(ref.covariance).max())
        assert est.method == "toy" and est.info["note"] == "toy" and est.iterations == 5
        ref_diag = estimator.diagnose(est.T_ref_object, obs, iterations=5,
                                      final_cost=est.diagnostics.final_cost,
                                      solve_time=est.diagnostics.solve_time)
        np.testing.assert_array_equal(est.diagnostics.loo_chi2, ref_diag.loo_chi2)
        with pytest.raises(InvalidOptionError, match="takes no option 'robust'"):
            estimate(obs, method="toy", robust="huber")
    finally:
        estimator.unregister_backend("toy")
    assert "toy" not in estimator.METHODS


def test_compiled_casadi_solve_falls_back_when_its_polar_start_fails():
    # Every measured jaw turned half a turn about its approach axis: det(B) < 0, the compiled
    # polar start is NaN and the numpy closed form (SVD, reflection-corrected) takes over; on
    # data this far from the model LM then stops with the named error, not a NaN pose.
    rng = np.random.default_rng(119)
    flip = np.diag([-1.0, -1.0, 1.0, 1.0])
    obs = _trials(rng, paper_grasps("l_bar"), 1)[0]
    flipped = [dataclasses.replace(o, T_ref_grasp=o.T_ref_grasp @ flip) for o in obs]
    # estimator.symmetry turns such readings back before any back end sees them (the same
    # physical grasps, the same pose); to reach the compiled start with det(B) < 0 the test
    # hands the back end a list marked as already checked.
    from estimator.geometry import _CheckedObservations

    np.testing.assert_allclose(estimator.estimate_casadi(flipped).T_ref_object,
                               estimator.estimate_casadi(obs).T_ref_object, atol=1e-9)
    with pytest.raises(estimator.ConvergenceError, match="max_iterations"):
        estimator.estimate_casadi(_CheckedObservations(flipped))


@pytest.mark.parametrize("scale", [2.5, 0.5, 0.05, 1e-3, 1e-9, 0.0])
def test_pinned_jacobian_rows_equal_the_full_product(scale):
    from estimator.kernels import _pinned_jacobian

    rng = np.random.default_rng(120)
    e = rng.normal(size=(40, 6)) * scale
    e[:, :3] *= np.minimum(1.0, 3.0 / np.maximum(np.linalg.norm(e[:, :3], axis=1), 1e-300))[:, None]
    A = kernels.se3_exp(rng.normal(size=(40, 6)))
    full = -(kernels.se3_log_derivative(e)[:, [0, 2, 4]] @ kernels.se3_adjoint(A))
    np.testing.assert_allclose(_pinned_jacobian(e, A), full, atol=1e-14 * max(1.0, abs(full).max()))


def test_batch_from_arrays_equals_batch_from_observations():
    rng = np.random.default_rng(121)
    G = paper_grasps("diamond_l")
    trials = _trials(rng, G, 6)
    T_rg = np.array([[o.T_ref_grasp for o in t] for t in trials])
    a = estimator.estimate_batch(trials)
    b = estimator.estimate_batch_arrays(G, T_rg)
    np.testing.assert_array_equal(a.T_ref_object, b.T_ref_object)
    np.testing.assert_array_equal(a.covariance, b.covariance)
    per_trial = estimator.estimate_batch_arrays(np.broadcast_to(G, T_rg.shape).copy(), T_rg,
                                                method="exact")
    np.testing.assert_allclose(per_trial.T_ref_object,
                               estimator.estimate_batch(trials, method="exact").T_ref_object,
                               atol=1e-15)
    with pytest.raises(InvalidObservationError, match="T_object_grasp must be"):
        estimator.estimate_batch_arrays(G[:2], T_rg)
    with pytest.raises(InvalidObservationError, match="sigmas"):
        estimator.estimate_batch_arrays(G, T_rg, sigma_rotation=0.0)
    with pytest.raises(DegenerateGraspsError):
        estimator.estimate_batch_arrays(np.array([G[0], G[0], G[1]]), T_rg)
