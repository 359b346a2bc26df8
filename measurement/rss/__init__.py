r"""RSS positioning and ranging bounds: SIMO VLP (001, Kökdoğan) and RSS ranging with shot noise (002, Amini et al.).

SIMO RSS positioning (001)
--------------------------
One LED at l_T facing down, a receiver at l_R with N photodiodes at l_R + a_n with unit normals n_{R,n}
(layouts in :mod:`measurement.layouts`). The RSS of PD n is the optical power [W] of 001 eq. (2.1),

    P_{R_n} = f_n(l_R) · 1{θ_n ≤ θ_FOV} + η_n,     η_n ~ N(0, σ_n²) independent,
    f_n(l_R) = c_n u_n(3)^m n_{R,n}ᵀ u_n / d_n^{m+3},  c_n = (m+1) P_T S_n / (2π),  u_n = l_T − l_R − a_n   (3.3, 3.10)

================================================  ==============================================================
001 result                                        function
================================================  ==============================================================
f_n (3.3) with the FOV indicator of (2.1)         :func:`simo_rss`; Jacobian (3.7)-(3.9): :func:`simo_rss_jacobian`
generic FIM (3.6)-(3.10), CRLB (3.4)              :func:`simo_fim`, :func:`simo_crlb` (3-D, or known height: 2-D)
known height, vertical PDs, closed form (3.17)    :func:`crlb_known_height_vertical`
uniform circular layout (3.26)-(3.32)             :func:`fim_uniform_circular`, :func:`crlb_uniform_circular`
Lemma 1 (3.33)-(3.35), D ≪ R                      :func:`crlb_circular_near_axis`
Lemma 2 (3.43)-(3.48), D ≫ R                      :func:`fim_circular_far_from_axis`,
                                                  :func:`crlb_circular_far_from_axis`
Corollary 1 (3.55), β = 0, D ≪ R                  :func:`crlb_vertical_circular_near_axis`
Corollary 2 (3.64), β = 0, D ≫ R                  :func:`crlb_vertical_circular_far_from_axis`
Proposition 1 (3.79)-(3.80), several circles      :func:`crlb_vertical_concentric_far_from_axis`,
                                                  :func:`crlb_vertical_concentric_radius_gradient`
FOV condition (4.1), tilt rules (4.2), (4.3)      :func:`fov_tilt_interval`, :func:`tilt_for_position`,
                                                  :func:`tilt_for_room`, :func:`room_max_horizontal_distance`
MLE (4.5) (``scipy.optimize.least_squares``)      :func:`simo_mle`
received-power-dependent noise (002 eq. 5)        :func:`simo_noise_variance`, :func:`simo_fim_signal_dependent`,
                                                  :func:`simo_crlb_signal_dependent`
================================================  ==============================================================

Known height means l_R(3) is *not estimated*: the 2-D FIM is the upper-left 2×2 block of the 3-D FIM (001 (3.12):
(3.6) for i, j ∈ {1, 2}), not the Schur complement (which would be the x-y part of the 3-D CRLB).

Typesetting problems found in 001 (checked numerically in ``tests/measurement/test_rss_closed_forms.py``):

* (3.44)-(3.46) are exactly the sums (3.26)-(3.31) with every d_n replaced by d = √(H² + D²) and u_n kept exact;
  the proof's (d_x − R cos ψ_n) should read −(d_x + R cos ψ_n) (the sign does not change the sums).
* Proposition 1 proof: (3.66) has d_n^{m+5} where (3.13) gives ‖l_{R_n} − l_T‖^{2m+10}, and (3.74)-(3.75),
  (3.78) have ½ Σ R_k² N_k² where Σ_i cos² ψ_{k,i} = N_k / 2 gives F = ½ Σ R_k² N_k (so ∂F/∂R_i = R_i N_i in
  3.80). The conclusion (CRLB decreasing in every R_k) is unchanged; the functions here use the corrected F.
* The Table 3.1 identities behind Lemma 1 / Cor. 1 / Cor. 2 / Prop. 1 need N ≥ 3 (N_k ≥ 3); those behind Lemma 2
  with β ≠ 0 (sums up to sixth order) need N ≥ 7. The functions check this.

Noise and units (SIMO). 001 takes σ² ≈ 1.8e-16 from its refs. [37, 38] for the optical-power observation of
(2.1). :func:`simo_noise_variance` instead uses 002 eq. (5): optical power P [W] → photocurrent I = R_p P [A]
→ σ_I² = σ_T² + 2 q B (I + R_p P_diff) [A²] → σ_P² = σ_I² / R_p² [W²]. Every SIMO function in this module takes
and returns RSS in **W** and σ² in **W²**. Because σ_n² then depends on l_R through f_n, the Gaussian FIM gains
½ tr(C⁻¹ ∂C/∂θ_i C⁻¹ ∂C/∂θ_j) = ½ Σ_n (∂σ_n²/∂θ_i)(∂σ_n²/∂θ_j) / σ_n⁴ with ∂σ_n²/∂θ = (2qB / R_p) ∂f_n/∂θ:
:func:`simo_fim_signal_dependent` with ``variance_derivative=True`` includes it, with ``False`` it evaluates (3.6)
with the state-dependent σ_n² but without that term. :func:`simo_fim` is always (3.6) with the σ_n² given.
Scale warning: 002 Table 1 is a 400 MHz receiver; with its noise and a 25 mm² PD in 001's room
(``AMINI_TABLE_1.with_(area_m2=25e-6)``) σ_n² ≈ 1.24e-12 W², 7000 × 001's 1.8e-16 W², and the known-height √CRLB
at (1, 1, 0.5) m (N = 12, R = 5 cm, β = 26.68°) is 1.06 m instead of 1.28 cm (RSN: < 0.1 % of σ_n² there).

Reproducing 001 Chapter 4 (σ² = 1.8043e-16 W², the midpoint of the thesis's range, for every PD):

* Fig. 4.1 (R = 0.15 m, N = 8): Lemma 1 and Corollary 1 are exact at D = 0, within 0.1 % / 0.9 % at D = 1.5 cm,
  and 5-30 × too small at D = 2-2.5 m; Lemma 2 (β = 20°) is within 3 % of the exact CRLB for all D ∈ [0, 2.5] m;
  Corollary 2 (3.64) is within 1 % for D ≥ 1.5 m and exactly ½ (H² / (H² + R²))^{m+5} = 0.489 of it at D = 0.
* Fig. 4.3: C < B < A at every D ∈ [0, 2.5] m, as the thesis says (e.g. 1.89 / 2.28 / 2.47 cm at D = 0.1 m).
* Fig. 4.5 (β*_D per point, 21 × 21 grid over |x|, |y| ≤ 2 − R): √CRLB_avg · √N is constant to < 1 % for
  N ≥ 4 (e.g. 4.98 cm at R = 5 cm), and every configuration with N ≥ 3, R ≥ 1 cm is below 3.5 cm (3.12 cm at
  N = 3, R = 1 cm). But the average is already below 2 cm at N = 8 for every R ≥ 1 cm (1.91 cm at R = 1 cm),
  whereas the thesis says 2 cm needs N ≥ 12 and R ≥ 2 cm; its averaging region, grid and state-dependent σ_n² are
  not given, so the difference is reported, not resolved.
* Fig. 4.6 (N = 12, R = 5 cm, 3-D): the MLE's total MSE matches trace(J⁻¹) within sampling error for β = 0°, 10°,
  26.68°; at β = 0 under the LED the height error alone exceeds its bound by 2.5 × (a second-order effect of the
  poorly resolved x, y), which the total hides.

RSS ranging (002)
-----------------
Receiver pointing up, LED pointing down, known vertical distance h, unknown distance d ≥ h. The observation is the
photocurrent x = P0(d) + P_diff + w [A] with P0 = R_p P_t (m+1) S h^{m+1} / (2π d^{m+3}) (002 eq. 4) and
w ~ N(0, σ0²(d)), σ0² = σ_T² + 2 q B (P0 + P_diff) (002 eq. 5; σ_T² = thermal + background + dark).
The FIM of a Gaussian with mean μ(d) and variance v(d) is F = μ'² / v + ½ (v' / v)²; with v' = 2 q B P0' this is
002 eq. (12), F = P0'² (σ0² + 2 (qB)²) / σ0⁴, so std ≥ σ0² / (|P0'| √(σ0² + 2 (qB)²)) (the square root of eq. 13
is misplaced; eq. 13 as printed is not the inverse square root of eq. 12). Three bounds:

* ``"rsn"`` — 002 eq. (12): RSN in the variance *and* the ½ (v'/v)² term (the exact CRLB of the 002 model);
* ``"rsn_variance_only"`` — σ0(d) / |P0'|: RSN in the variance, variance treated as known (no ½ (v'/v)² term);
* ``"constant"`` — σ_T / |P0'|: RSN ignored (the constant-noise bound of 002 ref. [20], "inaccurate formula").

Reproducing 002's claims under its own Table 1 (computed with :func:`range_crlb_std` on a 101 × 201 grid of
ℓ ∈ [1, 2] m, h ∈ [1, 3] m, d = √(ℓ² + h²); checked in ``tests/measurement/test_rss_ranging.py``). With Table 1,
2 (qB)² = 8.2e-21 A² against σ_T² = 1.36e-13 A², so the ½ (v'/v)² term changes the bound by < 4e-8 relative:
"rsn" and "rsn_variance_only" agree to 7 digits everywhere. The RSN variance 2qB P0 is small against σ_T²:

* m = 1, P_t = 1 W (002 Figs. 3, 5, 6): "rsn" / "constant" of √CRLB ∈ [1.000048, 1.000300] (mean 1.000122;
  largest at h = 1 m, ℓ = 1 m, where σ_SS² / σ_T² = 6.0e-4) — a 0.03 % effect, whereas 002 Fig. 3 and its text
  describe a "considerable difference". Ratio − 1 grows ∝ P_t: max 1.0030 at 10 W, 1.030 at 100 W, 1.265 at 1 kW.
* m = 50, P_t = 1 W (002 Fig. 2): ratio ∈ [1.0000000, 1.000208] over the same ranges (the largest at h = 3 m,
  ℓ = 1 m; at h = 1 m, ℓ ≥ 1 m the beam cos^50 φ leaves P0 < 1e-12 A); directly below the LED (ℓ = 0) it is
  1.030 at h = 1 m (σ_SS² / σ_T² = 0.061), 1.0076 at h = 2 m, 1.0034 at h = 3 m — Fig. 2's "effect mainly visible
  just below the LED" holds qualitatively, but it is a few per cent at most.

These are the values the formulas give with Table 1 as printed; no parameter was tuned towards the figures.

Modules
-------
:mod:`.checks` (shared parameter checks, DEFAULT_FOV), :mod:`.simo` (f_n, Jacobian, generic and signal-dependent
FIM / CRLB, :class:`SimoReceiver`), :mod:`.closed_forms` (3.11-3.32, Lemma 1/2, Corollary 1/2, Proposition 1),
:mod:`.tilt` (4.1-4.3), :mod:`.mle` (4.4-4.5), :mod:`.ranging` (002 eq. 12-14). Every public name is importable
from ``measurement.rss``.
"""

