"""Handover regrasp search (paper, Fig. 3): three grasps of a triplet on two arms.

Grasp 1 (arm ``"a"``) picks the object from the table, grasp 2 (arm ``"b"``) takes it from
``"a"`` at a handover pose, grasp 3 (``"a"`` again) takes it back at a handover pose. With
``n_grasps=4`` (calibration sequences, a-b-a-b) arm ``"b"`` then takes it once more, at grasp
3's pose or another, with a grasp of grasp 1's group (``_Search._handover_4``). The search
is depth first over triplets (and the orders of their groups), grasps within each group,
candidate handover object poses and IK branches, for a plan whose every configuration and
every joint-space motion between them is collision free: the first one found, or with a belief
the most probable within ``HandoverConfig.improve_expansions`` more expansions. Single-arm results
for a (arm, grasp, handover pose) node are cached, so a node that failed once is skipped.

Every configuration is exact analytic IK: ``cell.fk_grasp(arm, q_grasp) == T_world_object @
T_object_grasp`` to rounding.

The configuration, the plan and the error (:class:`~planning.plan.HandoverConfig`,
:class:`~planning.plan.RegraspPlan`, ...) are defined in :mod:`planning.plan` and re-exported
here.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from estimator import kernels, se3
from planning.dual_arm import ArmState, DualArmCell, ObjectCollider
from planning.errors import ConfigError, NoHandoverPlanError, UncertifiedPlanError
from planning.plan import GraspStep, HandoverConfig, Motion, RegraspPlan
from planning.types import Grasp, Triplet
from planning.uncertainty import RobustChecker, StepCheck, certify, first_step, next_step
from planning.ur_kinematics import closest_equivalent

__all__ = [
    "GraspStep",
    "HandoverConfig",
    "Motion",
    "NoHandoverPlanError",
    "RegraspPlan",
    "UncertifiedPlanError",
    "check_motion",
    "handover_poses",
    "plan_handover",
]

_log = logging.getLogger(__name__)


def handover_poses(
    mesh: trimesh.Trimesh, cell: DualArmCell, *, offsets: Sequence[Sequence[float]] | None = None
) -> np.ndarray:
    """Candidate handover object poses: the 24 axis-aligned orientations at a few positions.

    The object's bounding-box centre is put at ``cell.handover_center + offset``.

    Args:
        mesh: Object mesh, metres, object frame.
        cell: The cell (for the handover centre).
        offsets: ``(K, 3)`` world offsets, m; default the centre, 5 cm higher and 5 cm back.

    Returns:
        ``(K * 24, 4, 4)`` world object poses, position-major.
    """
    if offsets is None:
        offsets = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.05), (-0.05, 0.0, 0.0))
    center = np.asarray(mesh.bounds, dtype=float).mean(axis=0)
    rotations = Rotation.create_group("O").as_matrix()
    out = []
    for off in offsets:
        p = np.asarray(cell.handover_center) + np.asarray(off, dtype=float)
        for R in rotations:
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = p - R @ center
            out.append(T)
    return np.array(out)


def check_motion(
    cell: DualArmCell, collider: ObjectCollider, motion: Motion, *, max_joint_step: float = 0.15
) -> str | None:
    """Collision check of a motion at samples no more than ``max_joint_step`` apart.

    Samples are visited coarse to fine (endpoints, midpoint, quarter points, ...): a
    colliding motion is usually rejected after a few samples instead of after all those before
    its first collision, and a free one costs the same.

    Returns:
        ``None`` when every sample (endpoints included) is free, else the collision label of
        :meth:`DualArmCell.collision` at the first colliding sample in that order.
    """
    n = max(1, int(np.ceil(np.max(np.abs(motion.q_to - motion.q_from)) / max_joint_step)))
    s = (_coarse_to_fine(n) / n)[:, None]
    qs = (1.0 - s) * motion.q_from + s * motion.q_to
    T_obj = motion.T_world_object
    if motion.carrying is not None:
        T_obj = cell.fk_grasp(motion.arm, qs) @ se3.inverse(motion.carrying.T_object_grasp)
    holder = motion.arm if motion.carrying is not None else (
        motion.other if motion.other_holds is not None else None)
    hit = cell.path_collision(
        motion.arm, qs, motion.width, (motion.other, ArmState(motion.q_other, motion.width_other)),
        T_world_objects=T_obj, object_collider=collider, holder=holder,
        object_on_table=motion.on_table,
    )
    return None if hit is None else hit[1]


def _coarse_to_fine(n: int) -> np.ndarray:
    """The indices ``0..n``, each once: both ends, then halving strides."""
    order, seen, step = [], set(), n
    while True:
        for i in range(0, n + 1, step):
            if i not in seen:
                seen.add(i)
                order.append(i)
        if step == 1:
            break
        step = max(1, step // 2)
    if n not in seen:
        order.append(n)
    return np.array(order, dtype=float)


def _offset_z(T: np.ndarray, dz: float) -> np.ndarray:
    """Poses ``T @ Tz(dz)``: moved by ``dz`` along their own z, ``(..., 4, 4)``."""
    out = np.array(T, dtype=float, copy=True)
    out[..., :3, 3] += dz * out[..., :3, 2]
    return out


#: Receiving grasps sampled by :meth:`_Search.clear_fraction` to order the first grasps.
CLEAR_SAMPLE = 16


@dataclass
class _Node:
    """Single-arm feasible branch at one object pose: grasp and backed-off configurations."""

    q_grasp: np.ndarray
    q_back: np.ndarray


class _PoseNodes:
    """Lazily evaluated single-arm feasible branches of one (arm, grasp) at each object pose."""

    def __init__(self, search: _Search, arm: str, g: Grasp, T_obj: np.ndarray,
                 on_table: bool) -> None:
        self.search, self.arm, self.T_obj, self.on_table = search, arm, T_obj, on_table
        T_grasp = T_obj @ g.T_object_grasp
        T_back = _offset_z(T_grasp, -search.cfg.approach_distance)
        q, valid = search.cell.ik_grasp(arm, np.concatenate([T_grasp, T_back]))
        P = len(T_obj)
        self.q_g, self.q_b, self.valid = q[:P], q[P:], valid[:P] & valid[P:]
        self.width = search.width_open(g, pick=on_table)
        self._done: dict[int, list[_Node]] = {}

    def __len__(self) -> int:
        return len(self.T_obj)

    def __getitem__(self, p: int) -> list[_Node]:
        if p in self._done:
            return self._done[p]
        s, arm = self.search, self.arm
        params = s.cell.params
        feasible, any_ik = [], False
        for b in np.nonzero(self.valid[p])[0]:
            qg = closest_equivalent(self.q_g[p, b], s.home[arm], params)
            qb = closest_equivalent(self.q_b[p, b], qg, params)
            if np.max(np.abs(qb - qg)) > s.cfg.max_branch_jump:
                continue
            any_ik = True
            if all(
                s.cell.collision(
                    {arm: ArmState(qq, self.width)}, T_world_object=self.T_obj[p],
                    object_collider=s.collider, object_on_table=self.on_table,
                ) is None
                for qq in (qg, qb)
            ):
                feasible.append(_Node(qg, qb))
        if not any_ik:
            s.fails["ik"] += 1
        elif not feasible:
            s.fails["collision"] += 1
        self._done[p] = feasible
        return feasible


class _Search:
    def __init__(self, cell: DualArmCell, collider: ObjectCollider, T_table: np.ndarray,
                 cfg: HandoverConfig, poses: np.ndarray, rng: np.random.Generator,
                 checker: RobustChecker | None = None, p_min: float = 0.0) -> None:
        self.cell, self.collider, self.cfg, self.rng = cell, collider, cfg, rng
        self.checker, self.p_min = checker, p_min
        self._robust: dict[tuple[int, ...], tuple[StepCheck, float]] = {}
        if checker is not None and cfg.belief is not None:
            self.inv_errors = kernels.inverse(cfg.belief.errors() if not cfg.belief.is_exact
                                                else np.eye(4)[None])
        self.T_table = T_table
        self.T_lift = T_table.copy()
        self.T_lift[2, 3] += cfg.lift_height
        self.poses = poses
        self.fails: Counter[str] = Counter()
        self.max_expansions = cfg.max_expansions
        self.subtree_end = cfg.max_expansions
        self.expansions = 0
        self._cache: dict[tuple[str, int, str], _PoseNodes] = {}
        self._clear: dict[tuple[int, int], bool] = {}
        self._frames: dict[int, tuple[Sequence[Grasp], np.ndarray, np.ndarray]] = {}
        self.arm_a, self.arm_b = cell.arms[:2]
        self.home = cell.q_home
        self.home_width = cell.gripper.stroke
        # Unit direction from each arm's shoulder to the handover centre: a hand whose approach
        # points along it reaches the object from its own side, clear of the other hand.
        self.reach_dir = {}
        for arm in cell.arms:
            shoulder = cell.T_world_base[arm] @ np.array([0.0, 0.0, cell.params.d[0], 1.0])
            d = np.asarray(cell.handover_center) - shoulder[:3]
            self.reach_dir[arm] = d / np.linalg.norm(d)
        self.size = float(np.linalg.norm(np.ptp(collider.mesh.vertices, axis=0)))

    def order_poses(self, arm: str, g: Grasp, first: int | None = None) -> list[int]:
        """Handover pose indices, best aligned approach of ``arm`` with ``g`` first."""
        approach = self.poses[:, :3, :3] @ g.T_object_grasp[:3, 2]
        order = list(np.argsort(-(approach @ self.reach_dir[arm]), kind="stable"))
        if first is not None:
            order.remove(first)
            order.insert(0, first)
        return [int(h) for h in order]

    def order_grasps(self, arm: str, grasps: Sequence[Grasp], T_obj: np.ndarray,
                     other: Grasp) -> list[Grasp]:
        """Grasps with the approach of ``arm`` best aligned and far from ``other`` first."""
        key = id(grasps)
        if key not in self._frames:  # the list is kept with its arrays, so the id stays its own
            T = np.array([g.T_object_grasp for g in grasps])
            self._frames[key] = (grasps, T[:, :3, 2], T[:, :3, 3])
        _, approach, centre = self._frames[key]
        score = (approach @ (T_obj[:3, :3].T @ self.reach_dir[arm])
                 + 2.0 * np.linalg.norm(centre - other.T_object_grasp[:3, 3], axis=1) / self.size)
        return [grasps[i] for i in np.argsort(-score, kind="stable")]

    def robust(self, chain: Sequence[Grasp]) -> tuple[StepCheck | None, float]:
        """The last grasp of ``chain`` checked against its step's belief, and its probability.

        The belief of step ``k`` is the placement belief propagated through the conformance of
        grasps ``1..k-1`` (only the samples that passed them). Memoised per chain.
        Without a belief: ``(None, 1.0)``.
        """
        if self.checker is None:
            return None, 1.0
        key = tuple(id(g) for g in chain)
        if key not in self._robust:
            if len(chain) == 1:
                check = first_step(self.checker, chain[0], self.inv_errors,
                                    self.width_open(chain[0], pick=True))
                n_prior = len(self.inv_errors)
            else:
                prev, _ = self.robust(chain[:-1])
                free = prev.free[prev.ok]
                n_prior = len(free)
                check = next_step(self.checker, chain[-2], free, chain[-1],
                                   self.width_open(chain[-1]))
            p = float(check.ok.sum()) / n_prior if n_prior else 0.0
            self._robust[key] = (check, p)
        return self._robust[key]

    def chain_probability(self, chain: Sequence[Grasp]) -> float:
        return float(np.prod([self.robust(chain[: k + 1])[1] for k in range(len(chain))]))

    def by_probability(self, chain: Sequence[Grasp], candidates: Sequence[Grasp],
                       tie_break: Callable[[Grasp], float] | None = None) -> Iterator[Grasp]:
        """``candidates`` (in heuristic order) re-sorted by the probability of their chain.

        Most probable first within consecutive windows of ``cfg.robust_window`` candidates
        (stable, so ties keep the heuristic order, or are ordered by ``tie_break``, larger
        first): the checks run only for the candidates the search reaches. Candidates below
        the requested probability are dropped.
        """
        w = self.cfg.robust_window
        if self.checker is None and tie_break is None:
            yield from candidates
            return
        for start in range(0, len(candidates), w):
            window = candidates[start:start + w]
            p = np.array([self.chain_probability([*chain, g]) for g in window])
            second = np.zeros(len(window)) if tie_break is None else np.array(
                [tie_break(g) for g in window])
            for i in np.lexsort((-second, -p)):
                if p[i] >= self.p_min - 1e-12:
                    yield window[i]

    def clear_fraction(self, held: Grasp, receivers: Sequence[Grasp]) -> float:
        """Fraction of a sample of ``receivers`` whose gripper clears the holder's at ``held``.

        A first grasp that leaves the receiving gripper little room fails at every handover
        pose (its subtree runs to the budget); this puts the roomy ones first. The sample is
        the first :data:`CLEAR_SAMPLE` receivers (their shuffled order), memoised per pair.
        """
        sample = receivers[:CLEAR_SAMPLE]
        return len(self.clear_of(held, held.width, sample, count=False)) / max(len(sample), 1)

    def clear_of(self, held: Grasp, held_width: float, candidates: Sequence[Grasp], *,
                 count: bool = True) -> list[Grasp]:
        """The ``candidates`` whose open gripper clears the gripper holding ``held``.

        The two grippers' relative pose is fixed by the grasps alone, so a candidate whose
        gripper hits the holder's collides (``"arms"``) at every handover pose and IK branch:
        it is dropped before any IK, robust check or expansion (counted under ``"arms"``
        unless ``count`` is false). The test is memoised per pair.
        """
        if not self.cfg.prune:
            return list(candidates)
        new = [g for g in candidates if (id(held), id(g)) not in self._clear]
        if new:
            hit = self.cell.grippers_collide(
                held.T_object_grasp, held_width, np.array([g.T_object_grasp for g in new]),
                np.array([self.width_open(g) for g in new]))
            self._clear.update(((id(held), id(g)), not h) for g, h in zip(new, hit, strict=True))
        out = [g for g in candidates if self._clear[(id(held), id(g))]]
        if count:
            self.fails["arms"] += len(candidates) - len(out)
        return out

    def width_open(self, g: Grasp, *, pick: bool = False) -> float:
        """Approach opening of ``g``: grasp 1 (``pick``) with the pick clearance per side."""
        c = self.cfg.finger_clearance
        if pick and self.cfg.pick_clearance is not None:
            c = self.cfg.pick_clearance
        return min(self.cell.gripper.stroke, g.width + 2.0 * c)

    def _tick(self) -> None:
        self.expansions += 1
        if self.expansions > self.max_expansions:
            raise _BudgetExhaustedError
        if self.expansions > self.subtree_end:
            raise _SubtreeExhaustedError

    def nodes(self, arm: str, g: Grasp, where: str) -> _PoseNodes:
        """Per object pose, the single-arm feasible branches of ``arm`` with grasp ``g``.

        ``where`` is ``"table"`` (one pose: the table pose; back-off = approach) or
        ``"handover"`` (all candidate poses). IK runs once for all poses; the collision checks
        of a pose run on first access and are cached, so a failing node is evaluated once.
        """
        key = (arm, id(g), where)
        if key not in self._cache:
            T_obj = self.T_table[None] if where == "table" else self.poses
            self._cache[key] = _PoseNodes(self, arm, g, T_obj, where == "table")
        return self._cache[key]

    def motion_ok(self, m: Motion) -> bool:
        if check_motion(self.cell, self.collider, m, max_joint_step=self.cfg.max_joint_step):
            self.fails["motion"] += 1
            return False
        return True

    def motions_ok(self, motions: Sequence[Motion]) -> bool:
        """Every motion collision free; the shortest checked first.

        A plan needs all of them, so the order changes only the cost: a short grasp or release
        motion that collides is found before the long approach from home is sampled.
        """
        lengths = [float(np.max(np.abs(m.q_to - m.q_from))) for m in motions]
        return all(self.motion_ok(motions[i]) for i in np.argsort(lengths, kind="stable"))

    def state_ok(self, states: dict[str, ArmState]) -> bool:
        # Each arm passed its self, table and object checks at this object pose in nodes(),
        # so only the arms against each other remain.
        if self.cell.collision(states, check_self=False, check_table=False) is not None:
            self.fails["arms"] += 1
            return False
        return True

    def run(self, grasps: Sequence[Sequence[Grasp]]) -> tuple[list[GraspStep], list[Motion]] | None:
        down = np.array([0.0, 0.0, -1.0])
        top_first = np.argsort(
            [-(self.T_table[:3, :3] @ g.T_object_grasp[:3, 2]) @ down for g in grasps[0]],
            kind="stable",
        )
        firsts = [grasps[0][i] for i in top_first]
        room = (lambda g: self.clear_fraction(g, grasps[1])) if self.cfg.prune else None
        for g1 in self.by_probability([], firsts, room):
            self.subtree_end = self.expansions + self.cfg.subtree_budget
            try:
                found = self._first(grasps, g1)
            except _SubtreeExhaustedError:
                self.fails["subtree"] += 1
                continue
            finally:
                self.subtree_end = self.max_expansions
            if found is not None:
                return found
        return None

    def _first(self, grasps, g1):
        A, B = self.arm_a, self.arm_b
        w1 = self.width_open(g1, pick=True)
        for n1 in self.nodes(A, g1, "table")[0]:
            self._tick()
            lifts = self.cell.ik_grasp(A, (self.T_lift @ g1.T_object_grasp)[None])
            q_lift = _same_branch(lifts, n1.q_grasp, self.cfg.max_branch_jump, self.cell)
            if q_lift is None:
                self.fails["ik"] += 1
                continue
            motions1 = [
                Motion("a: approach 1", A, self.home[A], n1.q_back, w1, None, B, self.home[B],
                       self.home_width, None, self.T_table, True),
                Motion("a: grasp 1", A, n1.q_back, n1.q_grasp, w1, None, B, self.home[B],
                       self.home_width, None, self.T_table, True),
                Motion("a: lift", A, n1.q_grasp, q_lift, g1.width, g1, B, self.home[B],
                       self.home_width, None, self.T_table, True),
            ]
            if not self.motions_ok(motions1):
                continue
            step1 = GraspStep(A, g1, 0, self.T_table, w1, n1.q_back, n1.q_grasp, q_lift)
            found = self._handover_2(grasps, step1, motions1)
            if found is not None:
                return found
        return None

    def _handover_2(self, grasps, step1, motions):
        A, B = self.arm_a, self.arm_b
        g1 = step1.grasp
        if not self.clear_of(g1, g1.width, grasps[1]):
            return None  # every second grasp's gripper hits the first's, at any pose
        for h2 in self.order_poses(A, g1):
            for hold in self.nodes(A, g1, "handover")[h2]:
                self._tick()
                q_hold = closest_equivalent(hold.q_grasp, step1.q_retreat, self.cell.params)
                q_rel = closest_equivalent(hold.q_back, q_hold, self.cell.params)
                carry = Motion("a: carry to handover 2", A, step1.q_retreat, q_hold, g1.width, g1,
                               B, self.home[B], self.home_width, None, self.T_lift)
                # With pruning, as in _handover_3: the carry, a long motion, is checked only once
                # some second grasp fits at this hold; most holds have none.
                carry_ok = None
                if not self.cfg.prune:
                    if not self.motion_ok(carry):
                        continue
                    carry_ok = True
                T2 = self.poses[h2]
                cands = self.clear_of(g1, g1.width, self.order_grasps(B, grasps[1], T2, g1))
                for g2 in self.by_probability([g1], cands):
                    w2 = self.width_open(g2)
                    for n2 in self.nodes(B, g2, "handover")[h2]:
                        self._tick()
                        if not (self.state_ok({A: ArmState(q_hold, g1.width),
                                               B: ArmState(n2.q_grasp, w2)})
                                and self.state_ok({A: ArmState(q_hold, g1.width),
                                                   B: ArmState(n2.q_back, w2)})):
                            continue
                        if carry_ok is None:
                            carry_ok = self.motion_ok(carry)
                        if not carry_ok:
                            break
                        m2 = [
                            Motion("b: approach 2", B, self.home[B], n2.q_back, w2, None, A,
                                   q_hold, g1.width, g1, T2),
                            Motion("b: grasp 2", B, n2.q_back, n2.q_grasp, w2, None, A, q_hold,
                                   g1.width, g1, T2),
                            Motion("a: release 2", A, q_hold, q_rel, self.width_open(g1), None,
                                   B, n2.q_grasp, g2.width, g2, T2),
                        ]
                        if not self.motions_ok(m2):
                            continue
                        step2 = GraspStep(B, g2, 1, T2, w2, n2.q_back, n2.q_grasp, n2.q_grasp,
                                          A, q_hold, q_rel)
                        found = self._handover_3(grasps, step1, step2, h2, [*motions, carry, *m2])
                        if found is not None:
                            return found
                    if carry_ok is False:
                        break
        return None

    def _handover_3(self, grasps, step1, step2, h2, motions):
        A, B = self.arm_a, self.arm_b
        g2, q_rel2 = step2.grasp, step2.q_holder_retreat
        # Arm a stands at its release-2 opening (the executor's) while b carries.
        w1 = self.width_open(step1.grasp)
        for h3 in self.order_poses(B, g2, first=h2):
            if h3 == h2:
                # B keeps the object where it took it; its back-off there is its approach.
                holds = [_Node(step2.q_grasp, step2.q_approach)]
            else:
                holds = self.nodes(B, g2, "handover")[h3]
            T3 = self.poses[h3]
            for hold in holds:
                self._tick()
                q_hold = closest_equivalent(hold.q_grasp, step2.q_grasp, self.cell.params)
                q_rel = closest_equivalent(hold.q_back, q_hold, self.cell.params)
                carry = Motion("b: carry to handover 3", B, step2.q_grasp, q_hold, g2.width, g2,
                               A, q_rel2, w1, None, step2.T_world_object)
                # The carry is checked only once some third grasp fits at this hold: most
                # holds have none, and a long carry motion is the costliest check.
                carry_ok = True if h3 == h2 else None
                cands = self.clear_of(g2, g2.width, self.order_grasps(A, grasps[2], T3, g2))
                for g3 in self.by_probability([step1.grasp, g2], cands):
                    w3 = self.width_open(g3)
                    for n3 in self.nodes(A, g3, "handover")[h3]:
                        self._tick()
                        q_app = closest_equivalent(n3.q_back, q_rel2, self.cell.params)
                        q_g3 = closest_equivalent(n3.q_grasp, q_app, self.cell.params)
                        if not (self.state_ok({B: ArmState(q_hold, g2.width),
                                               A: ArmState(q_g3, w3)})
                                and self.state_ok({B: ArmState(q_hold, g2.width),
                                                   A: ArmState(q_app, w3)})):
                            continue
                        if carry_ok is None:
                            carry_ok = self.motion_ok(carry)
                        if not carry_ok:
                            break
                        m3 = [
                            Motion("a: approach 3", A, q_rel2, q_app, w3, None, B, q_hold,
                                   g2.width, g2, T3),
                            Motion("a: grasp 3", A, q_app, q_g3, w3, None, B, q_hold, g2.width,
                                   g2, T3),
                            Motion("b: release 3", B, q_hold, q_rel, self.width_open(g2), None,
                                   A, q_g3, g3.width, g3, T3),
                        ]
                        if not self.motions_ok(m3):
                            continue
                        step3 = GraspStep(A, g3, 2, T3, w3, q_app, q_g3, q_g3, B, q_hold, q_rel)
                        prefix = [carry] if h3 != h2 else []
                        steps, done = [step1, step2, step3], [*motions, *prefix, *m3]
                        if self.cfg.n_grasps == 3:
                            return steps, done
                        found = self._handover_4(grasps, steps, h3, done)
                        if found is not None:
                            return found
                    if carry_ok is False:
                        break
        return None


    def _handover_4(self, grasps, steps, h3, motions):
        """Grasp 4 (``HandoverConfig.n_grasps=4``): arm b takes the object back from arm a.

        With a grasp of grasp 1's group: a fourth jaw axis parallel to one that arm a measured
        makes the jaw-axis offsets redundant, and the redundant equation compares an offset
        read by arm a with one read by arm b, so it sees arm b's base translation along that
        axis (in the world, at grasp 4). A grasp of arm b's own group would compare arm b with
        itself; one of grasp 3's group closes on the faces arm a holds (measured: arm a lost
        the object in 4 of 4 such MuJoCo episodes). At grasp 3's pose first (arm a holds
        still); with ``fourth_jaw_axis`` the (pose, grasp) pairs whose jaw axis is most
        parallel to it come first, and arm a carries the object to a pose other than grasp 3's.
        """
        A, B = self.arm_a, self.arm_b
        step3 = steps[2]
        g3, q_rel3 = step3.grasp, step3.q_holder_retreat
        chain = [s.grasp for s in steps]
        pairs = []
        poses = self.order_poses(A, g3, first=h3)
        if self.cfg.fourth_jaw_axis is None:
            poses = [h3]
        for h4 in poses:
            pairs += [(h4, 0, g) for g in self.order_grasps(B, grasps[0], self.poses[h4], g3)]
        if self.cfg.fourth_jaw_axis is not None:
            d = np.asarray(self.cfg.fourth_jaw_axis, dtype=float)
            d = d / np.linalg.norm(d)
            align = [abs(float((self.poses[h][:3, :3] @ g.T_object_grasp[:3, 1]) @ d))
                     for h, _, g in pairs]
            # Rounded, so that equally aligned pairs keep the heuristic order (h3 first).
            pairs = [pairs[i] for i in np.argsort(-np.round(align, 3), kind="stable")]
        w3_open = self.width_open(g3)
        for h4, group, g4 in pairs:
            if self.checker is not None and self.chain_probability([*chain, g4]) < self.p_min:
                continue
            T4 = self.poses[h4]
            if h4 == h3:
                holds = [_Node(step3.q_grasp, step3.q_approach)]
            else:
                holds = self.nodes(A, g3, "handover")[h4]
            w4 = self.width_open(g4)
            for hold in holds:
                self._tick()
                q_hold = closest_equivalent(hold.q_grasp, step3.q_grasp, self.cell.params)
                q_rel = closest_equivalent(hold.q_back, q_hold, self.cell.params)
                held = ArmState(q_hold, g3.width)
                prefix = []
                if h4 != h3:
                    carry = Motion("a: carry to handover 4", A, step3.q_grasp, q_hold, g3.width,
                                   g3, B, q_rel3, steps[1].width_open, None,
                                   step3.T_world_object)
                    prefix = [carry]
                for n4 in self.nodes(B, g4, "handover")[h4]:
                    self._tick()
                    q_app = closest_equivalent(n4.q_back, q_rel3, self.cell.params)
                    q_g4 = closest_equivalent(n4.q_grasp, q_app, self.cell.params)
                    if not (self.state_ok({A: held, B: ArmState(q_g4, w4)})
                            and self.state_ok({A: held, B: ArmState(q_app, w4)})):
                        continue
                    m4 = [
                        *prefix,
                        Motion("b: approach 4", B, q_rel3, q_app, w4, None, A, q_hold,
                               g3.width, g3, T4),
                        Motion("b: grasp 4", B, q_app, q_g4, w4, None, A, q_hold, g3.width,
                               g3, T4),
                        Motion("a: release 4", A, q_hold, q_rel, w3_open, None, B, q_g4,
                               g4.width, g4, T4),
                    ]
                    if not self.motions_ok(m4):
                        continue
                    step4 = GraspStep(B, g4, group, T4, w4, q_app, q_g4, q_g4, A, q_hold, q_rel)
                    return [*steps, step4], [*motions, *m4]
        self.fails["fourth"] += 1
        return None


class _BudgetExhaustedError(Exception):
    pass


class _SubtreeExhaustedError(Exception):
    pass


def _same_branch(ik: tuple[np.ndarray, np.ndarray], q_ref: np.ndarray, max_jump: float,
                 cell: DualArmCell) -> np.ndarray | None:
    """The IK solution of one pose nearest ``q_ref`` if within ``max_jump`` rad per joint."""
    q, valid = ik[0][0], ik[1][0]
    best, best_jump = None, max_jump
    for b in np.nonzero(valid)[0]:
        cand = closest_equivalent(q[b], q_ref, cell.params)
        jump = float(np.max(np.abs(cand - q_ref)))
        if jump <= best_jump:
            best, best_jump = cand, jump
    return best


def plan_handover(
    triplets: Sequence[Triplet],
    object_mesh: trimesh.Trimesh,
    T_world_object_table: np.ndarray,
    cell: DualArmCell,
    rng: np.random.Generator,
    **config: object,
) -> RegraspPlan:
    """Search a feasible three-grasp (or four-grasp) handover plan over ranked triplets.

    Args:
        triplets: Ranked triplets (best first), e.g. from ``planning.rank_triplets``.
        object_mesh: Object mesh, metres, object frame (the frame of the grasps).
        T_world_object_table: ``(4, 4)`` the object's resting pose on the table, m.
        cell: The two-arm cell; its first arm picks, the second receives.
        rng: Shuffles the grasps within each group (the search order, not the result's
            validity).
        **config: Fields of :class:`HandoverConfig`.

    Returns:
        The first feasible :class:`RegraspPlan`; with a ``belief``, the most probable one found
        within ``improve_expansions`` further expansions.

    Raises:
        ConfigError: On a bad configuration value or an empty triplet list.
        NoHandoverPlanError: When no plan is feasible, with failure counts per stage.
    """
    cfg = HandoverConfig(**config)  # type: ignore[arg-type]
    gripper = cell.gripper
    if cfg.clearance > 0:
        # Plan with a grown gripper and fingers that must not touch: the configurations are
        # those of the real gripper (same pads and TCP), with the margin everywhere, once
        # between the two grippers.
        cell = dataclasses.replace(cell, gripper=cell.gripper.inflated(cfg.clearance),
                                   finger_margin=-cfg.clearance, inflation=cfg.clearance)
    if len(triplets) == 0:
        raise ConfigError("plan_handover needs at least one triplet, got none")
    T_table = np.asarray(T_world_object_table, dtype=float)
    if T_table.shape != (4, 4):
        raise ConfigError(f"T_world_object_table must be (4, 4), got shape {T_table.shape}")
    poses = (np.asarray(cfg.handover_poses, dtype=float) if cfg.handover_poses is not None
             else handover_poses(object_mesh, cell))
    collider = ObjectCollider.from_mesh(object_mesh)
    checker = None
    if cfg.belief is not None:
        # The robust checks are about physical contact: the real gripper, not the inflated one.
        checker = RobustChecker(object_mesh, gripper, approach_distance=cfg.approach_distance,
                                min_contact_fraction=cfg.min_contact_fraction,
                                approach_margin=cfg.approach_margin,
                                seat_margin=cfg.seat_margin, seat_tolerance=cfg.seat_tolerance)
    # The grasp order within each group is drawn once, so a second pass searches the same tree.
    shuffles = [[[g.grasps[i] for i in rng.permutation(len(g.grasps))] for g in t.groups]
                for t in triplets]
    t0 = time.perf_counter()
    search = _Search(cell, collider, T_table, cfg, poses, rng, checker,
                     cfg.min_success_probability)
    plan, exhausted = _search_triplets(search, triplets, shuffles, cfg, T_table, cell, t0)
    if plan is None and checker is not None and cfg.min_success_probability > 0:
        best_search = _Search(cell, collider, T_table, cfg, poses, rng, checker, 0.0)
        best, _ = _search_triplets(best_search, triplets, shuffles, cfg, T_table, cell, t0)
        if best is not None:
            best = _improved(best, best_search, triplets, shuffles, cfg, T_table, cell, t0)
            best = _certified(best, best_search, checker, cfg)
            raise UncertifiedPlanError(
                f"no handover plan reaches success probability "
                f"{cfg.min_success_probability:.3f} under {cfg.belief}; the best found has "
                f"{best.success_probability:.3f} (per step "
                f"{np.round(best.step_probabilities, 3).tolist()}, certified to scales "
                f"{np.round(best.certificate, 3).tolist()})", best,
                cfg.min_success_probability)
    if plan is not None:
        if checker is not None:
            plan = _improved(plan, search, triplets, shuffles, cfg, T_table, cell, t0)
            plan = _certified(plan, search, checker, cfg)
        _log.info("handover plan found after %d expansions, %.3f s", plan.expansions,
                  plan.planning_time)
        return plan
    stages = ("ik", "collision", "arms", "motion", "subtree") + (
        ("fourth",) if cfg.n_grasps == 4 else ())
    counts = {k: search.fails.get(k, 0) for k in stages}
    detail = ", ".join(f"{k}={v}" for k, v in counts.items())
    why = f"search budget of {cfg.max_expansions} expansions exhausted" if exhausted else (
        f"all {len(triplets)} triplets tried")
    if checker is not None and cfg.min_success_probability > 0:
        why += f", none with success probability >= {cfg.min_success_probability}"
    raise NoHandoverPlanError(f"no feasible handover plan ({why}); failed nodes: {detail}",
                              counts)


def _search_triplets(search: _Search, triplets: Sequence[Triplet], shuffles, cfg: HandoverConfig,
                     T_table: np.ndarray, cell: DualArmCell, t0: float
                     ) -> tuple[RegraspPlan | None, bool]:
    """The first plan over the triplets and group orders, and whether the budget ran out."""
    orders = list(itertools.permutations(range(3))) if cfg.permute_groups else [(0, 1, 2)]
    try:
        for triplet, shuffled in zip(triplets, shuffles, strict=True):
            for order in orders:
                found = search.run([shuffled[i] for i in order])
                if found is None:
                    continue
                steps, motions = found
                probs = None
                if search.checker is not None:
                    chain = [s.grasp for s in steps]
                    probs = tuple(search.robust(chain[: k + 1])[1] for k in range(len(chain)))
                steps = [_with_group(s, order[s.group_index]) for s in steps]
                return RegraspPlan(tuple(steps), tuple(motions), triplet, tuple(order), T_table,
                                   {k: v.copy() for k, v in cell.q_home.items()},
                                   search.expansions, time.perf_counter() - t0,
                                   dict(search.fails), probs), False
    except _BudgetExhaustedError:
        return None, True
    return None, False


def _improved(plan: RegraspPlan, search: _Search, triplets: Sequence[Triplet], shuffles,
              cfg: HandoverConfig, T_table: np.ndarray, cell: DualArmCell, t0: float
              ) -> RegraspPlan:
    """The most probable plan within ``cfg.improve_expansions`` more expansions.

    Branch and bound on the same tree: each pass asks for a strictly higher probability than
    the best so far, so the search drops every partial chain at or below it. The caches of
    ``search`` (IK nodes, robust checks, gripper pairs) carry over between passes; motion
    checks do not, so a pass re-checks the motions of the prefixes it visits again, and the
    failure counts of the result are summed over the passes. The budget bounds expansions, not
    the robust checks of the first grasps each pass scores, so the time is not strictly bounded.
    A strictly more probable plan wins whatever its triplet's rank: probability first, then eq.
    (1) / information (which only orders ties).
    """
    best = plan
    p_min = search.p_min
    search.max_expansions = search.expansions + cfg.improve_expansions
    try:
        while cfg.improve_expansions > 0 and best.success_probability < 1.0 - 1e-12:
            search.p_min = best.success_probability + 1e-9
            found, _ = _search_triplets(search, triplets, shuffles, cfg, T_table, cell, t0)
            if found is None:
                break
            best = found
    finally:
        search.p_min, search.max_expansions = p_min, cfg.max_expansions
    return dataclasses.replace(best, expansions=search.expansions,
                               planning_time=time.perf_counter() - t0,
                               failures=dict(search.fails))


def _certified(plan: RegraspPlan, search: _Search, checker: RobustChecker,
               cfg: HandoverConfig) -> RegraspPlan:
    grasps = [s.grasp for s in plan.steps]
    widths = [search.width_open(g, pick=k == 0) for k, g in enumerate(grasps)]
    cert = certify(checker, cfg.belief, grasps, widths)
    return dataclasses.replace(plan, certificate=cert, belief=cfg.belief,
                               planning_time=plan.planning_time)


def _with_group(step: GraspStep, group_index: int) -> GraspStep:
    return GraspStep(step.arm, step.grasp, group_index, step.T_world_object, step.width_open,
                     step.q_approach, step.q_grasp, step.q_retreat, step.holder, step.q_holder,
                     step.q_holder_retreat)
