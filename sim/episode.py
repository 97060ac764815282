"""One regrasp episode in MuJoCo: pick, two handovers under admittance, pose estimate.

``run_episode("l_bar", seed=0)`` plans the handover (``planning``: grasps, triplets,
:func:`planning.handover.plan_handover`), places the object on the table with a seeded pose
error the planner does not know, and executes the plan with the two simulated arms:

1. arm ``a`` closes grasp 1 on the table by position control (the pads push the object flat),
   lifts it and carries it to the handover pose;
2. arm ``b`` closes grasp 2 under Cartesian admittance and holds; ``a`` opens and backs off;
3. ``a`` closes grasp 3 under admittance; ``b`` opens and backs off; ``a`` holds on.

Measurements use the joint encoders only: every jaw pose is the forward kinematics of the
arm's joint positions (``DualArmCell.fk_tcp``), never a MuJoCo body pose. MuJoCo's poses are
recorded beside them as the ground truth.

Reference frame (see ``docs/simulation.md``): the jaw frame of grasp 1 at the moment grasp 2
has conformed, ``ref = J1(t2)``. The object is fixed in it while ``a`` holds. Grasp 2 is
``inv(J1(t2)) J2(t2)``; grasp 3 is chained through the hand that then holds the object,
``T_ref_g3 = T_ref_g2 inv(J2(t3)) J3(t3)``: valid as long as the object does not move in hand
``b`` between ``t2`` and ``t3``, which the episode checks (outcome ``SLIPPED`` otherwise).
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

import estimator
from estimator import PINNED, GraspObservation, PoseEstimate
from planning.antipodal import plan_grasps
from planning.dual_arm import DualArmCell
from planning.errors import PlanningError
from planning.grouping import group_by_axis
from planning.handover import RegraspPlan, plan_handover
from planning.objects import diamond_l, l_bar
from planning.triplets import rank_triplets
from planning.ur_kinematics import URKinematics
from sim.admittance import AdmittanceLaw, AdmittanceParams
from sim.controller import CartesianAdmittance, Gripper, JointServo, external_wrench
from sim.errors import SimConfigError
from sim.mujoco_scene import (
    ContactSettings,
    SceneIndex,
    body_pose,
    cell_xml,
    object_model,
    site_pose,
)

__all__ = ["EpisodeConfig", "EpisodeResult", "GraspRecord", "Outcome", "plan_episode",
           "run_episode"]


class Outcome(enum.Enum):
    """How an episode ended. Only ``SUCCESS`` comes with a full set of estimates."""

    SUCCESS = "success"
    PLAN_FAILED = "plan_failed"
    IK_FAILED = "ik_failed"
    NO_CONTACT = "no_contact"
    ADMITTANCE_NOT_CONVERGED = "admittance_not_converged"
    SLIPPED = "slipped"
    DROPPED = "dropped"


@dataclass(frozen=True)
class EpisodeConfig:
    """Keyword configuration of :func:`run_episode` (all SI).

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
        grip_force: Finger force limit while closed, N.
        finger_speed: Finger speed, m/s per finger.
        joint_speed: Peak joint speed of the planned motions, rad/s.
        min_motion_time: Shortest duration of a motion, s.
        settle_time: Wait after each motion and gripper action, s.
        close_timeout: Longest a closing may take before the outcome is decided, s.
        converge_time: The admittance offset must stay at rest this long, s.
        converge_speed: "At rest" along the jaw axis: offset speed below this, m/s.
        converge_angular_speed: "At rest" in tilt: offset rate below this, rad/s.
        slip_position: Largest object motion in the holding hand that is not a slip, m.
        slip_rotation: Largest object rotation in the holding hand that is not a slip, rad.
        contact: Solver and contact settings of the scene.
        sigma_translation: Std the observations declare along the jaw axis, m.
        sigma_rotation: Tilt std the observations declare, rad.
        planner_samples: Surface samples of the antipodal grasp planner.
        planning_clearance: Margin by which the gripper must clear the object on every
            planned motion, m (:func:`plan_episode`).
        ik_tolerance: Largest joint-space-solver miss that still counts as reached, m and rad
            (norm of ``log6``): a plan configuration whose FK misses its planned jaw pose, or an
            admittance target the damped least squares cannot follow, ends the episode with
            ``IK_FAILED``.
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
    grip_force: float = 40.0
    finger_speed: float = 0.05
    joint_speed: float = 1.5
    min_motion_time: float = 0.3
    settle_time: float = 0.2
    close_timeout: float = 3.0
    converge_time: float = 0.1
    converge_speed: float = 2e-4
    converge_angular_speed: float = math.radians(0.2)
    slip_position: float = 1e-3
    slip_rotation: float = math.radians(0.5)
    contact: ContactSettings = field(default_factory=ContactSettings)
    sigma_translation: float = 2e-4
    sigma_rotation: float = math.radians(0.1)
    planner_samples: int = 600
    planning_clearance: float = 2e-3
    ik_tolerance: float = 1e-4

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not (math.isfinite(v) and v >= 0):
                raise SimConfigError(f"EpisodeConfig.{f.name} must be finite and >= 0, got {v!r}")
        for name in ("stiffness", "mass", "inertia", "grip_force", "joint_speed"):
            if not getattr(self, name) > 0:
                raise SimConfigError(f"EpisodeConfig.{name} must be > 0, got "
                                     f"{getattr(self, name)!r}")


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
            reference frame ``ref = J1(t2)`` (module docstring).
        T_ref_object_true: ``(4, 4)`` MuJoCo's object pose in the reference frame at ``t2``
            (identity-free truth: the TCP site and the object body), or ``None`` if grasp 2
            never completed.
        estimates: Method name to :class:`estimator.PoseEstimate`, every method of
            :data:`estimator.METHODS` (empty unless three grasps completed).
        grasps: Per completed grasp its :class:`GraspRecord`.
        slip: ``(2,)`` object motion in hand ``b`` between ``t2`` and ``t3`` ``[m, rad]``.
        T_world_object_placed: ``(4, 4)`` true table pose before grasp 1, m.
        T_world_object_assumed: ``(4, 4)`` the planner's table pose, m.
        plan: The executed :class:`planning.handover.RegraspPlan` (``None`` if planning failed).
        sim_time: Simulated time, s.
        wall_time: Wall-clock time of the simulation loop, s.
        steps: Physics steps taken.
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


