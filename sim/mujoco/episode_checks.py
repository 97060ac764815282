"""Checks after a MuJoCo episode that catch a wrong pose the encoders alone cannot show.

Issue 11, class 8: episodes reported ``SUCCESS`` with the estimate 0.5-1 mm or 12 deg off.
Measured against MuJoCo's truth (``docs/simulation.md``), two mechanisms, neither visible in the
estimate's residuals because three grasps leave no redundancy in position:

* **pads not flat on the planned faces.** L bar, seed 100030, 5 mm / 5 deg placement error: the
  table yaw was 13.8 deg, grasp 1 closed by position control on the bar's edges at 27.9 mm
  instead of its 25 mm, and grasp 3 on edges at 29.8 mm; the three readings agreed with an
  object turned 12.6 deg (chi-square 0.88). The finger encoders show it: on its faces a jaw
  closes to the planned width (within 0.02 mm in every good episode).
* **the object sliding in the holding hand between two readings.** Diamond L, seed 100043, no
  placement error: after grasp 2, while hand ``b`` carried the object to handover 3, it crept
  0.58 mm along ``b``'s pads (a free direction of ``b``'s grasp); the chain through ``b``'s
  readings then put grasp 3 0.48 mm off and the estimate 0.47 mm off. The pads sense it: the
  tangential velocity of the object relative to the pad at the holder's contacts, integrated
  between the readings, is what a tactile slip sensor measures (:class:`PadSlideMonitor`, the
  simulated sensor; it reads contact velocities, never the object's pose).

:func:`check_episode` compares them with their tolerances
(:class:`sim.mujoco.episode_types.EpisodeConfig` ``check_width_tolerance``,
``check_slide_tolerance`` and ``check_turn_tolerance``) and
:func:`sim.mujoco.episode.run_episode` ends the episode ``OFF_FACE`` or ``SLIPPED`` instead of
``SUCCESS``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from planning.plan import RegraspPlan
from sim.mujoco.episode_types import EpisodeConfig, GraspRecord, Outcome
from sim.mujoco.scene import SceneIndex

__all__ = ["EpisodeChecks", "PadSlideMonitor", "check_episode"]


class PadSlideMonitor:
    """A simulated tactile slip sensor on every pad: the object's slide along each hand's pads.

    Called after every physics step (compose it with the episode's ``on_step``). Every
    ``every`` steps it takes, per arm, the mean over that arm's pad contacts with the object of
    the tangential velocity of the object relative to the pad at the contact point, and
    integrates it over time in the hand's frame: ``slide(arm, t0, t1)`` is the net slide
    between two times. While the pads touch the object it also integrates the object's angular
    velocity relative to the hand, in the hand's frame: ``turn(arm, t0, t1)`` is the net
    rotational slip (small angles add as vectors).

    Args:
        arms: The arm prefixes (the scene of :func:`sim.mujoco.scene.cell_xml`: arms ``a_``,
            ``b_`` and a body ``object``); the model is the one of the first call.
        every: Sampling period in physics steps.
    """

    def __init__(self, arms: Sequence[str] = ("a", "b"), every: int = 5) -> None:
        self.arms = tuple(arms)
        self.every = every
        self._steps = 0
        self.times: list[float] = [0.0]
        self.cumulative = {a: [np.zeros(3)] for a in self.arms}
        self.cumulative_turn = {a: [np.zeros(3)] for a in self.arms}
        self.object_body = -1

    def _setup(self, model: mujoco.MjModel) -> None:
        self.object_body = model.body("object").id
        self.pad_body: dict[int, int] = {}
        self.arm_of: dict[int, str] = {}
        self.frame_body: dict[str, int] = {}
        for a in self.arms:
            pads = SceneIndex.of(model, a + "_").pad_geoms
            for g in pads:
                self.pad_body[int(g)] = int(model.geom_bodyid[g])
                self.arm_of[int(g)] = a
            self.frame_body[a] = int(model.body_parentid[model.geom_bodyid[pads[0]]])

    @staticmethod
    def _velocity(model, data, body: int, sample: dict[int, np.ndarray]) -> np.ndarray:
        """``(6,)`` ``[omega, v]`` of ``body`` (world frame, at its origin), once per sample."""
        vel = sample.get(body)
        if vel is None:
            vel = sample[body] = np.zeros(6)
            mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_XBODY, body, vel, 0)
        return vel

    def _point_velocity(self, model, data, body: int, p: np.ndarray,
                        sample: dict[int, np.ndarray]) -> np.ndarray:
        vel = self._velocity(model, data, body, sample)
        return vel[3:] + np.cross(vel[:3], p - data.xpos[body])

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Sample the pads' contacts after a physics step (every ``every``-th call)."""
        if self.object_body < 0:
            self._setup(model)
        self._steps += 1
        if self._steps % self.every:
            return
        slides: dict[str, list[np.ndarray]] = {a: [] for a in self.arms}
        pad_of: dict[str, int] = {}
        sample: dict[int, np.ndarray] = {}  # each body's velocity at this sample
        for c in data.contact[: data.ncon]:
            g1, g2 = int(c.geom1), int(c.geom2)
            b1, b2 = int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])
            pad = g1 if b2 == self.object_body else g2 if b1 == self.object_body else None
            if pad is None or pad not in self.pad_body:
                continue
            arm = self.arm_of[pad]
            pad_of[arm] = pad
            p = np.asarray(c.pos)
            v = (self._point_velocity(model, data, self.object_body, p, sample)
                 - self._point_velocity(model, data, self.pad_body[pad], p, sample))
            n = np.asarray(c.frame[:3])
            # In the hand's frame (both fingers only translate in it): the net slide survives
            # the hand's own motion and back-and-forth vibration cancels.
            R = data.xmat[self.frame_body[arm]].reshape(3, 3)
            slides[arm].append(R.T @ (v - (v @ n) * n))
        dt = self.every * model.opt.timestep
        self.times.append(float(data.time))
        for a in self.arms:
            step = np.mean(slides[a], axis=0) * dt if slides[a] else np.zeros(3)
            self.cumulative[a].append(self.cumulative[a][-1] + step)
            turn = np.zeros(3)
            if a in pad_of:
                # The fingers only translate in the hand: a pad turns with the hand.
                w = (self._velocity(model, data, self.object_body, sample)[:3]
                     - self._velocity(model, data, self.pad_body[pad_of[a]], sample)[:3])
                R = data.xmat[self.frame_body[a]].reshape(3, 3)
                turn = R.T @ w * dt
            self.cumulative_turn[a].append(self.cumulative_turn[a][-1] + turn)

    def slide(self, arm: str, t0: float, t1: float) -> float:
        """Sliding distance of the object along ``arm``'s pads between ``t0`` and ``t1``, m."""
        return self._net(self.cumulative[arm], t0, t1)

    def turn(self, arm: str, t0: float, t1: float) -> float:
        """Rotational slip of the object in ``arm``'s pads between ``t0`` and ``t1``, rad."""
        return self._net(self.cumulative_turn[arm], t0, t1)

    def _net(self, cumulative: list[np.ndarray], t0: float, t1: float) -> float:
        c = np.asarray(cumulative)
        t = np.asarray(self.times)
        d = [np.interp(t1, t, c[:, i]) - np.interp(t0, t, c[:, i]) for i in range(3)]
        return float(np.linalg.norm(d))


