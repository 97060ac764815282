"""Antipodal flat-pad grasp planning (section III of the paper, with strict acceptance tests).

Pipeline, each stage counted so that an empty result says where the candidates went:

1. seeded surface samples ``p`` with outward face normal ``n1``;
2. a ray from just inside ``p`` along ``-n1``; its first exit ``q`` (normal ``n2``) must be
   antiparallel within ``angle_tol``, no wider than the stroke, with the midpoint inside;
3. the grasp frame is centred between ``p`` and ``q`` with ``y = normalize(n2 - n1)`` and turned
   about ``y`` in ``n_rotations`` steps from a direction along the contact facet's longest
   boundary edge (so rectangular faces are met square-on);
4. both pad footprints (``pad_width x pad_height`` plus ``pad_margin`` each side, sampled at
   the centres of a ``footprint_grid`` square grid of cells) must lie on the coplanar facet of
   their contact face, at least ``min_contact_fraction`` of the cells each: a ray from just
   inside each cell centre, along the face normal, must leave the object through a face of
   that facet. The fraction is below 1 by default because the paper's own diamond L cannot
   hold a whole 21 mm pad on both faces: opposite faces of a 75 deg rhombus 25 mm thick
   overlap over only 25 / sin 75 - 25 / tan 75 = 19.2 mm; an overhanging pad still lies flat;
5. the gripper (body, and fingers swept from the faces out to the approach opening) must be
   collision-free: coal box-vs-BVH tests for the surfaces plus a containment test for a box
   wholly inside the object (or the object wholly inside a box), which a BVH query misses.
"""

from __future__ import annotations

import dataclasses
import logging
import warnings
from dataclasses import dataclass

import coal
import numpy as np
import trimesh
from scipy.spatial import cKDTree

from planning.errors import ConfigError, NoGraspError
from planning.gripper import Box, HandE
from planning.objects import check_mesh
from planning.types import Grasp

