"""A kinematic model of conforming grasps: the fast ground-truth generator.

No dynamics and no MuJoCo: each grasp ends where the flat pads force it to. Grasp 1 is
position-controlled — the jaw goes where it is commanded and the object, pushed by the pads,
conforms to it (its pinned coordinates relative to the jaw become exact; spin about the jaw axis
and the slide in the pad plane keep the placement error). Grasps 2..n are commanded at the
planned pose relative to the hand holding the object and conform by admittance: the jaw tilts
onto the true jaw axis and slides along it until both pads touch. Encoder-level measurement
noise then enters the pinned components.

All poses are in one reference frame in which the object does not move between grasps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from estimator import GraspObservation, MeasuredGrasp, kernels, observations_from_arrays, se3
from estimator.measurement import PINNED
from sim.errors import SimConfigError

__all__ = [
    "HandoverReadings",
    "KinematicConfig",
    "KinematicTrial",
    "draw_errors",
    "free_part",
    "simulate_grasps",
    "simulate_handover_readings",
    "simulate_trials",
]

_PINNED = list(PINNED)


@dataclass(frozen=True)
class KinematicConfig:
    """Uncertainties of a kinematic trial.

    Attributes:
        placement_sigma_position: Std of each component of the planner's error on the object
            position (object body frame), m.
        placement_sigma_rotation: Std of each component of the planner's error on the object
            orientation (rotation vector, object body frame), rad.
        noise_translation: Std of the measured jaw offset along its axis, m (0: noise-free).
        noise_rotation: Std of each measured pad-tilt angle, rad (0: noise-free).
        sigma_translation: The std the observations declare to the estimator, m.
        sigma_rotation: The tilt std the observations declare, rad.
        arms: Arm names assigned to the grasps in turn (the hands alternate in a handover).
    """

    placement_sigma_position: float = 0.005
    placement_sigma_rotation: float = math.radians(3.0)
    noise_translation: float = 2e-4
    noise_rotation: float = math.radians(0.1)
    sigma_translation: float = 2e-4
    sigma_rotation: float = math.radians(0.1)
    arms: tuple[str, ...] = ("a", "b")

    def __post_init__(self) -> None:
        for name in ("placement_sigma_position", "placement_sigma_rotation",
                     "noise_translation", "noise_rotation"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise SimConfigError(f"KinematicConfig.{name} must be >= 0, got {value!r}")
        for name in ("sigma_translation", "sigma_rotation"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise SimConfigError(f"KinematicConfig.{name} must be > 0, got {value!r}")
        if not self.arms:
            raise SimConfigError("KinematicConfig.arms must name at least one arm")


@dataclass(frozen=True, eq=False)
class KinematicTrial:
    """The observations of one simulated regrasp sequence and the truth behind them.

    Attributes:
        observations: One :class:`estimator.GraspObservation` per grasp, in the reference frame.
        T_ref_object_true: ``(4, 4)``, the object pose during the regrasps (after grasp 1 pushed
            it flat), metres.
        T_ref_object_placed: ``(4, 4)``, the true pose before grasp 1.
        T_ref_object_assumed: ``(4, 4)``, the pose the planner believed.
        T_ref_grasp_true: ``(N, 4, 4)``, the noise-free conformed jaw poses.
        T_ref_grasp_commanded: ``(N, 4, 4)``, the jaw poses before conforming.
    """

    observations: tuple[GraspObservation, ...]
    T_ref_object_true: np.ndarray
    T_ref_object_placed: np.ndarray
    T_ref_object_assumed: np.ndarray
    T_ref_grasp_true: np.ndarray
    T_ref_grasp_commanded: np.ndarray


def free_part(E: np.ndarray) -> np.ndarray:
    """The motion a grasp cannot see in a relative jaw pose ``E`` (grasp frame, metres).

    Returns ``(4, 4)``: the twist of ``E``'s rotation about the jaw axis y and its translation in
    the pad plane (x, z); its logarithm has ``omega_x = omega_z = v_y = 0`` exactly. One pose of
    :func:`estimator.kernels.free_part`.
    """
    return kernels.free_part(np.asarray(E, dtype=float).reshape(1, 4, 4))[0]


def draw_errors(
    rng: np.random.Generator, n_grasps: int, config: KinematicConfig | None = None, *,
    placement: bool = True,
) -> tuple[np.ndarray | None, np.ndarray]:
    """One trial's random errors, drawn in :func:`simulate_grasps`' order.

    Args:
        rng: Source of the draws.
        n_grasps: Grasps of the trial.
        config: The sigmas; default :class:`KinematicConfig`.
        placement: Whether to draw the planner's placement error (``False`` when the believed
            pose is given).

    Returns:
        ``(xi, noise)``: the placement error ``(6,)`` ``[omega, v]`` (rad, m; object body
        frame: the believed pose is ``T_placed @ exp(xi)``), or ``None``; and the measurement
        noise ``(n_grasps, 3)`` of the pinned components ``[omega_x, omega_z, v_y]`` (rad, rad,
        m; grasp frame).
    """
    cfg = config or KinematicConfig()
    xi = None
    if placement:
        xi = np.concatenate([
            rng.normal(scale=cfg.placement_sigma_rotation, size=3),
            rng.normal(scale=cfg.placement_sigma_position, size=3),
        ])
    noise_std = np.array([cfg.noise_rotation, cfg.noise_rotation, cfg.noise_translation])
    return xi, rng.normal(size=(n_grasps, 3)) * noise_std


def simulate_grasps(
    T_object_grasps: np.ndarray,
    rng: np.random.Generator,
    *,
    T_ref_object_placed: np.ndarray | None = None,
    T_ref_object_assumed: np.ndarray | None = None,
    config: KinematicConfig | None = None,
) -> KinematicTrial:
    """Simulate one regrasp sequence kinematically and return what the robot would measure.

    Args:
        T_object_grasps: ``(N, 4, 4) float``, planned jaw poses in the object frame (metres),
            in execution order.
        rng: Source of the placement error (when ``T_ref_object_assumed`` is not given) and of
            the measurement noise (:func:`draw_errors`).
        T_ref_object_placed: ``(4, 4)``, true object pose before grasp 1 (default identity).
        T_ref_object_assumed: ``(4, 4)``, the pose the planner believed; default: the placed pose
            perturbed by ``exp(xi)``, ``xi`` drawn from the config's placement sigmas.
        config: Uncertainties; default :class:`KinematicConfig`.

    Returns:
        The :class:`KinematicTrial` (the same as :func:`simulate_trials` on this trial's
        draws, to rounding).
    """
    cfg = config or KinematicConfig()
    T_og = np.asarray(T_object_grasps, dtype=float).reshape(-1, 4, 4)
    T_placed = se3.validate_pose(
        np.eye(4) if T_ref_object_placed is None else T_ref_object_placed, "T_ref_object_placed"
    )
    xi, noise = draw_errors(rng, len(T_og), cfg, placement=T_ref_object_assumed is None)
    if xi is None:
        T_assumed = se3.validate_pose(T_ref_object_assumed, "T_ref_object_assumed")
    else:
        T_assumed = T_placed.dot(se3.exp(xi))

    # Scalar code, one trial (the batch form is simulate_trials, tested equal to it): numpy's
    # per-call overhead on one trial would be most of the time of the array form.
    # Grasp 1: the jaw stays where commanded, the object moves within the pinned coordinates.
    T_cmd = T_assumed.dot(T_og[0])
    F = free_part(se3.inverse(T_cmd).dot(T_placed).dot(T_og[0]))
    T_true = T_cmd.dot(F).dot(se3.inverse(T_og[0]))

    observations: list[GraspObservation] = []
    truths, commands = [], []
    for k, T_object_grasp in enumerate(T_og):
        T_ref_contact = T_true.dot(T_object_grasp)
        if k == 0:
            T_real = T_cmd
        else:
            prev = observations[-1]
            T_cmd = prev.T_ref_grasp.dot(prev.T_grasp_object).dot(T_object_grasp)
            n_true = T_ref_contact[:3, 1]
            T_real = np.eye(4)
            T_real[:3, :3] = _tilt_one(T_cmd[:3, :3], n_true)
            T_real[:3, 3] = T_cmd[:3, 3] + n_true * n_true.dot(T_ref_contact[:3, 3] - T_cmd[:3, 3])
        # Noise enters the pinned tangent coordinates, so that the model's residual at the
        # truth is exactly the drawn noise; the free coordinates are kept as conformed.
        xi_k = se3.log(se3.inverse(T_ref_contact).dot(T_real))
        xi_k[_PINNED] = noise[k]
        observations.append(
            GraspObservation(
                T_object_grasp=T_object_grasp,
                T_ref_grasp=T_ref_contact.dot(se3.exp(xi_k)),
                T_ref_grasp_commanded=T_cmd,
                sigma_translation=cfg.sigma_translation,
                sigma_rotation=cfg.sigma_rotation,
                arm=cfg.arms[k % len(cfg.arms)],
            )
        )
        truths.append(T_real)
        commands.append(T_cmd)
    return KinematicTrial(
        observations=tuple(observations),
        T_ref_object_true=T_true,
        T_ref_object_placed=T_placed,
        T_ref_object_assumed=T_assumed,
        T_ref_grasp_true=np.array(truths),
        T_ref_grasp_commanded=np.array(commands),
    )


def _tilt_one(R_cmd: np.ndarray, n_true: np.ndarray) -> np.ndarray:
    """Smallest rotation of the jaw ``R_cmd`` that puts its y axis on ``n_true``."""
    # Scalar arithmetic: np.cross and np.r_ cost tens of µs on three numbers.
    (y0, y1, y2), (n0, n1, n2) = R_cmd[:, 1].tolist(), n_true.tolist()
    a0, a1, a2 = y1 * n2 - y2 * n1, y2 * n0 - y0 * n2, y0 * n1 - y1 * n0  # y x n
    s = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    if s < 1e-15:
        return R_cmd
    k = math.atan2(s, y0 * n0 + y1 * n1 + y2 * n2) / s
    return se3.exp(np.array([a0 * k, a1 * k, a2 * k, 0.0, 0.0, 0.0]))[:3, :3].dot(R_cmd)


def _check_poses(T: object, name: str) -> np.ndarray:
    """``T`` as a ``(B, 4, 4)`` stack of rigid transforms, or the error of its first bad one."""
    A = se3.validate_poses(T, name)
    if A.ndim != 3:
        raise SimConfigError(f"{name} must have shape (B, 4, 4), got {A.shape}")
    return A


def _tilt_many(R_cmd: np.ndarray, n_true: np.ndarray) -> np.ndarray:
    """Smallest rotations ``(B, 3, 3)`` of the jaws ``R_cmd`` putting their y axes on ``n_true``."""
    y = R_cmd[:, :, 1]
    a = kernels.cross(y, n_true)
    s = np.sqrt(np.sum(a * a, axis=1))
    angle = np.arctan2(s, np.sum(y * n_true, axis=1))
    k = np.divide(angle, s, out=np.zeros(s.shape), where=s >= 1e-15)
    xi = np.zeros((len(s), 6))
    xi[:, :3] = a * k[:, None]
    return kernels.se3_exp(xi)[:, :3, :3] @ R_cmd


def simulate_trials(
    T_object_grasps: np.ndarray,
    T_ref_object_placed: np.ndarray,
    T_ref_object_assumed: np.ndarray,
    pinned_noise: np.ndarray,
    *,
    config: KinematicConfig | None = None,
) -> tuple[KinematicTrial, ...]:
    """Simulate ``B`` independent regrasp sequences at once, from their drawn errors.

    The model of :func:`simulate_grasps` in array operations over the trials (a Monte Carlo
    study's chunk costs little more than one trial); the random errors come in as arrays
    (:func:`draw_errors`), so the trials are a deterministic function of them.

    Args:
        T_object_grasps: ``(N, 4, 4)``, planned jaw poses in the object frame (metres), in
            execution order, shared by the trials.
        T_ref_object_placed: ``(B, 4, 4)``, each trial's true object pose before grasp 1.
        T_ref_object_assumed: ``(B, 4, 4)``, the pose the planner believed.
        pinned_noise: ``(B, N, 3)``, measurement noise of ``[omega_x, omega_z, v_y]`` of each
            grasp (rad, rad, m; grasp frame).
        config: The declared sigmas and the arms; default :class:`KinematicConfig` (its
            placement and noise sigmas are not used: the errors are given).

    Returns:
        One :class:`KinematicTrial` per trial.

    Raises:
        SimConfigError: A shape that does not match.
        estimator.InvalidPoseError: A pose that is not a rigid transform (named with its index).
    """
    cfg = config or KinematicConfig()
    T_og = _check_poses(T_object_grasps, "T_object_grasps")
    T_placed = _check_poses(T_ref_object_placed, "T_ref_object_placed")
    T_assumed = _check_poses(T_ref_object_assumed, "T_ref_object_assumed")
    B, N = len(T_placed), len(T_og)
    noise = np.asarray(pinned_noise, dtype=float)
    if T_assumed.shape[0] != B or noise.shape != (B, N, 3):
        raise SimConfigError(
            f"{B} placed poses need {B} assumed poses and noise of shape ({B}, {N}, 3), got "
            f"{T_assumed.shape[0]} and {noise.shape}"
        )
    T_go = kernels.inverse(T_og)

    # Grasp 1: the jaw stays where commanded, the object moves within the pinned coordinates.
    T_cmd = T_assumed @ T_og[0]
    F = kernels.free_part(kernels.inverse(T_cmd) @ T_placed @ T_og[0])
    T_true = T_cmd @ F @ T_go[0]

    real = np.empty((B, N, 4, 4))
    commanded = np.empty((B, N, 4, 4))
    measured = np.empty((B, N, 4, 4))
    for k in range(N):
        T_ref_contact = T_true @ T_og[k]
        if k == 0:
            T_real = T_cmd
        else:
            T_cmd = measured[:, k - 1] @ T_go[k - 1] @ T_og[k]
            n_true = T_ref_contact[:, :3, 1]
            T_real = np.zeros((B, 4, 4))
            T_real[:, :3, :3] = _tilt_many(T_cmd[:, :3, :3], n_true)
            p_cmd = T_cmd[:, :3, 3]
            slide = np.sum(n_true * (T_ref_contact[:, :3, 3] - p_cmd), axis=1)
            T_real[:, :3, 3] = p_cmd + n_true * slide[:, None]
            T_real[:, 3, 3] = 1.0
        # Noise enters the pinned tangent coordinates, so that the model's residual at the
        # truth is exactly the drawn noise; the free coordinates are kept as conformed.
        xi = kernels.se3_log(kernels.inverse(T_ref_contact) @ T_real)
        xi[:, _PINNED] = noise[:, k]
        measured[:, k] = T_ref_contact @ kernels.se3_exp(xi)
        real[:, k], commanded[:, k] = T_real, T_cmd
    observations = observations_from_arrays(
        T_og, measured, commanded, sigma_translation=cfg.sigma_translation,
        sigma_rotation=cfg.sigma_rotation, arms=[cfg.arms[k % len(cfg.arms)] for k in range(N)],
    )
    return tuple(
        KinematicTrial(
            observations=observations[b],
            T_ref_object_true=T_true[b],
            T_ref_object_placed=T_placed[b],
            T_ref_object_assumed=T_assumed[b],
            T_ref_grasp_true=real[b],
            T_ref_grasp_commanded=commanded[b],
        )
        for b in range(B)
    )


@dataclass(frozen=True, eq=False)
class HandoverReadings:
    """A carried-object regrasp sequence as two arms would log it, with the truth behind it.

    Attributes:
        measured: One :class:`estimator.MeasuredGrasp` per grasp: jaw readings in each arm's
            base frame, and for ``k > 0`` the holding hand's reading when grasp ``k`` closed.
        T_world_base: ``(4, 4)`` base pose of each arm *as believed* (the true one composed with
            the bias, if any), metres.
        T_world_base_true: The true base poses.
        T_world_objects: ``(N, 4, 4)`` true object pose in the world at each grasp, metres.
        T_world_jaws: ``(N, 4, 4)`` true conformed jaw pose in the world at each grasp.
        trial: The underlying :class:`KinematicTrial` (object at rest in its reference frame).
    """

    measured: tuple[MeasuredGrasp, ...]
    T_world_base: dict[str, np.ndarray]
    T_world_base_true: dict[str, np.ndarray]
    T_world_objects: np.ndarray
    T_world_jaws: np.ndarray
    trial: KinematicTrial


def simulate_handover_readings(
    T_object_grasps: np.ndarray,
    rng: np.random.Generator,
    T_world_base_true: dict[str, np.ndarray],
    *,
    T_world_object_placed: np.ndarray | None = None,
    config: KinematicConfig | None = None,
    reading_sigma_translation: float = 2e-4,
    reading_sigma_rotation: float = math.radians(0.1),
    carry_sigma_position: float = 0.1,
    bias: tuple[str, np.ndarray] | None = None,
) -> HandoverReadings:
    """Simulate a handover sequence in which the holding hand carries the object between grasps.

    The generative model of :func:`estimator.estimate_handover`: :func:`simulate_grasps` gives
    the conformed jaws with the object at rest (pinned conformance noise from ``config``); before
    each later grasp the holding hand carries the object by a random rigid motion (uniform
    rotation, Gaussian translation of ``carry_sigma_position`` per axis); every base-frame
    reading (grasp and holder) gets independent 6-DoF body noise. Arms alternate as in
    ``config.arms``.

    Args:
        T_object_grasps: ``(N, 4, 4)`` planned jaw poses in the object frame, metres.
        rng: Source of every random draw.
        T_world_base_true: ``(4, 4)`` true base pose of each arm named in ``config.arms``.
        T_world_object_placed: ``(4, 4)`` true object pose in the world before grasp 1 (default
            a random orientation at ``(0.4, 0, 0.3)`` m).
        config: Placement and conformance noise; default :class:`KinematicConfig`.
        reading_sigma_translation: Std of each translation component of every reading, m.
        reading_sigma_rotation: Std of each rotation component of every reading, rad.
        carry_sigma_position: Std of each component of a carry's translation, m.
        bias: ``(arm, T_bias)``: that arm's base is believed at ``T_bias @ T_world_base_true``.

    Returns:
        The :class:`HandoverReadings`.

    Raises:
        SimConfigError: A negative sigma, or an arm of ``config.arms`` with no base pose.
    """
    from scipy.spatial.transform import Rotation

    cfg = config or KinematicConfig()
    for name, value in (("reading_sigma_translation", reading_sigma_translation),
                        ("reading_sigma_rotation", reading_sigma_rotation),
                        ("carry_sigma_position", carry_sigma_position)):
        if not (math.isfinite(value) and value >= 0):
            raise SimConfigError(f"{name} must be >= 0, got {value!r}")
    missing = sorted(set(cfg.arms) - set(T_world_base_true))
    if missing:
        raise SimConfigError(f"arms {missing} have no base pose in T_world_base_true")
    if T_world_object_placed is None:
        T_world_object_placed = se3.make_pose(Rotation.random(random_state=rng).as_matrix(),
                                              [0.4, 0.0, 0.3])
    trial = simulate_grasps(T_object_grasps, rng, T_ref_object_placed=T_world_object_placed,
                            config=cfg)
    sigma = np.r_[[reading_sigma_rotation] * 3, [reading_sigma_translation] * 3]

    def read(arm: str, T_world_jaw: np.ndarray) -> np.ndarray:
        noise = se3.exp(rng.normal(size=6) * sigma)
        return se3.inverse(T_world_base_true[arm]) @ T_world_jaw @ noise

    motion = np.eye(4)
    measured, objects, jaws = [], [], []
    for k, obs in enumerate(trial.observations):
        arm, holder = cfg.arms[k % len(cfg.arms)], None
        if k > 0:
            # The object rides in the hand of grasp k-1 until grasp k closes.
            motion = se3.make_pose(Rotation.random(random_state=rng).as_matrix(),
                                   rng.normal(scale=carry_sigma_position, size=3)) @ motion
            holding = cfg.arms[(k - 1) % len(cfg.arms)]
            holder = read(holding, motion @ trial.observations[k - 1].T_ref_grasp)
        objects.append(motion @ trial.T_ref_object_true)
        jaws.append(motion @ obs.T_ref_grasp)
        measured.append(MeasuredGrasp(obs.T_object_grasp, arm, read(arm, jaws[-1]), holder,
                                      sigma_translation=obs.sigma_translation,
                                      sigma_rotation=obs.sigma_rotation))
    believed = dict(T_world_base_true)
    if bias is not None:
        believed[bias[0]] = bias[1] @ T_world_base_true[bias[0]]
    return HandoverReadings(tuple(measured), believed, dict(T_world_base_true),
                            np.array(objects), np.array(jaws), trial)
