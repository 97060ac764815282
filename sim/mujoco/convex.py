"""Convex decomposition of an object mesh for MuJoCo, which collides meshes as convex hulls.

A single mesh geom of an L would fill its notch: a pad closing on the short arm would meet the
hull's slanted face in mid-air. The object therefore enters the scene as several convex parts.

:func:`convex_parts` is exact for polyhedra (the built-in parts, any CAD-like part with flat
faces): it cuts the mesh with the plane of a face next to a reflex (concave) edge, caps both
halves, and recurses until every part equals its own convex hull. Each cut removes at least one
reflex edge, so a polyhedron with ``r`` reflex edges ends in at most ``2**r`` parts (an L: 2).
For meshes the cuts cannot split within ``max_parts`` (curved, scanned: reflex edges
everywhere) the fallback is CoACD (Wei et al., SIGGRAPH 2022; the ``coacd`` package), an
approximate decomposition whose parts are convex hulls that may bulge past the surface by up to
``coacd_threshold`` (concavity, relative to the mesh's bounding-box diagonal).
:attr:`ConvexDecomposition.method` says which one was used; ``docs/objects.md`` gives the
measured difference in estimate error between the two on parts where both apply.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from sim.errors import SceneError

__all__ = ["ConvexDecomposition", "convex_parts"]

#: Relative volume tolerance for a part to count as convex (volume vs its hull's).
_CONVEX_RTOL = 1e-6


@dataclass(frozen=True, eq=False)
class ConvexDecomposition:
    """Convex parts of an object, in the object frame.

    Attributes:
        parts: Convex watertight meshes, metres, object frame (their union is the object, or
            approximates it for CoACD).
        method: ``"exact"`` (plane cuts: the union equals the object) or ``"coacd"``.
    """

    parts: tuple[trimesh.Trimesh, ...]
    method: str

    @property
    def exact(self) -> bool:
        """Whether the union of the parts equals the object exactly (plane cuts)."""
        return self.method == "exact"


def _is_convex(mesh: trimesh.Trimesh) -> bool:
    hull = mesh.convex_hull.volume
    return hull > 0 and abs(hull - mesh.volume) <= _CONVEX_RTOL * hull


def _cut_planes(mesh: trimesh.Trimesh, angle_tol: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Planes of the faces on either side of every reflex edge, widest dihedral first."""
    reflex = ~mesh.face_adjacency_convex & (mesh.face_adjacency_angles > angle_tol)
    order = np.argsort(-mesh.face_adjacency_angles[reflex])
    planes = []
    for pair in mesh.face_adjacency[reflex][order]:
        for f in pair:
            planes.append((mesh.face_normals[f].copy(), mesh.triangles[f, 0].copy()))
    return planes


def _cap_convex(half: trimesh.Trimesh, normal: np.ndarray) -> trimesh.Trimesh | None:
    """Close the open cut of ``half`` with a fan, if the cut outline is one convex loop.

    The kept side is ``normal · (x - origin) >= 0``, so the cap's outward normal is ``-normal``.
    A non-convex outline returns ``None`` (the caller tries another plane): a fan is only a
    valid triangulation of a convex polygon.
    """
    edges = np.sort(half.edges, axis=1)
    boundary = edges[trimesh.grouping.group_rows(edges, require_count=1)]
    if len(boundary) < 3:
        return None
    loop = np.unique(boundary)
    if len(loop) != len(boundary):
        return None
    pts = half.vertices[loop]
    center = pts.mean(axis=0)
    u = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    xy = np.column_stack([(pts - center) @ u, (pts - center) @ v])
    order = np.argsort(np.arctan2(xy[:, 1], xy[:, 0]))
    ring = xy[order]
    # Convex and simple iff every turn of the angle-sorted ring is left (or straight).
    d1 = np.roll(ring, -1, axis=0) - ring
    d2 = np.roll(ring, -2, axis=0) - np.roll(ring, -1, axis=0)
    scale = float(np.max(np.abs(ring))) ** 2
    if np.any(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0] < -1e-9 * scale):
        return None
    c = len(half.vertices)
    idx = loop[order]
    # u x v = normal, so the angle-sorted ring is counter-clockwise about +normal; reverse it.
    fan = np.column_stack([np.full(len(idx), c), np.roll(idx, -1), idx])
    capped = trimesh.Trimesh(np.vstack([half.vertices, center]), np.vstack([half.faces, fan]),
                             process=True)
    return capped if capped.is_watertight and capped.volume > 0 else None


