"""QRX angle-of-arrival measurement (Soner et al., 000 ref. [9]; 000 eq. 9-10, Fig. 3c) and AoA2.

Each QRX cell c of receiver i is sampled separately (000 Sec. IV), with its own noise (:mod:`.receiver`). For each
tone j (TX j) the window is projected on the tone, giving X_icj = a_icj e^{jφ_ij} + noise: the four cells share
the phase φ_ij (closely packed, equal delay) and their amplitudes a_icj ∝ the cell's share of the spot (:mod:`.qrx`).

Estimator (the same code after the I/Q statistics for both paths)
-----------------------------------------------------------------
1. Common phase reference: u_ij = S/|S| with S = Σ_c X_icj (the summed QRX, highest SNR).
2. In-phase amplitude of each cell: Â_icj = Re(X_icj · u_ij*). A common phase error δ scales all four by cos δ
   and adds only second-order quadrature terms; the scale cancels in the ratio, so the amplitude has no Rice bias
   (unlike |X_icj|) and each Â has the in-phase noise variance 2σ_c²/N.
3. Column ratio ρ̂ = (P̂ − M̂)/(P̂ + M̂), P̂ = Â_upper+x + Â_lower+x, M̂ = Â_upper−x + Â_lower−x (the vertical cell
   pairs are summed: the road-plane elevation is zero, A4).
4. θ̂_ij = g_QRX(ρ̂) = π/2 + atan(s(ρ̂)/h) through the analytic inverse of :class:`.qrx.QRXOptics` (000 eq. 9);
   NaN if |ρ̂| ≥ 1 (saturated by noise; excluded by the validity margin).

Linearised variance
-------------------
var ρ = 4 (M² var P + P² var M)/(P + M)⁴ with var P = s²_upper+x + s²_lower+x, var M likewise (s_c² = 2σ_c²/N), and
var θ = (dθ/dρ)² var ρ, dθ/dρ = h/(h² + s²) · ds/dρ. Straight ahead (ρ ≈ 0, equal cells) this is
var ρ = 1/SNR and σ_θ = (w/h) / √SNR = 2 tan ψ_sat / √SNR with the default optics (11.3/√SNR).

Second order (:func:`second_order`, :func:`aoa_second_order`)
-------------------------------------------------------------
θ̂ is a smooth but curved function of the two column amplitudes (P, M): the ratio is curved, and so is g_QRX
(relative curvature κ = θ''/θ' of :meth:`.qrx.QRXOptics.curvature`: |κ| = 2 at normal incidence, ≈ 11 at 37° with
the default optics). With the gradient g and Hessian H of θ(P, M) and the noise covariance Σ = diag(var P, var M),
the error of θ̂ has, to leading order, a bias ½ tr(HΣ), a skewness 3 gᵀΣHΣg / (gᵀΣg)^{3/2}, and a second-order
share of its variance governed by

    η = √(tr((HΣ)²) / (gᵀΣg))          (= |f''| σ / |f'| for a scalar map f of one Gaussian input).

Example: the oblique geometry of the tests (TX1 at (−3, 4) m, ψ = 0.3) in high noise, link TX1 → RX2 (SNR 7.2e4):
η ≈ 0.05, predicted skewness ≈ −0.12, measured −0.11 over 5e4 draws, bias ≈ −0.02 σ_θ. Close to Gaussian, yet
visible to a test on 2e4 draws.

Validity (per link: a failed link invalidates its bearing θ_ij only; a step is valid when all are)
-------------------------------------------------------------------------------------------------
Outside the FOV, beam pointing away, closer than 1 m (A4), window SNR < ``min_snr`` (default 100); spot
saturated: the noise-free |ρ| + ``saturation_margin`` (default 6) σ_ρ ≥ 1 (spot wholly, or within noise of
wholly, on one column: the angle is unobservable); or the measurement too nonlinear for its noise,
η > ``max_nonlinearity`` (default 0.1: skewness ≲ 0.3, bias ≲ 0.05 σ_θ — the "piece-wise linear for small noise"
premise of 000 eq. 17). Straight ahead η ≈ 2.4/√SNR (|κ| = 2 from the map and a comparable term from the ratio),
so the bound needs SNR ≳ 600 there and more at oblique incidence, where the map is more curved.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ..geometry import AoA2
from ..link import LinkGeometry
from ..presets import VehicleVLCParams
from .base import Validity, observation_validity
from .qrx import MINUS_X_CELLS, PLUS_X_CELLS, QRXOptics
from .qrx_designs import QrxProcedure
from .receiver import (
    DEFAULT_MAX_ELEMENTS,
    LinkBudget,
    link_budget,
    link_reasons,
    sample_tone_iq,
    step_blocks,
    tone_phasors,
)


def aoa_from_iq(X, optics: QRXOptics) -> np.ndarray:
    """θ̂ [rad] from per-cell tone statistics X of shape (..., 4 cells, J tones) → (..., J) (module docstring).

    The in-phase column amplitudes are P̂ = Re(X_P S*)/|S|, M̂ = Re(X_M S*)/|S| with X_P, X_M the column sums and
    S = X_P + X_M, so P̂ + M̂ = |S| and ρ̂ = Re((X_P − X_M) S*)/|S|² (steps 1-3 in one expression).
    """
    X = np.asarray(X)
    XP = X[..., PLUS_X_CELLS[0], :] + X[..., PLUS_X_CELLS[1], :]
    XM = X[..., MINUS_X_CELLS[0], :] + X[..., MINUS_X_CELLS[1], :]
    S = XP + XM
    D = XP - XM
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = (D.real * S.real + D.imag * S.imag) / (S.real**2 + S.imag**2)
    return optics.aoa_from_ratio(rho)


def ratio_variance(budget: LinkBudget) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free column ratio ρ and its first-order variance, each (n, 2, 2) [i, j]."""
    a = budget.cell_amplitude                                    # (n, i, c, j)
    v = budget.cell_iq_var[..., None]                            # (n, i, c, 1)
    M = a[:, :, MINUS_X_CELLS].sum(axis=2)
    P = a[:, :, PLUS_X_CELLS].sum(axis=2)
    var_M = v[:, :, MINUS_X_CELLS].sum(axis=2)
    var_P = v[:, :, PLUS_X_CELLS].sum(axis=2)
    total = P + M
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = (P - M) / total
        var = 4.0 * (M**2 * var_P + P**2 * var_M) / total**4
    return rho, var


