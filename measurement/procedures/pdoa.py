"""PDoA parameter measurement (Roberts et al., 000 ref. [10]; 000 eq. 5-6, Fig. 3a).

The target's two tail lights send constant tones f_1 = 1.00 MHz (TX1) and f_2 = 0.90 MHz (TX2) (000 Table I).
Each ego QRX i sums its four cells (000 Sec. IV) and separates the two tones by projecting its 5 ms window on
each (:mod:`.receiver`). The observation model the CRLB uses is 000 eq. (6)/(19): Δd_A = d11 − d12 and
Δd_B = d21 − d22, the difference between the two *transmitters* at one receiver (seeds README: the subscripts of
000 eq. (5) read as a difference between receivers; (6) and (19) are the model). This module measures exactly
those.

Measurement (transmitter-difference form)
-----------------------------------------
Both tones come from one oscillator on the target, with known phases φ_0j at its epoch (zero here), whose clock is
offset by an unknown t_0 from the ego's sampling clock. QRX i receives tone j with phasor

    X_ij = a_ij exp(j(φ_0j − 2π f_j (τ_ij + t_0))) + noise.

Converting each tone's phase to a delay with its own frequency,

    u_ij = −(arg X_ij − φ_0j) / (2π f_j) = τ_ij + t_0 − k_j / f_j      (k_j an unknown integer),

and differencing the two tones at the same receiver cancels t_0:

    u_i1 − u_i2 = τ_i1 − τ_i2 + (k_2/f_2 − k_1/f_1).

With f_1/f_2 = p/q in lowest terms (10/9), k_2/f_2 − k_1/f_1 runs over the multiples of T_a = 1/(q f_1) (= 1/(p f_2)
= 111.1 ns, c·T_a = 33.3 m): the two-tone phase pair is ambiguous only modulo T_a. Since |d_i1 − d_i2| ≤ D = 1.6 m
≪ c T_a / 2 = 16.7 m, wrapping u_i1 − u_i2 into (−T_a/2, T_a/2] resolves it:

    Δd̂_A = c · wrap_Ta(u_11 − u_12),   Δd̂_B = c · wrap_Ta(u_21 − u_22).

Variance. For a tone of amplitude a in white noise of variance σ² per sample, Re X and Im X carry independent
noise of variance 2σ²/N, so to first order arg X has variance σ_φ² = (2σ²/N)/a² = 1/SNR (window SNR,
:mod:`.receiver`). The two tones' statistics are independent (orthogonal over the window), hence

    var(Δd_i) = c² (σ_φi1²/(2π f_1)² + σ_φi2²/(2π f_2)²) = (c/2π)² (1/(SNR_i1 f_1²) + 1/(SNR_i2 f_2²)),

with both SNRs taken against the noise of QRX i, which includes the shot noise of both tones' light. Straight
ahead at 10 m (low noise, SNR ≈ 2.5e7 and 1.7e7) this is ≈ 1.6 cm (7.9 cm in high noise): at ≤ 1 MHz the phase
of a 300 m wavelength barely moves over a 1.6 m baseline, which is why PDoA is far from cm-level positioning
(000 Sec. IV-A).

Comparison with Roberts's receiver-difference form. Roberts et al. multiply tone j at RX1 with the conjugate of
the same tone at RX2: arg(X_1j X_2j*) / (2π f_j) = τ_2j − τ_1j (mod 1/f_j). That needs no common oscillator (t_0
cancels because both receivers share the ego clock), has a larger unambiguous range (c/f_j = 300 m against
|d_1j − d_2j| ≤ L) and variance (c/2πf_j)² (σ_φ1j² + σ_φ2j²); it observes d_1j − d_2j, a different G from (6).
Both forms use the same four phase statistics with comparable variance; the one here matches 000's (6)/(19).

Validity (per observation: Δd_A uses RX1's links, Δd_B RX2's; a step is valid when both are)
-------------------------------------------------------------------------------------------
* any of the four links outside the FOV, beam pointing away, closer than 1 m (A4), or window SNR < ``min_snr``
  (default 100 = 20 dB: the first-order phase variance is then accurate to about 1 %);
* the ambiguity margin c T_a/2 − |Δd| is below ``ambiguity_margin`` (default 6) standard deviations;
* not longitudinally parallel: (6) assumes TX2 = TX1 + (D, 0); for a relative heading ψ the measured d_i1 − d_i2
  differs from (6) at the true (x11, y11) by the bias b_i ≈ −D ψ y/d_i2 (≈ −Dψ straight ahead). The step is
  invalid when |b_i| > ``max_bias_fraction`` (default 0.1) × std(Δd_i), i.e. for |ψ| ≳ 0.1 σ / D — at 10 m
  ahead 0.06° in low noise, 0.28° in high noise. ψ = 0 exactly in the ``platoon`` scenario.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction
from typing import ClassVar

import numpy as np

from ..constants import C_LIGHT
from ..errors import MeasurementError
from ..geometry import PDoA
from ..link import LinkGeometry
from ..presets import VehicleVLCParams
from .base import Validity, observation_validity
from .receiver import (
    BudgetedProcedure,
    LinkBudget,
    link_reasons,
    sample_tone_iq,
    step_blocks,
    tone_phasors,
)

ALL_LINKS = ((0, 0), (0, 1), (1, 0), (1, 1))


def tone_lattice(params: VehicleVLCParams) -> tuple[float, float]:
    """(T_a, T_0): the two-tone delay ambiguity 1/(q f_1) and the common period p/f_1 of the tones [s].

    Raises
    ------
    MeasurementError
        If f_1/f_2 is not a ratio p/q of integers ≤ 1000 (the phase pair would then have no usable period).
    """
    f1, f2 = (float(f) for f in params.tone_freq_hz)
    ratio = Fraction(f1 / f2).limit_denominator(1000)
    if abs(float(ratio) - f1 / f2) > 1e-12 * (f1 / f2):
        raise MeasurementError(f"tone_freq_hz must have a rational ratio p/q with q <= 1000, got {(f1, f2)!r}")
    p, q = ratio.numerator, ratio.denominator
    return 1.0 / (q * f1), p / f1


def pdoa_from_iq(X, params: VehicleVLCParams) -> np.ndarray:
    """Δd_i = c · wrap_Ta(u_i1 − u_i2) [m] from tone statistics X (..., 2 receivers, 2 tones) → (..., 2).

    The estimator shared by both paths (module docstring). Known tone phases φ_0j = 0.
    """
    X = np.asarray(X)
    freqs = np.asarray(params.tone_freq_hz, dtype=float)
    Ta, _ = tone_lattice(params)
    u = -np.angle(X) / (2.0 * np.pi * freqs)
    du = u[..., 0] - u[..., 1]
    return C_LIGHT * (du - Ta * np.round(du / Ta))


def pdoa_variance(budget: LinkBudget, params: VehicleVLCParams) -> np.ndarray:
    """First-order var(Δd_i) = (c/2π)² (1/(SNR_i1 f_1²) + 1/(SNR_i2 f_2²)) [m²], shape (n, 2)."""
    freqs = np.asarray(params.tone_freq_hz, dtype=float)
    with np.errstate(divide="ignore"):
        return (C_LIGHT / (2.0 * np.pi)) ** 2 * np.sum(1.0 / (budget.snr * freqs**2), axis=-1)


def model_delta_d(link: LinkGeometry) -> np.ndarray:
    """000 eq. (6) at the true (x11, y11), with D = |TX2 − TX1| of each step: (n, 2) [m]."""
    tx1 = link.tx[:, 0]
    D = np.hypot(*(link.tx[:, 1] - tx1).T)
    x, y = tx1[:, 0], tx1[:, 1]
    L = link.L
    return np.stack([np.hypot(x, y) - np.hypot(x + D, y),
                     np.hypot(x - L, y) - np.hypot(x - L + D, y)], axis=1)


def physical_delta_d(link: LinkGeometry) -> np.ndarray:
    """What the receivers actually observe, d_i1 − d_i2 (n, 2) [m]; equals (6) for parallel vehicles."""
    return link.distance[:, :, 0] - link.distance[:, :, 1]


@dataclass(frozen=True)
class PDoAProcedure(BudgetedProcedure):
    """PDoA measurement procedure (Roberts et al., 000 ref. [10]); G = [Δd_A, Δd_B] of 000 eq. (6).

    Attributes
    ----------
    max_bias_fraction : float
        Largest |bias of (6) from non-parallel vehicles| as a fraction of std(Δd) (default 0.1).
    ambiguity_margin : float
        Required (c T_a/2 − |Δd|) / std(Δd) (default 6).
    min_snr, min_distance, optics, max_elements, block_elements
        As in :class:`.receiver.BudgetedProcedure`.
    """

    max_bias_fraction: float = 0.1
    ambiguity_margin: float = 6.0
    name: str = field(default="pdoa", init=False)
    observation_names: tuple[str, ...] = field(default=PDoA.observation_names, init=False)
    angular: tuple[bool, ...] = field(default=PDoA.angular, init=False)

    non_negative: ClassVar[tuple[str, ...]] = (*BudgetedProcedure.non_negative, "max_bias_fraction",
                                                 "ambiguity_margin")

    def truth(self, link: LinkGeometry) -> np.ndarray:
        """G = [Δd_A, Δd_B] of 000 eq. (6) at the true (x11, y11), (n, 2) [m]."""
        return model_delta_d(link)

    def variance(self, link: LinkGeometry, params: VehicleVLCParams) -> np.ndarray:
        """First-order var(Δd_A), var(Δd_B) [m²], (n, 2) (:func:`pdoa_variance`)."""
        return pdoa_variance(self._budget(link, params), params)

    def _validity(self, link, params, budget) -> Validity:
        # Δd_A = d11 − d12 uses RX1's two links, Δd_B = d21 − d22 RX2's: a failed link invalidates its receiver's
        # observation only; the parallel-vehicle bias and the ambiguity margin are per observation too
        conds = [(bad, text, (i,)) for i, j in ALL_LINKS
                 for bad, text in link_reasons(link, params, budget, ((i, j),), self.min_snr, self.min_distance)]
        seen = budget.visible.all(axis=(1, 2))
        with np.errstate(invalid="ignore"):
            std = np.sqrt(pdoa_variance(budget, params))
            phys = physical_delta_d(link)
            Ta, _ = tone_lattice(params)
            margin = (0.5 * C_LIGHT * Ta - np.abs(phys)) / std
            bias = np.abs(phys - model_delta_d(link)) / std
        for i, name in enumerate(("A", "B")):
            conds.append((seen & (margin[:, i] < self.ambiguity_margin),
                          f"Delta d_{name}: two-tone phase ambiguity not resolvable ({self.ambiguity_margin:g} sigma "
                          f"margin)", (i,)))
            conds.append((seen & (bias[:, i] > self.max_bias_fraction),
                          f"Delta d_{name}: vehicles not longitudinally parallel: bias of eq. (6) above "
                          f"{self.max_bias_fraction:g} sigma", (i,)))
        return observation_validity(link.n_steps, 2, conds)

    def sample(self, link: LinkGeometry, params: VehicleVLCParams, rng: np.random.Generator, n_draws: int,
               path: str = "fast", mask_invalid: bool = True) -> np.ndarray:
        """Independent draws of [Δd̂_A, Δd̂_B], shape (n, n_draws, 2) [m]; NaN at invalid steps.

        Each step draws its own clock offset t_0 ~ U[0, T_0) (T_0 = 10 µs, the tones' common period), shared by
        its n_draws repeated windows; the estimator cancels it. ``mask_invalid=False`` keeps the numbers at
        invalid steps (to study a bias).
        """
        budget = self._budget(link, params)
        _, T0 = tone_lattice(params)
        n = link.n_steps
        out = np.empty((n, int(n_draws), 2))
        dc = budget.amplitude.sum(axis=-1)                                  # (n, i)
        for b in step_blocks(n, 4 * int(n_draws), self.block_elements):
            nb = b.stop - b.start
            t0 = rng.uniform(0.0, T0, size=(nb, 1, 1))
            phasor = tone_phasors(budget.amplitude[b], budget.delay[b], params, clock_offset=t0)
            X = sample_tone_iq(rng, phasor, dc[b], budget.noise_var[b], params, n_draws, path, self.max_elements)
            out[b] = pdoa_from_iq(X, params)
        if mask_invalid:
            bad = ~self._validity(link, params, budget).valid_obs
            out[np.broadcast_to(bad[:, None, :], out.shape)] = np.nan
        return out