def compose(*steps: Callable[[mujoco.MjModel, mujoco.MjData], None] | None
            ) -> Callable[[mujoco.MjModel, mujoco.MjData], None]:
    """One ``on_step`` that calls each of ``steps`` (``None`` skipped) in order."""
    calls = [s for s in steps if s is not None]

    def on_step(model: mujoco.MjModel, data: mujoco.MjData) -> None:
        for s in calls:
            s(model, data)

    return on_step


@dataclass(frozen=True)
class EpisodeChecks:
    """What the post-episode checks measured (no MuJoCo pose truth in any of it).

    Attributes:
        width_error: ``(N,)`` per grasp, measured finger opening (encoders) minus the planned
            grasp width, m, the larger of the openings when its readings are used (grasp 1:
            as the holder at grasp 2; grasp k > 1: at its own reading and as the holder at the
            next).
        holder_slide: ``(N,)`` per grasp, the object's slide along the holding hand's pads
            between the previous reading and this grasp's reading, m (0 for grasp 1: the
            reference is taken at grasp 2 and the chain runs through the holder from there).
        holder_turn: ``(N,)`` the same for the object's rotational slip in the holding hand's
            pads, rad.
        outcome: ``None`` if every check passed, else ``Outcome.OFF_FACE`` or
            ``Outcome.SLIPPED``.
        message: Why, in words ("" if passed).
    """

    width_error: np.ndarray
    holder_slide: np.ndarray
    holder_turn: np.ndarray
    outcome: Outcome | None
    message: str