def _mesh_of(obj: str | trimesh.Trimesh) -> trimesh.Trimesh:
    if isinstance(obj, trimesh.Trimesh):
        return obj
    if obj == "l_bar":
        return l_bar()
    if obj == "diamond_l":
        return diamond_l()
    raise SimConfigError(f"obj must be 'l_bar', 'diamond_l' or a trimesh.Trimesh, got {obj!r}")


def plan_episode(
    mesh: trimesh.Trimesh, cell: DualArmCell, rng: np.random.Generator, *, samples: int = 600,
    clearance: float = 2e-3,
) -> tuple[RegraspPlan, np.ndarray]:
    """Plan grasps, triplets and the handover for an object resting on its ``z = 0`` face.

    Args:
        mesh: Watertight mesh, metres, object frame.
        cell: The two-arm cell the plan is for.
        rng: Seeds the grasp sampler and the search order.
        samples: Surface samples of the antipodal grasp planner.
        clearance: Margin, m, by which the gripper (body and fingers) must clear the object on
            every planned motion; 0 plans with ``cell`` and the planner's defaults. The
            planner alone accepts paths that pass the object at any positive distance, and
            the executed object pose differs from the planned one by the placement error
            (mm): measured, a grasp-3 approach of the diamond L passing at 0.7 mm hit the
            object (0.8 mm off its planned pose in hand ``b``) and knocked it out.

    Returns:
        The plan and the assumed table pose ``(4, 4)`` (object frame origin at the cell's pick
        centre, axes of the world).

    Raises:
        PlanningError: When no grasp, triplet or handover plan exists.
    """
    T_table = np.eye(4)
    T_table[:3, 3] = cell.pick_center
    T_table[2, 3] = cell.table_top_z - float(mesh.bounds[0, 2])
    groups = group_by_axis(plan_grasps(mesh, cell.gripper, rng, n_samples=samples))
    # At the default 0.15 rad joint step a fingertip sweeps ~5 cm between checks and a
    # diamond-L approach passed 1.2 mm *through* a corner: check every 0.01 rad with a margin.
    checks = {"clearance": clearance, "max_joint_step": 0.01} if clearance > 0 else {}
    plan = plan_handover(rank_triplets(groups), mesh, T_table, cell, rng, **checks)
    return plan, T_table


