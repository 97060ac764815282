"""One regrasp episode in MuJoCo: pick, two handovers under admittance, pose estimate.

``run_episode("l_bar", seed=0)`` plans the handover (``planning``: grasps, triplets,
:func:`planning.handover.plan_handover`), places the object on the table with a seeded pose
error the planner does not know, and executes the plan with the two simulated arms:

1. arm ``a`` closes grasp 1 on the table by position control (the pads push the object flat),
   lifts it and carries it to the handover pose;
2. arm ``b`` closes grasp 2 under Cartesian admittance and holds; ``a`` opens and backs off;
3. ``a`` closes grasp 3 under admittance; ``b`` opens and backs off; ``a`` holds on;
4. only for a four-grasp plan (``planning.plan.HandoverConfig.n_grasps=4``, the calibration
   sequences of :mod:`sim.mujoco.calibration_loop`): ``b`` closes grasp 4 under admittance
   where ``a`` holds the object (carried to another handover pose first if the plan says so);
   ``a`` opens and backs off; ``b`` holds on.

Measurements use the joint encoders only: every jaw pose is the forward kinematics of the
arm's joint positions (``DualArmCell.fk_grasp``), never a MuJoCo body pose. MuJoCo's poses are
recorded beside them as the ground truth.

Reference frame (see ``docs/simulation.md``): the grasp frame of grasp 1 at the moment grasp 2
has conformed, ``ref = J1(t2)``. The object is fixed in it while ``a`` holds. Grasp 2 is
``inv(J1(t2)) J2(t2)``; grasp 3 is chained through the hand that then holds the object,
``T_ref_g3 = T_ref_g2 inv(J2(t3)) J3(t3)``: valid as long as the object does not move in hand
``b`` between ``t2`` and ``t3``, which the episode checks (outcome ``SLIPPED`` otherwise).
Grasp 4 is chained through hand ``a`` in the same way, ``T_ref_g4 = T_ref_g3 inv(J3(t4))
J4(t4)``, with the same check on the object in hand ``a`` between ``t3`` and ``t4``.

This module holds the simulation loop and the control sequence; the configuration and result
types are defined in :mod:`sim.mujoco.episode_types` and the planning and placement before the run
in :mod:`sim.mujoco.episode_setup`, both re-exported here.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable

import mujoco
import numpy as np
import trimesh

import estimator
from estimator import PINNED, GraspObservation, PoseEstimate, se3
from planning.dual_arm import DualArmCell
from planning.errors import PlanningError, UncertifiedPlanError
from planning.parts import Part
from planning.plan import RegraspPlan
from planning.straight_line import straight_line_waypoints
from planning.ur_kinematics import URKinematics
from sim.errors import SimConfigError
from sim.mujoco.admittance import AdmittanceLaw, AdmittanceParams, RestWindow, WrenchFilter
from sim.mujoco.config_checks import check_seed
from sim.mujoco.controller import CartesianAdmittance, Gripper, JointServo, external_wrench
from sim.mujoco.episode_checks import PadSlideMonitor, check_episode, compose
from sim.mujoco.episode_setup import (
    motion_of,
    part_of,
    placement_error,
    plan_episode,
    unreachable_steps,
)
from sim.mujoco.episode_types import EpisodeConfig, EpisodeResult, GraspRecord, Outcome
from sim.mujoco.error_model import ErrorModel, Sensors
from sim.mujoco.handover_estimates import (
    apply_calibration,
    declare_observation_sigmas,
    handover_estimate,
    measured_grasps,
    reading_covariances,
)
from sim.mujoco.scene import SceneIndex, body_pose, cell_xml, object_model, site_pose

__all__ = ["EpisodeConfig", "EpisodeResult", "GraspRecord", "Outcome", "plan_episode",
           "run_episode"]

_log = logging.getLogger(__name__)

#: The planned carries of an object in a hand (after the pick or a handover), and the
#: ``EpisodeConfig`` field of their peak joint speed (the other motions run at ``joint_speed``):
#: hand a's to grasp 2, hand b's to grasp 3 and, in four-grasp plans, hand a's to grasp 4.
SLOW_CARRIES = {"a: carry to handover 2": "first_carry_speed",
                "b: carry to handover 3": "carry_speed",
                "a: carry to handover 4": "fourth_carry_speed"}


class _EpisodeFailedError(Exception):
    def __init__(self, outcome: Outcome, message: str) -> None:
        super().__init__(message)
        self.outcome = outcome


class _Runner:
    """The simulation loop: both arms' servos, grippers and admittance, one physics step each."""

    def __init__(self, mesh: trimesh.Trimesh, T_placed: np.ndarray, cell: DualArmCell,
                 cfg: EpisodeConfig, q_home: dict[str, np.ndarray],
                 on_step: Callable[[mujoco.MjModel, mujoco.MjData], None] | None,
                 errors: ErrorModel, sensors: Sensors) -> None:
        self.cell, self.cfg, self.on_step = cell, cfg, on_step
        self.sensors = sensors
        self.obj = object_model(mesh, density=cfg.contact.object_density,
                                decomposition=cfg.contact.object_decomposition)
        # The arms stand at their true bases; self.cell (FK, planning) is the modelled cell.
        self.model = mujoco.MjModel.from_xml_string(
            cell_xml(self.obj, T_placed, cell=errors.true_cell(cell), settings=cfg.contact))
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
        self.servo = {a: JointServo(self.model, self.ix[a], encoder=self._encoder(a))
                      for a in self.arms}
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
        return self.sensors.joints(arm, self.data.qpos[self.ix[arm].qpos].copy())

    def _encoder(self, arm: str) -> Callable[[np.ndarray], np.ndarray] | None:
        if arm not in self.sensors.model.joint_offset:
            return None
        return lambda q: self.sensors.servo_joints(arm, q)

    def wrench(self, arm: str) -> np.ndarray:
        """The wrist reading at the TCP (gravity-compensated, with the sensor's errors)."""
        ix = self.ix[arm]
        w = external_wrench(self.model, self.data, ix)
        R_ws = self.data.site_xmat[ix.ft_site].reshape(3, 3)
        R_st = R_ws.T @ self.data.site_xmat[ix.grasp_site].reshape(3, 3)
        p_st = R_ws.T @ (self.data.site_xpos[ix.grasp_site] - self.data.site_xpos[ix.ft_site])
        return self.sensors.wrench(arm, w, R_st, p_st)

    def sync(self) -> None:
        """Recompute MuJoCo's poses at the current state (``mj_step`` leaves them one step old)."""
        mujoco.mj_forward(self.model, self.data)

    def jaw_measured(self, arm: str) -> np.ndarray:
        return self.cell.fk_grasp(arm, self.q(arm))

    def jaw_true(self, arm: str) -> np.ndarray:
        return site_pose(self.model, self.data, self.ix[arm].grasp_site)

    def object_true(self) -> np.ndarray:
        return body_pose(self.data, self.object_body)

    def object_in_hand(self, arm: str) -> np.ndarray:
        return se3.inverse(self.jaw_true(arm)) @ self.object_true()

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

    def move(self, arm: str, q_to: np.ndarray, speed: float | None = None) -> None:
        """Move ``arm`` to ``q_to`` along the straight line in joint space."""
        q0 = self.servo[arm].q_target.copy()
        self._follow(arm, np.stack([q0, np.asarray(q_to, dtype=float)]), speed)

    def move_line(self, arm: str, q_to: np.ndarray) -> None:
        """:meth:`move`, with the jaw on the straight line between its two poses.

        The line's joint waypoints (:func:`planning.straight_line.straight_line_waypoints`,
        1 mm apart) are followed with the time scaling of :meth:`move`. Where the line has no
        continuous IK branch, the motion runs in joint space (logged).
        """
        if not self.cfg.straight_approach:
            self.move(arm, q_to)
            return
        path = straight_line_waypoints(self.cell, arm, self.servo[arm].q_target.copy(), q_to)
        if path is None:
            _log.warning("arm %r: no continuous IK along the straight line to %s; moving in "
                         "joint space", arm, np.round(np.asarray(q_to), 4).tolist())
            self.move(arm, q_to)
            return
        self._follow(arm, path, None)

    def _follow(self, arm: str, path: np.ndarray, speed: float | None) -> None:
        """Servo ``arm`` through the ``(K + 1, 6)`` joint waypoints ``path``, then settle.

        Quintic time scaling of the arc parameter: zero velocity and acceleration at both
        ends; the duration gives the joint with the largest travel along the path the peak
        speed ``speed`` (default ``joint_speed``), which is ``1.875 * travel / duration``.
        Between waypoints the target is interpolated linearly.
        """
        speed = self.cfg.joint_speed if speed is None else speed
        travel = float(np.abs(np.diff(path, axis=0)).sum(axis=0).max())
        duration = max(self.cfg.min_motion_time, 1.875 * travel / speed)
        n = math.ceil(duration / self.dt)
        last = len(path) - 1
        for i in range(1, n + 1):
            s = i / n
            x = last * (10 * s**3 - 15 * s**4 + 6 * s**5)
            k = min(int(x), last - 1)
            self.servo[arm].q_target = path[k] + (path[k + 1] - path[k]) * (x - k)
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

    def close(self, arm: str, *, admittance: bool, expected_width: float, speed: float
              ) -> tuple[np.ndarray, np.ndarray, bool]:
        """Close ``arm``'s gripper; returns times, TCP wrenches and whether it converged.

        ``speed``: finger speed of this closing, m/s per finger (the gripper's own speed, for
        its other motions, is restored by the caller).
        """
        cfg, grip, servo, adm = self.cfg, self.grip[arm], self.servo[arm], self.adm[arm]
        grip.speed = speed
        grip.set_width(0.0)
        if admittance:
            adm.start(servo.q_target)
        R_base_desired = adm.T_base_desired[:3, :3]
        R_world_base = self.cell.T_world_base[arm][:3, :3]
        times, wrenches = [], []
        # Rest of the pinned offsets (and the opening) over a window, not of their instantaneous
        # rates: the pad contacts change their points from step to step, and the wrench pulses
        # that follow shake the rates without moving the conformed pose (docs/simulation.md).
        pinned = list(PINNED) if admittance else []
        rates = np.r_[[cfg.converge_angular_speed if i < 3 else cfg.converge_speed
                       for i in pinned], cfg.finger_rest_speed]
        rest = RestWindow(rates, cfg.converge_time)
        wrench_filter = WrenchFilter(cfg.wrench_filter_hz, self.dt)
        t_end = self.data.time + cfg.close_timeout
        converged = False
        while self.data.time < t_end:
            w = self.wrench(arm)
            if admittance:
                R_base_grasp = R_world_base.T @ self.jaw_measured(arm)[:3, :3]
                servo.q_target = adm.update(wrench_filter.update(w),
                                            R_base_desired.T @ R_base_grasp)
                if adm.residual > cfg.ik_tolerance:
                    raise _EpisodeFailedError(
                        Outcome.IK_FAILED,
                        f"arm {arm!r}: the joint solver misses the compliant TCP target by "
                        f"{adm.residual:.2e} (log6 norm) at t = {self.data.time:.3f} s")
            self.step()
            times.append(self.data.time)
            wrenches.append(w)
            x = np.r_[adm.state.offset[pinned], grip.opening(self.data)]
            if rest.update(self.data.time, x, ready=grip.setpoint_reached):
                converged = True
                break
        if grip.opening(self.data) < expected_width - 3e-3 or self.pads_touching(arm) < 2:
            raise _EpisodeFailedError(Outcome.NO_CONTACT,
                           f"arm {arm!r} closed to {grip.opening(self.data) * 1e3:.2f} mm with "
                           f"{self.pads_touching(arm)} pad(s) on the object (expected "
                           f"{expected_width * 1e3:.2f} mm)")
        if admittance and not converged:
            v = np.abs(rest.slope)
            raise _EpisodeFailedError(Outcome.ADMITTANCE_NOT_CONVERGED,
                           f"arm {arm!r}: admittance offset still moving after "
                           f"{cfg.close_timeout} s (mean rates over the last "
                           f"{cfg.converge_time} s: tilt x {v[0]:.2e} rad/s, tilt z "
                           f"{v[1]:.2e} rad/s, jaw axis {v[2]:.2e} m/s, opening {v[3]:.2e} m/s; "
                           f"finger target reached: {grip.setpoint_reached})")
        return np.array(times), np.array(wrenches).reshape(-1, 6), converged


