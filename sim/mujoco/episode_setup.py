"""What a MuJoCo episode needs before the physics runs: mesh, plan, placement, plan check.

:func:`plan_episode` plans grasps, triplets and the handover (``planning``) for an object resting
on the table of a :class:`planning.dual_arm.DualArmCell`; the private helpers resolve the object
name to a mesh, draw the seeded placement error the planner does not know, and check that a
plan's configurations are executable in the cell. :func:`sim.mujoco.episode.run_episode` calls them
in that order; ``sim.mujoco.episode`` re-exports :func:`plan_episode`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from estimator import se3
from planning.antipodal import plan_grasps
from planning.dual_arm import DualArmCell
from planning.errors import NoHandoverPlanError, PlanningError, UncertifiedPlanError
from planning.errors import UnknownObjectError as PlanningUnknownObjectError
from planning.grouping import group_by_axis
from planning.handover import plan_handover
from planning.objects import check_mesh
from planning.parts import Part, resolve_part
from planning.plan import RegraspPlan
from planning.triplets import rank_triplets
from sim.errors import SimConfigError, UnknownObjectError

__all__ = ["motion_of", "part_of", "placement_error", "plan_episode", "unreachable_steps"]


def part_of(obj: str | trimesh.Trimesh | Part) -> Part:
    """The registry's part for ``obj``; a bad one is a :class:`SimConfigError`.

    A :class:`planning.parts.Part` built by hand is checked too
    (:func:`planning.objects.check_mesh`): an open or self-intersecting mesh is bad input
    here, not a ``PLAN_FAILED`` episode later.
    """
    try:
        part = resolve_part(obj)
        if isinstance(obj, Part):
            check_mesh(part.mesh)
        return part
    except PlanningUnknownObjectError as exc:
        raise UnknownObjectError(str(exc)) from exc
    except PlanningError as exc:
        raise SimConfigError(str(exc)) from exc


#: Surface samples :func:`plan_episode` (and :class:`sim.mujoco.episode.EpisodeConfig`) retry
#: with when no handover plan exists among the grasps of the first ``samples``: measured on a
#: 40 x 30 x 20 mm box (2 mm clearance), the grasps of 600 samples left no plan on seeds 0 and 1
#: of the CLI's box, those of 1500 gave one on each of seeds 0-3.
MORE_SAMPLES = (1500,)


def plan_episode(
    mesh: trimesh.Trimesh, cell: DualArmCell, rng: np.random.Generator, *, samples: int = 600,
    clearance: float = 2e-3, T_table_object: np.ndarray | None = None,
    more_samples: tuple[int, ...] = MORE_SAMPLES,
    **handover: object,
) -> tuple[RegraspPlan, np.ndarray]:
    """Plan grasps, triplets and the handover for an object resting on the table.

    Args:
        mesh: Watertight mesh, metres, object frame.
        cell: The two-arm cell the plan is for.
        rng: Seeds the grasp sampler and the search order.
        samples: Surface samples of the antipodal grasp planner.
        more_samples: When the search finds no plan among the grasps of ``samples`` (it tried
            them all: :class:`planning.errors.NoHandoverPlanError`), plan again with the grasps
            of each of these sample counts in turn, drawn from the same ``rng`` (so the result
            still depends on the seed alone). A small part whose faces leave two grippers
            little room needs more candidate grasps; a part that plans at ``samples`` is
            planned exactly as without the fallback. A plan that exists but falls short of the
            requested probability (:class:`planning.errors.UncertifiedPlanError`) is not
            retried.
        clearance: Margin, m, by which the gripper (body and fingers) must clear the object on
            every planned motion; 0 plans with ``cell`` and the planner's defaults. The
            planner alone accepts paths that pass the object at any positive distance, and
            the executed object pose differs from the planned one by the placement error
            (mm): measured, a grasp-3 approach of the diamond L passing at 0.7 mm hit the
            object (0.8 mm off its planned pose in hand ``b``) and knocked it out.
        T_table_object: ``(4, 4)`` resting pose of the object frame on the table
            (:attr:`planning.parts.Part.T_table_object`); default: its ``z = min`` face down,
            axes of the world.
        **handover: Further fields of :class:`planning.plan.HandoverConfig` (the belief, the
            requested success probability, the approach opening...).

    Returns:
        The plan and the assumed table pose ``(4, 4)`` (the resting pose moved to the cell's
        pick centre).

    Raises:
        PlanningError: When no grasp, triplet or handover plan exists.
    """
    if T_table_object is None:
        T_table_object = np.eye(4)
        T_table_object[2, 3] = -float(mesh.bounds[0, 2])
    T_table = np.asarray(T_table_object, dtype=float).copy()
    T_table[:2, 3] += cell.pick_center[:2]
    T_table[2, 3] += cell.table_top_z
    # At the default 0.15 rad joint step a fingertip sweeps ~5 cm between checks and a
    # diamond-L approach passed 1.2 mm *through* a corner: check every 0.01 rad with a margin.
    checks = {"clearance": clearance, "max_joint_step": 0.01} if clearance > 0 else {}
    def plan_with(n: int) -> RegraspPlan:
        groups = group_by_axis(plan_grasps(mesh, cell.gripper, rng, n_samples=n))
        plan = plan_handover(rank_triplets(groups), mesh, T_table, cell, rng, **checks,
                             **handover)
        return dataclasses.replace(plan, grasp_samples=n)

    counts = (samples, *more_samples)
    for n in counts[:-1]:
        try:
            return plan_with(n), T_table
        except UncertifiedPlanError:
            raise
        except NoHandoverPlanError:
            pass  # every plan of these grasps tried: more candidate grasps next
    try:
        return plan_with(counts[-1]), T_table
    except UncertifiedPlanError:
        raise
    except NoHandoverPlanError as exc:
        if len(counts) == 1:
            raise
        raise NoHandoverPlanError(
            f"{exc} (with the grasps of {', '.join(map(str, counts))} surface samples)",
            exc.counts) from exc


def motion_of(T_a: np.ndarray, T_b: np.ndarray) -> np.ndarray:
    """``(2,) float``: ``[distance m, angle rad]`` between two poses (`se3.relative_error`)."""
    return np.array(se3.relative_error(T_a, T_b))


def placement_error(rng: np.random.Generator, sigma_position: float, sigma_yaw: float
                     ) -> np.ndarray:
    """A seeded placement error ``(4, 4)`` in the table frame under the object, m: x, y, yaw.

    A slide in the table plane and a yaw about the vertical through the origin of the part's
    table frame (:attr:`planning.parts.Part.T_table_object`; for a built-in part the object's
    own origin), not about the world's: the placed pose is ``T_world_object_assumed @
    inv(T_table_object) @ T_err @ T_table_object``, which is ``T_world_object_assumed @ T_err``
    when the resting pose is a pure lift.
    """
    placement = rng.normal(size=3) * [sigma_position, sigma_position, sigma_yaw]
    T_err = np.eye(4)
    T_err[:3, :3] = Rotation.from_rotvec([0.0, 0.0, placement[2]]).as_matrix()
    T_err[:2, 3] = placement[:2]
    return T_err


def unreachable_steps(plan: RegraspPlan, T_world_object: np.ndarray, cell: DualArmCell,
                      tolerance: float) -> str:
    """Why the plan's joint configurations cannot be executed in ``cell`` ("" if they can).

    Every configuration must lie within the joint limits, and each grasp configuration must put
    the jaw where the plan wants it: grasp 1 on the object at its assumed table pose, every
    later grasp at its planned pose relative to the holding hand's planned configuration. A plan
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
    for k in range(1, len(steps)):
        held = steps[k - 1].grasp.T_object_grasp
        T_world_jaw.append(cell.fk_grasp(steps[k].holder, steps[k].q_holder) @ se3.inverse(held)
                           @ steps[k].grasp.T_object_grasp)
    for k, (step, T_want) in enumerate(zip(steps, T_world_jaw, strict=True), start=1):
        miss = motion_of(T_want, cell.fk_grasp(step.arm, step.q_grasp))
        if float(np.hypot(*miss)) > tolerance:
            return (f"grasp {k}: arm {step.arm!r} configuration reaches its planned jaw pose "
                    f"only within {miss[0] * 1e3:.3f} mm / {math.degrees(miss[1]):.3f} deg")
    return ""
