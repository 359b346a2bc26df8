"""Cross-check of our numpy ray trace of the plano-convex lens QRX of 000 ref. [9] against rayoptics (optional).

Runs only with the ``optics`` extra installed (``pip install -e '.[optics]'``); skipped otherwise.

The same lens in a rayoptics sequential model (light along +z there, along −z in :mod:`.qrx_raytrace`, so a
point (x, y, z) of ours is (x, y, −z) there up to the origin of each surface's local frame, and x, y on the
detector compare directly):

* object plane at a finite L = 10 mm in front of the front vertex, so that rays can start from given points
  (the paraxial data use a second model with the usual 1e10 mm object distance);
* surface 1: the sphere of radius +R = (n_d − 1)·f (centre of curvature on the image side: convex towards the
  source, as ours), then t_c of SCHOTT N-BK7 from rayoptics' own glass catalogue (opticalglass);
* surface 2: the flat back surface, the aperture stop, then d_det of air to the image (detector) plane.

Compared (:func:`.qrx_raytrace.trace_rays` is the trace that makes the shipped table):

1. n(N-BK7, 625 nm) from the catalogue against :func:`.nbk7_index` (both the SCHOTT Sellmeier equation
   n² − 1 = Σ B_k λ²/(λ² − C_k) with the same coefficients): to 1e-12, rounding only.
2. landing points (x, y) on the detector plane of every ray of a grid of entrance points (the grid of
   :func:`.trace_centroid_x`) at ψ = 0°, 10°, …, 50° in the x-z plane (the FOV, 52°), and the radii of the rays at
   the front surface and at the stop: rayoptics and ours both intersect the exact sphere and refract by the exact
   vector Snell law (ours t = η d + (η cos θ_i − cos θ_t) N, rayoptics' n' d' = n d + (n' cos I' − n cos I) N,
   the same law), in double precision, with different algebra (rayoptics intersects the sphere by the
   rationalised root c/(√(b² − ac) − b) of the ray-sphere quadratic from the object plane, we by its root
   −b − √(b² − c) from a far point). Their difference is rounding: a few ulps of mm-size coordinates, spread
   over ≲ 20 mm of propagation, ≲ 1e-13 mm
   (measured ≤ 2e-14 mm). The tolerance 1e-9 mm leaves four orders of margin and is still far below any
   modelling discrepancy (measured with rayoptics at 30°): the front curvature's sign flipped (a concave front
   surface) moves the landings by 0.50 mm; an index error Δn moves them by ≈ 0.7 Δn mm (7e-7 mm at Δn = 1e-6), so
   1e-9 mm resolves Δn ≳ 2e-9; a stop displaced along the axis by δ changes which rays pass it by ≈ δ tan θ.
   Not tested beyond the FOV: at 60° the rays still agree to 1e-14 mm, but at 70°-80° some rays through the
   stop reach the flat surface near total internal reflection and leave it almost grazing (landing ≈ 100 mm
   away), where the same rounding grows to 4e-10 mm (2e-12 relative); rays in TIR raise TraceTIRError in
   rayoptics and are NaN with zero transmission in ours (the same rays).
3. unweighted spot centroid x on the detector: the mean landing x of the rays inside the clear aperture and the
   stop, from rayoptics' own intersection points, against :func:`.trace_centroid_x` on the same grid (our
   centroid is unweighted: the geometric part only; the Fresnel weights of :func:`.trace_columns` are not compared,
   rayoptics' sequential trace carries no Fresnel amplitudes). The two select the same rays (asserted: no ray of
   the grid lies within 1e-6 mm of the stop edge; measured ≥ 1.4e-3 mm), so the means differ by rounding only:
   1e-9 mm (measured ≤ 3e-15 mm).
4. paraxial first-order data: rayoptics' effective focal length against the lensmaker's
   f = R/(n − 1) (:attr:`.PlanoConvexLens.focal_length_at_wavelength_mm`), and its back focal length against
   f − t_c/n (the rear principal plane of a plano-convex lens with its curved side first lies t_c/n inside the
   glass from the flat surface): both closed forms of the same paraxial optics, 1e-9 mm (measured 4e-14 mm,
   3e-14 mm).
5. real-ray focus: :func:`.trace_focus` (the axis crossing of a ray at height h) against the same ray traced by
   rayoptics (1e-9 mm, as in 2), and its limit h → 0 against rayoptics' paraxial back focal length: the
   longitudinal spherical aberration grows as h² (third order), so the Richardson extrapolation
   (4 b(h/2) − b(h))/3 removes it up to O(h⁴) ≈ (h/R)² · LSA ≈ 1e-11 mm at h = 0.05 mm; with the rounding of a
   ray at small h (≈ 1e-16 · f / (h/f) ≈ 1e-11 mm), 1e-8 mm (measured: the same ray 6e-14 mm apart,
   LSA 3.04e-5 mm at h = 0.05 mm and 7.6e-6 mm at 0.025 mm, extrapolation 3e-12 mm from the paraxial value).
"""

