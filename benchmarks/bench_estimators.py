"""Time per estimate of every method in estimator.METHODS against a scipy baseline, and the
batched maximum-likelihood throughput.

Baseline: ``scipy.optimize.least_squares`` on the grasp residual with its analytic Jacobian,
written the way a user would (GTSAM's ``Pose3.Logmap`` per grasp, as this library's residual was
computed before issue 14, frozen here so that the baseline does not move with the library),
parameterised by a body perturbation ``xi`` around the exact closed form, ``T = T0 @ exp(xi)``,
Jacobian ``J_body(T) @ ExpmapDerivative(xi)``. The closed form it starts from (the library's
``estimate_exact``) is included in its time. First calls (imports, CasADi function construction)
are reported separately; then the benchmark waits until the CasADi functions that ``exact``,
``casadi`` and ``gtsam`` evaluate (gtsam: the closed-form start with the checks, and the
residuals and covariance at the solution,
:func:`estimator.casadi_expressions.linearised_function`) are compiled to C
(:mod:`estimator.casadi_compile`: loaded from the on-disk cache if an earlier run compiled them,
else compiled now, which the first line reports), so that warm calls run the compiled code;
``REGRASP_CASADI_COMPILE=0`` measures CasADi's virtual machine instead. Warm times are medians
over repeated calls (``--trials``, 200 by default), each on its own freshly simulated trial
(nothing measured is repeated), all measured in one run, in ``--rounds`` rounds (10 by default):
each round runs every method, one after the other, on its share of the trials, so that a change
of the machine's speed during the run reaches every method alike. What depends only on the plan
(the planned jaw poses and sigmas, :mod:`estimator.grasp_stack`) is cached by content from the
first call on, as it is for any user executing a plan many times. The optimised methods compute
their covariance on every call; their diagnostics are computed on first access, timed separately
(the ``diag µs`` column: reading ``est.diagnostics`` once).

A second table splits the warm time of the optimised methods into the phases they record in
``est.timings`` (gtsam with both grasp-factor formulations, ``grasp_factors="pose3"``, the
default, and ``"custom"``): start (validation, observability check, closed-form start), solve,
covariance, and the lazily computed diagnostics; "other" is the rest of the call.

The third part times the batched maximum likelihood (covariance included) on ``--batch`` trials
in one call on one core, as trials per second: :func:`estimator.estimate_batch` on the
observations (stacking them included) and :func:`estimator.estimate_batch_arrays` on the pose
arrays; and its largest deviation from single-trial ``"gtsam"`` over every trial of the first
table (pose entries, m, and covariance relative to its largest entry).

The fourth part times the kinematic model that generates the Monte Carlo trials (random pose,
placement error and measurement noise, as ``regrasp compare`` draws them): one trial at a time
(:func:`sim.kinematic.simulate_grasps`) against chunks of 25 (:func:`sim.kinematic.
simulate_trials` with :func:`estimator.observations_from_arrays`), on the same draws, in
alternating rounds, with their largest difference.

Run: ``python benchmarks/bench_estimators.py [--trials 200] [--rounds 10] [--batch 20000]
[--object l_bar]``.
"""

from __future__ import annotations

import argparse
import os
import time

import gtsam
import numpy as np
from scipy.optimize import least_squares

import estimator
from estimator import casadi_backend, casadi_compile, casadi_expressions, se3
from planning.paper_grasps import paper_grasps
from sim.kinematic import KinematicConfig, draw_errors, simulate_grasps, simulate_trials

PHASES = ("start", "solve", "covariance", "diagnostics")
#: Trials per chunk of the batched kinematic model (MonteCarloConfig's default chunk).
CHUNK = 25


def _baseline_residual(T, obs, jacobian=False):
    """The grasp residual as first written: GTSAM Pose3 per grasp (the pre-issue-14 code)."""
    T_pred = T @ obs.T_object_grasp
    E = gtsam.Pose3(se3.inverse(T_pred) @ obs.T_ref_grasp)
    w = obs.sqrt_information
    if not jacobian:
        return w * gtsam.Pose3.Logmap(E)[[0, 2, 4]]
    J_log = np.empty((6, 6), order="F")
    e = gtsam.Pose3.Logmap(E, J_log)
    Ad = gtsam.Pose3(se3.inverse(obs.T_ref_grasp) @ T).AdjointMap()
    return w * e[[0, 2, 4]], w[:, None] * (-J_log @ Ad)[[0, 2, 4]]


def scipy_baseline(observations):
    T0 = estimator.estimate_exact(observations).T_ref_object

    def fun(xi):
        T = T0 @ gtsam.Pose3.Expmap(xi).matrix()
        return np.concatenate([_baseline_residual(T, o) for o in observations])

    def jac(xi):
        T = T0 @ gtsam.Pose3.Expmap(xi).matrix()
        J = np.vstack([_baseline_residual(T, o, jacobian=True)[1] for o in observations])
        return J @ gtsam.Pose3.ExpmapDerivative(xi)

    sol = least_squares(fun, np.zeros(6), jac=jac, method="lm", xtol=1e-12, ftol=1e-12)
    return T0 @ gtsam.Pose3.Expmap(sol.x).matrix()


