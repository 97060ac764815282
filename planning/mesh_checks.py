"""Mesh defects that a watertight, consistently wound mesh can still have, and the unit guess.

:func:`planning.objects.check_mesh` calls these after its basic checks. Each one catches a mesh
that would otherwise pass and give a wrong answer without a word:

* duplicated faces: every edge of a duplicated triangle is shared by four faces, so the open-edge
  count is 0 and "not watertight: 0 of 18 edges" says nothing useful;
* more than one shell: two overlapping boxes concatenated into one mesh read as watertight and
  outward-wound, but their signed volume counts the overlap twice, and the simulation's mass
  comes from that volume. Shells that overlap, or that are separate pieces, are refused; an
  inward-wound shell inside an outer one (a cavity, a hollow part) is accepted;
* a shell that passes through itself: found as a mesh edge that crosses a triangle not sharing
  a vertex with it (one ray per edge through trimesh's ray caster);
* the length unit of a mesh whose extent is implausible in metres.
"""

from __future__ import annotations

import numpy as np
import trimesh

__all__ = ["crossing_edges", "duplicated_faces", "guess_unit", "shell_problem"]

#: Plausible largest bounding-box side of a part a parallel gripper handles, m: a Hand-E
#: (50 mm stroke) grasps features of a few cm on parts of about 3 cm to 1 m.
PLAUSIBLE_EXTENT = (0.03, 1.0)

#: Units a CAD export is commonly in, most common first, with their factor to metres.
_UNITS = (("millimetres", 1e-3), ("centimetres", 1e-2), ("inches", 0.0254))


def duplicated_faces(mesh: trimesh.Trimesh) -> int:
    """Number of faces that repeat another face's three vertices (in any order)."""
    faces = np.sort(np.asarray(mesh.faces), axis=1)
    return int(len(faces) - len(np.unique(faces, axis=0)))


def crossing_edges(mesh: trimesh.Trimesh) -> int:
    """Number of (edge, triangle) pairs where an edge passes through a non-adjacent triangle.

    Zero for a surface that does not intersect itself (or another shell of the same mesh).
    A triangle sharing a vertex with the edge is never counted, so the adjacency of a closed
    surface does not register.
    """
    edges = np.asarray(mesh.edges_unique)
    if len(edges) == 0:
        return 0
    origins = mesh.vertices[edges[:, 0]]
    delta = mesh.vertices[edges[:, 1]] - origins
    length = np.linalg.norm(delta, axis=1)
    keep = length > 0
    edges, origins, delta, length = edges[keep], origins[keep], delta[keep], length[keep]
    tri, ray, loc = mesh.ray.intersects_id(origins, delta / length[:, None],
                                           multiple_hits=True, return_locations=True)
    if len(tri) == 0:
        return 0
    faces = np.asarray(mesh.faces)[tri]
    adjacent = ((faces == edges[ray, 0][:, None]).any(axis=1)
                | (faces == edges[ray, 1][:, None]).any(axis=1))
    # The ray caster is single precision: a hit within 1e-6 of an end is the end vertex itself.
    t = np.einsum("ij,ij->i", loc - origins[ray], delta[ray]) / length[ray]
    inside = (t > 1e-6 * length[ray]) & (t < length[ray] * (1 - 1e-6))
    return int(np.count_nonzero(inside & ~adjacent))


def shell_problem(mesh: trimesh.Trimesh) -> str:
    """Why the mesh's shells do not make one solid ("" if they do).

    Shells are the connected components of the faces. One shell is one solid. An inward-wound
    shell (negative signed volume) inside an outward one is a cavity and is fine. Two outward
    shells are either nested or overlapping (their volumes add up to more than the solid's) or
    separate pieces that cannot be held as one rigid part.
    """
    if mesh.body_count <= 1:
        return ""
    shells = mesh.split(only_watertight=False)
    volumes = np.array([float(s.volume) for s in shells])
    outer = [i for i, v in enumerate(volumes) if v > 0]
    cavities = [i for i, v in enumerate(volumes) if v <= 0]
    listing = ", ".join(f"{v * 1e6:.4g}" for v in volumes)
    if len(outer) > 1:
        crossing = crossing_edges(mesh)
        nested = [(i, j) for i in outer for j in outer
                  if i != j and bool(shells[i].contains(shells[j].vertices[:1])[0])]
        if crossing or nested:
            how = (f"{crossing} edge(s) of one pass through another" if crossing
                   else f"shell {nested[0][1]} lies inside shell {nested[0][0]}")
            return (f"the mesh has {len(shells)} overlapping shells ({how}): their volumes "
                    f"({listing} cm^3) add up to {volumes.sum() * 1e6:.4g} cm^3, counting the "
                    f"overlap twice, so the volume and the mass are wrong; merge them into one "
                    f"closed surface (a boolean union, e.g. trimesh.boolean.union with the "
                    f"manifold3d engine)")
        return (f"the mesh has {len(outer)} separate shells (volumes {listing} cm^3), touching "
                f"at most: one rigid part must be one closed surface; merge them (a boolean "
                f"union) or plan for each piece on its own")
    for j in cavities:
        inside = bool(outer) and bool(shells[outer[0]].contains(shells[j].vertices[:1])[0])
        if not inside:
            return (f"shell {j} is wound inward (volume {volumes[j] * 1e6:.4g} cm^3) but is not "
                    f"a cavity inside the outer shell: fix its winding (mesh.invert())")
    crossing = crossing_edges(mesh)
    if crossing:
        return (f"a cavity shell crosses the outer surface ({crossing} edge crossing(s)): the "
                f"volume is wrong")
    return ""


def guess_unit(extent: float) -> str:
    """Words for the likely unit of a mesh whose largest side is ``extent`` "metres".

    Each common CAD unit is tried, most common first; the first that gives a plausible part
    size (:data:`PLAUSIBLE_EXTENT`) is named with its ``scale=``, and the other plausible ones
    follow as alternatives. "" when no unit gives a plausible size.
    """
    lo, hi = PLAUSIBLE_EXTENT
    fits = [(name, k) for name, k in _UNITS if lo <= extent * k <= hi]
    if not fits:
        return ""
    (name, k), others = fits[0], fits[1:]
    words = (f"the file is probably in {name} (largest side {extent * k * 1e3:.4g} mm); load "
             f"it with scale={k:g}")
    if others:
        words += "; if it is in " + " or ".join(
            f"{n}, scale={f:g} ({extent * f * 1e3:.4g} mm)" for n, f in others)
    return words
