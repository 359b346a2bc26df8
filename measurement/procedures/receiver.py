"""Per-receiver signal synthesis shared by every signal-level procedure (000 eq. 1-4, Table I).

Everything a procedure needs before its own estimator:

1. :func:`link_budget` — per-link and per-QRX-cell LoS gains (:mod:`.qrx` optics on top of
   :func:`measurement.channel.los_gain`), mean received optical powers, tone photocurrent amplitudes, delays
   τ_ij = d_ij / c, noise variances (000 eq. 4, from the *total* mean power of both tones, since shot noise is
   driven by all the light received) and the window SNR of each link.
2. :func:`sample_tone_iq` — draws of the complex tone statistics X = (2/N) Σ_k r[k] e^{−j2πf t_k} of every
   channel (a receiver, or one QRX cell) at every tone, by one of two paths:

   * ``path="waveform"`` (the reference): synthesise r(t) = DC + Σ_j Re(X_j e^{j2πf_j t}) + μ(t) at
     f_s = B = 10 MHz, N = 50 000 samples per 5 ms window, μ white Gaussian of variance σ² (000 eq. 1, 4a), then
     project it on each tone (:func:`project`). The tones are synthesised once per step and the noise is drawn
     in place, in chunks of the step's draws, so that memory stays bounded (``max_elements`` samples).
   * ``path="fast"``: the same statistics drawn directly (:func:`measurement.procedures.signals.sample_iq`):
     for an integer number of periods of each tone in the window, the DC term and the other tone project to
     zero, and the noise gives independent Gaussian Re X, Im X of variance 2σ²/N each, independent across tones
     and channels.

   A procedure computes everything after X with one code path, so the two paths differ only in how X is made.

Signal model (:mod:`.signals`): TX j emits P_j(t) = P_peak/2 (1 + cos(2πf_j (t − t_0) + φ_0j)); through gain H a
channel receives the mean power H·P_peak/2 and a photocurrent tone of amplitude a = γ H P_peak/2, phasor
a·exp(j(φ_0j − 2π f_j (τ + t_0))). The DC photocurrent of a channel is Σ_j a_j.

Noise (000 eq. 4): a whole QRX (the sum of its cells, as PDoA and RToF use it, 000 Sec. IV) has
σ_i² = 2qγ P_r,i B + 2q I_bg I_B2 B + σ_thermal², with P_r,i the total mean optical power of both tones at QRX i.
Each cell c has its own noise, σ_c² = 2qγ P_c B + ¼ (2q I_bg I_B2 B + σ_thermal²) (``share = 1/4`` of
:func:`measurement.noise.soner_noise_components`): signal shot noise from the light on that cell, and a quarter of
the background shot and TIA thermal terms, so that Σ_c σ_c² = σ_i² and the cell-wise (AoA) and summed (PDoA, RToF)
methods see the same SNR, as 000 Sec. IV requires. Shot noise is taken white with the mean power (000 eq. 4b), not
cyclostationary with the instantaneous power.

Window SNR of a link: SNR = a² / (2σ²/N) = N · (a²/2) / σ², the tone power over the noise power in B times the
processing gain N. The phase of that tone then has variance 1/SNR to first order.

Array conventions: ``[k, i, j]`` = step k, QRX i+1, TX (tone) j+1; per-cell arrays ``[k, i, c, j]`` or ``[k, i, c]``
with c in :data:`.qrx.CELL_NAMES` order; draws of X are ``(n_steps, n_draws, n_channels, n_tones)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..channel import los_gain
from ..constants import C_LIGHT
from ..errors import MeasurementError, require_positive
from ..link import LinkGeometry
from ..noise import soner_noise_components, soner_noise_variance
from ..presets import VehicleVLCParams
from .base import PATHS, Validity
from .qrx import QRXOptics
from .signals import check_integer_periods, mean_received_power, sample_iq, sample_times, tone_amplitude

DEFAULT_MAX_ELEMENTS = 1 << 22
"""Largest number of float64 waveform samples held at once by the waveform path (32 MiB)."""

DEFAULT_BLOCK_ELEMENTS = 1 << 17
"""Complex statistics per block of steps in the procedures (2 MiB): the fast path is memory-bound, and blocks that
stay in cache are ~3× faster than one scenario-sized array (every block is vectorised over its steps and draws)."""


@dataclass(frozen=True)
class LinkBudget:
    """Optical and electrical budget of the 2 × 2 TX → QRX links over n steps (see module docstring).

    Attributes
    ----------
    gain : (n, 2, 2)
        H_ij of the whole QRX i (sum of its cells) for TX j [dimensionless].
    cell_gain : (n, 2, 4, 2)
        H of each cell, ``[k, i, c, j]``.
    visible : (n, 2, 2) bool
        TX j inside QRX i's FOV with its beam facing the receiver, and light on the detector.
    power : (n, 2, 2) [W]
        Mean optical power H_ij P_peak / 2 of each link at QRX i.
    cell_power : (n, 2, 4) [W]
        Total mean optical power on each cell from both TXs (drives its signal shot noise).
    amplitude : (n, 2, 2) [A]
        Photocurrent tone amplitude a_ij = γ H_ij P_peak / 2 of the summed QRX.
    cell_amplitude : (n, 2, 4, 2) [A]
        Tone amplitude on each cell.
    delay : (n, 2, 2) [s]
        Propagation delay τ_ij = d_ij / c (000 eq. 3); common to the four closely packed cells.
    noise_var : (n, 2) [A²]
        σ_i² of the summed QRX, 000 eq. (4) with the total power of both tones.
    cell_noise_var : (n, 2, 4) [A²]
        σ_c² of each cell (share ¼ of background and thermal terms); sums to ``noise_var``.
    snr : (n, 2, 2)
        Window SNR a_ij² / (2σ_i²/N) of each link (linear).
    n_samples : int
        N, samples per window.
    """

    gain: np.ndarray
    cell_gain: np.ndarray
    visible: np.ndarray
    power: np.ndarray
    cell_power: np.ndarray
    amplitude: np.ndarray
    cell_amplitude: np.ndarray
    delay: np.ndarray
    noise_var: np.ndarray
    cell_noise_var: np.ndarray
    snr: np.ndarray
    n_samples: int

    @property
    def iq_var(self) -> np.ndarray:
        """Variance 2σ_i²/N of Re X and of Im X for the summed QRX, (n, 2) [A²]."""
        return 2.0 * self.noise_var / self.n_samples

    @property
    def cell_iq_var(self) -> np.ndarray:
        """Variance 2σ_c²/N of Re X and of Im X per cell, (n, 2, 4) [A²]."""
        return 2.0 * self.cell_noise_var / self.n_samples


def link_budget(link: LinkGeometry, params: VehicleVLCParams, optics: QRXOptics | None = None) -> LinkBudget:
    """Gains, powers, amplitudes, delays, noise and SNR of every link at every step.

    Parameters
    ----------
    link : LinkGeometry
        n steps of TX/RX geometry (ego frame).
    params : VehicleVLCParams
        000 Table I (low or high noise).
    optics : QRXOptics, optional
        Quadrant-receiver optics; :meth:`QRXOptics.for_params` of ``params`` by default.

    Returns
    -------
    LinkBudget
    """
    if params.n_cells != 4:
        raise MeasurementError(f"params.n_cells must be 4 for the quadrant receiver, got {params.n_cells!r}")
    optics = QRXOptics.for_params(params) if optics is None else optics
    point_gain = los_gain(link.distance, link.irradiance, link.incidence, optics.aperture_area,
                          params.lambertian_m, params.fov_rad)                             # (n, i, j)
    fractions = optics.cell_fractions(link.incidence)                                      # (n, i, j, c)
    cell_gain = np.moveaxis(point_gain[..., None] * fractions, -1, 2)                      # (n, i, c, j)
    gain = cell_gain.sum(axis=2)
    cell_power = mean_received_power(cell_gain, params).sum(axis=-1)                       # (n, i, c)
    cell_noise_var = soner_noise_components(cell_power, params, share=1.0 / params.n_cells)["total"]
    power = mean_received_power(gain, params)
    noise_var = soner_noise_variance(power.sum(axis=-1), params)                          # (n, i)
    amplitude = tone_amplitude(gain, params)
    n = params.samples_per_window
    with np.errstate(divide="ignore"):
        snr = amplitude**2 / (2.0 * noise_var[..., None] / n)
    return LinkBudget(gain=gain, cell_gain=cell_gain, visible=gain > 0, power=power, cell_power=cell_power,
                      amplitude=amplitude, cell_amplitude=tone_amplitude(cell_gain, params),
                      delay=link.distance / C_LIGHT, noise_var=noise_var, cell_noise_var=cell_noise_var,
                      snr=snr, n_samples=n)


@dataclass(frozen=True)
class BudgetedProcedure:
    """What a procedure answers from one :func:`link_budget` of the step's links: the received power, the SNR and
    the validity (PDoA, AoA2, AoA1 inherit it; RToF keeps its own two-way budget), with the fields that budget and
    its two link conditions read.

    A subclass is a frozen dataclass adding its own fields and a ``_validity(link, params, budget)``: the step's
    reasons from the budget, which its ``sample`` shares.

    Attributes
    ----------
    min_snr : float
        Smallest window SNR of every link (linear; default 100 = 20 dB).
    min_distance : float [m]
        Far-field limit of 000 A4 (1 m).
    optics : QRXOptics or PlanoConvexQRX, optional
        Explicit QRX optics (summed cells for a whole receiver); None: the preset's aperture QRX
        (:meth:`.qrx.QRXOptics.for_params`), or the design a subclass's ``_optics`` picks.
    max_elements : int
        Waveform path: bound on the samples held in memory at once.
    block_elements : int
        Complex statistics per block of steps (both paths).
    """

    min_snr: float = 100.0
    min_distance: float = 1.0
    optics: QRXOptics | None = None
    max_elements: int = DEFAULT_MAX_ELEMENTS
    block_elements: int = DEFAULT_BLOCK_ELEMENTS

    non_negative: ClassVar[tuple[str, ...]] = ("min_snr", "min_distance")
    """The fields that must be finite and >= 0 (a subclass adds its own link conditions' margins)."""

    def __post_init__(self) -> None:
        for key in self.non_negative:
            require_positive(key, getattr(self, key), allow_zero=True)

    def _optics(self, params: VehicleVLCParams):
        return self.optics

    def _budget(self, link: LinkGeometry, params: VehicleVLCParams) -> LinkBudget:
        return link_budget(link, params, self._optics(params))

    def received_power(self, link: LinkGeometry, params: VehicleVLCParams) -> np.ndarray:
        """Mean optical power H_ij P_peak/2 of each link at each QRX (sum of cells), (n, 2, 2) [W]."""
        return self._budget(link, params).power

    def snr(self, link: LinkGeometry, params: VehicleVLCParams) -> np.ndarray:
        """Window SNR a²/(2σ²/N) of each link for the summed QRX, (n, 2, 2)."""
        return self._budget(link, params).snr

    def validity(self, link: LinkGeometry, params: VehicleVLCParams) -> Validity:
        """Per-step validity with reasons (the procedure's module docstring)."""
        return self._validity(link, params, self._budget(link, params))


def tone_phasors(amplitude, delay, params: VehicleVLCParams, clock_offset=0.0, tx_phase=0.0) -> np.ndarray:
    """Noise-free tone statistic X = a exp(j(φ_0 − 2π f_j (τ + t_0))) per link, shape of ``amplitude``.

    Parameters
    ----------
    amplitude : array_like (..., J) [A]
        Tone amplitudes; the last axis is the tone (TX) index j, with frequency ``params.tone_freq_hz[j]``.
    delay : array_like, broadcast with ``amplitude`` [s]
        Propagation delays τ.
    clock_offset : array_like, broadcast [s]
        t_0, offset of the transmitters' oscillator against the receiver's sampling clock.
    tx_phase : array_like, broadcast [rad]
        φ_0j, the known phase of each tone at the oscillator's epoch.
    """
    freqs = np.asarray(params.tone_freq_hz, dtype=float)
    phase = np.asarray(tx_phase, dtype=float) - 2.0 * np.pi * freqs * (np.asarray(delay) + np.asarray(clock_offset))
    return np.asarray(amplitude, dtype=float) * np.exp(1j * phase)


def tone_basis(params: VehicleVLCParams, n_samples: int | None = None) -> np.ndarray:
    """Real basis of the window, shape (N, 2J): columns cos(2πf_j t_k), sin(2πf_j t_k) for each tone j."""
    t = sample_times(params, n_samples)
    cols = []
    for f in params.tone_freq_hz:
        cols += [np.cos(2.0 * np.pi * f * t), np.sin(2.0 * np.pi * f * t)]
    return np.stack(cols, axis=1)


def synthesize(phasor, dc, noise_var, params: VehicleVLCParams, rng: np.random.Generator,
               basis: np.ndarray | None = None) -> np.ndarray:
    """Sampled photocurrents r[k] = DC + Σ_j Re(X_j e^{j2πf_j t_k}) + μ[k] of one window (000 eq. 1).

    Parameters
    ----------
    phasor : array_like, (..., J) complex [A]
        Tone phasors X_j of each channel (a e^{jφ} for a cos(2πf t + φ)).
    dc : array_like, shape ``phasor.shape[:-1]`` [A]
        Mean photocurrent of each channel.
    noise_var : array_like, shape ``phasor.shape[:-1]`` [A²]
        White-noise variance σ² per sample (000 eq. 4a).
    rng : numpy.random.Generator
    basis : (N, 2J), optional
        :func:`tone_basis`, to reuse across calls.

    Returns
    -------
    ndarray, ``phasor.shape[:-1] + (N,)`` [A]
    """
    basis = tone_basis(params) if basis is None else basis
    phasor = np.asarray(phasor, dtype=complex)
    lead = phasor.shape[:-1]
    coef = np.empty(lead + (2 * phasor.shape[-1],))
    coef[..., 0::2] = phasor.real                      # Re(X e^{jωt}) = Re X cos ωt − Im X sin ωt
    coef[..., 1::2] = -phasor.imag
    r = coef.reshape(-1, coef.shape[-1]) @ basis.T     # (rows, N)
    noise = rng.standard_normal(r.shape)
    noise *= np.sqrt(np.broadcast_to(np.asarray(noise_var, dtype=float), lead)).reshape(-1, 1)
    r += noise
    r += np.broadcast_to(np.asarray(dc, dtype=float), lead).reshape(-1, 1)
    return r.reshape(lead + (basis.shape[0],))


def project(signal, params: VehicleVLCParams, basis: np.ndarray | None = None) -> np.ndarray:
    """X_j = (2/N) Σ_k r[k] e^{−j2πf_j t_k} for every tone: shape ``signal.shape[:-1] + (J,)`` (complex).

    The same statistic as :func:`measurement.procedures.signals.iq_project`, computed with one real matrix
    product for all tones.
    """
    signal = np.asarray(signal, dtype=float)
    n = signal.shape[-1]
    basis = tone_basis(params, n) if basis is None else basis
    proj = signal.reshape(-1, n) @ basis                # (rows, 2J): Σ r cos, Σ r sin
    X = (2.0 / n) * (proj[:, 0::2] - 1j * proj[:, 1::2])
    return X.reshape(signal.shape[:-1] + (X.shape[-1],))


def _check_tones(params: VehicleVLCParams) -> None:
    for f in params.tone_freq_hz:
        check_integer_periods(f, params)


def sample_tone_iq(rng: np.random.Generator, phasor, dc, noise_var, params: VehicleVLCParams, n_draws: int,
                   path: str = "fast", max_elements: int = DEFAULT_MAX_ELEMENTS) -> np.ndarray:
    """Draws of the tone statistics X of every channel, shape (n, n_draws, C, J) complex [A].

    Parameters
    ----------
    rng : numpy.random.Generator
    phasor : array_like, (n, C, J) complex [A]
        Noise-free X of each channel and tone at each step; the n_draws windows of a step repeat it with
        independent noise (the Monte Carlo of σ_w²).
    dc : array_like, (n, C) [A]
        Mean photocurrent of each channel (waveform path only: it projects to zero).
    noise_var : array_like, (n, C) [A²]
        White-noise variance per sample of each channel.
    params : VehicleVLCParams
        Tone frequencies, sampling rate and window.
    n_draws : int
        Independent windows per step.
    path : {"fast", "waveform"}
        Sufficient statistics, or synthesised 10 MHz photocurrents projected on the tones (the reference).
    max_elements : int
        Waveform path: most samples held in memory at once (the draws of a step are processed in chunks).
    """
    if path not in PATHS:
        raise MeasurementError(f"path must be one of {PATHS}, got {path!r}")
    if not isinstance(n_draws, (int, np.integer)) or n_draws < 1:
        raise MeasurementError(f"n_draws must be an integer >= 1, got {n_draws!r}")
    _check_tones(params)
    phasor = np.asarray(phasor, dtype=complex)
    noise_var = np.asarray(noise_var, dtype=float)
    if phasor.ndim != 3:
        raise MeasurementError(f"phasor must have shape (n, C, J), got {phasor.shape}")
    n, C, J = phasor.shape
    if noise_var.shape != (n, C):
        raise MeasurementError(f"noise_var must have shape (n, C) = {(n, C)}, got {noise_var.shape}")
    N = params.samples_per_window
    K = int(n_draws)
    if path == "fast":
        return sample_iq(rng, phasor, np.broadcast_to(noise_var[..., None], (n, C, J)), N, K)
    dc = np.broadcast_to(np.asarray(dc, dtype=float), (n, C))
    basis = tone_basis(params)                                  # (N, 2J), for the projection
    synth = np.ascontiguousarray(basis.T)                       # (2J, N), for the synthesis
    coef = np.empty((n, C, 2 * J))
    coef[..., 0::2] = phasor.real                               # Re(X e^{jωt}) = Re X cos ωt − Im X sin ωt
    coef[..., 1::2] = -phasor.imag
    chunk = max(1, min(K, int(max_elements) // (C * N)))
    work = np.empty((chunk, C, N))
    out = np.empty((n, K, C, J), dtype=complex)
    for k in range(n):
        det = coef[k] @ synth                                   # (C, N): the tones
        det += dc[k][:, None]
        std = np.sqrt(noise_var[k])[:, None]
        for d0 in range(0, K, chunk):
            buf = work[:min(chunk, K - d0)]
            rng.standard_normal(out=buf)                        # μ[k], white (000 eq. 1, 4a)
            buf *= std
            buf += det                                          # r = DC + tones + μ
            out[k, d0:d0 + buf.shape[0]] = project(buf, params, basis)
    return out


def link_reasons(link: LinkGeometry, params: VehicleVLCParams, budget: LinkBudget, links, min_snr: float,
                 min_distance: float) -> list[tuple[np.ndarray, str]]:
    """Standard per-link validity conditions as (bad (n,) mask, reason) pairs.

    For each (i, j) in ``links``: TX j outside QRX i's FOV, its beam pointing away (|φ| ≥ 90°), no light on the
    detector, closer than the far-field limit (000 A4, 1 m), or window SNR below ``min_snr``.
    """
    out = []
    for i, j in links:
        tag = f"TX{j + 1}->RX{i + 1}"
        fov = np.abs(link.incidence[:, i, j]) > params.fov_rad
        away = np.abs(link.irradiance[:, i, j]) >= 0.5 * np.pi
        dark = ~budget.visible[:, i, j] & ~fov & ~away
        out += [(fov, f"{tag} outside the receiver FOV"),
                (away, f"{tag} beam pointing away from the receiver"),
                (dark, f"{tag} no light on the QRX detector"),
                (link.distance[:, i, j] < min_distance, f"{tag} closer than the {min_distance:g} m far-field limit"),
                (budget.visible[:, i, j] & (budget.snr[:, i, j] < min_snr),
                 f"{tag} window SNR below {min_snr:g}")]
    return out


def make_validity(n: int, conditions: list[tuple[np.ndarray, str]]) -> Validity:
    """Combine (bad mask, reason) pairs into a :class:`Validity`; reasons of one step are joined by '; '."""
    reason = np.full(n, "", dtype=object)
    for bad, text in conditions:
        bad = np.asarray(bad, dtype=bool)
        if bad.any():
            reason[bad] = np.where(reason[bad] == "", text, reason[bad] + "; " + text)
    valid = reason == ""
    return Validity(valid=np.asarray(valid, dtype=bool), reason=reason.astype(str))


def step_blocks(n_steps: int, per_step_elements: int, max_elements: int = DEFAULT_BLOCK_ELEMENTS):
    """Slices of consecutive steps holding at most ~``max_elements`` complex statistics each (≥ 1 step)."""
    size = max(1, int(max_elements) // max(1, int(per_step_elements)))
    return [slice(s, min(s + size, n_steps)) for s in range(0, n_steps, size)]
