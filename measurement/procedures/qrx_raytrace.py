"""Exact ray trace of a plano-convex lens quadrant receiver (the QRX of 000 ref. [9]), in numpy.

Optical system (z along the lens axis, +z towards the sources; lengths in mm here, as optical catalogues give them)
-------------------------------------------------------------------------------------------------------------------
* front surface: a sphere of radius R, convex towards the sources, vertex at z = 0 (centre at z = −R), clear
  semi-diameter D/2;
* glass: N-BK7 of index n(λ) from its Sellmeier equation (:func:`nbk7_index`), centre thickness t_c;
* back surface: flat, at z = −t_c; the aperture stop (diameter d_stop) lies on it;
* detector: a quadrant photodiode in the plane z = −t_c − d_det, its cells split by the x = 0 and y = 0 lines,
  unbounded (its size does not limit the light collected, as in the authors' simulator).

A far point source (000 A4) sends a collimated beam of direction d = (−sin ψ, 0, −cos ψ): ψ > 0 for a source on
the +x side, whose light lands towards −x (the sign convention of :mod:`.qrx`). Rays are laid on a square grid
(u, v) in the plane normal to d, each carrying the power of its cell of the beam cross-section, and traced exactly:

1. intersection with the sphere (the nearer root), kept if it falls within the clear semi-diameter;
2. Snell refraction in vector form, t = η d + (η cos θ_i − √(1 − η²(1 − cos² θ_i))) N with η = n₁/n₂ and N the
   unit normal facing the incoming ray; power transmission T = 1 − (R_s + R_p)/2 of the Fresnel equations for
   unpolarised light (an uncoated lens), with R_s = ((n₁ cos θ_i − n₂ cos θ_t)/(n₁ cos θ_i + n₂ cos θ_t))²,
   R_p = ((n₁ cos θ_t − n₂ cos θ_i)/(n₁ cos θ_t + n₂ cos θ_i))²;
3. propagation to the back surface, kept if it passes the stop (and the lens edge), refraction and Fresnel
   transmission at the flat glass–air surface (total internal reflection removes the ray);
4. propagation to the detector: the ray lands on the −x or +x column.

Anti-aliasing: along each grid row the stop boundary and the column boundary are located to sub-cell accuracy by
linear interpolation of the boundary functions between neighbouring rays, so that each ray's weight is the fraction
of its cell inside the stop and on its column (an O(h²) instead of O(h) error for a discontinuous integrand).
The y (v) direction is symmetric (the source lies in the x-z plane, 000 A4), so only v > 0 is traced.

Output: the power on each column as a beam cross-section area [mm²] (power = irradiance normal to the beam × area).

Paraxial checks (tests): a paraxial ray focuses at the back focal distance f − t_c/n of the lensmaker's focal
length f = R/(n − 1) of a plano-convex lens; the stop is on the flat back surface and d_det ≪ f, so for small ψ the
spot centroid on the detector moves by ≈ −d_det tan ψ (the chief ray through the stop centre leaves the flat
surface at ψ, refracted twice through a nearly parallel plate).

Cross-check (optional extra ``optics``, tests/measurement/procedures/test_qrx_rayoptics.py): the same lens in a
rayoptics sequential model, with N-BK7 from its SCHOTT catalogue, gives the landing points of :func:`trace_rays`,
the centroid of :func:`trace_centroid_x` (ψ = 0°-50°) and the paraxial focal lengths to ≤ 6e-14 mm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import MeasurementError

NBK7_SELLMEIER_B = (1.03961212, 0.231792344, 1.01046945)
NBK7_SELLMEIER_C_UM2 = (0.00600069867, 0.0200179144, 103.560653)
"""SCHOTT N-BK7 Sellmeier coefficients: n² − 1 = Σ B_k λ² / (λ² − C_k), λ in µm."""

LED_WAVELENGTH_NM = 625.0
"""Design wavelength: the dominant wavelength of the red AlInGaP LEDs of automotive tail lights (000 Sec. IV: the
transmitters are tail lights; SAE/ECE red is 615-650 nm, and 625 nm is the usual dominant wavelength of such LEDs).
n_BK7 varies by only 1.3e-3 over 615-650 nm."""


def nbk7_index(wavelength_nm: float) -> float:
    """Refractive index of SCHOTT N-BK7 at ``wavelength_nm`` [nm] in (300, 2500), from its Sellmeier equation."""
    lam = float(wavelength_nm)
    if not (math.isfinite(lam) and 300.0 < lam < 2500.0):
        raise MeasurementError(f"wavelength_nm must lie in (300, 2500) nm (the N-BK7 Sellmeier range), got {lam!r}")
    l2 = (lam * 1e-3) ** 2
    return math.sqrt(1.0 + sum(b * l2 / (l2 - c) for b, c in zip(NBK7_SELLMEIER_B, NBK7_SELLMEIER_C_UM2)))


@dataclass(frozen=True)
class PlanoConvexLens:
    """The plano-convex lens QRX of 000 ref. [9] as its authors simulate it (lengths in mm).

    Attributes
    ----------
    diameter_mm : float
        Lens diameter (clear aperture), 9.0 mm.
    focal_length_mm : float
        Nominal effective focal length at the catalogue design wavelength (587.6 nm, the d line), 90.0 mm; the
        front radius follows from the lensmaker's equation R = f (n_d − 1).
    center_thickness_mm : float
        t_c = 2.0 mm (a catalogue value for a 9 mm, f = 90 mm N-BK7 plano-convex lens; the response does not depend
        on it to first order because the stop is on the back surface).
    stop_diameter_mm : float
        Aperture stop on the flat back surface, 6.3 mm.
    detector_distance_mm : float
        Stop (back surface) to the detector plane, 1.9 mm.
    wavelength_nm : float
        Wavelength of the index used for the trace (default :data:`LED_WAVELENGTH_NM`).
    """

    diameter_mm: float = 9.0
    focal_length_mm: float = 90.0
    center_thickness_mm: float = 2.0
    stop_diameter_mm: float = 6.3
    detector_distance_mm: float = 1.9
    wavelength_nm: float = LED_WAVELENGTH_NM

    def __post_init__(self) -> None:
        for name in ("diameter_mm", "focal_length_mm", "center_thickness_mm", "stop_diameter_mm",
                     "detector_distance_mm", "wavelength_nm"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise MeasurementError(f"{name} must be finite and > 0, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.stop_diameter_mm > self.diameter_mm:
            raise MeasurementError(f"stop_diameter_mm must be <= diameter_mm = {self.diameter_mm!r}, got "
                                   f"{self.stop_diameter_mm!r}")
        if self.radius_mm <= 0.5 * self.diameter_mm:
            raise MeasurementError(f"focal_length_mm = {self.focal_length_mm!r} gives a front radius "
                                   f"{self.radius_mm:.3g} mm <= the lens semi-diameter: not a lens")

    @property
    def index(self) -> float:
        """n of N-BK7 at the trace wavelength."""
        return nbk7_index(self.wavelength_nm)

    @property
    def radius_mm(self) -> float:
        """Front radius R = f (n_d − 1) from the nominal focal length at the d line (587.6 nm)."""
        return self.focal_length_mm * (nbk7_index(587.6) - 1.0)

    @property
    def focal_length_at_wavelength_mm(self) -> float:
        """Lensmaker's effective focal length at the trace wavelength, f = R / (n − 1) (plano-convex)."""
        return self.radius_mm / (self.index - 1.0)


