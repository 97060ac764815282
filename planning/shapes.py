"""Parametric solids beyond the paper's L bars: extruded profiles, a filleted L, test solids.

Every part here is one closed polyhedron in metres whose object frame has the resting face on
``z = 0`` (``z`` up on the table). The prismatic parts are a profile in the ``(y, z)`` plane
extruded along ``x`` (centred on ``x = 0``), so the ``x`` faces are the profile's two caps:

- :func:`t_bar`: an inverted T (flange on the table, stem up): three orthogonal grasp axes, two
  reflex edges.
- :func:`hex_prism`: a regular hexagonal prism lying on a side face: its side-face axes are 60
  deg apart and coplanar, so a spanning triplet must use the end faces.
- :func:`z_bracket`: a Z-shaped plate lying flat, its web leaning at 60 deg: a non-orthogonal
  triplet (web normal vs flange normal 60 deg apart), two reflex edges.
- :func:`stepped_block`: a block with a step: one reflex edge, grasps up to 45 mm wide (near the
  Hand-E's 50 mm stroke).
- :func:`rounded_bracket`: the paper's square L bar with a concave fillet in its inner corner: a
  curved (tessellated) surface with many reflex edges, the CoACD case of :mod:`sim.mujoco.convex`.
"""

from __future__ import annotations

import math

import numpy as np
import trimesh

from planning.errors import MeshError
from planning.objects import check_mesh

__all__ = ["extrude_profile", "hex_prism", "rounded_bracket", "stepped_block", "t_bar",
           "z_bracket"]


def _signed_area(p: np.ndarray) -> float:
    return 0.5 * float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))


def _self_intersects(p: np.ndarray) -> bool:
    """Whether two non-adjacent edges of the closed polygon ``(K, 2)`` cross or touch."""
    k = len(p)

    def orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
        return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    for i in range(k):
        a, b = p[i], p[(i + 1) % k]
        for j in range(i + 2, k):
            if (j + 1) % k == i:
                continue  # adjacent through the closing edge
            c, d = p[j], p[(j + 1) % k]
            if (orient(a, b, c) * orient(a, b, d) <= 0 and orient(c, d, a) * orient(c, d, b) <= 0
                    and max(a[0], b[0]) >= min(c[0], d[0]) and max(c[0], d[0]) >= min(a[0], b[0])
                    and max(a[1], b[1]) >= min(c[1], d[1]) and max(c[1], d[1]) >= min(a[1], b[1])):
                return True
    return False


def _ear_clip(p: np.ndarray) -> np.ndarray:
    """Triangles ``(K - 2, 3)`` of a simple counter-clockwise polygon ``(K, 2)`` (ear clipping).

    Quadratic, which is plenty for profiles of tens of vertices; a profile of a CAD part comes
    as a file, not through here.
    """
    idx = list(range(len(p)))
    tris = []

    def cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    guard = 0
    while len(idx) > 3:
        guard += 1
        if guard > 10 * len(p) ** 2:
            raise MeshError(f"profile of {len(p)} vertices is not a simple polygon")
        for k in range(len(idx)):
            i, j, m = idx[k - 1], idx[k], idx[(k + 1) % len(idx)]
            a, b, c = p[i], p[j], p[m]
            if cross(a, b, c) <= 1e-15:
                continue  # reflex or straight vertex: not an ear
            others = [q for q in idx if q not in (i, j, m)]
            if any(cross(a, b, p[q]) >= 0 and cross(b, c, p[q]) >= 0 and cross(c, a, p[q]) >= 0
                   for q in others):
                continue
            tris.append((i, j, m))
            idx.pop(k)
            break
        else:
            raise MeshError(f"profile of {len(p)} vertices is not a simple polygon")
    tris.append(tuple(idx))
    return np.asarray(tris, dtype=int)