def time_method(fn, trials):
    """First-call time, warm per-call times (s), the first and the warm estimates."""
    t0 = time.perf_counter()
    first_est = fn(trials[0])
    first = time.perf_counter() - t0
    times, ests = [], []
    for obs in trials[1:]:
        t0 = time.perf_counter()
        est = fn(obs)
        times.append(time.perf_counter() - t0)
        ests.append(est)
    return first, np.array(times), first_est, ests


def time_in_rounds(methods, trials, rounds):
    """:func:`time_method` of every method, the warm calls in ``rounds`` rounds.

    Each round runs every method, one after the other, on its share of ``trials[1:]``: a change
    of the machine's speed during the run (on this shared machine the baseline has measured
    710 and 1335 µs a few minutes apart) then reaches every method alike, while each method's
    calls still follow one another as a user's do.
    """
    out = {name: (0.0, [], fn(trials[0]), []) for name, fn in methods.items()}
    for block in np.array_split(np.arange(1, len(trials)), rounds):
        for name, fn in methods.items():
            times, ests = out[name][1], out[name][3]
            for i in block.tolist():
                t0 = time.perf_counter()
                est = fn(trials[i])
                times.append(time.perf_counter() - t0)
                ests.append(est)
    return {name: (first, np.array(times), est, ests)
            for name, (first, times, est, ests) in out.items()}


def _diagnostics_time(ests):
    """Median wall time of the first read of ``est.diagnostics`` (s), or NaN."""
    out = []
    for est in ests:
        if not isinstance(est, estimator.PoseEstimate) or est.iterations is None:
            return float("nan")
        t0 = time.perf_counter()
        est.diagnostics  # noqa: B018 - computed on first access
        out.append(time.perf_counter() - t0)
    return float(np.median(out))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--batch", type=int, default=20000)
    parser.add_argument("--object", default="l_bar")
    parser.add_argument("--rounds", type=int, default=10)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    grasps = paper_grasps(args.object)

    def simulate(n):
        return [list(simulate_grasps(grasps, rng,
                                     T_ref_object_placed=se3.exp(rng.normal(size=6) * 0.3))
                     .observations) for _ in range(n)]

    trials = simulate(args.trials + 1)
    # First calls: the methods (imports, CasADi function construction), then the baseline,
    # whose closed-form start is then warm.
    first_calls = {name: time_method(estimator.METHODS[name], trials[:1])[0]
                   for name in estimator.METHODS}
    first_calls["scipy least_squares"] = time_method(scipy_baseline, trials[:1])[0]
    t0 = time.perf_counter()
    native = [casadi_compile.wait_compiled(f) is not None
              for f in (casadi_expressions.exact_function(len(grasps)),
                        casadi_backend.solve_function(len(grasps)),
                        casadi_expressions.linearised_function(len(grasps)))]
    compile_s = time.perf_counter() - t0
    methods = {"scipy least_squares": scipy_baseline, **estimator.METHODS,
               # The other GTSAM formulation: a Python CustomFactor per grasp.
               "gtsam custom factors": lambda obs: estimator.estimate_gtsam(
                   obs, grasp_factors="custom")}
    first_calls["gtsam custom factors"] = time_method(methods["gtsam custom factors"],
                                                      trials[:1])[0]
    # Every method's warm calls on trials 1..N; its first call was on trial 0 above.
    results = time_in_rounds(methods, trials, args.rounds)
    base = float(np.median(results["scipy least_squares"][1]))
    ref = results["scipy least_squares"][2]
    print(f"{args.object}, {len(grasps)} grasps, {args.trials} warm calls each (median) in "
          f"{args.rounds} rounds, first call separately; {os.cpu_count()} cores, one process; "
          "CasADi functions "
          f"{'compiled to C' if all(native) else 'in the virtual machine'} (waited "
          f"{compile_s:.2f} s for them)")
    print(f"{'method':<20} {'first ms':>9} {'warm µs':>9} {'x scipy':>8} {'diag µs':>8} "
          f"{'|dp| to scipy m':>16}")
    for name, (first, times, est, ests) in results.items():
        first = first_calls.get(name, first)
        warm = float(np.median(times))
        T = est if isinstance(est, np.ndarray) else est.T_ref_object
        dp = np.linalg.norm(T[:3, 3] - ref[:3, 3])
        diag = _diagnostics_time(ests) if name != "scipy least_squares" else float("nan")
        diag_s = "" if np.isnan(diag) else f"{diag * 1e6:.0f}"
        print(f"{name:<20} {first * 1e3:>9.2f} {warm * 1e6:>9.0f} {warm / base:>8.3f} "
              f"{diag_s:>8} {dp:>16.2e}")

    print()
    print("warm phases, median µs over the same calls (a phase's median; 'other' = rest of the "
          "call; diagnostics: on first access, not part of the call)")
    header = "".join(f" {p:>11}" for p in (*PHASES, "other", "call"))
    print(f"{'method':<20}{header} {'x scipy':>8}")
    for name in ("gtsam", "gtsam custom factors", "casadi"):
        _, times, _, ests = results[name]
        phases = np.array([[e.timings.get(p, np.nan) for p in PHASES] for e in ests])
        other = times - phases[:, :3].sum(axis=1)
        cols = [*np.median(phases, axis=0), float(np.median(other)), float(np.median(times))]
        row = "".join(f" {c * 1e6:>11.0f}" for c in cols)
        print(f"{name:<20}{row} {cols[-1] / base:>8.3f}")

    print()
    batch_trials = simulate(args.batch)
    estimator.estimate_batch(batch_trials[:10])
    t0 = time.perf_counter()
    batch = estimator.estimate_batch(batch_trials)
    wall = time.perf_counter() - t0
    T_rg = np.array([[o.T_ref_grasp for o in t] for t in batch_trials])
    t0 = time.perf_counter()
    arrays = estimator.estimate_batch_arrays(grasps, T_rg)
    wall_arrays = time.perf_counter() - t0
    assert np.array_equal(arrays.T_ref_object, batch.T_ref_object)
    same = estimator.estimate_batch(trials[1:])
    dT = max(float(np.abs(e.T_ref_object - same.T_ref_object[i]).max())
             for i, e in enumerate(results["gtsam"][3]))
    dC = max(float(np.abs(e.covariance - same.covariance[i]).max() / np.abs(e.covariance).max())
             for i, e in enumerate(results["gtsam"][3]))
    print(f"batched ML with covariance, {args.batch} trials in one call, one core: "
          f"estimate_batch (observations) {wall:.3f} s = {args.batch / wall:,.0f} trials/s; "
          f"estimate_batch_arrays {wall_arrays:.3f} s = {args.batch / wall_arrays:,.0f} "
          f"trials/s; Gauss-Newton steps max {batch.iterations.max()}, all converged: "
          f"{bool(batch.converged.all())}")
    print(f"max deviation from single-trial gtsam over {len(trials) - 1} trials: pose "
          f"{dT:.2e}, covariance {dC:.2e} (relative)")

    print()
    n_sim = 1000
    single, chunked, dev = time_simulation(grasps, n_sim, args.rounds)
    print(f"kinematic model, {n_sim} trials per round, median of {args.rounds} rounds: one at a "
          f"time (simulate_grasps) {single * 1e6:.0f} µs/trial; in chunks of {CHUNK} "
          f"(simulate_trials) {chunked * 1e6:.0f} µs/trial = {chunked / single:.2f} x; "
          f"max difference of the measured poses {dev:.1e} m")


