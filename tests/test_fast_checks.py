"""Issue 14, second round: the stacked checks, the per-plan cache, and the fast single-estimate
paths against independent references (SVD Kabsch, GTSAM's Logmap and Marginals, CasADi's
virtual machine), on random cases not used while developing."""

import dataclasses

import gtsam
import numpy as np
import pytest

import estimator
from estimator import GraspObservation, InvalidObservationError, kernels, se3
from estimator.conditioning import scaled_covariance
from estimator.errors import ImplausibleUnitsError
from estimator.geometry import check_observations
from estimator.grasp_stack import grasp_stack, planned_geometry
from estimator.plausibility import check_units
from estimator.symmetry import FLIP, resolve_symmetry
from planning.paper_grasps import jaw_frame, paper_grasps
from sim.kinematic import KinematicConfig, simulate_grasps
from sim.studies.closed_form_study import random_triplet


def _trial(rng, grasps, noise=True):
    cfg = None if noise else KinematicConfig(noise_translation=0.0, noise_rotation=0.0)
    kwargs = {} if cfg is None else {"config": cfg}
    trial = simulate_grasps(grasps, rng, T_ref_object_placed=se3.exp(rng.normal(size=6)),
                            **kwargs)
    return list(trial.observations), trial.T_ref_object_true


