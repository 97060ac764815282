"""The planner's uncertainty model: a placement belief, carried through the grasps by conformance.

Belief before grasp 1 (the placement model): the object lies on the table at
``T_world_object_assumed @ T_err`` with ``T_err`` a slide ``(x, y)`` in the table plane and a yaw
about the object frame's own z axis (the frame in which :func:`placement_error` and the simulated
placement draw it). :class:`PlacementBelief` holds it in one of two forms:

- ``"gaussian"``: ``x, y ~ N(0, sigma_position)``, ``yaw ~ N(0, sigma_yaw)``, represented by a
  fixed set of samples (seeded, so the planner is deterministic);
- ``"box"``: ``|x|, |y| <= sigma_position``, ``|yaw| <= sigma_yaw``, represented by its eight
  corners, the six face centres and uniform interior samples; the corners are the extreme poses.

Propagation (the conformance model of :mod:`sim.kinematic`, applied to every sample). Write
``Delta_k = T_planned-jaw_commanded-jaw`` for grasp ``k`` in its planned grasp frame. A flat-pad
grasp removes the pinned part of ``Delta_k`` (tilt of the jaw axis ``omega_x, omega_z`` and the
offset along it ``v_y``): the receiving hand (admittance) or the object (grasp 1, position
control, object pushed over the table) moves until the pads lie on the faces, and what is left is
the free part ``F_k = free(Delta_k)``: the spin about the jaw axis and the slide in the pad plane.
After the grasp the object sits at ``T_jaw_object = inv(F_k) inv(G_k)`` in that hand. With the
holder at its planned pose, the next commanded jaw is at ``inv(G_k) G_{k+1}`` from the holder, so

``Delta_1 = inv(G_1) inv(T_err) G_1``, ``Delta_{k+1} = inv(G_{k+1}) G_k F_k inv(G_k) G_{k+1}``.

The map is exact for the kinematic model (rigid object, pads conforming exactly) at any error
size, and samples need no linearisation; :mod:`sim.kinematic` applies the same projection to its
jaw poses, and ``docs/uncertainty.md`` compares it with MuJoCo.

Checks per sample (:func:`step_check`): the fingers, open at the approach width and swept from
the approach distance to the grasp, and the gripper body at the grasp, clear the object at its
sampled pose (nothing is hit before the pads close); both pads, after conformance, keep at least
``min_contact_fraction`` of their footprint on the intended facets and, with a ``seat_margin``,
lie flat on them (no part of the object stands out of a planned face into the closed finger,
as an adjacent facet does past a concave edge); and in a handover the conformed receiving
gripper clears the holding gripper. A step's success probability is the
fraction of the belief's samples (that passed the earlier steps) passing it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import coal
import numpy as np
import trimesh

from estimator import kernels, se3
from planning.errors import ConfigError
from planning.gripper import HandE
from planning.types import Grasp

__all__ = [
    "PlacementBelief",
    "RobustChecker",
    "StepCheck",
    "certify",
    "check_contact_options",
    "conform",
    "first_step",
    "next_step",
    "placement_error",
    "propagate",
    "step_check",
]


def placement_error(xi: np.ndarray) -> np.ndarray:
    """``(N, 4, 4)`` placement errors in the object frame for ``(N, 3)`` ``[x m, y m, yaw rad]``.

    A slide in the object frame's xy plane (the table plane: the object frame's z is up) and a
    yaw about its own z axis; the placed pose is ``T_world_object_assumed @ T_err``.
    """
    xi = np.atleast_2d(np.asarray(xi, dtype=float))
    c, s = np.cos(xi[:, 2]), np.sin(xi[:, 2])
    T = np.tile(np.eye(4), (len(xi), 1, 1))
    T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = c, -s, s, c
    T[:, 0, 3], T[:, 1, 3] = xi[:, 0], xi[:, 1]
    return T


@dataclass(frozen=True)
class PlacementBelief:
    """Where the object may lie on the table around its assumed pose (object frame, SI).

    Attributes:
        sigma_position: Std (``"gaussian"``) or half-width (``"box"``) of the x and y slide, m.
        sigma_yaw: Std or half-width of the yaw about the object's z axis, rad.
        kind: ``"gaussian"`` or ``"box"``.
        n_samples: Number of samples that represent the belief (a box adds its 14 extreme poses).
        seed: Seed of the sample set (the planner is deterministic for a given belief).
        whiten: Whiten the Gaussian draws (:meth:`unit_samples`); ``False``: the plain
            antithetic draws of before 2026-12-24, to reproduce the plans of that code.
    """

    sigma_position: float = 0.002
    sigma_yaw: float = math.radians(1.5)
    kind: str = "gaussian"
    n_samples: int = 32
    seed: int = 0
    whiten: bool = True

    def __post_init__(self) -> None:
        for name in ("sigma_position", "sigma_yaw"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"PlacementBelief.{name} must be finite and >= 0, got {v!r}")
        if self.kind not in ("gaussian", "box"):
            raise ConfigError(f"PlacementBelief.kind must be 'gaussian' or 'box', got "
                              f"{self.kind!r}")
        if not (isinstance(self.n_samples, int | np.integer) and self.n_samples >= 1):
            raise ConfigError(f"PlacementBelief.n_samples must be a positive integer, got "
                              f"{self.n_samples!r}")
        if not isinstance(self.whiten, bool):
            raise ConfigError(f"PlacementBelief.whiten must be True or False, got "
                              f"{self.whiten!r}")

    @property
    def is_exact(self) -> bool:
        """True when the belief is a single pose (no uncertainty)."""
        return self.sigma_position == 0 and self.sigma_yaw == 0

    def unit_samples(self) -> np.ndarray:
        """``(N, 3)`` samples of the belief at unit scale, ``[x, y, yaw]`` in units of the sigmas.

        Gaussian: standard normal draws in antithetic pairs (so the set has zero mean),
        whitened so that their second moment is the identity (from 5 samples on; exactly for
        an even count, whose pairs are complete): the spread of the set along every direction
        of ``[x, y, yaw]`` is then that of the belief.
        A handover step's jaw offset is close to a linear combination of the three, and 32
        plain draws can leave one combination narrow: measured on the l_bar at 5 mm / 5 deg
        (seed 520016), grasp 3's offset had a std of 3.6 mm over the 32 draws against 4.9 mm
        over 4096, so the planner gave that step 1.0 where 0.90 was right, and the part, placed
        12.8 mm off, was hit by grasp 3's finger. Box: the eight corners and six face centres
        of ``[-1, 1]^3``, then uniform draws inside.
        """
        rng = np.random.default_rng(self.seed)
        if self.kind == "gaussian":
            half = rng.standard_normal(size=((self.n_samples + 1) // 2, 3))
            if self.whiten and len(half) >= 3:
                L = np.linalg.cholesky(half.T @ half / len(half))
                half = np.linalg.solve(L, half.T).T
            return np.concatenate([half, -half])[: self.n_samples]
        corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
        faces = np.concatenate([np.eye(3), -np.eye(3)])
        inner = rng.uniform(-1.0, 1.0, size=(self.n_samples, 3))
        return np.concatenate([corners, faces, inner]).astype(float)

    def errors(self, scale: float = 1.0) -> np.ndarray:
        """``(N, 4, 4)`` placement errors ``T_err`` (object frame) at ``scale`` times the belief."""
        sig = np.array([self.sigma_position, self.sigma_position, self.sigma_yaw])
        return placement_error(self.unit_samples() * sig * scale)


def conform(delta: np.ndarray) -> np.ndarray:
    """The free part of relative jaw poses: what a flat-pad grasp cannot remove.

    Args:
        delta: ``(N, 4, 4)`` commanded jaw in the planned grasp frame, m.

    Returns:
        ``(N, 4, 4)``: the rotation about the jaw y axis and the translation in the pad plane
        (x, z) of each ``delta`` (:func:`estimator.kernels.free_part`, which the kinematic
        model's conformance uses too).
    """
    return kernels.free_part(np.asarray(delta, dtype=float))


def propagate(free_prev: np.ndarray, G_prev: np.ndarray, G_next: np.ndarray) -> np.ndarray:
    """``Delta`` of the next grasp from the free part left by the previous one.

    Args:
        free_prev: ``(N, 4, 4)`` free part ``F_k`` of the holding grasp (for grasp 1 pass
            ``inv(T_err)`` and ``G_prev = I``).
        G_prev: ``(4, 4)`` ``T_object_grasp`` of the holding grasp.
        G_next: ``(4, 4)`` ``T_object_grasp`` of the next grasp.

    Returns:
        ``(N, 4, 4)`` ``Delta_{k+1} = inv(G_next) G_prev F_k inv(G_prev) G_next``.
    """
    A = se3.inverse(G_next) @ G_prev
    B = se3.inverse(G_prev) @ G_next
    return A @ free_prev @ B


def check_contact_options(*, min_contact_fraction: float, approach_margin: float,
                          seat_margin: float | None, seat_tolerance: float) -> None:
    """Check :class:`RobustChecker`'s contact options (also run by ``HandoverConfig``).

    :class:`planning.plan.HandoverConfig` checks them when it is built, before any search.

    Raises:
        ConfigError: The first option out of its range, named with its value.
    """
    if not (0.0 < min_contact_fraction <= 1.0):
        raise ConfigError(f"min_contact_fraction must be in (0, 1], got "
                          f"{min_contact_fraction!r}")
    if not (np.isfinite(approach_margin) and approach_margin >= 0):
        raise ConfigError(f"approach_margin must be >= 0 m, got {approach_margin!r}")
    if seat_margin is not None and not (np.isfinite(seat_margin) and seat_margin >= 0):
        raise ConfigError(f"seat_margin must be >= 0 m or None, got {seat_margin!r}")
    if not (np.isfinite(seat_tolerance) and seat_tolerance > 0):
        raise ConfigError(f"seat_tolerance must be > 0 m, got {seat_tolerance!r}")


@dataclass(frozen=True)
class StepCheck:
    """Per-sample result of one step's robust checks.

    Attributes:
        ok: ``(N,) bool`` the sample passes every check of the step.
        approach_clear: ``(N,) bool`` fingers and body clear the object on the approach.
        pads_on_faces: ``(N,) bool`` both conformed pads keep the contact fraction (and, with
            the checker's ``seat_margin``, lie flat on their faces).
        grippers_clear: ``(N,) bool`` the conformed gripper clears the holding gripper.
        free: ``(N, 4, 4)`` the free part left by the grasp (input of the next step).
    """

    ok: np.ndarray
    approach_clear: np.ndarray
    pads_on_faces: np.ndarray
    grippers_clear: np.ndarray
    free: np.ndarray


class RobustChecker:
    """The per-object geometry of :func:`step_check`: BVH, ray caster, facet labels, boxes.

    Args:
        mesh: Watertight mesh, metres, object frame.
        gripper: The real gripper (not a planning-inflated one: these checks are about contact).
        approach_distance: Length of the approach the open fingers are swept over, m.
        min_contact_fraction: See :func:`step_check`.
        grid: Cells per side of each pad footprint's ray grid.
        approach_margin: Clearance, m, by which the open fingers' inner faces must pass the
            object on the approach (the check runs at the opening narrowed by twice this, never
            below the grasp width).
        seat_margin: Growth, m, of each closed finger along the pad plane (jaw ``x`` and
            ``z``) for the seat test of :meth:`pads_seated`: a sample whose conformed fingers,
            so grown and moved ``seat_tolerance`` off their faces, touch the object fails
            :meth:`pads_on_faces`. ``None``: no seat test (the contact fraction alone, which
            accepts a pad whose corner rests on an adjacent facet past a concave edge).
        seat_tolerance: How far, m, the object may stand out of a planned face's plane into
            the closed finger (the finger boxes of the seat test stand this far off their
            faces, so a face lying exactly in the pad plane does not read as touching).
    """

    def __init__(self, mesh: trimesh.Trimesh, gripper: HandE, *, approach_distance: float,
                 min_contact_fraction: float = 0.6, grid: int = 7,
                 approach_margin: float = 0.0, seat_margin: float | None = None,
                 seat_tolerance: float = 2e-5) -> None:
        from planning.antipodal import facet_labels, make_ray_intersector

        check_contact_options(min_contact_fraction=min_contact_fraction,
                              approach_margin=approach_margin, seat_margin=seat_margin,
                              seat_tolerance=seat_tolerance)
        self.mesh, self.gripper = mesh, gripper
        self.approach_distance = float(approach_distance)
        self.approach_margin = float(approach_margin)
        self.seat_margin = None if seat_margin is None else float(seat_margin)
        self.seat_tolerance = float(seat_tolerance)
        self.min_contact_fraction = float(min_contact_fraction)
        self.rays = make_ray_intersector(mesh)
        self.facet_of = facet_labels(mesh)
        # Plain arrays: trimesh's cached properties verify a hash on every access.
        self._face_normals = np.array(mesh.face_normals, dtype=float)
        self._face_v0 = np.array(mesh.vertices, dtype=float)[np.asarray(mesh.faces)[:, 0]]
        self.bvh = coal.BVHModelOBBRSS()
        self.bvh.beginModel(len(mesh.faces), len(mesh.vertices))
        self.bvh.addVertices(np.asarray(mesh.vertices, dtype=float))
        self.bvh.addTriangles(np.asarray(mesh.faces, dtype=np.int64))
        self.bvh.endModel()
        cells = (np.arange(grid) + 0.5) / grid * 2.0 - 1.0
        a, b = np.meshgrid(cells * 0.5 * gripper.pad_width, cells * 0.5 * gripper.pad_height)
        self.cells = np.column_stack([a.ravel(), b.ravel()])
        self._boxes: dict[tuple[float, float], list[tuple[coal.Box, np.ndarray, float]]] = {}
        self._seat_boxes: dict[float, list[tuple[coal.Box, np.ndarray, np.ndarray]]] = {}

    def boxes(self, width: float, sweep: float) -> list[tuple[coal.Box, np.ndarray, float]]:
        """Gripper boxes in the grasp frame; the fingers swept back by ``sweep`` along ``-z``.

        Memoised: a search asks for the same few widths thousands of times.
        """
        key = (float(width), float(sweep))
        if key not in self._boxes:
            self._boxes[key] = self._make_boxes(*key)
        return self._boxes[key]

    def _make_boxes(self, width: float, sweep: float) -> list[tuple[coal.Box, np.ndarray, float]]:
        out = []
        for box in self.gripper.boxes(width):
            half = np.array(box.half_extents, dtype=float)
            T = np.array(box.T_grasp_box, dtype=float)
            if box.name != "body" and sweep > 0:
                half[2] += 0.5 * sweep
                T[2, 3] -= 0.5 * sweep
            out.append((coal.Box(*(2.0 * half)), T, float(np.linalg.norm(half))))
        return out

    def clears_table(self, grasp: Grasp, width_open: float, z_table: float) -> bool:
        """Whether the open gripper, swept over the approach, stays above the table.

        Args:
            grasp: The planned grasp (object frame).
            width_open: Finger opening, m.
            z_table: The table plane ``z``, object frame, m.
        """
        corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
        for shape, T_jaw_box, _ in self.boxes(width_open, self.approach_distance):
            T = grasp.T_object_grasp @ T_jaw_box
            z = T[2, :3] @ (corners * np.asarray(shape.halfSide)).T + T[2, 3]
            if z.min() < z_table - 1e-9:
                return False
        return True

    def approach_clear(self, T_object_jaw: np.ndarray, width_open: float) -> np.ndarray:
        """``(N,) bool``: open fingers swept over the approach, and the body, miss the object."""
        req, res = coal.CollisionRequest(), coal.CollisionResult()
        boxes = self.boxes(width_open, self.approach_distance)
        I3 = coal.Transform3s(np.eye(3), np.zeros(3))
        ok = np.ones(len(T_object_jaw), dtype=bool)
        for n, T in enumerate(T_object_jaw):
            for shape, T_jaw_box, _ in boxes:
                res.clear()
                if coal.collide(shape, _tf(T @ T_jaw_box), self.bvh, I3, req, res) > 0:
                    ok[n] = False
                    break
        return ok

    def pads_on_faces(self, grasp: Grasp, T_object_jaw: np.ndarray) -> np.ndarray:
        """``(N,) bool``: both pads of the conformed jaws keep the contact fraction on the faces.

        A ray from 1 mm outside each footprint cell, along the face's inward normal, must hit a
        face of the facet the pad was planned on, within 0.5 mm of the pad plane. With a
        ``seat_margin``, the samples that pass must also pass :meth:`pads_seated`.
        """
        N, C = len(T_object_jaw), len(self.cells)
        frac = np.ones(N)
        face_facet = [self.facet_of[f] if f >= 0 else -1 for f in grasp.faces]
        for side, sign in ((0, -1.0), (1, 1.0)):
            local = np.zeros((C, 4))
            local[:, 0], local[:, 2], local[:, 3] = self.cells[:, 0], self.cells[:, 1], 1.0
            local[:, 1] = sign * (0.5 * grasp.width + 1e-3)
            pts = np.einsum("nij,cj->nci", T_object_jaw, local)[..., :3].reshape(-1, 3)
            dirs = np.repeat(-sign * T_object_jaw[:, :3, 1], C, axis=0)
            # The first triangle on each ray (-1: none), and the distance to it along the
            # ray from its plane: what intersects_location gives, without its per-hit work.
            tri = np.asarray(self.rays.intersects_first(pts, dirs), dtype=np.int64)
            ray = np.flatnonzero(tri >= 0)
            hit = np.zeros(N * C, dtype=bool)
            if len(ray):
                t = tri[ray]
                n_f, v0 = self._face_normals[t], self._face_v0[t]
                denom = np.einsum("ij,ij->i", dirs[ray], n_f)
                with np.errstate(divide="ignore", invalid="ignore"):
                    dist = np.einsum("ij,ij->i", v0 - pts[ray], n_f) / denom
                good = (dist > -1e-9) & (dist < 1.5e-3)
                if face_facet[side] >= 0:
                    good &= self.facet_of[t] == face_facet[side]
                hit[ray[good]] = True
            frac = np.minimum(frac, hit.reshape(N, C).mean(axis=1))
        ok = frac >= self.min_contact_fraction - 1e-12
        if self.seat_margin is not None and ok.any():
            # Only the samples the grid passed: the rest fail anyway, and each seat test costs
            # coal queries.
            ok[ok] = self.pads_seated(grasp, T_object_jaw[ok])
        return ok

    def pads_seated(self, grasp: Grasp, T_object_jaw: np.ndarray) -> np.ndarray:
        """``(N,) bool``: no part of the object stands out of a planned face into its finger.

        The ray grid of :meth:`pads_on_faces` samples where the faces are, not what else the
        pad meets: past a concave edge the adjacent facet rises out of the planned face's
        plane, and a pad whose corner reaches over the edge rests on that facet and pivots
        instead of lying flat (measured on the diamond L at 5 mm / 5 deg: grasp 3 by the inner
        corner held the part 25.06-25.28 mm against 25.00 planned, ``OFF_FACE``, on four seeds
        whose step the grid alone passed with probability 1). Each finger box, closed at the
        grasp width, moved ``seat_tolerance`` off its face and grown by ``seat_margin`` along
        jaw ``x`` and ``z`` (the conformed jaw's free directions, where the executed offset
        differs from the sample), must not touch the object.

        Without a ``seat_margin`` every sample passes.
        """
        ok = np.ones(len(T_object_jaw), dtype=bool)
        if self.seat_margin is None or not len(T_object_jaw):
            return ok
        req, res = coal.CollisionRequest(), coal.CollisionResult()
        I3 = coal.Transform3s(np.eye(3), np.zeros(3))
        G = grasp.T_object_grasp
        G_inv = se3.inverse(G)
        for shape, T_jaw_box, corners in self._seated_fingers(grasp.width):
            T_object_box = T_object_jaw @ T_jaw_box
            if len(T_object_box) > 1:
                # Broad phase: one box in the planned grasp frame around this finger at every
                # sample (a seated pad always touches the object, so bounding spheres cannot
                # tell). It clears the object on most grasps, which then cost one query per
                # finger (diamond L and l_bar plans: 0.11 queries per sample instead of 2).
                pts = np.einsum("nij,cj->nci", G_inv @ T_object_box, corners)[..., :3]
                lo, hi = pts.reshape(-1, 3).min(axis=0), pts.reshape(-1, 3).max(axis=0)
                T_union = G.copy()
                T_union[:3, 3] = G[:3, :3] @ (0.5 * (lo + hi)) + G[:3, 3]
                res.clear()
                if coal.collide(coal.Box(*(hi - lo)), _tf(T_union), self.bvh, I3, req, res) == 0:
                    continue
            for n in np.flatnonzero(ok):
                res.clear()
                if coal.collide(shape, _tf(T_object_box[n]), self.bvh, I3, req, res) > 0:
                    ok[n] = False
        return ok

    def _seated_fingers(self, width: float) -> list[tuple[coal.Box, np.ndarray, np.ndarray]]:
        """The finger boxes of :meth:`pads_seated` at grasp width ``width`` (memoised).

        Each as its shape, its pose in the grasp frame and its ``(8, 4)`` homogeneous corners
        in its own frame.
        """
        key = float(width)
        if key not in self._seat_boxes:
            out = []
            signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
            for box in self.gripper.boxes(key):
                if box.name == "body":
                    continue
                half = np.array(box.half_extents, dtype=float)
                half[[0, 2]] += self.seat_margin
                T = np.array(box.T_grasp_box, dtype=float)
                # Off the face along the opening axis (outwards, whatever the stroke): a grasp
                # at the full stroke must not read its flat faces as touching.
                T[1, 3] += math.copysign(self.seat_tolerance, T[1, 3])
                corners = np.column_stack([signs * half, np.ones(8)])
                out.append((coal.Box(*(2.0 * half)), T, corners))
            self._seat_boxes[key] = out
        return self._seat_boxes[key]

    def grippers_clear(self, T_object_jaw: np.ndarray, width: float,
                       T_object_holder: np.ndarray, width_holder: float) -> np.ndarray:
        """``(N,) bool``: the closed gripper at each pose clears the holding gripper's boxes."""
        req, res = coal.CollisionRequest(), coal.CollisionResult()
        mine, theirs = self.boxes(width, 0.0), self.boxes(width_holder, 0.0)
        ok = np.ones(len(T_object_jaw), dtype=bool)
        for s1, T1, r1 in mine:
            A = T_object_jaw @ T1
            for s2, T2, r2 in theirs:
                B = T_object_holder @ T2
                # Bounding spheres first: most box pairs of two hands are far apart.
                near = np.linalg.norm(A[:, :3, 3] - B[:, :3, 3], axis=1) <= r1 + r2
                for n in np.nonzero(near & ok)[0]:
                    res.clear()
                    if coal.collide(s1, _tf(A[n]), s2, _tf(B[n]), req, res) > 0:
                        ok[n] = False
        return ok


def _tf(T: np.ndarray) -> coal.Transform3s:
    return coal.Transform3s(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]))