def time_simulation(grasps, n, rounds):
    """Per-trial seconds of the kinematic model one trial at a time and in chunks."""
    cfg = KinematicConfig()
    center = np.array([0.4, 0.0, 0.3])
    placed = [se3.make_pose(se3.random_rotation(r), center + r.uniform(-0.1, 0.1, 3))
              for r in [np.random.default_rng(i) for i in range(n)]]
    seeds = np.random.SeedSequence(1).spawn(n)

    def single():
        return [simulate_grasps(grasps, np.random.default_rng(s), T_ref_object_placed=P,
                                config=cfg) for s, P in zip(seeds, placed, strict=True)]

    def chunked():
        out = []
        for i in range(0, n, CHUNK):
            draws = [draw_errors(np.random.default_rng(s), len(grasps), cfg)
                     for s in seeds[i:i + CHUNK]]
            P = np.array(placed[i:i + CHUNK])
            assumed = P @ estimator.kernels.se3_exp(np.array([xi for xi, _ in draws]))
            out.extend(simulate_trials(grasps, P, assumed, np.array([e for _, e in draws]),
                                       config=cfg))
        return out

    times = {"single": [], "chunked": []}
    for _ in range(rounds):
        for name, fn in (("single", single), ("chunked", chunked)):
            t0 = time.perf_counter()
            trials = fn()
            times[name].append((time.perf_counter() - t0) / n)
            times[name + " trials"] = trials
    dev = max(float(np.abs(a.observations[k].T_ref_grasp - b.observations[k].T_ref_grasp).max())
              for a, b in zip(times["single trials"], times["chunked trials"], strict=True)
              for k in range(len(grasps)))
    return float(np.median(times["single"])), float(np.median(times["chunked"])), dev


if __name__ == "__main__":
    main()