def second_order(g, H, S) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Leading-order bias, skewness and nonlinearity η of f(x + δ), δ ~ N(0, S), from f's gradient and Hessian.

    Parameters
    ----------
    g : (..., d)
        ∇f at the noise-free input.
    H : (..., d, d)
        ∇²f there.
    S : (..., d, d)
        Noise covariance of the input.

    Returns
    -------
    bias, skewness, eta : (...) each
        ½ tr(HS); 3 gᵀSHSg / (gᵀSg)^{3/2}; √(tr((HS)²) / (gᵀSg)).
    """
    g = np.asarray(g, dtype=float)
    HS = np.asarray(H, dtype=float) @ np.asarray(S, dtype=float)
    Sg = np.einsum("...ab,...b->...a", S, g)
    var = np.einsum("...a,...a->...", g, Sg)
    with np.errstate(invalid="ignore", divide="ignore"):
        bias = 0.5 * np.trace(HS, axis1=-2, axis2=-1)
        skew = 3.0 * np.einsum("...a,...ab,...b->...", Sg, H, Sg) / var**1.5
        eta = np.sqrt(np.trace(HS @ HS, axis1=-2, axis2=-1) / var)
    return bias, skew, eta


def aoa_second_order(budget: LinkBudget, optics: QRXOptics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bias [rad], skewness and η of θ̂_ij from the columns (P, M) (module docstring), each (n, 2, 2).

    ρ = (P − M)/T, T = P + M: ∇ρ = (2M, −2P)/T², ∂²ρ/∂P² = −4M/T³, ∂²ρ/∂M² = 4P/T³, ∂²ρ/∂P∂M = 2(P − M)/T³;
    θ = θ(ρ): g = θ' ∇ρ, H = θ'' ∇ρ∇ρᵀ + θ' ∇²ρ with θ'' = κ θ'.
    """
    a = budget.cell_amplitude
    v = budget.cell_iq_var[..., None]
    M = a[:, :, MINUS_X_CELLS].sum(axis=2)
    P = a[:, :, PLUS_X_CELLS].sum(axis=2)
    T = P + M
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = (P - M) / T
        d1 = optics.daoa_dratio(rho)
        d2 = optics.curvature(rho) * d1
        grad_rho = np.stack([2 * M, -2 * P], axis=-1) / T[..., None] ** 2
        hess_rho = np.stack([np.stack([-4 * M, 2 * (P - M)], axis=-1),
                             np.stack([2 * (P - M), 4 * P], axis=-1)], axis=-2) / T[..., None, None] ** 3
        g = d1[..., None] * grad_rho
        H = d2[..., None, None] * grad_rho[..., :, None] * grad_rho[..., None, :] + d1[..., None, None] * hess_rho
    S = np.zeros(P.shape + (2, 2))
    S[..., 0, 0] = v[:, :, PLUS_X_CELLS].sum(axis=2)
    S[..., 1, 1] = v[:, :, MINUS_X_CELLS].sum(axis=2)
    return second_order(g, H, S)


