"""How far the closed forms are from the truth: the table in docs/closed_forms.md.

``regrasp closed-forms [--trials 300] [--seed 0]`` (:mod:`sim.cli.closed_forms_cmd`) prints a
Markdown table of median and maximum position / rotation errors of ``paper`` (eq. 17 printed and
corrected) and ``exact`` on the square L, the diamond L and random non-parallel triplets, noise-free
(the bias of each method alone) and with 0.2 mm / 0.1 deg measurement noise.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

import estimator
from estimator import se3
from planning.paper_grasps import jaw_frame, paper_grasps
from sim.kinematic import KinematicConfig, simulate_grasps

__all__ = ["StudyRow", "format_table", "random_triplet", "run_study"]

VARIANTS: dict[str, dict] = {
    "paper (eq. 17 printed)": {"method": "paper"},
    "paper (eq. 17 corrected)": {"method": "paper", "eq17": "corrected"},
    "exact": {"method": "exact"},
}


@dataclass(frozen=True)
class StudyRow:
    """Error statistics of one method on one set of triplets (mm and deg)."""

    case: str
    noise: str
    method: str
    median_mm: float
    max_mm: float
    median_deg: float
    max_deg: float


def random_triplet(rng: np.random.Generator, min_angle_deg: float = 30.0) -> np.ndarray:
    """A random non-parallel triplet: ``(3, 4, 4)`` jaw frames, object frame, metres.

    Centres uniform within ±5 cm, approach directions random, axes pairwise at least
    ``min_angle_deg`` apart and the third at least that far out of the plane of the first two.
    """
    cos_max = math.cos(math.radians(min_angle_deg))
    sin_min = math.sin(math.radians(min_angle_deg))
    while True:
        axes = rng.normal(size=(3, 3))
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        normal = np.cross(axes[0], axes[1])
        normal /= np.linalg.norm(normal)
        pairwise = (np.abs(axes @ axes.T) - np.eye(3)).max()
        if pairwise <= cos_max and abs(axes[2] @ normal) >= sin_min:
            break
    return np.array(
        [jaw_frame(rng.uniform(-0.05, 0.05, 3), a, rng.normal(size=3)) for a in axes]
    )


def run_study(trials: int, rng: np.random.Generator) -> list[StudyRow]:
    """Run every case and return one row per (case, noise, method)."""
    cases: dict[str, Callable[[np.random.Generator], np.ndarray]] = {
        "square L": lambda _: paper_grasps("l_bar"),
        "diamond L": lambda _: paper_grasps("diamond_l"),
        "random, axes >= 30 deg": random_triplet,
    }
    noises = {
        "none": KinematicConfig(noise_translation=0.0, noise_rotation=0.0),
        "0.2 mm / 0.1 deg": KinematicConfig(),
    }
    rows = []
    for case, make in cases.items():
        for noise, config in noises.items():
            errors: dict[str, list[tuple[float, float]]] = {name: [] for name in VARIANTS}
            for _ in range(trials):
                T_placed = se3.make_pose(
                    Rotation.random(random_state=rng).as_matrix(), rng.normal(scale=0.3, size=3)
                )
                trial = simulate_grasps(make(rng), rng, T_ref_object_placed=T_placed,
                                        config=config)
                T_true = trial.T_ref_object_true
                for name, options in VARIANTS.items():
                    T = estimator.estimate(trial.observations, **options).T_ref_object
                    dp, dr = se3.relative_error(T_true, T)
                    errors[name].append((dp * 1e3, math.degrees(dr)))
            for name, e in errors.items():
                a = np.array(e)
                rows.append(StudyRow(case, noise, name, float(np.median(a[:, 0])),
                                     float(a[:, 0].max()), float(np.median(a[:, 1])),
                                     float(a[:, 1].max())))
    return rows


def format_table(rows: Sequence[StudyRow]) -> str:
    """The rows as a Markdown table."""
    lines = [
        "| triplet | noise | method | median mm | max mm | median deg | max deg |",
        "|---|---|---|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r.case} | {r.noise} | {r.method} | {r.median_mm:.3g} | {r.max_mm:.3g} | "
            f"{r.median_deg:.3g} | {r.max_deg:.3g} |"
        )
    return "\n".join(lines)
