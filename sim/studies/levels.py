"""Placement-uncertainty levels of the robustness study (no MuJoCo: the CLI parses them)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim.errors import SimConfigError

__all__ = ["DEFAULT_LEVELS", "Level"]


@dataclass(frozen=True)
class Level:
    """A placement-uncertainty level: Gaussian std of the x/y slide (m) and of the yaw (rad)."""

    sigma_position: float
    sigma_yaw: float

    @property
    def label(self) -> str:
        """``"5 mm / 5 deg"``."""
        return f"{self.sigma_position * 1e3:g} mm / {math.degrees(self.sigma_yaw):g} deg"

    @classmethod
    def parse(cls, text: str) -> Level:
        """``"5:5"`` (mm:deg) to a level.

        Raises:
            SimConfigError: On a malformed or negative level.
        """
        try:
            mm, deg = (float(v) for v in text.split(":"))
        except ValueError as exc:
            raise SimConfigError(f"a level is 'MM:DEG', e.g. '5:5', got {text!r}") from exc
        if not (mm >= 0 and deg >= 0 and math.isfinite(mm) and math.isfinite(deg)):
            raise SimConfigError(f"a level needs finite sigmas >= 0, got {text!r}")
        return cls(mm * 1e-3, math.radians(deg))


DEFAULT_LEVELS = tuple(Level.parse(t) for t in ("0:0", "2:1.5", "5:5", "7:10", "10:15"))
