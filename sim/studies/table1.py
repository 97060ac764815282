"""The paper's Table I in simulation: three placements per object, admittance and estimate.

``run_table1()`` runs :func:`sim.mujoco.episode.run_episode` for the L bar (rows L1–L3) and the
diamond ("tilted") L (TL1–TL3), one seeded random placement per row, and ``format_table1`` prints
the paper's layout in Markdown. ``regrasp table1 --out docs/table1_sim.md`` writes it.

Definitions (SI in the data, mm and degrees in print):

- *Displacement by admittance* of grasp k (2 or 3), the paper's "second/third grasp" columns:
  the conformed jaw pose in the frame of the commanded one,
  ``D = inv(T_commanded) @ T_conformed``, both from the receiving arm's joint encoders (FK):
  commanded = the plan's grasp configuration, where the arm was sent; conformed = where the
  admittance let the jaw settle on the object. ``Δp = D[:3, 3]`` (commanded grasp frame: y the
  jaw axis, z the approach), ``Δw`` = rotation vector of ``D[:3, :3]``.
- *Object error* of a method, the paper's "object" columns: the estimated object pose in the
  frame of MuJoCo's true one, ``E = inv(T_ref_object_true) @ T_ref_object_estimate``;
  ``Δp = E[:3, 3]`` (true object frame), ``Δw`` = rotation vector of ``E[:3, :3]``. The paper
  compares with an optical tracker that has a systematic offset; here the truth is exact, so
  this is the absolute error.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

import estimator
from estimator import se3
from planning.parts import BUILTIN_PARTS
from sim.errors import SimConfigError
from sim.mujoco.episode import EpisodeResult, Outcome, run_episode

__all__ = ["PoseDifference", "Table1", "Table1Row", "format_table1", "run_table1",
           "table1_row"]


#: The paper's Table I, "object" columns, mean and std over its three tasks: position mm
#: (x, y, z), rotation vector deg (x, y, z). Against an optical tracker, so with its offset.
_PAPER_OBJECT = {
    "l_bar": {"mean": ((-33.50, -61.67, 32.07), (0.04, 1.87, -1.47)),
              "std": ((0.25, 0.15, 0.25), (0.06, 0.95, 0.44))},
    "diamond_l": {"mean": ((-58.46, 34.50, 52.14), (0.33, 1.02, 1.21)),
                  "std": ((1.86, 1.50, 0.36), (0.47, 0.38, 0.85))},
}


def _method_order() -> tuple[str, ...]:
    first = [m for m in ("paper", "exact", "casadi", "gtsam") if m in estimator.METHODS]
    # Every successful episode also has the raw-reading graph (sim.mujoco.handover_estimates).
    return (*first, *(m for m in estimator.METHODS if m not in first), "handover_graph")


@dataclass(frozen=True, eq=False)
class PoseDifference:
    """Pose of frame b in frame a split into a position and a rotation vector.

    Attributes:
        position: ``(3,)`` m, in frame a.
        rotation: ``(3,)`` rotation vector, rad, in frame a.
    """

    position: np.ndarray
    rotation: np.ndarray

    @classmethod
    def between(cls, T_world_a: np.ndarray, T_world_b: np.ndarray) -> PoseDifference:
        """The difference of two ``(4, 4)`` poses given in one common frame: ``inv(a) @ b``."""
        D = se3.inverse(T_world_a) @ T_world_b
        return cls(position=D[:3, 3].copy(),
                   rotation=Rotation.from_matrix(D[:3, :3]).as_rotvec())

    @property
    def distance(self) -> float:
        """``|position|``, m."""
        return float(np.linalg.norm(self.position))

    @property
    def angle(self) -> float:
        """``|rotation|``, rad."""
        return float(np.linalg.norm(self.rotation))


@dataclass(frozen=True, eq=False)
class Table1Row:
    """One task (one seeded placement of one object).

    Attributes:
        object: ``"l_bar"`` or ``"diamond_l"``.
        label: The paper's row name (``"L1"``, ``"TL2"``, ...).
        seed: The episode seed (placement and plan).
        outcome: How the episode ended.
        message: Why, if it failed.
        grasp2: Displacement by admittance of grasp 2 (``None`` if it did not complete).
        grasp3: Displacement by admittance of grasp 3 (``None`` if it did not complete).
        errors: Method name to object error (empty unless the episode succeeded).
        result: The full episode result the row was computed from.
    """

    object: str
    label: str
    seed: int
    outcome: Outcome
    message: str
    grasp2: PoseDifference | None
    grasp3: PoseDifference | None
    errors: dict[str, PoseDifference]
    result: EpisodeResult = field(repr=False)

    @property
    def ok(self) -> bool:
        """Whether the episode succeeded (the row has numbers)."""
        return self.outcome is Outcome.SUCCESS


@dataclass(frozen=True, eq=False)
class Table1:
    """The rows of Table I in simulation, grouped by object in the order run.

    Attributes:
        rows: Every task's :class:`Table1Row`.
        methods: The estimator methods of the error columns.
    """

    rows: tuple[Table1Row, ...]
    methods: tuple[str, ...] = field(default_factory=lambda: _method_order())

    @property
    def objects(self) -> tuple[str, ...]:
        """Objects in the order of their first row."""
        return tuple(dict.fromkeys(r.object for r in self.rows))

    def rows_of(self, obj: str) -> tuple[Table1Row, ...]:
        """Rows of one object."""
        return tuple(r for r in self.rows if r.object == obj)

    def statistics(self, obj: str, method: str) -> tuple[np.ndarray, np.ndarray, int]:
        """Mean and sample std (ddof 1, as the paper) of one method's object error.

        Returns:
            ``(mean (6,), std (6,), n)``: ``[position m xyz, rotation vector rad xyz]`` over the
            ``n`` successful rows of ``obj`` (NaN where ``n`` is too small).
        """
        values = np.array([np.r_[r.errors[method].position, r.errors[method].rotation]
                           for r in self.rows_of(obj) if r.ok]).reshape(-1, 6)
        n = len(values)
        mean = values.mean(axis=0) if n else np.full(6, np.nan)
        std = values.std(axis=0, ddof=1) if n > 1 else np.full(6, np.nan)
        return mean, std, n


def table1_row(result: EpisodeResult, *, obj: str, label: str, seed: int) -> Table1Row:
    """The Table I numbers of one episode (see the module docstring for the definitions).

    Args:
        result: A finished episode.
        obj: Its object name.
        label: The row name.
        seed: Its seed.
    """
    obs = result.observations
    # The observations hold both jaw poses of grasps 2 and 3 in the reference frame; their
    # difference equals the one in the world (the chain multiplies both on the left).
    moved = [PoseDifference.between(o.T_ref_grasp_commanded, o.T_ref_grasp) for o in obs[1:]]
    errors = {}
    if result.outcome is Outcome.SUCCESS:
        errors = {m: PoseDifference.between(result.T_ref_object_true, e.T_ref_object)
                  for m, e in result.estimates.items()}
    return Table1Row(object=obj, label=label, seed=seed, outcome=result.outcome,
                     message=result.message, grasp2=moved[0] if len(moved) > 0 else None,
                     grasp3=moved[1] if len(moved) > 1 else None, errors=errors, result=result)


def run_table1(*, seeds: Sequence[int] = (0, 1, 2),
               objects: Sequence[str] = ("l_bar", "diamond_l"),
               **episode_config: object) -> Table1:
    """Run every (object, seed) episode of Table I.

    Args:
        seeds: One task per seed (row ``L1`` is ``seeds[0]``).
        objects: Built-in part names (:data:`planning.parts.BUILTIN_PARTS`); rows are labelled
            by the part's label (the paper's ``L``, ``TL``) and the task number.
        **episode_config: Keyword arguments of :func:`sim.mujoco.episode.run_episode` (fields of
            :class:`sim.mujoco.episode.EpisodeConfig`, ``cell``).

    Returns:
        The :class:`Table1`; failed episodes are rows with their outcome.

    Raises:
        SimConfigError: On an unknown object, no seeds, or a bad configuration value.
    """
    for obj in objects:
        if obj not in BUILTIN_PARTS:
            raise SimConfigError(f"objects must be among {list(BUILTIN_PARTS)}, got {obj!r}")
    if len(seeds) == 0 or len(objects) == 0:
        raise SimConfigError(f"need at least one seed and object, got {seeds!r}, {objects!r}")
    rows = []
    for obj in objects:
        for k, seed in enumerate(seeds, start=1):
            result = run_episode(obj, seed=int(seed), **episode_config)
            label = f"{BUILTIN_PARTS[obj].label}{k}"
            rows.append(table1_row(result, obj=obj, label=label, seed=int(seed)))
    return Table1(rows=tuple(rows))


def _xyz(v: np.ndarray | None, scale: float, digits: int) -> list[str]:
    if v is None:
        return ["-"] * 3
    return [f"{x * scale:.{digits}f}" for x in v]


_MM, _DEG = 1e3, math.degrees(1.0)


def _paper_layout(table: Table1, method: str) -> list[str]:
    head = ["task", "seed"]
    for quantity in ("Δp mm", "Δw deg"):
        for col in ("g2", "g3", "object"):
            head += [f"{col} {quantity} {a}" for a in "xyz"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for obj in table.objects:
        for r in table.rows_of(obj):
            if not r.ok:
                cells = [r.outcome.name] + [""] * (len(head) - 3)
            else:
                e = r.errors[method]
                cells = (_xyz(r.grasp2.position, _MM, 3) + _xyz(r.grasp3.position, _MM, 3)
                         + _xyz(e.position, _MM, 3) + _xyz(r.grasp2.rotation, _DEG, 3)
                         + _xyz(r.grasp3.rotation, _DEG, 3) + _xyz(e.rotation, _DEG, 4))
            lines.append("| " + " | ".join([r.label, str(r.seed), *cells]) + " |")
        mean, std, n = table.statistics(obj, method)
        for name, v in (("Mean", mean), ("Std", std)):
            cells = (["-"] * 6 + _xyz(v[:3], _MM, 3) + ["-"] * 6 + _xyz(v[3:], _DEG, 4))
            lines.append("| " + " | ".join([name, f"n={n}", *cells]) + " |")
    return lines


def _methods_layout(table: Table1) -> list[str]:
    head = ["task", "seed", *(f"{m} \\|Δp\\| mm / \\|Δw\\| deg" for m in table.methods)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for obj in table.objects:
        rows = table.rows_of(obj)
        for r in rows:
            cells = ([f"{r.errors[m].distance * _MM:.3f} / {math.degrees(r.errors[m].angle):.4f}"
                      for m in table.methods] if r.ok
                     else [r.outcome.name] + [""] * (len(table.methods) - 1))
            lines.append("| " + " | ".join([r.label, str(r.seed), *cells]) + " |")
        good = [r for r in rows if r.ok]
        cells = []
        for m in table.methods:
            if good:
                d = np.mean([r.errors[m].distance for r in good]) * _MM
                a = math.degrees(float(np.mean([r.errors[m].angle for r in good])))
                cells.append(f"{d:.3f} / {a:.4f}")
            else:
                cells.append("-")
        lines.append("| " + " | ".join(["Mean", f"n={len(good)}", *cells]) + " |")
    return lines


def _paper_comparison(table: Table1, method: str) -> list[str]:
    lines = ["| object | source | mean Δp mm (x, y, z) | std Δp mm | mean Δw deg (x, y, z) | "
             "std Δw deg |", "|---|---|---|---|---|---|"]

    def fmt(v: Sequence[float], digits: int) -> str:
        return "(" + ", ".join(f"{x:.{digits}f}" for x in v) + ")"

    for obj in table.objects:
        paper = _PAPER_OBJECT.get(obj)
        if paper is not None:
            lines.append(f"| {obj} | paper, vs optical tracker | {fmt(paper['mean'][0], 2)} | "
                         f"{fmt(paper['std'][0], 2)} | {fmt(paper['mean'][1], 2)} | "
                         f"{fmt(paper['std'][1], 2)} |")
        mean, std, n = table.statistics(obj, method)
        lines.append(f"| {obj} | simulation ({method}, n={n}), vs MuJoCo | "
                     f"{fmt(mean[:3] * _MM, 3)} | {fmt(std[:3] * _MM, 3)} | "
                     f"{fmt(np.degrees(mean[3:]), 4)} | {fmt(np.degrees(std[3:]), 4)} |")
    return lines


def _comparison_text(table: Table1, method: str) -> list[str]:
    good = [r for r in table.rows if r.ok]
    if not good:
        return []
    worst = max(good, key=lambda r: r.errors[method].distance)
    worst_angle = max(good, key=lambda r: r.errors[method].angle)
    moved = [g for r in good for g in (r.grasp2, r.grasp3)]
    along = float(np.mean([abs(g.position[1]) / max(g.distance, 1e-12) for g in moved]))
    largest = max(moved, key=lambda g: g.distance)
    # The paper's spread exists for its two objects only; other parts compare against those.
    paper = [o for o in table.objects if o in _PAPER_OBJECT] or list(_PAPER_OBJECT)
    paper_std = np.array([_PAPER_OBJECT[o]["std"][0] for o in paper])
    paper_std_w = np.array([_PAPER_OBJECT[o]["std"][1] for o in paper])
    return [
        f"Largest `{method}` error: {worst.errors[method].distance * _MM:.3f} mm "
        f"({worst.label}) and {math.degrees(worst_angle.errors[method].angle):.4f} deg "
        f"({worst_angle.label}), against the paper's spread across its tasks of "
        f"{paper_std.min():.2f} to {paper_std.max():.2f} mm and "
        f"{paper_std_w.min():.2f} to {paper_std_w.max():.2f} deg per axis. The displacement by "
        f"admittance is along the jaw axis (y): |Δp_y| / |Δp| = {along:.2f} on average, "
        f"largest {largest.distance * _MM:.2f} mm — the pads push only along it, so it is the "
        "part of the placement error (and of grasp-1's conformance) along the receiving jaw "
        "axis. The paper's g2/g3 columns also move up to 9 mm along x and z, which flat pads "
        "cannot push; the simulation has no calibration error to produce them.",
    ]


def format_table1(table: Table1, *, method: str = "exact") -> str:
    """Table I as Markdown.

    The paper's layout for ``method``, every method's error norms, the paper's object
    statistics beside ours, and the messages of failed episodes.

    Args:
        table: From :func:`run_table1`.
        method: The estimator whose object error fills the paper-layout table.

    Raises:
        SimConfigError: If ``method`` is not one of the table's methods.
    """
    if method not in table.methods:
        raise SimConfigError(f"method must be one of {table.methods}, got {method!r}")
    out = [
        "# Table I in simulation",
        "",
        "Per task (one seeded random placement of the object on the table, which also seeds "
        "the planner): *g2*, *g3* = displacement by admittance of the second and third grasp, "
        "the conformed jaw pose in the commanded grasp frame (`inv(T_commanded) @ T_conformed`, "
        "both from the joint encoders; y the jaw axis, z the approach). *object* = the "
        f"`{method}` estimate of the object pose in MuJoCo's true object frame "
        "(`inv(T_true) @ T_estimate`). Δp position, Δw rotation vector. Mean and Std "
        "(sample, ddof 1, as in the paper) over the successful tasks of each object; a failed "
        "task shows its outcome instead of numbers.",
        "",
        f"## Paper layout ({method} estimate)",
        "",
        *_paper_layout(table, method),
        "",
        "## Object error of every estimator (norms)",
        "",
        *_methods_layout(table),
        "",
        "## Object columns beside the paper's",
        "",
        "The paper's object columns are differences from an optical tracker whose frame has a "
        "systematic offset from the robots' (tens of mm, about a degree); only their spread "
        "(Std) measures repeatability. Here the truth is MuJoCo's, so the mean is the absolute "
        "error.",
        "",
        *_paper_comparison(table, method),
        "",
        *_comparison_text(table, method),
    ]
    failed = [r for r in table.rows if not r.ok]
    if failed:
        out += ["", "## Failed tasks", ""]
        out += [f"- {r.label} (seed {r.seed}): {r.outcome.name}: {r.message}" for r in failed]
    return "\n".join(out) + "\n"
