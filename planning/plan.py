"""The handover planner's vocabulary: its configuration, the plan it returns, its failure.

:func:`planning.handover.plan_handover` takes the fields of :class:`HandoverConfig`, returns a
:class:`RegraspPlan` (three :class:`GraspStep` and the :class:`Motion` sequence between them) and
raises :class:`NoHandoverPlanError` when no plan is feasible. These are plain value objects: the
executors (``sim.mujoco.episode``) and the visualisation (``planning.plan_visual``) depend on them
without depending on the search.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planning.errors import ConfigError
from planning.types import Grasp, Triplet
from planning.uncertainty import PlacementBelief, check_contact_options

__all__ = ["GraspStep", "HandoverConfig", "Motion", "RegraspPlan"]


@dataclass(frozen=True)
class HandoverConfig:
    """Keyword configuration of :func:`planning.handover.plan_handover`.

    Attributes:
        approach_distance: Back-off of approach and retreat along the jaw's ``-z``, m.
        lift_height: Lift of the object off the table after grasp 1, m (world ``+z``).
        finger_clearance: Extra opening per side beyond the grasp width while approaching, m.
        pick_clearance: The same for grasp 1 (the pick from the table, where the placement
            error is largest), m; ``None``: ``finger_clearance``. The opening is capped by the
            stroke.
        max_joint_step: Largest joint change between collision-checked motion samples, rad.
        max_branch_jump: Largest joint change between a grasp and its approach on one IK
            branch, rad (larger means the branch flipped near a singularity).
        permute_groups: Also try the other five execution orders of each triplet's groups.
        handover_poses: ``(P, 4, 4)`` candidate object poses in the world for the handovers, m;
            ``None`` uses :func:`planning.handover.handover_poses` around the cell's handover
            centre.
        max_expansions: Budget of search nodes before giving up (for the first plan; the
            improving search of ``improve_expansions`` comes on top, and a search that fails
            ``min_success_probability`` runs once more without it, with its own budget).
        clearance: Margin by which the gripper (body and fingers) must clear the object and
            the other arm on every planned configuration, m. 0 plans with the cell's own
            collision model, whose fingers are shrunk by ``cell.finger_margin`` so a resting
            pad reads free: paths may then pass the object at any positive distance, which a
            real object a few mm off its planned pose will not tolerate (measured in
            simulation: an approach 0.7 mm from the diamond L knocked it out of the other
            hand). Use with a small ``max_joint_step`` (e.g. 0.01 rad, ~4 mm of fingertip
            travel at the UR3e's reach), or the checks miss thin corners between samples.
        belief: The placement belief the plan must tolerate
            (:class:`planning.uncertainty.PlacementBelief`); ``None`` plans for the nominal pose
            only (no robust checks, no probabilities).
        min_success_probability: Plans whose success probability under ``belief`` is below
            this are not returned: :class:`UncertifiedPlanError` carries the best one instead.
        approach_margin: Clearance, m, by which the open fingers must pass the object on each
            approach under every belief sample that counts as a success
            (:class:`planning.uncertainty.RobustChecker`). 0 accepts a sample whose finger
            grazes the object; measured on the diamond L at 5 mm / 5 deg (seed 100002), the
            model cleared a receiving finger by 0.26 mm, the executed jaw was 0.4 mm off its
            plan, and the finger knocked the part out of the holding hand.
        seat_margin: Growth, m, of each closed finger along its pad plane for the seat test of
            the robust check (:meth:`planning.uncertainty.RobustChecker.pads_seated`): a belief
            sample counts as a success only if its conformed fingers, so grown, do not touch
            the object, i.e. nothing of it stands out of a planned face into a pad. ``None``:
            no seat test. Measured on the diamond L at 5 mm / 5 deg (seeds 500019, 500027,
            500036, 500046), grasp 3 by the inner corner kept 60 % of each pad on its face for
            every sample, but a pad corner reached past the concave edge onto the adjacent
            facet, which stands 21 deg out of the face, and the episodes ended ``OFF_FACE``;
            with 1 mm that grasp's probability was 0.04-0.54 and the planner took others.
        seat_tolerance: How far, m, the object may stand out of a planned face into a closed
            finger in the seat test (the fingers stand this far off their faces, so a flat
            face in the pad plane does not read as touching).
        min_contact_fraction: Fraction of each conformed pad's footprint that must stay on its
            planned facet for a belief sample to count as a success.
        subtree_budget: Expansions allowed below one first grasp; a hopeless subtree is left
            for the next candidate instead of eating the whole ``max_expansions``.
        robust_window: The search orders candidates by success probability within windows of
            this many (in the heuristic order), so only reached candidates are checked.
        prune: Prune with the configuration-free gripper pair test
            (:meth:`planning.dual_arm.DualArmCell.grippers_collide`), check the carry to
            handover 2 lazily and order first grasps by the room they leave the receiving
            gripper (planner docs). The planning time is bounded much better (L bar at
            5 mm / 5 deg, 50 seeds: slowest plan 3.2 s against 51 s, the same MuJoCo success),
            but the plans differ: on the 40 x 30 x 20 mm box it finds plans whose receiving
            jaw is horizontal at handover 2, and those fail in MuJoCo (seeds 3000-3019: 8 of
            20 succeed, against 20 of 20; docs/planner.md). Off by default.
        improve_expansions: With a belief, after the first plan, search on for plans of
            higher success probability for at most this many further expansions (each found
            plan raises the bar; the search prunes every partial chain below it, since a
            chain's probability only falls as steps are added) and return the most probable.
            0: the first plan, whose probability is only the best within each
            ``robust_window``. Deterministic (a budget of expansions, not of time). Measured
            on the l_bar at 5 mm / 5 deg (50 seeds, 32 belief samples): mean plan probability
            0.878 with 0, 0.908 with 3000 (lowest 0.69 and 0.91); median planning time 0.27 s
            and 1.66 s (docs/robustness.md).
        n_grasps: Grasps in the plan: 3 (the paper's sequence a-b-a) or 4 (a-b-a-b: after
            grasp 3, arm ``b`` takes the object back from arm ``a`` (at grasp 3's object pose
            unless ``fourth_jaw_axis`` asks for another), with a grasp of grasp 1's group;
            the fourth jaw axis makes the
            three jaw-axis offsets redundant, so a base translation of arm ``b`` becomes
            observable, docs/planner.md).
        fourth_jaw_axis: ``(3,)`` world direction (either sign) that the fourth grasp's jaw
            axis should be parallel to: the direction of arm ``b``'s base translation the
            sequence is to inform. The search then tries the (object pose, grasp) pairs of the
            fourth grasp most aligned first, the object carried there by arm ``a`` if it is not
            grasp 3's pose. ``None``: grasp 3's pose first, the grasps in heuristic order. Only
            with ``n_grasps=4``.
    """

    approach_distance: float = 0.06
    lift_height: float = 0.10
    finger_clearance: float = 0.006
    pick_clearance: float | None = None
    max_joint_step: float = 0.15
    max_branch_jump: float = 0.8
    permute_groups: bool = True
    handover_poses: np.ndarray | None = None
    max_expansions: int = 20000
    clearance: float = 0.0
    belief: PlacementBelief | None = None
    min_success_probability: float = 0.0
    min_contact_fraction: float = 0.6
    approach_margin: float = 1e-3
    seat_margin: float | None = 1e-3
    seat_tolerance: float = 2e-5
    subtree_budget: int = 400
    robust_window: int = 16
    prune: bool = False
    improve_expansions: int = 3000
    n_grasps: int = 3
    fourth_jaw_axis: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if (isinstance(self.n_grasps, bool) or not isinstance(self.n_grasps, int | np.integer)
                or self.n_grasps not in (3, 4)):
            raise ConfigError(f"HandoverConfig.n_grasps must be 3 or 4, got {self.n_grasps!r}")
        if self.fourth_jaw_axis is not None:
            if self.n_grasps != 4:
                raise ConfigError(f"HandoverConfig.fourth_jaw_axis={self.fourth_jaw_axis!r} "
                                  f"needs n_grasps=4, got n_grasps={self.n_grasps!r}")
            try:
                d = np.asarray(self.fourth_jaw_axis, dtype=float)
            except (TypeError, ValueError):
                d = np.zeros(0)
            if d.shape != (3,) or not np.all(np.isfinite(d)) or not np.linalg.norm(d) > 0:
                raise ConfigError(f"HandoverConfig.fourth_jaw_axis must be a non-zero finite "
                                  f"3-vector, got {self.fourth_jaw_axis!r}")
        for name in ("approach_distance", "lift_height", "max_joint_step", "max_branch_jump"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"HandoverConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if self.pick_clearance is not None and not self.pick_clearance >= 0:
            raise ConfigError(f"pick_clearance must be >= 0, got {self.pick_clearance!r}")
        if self.finger_clearance < 0:
            raise ConfigError(f"finger_clearance must be >= 0, got {self.finger_clearance!r}")
        if not (np.isfinite(self.clearance) and self.clearance >= 0):
            raise ConfigError(f"clearance must be >= 0 m, got {self.clearance!r}")
        if not (0.0 <= self.min_success_probability <= 1.0):
            raise ConfigError(f"min_success_probability must be in [0, 1], got "
                              f"{self.min_success_probability!r}")
        check_contact_options(min_contact_fraction=self.min_contact_fraction,
                              approach_margin=self.approach_margin,
                              seat_margin=self.seat_margin, seat_tolerance=self.seat_tolerance)
        if self.robust_window < 1:
            raise ConfigError(f"robust_window must be >= 1, got {self.robust_window!r}")
        if self.subtree_budget < 1:
            raise ConfigError(f"subtree_budget must be >= 1, got {self.subtree_budget!r}")
        if (isinstance(self.improve_expansions, bool)
                or not isinstance(self.improve_expansions, int | np.integer)
                or self.improve_expansions < 0):
            raise ConfigError(f"improve_expansions must be an int >= 0, got "
                              f"{self.improve_expansions!r}")
        if self.max_expansions < 1:
            raise ConfigError(f"max_expansions must be >= 1, got {self.max_expansions!r}")


@dataclass(frozen=True, eq=False)
class GraspStep:
    """One grasp of the plan and the configurations around it.

    Attributes:
        arm: The arm that closes on the object in this step.
        grasp: The grasp (``T_object_grasp`` in the object frame).
        group_index: Index of the grasp's group in the triplet.
        T_world_object: ``(4, 4)`` object pose assumed while this grasp closes, m.
        width_open: Finger opening while approaching, m.
        q_approach: ``(6,)`` rad, jaw backed off by the approach distance along its ``-z``.
        q_grasp: ``(6,)`` rad, jaw at ``T_world_object @ grasp.T_object_grasp``.
        q_retreat: ``(6,)`` rad, this arm right after closing: step 1 lifts the object off the
            table; in a handover the receiver stays (``q_retreat == q_grasp``).
        holder: The arm holding the object while this one grasps (``None``: the table).
        q_holder: ``(6,)`` rad, the holder's configuration at ``T_world_object``, or ``None``.
        q_holder_retreat: ``(6,)`` rad, the holder after opening, backed off along its jaw
            ``-z``, or ``None``.
    """

    arm: str
    grasp: Grasp
    group_index: int
    T_world_object: np.ndarray
    width_open: float
    q_approach: np.ndarray
    q_grasp: np.ndarray
    q_retreat: np.ndarray
    holder: str | None = None
    q_holder: np.ndarray | None = None
    q_holder_retreat: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class Motion:
    """A straight joint-space motion of one arm while the other stands still.

    Attributes:
        label: What the motion does (``"a: approach 1"``...).
        arm: The moving arm.
        q_from: ``(6,)`` start, rad.
        q_to: ``(6,)`` end, rad.
        width: The moving arm's finger opening, m.
        carrying: The grasp by which the moving arm carries the object, or ``None``.
        other: The standing arm.
        q_other: ``(6,)`` its configuration, rad.
        width_other: Its finger opening, m.
        other_holds: The grasp by which the standing arm holds the object, or ``None``.
        T_world_object: ``(4, 4)`` object pose at the start of the motion, m.
        on_table: The object rests on the table during the motion (contact allowed).
    """

    label: str
    arm: str
    q_from: np.ndarray
    q_to: np.ndarray
    width: float
    carrying: Grasp | None
    other: str
    q_other: np.ndarray
    width_other: float
    other_holds: Grasp | None
    T_world_object: np.ndarray
    on_table: bool = False


@dataclass(frozen=True, eq=False)
class RegraspPlan:
    """A feasible three- or four-grasp handover plan, ready to execute.

    Attributes:
        steps: The grasps in execution order (3, or 4 with ``HandoverConfig.n_grasps=4``).
        motions: Every motion of the plan, in order; finger closing/opening happens between
            motions (an arm's width changes between consecutive motions).
        triplet: The triplet the grasps come from.
        group_order: Execution order of the triplet's groups.
        T_world_object_table: ``(4, 4)`` the object's pose on the table, m.
        q_home: Arm name to its ``(6,)`` start configuration, rad.
        expansions: Search nodes expanded.
        planning_time: Wall-clock search time, s.
        failures: Failed-node counts per stage (see :class:`NoHandoverPlanError`).
        step_probabilities: Per step, its success probability under the belief given that the
            earlier steps succeeded (``None``: planned without a belief).
        certificate: Per step, the largest scale of the belief (1 = the belief itself) at
            which every belief sample passes this step and the earlier ones (``None``: no
            belief).
        belief: The belief the plan was checked against.
        grasp_samples: Surface samples of the antipodal grasp planner whose grasps the plan
            uses, where the caller recorded it (``sim.mujoco.episode_setup.plan_episode``
            does, and plans again with more when the first grasps leave no plan); else
            ``None``.
    """

    steps: tuple[GraspStep, ...]
    motions: tuple[Motion, ...]
    triplet: Triplet
    group_order: tuple[int, int, int]
    T_world_object_table: np.ndarray
    q_home: dict[str, np.ndarray]
    expansions: int = 0
    planning_time: float = 0.0
    failures: dict[str, int] = field(default_factory=dict)
    step_probabilities: tuple[float, ...] | None = None
    certificate: tuple[float, ...] | None = None
    belief: PlacementBelief | None = None
    grasp_samples: int | None = None

    @property
    def success_probability(self) -> float | None:
        """The plan's success probability under its belief (product of the steps'), or None."""
        if self.step_probabilities is None:
            return None
        return float(np.prod(self.step_probabilities))
