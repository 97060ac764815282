"""Object meshes for the planner: the paper's two L-shaped bars, and validated user meshes.

Object frame of both parametric bars (the frame of the authors' ``lshape.stl``): the long arm
runs along ``-y`` and the short arm along ``+z`` from the outer corner edge ``y = t/2, z = 0``;
the long arm's bottom face is ``z = 0``; the section is centred in ``x`` on its bottom edge.
The square bar thus spans ``x ∈ [-12.5, 12.5]``, ``y ∈ [-112.5, 12.5]``, ``z ∈ [0, 100]`` mm.

Each bar is one closed polyhedron: a straight prism of the section bent by a mitre, the long
arm's section lying in the ``xz``-plane and the short arm's section its mirror image through
the mitre plane ``y + z = t/2``. For the square section this is exactly the extruded L outline.
"""

from __future__ import annotations

import numbers
import os
from pathlib import Path

import numpy as np
import trimesh

from planning.errors import (
    MeshDuplicateFacesError,
    MeshError,
    MeshNotWatertightError,
    MeshScaleError,
    MeshSelfIntersectionError,
    MeshVolumeError,
    MeshWindingError,
)
from planning.mesh_checks import crossing_edges, duplicated_faces, guess_unit, shell_problem

__all__ = ["check_mesh", "diamond_l", "l_bar", "load_mesh"]


def _mitred_l(section_xz: np.ndarray, long_arm: float, short_arm: float) -> trimesh.Trimesh:
    """Bend a prism of a convex section into an L with a mitre.

    Args:
        section_xz: ``(K, 2) float``, metres: the long arm's convex section in
            the ``(x, z)`` plane, counter-clockwise, its bottom edge on ``z = 0``.
        long_arm: Length of the long arm's outer (``z = 0``) edge along ``y``, m.
        short_arm: Length of the short arm's outer edge along ``z``, m.

    Returns:
        A watertight mesh with outward normals, object frame as in the module docstring.
    """
    x, z = section_xz[:, 0], section_xz[:, 1]
    thickness = float(z.max())
    c = 0.5 * thickness  # the mitre plane y + z = c passes through both corner edges
    k = len(x)
    end = np.column_stack([x, np.full(k, c - long_arm), z])
    mitre = np.column_stack([x, c - z, z])
    top = np.column_stack([x, c - z, np.full(k, short_arm)])
    vertices = np.vstack([end, mitre, top])
    E, M, T = np.arange(k), np.arange(k) + k, np.arange(k) + 2 * k
    faces = []
    for i in range(1, k - 1):
        faces.append((E[0], E[i], E[i + 1]))
        faces.append((T[0], T[i + 1], T[i]))
    for i in range(k):
        j = (i + 1) % k
        faces += [(E[j], E[i], M[i]), (E[j], M[i], M[j])]
        faces += [(M[j], M[i], T[i]), (M[j], T[i], T[j])]
    mesh = trimesh.Trimesh(vertices, np.asarray(faces), process=True)
    if mesh.volume < 0:
        mesh.invert()
    check_mesh(mesh)
    return mesh


def l_bar(
    *, thickness: float = 0.025, long_arm: float = 0.125, short_arm: float = 0.100
) -> trimesh.Trimesh:
    """The paper's L-shaped bar with a square section.

    Args:
        thickness: Side of the square section, m.
        long_arm: Outer length of the long arm (along ``y``), m.
        short_arm: Outer length of the short arm (along ``z``), m.

    Returns:
        Watertight mesh, metres, object frame of the module docstring; volume
        ``thickness² (long_arm + short_arm - thickness)`` (125 cm³ by default).
    """
    _check_arms(thickness, long_arm, short_arm)
    h = 0.5 * thickness
    section = np.array([[-h, 0.0], [h, 0.0], [h, thickness], [-h, thickness]])
    return _mitred_l(section, long_arm, short_arm)