def step_check(checker: RobustChecker, grasp: Grasp, delta: np.ndarray, width_open: float,
               holder: tuple[Grasp, np.ndarray] | None = None) -> StepCheck:
    """Check one grasp against every sample of its step's belief.

    Args:
        checker: The object's :class:`RobustChecker`.
        grasp: The planned grasp ``G`` (object frame).
        delta: ``(N, 4, 4)`` commanded jaw in the planned grasp frame for each sample.
        width_open: Finger opening on the approach, m.
        holder: For a handover, the holding grasp and its ``(N, 4, 4)`` free part.

    Returns:
        The :class:`StepCheck`.
    """
    G = grasp.T_object_grasp
    T_cmd = G @ delta
    free = conform(delta)
    T_conf = G @ free
    # The open fingers' inner faces must clear the object by the margin: the executed jaw and
    # the object in the holding hand are a few tenths of a millimetre off the model (measured
    # on the diamond L: 0.4 mm of jaw tracking, 0.2 mm of object motion in the holding hand).
    approach = checker.approach_clear(
        T_cmd, max(grasp.width, width_open - 2.0 * checker.approach_margin))
    pads = checker.pads_on_faces(grasp, T_conf)
    clear = np.ones(len(delta), dtype=bool)
    if holder is not None:
        g_h, free_h = holder
        clear = checker.grippers_clear(T_conf, grasp.width, g_h.T_object_grasp @ free_h,
                                       g_h.width)
    return StepCheck(approach & pads & clear, approach, pads, clear, free)


