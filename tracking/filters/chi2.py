"""χ² quantiles and tail probabilities from :mod:`scipy.special`, without importing :mod:`scipy.stats`.

``scipy.stats`` costs ~0.3-0.5 s to import (its docstring machinery parses every distribution); the NEES / NIS
intervals, the χ² gate and the NIS divergence test need only two functions of the χ² distribution:

    ppf(p, ν) = 2 P⁻¹(ν/2, p)      (P⁻¹ the inverse regularised lower incomplete gamma, ``gammaincinv``)
    sf(x, ν)  = Q(ν/2, x/2)        (``chdtrc``)
    isf(q, ν) = the x with sf(x, ν) = q   (``chdtri``)

which is how ``scipy.stats.chi2`` computes them (its ``_ppf``, ``_sf`` and ``_isf``, then × scale 1 + loc 0): the
values are bit-identical to ``chi2.ppf`` / ``chi2.sf`` / ``chi2.isf`` (``tests/tracking/test_chi2.py`` checks every
probability and dof this package uses, and a random grid). ``chdtri(ν, 1 − p)`` is *not* bit-identical to
``chi2.ppf(p, ν)`` (it inverts the upper tail), so the ppf does not use it.
"""

from __future__ import annotations

import numpy as np
from scipy.special import chdtrc, chdtri, gammaincinv

__all__ = ["chi2_isf", "chi2_ppf", "chi2_sf"]


def chi2_ppf(p, dof):
    """Quantile of χ²(``dof``) at probability ``p`` (broadcast; NaN where ``dof`` ≤ 0 or ``p`` ∉ [0, 1]),
    = ``scipy.stats.chi2.ppf(p, dof)`` bit for bit."""
    p = np.asarray(p, dtype=float)
    dof = np.asarray(dof, dtype=float)
    ok = (dof > 0) & (p >= 0) & (p <= 1)
    with np.errstate(invalid="ignore"):
        out = 2.0 * gammaincinv(dof / 2.0, p)
    out = np.where(ok, out, np.nan)
    return out[()] if out.ndim == 0 else out


def chi2_sf(x, dof):
    """Upper-tail probability of χ²(``dof``) at ``x`` (broadcast; NaN where ``dof`` ≤ 0),
    = ``scipy.stats.chi2.sf(x, dof)`` bit for bit."""
    x = np.asarray(x, dtype=float)
    dof = np.asarray(dof, dtype=float)
    out = np.where(dof > 0, chdtrc(dof, x), np.nan)
    return out[()] if out.ndim == 0 else out


def chi2_isf(q, dof):
    """Upper-tail quantile of χ²(``dof``): the x with sf(x) = ``q`` (broadcast; NaN where ``dof`` ≤ 0),
    = ``scipy.stats.chi2.isf(q, dof)`` bit for bit."""
    q = np.asarray(q, dtype=float)
    dof = np.asarray(dof, dtype=float)
    out = np.where(dof > 0, chdtri(np.where(dof > 0, dof, 1.0), q), np.nan)
    return out[()] if out.ndim == 0 else out
