"""The interface every parameter-measurement procedure implements, and the per-step output built from it.

A procedure maps the true link geometry to draws of the *measured parameter vector* M of 000 eq. (14) (ranges,
range differences, angles, ...), in the paper's ordering of G. :func:`measure` draws K trials per step to sample
σ_w² (the CRLB input of 000 eq. 17, and the R of a tracker), their mean error (bias), and one further independent
draw: the measurement a tracker receives.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..angles import wrap_angle
from ..errors import MeasurementError
from ..link import LinkGeometry
from ..presets import VehicleVLCParams

PATHS = ("fast", "waveform")


@dataclass(frozen=True)
class Validity:
    """Validity of a procedure per step and per observation.

    Attributes
    ----------
    valid : (n,) bool
        Every observation of the step is valid (the per-step API).
    reason : (n,) str
        Why not ('' where valid): the reasons of every invalid observation of the step, joined by '; '.
    valid_obs : (n, m) bool or None
        Validity of each observation (a link, a cell, a sensor value) in the procedure's observation order; None
        for a procedure that reports per step only (:meth:`observation_mask` then broadcasts ``valid``).
    """

    valid: np.ndarray
    reason: np.ndarray
    valid_obs: np.ndarray | None = None

    def observation_mask(self, m: int) -> np.ndarray:
        """(n, m) bool: ``valid_obs``, or ``valid`` repeated over the m observations when there is none."""
        if self.valid_obs is not None:
            return np.asarray(self.valid_obs, dtype=bool)
        return np.repeat(np.asarray(self.valid, dtype=bool)[:, None], int(m), axis=1)


def observation_validity(n: int, m: int, conditions) -> Validity:
    """Combine per-observation conditions into a :class:`Validity`.

    Parameters
    ----------
    n, m : int
        Steps and observations.
    conditions : iterable of (bad (n,) bool, reason str, observations)
        ``observations``: the indices (paper order of G) that the condition invalidates, or None for all of them
        (a broken assumption of the model itself, e.g. non-parallel vehicles for PDoA).

    A step is ``valid`` when all its observations are; its ``reason`` lists every condition that holds there.
    """
    valid_obs = np.ones((n, m), dtype=bool)
    reason = np.full(n, "", dtype=object)
    for bad, text, cols in conditions:
        bad = np.asarray(bad, dtype=bool)
        if not bad.any():
            continue
        cols = list(range(m)) if cols is None else list(cols)
        for c in cols:
            valid_obs[bad, c] = False
        reason[bad] = np.where(reason[bad] == "", text, reason[bad] + "; " + text)
    return Validity(valid=valid_obs.all(axis=1), reason=reason.astype(str), valid_obs=valid_obs)


@runtime_checkable
class Procedure(Protocol):
    """A parameter-measurement procedure of one method.

    Attributes
    ----------
    name : str
        Method name (``"pdoa"``, ``"rtof"``, ``"aoa2"``, ``"aoa1"``).
    observation_names : tuple[str, ...]
        Names of the entries of G, paper ordering (e.g. ``("d11", "d12", "d21", "d22")``).
    angular : tuple[bool, ...]
        Which entries are angles (residuals wrap to (−π, π]).
    """

    name: str
    observation_names: tuple[str, ...]
    angular: tuple[bool, ...]

    def truth(self, link: LinkGeometry) -> np.ndarray:
        """True G per step, shape (n, len(G)) [m or rad]."""

    def sample(self, link: LinkGeometry, params: VehicleVLCParams, rng: np.random.Generator, n_draws: int,
               path: str = "fast") -> np.ndarray:
        """Independent draws of the measured G, shape (n, n_draws, len(G)).

        ``path="waveform"`` simulates the sampled photocurrents (the reference); ``path="fast"`` draws from the
        sufficient statistics with the same distribution.
        """

    def validity(self, link: LinkGeometry, params: VehicleVLCParams) -> Validity:
        """Which steps satisfy the method's assumptions and have usable SNR, and why not."""

    def received_power(self, link: LinkGeometry, params: VehicleVLCParams) -> np.ndarray:
        """Optical power of each link at each receiver (sum over QRX cells), shape (n, 2, 2) [W]."""

    def snr(self, link: LinkGeometry, params: VehicleVLCParams) -> np.ndarray:
        """Per-link electrical SNR of the measurement window, shape (n, 2, 2) (linear, not dB)."""


