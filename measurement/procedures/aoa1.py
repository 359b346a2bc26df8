"""AoA1 parameter measurement (000 ref. [13]; 000 eq. 11-13, Fig. 3d): one QRX, two windows, vehicle sensors.

G = [θ11(t), θ11(t+Δt), θ12(t), θ12(t+Δt), α, d_tr] (000 eq. 24a). 000 does not state Δt. With a baseline of
``lag`` = d steps (Δt = d / 200 Hz), the measurement at step k uses the window of step k−d (t) and of step k
(t + Δt), each measured at RX1 by the QRX estimator of :mod:`.aoa` at the geometry of its own instant, and the
vehicle-sensor estimates α̂, d̂_tr over the d steps in between. Each step's measurement is an independent draw
(both windows and the sensors): the observations of different steps are independent, as 000 eq. (17) and a
Kalman filter assume (a receiver that reused the window of step k−d as the earlier window of step k would
correlate the measurements d steps apart; this procedure does not).

Over d steps the vehicle sensors report the distances travelled over the whole baseline, d_tt = Σ d_tt,i and
d_rr = Σ d_rr,i, and the heading difference ψ at t + Δt (constant over Δt: 000's assumption); the step
distances' errors are independent (:class:`VehicleSensors`), so the baseline distances have σ = √d σ_d.

Vehicle sensors and 000 eq. (11)
--------------------------------
Over one step the ego travels d_rr and the target d_tt (wheel odometry), and the compass headings differ by ψ_c.
With both headings constant over the step (000's assumption), the ego frame translates without rotating and the
target translates along its forward direction, so TX1 moves, relative to the ego, by

    (d_x, d_y) = (d_tt sin ψ_c, d_tt cos ψ_c − d_rr).

000's ψ in eq. (11) is a compass (clockwise) heading difference, while ``LinkGeometry.relative_heading`` ψ is
counter-clockwise (docs/ARCHITECTURE.md): ψ_c = −ψ, and the target's forward direction in the ego frame,
(−sin ψ, cos ψ), is (sin ψ_c, cos ψ_c). Eq. (12c) defines α = arctan(d_x/d_y) and d_tr = √(d_x² + d_y²), so

    α̂ = atan2(d_tt sin ψ_c, d_tt cos ψ_c − d_rr)                    (11a; = π/2 − arctan((d_tt cos ψ_c − d_rr) /
                                                                        (d_tt sin ψ_c)) where d_tt sin ψ_c > 0)
    d̂_tr = √((d_tt sin ψ_c)² + (d_tt cos ψ_c − d_rr)²) = √(d_tt² + d_rr² − 2 d_tt d_rr cos ψ_c).

This follows the derivation rather than the printed (11b), which pairs cos with the x-displacement
(√((d_tt cos ψ)² + (d_tt sin ψ − d_rr)²)) and is inconsistent with (11a) and (12c): for parallel vehicles (ψ = 0)
the printed form gives √(d_tt² + d_rr²) instead of |d_tt − d_rr|. atan2 replaces the printed arctan, which is
undefined for parallel vehicles (d_tt sin ψ_c = 0) and loses the quadrant when the gap closes.

Sensor noise model (assumptions)
--------------------------------
:class:`VehicleSensors`: independent zero-mean Gaussian errors, white from step to step,

* each travelled distance: σ_d = 0.25 mm per 5 ms step (white from step to step, so √d σ_d over a baseline of d
  steps: the usual odometry model whose error variance grows linearly with the time integrated), i.e. d = v̂ Δt
  with a speed error σ_v = 0.05 m/s
  (0.18 km/h), the order of the vehicle speed an ESC unit derives from its ABS wheel-speed sensors at highway
  speed. Scale-factor (tyre radius) errors would bias rather than add noise and are not modelled. Tick-counting
  odometry (≈ 2 cm per tooth) would be far noisier over 5 ms; ``VehicleSensors(distance_std=1e-3)``
  (a 0.2 m/s speed error) is a pessimistic alternative, see the validity bound below;
* the heading difference: σ_ψ = 0.1° (two gyro-aided compasses of ≈ 0.07° each).

The target's values arrive over the VLC link (000 Sec. III-A-4); the link is assumed error-free. None of these
errors depends on the VLC channel noise, which is why AoA1 is resilient to high noise (000 Sec. IV-A). The
linearised covariance of (α̂, d̂_tr) is :func:`sensor_covariance`; α̂ and d̂_tr are in general correlated, while
000 eq. (17) treats every observation as independent (the sampled variances are what the bound uses).

Second order. (α, d_tr) are the polar coordinates of the sensed displacement (d_x, d_y), whose noise is of order
σ ≈ √2 σ_d along the line of travel: α is curved with a relative curvature ≈ 2/d_tr, so for small displacements
its error is skewed (when d_x ≠ 0) or heavy-tailed (for parallel vehicles), and below d_tr ≈ 3σ the sensed
displacement flips direction and α̂ jumps by π. :func:`sensor_second_order` gives the leading-order bias, skewness
and nonlinearity η of :func:`.aoa.second_order` for both; for parallel vehicles η_α = √2 σ_y/d_tr. The
procedure reports the plug-in bias-corrected values (:func:`debiased_alpha_dtr`): measured in ``join`` (30 matched
runs, one step), the uncorrected α̂ and d̂_tr are biased by +0.02 σ and +0.03 σ at every step, which a tracker
averaging hundreds of steps turns into an over-confident estimate.

Validity (per observation; a step is valid when all six are)
-----------------------------------------------------------
* steps 0 … d−1: no earlier window (all six);
* either window: a TX→RX1 link fails the AoA conditions of :mod:`.aoa` (FOV, beam, far field, SNR, saturation):
  that link's bearing in that window;
* relative heading not constant: |ψ(t+Δt) − ψ(t)| > ``heading_tolerance`` (default 0.1 σ_ψ = 1.7e-4 rad over
  the baseline, whatever its length: the criterion is the heading change against the heading sensor's noise);
* sensor model mismatch: the noise-free sensor values (odometry of ``LinkGeometry``, ψ(t+Δt)) give α, d_tr that
  differ from the TX1 displacement of 000 eq. (13) by more than ``max_bias_fraction`` (0.1) of their std —
  this also catches an ego that turns (its frame rotates; ``LinkGeometry`` carries no ego yaw);
* (α, d_tr) too nonlinear for the sensor noise: max(η_α, η_dtr) > ``max_nonlinearity`` (default 0.1, as for the
  AoA links: skewness ≲ 0.3). For parallel vehicles this is d_tr ≥ 14 σ_y: with the default sensors a relative
  speed ≥ 1.0 m/s (5 mm per step); with σ_d = 1 mm, ≥ 4 m/s. Measured excess kurtosis of α̂ for parallel
  vehicles (2e5 draws, σ_d = 1 mm, σ = largest std of the sensed displacement): 1.07 at d_tr = 5σ, 0.21 at 8σ,
  0.12 at 10σ, 0.03 at 20σ, and α̂ flips by π at 3σ (kurtosis 323). A platoon at nearly equal speeds is outside
  AoA1's validity at Δt = 5 ms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ..angles import wrap_angle
from ..errors import MeasurementError
from ..geometry import AoA1
from ..link import LinkGeometry
from ..presets import VehicleVLCParams
from .aoa import aoa_link_conditions, aoa_variance, sample_angles, second_order
from .base import Validity, observation_validity
from .qrx_designs import QrxProcedure
from .receiver import link_budget, step_blocks

RX1_LINKS = ((0, 0), (0, 1))


@dataclass(frozen=True)
class VehicleSensors:
    """Noise of the vehicle sensors AoA1 uses (module docstring: assumptions and justification).

    Attributes
    ----------
    distance_std : float [m]
        σ of each vehicle's travelled distance per step (default 0.25 mm: 0.05 m/s over 5 ms).
    heading_std : float [rad]
        σ of the heading difference ψ (default 0.1° = 1.745e-3 rad).
    """

    distance_std: float = 2.5e-4
    heading_std: float = math.radians(0.1)

    def __post_init__(self) -> None:
        for key in ("distance_std", "heading_std"):
            value = getattr(self, key)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise MeasurementError(f"{key} must be finite and >= 0, got {value!r}")


def sensor_displacement(d_tt, d_rr, psi) -> tuple[np.ndarray, np.ndarray]:
    """(d_x, d_y) [m] of TX1 relative to the ego over a step of constant headings (module docstring).

    Parameters
    ----------
    d_tt, d_rr : array_like [m]
        Distances travelled by the target and by the ego.
    psi : array_like [rad]
        Relative heading, counter-clockwise (``LinkGeometry.relative_heading``); ψ_c = −ψ.
    """
    d_tt = np.asarray(d_tt, dtype=float)
    psi_c = -np.asarray(psi, dtype=float)
    return d_tt * np.sin(psi_c), d_tt * np.cos(psi_c) - np.asarray(d_rr, dtype=float)


def alpha_dtr_from_sensors(d_tt, d_rr, psi) -> tuple[np.ndarray, np.ndarray]:
    """(α̂, d̂_tr) of 000 eq. (11a) and the derived (11b) [rad, m]; ψ counter-clockwise (module docstring)."""
    dx, dy = sensor_displacement(d_tt, d_rr, psi)
    return np.arctan2(dx, dy), np.hypot(dx, dy)


def debiased_alpha_dtr(d_tt, d_rr, psi, sensors: VehicleSensors) -> tuple[np.ndarray, np.ndarray]:
    """(α̂, d̂_tr) of 000 eq. (11) with their leading-order bias removed (module docstring, "Second order"): the
    plug-in correction α̂ − b_α(ŝ), d̂_tr − b_d(ŝ) with b = ½ tr(∇²f Σ) of :func:`sensor_second_order` evaluated at
    the sensed values ŝ = (d̂_tt, d̂_rr, ψ̂). The polar transform is biased at order σ²/d_tr (d̂_tr by
    +σ_⊥²/(2 d_tr)); the plug-in leaves a bias of order σ⁴/d_tr³. 000's CRLB bounds unbiased estimators, and a
    bias of a few percent of σ at every step accumulates in a tracker that averages hundreds of steps."""
    alpha, dtr = alpha_dtr_from_sensors(d_tt, d_rr, psi)
    with np.errstate(invalid="ignore", divide="ignore"):
        so = sensor_second_order(d_tt, d_rr, psi, sensors)
    return alpha - np.nan_to_num(so["alpha"][0]), dtr - np.nan_to_num(so["d_tr"][0])


def displacement_covariance(d_tt, d_rr, psi, sensors: VehicleSensors) -> np.ndarray:
    """First-order covariance of the sensed (d_x, d_y), shape (..., 2, 2) [m²]."""
    d_tt = np.asarray(d_tt, dtype=float)
    psi_c = -np.asarray(psi, dtype=float)
    s, c = np.sin(psi_c), np.cos(psi_c)
    # rows (d_x, d_y), columns (d_tt, d_rr, ψ_c); dψ_c = −dψ has the same variance
    J = np.stack([np.stack([s, np.zeros_like(s), d_tt * c], axis=-1),
                  np.stack([c, -np.ones_like(s), -d_tt * s], axis=-1)], axis=-2)
    W = np.array([sensors.distance_std**2, sensors.distance_std**2, sensors.heading_std**2])
    return np.einsum("...ak,k,...bk->...ab", J, W, J)


def sensor_covariance(d_tt, d_rr, psi, sensors: VehicleSensors) -> np.ndarray:
    """First-order covariance of (α̂, d̂_tr), shape (..., 2, 2) [rad², rad·m, m²].

    With r = d_tr and (d_x, d_y): ∂α/∂(d_x, d_y) = (d_y, −d_x)/r², ∂d_tr/∂(d_x, d_y) = (d_x, d_y)/r.
    """
    dx, dy = sensor_displacement(d_tt, d_rr, psi)
    r2 = dx**2 + dy**2
    r = np.sqrt(r2)
    with np.errstate(invalid="ignore", divide="ignore"):
        G = np.stack([np.stack([dy / r2, -dx / r2], axis=-1), np.stack([dx / r, dy / r], axis=-1)], axis=-2)
    S = displacement_covariance(d_tt, d_rr, psi, sensors)
    return G @ S @ np.swapaxes(G, -1, -2)


def sensor_second_order(d_tt, d_rr, psi, sensors: VehicleSensors) -> dict:
    """Leading-order (bias, skewness, η) of α̂ and of d̂_tr from the displacement noise (module docstring).

    With (x, y) = (d_x, d_y), r² = x² + y² and the covariance Σ of :func:`displacement_covariance`:
    α = atan2(x, y): g = (y, −x)/r², H = [[−2xy, x² − y²], [x² − y², 2xy]]/r⁴;
    d_tr = r: g = (x, y)/r, H = [[y², −xy], [−xy, x²]]/r³. (The sensor-to-displacement map is curved only at
    order d_tt σ_ψ², negligible.)

    Returns
    -------
    dict
        ``"alpha"`` and ``"d_tr"``: each a tuple (bias, skewness, eta) of arrays shaped like the inputs.
    """
    x, y = sensor_displacement(d_tt, d_rr, psi)
    S = displacement_covariance(d_tt, d_rr, psi, sensors)
    r2 = x**2 + y**2
    r = np.sqrt(r2)
    with np.errstate(invalid="ignore", divide="ignore"):
        g_a = np.stack([y, -x], axis=-1) / r2[..., None]
        H_a = np.stack([np.stack([-2 * x * y, x**2 - y**2], axis=-1),
                        np.stack([x**2 - y**2, 2 * x * y], axis=-1)], axis=-2) / (r2**2)[..., None, None]
        g_d = np.stack([x, y], axis=-1) / r[..., None]
        H_d = np.stack([np.stack([y**2, -x * y], axis=-1),
                        np.stack([-x * y, x**2], axis=-1)], axis=-2) / (r**3)[..., None, None]
    return {"alpha": second_order(g_a, H_a, S), "d_tr": second_order(g_d, H_d, S)}


def tx1_displacement(link: LinkGeometry, lag: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """000 eq. (13): (d_x, d_y)[k] = TX1(t_k) − TX1(t_{k−lag}) in the ego frame, (n,) each [m]; NaN at k < lag."""
    d = np.full((link.n_steps, 2), np.nan)
    if link.n_steps > lag:
        d[lag:] = link.tx[lag:, 0] - link.tx[:-lag, 0]
    return d[:, 0], d[:, 1]


def baseline_distances(link: LinkGeometry, lag: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(d_tt, d_rr) [m] travelled by the target and the ego over the ``lag`` steps ending at each step, (n,) each:
    Σ_{i=k−lag+1}^{k} of the per-step distances; 0 at k < lag (no baseline yet)."""
    out = []
    for d in (link.target_step_distance, link.ego_step_distance):
        d = np.asarray(d, dtype=float)
        s = np.zeros(link.n_steps)
        if link.n_steps > lag:
            s[lag - 1:] = np.lib.stride_tricks.sliding_window_view(d, lag).sum(axis=1)
            s[:lag - 1] = 0.0
        out.append(s)
    return out[0], out[1]