def aoa_variance(budget: LinkBudget, optics: QRXOptics) -> np.ndarray:
    """First-order var θ_ij [rad²] through g_QRX⁻¹ (module docstring), shape (n, 2, 2)."""
    rho, var = ratio_variance(budget)
    return optics.daoa_dratio(rho) ** 2 * var


def aoa_link_conditions(link: LinkGeometry, params: VehicleVLCParams, budget: LinkBudget, optics: QRXOptics, links,
                        min_snr: float, min_distance: float, saturation_margin: float,
                        max_nonlinearity: float) -> list[tuple[np.ndarray, str]]:
    """(bad mask (n,), reason) pairs for the AoA links ``links`` [(i, j), ...], saturation and curvature included."""
    conds = link_reasons(link, params, budget, links, min_snr, min_distance)
    rho, var = ratio_variance(budget)
    _, _, eta = aoa_second_order(budget, optics)
    with np.errstate(invalid="ignore"):
        saturated = ~(np.abs(rho) + saturation_margin * np.sqrt(var) < 1.0)
        curved = ~saturated & ~(eta <= max_nonlinearity)
    fov_deg = np.degrees(optics.fov_incidence)
    for i, j in links:
        tag = f"TX{j + 1}->RX{i + 1}"
        seen = budget.visible[:, i, j]
        conds.append((seen & (np.abs(link.incidence[:, i, j]) > optics.fov_incidence),
                      f"{tag} outside the {optics.design} QRX's angular response (|incidence| > {fov_deg:.0f} deg)"))
        conds.append((seen & saturated[:, i, j],
                      f"{tag} QRX spot saturated (angle unobservable within {saturation_margin:g} sigma)"))
        conds.append((seen & curved[:, i, j],
                      f"{tag} QRX angle measurement too nonlinear for its noise (eta > {max_nonlinearity:g})"))
    return conds