def _angle(R: np.ndarray) -> float:
    return float(Rotation.from_matrix(R).magnitude())


def _motion_of(T_a: np.ndarray, T_b: np.ndarray) -> np.ndarray:
    """``[distance m, angle rad]`` between two poses."""
    E = np.linalg.inv(T_a) @ T_b
    return np.array([float(np.linalg.norm(E[:3, 3])), _angle(E[:3, :3])])


class _EpisodeFailedError(Exception):
    def __init__(self, outcome: Outcome, message: str) -> None:
        super().__init__(message)
        self.outcome = outcome


class _Runner:
    """The simulation loop: both arms' servos, grippers and admittance, one physics step each."""

    def __init__(self, mesh: trimesh.Trimesh, T_placed: np.ndarray, cell: DualArmCell,
                 cfg: EpisodeConfig, q_home: dict[str, np.ndarray],
                 on_step: Callable[[mujoco.MjModel, mujoco.MjData], None] | None) -> None:
        self.cell, self.cfg, self.on_step = cell, cfg, on_step
        self.obj = object_model(mesh, density=cfg.contact.object_density)
        self.model = mujoco.MjModel.from_xml_string(
            cell_xml(self.obj, T_placed, cell=cell, settings=cfg.contact))
        self.data = mujoco.MjData(self.model)
        self.dt = self.model.opt.timestep
        self.arms = cell.arms
        self.ix = {a: SceneIndex.of(self.model, a + "_") for a in self.arms}
        self.kin = URKinematics(gripper=cell.gripper, params=cell.params)
        self.object_body = self.model.body("object").id
        self.object_geoms = {i for i in range(self.model.ngeom)
                             if self.model.geom_bodyid[i] == self.object_body}
        for a in self.arms:
            self.data.qpos[self.ix[a].qpos] = q_home[a]
            self.data.qpos[self.ix[a].finger_qpos] = 0.5 * cell.gripper.stroke
        mujoco.mj_forward(self.model, self.data)
        self.servo = {a: JointServo(self.model, self.ix[a]) for a in self.arms}
        self.grip = {a: Gripper(self.ix[a], grip_force=cfg.grip_force, speed=cfg.finger_speed)
                     for a in self.arms}
        for a in self.arms:
            self.servo[a].q_target = np.array(q_home[a], dtype=float)
            self.servo[a].tune(self.data)
            self.grip[a].set_width(cell.gripper.stroke)
        params = AdmittanceParams.from_natural(
            mass=cfg.mass, inertia=cfg.inertia, stiffness=cfg.stiffness,
            stiffness_rotation=cfg.stiffness_rotation, damping_ratio=cfg.damping_ratio,
            damping_ratio_rotation=cfg.damping_ratio_rotation)
        law = AdmittanceLaw(params, self.dt)
        self.adm = {a: CartesianAdmittance(self.kin, law) for a in self.arms}
        self.steps = 0
        self.holder: str | None = None
        self.T_hand_object_ref: np.ndarray | None = None

    # --- measurement (encoders) and truth (MuJoCo) -------------------------------------------
    def q(self, arm: str) -> np.ndarray:
        return self.data.qpos[self.ix[arm].qpos].copy()

    def sync(self) -> None:
        """Recompute MuJoCo's poses at the current state (``mj_step`` leaves them one step old)."""
        mujoco.mj_forward(self.model, self.data)

    def jaw_measured(self, arm: str) -> np.ndarray:
        return self.cell.fk_tcp(arm, self.q(arm))

    def jaw_true(self, arm: str) -> np.ndarray:
        return site_pose(self.model, self.data, self.ix[arm].tcp_site)

    def object_true(self) -> np.ndarray:
        return body_pose(self.data, self.object_body)

    def object_in_hand(self, arm: str) -> np.ndarray:
        return np.linalg.inv(self.jaw_true(arm)) @ self.object_true()

    def pads_touching(self, arm: str) -> int:
        pads = set(self.ix[arm].pad_geoms.tolist())
        touching = set()
        for c in self.data.contact[: self.data.ncon]:
            g1, g2 = int(c.geom1), int(c.geom2)
            if g1 in pads and g2 in self.object_geoms:
                touching.add(g1)
            elif g2 in pads and g1 in self.object_geoms:
                touching.add(g2)
        return len(touching)

    # --- stepping -----------------------------------------------------------------------------
    def step(self) -> None:
        for a in self.arms:
            self.servo[a].apply(self.data)
            self.grip[a].apply(self.data, self.dt)
        mujoco.mj_step(self.model, self.data)
        self.steps += 1
        if self.on_step is not None:
            self.on_step(self.model, self.data)

    def check_holding(self) -> None:
        if self.holder is None:
            return
        if self.pads_touching(self.holder) < 2:
            raise _EpisodeFailedError(Outcome.DROPPED, f"arm {self.holder!r} lost the object at "
                                            f"t = {self.data.time:.3f} s")

    def wait(self, duration: float) -> None:
        for _ in range(round(duration / self.dt)):
            self.step()
        self.check_holding()

    def move(self, arm: str, q_to: np.ndarray) -> None:
        q0 = self.servo[arm].q_target.copy()
        q1 = np.asarray(q_to, dtype=float)
        T = max(self.cfg.min_motion_time,
                1.875 * float(np.max(np.abs(q1 - q0))) / self.cfg.joint_speed)
        n = math.ceil(T / self.dt)
        for i in range(1, n + 1):
            s = i / n
            # Quintic time scaling: zero velocity and acceleration at both ends; peak speed
            # 1.875 * distance / T.
            self.servo[arm].q_target = q0 + (q1 - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5)
            self.step()
            if i % 50 == 0:
                self.check_holding()
        self.wait(self.cfg.settle_time)

    def open(self, arm: str, width: float) -> None:
        self.grip[arm].set_width(width)
        t_end = self.data.time + self.cfg.close_timeout
        while not self.grip[arm].settled(self.data) and self.data.time < t_end:
            self.step()
        self.wait(self.cfg.settle_time)

    def close(self, arm: str, *, admittance: bool, expected_width: float
              ) -> tuple[np.ndarray, np.ndarray, bool]:
        """Close ``arm``'s gripper; returns times, TCP wrenches and whether it converged."""
        cfg, grip, servo, adm = self.cfg, self.grip[arm], self.servo[arm], self.adm[arm]
        grip.set_width(0.0)
        if admittance:
            adm.start(servo.q_target)
        R_base_desired = adm.T_base_desired[:3, :3]
        R_world_base = self.cell.T_world_base[arm][:3, :3]
        times, wrenches = [], []
        rest_since: float | None = None
        t_end = self.data.time + cfg.close_timeout
        converged = False
        while self.data.time < t_end:
            w = external_wrench(self.model, self.data, self.ix[arm])
            if admittance:
                R_base_tcp = R_world_base.T @ self.jaw_measured(arm)[:3, :3]
                servo.q_target = adm.update(w, R_base_desired.T @ R_base_tcp)
                if adm.residual > cfg.ik_tolerance:
                    raise _EpisodeFailedError(
                        Outcome.IK_FAILED,
                        f"arm {arm!r}: the joint solver misses the compliant TCP target by "
                        f"{adm.residual:.2e} (log6 norm) at t = {self.data.time:.3f} s")
            self.step()
            times.append(self.data.time)
            wrenches.append(w)
            at_rest = grip.settled(self.data) and (not admittance or adm.converged(
                axes=PINNED, speed_tol=cfg.converge_speed,
                angular_tol=cfg.converge_angular_speed))
            if at_rest:
                rest_since = self.data.time if rest_since is None else rest_since
                if self.data.time - rest_since >= cfg.converge_time:
                    converged = True
                    break
            else:
                rest_since = None
        if grip.opening(self.data) < expected_width - 3e-3 or self.pads_touching(arm) < 2:
            raise _EpisodeFailedError(Outcome.NO_CONTACT,
                           f"arm {arm!r} closed to {grip.opening(self.data) * 1e3:.2f} mm with "
                           f"{self.pads_touching(arm)} pad(s) on the object (expected "
                           f"{expected_width * 1e3:.2f} mm)")
        if admittance and not converged:
            raise _EpisodeFailedError(Outcome.ADMITTANCE_NOT_CONVERGED,
                           f"arm {arm!r}: admittance offset still moving after "
                           f"{cfg.close_timeout} s (pinned rates "
                           f"{np.abs(adm.state.velocity[list(PINNED)]).round(6).tolist()} "
                           f"rad/s, rad/s, m/s; fingers settled: {grip.settled(self.data)})")
        return np.array(times), np.array(wrenches).reshape(-1, 6), converged


