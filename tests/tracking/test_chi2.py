"""tracking.filters.chi2 equals scipy.stats.chi2 bit for bit on every value this package uses."""

from __future__ import annotations

import numpy as np
from scipy.special import chdtri
from scipy.stats import chi2

from tracking.filters.chi2 import chi2_isf, chi2_ppf, chi2_sf

# the probabilities used: the gate (FilterConfig.gate_probability), 95 % intervals' tails, the robot's 0.9999
USED_P = [0.95, 0.99, 0.999, 0.9999, 0.99999, 0.025, 0.975, 0.005, 0.995, 0.05, 0.5, 1e-6, 1 - 1e-6]
# dof: 1..12 observations, time sums n_x · n_steps, M runs · n_x, Σ NIS dof over divergence windows
USED_DOF = list(range(1, 61)) + [6 * 1201, 4 * 1201, 2 * 1201, 3 * 2401, 100, 500, 1000, 6000, 10 ** 5, 1e-300]


def test_ppf_is_bit_identical_on_the_used_values():
    P, D = np.meshgrid(USED_P, USED_DOF)
    assert np.array_equal(chi2_ppf(P, D), chi2.ppf(P, D))


def test_ppf_and_sf_are_bit_identical_on_a_random_grid(rng):
    p = np.concatenate([rng.uniform(0, 1, 3000), [0.0, 1.0]])
    dof = rng.uniform(0.1, 3e4, p.size)
    assert np.array_equal(chi2_ppf(p, dof), chi2.ppf(p, dof))
    x = dof * rng.uniform(0, 3, p.size)
    assert np.array_equal(chi2_sf(x, dof), chi2.sf(x, dof))
    k = rng.integers(1, 5000, p.size)          # integer dof, as the divergence test passes them
    assert np.array_equal(chi2_sf(x, k), chi2.sf(x, k))


def test_scalars_and_invalid_input_match():
    assert chi2_ppf(0.95, 3) == chi2.ppf(0.95, 3) and np.ndim(chi2_ppf(0.95, 3)) == 0
    assert chi2_sf(7.0, 3) == chi2.sf(7.0, 3)
    for p, d in ((0.5, 0), (0.5, -1), (1.5, 3), (-0.1, 3), (np.nan, 3)):
        assert np.isnan(chi2_ppf(p, d)) and np.isnan(chi2.ppf(p, d))
    assert np.isnan(chi2_sf(1.0, 0)) and np.isnan(chi2.sf(1.0, 0))
    assert chi2_ppf(1.0, 4) == np.inf == chi2.ppf(1.0, 4)


def test_a_wrong_formula_would_be_caught():
    """chdtri(ν, 1 − p) gives the same quantile mathematically, not bit for bit: the test above resolves that."""
    P, D = np.meshgrid(USED_P, USED_DOF[:-1])
    assert not np.array_equal(chdtri(D, 1 - P), chi2.ppf(P, D))
    assert np.allclose(chdtri(D, 1 - P), chi2.ppf(P, D), rtol=1e-10)


def test_isf_is_scipy_stats_bit_for_bit():
    """The divergence monitor's window threshold: chi2.isf(1e-6, dof) for every dof it meets."""
    q = np.array([1e-9, 1e-6, 1e-4, 0.05, 0.5])[:, None]
    dof = np.arange(1, 2401)[None, :]
    assert np.array_equal(chi2_isf(q, dof), chi2.isf(q, dof))
