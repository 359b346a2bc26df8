"""The phase counter's design (clock, IF, gate, vernier) and its IF filter (raised-cosine response and noise
correlation): what both the fast path (:mod:`.counter_fast`) and the waveform path (:mod:`.counter_waveform`) of
:mod:`.phase_counter` are built on. The choice of the default design is argued in :mod:`.phase_counter`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..errors import MeasurementError, require_positive_fields
from ..presets import VehicleVLCParams

__all__ = ["PhaseCounterDesign", "if_noise_correlation", "if_power_response"]


def if_power_response(df, bandwidth_hz: float, rolloff: float) -> np.ndarray:
    """Raised-cosine power response P(Δf) of the IF filter (peak 1, ∫P dΔf = ``bandwidth_hz``).

    Parameters
    ----------
    df : array_like [Hz]
        Offset from f_IF.
    bandwidth_hz : float [Hz]
        Noise-equivalent bandwidth B.
    rolloff : float
        β ∈ (0, 1].
    """
    a = np.abs(np.asarray(df, dtype=float))
    lo, hi = 0.5 * (1 - rolloff) * bandwidth_hz, 0.5 * (1 + rolloff) * bandwidth_hz
    mid = 0.5 * (1 + np.cos(np.pi * (a - lo) / (rolloff * bandwidth_hz)))
    return np.where(a <= lo, 1.0, np.where(a < hi, mid, 0.0))


def if_noise_correlation(tau, bandwidth_hz: float, rolloff: float) -> np.ndarray:
    """Normalised autocorrelation r(τ) = sinc(Bτ) cos(πβBτ) / (1 − (2βBτ)²) of the IF noise's quadrature part.

    The Fourier transform of :func:`if_power_response` divided by B; r(0) = 1, and at 2βBτ = ±1 the removable
    singularity takes its limit (π/4) sinc(1/(2β)).
    """
    tau = np.asarray(tau, dtype=float)
    x = 2 * rolloff * bandwidth_hz * tau
    with np.errstate(divide="ignore", invalid="ignore"):
        val = np.sinc(bandwidth_hz * tau) * np.cos(np.pi * rolloff * bandwidth_hz * tau) / (1 - x**2)
    sing = np.isclose(np.abs(x), 1.0, rtol=0, atol=1e-9)
    return np.where(sing, 0.25 * np.pi * np.sinc(1.0 / (2 * rolloff)), val)


# ------------------------------------------------------------------------------------------------------ the design
@dataclass(frozen=True)
class PhaseCounterDesign:
    """Clock, intermediate frequency, gate and IF filter of the phase counter (module docstring).

    The half IF period is h = ``half_period_ticks`` + ``vernier`` / ``vernier_base`` clock ticks, so
    f_IF = f_clock / (2h); ``vernier_base`` defaults to M = 2N (the stratified vernier when ``vernier`` is coprime
    with it). ``vernier = 0`` is the commensurate design, kept to show why it fails.

    Attributes
    ----------
    clock_hz : float [Hz]
        f_clock (000: 10 MHz).
    n_periods : int
        N, IF periods counted per window.
    half_period_ticks : int
        n₀, whole clock ticks per IF half period.
    vernier, vernier_base : int
        p and q of the fractional part p/q of h (q = 0 → 2N).
    if_bandwidth_hz : float [Hz]
        Noise-equivalent bandwidth B of the IF filter.
    if_rolloff : float
        Raised-cosine roll-off β ∈ (0, 1].
    """

    clock_hz: float = 10e6
    n_periods: int = 48
    half_period_ticks: int = 500
    vernier: int = 59
    vernier_base: int = 0
    if_bandwidth_hz: float = 2000.0
    if_rolloff: float = 0.5

    def __post_init__(self) -> None:
        require_positive_fields(self, ("clock_hz", "if_bandwidth_hz"), unit=" [Hz]")
        for name, lo in (("n_periods", 1), ("half_period_ticks", 2), ("vernier", 0), ("vernier_base", 0)):
            value = getattr(self, name)
            if not (isinstance(value, (int, np.integer)) and value >= lo):
                raise MeasurementError(f"{name} must be an integer >= {lo}, got {value!r}")
        if self.vernier >= self.base:
            raise MeasurementError(f"vernier must lie in [0, vernier_base = {self.base}), got {self.vernier!r}")
        if not 0 < self.if_rolloff <= 1:
            raise MeasurementError(f"if_rolloff must lie in (0, 1], got {self.if_rolloff!r}")
        if self.support_hz >= self.if_hz:
            raise MeasurementError(f"if_bandwidth_hz = {self.if_bandwidth_hz!r} is too wide for f_IF = "
                                   f"{self.if_hz:.6g} Hz: the IF band (±{self.support_hz:.6g} Hz) must stay above DC")

    @classmethod
    def for_params(cls, params: VehicleVLCParams, if_hz: float = 10e3, if_bandwidth_hz: float = 2000.0,
                   if_rolloff: float = 0.5) -> PhaseCounterDesign:
        """The default stratified design for the clock (= sampling rate) and window of ``params``.

        N is the largest number of IF periods such that N + 1 periods fit in the window (the gate waits up to one
        period for the reference's rising edge); p is the integer coprime with M = 2N nearest to 0.618 M.

        Parameters
        ----------
        params : VehicleVLCParams
            000 Table I: ``sample_rate_hz`` (f_clock) and ``window_s``.
        if_hz : float [Hz]
            Target intermediate frequency (rounded to whole ticks per half period plus the vernier).
        if_bandwidth_hz, if_rolloff : float
            IF filter (module docstring).
        """
        clock = params.sample_rate_hz
        if not (math.isfinite(if_hz) and 0 < if_hz < clock / 4):
            raise MeasurementError(f"if_hz must lie in (0, f_clock/4 = {clock / 4:g}) Hz, got {if_hz!r}")
        n0 = int(round(clock / (2 * if_hz)))
        n_periods = int(math.floor(params.window_s * clock / (2 * n0 + 1))) - 1
        if n_periods < 1:
            raise MeasurementError(f"window_s = {params.window_s!r} s holds fewer than 2 IF periods at {if_hz!r} Hz")
        M = 2 * n_periods
        target = 0.5 * (math.sqrt(5.0) - 1.0) * M
        p = min((k for k in range(1, M) if math.gcd(k, M) == 1), key=lambda k: (abs(k - target), k))
        return cls(clock_hz=clock, n_periods=n_periods, half_period_ticks=n0, vernier=p, vernier_base=M,
                   if_bandwidth_hz=if_bandwidth_hz, if_rolloff=if_rolloff)

    # ---------------------------------------------------------------------------------------------- derived values
    @property
    def base(self) -> int:
        """q, denominator of the fractional half period (2N unless set)."""
        return self.vernier_base if self.vernier_base else 2 * self.n_periods

    @property
    def n_edges(self) -> int:
        """M = 2N reference edges (hence XOR-high intervals) in the gate."""
        return 2 * self.n_periods

    @property
    def half_period(self) -> float:
        """h = n₀ + p/q clock ticks per IF half period."""
        return self.half_period_ticks + self.vernier / self.base

    @property
    def ticks_per_period(self) -> float:
        """R = f_clock / f_IF = 2h."""
        return 2.0 * self.half_period

    @property
    def if_hz(self) -> float:
        """f_IF = f_clock / R [Hz]."""
        return self.clock_hz / self.ticks_per_period

    @property
    def gate_ticks(self) -> float:
        """N·R, clock ticks in the counting gate."""
        return self.n_periods * self.ticks_per_period

    @property
    def gate_s(self) -> float:
        """Gate duration N / f_IF [s]."""
        return self.gate_ticks / self.clock_hz

    @property
    def support_hz(self) -> float:
        """Half-width (1 + β)B/2 of the IF filter's support [Hz]."""
        return 0.5 * (1 + self.if_rolloff) * self.if_bandwidth_hz

    @property
    def stratified(self) -> bool:
        """True when the M edges' clock phases are exactly the grid {0, 1/M, ..., (M−1)/M}."""
        return self.base == self.n_edges and math.gcd(self.vernier, self.base) == 1

    def edge_clock_phases(self, lags) -> np.ndarray:
        """Δ_L = frac(L h) for integer lags ``lags`` (exact rational arithmetic)."""
        lags = np.asarray(lags, dtype=np.int64)
        return np.mod(lags * self.vernier, self.base) / self.base

    def check_window(self, window_s: float) -> None:
        """Raise unless N + 1 IF periods (gate plus the wait for its first edge) fit in ``window_s``."""
        need = (self.n_periods + 1) / self.if_hz
        if need > window_s * (1 + 1e-12):
            raise MeasurementError(f"counter needs N + 1 = {self.n_periods + 1} IF periods = {need:.6g} s, more than "
                                   f"the window_s = {window_s!r} s")

    # ------------------------------------------------------------------------------------------ noise of the edges
    def phase_jitter_var(self, noise_psd) -> np.ndarray:
        """σ₁² = N0 · B [rad²], per-crossing phase jitter for IF noise density ``noise_psd`` = N0 [1/Hz]."""
        return np.asarray(noise_psd, dtype=float) * self.if_bandwidth_hz

    def tick_jitter(self, noise_psd) -> np.ndarray:
        """σ_ε = σ₁ R / 2π [ticks], the edge timing jitter in clock ticks."""
        return np.sqrt(self.phase_jitter_var(noise_psd)) * self.ticks_per_period / (2 * np.pi)

    def lag_table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(L, multiplicity of ±L among the M² edge pairs, r_L) for L = 0 … M−1."""
        return _lag_table(self)

    @property
    def noise_sum(self) -> float:
        """Σ_kl r_kl over the M received edges (M² / Σ_kl r_kl independent samples)."""
        _, mult, r = self.lag_table()
        return float(np.sum(mult * r))

    def phase_noise_var(self, noise_psd) -> np.ndarray:
        """First-order variance of φ̂ due to noise alone, σ₁² Σ_kl r_kl / M² [rad²] (no quantisation)."""
        return self.phase_jitter_var(noise_psd) * self.noise_sum / self.n_edges**2

    def phase_per_tick(self) -> float:
        """π / (N R) [rad]: the phase worth one count."""
        return np.pi / self.gate_ticks


@lru_cache(maxsize=32)
def _lag_table(design: PhaseCounterDesign):
    M = design.n_edges
    L = np.arange(M)
    mult = np.where(L == 0, M, 2 * (M - L)).astype(float)
    r = if_noise_correlation(L / (2 * design.if_hz), design.if_bandwidth_hz, design.if_rolloff)
    return L, mult, r
