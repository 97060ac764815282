"""The solver and contact parameters of a MuJoCo scene: one frozen value object, no MuJoCo.

:class:`ContactSettings` is what :func:`sim.mujoco.scene.cell_xml` writes into the MJCF and
what :class:`sim.EpisodeConfig` carries; it lives apart from the scene builder so that the
episode's value objects load without MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass

from sim.errors import SceneError
from sim.mujoco.config_checks import check_typed_fields

__all__ = ["ContactSettings"]

_INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")


@dataclass(frozen=True)
class ContactSettings:
    """Solver and contact parameters of a scene.

    Attributes:
        timestep: Physics step, s.
        integrator: MuJoCo integrator name.
        cone: ``"elliptic"`` or ``"pyramidal"`` friction cones.
        impratio: Ratio of frictional to normal constraint impedance (stiffer friction).
        noslip_iterations: Post-solve iterations of the no-slip solver (0 disables it).
        solver_iterations: Main solver iterations.
        pad_condim: Contact dimensionality of pads and object (1, 3, 4 or 6; 6 adds rolling
            friction, which saturates the friction cone of flat-pad contacts).
        friction: ``(sliding, torsional, rolling)`` friction of the pads. Sliding 0.5: a
            rigid flat pad of half-width ``a`` that pinches a slightly turned part of width
            ``w`` on two edges lets it turn flat (and a single pad pushing it on the table
            turns it flat) only if the friction is below ``2a/w``, 0.525 for 21 mm pads on
            40 mm; with 1.0 such parts stayed pinched (``docs/simulation.md``, "Why parts
            stayed pinched and turned in the holder"). Torsional ``0.383 * 21 mm * 0.5``.
        object_friction: ``(sliding, torsional, rolling)`` of the object and the table; MuJoCo
            takes the larger of two geoms' values, so pads grip with ``friction`` while the
            object slides on the table with this one.
        solref: ``(timeconst s, damping ratio)`` of pad/object contacts.
        solimp: ``(dmin, dmax, width m, midpoint, power)`` of pad/object contacts.
        object_density: Object density, kg/m³ (aluminium 2700): the object's mass, centre of
            mass and inertia are those of the whole mesh at this density.
        object_decomposition: Convex decomposition of the object's collision geometry
            (:func:`sim.mujoco.convex.convex_parts`): ``"auto"``, ``"exact"`` or ``"coacd"``.
        native_ccd: MuJoCo's native convex collision (GJK/EPA with polytope multi-contact,
            the default) rather than libccd's MPR with perturbation multi-contact (``False``).
            Measured in the cell (``docs/simulation.md``, "Why closings did not converge"): the
            native multi-contact now and then returns one or two points instead of the four
            corners of a pad lying flat on a face, for one to three steps, which shakes the
            admittance without moving the grasp; libccd keeps four or five points but its
            approximate contact normals tilt the conformed grasps by 0.02–0.06 deg instead of
            0.001–0.004 deg. The closing's rest test tolerates the first, not the second.
    """

    timestep: float = 1e-3
    integrator: str = "implicitfast"
    cone: str = "elliptic"
    impratio: float = 10.0
    noslip_iterations: int = 2
    solver_iterations: int = 50
    pad_condim: int = 4
    friction: tuple[float, float, float] = (0.5, 0.004, 1e-4)
    object_friction: tuple[float, float, float] = (0.3, 0.001, 1e-5)
    solref: tuple[float, float] = (0.002, 1.0)
    solimp: tuple[float, float, float, float, float] = (0.99, 0.999, 5e-4, 0.5, 2.0)
    object_density: float = 2700.0
    object_decomposition: str = "auto"
    native_ccd: bool = True

    def __post_init__(self) -> None:
        check_typed_fields(self, SceneError)
        if not (0 < self.timestep <= 0.01):
            raise SceneError(f"timestep must be in (0, 0.01] s, got {self.timestep!r}")
        if self.cone not in ("elliptic", "pyramidal"):
            raise SceneError(f"cone must be 'elliptic' or 'pyramidal', got {self.cone!r}")
        if self.pad_condim not in (1, 3, 4, 6):
            raise SceneError(f"pad_condim must be 1, 3, 4 or 6, got {self.pad_condim!r}")
        if self.noslip_iterations < 0 or self.impratio < 1:
            raise SceneError(
                f"need noslip_iterations >= 0 and impratio >= 1, got "
                f"{self.noslip_iterations!r}, {self.impratio!r}"
            )
        if min(self.friction) < 0 or self.object_density <= 0:
            raise SceneError(
                f"friction must be >= 0 and density > 0, got {self.friction!r}, "
                f"{self.object_density!r}"
            )
        if self.object_decomposition not in ("auto", "exact", "coacd"):
            raise SceneError(f"object_decomposition must be 'auto', 'exact' or 'coacd', got "
                             f"{self.object_decomposition!r}")
        if self.integrator not in _INTEGRATORS:
            raise SceneError(f"integrator must be one of {_INTEGRATORS}, got {self.integrator!r}")
        if self.solver_iterations < 1 or min(self.object_friction) < 0:
            raise SceneError(f"need solver_iterations >= 1 and object_friction >= 0, got "
                             f"{self.solver_iterations!r}, {self.object_friction!r}")
        if min(self.solref) <= 0 or not all(0 < v for v in self.solimp):
            raise SceneError(f"solref and solimp must be positive, got {self.solref!r}, "
                             f"{self.solimp!r}")
