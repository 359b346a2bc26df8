"""Comparators, D flip-flop, XOR and clock counter of the RToF phase-shift rangefinder (000 eq. 7, refs. [11], [12]).

Béchadergue et al.'s rangefinder (000 Sec. III-A-2) heterodynes the emitted and the received signal with one local
oscillator to an intermediate frequency f_IF, squares both with comparators (zero-crossing detection) and measures
their phase difference digitally: an XOR of the two square waves gates a counter that accumulates ticks of the
f_clock clock over N IF periods, and a D flip-flop (D = received square wave, clocked by the reference's rising
edge) says which signal leads. This module models that counter; :mod:`.rtof` supplies the link budget.

Signals at the comparators (unit amplitude; only ratios matter to a comparator)
------------------------------------------------------------------------------
Time t runs from the reference's rising zero crossing that opens the counting gate; ω = 2π f_IF, T = 1/f_IF.

    reference  ref(t) = sin(ω t)                        (the emitted signal: no receiver noise)
    received   rx(t)  = sin(ω t − φ) + n(t)             (φ ∈ (−π, π]: lag of the received signal)

Mixer and IF filter are linear and time-invariant on the noise and common to both channels (same local oscillator,
identical IF filters), so the filters' phase and the LO phase noise cancel in the difference and the IF noise n(t)
is exactly the front end's white noise filtered by the IF response: a stationary Gaussian process with one-sided
power spectral density S(f) = N0 · P(f − f_IF), N0 [1/Hz] relative to the IF tone's amplitude, P the IF filter's
power response. P is a raised cosine of noise-equivalent bandwidth B and roll-off β (flat for
|Δf| ≤ (1−β)B/2, zero beyond (1+β)B/2, ∫P = B; a linear-phase FIR realises it), so n has compact spectral support
and the normalised autocorrelation of its quadrature component is

    r(τ) = sinc(Bτ) cos(πβBτ) / (1 − (2βBτ)²)                                  (:func:`if_noise_correlation`).

Counter
-------
The gate opens at the first clock tick after the reference's rising edge and stays open for N IF periods,
N·R ticks with R = f_clock / f_IF. Within it the XOR is high between each of the M = 2N reference edges and the
received edge that follows it (lag), or precedes it (lead). The clock ticks at (j − u₀)/f_clock; u₀ ∈ [0, 1) is
the clock's phase against the IF, uniform and independent from window to window (the counter clock is not
phase-locked to the IF; assumption). Counting ticks in [t_a, t_b) gives ⌈f t_b + u₀⌉ − ⌈f t_a + u₀⌉, hence

    C = Σ_k ( ⌈y_k + δ + ε_k⌉ − ⌈y_k⌉ ),     y_k = u₀ + k h,   h = R/2,   δ = |φ| R / 2π          (1)

(lag; lead is the mirror image), with ε_k the received edge's timing jitter in ticks, and the measured phase is
φ̂ = ±π C / (N R), the sign from a majority of the N D flip-flop samples.

Edge jitter (first order in the noise). Writing n = n_c cos(ωt − φ) − n_s sin(ωt − φ) about the received carrier,
each received zero crossing — rising or falling — is displaced in phase by ψ = −atan(n_s / (1 + n_c)) ≈ −n_s:
ε_k = −n_s(t_k) R / 2π, Gaussian with σ_ε² = σ₁² (R/2π)², σ₁² = N0·B (the per-crossing phase jitter, i.e. the
jitter formula σ_t = σ_n / slope = σ₁/ω), and correlation r(τ) between edges τ apart. The second-order terms are
unbiased (odd in n_s) and add a relative variance ≈ σ₁², below 0.25 % within the validity of :mod:`.rtof`.

Choice of f_clock / f_IF: a stratified vernier
----------------------------------------------
000 fixes f_clock = 10 MHz ("RToF f_clock = 10 MHz in [11, Eqn. (3)]") and the window at 5 ms: a whole window holds
only 50 000 ticks, so a single count resolves 1 tick = π/(N R) rad = c / (4 f_e N R) ≈ 1.6 mm of range at 1 MHz,
and the way the edges sit against the clock decides whether the quantisation averages. With h = n₀ + p/M,
p coprime with M, the fractional clock phases {k h} of the M edges are exactly the M-point grid {0, 1/M, ...}:

* without noise, (1) collapses (Hermite's identity) to one quantiser of the *total* lag Mδ dithered by u₀:
  C = ⌈Mδ + u₀'⌉ − 1, unbiased over u₀, var = w(1 − w) ≤ ¼ tick² with w = frac(Mδ) — the quantisation error of
  the whole window is below one tick (it averages like 1/N per IF period);
* a commensurate ratio (h an integer) puts every edge at the same clock phase: C is quantised in steps of M ticks,
  var = M² w(1 − w) (w = frac(δ)) — N times the per-period error, which does not average at all (and is a fixed,
  distance-dependent staircase bias if u₀ is not random);
* with noise dithering the edges (σ_ε ≳ 1/M) the flip of each edge near a tick becomes random: an incommensurate
  ratio then averages the quantisation like 1/√N, adding at most ≈ M/12 tick² (Sheppard), see (2).

The default (:meth:`PhaseCounterDesign.for_params`): f_IF ≈ 10 kHz (n₀ = 500), N = 48 periods (the largest that
fits the 5 ms window after waiting up to one IF period for the gate to open), M = 96, p = 59 ≈ 0.618 M (coprime):
R = 48059/48 = 1001.229 ticks, f_IF = 9987.72 Hz, gate = 48 059 ticks = 4.806 ms. p far from 0 and M scrambles the
edges in time, so that edges sharing a clock phase are far apart and their jitter nearly independent (p = 1, the
plain vernier, makes them neighbours with strongly correlated jitter: by (2) its quantisation excess is 2–19 times
larger for σ_ε = 0.01–0.3 tick). IF noise-equivalent bandwidth B = 2 kHz (β = 0.5, support ±1.5 kHz): 10
independent noise samples per window, and the noise of successive 5 ms windows correlates by −0.2 % (independent
steps), while the per-edge dither σ_ε ∝ √B, which sets the quantisation excess, stays small (B = 1 / 4 kHz give
σ_d = 2.19 / 2.65 mm at 5 m in low noise against 2.34 mm; the noise-only part is ≈ N0/T_gate for all three).

Fast path and waveform path
---------------------------
The fast path (exact first two moments of the count, lattice-Gaussian draws) is derived in
:mod:`.counter_fast`; the waveform path (the reference: continuous-time IF noise, exact comparator crossings,
event-by-event logic) in :mod:`.counter_waveform`; the design and the IF filter they share live in
:mod:`.counter_design`. Every name is importable from this module.
"""

from __future__ import annotations

from .counter_design import PhaseCounterDesign, if_noise_correlation, if_power_response
from .counter_fast import (
    count_variance,
    lattice_variance,
    phase_from_count,
    sample_counts_fast,
    smoothed_bernoulli,
    solve_lattice_variance,
)
from .counter_waveform import (
    TAYLOR_ORDER,
    IFNoise,
    count_from_waveform,
    count_on_clock_grid,
    draw_if_noise,
    if_noise_at,
    received_crossings,
    synthesis_offsets,
)

__all__ = ["TAYLOR_ORDER", "IFNoise", "PhaseCounterDesign", "count_from_waveform", "count_on_clock_grid",
           "count_variance", "draw_if_noise", "if_noise_at", "if_noise_correlation", "if_power_response",
           "lattice_variance", "phase_from_count", "received_crossings", "sample_counts_fast", "smoothed_bernoulli",
           "solve_lattice_variance", "synthesis_offsets"]