def _refract(d, normal, eta):
    """Refracted unit directions and cosines (cos_i, cos_t); ``normal`` faces the incoming ray. NaN at TIR."""
    cos_i = -np.einsum("...k,...k->...", d, normal)
    k = 1.0 - eta**2 * (1.0 - cos_i**2)
    with np.errstate(invalid="ignore"):
        cos_t = np.sqrt(k)
    t = eta * d + (eta * cos_i - cos_t)[..., None] * normal
    return t, cos_i, cos_t


def fresnel_transmission(n1: float, n2: float, cos_i, cos_t) -> np.ndarray:
    """Power transmission 1 − (R_s + R_p)/2 for unpolarised light (module docstring); 0 where cos_t is NaN (TIR)."""
    cos_i = np.asarray(cos_i, dtype=float)
    cos_t = np.asarray(cos_t, dtype=float)
    rs = ((n1 * cos_i - n2 * cos_t) / (n1 * cos_i + n2 * cos_t)) ** 2
    rp = ((n1 * cos_t - n2 * cos_i) / (n1 * cos_t + n2 * cos_i)) ** 2
    return np.where(np.isfinite(cos_t), 1.0 - 0.5 * (rs + rp), 0.0)


def _inside_fraction(g):
    """Fraction of each cell between neighbouring samples of g (…, N+1) where g > 0, g linear in the cell;
    returned as the interval [a, b] ⊂ [0, 1] (empty: a = b)."""
    gl, gr = g[..., :-1], g[..., 1:]
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.clip(gl / (gl - gr), 0.0, 1.0)
    both = (gl > 0) & (gr > 0)
    left = (gl > 0) & ~(gr > 0)
    right = ~(gl > 0) & (gr > 0)
    a = np.where(both | left, 0.0, np.where(right, t, 0.0))
    b = np.where(both, 1.0, np.where(left, t, np.where(right, 1.0, 0.0)))
    return a, b