def run_episode(
    obj: str | trimesh.Trimesh = "l_bar",
    seed: int = 0,
    *,
    cell: DualArmCell | None = None,
    plan: tuple[RegraspPlan, np.ndarray] | None = None,
    on_step: Callable[[mujoco.MjModel, mujoco.MjData], None] | None = None,
    **config: object,
) -> EpisodeResult:
    """Run one regrasp episode in MuJoCo and estimate the object pose with every method.

    Args:
        obj: ``"l_bar"``, ``"diamond_l"`` or a watertight mesh (metres, object frame; it rests
            on its ``z = min`` face).
        seed: Seeds the planner and the placement error: same seed, same result.
        cell: The two-arm cell; default :class:`planning.dual_arm.DualArmCell`.
        plan: A ``(plan, T_world_object_assumed)`` from :func:`plan_episode` to reuse (the
            placement error is still drawn from ``seed``).
        on_step: Called with ``(model, data)`` after every physics step (rendering, logging).
        **config: Fields of :class:`EpisodeConfig`.

    Returns:
        The :class:`EpisodeResult`; failures are in its ``outcome``, never raised.

    Raises:
        SimConfigError: On a bad ``obj``, an unknown option or a bad configuration value.
    """
    known = {f.name for f in dataclasses.fields(EpisodeConfig)}
    unknown = sorted(set(config) - known)
    if unknown:
        raise SimConfigError(f"unknown episode option(s) {unknown}; EpisodeConfig has "
                             f"{sorted(known)}")
    cfg = EpisodeConfig(**config)  # type: ignore[arg-type]
    mesh = _mesh_of(obj)
    cell = cell or DualArmCell()
    rng = np.random.default_rng(seed)
    placement = rng.normal(size=3) * [cfg.placement_sigma_position,
                                      cfg.placement_sigma_position, cfg.placement_sigma_yaw]
    if plan is None:
        try:
            plan = plan_episode(mesh, cell, np.random.default_rng(seed),
                                samples=cfg.planner_samples, clearance=cfg.planning_clearance)
        except PlanningError as exc:
            T = np.eye(4)
            return EpisodeResult(Outcome.PLAN_FAILED, str(exc), [], None, {}, [], np.zeros(2),
                                 T, T, None)
    regrasp, T_assumed = plan
    T_err = np.eye(4)
    T_err[:3, :3] = Rotation.from_rotvec([0.0, 0.0, placement[2]]).as_matrix()
    T_err[:2, 3] = placement[:2]
    # Error in the object frame (z up on the table): a slide in the table plane and a yaw about
    # the object's own origin, not about the world's.
    T_placed = T_assumed @ T_err
    unreachable = _unreachable(regrasp, T_assumed, cell, cfg.ik_tolerance)
    if unreachable:
        return EpisodeResult(Outcome.IK_FAILED, unreachable, [], None, {}, [], np.zeros(2),
                             T_placed, T_assumed, regrasp)
    runner = _Runner(mesh, T_placed, cell, cfg, regrasp.q_home, on_step)
    records: list[GraspRecord] = []
    observations: list[GraspObservation] = []
    T_ref_true = None
    slip = np.zeros(2)
    t0 = time.perf_counter()
    outcome, message = Outcome.SUCCESS, ""
    try:
        _execute(runner, regrasp, cfg, records)
        observations, T_ref_true, slip = _observations(records, regrasp, cfg)
        if slip[0] > cfg.slip_position or slip[1] > cfg.slip_rotation:
            raise _EpisodeFailedError(Outcome.SLIPPED,
                           f"object moved {slip[0] * 1e3:.3f} mm / {math.degrees(slip[1]):.3f} "
                           f"deg in hand b between the handovers")
    except _EpisodeFailedError as f:
        outcome, message = f.outcome, str(f)
        if len(records) >= 2 and not observations:
            observations, T_ref_true, slip = _observations(records, regrasp, cfg)
    wall = time.perf_counter() - t0
    estimates: dict[str, PoseEstimate] = {}
    if outcome is Outcome.SUCCESS:
        estimates = {name: estimator.estimate(observations, method=name)
                     for name in estimator.METHODS}
    return EpisodeResult(outcome, message, observations, T_ref_true, estimates, records, slip,
                         T_placed, T_assumed, regrasp, float(runner.data.time), wall,
                         runner.steps)


