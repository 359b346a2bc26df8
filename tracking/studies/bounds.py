"""Per-step Cramér-Rao bounds over a driving scenario from sampled parameter variances (000 Section IV).

For every step of a scenario, the method's measurement procedure is simulated K times to sample σ_w² of each
observation (000 Section IV: "run this multiple times, and sample the output variance"), and the snapshot
CRLB of 000 eq. (15)/(17) is evaluated with those variances at the true parameters.

Method/scenario applicability is the registered method's (000 Section IV: PDoA needs longitudinally parallel
vehicles, only ``platoon``; AoA1 a constant relative heading, not ``lane-change``). Outside it, the study is refused
unless
``allow_invalid`` asks for it; steps where the procedure is invalid (link out of FOV, SNR collapsed, assumption
violated) get NaN bounds with a reason. Where the Fisher information is singular (AoA1 in ``platoon``: TX1 moves
along its own bearing) the step is not ``valid`` (no bound on the whole P) but every parameter orthogonal to the null
space keeps its bound (F⁺)_ii (Stoica & Marzetta 2001, :func:`measurement.bounds.estimable_crlb`); the others are
NaN (unbounded) and ``estimable`` says which.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from measurement.presets import vehicle_preset
from measurement.procedures.base import StepMeasurements, measure
from measurement.procedures.qrx_designs import DEFAULT_QRX
from tracking.errors import TrackingError
from tracking.methods.registry import check_scenario, get_method
from tracking.methods.registry import fusion_members as method_names
from tracking.models.delayed_state import baseline_steps
from tracking.studies.config import DEFAULT_AOA1_DT
from tracking.studies.config import procedure_options as qrx_options
from tracking.studies.scenario_input import link_from_scenario
from tracking.studies.snapshot import snapshot_bound


def applicability(method: str, scenario: str) -> str:
    """'' if ``method`` may be studied in ``scenario``, else the reason it may not (from the method registry)."""
    ok, why = check_scenario(method, scenario)
    return "" if ok else why


def observation_model(method: str, L: float, D: float):
    """The observation model of a registered vehicle ``method`` for receiver / transmitter separations L, D."""
    return get_method(method).model_factory(L, D)


@dataclass(frozen=True)
class BoundSweep:
    """Per-step bound of one method over one scenario and noise condition (time-major).

    Attributes
    ----------
    scenario, method, noise : str
    trials : int
        K, the number of procedure runs per step used to sample σ_w².
    t : (n,) [s]
    P : (n, p) [m]
        True parameter vector (paper ordering, ``parameter_names``).
    variances : (n, m) [m² or rad²]
        Sampled σ_w² (NaN where invalid).
    sqrt_crlb : (n, p) [m]
        √diag(F⁻¹); at singular steps √diag(F⁺) for the estimable parameters; NaN where invalid or not estimable.
    valid : (n,) bool
        The measurement is valid and F has full rank.
    estimable : (n, p) bool
        The parameter has a finite bound (all at valid steps; the estimable ones at singular steps).
    reason : (n,) str
    measurements : StepMeasurements
        The procedure's full per-step output (bias, received power, SNR, ...).
    """

    scenario: str
    method: str
    noise: str
    trials: int
    parameter_names: tuple[str, ...]
    observation_names: tuple[str, ...]
    t: np.ndarray
    P: np.ndarray
    variances: np.ndarray
    sqrt_crlb: np.ndarray
    valid: np.ndarray
    reason: np.ndarray
    measurements: StepMeasurements
    estimable: np.ndarray

    @property
    def sqrt_crlb_x11(self) -> np.ndarray:
        return self.sqrt_crlb[:, 0]

    @property
    def sqrt_crlb_y11(self) -> np.ndarray:
        return self.sqrt_crlb[:, 1]


def bound_sweep(scenario, method: str, noise: str = "low", trials: int = 100, seed: int = 0,
                path: str = "fast", allow_invalid: bool = False, procedure_options: dict | None = None,
                qrx: str = DEFAULT_QRX, aoa1_dt: float = DEFAULT_AOA1_DT) -> BoundSweep:
    """Sample σ_w² at every step of ``scenario`` and evaluate the snapshot CRLB of ``method``.

    Parameters
    ----------
    scenario : VehicleScenario
        From ``scenarios.get(name)``.
    method : str
        One of ``pdoa``, ``rtof``, ``aoa2``, ``aoa1``.
    noise : str
        ``low`` or ``high`` (000 Table I).
    trials : int
        K ≥ 2 procedure runs per step.
    seed : int
        Seed of the variance draw (``numpy.random.default_rng(seed)``).
    path : str
        ``fast`` (sufficient statistics) or ``waveform`` (full 10 MHz waveform; slow).
    allow_invalid : bool
        Study a method outside its assumptions (the bound then describes a biased estimator: see the bias).
    procedure_options : dict, optional
        Keyword options of the procedure (override ``qrx``).
    qrx : str
        QRX design of an AoA procedure (``"planoconvex"``, 000 ref. [9], default; ``"aperture"``).
    aoa1_dt : float [s]
        AoA1's baseline Δt, a positive multiple of the scenario's step: the pair (t − Δt, t) of the procedure and
        of the true P (:class:`measurement.procedures.aoa1.AoA1Procedure`).
    """
    spec = get_method(method)
    if spec.platform != "vehicle" or "+" in method:
        raise TrackingError(f"method must be one of {', '.join(method_names('vehicle'))}, got {method!r}")
    reason = applicability(spec.name, scenario.name)
    if reason and not allow_invalid:
        raise TrackingError(f"method {method!r} is not valid in scenario {scenario.name!r}: {reason} "
                            "(pass allow_invalid to study the resulting bias)")
    params = vehicle_preset(noise)
    lag = baseline_steps(aoa1_dt, 1.0 / float(scenario.rate_hz), "aoa1_dt")
    procedure = spec.procedure_factory(**{**qrx_options(spec, qrx, lag), **(procedure_options or {})})
    link = link_from_scenario(scenario)
    meas = measure(procedure, link, params, np.random.default_rng(seed), trials=trials, path=path)
    lag = getattr(procedure, "lag", None)
    P, ok = (spec.parameters_from_tx(scenario.tx, scenario.D) if lag is None
             else spec.parameters_from_tx(scenario.tx, scenario.D, lag))
    # A quantised measurement (RToF's clock counter) can give K identical draws at high SNR: a sampled variance of
    # 0 (likely for K <= 4), which bounds nothing. Such steps are reported, not turned into an infinite information.
    degenerate = meas.valid & ~np.all(np.isfinite(meas.variances) & (meas.variances > 0), axis=1)
    valid = meas.valid & ok & ~degenerate
    model = spec.model_factory(scenario.L, scenario.D)
    bound = snapshot_bound([(tuple(model.parameter_names), model, P, meas.variances)], valid)
    sqrt_crlb = np.sqrt(np.diagonal(bound.crlb, axis1=-2, axis2=-1))
    singular = bound.singular
    reasons = meas.reason.astype(object).copy()
    reasons[~ok & (reasons == "")] = "no previous step (AoA1 needs two instants)"
    reasons[degenerate] = (f"sampled variance 0 in K = {int(trials)} trials (quantised measurement: all draws "
                           "equal); use more trials")
    reasons[singular] = "singular Fisher information"
    return BoundSweep(
        scenario=scenario.name, method=spec.name, noise=noise, trials=int(trials),
        parameter_names=tuple(model.parameter_names), observation_names=tuple(model.observation_names),
        t=scenario.t, P=P, variances=meas.variances, sqrt_crlb=sqrt_crlb, valid=valid & ~singular,
        reason=reasons.astype(str), measurements=meas, estimable=bound.estimable)
