"""Pieces the subcommands share: executors, progress bars, output directories, pose printing."""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import multiprocessing
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
from tqdm import tqdm

from estimator import kernels
from planning.errors import MeshError, NoHandoverPlanError
from planning.parts import Part, get_part, load_part, part_names

__all__ = [
    "add_executor_arguments",
    "add_mesh_arguments",
    "add_part_arguments",
    "display_rotation_vector",
    "format_pose",
    "make_executor",
    "mesh_part_from_args",
    "out_dir",
    "part_from_args",
    "part_name",
    "progress_bar",
    "with_suggestion",
]


def add_part_arguments(p: argparse.ArgumentParser, *, default: str = "l_bar") -> None:
    """``--object NAME`` or ``--mesh FILE [--scale S] [--rest K]``: the part to work on."""
    src = p.add_mutually_exclusive_group()
    src.add_argument("--object", choices=part_names(), default=default,
                     help=f"a built-in part (default: {default})")
    add_mesh_arguments(p, src)


def add_mesh_arguments(p: argparse.ArgumentParser, group: argparse._MutuallyExclusiveGroup
                       ) -> None:
    """``--mesh FILE`` (in ``group``, exclusive with the built-in part) and its options."""
    group.add_argument("--mesh", default=None, metavar="FILE",
                       help="your part: STL, OBJ, PLY, GLB (metres unless --scale) or STEP "
                       "(its own unit)")
    p.add_argument("--scale", type=float, default=None,
                   help="scale the mesh by this factor (0.001 for a mesh in millimetres)")
    p.add_argument("--rest", type=int, default=0,
                   help="with --mesh: rest the part on its K-th most probable stable pose "
                   "(default 0)")


def mesh_part_from_args(args: argparse.Namespace) -> Part | None:
    """The part of ``--mesh`` (:func:`add_mesh_arguments`), or ``None`` without one.

    Raises:
        MeshError: ``--scale`` without ``--mesh``, or a mesh that cannot be loaded.
    """
    if args.mesh is None:
        if args.scale is not None:
            raise MeshError("--scale applies to --mesh only; built-in parts are in metres")
        return None
    return load_part(args.mesh, scale=args.scale, rest=args.rest)


def part_from_args(args: argparse.Namespace) -> Part:
    """The :class:`planning.parts.Part` that :func:`add_part_arguments` describes."""
    part = mesh_part_from_args(args)
    return get_part(args.object) if part is None else part


def part_name(args: argparse.Namespace) -> str:
    """The part's name for reports: the built-in name or the mesh file."""
    return args.object if args.mesh is None else str(args.mesh)


#: ``EpisodeConfig().plan_improve_expansions``, kept here so that parsing imports no planner
#: (tests/test_cli.py checks that the two agree).
IMPROVE_EXPANSIONS = 3000


def add_improve_argument(p: argparse.ArgumentParser) -> None:
    """``--improve-expansions`` for subcommands that plan episodes."""
    p.add_argument("--improve-expansions", type=int, default=IMPROVE_EXPANSIONS, metavar="N",
                   help="after the first plan, search N more expansions for a more probable "
                   "one (0: the first plan; docs/robustness.md)")


def add_executor_arguments(p: argparse.ArgumentParser) -> None:
    """``--workers`` and ``--scheduler`` for subcommands that run Monte Carlo trials."""
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="local worker processes (default: one per core; 0: run in this process)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on a Dask cluster instead, e.g. tcp://10.0.0.5:8786 "
                   "(needs the 'cluster' extra: pip install 'bimanual-regrasp[cluster]')")