def diamond_l(
    *,
    acute_angle: float = np.deg2rad(75.0),
    thickness: float = 0.025,
    long_arm: float = 0.125,
    short_arm: float = 0.100,
) -> trimesh.Trimesh:
    """The paper's "TL" object: an L-shaped bar with a rhombus section.

    The long arm's faces have normals ``±z`` and ``±(sin a, 0, cos a)`` (``a`` the acute angle),
    as in the authors' ``tiltedlshape.stl``. The short arm is the mitre image, with normals
    ``±y`` and ``±(sin a, -cos a, 0)``; the authors' short arm is the same rhombus turned about
    ``z`` by a further -44.15 deg, so its normals differ, while every pairwise angle between the
    grasp directions that matter to eq. (1) (75, 90, 90 deg for the best triplet) is the same.

    Args:
        acute_angle: Acute interior angle of the rhombus, rad, in ``(0, pi/2]``.
        thickness: Distance between parallel edges of the rhombus, m.
        long_arm: Outer length of the long arm (along ``y``), m.
        short_arm: Outer length of the short arm (along ``z``), m.

    Returns:
        Watertight mesh, metres; volume ``thickness² (long_arm + short_arm - thickness) /
        sin(acute_angle)`` (129.41 cm³ by default).
    """
    _check_arms(thickness, long_arm, short_arm)
    if not (0.0 < acute_angle <= 0.5 * np.pi):
        raise MeshError(f"acute_angle {acute_angle!r} rad is outside (0, pi/2]")
    side = thickness / np.sin(acute_angle)
    lean = thickness / np.tan(acute_angle)
    section = np.array(
        [
            [-0.5 * side, 0.0],
            [0.5 * side, 0.0],
            [0.5 * side - lean, thickness],
            [-0.5 * side - lean, thickness],
        ]
    )
    return _mitred_l(section, long_arm, short_arm)


def _check_arms(thickness: float, long_arm: float, short_arm: float) -> None:
    if not (np.isfinite(thickness) and thickness > 0):
        raise MeshError(f"thickness {thickness!r} m must be positive")
    for name, value in (("long_arm", long_arm), ("short_arm", short_arm)):
        if not (np.isfinite(value) and value > thickness):
            raise MeshError(f"{name} {value!r} m must exceed the thickness {thickness} m")


def check_mesh(
    mesh: trimesh.Trimesh, *, max_extent: float = 2.0, min_extent: float = 1e-3
) -> None:
    """Check that a mesh is a closed, outward-wound solid of plausible size in metres.

    Args:
        mesh: The object mesh, metres.
        max_extent: Largest plausible bounding-box side, m.
        min_extent: Smallest plausible bounding-box side, m.

    Raises:
        MeshError: Empty or non-finite mesh.
        MeshNotWatertightError: Open edges, or edges shared by more than two faces (the
            counts are in the message).
        MeshDuplicateFacesError: Faces that repeat another face.
        MeshWindingError: Inconsistently wound neighbouring faces.
        MeshVolumeError: Signed volume not positive (inverted normals).
        MeshSelfIntersectionError: Overlapping or separate shells, or a surface that passes
            through itself (:mod:`planning.mesh_checks`): the volume would be wrong.
        MeshScaleError: Extent outside ``[min_extent, max_extent]``; the message names the
            likely unit (millimetres, centimetres or inches) and its ``scale=``.
    """
    if not isinstance(mesh, trimesh.Trimesh):
        raise MeshError(f"expected a trimesh.Trimesh, got {type(mesh).__name__}")
    if len(mesh.faces) == 0:
        raise MeshError("mesh has no faces")
    if not np.all(np.isfinite(mesh.vertices)):
        bad = int(np.count_nonzero(~np.isfinite(mesh.vertices).all(axis=1)))
        raise MeshError(f"{bad} of {len(mesh.vertices)} vertices are not finite")
    extent = float(np.max(mesh.extents))
    if extent > max_extent:
        unit = guess_unit(extent) or "check its unit and pass an explicit scale="
        raise MeshScaleError(f"mesh extent {extent:.6g} exceeds {max_extent:g} m: {unit}")
    if extent < min_extent:
        raise MeshScaleError(
            f"mesh extent {extent:.6g} m is below {min_extent:g} m: check the units and pass an "
            f"explicit scale="
        )
    duplicated = duplicated_faces(mesh)
    if duplicated:
        raise MeshDuplicateFacesError(
            f"{duplicated} of {len(mesh.faces)} faces are duplicates of other faces (same three "
            f"vertices); remove them (mesh.update_faces(mesh.unique_faces()))"
        )
    _, edge_count = np.unique(mesh.edges_sorted, axis=0, return_counts=True)
    open_edges = int(np.count_nonzero(edge_count == 1))
    shared = int(np.count_nonzero(edge_count > 2))
    if open_edges or shared or not mesh.is_watertight:
        raise MeshNotWatertightError(
            f"mesh is not watertight: {open_edges} of {len(edge_count)} edges belong to one "
            f"face only (holes or duplicated vertices) and {shared} to more than two "
            f"(non-manifold)"
        )
    if not mesh.is_winding_consistent:
        raise MeshWindingError(
            f"mesh winding is inconsistent: neighbouring faces among {len(mesh.faces)} are wound "
            f"in opposite directions; repair it (e.g. trimesh.repair.fix_winding)"
        )
    volume = float(mesh.volume)
    if not volume > 0:
        raise MeshVolumeError(
            f"signed volume {volume:.6g} m^3 is not positive: the normals point inward; "
            f"invert the mesh (mesh.invert())"
        )
    problem = shell_problem(mesh)
    if problem:
        raise MeshSelfIntersectionError(problem)
    crossing = crossing_edges(mesh) if mesh.body_count == 1 else 0
    if crossing:
        raise MeshSelfIntersectionError(
            f"the surface passes through itself: {crossing} edge(s) cross a triangle of the "
            f"mesh, so its volume ({volume * 1e6:.4g} cm^3) and mass are wrong; repair the "
            f"surface (a boolean union of its parts)"
        )


