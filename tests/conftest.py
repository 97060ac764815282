"""Shared fixtures and ground-truth generators for the test suite."""

from __future__ import annotations

import os
from pathlib import Path

# The CasADi functions are evaluated by CasADi's virtual machine in the tests (the same
# operations as their compiled twins): a fresh CI cache would otherwise compile one C library
# per grasp count in the background while the suite runs. test_fast_checks compiles one on
# purpose and compares it with the virtual machine.
os.environ.setdefault("REGRASP_CASADI_COMPILE", "0")

import numpy as np
import pytest

from estimator import se3
from sim.studies.closed_form_study import random_triplet  # noqa: F401  (re-exported for tests)

#: ../shared beside the repository root; tests that read it skip when it is absent.
SHARED = Path(__file__).resolve().parents[2] / "shared"


def reference_object(name: str) -> Path:
    """Path of one of the authors' meshes in ../shared/reference-objects; skip if absent."""
    path = SHARED / "reference-objects" / name
    if not path.is_file():
        pytest.skip(f"{path} is absent")
    return path


def random_pose(rng: np.random.Generator, *, position_scale: float = 0.5) -> np.ndarray:
    """A uniformly random rotation with a Gaussian position (metres)."""
    from scipy.spatial.transform import Rotation

    R = Rotation.random(random_state=rng).as_matrix()
    return se3.make_pose(R, rng.normal(scale=position_scale, size=3))


def pose_error(T_true: np.ndarray, T_est: np.ndarray) -> tuple[float, float]:
    """Position error (m) and rotation angle error (rad, accurate near zero)."""
    from scipy.spatial.transform import Rotation

    angle = Rotation.from_matrix(T_true[:3, :3].T @ T_est[:3, :3]).magnitude()
    return float(np.linalg.norm(T_est[:3, 3] - T_true[:3, 3])), float(angle)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)