def run_episode(
    obj: str | trimesh.Trimesh | Part = "l_bar",
    seed: int = 0,
    *,
    cell: DualArmCell | None = None,
    plan: tuple[RegraspPlan, np.ndarray] | None = None,
    on_step: Callable[[mujoco.MjModel, mujoco.MjData], None] | None = None,
    errors: ErrorModel | None = None,
    calibration: estimator.CalibrationResult | None = None,
    **config: object,
) -> EpisodeResult:
    """Run one regrasp episode in MuJoCo and estimate the object pose with every method.

    Args:
        obj: A built-in part name (:func:`planning.parts.part_names`), a
            :class:`planning.parts.Part` (rests on its ``T_table_object``), or a watertight
            mesh (metres, object frame; it rests on its ``z = min`` face).
        seed: Seeds the planner and the placement error: same seed, same result.
        cell: The two-arm cell; default :class:`planning.dual_arm.DualArmCell`.
        plan: A ``(plan, T_world_object_assumed)`` from
            :func:`~sim.mujoco.episode_setup.plan_episode` to reuse (the placement error is still
            drawn from ``seed``).
        on_step: Called with ``(model, data)`` after every physics step (rendering, logging).
        errors: The cell's error sources (:class:`sim.mujoco.error_model.ErrorModel`); default none,
            the perfect simulation. Its noise is drawn from a generator seeded by ``seed``
            apart from the placement's, so the placement does not depend on it.
        calibration: A :class:`estimator.CalibrationResult` (e.g. from
            :func:`sim.mujoco.calibration_loop.calibrate_arm_base`) applied to its arm's readings
            before estimating; ``result.grasps`` keep the raw readings.
        **config: Fields of :class:`~sim.mujoco.episode_types.EpisodeConfig`.

    Returns:
        The :class:`~sim.mujoco.episode_types.EpisodeResult`; failures are in its ``outcome``, never
        raised.

    Raises:
        SimConfigError: On a bad ``obj``, ``seed`` (not a non-negative integer) or argument
            type, an unknown option or a bad configuration value (wrong type, out of range,
            not finite); all are checked before any planning or simulation.
        SceneError: A bad :class:`~sim.mujoco.contact.ContactSettings` value.
    """
    seed = check_seed(seed, SimConfigError)
    _check_arguments(cell=cell, plan=plan, on_step=on_step, errors=errors,
                     calibration=calibration)
    known = {f.name for f in dataclasses.fields(EpisodeConfig)}
    unknown = sorted(set(config) - known)
    if unknown:
        raise SimConfigError(f"unknown episode option(s) {unknown}; EpisodeConfig has "
                             f"{sorted(known)}")
    cfg = EpisodeConfig(**config)  # type: ignore[arg-type]
    part = part_of(obj)
    mesh = part.mesh
    cell = cell or DualArmCell()
    rng = np.random.default_rng(seed)
    T_err = placement_error(rng, cfg.placement_sigma_position, cfg.placement_sigma_yaw)
    if plan is None:
        try:
            plan = plan_episode(mesh, cell, np.random.default_rng(seed),
                                T_table_object=part.T_table_object, **cfg.plan_options())
        except UncertifiedPlanError as exc:
            T = exc.best.T_world_object_table
            return EpisodeResult(Outcome.UNCERTIFIED, str(exc), [], None, {}, [], np.zeros(2),
                                 T @ T_err, T, exc.best)
        except PlanningError as exc:
            T = np.eye(4)
            return EpisodeResult(Outcome.PLAN_FAILED, str(exc), [], None, {}, [], np.zeros(2),
                                 T, T, None)
    regrasp, T_assumed = plan
    # The error is a slide and yaw in the table frame under the object: see placement_error.
    T_rest = part.T_table_object
    T_placed = T_assumed @ se3.inverse(T_rest) @ T_err @ T_rest
    unreachable = unreachable_steps(regrasp, T_assumed, cell, cfg.ik_tolerance)
    if unreachable:
        return EpisodeResult(Outcome.IK_FAILED, unreachable, [], None, {}, [], np.zeros(2),
                             T_placed, T_assumed, regrasp)
    errors = ErrorModel() if errors is None else errors
    pads = PadSlideMonitor(cell.arms)
    runner = _Runner(mesh, T_placed, cell, cfg, regrasp.q_home, compose(pads, on_step), errors,
                     errors.sensors(np.random.default_rng([seed, 13])))
    records: list[GraspRecord] = []
    observations: list[GraspObservation] = []
    T_ref_true = None
    slip = np.zeros(2)
    t0 = time.perf_counter()
    outcome, message = Outcome.SUCCESS, ""
    checks = None
    try:
        _execute(runner, regrasp, cfg, records)
        observations, T_ref_true, slip = _observations(records, regrasp, cfg)
        # Issue 11, class 8: what the encoders alone cannot show (sim.mujoco.episode_checks), from
        # the sensors; then the check against MuJoCo's truth.
        checks = check_episode(records, regrasp, pads, cfg)
        if checks.outcome is not None:
            raise _EpisodeFailedError(checks.outcome, checks.message)
        if slip[0] > cfg.slip_position or slip[1] > cfg.slip_rotation:
            raise _EpisodeFailedError(Outcome.SLIPPED,
                           f"object moved {slip[0] * 1e3:.3f} mm / {math.degrees(slip[1]):.3f} "
                           f"deg in hand {'b' if len(records) < 4 else 'b or a'} between "
                           f"the handovers")
    except _EpisodeFailedError as f:
        outcome, message = f.outcome, str(f)
        if len(records) >= 2 and not observations:
            observations, T_ref_true, slip = _observations(records, regrasp, cfg)
    wall = time.perf_counter() - t0
    estimates: dict[str, PoseEstimate] = {}
    if outcome is Outcome.SUCCESS:
        used = records if calibration is None else apply_calibration(records, calibration)
        if calibration is not None:
            observations = _observations(used, regrasp, cfg)[0]
        grasps = measured_grasps(used, regrasp, cell, sigma_translation=cfg.sigma_translation,
                                 sigma_rotation=cfg.sigma_rotation)
        covs = reading_covariances(grasps, cell, errors, regrasp)
        if errors.encoder_sigma > 0:
            observations = declare_observation_sigmas(observations, grasps, covs, cell)
        # The paper's closed form takes exactly three grasps (a four-grasp calibration
        # sequence has the others).
        estimates = {name: estimator.estimate(observations, method=name)
                     for name in estimator.METHODS
                     if name != "paper" or len(observations) == 3}
        estimates["handover_graph"] = handover_estimate(grasps, covs, cell)
    return EpisodeResult(outcome, message, observations, T_ref_true, estimates, records, slip,
                         T_placed, T_assumed, regrasp, float(runner.data.time), wall,
                         runner.steps, checks)


