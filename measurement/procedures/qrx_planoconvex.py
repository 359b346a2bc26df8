"""The plano-convex lens QRX of 000 ref. [9]: its ray-traced angular response as a QRX design (default of AoA).

000 Sec. IV: "QRXs in [9] are used". The authors' public simulator uses, in every study, a quadrant photodiode
behind an uncoated N-BK7 plano-convex lens (9.0 mm diameter, 90.0 mm focal length), with a 6.3 mm aperture stop on
its flat back surface and the detector 1.9 mm behind the stop; its angular response is ray-traced with Fresnel
losses. :mod:`.qrx_raytrace` traces that system exactly (Snell refraction at both surfaces, unpolarised Fresnel
transmission, N-BK7 from its Sellmeier equation at 625 nm); ``tools/make_qrx_table.py`` writes the response table
``measurement/data/qrx_planoconvex.csv`` (1° steps over ±80°, the Table I FOV), which this module reads.

Table and model
---------------
For each incidence ψ (signed as in :mod:`.qrx`: ψ > 0 for a source on the +x side, whose light lands towards −x)
the table gives the column fractions f_M(ψ), f_P(ψ): the power on the −x and +x columns as a beam cross-section
area, divided by A₀ cos ψ, where A₀ is the whole detector's at normal incidence. Per-cell gains follow the
convention of :mod:`.qrx`: H_c = H(A) · f_c(ψ) with H(A) the LoS gain of the collecting area A (it carries cos ψ),
each column split equally between its upper and lower cells (zero elevation, 000 A4). A uniform scaling of the whole
lens system leaves ψ ↦ f_c(ψ) unchanged, so the design is used at 000 Table I's 50 mm² collecting area by default
(``area_m2``; the lens itself collects A₀ = 29.4 mm² through its 6.3 mm stop, with Fresnel losses): PDoA and RToF
(the summed aperture QRX) and AoA then see the same SNR at normal incidence, as 000 Sec. IV requires.

* column ratio ρ(ψ) = (f_P − f_M)/(f_P + f_M): a C² cubic spline S(ψ) through the table nodes of the FOV;
* FOV: the largest ψ_F such that the table is strictly monotone with |ρ| < 1 on [−ψ_F, ψ_F] (the spot has not
  wholly left a column); beyond it the angle is unobservable and an AoA observation is invalid with that reason;
* total fraction f_M + f_P: a cubic spline over the whole table (smooth: the detector is unbounded);
* angle estimate (000 eq. 9): θ̂ = π/2 − S⁻¹(ρ̂), inverted by linear interpolation of S on a dense grid plus one
  Newton step on S (error ≲ 1e-12 rad); NaN outside S's range (saturated);
* delta method: dθ/dρ = −1/S'(ψ), κ = θ''/θ' = −S''(ψ)/S'(ψ)².

Measured (``python -c "from measurement.procedures.qrx_planoconvex import PlanoConvexQRX as Q; ..."``, see
docs/SECTION_IV.md): ψ_F = 52°; dθ/dρ = 1.27 rad at normal incidence, 0.95 rad at 30°, 0.60 rad at 50°
(the aperture QRX:
11.3 rad at normal incidence).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from importlib import resources

import numpy as np

from ..errors import MeasurementError
from ..presets import VehicleVLCParams
from ..spline import CubicSpline
from .qrx import ColumnSplit, QRXOptics
from .qrx_raytrace import PlanoConvexLens, trace_columns

TABLE_RESOURCE = ("measurement", "data/qrx_planoconvex.csv")
"""(package, path) of the shipped response table."""

TABLE_STEP_DEG = 1.0
TABLE_MAX_DEG = 80.0
TABLE_N_GRID = 1000


def response_table(lens: PlanoConvexLens | None = None, step_deg: float = TABLE_STEP_DEG,
                   max_deg: float = TABLE_MAX_DEG, n_grid: int = TABLE_N_GRID):
    """Ray-trace the response table: (ψ [deg] (m,), f_M (m,), f_P (m,), A₀ [mm²]).

    ψ runs over [−max_deg, max_deg] in ``step_deg`` steps; only ψ ≥ 0 is traced, the rest follows from the
    mirror symmetry of the lens (f_M(−ψ) = f_P(ψ)).
    """
    lens = PlanoConvexLens() if lens is None else lens
    k = int(round(max_deg / step_deg))
    if k < 2 or not math.isclose(k * step_deg, max_deg) or max_deg >= 90.0:
        raise MeasurementError(f"max_deg must be a multiple >= 2 of step_deg below 90, got {max_deg!r}, {step_deg!r}")
    pos = np.arange(k + 1) * step_deg
    minus, plus = trace_columns(lens, np.radians(pos), n_grid)
    a0 = minus[0] + plus[0]
    scale = a0 * np.cos(np.radians(pos))
    fm, fp = minus / scale, plus / scale
    fm[0] = fp[0] = 0.5 * (fm[0] + fp[0])                         # exact symmetry at normal incidence
    psi = np.concatenate([-pos[:0:-1], pos])
    return psi, np.concatenate([fp[:0:-1], fm]), np.concatenate([fm[:0:-1], fp]), float(a0)


def format_table(psi_deg, f_minus, f_plus, a0_mm2: float, lens: PlanoConvexLens, n_grid: int) -> str:
    """The CSV text of a response table (header comments name the lens and the trace)."""
    lines = [
        "# Ray-traced angular response of the plano-convex lens QRX of 000 ref. [9] (tools/make_qrx_table.py)",
        f"# lens: N-BK7 plano-convex, diameter {lens.diameter_mm} mm, f {lens.focal_length_mm} mm (d line), "
        f"R {lens.radius_mm:.6f} mm, centre thickness {lens.center_thickness_mm} mm",
        f"# stop {lens.stop_diameter_mm} mm on the flat surface; detector {lens.detector_distance_mm} mm behind it; "
        f"n(N-BK7, {lens.wavelength_nm} nm) = {lens.index:.6f} (Sellmeier); Fresnel losses, unpolarised",
        f"# fractions = column power / (A0 cos psi), A0 = {a0_mm2:.9f} mm^2; n_grid = {n_grid}",
        "incidence_deg,fraction_minus_x,fraction_plus_x",
    ]
    lines += [f"{p:.1f},{m:.12e},{q:.12e}" for p, m, q in zip(psi_deg, f_minus, f_plus)]
    return "\n".join(lines) + "\n"


@functools.lru_cache(maxsize=1)
def load_table() -> tuple[tuple, tuple, tuple]:
    """(ψ [deg], f_M, f_P) of the shipped table, as tuples."""
    package, path = TABLE_RESOURCE
    text = resources.files(package).joinpath(path).read_text()
    rows = [line for line in text.splitlines() if line and not line.startswith("#")][1:]
    data = np.array([[float(x) for x in row.split(",")] for row in rows])
    return tuple(data[:, 0]), tuple(data[:, 1]), tuple(data[:, 2])


@dataclass(frozen=True)
class PlanoConvexQRX(ColumnSplit):
    """Quadrant receiver behind the plano-convex lens of 000 ref. [9], from its ray-traced response table.

    Same interface as :class:`.qrx.QRXOptics` (per-cell fractions, ratio ↔ angle maps, slope and curvature).

    Attributes
    ----------
    aperture_area : float [m²]
        Collecting area A entering the LoS gain at normal incidence (:meth:`for_params`: 000 Table I's).
    incidence_deg, fraction_minus, fraction_plus : tuple of float
        The response table (ψ [deg] increasing, symmetric about 0; f_M, f_P).
    """

    aperture_area: float
    incidence_deg: tuple = field(repr=False)
    fraction_minus: tuple = field(repr=False)
    fraction_plus: tuple = field(repr=False)
    design: str = field(default="planoconvex", init=False)

    def __post_init__(self) -> None:
        a = self.aperture_area
        if not (isinstance(a, (int, float)) and math.isfinite(a) and a > 0):
            raise MeasurementError(f"aperture_area must be finite and > 0 [m^2], got {a!r}")
        psi = np.asarray(self.incidence_deg, dtype=float)
        if psi.ndim != 1 or psi.size < 5 or not np.all(np.diff(psi) > 0) or psi[0] != -psi[-1]:
            raise MeasurementError("incidence_deg must be increasing, symmetric about 0, with >= 5 entries")
        for name in ("fraction_minus", "fraction_plus"):
            f = np.asarray(getattr(self, name), dtype=float)
            if f.shape != psi.shape or not np.all(np.isfinite(f) & (f >= 0)):
                raise MeasurementError(f"{name} must hold {psi.size} finite values >= 0")
        object.__setattr__(self, "aperture_area", float(a))
        if not self._fov_nodes.size >= 5:
            raise MeasurementError("the response table is monotone on fewer than 5 nodes: no usable FOV")

    @classmethod
    def for_params(cls, params: VehicleVLCParams, area_m2: float | None = None) -> PlanoConvexQRX:
        """The [9] lens QRX at 000 Table I's collecting area (``params.area_m2``) or at ``area_m2`` [m²]."""
        psi, fm, fp = load_table()
        return cls(aperture_area=params.area_m2 if area_m2 is None else area_m2, incidence_deg=psi,
                   fraction_minus=fm, fraction_plus=fp)

    # ------------------------------------------------------------------------------------------ table fits
    @functools.cached_property
    def _table(self):
        psi = np.radians(np.asarray(self.incidence_deg, dtype=float))
        fm = np.asarray(self.fraction_minus, dtype=float)
        fp = np.asarray(self.fraction_plus, dtype=float)
        total = fm + fp
        with np.errstate(invalid="ignore", divide="ignore"):
            rho = np.where(total > 0, (fp - fm) / np.where(total > 0, total, 1.0), np.nan)
        return psi, rho, total

    @functools.cached_property
    def _fov_nodes(self) -> np.ndarray:
        psi, rho, _ = self._table
        mid = psi.size // 2
        ok = np.isfinite(rho) & (np.abs(rho) < 1.0)
        last = mid
        while last + 1 < psi.size and ok[last + 1] and ok[2 * mid - last - 1] and rho[last + 1] < rho[last] \
                and rho[2 * mid - last - 1] > rho[2 * mid - last]:
            last += 1
        return np.arange(2 * mid - last, last + 1)

    @functools.cached_property
    def _spline(self) -> CubicSpline:
        psi, rho, _ = self._table
        idx = self._fov_nodes
        s = CubicSpline(psi[idx], rho[idx])
        dense = np.linspace(psi[idx[0]], psi[idx[-1]], 20 * idx.size + 1)
        if not np.all(s(dense, 1) < 0):
            raise MeasurementError("the spline of the response table is not monotone over the FOV")
        return s

    @functools.cached_property
    def _total_spline(self) -> CubicSpline:
        psi, _, total = self._table
        return CubicSpline(psi, total)

    @functools.cached_property
    def _dense(self):
        s = self._spline
        psi = np.linspace(-self.fov_incidence, self.fov_incidence, 8001)
        return psi[::-1], s(psi)[::-1]                                 # ρ increasing

    @property
    def fov_incidence(self) -> float:
        """ψ_F [rad]: the response is defined and strictly monotone (|ρ| < 1) on [−ψ_F, ψ_F]."""
        psi, _, _ = self._table
        return float(psi[self._fov_nodes[-1]])

    @property
    def saturation_incidence(self) -> float:
        """Alias of :attr:`fov_incidence` (the spot leaves a column just beyond it)."""
        return self.fov_incidence

    # ------------------------------------------------------------------------------------------ forward optics
    def column_fractions(self, incidence) -> tuple[np.ndarray, np.ndarray]:
        """(f_M, f_P) at ``incidence`` [rad]; 0 beyond the traced range (|ψ| > 80°, outside Table I's FOV)."""
        inc = np.asarray(incidence, dtype=float)
        psi, rho_table, _ = self._table
        inside = np.abs(inc) <= psi[-1]
        x = np.where(inside, inc, 0.0)
        total = np.where(inside, self._total_spline(x), 0.0)
        rho = np.where(np.abs(x) <= self.fov_incidence, self._spline(np.clip(x, -self.fov_incidence,
                                                                             self.fov_incidence)),
                       np.interp(x, psi, rho_table))
        return 0.5 * total * (1.0 - rho), 0.5 * total * (1.0 + rho)

    def ratio(self, incidence) -> np.ndarray:
        """Noise-free ρ(ψ) (the spline within the FOV, the table beyond); NaN beyond the traced range."""
        inc = np.asarray(incidence, dtype=float)
        minus, plus = self.column_fractions(inc)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(np.abs(inc) <= self._table[0][-1], (plus - minus) / (plus + minus), np.nan)

    # ------------------------------------------------------------------------------------------ inverse map
    def incidence_from_ratio(self, rho) -> np.ndarray:
        """ψ = S⁻¹(ρ) [rad]; NaN outside S's range over the FOV (saturated) or for non-finite ρ."""
        rho = np.asarray(rho, dtype=float)
        psi_d, rho_d = self._dense
        with np.errstate(invalid="ignore"):
            inside = (rho > rho_d[0]) & (rho < rho_d[-1])
        r = np.where(inside, rho, 0.0)
        psi0 = np.interp(r, rho_d, psi_d)
        s = self._spline
        psi1 = psi0 - (s(psi0) - r) / s(psi0, 1)
        return np.where(inside, psi1, np.nan)

    def aoa_from_ratio(self, rho) -> np.ndarray:
        """θ = π/2 − ψ(ρ) [rad] (000 eq. 9); NaN where the ratio is outside the FOV's range."""
        return 0.5 * np.pi - self.incidence_from_ratio(rho)

    def daoa_dratio(self, rho) -> np.ndarray:
        """dθ/dρ = −1/S'(ψ(ρ)) [rad] (delta method)."""
        psi = self.incidence_from_ratio(rho)
        with np.errstate(invalid="ignore"):
            return -1.0 / self._spline(np.nan_to_num(psi), 1) + 0.0 * psi

    def curvature(self, rho) -> np.ndarray:
        """κ = θ''/θ' = −S''/S'² [1/unit ρ]."""
        psi = self.incidence_from_ratio(rho)
        x = np.nan_to_num(psi)
        with np.errstate(invalid="ignore"):
            return -self._spline(x, 2) / self._spline(x, 1) ** 2 + 0.0 * psi

    ratio_from_cells = staticmethod(QRXOptics.ratio_from_cells)

    def g_qrx(self, amplitudes) -> np.ndarray:
        """000 eq. (9): θ̂ = g_QRX(Ĥ) [rad] from per-cell amplitudes (..., 4); NaN if saturated."""
        return self.aoa_from_ratio(self.ratio_from_cells(amplitudes))
