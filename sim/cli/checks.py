"""The command line's argument checks, run after parsing and before any work.

argparse checks types (``type=int``, ``choices``); the values are checked here, by the option's
name, for every subcommand at once: a negative seed, zero trials, a NaN clearance, a missing
input file or a video name the renderer cannot write is refused in one line (exit 2) before
an episode, a plan or a Monte Carlo run starts, instead of after it or as a traceback from
numpy. :func:`sim.cli.check_argv` runs the parser and these checks alone, without the work
(the fuzz suite drives it).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from sim.errors import SimConfigError

__all__ = ["check_args"]

#: Options that count something: at least 1.
_COUNTS = ("trials", "sweep_trials", "episodes", "limit_samples")
#: Options that are a non-negative integer.
_NON_NEGATIVE_INTS = ("seed", "workers", "rest", "improve_expansions")
#: Options that are a finite number >= 0 (mm, deg, kg/m^3 as the help says).
_NON_NEGATIVE_FLOATS = ("clearance_mm", "noise_mm", "noise_deg")
#: Input files that must exist before the work starts.
_INPUT_FILES = ("mesh", "log", "calibration")


def _flag(dest: str) -> str:
    return "--" + dest.replace("_", "-")


def check_args(args: argparse.Namespace) -> None:
    """Check the parsed arguments of any subcommand.

    Raises:
        SimConfigError: An out-of-range value or a missing input file; the message names the
            option and the value.
        VideoError: A ``--video`` name without a ``.mp4`` or ``.gif`` suffix.
    """
    values = vars(args)
    for dest in _COUNTS:
        if dest in values and values[dest] < 1:
            raise SimConfigError(f"{_flag(dest)} must be at least 1, got {values[dest]}")
    for dest in _NON_NEGATIVE_INTS:
        if dest in values and values[dest] < 0:
            raise SimConfigError(f"{_flag(dest)} must be >= 0, got {values[dest]}")
    for seed in values.get("seeds") or ():
        if seed < 0:
            raise SimConfigError(f"--seeds must be >= 0, got {seed}")
    for dest in _NON_NEGATIVE_FLOATS:
        if dest in values and not math.isfinite(values[dest]):
            raise SimConfigError(f"{_flag(dest)} must be finite, got {values[dest]}")
        if dest in values and not values[dest] >= 0:
            raise SimConfigError(f"{_flag(dest)} must be >= 0, got {values[dest]}")
    if "density" in values and not (math.isfinite(args.density) and args.density > 0):
        raise SimConfigError(f"--density must be a finite number > 0, got {args.density}")
    if values.get("scale") is not None and not (math.isfinite(args.scale) and args.scale > 0):
        raise SimConfigError(f"--scale must be a finite number > 0, got {args.scale}")
    if values.get("yaw_deg") is not None and not math.isfinite(args.yaw_deg):
        raise SimConfigError(f"--yaw-deg must be finite, got {args.yaw_deg}")
    if "min_plan_probability" in values and not 0.0 <= args.min_plan_probability <= 1.0:
        raise SimConfigError(f"--min-plan-probability must be in [0, 1], got "
                             f"{args.min_plan_probability}")
    files = [(dest, values[dest]) for dest in _INPUT_FILES if values.get(dest)]
    files += [("logs", path) for path in values.get("logs") or ()]
    for flag, path in files:
        if not Path(path).is_file():
            raise SimConfigError(f"{flag}: file {str(path)!r} does not exist")
    if values.get("video"):
        from sim.mujoco.render import check_video_path  # imports mujoco: only when a video is asked

        check_video_path(args.video)