def _check_arguments(*, cell: object, plan: object, on_step: object, errors: object,
                     calibration: object) -> None:
    expected = {"cell": (cell, DualArmCell), "errors": (errors, ErrorModel),
                "calibration": (calibration, estimator.CalibrationResult)}
    for name, (value, cls) in expected.items():
        if value is not None and not isinstance(value, cls):
            raise SimConfigError(f"{name} must be {cls.__name__} or None, got "
                                 f"{type(value).__name__} {value!r:.80}")
    if on_step is not None and not callable(on_step):
        raise SimConfigError(f"on_step must be callable or None, got {type(on_step).__name__}")
    if plan is not None and not (isinstance(plan, tuple) and len(plan) == 2
                                 and isinstance(plan[0], RegraspPlan)
                                 and np.shape(plan[1]) == (4, 4)):
        raise SimConfigError(f"plan must be a (RegraspPlan, (4, 4) pose) pair from "
                             f"plan_episode, got {type(plan).__name__}")
    if plan is not None:
        labels = {m.label for m in plan[0].motions}
        need = {"a: approach 1", "a: release 2", "b: release 3"} | (
            {"a: release 4"} if len(plan[0].steps) > 3 else set())
        if not need <= labels:
            raise SimConfigError(f"plan lacks the motions {sorted(need - labels)} that the "
                                 f"executor runs (plans from plan_episode have them)")


