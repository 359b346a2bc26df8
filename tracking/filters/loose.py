"""Loosely coupled tracking: a two-step position fix per step, fed to the filter with R = its CRLB.

The tightly coupled trackers (:mod:`tracking.filters.loop`) update with the measured parameters G themselves. The
loose alternative (``StudyConfig(coupling="loose")``) runs 000's two-step estimator (Fig. 2) at every step — a
weighted least-squares position fix P̂ from the measured G with weights 1/σ_w²
(:func:`measurement.estimators.position_fix`) — and hands the filter P̂ as a measurement of P(x) with covariance
R = F(P̂)⁻¹, the CRLB of 000 eq. (15)/(17) from the same sampled σ_w².

The fixes of a run are computed before its filter (:func:`position_fix_sequence`), each started from the previous
step's fix (the first from P at the prior mean), so that they are a measurement sequence like any other: the one
loop (:func:`tracking.filters.loop.run_filters`) filters them with :class:`FixObservation` (h(x) = P(x)) and the
full R = F(P̂)⁻¹ as variances and correlations (the CRLB couples x and y). Its gate, partial updates, covariance
checks and divergence test apply unchanged, and the runs of a Monte Carlo chunk are filtered together; the NIS is
the NIS of the fix, with p degrees of freedom (p = len(P)).

Where the fix is efficient (locally linear geometry, 000's premise for eq. 17), its information equals that of G,
so the loose filter matches the tight one (the test shows it); where it is not, loose coupling loses information
(e.g. a singular or ill-conditioned snapshot FIM: that step becomes predict-only, while the tight filter still uses
the observations that the state's prior makes informative — AoA1 in ``platoon`` is an example).

Limits: one method at a time (a fusion would need a joint fix over the members' parameter vectors); the known
previous-state offset of AoA1 in matched studies (:func:`tracking.filters.loop.run_filters`' ``offsets``) is not
used; a step whose fix fails (no convergence, a singular FIM) is predict-only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from measurement.errors import MeasurementError
from measurement.estimators import position_fix
from tracking.errors import TrackingError
from tracking.filters.loop import run_filters


class FixObservation:
    """h(x) = P(x), the parameter vector of a single method in the paper's ordering, and ∂P/∂x: what the filter
    observes through a position fix (module docstring). Names as :class:`tracking.methods.observation.
    ObservationFunction`'s."""

    def __init__(self, obs) -> None:
        if len(obs.specs) != 1:
            raise TrackingError(f"loose coupling takes one method, got the fusion {obs.name!r}")
        self.spec = obs.specs[0]
        self.model = obs.models[0]
        self.D, self.dt = obs.D, obs.dt
        self.name = obs.name
        self.observation_names = tuple(self.model.parameter_names)
        self.n_obs = len(self.observation_names)
        self.angular = np.zeros(self.n_obs, dtype=bool)
        self.any_angular = False

    def h_and_jacobian_batch(self, X, offsets=None) -> tuple[np.ndarray, np.ndarray]:
        """(P (r, p), ∂P/∂x (r, p, nx)) on a stack of states."""
        return self.spec.parameters(np.asarray(X, dtype=float), self.D, self.dt)

    def h_and_jacobian(self, x, offset=None) -> tuple[np.ndarray, np.ndarray]:
        P, dP = self.h_and_jacobian_batch(np.atleast_2d(x))
        return P[0], dP[0]

    def h_batch(self, X, offset=None) -> np.ndarray:
        return self.h_and_jacobian_batch(X)[0]

    def residual(self, z, zhat) -> np.ndarray:
        return np.asarray(z, dtype=float) - np.asarray(zhat, dtype=float)


@dataclass(frozen=True)
class FixSequence:
    """Per-step position fixes of one run (:func:`position_fix_sequence`): ``z`` (n, p) the fixes P̂ and
    ``variances`` (n, p) the diagonal of their CRLB F(P̂)⁻¹, NaN at the steps without a fix; ``correlations``
    (n, p, p) the CRLB's correlation matrices (identity there); ``failed`` the number of measured steps whose fix
    failed."""

    z: np.ndarray
    variances: np.ndarray
    correlations: np.ndarray
    failed: int


def position_fix_sequence(obs: FixObservation, z, variances, x0) -> FixSequence:
    """The two-step estimator of 000 Fig. 2 at every step of one run: the weighted least-squares fix from the
    measured G (n, m) with weights 1/σ_w² (n, m) and its covariance, the CRLB of 000 eq. (15)/(17).

    Each fix starts from the previous successful one (a step of 5 ms moves P by centimetres), the first from P
    at the prior mean ``x0``; a step with a missing or unusable observation has no fix.
    """
    z = np.asarray(z, dtype=float)
    variances = np.asarray(variances, dtype=float)
    n, p = z.shape[0], obs.n_obs
    usable = (np.isfinite(z) & np.isfinite(variances) & (variances > 0)).all(axis=1)
    fixes, var = np.full((n, p), np.nan), np.full((n, p), np.nan)
    rho = np.broadcast_to(np.eye(p), (n, p, p)).copy()
    start = obs.h_and_jacobian(np.asarray(x0, dtype=float))[0]
    failed = 0
    for k in np.flatnonzero(usable).tolist():
        try:
            fix = position_fix(obs.model, z[k], variances[k], P0=start)
        except MeasurementError:
            fix = None
        ok = fix is not None and fix.success and bool(np.all(np.isfinite(fix.cov)))
        if ok:
            sd = np.sqrt(np.diagonal(fix.cov))
            ok = bool(np.all(sd > 0)) and _positive_definite(fix.cov)
        if not ok:
            failed += 1
            continue
        fixes[k], var[k], rho[k] = fix.P_hat, sd**2, fix.cov / np.outer(sd, sd)
        start = fix.P_hat
    return FixSequence(fixes, var, rho, failed)


def _positive_definite(C: np.ndarray) -> bool:
    try:
        np.linalg.cholesky(C)
    except np.linalg.LinAlgError:
        return False
    return True


def filter_fixes(obs, process, config, x0, P0, z, variances, inputs=None, per_state: bool = False, seeds=None
                 ) -> list[tuple]:
    """Loose coupling of B runs through the one loop: each run's position fixes (:func:`position_fix_sequence`
    from its measured G (B, n, m) with σ_w² (B, n, m), started at its prior mean x0 (B, nx)), then all runs' fixes
    through one :func:`tracking.filters.loop.run_filters` call with h(x) = P(x) and R = the fixes' CRLB (variances
    and correlations). ``inputs``, ``per_state`` and ``seeds`` as for ``run_filters``. Returns (FilterRun,
    FixSequence) per run."""
    fobs = FixObservation(obs)
    fixes = [position_fix_sequence(fobs, zb, vb, xb) for zb, vb, xb in zip(z, variances, x0)]
    frs = run_filters(fobs, process, config, x0, P0, np.stack([f.z for f in fixes]),
                      np.stack([f.variances for f in fixes]), inputs, None, None,
                      np.stack([f.correlations for f in fixes]), per_state, seeds)
    return list(zip(frs, fixes))
