"""The outlier study of issue 11: is an estimate with one bad grasp ever confidently wrong?

Grasp sets of 4, 5 and 6 grasps (:func:`grasp_set`: the paper's L-bar triplet plus grasps on
oblique axes) are measured with the declared noise, one grasp gets an outlier (a shift of its
offset along the jaw axis, or a tilt of the jaw axis), and every estimator configuration
(least squares with data snooping, and each robust kernel) reports a pose and a state
(:attr:`estimator.Diagnostics.state`). Each trial is classified:

- **correct**: the state is trusted (``"consistent"`` or ``"rejected_identified"``) and the pose
  error is inside the reported 99.99 % region;
- **honest**: the state is not trusted (``"identified"``, ``"unattributable"``,
  ``"rejected_unattributable"``, ``"inconsistent"``, ``"unchecked"``), or the estimator raised
  one of its named errors: the user is told not to use the pose as it is;
- **confident wrong**: the state is trusted and the pose error is outside what the estimate
  reports: its Mahalanobis distance in the reported covariance exceeds
  ``sqrt(CONFIDENT_WRONG_CHI2) + bias_bound``. :data:`CONFIDENT_WRONG_CHI2` is ``chi2(6)`` at
  ``1 - 1e-4`` (33.1: Gaussian noise alone goes beyond it once in 10 000 trials) and
  ``bias_bound`` (:attr:`estimator.Reliability.bias_bound`) the shift that an outlier below the
  minimal detectable bias can cause, which the estimate reports with its state (Baarda's
  external reliability: no test can see such an outlier, so no estimator can promise less).

Also recorded: whether the error is beyond the plain covariance region (``nees`` above
:data:`CONFIDENT_WRONG_CHI2`), so that the effect of undetectable outliers is shown, not hidden.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

import estimator
from estimator import se3
from planning.paper_grasps import jaw_frame, paper_grasps
from sim.errors import SimConfigError

__all__ = [
    "CONFIDENT_WRONG_CHI2",
    "CONFIGURATIONS",
    "THREE_SIGMA_CHI2",
    "OutlierTrial",
    "grasp_set",
    "outlier_trial",
]

#: ``chi2(6)`` quantile at ``1 - 1e-4``: beyond it, a trusted estimate is confidently wrong.
CONFIDENT_WRONG_CHI2 = 33.10686
#: ``chi2(6)`` quantile at 0.9973 (the 1-D 3-sigma probability).
THREE_SIGMA_CHI2 = 20.06196
#: Estimator configurations of the study: ``(label, robust kernel or None)``.
CONFIGURATIONS = (("least squares", None), ("huber", "huber"), ("cauchy", "cauchy"),
                  ("tukey", "tukey"), ("gnc", "gnc"))
_EXTRA_AXES = ((1.0, 1.0, 1.0), (1.0, -1.0, 1.0), (-1.0, 1.0, 1.0))
_EXTRA_CENTRES = ((0.0, -0.03, 0.02), (0.0, -0.06, 0.04), (0.0, 0.0, 0.03))


def grasp_set(n: int) -> np.ndarray:
    """``(n, 4, 4)`` planned jaw poses (object frame, m): the L-bar triplet plus ``n - 3``.

    The extra grasps have oblique jaw axes (cube diagonals), so every set spans 3-D well.
    """
    if not 3 <= n <= 3 + len(_EXTRA_AXES):
        raise SimConfigError(f"n must be in [3, {3 + len(_EXTRA_AXES)}], got {n}")
    extra = [jaw_frame(np.array(c), np.array(a), np.cross(a, (0.3, 0.5, 0.7)))
             for a, c in zip(_EXTRA_AXES[: n - 3], _EXTRA_CENTRES, strict=False)]
    return np.array([*paper_grasps("l_bar"), *extra])


@dataclass(frozen=True)
class OutlierTrial:
    """One trial of one configuration.

    Attributes:
        label: The configuration's label.
        state: The reported state, or the name of the named error raised.
        nees: Squared Mahalanobis pose error in the reported covariance (``nan`` on error).
        bias_bound: The estimate's :attr:`estimator.Reliability.bias_bound` (``nan`` on error).
        outcome: ``"correct"``, ``"honest"`` or ``"confident wrong"``.
    """

    label: str
    state: str
    nees: float
    bias_bound: float
    outcome: str

    @property
    def beyond_covariance(self) -> bool:
        """Trusted, and the error is beyond the plain 99.99 % covariance region."""
        return self.outcome != "honest" and self.nees > CONFIDENT_WRONG_CHI2


def outlier_trial(
    n: int, kind: str, size: float, rng: np.random.Generator, *,
    configurations: Sequence[tuple[str, str | None]] = CONFIGURATIONS,
    sigma_translation: float = 2e-4, sigma_rotation: float = math.radians(0.1),
) -> list[OutlierTrial]:
    """Measure one grasp set with one outlier and classify every configuration's answer.

    Args:
        n: Number of grasps (4 to 6).
        kind: ``"translation"`` (offset along the jaw axis, ``size`` in m) or ``"rotation"``
            (tilt about the jaw's x axis, ``size`` in rad).
        size: The outlier's size (0: none).
        rng: Source of the object pose, the outlier grasp and the noise.
        configurations: ``(label, robust)`` pairs to run.
        sigma_translation: Declared and simulated offset noise, m.
        sigma_rotation: Declared and simulated tilt noise, rad.

    Returns:
        One :class:`OutlierTrial` per configuration.
    """
    T_og = grasp_set(n)
    T_true = se3.exp(np.r_[rng.normal(scale=0.5, size=3), rng.normal(scale=0.2, size=3)])
    bad = int(rng.integers(n))
    observations = []
    for k, T in enumerate(T_og):
        xi = np.zeros(6)
        xi[[0, 2]] = rng.normal(scale=sigma_rotation, size=2)
        xi[4] = rng.normal(scale=sigma_translation)
        # The free coordinates move too (the jaw conforms): they must not matter.
        xi[[1, 3, 5]] = rng.normal(scale=[0.05, 2e-3, 2e-3])
        if k == bad:
            xi[4 if kind == "translation" else 0] += size
        observations.append(estimator.GraspObservation(
            T, T_true @ T @ se3.exp(xi), sigma_translation=sigma_translation,
            sigma_rotation=sigma_rotation))
    out = []
    for label, robust in configurations:
        try:
            est = estimator.estimate(observations, method="gtsam", robust=robust)
        except estimator.EstimatorError as exc:
            out.append(OutlierTrial(label, type(exc).__name__, math.nan, math.nan, "honest"))
            continue
        err = se3.log(se3.inverse(T_true) @ est.T_ref_object)
        nees = float(err @ np.linalg.solve(est.covariance, err))
        rel = est.diagnostics.reliability
        trusted = rel is not None and rel.trusted
        bound = rel.bias_bound if rel is not None else math.nan
        wrong = math.sqrt(nees) > math.sqrt(CONFIDENT_WRONG_CHI2) + bound
        outcome = "honest" if not trusted else "confident wrong" if wrong else "correct"
        out.append(OutlierTrial(label, est.diagnostics.state, nees, bound, outcome))
    return out