def _execute(r: _Runner, plan: RegraspPlan, cfg: EpisodeConfig,
             records: list[GraspRecord]) -> None:
    s1, s2, s3 = plan.steps[:3]
    motions = {m.label: m for m in plan.motions}
    a, b = s1.arm, s2.arm
    r.open(a, s1.width_open)
    r.move(a, motions["a: approach 1"].q_to)
    r.move_line(a, s1.q_grasp)
    records.append(_grasp(r, a, s1, cfg, admittance=False, holder=None))
    r.holder = a
    r.move(a, s1.q_retreat)
    r.move(a, s2.q_holder, speed=getattr(cfg, SLOW_CARRIES["a: carry to handover 2"]))
    r.open(b, s2.width_open)
    r.move(b, s2.q_approach)
    r.move_line(b, s2.q_grasp)
    records.append(_grasp(r, b, s2, cfg, admittance=cfg.admittance, holder=a))
    # The receiver keeps its conformed pose from here on: its admittance is frozen.
    r.holder = None
    r.open(a, motions["a: release 2"].width)
    r.holder = b
    r.move_line(a, s2.q_holder_retreat)
    if "b: carry to handover 3" in motions:
        r.move(b, s3.q_holder, speed=getattr(cfg, SLOW_CARRIES["b: carry to handover 3"]))
    # The planner checked grasp 3's approach at its own opening, not at the release width.
    r.open(a, s3.width_open)
    r.move(a, s3.q_approach)
    r.move_line(a, s3.q_grasp)
    records.append(_grasp(r, a, s3, cfg, admittance=cfg.admittance, holder=b))
    r.holder = None
    r.open(b, motions["b: release 3"].width)
    r.holder = a
    r.move_line(b, s3.q_holder_retreat)
    r.wait(0.3)
    if len(plan.steps) > 3:
        # Calibration sequence a-b-a-b: b takes the object back from a, at grasp 3's pose or
        # after a carries it to grasp 4's (slowly: the calibration takes that hold as rigid).
        s4 = plan.steps[3]
        if "a: carry to handover 4" in motions:
            r.move(a, s4.q_holder, speed=getattr(cfg, SLOW_CARRIES["a: carry to handover 4"]))
        r.open(b, s4.width_open)
        r.move(b, s4.q_approach)
        r.move_line(b, s4.q_grasp)
        records.append(_grasp(r, b, s4, cfg, admittance=cfg.admittance, holder=a))
        r.holder = None
        r.open(a, motions["a: release 4"].width)
        r.holder = b
        r.move_line(a, s4.q_holder_retreat)
        r.wait(0.3)


