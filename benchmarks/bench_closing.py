"""The closing's rest test, the collision back end and the wrench filter (docs/simulation.md).

Two tables of "Why closings did not converge":

- ``collider``: the same plans and placements with MuJoCo's native convex collision (the
  default) and with libccd (``ContactSettings(native_ccd=False)``): outcome, gtsam error
  against MuJoCo's truth, the object's slip in hand b.
- ``filter``: one L bar episode with the datasheet wrist F/T noise, unfiltered and with the
  first-order wrench low-pass at several cut-offs: outcome, closing times, error. The same
  episode without noise is the baseline row.

Run: ``MUJOCO_GL=egl python benchmarks/bench_closing.py [collider|filter|both]
[--seeds 200 201 202] [--cutoffs 10 30 100 300]``. Prints one table per study.
"""

from __future__ import annotations

import argparse
import math
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")


from estimator import se3
from sim.mujoco.contact import ContactSettings
from sim.mujoco.episode import run_episode
from sim.mujoco.error_model import ErrorModel

#: The test configuration of tests/test_episode.py (faster joints, shorter settling).
FAST = {"joint_speed": 2.5, "settle_time": 0.1, "min_motion_time": 0.2}


def _row(r) -> dict:
    row = {"outcome": r.outcome.name, "message": r.message,
           "closings": [float(g.times[-1] - g.times[0]) for g in r.grasps],
           "slip": (float(r.slip[0]), float(r.slip[1]))}
    if r.estimates:
        row["error"] = se3.relative_error(r.T_ref_object_true, r.estimates["gtsam"].T_ref_object)
    return row


def _fmt(row: dict) -> str:
    if "error" not in row:
        return f"{row['outcome']} ({row['message'][:110]})"
    dp, dr = row["error"]
    return (f"SUCCESS {dp * 1e3:.4f} mm / {math.degrees(dr):.4f} deg, slip in b "
            f"{row['slip'][0] * 1e3:.3f} mm / {math.degrees(row['slip'][1]):.3f} deg, closings "
            f"{', '.join(f'{t:.2f}' for t in row['closings'])} s")


def collider(seeds: list[int]) -> None:
    cases = [("z_bracket", s, {}) for s in seeds] + [("l_bar", 1, FAST)]
    print("| part, seed | native (default) | libccd |")
    print("| --- | --- | --- |")
    for part, seed, cfg in cases:
        cells = [_fmt(_row(run_episode(part, seed=seed, contact=ContactSettings(native_ccd=n),
                                       **cfg)))
                 for n in (True, False)]
        print(f"| {part} {seed} | {cells[0]} | {cells[1]} |", flush=True)


def wrench_filter(cutoffs: list[float]) -> None:
    ds = ErrorModel.datasheet()
    ft = ErrorModel(ft_force_sigma=ds.ft_force_sigma, ft_torque_sigma=ds.ft_torque_sigma)
    print("| L bar seed 1 | wrench_filter_hz | result | wall s |")
    print("| --- | --- | --- | --- |")
    for label, em, fc in [("no noise", ErrorModel(), 0.0)] + [("F/T noise", ft, c)
                                                               for c in [0.0, *cutoffs]]:
        t = time.perf_counter()
        row = _row(run_episode("l_bar", seed=1, errors=em, wrench_filter_hz=fc))
        print(f"| {label} | {fc:g} | {_fmt(row)} | {time.perf_counter() - t:.1f} |",
              flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("study", nargs="?", default="both", choices=["collider", "filter", "both"])
    p.add_argument("--seeds", type=int, nargs="+", default=[200, 201, 202])
    p.add_argument("--cutoffs", type=float, nargs="+", default=[10.0, 30.0, 100.0, 300.0])
    args = p.parse_args()
    if args.study in ("filter", "both"):
        wrench_filter(args.cutoffs)
    if args.study in ("collider", "both"):
        collider(args.seeds)


if __name__ == "__main__":
    main()