def link_work(procedure, link: LinkGeometry, params: VehicleVLCParams) -> dict:
    """Keyword arguments that let ``sample``, ``validity``, ``received_power`` and ``snr`` of ``procedure`` on
    ``link`` share what it computes from the geometry alone: ``{"work": procedure.link_work(link, params)}`` for
    a procedure with the optional ``link_work`` (RToF: its two-leg budget and validity conditions), ``{}`` for any
    other. The numbers are the same either way; valid only for calls on this ``link``."""
    make = getattr(procedure, "link_work", None)
    return {} if make is None else {"work": make(link, params)}


@dataclass(frozen=True)
class StepMeasurements:
    """Per-step output of a procedure over a scenario (time-major).

    Attributes
    ----------
    method : str
    observation_names : tuple[str, ...]
    angular : tuple[bool, ...]
    t : (n,) [s]
    truth : (n, m)
        True G.
    z : (n, m)
        One measured parameter vector per step (independent of the K trials); NaN where invalid.
    variances : (n, m)
        Sampled σ_w² over the K trials (ddof = 1); NaN where invalid.
    bias : (n, m)
        Sample mean error over the K trials; NaN where invalid.
    received_power : (n, 2, 2) [W]
    snr : (n, 2, 2)
    valid : (n,) bool
        Every observation valid.
    reason : (n,) str
    valid_obs : (n, m) bool
        Per-observation validity (z, variances and bias are NaN where False).
    trials : int
    path : str
    """

    method: str
    observation_names: tuple[str, ...]
    angular: tuple[bool, ...]
    t: np.ndarray
    truth: np.ndarray
    z: np.ndarray
    variances: np.ndarray
    bias: np.ndarray
    received_power: np.ndarray
    snr: np.ndarray
    valid: np.ndarray
    reason: np.ndarray
    trials: int
    path: str
    valid_obs: np.ndarray | None = None

    @property
    def n_steps(self) -> int:
        return int(self.t.shape[0])


def residual(procedure: Procedure, draws: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """draws − truth with angular entries wrapped to (−π, π]; ``truth`` broadcasts against ``draws``."""
    err = np.asarray(draws, dtype=float) - truth
    ang = np.asarray(procedure.angular, dtype=bool)
    if ang.any():
        err[..., ang] = wrap_angle(err[..., ang])
    return err


def measure(procedure: Procedure, link: LinkGeometry, params: VehicleVLCParams, rng: np.random.Generator,
            trials: int = 100, path: str = "fast") -> StepMeasurements:
    """Run ``procedure`` over every step: K = ``trials`` draws for σ_w² and bias, plus one measurement.

    Invalid observations (method assumption violated, link outside FOV, SNR collapsed) get NaN measurement,
    variance and bias, and their step a reason; they never yield a silent number. The other observations of the
    step keep their values (``valid_obs``).
    """
    if not isinstance(trials, (int, np.integer)) or trials < 2:
        raise MeasurementError(f"trials must be an integer >= 2, got {trials!r}")
    if path not in PATHS:
        raise MeasurementError(f"path must be one of {PATHS}, got {path!r}")
    truth = procedure.truth(link)
    validity = procedure.validity(link, params)
    draws = procedure.sample(link, params, rng, trials + 1, path=path)
    err = residual(procedure, draws, truth[:, None, :])
    z = truth + err[:, 0, :]
    variances = np.var(err[:, 1:, :], axis=1, ddof=1)
    bias = np.mean(err[:, 1:, :], axis=1)
    bad = ~validity.observation_mask(truth.shape[1])
    for arr in (z, variances, bias):
        arr[bad] = np.nan
    ang = np.asarray(procedure.angular, dtype=bool)
    if ang.any():
        z[:, ang] = wrap_angle(z[:, ang])
    return StepMeasurements(
        method=procedure.name, observation_names=tuple(procedure.observation_names),
        angular=tuple(procedure.angular), t=link.t, truth=truth, z=z, variances=variances, bias=bias,
        received_power=procedure.received_power(link, params), snr=procedure.snr(link, params),
        valid=validity.valid.copy(), reason=validity.reason.copy(), trials=int(trials), path=path,
        valid_obs=~bad)
