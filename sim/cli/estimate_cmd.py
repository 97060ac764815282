"""``regrasp estimate LOG``: the object pose from a log of measured jaw poses."""

from __future__ import annotations

import argparse
import json
import math
from typing import IO

import numpy as np

import estimator
from estimator import PoseEstimate
from sim.cli.common import display_rotation_vector
from sim.cli.serialize import estimate_to_dict, to_jsonable

__all__ = ["add_parser", "format_estimate", "report_log", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the ``estimate`` subcommand."""
    p = sub.add_parser(
        "estimate",
        help="estimate the object pose from a log file of measured jaw poses",
        description="Read a regrasp log (docs/log_format.md) and print the estimated object "
        "pose in the log's reference frame, its uncertainty and per-grasp diagnostics.",
    )
    p.add_argument("log", help="path of the JSON log (format bimanual-regrasp-log, version 1)")
    p.add_argument("--method", default="gtsam",
                   help="estimator: paper, exact, gtsam, casadi, handover_graph (per-arm "
                   "'arm_base' logs: the raw readings on one factor graph), or 'all' "
                   "(default: gtsam)")
    p.add_argument("--robust", default=None,
                   help="robust kernel for gtsam: huber, cauchy, tukey or gnc")
    p.add_argument("--calibration", default=None, metavar="FILE",
                   help="a base calibration (regrasp calibrate, docs/calibration_format.md) "
                   "applied to its arm's readings; per-arm logs only")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(run=run)


def format_estimate(est: PoseEstimate, T_true: np.ndarray | None = None,
                    like: np.ndarray | None = None) -> str:
    """Human-readable summary of one estimate (mm and deg).

    Args:
        est: The estimate.
        T_true: ``(4, 4)`` ground truth in the reference frame, if the log has it.
        like: ``(4, 4)`` pose whose printed rotation vector this one should match (the first
            estimate of a list); the truth when given (see
            :func:`sim.cli.common.display_rotation_vector`).
    """
    T = est.T_ref_object
    p = T[:3, 3] * 1e3
    r = np.degrees(display_rotation_vector(T, like=T_true if T_true is not None else like))
    lines = [
        f"method {est.method}",
        f"  position  [{p[0]:10.4f} {p[1]:10.4f} {p[2]:10.4f}] mm",
        f"  rotvec    [{r[0]:10.4f} {r[1]:10.4f} {r[2]:10.4f}] deg",
    ]
    if est.covariance is not None:
        std = np.sqrt(np.diag(est.covariance))
        lines.append("  1-sigma   rotation [" + " ".join(f"{math.degrees(s):.4f}" for s in std[:3])
                     + "] deg, translation [" + " ".join(f"{s * 1e3:.4f}" for s in std[3:])
                     + "] mm (body frame)")
    lines.append("  chi2 per grasp  " + " ".join(f"{c:.3g}" for c in est.chi2))
    diag = est.info.get("diagnostics")
    if diag is not None:
        lines.append(f"  condition number {diag.condition_number:.3g}, total chi2 "
                     f"{diag.total_chi2:.3g} ({diag.total_dof} dof, p = {diag.total_p_value:.3g})")
        lines.append(f"  state {diag.state}: {diag.reliability.message}"
                     if diag.reliability is not None else f"  state {diag.state}")
        if diag.flagged:
            lines.append(f"  FLAGGED grasps (likely slipped): {list(diag.flagged)}")
        if diag.unobservable:
            lines.append("  unobservable: " + "; ".join(diag.unobservable))
    if T_true is not None:
        err = estimate_to_dict(est, T_true)["error"]
        lines.append(f"  error vs truth {err['position_m'] * 1e3:.4f} mm, "
                     f"{math.degrees(err['rotation_rad']):.4f} deg")
    return "\n".join(lines)


def run(args: argparse.Namespace, out: IO[str]) -> int:
    """Run the subcommand; returns the exit code."""
    return report_log(args.log, out, method=args.method, robust=args.robust,
                      calibration=args.calibration, as_json=args.json)


def report_log(path: str, out: IO[str], *, method: str = "all", robust: str | None = None,
               calibration: str | None = None, as_json: bool = False) -> int:
    """Estimate from the log at ``path`` and write the report to ``out``; returns 0.

    ``method="all"`` runs every method that applies and lists the ones that do not (also what
    ``regrasp compare --log`` prints).
    """
    log = estimator.load_log(path)
    if calibration:
        from sim.calibration_file import calibrate_log, load_calibration  # imports GTSAM

        log = calibrate_log(log, load_calibration(calibration))
    if method == "all":
        methods = list(estimator.METHODS) + (["handover_graph"] if log.measured else [])
    else:
        methods = [method]
    if "handover_graph" in methods and log.measured is None:
        raise estimator.InvalidOptionError(
            f"--method handover_graph needs a log with \"frame\": \"arm_base\" (the raw "
            f"per-arm readings); {path} has the reference-frame layout"
        )
    if robust and method not in ("gtsam", "all"):
        raise estimator.InvalidOptionError(
            f"--robust {robust} needs --method gtsam (or all), got --method {method}"
        )
    results, skipped = [], []
    for name in methods:
        try:
            results.append(_estimate(log, name, robust))
        except estimator.EstimatorError as exc:
            if method != "all":
                raise
            # --method all: a method that does not apply (paper needs exactly three grasps)
            # is reported, and the others still run.
            skipped.append((name, str(exc)))
    if not results:
        raise estimator.InvalidObservationError(
            "no method applies to this log: " + "; ".join(f"{m}: {why}" for m, why in skipped))
    warning = None
    if log.outcome is not None and log.outcome != "SUCCESS":
        warning = (f"warning: the log records an episode that ended in {log.outcome}; its "
                   "poses may not be those of one rigid grasp sequence")
    if as_json:
        doc = {"log": str(path), "grasps": len(log.observations), "outcome": log.outcome,
               "estimates": [estimate_to_dict(e, log.T_ref_object_true) for e in results],
               "skipped": [{"method": m, "reason": why} for m, why in skipped]}
        out.write(json.dumps(to_jsonable(doc), indent=1) + "\n")
    else:
        out.write(f"{path}: {len(log.observations)} grasps\n")
        if warning:
            out.write(warning + "\n")
        for est in results:
            out.write(format_estimate(est, log.T_ref_object_true,
                                      like=results[0].T_ref_object) + "\n")
        for method, why in skipped:
            out.write(f"method {method}: does not apply: {why}\n")
    return 0


def _estimate(log: estimator.RegraspLog, method: str, robust: str | None) -> PoseEstimate:
    if method == "handover_graph":
        sigmas = {} if log.reading_sigmas is None else {
            "reading_sigma_translation": log.reading_sigmas[0],
            "reading_sigma_rotation": log.reading_sigmas[1]}
        return estimator.estimate_handover(log.measured, log.T_world_base, **sigmas)
    # With --method all, the kernel applies to gtsam, the only method that has kernels.
    kwargs = {"robust": robust} if robust and method == "gtsam" else {}
    return estimator.estimate(log.observations, method=method, **kwargs)