def _unreachable(plan: RegraspPlan, T_world_object: np.ndarray, cell: DualArmCell,
                 tolerance: float) -> str:
    """Why the plan's joint configurations cannot be executed in ``cell`` ("" if they can).

    Every configuration must lie within the joint limits, and each grasp configuration must put
    the jaw where the plan wants it: grasp 1 on the object at its assumed table pose, grasps 2
    and 3 at their planned pose relative to the holding hand's planned configuration. A plan
    made for another cell (other base poses, another tool offset) fails here instead of
    driving the arms to wrong poses.
    """
    lower, upper = np.asarray(cell.params.lower), np.asarray(cell.params.upper)
    configurations = [(m.label, m.arm, m.q_to) for m in plan.motions]
    configurations += [(f"home {a}", a, q) for a, q in plan.q_home.items()]
    for label, arm, q in configurations:
        q = np.asarray(q, dtype=float)
        inside = np.all(q >= lower - 1e-9) and np.all(q <= upper + 1e-9)
        if not (np.all(np.isfinite(q)) and inside):
            return (f"{label!r}: arm {arm!r} configuration {np.round(q, 4).tolist()} rad is "
                    f"outside the joint limits")
    steps = plan.steps
    T_world_jaw = [T_world_object @ steps[0].grasp.T_object_grasp]
    for k in (1, 2):
        held = steps[k - 1].grasp.T_object_grasp
        T_world_jaw.append(cell.fk_tcp(steps[k].holder, steps[k].q_holder) @ np.linalg.inv(held)
                           @ steps[k].grasp.T_object_grasp)
    for k, (step, T_want) in enumerate(zip(steps, T_world_jaw, strict=True), start=1):
        miss = _motion_of(T_want, cell.fk_tcp(step.arm, step.q_grasp))
        if float(np.hypot(*miss)) > tolerance:
            return (f"grasp {k}: arm {step.arm!r} configuration reaches its planned jaw pose "
                    f"only within {miss[0] * 1e3:.3f} mm / {math.degrees(miss[1]):.3f} deg")
    return ""