@contextlib.contextmanager
def make_executor(
    args: argparse.Namespace, *, fork: bool = False
) -> Iterator[concurrent.futures.Executor | None]:
    """The executor the arguments ask for; ``None`` runs in-process.

    Local pools use the ``spawn`` context: a forked worker that renders can hang if the parent
    made a GL context, and spawn behaves the same on every platform. ``fork=True`` is for a
    subcommand that neither renders nor loads MuJoCo (``compare``): on Linux its workers are
    forked and start with the parent's modules instead of importing them again (about a
    second per worker, a tenth of ``compare --trials 10000``).
    """
    if args.scheduler:
        try:
            from distributed import Client
        except ImportError as exc:
            raise SystemExit(
                "--scheduler needs dask.distributed: pip install 'bimanual-regrasp[cluster]'"
            ) from exc
        with Client(args.scheduler) as client:
            yield client.get_executor()
    elif args.workers > 0:
        method = "fork" if fork and sys.platform == "linux" else "spawn"
        with concurrent.futures.ProcessPoolExecutor(
            args.workers, mp_context=multiprocessing.get_context(method)
        ) as pool:
            yield pool
    else:
        yield None


@contextlib.contextmanager
def progress_bar(total: int, desc: str) -> Iterator[Callable[[int], None]]:
    """A tqdm bar on standard error; yields the callback that advances it."""
    with tqdm(total=total, desc=desc, unit="trial", leave=False) as bar:
        yield bar.update


def out_dir(path: str | os.PathLike[str]) -> Path:
    """Create (if needed) and return an output directory."""
    p = Path(path)
    p.mkdir(parents=True, exist_ok=True)
    return p


def display_rotation_vector(R: np.ndarray, like: np.ndarray | None = None) -> np.ndarray:
    """The rotation vector of ``R`` to print, in a form that does not flip near 180 deg.

    A rotation by theta about u is also a rotation by theta - 360 deg about u: near 180 deg the
    principal rotation vector jumps between u*theta and -u*theta for rotations a hair apart, so
    two estimates of one pose printed side by side would look opposite. Printed vectors follow
    one rule instead: alone, the principal vector (norm <= 180 deg), with the sign of its
    largest component made positive when the angle is within 1e-6 rad of 180 deg; beside a
    reference rotation ``like``, whichever of the two equivalent vectors is nearer to the
    reference's printed vector.

    Args:
        R: (3, 3) rotation matrix (or a (4, 4) pose; its rotation is used).
        like: Optional (3, 3) or (4, 4) reference whose printed vector this one should match.

    Returns:
        (3,) float, radians: a rotation vector of ``R`` (exp of it is ``R``).
    """
    r = _principal_rotation_vector(R)
    angle = float(np.linalg.norm(r))
    if like is None:
        if angle > np.pi - 1e-6 and r[np.argmax(np.abs(r))] < 0:
            r = _equivalent(r, angle)
        return r
    ref = display_rotation_vector(like)
    if angle > 0.0:
        other = _equivalent(r, angle)
        if np.linalg.norm(other - ref) < np.linalg.norm(r - ref):
            return other
    return r


def _principal_rotation_vector(R: np.ndarray) -> np.ndarray:
    return kernels.so3_log(np.asarray(R, dtype=float)[:3, :3])


def _equivalent(r: np.ndarray, angle: float) -> np.ndarray:
    # The same rotation: angle - 2 pi about the same axis.
    return r * (1.0 - 2.0 * np.pi / angle)


def format_pose(T: np.ndarray, like: np.ndarray | None = None) -> str:
    """One line: position in mm and rotation vector in deg (see :func:`display_rotation_vector`).

    Args:
        T: (4, 4) pose, metres.
        like: Optional (4, 4) reference pose whose printed rotation this one should match.
    """
    p = np.asarray(T)[:3, 3] * 1e3
    r = np.degrees(display_rotation_vector(T, like=like))
    return (f"p = [{p[0]:9.4f} {p[1]:9.4f} {p[2]:9.4f}] mm   "
            f"rotvec = [{r[0]:8.4f} {r[1]:8.4f} {r[2]:8.4f}] deg")


def with_suggestion(exc: NoHandoverPlanError, suggestion: str) -> NoHandoverPlanError:
    """The planner's error, same class and counts, with what the user can change appended."""
    return NoHandoverPlanError(f"{exc}; {suggestion}", exc.counts)