def _grasp(r: _Runner, arm: str, step, cfg: EpisodeConfig, *, admittance: bool,
           holder: str | None) -> GraspRecord:
    r.sync()
    T_held0 = r.object_in_hand(holder) if holder is not None else None
    # Closing on a part the other hand holds: slower, the first pad's push turns it in that hand.
    speed = cfg.finger_speed if holder is None else cfg.handover_finger_speed
    try:
        times, wrenches, converged = r.close(arm, admittance=admittance,
                                             expected_width=step.grasp.width, speed=speed)
    finally:
        r.grip[arm].speed = cfg.finger_speed
    r.wait(cfg.settle_time)
    r.sync()
    disturbance = (np.zeros(2) if T_held0 is None
                   else motion_of(T_held0, r.object_in_hand(holder)))
    return GraspRecord(
        arm=arm, mode="admittance" if admittance else "position",
        T_world_grasp=r.jaw_measured(arm),
        T_world_grasp_commanded=r.cell.fk_grasp(arm, step.q_grasp),
        T_world_grasp_true=r.jaw_true(arm), T_world_object_true=r.object_true(),
        times=times, wrenches=wrenches, width=r.sensors.fingers(r.grip[arm].opening(r.data)),
        holder_disturbance=disturbance, converged=converged, holder=holder,
        T_world_holder=None if holder is None else r.jaw_measured(holder),
        T_world_holder_true=None if holder is None else r.jaw_true(holder),
        holder_width=None if holder is None else r.sensors.fingers(r.grip[holder].opening(r.data)),
    )


