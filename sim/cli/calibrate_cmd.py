"""``regrasp calibrate LOG...``: one arm's base-pose bias from per-arm logs -> calibration file."""

from __future__ import annotations

import argparse
import json
import math
from typing import IO

import numpy as np

import estimator
from estimator import se3
from sim.errors import CalibrationFileError

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the ``calibrate`` subcommand."""
    p = sub.add_parser(
        "calibrate",
        help="calibrate one arm's base pose from several per-arm logs",
        description="Read regrasp logs with \"frame\": \"arm_base\" (docs/log_format.md), all "
        "with the same believed base poses, estimate the base-pose bias of one arm on one "
        "factor graph (estimator.calibrate_handover_bias) and write a calibration file "
        "(docs/calibration_format.md) for `regrasp estimate LOG --calibration FILE`.",
    )
    p.add_argument("logs", nargs="+", help="per-arm logs, one handover sequence each")
    p.add_argument("--arm", default="b", help="the arm to calibrate (the other is the gauge)")
    p.add_argument("--out", default="calibration.json", help="calibration file to write")
    p.add_argument("--allow-unobservable", action="store_true",
                   help="write the file even if some bias direction is not pinned (those "
                   "directions are then named in the file and left at the start value)")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(run=run)


def run(args: argparse.Namespace, out: IO[str]) -> int:
    """Run the subcommand; returns the exit code."""
    from sim.calibration_file import dumps_calibration  # GTSAM's results: not with the CLI

    logs = [estimator.load_log(path) for path in args.logs]
    bases = None
    for path, log in zip(args.logs, logs, strict=True):
        if log.measured is None:
            raise CalibrationFileError(f"{path}: calibration needs per-arm logs (\"frame\": "
                                       "\"arm_base\"); this one has the reference-frame layout")
        if bases is None:
            bases = log.T_world_base
        elif set(bases) != set(log.T_world_base) or not all(
                np.array_equal(bases[a], log.T_world_base[a]) for a in bases):
            raise CalibrationFileError(f"{path}: its base poses differ from {args.logs[0]}'s; "
                                       "all logs must be read through the same believed bases")
    sigmas = next((log.reading_sigmas for log in logs if log.reading_sigmas is not None), None)
    kw = {} if sigmas is None else {"reading_sigma_translation": sigmas[0],
                                    "reading_sigma_rotation": sigmas[1]}
    result = estimator.calibrate_handover_bias(
        [log.measured for log in logs], bases, arm=args.arm,
        on_unobservable="flag" if args.allow_unobservable else "raise", **kw)
    with open(args.out, "w", encoding="utf-8") as f:
        f.write(dumps_calibration(result, trials=len(logs),
                                  metadata={"source": "regrasp calibrate",
                                            "logs": [str(p) for p in args.logs]}) + "\n")
    xi = se3.log(result.T_bias)
    if args.json:
        doc = {"arm": result.arm, "file": str(args.out), "rotvec_rad": xi[:3].tolist(),
               "translation_m": result.T_bias[:3, 3].tolist(),
               "std_rotation_rad": result.std_rotation.tolist(),
               "std_translation_m": result.std_translation.tolist(),
               "unobservable": list(result.unobservable), "total_chi2": result.total_chi2,
               "total_dof": result.total_dof, "consistent": result.consistent}
        out.write(json.dumps(doc, indent=1) + "\n")
        return 0
    out.write(f"arm {result.arm!r} base bias from {len(logs)} logs (world frame):\n")
    out.write("  rotvec      [" + " ".join(f"{math.degrees(v):.5f}" for v in xi[:3])
              + "] deg, 1-sigma [" + " ".join(f"{math.degrees(v):.5f}"
                                              for v in result.std_rotation) + "]\n")
    out.write("  translation [" + " ".join(f"{v * 1e3:.4f}" for v in result.T_bias[:3, 3])
              + "] mm, 1-sigma [" + " ".join(f"{v * 1e3:.4f}" for v in result.std_translation)
              + "]\n")
    out.write(f"  total chi2 {result.total_chi2:.3g} ({result.total_dof} dof, "
              f"p = {result.total_p_value:.3g})\n")
    for u in result.unobservable:
        out.write(f"  NOT PINNED: {u}\n")
    out.write(f"wrote {args.out}\n")
    return 0
