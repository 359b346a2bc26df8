"""Waveform path of the phase counter (the reference): IF noise as a continuous-time process, exact comparator
crossings and the counter logic event by event (notation of :mod:`.phase_counter`).

:func:`draw_if_noise` synthesises n(t) exactly as a finite Fourier series: Gaussian coefficients on the harmonics
of a period L = 2 gates (29 of them for the default design) inside the filter's support, variance S(f_q)/L each.
By Poisson summation its autocorrelation is Σ_j R(τ + jL): the true one up to aliases at lags ≥ L − gate = one gate,
where |r| < 3·10⁻⁴. The noise is thus a continuous-time process, defined at every instant, not a sampled one.
:func:`count_from_waveform` finds every comparator transition of rx(t) by Newton's method on the exact signal (the
slowly varying noise envelope, |Δf| ≤ 1.5 kHz, is Taylor-expanded to 3rd order about each nominal crossing: within
validity the truncation moves a crossing by < 10⁻¹¹ s = 10⁻⁴ tick), requires each to stay within ±T/8 of its
nominal time and the sequence to be strictly increasing (one transition per half period: no comparator chatter,
else it raises), and runs the logic event by event: the D flip-flop samples rx at each reference rising edge; the
XOR toggles at every edge of either input; the clock ticks inside each XOR-high segment of the gate are counted
exactly. :func:`count_on_clock_grid` evaluates both comparators at every one of the 48 059 clock ticks of the gate
(the literal fine-grid counter, noise summed exactly at each tick) and gives the identical count and D flip-flop
output (a test); it is ~50× slower. The waveform path costs ≈ 0.1 ms per link and window, the fast path ≈ 0.05 µs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import MeasurementError
from .counter_design import PhaseCounterDesign, if_power_response

__all__ = ["TAYLOR_ORDER", "IFNoise", "count_from_waveform", "count_on_clock_grid", "draw_if_noise", "if_noise_at",
           "received_crossings", "synthesis_offsets"]

TAYLOR_ORDER = 3
"""Order of the Taylor expansion of the noise envelope about each nominal crossing (waveform path)."""


@dataclass(frozen=True)
class IFNoise:
    """IF noise of many windows as finite Fourier series n(t) = Re[e^{iωt} Σ_q c_q e^{2πi Δf_q t}].

    Attributes
    ----------
    offsets : (Q,) [Hz]
        Δf_q = f_q − f_IF of the harmonics of the synthesis period inside the filter's support.
    coefficients : (..., Q) complex [unit IF amplitude]
        c_q = α_q − iβ_q, α_q, β_q ~ N(0, S(f_q)/L) independent.
    """

    offsets: np.ndarray
    coefficients: np.ndarray


def synthesis_offsets(design: PhaseCounterDesign, periods_factor: int = 2) -> np.ndarray:
    """Δf_q = j / L [Hz], |Δf_q| < (1+β)B/2, for the synthesis period L = ``periods_factor`` · N / f_IF."""
    L = periods_factor * design.n_periods / design.if_hz
    J = int(math.floor(design.support_hz * L))
    return np.arange(-J, J + 1) / L


def draw_if_noise(rng: np.random.Generator, design: PhaseCounterDesign, noise_psd, n_draws: int,
                  periods_factor: int = 2) -> IFNoise:
    """Waveform path: Gaussian IF noise of density ``noise_psd`` (N0 [1/Hz], shape S) for n_draws windows.

    Returns an :class:`IFNoise` with coefficients of shape S + (n_draws, Q).
    """
    offsets = synthesis_offsets(design, periods_factor)
    L = periods_factor * design.n_periods / design.if_hz
    psd = np.asarray(noise_psd, dtype=float)
    var = psd[..., None, None] * if_power_response(offsets, design.if_bandwidth_hz, design.if_rolloff) / L
    shape = psd.shape + (int(n_draws), offsets.size)
    std = np.sqrt(var)
    coef = std * rng.standard_normal(shape) - 1j * (std * rng.standard_normal(shape))
    return IFNoise(offsets=offsets, coefficients=coef)


def _crossing_indices(design: PhaseCounterDesign) -> np.ndarray:
    """k of the received crossings t_k⁰ = (φ + kπ)/ω simulated: two before the gate to two after it."""
    return np.arange(-2, design.n_edges + 2)


def received_crossings(design: PhaseCounterDesign, phase, noise: IFNoise, newton_steps: int = 5,
                       tol: float = 1e-11) -> np.ndarray:
    """Exact zero crossings of rx(t) = sin(ωt − φ) + n(t) near each nominal t_k⁰, shape S + (D, K) [s].

    Parameters
    ----------
    phase : array_like, shape S [rad]
        φ ∈ (−π, π] of each link.
    noise : IFNoise
        Coefficients of shape S + (D, Q).
    """
    phase = np.asarray(phase, dtype=float)
    w0 = 2 * np.pi * design.if_hz
    k = _crossing_indices(design)
    t0 = (phase[..., None] + k * np.pi) / w0                                          # S + (K,)
    om = 2j * np.pi * noise.offsets                                                   # (Q,)
    base = np.exp(om * t0[..., :, None])                                              # S + (K, Q)
    P = TAYLOR_ORDER
    powers = np.stack([om**p / math.factorial(p) for p in range(P + 1)], axis=-1)    # (Q, P+1)
    E = base[..., None] * powers                                                      # S + (K, Q, P+1)
    # W[..., d, k, p] = Σ_q c[..., d, q] E[..., k, q, p]
    Kn = k.size
    Em = np.moveaxis(E, -3, -2).reshape(E.shape[:-3] + (noise.offsets.size, Kn * (P + 1)))
    W = (noise.coefficients @ Em).reshape(noise.coefficients.shape[:-1] + (Kn, P + 1))
    # rotate by e^{iφ} once: rx(t_k⁰ + Δ) = (−1)^k [sin ωΔ + Re(e^{iωΔ} Σ_p V_p Δ^p)], V_p = e^{iφ} W_p
    V = W * np.exp(1j * phase)[..., None, None, None]

    def residual(dt):
        v, dv = V[..., P], np.zeros(dt.shape, dtype=complex)
        for p in range(P - 1, -1, -1):                                                  # Horner: v and v'
            dv = dv * dt + v
            v = v * dt + V[..., p]
        c, s = np.cos(w0 * dt), np.sin(w0 * dt)
        h = s + c * v.real - s * v.imag
        dr, di = dv.real - w0 * v.imag, dv.imag + w0 * v.real                          # iω v + v'
        return h, w0 * c + c * dr - s * di

    dt = np.zeros(W.shape[:-1])
    for _ in range(newton_steps):                 # from Δ = 0 the error squares each step: σ₁ → σ₁² → σ₁⁴ …
        h, dh = residual(dt)
        dt = dt - h / dh
    resid, _ = residual(dt)
    if not np.all(np.abs(resid) < tol) or not np.all(np.abs(w0 * dt) < 0.25 * np.pi):
        raise MeasurementError("waveform path: a received zero crossing did not converge within ±T/8 of its nominal "
                               "time; the comparator SNR is below the single-crossing premise (see rtof validity)")
    t = t0[..., None, :] + dt
    if np.any(np.diff(t, axis=-1) <= 0):
        raise MeasurementError("waveform path: received crossings out of order (comparator chatter); the comparator "
                               "SNR is below the single-crossing premise")
    return t


def count_from_waveform(design: PhaseCounterDesign, phase, noise: IFNoise,
                        clock_phase) -> tuple[np.ndarray, np.ndarray]:
    """Waveform path: comparators, D flip-flop, XOR and clock counter, event by event (module docstring).

    Parameters
    ----------
    design : PhaseCounterDesign
    phase : array_like, shape S [rad]
        True lag φ ∈ (−π, π] of the received IF signal.
    noise : IFNoise
        IF noise, coefficients S + (D, Q).
    clock_phase : array_like, S + (D,)
        u₀ ∈ [0, 1) of each window.

    Returns
    -------
    (counts, lead) : S + (D,) float (integer-valued) and bool
        Ticks counted while the XOR was high inside the gate, and the D flip-flop majority (received leads).
    """
    f = design.clock_hz
    T = 1.0 / design.if_hz
    gate = design.n_periods * T
    u0 = np.asarray(clock_phase, dtype=float)
    t_rx = received_crossings(design, phase, noise)                                   # S + (D, K), k from −2
    # D flip-flop at each reference rising edge kT: rx is high iff an odd number of its crossings (the list starts
    # with a rising one, k = −2) precede kT. Every crossing lies within ±T/8 of its nominal time (checked above),
    # so all crossings k ≤ 2m − 2 precede the edge m·T and all k ≥ 2m + 2 follow it: only three need comparing.
    m = np.arange(design.n_periods)
    near = t_rx[..., (2 * m)[:, None] + np.arange(1, 4)]                              # k = 2m − 1, 2m, 2m + 1
    n_before = 2 * m + 1 + np.sum(near < (m * T)[:, None], axis=-1)                   # S + (D, N)
    lead = np.sum(n_before % 2, axis=-1) > 0.5 * design.n_periods
    rx0 = (1 + np.sum(t_rx[..., 1:4] < 0.0, axis=-1)) % 2                              # rx state at the gate opening
    inside = (t_rx > 0.0) & (t_rx < gate)
    rx_in = np.where(inside, t_rx, gate)
    ref_in = np.arange(1, design.n_edges) * (0.5 * T)
    times = np.concatenate([np.broadcast_to(ref_in, rx_in.shape[:-1] + ref_in.shape), rx_in], axis=-1)
    times = np.sort(times, axis=-1)
    zero = np.zeros(times.shape[:-1] + (1,))
    bounds = np.concatenate([zero, times, zero + gate], axis=-1)
    ticks = np.ceil(bounds * f + u0[..., None])
    per_segment = np.diff(ticks, axis=-1)
    state0 = 1 - rx0                                                                   # XOR(0+) = ref(0+) ⊕ rx(0)
    seg = np.arange(per_segment.shape[-1])
    state = (state0[..., None] + seg) % 2
    counts = np.sum(per_segment * state, axis=-1)
    return counts, lead


def if_noise_at(noise: IFNoise, t, design: PhaseCounterDesign) -> np.ndarray:
    """n(t) = Re[e^{iωt} Σ_q c_q e^{2πiΔf_q t}] evaluated exactly, coefficients (..., Q), t (T,) → (..., T)."""
    t = np.asarray(t, dtype=float)
    basis = np.exp(2j * np.pi * np.outer(noise.offsets, t))                             # (Q, T)
    carrier = np.exp(2j * np.pi * design.if_hz * t)
    return np.real((noise.coefficients @ basis) * carrier)


def count_on_clock_grid(design: PhaseCounterDesign, phase: float, noise: IFNoise,
                        clock_phase) -> tuple[np.ndarray, np.ndarray]:
    """The literal fine-grid counter: both comparators at every clock tick of the gate (slow; for tests).

    Parameters
    ----------
    phase : float [rad]
        φ of one link.
    noise : IFNoise
        Coefficients (D, Q).
    clock_phase : (D,)
        u₀ of each window.

    Returns
    -------
    (counts, lead) : (D,) each, as :func:`count_from_waveform`.
    """
    f = design.clock_hz
    T = 1.0 / design.if_hz
    gate = design.n_periods * T
    counts, lead = [], []
    w0 = 2 * np.pi * design.if_hz
    for d, u0 in enumerate(np.asarray(clock_phase, dtype=float)):
        j = np.arange(int(math.ceil(u0)), int(math.ceil(gate * f + u0)))
        t = (j - u0) / f
        one = IFNoise(noise.offsets, noise.coefficients[d:d + 1])
        rx = (np.sin(w0 * t - phase) + if_noise_at(one, t, design)[0]) > 0
        ref = np.mod(t, T) < 0.5 * T
        counts.append(float(np.sum(rx ^ ref)))
        edges = np.arange(design.n_periods) * T
        rx_edges = (np.sin(w0 * edges - phase) + if_noise_at(one, edges, design)[0]) > 0
        lead.append(bool(np.sum(rx_edges) > 0.5 * design.n_periods))
    return np.array(counts), np.array(lead)