import math

import numpy as np
import pytest

from measurement.procedures.qrx_raytrace import (
    LED_WAVELENGTH_NM,
    PlanoConvexLens,
    nbk7_index,
    trace_centroid_x,
    trace_focus,
    trace_rays,
)

pytest.importorskip("rayoptics", reason="rayoptics not installed (optional extra 'optics')")

from rayoptics.optical.opticalmodel import OpticalModel  # noqa: E402  (after the importorskip guard)
from rayoptics.raytr.opticalspec import FieldSpec, PupilSpec, WvlSpec  # noqa: E402
from rayoptics.raytr.trace import trace  # noqa: E402

LENS = PlanoConvexLens()
OBJECT_DISTANCE_MM = 10.0
ANGLES_DEG = (0.0, 10.0, 20.0, 30.0, 40.0, 50.0)
N_GRID = 41
GEOMETRIC_TOL_MM = 1e-9


def _model(lens: PlanoConvexLens, object_distance_mm: float):
    """The lens in a rayoptics sequential model (module docstring); returns the OpticalModel."""
    opm = OpticalModel()
    sm, osp = opm["seq_model"], opm["optical_spec"]
    opm.radius_mode = True
    osp["pupil"] = PupilSpec(osp, key=["object", "epd"], value=lens.stop_diameter_mm)
    osp["fov"] = FieldSpec(osp, key=["object", "angle"], flds=[0.0])
    osp["wvls"] = WvlSpec([(lens.wavelength_nm, 1.0)], ref_wl=0)
    sm.gaps[0].thi = object_distance_mm
    sm.add_surface([lens.radius_mm, lens.center_thickness_mm, "N-BK7", "Schott"])
    sm.add_surface([0.0, lens.detector_distance_mm])
    sm.set_stop()
    opm.update_model()
    return opm


@pytest.fixture(scope="module")
def near_model():
    return _model(LENS, OBJECT_DISTANCE_MM)


def _entrance_points(psi: float) -> np.ndarray:
    """The grid of :func:`.trace_centroid_x` (square, ±D/2 in the plane normal to d), slid along d onto the
    object plane z = L of our frame: (N, N, 3) [mm]."""
    d = np.array([-math.sin(psi), 0.0, -math.cos(psi)])
    e1 = np.array([math.cos(psi), 0.0, -math.sin(psi)])
    span = 0.5 * LENS.diameter_mm
    g = np.linspace(-span, span, N_GRID)
    U, V = np.meshgrid(g, g)
    p0 = U[..., None] * e1 + V[..., None] * np.array([0.0, 1.0, 0.0]) + 10.0 * span * (-d)
    return p0 + ((OBJECT_DISTANCE_MM - p0[..., 2]) / d[2])[..., None] * d


