"""The two-arm cell of the paper's platform: base placements, table, collision checking (coal).

World frame (paper, section VI): origin at the back of the robot on the central plane between the
arms, ``x`` toward the front (the monitor), ``y`` toward the first arm (arm ``"a"``), ``z`` up. Here
the "ground" of the paper is the table top the arms stand on (``z = table_top_z``).

Default layout: two upright UR3e at ``(0.10, ±0.28, 0)`` m (bases 0.56 m apart), base yawed by pi so
that the zero configuration stretches toward +x (the front). The handover region is the box in front
of and between them, around ``(0.38, 0, 0.30)`` m, where both arms reach the object from many sides;
objects are picked from the table in front of arm ``"a"``, around ``(0.35, 0.25, 0)`` m.

Collision model: per arm the link capsules of :mod:`planning.robot_description`, the gripper boxes
of :class:`planning.gripper.HandE` at the current opening; the object as a coal BVH of its triangles
plus an inside test of the gripper box centres (a BVH checks surfaces, so a gripper buried in the
object would read free; the link capsules are thicker than any object the Hand-E can grasp, so they
cannot hide inside one); the table as a box. Checked: arm–arm (everything of one arm against
everything of the other), self collision of link pairs three or more bodies apart (closer pairs
touch by construction), robot–table (except base and shoulder, which stand on it), robot–object
(except the fingers of the arm holding the object: their pad contact is the point), and the object
against the table unless it rests there.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import coal
import numpy as np
import trimesh

from estimator import kernels, se3
from planning.errors import ConfigError
from planning.gripper import HandE
from planning.robot_description import LINK_BODIES, UR3E, URParameters, link_capsules
from planning.ur_kinematics import URKinematics, dh_link_frames

__all__ = ["ArmState", "DualArmCell", "ObjectCollider", "yaw_pose"]

_HAND = LINK_BODIES.index("hand")
_WRIST_3 = LINK_BODIES.index("wrist_3_link")  # the last link: rigid with the hand
_FINGER_LEFT, _FINGER_RIGHT = 8, 9  # body slots after the eight link bodies


def yaw_pose(x: float, y: float, z: float, yaw: float) -> np.ndarray:
    """``(4, 4)`` pose with translation ``(x, y, z)`` m and a rotation ``yaw`` rad about z."""
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = (x, y, z)
    return T


@dataclass(frozen=True)
class ArmState:
    """One arm's configuration for a collision query.

    Attributes:
        q: ``(6,)`` joint angles, rad.
        width: Finger opening (distance between the pads), m.
    """

    q: np.ndarray
    width: float


@dataclass(frozen=True)
class _Geom:
    body: int  # slot in the per-arm body array (8 links, then the two fingers)
    shape: coal.CollisionGeometry
    T_body_geom: np.ndarray
    radius: float  # bounding sphere radius about the geometry origin, m


def _capsule_geom(body: int, radius: float, p0: np.ndarray, p1: np.ndarray) -> _Geom:
    axis = p1 - p0
    length = float(np.linalg.norm(axis))
    z = axis / length
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = 0.5 * (p0 + p1)
    return _Geom(body, coal.Capsule(radius, length), T, 0.5 * length + radius)


def _box_geom(body: int, half: np.ndarray, T: np.ndarray) -> _Geom:
    return _Geom(body, coal.Box(*(2.0 * half)), T, float(np.linalg.norm(half)))


@dataclass(frozen=True, eq=False)
class DualArmCell:
    """Two UR3e arms with Hand-E grippers on one frame, a table, and their collision model.

    Attributes:
        gripper: The gripper of both arms.
        params: Arm DH parameters.
        T_world_base: Arm name (``"a"``, ``"b"``) to ``(4, 4)`` base pose in the world, m.
        q_home: Arm name to ``(6,)`` parked configuration, rad: hand pointing down at about
            ``(0.18, ±0.42, 0.32)`` m, elbow above the base, out of the handover region.
        table_top_z: Height of the table top in the world, m.
        table_half_extents: ``(3,)`` half sizes of the table box, m (top face at
            ``table_top_z``, centred on ``table_center_xy``).
        table_center_xy: ``(2,)`` table centre in the world, m.
        handover_center: ``(3,)`` centre of the handover region in the world, m.
        pick_center: ``(3,)`` nominal table position of the object, world, m.
        finger_margin: How much the finger boxes are shrunk, m, so that a pad resting on a
            face reads free; negative grows them (a planning clearance).
        inflation: How much ``gripper`` was grown for planning (:meth:`HandE.inflated`), m.
            Two grown grippers of the two arms may then overlap by that much: each carries the
            whole clearance against the object, the table and the other arm's links, so
            between the two grippers the clearance is counted once, not twice.
    """

    gripper: HandE = field(default_factory=HandE)
    params: URParameters = UR3E
    T_world_base: dict[str, np.ndarray] = field(
        default_factory=lambda: {
            "a": yaw_pose(0.10, 0.28, 0.0, np.pi),
            "b": yaw_pose(0.10, -0.28, 0.0, np.pi),
        }
    )
    q_home: dict[str, np.ndarray] = field(
        default_factory=lambda: {
            "a": np.array([0.103, -1.973, 0.912, -0.509, -1.571, -1.468]),
            "b": np.array([3.039, -1.169, -0.912, -2.632, 1.571, -1.674]),
        }
    )
    table_top_z: float = 0.0
    table_half_extents: tuple[float, float, float] = (0.6, 0.9, 0.02)
    table_center_xy: tuple[float, float] = (0.4, 0.0)
    handover_center: tuple[float, float, float] = (0.38, 0.0, 0.30)
    pick_center: tuple[float, float, float] = (0.35, 0.25, 0.0)
    finger_margin: float = 1e-3
    inflation: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.inflation) and self.inflation >= 0):
            raise ConfigError(f"inflation must be >= 0 m, got {self.inflation!r}")
        kin = URKinematics(gripper=self.gripper, params=self.params)
        geoms = [
            _capsule_geom(LINK_BODIES.index(c.body), c.radius, np.array(c.p_from),
                          np.array(c.p_to))
            for c in link_capsules(self.params)
        ]
        boxes = {b.name: b for b in self.gripper.boxes(0.0)}
        T_fg = self.gripper.T_flange_grasp
        geoms.append(_box_geom(_HAND, boxes["body"].half_extents,
                               T_fg @ boxes["body"].T_grasp_box))
        # Fingers are shrunk by finger_margin so a pad resting on a face reads free.
        for slot, name in ((_FINGER_LEFT, "finger_left"), (_FINGER_RIGHT, "finger_right")):
            half = boxes[name].half_extents - self.finger_margin
            geoms.append(_box_geom(slot, half, np.eye(4)))
        table = coal.Box(*(2.0 * np.asarray(self.table_half_extents)))
        T_table = np.eye(4)
        T_table[:3, 3] = (*self.table_center_xy, self.table_top_z - self.table_half_extents[2])
        group = np.array([min(g.body, _HAND) for g in geoms])
        self_pairs = np.array([
            (i, j) for i in range(len(geoms)) for j in range(i + 1, len(geoms))
            if abs(group[i] - group[j]) >= 3
        ]).T
        object.__setattr__(self, "_kin", kin)
        object.__setattr__(self, "_geoms", geoms)
        object.__setattr__(self, "_pose_cache", {})
        object.__setattr__(self, "_gripper_cache", {})
        object.__setattr__(self, "_gripper_shapes",
                           [g.shape for g in geoms if g.body >= _WRIST_3])
        object.__setattr__(self, "_gripper_grown",
                           [g.body >= _HAND for g in geoms if g.body >= _WRIST_3])
        object.__setattr__(self, "_geom_body", np.array([g.body for g in geoms]))
        object.__setattr__(self, "_geom_T", np.stack([g.T_body_geom for g in geoms]))
        object.__setattr__(self, "_geom_radius", np.array([g.radius for g in geoms]))
        object.__setattr__(self, "_self_pairs", (self_pairs[0], self_pairs[1]))
        object.__setattr__(self, "_table_checked", np.array([g.body > 1 for g in geoms]))
        # Hand and fingers: the grown part of a grown gripper (the wrist link is not grown).
        object.__setattr__(self, "_grown", np.array([g.body >= _HAND for g in geoms]))
        object.__setattr__(self, "_table", (table, _transform(T_table)))
        object.__setattr__(self, "_T_base_world",
                           {k: se3.inverse(v) for k, v in self.T_world_base.items()})
        object.__setattr__(self, "_finger_T", {
            name: boxes[name].T_grasp_box for name in ("finger_left", "finger_right")
        })

    @property
    def arms(self) -> tuple[str, ...]:
        """Arm names, first arm first."""
        return tuple(self.T_world_base)

    @property
    def kinematics(self) -> URKinematics:
        """The per-arm kinematics (base frame) shared by both arms."""
        return self._kin

    def fk_grasp(self, arm: str, q: np.ndarray) -> np.ndarray:
        """``(..., 4, 4)`` grasp-frame poses in the world for ``(..., 6)`` angles of ``arm``."""
        return self.T_world_base[arm] @ self._kin.fk_grasp(q)

    def ik_grasp(self, arm: str, T_world_grasp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Analytic IK of world jaw poses ``(N, 4, 4)`` for ``arm``: ``(N, 8, 6)``, ``(N, 8)``."""
        return self._kin.ik_grasp(self._T_base_world[arm] @ np.asarray(T_world_grasp))

    def body_poses(self, arm: str, state: ArmState) -> np.ndarray:
        """``(10, 4, 4)`` world poses of the link bodies, then the left and right finger."""
        return self._body_poses(arm, np.asarray(state.q, dtype=float), state.width)

    def _body_poses(self, arm: str, q: np.ndarray, width: float) -> np.ndarray:
        """``(..., 10, 4, 4)`` body poses (as :meth:`body_poses`) for ``(..., 6)`` angles."""
        frames = self.T_world_base[arm] @ dh_link_frames(q, self.params)
        T_hand_grasp = self.gripper.T_flange_grasp
        fingers = []
        for name, sign in (("finger_left", -1.0), ("finger_right", 1.0)):
            T = T_hand_grasp @ self._finger_T[name]
            T = T.copy()
            T[1, 3] += sign * 0.5 * width
            fingers.append(frames[..., _HAND, :, :] @ T)
        return np.concatenate([frames, np.stack(fingers, axis=-3)], axis=-3)

    def _arm_geoms(self, arm: str, state: ArmState) -> tuple[np.ndarray, np.ndarray]:
        # A search queries the same few configurations against many others: memoise them.
        key = (arm, np.asarray(state.q, dtype=float).tobytes(), float(state.width))
        cache = self._pose_cache
        if key not in cache:
            if len(cache) >= 4096:
                cache.clear()
            bodies = self.body_poses(arm, state)
            cache[key] = bodies[self._geom_body] @ self._geom_T
        return cache[key], self._geom_radius

    def collision(
        self,
        states: dict[str, ArmState],
        *,
        T_world_object: np.ndarray | None = None,
        object_collider: ObjectCollider | None = None,
        holder: str | None = None,
        object_on_table: bool = False,
        check_self: bool = True,
        check_table: bool = True,
    ) -> str | None:
        """The first collision in a scene, or ``None`` when it is free.

        Args:
            states: Arm name to :class:`ArmState` for the arms present (one or both).
            T_world_object: ``(4, 4)`` object pose, m, or ``None`` for no object.
            object_collider: The object's collision model (required with ``T_world_object``).
            holder: The arm whose fingers hold the object (their contact is allowed), or None.
            object_on_table: The object rests on the table (object–table contact allowed).
            check_self: Check each arm's self collision.
            check_table: Check the arms against the table.

        Returns:
            ``None``, or a label ``"self:<arm>"``, ``"table:<arm>"``, ``"object:<arm>"``,
            ``"arms"`` or ``"object:table"`` naming what collides.
        """
        (req, req_grown), res = self._requests(), coal.CollisionResult()
        geoms = self._geoms
        placed = {arm: self._arm_geoms(arm, st) for arm, st in states.items()}
        tf_cache: dict[tuple[str, int], coal.Transform3s] = {}

        def tf(arm: str, i: int) -> coal.Transform3s:
            key = (arm, i)
            if key not in tf_cache:
                tf_cache[key] = _transform(placed[arm][0][i])
            return tf_cache[key]

        def hit(g1: coal.CollisionGeometry, T1: coal.Transform3s,
                g2: coal.CollisionGeometry, T2: coal.Transform3s,
                request: coal.CollisionRequest = req) -> bool:
            res.clear()
            return coal.collide(g1, T1, g2, T2, request, res) > 0

        table, T_table = self._table
        si, sj = self._self_pairs
        grown = self._grown
        for arm, (Ts, radii) in placed.items():
            p = Ts[:, :3, 3]
            if check_self:
                d2 = np.sum((p[si] - p[sj]) ** 2, axis=1)
                for k in np.nonzero(d2 <= (radii[si] + radii[sj]) ** 2)[0]:
                    i, j = si[k], sj[k]
                    if hit(geoms[i].shape, tf(arm, i), geoms[j].shape, tf(arm, j)):
                        return f"self:{arm}"
            if not check_table:
                continue
            low = (p[:, 2] - radii <= self.table_top_z) & self._table_checked
            for i in np.nonzero(low)[0]:
                if hit(geoms[i].shape, tf(arm, i), table, T_table):
                    return f"table:{arm}"
        arms = list(placed)
        if len(arms) == 2:
            (Ta, ra), (Tb, rb) = placed[arms[0]], placed[arms[1]]
            diff = Ta[:, None, :3, 3] - Tb[None, :, :3, 3]
            d2 = np.sum(diff**2, axis=-1)
            for i, j in zip(*np.nonzero(d2 <= (ra[:, None] + rb[None, :]) ** 2), strict=True):
                if hit(geoms[i].shape, tf(arms[0], i), geoms[j].shape, tf(arms[1], j),
                       req_grown if grown[i] and grown[j] else req):
                    return "arms"
        if T_world_object is None:
            return None
        if object_collider is None:
            raise ConfigError("object_collider is required with T_world_object")
        T_obj = _transform(T_world_object)
        center = T_world_object[:3, :3] @ object_collider.center + T_world_object[:3, 3]
        if not object_on_table and (center[2] - object_collider.radius <= self.table_top_z
                                    and hit(object_collider.bvh, T_obj, table, T_table)):
            return "object:table"
        T_object_world = se3.inverse(T_world_object)
        for arm, (Ts, radii) in placed.items():
            d2 = np.sum((Ts[:, :3, 3] - center) ** 2, axis=1)
            near = d2 <= (radii + object_collider.radius) ** 2
            inside_candidates = []
            for i in np.nonzero(near)[0]:
                g = geoms[i]
                if g.body in (_FINGER_LEFT, _FINGER_RIGHT) and arm == holder:
                    continue
                if hit(g.shape, tf(arm, i), object_collider.bvh, T_obj):
                    return f"object:{arm}"
                if g.body >= _HAND:
                    inside_candidates.append(Ts[i, :3, 3])
            if inside_candidates:
                pts = np.asarray(inside_candidates)
                p_object = (T_object_world[:3, :3] @ pts.T).T + T_object_world[:3, 3]
                if object_collider.contains(p_object).any():
                    return f"object:{arm}"
        return None

    def grippers_collide(self, T_grasp_1: np.ndarray, width_1: float, T_grasp_2: np.ndarray,
                         width_2: float | np.ndarray) -> bool | np.ndarray:
        """Whether two grippers collide, each placed by its jaw pose in one common frame.

        The gripper is the part of an arm rigid with its jaw frame at a given opening: the last
        wrist link, the hand and the fingers. Its geometry is the one :meth:`collision` checks,
        so two grippers that collide here make :meth:`collision` report ``"arms"`` for every
        pair of configurations that put the jaws at these poses: a configuration-free test that
        a planner can run before any IK.

        Args:
            T_grasp_1: ``(4, 4)`` first jaw pose, any frame (the same for all), m.
            width_1: First gripper's opening, m.
            T_grasp_2: ``(4, 4)`` second jaw pose, same frame, m; or ``(N, 4, 4)`` poses of N
                second grippers, each tested against the first.
            width_2: Second gripper's opening, m; ``(N,)`` with ``(N, 4, 4)`` poses.

        Returns:
            ``bool``, or ``(N,)`` bool for ``N`` second grippers.
        """
        T_grasp_2 = np.asarray(T_grasp_2, dtype=float)
        single = T_grasp_2.ndim == 2
        T2s = T_grasp_2[None] if single else T_grasp_2
        widths = np.broadcast_to(np.asarray(width_2, dtype=float), (len(T2s),))
        G1, r = self._gripper_geoms(width_1)
        T1 = np.asarray(T_grasp_1, dtype=float) @ G1  # (G, 4, 4)
        T2 = T2s[:, None] @ np.stack([self._gripper_geoms(w)[0] for w in widths])  # (N, G, 4, 4)
        d2 = np.sum((T1[None, :, None, :3, 3] - T2[:, None, :, :3, 3]) ** 2, axis=-1)
        near = d2 <= (r[:, None] + r[None, :]) ** 2  # bounding spheres, (N, G, G)
        out = np.zeros(len(T2s), dtype=bool)
        (req, req_grown), res = self._requests(), coal.CollisionResult()
        shapes, grown = self._gripper_shapes, self._gripper_grown
        for n, i, j in zip(*np.nonzero(near), strict=True):
            if out[n]:
                continue
            res.clear()
            out[n] = coal.collide(shapes[i], _transform(T1[i]), shapes[j], _transform(T2[n, j]),
                                  req_grown if grown[i] and grown[j] else req, res) > 0
        return bool(out[0]) if single else out

    def _requests(self) -> tuple[coal.CollisionRequest, coal.CollisionRequest]:
        """Coal requests: any pair, and two grown gripper parts (``inflation`` of overlap)."""
        req, req_grown = coal.CollisionRequest(), coal.CollisionRequest()
        if self.inflation > 0:
            req_grown.security_margin = -self.inflation
        return req, req_grown

    def _gripper_geoms(self, width: float) -> tuple[np.ndarray, np.ndarray]:
        """``(G, 4, 4)`` poses in the jaw frame of the gripper geometries, and their radii."""
        key = float(width)
        cache = self._gripper_cache
        if key not in cache:
            if len(cache) >= 256:
                cache.clear()
            bodies = self._body_poses(self.arms[0], np.zeros(6), key)
            T_grasp_world = se3.inverse(bodies[_HAND] @ self.gripper.T_flange_grasp)
            rigid = self._geom_body >= _WRIST_3
            cache[key] = (T_grasp_world @ bodies[self._geom_body[rigid]] @ self._geom_T[rigid],
                          self._geom_radius[rigid])
        return cache[key]

    def path_collision(
        self,
        arm: str,
        qs: np.ndarray,
        width: float,
        other: tuple[str, ArmState],
        *,
        T_world_objects: np.ndarray | None = None,
        object_collider: ObjectCollider | None = None,
        holder: str | None = None,
        object_on_table: bool = False,
    ) -> tuple[int, str] | None:
        """The first colliding sample of one arm's path, in the order given, and its label.

        At each sample ``k`` the same checks, in the same order and with the same label, as
        :meth:`collision` of ``{arm: ArmState(qs[k], width), other[0]: other[1]}`` with the
        object at ``T_world_objects[k]``. What numpy can do for all samples at once is done
        once (forward kinematics, geometry poses, the bounding-sphere tests, the object's
        inside test), so that only the near pairs of a sample reach coal: a motion check costs
        a fraction of one :meth:`collision` call per sample.

        Args:
            arm: The moving arm.
            qs: ``(K, 6)`` its joint angles at the samples, in the order to check them, rad.
            width: Its finger opening, m.
            other: The standing arm's name and state.
            T_world_objects: ``(K, 4, 4)`` or ``(4, 4)`` object pose(s), m; ``None``: no object.
            object_collider: The object's collision model (required with an object).
            holder: The arm whose fingers hold the object (their contact is allowed), or None.
            object_on_table: The object rests on the table (object–table contact allowed).

        Returns:
            ``(k, label)`` of the first colliding sample in ``qs`` order, or ``None``.
        """
        qs = np.asarray(qs, dtype=float)
        K = len(qs)
        geoms, radii = self._geoms, self._geom_radius
        table, T_table = self._table
        si, sj = self._self_pairs
        Ta = self._body_poses(arm, qs, width)[:, self._geom_body] @ self._geom_T  # (K, G, 4, 4)
        pa = Ta[..., :3, 3]
        self_near = (np.sum((pa[:, si] - pa[:, sj]) ** 2, axis=-1)
                     <= (radii[si] + radii[sj]) ** 2)
        low = (pa[..., 2] - radii <= self.table_top_z) & self._table_checked
        other_arm, other_state = other
        Tb, _ = self._arm_geoms(other_arm, other_state)
        pb = Tb[:, :3, 3]
        arms_near = (np.sum((pa[:, :, None] - pb[None, None]) ** 2, axis=-1)
                     <= (radii[:, None] + radii[None, :]) ** 2)
        objects = None
        if T_world_objects is not None:
            if object_collider is None:
                raise ConfigError("object_collider is required with T_world_objects")
            objects = self._path_object_tests(
                np.broadcast_to(np.asarray(T_world_objects, dtype=float), (K, 4, 4)),
                object_collider, ((arm, pa), (other_arm, np.broadcast_to(pb, pa.shape))),
                holder, object_on_table)
        (req, req_grown), res = self._requests(), coal.CollisionResult()
        grown = self._grown

        def hit(g1: coal.CollisionGeometry, T1: coal.Transform3s,
                g2: coal.CollisionGeometry, T2: coal.Transform3s,
                request: coal.CollisionRequest = req) -> bool:
            res.clear()
            return coal.collide(g1, T1, g2, T2, request, res) > 0

        tf_b: dict[int, coal.Transform3s] = {}

        def tf_other(i: int) -> coal.Transform3s:
            if i not in tf_b:
                tf_b[i] = _transform(Tb[i])
            return tf_b[i]

        # Candidate indices per sample, found for all samples at once.
        self_pairs, low_geoms = _per_sample(self_near), _per_sample(low)
        arm_pairs = _per_sample(arms_near.reshape(K, -1))
        n_other = len(pb)
        if objects is not None:
            near_geoms = (_per_sample(objects.near[0]), _per_sample(objects.near[1]))
        # The standing arm's own checks do not change along the path: run them once, when the
        # first sample gets that far (as collision() would at that sample).
        other_checked, other_static = False, None
        for k in range(K):
            tf_a: dict[int, coal.Transform3s] = {}

            def tf_moving(i: int, k: int = k, tf_a: dict = tf_a) -> coal.Transform3s:
                if i not in tf_a:
                    tf_a[i] = _transform(Ta[k, i])
                return tf_a[i]

            for pair in self_pairs[k]:
                i, j = si[pair], sj[pair]
                if hit(geoms[i].shape, tf_moving(i), geoms[j].shape, tf_moving(j)):
                    return k, f"self:{arm}"
            for i in low_geoms[k]:
                if hit(geoms[i].shape, tf_moving(i), table, T_table):
                    return k, f"table:{arm}"
            if not other_checked:
                other_checked, other_static = True, self.collision({other_arm: other_state})
            if other_static is not None:
                return k, other_static
            for ij in arm_pairs[k]:
                i, j = divmod(ij, n_other)
                if hit(geoms[i].shape, tf_moving(i), geoms[j].shape, tf_other(j),
                       req_grown if grown[i] and grown[j] else req):
                    return k, "arms"
            if objects is None:
                continue
            T_obj = _transform(objects.T[k])
            if objects.low[k] and hit(object_collider.bvh, T_obj, table, T_table):
                return k, "object:table"
            for a, near, inside, tf in ((arm, near_geoms[0][k], objects.inside[0][k], tf_moving),
                                        (other_arm, near_geoms[1][k], objects.inside[1][k],
                                         tf_other)):
                for i in near:
                    if hit(geoms[i].shape, tf(i), object_collider.bvh, T_obj):
                        return k, f"object:{a}"
                if inside:
                    return k, f"object:{a}"
        return None

    def _path_object_tests(
        self, T_objs: np.ndarray, collider: ObjectCollider,
        arms: tuple[tuple[str, np.ndarray], ...], holder: str | None, on_table: bool,
    ) -> _PathObjectTests:
        """The object's per-sample sphere tests and inside test, for :meth:`path_collision`."""
        center = np.einsum("kij,j->ki", T_objs[:, :3, :3], collider.center) + T_objs[:, :3, 3]
        radii = self._geom_radius
        fingers = np.isin(self._geom_body, (_FINGER_LEFT, _FINGER_RIGHT))
        T_obj_world = kernels.inverse(T_objs)
        near, inside = [], []
        for a, p in arms:
            d2 = np.sum((p - center[:, None]) ** 2, axis=-1)
            n = (d2 <= (radii + collider.radius) ** 2) & ~(fingers & (a == holder))
            near.append(n)
            # Hand and finger box centres, near the object, inside it: a buried gripper.
            cand = n & (self._geom_body >= _HAND)
            ks, gs = np.nonzero(cand)
            hits = np.zeros(cand.shape, dtype=bool)
            if len(ks):
                pts = (np.einsum("kij,kj->ki", T_obj_world[ks, :3, :3], p[ks, gs])
                       + T_obj_world[ks, :3, 3])
                hits[ks, gs] = collider.contains(pts)
            inside.append(hits.any(axis=1))
        low = (center[:, 2] - collider.radius <= self.table_top_z) & (not on_table)
        return _PathObjectTests(T_objs, low, tuple(near), tuple(inside))


