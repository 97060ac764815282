"""The outlier study of issue 11: correct / honest / confident-wrong rates with one bad grasp.

For 4, 5 and 6 grasps (:func:`sim.studies.outlier_study.grasp_set`) and one outlier per trial (an
offset shift of 0.5-50 mm along the jaw axis, or a tilt of 0.5-10 deg of the jaw axis, on a random
grasp), every configuration (least squares with data snooping; huber, cauchy, tukey, gnc) is
classified as in :mod:`sim.studies.outlier_study`. Printed per cell: the rates of correct, honest
(untrusted state or named error) and confident-wrong answers, and (column ">cov") the rate of
trusted answers whose error is beyond the plain 99.99 % covariance region, i.e. the effect of
outliers below the minimal detectable bias that the estimate's ``bias_bound`` accounts for.

Run: ``python benchmarks/bench_outliers.py [--trials 50] [--seed 11] [--figure PATH]``.
"""

from __future__ import annotations

import argparse
import collections
import math

import numpy as np

from sim.studies.outlier_study import CONFIGURATIONS, outlier_trial

TRANSLATIONS_MM = (0.0, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0)
ROTATIONS_DEG = (0.5, 1.0, 2.0, 5.0, 10.0)


def run(trials: int, seed: int) -> dict:
    """Rates per ``(n, kind, size, label)``: counts of each outcome and of ``>cov``."""
    rng = np.random.default_rng(seed)
    cells: dict = {}
    for n in (4, 5, 6):
        for kind, sizes, unit in (("translation", TRANSLATIONS_MM, 1e-3),
                                  ("rotation", ROTATIONS_DEG, math.radians(1.0))):
            for size in sizes:
                for _ in range(trials):
                    for t in outlier_trial(n, kind, size * unit, rng):
                        c = cells.setdefault((n, kind, size, t.label), collections.Counter())
                        c[t.outcome] += 1
                        c[">cov"] += t.beyond_covariance
                        c["trials"] += 1
    return cells


def table(cells: dict) -> str:
    lines = [f"{'n':>2} {'outlier':>12} {'config':>13} {'correct':>8} {'honest':>7} "
             f"{'conf.wrong':>10} {'>cov':>6}"]
    for (n, kind, size, label), c in cells.items():
        unit = "mm" if kind == "translation" else "deg"
        k = c["trials"]
        lines.append(f"{n:>2} {size:>8.1f} {unit:<3} {label:>13} {c['correct'] / k:>8.0%} "
                     f"{c['honest'] / k:>7.0%} {c['confident wrong'] / k:>10.0%} "
                     f"{c['>cov'] / k:>6.0%}")
    wrong = sum(c["confident wrong"] for c in cells.values())
    total = sum(c["trials"] for c in cells.values())
    lines.append(f"confident wrong: {wrong} of {total} answers")
    return "\n".join(lines)


def figure(cells: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(13, 7), sharey=True)
    for col, n in enumerate((4, 5, 6)):
        for row, (kind, sizes, unit) in enumerate((("translation", TRANSLATIONS_MM, "mm"),
                                                   ("rotation", ROTATIONS_DEG, "deg"))):
            ax = axes[row, col]
            for label, _ in CONFIGURATIONS:
                cs = [cells[(n, kind, s, label)] for s in sizes]
                x = [max(s, 0.2) for s in sizes]
                line, = ax.plot(x, [c["correct"] / c["trials"] for c in cs], "-o",
                                label=f"{label} correct")
                ax.plot(x, [c["confident wrong"] / c["trials"] for c in cs], "x:",
                        color=line.get_color())
            ax.set_xscale("log")
            ax.set_title(f"{n} grasps, {kind} outlier")
            ax.set_xlabel(f"outlier size ({unit}; 0 plotted at 0.2)" if kind == "translation"
                          else f"outlier size ({unit})")
            ax.set_ylim(-0.03, 1.03)
            ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("rate (o- correct, x: confident wrong)")
    axes[1, 0].set_ylabel("rate")
    axes[0, 2].legend(fontsize=7, loc="center right")
    fig.suptitle("One outlier: correct answers; the rest are honest (untrusted state), "
                 "confident wrong dotted")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=50)
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--figure", default=None, help="write the figure (PNG) here")
    args = parser.parse_args()
    cells = run(args.trials, args.seed)
    print(table(cells))
    if args.figure:
        figure(cells, args.figure)


if __name__ == "__main__":
    main()
