"""The chi-square tail and quantile shared by the diagnostics, reliability and the studies.

scipy is imported at the first call, not with :mod:`estimator` (it costs ~0.1 s).
"""

from __future__ import annotations

import numpy as np

__all__ = ["chi2_ppf", "chi2_sf"]


def chi2_sf(dof: object, x: object) -> np.ndarray:
    """``P(chi2(dof) > x)``, elementwise over arrays of degrees of freedom and values."""
    from scipy import special

    return special.chdtrc(dof, x)


def chi2_ppf(q: object, dof: object) -> np.ndarray:
    """The ``q`` quantile of ``chi2(dof)``, elementwise.

    ``scipy.stats.chi2.ppf`` without importing :mod:`scipy.stats` (~0.8 s).
    """
    from scipy import special

    return special.chdtri(dof, 1.0 - np.asarray(q, dtype=float))
