"""Error studies of the MuJoCo cell (docs/error_model.md): NEES, RMSE, calibration, budget.

Run from the repository root, e.g.::

    MUJOCO_GL=egl python benchmarks/bench_error_sources.py encoder --episodes 60 --first-seed 1000

Each study prints a table and writes ``benchmarks/results/<study>.json``. Seeds are distinct
from the tests' (1, 7) and were not used while developing.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

from estimator import se3
from sim.mujoco.error_model import ErrorModel
from sim.studies.error_study import format_study, run_error_study, summarize

#: The contact sigmas the observations declare in these studies: the size of MuJoCo's own
#: conformance error with exact sensors (zero-error episodes, docs/error_model.md).
CONTACT = {"sigma_translation": 2e-5, "sigma_rotation": 1e-4}


def _save(name: str, runs, summary, extra: dict) -> None:
    doc = {"study": name, **extra, "runs": [
        {"seed": r.seed, "outcome": r.outcome,
         "errors": {k: v.tolist() for k, v in r.errors.items()},
         "position_error": {k: v.tolist() for k, v in r.mean_position.items()},
         "covariance": {k: v.tolist() for k, v in r.covariances.items()},
         "p_value": r.p_values}
        for r in runs],
        "summary": {k: {"n": s.n, "nees_mean": s.nees_mean, "rmse_position": s.rmse_position,
                        "predicted_position": s.predicted_position,
                        "rmse_rotation": s.rmse_rotation,
                        "predicted_rotation": s.predicted_rotation,
                        "mean_position": s.mean_position.tolist(),
                        "std_position": s.std_position.tolist()}
                    for k, s in summary.items()}}
    path = os.path.join(os.path.dirname(__file__), "results", f"{name}.json")
    with open(path, "w") as f:
        json.dump(doc, f, indent=1)


#: Arm b's base error of the issue: 2 mm and 0.5 deg, about and along oblique axes (base frame).
_AXIS = np.array([0.5, 0.3, 1.0]) / np.linalg.norm([0.5, 0.3, 1.0])
BASE_BIAS = se3.exp(np.r_[math.radians(0.5) * _AXIS, 0.002 * np.array([2.0, -2.0, 1.0]) / 3.0])


def _errors_mm_deg(runs, method):
    ok = [r for r in runs if r.outcome == "success"]
    E = np.array([r.errors[method] for r in ok])
    return (np.linalg.norm(E[:, 3:], axis=1) * 1e3, np.degrees(np.linalg.norm(E[:, :3], axis=1)))


def _bias_study(seeds, args) -> None:
    from planning.dual_arm import DualArmCell
    from sim.mujoco.calibration_loop import (
        calibrate_arm_base,
        calibration_episodes,
        candidate_plans,
        true_bias,
    )

    cell = DualArmCell()
    em = ErrorModel(base_bias={"b": BASE_BIAS})
    t = time.perf_counter()
    # The default candidates: four-grasp plans (a-b-a-b) at the handover centre x 3 planning
    # seeds x 3 directions of the fourth jaw axis. Three-grasp plans never pin the translation.
    candidates = candidate_plans("l_bar")
    cal_runs = calibration_episodes("l_bar", args.calibration_episodes, errors=em,
                                    seed=seeds.start + 500, candidates=candidates, **CONTACT)
    t_cal = time.perf_counter() - t
    cal = calibrate_arm_base(cal_runs, "b", errors=em, on_unobservable="flag", **CONTACT)
    d = se3.log(se3.inverse(true_bias(em, cell, "b")) @ cal.T_bias)
    slides = [None if r.checks is None else round(float(max(r.checks.holder_slide)) * 1e3, 4)
              for r in cal_runs]
    lines = [f"calibration: {sum(r.outcome.value == 'success' for r in cal_runs)} of "
             f"{len(cal_runs)} chosen episodes succeeded ({t_cal:.0f} s with the choice)",
             f"  bias error rotation {math.degrees(np.linalg.norm(d[:3])):.5f} deg, translation "
             f"{np.linalg.norm(d[3:]) * 1e3:.4f} mm; std rot "
             f"{np.degrees(cal.std_rotation).round(5).tolist()} deg, trans "
             f"{(cal.std_translation * 1e3).round(4).tolist()} mm",
             f"  bias error components [rot deg; trans mm] "
             f"{np.degrees(d[:3]).round(5).tolist()}; {(d[3:] * 1e3).round(4).tolist()}",
             f"  candidates {len(candidates)}, grasps per chosen episode "
             f"{[len(r.grasps) for r in cal_runs]}",
             "  unobservable: " + ("; ".join(cal.unobservable) or "none"),
             "  left out: " + ("; ".join(cal.rejected) or "none"),
             f"  sensed slide per episode (max over the holds, mm) {slides}"]
    print("\n".join(lines), flush=True)
    before = run_error_study("l_bar", seeds, em, **CONTACT)
    after = run_error_study("l_bar", seeds, em, calibration=cal, **CONTACT)
    for title, runs in (("uncalibrated", before), ("calibrated", after)):
        print(format_study(f"arm-b base bias 2 mm / 0.5 deg, {title}, seeds {seeds.start}.."
                           f"{seeds.stop - 1}", runs, summarize(runs)))
        for m in ("gtsam", "handover_graph"):
            p, r = _errors_mm_deg(runs, m)
            lines.append(f"{title:12s} {m:15s} median error {np.median(p):.4f} mm / "
                         f"{np.median(r):.5f} deg (max {p.max():.4f} mm / {r.max():.5f} deg)")
    print("\n".join(lines))
    _save("bias_before", before, summarize(before), {})
    _save("bias_after", after, summarize(after), {"bias_error": d.tolist(),
                                                  "bias_std": np.sqrt(np.diag(
                                                      cal.covariance)).tolist(),
                                                  "calibration_seeds": [
                                                      seeds.start + 500,
                                                      seeds.start + 499 + len(cal_runs)],
                                                  "calibration_outcomes": [
                                                      r.outcome.value for r in cal_runs],
                                                  "unobservable": list(cal.unobservable),
                                                  "rejected": list(cal.rejected),
                                                  "lines": lines})
    if args.table1_episodes > 0:
        _table1_rows(em, cal, range(3000, 3000 + args.table1_episodes))


def budget_sources() -> dict[str, ErrorModel]:
    """Each datasheet source alone, then all of them, and the physics alone (reference).

    The finger encoders are not run: no estimator reads the pad distance, so their row is the
    reference row exactly. The base bias has its own study (``bias``).
    """
    ds = ErrorModel.datasheet()
    return {
        "none (MuJoCo contact only)": ErrorModel(),
        "joint encoders": ErrorModel(encoder_sigma=ds.encoder_sigma),
        "wrist F/T noise": ErrorModel(ft_force_sigma=ds.ft_force_sigma,
                                      ft_torque_sigma=ds.ft_torque_sigma),
        "all datasheet": ds,
    }


def _budget(seeds, args) -> None:
    path = os.path.join(os.path.dirname(__file__), "results", "budget.json")
    rows = {}
    if args.sources and os.path.exists(path):
        # A partial rerun keeps the other rows of the saved budget.
        with open(path) as f:
            rows = json.load(f)["rows"]
    for name, em in budget_sources().items():
        if args.sources and not any(name.startswith(w) for w in args.sources):
            continue
        runs = run_error_study("l_bar", seeds, em, workers=args.workers, **CONTACT)
        s = summarize(runs)
        print(format_study(name, runs, s), flush=True)
        _save("budget_" + name.split(" (")[0].replace(" ", "_").replace("/", ""), runs, s, {})
        rows[name] = {m: {"n": v.n, "nees": v.nees_mean, "rmse_position": v.rmse_position,
                          "predicted_position": v.predicted_position,
                          "rmse_rotation": v.rmse_rotation,
                          "predicted_rotation": v.predicted_rotation}
                      for m, v in s.items()}
    with open(path, "w") as f:
        json.dump({"seeds": [seeds.start, seeds.stop - 1], **CONTACT, "rows": rows}, f, indent=1)




def _table1_rows(em, cal, seeds) -> None:
    """One plan repeated with new placements (the paper's 'tasks'), before and after ``cal``."""
    from planning.dual_arm import DualArmCell
    from planning.objects import l_bar
    from sim.mujoco.episode_setup import plan_episode

    plan = plan_episode(l_bar(), DualArmCell(), np.random.default_rng(seeds.start))
    out = {}
    for title, c in (("uncalibrated", None), ("calibrated", cal)):
        runs = run_error_study("l_bar", seeds, em, plan=plan, calibration=c, **CONTACT)
        s = summarize(runs)
        for m in ("gtsam", "handover_graph"):
            print(f"Table I signature, {title:12s} {m:15s} dp mean "
                  f"{np.round(s[m].mean_position * 1e3, 3)} mm, std "
                  f"{np.round(s[m].std_position * 1e3, 3)} mm (n = {s[m].n})", flush=True)
        out[title] = {m: {"n": v.n, "mean_position": v.mean_position.tolist(),
                          "std_position": v.std_position.tolist()} for m, v in s.items()}
    path = os.path.join(os.path.dirname(__file__), "results", "table1_signature.json")
    with open(path, "w") as f:
        json.dump({"seeds": [seeds.start, seeds.stop - 1], "table": out}, f, indent=1)


def _figure() -> None:
    """docs/error_budget.png from the saved budget and bias studies (sources with successes)."""
    from sim.studies.error_study import plot_error_budget

    here = os.path.join(os.path.dirname(__file__), "results")
    with open(os.path.join(here, "budget.json")) as f:
        rows = {k: v for k, v in json.load(f)["rows"].items() if v}
    for name, label in (("bias_before", "arm-b base bias, uncalibrated"),
                        ("bias_after", "arm-b base bias, calibrated")):
        path = os.path.join(here, f"{name}.json")
        if os.path.exists(path):
            with open(path) as f:
                rows[label] = json.load(f)["summary"]
    out = os.path.join(os.path.dirname(__file__), "..", "docs", "error_budget.png")
    print("wrote", plot_error_budget(rows, out))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("study", choices=["encoder", "bias", "budget", "figure"])
    p.add_argument("--calibration-episodes", type=int, default=10)
    p.add_argument("--table1-episodes", type=int, default=8)
    p.add_argument("--episodes", type=int, default=60)
    p.add_argument("--first-seed", type=int, default=1000)
    p.add_argument("--encoder-sigma", type=float, default=1e-4)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--sources", nargs="+", default=None,
                   help="budget: only the rows whose name starts with one of these "
                        "(e.g. 'wrist' 'all'); the other saved rows are kept")
    args = p.parse_args()
    seeds = range(args.first_seed, args.first_seed + args.episodes)
    t0 = time.perf_counter()
    if args.study == "encoder":
        em = ErrorModel(encoder_sigma=args.encoder_sigma)
        runs = run_error_study("l_bar", seeds, em, workers=args.workers, **CONTACT)
        s = summarize(runs)
        title = (f"encoder noise {args.encoder_sigma:.1e} rad alone, contact sigmas "
                 f"{CONTACT['sigma_translation'] * 1e3:.3f} mm / "
                 f"{math.degrees(CONTACT['sigma_rotation']):.4f} deg, seeds {seeds.start}.."
                 f"{seeds.stop - 1}")
        print(format_study(title, runs, s))
        _save("encoder", runs, s, {"encoder_sigma": args.encoder_sigma, **CONTACT})
    if args.study == "bias":
        _bias_study(seeds, args)
    if args.study == "budget":
        _budget(seeds, args)
    if args.study == "figure":
        _figure()
    print(f"wall {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