@dataclass(frozen=True)
class AoA1Procedure(QrxProcedure):
    """Single-QRX AoA with vehicle sensors (000 ref. [13]); G of 000 eq. (24a), step k ↔ (t_{k−lag}, t_k).

    Attributes
    ----------
    lag : int
        The baseline Δt in steps (>= 1; Δt = lag / rate).
    sensors : VehicleSensors
        Odometry and heading-difference noise.
    saturation_margin, max_nonlinearity : float
        AoA link conditions (:mod:`.aoa`), applied to both windows as are ``min_snr`` and ``min_distance``;
        ``max_nonlinearity`` (default 0.1) also bounds η of α̂ and d̂_tr.
    heading_tolerance : float, optional [rad]
        Largest |ψ(t+Δt) − ψ(t)|; default 0.1 · ``sensors.heading_std``.
    max_bias_fraction : float
        Largest sensor-model mismatch of α and d_tr against eq. (13), as a fraction of their std (default 0.1).
    min_snr, min_distance, optics, max_elements, block_elements, qrx
        As in :class:`.qrx_designs.QrxProcedure`.
    """

    sensors: VehicleSensors = field(default_factory=VehicleSensors)
    saturation_margin: float = 6.0
    max_nonlinearity: float = 0.1
    heading_tolerance: float | None = None
    max_bias_fraction: float = 0.1
    lag: int = 1
    name: str = field(default="aoa1", init=False)
    observation_names: tuple[str, ...] = field(default=AoA1.observation_names, init=False)
    angular: tuple[bool, ...] = field(default=AoA1.angular, init=False)

    non_negative: ClassVar[tuple[str, ...]] = (*QrxProcedure.non_negative, "saturation_margin", "max_nonlinearity",
                                                 "max_bias_fraction")

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.sensors, VehicleSensors):
            raise MeasurementError(f"sensors must be a VehicleSensors, got {self.sensors!r}")
        if self.heading_tolerance is not None and not (np.isfinite(self.heading_tolerance)
                                                       and self.heading_tolerance >= 0):
            raise MeasurementError(f"heading_tolerance must be finite and >= 0 [rad], got {self.heading_tolerance!r}")
        if isinstance(self.lag, bool) or not isinstance(self.lag, (int, np.integer)) or self.lag < 1:
            raise MeasurementError(f"lag must be an integer >= 1 (the AoA1 baseline in steps), got {self.lag!r}")
        object.__setattr__(self, "lag", int(self.lag))

    @property
    def baseline_sensors(self) -> VehicleSensors:
        """The sensors' noise over the baseline: σ = √lag σ_d for each distance, σ_ψ for the heading (module
        docstring)."""
        sd = self.sensors
        return VehicleSensors(distance_std=sd.distance_std * math.sqrt(self.lag), heading_std=sd.heading_std)

    @property
    def heading_tol(self) -> float:
        """The heading-change tolerance in use [rad per step]."""
        return 0.1 * self.sensors.heading_std if self.heading_tolerance is None else float(self.heading_tolerance)

    def truth(self, link: LinkGeometry) -> np.ndarray:
        """G(P) of 000 eq. (12)-(13) at P = [TX1(t_{k−lag}), TX1(t_k), TX2(t_{k−lag})], (n, 6); rows < lag NaN.

        θ12(t+Δt) is the bearing of TX2(t) + (d_x, d_y), as in :class:`measurement.geometry.AoA1` (equal to the
        actual bearing of TX2(t_k) when the relative heading is constant).
        """
        n, d = link.n_steps, self.lag
        G = np.full((n, 6), np.nan)
        if n <= d:
            return G
        dx, dy = tx1_displacement(link, d)
        a, b, c = link.tx[:-d, 0], link.tx[d:, 0], link.tx[:-d, 1]
        e = c + (b - a)
        G[d:, 0] = np.arctan2(a[:, 1], a[:, 0])
        G[d:, 1] = np.arctan2(b[:, 1], b[:, 0])
        G[d:, 2] = np.arctan2(c[:, 1], c[:, 0])
        G[d:, 3] = np.arctan2(e[:, 1], e[:, 0])
        G[d:, 4] = np.arctan2(dx[d:], dy[d:])
        G[d:, 5] = np.hypot(dx[d:], dy[d:])
        return G

    def variance(self, link: LinkGeometry, params: VehicleVLCParams) -> np.ndarray:
        """First-order variances of the six observations, (n, 6); rows < lag NaN."""
        d = self.lag
        var_theta = aoa_variance(self._budget(link, params), self._optics(params))[:, 0]   # (n, j)
        d_tt, d_rr = baseline_distances(link, d)
        with np.errstate(invalid="ignore", divide="ignore"):
            cov = sensor_covariance(d_tt, d_rr, link.relative_heading, self.baseline_sensors)
        out = np.full((link.n_steps, 6), np.nan)
        if link.n_steps <= d:
            return out
        out[d:, 0], out[d:, 1] = var_theta[:-d, 0], var_theta[d:, 0]
        out[d:, 2], out[d:, 3] = var_theta[:-d, 1], var_theta[d:, 1]
        out[d:, 4], out[d:, 5] = cov[d:, 0, 0], cov[d:, 1, 1]
        return out

    def correlation(self, link: LinkGeometry, params: VehicleVLCParams) -> np.ndarray:
        """First-order correlation matrix of the six observations, (n, 6, 6): the identity except ρ(α̂, d̂_tr).

        α̂ and d̂_tr are the polar coordinates of one sensed displacement (000 eq. 11), so their errors are correlated
        (:func:`sensor_covariance`: ρ = C_αd / √(C_αα C_dd), e.g. −0.29 in ``join`` at one step, +0.64 at ten); the
        bearings of the two windows and the sensors are independent. A tracker that takes R = diag(σ_w²) ignores ρ
        and is over-confident; R = diag(σ_w) ρ diag(σ_w) keeps the sampled variances and adds the correlation.
        """
        d = self.lag
        d_tt, d_rr = baseline_distances(link, d)
        with np.errstate(invalid="ignore", divide="ignore"):
            cov = sensor_covariance(d_tt, d_rr, link.relative_heading, self.baseline_sensors)
            rho = cov[:, 0, 1] / np.sqrt(cov[:, 0, 0] * cov[:, 1, 1])
        out = np.broadcast_to(np.eye(6), (link.n_steps, 6, 6)).copy()
        rho = np.where(np.isfinite(rho) & (np.arange(link.n_steps) >= d), rho, 0.0)
        out[:, 4, 5] = out[:, 5, 4] = np.clip(rho, -1.0, 1.0)
        return out

    def _validity(self, link, params, budget) -> Validity:
        n, d = link.n_steps, self.lag
        # observations: θ11(t) 0, θ11(t+Δt) 1, θ12(t) 2, θ12(t+Δt) 3, α 4, d_tr 5 (000 eq. 24a); a failed link
        # invalidates its bearing in that window, the sensor conditions α and d_tr, a broken model assumption all
        first = ("step 0: no previous window" if d == 1 else f"steps 0 to {d - 1}: no earlier window")
        conds = [(np.arange(n) < d, f"{first} (AoA1 needs t and t + dt)", None)]
        optics = self._optics(params)
        for i, j in RX1_LINKS:
            for bad, text in aoa_link_conditions(link, params, budget, optics, ((i, j),), self.min_snr,
                                                 self.min_distance, self.saturation_margin, self.max_nonlinearity):
                prev = np.zeros(n, dtype=bool)
                prev[d:] = bad[:-d]
                conds += [(prev, f"at t: {text}", (2 * j,)), (bad, f"at t + dt: {text}", (2 * j + 1,))]
        psi = link.relative_heading
        over = "the step" if d == 1 else "dt"
        dpsi = np.zeros(n)
        dpsi[d:] = np.abs(wrap_angle(psi[d:] - psi[:-d]))
        conds.append((dpsi > self.heading_tol,
                      f"relative heading not constant over {over} (|dpsi| > {self.heading_tol:.3g} rad)", None))
        d_tt, d_rr = baseline_distances(link, d)
        sensors = self.baseline_sensors
        alpha_s, dtr_s = alpha_dtr_from_sensors(d_tt, d_rr, psi)
        G = self.truth(link)
        with np.errstate(invalid="ignore", divide="ignore"):
            cov = sensor_covariance(d_tt, d_rr, psi, sensors)
            so = sensor_second_order(d_tt, d_rr, psi, sensors)
        with np.errstate(invalid="ignore", divide="ignore"):
            bias_a = np.abs(wrap_angle(alpha_s - G[:, 4])) / np.sqrt(cov[:, 0, 0])
            bias_d = np.abs(dtr_s - G[:, 5]) / np.sqrt(cov[:, 1, 1])
            curved = ~(np.maximum(so["alpha"][2], so["d_tr"][2]) <= self.max_nonlinearity)
        later = np.arange(n) >= d
        small = later & curved
        mismatch = later & ~((bias_a <= self.max_bias_fraction) & (bias_d <= self.max_bias_fraction))
        conds.append((small, f"relative displacement over {over} too small for the sensor noise (alpha, d_tr "
                             f"too nonlinear: eta > {self.max_nonlinearity:g})", (4, 5)))
        conds.append((mismatch, f"vehicle-sensor displacement differs from eq. (13) by more than "
                                f"{self.max_bias_fraction:g} sigma (headings not constant over {over})", None))
        return observation_validity(n, 6, conds)

    def sample(self, link: LinkGeometry, params: VehicleVLCParams, rng: np.random.Generator, n_draws: int,
               path: str = "fast") -> np.ndarray:
        """Independent draws of G, shape (n, n_draws, 6); NaN at invalid observations (all of steps < lag)."""
        optics = self._optics(params)
        budget = link_budget(link, params, optics)
        n, K = link.n_steps, int(n_draws)
        out = np.empty((n, K, 6))
        for b in step_blocks(n, 16 * K, self.block_elements):
            cur = np.arange(b.start, b.stop)
            prev = np.maximum(cur - self.lag, 0)
            th_t = sample_angles(rng, budget, prev, (0,), params, optics, K, path, self.max_elements)[:, :, 0]
            th_tdt = sample_angles(rng, budget, cur, (0,), params, optics, K, path, self.max_elements)[:, :, 0]
            out[b, :, 0], out[b, :, 1] = th_t[..., 0], th_tdt[..., 0]
            out[b, :, 2], out[b, :, 3] = th_t[..., 1], th_tdt[..., 1]
        sd = self.baseline_sensors
        base_tt, base_rr = baseline_distances(link, self.lag)
        d_tt = base_tt[:, None] + sd.distance_std * rng.standard_normal((n, K))
        d_rr = base_rr[:, None] + sd.distance_std * rng.standard_normal((n, K))
        psi = link.relative_heading[:, None] + sd.heading_std * rng.standard_normal((n, K))
        out[:, :, 4], out[:, :, 5] = debiased_alpha_dtr(d_tt, d_rr, psi, sd)
        bad = ~self._validity(link, params, budget).valid_obs
        out[np.broadcast_to(bad[:, None, :], out.shape)] = np.nan
        return out
