"""The headline study: MuJoCo success rate and estimate error versus placement uncertainty.

For each object and each placement level (Gaussian x/y and yaw sigmas), :func:`run_study` runs
``episodes`` MuJoCo episodes (:func:`sim.mujoco.episode.run_episode`, seeds ``seed ..
seed+episodes-1``, the same seeds at every level) with the planner's belief equal to the level, and
records per episode the outcome, the drawn placement error, the gtsam estimate error against
MuJoCo's truth, the plan's success probability and certificate and the planning time.
:func:`physical_limit` computes, for the same placement model, the probability that *any* first
grasp of the object keeps it inside the opening range with both pads on their faces (an upper bound
on success). :func:`write_report` writes the table and the figures.

``regrasp robustness`` runs it from the command line (``docs/robustness.md``).
"""

from __future__ import annotations

import concurrent.futures
import json
import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from estimator import kernels, se3
from planning.antipodal import plan_grasps
from planning.dual_arm import DualArmCell
from planning.parts import Part, resolve_part
from planning.uncertainty import PlacementBelief, RobustChecker, first_step
from sim.errors import SimConfigError
from sim.mujoco.episode import Outcome, run_episode
from sim.studies.levels import Level

# The placement levels are sim.studies.levels.Level (a module without MuJoCo, for the CLI).
__all__ = ["EpisodeRow", "load_rows", "merge_rows", "physical_limit", "run_study", "write_report"]


@dataclass(frozen=True)
class EpisodeRow:
    """One episode of the study (SI units; ``nan`` where an episode has no estimate).

    Attributes:
        obj: Object name.
        sigma_position: Level's slide std, m.
        sigma_yaw: Level's yaw std, rad.
        seed: Episode seed.
        outcome: :class:`sim.mujoco.episode.Outcome` value.
        message: Why it failed (empty on success).
        placement_position: Norm of the drawn x/y placement error, m.
        placement_yaw: Absolute drawn yaw error, rad.
        error_position: gtsam estimate vs MuJoCo truth, translation norm, m.
        error_rotation: gtsam estimate vs MuJoCo truth, rotation angle, rad.
        success_probability: The plan's success probability under its belief (``nan``: none).
        certificate: The plan's certified scale of its last step (``nan``: none).
        planning_time: Handover search time, s (``nan``: no plan).
        wall_time: Wall-clock time of the episode, s.
    """

    obj: str
    sigma_position: float
    sigma_yaw: float
    seed: int
    outcome: str
    message: str
    placement_position: float
    placement_yaw: float
    error_position: float
    error_rotation: float
    success_probability: float
    certificate: float
    planning_time: float
    wall_time: float


def run_one(obj: str | Part, level: Level, seed: int, config: dict) -> EpisodeRow:
    """Run one episode of the study (a module-level function: pool workers pickle it).

    ``obj``: a built-in part name or a :class:`planning.parts.Part` (a user's mesh), whose
    ``name`` the row carries.
    """
    import time

    t0 = time.perf_counter()
    r = run_episode(obj, seed, placement_sigma_position=level.sigma_position,
                    placement_sigma_yaw=level.sigma_yaw, **config)
    E = se3.inverse(r.T_world_object_assumed) @ r.T_world_object_placed
    ep = er = math.nan
    if r.outcome is Outcome.SUCCESS:
        D = se3.inverse(r.T_ref_object_true) @ r.estimates["gtsam"].T_ref_object
        ep = float(np.linalg.norm(D[:3, 3]))
        er = float(math.acos(max(-1.0, min(1.0, (np.trace(D[:3, :3]) - 1.0) / 2.0))))
    plan = r.plan
    prob = plan.success_probability if plan is not None else None
    cert = plan.certificate[-1] if plan is not None and plan.certificate else math.nan
    name = obj if isinstance(obj, str) else obj.name
    return EpisodeRow(name, level.sigma_position, level.sigma_yaw, seed, r.outcome.value,
                      r.message, float(np.hypot(E[0, 3], E[1, 3])),
                      abs(math.atan2(E[1, 0], E[0, 0])), ep, er,
                      math.nan if prob is None else prob, float(cert),
                      plan.planning_time if plan is not None else math.nan,
                      time.perf_counter() - t0)


