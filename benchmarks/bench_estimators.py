"""Time per estimate of every method in estimator.METHODS against a scipy baseline.

Baseline: ``scipy.optimize.least_squares`` on the shared residual (estimator.grasp_residual with
its analytic Jacobian), parameterised by a body perturbation ``xi`` around the exact closed form,
``T = T0 @ exp(xi)``, Jacobian ``J_body(T) @ ExpmapDerivative(xi)``. The closed form it starts
from is included in its time. First calls (imports, CasADi code generation) are reported
separately; warm times are medians over repeated calls (``--trials``, at least 200 by default)
on different simulated trials. The optimised methods compute their covariance and full
diagnostics on every call, as they always do.

A second table splits the warm time of the optimised methods into the phases they record in
``info["timings"]``: start (validation, observability check, closed-form start), solve
(Levenberg–Marquardt), covariance, diagnostics; "other" is the rest of the call (the final
residuals and the estimate object).

Run: ``python benchmarks/bench_estimators.py [--trials 200] [--object l_bar]``.
"""

from __future__ import annotations

import argparse
import time

import gtsam
import numpy as np
from scipy.optimize import least_squares

import estimator
from estimator import se3
from estimator.measurement import grasp_residual
from planning.paper_grasps import paper_grasps
from sim.kinematic import simulate_grasps

PHASES = ("start", "solve", "covariance", "diagnostics")


def scipy_baseline(observations):
    T0 = estimator.estimate_exact(observations).T_ref_object

    def fun(xi):
        T = T0 @ se3.exp(xi)
        return np.concatenate([grasp_residual(T, o) for o in observations])

    def jac(xi):
        T = T0 @ se3.exp(xi)
        J = np.vstack([grasp_residual(T, o, jacobian=True)[1] for o in observations])
        return J @ gtsam.Pose3.ExpmapDerivative(xi)

    sol = least_squares(fun, np.zeros(6), jac=jac, method="lm", xtol=1e-12, ftol=1e-12)
    return T0 @ se3.exp(sol.x)


def time_method(fn, trials):
    """First-call time, warm per-call times (s) and the warm estimates."""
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


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--object", default="l_bar")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    grasps = paper_grasps(args.object)
    sims = [simulate_grasps(grasps, rng, T_ref_object_placed=se3.exp(rng.normal(size=6) * 0.3))
            for _ in range(args.trials + 1)]
    trials = [list(s.observations) for s in sims]
    results = {"scipy least_squares": time_method(scipy_baseline, trials)}
    for name, fn in estimator.METHODS.items():
        results[name] = time_method(fn, trials)
    base = float(np.median(results["scipy least_squares"][1]))
    ref = results["scipy least_squares"][2]
    print(f"{args.object}, {len(grasps)} grasps, {args.trials} warm calls each (median), "
          "first call separately")
    print(f"{'method':<20} {'first ms':>9} {'warm µs':>9} {'x scipy':>8} {'|dp| to scipy m':>16}")
    for name, (first, times, est, _) in results.items():
        warm = float(np.median(times))
        T = est if isinstance(est, np.ndarray) else est.T_ref_object
        dp = np.linalg.norm(T[:3, 3] - ref[:3, 3])
        print(f"{name:<20} {first * 1e3:>9.2f} {warm * 1e6:>9.0f} {warm / base:>8.2f} {dp:>16.2e}")

    print()
    print("warm phases, median µs over the same calls (a phase's median; 'other' = rest of call)")
    header = "".join(f" {p:>11}" for p in (*PHASES, "other", "total"))
    print(f"{'method':<8}{header} {'x scipy':>8}")
    for name in ("gtsam", "casadi"):
        _, times, _, ests = results[name]
        phases = np.array([[e.info["timings"][p] for p in PHASES] for e in ests])
        other = times - phases.sum(axis=1)
        cols = [*np.median(phases, axis=0), float(np.median(other)), float(np.median(times))]
        row = "".join(f" {c * 1e6:>11.0f}" for c in cols)
        print(f"{name:<8}{row} {cols[-1] / base:>8.2f}")


if __name__ == "__main__":
    main()