def trace_columns(lens: PlanoConvexLens, incidence, n_grid: int = 1200) -> tuple[np.ndarray, np.ndarray]:
    """Power on the −x and +x detector columns for collimated light at ``incidence`` [rad], as beam areas [mm²].

    Parameters
    ----------
    lens : PlanoConvexLens
    incidence : array_like [rad]
        ψ, |ψ| < π/2 (any shape).
    n_grid : int
        Rays per lens diameter along u (and per semi-diameter along v); the error in the column ratio falls as
        n_grid⁻² along u and ≈ n_grid⁻¹·⁵ along v (1200: ≲ 1e-5).

    Returns
    -------
    minus, plus : arrays of the shape of ``incidence`` [mm²]
    """
    psi = np.atleast_1d(np.asarray(incidence, dtype=float))
    if not np.all(np.abs(psi) < 0.5 * np.pi):
        raise MeasurementError("incidence must lie in (-pi/2, pi/2) rad")
    n_grid = int(n_grid)
    if n_grid < 20:
        raise MeasurementError(f"n_grid must be >= 20, got {n_grid!r}")
    flat = psi.ravel()
    minus = np.empty(flat.shape)
    plus = np.empty(flat.shape)
    for k, p in enumerate(flat):
        minus[k], plus[k] = _trace_one(lens, float(p), n_grid)
    return minus.reshape(psi.shape), plus.reshape(psi.shape)


@dataclass(frozen=True)
class RayTrace:
    """Rays traced through the lens by :func:`trace_rays` (arrays of the rays' shape, points in mm).

    Attributes
    ----------
    front_point : (..., 3)
        P₁, the intersection with the front sphere (NaN where the ray misses it).
    front_radius, stop_radius : (...)
        Distance from the axis of P₁ and of P₂, the point on the flat back surface (the stop plane).
    discriminant : (...)
        Of the ray-sphere quadratic (≤ 0: the ray misses the sphere).
    landing : (..., 2)
        (x, y) where the ray meets the detector plane z = −t_c − d_det (NaN at total internal reflection).
    transmission : (...)
        Fresnel power transmission T₁ T₂ of the two surfaces (unpolarised, module docstring).
    """

    front_point: np.ndarray
    front_radius: np.ndarray
    stop_radius: np.ndarray
    discriminant: np.ndarray
    landing: np.ndarray
    transmission: np.ndarray


def trace_rays(lens: PlanoConvexLens, psi: float, origins) -> RayTrace:
    """Trace rays of direction d = (−sin ψ, 0, −cos ψ) from ``origins`` (..., 3) [mm] (steps 1-4 of the module
    docstring, no aperture test: the caller applies the clear aperture and the stop from the returned radii).

    The origins must lie in front of the lens (z above its vertex). This is the trace of :func:`trace_columns`.
    """
    n = lens.index
    R = lens.radius_mm
    tc = lens.center_thickness_mm
    z_det = -tc - lens.detector_distance_mm
    d = np.array([-math.sin(psi), 0.0, -math.cos(psi)])
    p0 = np.asarray(origins, dtype=float)
    C = np.array([0.0, 0.0, -R])
    oc = p0 - C
    b = np.einsum("...k,k->...", oc, d)
    c = np.einsum("...k,...k->...", oc, oc) - R**2
    disc = b**2 - c
    with np.errstate(invalid="ignore"):
        t1 = -b - np.sqrt(disc)
    P1 = p0 + t1[..., None] * d
    N1 = (P1 - C) / R                                               # outward normal, faces the incoming ray
    d1, ci1, ct1 = _refract(np.broadcast_to(d, P1.shape), N1, 1.0 / n)
    T1 = fresnel_transmission(1.0, n, ci1, ct1)
    r1 = np.hypot(P1[..., 0], P1[..., 1])
    # back surface z = −tc
    with np.errstate(invalid="ignore", divide="ignore"):
        s2 = (-tc - P1[..., 2]) / d1[..., 2]
    P2 = P1 + s2[..., None] * d1
    r2 = np.hypot(P2[..., 0], P2[..., 1])
    d2, ci2, ct2 = _refract(d1, np.array([0.0, 0.0, 1.0]), n)
    T2 = fresnel_transmission(n, 1.0, ci2, ct2)
    with np.errstate(invalid="ignore", divide="ignore"):
        s3 = (z_det - P2[..., 2]) / d2[..., 2]
    x_det = P2[..., 0] + s3 * d2[..., 0]
    y_det = P2[..., 1] + s3 * d2[..., 1]
    return RayTrace(front_point=P1, front_radius=r1, stop_radius=r2, discriminant=disc,
                    landing=np.stack([x_det, y_det], axis=-1), transmission=T1 * T2)



