"""The holding hand's locked-in pad shear, and what it does to the handovers (issue 12).

For each episode: the outcome, the gtsam error against MuJoCo's truth, the slip in hand b, and
the *shear* of each pad of the holding hand just before the receiving hand's pads touch: the
tangential part of the pad's net contact force, in the holder's jaw frame (N). The two pads'
shears point opposite ways, so they cancel on the object: an internal force of the grasp that
uses up its friction cone (docs/simulation.md, "Why parts stayed pinched and turned in
the holder").

Run: ``python benchmarks/bench_holder_shear.py --object box_mm.stl --scale 0.001 --seeds 10
--first 1000 [--clearance-mm 0] [--contact '{"noslip_iterations": 0, "impratio": 100.0}']
[--json out.json]``; ``--object`` takes a built-in part name too. One process, no workers.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import mujoco
import numpy as np

from estimator import se3


class ShearProbe:
    """``on_step`` callback: each pad's shear, N, every ``every`` steps, and the holder's shear
    at the last sample before the other hand's pads first touch the object (``before``)."""

    def __init__(self, every: int = 10) -> None:
        self.every, self.n, self.last = every, 0, {}
        self.index: dict | None = None
        self.before: list[dict[str, float]] = []
        self.last_touch: dict[str, float] = {}

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        from sim.mujoco.scene import SceneIndex, site_pose

        self.n += 1
        if self.n % self.every:
            return
        if self.index is None:
            self.index = {a: SceneIndex.of(model, a + "_") for a in "ab"}
            body = model.body("object").id
            self.object_geoms = {i for i in range(model.ngeom) if model.geom_bodyid[i] == body}
        f6, force = np.zeros(6), {}
        for i in range(data.ncon):
            c = data.contact[i]
            for arm, ix in self.index.items():
                pads = [int(g) for g in ix.pad_geoms]
                for g, o in ((int(c.geom1), int(c.geom2)), (int(c.geom2), int(c.geom1))):
                    if g in pads and o in self.object_geoms:
                        mujoco.mj_contactForce(model, data, i, f6)
                        R_world_jaw = site_pose(model, data, ix.grasp_site)[:3, :3]
                        f_jaw = R_world_jaw.T @ (c.frame.reshape(3, 3).T @ f6[:3])
                        key = (arm, pads.index(g))
                        force[key] = force.get(key, 0.0) + f_jaw
        # The jaw axis is y: the shear is the x and z components.
        shear = {k: float(np.hypot(v[0], v[2])) for k, v in force.items()}
        touching = {a for a, _ in shear}
        before = {a for a, _ in self.last}
        for arm in touching - before:
            # A new closing, not a contact point that comes back within the same one.
            held = {f"{a}{p}": v for (a, p), v in self.last.items() if a != arm}
            if held and data.time - self.last_touch.get(arm, -math.inf) > 1.0:
                self.before.append(held)
        for arm in touching:
            self.last_touch[arm] = data.time
        self.last = shear


def one_episode(obj, seed: int, contact: dict, clearance: float) -> dict:
    from sim.mujoco.contact import ContactSettings
    from sim.mujoco.episode import run_episode

    probe = ShearProbe()
    r = run_episode(obj, seed=seed, on_step=probe, planning_clearance=clearance,
                    contact=ContactSettings(**contact))
    row = {"seed": seed, "outcome": r.outcome.name, "message": r.message,
           "holder_shear_N": probe.before, "width_mm": [g.width * 1e3 for g in r.grasps]}
    if r.estimates:
        dp, dr = se3.relative_error(r.T_ref_object_true, r.estimates["gtsam"].T_ref_object)
        row |= {"dp_mm": dp * 1e3, "dr_deg": math.degrees(dr),
                "slip_mm": float(r.slip[0] * 1e3), "slip_deg": math.degrees(float(r.slip[1]))}
    return row


def main() -> None:
    import planning

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--object", default="l_bar", help="built-in part name or mesh file")
    parser.add_argument("--scale", type=float, default=None)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--first", type=int, default=1000)
    parser.add_argument("--clearance-mm", type=float, default=2.0)
    parser.add_argument("--contact", default="{}", help="ContactSettings fields, JSON")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    names = planning.parts.part_names()
    obj = args.object if args.object in names else planning.load_part(args.object,
                                                                       scale=args.scale)
    contact = json.loads(args.contact)
    rows = []
    for seed in range(args.first, args.first + args.seeds):
        row = one_episode(obj, seed, contact, args.clearance_mm * 1e-3)
        rows.append(row)
        print(f"seed {seed}: {row['outcome']} {row.get('dp_mm', math.nan):.4f} mm "
              f"{row.get('dr_deg', math.nan):.4f} deg slip {row.get('slip_mm', math.nan):.3f} mm "
              f"{row.get('slip_deg', math.nan):.3f} deg; holder shear before closings "
              f"{[{k: round(v, 1) for k, v in s.items()} for s in row['holder_shear_N']]} "
              f"{row['message'][:140]}", file=sys.stderr, flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"object": args.object, "contact": contact,
                       "clearance_mm": args.clearance_mm, "rows": rows}, f, indent=1)
    ok = [r for r in rows if r["outcome"] == "SUCCESS"]
    within = sum(r["dp_mm"] <= 0.2 and r["dr_deg"] <= 0.1 for r in ok)
    outcomes: dict[str, int] = {}
    for r in rows:
        outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
    print(f"{args.object} contact {contact} clearance {args.clearance_mm} mm: {outcomes}; "
          f"within 0.2 mm / 0.1 deg {within}/{len(rows)}")


if __name__ == "__main__":
    main()