def _split(mesh: trimesh.Trimesh, normal: np.ndarray, origin: np.ndarray) -> list[trimesh.Trimesh]:
    out = []
    for n in (normal, -normal):
        # slice_faces_plane, unlike slice_mesh_plane, needs no shapely.
        verts, faces = trimesh.intersections.slice_faces_plane(mesh.vertices, mesh.faces, n,
                                                               origin)[:2]
        if not len(faces):
            continue
        half = trimesh.Trimesh(verts, faces, process=True)
        capped = _cap_convex(half, n)
        if capped is not None:
            out.append(capped)
    return out


def _plane_cuts(
    mesh: trimesh.Trimesh, max_parts: int, angle_tol: float
) -> list[trimesh.Trimesh] | None:
    todo, done = [mesh], []
    while todo:
        m = todo.pop()
        if _is_convex(m):
            done.append(m)
            continue
        for normal, origin in _cut_planes(m, angle_tol):
            halves = _split(m, normal, origin)
            # A useful cut leaves two non-empty watertight halves that add up to the whole.
            if (len(halves) == 2 and all(h.is_watertight for h in halves)
                    and abs(sum(h.volume for h in halves) - m.volume) <= 1e-6 * m.volume):
                todo.extend(halves)
                break
        else:
            return None
        if len(todo) + len(done) > max_parts:
            return None
    return done


def _coacd_parts(mesh: trimesh.Trimesh, threshold: float) -> list[trimesh.Trimesh]:
    """CoACD's parts as convex hulls (seeded: the same mesh gives the same parts)."""
    import coacd  # imported here: only meshes the plane cuts cannot split need it

    coacd.set_log_level("error")
    try:
        pieces = coacd.run_coacd(coacd.Mesh(np.asarray(mesh.vertices, float),
                                            np.asarray(mesh.faces, np.int32)),
                                 threshold=threshold, seed=0)
    except Exception as exc:  # a C++ error surfaces as RuntimeError or worse
        raise SceneError(f"CoACD failed on a mesh of {len(mesh.faces)} faces: {exc}") from exc
    parts = [trimesh.Trimesh(v, f).convex_hull for v, f in pieces]
    if not parts or any(p.volume <= 0 for p in parts):
        raise SceneError(f"CoACD returned {len(parts)} parts, some without volume")
    return parts


def convex_parts(
    mesh: trimesh.Trimesh,
    *,
    method: str = "auto",
    max_parts: int = 32,
    coacd_threshold: float = 0.02,
    angle_tol: float = 1e-6,
) -> ConvexDecomposition:
    """Split a watertight mesh into convex parts for MuJoCo collision.

    Args:
        mesh: Watertight object mesh, metres, object frame.
        method: ``"auto"`` (exact plane cuts, CoACD where they fail), ``"exact"`` or
            ``"coacd"``.
        max_parts: Most parts the exact plane cuts may produce before they count as failed.
        coacd_threshold: CoACD's concavity threshold (fraction of the bounding-box diagonal).
        angle_tol: Dihedral angles below this (rad) count as flat, not reflex.

    Returns:
        The :class:`ConvexDecomposition`.

    Raises:
        SceneError: If the mesh is not watertight or has no positive volume, ``method`` is
            unknown, or ``"exact"`` was asked for a mesh the plane cuts cannot split.
    """
    if not isinstance(mesh, trimesh.Trimesh):
        raise SceneError(f"expected a trimesh.Trimesh, got {type(mesh).__name__}")
    if method not in ("auto", "exact", "coacd"):
        raise SceneError(f"decomposition method {method!r} is not 'auto', 'exact' or 'coacd'")
    if not mesh.is_watertight or not mesh.volume > 0:
        raise SceneError(
            f"object mesh must be watertight with positive volume "
            f"(watertight={mesh.is_watertight}, volume={mesh.volume!r} m^3)"
        )
    m = mesh.copy()
    m.merge_vertices()
    if method != "coacd":
        n_reflex = int(np.sum(~m.face_adjacency_convex & (m.face_adjacency_angles > angle_tol)))
        # A smooth mesh has reflex edges everywhere: do not try hundreds of doomed cuts.
        parts = _plane_cuts(m, max_parts, angle_tol) if n_reflex <= 4 * max_parts else None
        if parts is not None:
            return ConvexDecomposition(parts=tuple(parts), method="exact")
        if method == "exact":
            raise SceneError(f"the exact plane cuts cannot split this mesh ({n_reflex} reflex "
                             f"edges) into at most {max_parts} convex parts; use 'auto' or "
                             f"'coacd'")
    return ConvexDecomposition(parts=tuple(_coacd_parts(m, coacd_threshold)), method="coacd")
