"""Pieces the subcommands share: executors, progress bars, output directories."""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import multiprocessing
import os
from collections.abc import Callable, Iterator
from pathlib import Path

from tqdm import tqdm

__all__ = ["add_executor_arguments", "make_executor", "out_dir", "progress_bar"]


def add_executor_arguments(p: argparse.ArgumentParser) -> None:
    """``--workers`` and ``--scheduler`` for subcommands that run Monte Carlo trials."""
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="local worker processes (default: one per core; 0: run in this process)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on a Dask cluster instead, e.g. tcp://10.0.0.5:8786 "
                   "(needs the 'cluster' extra: pip install 'bimanual-regrasp[cluster]')")


@contextlib.contextmanager
def make_executor(args: argparse.Namespace) -> Iterator[concurrent.futures.Executor | None]:
    """The executor the arguments ask for; ``None`` runs in-process.

    Local pools use the ``spawn`` context: a forked worker that renders can hang if the parent
    made a GL context, and spawn behaves the same on every platform.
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
        with concurrent.futures.ProcessPoolExecutor(
            args.workers, mp_context=multiprocessing.get_context("spawn")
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