def run_study(objects: Sequence[str | Part], levels: Sequence[Level], *, episodes: int, seed: int,
              executor: concurrent.futures.Executor | None = None,
              progress: Callable[[int], None] | None = None, **config: object
              ) -> list[EpisodeRow]:
    """Run ``episodes`` episodes per object and level; rows in (object, level, seed) order.

    Args:
        objects: Built-in part names (``"l_bar"``, ``"diamond_l"``) or
            :class:`planning.parts.Part` objects (a user's mesh, :func:`planning.load_part`).
        levels: Placement levels.
        episodes: Episodes per object and level.
        seed: First seed; episode ``i`` of every level uses ``seed + i``.
        executor: Runs the episodes (a process pool or a Dask executor); ``None``: here.
        progress: Called with 1 after each episode.
        **config: Further :class:`sim.mujoco.episode.EpisodeConfig` fields for every episode.

    Raises:
        SimConfigError: On ``episodes < 1``.
    """
    if episodes < 1:
        raise SimConfigError(f"episodes must be >= 1, got {episodes!r}")
    jobs = [(o, lv, seed + i) for o in objects for lv in levels for i in range(episodes)]
    rows: dict[int, EpisodeRow] = {}
    if executor is None:
        for k, job in enumerate(jobs):
            rows[k] = run_one(*job, dict(config))
            if progress:
                progress(1)
    else:
        futures = {executor.submit(run_one, *job, dict(config)): k for k, job in enumerate(jobs)}
        for fut in concurrent.futures.as_completed(futures):
            rows[futures[fut]] = fut.result()
            if progress:
                progress(1)
    return [rows[k] for k in range(len(jobs))]


def load_rows(path: Path) -> list[EpisodeRow]:
    """The episodes of an ``episodes.json`` written by :func:`write_report` (none if absent)."""
    if not path.is_file():
        return []
    return [EpisodeRow(**d) for d in json.loads(path.read_text())["episodes"]]


def merge_rows(old: Sequence[EpisodeRow], new: Sequence[EpisodeRow]) -> list[EpisodeRow]:
    """``old`` and ``new`` by (object, level, seed), ``new`` replacing; sorted by that key."""
    def key(r: EpisodeRow) -> tuple:
        return (r.obj, r.sigma_position, r.sigma_yaw, r.seed)
    merged = {key(r): r for r in old} | {key(r): r for r in new}
    return [merged[k] for k in sorted(merged)]


def physical_limit(obj: str | Part, level: Level, *, samples: int = 200, seed: int = 0,
                   cell: DualArmCell | None = None) -> float:
    """Probability that *some* first grasp fits the object, at a placement drawn from ``level``.

    A grasp fits a sampled placement when, with the fingers open to the full stroke, they and
    the body clear the object over the approach and the table, and both conformed pads keep the
    contact fraction on their faces (the checks of :mod:`planning.uncertainty`, for grasp 1
    alone, with no arm, IK or handover constraint): an upper bound on any plan's success.

    Args:
        obj: A built-in part name or a :class:`planning.parts.Part`.
        level: The placement model (Gaussian).
        samples: Placement samples.
        seed: Seeds the samples and the grasp sampler.
        cell: The cell (its gripper and table); default :class:`planning.dual_arm.DualArmCell`.
    """
    cell = cell or DualArmCell()
    mesh = resolve_part(obj).mesh
    belief = PlacementBelief(level.sigma_position, level.sigma_yaw, n_samples=samples,
                             seed=seed)
    inv_err = kernels.inverse(belief.errors() if not belief.is_exact else np.eye(4)[None])
    checker = RobustChecker(mesh, cell.gripper, approach_distance=0.06)
    grasps = plan_grasps(mesh, cell.gripper, np.random.default_rng(seed), n_samples=600)
    z_table = float(mesh.bounds[0, 2])
    stroke = cell.gripper.stroke
    fits = np.zeros(len(inv_err), dtype=bool)
    for g in grasps:
        if not checker.clears_table(g, stroke, z_table):
            continue
        todo = ~fits
        if not todo.any():
            break
        check = first_step(checker, g, inv_err[todo], stroke)
        idx = np.flatnonzero(todo)
        fits[idx[check.ok]] = True
    return float(fits.mean())


def _stats(rows: Sequence[EpisodeRow]) -> dict:
    ok = [r for r in rows if r.outcome == Outcome.SUCCESS.value]
    ep = np.array([r.error_position for r in ok])
    er = np.array([r.error_rotation for r in ok])
    return {
        "n": len(rows), "success": len(ok),
        "causes": Counter(r.outcome for r in rows if r.outcome != Outcome.SUCCESS.value),
        "pos_median": float(np.median(ep)) if len(ep) else math.nan,
        "pos_max": float(np.max(ep)) if len(ep) else math.nan,
        "rot_median": float(np.median(er)) if len(er) else math.nan,
        "rot_max": float(np.max(er)) if len(er) else math.nan,
        "plan_p": float(np.nanmean([r.success_probability for r in rows])),
        "plan_t_max": float(np.nanmax([r.planning_time for r in rows] + [0.0])),
    }