def _grasp_sets(rng, count):
    """Random triplets, the paper's objects and 4-6 grasp sets (7 is test_casadi_backend's)."""
    for i in range(count):
        kind = i % 4
        if kind == 0:
            yield random_triplet(rng, 5.0)
        elif kind == 1:
            yield paper_grasps(("l_bar", "diamond_l")[i % 8 // 4])
        else:
            extra = [jaw_frame(rng.uniform(-0.05, 0.05, 3), rng.normal(size=3),
                               rng.normal(size=3)) for _ in range(int(rng.integers(1, 4)))]
            yield np.concatenate([random_triplet(rng, 10.0), np.array(extra)])


def _reference_exact(obs):
    """Kabsch by SVD (kernels.exact_pose) on arrays built here, and GTSAM's Logmap residuals."""
    T_og = np.array([o.T_object_grasp for o in obs])
    T_rg = np.array([o.T_ref_grasp for o in obs])
    T = kernels.exact_pose(T_og[:, :3, 1], T_rg[:, :3, 1], T_og[:, :3, 3], T_rg[:, :3, 3],
                           np.array([o.sigma_rotation for o in obs]),
                           np.array([o.sigma_translation for o in obs]))
    # GTSAM's own inverse and composition: independent of estimator.se3.
    r = np.array([o.sqrt_information * gtsam.Pose3.Logmap(
        gtsam.Pose3(T @ o.T_object_grasp).inverse() * gtsam.Pose3(o.T_ref_grasp))[[0, 2, 4]]
        for o in obs])
    return T, r


def test_fast_exact_equals_an_independent_reference_on_random_cases():
    rng = np.random.default_rng(2014)
    for grasps in _grasp_sets(rng, 120):
        obs, _ = _trial(rng, grasps)
        est = estimator.estimate_exact(obs)
        T_ref, r_ref = _reference_exact(obs)
        np.testing.assert_allclose(est.T_ref_object, T_ref, atol=1e-12)
        # Whitened residuals resolve eps * |p| / sigma (~1e-12): compared at that resolution.
        np.testing.assert_allclose(est.residuals, r_ref, atol=1e-10)


def test_fast_paths_are_exact_on_noise_free_data():
    rng = np.random.default_rng(2015)
    for grasps in _grasp_sets(rng, 40):
        obs, T_true = _trial(rng, grasps, noise=False)
        for method in ("exact", "gtsam", "casadi"):
            est = estimator.estimate(obs, method=method)
            np.testing.assert_allclose(est.T_ref_object, T_true, atol=1e-12)
            np.testing.assert_allclose(est.residuals, 0.0, atol=1e-7)


def test_gtsam_gauss_newton_path_equals_lm_and_its_covariance_equals_marginals():
    rng = np.random.default_rng(2016)
    for grasps in _grasp_sets(rng, 24):
        obs, _ = _trial(rng, grasps)
        fast = estimator.estimate_gtsam(obs)  # Gauss-Newton from the exact start
        T0 = estimator.estimate_exact(obs).T_ref_object
        lm = estimator.estimate_gtsam(obs, initial=T0)  # initial given: Levenberg-Marquardt
        np.testing.assert_allclose(fast.T_ref_object, lm.T_ref_object, atol=1e-12)
        # The marginal computed by GTSAM itself on a graph built here.
        graph = gtsam.NonlinearFactorGraph()
        for o in obs:
            graph.add(gtsam.CustomFactor(
                gtsam.noiseModel.Unit.Create(3), [0],
                lambda _, v, H, o=o: _custom_error(v, H, o)))
        values = gtsam.Values()
        values.insert(0, gtsam.Pose3(fast.T_ref_object))
        marginal = gtsam.Marginals(graph, values).marginalCovariance(0)
        np.testing.assert_allclose(fast.covariance, marginal, rtol=1e-9,
                                   atol=1e-12 * np.abs(marginal).max())


def _custom_error(values, H, obs):
    T = values.atPose3(0).matrix()
    r, J = estimator.grasp_residual(T, obs, jacobian=True)
    if H is not None:
        H[0] = J
    return r


def test_normal_equation_covariance_equals_the_qr_one_on_well_conditioned_plans():
    rng = np.random.default_rng(2017)
    for grasps in _grasp_sets(rng, 40):
        obs = check_observations(_trial(rng, grasps)[0])
        plan = grasp_stack(obs).plan
        T = estimator.estimate_exact(obs).T_ref_object
        _, J = kernels.pinned_residuals(T, plan.T_grasp_object, grasp_stack(obs).T_ref_grasp,
                                        plan.sqrt_information, jacobian=True)
        J = J.reshape(-1, 6)
        qr = scaled_covariance(J)
        if plan.well_conditioned:
            np.testing.assert_allclose(scaled_covariance(J, normal_equations=True), qr,
                                       atol=1e-12 * np.abs(qr).max())


def test_compiled_casadi_solve_equals_the_virtual_machine(monkeypatch):
    from estimator import casadi_backend, casadi_compile

    # conftest switches compilation off for the suite: on here, for this one function.
    monkeypatch.setenv("REGRASP_CASADI_COMPILE", "1")
    f = casadi_backend.solve_function(3)
    casadi_compile._ready.pop(f.name(), None)  # decided while switched off: decide again
    native = casadi_compile.wait_compiled(f, timeout=600)
    if native is None:
        pytest.skip("no C compiler: the virtual machine is the only evaluation")
    rng = np.random.default_rng(2018)
    vm = casadi_backend.solve_function(3)
    for _ in range(20):
        obs = check_observations(_trial(rng, random_triplet(rng, 10.0))[0])
        st = grasp_stack(obs)
        args = [np.hstack(list(st.plan.T_object_grasp)), np.hstack(list(st.T_ref_grasp)),
                st.plan.sqrt_information.T]
        for a, b in zip(vm(*args), native(*args), strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@pytest.fixture
def compiled_checks(monkeypatch):
    """The compiled closed forms of 3 and 4 grasps, registered for the checks (this test only)."""
    from estimator import casadi_compile, casadi_expressions
    from estimator.grasp_stack import EXACT_CHECKS

    monkeypatch.setenv("REGRASP_CASADI_COMPILE", "1")
    evaluators = {}
    for n in (3, 4):
        f = casadi_expressions.exact_function(n)
        # Decided while compilation was off, or built by an earlier test: decide again (a
        # library built before is then loaded from the cache).
        monkeypatch.delitem(casadi_compile._ready, f.name(), raising=False)
        monkeypatch.delitem(casadi_compile._threads, f.name(), raising=False)
        monkeypatch.delitem(casadi_expressions._EXACT, n, raising=False)
        monkeypatch.delitem(EXACT_CHECKS, n, raising=False)
        if casadi_compile.wait_compiled(f, timeout=600) is None:
            pytest.skip("no C compiler: the checks run in Python only")
        evaluators[n] = casadi_expressions.exact_evaluator(n)
        assert evaluators[n].native
    # The solution quantities of gtsam's Gauss-Newton (estimator.gtsam_backend._at_solution).
    f = casadi_expressions.linearised_function(3)
    monkeypatch.delitem(casadi_compile._ready, f.name(), raising=False)
    monkeypatch.delitem(casadi_compile._threads, f.name(), raising=False)
    monkeypatch.delitem(casadi_expressions._LINEARISED, 3, raising=False)
    assert casadi_compile.wait_compiled(f, timeout=600) is not None
    return EXACT_CHECKS, evaluators


def test_the_checks_in_the_compiled_closed_form_decide_as_the_python_checks(compiled_checks):
    registry, evaluators = compiled_checks
    rng = np.random.default_rng(2033)
    fused_count = 0
    for i in range(60):
        grasps = random_triplet(rng, 5.0) if i % 2 else np.concatenate(
            [random_triplet(rng, 10.0), [jaw_frame(rng.uniform(-0.05, 0.05, 3),
                                                   rng.normal(size=3), rng.normal(size=3))]])
        obs, _ = _trial(rng, grasps)
        n = len(obs)
        if i % 3 == 0:  # turned readings: resolved by the full resolution either way
            obs = [dataclasses.replace(o, T_ref_grasp=o.T_ref_grasp @ FLIP)
                   if rng.random() < 0.4 else o for o in obs]
        if i % 10 == 5:  # the measurements in millimetres: the same error
            obs = [dataclasses.replace(o, T_ref_grasp=se3.make_pose(
                o.T_ref_grasp[:3, :3], o.T_ref_grasp[:3, 3] * 1000)) for o in obs]
        results = []
        for fused in (False, True):
            if fused:
                registry[n] = evaluators[n]
            else:
                registry.pop(n, None)
            try:
                checked = check_observations(obs)
            except ImplausibleUnitsError as exc:
                results.append(str(exc))
                continue
            assert (checked.stack.exact is not None) == fused or i % 3 == 0
            fused_count += checked.stack.exact is not None
            results.append((checked.stack.T_ref_grasp,
                            estimator.estimate_exact(checked).T_ref_object))
        if isinstance(results[0], str):
            assert results[0] == results[1]
        else:
            np.testing.assert_array_equal(results[0][0], results[1][0])
            np.testing.assert_allclose(results[0][1], results[1][1], atol=1e-15)
    assert fused_count >= 30


def test_gtsam_from_the_compiled_checks_equals_gtsam_from_the_python_checks(compiled_checks):
    from estimator.closed_form import exact_start

    registry, evaluators = compiled_checks
    rng = np.random.default_rng(2034)
    for i in range(40):
        grasps = random_triplet(rng, 5.0) if i % 4 else paper_grasps("l_bar")
        obs, _ = _trial(rng, grasps)
        registry.pop(3, None)
        python = estimator.estimate_gtsam(check_observations(obs))
        registry[3] = evaluators[3]
        checked = check_observations(obs)
        cost, xi = exact_start(checked)
        # The relative priors the graph is built from: GTSAM's Logmap of inv(T) M_k.
        T0 = estimator.estimate_exact(checked).T_ref_object
        for k, o in enumerate(checked):
            M = o.T_ref_grasp @ se3.inverse(o.T_object_grasp)
            np.testing.assert_allclose(
                xi[k], gtsam.Pose3.Logmap(gtsam.Pose3(se3.inverse(T0) @ M)), atol=1e-14)
        fused = estimator.estimate_gtsam(checked)
        np.testing.assert_allclose(fused.T_ref_object, python.T_ref_object, atol=1e-12)
        np.testing.assert_allclose(fused.residuals, python.residuals, atol=1e-12)
        np.testing.assert_allclose(fused.covariance, python.covariance,
                                   atol=1e-12 * np.abs(python.covariance).max())
        assert fused.iterations == python.iterations
        assert cost == pytest.approx(0.5 * np.sum(estimator.estimate_exact(checked).residuals**2))


def test_the_compiled_solution_quantities_equal_numpys(compiled_checks, monkeypatch):
    from estimator import gtsam_backend

    rng = np.random.default_rng(2035)
    assert gtsam_backend._linearised_evaluator(3) is not None
    for _ in range(200):
        A = np.zeros((18, 6))
        for k in range(3):  # a PriorFactorPose3 block: three rows of information, three zero
            A[6 * k : 6 * k + 3] = rng.normal(size=(3, 6)) * 10.0 ** rng.uniform(1, 4, size=6)
        Ab = np.column_stack([A, rng.normal(size=18)])
        dx = rng.normal(size=6) * 1e-13
        compiled = gtsam_backend._at_solution(Ab, dx, 6, True, 3)
        with monkeypatch.context() as m:
            m.setattr(gtsam_backend, "_linearised_evaluator", lambda n: None)
            numpy = gtsam_backend._at_solution(Ab, dx, 6, True, 3)
        np.testing.assert_allclose(compiled.residuals, numpy.residuals, rtol=1e-14, atol=1e-15)
        assert compiled.cost == pytest.approx(numpy.cost, rel=1e-13)
        assert np.array_equal(compiled.covariance, compiled.covariance.T)
        np.testing.assert_allclose(compiled.covariance, numpy.covariance,
                                   atol=1e-12 * np.abs(numpy.covariance).max())


# --- the checks on stacked arrays and the plan cache -----------------------------------------

def test_the_plan_cache_is_keyed_by_content_never_by_object():
    rng = np.random.default_rng(2019)
    obs, _ = _trial(rng, paper_grasps("l_bar"))
    copy = [GraspObservation(np.array(o.T_object_grasp), np.array(o.T_ref_grasp),
                             sigma_translation=o.sigma_translation,
                             sigma_rotation=o.sigma_rotation) for o in obs]
    assert planned_geometry(obs) is planned_geometry(copy)
    other_sigma = [dataclasses.replace(o, sigma_translation=o.sigma_translation * 2) for o in obs]
    assert planned_geometry(other_sigma) is not planned_geometry(obs)
    moved = [dataclasses.replace(obs[0], T_object_grasp=obs[0].T_object_grasp
                                 @ se3.exp([0, 0, 0, 1e-9, 0, 0])), *obs[1:]]
    assert planned_geometry(moved) is not planned_geometry(obs)
    # The measured poses are never cached: the stack of each check is its own.
    a, b = check_observations(obs), check_observations(copy)
    assert a.stack.T_ref_grasp is not b.stack.T_ref_grasp
    np.testing.assert_array_equal(a.stack.T_ref_grasp, b.stack.T_ref_grasp)
    assert not a.stack.T_ref_grasp.flags.writeable


def test_a_failing_plan_raises_every_time():
    rng = np.random.default_rng(2020)
    obs, _ = _trial(rng, paper_grasps("l_bar"))
    bad = [dataclasses.replace(o, sigma_translation=1e-12) for o in obs]
    for _ in range(2):
        with pytest.raises(InvalidObservationError, match="sigma_translation"):
            estimator.estimate_exact(bad)
    G = paper_grasps("l_bar")
    parallel = [GraspObservation(T, T) for T in (G[0], G[0], G[1])]
    for _ in range(2):
        for method in ("exact", "gtsam", "casadi"):
            with pytest.raises(estimator.DegenerateGraspsError):
                estimator.estimate(parallel, method=method)


def test_stacked_unit_check_decides_as_the_per_grasp_check():
    rng = np.random.default_rng(2021)
    for scale in (1e-3, 1e-2, 0.1, 0.5, 1.0, 2.0, 10.0, 1e3):
        obs, _ = _trial(rng, paper_grasps("diamond_l"))
        scaled = [dataclasses.replace(o, T_ref_grasp=se3.make_pose(
            o.T_ref_grasp[:3, :3], o.T_ref_grasp[:3, 3] * scale)) for o in obs]
        try:
            check_units(scaled)
        except ImplausibleUnitsError as exc:
            with pytest.raises(ImplausibleUnitsError) as fast:
                check_observations(scaled)
            assert str(fast.value) == str(exc)
        else:
            check_observations(scaled)


def test_stacked_symmetry_check_turns_the_same_readings_as_the_full_resolution():
    rng = np.random.default_rng(2022)
    for grasps in _grasp_sets(rng, 40):
        obs, _ = _trial(rng, grasps)
        turned = [dataclasses.replace(o, T_ref_grasp=o.T_ref_grasp @ FLIP)
                  if rng.random() < 0.3 else o for o in obs]
        expected = resolve_symmetry(turned)[0]
        checked = check_observations(turned)
        for a, b in zip(checked, expected, strict=True):
            np.testing.assert_array_equal(a.T_ref_grasp, b.T_ref_grasp)
        np.testing.assert_array_equal(checked.stack.T_ref_grasp,
                                      np.array([o.T_ref_grasp for o in expected]))
        np.testing.assert_allclose(estimator.estimate_exact(turned).T_ref_object,
                                   estimator.estimate_exact(obs).T_ref_object, atol=1e-12)


def test_the_cholesky_covariance_is_symmetric_as_computed_and_equals_the_inverse():
    rng = np.random.default_rng(2031)
    for _ in range(2000):
        J = rng.normal(size=(18, 6)) * 10.0 ** rng.uniform(-4, 4, size=6)
        C = scaled_covariance(J, normal_equations=True)
        assert np.array_equal(C, C.T)
        ref = np.linalg.inv(J.T @ J)
        np.testing.assert_allclose(C, ref, atol=1e-12 * np.abs(ref).max())


def test_a_batch_of_mixed_plans_and_checked_trials_equals_the_single_trial_estimates():
    rng = np.random.default_rng(2032)
    plans = [paper_grasps("l_bar"), paper_grasps("diamond_l")]
    trials = [_trial(rng, plans[k % 2])[0] for k in range(12)]
    trials[3] = check_observations(trials[3])  # checked before: stacked with its plan
    batch = estimator.estimate_batch(trials)
    for i, t in enumerate(trials):
        single = estimator.estimate_gtsam(t)
        np.testing.assert_allclose(batch.T_ref_object[i], single.T_ref_object, atol=1e-12)
        np.testing.assert_allclose(batch.covariance[i], single.covariance,
                                   atol=1e-9 * np.abs(single.covariance).max())
    t = _trial(rng, plans[0])[0]
    four = [*t, t[0]]  # the same grasp twice: a plan of four
    with pytest.raises(InvalidObservationError, match=r"trial 0 has 3.*trials \[2\] have \[4\]"):
        estimator.estimate_batch([trials[0], trials[1], four])


def test_batched_checks_equal_the_single_trial_checks():
    rng = np.random.default_rng(2023)
    G = paper_grasps("l_bar")
    trials = [_trial(rng, G)[0] for _ in range(30)]
    # Turned readings in some trials: each is resolved as a single estimate resolves it.
    for t in trials[::4]:
        t[1] = dataclasses.replace(t[1], T_ref_grasp=t[1].T_ref_grasp @ FLIP)
    batch = estimator.estimate_batch(trials, method="exact")
    for i, t in enumerate(trials):
        np.testing.assert_allclose(batch.T_ref_object[i],
                                   estimator.estimate_exact(t).T_ref_object, atol=1e-12)
    # A trial in millimetres among metres: the single-trial message.
    mm = [dataclasses.replace(o, T_ref_grasp=se3.make_pose(o.T_ref_grasp[:3, :3],
                                                           o.T_ref_grasp[:3, 3] * 1000))
          for o in trials[5]]
    with pytest.raises(ImplausibleUnitsError) as single:
        estimator.estimate_exact(mm)
    with pytest.raises(ImplausibleUnitsError) as batched:
        estimator.estimate_batch([*trials[:7], mm, *trials[7:]])
    assert str(batched.value) == str(single.value)
    with pytest.raises(InvalidObservationError, match="observations\\[1\\] is a str"):
        estimator.estimate_batch([trials[0], [trials[1][0], "grasp", trials[1][2]]])


def test_the_shared_casadi_buffers_are_safe_across_threads():
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(2024)
    G = paper_grasps("diamond_l")
    trials = [_trial(rng, G)[0] for _ in range(200)]
    alone = [(estimator.estimate_exact(t).T_ref_object, estimator.estimate_casadi(t).covariance)
             for t in trials]
    with ThreadPoolExecutor(4) as pool:
        together = list(pool.map(lambda t: (estimator.estimate_exact(t).T_ref_object,
                                            estimator.estimate_casadi(t).covariance), trials))
    for (Ta, Ca), (Tb, Cb) in zip(alone, together, strict=True):
        np.testing.assert_array_equal(Ta, Tb)
        np.testing.assert_array_equal(Ca, Cb)