def _observations(records: list[GraspRecord], plan: RegraspPlan, cfg: EpisodeConfig
                  ) -> tuple[list[GraspObservation], np.ndarray | None, np.ndarray]:
    """Chain the recorded jaw poses into the reference frame ``ref = J1(t2)``."""
    if len(records) < 2:
        return [], None, np.zeros(2)
    steps = plan.steps
    # The holder's jaw at the moment the receiver conformed, from its encoders: the chain.
    J1_t2 = records[1].T_world_holder
    T_ref_world_2 = se3.inverse(J1_t2)
    kw = {"sigma_translation": cfg.sigma_translation, "sigma_rotation": cfg.sigma_rotation}
    obs = [
        GraspObservation(T_object_grasp=steps[0].grasp.T_object_grasp, T_ref_grasp=np.eye(4),
                         T_ref_grasp_commanded=T_ref_world_2 @ records[0].T_world_grasp_commanded
                         @ se3.inverse(records[0].T_world_grasp) @ J1_t2,
                         arm=steps[0].arm, **kw),
        GraspObservation(T_object_grasp=steps[1].grasp.T_object_grasp,
                         T_ref_grasp=T_ref_world_2 @ records[1].T_world_grasp,
                         T_ref_grasp_commanded=T_ref_world_2 @ records[1].T_world_grasp_commanded,
                         arm=steps[1].arm, **kw),
    ]
    T_true = se3.inverse(records[1].T_world_holder_true) @ records[1].T_world_object_true
    slip = np.zeros(2)
    # Grasp k >= 3 is chained through the hand that holds the object from t(k-1) to t(k): the
    # previous grasp's; the slip is the largest motion of the object in such a hand.
    for k in range(2, len(records)):
        T_ref_world_k = obs[k - 1].T_ref_grasp @ se3.inverse(records[k].T_world_holder)
        obs.append(GraspObservation(
            T_object_grasp=steps[k].grasp.T_object_grasp,
            T_ref_grasp=T_ref_world_k @ records[k].T_world_grasp,
            T_ref_grasp_commanded=T_ref_world_k @ records[k].T_world_grasp_commanded,
            arm=steps[k].arm, **kw))
        held_before = (se3.inverse(records[k - 1].T_world_grasp_true)
                       @ records[k - 1].T_world_object_true)
        held_at = se3.inverse(records[k].T_world_holder_true) @ records[k].T_world_object_true
        slip = np.maximum(slip, motion_of(held_before, held_at))
    return obs, T_true, slip