#: File types that carry their length unit: trimesh converts them to metres on load.
_UNIT_AWARE = (".step", ".stp")


def load_mesh(
    path_or_mesh: str | os.PathLike | trimesh.Trimesh,
    *,
    scale: float | None = None,
    max_extent: float = 2.0,
    min_extent: float = 1e-3,
) -> trimesh.Trimesh:
    """Load a mesh file (or copy a mesh) and validate it for grasp planning.

    STL, OBJ, PLY and GLB load through trimesh; STEP (``.step``/``.stp``) through ``cascadio``
    (OpenCASCADE), tessellated and converted to metres from the file's own unit, so a STEP file
    needs no ``scale``. Vertices shared by faces are merged (STEP and GLB split them per face),
    so that a closed part reads as watertight.

    Args:
        path_or_mesh: File path, or a mesh (copied, never modified).
        scale: Factor applied to the vertices before validation, e.g. ``0.001`` for a file in
            millimetres.
        max_extent: Largest plausible bounding-box side after scaling, m.
        min_extent: Smallest plausible bounding-box side after scaling, m.

    Returns:
        The validated mesh, metres, in the file's frame.

    Raises:
        MeshError: Unreadable file or a failed check of :func:`check_mesh`.
    """
    suffix = ""
    if isinstance(path_or_mesh, trimesh.Trimesh):
        mesh = path_or_mesh.copy()
    else:
        path = Path(path_or_mesh)
        suffix = path.suffix.lower()
        if not path.is_file():
            raise MeshError(f"mesh file {str(path)!r} does not exist")
        try:
            mesh = trimesh.load(path, force="mesh")
        except Exception as exc:  # trimesh raises many types for malformed files
            raise MeshError(f"cannot read mesh file {str(path)!r}: {exc}") from exc
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise MeshError(f"{str(path)!r} holds no triangle mesh ({type(mesh).__name__})")
        mesh.merge_vertices(merge_tex=True, merge_norm=True)
    if scale is not None:
        real = isinstance(scale, numbers.Real) and not isinstance(scale, bool | np.bool_)
        if not (real and np.isfinite(scale) and scale > 0):
            raise MeshScaleError(f"scale {scale!r} must be a positive finite number")
        # A scale that puts the part kilometres across would overflow the volume and inertia
        # computations before check_mesh could name the unit: refuse it here.
        extent = float(np.ptp(np.asarray(mesh.vertices, dtype=float), axis=0).max()) * float(scale)
        if not np.isfinite(extent) or extent > 1e3:
            raise MeshScaleError(f"scale {scale!r} makes the part {extent:.3g} m across; the "
                                 f"scale converts the file's unit to metres (0.001 for mm)")
        mesh.apply_scale(float(scale))
    try:
        check_mesh(mesh, max_extent=max_extent, min_extent=min_extent)
    except MeshScaleError as exc:
        if suffix in _UNIT_AWARE and scale is not None:
            raise MeshScaleError(f"{exc} (a STEP file carries its unit and loads in metres: "
                                 f"leave out the scale)") from exc
        raise
    return mesh