def _rayoptics_rays(opm, psi: float, points: np.ndarray):
    """rayoptics trace of each entrance point: landing (x, y) on the image plane, radii at surfaces 1 and 2."""
    sm = opm["seq_model"]
    direction = np.array([-math.sin(psi), 0.0, math.cos(psi)])          # (x, y, −z) of ours
    flat = points.reshape(-1, 3)
    landing = np.empty((flat.shape[0], 2))
    r_front = np.empty(flat.shape[0])
    r_stop = np.empty(flat.shape[0])
    for k, p in enumerate(flat):
        ray = trace(sm, np.array([p[0], p[1], 0.0]), direction, LENS.wavelength_nm).ray
        landing[k] = ray[3][0][:2]
        r_front[k] = math.hypot(ray[1][0][0], ray[1][0][1])
        r_stop[k] = math.hypot(ray[2][0][0], ray[2][0][1])
    shape = points.shape[:-1]
    return landing.reshape(*shape, 2), r_front.reshape(shape), r_stop.reshape(shape)


def test_catalogue_nbk7_is_our_sellmeier(near_model):
    medium = near_model["seq_model"].gaps[1].medium
    assert abs(medium.rindex(LED_WAVELENGTH_NM) - nbk7_index(LED_WAVELENGTH_NM)) < 1e-12
    assert abs(medium.rindex(587.6) - nbk7_index(587.6)) < 1e-12


@pytest.mark.parametrize("deg", ANGLES_DEG)
def test_ray_landings_and_centroid_agree(near_model, deg):
    psi = math.radians(deg)
    points = _entrance_points(psi)
    ours = trace_rays(LENS, psi, points)
    landing, r_front, r_stop = _rayoptics_rays(near_model, psi, points)
    assert np.max(np.abs(r_front - ours.front_radius)) < GEOMETRIC_TOL_MM
    assert np.max(np.abs(r_stop - ours.stop_radius)) < GEOMETRIC_TOL_MM
    half_d, half_stop = 0.5 * LENS.diameter_mm, 0.5 * LENS.stop_diameter_mm
    passed = (r_stop < half_stop) & (r_front < half_d)
    ours_passed = (ours.stop_radius < half_stop) & (ours.front_radius < half_d)
    assert np.array_equal(passed, ours_passed)
    assert np.min(np.abs(r_stop - half_stop)) > 1e3 * GEOMETRIC_TOL_MM   # no ray at the stop edge within rounding
    assert passed.sum() > 300
    assert np.max(np.abs(landing[passed] - ours.landing[passed])) < GEOMETRIC_TOL_MM
    centroid = float(np.mean(landing[passed][:, 0]))
    assert abs(centroid - trace_centroid_x(LENS, psi, N_GRID)) < GEOMETRIC_TOL_MM
    if deg == 0.0:
        assert abs(centroid) < GEOMETRIC_TOL_MM
    else:
        assert centroid < 0.0                                          # ψ > 0 lands towards −x (.qrx convention)


def test_paraxial_focal_lengths_agree():
    fod = _model(LENS, 1e10)["analysis_results"]["parax_data"].fod
    f = LENS.focal_length_at_wavelength_mm
    assert abs(fod.efl - f) < GEOMETRIC_TOL_MM
    assert abs(fod.bfl - (f - LENS.center_thickness_mm / LENS.index)) < GEOMETRIC_TOL_MM


def test_real_ray_focus_agrees(near_model):
    h = 0.05
    ray = trace(near_model["seq_model"], np.array([h, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]), LENS.wavelength_nm).ray
    (x2, _, _), (dx, _, dz) = ray[2][0], ray[2][1]
    assert abs(-x2 / dx * dz - trace_focus(LENS, h)) < GEOMETRIC_TOL_MM
    bfl = _model(LENS, 1e10)["analysis_results"]["parax_data"].fod.bfl
    b_h, b_h2 = trace_focus(LENS, h), trace_focus(LENS, 0.5 * h)
    assert b_h < b_h2 < bfl                                            # under-corrected spherical aberration
    assert abs((bfl - b_h) / (bfl - b_h2) - 4.0) < 1e-3                # third order: LSA ∝ h²
    assert abs((4.0 * b_h2 - b_h) / 3.0 - bfl) < 1e-8