from __future__ import annotations

from .checks import DEFAULT_FOV, FOV_TOLERANCE
from .closed_forms import (
    crlb_circular_far_from_axis,
    crlb_circular_near_axis,
    crlb_known_height_vertical,
    crlb_uniform_circular,
    crlb_vertical_circular_far_from_axis,
    crlb_vertical_circular_near_axis,
    crlb_vertical_concentric_far_from_axis,
    crlb_vertical_concentric_radius_gradient,
    fim_circular_far_from_axis,
    fim_uniform_circular,
)
from .mle import SimoMLEResult, simo_mle
from .ranging import (
    RANGE_BOUNDS,
    RANGE_MAX_DISTANCE,
    range_crlb_std,
    range_fisher_information,
    range_mle,
    range_received_current,
    range_received_current_derivative,
)
from .simo import (
    SimoReceiver,
    simo_crlb,
    simo_crlb_signal_dependent,
    simo_fim,
    simo_fim_signal_dependent,
    simo_in_fov,
    simo_noise_variance,
    simo_rss,
    simo_rss_jacobian,
)
from .tilt import fov_tilt_interval, room_max_horizontal_distance, tilt_for_position, tilt_for_room

__all__ = [
    "DEFAULT_FOV", "FOV_TOLERANCE", "RANGE_BOUNDS", "RANGE_MAX_DISTANCE", "SimoMLEResult", "SimoReceiver",
    "crlb_circular_far_from_axis",
    "crlb_circular_near_axis", "crlb_known_height_vertical", "crlb_uniform_circular",
    "crlb_vertical_circular_far_from_axis", "crlb_vertical_circular_near_axis",
    "crlb_vertical_concentric_far_from_axis", "crlb_vertical_concentric_radius_gradient",
    "fim_circular_far_from_axis", "fim_uniform_circular", "fov_tilt_interval", "range_crlb_std",
    "range_fisher_information", "range_mle", "range_received_current", "range_received_current_derivative",
    "room_max_horizontal_distance", "simo_crlb", "simo_crlb_signal_dependent", "simo_fim",
    "simo_fim_signal_dependent", "simo_in_fov", "simo_mle", "simo_noise_variance", "simo_rss", "simo_rss_jacobian",
    "tilt_for_position", "tilt_for_room",
]
