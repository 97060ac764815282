"""Fuzz cases for the estimator's entry points (issue 11): strategies and an oracle.

Every case is classified by :func:`classify` as ``"correct"`` (a result that matches the known
truth, or a valid object), ``"named"`` (an :class:`estimator.EstimatorError`), ``"wrong"`` (a
result that is not the truth and carries no warning) or ``"crash"`` (any other exception).
``tests/test_fuzz_estimator.py`` asserts that only the first two happen;
``benchmarks/fuzz_table.py`` counts them (the bad-input table of the issue).
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st

import estimator
from estimator import se3
from estimator.symmetry import FLIP
from planning.paper_grasps import paper_grasps
from sim.kinematic import KinematicConfig, simulate_handover_readings
from sim.studies.outlier_study import grasp_set

NOISE_FREE = KinematicConfig(noise_translation=0.0, noise_rotation=0.0)

#: Values of the wrong kind or out of range for any option.
weird = st.one_of(
    st.none(), st.booleans(), st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=4),
    st.lists(st.floats(-2, 2), max_size=3), st.dictionaries(st.text(max_size=2), st.integers(),
                                                           max_size=2),
    st.sampled_from([np.float32(0.5), np.int64(3), np.nan, np.bool_(True), np.array([1.0, 2.0]),
                     np.eye(4), np.zeros((6, 6)), "huber", b"x", 1e308, -0.0, 5e-324]),
)
#: Plausible values per option (numpy scalars included).
good = {
    "confidence": st.sampled_from([0.5, 0.9, 0.99, np.float64(0.95), np.float32(0.999)]),
    "max_iterations": st.sampled_from([20, 100, np.int64(50), 1000]),
    "rank_tol": st.sampled_from([1e-12, 1e-9, np.float32(1e-6)]),
    "min_angle_deg": st.sampled_from([0.5, 1, 2.0, np.int64(1), np.float64(5.0)]),
    "robust": st.sampled_from([None, "huber", "cauchy", "tukey", "gnc"]),
    "robust_threshold": st.sampled_from([None, 1.0, 3.368, np.float32(5.0), 100]),
    "grasp_factors": st.sampled_from(["pose3", "custom"]),
    "step_tol": st.sampled_from([1e-12, 1e-9, np.float64(1e-10)]),
    "eq17": st.sampled_from(["printed", "corrected"]),
}
METHODS = ("paper", "exact", "gtsam", "casadi")
OPTIONS = {
    "paper": ("eq17", "min_angle_deg"),
    "exact": ("min_angle_deg",),
    "gtsam": ("initial", "prior", "robust", "robust_threshold", "confidence", "max_iterations",
              "rank_tol", "min_angle_deg", "grasp_factors"),
    "casadi": ("initial", "prior", "confidence", "max_iterations", "step_tol", "rank_tol",
               "min_angle_deg"),
}


@st.composite
def estimate_cases(draw):
    """A noise-free grasp set, possibly turned readings, a method and options (any values)."""
    n = draw(st.sampled_from([3, 3, 4, 5, 6]))
    grasps = paper_grasps(draw(st.sampled_from(["l_bar", "diamond_l"]))) if n == 3 else \
        grasp_set(n)
    xi = draw(st.lists(st.floats(-2.0, 2.0), min_size=6, max_size=6))
    T_true = se3.exp(np.array(xi))
    # Free coordinates move (conforming jaws slide and spin): they must not matter.
    free = draw(st.lists(st.floats(-0.05, 0.05), min_size=3 * n, max_size=3 * n))
    flips = draw(st.lists(st.booleans(), min_size=n, max_size=n))
    sig_t = draw(st.sampled_from([2e-4, 1e-9, 1e-3, np.float64(5e-4), 1e3]))
    sig_r = draw(st.sampled_from([math.radians(0.1), 1e-9, 0.01, np.float32(0.002), 10.0]))
    obs, plain = [], []
    for k, T in enumerate(grasps):
        d = np.zeros(6)
        d[[1, 3, 5]] = free[3 * k : 3 * k + 3]
        T_rg = T_true @ T @ se3.exp(d)
        obs.append(estimator.GraspObservation(T, T_rg @ FLIP if flips[k] else T_rg,
                                              sigma_translation=sig_t, sigma_rotation=sig_r))
        plain.append(estimator.GraspObservation(T, T_rg, sigma_translation=sig_t,
                                                sigma_rotation=sig_r))
    method = draw(st.one_of(st.sampled_from(METHODS), weird))
    names = OPTIONS.get(method, ()) if isinstance(method, str) else ("confidence", "robust")
    chosen = draw(st.lists(st.sampled_from([*names, "bogus_option"]), unique=True, max_size=4))
    options = {}
    for name in chosen:
        if name == "initial":
            options[name] = draw(st.one_of(weird, st.just(T_true @ se3.exp(
                np.r_[0.05, -0.05, 0.02, 0.01, 0.0, -0.01]))))
        elif name == "prior":
            options[name] = draw(st.one_of(weird, st.just((T_true, np.eye(6) * 1e-2)),
                                           st.just((T_true, -np.eye(6)))))
        elif name in good:
            options[name] = draw(st.one_of(good[name], weird))
        else:
            options[name] = draw(weird)
    return obs, T_true, method, options, plain


def classify_estimate(case) -> tuple[str, str]:
    """``(outcome, detail)`` of one :func:`estimate_cases` case."""
    obs, T_true, method, options, plain = case
    try:
        est = estimator.estimate(obs, method=method, **options)
    except estimator.EstimatorError as exc:
        return "named", type(exc).__name__
    except Exception as exc:  # what the fuzz is for: any other exception is a crash
        return "crash", f"{type(exc).__name__}: {exc}"[:300]
    T = est.T_ref_object
    if not np.all(np.isfinite(T)):
        return "wrong", "non-finite pose"
    err = np.abs(se3.log(se3.inverse(T_true) @ T))
    if method == "paper":
        # The paper's sequence is not exact (eq. 17, eqs. 13-16, and its commanded poses carry
        # the previous jaw's free coordinates): its truth is the paper on the readings as meant.
        ref = estimator.estimate_paper(plain, **options).T_ref_object
        d = float(np.abs(se3.log(se3.inverse(ref) @ T)).max())
        return ("correct", "") if d < 1e-9 else ("wrong", f"paper differs by {d:.3g}")
    tol = 1e-6 if est.covariance is None else max(1e-6, 10 * math.sqrt(
        float(np.max(np.diag(est.covariance)))))
    if err.max() < tol:
        return "correct", ""
    return "wrong", f"error {err.max():.3g} (tol {tol:.3g}), options {options}"


#: Anything for a GraspObservation field.
field_values = st.one_of(
    weird, st.just(np.eye(4)), st.just(se3.exp(np.r_[0.1, 0.2, 0.3, 0.0, 0.1, 0.0])),
    st.just(np.eye(4)[:3]), st.just(np.full((4, 4), np.nan)), st.just(np.eye(4).tolist()),
    st.just(2e-4), st.just(np.float32(1e-3)), st.just("a"),
)


@st.composite
def observation_cases(draw):
    names = ("T_object_grasp", "T_ref_grasp", "T_ref_grasp_commanded", "sigma_translation",
             "sigma_rotation", "arm")
    kwargs = {"T_object_grasp": np.eye(4), "T_ref_grasp": np.eye(4)}
    for name in draw(st.lists(st.sampled_from(names), unique=True, max_size=3)):
        kwargs[name] = draw(field_values)
    return kwargs


def classify_observation(kwargs) -> tuple[str, str]:
    try:
        o = estimator.GraspObservation(**kwargs)
    except estimator.EstimatorError as exc:
        return "named", type(exc).__name__
    except Exception as exc:  # what the fuzz is for: any other exception is a crash
        return "crash", f"{type(exc).__name__}: {exc}"[:300]
    ok = all(np.all(np.isfinite(T)) and np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3),
                                                    atol=1e-5)
             for T in (o.T_object_grasp, o.T_ref_grasp))
    ok &= 0 < o.sigma_translation < math.inf and 0 < o.sigma_rotation < math.inf
    return ("correct", "") if ok else ("wrong", repr(kwargs)[:300])


BASES = {"a": se3.make_pose(np.eye(3), [0.0, -0.3, 0.0]),
         "b": se3.make_pose(np.eye(3), [0.0, 0.3, 0.0])}


@st.composite
def handover_cases(draw):
    seed = draw(st.integers(0, 2**31))
    sim = simulate_handover_readings(
        paper_grasps(draw(st.sampled_from(["l_bar", "diamond_l"]))), np.random.default_rng(seed),
        BASES, T_world_object_placed=se3.make_pose(np.eye(3), [0.4, 0.0, 0.3]),
        config=NOISE_FREE, reading_sigma_translation=0.0, reading_sigma_rotation=0.0)
    measured = list(sim.measured)
    bases = dict(sim.T_world_base)
    options = {}
    mutation = draw(st.sampled_from(["none", "option", "base", "field", "flip"]))
    if mutation == "option":
        name = draw(st.sampled_from(["reading_sigma_translation", "reading_sigma_rotation",
                                     "initial", "max_iterations", "rank_tol"]))
        options[name] = draw(weird)
    elif mutation == "base":
        key = draw(st.sampled_from(["a", "b"]))
        if draw(st.booleans()):
            del bases[key]
        else:
            bases[key] = draw(field_values)
    elif mutation == "field":
        k = draw(st.integers(0, len(measured) - 1))
        name = draw(st.sampled_from(["T_object_grasp", "arm", "T_base_grasp", "T_base_holder",
                                     "sigma_translation", "sigma_rotation"]))
        import dataclasses

        measured[k] = dataclasses.replace(measured[k], **{name: draw(field_values)})
    return measured, bases, options, mutation, sim.T_world_objects[0]


def classify_handover(case) -> tuple[str, str]:
    measured, bases, options, mutation, T_true = case
    try:
        est = estimator.estimate_handover(measured, bases, **options)
    except estimator.EstimatorError as exc:
        return "named", type(exc).__name__
    except Exception as exc:  # what the fuzz is for: any other exception is a crash
        return "crash", f"{type(exc).__name__}: {exc}"[:300]
    if mutation != "none":
        # A mutated input that is still valid has no known truth: finite is what is asked.
        return ("correct", "") if np.all(np.isfinite(est.T_ref_object)) else ("wrong", "nan")
    err = np.abs(se3.log(se3.inverse(T_true) @ est.T_ref_object)).max()
    return ("correct", "") if err < 1e-6 else ("wrong", f"error {err:.3g}")


#: Option values for the calibrations: any value, or a plausible one.
calibration_values = st.one_of(weird, st.sampled_from(
    ["b", "a", "flag", "raise", None, 1e-6, 1e-3, 0.01, 50, np.float64(1e-4), np.int64(100)]))
ARM_BIAS_OPTIONS = ("arm", "initial", "rtol", "max_std_rotation", "max_std_translation",
                    "on_unobservable", "on_inconsistent", "min_p_value", "max_iterations")
HANDOVER_BIAS_OPTIONS = ("arm", "reading_sigma_translation", "reading_sigma_rotation",
                         "initial", "rtol", "max_std_rotation", "max_std_translation",
                         "on_unobservable", "max_iterations")


def calibration_classifier(handover: bool):
    """A classifier of ``(option name, value)`` cases for one of the two calibrations."""
    rng = np.random.default_rng(8)
    if handover:
        # Six grasps, each arm along several axes: the bias is observable (a valid option
        # value then gives a result).
        sims = [simulate_handover_readings(
            grasp_set(6), rng, BASES, T_world_object_placed=se3.make_pose(
                np.eye(3), [0.4, 0.0, 0.3]), config=NOISE_FREE, reading_sigma_translation=0.0,
            reading_sigma_rotation=0.0) for _ in range(4)]
        trials, bases = [list(s.measured) for s in sims], dict(sims[0].T_world_base)
    else:
        from sim.kinematic import simulate_grasps

        trials = [list(simulate_grasps(grasp_set(6), rng).observations) for _ in range(4)]

    def classify(case) -> tuple[str, str]:
        name, value = case
        try:
            if handover:
                result = estimator.calibrate_handover_bias(trials, bases, **{name: value})
            else:
                result = estimator.calibrate_arm_bias(trials, **{name: value})
        except estimator.EstimatorError as exc:
            return "named", type(exc).__name__
        except Exception as exc:  # what the fuzz is for: any other exception is a crash
            return "crash", f"{type(exc).__name__}: {exc}"[:300]
        ok = np.all(np.isfinite(result.T_bias))
        return ("correct", "") if ok else ("wrong", f"{name}={value!r}: non-finite bias")

    return classify