def format_table(rows: Sequence[EpisodeRow], limits: dict[tuple[str, str], float]) -> str:
    """The study as a Markdown table: success, limit, ratio, causes, estimate error."""
    head = ("| object | placement sigma x,y / yaw | success | physical limit | ratio | "
            "mean plan P | failures | error median mm / deg | error max mm / deg | "
            "max planning s |")
    lines = [head, "|" + " --- |" * 10]
    groups: dict[tuple[str, float, float], list[EpisodeRow]] = {}
    for r in rows:
        groups.setdefault((r.obj, r.sigma_position, r.sigma_yaw), []).append(r)
    for (obj, sp, sy), rs in groups.items():
        lv = Level(sp, sy)
        s = _stats(rs)
        rate = s["success"] / s["n"]
        lim = limits.get((obj, lv.label), math.nan)
        causes = ", ".join(f"{k} {v}" for k, v in sorted(s["causes"].items())) or "-"
        deg = math.degrees(1.0)
        lines.append(
            f"| {obj} | {lv.label} | {s['success']}/{s['n']} ({rate:.0%}) | {lim:.1%} | "
            f"{rate / lim if lim > 0 else math.nan:.2f} | {s['plan_p']:.3f} | {causes} | "
            f"{s['pos_median'] * 1e3:.4f} / {s['rot_median'] * deg:.4f} | "
            f"{s['pos_max'] * 1e3:.4f} / {s['rot_max'] * deg:.4f} | {s['plan_t_max']:.2f} |")
    return "\n".join(lines)


def write_report(out: Path, rows: Sequence[EpisodeRow], limits: dict[tuple[str, str], float]
                 ) -> tuple[str, list[Path]]:
    """Write ``episodes.json``, ``table.md`` and the PNG figures into ``out``.

    Returns:
        The table text and the paths written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    files = [out / "episodes.json", out / "table.md"]
    files[0].write_text(json.dumps({"episodes": [asdict(r) for r in rows],
                                    "physical_limit": [
                                        {"object": o, "level": lv, "probability": p}
                                        for (o, lv), p in limits.items()]}, indent=1))
    table = format_table(rows, limits)
    files[1].write_text(table + "\n")
    objects = sorted({r.obj for r in rows})
    levels = sorted({(r.sigma_position, r.sigma_yaw) for r in rows})
    x = np.arange(len(levels))
    labels = [Level(*lv).label.replace(" / ", "\n") for lv in levels]

    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for obj in objects:
        rate, lim, pos_med, pos_max = [], [], [], []
        for lv in levels:
            rs = [r for r in rows if r.obj == obj and (r.sigma_position, r.sigma_yaw) == lv]
            s = _stats(rs)
            rate.append(s["success"] / s["n"])
            lim.append(limits.get((obj, Level(*lv).label), math.nan))
            pos_med.append(s["pos_median"] * 1e3)
            pos_max.append(s["pos_max"] * 1e3)
        line = ax[0].plot(x, rate, "o-", label=f"{obj}: MuJoCo")[0]
        ax[0].plot(x, lim, "--", color=line.get_color(), label=f"{obj}: physical limit")
        ax[1].semilogy(x, pos_med, "o-", color=line.get_color(), label=f"{obj}: median")
        ax[1].semilogy(x, pos_max, "v:", color=line.get_color(), label=f"{obj}: max")
    ax[0].set(ylabel="success rate", ylim=(0, 1.05), title="success vs placement uncertainty")
    ax[1].set(ylabel="estimate error, mm (successes)", title="gtsam vs MuJoCo truth")
    for a in ax:
        a.set_xticks(x, labels, fontsize=8)
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.tight_layout()
    files.append(out / "success_vs_uncertainty.png")
    fig.savefig(files[-1], dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(1, len(objects), figsize=(5.5 * len(objects), 4), squeeze=False)
    for a, obj in zip(ax[0], objects, strict=True):
        rs = [r for r in rows if r.obj == obj]
        init = np.array([r.placement_position for r in rs if r.placement_position > 0]) * 1e3
        fin = np.array([r.error_position for r in rs if r.outcome == "success"]) * 1e3
        lo = max(1e-5, min(init.min() if len(init) else 1, fin.min() if len(fin) else 1) / 2)
        hi = max(init.max() if len(init) else 1, fin.max() if len(fin) else 1) * 2
        bins = np.logspace(math.log10(lo), math.log10(hi), 40)
        a.hist(init, bins=bins, alpha=0.6, label="initial placement error (x/y)")
        a.hist(fin, bins=bins, alpha=0.6, label="final estimate error (gtsam)")
        a.set_xscale("log")
        a.set(xlabel="position error, mm (log)", ylabel="episodes", title=obj)
        a.legend(fontsize=8)
    fig.tight_layout()
    files.append(out / "uncertainty_reduction.png")
    fig.savefig(files[-1], dpi=120)
    plt.close(fig)
    return table, files
