"""Snapshot bounds: the CRLB of one step's parameters from that step's sampled σ_w² (000 eq. 15-17), for one
method or a fusion, and the measurement information J_z of the posterior bound.

A fusion's snapshot vector is the union of its members' :attr:`~tracking.methods.spec.MethodSpec.snapshot_names`
in the order of :data:`tracking.methods.vehicle.SNAPSHOT_ORDER` (names outside it follow in order of appearance);
each member's FIM J_iᵀ diag(1/σ²) J_i is placed at its names and the FIMs add (independent noise: 000 eq. 17 sums
over observations). A step where only some observations are valid (a link outside the FOV, a dropout) is bounded
from its valid observations: 000 eq. (17) sums the information of the observations a step delivers, and the
CRLB of that step's estimate from what it received is the inverse of that sum; it is NaN (``singular``) where
they do not determine the parameters (e.g. PDoA with one of its two range differences). Each member keeps its own
model (AoA1 with its constant-heading TX2), so the fused bound is never
above a member's alone (the Schur complement of an added PSD information is PSD).

Where F is singular, the bound of every parameter orthogonal to its null space is still reported: (F⁺)_ii, the CRLB of
an estimable function (Stoica & Marzetta 2001; :func:`measurement.bounds.estimable_crlb` gives the null-space and
tolerance rule); the others are NaN (unbounded). Full-rank steps are F⁻¹ exactly as before. Runs (√CRLB of x11, y11)
and bound sweeps use this one rule, so they agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from measurement.bounds import estimable_crlb, fisher_information
from measurement.errors import MeasurementError
from tracking.methods.information import measurement_information
from tracking.methods.vehicle import SNAPSHOT_ORDER
from tracking.models.vehicle import NX


def snapshot_layout(name_lists) -> tuple[str, ...]:
    """The union of several members' snapshot names, in :data:`SNAPSHOT_ORDER` first, others after."""
    seen: list[str] = []
    for names in name_lists:
        seen += [n for n in names if n not in seen]
    known = [n for n in SNAPSHOT_ORDER if n in seen]
    return tuple(known + [n for n in seen if n not in SNAPSHOT_ORDER])


@dataclass(frozen=True)
class SnapshotBound:
    """Per-step snapshot CRLB over the union of the members' parameters.

    Attributes
    ----------
    names : tuple[str, ...]
        The snapshot vector's entries (:func:`snapshot_layout`).
    crlb : (n, k, k)
        F⁻¹ where the step is usable and F has full rank; where F is singular, F⁺ in the rows and columns of the
        estimable parameters and NaN in the others; NaN at steps that are not usable.
    usable : (n,) bool
        Valid, with at least one finite and positive σ_w² (observations without one add nothing).
    singular : (n,) bool
        Usable, but F is rank-deficient.
    estimable : (n, k) bool
        Usable and the parameter is orthogonal to the null space of F (all of them where F has full rank).
    """

    names: tuple[str, ...]
    crlb: np.ndarray
    usable: np.ndarray
    singular: np.ndarray
    estimable: np.ndarray

    def sqrt_diag(self, names) -> np.ndarray:
        """√ of the CRLB's diagonal entries ``names``, (n, len(names)) [m]; NaN where not bounded."""
        ix = [self.names.index(n) for n in names]
        return np.sqrt(np.stack([self.crlb[:, i, i] for i in ix], axis=1))


def snapshot_bound(members, valid) -> SnapshotBound:
    """The fused snapshot CRLB (module docstring).

    Parameters
    ----------
    members : sequence of (snapshot_names, model, P (n, p), variances (n, m))
        Each member's names of its P entries, observation model (``jacobian``), true P and sampled σ_w².
    valid : (n,) bool
        Steps to bound (with some valid observation); the observations used are those with a finite, positive
        σ_w² (NaN marks an invalid observation).
    """
    valid = np.asarray(valid, dtype=bool)
    n = valid.shape[0]
    names = snapshot_layout([m[0] for m in members])
    k = len(names)
    F = np.zeros((n, k, k))
    ok = np.zeros(n, dtype=bool)
    for member_names, model, P, var in members:
        cols = np.array([names.index(c) for c in member_names])
        with np.errstate(invalid="ignore"):
            obs_ok = np.isfinite(var) & (var > 0)
        good = valid & obs_ok.any(axis=1)
        ok |= good
        if not np.any(good):
            continue
        J = np.where(obs_ok[good][:, :, None], model.jacobian(P[good]), 0.0)
        w = np.where(obs_ok[good], var[good], 1.0)
        F[np.ix_(np.flatnonzero(good), cols, cols)] += fisher_information(J, w)
    C = np.full((n, k, k), np.nan)
    singular = np.zeros(n, dtype=bool)
    estimable = np.zeros((n, k), dtype=bool)
    rows = np.flatnonzero(ok)
    if rows.size:
        eb = estimable_crlb(F[rows])
        C[rows] = eb.crlb
        singular[rows] = eb.rank < k
        estimable[rows] = eb.estimable
    return SnapshotBound(names=names, crlb=C, usable=ok, singular=singular, estimable=estimable)


def true_measurement_information(obs, X_true: np.ndarray, variances: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """J_z,k = H(x_k)ᵀ R_k⁻¹ H(x_k) on the truth (validated models) over the observations with a finite σ_w²,
    zero at invalid steps, (n, nx, nx)."""
    var = np.where(np.asarray(valid, dtype=bool)[:, None], variances, np.nan)
    H = np.zeros((X_true.shape[0], obs.n_obs, NX))
    good = np.any(np.isfinite(var), axis=1)
    if np.any(good):
        try:
            H[good] = obs.jacobian(X_true[good])
        except MeasurementError:
            # a partial step can keep observations of a model undefined at the truth (AoA1's bearings with no
            # relative displacement): those steps add no information
            for k in np.flatnonzero(good):
                try:
                    H[k] = obs.jacobian(X_true[k])
                except MeasurementError:
                    var[k] = np.nan
    return measurement_information(H, var)
