"""Where a base calibration's systematic error comes from: MuJoCo's truth of every rigid hold.

The calibration (``sim.calibrate_arm_base``) takes the object as rigid in the holding hand from
one reading to the next. This study runs the calibration episodes of the bias study
(``bench_error_sources.py bias``), then, with MuJoCo's truth:

* per episode, the object's motion in the holding hand over each hold (grasp k-1's reading to
  the holder's reading at grasp k), and the part of it during grasp k's closing;
* the calibrated bias error with the holder readings as measured, and with the readings a rigid
  hold would have given, one hold at a time (the holds whose motion makes the error);
* leave one out: the bias error without each usable episode.

Run from the repository root::

    MUJOCO_GL=egl python benchmarks/bench_calibration_holds.py --first-seed 8800

Writes ``benchmarks/results/calibration_holds.json`` (docs/error_model.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
from bench_error_sources import BASE_BIAS, CONTACT

from estimator import se3
from planning.dual_arm import DualArmCell
from sim.errors import SimConfigError
from sim.mujoco.calibration_loop import (
    calibrate_arm_base,
    calibration_episodes,
    calibration_rejection,
    candidate_plans,
    true_bias,
)
from sim.mujoco.error_model import ErrorModel


def _mm_deg(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    d = se3.log(se3.inverse(T_a) @ T_b)
    return float(np.linalg.norm(d[3:]) * 1e3), float(math.degrees(np.linalg.norm(d[:3])))


def _held(record, *, as_holder: bool) -> np.ndarray:
    """The object in the hand's TCP frame (MuJoCo's truth), as closer or as later holder."""
    T_hand = record.T_world_holder_true if as_holder else record.T_world_grasp_true
    return se3.inverse(T_hand) @ record.T_world_object_true


def _rigid(result, holds):
    """The episode with the holder readings of ``holds`` (grasp indices) made rigid."""
    g = list(result.grasps)
    for k in holds:
        if k < len(g):
            motion = _held(g[k], as_holder=True) @ se3.inverse(_held(g[k - 1], as_holder=False))
            g[k] = dataclasses.replace(g[k], T_world_holder=g[k].T_world_holder @ motion)
    return dataclasses.replace(result, grasps=g)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--first-seed", type=int, default=8800)
    p.add_argument("--episodes", type=int, default=10)
    args = p.parse_args()
    cell = DualArmCell()
    em = ErrorModel(base_bias={"b": BASE_BIAS})
    B_true = true_bias(em, cell, "b")
    candidates = candidate_plans("l_bar")
    runs = calibration_episodes("l_bar", args.episodes, errors=em, seed=args.first_seed,
                                candidates=candidates, **CONTACT)
    episodes = []
    for i, r in enumerate(runs):
        c = next(j for j, x in enumerate(candidates) if x.plan is r.plan)
        holds = []
        for k in range(1, len(r.grasps)):
            g0, g1 = r.grasps[k - 1], r.grasps[k]
            mm, deg = _mm_deg(_held(g0, as_holder=False), _held(g1, as_holder=True))
            holds.append({"hand": g1.holder, "from": k, "to": k + 1, "mm": mm, "deg": deg,
                          "closing_mm": float(g1.holder_disturbance[0] * 1e3),
                          "closing_deg": float(math.degrees(g1.holder_disturbance[1]))})
        carries = [m.label for m in r.plan.motions if "carry" in m.label]
        why = calibration_rejection(r)
        episodes.append({"seed": args.first_seed + i, "candidate": c,
                         "planning_seed": candidates[c].seed, "outcome": r.outcome.value,
                         "carries": carries, "rejected": why, "holds": holds})
        print(f"seed {args.first_seed + i} candidate {c} {r.outcome.value} {carries} "
              f"{why or 'used'}")
        for h in holds:
            print(f"    hand {h['hand']} {h['from']}->{h['to']}: {h['mm']:.4f} mm / "
                  f"{h['deg']:.4f} deg (closing {h['closing_mm']:.4f} mm)")

    def bias_error(results) -> dict:
        cal = calibrate_arm_base(results, "b", errors=em, on_unobservable="flag", **CONTACT)
        d = se3.log(se3.inverse(B_true) @ cal.T_bias)
        return {"rotation_deg": np.degrees(d[:3]).tolist(),
                "translation_mm": (d[3:] * 1e3).tolist(),
                "std_rotation_deg": np.degrees(cal.std_rotation).tolist(),
                "std_translation_mm": (cal.std_translation * 1e3).tolist(),
                "chi2": cal.total_chi2, "dof": cal.total_dof,
                "unobservable": list(cal.unobservable)}

    rigid = {}
    for name, holds in (("as measured", []), ("hold 1->2 rigid", [1]), ("hold 2->3 rigid", [2]),
                        ("hold 3->4 rigid", [3]), ("all holds rigid", [1, 2, 3])):
        rigid[name] = e = bias_error([_rigid(r, holds) for r in runs])
        print(f"{name:16s} rotation {np.round(e['rotation_deg'], 4).tolist()} deg, translation "
              f"{np.round(e['translation_mm'], 4).tolist()} mm, chi2 {e['chi2']:.1f} / {e['dof']}, "
              f"unobservable {len(e['unobservable'])}")
    usable = [i for i, r in enumerate(runs) if not calibration_rejection(r)]
    loo = {}
    for j in usable:
        try:
            loo[args.first_seed + j] = e = bias_error([runs[i] for i in usable if i != j])
        except SimConfigError as exc:  # e.g. the calibration did not converge
            loo[args.first_seed + j] = {"error": f"{type(exc).__name__}: {exc}"}
            continue
        print(f"without seed {args.first_seed + j}: rotation "
              f"{np.linalg.norm(e['rotation_deg']):.4f} deg, translation "
              f"{np.linalg.norm(e['translation_mm']):.4f} mm, "
              f"unobservable {len(e['unobservable'])}")
    path = os.path.join(os.path.dirname(__file__), "results", "calibration_holds.json")
    with open(path, "w") as f:
        json.dump({"first_seed": args.first_seed, "episodes": episodes, "rigid": rigid,
                   "leave_one_out": loo}, f, indent=1)


if __name__ == "__main__":
    main()
