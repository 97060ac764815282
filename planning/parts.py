"""One registry of the objects the library plans, simulates and benchmarks: built-in or yours.

A :class:`Part` is everything the planner, the simulation, the CLI, Table I and the benchmarks
need to know about an object: its mesh (metres, object frame), how it rests on the table, the
paper's grasp triplet where the paper has one, and a label. Built-in parts are defined once, in
:data:`BUILTIN_PARTS`, and looked up by name with :func:`get_part`; a user's mesh becomes a part
through :func:`part_from_mesh` / :func:`load_part`, resting on one of its stable poses.

Resting pose ``T_table_object``: the pose of the object frame in a table frame whose ``z = 0``
plane is the table top and whose origin is under the object (``(4, 4)``, metres). Built-in parts
rest on their own ``z = 0`` face (``T_table_object`` a pure lift, identity for all of them); a
user's mesh rests on its ``rest``-th most probable stable pose (trimesh's
``compute_stable_poses``, which needs ``networkx``), keeping the file's object frame: planned
grasps and estimated poses stay in the frame of the user's CAD file.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from planning.errors import MeshError, UnknownObjectError
from planning.gripper import HandE
from planning.paper_grasps import paper_grasps

if TYPE_CHECKING:
    import trimesh

# trimesh (with scipy.spatial and networkx) takes about a second to import: the registry, its
# names and the paper's triplets do not need it, so the CLI's option parsing and `regrasp
# compare` on a paper part never load it. The mesh code is imported where a mesh is made.

__all__ = ["BUILTIN_PARTS", "Part", "PartSpec", "get_part", "load_part", "part_from_mesh",
           "part_names", "part_triplet", "resolve_part"]


@dataclass(frozen=True, eq=False)
class Part:
    """An object the library can plan for and simulate.

    Attributes:
        name: Registry name (``"l_bar"``) or the file stem of a user mesh.
        label: Short human-readable label for tables and plots.
        mesh: Watertight mesh, metres, object frame.
        T_table_object: ``(4, 4)`` resting pose: object frame in the table frame (``z = 0`` the
            table top, origin under the object), metres.
        paper_triplet: ``(3, 4, 4)`` the paper's ``T_object_grasp`` triplet (metres, object
            frame, execution order), or ``None`` for a part the paper does not have (its
            triplet is planned: :func:`part_triplet`).
        description: One sentence on what the part exercises.
    """

    name: str
    label: str
    mesh: trimesh.Trimesh
    T_table_object: np.ndarray
    paper_triplet: np.ndarray | None = None
    description: str = ""


@dataclass(frozen=True)
class PartSpec:
    """How to build a built-in part.

    Attributes:
        label: Short label (row names of Table I: ``L1``, ``TL2``, ``T3``).
        build: Returns a fresh watertight mesh, metres, resting face on ``z = 0``.
        description: One sentence on what the part exercises.
        paper: Whether :func:`planning.paper_grasps.paper_grasps` has the paper's triplet.
    """

    label: str
    build: Callable[[], trimesh.Trimesh]
    description: str
    paper: bool = False


def _built_by(module: str, name: str) -> Callable[[], trimesh.Trimesh]:
    """The mesh builder ``module.name``, imported at its first call."""

    def build() -> trimesh.Trimesh:
        return getattr(importlib.import_module(module), name)()

    build.__name__ = build.__qualname__ = name
    build.__doc__ = f"``{module}.{name}()``: a fresh mesh, metres."
    return build


#: The built-in parts: name -> :class:`PartSpec`. Add a part here and the
#: planner, ``regrasp plan|simulate|compare|table1 --object``, Table I and the benchmarks know it.
BUILTIN_PARTS: dict[str, PartSpec] = {
    "l_bar": PartSpec(
        "L", _built_by("planning.objects", "l_bar"),
        "the paper's L bar, square 25 mm section: orthogonal triplet", paper=True),
    "diamond_l": PartSpec(
        "TL", _built_by("planning.objects", "diamond_l"),
        "the paper's L bar with a 75 deg rhombus section", paper=True),
    "t_bar": PartSpec(
        "T", _built_by("planning.shapes", "t_bar"),
        "inverted T, 120 x 100 x 25 mm: three orthogonal axes, the flange grasped on its wings "
        "beside the stem"),
    "hex_prism": PartSpec(
        "HEX", _built_by("planning.shapes", "hex_prism"),
        "hexagonal prism, 30 mm across flats, 45 mm long: coplanar side axes 60 deg apart, the "
        "end faces make it span 3-D"),
    "z_bracket": PartSpec(
        "Z", _built_by("planning.shapes", "z_bracket"),
        "Z-shaped 25 mm plate lying flat, 20 mm wide flanges and a 60 deg web: a non-orthogonal "
        "triplet (60 deg)"),
    "stepped_block": PartSpec(
        "S", _built_by("planning.shapes", "stepped_block"),
        "120 x 40 mm block with a 45 mm step: grasps up to 45 mm wide, near the 50 mm stroke"),
    "rounded_bracket": PartSpec(
        "RL", _built_by("planning.shapes", "rounded_bracket"),
        "the square L bar with a 10 mm concave fillet in its inner corner: a curved surface "
        "(CoACD)"),
}


def part_names() -> tuple[str, ...]:
    """Names of the built-in parts, in registry order."""
    return tuple(BUILTIN_PARTS)


def _lift(mesh: trimesh.Trimesh) -> np.ndarray:
    T = np.eye(4)
    T[2, 3] = -float(mesh.bounds[0, 2])
    return T


def get_part(name: str) -> Part:
    """A built-in part by name (a fresh mesh each call: callers may modify it).

    Raises:
        planning.errors.UnknownObjectError: For a name not in :data:`BUILTIN_PARTS`; the
            message lists them.
    """
    entry = BUILTIN_PARTS.get(name) if isinstance(name, str) else None
    if entry is None:
        raise UnknownObjectError(
            f"unknown object {name!r}; built-in objects: {', '.join(BUILTIN_PARTS)} "
            f"(or pass a mesh file with --mesh)"
        )
    mesh = entry.build()
    return Part(name=name, label=entry.label, mesh=mesh, T_table_object=_lift(mesh),
                paper_triplet=paper_grasps(name) if entry.paper else None,
                description=entry.description)


def part_from_mesh(mesh: trimesh.Trimesh, *, name: str = "mesh", rest: int | None = 0) -> Part:
    """A user's mesh as a part, resting on one of its stable poses.

    Args:
        mesh: Watertight mesh, metres, object frame (checked with
            :func:`planning.objects.check_mesh`).
        name: Name for reports (e.g. the file stem).
        rest: Index of the stable pose, most probable first; ``None`` rests the mesh on its
            ``z = min`` face in its own frame (no rotation).

    Returns:
        The :class:`Part` (``paper_triplet`` ``None``).

    Raises:
        MeshError: A mesh that fails the checks, or ``rest`` beyond the stable poses (the
            message lists their probabilities).
    """
    from planning.objects import check_mesh

    check_mesh(mesh)
    if rest is None:
        T = _lift(mesh)
    else:
        poses, probs = mesh.compute_stable_poses()
        if not (isinstance(rest, int | np.integer) and 0 <= rest < len(poses)):
            listing = ", ".join(f"{i}: {p:.2f}" for i, p in enumerate(probs[:8]))
            raise MeshError(f"rest {rest!r} is not a stable pose index; the mesh has "
                            f"{len(poses)} stable poses (index: probability) {listing}")
        T = np.asarray(poses[rest], dtype=float)
    return Part(name=name, label=name, mesh=mesh, T_table_object=T)


def load_part(path: str | os.PathLike, *, scale: float | None = None, rest: int | None = 0
              ) -> Part:
    """Load a mesh file (STL, OBJ, PLY, GLB, STEP) as a part; see :func:`part_from_mesh`.

    Raises:
        MeshError: Unreadable file, failed checks or a bad ``rest``.
    """
    from planning.objects import load_mesh

    return part_from_mesh(load_mesh(path, scale=scale), name=os.path.splitext(
        os.path.basename(os.fspath(path)))[0], rest=rest)


def resolve_part(obj: str | trimesh.Trimesh | Part) -> Part:
    """A part from a built-in name, a :class:`Part`, or a mesh resting on its ``z = min`` face.

    Raises:
        planning.errors.UnknownObjectError: An unknown name.
        MeshError: A mesh that fails the checks, or another type.
    """
    import trimesh

    if isinstance(obj, Part):
        return obj
    if isinstance(obj, trimesh.Trimesh):
        return part_from_mesh(obj, rest=None)
    if isinstance(obj, str):
        return get_part(obj)
    raise MeshError(f"expected a part name, a Part or a trimesh.Trimesh, got "
                    f"{type(obj).__name__}")


def part_triplet(part: Part | str, rng: np.random.Generator, *, gripper: HandE | None = None,
                 samples: int = 600) -> np.ndarray:
    """The part's grasp triplet: the paper's where it has one, else the planner's best.

    The planned triplet is the best-ranked triplet (eq. (1)) of the antipodal grasps grouped
    by jaw axis, each group represented by the grasp closest to its mean axis.

    Args:
        part: The part, or a built-in part's name (for a paper part its mesh is then never
            built, nor trimesh imported).
        rng: Seeds the grasp sampler (unused for a paper triplet).
        gripper: The gripper; default :class:`planning.gripper.HandE`.
        samples: Surface samples of the grasp planner.

    Returns:
        ``(3, 4, 4) float``: ``T_object_grasp`` of the three grasps, metres, object frame.

    Raises:
        PlanningError: No grasp or no spanning triplet on the part (the message says which
            condition failed, with the counts).
        planning.errors.UnknownObjectError: An unknown name.
    """
    if isinstance(part, str):
        spec = BUILTIN_PARTS.get(part)
        if spec is not None and spec.paper:
            return paper_grasps(part)
        part = get_part(part)
    if part.paper_triplet is not None:
        return np.array(part.paper_triplet, dtype=float)
    from planning.antipodal import plan_grasps
    from planning.grouping import group_by_axis
    from planning.triplets import rank_triplets

    groups = group_by_axis(plan_grasps(part.mesh, gripper or HandE(), rng, n_samples=samples))
    best = rank_triplets(groups)[0]
    return np.array([g.representative.T_object_grasp for g in best.groups])
