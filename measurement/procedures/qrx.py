"""Quadrant-receiver (QRX) optics: per-cell channel gains and the angle map g_QRX of 000 eq. (9).

Model (an aperture QRX, the design of Cincotta, Armstrong & Neild, "Visible light positioning using an aperture
and a quadrant photodiode", 2017; the QRX of 000 ref. [9] works on the same principle)
---------------------------------------------------------------------------------------------------------------
A square aperture of side w sits at height h above a square quadrant photodiode of side ℓ ≥ w, centred on it.
The four cells are the quadrants of the detector (no dead gap). A far point source (000 A4: the tail lights are
point sources beyond 1 m) illuminates the aperture with a uniform, parallel beam, so the light spot on the
detector plane is a w × w square, the aperture's shadow, shifted along the direction of arrival by

    s = −h · tan(ψ_inc)   [m, along the ego +x axis],

where ψ_inc is the signed horizontal incidence angle of ``LinkGeometry.incidence`` (ψ_inc = π/2 − θ, positive for
a source on the +x side of the receiver normal, whose light lands towards −x). In the 2-D road plane of 000 (A4:
transmitters and receivers at one height, equal pitch) the vertical incidence is zero: the spot is centred
vertically, and the upper and lower cell of each column receive equal halves. The two vertical pairs are
therefore summed into a −x column M and a +x column P; the vertical ratio (upper − lower)/(upper + lower) would
measure the elevation, which A4 fixes at zero, and is not used.

The optical power on a cell is the irradiance on the detector plane (E cos ψ_inc, E the irradiance normal to the
ray) times the cell's overlap with the spot. At normal incidence the aperture passes E·w², so the per-cell gain is

    H_c = H(w²) · f_c(ψ_inc),     f_c = overlap area of cell c with the spot / w²,

with H(w²) the Lambertian LoS gain of :func:`measurement.channel.los_gain` for an area w² (it carries cos ψ_inc).
Cells are ordered ``CELL_NAMES`` = (upper −x, upper +x, lower −x, lower +x).

Horizontal overlaps (lengths, the vertical extent w/2 per cell is common):

    M(s) = |[−ℓ/2, 0] ∩ [s − w/2, s + w/2]|,   P(s) = |[0, ℓ/2] ∩ [s − w/2, s + w/2]|.

The angle map g_QRX (000 eq. 9) and its inverse
-----------------------------------------------
The QRX observes only relative gains (000 Sec. III-A-3), so the statistic is the column ratio

    ρ = (P − M) / (P + M) ∈ [−1, 1],

independent of the unknown H, of the TX power and of any common scale of the four cell amplitudes. For s ≥ 0:

* region A, 0 ≤ s ≤ s_A = min((ℓ − w)/2, w/2): the spot is wholly on the detector, M = w/2 − s, P = w/2 + s,
  so ρ = 2s/w — exactly linear in the spot shift;
* region B, s_A < s < w/2 (only when ℓ < 2w): part of the spot has left the detector on the +x side,
  M = w/2 − s, P = ℓ/2, so ρ = (ℓ/2 − w/2 + s)/(ℓ/2 + w/2 − s);
* saturation, s ≥ w/2: the spot lies entirely on the +x column, ρ = 1 whatever the angle — the angle is
  unobservable (the procedures flag such links invalid, with a margin for noise);
* cut-off, s ≥ (ℓ + w)/2: no light reaches the detector.

Negative s follows by symmetry (ρ is odd in s). Inverting region by region,

    s(ρ) = w ρ / 2                                              for |ρ| < ρ_A = 2 s_A / w,
    s(ρ) = sgn ρ · (|ρ| (ℓ + w) − (ℓ − w)) / (2 (1 + |ρ|))       for ρ_A ≤ |ρ| < 1,

continuous at |ρ| = ρ_A (both give (ℓ − w)/2), with ds/dρ = w/2 in A and ℓ/(1 + |ρ|)² in B. Then

    ψ_inc = −atan(s / h),   θ = π/2 − ψ_inc = π/2 + atan(s / h),   dθ/ds = h / (h² + s²).

This composite map cells → ρ → s → θ is g_QRX; :meth:`QRXOptics.ratio` (θ → ρ) is its inverse on the
observable range |ψ_inc| < ψ_sat = atan(w / (2h)).

Default geometry (:meth:`QRXOptics.for_params`)
-----------------------------------------------
000 Table I gives 50 mm² of active area for the four cells and a ±80° FOV "as in [9]". The default takes the
aperture equal to the detector (w = ℓ = √A = 7.07 mm, as in Cincotta et al.), so that the QRX collects the
Table I area at normal incidence and the summed-cell methods (PDoA, RToF) see 000's SNR, and sets the height so
that the QRX saturates exactly at the FOV edge: h = w / (2 tan 80°) = 0.623 mm. With w = ℓ region A is empty: the
map is monotone and smooth (linear to first order, ds/dρ = w at ρ = 0, i.e. dθ/dρ = w/h = 2 tan 80° = 11.3 rad
at normal incidence) up to saturation at ±80°, and the collected fraction f_M + f_P = 1 − |s|/w falls to ½ at
saturation (light beyond the detector edge is lost). A larger h/w is more sensitive (dθ/dρ = 2 tan ψ_sat at
normal incidence) but saturates earlier; ``saturation_deg`` and ``detector_ratio`` = ℓ/w choose the trade-off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import MeasurementError
from ..presets import VehicleVLCParams

CELL_NAMES = ("upper_minus_x", "upper_plus_x", "lower_minus_x", "lower_plus_x")
"""Order of the four QRX cells in every per-cell array (last axis)."""

MINUS_X_CELLS = (0, 2)
PLUS_X_CELLS = (1, 3)


def _overlap(lo_a, hi_a, lo_b, hi_b):
    """Length of the intersection of intervals [lo_a, hi_a] and [lo_b, hi_b] (elementwise, ≥ 0)."""
    return np.clip(np.minimum(hi_a, hi_b) - np.maximum(lo_a, lo_b), 0.0, None)


class ColumnSplit:
    """Mixin of a QRX whose light falls on two columns of cells (``column_fractions(incidence)`` → (minus, plus)),
    split equally between the upper and lower cell of each column: the vertical incidence is zero in the road
    plane (000 A4)."""

    def cell_fractions(self, incidence) -> np.ndarray:
        """f_c, fraction of the light on each cell, shape ``incidence.shape + (4,)``, order :data:`CELL_NAMES`."""
        minus, plus = self.column_fractions(incidence)
        return 0.5 * np.stack([minus, plus, minus, plus], axis=-1)

    def collected_fraction(self, incidence) -> np.ndarray:
        """Σ_c f_c, the fraction of the light that lands on the detector."""
        minus, plus = self.column_fractions(incidence)
        return minus + plus


@dataclass(frozen=True)
class QRXOptics(ColumnSplit):
    """Aperture quadrant receiver: square aperture of side w at height h above a ℓ × ℓ quadrant photodiode.

    Attributes
    ----------
    aperture_side : float [m]
        w, side of the square aperture (the spot size), > 0.
    detector_side : float [m]
        ℓ ≥ w, side of the whole four-cell detector (each cell ℓ/2 × ℓ/2).
    height : float [m]
        h > 0, aperture height above the detector plane.
    """

    aperture_side: float
    detector_side: float
    height: float

    def __post_init__(self) -> None:
        for name in ("aperture_side", "detector_side", "height"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise MeasurementError(f"{name} must be finite and > 0 [m], got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.detector_side < self.aperture_side:
            raise MeasurementError(f"detector_side must be >= aperture_side = {self.aperture_side!r} m "
                                   f"(the spot must fit on the detector), got {self.detector_side!r}")

    @classmethod
    def for_params(cls, params: VehicleVLCParams, saturation_deg: float | None = None,
                   detector_ratio: float = 1.0) -> QRXOptics:
        """The QRX of 000 Table I: aperture area = ``params.area_m2``, saturation at ``saturation_deg``.

        Parameters
        ----------
        params : VehicleVLCParams
            Supplies the collecting area A (w = √A) and, by default, the FOV as the saturation angle.
        saturation_deg : float, optional
            Incidence [deg] in (0, 90) at which the spot leaves the −x column (angle unobservable beyond);
            defaults to ``params.fov_deg`` (80° for Table I), so the QRX measures angles over its whole FOV.
        detector_ratio : float
            ℓ / w ≥ 1. 1 (default) keeps the Table I area for the cells too; 2 makes ρ exactly linear in s over
            the whole observable range, with a detector four times the aperture area.
        """
        sat = params.fov_deg if saturation_deg is None else float(saturation_deg)
        if not 0.0 < sat < 90.0:
            raise MeasurementError(f"saturation_deg must lie in (0, 90) degrees, got {sat!r}")
        if not (math.isfinite(detector_ratio) and detector_ratio >= 1.0):
            raise MeasurementError(f"detector_ratio must be finite and >= 1, got {detector_ratio!r}")
        w = math.sqrt(params.area_m2)
        return cls(aperture_side=w, detector_side=detector_ratio * w, height=w / (2.0 * math.tan(math.radians(sat))))

    # ----------------------------------------------------------------------------------------- forward optics
    @property
    def aperture_area(self) -> float:
        """w² [m²], the area entering the LoS gain at normal incidence."""
        return self.aperture_side**2

    @property
    def saturation_incidence(self) -> float:
        """ψ_sat = atan(w / 2h) [rad]: beyond it the spot is wholly on one column (ρ = ±1)."""
        return math.atan(0.5 * self.aperture_side / self.height)

    @property
    def fov_incidence(self) -> float:
        """Angular FOV [rad]: the angle is observable for |ψ_inc| < ψ_sat (:attr:`saturation_incidence`)."""
        return self.saturation_incidence

    @property
    def design(self) -> str:
        """Name of the design (:mod:`.qrx_designs`)."""
        return "aperture"

    @property
    def linear_incidence(self) -> float:
        """Edge of region A (ρ exactly linear in s) [rad]; 0 when ℓ = w (no strictly linear range)."""
        return math.atan(self._s_a / self.height)

    @property
    def cutoff_incidence(self) -> float:
        """Incidence [rad] beyond which no light reaches the detector."""
        return math.atan(0.5 * (self.detector_side + self.aperture_side) / self.height)

    @property
    def _s_a(self) -> float:
        return min(0.5 * (self.detector_side - self.aperture_side), 0.5 * self.aperture_side)

    @property
    def _rho_a(self) -> float:
        return 2.0 * self._s_a / self.aperture_side

    def spot_shift(self, incidence) -> np.ndarray:
        """s = −h tan ψ_inc [m] along +x, for ``incidence`` [rad] with |ψ_inc| < π/2 (any shape)."""
        incidence = np.asarray(incidence, dtype=float)
        return -self.height * np.tan(incidence)

    def column_fractions(self, incidence) -> tuple[np.ndarray, np.ndarray]:
        """(f_M, f_P): fraction of the aperture's light on the −x and +x columns, each of shape ``incidence``."""
        s = self.spot_shift(incidence)
        w, half_l = self.aperture_side, 0.5 * self.detector_side
        minus = _overlap(-half_l, 0.0, s - 0.5 * w, s + 0.5 * w) / w
        plus = _overlap(0.0, half_l, s - 0.5 * w, s + 0.5 * w) / w
        return minus, plus

    def ratio(self, incidence) -> np.ndarray:
        """Noise-free column ratio ρ = (P − M)/(P + M) at ``incidence`` [rad] (g_QRX⁻¹ composed with the optics).

        NaN where no light reaches the detector.
        """
        minus, plus = self.column_fractions(incidence)
        total = minus + plus
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(total > 0, (plus - minus) / np.where(total > 0, total, 1.0), np.nan)

    # ----------------------------------------------------------------------------------------- inverse map
    def shift_from_ratio(self, rho) -> np.ndarray:
        """Spot shift s(ρ) [m], the analytic inverse of the ratio (NaN for |ρ| ≥ 1 or non-finite ρ)."""
        rho = np.asarray(rho, dtype=float)
        a = np.abs(rho)
        w, ell = self.aperture_side, self.detector_side
        with np.errstate(invalid="ignore"):
            region_b = np.sign(rho) * (a * (ell + w) - (ell - w)) / (2.0 * (1.0 + a))
            s = np.where(a < self._rho_a, 0.5 * w * rho, region_b)
            return np.where(a < 1.0, s, np.nan)

    def dshift_dratio(self, rho) -> np.ndarray:
        """ds/dρ [m]: w/2 in region A, ℓ/(1 + |ρ|)² in region B (NaN for |ρ| ≥ 1)."""
        rho = np.asarray(rho, dtype=float)
        a = np.abs(rho)
        with np.errstate(invalid="ignore"):
            d = np.where(a < self._rho_a, 0.5 * self.aperture_side, self.detector_side / (1.0 + a) ** 2)
            return np.where(a < 1.0, d, np.nan)

    def incidence_from_ratio(self, rho) -> np.ndarray:
        """ψ_inc = −atan(s(ρ)/h) [rad]."""
        return -np.arctan(self.shift_from_ratio(rho) / self.height)

    def aoa_from_ratio(self, rho) -> np.ndarray:
        """θ = π/2 + atan(s(ρ)/h) [rad], the AoA from the ego +x axis (000 eq. 9); NaN where |ρ| ≥ 1."""
        return 0.5 * np.pi + np.arctan(self.shift_from_ratio(rho) / self.height)

    def daoa_dratio(self, rho) -> np.ndarray:
        """dθ/dρ = h/(h² + s²) · ds/dρ [rad], for the linearised AoA variance."""
        s = self.shift_from_ratio(rho)
        return self.height / (self.height**2 + s**2) * self.dshift_dratio(rho)

    def curvature(self, rho) -> np.ndarray:
        """κ = (d²θ/dρ²)/(dθ/dρ) [1/unit ρ], the relative curvature of θ(ρ) (NaN for |ρ| ≥ 1).

        With g(s) = h/(h² + s²): κ = −2 s s'/(h² + s²) + s''/s', s'' = 0 in region A and
        s''/s' = −2 sgn(ρ)/(1 + |ρ|) in region B. At ρ = 0 with ℓ = w, s(ρ) has a kink in its curvature; the
        one-sided value (|κ| = 2) is returned: right for the size of the nonlinearity, while the bias and skewness
        that a kink at the operating point produces vanish by symmetry. Away from the kink a measurement's error
        is near-Gaussian, with skewness ≈ 3 κ σ_ρ and bias ≈ ½ κ σ_ρ σ_θ, while |κ| σ_ρ ≪ 1.
        """
        rho = np.asarray(rho, dtype=float)
        a = np.abs(rho)
        s = self.shift_from_ratio(rho)
        ds = self.dshift_dratio(rho)
        sign = np.where(rho < 0, -1.0, 1.0)
        with np.errstate(invalid="ignore"):
            ratio_term = np.where(a < self._rho_a, 0.0, -2.0 * sign / (1.0 + a))
            return -2.0 * s * ds / (self.height**2 + s**2) + ratio_term

    @staticmethod
    def ratio_from_cells(amplitudes) -> np.ndarray:
        """ρ = (P − M)/(P + M) from per-cell amplitudes (..., 4) in CELL_NAMES order; NaN where P + M ≤ 0."""
        amplitudes = np.asarray(amplitudes, dtype=float)
        minus = amplitudes[..., 0] + amplitudes[..., 2]
        plus = amplitudes[..., 1] + amplitudes[..., 3]
        total = plus + minus
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(total > 0, (plus - minus) / np.where(total > 0, total, 1.0), np.nan)

    def g_qrx(self, amplitudes) -> np.ndarray:
        """000 eq. (9): θ̂ = g_QRX(Ĥ) [rad] from the per-cell amplitudes or gains (..., 4); NaN if saturated."""
        return self.aoa_from_ratio(self.ratio_from_cells(amplitudes))
