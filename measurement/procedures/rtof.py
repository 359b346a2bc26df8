"""RToF parameter measurement: Béchadergue et al.'s phase-shift rangefinder (000 refs. [11], [12]; 000 eq. 7-8).

000 Sec. III-A-2: the ego unit emits a waveform of centre frequency f_e; the target unit detects, amplifies and
re-emits it; emitted and received signals are heterodyned to an intermediate frequency, squared by comparators
(zero-crossing detection) and their phase difference φ̂ is counted with the clock; the known processing time τ_µP
is subtracted and

    τ̂_ij = φ̂ / ((2 f_e)(2π)) − τ_µP,      d̂_ij = c τ̂_ij                                       (000 eq. 7)

for each ego unit i and target unit j, G = [d11, d12, d21, d22] (000 eq. 8). The counter (comparators, D flip-flop,
XOR, clock, both simulation paths) is :mod:`.phase_counter`; this module supplies the two-leg link budget, the
validity, and the conversion of phases to ranges.

Assumptions (each a modelling choice; 000 and [11] leave them open)
-------------------------------------------------------------------
A1. Units and legs. Each vehicle unit holds a light and a QRX at one point: ego unit i (headlight + QRX i) at
    RX i, target unit j (tail light + QRX) at TX j. The forward leg (ego light i → target QRX j) and the return leg
    (target light j → ego QRX i) share the distance d_ij (reciprocal geometry). The ego headlight is a Table I
    light (Lambertian m = 11, 1 W optical peak) with its beam axis along the ego's +y, so on the forward leg the
    roles of the return leg's angles swap: irradiance = the return leg's incidence at the ego, incidence at the
    target QRX = the return leg's irradiance (the target QRX's normal is its tail-light axis). Both QRXs are the
    Table I QRX of :class:`.qrx.QRXOptics` with the four cells summed (000 Sec. IV), FOV ±80°.
A2. Frequencies and separation. Ego unit i interrogates target unit j at f_e = the Table I tone of TX j
    (1.00 MHz for j = 1, 0.90 MHz for j = 2); the target re-emits at that frequency, so its light carries exactly
    the Table I tone. The four round trips are separable (000 A3: each in its own channel, e.g. a small frequency
    offset of the two ego units, neglected here: a 1 % offset changes σ_d by 1 %), and each uses the whole 5 ms
    window. Shot noise counts the light of both links reaching a QRX (as :mod:`.receiver` does).
A3. Re-emission. The target amplifies its QRX photocurrent (tone plus its own receiver noise, 000 eq. 4) and
    drives its light with it, the gain normalised so that the re-emitted tone has the Table I peak power (no
    clipping: the forwarded noise is small within validity). The ego QRX adds its own noise. Both noises are
    white near f_e, so at the ego the forwarded and the local noise add: 1/SNR = 1/SNR_fwd + 1/SNR_ret.
A4. Noise level. As for every procedure of the project (:mod:`.receiver`, 000 Sec. IV: "clock/sampling rate
    10 MHz"), the front-end noise is taken as σ² (000 eq. 4) per sample at f_s = B = 10 MHz, i.e. a one-sided
    density 2σ²/f_s near f_e. Referred to the IF tone's amplitude, N0 = T_w / SNR [1/Hz] with T_w the window and
    SNR = N a²/(2σ²) the window SNR of :mod:`.receiver`. (An analog front end with noise-equivalent bandwidth B
    would see σ²/B, 3 dB less; the choice keeps RToF, PDoA and AoA on the same receiver.)
A5. Processing delay. The target's known electronic delay (relay, filters, both front ends) is written, as in
    000 eq. (7), as τ_µP with the round-trip phase φ = 2π f_e · 2(d/c + τ_µP) (mod 2π): τ_µP is half the round-trip
    electronic delay. Default 100 ns, which puts φ at the counter between 1.3 and 2.1 rad (1.2 and 1.9 at 0.9 MHz)
    for 1–20 m, inside the XOR's linear range (0, π). The counter measures φ modulo 2π; d is recovered modulo the
    unambiguous range c/(2 f_e) = 150 m (166.6 m at 0.9 MHz).
A6. Counter (:mod:`.phase_counter`): f_clock = 10 MHz (000 Sec. IV), f_IF = 9987.72 Hz with a stratified vernier
    (R = f_clock/f_IF = 1001.229), N = 48 IF periods (4.806 ms gate), IF noise-equivalent bandwidth 2 kHz; the
    clock's phase against the IF is uniform and independent per window; comparators switch at zero, the D
    flip-flop and gates are ideal, the clock has no jitter; LO phase noise and the IF filters' phase cancel
    between the two channels. The geometry is frozen over a window (000 neglects Doppler, after [11]).

Variance. To first order the counter averages the received edges' phase jitter: var φ̂ = σ₁² Σ_kl r_kl / M²,
≈ N0 / T_gate = (T_w / T_gate) / SNR — the Cramér-Rao bound of a tone's phase over the gate (the counter is
efficient; the IF band-limit lowers it by 2.2 %) — plus the clock quantisation, ≤ ¼ tick² at high SNR and up to
≈ M/12 tick² when noise dithers the edges (one tick = c/(4 f_e N R) = 1.56 mm of range at 1 MHz, 1.73 mm at
0.9 MHz). σ_d = c σ_φ / (4π f_e); :meth:`RToFProcedure.range_std` gives it exactly (phase_counter eq. 2).

Numbers (TX1 straight ahead at (0, y), parallel target; d11; round-trip window SNR; σ_d from ``range_std``):

    low noise   y = 5 m: SNR 1.9e8, σ_d = 2.3 mm (1.75 mm without quantisation);  10 m: 1.2e7, 7.1 mm;
                15 m: 2.5e6, 15.5 mm
    high noise  y = 5 m: SNR 8.2e6, σ_d = 8.7 mm;  10 m: 5.1e5, 33.8 mm;  15 m: 1.0e5, 75.8 mm

Each leg alone has twice that SNR (the legs are reciprocal straight ahead). σ_d grows as d² (SNR ∝ d⁻⁴ per leg)
once noise dominates; at ≤ 5 m in low noise the quantisation is comparable to the noise, and below ≈ 2 m the count
takes only 2–3 values (σ_d < 1 mm, unbiased, but not Gaussian: the one place where 000's Gaussian premise for
eq. 17 fails). With 000 eq. (21)/(17) these give a 2-D √CRLB of (x11, y11) of 10 cm at ≈ 11.4 m in low noise
(x dominated: 7.0 / 0.7 cm at 10 m), close to 000's "cm-level up to ≈ 12 m" in platoon. Straight ahead, steps are
valid from 1.25 m (low noise) / 1.5 m (high) — nearer, the cross links RX1↔TX2 and RX2↔TX1 are so far off both
m = 11 beams (58° at 1 m) that their comparator SNR fails — up to 74.75 m / 33.25 m, where the comparator SNR fails.

Validity (per link: a failed link invalidates its range d_ij only; a step is valid when all four are)
-----------------------------------------------------------------------------------------------------
* either leg: target outside the receiving QRX's FOV, the emitting light pointing away (|φ| ≥ 90°), or no light
  on the QRX detector — zero power on a leg means no round trip;
* d_ij below the 1 m far-field limit (000 A4), or within 1 m of the unambiguous range c/(2 f_e);
* comparator SNR: per-crossing phase jitter σ₁ = √(N0 B) above ``max_jitter_rad`` (default 0.05 rad, i.e. an IF
  SNR A²/(2σ_n²) below 200 = 23 dB): beyond it the first-order jitter model loses accuracy (its relative error is
  ≈ σ₁²) and the comparator approaches spurious transitions (noise excursions of ~0.7 A near a crossing);
* XOR dead zone: the counter's phase within ``fold_margin`` (default 7) σ₁ of 0 or ±π, where a jittered edge can
  pass its reference edge and the XOR/D flip-flop folds (a biased count).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from ..angles import wrap_angle
from ..constants import C_LIGHT
from ..errors import MeasurementError, require_positive
from ..geometry import RToF
from ..link import LinkGeometry
from ..noise import soner_noise_variance
from ..presets import VehicleVLCParams
from .base import PATHS, Validity, observation_validity
from .phase_counter import (
    TAYLOR_ORDER,
    PhaseCounterDesign,
    count_from_waveform,
    count_variance,
    draw_if_noise,
    phase_from_count,
    sample_counts_fast,
    synthesis_offsets,
)
from .qrx import QRXOptics
from .receiver import DEFAULT_MAX_ELEMENTS, link_budget

LINKS = ((0, 0), (0, 1), (1, 0), (1, 1))
"""(i, j) of d11, d12, d21, d22: G index 2 i + j."""


@dataclass(frozen=True)
class RToFBudget:
    """Two-leg budget of the four round trips, arrays ``[k, i, j]`` (step, ego unit i+1, target unit j+1).

    Attributes
    ----------
    frequency : (2,) [Hz]
        f_e of target unit j (Table I tone of TX j).
    forward_power, return_power : (n, 2, 2) [W]
        Mean optical power of ego light i at target QRX j, and of target light j at ego QRX i.
    forward_amplitude, return_amplitude : (n, 2, 2) [A]
        Tone photocurrent amplitudes at the receiving QRX of each leg.
    forward_visible, return_visible : (n, 2, 2) bool
        Light reaches the receiving QRX's detector.
    target_noise_var, ego_noise_var : (n, 2) [A²]
        σ² of target QRX j and of ego QRX i (000 eq. 4, with all the light each receives).
    forward_snr, return_snr, snr : (n, 2, 2)
        Window SNR N a²/(2σ²) of each leg and of the round trip (1/SNR = 1/SNR_fwd + 1/SNR_ret).
    noise_psd : (n, 2, 2) [1/Hz]
        N0 at the IF comparator relative to the tone amplitude, T_w / SNR (assumption A4).
    jitter : (n, 2, 2) [rad]
        σ₁ = √(N0 B), per-crossing phase jitter of the received IF signal.
    phase : (n, 2, 2) [rad]
        True phase lag at the counter, wrapped to (−π, π] (assumption A5).
    """

    frequency: np.ndarray
    forward_power: np.ndarray
    return_power: np.ndarray
    forward_amplitude: np.ndarray
    return_amplitude: np.ndarray
    forward_visible: np.ndarray
    return_visible: np.ndarray
    target_noise_var: np.ndarray
    ego_noise_var: np.ndarray
    forward_snr: np.ndarray
    return_snr: np.ndarray
    snr: np.ndarray
    noise_psd: np.ndarray
    jitter: np.ndarray
    phase: np.ndarray


def counter_phase(distance, frequency, processing_delay: float) -> np.ndarray:
    """φ = 2π f_e · 2 (d/c + τ_µP) wrapped to (−π, π] [rad] (inverse of 000 eq. 7)."""
    return wrap_angle(4.0 * np.pi * np.asarray(frequency) * (np.asarray(distance) / C_LIGHT + processing_delay))


def range_from_phase(phase, frequency, processing_delay: float) -> np.ndarray:
    """000 eq. (7): d̂ = c (φ̂ / (4π f_e) − τ_µP), reduced modulo the unambiguous range c / (2 f_e) to [0, c/2f_e).

    Parameters
    ----------
    phase : array_like [rad]
        Measured phase (any branch; taken modulo 2π).
    frequency : array_like [Hz]
        f_e, broadcast with ``phase``.
    processing_delay : float [s]
        τ_µP.
    """
    f = np.asarray(frequency, dtype=float)
    period = 0.5 / f                                      # unambiguous delay 1/(2 f_e)
    # (φ mod 2π)/(4π f_e) = (φ/(4π f_e)) mod period: floor-based, in place, one conditional wrap (np.mod is slow)
    phase = np.asarray(phase, dtype=float)
    tau = np.empty(np.broadcast_shapes(phase.shape, f.shape))
    np.divide(phase, 4.0 * np.pi * f, out=tau)
    q = np.empty_like(tau)
    np.divide(tau, period, out=q)
    np.floor(q, out=q)
    q *= period
    tau -= q
    tau -= processing_delay - period * np.floor(processing_delay / period)
    np.add(tau, np.broadcast_to(period, tau.shape), out=tau, where=tau < 0)
    tau *= C_LIGHT
    return tau


@dataclass(frozen=True)
class RToFLinkWork:
    """What RToF computes from a link geometry alone (:meth:`RToFProcedure.link_work`): the two-leg budget and the
    per-link validity conditions, shared by its ``sample``, ``validity``, ``received_power`` and ``snr`` on that
    geometry (:func:`.base.link_work`)."""

    budget: RToFBudget
    conditions: list


@dataclass(frozen=True)
class RToFProcedure:
    """RToF measurement procedure (Béchadergue et al., 000 refs. [11], [12]); G = [d11, d12, d21, d22], 000 eq. (8).

    Attributes
    ----------
    processing_delay_s : float [s]
        τ_µP of 000 eq. (7) (assumption A5), default 100 ns.
    counter : PhaseCounterDesign, optional
        Counter design; :meth:`PhaseCounterDesign.for_params` of the parameters by default.
    max_jitter_rad : float [rad]
        Largest per-crossing phase jitter σ₁ of a valid link (default 0.05).
    fold_margin : float
        Smallest distance of the counter's phase from 0 and ±π, in σ₁ (default 7).
    min_distance : float [m]
        Far-field limit of 000 A4 (1 m).
    optics : QRXOptics, optional
        QRX optics of both vehicles (summed cells); :meth:`QRXOptics.for_params` by default.
    max_elements : int
        Bound on the complex numbers the waveform path holds at once.
    """

    processing_delay_s: float = 100e-9
    counter: PhaseCounterDesign | None = None
    max_jitter_rad: float = 0.05
    fold_margin: float = 7.0
    min_distance: float = 1.0
    optics: QRXOptics | None = None
    max_elements: int = DEFAULT_MAX_ELEMENTS
    name: str = field(default="rtof", init=False)
    observation_names: tuple[str, ...] = field(default=RToF.observation_names, init=False)
    angular: tuple[bool, ...] = field(default=RToF.angular, init=False)

    def __post_init__(self) -> None:
        for key in ("processing_delay_s", "fold_margin", "min_distance"):
            require_positive(key, getattr(self, key), allow_zero=True)
        if not (np.isfinite(self.max_jitter_rad) and 0 < self.max_jitter_rad <= 0.2):
            raise MeasurementError(f"max_jitter_rad must lie in (0, 0.2] rad, got {self.max_jitter_rad!r}")
        if self.counter is not None and not isinstance(self.counter, PhaseCounterDesign):
            raise MeasurementError(f"counter must be a PhaseCounterDesign or None, got {self.counter!r}")
        if not (isinstance(self.max_elements, (int, np.integer)) and self.max_elements >= 1):
            raise MeasurementError(f"max_elements must be an integer >= 1, got {self.max_elements!r}")

    # ------------------------------------------------------------------------------------------------ budget
    def design(self, params: VehicleVLCParams) -> PhaseCounterDesign:
        """The counter design used with ``params`` (checked to fit its window)."""
        design = PhaseCounterDesign.for_params(params) if self.counter is None else self.counter
        design.check_window(params.window_s)
        return design

    def budget(self, link: LinkGeometry, params: VehicleVLCParams) -> RToFBudget:
        """Both legs of the four round trips at every step (assumptions A1–A5)."""
        design = self.design(params)
        ret = link_budget(link, params, self.optics)
        # forward leg: ego light i → target QRX j; the return leg's incidence and irradiance swap roles (A1)
        swapped = dataclasses.replace(link, irradiance=link.incidence, incidence=link.irradiance)
        fwd = link_budget(swapped, params, self.optics)
        target_var = soner_noise_variance(fwd.power.sum(axis=1), params)                 # (n, j)
        N = params.samples_per_window
        with np.errstate(divide="ignore", invalid="ignore"):
            fwd_snr = fwd.amplitude**2 / (2.0 * target_var[:, None, :] / N)
            ret_snr = ret.snr
            snr = 1.0 / (1.0 / fwd_snr + 1.0 / ret_snr)
            noise_psd = params.window_s / snr
        noise_psd = np.where(fwd.visible & ret.visible, noise_psd, np.inf)
        freq = np.asarray(params.tone_freq_hz, dtype=float)
        return RToFBudget(
            frequency=freq, forward_power=fwd.power, return_power=ret.power, forward_amplitude=fwd.amplitude,
            return_amplitude=ret.amplitude, forward_visible=fwd.visible, return_visible=ret.visible,
            target_noise_var=target_var, ego_noise_var=ret.noise_var, forward_snr=np.where(fwd.visible, fwd_snr, 0.0),
            return_snr=np.where(ret.visible, ret_snr, 0.0), snr=np.where(np.isfinite(noise_psd), snr, 0.0),
            noise_psd=noise_psd, jitter=np.sqrt(design.phase_jitter_var(noise_psd)),
            phase=counter_phase(link.distance, freq[None, None, :], self.processing_delay_s))

    # ------------------------------------------------------------------------------------------- protocol
    def truth(self, link: LinkGeometry) -> np.ndarray:
        """G = [d11, d12, d21, d22] [m], (n, 4): the TX j → RX i distances (000 eq. 8)."""
        return link.distance.reshape(link.n_steps, 4).copy()

    def link_work(self, link: LinkGeometry, params: VehicleVLCParams) -> RToFLinkWork:
        """The budget and validity conditions of ``link``, computed once for every call on it (``work=``)."""
        b = self.budget(link, params)
        return RToFLinkWork(b, self.link_validity(link, params, b))

    def received_power(self, link: LinkGeometry, params: VehicleVLCParams,
                       work: RToFLinkWork | None = None) -> np.ndarray:
        """Mean optical power of the return leg at each ego QRX (sum of cells), (n, 2, 2) [W]. ``work``: this
        link's :meth:`link_work`, if the caller has it."""
        return (self.budget(link, params) if work is None else work.budget).return_power

    def snr(self, link: LinkGeometry, params: VehicleVLCParams, work: RToFLinkWork | None = None) -> np.ndarray:
        """Round-trip window SNR, 1/SNR = 1/SNR_fwd + 1/SNR_ret, (n, 2, 2); the counter phase has variance
        ≈ (T_w / T_gate)/SNR. ``work`` as in :meth:`received_power`."""
        return (self.budget(link, params) if work is None else work.budget).snr

    def range_std(self, link: LinkGeometry, params: VehicleVLCParams) -> np.ndarray:
        """Exact std of d̂_ij (noise and quantisation, first order in the noise), (n, 4) [m]; NaN where not visible."""
        design = self.design(params)
        b = self.budget(link, params)
        seen = np.isfinite(b.noise_psd)
        delta = np.abs(b.phase) * design.ticks_per_period / (2 * np.pi)
        var_c, _ = count_variance(design, design.tick_jitter(np.where(seen, b.noise_psd, 0.0)), delta)
        per_tick = C_LIGHT * design.phase_per_tick() / (4 * np.pi * b.frequency[None, None, :])
        return np.where(seen, np.sqrt(var_c) * per_tick, np.nan).reshape(link.n_steps, 4)

    def link_validity(self, link: LinkGeometry, params: VehicleVLCParams, budget: RToFBudget | None = None):
        """Per-link (bad mask (n,), reason, (observation index,)) triples (module docstring)."""
        b = self.budget(link, params) if budget is None else budget
        fov = params.fov_rad
        conds = []
        for i, j in LINKS:
            obs = (2 * i + j,)                    # d_ij in the paper's order d11, d12, d21, d22
            tag = f"RX{i + 1}<->TX{j + 1}"
            inc, irr = link.incidence[:, i, j], link.irradiance[:, i, j]
            d = link.distance[:, i, j]
            amb = 0.5 * C_LIGHT / b.frequency[j]
            seen = b.forward_visible[:, i, j] & b.return_visible[:, i, j]
            geo_bad = (np.abs(inc) > fov) | (np.abs(irr) >= 0.5 * np.pi) | (np.abs(irr) > fov) | \
                (np.abs(inc) >= 0.5 * np.pi)
            with np.errstate(invalid="ignore"):
                jit = b.jitter[:, i, j]
                edge = np.minimum(np.abs(b.phase[:, i, j]), np.pi - np.abs(b.phase[:, i, j]))
                noisy = seen & ~(jit <= self.max_jitter_rad)
                fold = seen & ~noisy & (edge < self.fold_margin * jit)
            conds += [
                (np.abs(inc) > fov, f"{tag}: target light outside the ego QRX FOV"),
                (np.abs(irr) >= 0.5 * np.pi, f"{tag}: target light pointing away from the ego QRX"),
                (np.abs(irr) > fov, f"{tag}: ego light outside the target QRX FOV"),
                (np.abs(inc) >= 0.5 * np.pi, f"{tag}: ego light pointing away from the target QRX"),
                (~seen & ~geo_bad, f"{tag}: no light on a QRX detector"),
                (d < self.min_distance, f"{tag}: closer than the {self.min_distance:g} m far-field limit"),
                (d > amb - 1.0, f"{tag}: beyond the unambiguous range c/(2 f_e) = {amb:.4g} m (1 m margin)"),
                (noisy, f"{tag}: comparator SNR too low (per-crossing jitter above {self.max_jitter_rad:g} rad)"),
                (fold, f"{tag}: counter phase within {self.fold_margin:g} sigma of the XOR dead zone (0 or pi)"),
            ]
            conds[-9:] = [(bad, text, obs) for bad, text in conds[-9:]]
        return conds

    def validity(self, link: LinkGeometry, params: VehicleVLCParams, work: RToFLinkWork | None = None) -> Validity:
        """Per-step validity with reasons (module docstring); ``work`` as in :meth:`received_power`."""
        conds = self.link_validity(link, params) if work is None else work.conditions
        return observation_validity(link.n_steps, 4, conds)

    def sample(self, link: LinkGeometry, params: VehicleVLCParams, rng: np.random.Generator, n_draws: int,
               path: str = "fast", mask_invalid: bool = True, work: RToFLinkWork | None = None) -> np.ndarray:
        """Independent draws of [d̂11, d̂12, d̂21, d̂22], shape (n, n_draws, 4) [m]; NaN at invalid steps.

        ``path="waveform"`` simulates the noisy IF signals, comparators, D flip-flop, XOR and clock event by event
        (:func:`.phase_counter.count_from_waveform`); ``path="fast"`` draws the count from its exact mean and
        variance (:func:`.phase_counter.sample_counts_fast`). ``mask_invalid=False`` also simulates the links of
        invalid steps that have light on both legs and a comparator SNR within the waveform model's premise (the
        fast path then ignores the XOR fold). ``work``: this link's :meth:`link_work`, if the caller has it (the
        same draws, without computing the budget again).
        """
        if path not in PATHS:
            raise MeasurementError(f"path must be one of {PATHS}, got {path!r}")
        if not isinstance(n_draws, (int, np.integer)) or n_draws < 1:
            raise MeasurementError(f"n_draws must be an integer >= 1, got {n_draws!r}")
        design = self.design(params)
        if work is None:
            work = self.link_work(link, params)
        b, conds = work.budget, work.conditions
        n, D = link.n_steps, int(n_draws)
        valid_obs = observation_validity(n, 4, conds).valid_obs
        simulate = np.isfinite(b.noise_psd) & (b.jitter <= max(self.max_jitter_rad, 0.1))
        if mask_invalid:
            simulate &= valid_obs.reshape(n, 2, 2)
        # work in (n, 4, D): the draw axis innermost keeps numpy's loops long; G order (i, j) on axis 1
        sim = simulate.reshape(n, 4)
        phase = b.phase.reshape(n, 4)
        if path == "fast":
            delta = np.where(sim, np.abs(phase) * design.ticks_per_period / (2 * np.pi), 0.0)
            sigma = np.where(sim, design.tick_jitter(np.where(sim, b.noise_psd.reshape(n, 4), 0.0)), 0.0)
            counts = sample_counts_fast(rng, design, delta, sigma, D)                      # (n, 4, D)
            phase_hat = phase_from_count(design, counts, (phase < 0)[..., None])
        else:
            phase_hat = np.full((n, 4, D), np.nan)
            k, m = np.nonzero(sim)
            if k.size:
                phase_hat[k, m] = self._waveform(rng, design, phase[k, m], b.noise_psd.reshape(n, 4)[k, m], D)
        d_hat = range_from_phase(phase_hat, np.tile(b.frequency, 2)[:, None], self.processing_delay_s)
        if not sim.all():
            d_hat[~sim] = np.nan
        out = np.ascontiguousarray(np.swapaxes(d_hat, 1, 2))                              # (n, D, 4)
        if mask_invalid:
            out[np.broadcast_to(~valid_obs[:, None, :], out.shape)] = np.nan
        return out

    def _waveform(self, rng, design: PhaseCounterDesign, phase, psd, n_draws: int) -> np.ndarray:
        """φ̂ of S links × n_draws windows by the waveform path, chunked to ``max_elements``, shape (S, n_draws)."""
        S = phase.size
        per_window = (design.n_edges + 4) * (TAYLOR_ORDER + 2 + synthesis_offsets(design).size)
        rows = max(1, int(self.max_elements) // per_window)
        out = np.empty((S, n_draws))
        for s in range(S):
            for start in range(0, n_draws, rows):
                m = min(rows, n_draws - start)
                noise = draw_if_noise(rng, design, psd[s:s + 1], m)
                counts, lead = count_from_waveform(design, phase[s:s + 1], noise, rng.random((1, m)))
                out[s, start:start + m] = phase_from_count(design, counts, lead)[0]
        return out