__all__ = [
    "AntipodalConfig",
    "facet_labels",
    "finger_sweep_boxes",
    "make_ray_intersector",
    "plan_grasps",
]

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class AntipodalConfig:
    """Settings of :func:`plan_grasps`.

    Attributes:
        n_samples: Number of surface samples (contact candidates).
        angle_tol: Largest angle between ``n1`` and ``-n2`` accepted as antiparallel, rad.
        n_rotations: Number of jaw poses about the contact axis, evenly spaced over 2 pi.
        pad_margin: Margin around each pad that must also lie on the face, m.
        footprint_grid: Cells per side of the square grid that samples a pad footprint.
        min_contact_fraction: Fraction of each footprint's cells (pad plus margin) that must
            lie on the contact facet, in ``(0, 1]``; 1 demands the whole pad plus margin.
        ray_offset: Distance the ray origins are moved inside the surface, m (>= 1e-7).
        clearance: Extra opening per side while approaching, m; the fingers are tested over
            the sweep from the faces out to this opening.
        contact_gap: Gap between a face and the swept finger box, m, so that touching pads do
            not read as collisions.
        dedup_distance: Grasps whose centres are closer than this (m) ...
        dedup_angle: ... and whose axes (up to sign) and approaches agree within this (rad)
            are one grasp.
        ray_engine: ``"auto"`` (embree, warn and fall back to the pure-python caster),
            ``"embree"`` or ``"python"``.
    """

    n_samples: int = 400
    angle_tol: float = np.deg2rad(3.0)
    n_rotations: int = 12
    pad_margin: float = 0.5e-3
    footprint_grid: int = 7
    min_contact_fraction: float = 0.8
    ray_offset: float = 1e-6
    clearance: float = 1e-3
    contact_gap: float = 1e-4
    dedup_distance: float = 1e-3
    dedup_angle: float = np.deg2rad(1.0)
    ray_engine: str = "auto"

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "ray_engine":
                continue
            # Issue 11: bools, strings and None once reached the comparisons below (TypeError)
            # or passed as numbers.
            if isinstance(value, bool | np.bool_) or not isinstance(value, int | float |
                                                                    np.integer | np.floating):
                raise ConfigError(f"AntipodalConfig.{f.name} must be a number, got {value!r}")
        for name in ("n_samples", "n_rotations", "footprint_grid"):
            value = getattr(self, name)
            if not (isinstance(value, int | np.integer) and value >= (2 if name ==
                                                                        "footprint_grid" else 1)):
                raise ConfigError(f"AntipodalConfig.{name} must be a positive integer "
                                  f"(footprint_grid >= 2), got {value!r}")
        if not (0.0 < self.angle_tol < 0.5 * np.pi):
            raise ConfigError(f"AntipodalConfig.angle_tol {self.angle_tol!r} rad is outside "
                              f"(0, pi/2)")
        if not (0.0 < self.min_contact_fraction <= 1.0):
            raise ConfigError(f"AntipodalConfig.min_contact_fraction "
                              f"{self.min_contact_fraction!r} is outside (0, 1]")
        if not self.ray_offset >= 1e-7:
            raise ConfigError(f"AntipodalConfig.ray_offset {self.ray_offset!r} m is below 1e-7 m "
                              f"(rays would hit their own face)")
        for name in ("pad_margin", "clearance", "contact_gap", "dedup_distance", "dedup_angle"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ConfigError(f"AntipodalConfig.{name} must be >= 0, got {value!r}")
        if self.ray_engine not in ("auto", "embree", "python"):
            raise ConfigError(f"AntipodalConfig.ray_engine {self.ray_engine!r} is not one of "
                              f"'auto', 'embree', 'python'")


def make_ray_intersector(mesh: trimesh.Trimesh, engine: str = "auto"):
    """Build a trimesh ray intersector, preferring embree.

    Args:
        mesh: The object mesh.
        engine: ``"auto"``, ``"embree"`` or ``"python"``.

    Returns:
        A trimesh ``RayMeshIntersector`` (``intersects_id``, ``contains_points``).

    Raises:
        ConfigError: ``engine="embree"`` but embree (embreex) cannot be imported.
    """
    if engine in ("auto", "embree"):
        try:
            from trimesh.ray import ray_pyembree

            return ray_pyembree.RayMeshIntersector(mesh)
        except Exception as exc:
            if engine == "embree":
                raise ConfigError(f"ray_engine='embree' but embree is unavailable: {exc}") from exc
            warnings.warn(
                f"embree (embreex) is unavailable ({exc}); falling back to trimesh's pure-python "
                f"ray caster, which is about 30x slower: install embreex",
                RuntimeWarning,
                stacklevel=3,
            )
    return trimesh.ray.ray_triangle.RayMeshIntersector(mesh)


def finger_sweep_boxes(
    gripper: HandE, width: float, *, clearance: float, contact_gap: float
) -> list[Box]:
    """Collision boxes of the gripper grasping at ``width``, fingers swept over the approach.

    Args:
        gripper: The gripper.
        width: Contact width, m.
        clearance: Extra opening per side while approaching, m (clipped to the stroke).
        contact_gap: Gap between each face and its swept finger box, m.

    Returns:
        ``[body, finger_left, finger_right]`` in the grasp frame; each finger box spans
        ``|y|`` from ``width/2 + contact_gap`` to the outer face of the open finger.
    """
    opening = min(width + 2.0 * clearance, gripper.stroke)
    boxes = gripper.boxes(opening)
    inner = 0.5 * width + contact_gap
    outer = 0.5 * opening + gripper.finger_thickness
    out = [boxes[0]]
    for box in boxes[1:]:
        sign = np.sign(box.T_grasp_box[1, 3])
        half = box.half_extents.copy()
        half[1] = 0.5 * (outer - inner)
        T = box.T_grasp_box.copy()
        T[1, 3] = sign * 0.5 * (outer + inner)
        out.append(Box(box.name, half, T))
    return out


def plan_grasps(
    mesh: trimesh.Trimesh,
    gripper: HandE,
    rng: np.random.Generator,
    *,
    config: AntipodalConfig | None = None,
    **overrides,
) -> list[Grasp]:
    """Plan antipodal flat-pad grasps on a mesh.

    Args:
        mesh: Watertight object mesh, metres, object frame.
        gripper: The parallel gripper.
        rng: Source of the surface samples.
        config: Settings; defaults to :class:`AntipodalConfig()`.
        **overrides: Fields of :class:`AntipodalConfig` replacing those of ``config``.

    Returns:
        Collision-free grasps, in sample order then rotation order, near-duplicates removed.
        ``T_object_grasp`` is ``(4, 4)``, metres, object frame.

    Raises:
        MeshError: The mesh fails :func:`planning.objects.check_mesh`.
        ConfigError: Bad settings, an unknown option, or a ``gripper``/``rng``/``config`` of
            the wrong type.
        NoGraspError: Every candidate was rejected; the message counts each stage.
    """
    known = {f.name for f in dataclasses.fields(AntipodalConfig)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ConfigError(f"unknown plan_grasps option(s) {unknown}; AntipodalConfig has "
                          f"{sorted(known)}")
    if config is not None and not isinstance(config, AntipodalConfig):
        raise ConfigError(f"config must be an AntipodalConfig, got {type(config).__name__}")
    if not isinstance(gripper, HandE):
        raise ConfigError(f"gripper must be a HandE, got {type(gripper).__name__} {gripper!r:.60}")
    if not isinstance(rng, np.random.Generator):
        raise ConfigError(f"rng must be a numpy.random.Generator, got {type(rng).__name__} "
                          f"{rng!r:.60}")
    cfg = dataclasses.replace(config or AntipodalConfig(), **overrides)
    check_mesh(mesh)
    rays = make_ray_intersector(mesh, cfg.ray_engine)
    cos_tol = np.cos(cfg.angle_tol)
    deg = np.rad2deg(cfg.angle_tol)

    p, f1 = trimesh.sample.sample_surface(mesh, cfg.n_samples, seed=rng)
    n1 = mesh.face_normals[f1]
    hit_f, hit_ray, hit_loc = rays.intersects_id(
        p - cfg.ray_offset * n1, -n1, multiple_hits=False, return_locations=True
    )
    f2 = np.full(len(p), -1)
    q = np.full((len(p), 3), np.nan)
    f2[hit_ray], q[hit_ray] = hit_f, hit_loc
    hit = f2 >= 0
    dots = np.full(len(p), 1.0)
    dots[hit] = np.einsum("ij,ij->i", n1[hit], mesh.face_normals[f2[hit]])
    anti = hit & (dots <= -cos_tol)
    if not anti.any():
        best = np.rad2deg(np.arccos(np.clip(-dots.min(), -1, 1))) if hit.any() else np.nan
        raise NoGraspError(
            f"0 of {len(p)} samples had an antiparallel exit within {deg:.3g} deg "
            f"({int(hit.sum())} rays exited; the most antiparallel was {best:.3g} deg off)"
        )
    n2 = np.where(anti[:, None], mesh.face_normals[np.maximum(f2, 0)], np.nan)
    y = n2 - n1
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    width = np.einsum("ij,ij->i", q - p, y)
    narrow = anti & (width <= gripper.stroke)
    if not narrow.any():
        narrowest = float(np.nanmin(width[anti]))
        raise NoGraspError(
            f"part too big for the gripper: all {int(anti.sum())} antiparallel face pairs are "
            f"wider than the {gripper.stroke * 1e3:.4g} mm stroke (narrowest "
            f"{narrowest * 1e3:.4g} mm); a gripper with a stroke of at least "
            f"{narrowest * 1e3:.4g} mm would reach them (HandE(stroke=...))"
        )
    mid = 0.5 * (p + q)
    inside = narrow.copy()
    inside[narrow] = rays.contains_points(mid[narrow])
    pairs = np.flatnonzero(inside)
    if len(pairs) == 0:
        raise NoGraspError(
            f"all {int(narrow.sum())} antiparallel pairs within the stroke have their midpoint "
            f"outside the material"
        )

    facet_of = facet_labels(mesh)
    z0 = _reference_approach(mesh, facet_of, f1[pairs], y[pairs])
    R = _jaw_rotations(y[pairs], z0, cfg.n_rotations)  # (K, n_rot, 3, 3)
    fraction = _pad_fraction_on_facets(mesh, rays, facet_of, cfg, gripper, R,
                                       p[pairs], f1[pairs], q[pairs], f2[pairs])
    k_idx, r_idx = np.nonzero(fraction >= cfg.min_contact_fraction - 1e-12)
    n_poses = R.shape[0] * R.shape[1]
    if len(k_idx) == 0:
        raise NoGraspError(
            f"no flat faces for the pads: none of the {n_poses} poses ({len(pairs)} pairs x "
            f"{cfg.n_rotations} rotations) keeps {cfg.min_contact_fraction:.0%} of both "
            f"{gripper.pad_width * 1e3:.3g} x {gripper.pad_height * 1e3:.3g} mm pads "
            f"(+{cfg.pad_margin * 1e3:.3g} mm margin) on flat faces (best {fraction.max():.0%}); "
            f"a curved surface (sphere, cylinder side) gives flat pads a line or point contact "
            f"that pins no pose: the part needs parallel flat faces of at least the pad size"
        )

    T_all = np.tile(np.eye(4), (len(k_idx), 1, 1))
    T_all[:, :3, :3] = R[k_idx, r_idx]
    T_all[:, :3, 3] = mid[pairs[k_idx]]
    w_all = width[pairs[k_idx]]
    free, n_inside, n_coal = _collision_free(mesh, rays, gripper, cfg, T_all, w_all, k_idx)
    if not free.any():
        raise NoGraspError(
            f"all {len(T_all)} poses with both pads on faces in collision ({n_coal} gripper boxes "
            f"hit the surface, {n_inside} boxes wholly inside the object or containing it)"
        )
    keep = np.flatnonzero(free)
    keep = keep[_dedup(T_all[keep], cfg.dedup_distance, cfg.dedup_angle)]
    area = fraction[k_idx, r_idx] * gripper.pad_width * gripper.pad_height
    grasps = [
        Grasp(
            T_object_grasp=T_all[i],
            width=float(w_all[i]),
            contact_area=float(area[i]),
            faces=(int(f1[pairs[k_idx[i]]]), int(f2[pairs[k_idx[i]]])),
        )
        for i in keep
    ]
    _log.debug(
        "plan_grasps: %d samples, %d antiparallel, %d in stroke, %d pairs, %d poses on pads, "
        "%d free, %d after dedup", len(p), anti.sum(), narrow.sum(), len(pairs), len(T_all),
        free.sum(), len(grasps),
    )
    return grasps


def facet_labels(mesh: trimesh.Trimesh) -> np.ndarray:
    """``(F,) int``: coplanar-facet label of each face (a lone face is its own facet)."""
    labels = np.arange(len(mesh.faces)) + len(mesh.facets)
    for i, faces in enumerate(mesh.facets):
        labels[faces] = i
    return labels


def _reference_approach(
    mesh: trimesh.Trimesh, facet_of: np.ndarray, faces: np.ndarray, y: np.ndarray
) -> np.ndarray:
    """``(K, 3)``: unit approach at rotation 0, along the contact facet's longest boundary edge."""
    n_facets = len(mesh.facets)
    cache: dict[int, np.ndarray] = {}
    out = np.empty((len(faces), 3))
    for k, (face, label) in enumerate(zip(faces, facet_of[faces], strict=True)):
        if label not in cache:
            if label < n_facets:
                edges = mesh.facets_boundary[label]
            else:
                tri = mesh.faces[face]
                edges = np.column_stack([tri, np.roll(tri, -1)])
            vec = mesh.vertices[edges[:, 1]] - mesh.vertices[edges[:, 0]]
            cache[label] = vec[np.argmax(np.einsum("ij,ij->i", vec, vec))]
        d = cache[label] - np.dot(cache[label], y[k]) * y[k]
        if np.linalg.norm(d) < 1e-9:  # edge along the axis: any perpendicular will do
            d = np.cross(y[k], np.eye(3)[np.argmin(np.abs(y[k]))])
        out[k] = d / np.linalg.norm(d)
    return out


def _jaw_rotations(y: np.ndarray, z0: np.ndarray, n_rot: int) -> np.ndarray:
    """``(K, n_rot, 3, 3)`` right-handed jaw rotations: columns ``x = y × z``, ``y``, ``z``."""
    theta = 2.0 * np.pi * np.arange(n_rot) / n_rot
    w = np.cross(y, z0)
    z = np.cos(theta)[None, :, None] * z0[:, None] + np.sin(theta)[None, :, None] * w[:, None]
    yy = np.broadcast_to(y[:, None], z.shape)
    z = z - np.einsum("krj,krj->kr", z, yy)[..., None] * yy
    z /= np.linalg.norm(z, axis=-1, keepdims=True)
    x = np.cross(yy, z)
    return np.stack([x, yy, z], axis=-1)


def _pad_fraction_on_facets(mesh, rays, facet_of, cfg, gripper, R, p, f1, q, f2) -> np.ndarray:
    """``(K, n_rot) float``: smaller fraction of the two footprints' cells on their facets."""
    g = cfg.footprint_grid
    cells = (np.arange(g) + 0.5) / g * 2.0 - 1.0
    a = cells * (0.5 * gripper.pad_width + cfg.pad_margin)
    b = cells * (0.5 * gripper.pad_height + cfg.pad_margin)
    A, B = (v.ravel() for v in np.meshgrid(a, b))
    # (K, n_rot, G, 3) footprint offsets in the object frame
    x_axis, z_axis = R[:, :, None, :, 0], R[:, :, None, :, 2]
    offsets = A[None, None, :, None] * x_axis + B[None, None, :, None] * z_axis
    out = np.ones(R.shape[:2])
    for contact, face in ((p, f1), (q, f2)):
        n = mesh.face_normals[face]
        pts = contact[:, None, None, :] + offsets
        # project on the face plane so a pad a few tenths of a degree off still meets it
        depth = np.einsum("krgj,kj->krg", pts - contact[:, None, None, :], n)
        pts = pts - depth[..., None] * n[:, None, None, :]
        dirs = np.broadcast_to(n[:, None, None, :], pts.shape).reshape(-1, 3)
        origins = pts.reshape(-1, 3) - cfg.ray_offset * dirs
        tri, ray = rays.intersects_id(origins, dirs, multiple_hits=False)[:2]
        good = np.zeros(len(origins), dtype=bool)
        want = np.broadcast_to(facet_of[face][:, None, None], pts.shape[:3]).ravel()
        good[ray] = facet_of[tri] == want[ray]
        out = np.minimum(out, good.reshape(pts.shape[:3]).mean(axis=2))
    return out


def _collision_free(mesh, rays, gripper, cfg, T_all, widths, pair_of):
    """Collision test of each pose; returns ``(free (N,) bool, n_inside, n_coal)``."""
    boxes = [finger_sweep_boxes(gripper, w, clearance=cfg.clearance,
                                contact_gap=cfg.contact_gap) for w in widths]
    n_box = len(boxes[0])
    T_box = np.array([[T @ b.T_grasp_box for b in bs] for T, bs in zip(T_all, boxes, strict=True)])
    half = np.array([[b.half_extents for b in bs] for bs in boxes])
    centres = T_box[:, :, :3, 3].reshape(-1, 3)
    inside = rays.contains_points(centres).reshape(len(T_all), n_box)
    # the object wholly inside a box: any one vertex inside it
    v = mesh.vertices[0]
    local = np.einsum("nbji,nbj->nbi", T_box[:, :, :3, :3], v - T_box[:, :, :3, 3])
    inside |= np.all(np.abs(local) <= half, axis=-1)
    free = ~inside.any(axis=1)
    n_inside = int((~free).sum())
    surface_near = _fingers_near_surface(mesh, T_all, T_box, half, widths, pair_of,
                                         cfg.contact_gap)
    bvh = _bvh(mesh)
    identity = coal.Transform3s()
    request = coal.CollisionRequest()
    result = coal.CollisionResult()
    n_coal = 0
    for i in np.flatnonzero(free):
        for j in range(n_box):
            if j > 0 and not surface_near[i, j - 1]:
                continue
            result.clear()
            shape = coal.Box(*(2.0 * half[i, j]))
            tf = coal.Transform3s(T_box[i, j, :3, :3], T_box[i, j, :3, 3])
            if coal.collide(shape, tf, bvh, identity, request, result):
                free[i] = False
                n_coal += 1
                break
    return free, n_inside, n_coal


def _fingers_near_surface(mesh, T_all, T_box, half, widths, pair_of, gap) -> np.ndarray:
    """``(N, 2) bool``: some triangle may reach each finger box (False: none can).

    A finger box lies beyond the plane ``|y| = width/2 + gap`` of the grasp frame; a triangle
    whose three vertices are all on the object side of that plane cannot meet it, nor can one
    whose bounding box misses a sphere holding the fingers at every rotation about ``y``.
    This skips the BVH query, costly on fine meshes where many small triangles sit right
    beside the finger, for most poses and exactly. Poses of one contact pair share the test.
    """
    tri = mesh.triangles  # (F, 3 vertices, 3)
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    out = np.ones((len(T_all), 2), dtype=bool)
    for pair in np.unique(pair_of):
        poses = np.flatnonzero(pair_of == pair)
        i = poses[0]
        y, c = T_all[i, :3, 1], T_all[i, :3, 3]
        local = T_box[i, 1:, :3, 3] - c  # finger centres relative to the jaw origin
        radius = np.max(np.linalg.norm(local, axis=1) + np.linalg.norm(half[i, 1:], axis=1))
        near = np.all((lo <= c + radius) & (hi >= c - radius), axis=1)
        depth = (tri[near] - c) @ y  # (n, 3) signed vertex offsets along the jaw axis
        limit = 0.5 * widths[i] + gap - 1e-9
        out[poses, 0] = bool(np.any((-depth).max(axis=1) >= limit))
        out[poses, 1] = bool(np.any(depth.max(axis=1) >= limit))
    return out


def _bvh(mesh: trimesh.Trimesh) -> coal.BVHModelOBBRSS:
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(mesh.faces), len(mesh.vertices))
    bvh.addVertices(np.asarray(mesh.vertices, dtype=np.float64))
    bvh.addTriangles(np.asarray(mesh.faces, dtype=np.int64))
    bvh.endModel()
    return bvh


def _dedup(T: np.ndarray, distance: float, angle: float) -> np.ndarray:
    """Indices of the first of each cluster of near-identical jaw poses (symmetric hand)."""
    if len(T) < 2 or distance <= 0:
        return np.arange(len(T))
    cos_a = np.cos(angle)
    drop = np.zeros(len(T), dtype=bool)
    for i, j in sorted(cKDTree(T[:, :3, 3]).query_pairs(distance)):
        if drop[i] or drop[j]:
            continue
        same_axis = abs(T[i, :3, 1] @ T[j, :3, 1]) >= cos_a
        if same_axis and T[i, :3, 2] @ T[j, :3, 2] >= cos_a:
            drop[j] = True
    return np.flatnonzero(~drop)