def sample_angles(rng: np.random.Generator, budget: LinkBudget, steps, receivers, params: VehicleVLCParams,
                  optics: QRXOptics, n_draws: int, path: str, max_elements: int = DEFAULT_MAX_ELEMENTS) -> np.ndarray:
    """Draws of θ̂_ij for the QRXs ``receivers`` at the steps ``steps`` (index array), (len(steps), K, R, 2) [rad].

    Every cell of every receiver is one channel of :func:`.receiver.sample_tone_iq` (its own noise); the tones'
    phases follow the propagation delay (common to a QRX's cells).
    """
    steps = np.asarray(steps, dtype=int)
    rx = list(receivers)
    R = len(rx)
    amp = budget.cell_amplitude[steps][:, rx]                    # (m, R, 4, J)
    delay = budget.delay[steps][:, rx][:, :, None, :]            # (m, R, 1, J)
    phasor = tone_phasors(amp, delay, params).reshape(len(steps), R * 4, -1)
    dc = amp.sum(axis=-1).reshape(len(steps), R * 4)
    var = budget.cell_noise_var[steps][:, rx].reshape(len(steps), R * 4)
    X = sample_tone_iq(rng, phasor, dc, var, params, n_draws, path, max_elements)
    return aoa_from_iq(X.reshape(X.shape[:2] + (R, 4, X.shape[-1])), optics)


@dataclass(frozen=True)
class AoA2Procedure(QrxProcedure):
    """Dual-QRX AoA measurement (000 ref. [9]); G = [θ11, θ12, θ21, θ22] of 000 eq. (10).

    Attributes
    ----------
    saturation_margin : float
        Required distance of the noise-free ratio from ±1, in σ_ρ (default 6).
    max_nonlinearity : float
        Largest second-order nonlinearity η of every link's angle (default 0.1).
    min_snr, min_distance, optics, max_elements, block_elements, qrx
        As in :class:`.qrx_designs.QrxProcedure`.
    """

    saturation_margin: float = 6.0
    max_nonlinearity: float = 0.1
    name: str = field(default="aoa2", init=False)
    observation_names: tuple[str, ...] = field(default=AoA2.observation_names, init=False)
    angular: tuple[bool, ...] = field(default=AoA2.angular, init=False)

    non_negative: ClassVar[tuple[str, ...]] = (*QrxProcedure.non_negative, "saturation_margin", "max_nonlinearity")

    def truth(self, link: LinkGeometry) -> np.ndarray:
        """[θ11, θ12, θ21, θ22] = atan2(y1j, x1j − x_RXi) (000 eq. 10), (n, 4) [rad]."""
        return link.aoa.reshape(link.n_steps, 4)

    def variance(self, link: LinkGeometry, params: VehicleVLCParams) -> np.ndarray:
        """First-order var of [θ11, θ12, θ21, θ22] [rad²], (n, 4)."""
        return aoa_variance(self._budget(link, params), self._optics(params)).reshape(link.n_steps, 4)

    def _validity(self, link, params, budget) -> Validity:
        # one observation per link: θ_ij sits at index 2 i + j of G (paper order θ11, θ12, θ21, θ22)
        optics = self._optics(params)
        conds = [(bad, text, (2 * i + j,)) for i, j in ((0, 0), (0, 1), (1, 0), (1, 1))
                 for bad, text in aoa_link_conditions(link, params, budget, optics, ((i, j),), self.min_snr,
                                                      self.min_distance, self.saturation_margin,
                                                      self.max_nonlinearity)]
        return observation_validity(link.n_steps, 4, conds)

    def sample(self, link: LinkGeometry, params: VehicleVLCParams, rng: np.random.Generator, n_draws: int,
               path: str = "fast") -> np.ndarray:
        """Independent draws of [θ̂11, θ̂12, θ̂21, θ̂22], shape (n, n_draws, 4) [rad]; NaN at invalid links."""
        optics = self._optics(params)
        budget = link_budget(link, params, optics)
        n = link.n_steps
        out = np.empty((n, int(n_draws), 4))
        for b in step_blocks(n, 16 * int(n_draws), self.block_elements):
            theta = sample_angles(rng, budget, np.arange(b.start, b.stop), (0, 1), params, optics, n_draws, path,
                                  self.max_elements)
            out[b] = theta.reshape(theta.shape[:2] + (4,))
        bad = ~self._validity(link, params, budget).valid_obs
        out[np.broadcast_to(bad[:, None, :], out.shape)] = np.nan
        return out