def _execute(r: _Runner, plan: RegraspPlan, cfg: EpisodeConfig,
             records: list[GraspRecord]) -> None:
    s1, s2, s3 = plan.steps
    motions = {m.label: m for m in plan.motions}
    a, b = s1.arm, s2.arm
    r.open(a, s1.width_open)
    r.move(a, motions["a: approach 1"].q_to)
    r.move(a, s1.q_grasp)
    records.append(_grasp(r, a, s1, cfg, admittance=False, holder=None))
    r.holder = a
    r.move(a, s1.q_retreat)
    r.move(a, s2.q_holder)
    r.open(b, s2.width_open)
    r.move(b, s2.q_approach)
    r.move(b, s2.q_grasp)
    records.append(_grasp(r, b, s2, cfg, admittance=cfg.admittance, holder=a))
    # The receiver keeps its conformed pose from here on: its admittance is frozen.
    r.holder = None
    r.open(a, s1.width_open)
    r.holder = b
    r.move(a, s2.q_holder_retreat)
    if "b: carry to handover 3" in motions:
        r.move(b, s3.q_holder)
    r.move(a, s3.q_approach)
    r.move(a, s3.q_grasp)
    records.append(_grasp(r, a, s3, cfg, admittance=cfg.admittance, holder=b))
    r.holder = None
    r.open(b, s2.width_open)
    r.holder = a
    r.move(b, s3.q_holder_retreat)
    r.wait(0.3)


