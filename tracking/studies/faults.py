"""Injected measurement faults: lost observations (dropouts) and gross errors (outliers).

A study asks how a tracker behaves when measurements do not arrive as the procedure promises. Two independent
faults act on each valid observation of each step (``StudyConfig.dropout``, ``outliers``, ``outlier_sigma``; CLI
``--dropout``, ``--outliers``, ``--outlier-sigma``):

* **dropout**: with probability p_d the observation is lost (NaN: the filter leaves it out of H, R and the
  residual; a step that loses all its observations is predict-only);
* **outlier**: with probability p_o a kept observation is replaced by G_true ± S σ_w, with a random sign and
  S = ``outlier_sigma`` (default 20) in units of the observation's own σ_w (the sampled one): a gross error of
  fixed size. Its contribution to the NIS is ≈ S² (400 at the default), far above the χ²(m) gate (15.1 at
  m = 1, 0.9999), so the gate rejects the step; for S ≲ 4 it is accepted and inflates the NIS.

They are drawn from their own child of the run's SeedSequence (child 4: children 0-3 are the truth, the initial
error, the measurement and the variances), for every (step, observation) whether it is valid or not, so changing
p_d or p_o changes no other draw and the same seed gives the same faults at every rate (a smaller rate's faults
are a subset of a larger one's: one uniform per entry and fault).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from measurement.angles import wrap_angle

FAULT_CHILD = 4
"""Index of the faults' child in the run's SeedSequence."""


@dataclass(frozen=True)
class InjectedFaults:
    """Measurements after fault injection.

    Attributes
    ----------
    z : (n, m)
        The measurements the filter receives (NaN where invalid or dropped) [m or rad].
    dropped : (n, m) bool
        Valid observations that were lost.
    outlier : (n, m) bool
        Valid observations replaced by an outlier.
    """

    z: np.ndarray
    dropped: np.ndarray
    outlier: np.ndarray


def inject_faults(z, truth, sigma, angular, rng: np.random.Generator, dropout: float = 0.0,
                  outliers: float = 0.0, outlier_sigma: float = 20.0) -> InjectedFaults:
    """Apply dropouts and outliers (module docstring) to the finite entries of ``z``.

    Parameters
    ----------
    z, truth : (n, m)
        Measured and true G [m or rad]; NaN entries of z (invalid observations) are left alone.
    sigma : (n, m)
        σ_w of each observation [m or rad] (the outlier's unit).
    angular : (m,) bool
        Angular entries (outliers wrapped to (−π, π]).
    rng : numpy.random.Generator
        The faults' own generator.
    dropout, outliers : float
        Probabilities p_d, p_o in [0, 1].
    outlier_sigma : float
        S > 0.
    """
    z = np.asarray(z, dtype=float)
    n, m = z.shape
    u_drop = rng.random((n, m))
    u_out = rng.random((n, m))
    sign = np.where(rng.random((n, m)) < 0.5, -1.0, 1.0)
    present = np.isfinite(z)
    dropped = present & (u_drop < dropout)
    outlier = present & ~dropped & (u_out < outliers)
    out = z.copy()
    if outlier.any():
        bad = np.asarray(truth, dtype=float) + sign * float(outlier_sigma) * np.asarray(sigma, dtype=float)
        ang = np.asarray(angular, dtype=bool)
        if ang.any():
            bad[:, ang] = wrap_angle(bad[:, ang])
        out[outlier] = bad[outlier]
    out[dropped] = np.nan
    return InjectedFaults(z=out, dropped=dropped, outlier=outlier)