def reading_time(record: GraspRecord, cfg: EpisodeConfig) -> float:
    """Simulation time of a grasp's reading: the end of its closing plus the settle wait, s."""
    return float(record.times[-1]) + cfg.settle_time if len(record.times) else 0.0


def check_episode(records: Sequence[GraspRecord], plan: RegraspPlan,
                  monitor: PadSlideMonitor | None, cfg: EpisodeConfig) -> EpisodeChecks:
    """Check the completed grasps: pads on the planned faces, no slide between readings.

    Args:
        records: The episode's grasp records (execution order).
        plan: The executed plan (planned widths).
        monitor: The pad slide sensor that ran through the episode, or ``None`` (no slide
            check).
        cfg: Tolerances ``check_width_tolerance``, ``check_slide_tolerance`` and
            ``check_turn_tolerance``.
    """
    n = len(records)
    # Each grasp's width when its reading is used: grasp 1 at t2 (the reference is taken
    # then, with the object seated in hand a after the lift), grasp k > 1 at its own reading
    # and, as the holder, at the next one (the chain runs through it).
    width = np.zeros(n)
    for k in range(n):
        planned = plan.steps[k].grasp.width
        used = [records[k].width] if k > 0 else []
        if k + 1 < n and records[k + 1].holder_width is not None:
            used.append(records[k + 1].holder_width)
        width[k] = max((w - planned for w in used), key=abs, default=0.0)
    slide, turn = np.zeros(n), np.zeros(n)
    if monitor is not None:
        # Readings 2 and 3 are chained through the holder from grasp 2's reading on.
        for k in range(2, n):
            holder = records[k].holder
            if holder is not None:
                t0, t1 = reading_time(records[k - 1], cfg), reading_time(records[k], cfg)
                slide[k] = monitor.slide(holder, t0, t1)
                turn[k] = monitor.turn(holder, t0, t1)
    off = np.flatnonzero(np.abs(width) > cfg.check_width_tolerance)
    if len(off):
        k = int(off[0])
        planned = plan.steps[k].grasp.width
        return EpisodeChecks(width, slide, turn, Outcome.OFF_FACE,
                             f"grasp {k + 1} held the object at {(planned + width[k]) * 1e3:.2f} "
                             f"mm, planned {planned * 1e3:.2f} mm: its pads are not flat on the "
                             f"planned faces (an edge or another face)")
    sensed = ((slide, cfg.check_slide_tolerance, lambda x: f"sliding {x * 1e3:.3f} mm"),
              (turn, cfg.check_turn_tolerance, lambda x: f"turning {np.degrees(x):.3f} deg"))
    for values, tolerance, what in sensed:
        over = np.flatnonzero(values > tolerance)
        if len(over):
            k = int(over[0])
            return EpisodeChecks(width, slide, turn, Outcome.SLIPPED,
                                 f"the pads of arm {records[k].holder!r} sensed the object "
                                 f"{what(values[k])} between the readings of grasps {k} and "
                                 f"{k + 1}")
    return EpisodeChecks(width, slide, turn, None, "")