def _grasp(r: _Runner, arm: str, step, cfg: EpisodeConfig, *, admittance: bool,
           holder: str | None) -> GraspRecord:
    r.sync()
    T_held0 = r.object_in_hand(holder) if holder is not None else None
    times, wrenches, converged = r.close(arm, admittance=admittance,
                                         expected_width=step.grasp.width)
    r.wait(cfg.settle_time)
    r.sync()
    disturbance = (np.zeros(2) if T_held0 is None
                   else _motion_of(T_held0, r.object_in_hand(holder)))
    return GraspRecord(
        arm=arm, mode="admittance" if admittance else "position",
        T_world_grasp=r.jaw_measured(arm),
        T_world_grasp_commanded=r.cell.fk_tcp(arm, step.q_grasp),
        T_world_grasp_true=r.jaw_true(arm), T_world_object_true=r.object_true(),
        times=times, wrenches=wrenches, width=r.grip[arm].opening(r.data),
        holder_disturbance=disturbance, converged=converged, holder=holder,
        T_world_holder=None if holder is None else r.jaw_measured(holder),
        T_world_holder_true=None if holder is None else r.jaw_true(holder),
    )


def _observations(records: list[GraspRecord], plan: RegraspPlan, cfg: EpisodeConfig
                  ) -> tuple[list[GraspObservation], np.ndarray | None, np.ndarray]:
    """Chain the recorded jaw poses into the reference frame ``ref = J1(t2)``."""
    if len(records) < 2:
        return [], None, np.zeros(2)
    steps = plan.steps
    # The holder's jaw at the moment the receiver conformed, from its encoders: the chain.
    J1_t2 = records[1].T_world_holder
    T_ref_world_2 = np.linalg.inv(J1_t2)
    kw = {"sigma_translation": cfg.sigma_translation, "sigma_rotation": cfg.sigma_rotation}
    obs = [
        GraspObservation(T_object_grasp=steps[0].grasp.T_object_grasp, T_ref_grasp=np.eye(4),
                         T_ref_grasp_commanded=T_ref_world_2 @ records[0].T_world_grasp_commanded
                         @ np.linalg.inv(records[0].T_world_grasp) @ J1_t2,
                         arm=steps[0].arm, **kw),
        GraspObservation(T_object_grasp=steps[1].grasp.T_object_grasp,
                         T_ref_grasp=T_ref_world_2 @ records[1].T_world_grasp,
                         T_ref_grasp_commanded=T_ref_world_2 @ records[1].T_world_grasp_commanded,
                         arm=steps[1].arm, **kw),
    ]
    T_true = np.linalg.inv(records[1].T_world_holder_true) @ records[1].T_world_object_true
    slip = np.zeros(2)
    if len(records) >= 3:
        J2_t3 = records[2].T_world_holder
        T_ref_world_3 = obs[1].T_ref_grasp @ np.linalg.inv(J2_t3)
        obs.append(GraspObservation(
            T_object_grasp=steps[2].grasp.T_object_grasp,
            T_ref_grasp=T_ref_world_3 @ records[2].T_world_grasp,
            T_ref_grasp_commanded=T_ref_world_3 @ records[2].T_world_grasp_commanded,
            arm=steps[2].arm, **kw))
        held_t2 = np.linalg.inv(records[1].T_world_grasp_true) @ records[1].T_world_object_true
        held_t3 = np.linalg.inv(records[2].T_world_holder_true) @ records[2].T_world_object_true
        slip = _motion_of(held_t2, held_t3)
    return obs, T_true, slip