def _trace_one(lens: PlanoConvexLens, psi: float, n_grid: int) -> tuple[float, float]:
    half_d = 0.5 * lens.diameter_mm
    r_stop = 0.5 * lens.stop_diameter_mm
    d = np.array([-math.sin(psi), 0.0, -math.cos(psi)])
    e1 = np.array([math.cos(psi), 0.0, -math.sin(psi)])          # u axis: in the x-z plane, normal to d
    # u spans the projection of the lens (rim at z = −sag) with a margin; v ≥ 0 by symmetry
    span = half_d + 1.0
    h_u = 2.0 * span / n_grid
    u = np.linspace(-span, span, n_grid + 1)                        # cell edges along u (samples)
    h_v = span / n_grid
    v = (np.arange(n_grid) + 0.5) * h_v                             # cell centres along v
    U, V = np.meshgrid(u, v, indexing="xy")                         # (n_v, n_u + 1)
    p0 = U[..., None] * e1 + V[..., None] * np.array([0.0, 1.0, 0.0]) + 10.0 * span * (-d)
    ray = trace_rays(lens, psi, p0)
    r1, r2, disc, x_det = ray.front_radius, ray.stop_radius, ray.discriminant, ray.landing[..., 0]
    # boundary functions (> 0 inside), linear interpolation between neighbouring samples along u
    g_hit = np.where(np.isfinite(disc) & (disc > 0), half_d - r1, -1.0)
    g_stop = np.where(np.isfinite(r2), r_stop - r2, -1.0)
    g_stop = np.where(g_hit > 0, g_stop, np.minimum(g_stop, g_hit))
    g_plus = np.where(np.isfinite(x_det), x_det, 0.0)
    a_s, b_s = _inside_fraction(g_stop)
    a_p, b_p = _inside_fraction(g_plus)
    a_m, b_m = _inside_fraction(-g_plus)
    w_plus = np.clip(np.minimum(b_s, b_p) - np.maximum(a_s, a_p), 0.0, None)
    w_minus = np.clip(np.minimum(b_s, b_m) - np.maximum(a_s, a_m), 0.0, None)
    T = ray.transmission
    T_mid = np.nan_to_num(0.5 * (T[..., :-1] + T[..., 1:]))
    cell = h_u * h_v
    # both halves in v (symmetry) → factor 2
    return 2.0 * cell * float(np.sum(T_mid * w_minus)), 2.0 * cell * float(np.sum(T_mid * w_plus))


def trace_centroid_x(lens: PlanoConvexLens, incidence: float, n_grid: int = 400) -> float:
    """Power-weighted mean x [mm] of the spot on the detector at ``incidence`` [rad] (paraxial tests)."""
    n = lens.index
    R = lens.radius_mm
    tc = lens.center_thickness_mm
    r_stop = 0.5 * lens.stop_diameter_mm
    psi = float(incidence)
    d = np.array([-math.sin(psi), 0.0, -math.cos(psi)])
    e1 = np.array([math.cos(psi), 0.0, -math.sin(psi)])
    span = 0.5 * lens.diameter_mm
    g = np.linspace(-span, span, n_grid)
    U, V = np.meshgrid(g, g)
    p0 = U[..., None] * e1 + V[..., None] * np.array([0.0, 1.0, 0.0]) + 10.0 * span * (-d)
    C = np.array([0.0, 0.0, -R])
    oc = p0 - C
    b = np.einsum("...k,k->...", oc, d)
    disc = b**2 - (np.einsum("...k,...k->...", oc, oc) - R**2)
    P1 = p0 + (-b - np.sqrt(disc))[..., None] * d
    d1, _, _ = _refract(np.broadcast_to(d, P1.shape), (P1 - C) / R, 1.0 / n)
    P2 = P1 + ((-tc - P1[..., 2]) / d1[..., 2])[..., None] * d1
    d2, _, _ = _refract(d1, np.array([0.0, 0.0, 1.0]), n)
    x = P2[..., 0] + (-lens.detector_distance_mm / d2[..., 2]) * d2[..., 0]
    ok = (np.hypot(P2[..., 0], P2[..., 1]) < r_stop) & (np.hypot(P1[..., 0], P1[..., 1]) < span)
    return float(np.mean(x[ok]))


def trace_focus(lens: PlanoConvexLens, height_mm: float = 0.05) -> float:
    """Back focal distance [mm] (from the flat surface) of a paraxial ray at ``height_mm`` above the axis."""
    n = lens.index
    R = lens.radius_mm
    h = float(height_mm)
    z1 = -R + math.sqrt(R**2 - h**2)
    N1 = np.array([h, 0.0, z1 + R]) / R
    d1, _, _ = _refract(np.array([0.0, 0.0, -1.0]), N1, 1.0 / n)
    x2 = h + (-lens.center_thickness_mm - z1) / d1[2] * d1[0]
    d2, _, _ = _refract(d1, np.array([0.0, 0.0, 1.0]), n)
    return float(x2 / (-d2[0]) * (-d2[2]))
