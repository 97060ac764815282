"""The value objects of a MuJoCo regrasp episode: its configuration, outcome and records.

:func:`sim.mujoco.episode.run_episode` takes the fields of :class:`EpisodeConfig` and returns an
:class:`EpisodeResult`: the :class:`Outcome`, one :class:`GraspRecord` per completed grasp
(measured and true poses, wrenches), the observations and the estimates. They are defined here,
apart from the simulation loop, so that reports (``sim.studies.table1``, ``sim.mujoco.render``)
can read results without the control code; ``sim.mujoco.episode`` re-exports them.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from estimator import GraspObservation, PoseEstimate
from planning.plan import HandoverConfig, RegraspPlan
from planning.uncertainty import PlacementBelief
from sim.errors import SimConfigError
from sim.mujoco.config_checks import check_typed_fields
from sim.mujoco.contact import ContactSettings

__all__ = ["EpisodeConfig", "EpisodeResult", "GraspRecord", "Outcome"]


class Outcome(enum.Enum):
    """How an episode ended. Only ``SUCCESS`` comes with a full set of estimates.

    ``UNCERTIFIED``: plans exist but none reaches ``min_plan_probability`` under the planner's
    belief; decided before any motion (the best plan is in the result).

    ``OFF_FACE``: a grasp closed to a width other than the planned one (finger encoders), so
    its pads are not flat on the planned faces and its reading would mislead the estimate
    (:mod:`sim.mujoco.episode_checks`). ``SLIPPED`` is also given when the holding hand's pads sense
    the object sliding between two readings.
    """

    SUCCESS = "success"
    PLAN_FAILED = "plan_failed"
    IK_FAILED = "ik_failed"
    NO_CONTACT = "no_contact"
    ADMITTANCE_NOT_CONVERGED = "admittance_not_converged"
    SLIPPED = "slipped"
    DROPPED = "dropped"
    UNCERTIFIED = "uncertified"
    OFF_FACE = "off_face"


@dataclass(frozen=True)
class EpisodeConfig:
    """Keyword configuration of :func:`sim.mujoco.episode.run_episode` (all SI).

    Attributes:
        placement_sigma_position: Std of the object's x and y placement error on the table, m.
        placement_sigma_yaw: Std of its yaw error, rad.
        admittance: Close grasps 2 and 3 under admittance (``False``: position control, for
            comparison).
        stiffness: Admittance stiffness along each TCP axis, N/m.
        stiffness_rotation: Admittance stiffness about each TCP axis, N·m/rad.
        mass: Admittance virtual mass, kg.
        inertia: Admittance virtual rotational inertia, kg·m².
        damping_ratio: Admittance damping ratio in translation.
        damping_ratio_rotation: Admittance damping ratio in rotation.
        wrench_filter_hz: Cut-off of the first-order low-pass on the measured wrench before
            the admittance law, Hz (:class:`sim.mujoco.admittance.WrenchFilter`; 0: unfiltered). The
            recorded ``GraspRecord.wrenches`` are the unfiltered readings.
        grip_force: Finger force limit while closed, N.
        finger_speed: Finger speed, m/s per finger (opening, and closing on the part on the
            table).
        handover_finger_speed: Finger speed while closing on the part the other hand holds,
            m/s per finger. The first pad to touch pushes the held part; at 0.05 m/s the
            ``z_bracket``'s 20 mm flange turned 0.11-0.17 deg in hand b on grasp 3 (seeds 623,
            630, 634, 637, ``SLIPPED``), at 0.025 m/s 0.0003-0.0016 deg (docs/objects.md).
        joint_speed: Peak joint speed of the planned motions, rad/s.
        first_carry_speed: Peak joint speed while arm a carries the object from the table to
            the pose of grasp 2, rad/s. At ``joint_speed`` (1.5 rad/s) the L bar at
            5 mm / 5 deg, held by grasp 1 at the top of its upright arm (the grasp least moved
            by the placement's yaw, so the most probable plans take it), slid out of hand a
            during that carry on 2 of 50 seeds (600030, 600038: ``DROPPED``, the part 0.85 mm
            down the pads in 2 s); at 0.5 rad/s both succeed.
        carry_speed: Peak joint speed while arm b carries the object to the pose of grasp 3,
            rad/s. Slower than ``joint_speed``: hand b's pads hold a part they have just
            conformed to, and with pad friction 0.5 the user's 40 x 30 x 20 mm box slid
            3.3-3.4 mm in them at 1.5 rad/s (docs/objects.md). The creep grows about in
            proportion to the carry's speed, not its duration: on the diamond L at 5 mm / 5 deg
            (seed 400004) the part moved 0.398 mm in hand b at 0.5 rad/s, 0.204 mm at 0.25 and
            0.083 mm at 0.1, whatever the grip force (40 or 80 N), the solver's no-slip
            iterations (2 or 10), ``impratio`` (10 or 100) or the time step (1 or 0.5 ms);
            0.1 rad/s keeps it under the pads' 0.25 mm slide check, as for
            ``fourth_carry_speed``.
        fourth_carry_speed: Peak joint speed while arm a carries the object to the pose of
            grasp 4 (four-grasp calibration sequences), rad/s. A calibration takes that hold as
            rigid. Measured on the L bar (docs/error_model.md, seeds 7800-7809): the object
            moved in hand a about in proportion to the speed, 0.20-1.49 mm at 1.5 rad/s and
            0.09-0.50 mm at 0.5 rad/s.
        straight_approach: Move each jaw onto its grasp and away from it along the straight
            line of its approach axis (the planner's approach check sweeps the fingers along
            that line), as a robot's linear move; ``False``: interpolate those motions in joint
            space as all others, whose jaw path left the line by up to 2.6 mm on the
            ``stepped_block``'s 60 mm approach and made the open finger hit a 40 mm wide face
            (docs/simulation.md, "Straight approaches"). Results before 2026-12-23 were
            measured with ``False``.
        min_motion_time: Shortest duration of a motion, s.
        settle_time: Wait after each motion and gripper action, s.
        close_timeout: Longest a closing may take before the outcome is decided, s.
        converge_time: The closing is at rest when the mean rates (least-squares slopes) of
            the pinned admittance offsets and of the finger opening over the last this many
            seconds are below their limits (:class:`sim.mujoco.admittance.RestWindow`), s.
        converge_speed: "At rest" along the jaw axis: mean offset rate below this, m/s.
        converge_angular_speed: "At rest" in tilt: mean offset rate below this, rad/s.
        finger_rest_speed: "At rest" for the fingers: mean opening rate below this, m/s. A
            part that closes tilted between the pads seats by turning, and the opening shrinks
            at the turn rate times the pad's lever: 5e-5 m/s is a turn of about 0.14 deg/s on a
            21 mm pad, under ``converge_angular_speed`` (docs/simulation.md).
        slip_position: Largest object motion in the holding hand that is not a slip, m.
        slip_rotation: Largest object rotation in the holding hand that is not a slip, rad.
        contact: Solver and contact settings of the scene.
        sigma_translation: Std the observations declare along the jaw axis, m.
        sigma_rotation: Tilt std the observations declare, rad.
        planner_samples: Surface samples of the antipodal grasp planner.
        planner_more_samples: Sample counts to plan again with, in turn, when the grasps of
            ``planner_samples`` leave no handover plan (``more_samples`` of
            :func:`sim.mujoco.episode_setup.plan_episode`; ``()``: no second try).
        planning_clearance: Margin by which the gripper must clear the object on every
            planned motion, m (:func:`sim.mujoco.episode_setup.plan_episode`).
        robust_planning: Check every candidate grasp against the planner's belief and choose the
            most probable plan (``False``: plan for the nominal pose only, as before issue 10).
        prune_search: Plan with the pruned handover search (:class:`planning.plan.HandoverConfig`
            ``prune``). Its planning time is bounded much better on the L objects (5 mm / 5 deg,
            the same 50 seeds: slowest plan 3.2 s instead of 51 s, the same success), but on the
            40 x 30 x 20 mm box its plans give more of the receiving grasps with a horizontal
            jaw, which fail in MuJoCo (box seeds 3000-3019: 8 of 20 against 20 of 20;
            docs/planner.md). Off by default.
        plan_improve_expansions: After the first plan, search this many more expansions for
            more probable ones (:class:`planning.plan.HandoverConfig` ``improve_expansions``,
            whose default it takes); 0 takes the first plan.
        plan_sigma_position: The planner's belief about the placement slide, m (std or box
            half-width); ``None``: the episode's ``placement_sigma_position``.
        plan_sigma_yaw: Same for the yaw, rad; ``None``: ``placement_sigma_yaw``.
        plan_belief_kind: ``"gaussian"`` or ``"box"``.
        plan_belief_samples: Samples that represent the belief.
        min_plan_probability: Requested plan success probability under the belief; below it the
            episode ends ``UNCERTIFIED`` before any motion.
        approach_opening: Extra finger opening per side beyond the grasp width on the
            approach of grasp 1 (the pick), m (capped by the stroke): the margin the placement
            error must stay within.
        handover_opening: The same for the receiving hand of each handover, m. After grasp 1
            only the slide and spin it cannot pin remain, but at 5 mm / 5 deg they reach 6 mm
            along the receiving jaw's axis: at the planner's former 6 mm per side a receiving
            finger grazed the part and knocked it out of the holding hand (diamond L, seeds
            100002, 100013, 100022 and 100041 of 100000-100049: DROPPED or NO_CONTACT at 6 mm,
            SUCCESS at 9 mm). The executor approaches each handover grasp at its plan's opening
            (this one, for plans made with :meth:`plan_options`, as ``run_episode`` makes
            them), the one the planner checked; it once reopened arm ``a`` to grasp 1's
            opening for grasp 3. The default is grasp 1's 12.5 mm: on the l_bar at
            5 mm / 5 deg grasp 3's jaw met the part up to 12.7 mm off its plan, and with the
            executor at the planned opening 9 mm gave 42 of 50 successes, 12.5 mm 44 of 50
            (seeds 520000-520049; within one standard error, but the wider opening also
            raised the mean plan probability from 0.82 to 0.88). Wider, the receiving hand
            collides with the holding one more often and fewer plans exist.
        ik_tolerance: Largest joint-space-solver miss that still counts as reached, m and rad
            (norm of ``log6``): a plan configuration whose FK misses its planned jaw pose, or an
            admittance target the damped least squares cannot follow, ends the episode with
            ``IK_FAILED``.
        check_width_tolerance: Largest difference between a grasp's closed width (finger
            encoders) and its planned width that still counts as pads flat on the planned
            faces, m; beyond it the episode ends ``OFF_FACE`` (:mod:`sim.mujoco.episode_checks`).
            Measured: pads flat on their faces read 7-13 µm under the planned width (contact
            penetration); a pad tilted 0.3 deg on an edge reads 185 µm over it.
        check_slide_tolerance: Largest net slide of the object along the holding hand's pads
            between two chained readings (the simulated tactile sensor,
            :class:`sim.mujoco.episode_checks.PadSlideMonitor`), m; beyond it the episode ends
            ``SLIPPED``.
        check_turn_tolerance: Largest net rotational slip of the object in the holding hand's
            pads between two chained readings (the same sensor), rad; beyond it the episode
            ends ``SLIPPED``. Measured on the diamond L (5 mm / 5 deg): the part turns
            0.005-0.04 deg in a holding hand in good episodes (MuJoCo's truth), and the
            0.38 deg of seed 500014 put the estimate 0.69 mm off; 0.1 deg is about 0.09 mm at
            the 50 mm from a grasp to the part's far end.
    """

    placement_sigma_position: float = 0.002
    placement_sigma_yaw: float = math.radians(1.5)
    admittance: bool = True
    stiffness: float = 200.0
    stiffness_rotation: float = 2.0
    mass: float = 2.0
    inertia: float = 0.01
    damping_ratio: float = 3.0
    damping_ratio_rotation: float = 10.0
    wrench_filter_hz: float = 0.0
    grip_force: float = 40.0
    finger_speed: float = 0.05
    handover_finger_speed: float = 0.025
    joint_speed: float = 1.5
    first_carry_speed: float = 0.5
    carry_speed: float = 0.1
    fourth_carry_speed: float = 0.1
    straight_approach: bool = True
    min_motion_time: float = 0.3
    settle_time: float = 0.2
    close_timeout: float = 3.0
    converge_time: float = 0.1
    converge_speed: float = 2e-4
    converge_angular_speed: float = math.radians(0.2)
    finger_rest_speed: float = 5e-5
    slip_position: float = 1e-3
    slip_rotation: float = math.radians(0.5)
    contact: ContactSettings = field(default_factory=ContactSettings)
    sigma_translation: float = 2e-4
    sigma_rotation: float = math.radians(0.1)
    planner_samples: int = 600
    planner_more_samples: tuple[int, ...] = (1500,)
    planning_clearance: float = 2e-3
    robust_planning: bool = True
    prune_search: bool = False
    plan_improve_expansions: int = HandoverConfig.improve_expansions
    plan_sigma_position: float | None = None
    plan_sigma_yaw: float | None = None
    plan_belief_kind: str = "gaussian"
    plan_belief_samples: int = 32
    min_plan_probability: float = 0.0
    approach_opening: float = 0.0125
    handover_opening: float = 0.0125
    ik_tolerance: float = 1e-4
    check_width_tolerance: float = 5e-5
    check_slide_tolerance: float = 2.5e-4
    check_turn_tolerance: float = math.radians(0.1)

    def __post_init__(self) -> None:
        # Types first (ints become floats where floats are declared), so that every range
        # check below sees every value: an integer -1 once skipped them.
        check_typed_fields(self, SimConfigError)
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not v >= 0:
                raise SimConfigError(f"EpisodeConfig.{f.name} must be finite and >= 0, got {v!r}")
        if not 0.0 <= self.min_plan_probability <= 1.0:
            raise SimConfigError(f"EpisodeConfig.min_plan_probability must be in [0, 1], got "
                                 f"{self.min_plan_probability!r}")
        if self.plan_improve_expansions < 0:
            raise SimConfigError(f"EpisodeConfig.plan_improve_expansions must be >= 0, got "
                                 f"{self.plan_improve_expansions!r}")
        if self.plan_belief_kind not in ("gaussian", "box"):
            raise SimConfigError(f"EpisodeConfig.plan_belief_kind must be 'gaussian' or 'box', "
                                 f"got {self.plan_belief_kind!r}")
        for name in ("plan_sigma_position", "plan_sigma_yaw"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise SimConfigError(f"EpisodeConfig.{name} must be None or finite and >= 0, "
                                     f"got {v!r}")
        for name in ("stiffness", "mass", "inertia", "grip_force", "joint_speed",
                     "first_carry_speed", "carry_speed", "fourth_carry_speed", "finger_speed",
                     "handover_finger_speed", "close_timeout", "sigma_translation",
                     "sigma_rotation", "ik_tolerance", "planner_samples", "plan_belief_samples"):
            if not getattr(self, name) > 0:
                raise SimConfigError(f"EpisodeConfig.{name} must be > 0, got "
                                     f"{getattr(self, name)!r}")
        if not all(n > 0 for n in self.planner_more_samples):
            raise SimConfigError(f"EpisodeConfig.planner_more_samples must all be > 0, got "
                                 f"{self.planner_more_samples!r}")

    def plan_options(self) -> dict[str, object]:
        """The keyword arguments of :func:`sim.mujoco.episode_setup.plan_episode` it plans with.

        What :func:`sim.mujoco.episode.run_episode` passes, for a caller that plans first (the
        CLI, the benchmarks) and must get the same plan.
        """
        robust = ({"belief": self.planner_belief(),
                   "min_success_probability": self.min_plan_probability,
                   "improve_expansions": self.plan_improve_expansions}
                  if self.robust_planning else {})
        return {"samples": self.planner_samples, "more_samples": self.planner_more_samples,
                "clearance": self.planning_clearance, "pick_clearance": self.approach_opening,
                "finger_clearance": self.handover_opening, "prune": self.prune_search,
                **robust}

    def planner_belief(self) -> PlacementBelief:
        """The :class:`planning.uncertainty.PlacementBelief` the planner checks against."""
        sp = (self.placement_sigma_position if self.plan_sigma_position is None
              else self.plan_sigma_position)
        sy = self.placement_sigma_yaw if self.plan_sigma_yaw is None else self.plan_sigma_yaw
        return PlacementBelief(sp, sy, kind=self.plan_belief_kind,
                               n_samples=self.plan_belief_samples)


@dataclass(frozen=True, eq=False)
class GraspRecord:
    """What one grasp did, measured and true, in the world frame.

    Attributes:
        arm: The closing arm.
        mode: ``"position"`` or ``"admittance"``.
        T_world_grasp: ``(4, 4)`` jaw pose from the joint encoders (FK) after closing, m.
        T_world_grasp_commanded: ``(4, 4)`` FK of the planned joint configuration, m.
        T_world_grasp_true: ``(4, 4)`` MuJoCo's TCP site pose after closing, m.
        T_world_object_true: ``(4, 4)`` MuJoCo's object pose after closing, m.
        times: ``(K,)`` simulation times of the closing phase, s.
        wrenches: ``(K, 6)`` gravity-compensated wrench of the closing hand at its TCP
            ``[torque N·m, force N]``, TCP frame.
        width: Pad distance after closing (finger encoders), m.
        holder_disturbance: ``(2,)`` motion of the object in the holding hand while this grasp
            closed ``[m, rad]`` (zeros for grasp 1: the table holds it).
        converged: Whether the closing (and admittance) came to rest within the timeout.
        holder: The arm holding the object meanwhile (``None``: the table).
        T_world_holder: ``(4, 4)`` the holder's jaw pose from its encoders after the closing,
            or ``None``.
        T_world_holder_true: ``(4, 4)`` MuJoCo's pose of the holder's TCP then, or ``None``.
        holder_width: The holder's pad distance then (finger encoders), m, or ``None``.
    """

    arm: str
    mode: str
    T_world_grasp: np.ndarray
    T_world_grasp_commanded: np.ndarray
    T_world_grasp_true: np.ndarray
    T_world_object_true: np.ndarray
    times: np.ndarray
    wrenches: np.ndarray
    width: float
    holder_disturbance: np.ndarray
    converged: bool
    holder: str | None = None
    T_world_holder: np.ndarray | None = None
    T_world_holder_true: np.ndarray | None = None
    holder_width: float | None = None

    @property
    def peak_force(self) -> float:
        """Largest wrist force magnitude during the closing, N."""
        return float(np.max(np.linalg.norm(self.wrenches[:, 3:], axis=1))) if len(
            self.wrenches) else 0.0


@dataclass(frozen=True, eq=False)
class EpisodeResult:
    """Everything an episode produced.

    Attributes:
        outcome: How it ended.
        message: Why, in words (empty on success).
        observations: Per completed grasp a :class:`estimator.GraspObservation`, in the
            reference frame ``ref = J1(t2)`` (see :mod:`sim.mujoco.episode`).
        T_ref_object_true: ``(4, 4)`` MuJoCo's object pose in the reference frame at ``t2``
            (identity-free truth: the TCP site and the object body), or ``None`` if grasp 2
            never completed.
        estimates: Method name to :class:`estimator.PoseEstimate`, every method of
            :data:`estimator.METHODS` and ``"handover_graph"`` (the raw-reading graph,
            :func:`sim.mujoco.handover_estimates.handover_estimate`; ``"paper"`` only for
            three grasps, it takes no other number); empty unless the episode succeeded.
        grasps: Per completed grasp its :class:`GraspRecord`.
        slip: ``(2,)`` object motion in hand ``b`` between ``t2`` and ``t3`` ``[m, rad]``
            (four-grasp plans: the larger of it and the motion in hand ``a`` between ``t3`` and
            ``t4``, per component).
        T_world_object_placed: ``(4, 4)`` true table pose before grasp 1, m.
        T_world_object_assumed: ``(4, 4)`` the planner's table pose, m.
        plan: The executed :class:`planning.plan.RegraspPlan` (``None`` if planning failed).
        sim_time: Simulated time, s.
        wall_time: Wall-clock time of the simulation loop, s.
        steps: Physics steps taken.
        checks: The post-episode checks (:class:`sim.mujoco.episode_checks.EpisodeChecks`: width
            errors, slides along the holder's pads), or ``None`` if fewer than three grasps
            completed.
    """

    outcome: Outcome
    message: str
    observations: list[GraspObservation]
    T_ref_object_true: np.ndarray | None
    estimates: dict[str, PoseEstimate]
    grasps: list[GraspRecord]
    slip: np.ndarray
    T_world_object_placed: np.ndarray
    T_world_object_assumed: np.ndarray
    plan: RegraspPlan | None
    sim_time: float = 0.0
    wall_time: float = 0.0
    steps: int = 0
    checks: Any = None