def first_step(checker: RobustChecker, grasp: Grasp, inv_errors: np.ndarray, width_open: float
               ) -> StepCheck:
    """Grasp 1 checked against the placement samples (``(N, 4, 4)`` ``inv(T_err)``)."""
    return step_check(checker, grasp, propagate(inv_errors, np.eye(4), grasp.T_object_grasp),
                      width_open)


def next_step(checker: RobustChecker, holding: Grasp, free_holding: np.ndarray, grasp: Grasp,
              width_open: float) -> StepCheck:
    """A handover grasp checked against the samples left by the holding grasp's conformance."""
    delta = propagate(free_holding, holding.T_object_grasp, grasp.T_object_grasp)
    return step_check(checker, grasp, delta, width_open, holder=(holding, free_holding))


def _chain_passes(checker: RobustChecker, belief: PlacementBelief, grasps: list[Grasp],
                  widths: list[float], scale: float) -> int:
    """How many leading steps pass every sample of ``belief`` at ``scale``."""
    check = first_step(checker, grasps[0], kernels.inverse(belief.errors(scale)), widths[0])
    for k in range(len(grasps)):
        if k > 0:
            check = next_step(checker, grasps[k - 1], check.free, grasps[k], widths[k])
        if not check.ok.all():
            return k
    return len(grasps)


def certify(checker: RobustChecker, belief: PlacementBelief, grasps: list[Grasp],
            widths: list[float], *, max_scale: float = 16.0, iterations: int = 7
            ) -> tuple[float, ...]:
    """Per step, the largest belief scale at which every sample passes it and the steps before.

    Bisection on ``[0, max_scale]`` (assumes a step that passes at a scale passes at smaller
    ones, which holds for the check's monotone geometry up to the sample resolution).

    Returns:
        One scale per step; ``max_scale`` means "at least"; ``inf`` for an exact belief.
    """
    if belief.is_exact:
        return tuple(math.inf for _ in grasps)
    out = []
    lo = 0.0
    for k in range(1, len(grasps) + 1):
        if _chain_passes(checker, belief, grasps, widths, max_scale) >= k:
            out.append(max_scale)
            continue
        a, b = 0.0, max_scale if not out else out[-1]
        for _ in range(iterations):
            mid = 0.5 * (a + b)
            if _chain_passes(checker, belief, grasps, widths, mid) >= k:
                a = mid
            else:
                b = mid
        lo = a
        out.append(lo)
    return tuple(out)