def extrude_profile(profile_yz: np.ndarray, depth: float) -> trimesh.Trimesh:
    """Extrude a simple polygon in the ``(y, z)`` plane along ``x`` into a closed prism.

    Args:
        profile_yz: ``(K, 2) float``, metres: the profile's ``(y, z)`` vertices in order
            (either orientation), no repeated closing vertex.
        depth: Length along ``x``, m; the prism spans ``x`` in ``[-depth/2, depth/2]``.

    Returns:
        A watertight mesh with outward normals, metres.

    Raises:
        MeshError: A profile that is degenerate or not simple, or a non-positive depth.
    """
    p = np.asarray(profile_yz, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3 or not np.all(np.isfinite(p)):
        raise MeshError(f"profile must be (K >= 3, 2) finite, got shape {p.shape}")
    if not (np.isfinite(depth) and depth > 0):
        raise MeshError(f"depth {depth!r} m must be positive")
    if _self_intersects(p):
        raise MeshError(f"profile of {len(p)} vertices is not a simple polygon (edges cross)")
    if abs(_signed_area(p)) <= 0:
        raise MeshError("profile has zero area")
    if _signed_area(p) < 0:
        p = p[::-1]
    k = len(p)
    cap = _ear_clip(p)
    lo = np.column_stack([np.full(k, -0.5 * depth), p])
    hi = np.column_stack([np.full(k, 0.5 * depth), p])
    # Profile counter-clockwise in (y, z) means counter-clockwise about +x: the +x cap keeps it.
    faces = [cap + k, cap[:, ::-1]]
    i = np.arange(k)
    j = (i + 1) % k
    faces.append(np.column_stack([i, j, j + k]))
    faces.append(np.column_stack([i, j + k, i + k]))
    mesh = trimesh.Trimesh(np.vstack([lo, hi]), np.vstack(faces), process=True)
    if mesh.volume < 0:
        mesh.invert()
    check_mesh(mesh)
    return mesh


def t_bar(*, flange: float = 0.120, stem_height: float = 0.080, thickness: float = 0.020,
          depth: float = 0.025) -> trimesh.Trimesh:
    """An inverted T: a flange on the table (``z`` in ``[0, thickness]``) and a centred stem.

    Args:
        flange: Flange length along ``y``, m.
        stem_height: Height of the stem above the flange, m.
        thickness: Thickness of flange (along ``z``) and stem (along ``y``), m.
        depth: Extrusion length along ``x``, m.

    Returns:
        Watertight mesh, metres; ``y`` in ``[-flange/2, flange/2]``, ``z`` in
        ``[0, thickness + stem_height]``.
    """
    f, t, h = 0.5 * flange, 0.5 * thickness, thickness + stem_height
    if not (flange > thickness > 0 and stem_height > 0):
        raise MeshError(f"need flange {flange!r} > thickness {thickness!r} > 0 and "
                        f"stem_height {stem_height!r} > 0 (m)")
    profile = [(-f, 0), (f, 0), (f, thickness), (t, thickness), (t, h), (-t, h),
               (-t, thickness), (-f, thickness)]
    return extrude_profile(np.array(profile), depth)


def hex_prism(*, across_flats: float = 0.030, length: float = 0.045) -> trimesh.Trimesh:
    """A regular hexagonal prism with its axis along ``x``, lying on a side face (``z = 0``).

    Args:
        across_flats: Distance between opposite side faces, m.
        length: Length along ``x``, m.

    Returns:
        Watertight mesh, metres; ``z`` in ``[0, across_flats]``, centred in ``x`` and ``y``.
    """
    if not across_flats > 0:
        raise MeshError(f"across_flats {across_flats!r} m must be positive")
    r = across_flats / math.sqrt(3.0)  # circumradius
    a = np.deg2rad(np.arange(6) * 60.0)
    profile = np.column_stack([r * np.cos(a), r * np.sin(a) + 0.5 * across_flats])
    return extrude_profile(profile, length)


def z_bracket(*, thickness: float = 0.020, flange: float = 0.035, height: float = 0.070,
              lean: float = math.radians(60.0), depth: float = 0.025) -> trimesh.Trimesh:
    """A Z-shaped plate lying flat on the table: two flanges joined by a web leaning at ``lean``.

    The Z's outline lies in the ``(x, y)`` plane (the table) and the plate is ``depth`` thick
    along ``z``: standing up, a Z section would tip over (its centre of mass lies beyond the
    bottom flange). One flange runs toward ``-y``, the other toward ``+y``, ``x`` across them;
    the web's faces have normals ``±(cos lean, sin lean, 0)``, so a grasp across the web and
    one across a flange (jaw axis ``x``) have jaw axes ``lean`` apart (60 deg at the default: a
    non-orthogonal triplet).

    Args:
        thickness: Plate thickness (flanges along ``z``, web normal to its faces), m.
        flange: Length of each flange beyond the web, m.
        height: Total height, m.
        lean: Angle of the web from the table, rad, in ``(pi/6, pi/2]``.
        depth: Plate thickness along ``z`` (the extrusion), m.

    Returns:
        Watertight mesh, metres; ``z`` in ``[0, depth]``, ``x`` in ``[-height, 0]``.
    """
    if not (math.radians(30.0) < lean <= 0.5 * math.pi):
        raise MeshError(f"lean {lean!r} rad is outside (pi/6, pi/2]")
    if not (thickness > 0 and flange > 0 and height > 2 * thickness):
        raise MeshError(f"need thickness {thickness!r} > 0, flange {flange!r} > 0 and height "
                        f"{height!r} > 2 thickness (m)")
    run = 1.0 / math.tan(lean)  # web's horizontal run per unit height
    w = thickness / math.sin(lean)  # web's horizontal width
    t, h = thickness, height
    x_top_left = -w + h * run  # web's left edge at the top
    profile = [(-flange, 0.0), (0.0, 0.0), ((h - t) * run, h - t),
               (x_top_left + w + flange, h - t), (x_top_left + w + flange, h), (x_top_left, h),
               (-w + t * run, t), (-flange, t)]
    mesh = extrude_profile(np.array(profile), depth)
    # Lay the Z down: the extrusion axis x becomes z (up), the section's height z becomes -x.
    T = np.array([[0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.5 * depth],
                  [0.0, 0.0, 0.0, 1.0]])
    return mesh.apply_transform(T)


def stepped_block(*, length: float = 0.120, base_height: float = 0.020,
                  step_height: float = 0.045, step_length: float = 0.030,
                  depth: float = 0.040) -> trimesh.Trimesh:
    """A block with a step: a low base along ``y`` and a taller part over its ``-y`` end.

    Args:
        length: Base length along ``y``, m.
        base_height: Height of the low part, m.
        step_height: Height of the tall part, m.
        step_length: Length of the tall part along ``y``, m.
        depth: Extrusion length along ``x``, m.

    Returns:
        Watertight mesh, metres; ``y`` in ``[-length/2, length/2]``, ``z`` in
        ``[0, step_height]``.
    """
    if not (0 < base_height < step_height and 0 < step_length < length):
        raise MeshError(f"need 0 < base_height {base_height!r} < step_height {step_height!r} "
                        f"and 0 < step_length {step_length!r} < length {length!r} (m)")
    y0, y1 = -0.5 * length, 0.5 * length
    profile = [(y0, 0.0), (y1, 0.0), (y1, base_height), (y0 + step_length, base_height),
               (y0 + step_length, step_height), (y0, step_height)]
    return extrude_profile(np.array(profile), depth)


def rounded_bracket(*, radius: float = 0.010, segments: int = 12, thickness: float = 0.025,
                    long_arm: float = 0.125, short_arm: float = 0.100) -> trimesh.Trimesh:
    """The paper's square L bar (:func:`planning.l_bar`, same frame) with a filleted inner corner.

    The inner corner edge (``y = -t/2, z = t``) is rounded by a concave circular fillet of
    ``radius``, tessellated into ``segments`` flat strips: a curved surface with ``segments + 1``
    reflex edges, on which the exact plane-cut decomposition needs many cuts.

    Args:
        radius: Fillet radius, m.
        segments: Flat strips approximating the quarter circle.
        thickness: Side of the square section, m.
        long_arm: Outer length of the long arm (along ``-y``), m.
        short_arm: Outer length of the short arm (along ``+z``), m.

    Returns:
        Watertight mesh, metres, extruded along ``x`` (``x`` in ``[-t/2, t/2]``).
    """
    t = thickness
    if not (0 < radius < min(long_arm, short_arm) - t and segments >= 1):
        raise MeshError(f"fillet radius {radius!r} m must be in (0, arm - thickness) and "
                        f"segments {segments!r} >= 1")
    h = 0.5 * t
    c = np.array([-h - radius, t + radius])  # fillet centre in (y, z)
    a = np.linspace(0.0, -0.5 * math.pi, segments + 1)  # from (-h, t + r) down to (-h - r, t)
    arc = c + radius * np.column_stack([np.cos(a), np.sin(a)])
    profile = np.vstack([[(h, 0.0), (h, short_arm), (-h, short_arm)], arc,
                         [(h - long_arm, t), (h - long_arm, 0.0)]])
    return extrude_profile(profile, t)
