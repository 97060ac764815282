"""Statistics of MuJoCo episodes under an error model: estimate error against declared covariance.

:func:`run_error_study` runs :func:`sim.mujoco.episode.run_episode` on many seeds with one
:class:`sim.mujoco.error_model.ErrorModel` and collects, per estimation method, the error of the
estimate against MuJoCo's truth (body ``[omega, v]`` of ``inv(T_true) @ T_est``) and the
covariance the method declared; :func:`summarize` turns them into NEES, RMSE and predicted RMSE
(``sqrt(mean trace)`` of the declared covariance); :func:`format_study` prints the table.
``benchmarks/bench_error_sources.py`` runs the studies of ``docs/error_model.md``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context

import numpy as np

from estimator import CalibrationResult, se3
from estimator.stats import chi2_ppf
from sim.mujoco.error_model import ErrorModel

__all__ = ["MethodSummary", "StudyRun", "format_study", "run_error_study", "summarize"]


@dataclass(frozen=True, eq=False)
class StudyRun:
    """One episode of a study.

    Attributes:
        seed: The episode's seed.
        outcome: Its outcome's value (``"success"``...).
        errors: Method to ``(6,)`` body error ``[omega rad, v m]`` of its estimate.
        covariances: Method to declared ``(6, 6)`` covariance (methods that give one).
        mean_position: Method to ``(3,)`` error of the estimated object position in the reference
            frame, m (``p_est - p_true``: the quantity of the paper's Table I).
        p_values: Method to the p-value of its own global chi-square test (where it has one):
            a tiny value flags an episode whose data do not fit the model (e.g. the object
            turned in the holding hand).
    """

    seed: int
    outcome: str
    errors: dict[str, np.ndarray] = field(default_factory=dict)
    covariances: dict[str, np.ndarray] = field(default_factory=dict)
    mean_position: dict[str, np.ndarray] = field(default_factory=dict)
    p_values: dict[str, float] = field(default_factory=dict)


def _one(args: tuple) -> StudyRun:
    obj, seed, errors, calibration, config = args
    from sim.mujoco.episode import run_episode

    r = run_episode(obj, seed, errors=errors, calibration=calibration, **config)
    run = StudyRun(seed, r.outcome.value)
    for name, est in r.estimates.items():
        run.errors[name] = se3.log(se3.inverse(r.T_ref_object_true) @ est.T_ref_object)
        run.mean_position[name] = est.T_ref_object[:3, 3] - r.T_ref_object_true[:3, 3]
        if est.covariance is not None:
            run.covariances[name] = np.array(est.covariance)
        diag = est.info.get("diagnostics")
        p = est.info.get("total_p_value", getattr(diag, "total_p_value", None))
        if p is not None:
            run.p_values[name] = float(p)
    return run


def run_error_study(obj: str, seeds: Iterable[int], errors: ErrorModel, *,
                    calibration: CalibrationResult | None = None, workers: int = 1,
                    **config: object) -> list[StudyRun]:
    """Episodes on ``seeds`` with ``errors`` (and ``calibration``); ``workers`` processes."""
    jobs = [(obj, int(s), errors, calibration, config) for s in seeds]
    if workers <= 1:
        return [_one(j) for j in jobs]
    with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
        return list(pool.map(_one, jobs))


@dataclass(frozen=True)
class MethodSummary:
    """Error statistics of one method over a study's successful episodes (SI).

    Attributes:
        method: The method.
        n: Successful episodes.
        nees_mean: Mean NEES ``e^T P^-1 e`` (6 dof: 6 when the covariance is honest), or nan.
        nees_ci: ``(2,)`` 95 % interval of a mean of ``n`` chi-square(6) values.
        rmse_position: RMS of the position error norm, m.
        rmse_rotation: RMS of the rotation error norm, rad.
        predicted_position: ``sqrt(mean trace)`` of the declared position covariance, m.
        predicted_rotation: Same for rotation, rad.
        mean_position: ``(3,)`` mean of ``p_est - p_true``, m.
        std_position: ``(3,)`` its std, m.
        n_consistent: Episodes whose own chi-square test passes (``p >= GATE``; all ``n`` for a
            method without a test).
        nees_consistent: Mean NEES over those episodes.
    """

    method: str
    n: int
    nees_mean: float
    nees_ci: tuple[float, float]
    rmse_position: float
    rmse_rotation: float
    predicted_position: float
    predicted_rotation: float
    mean_position: np.ndarray
    std_position: np.ndarray
    n_consistent: int = 0
    nees_consistent: float = math.nan


#: p-value of a method's own global chi-square test below which an episode counts as
#: inconsistent with the model (what a user would reject).
GATE = 1e-3


def summarize(runs: Sequence[StudyRun]) -> dict[str, MethodSummary]:
    """Per method the :class:`MethodSummary` of the successful runs."""
    ok = [r for r in runs if r.outcome == "success"]
    out: dict[str, MethodSummary] = {}
    if not ok:
        return out
    for name in ok[0].errors:
        E = np.array([r.errors[name] for r in ok])
        dp = np.array([r.mean_position[name] for r in ok])
        n = len(ok)
        ci = (float(chi2_ppf(0.025, 6 * n) / n), float(chi2_ppf(0.975, 6 * n) / n))
        gate = np.array([r.p_values.get(name, 1.0) >= GATE for r in ok])
        nees_c = math.nan
        if all(name in r.covariances for r in ok):
            P = np.array([r.covariances[name] for r in ok])
            each = np.array([e @ np.linalg.solve(p, e) for e, p in zip(E, P, strict=True)])
            nees = float(each.mean())
            nees_c = float(each[gate].mean()) if gate.any() else math.nan
            pred_p = math.sqrt(float(np.mean(np.trace(P[:, 3:, 3:], axis1=1, axis2=2))))
            pred_r = math.sqrt(float(np.mean(np.trace(P[:, :3, :3], axis1=1, axis2=2))))
        else:
            nees = pred_p = pred_r = math.nan
        out[name] = MethodSummary(
            name, n, nees, ci,
            math.sqrt(float(np.mean(np.sum(E[:, 3:] ** 2, axis=1)))),
            math.sqrt(float(np.mean(np.sum(E[:, :3] ** 2, axis=1)))),
            pred_p, pred_r, dp.mean(axis=0), dp.std(axis=0, ddof=1) if n > 1 else np.zeros(3),
            int(gate.sum()), nees_c)
    return out


def format_study(title: str, runs: Sequence[StudyRun],
                 summary: Mapping[str, MethodSummary]) -> str:
    """A text table (mm, deg) of a study, with its outcome counts.

    ``n ok``/``NEES ok``: the episodes that pass the method's own chi-square test (``GATE``).
    """
    outcomes: dict[str, int] = {}
    for r in runs:
        outcomes[r.outcome] = outcomes.get(r.outcome, 0) + 1
    lines = [f"{title}: {len(runs)} episodes, outcomes {outcomes}",
             f"{'method':15s} {'n':>3s} {'NEES':>7s} {'95% CI (honest)':>16s} "
             f"{'n ok':>4s} {'NEES ok':>7s} "
             f"{'RMSE mm':>8s} {'pred mm':>8s} {'RMSE deg':>9s} {'pred deg':>9s}"]
    for s in summary.values():
        lines.append(
            f"{s.method:15s} {s.n:3d} {s.nees_mean:7.2f} "
            f"[{s.nees_ci[0]:5.2f}, {s.nees_ci[1]:5.2f}]   {s.n_consistent:4d} "
            f"{s.nees_consistent:7.2f} "
            f"{s.rmse_position * 1e3:8.4f} {s.predicted_position * 1e3:8.4f} "
            f"{math.degrees(s.rmse_rotation):9.5f} {math.degrees(s.predicted_rotation):9.5f}")
    return "\n".join(lines)


def plot_error_budget(rows: Mapping[str, Mapping[str, Mapping[str, float]]], path: str,
                      *, methods: Sequence[str] = ("gtsam", "handover_graph")) -> str:
    """Bar chart of measured RMSE next to the declared (predicted) one, per source and method.

    Args:
        rows: Source name to method to ``{"rmse_position", "predicted_position",
            "rmse_rotation", "predicted_rotation"}`` (m, rad), as in ``budget.json``.
        path: PNG file to write.
        methods: Methods to show.

    Returns:
        ``path``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(rows)
    x = np.arange(len(names))
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    width = 0.8 / (2 * len(methods))
    for ax, key, scale, unit in ((axes[0], "position", 1e3, "mm"),
                                 (axes[1], "rotation", math.degrees(1), "deg")):
        for i, m in enumerate(methods):
            meas = [rows[n][m][f"rmse_{key}"] * scale for n in names]
            pred = [rows[n][m][f"predicted_{key}"] * scale for n in names]
            ax.bar(x + (2 * i) * width - 0.4 + width / 2, meas, width, label=f"{m} measured")
            ax.bar(x + (2 * i + 1) * width - 0.4 + width / 2, pred, width, alpha=0.5,
                   label=f"{m} declared")
        ax.set_xticks(x, [n.replace(" (", "\n(") for n in names], rotation=30, ha="right",
                      fontsize=8)
        ax.set_yscale("log")
        ax.set_ylabel(f"RMS {key} error, {unit}")
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("Error budget of the MuJoCo cell (L bar): measured vs declared")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