def _per_sample(mask: np.ndarray) -> list[list[int]]:
    """``(K, M) bool`` to, per row, its true column indices in increasing order."""
    ks, idx = np.nonzero(mask)
    bounds = np.searchsorted(ks, np.arange(len(mask) + 1))
    idx = idx.tolist()
    return [idx[bounds[k]:bounds[k + 1]] for k in range(len(mask))]


@dataclass(frozen=True)
class _PathObjectTests:
    """Per sample of a path: object poses, near-table flags, near geometries, inside flags."""

    T: np.ndarray
    low: np.ndarray
    near: tuple[np.ndarray, ...]
    inside: tuple[np.ndarray, ...]


@dataclass(frozen=True, eq=False)
class ObjectCollider:
    """An object's collision model: a coal BVH of its triangles and an inside test.

    Attributes:
        mesh: The watertight object mesh, metres, object frame.
        bvh: coal ``BVHModelOBBRSS`` of the mesh triangles.
        center: ``(3,)`` bounding-sphere centre, object frame, m.
        radius: Bounding-sphere radius, m.
    """

    mesh: trimesh.Trimesh
    bvh: coal.BVHModelOBBRSS
    center: np.ndarray
    radius: float

    @classmethod
    def from_mesh(cls, mesh: trimesh.Trimesh) -> ObjectCollider:
        """Build the BVH and bounding sphere of ``mesh`` (metres, object frame)."""
        bvh = coal.BVHModelOBBRSS()
        bvh.beginModel(len(mesh.faces), len(mesh.vertices))
        bvh.addVertices(np.asarray(mesh.vertices, dtype=float))
        bvh.addTriangles(np.asarray(mesh.faces, dtype=np.int64))
        bvh.endModel()
        center = np.asarray(mesh.bounds, dtype=float).mean(axis=0)
        radius = float(np.linalg.norm(mesh.vertices - center, axis=1).max())
        return cls(mesh, bvh, center, radius)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """``(N,) bool``: which ``(N, 3)`` object-frame points (m) lie inside the object."""
        return np.asarray(self.mesh.contains(np.asarray(points, dtype=float)), dtype=bool)


def _transform(T: np.ndarray) -> coal.Transform3s:
    return coal.Transform3s(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]))
