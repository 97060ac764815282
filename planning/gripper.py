"""The parallel gripper: one description shared by the planner and the MuJoCo scene.

Every gripper dimension the project uses comes from here: the planner's collision boxes, the
pad footprint test, and the MuJoCo model that the simulation builds. All lengths in metres.

Grasp frame: origin at the centre between the pads, the y axis (``T[:3, 1]``) the opening axis,
the z axis (``T[:3, 2]``) the approach direction (from the hand towards the object), x = y × z.
The pads are the planes ``y = ±width/2``; the flange sits at ``z = -grasp_offset``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from planning.errors import ConfigError

__all__ = ["Box", "HandE"]


@dataclass(frozen=True)
class Box:
    """A named box of the gripper, in the grasp frame.

    Attributes:
        name: ``"body"``, ``"finger_left"`` (the ``-y`` finger) or ``"finger_right"``.
        half_extents: ``(3,) float``, metres, half sizes along the box's own axes.
        T_grasp_box: ``(4, 4) float``, pose of the box centre in the grasp frame (metres).
    """

    name: str
    half_extents: np.ndarray
    T_grasp_box: np.ndarray


@dataclass(frozen=True)
class HandE:
    """A Robotiq Hand-E-like parallel gripper with flat pads.

    Defaults follow the Hand-E data sheet where it gives a number (stroke, mass, grip force)
    and a measured-by-ruler guess elsewhere (finger boxes). The pad is the flat inner face of
    each finger, centred on the grasp frame's ``x``/``z`` origin.

    Attributes:
        stroke: Maximum distance between the pads, m (Hand-E: 0–50 mm).
        pad_width: Pad size along the jaw ``x`` axis, m.
        pad_height: Pad size along the approach (jaw ``z``) axis, m.
        finger_thickness: Finger size along the opening (``y``) axis, m.
        finger_length: Finger size along the approach axis, from the body to the tip, m.
        body_size: ``(x, y, z)`` size of the gripper body box, m.
        grasp_offset: Distance from the flange to the grasp frame origin along the approach axis, m.
        body_mass: Mass of the gripper body, kg.
        finger_mass: Mass of one finger, kg.
        max_force: Maximum grip force, N.
        min_force: Minimum grip force, N.
    """

    stroke: float = 0.050
    pad_width: float = 0.021
    pad_height: float = 0.021
    finger_thickness: float = 0.008
    finger_length: float = 0.045
    body_size: tuple[float, float, float] = (0.075, 0.090, 0.1155)
    grasp_offset: float = 0.150
    body_mass: float = 0.86
    finger_mass: float = 0.038
    max_force: float = 185.0
    min_force: float = 20.0

    def __post_init__(self) -> None:
        for name in ("stroke", "pad_width", "pad_height", "finger_thickness", "finger_length",
                     "grasp_offset", "body_mass", "finger_mass", "max_force", "min_force"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"HandE.{name} must be a positive finite number, got {value!r}")
        if len(self.body_size) != 3 or min(self.body_size) <= 0:
            raise ConfigError(
                f"HandE.body_size must be three positive sizes, got {self.body_size!r}"
            )
        if self.body_size[1] < self.stroke + 2 * self.finger_thickness:
            raise ConfigError(
                f"HandE.body_size[1]={self.body_size[1]} m cannot carry two fingers "
                f"{self.finger_thickness} m thick at the full stroke {self.stroke} m"
            )
        if self.finger_length < self.pad_height:
            raise ConfigError(
                f"HandE.finger_length={self.finger_length} m is shorter than the pad "
                f"({self.pad_height} m)"
            )

    @property
    def fingertip_z(self) -> float:
        """Approach coordinate of the fingertips in the grasp frame, m."""
        return 0.5 * self.pad_height

    @property
    def body_top_z(self) -> float:
        """Approach coordinate of the body face that carries the fingers, m."""
        return self.fingertip_z - self.finger_length

    @property
    def T_flange_grasp(self) -> np.ndarray:
        """``(4, 4) float``: pose of the grasp frame in the flange frame (metres)."""
        T = np.eye(4)
        T[2, 3] = self.grasp_offset
        return T

    def inflated(self, clearance: float) -> HandE:
        """The gripper with its body and fingers grown by ``clearance`` (m) for planning.

        The body's sides grow by ``clearance`` each and its face towards the fingertips moves
        ``clearance`` closer to them (shorter fingers, deeper body). Pads, stroke and TCP are
        unchanged, so joint configurations planned with it are valid for this gripper.

        Raises:
            ConfigError: If ``clearance`` is negative or leaves no finger.
        """
        if not (np.isfinite(clearance) and clearance >= 0):
            raise ConfigError(f"clearance must be >= 0 m, got {clearance!r}")
        if clearance == 0:
            return self
        x, y, z = self.body_size
        return dataclasses.replace(
            self, body_size=(x + 2 * clearance, y + 2 * clearance, z + clearance),
            finger_length=self.finger_length - clearance,
        )

    def boxes(self, width: float) -> list[Box]:
        """The gripper's collision boxes at an opening ``width``, in the grasp frame.

        Args:
            width: Distance between the pads, m, within ``[0, stroke]``.

        Returns:
            Body and the two fingers as :class:`Box` values.

        Raises:
            ConfigError: If ``width`` is outside ``[0, stroke]``.
        """
        if not (0.0 <= width <= self.stroke):
            raise ConfigError(f"width {width!r} m is outside the stroke [0, {self.stroke}] m")
        finger_half = np.array(
            [0.5 * self.pad_width, 0.5 * self.finger_thickness, 0.5 * self.finger_length]
        )
        z_finger = self.fingertip_z - 0.5 * self.finger_length
        y_finger = 0.5 * width + 0.5 * self.finger_thickness
        out = []
        for name, sign in (("finger_left", -1.0), ("finger_right", 1.0)):
            T = np.eye(4)
            T[:3, 3] = [0.0, sign * y_finger, z_finger]
            out.append(Box(name, finger_half, T))
        body_half = 0.5 * np.asarray(self.body_size, dtype=float)
        T = np.eye(4)
        T[2, 3] = self.body_top_z - body_half[2]
        out.insert(0, Box("body", body_half, T))
        return out
