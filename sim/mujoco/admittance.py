"""The admittance law of the paper's eq. (2), as a pure discrete-time step.

    M (xdd_p - xdd_d) + B (xd_p - xd_d) + K (x_p - x_d) = f + f_d

``x_d`` is the desired (planned) pose of the receiving hand's TCP, ``x_p`` the compliant pose
that is sent to the robot, ``f`` the external wrench on the hand and ``f_d`` the target wrench
(zero in the paper: the hand must not push the object). The law is written for the *offset*
``e = x_p - x_d``, which is what a position-controlled robot adds to its nominal trajectory::

    M e'' + B e' + K e = f + f_d

Coordinates, six of them, rotation first as in the project's ``[omega, v]`` tangent:
``e = [theta, p]`` with ``theta`` (rad) the rotation vector of the compliant orientation in the
desired TCP frame and ``p`` (m) the compliant origin in the desired TCP frame, so that
``T_desired_compliant = [[exp(theta), p], [0, 1]]``. The wrench is ``[torque (N·m) about the
TCP, force (N)]`` expressed in the same frame. Using the rotation vector as the rotational
coordinate keeps the law linear (and its exact discretisation valid); it differs from integrating
the body angular velocity only at second order in the angle, and not at all for a rotation about
a fixed axis.

The discretisation is exact for a wrench held constant over the step (zero-order hold): the
transition matrices ``exp(A dt)`` are precomputed once per law, so a step is two small
matrix-vector products, unconditionally stable for any ``dt``.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from sim.errors import AdmittanceParameterError

__all__ = ["AdmittanceLaw", "AdmittanceParams", "AdmittanceState", "RestWindow", "WrenchFilter"]


def _as_matrix(value: object, name: str) -> np.ndarray:
    A = np.asarray(value, dtype=float)
    if A.shape == (6,):
        A = np.diag(A)
    if A.shape != (6, 6) or not np.all(np.isfinite(A)):
        raise AdmittanceParameterError(
            f"{name} must be a finite (6,) diagonal or (6, 6) matrix, got {np.asarray(value)!r}"
        )
    if np.max(np.abs(A - A.T)) > 1e-12 * max(1.0, float(np.max(np.abs(A)))):
        raise AdmittanceParameterError(f"{name} must be symmetric, got {A.tolist()}")
    A = 0.5 * (A + A.T)
    A.setflags(write=False)
    return A


@dataclass(frozen=True, eq=False)
class AdmittanceParams:
    """Virtual inertia, damping and stiffness of the 6-D admittance ``[rotation, translation]``.

    Attributes:
        M: ``(6, 6)`` symmetric positive definite: rotational inertia (kg·m², top-left 3x3) and
            mass (kg, bottom-right 3x3). A ``(6,)`` vector is taken as the diagonal.
        B: ``(6, 6)`` symmetric positive semi-definite damping (N·m·s/rad, N·s/m).
        K: ``(6, 6)`` symmetric positive semi-definite stiffness (N·m/rad, N/m). A zero row
            makes that direction a pure damper (it drifts with a constant wrench).

    Raises:
        AdmittanceParameterError: On a bad shape, asymmetry or a non-definite matrix.
    """

    M: np.ndarray
    B: np.ndarray
    K: np.ndarray

    def __post_init__(self) -> None:
        for name in ("M", "B", "K"):
            object.__setattr__(self, name, _as_matrix(getattr(self, name), name))
        if np.min(np.linalg.eigvalsh(self.M)) <= 0:
            raise AdmittanceParameterError(f"M must be positive definite, got {self.M.tolist()}")
        for name in ("B", "K"):
            A = getattr(self, name)
            if np.min(np.linalg.eigvalsh(A)) < -1e-12 * max(1.0, float(np.max(np.abs(A)))):
                raise AdmittanceParameterError(
                    f"{name} must be positive semi-definite, got {A.tolist()}"
                )

    @classmethod
    def from_natural(
        cls,
        *,
        mass: float,
        inertia: float,
        stiffness: float,
        stiffness_rotation: float,
        damping_ratio: float = 1.0,
        damping_ratio_rotation: float | None = None,
    ) -> AdmittanceParams:
        """Diagonal isotropic parameters with damping set by a damping ratio.

        ``B = 2 zeta sqrt(K M)`` per axis; with ``K = 0`` the damping is ``2 zeta M`` (a
        pure damper whose velocity decays at rate ``2 zeta`` 1/s).

        Args:
            mass: Translational virtual mass, kg.
            inertia: Rotational virtual inertia, kg·m².
            stiffness: Translational stiffness, N/m (0 for a pure damper).
            stiffness_rotation: Rotational stiffness, N·m/rad.
            damping_ratio: Translational damping ratio zeta.
            damping_ratio_rotation: Rotational damping ratio (default: ``damping_ratio``).

        Returns:
            The :class:`AdmittanceParams`.
        """
        zr = damping_ratio if damping_ratio_rotation is None else damping_ratio_rotation
        for name, value in (("mass", mass), ("inertia", inertia), ("stiffness", stiffness),
                            ("stiffness_rotation", stiffness_rotation),
                            ("damping_ratio", damping_ratio), ("damping_ratio_rotation", zr)):
            if not (math.isfinite(value) and value >= 0):
                raise AdmittanceParameterError(f"{name} must be finite and >= 0, got {value!r}")

        def damping(k: float, m: float, z: float) -> float:
            return 2.0 * z * (math.sqrt(k * m) if k > 0 else m)

        m = np.r_[np.full(3, inertia), np.full(3, mass)]
        k = np.r_[np.full(3, stiffness_rotation), np.full(3, stiffness)]
        b = np.r_[np.full(3, damping(stiffness_rotation, inertia, zr)),
                  np.full(3, damping(stiffness, mass, damping_ratio))]
        return cls(M=m, B=b, K=k)

    @property
    def damping_ratio(self) -> np.ndarray:
        """``(6,)``: ``B_ii / (2 sqrt(K_ii M_ii))`` per axis (``inf`` where ``K_ii = 0``)."""
        k, m, b = np.diag(self.K), np.diag(self.M), np.diag(self.B)
        with np.errstate(divide="ignore"):
            return np.where(k > 0, b / (2.0 * np.sqrt(np.maximum(k, 0) * m)), np.inf)


@dataclass(frozen=True, eq=False)
class AdmittanceState:
    """Offset of the compliant TCP from the desired one, and its rate.

    Attributes:
        offset: ``(6,)`` ``[theta (rad), p (m)]``, the compliant pose in the desired TCP frame
            (rotation vector, then translation).
        velocity: ``(6,)`` time derivative of ``offset`` (rad/s, m/s).
    """

    offset: np.ndarray = field(default_factory=lambda: np.zeros(6))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(6))

    def __post_init__(self) -> None:
        for name in ("offset", "velocity"):
            v = np.array(getattr(self, name), dtype=float)
            if v.shape != (6,) or not np.all(np.isfinite(v)):
                raise AdmittanceParameterError(f"AdmittanceState.{name} must be finite (6,), "
                                               f"got {getattr(self, name)!r}")
            v.setflags(write=False)
            object.__setattr__(self, name, v)

    @property
    def T_desired_compliant(self) -> np.ndarray:
        """``(4, 4)``: the compliant TCP pose in the desired TCP frame, metres."""
        T = np.eye(4)
        T[:3, :3] = Rotation.from_rotvec(np.array(self.offset[:3])).as_matrix()
        T[:3, 3] = self.offset[3:]
        return T


@dataclass(frozen=True, eq=False)
class AdmittanceLaw:
    """Eq. (2) discretised exactly at a fixed period.

    Args:
        params: Inertia, damping, stiffness.
        dt: Control period, s (> 0).

    Attributes:
        params: As given.
        dt: As given.
    """

    params: AdmittanceParams
    dt: float
    _phi: np.ndarray = field(init=False, repr=False)
    _gamma: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise AdmittanceParameterError(f"dt must be a positive finite period, got {self.dt!r}")
        M_inv = np.linalg.inv(self.params.M)
        # Augmented matrix [[A, G], [0, 0]]: its exponential holds exp(A dt) and the ZOH input map.
        aug = np.zeros((18, 18))
        aug[:6, 6:12] = np.eye(6)
        aug[6:12, :6] = -M_inv @ self.params.K
        aug[6:12, 6:12] = -M_inv @ self.params.B
        aug[6:12, 12:] = M_inv
        E = expm(aug * self.dt)
        object.__setattr__(self, "_phi", E[:12, :12])
        object.__setattr__(self, "_gamma", E[:12, 12:])

    def step(
        self,
        state: AdmittanceState,
        wrench: np.ndarray,
        wrench_target: np.ndarray | None = None,
    ) -> AdmittanceState:
        """Advance the offset by one period under a wrench held constant over it.

        Args:
            state: Offset and rate at the start of the period.
            wrench: ``(6,)`` ``[torque (N·m), force (N)]`` on the hand, in the desired TCP frame.
            wrench_target: ``(6,)`` ``f_d`` of eq. (2) (default zero).

        Returns:
            The state at the end of the period.
        """
        w = np.asarray(wrench, dtype=float)
        if wrench_target is not None:
            w = w + np.asarray(wrench_target, dtype=float)
        if w.shape != (6,) or not np.all(np.isfinite(w)):
            raise AdmittanceParameterError(f"wrench must be a finite (6,) vector, got {wrench!r}")
        y = self._phi @ np.r_[state.offset, state.velocity] + self._gamma @ w
        return AdmittanceState(offset=y[:6], velocity=y[6:])

    def steady_state(self, wrench: np.ndarray) -> np.ndarray:
        """``(6,)`` offset ``K^-1 f`` at rest under a constant wrench ``(6,)``.

        Raises:
            AdmittanceParameterError: If ``K`` is singular (a damper direction has no rest).
        """
        try:
            return np.linalg.solve(self.params.K, np.asarray(wrench, dtype=float))
        except np.linalg.LinAlgError as exc:
            raise AdmittanceParameterError("K is singular: no steady state") from exc


class RestWindow:
    """Has a signal come to rest: the mean rate of its last ``duration`` seconds below a limit.

    The rest test of a closing grasp (``docs/simulation.md``, "Why closings did not converge").
    The mean rate of the window is the least-squares slope of its samples against time: a steady
    drift at rate ``r`` reads ``r`` exactly, while zero-mean jitter of amplitude ``A`` (a contact
    manifold that changes its points, sensor noise) moves it by only about
    ``A sqrt(12 / N) / duration`` for ``N`` samples, however fast the jitter's instantaneous
    rate. A test on the instantaneous rate, by contrast, never fires under such jitter.

    Args:
        rate: ``(n,)`` largest mean rate per component that counts as rest (units of ``x``/s).
        duration: Length of the window, s (> 0).

    Raises:
        AdmittanceParameterError: On a negative or non-finite rate or duration.
    """

    def __init__(self, rate: np.ndarray, duration: float) -> None:
        r = np.asarray(rate, dtype=float)
        if r.ndim != 1 or not np.all(np.isfinite(r)) or np.any(r < 0):
            raise AdmittanceParameterError(f"rate must be a finite (n,) vector >= 0, got {rate!r}")
        if not (math.isfinite(duration) and duration > 0):
            raise AdmittanceParameterError(f"duration must be positive and finite, got "
                                           f"{duration!r}")
        self.rate = r
        self.duration = float(duration)
        self._t: collections.deque[float] = collections.deque()
        self._x: collections.deque[np.ndarray] = collections.deque()
        self.slope = np.full_like(r, np.inf)

    def reset(self) -> None:
        """Forget the samples (rest is counted again from the next :meth:`update`)."""
        self._t.clear()
        self._x.clear()
        self.slope = np.full_like(self.rate, np.inf)

    def update(self, t: float, x: np.ndarray, *, ready: bool = True) -> bool:
        """Add the sample ``x`` (``(n,)``) at time ``t`` (s); True when at rest.

        At rest: the samples span ``duration`` and the window's mean rate (:attr:`slope`,
        ``(n,)``) is within ``rate`` in every component. ``ready=False`` (e.g. the fingers are
        still moving towards their target) empties the window: rest is counted from the first
        ready sample.
        """
        x = np.asarray(x, dtype=float)
        if x.shape != self.rate.shape:
            raise AdmittanceParameterError(f"sample must have shape {self.rate.shape}, got "
                                           f"{x.shape}")
        if not ready:
            self.reset()
            return False
        self._t.append(float(t))
        self._x.append(x.copy())
        while self._t[-1] - self._t[1 if len(self._t) > 1 else 0] >= self.duration - 1e-12:
            self._t.popleft()
            self._x.popleft()
        if self._t[-1] - self._t[0] < self.duration - 1e-12:
            return False
        T = np.asarray(self._t) - self._t[0]
        X = np.asarray(self._x)
        dT = T - T.mean()
        self.slope = dT @ (X - X.mean(axis=0)) / float(dT @ dT)
        return bool(np.all(np.abs(self.slope) <= self.rate))


class WrenchFilter:
    """First-order low-pass on the measured wrench, discretised exactly at the control period.

    ``y_k = y_{k-1} + a (x_k - y_{k-1})`` with ``a = 1 - exp(-2 pi f_c dt)``: the zero-order-hold
    discretisation of ``1 / (s / (2 pi f_c) + 1)``, cut-off ``f_c`` (-3 dB), unit gain at rest
    (a constant wrench passes unchanged, so the admittance's steady state ``K^-1 f`` is kept). On
    white noise of std ``sigma`` per sample the output's std is ``sigma sqrt(a / (2 - a))``
    (:attr:`noise_gain`). ``cutoff_hz = 0`` passes the wrench through unchanged.

    Args:
        cutoff_hz: Cut-off frequency, Hz (>= 0; 0 disables the filter).
        dt: Sample period, s (> 0).

    Raises:
        AdmittanceParameterError: On a negative or non-finite cut-off or period.
    """

    def __init__(self, cutoff_hz: float, dt: float) -> None:
        if not (math.isfinite(cutoff_hz) and cutoff_hz >= 0):
            raise AdmittanceParameterError(f"cutoff_hz must be finite and >= 0, got "
                                           f"{cutoff_hz!r}")
        if not (math.isfinite(dt) and dt > 0):
            raise AdmittanceParameterError(f"dt must be a positive finite period, got {dt!r}")
        self.cutoff_hz, self.dt = float(cutoff_hz), float(dt)
        self.alpha = 1.0 if cutoff_hz == 0 else -math.expm1(-2.0 * math.pi * cutoff_hz * dt)
        self._y: np.ndarray | None = None

    @property
    def noise_gain(self) -> float:
        """Output std over input std for white input noise."""
        return math.sqrt(self.alpha / (2.0 - self.alpha))

    def update(self, wrench: np.ndarray) -> np.ndarray:
        """Filter one sample, ``(6,)`` ``[torque N·m, force N]``; the first sets the state."""
        x = np.asarray(wrench, dtype=float)
        if self.alpha == 1.0:
            return x
        self._y = x.copy() if self._y is None else self._y + self.alpha * (x - self._y)
        return self._y.copy()
