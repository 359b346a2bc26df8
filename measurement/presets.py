"""Parameter tables of the seeds as frozen dataclasses, in SI units.

* :data:`TABLE_I_LOW`, :data:`TABLE_I_HIGH` — 000 Table I (vehicle VLC simulator, low / high noise).
* :data:`AMINI_TABLE_1` — 002 Table 1 (indoor RSS ranging), with m = 1 and P_t = 1 W (002 Figs. 3-6).
* :data:`KOKDOGAN_ROOM` — 001 Chapter 4 (room, LED, photodiodes of the SIMO receiver).

Degrees and non-SI table units appear only in field names with a unit suffix (``half_power_deg``) and are
converted by properties.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from .errors import MeasurementError, require_positive_fields


@dataclass(frozen=True)
class VehicleVLCParams:
    """000 Table I: tail-light transmitters and quadrant receivers (QRX) of the vehicle VLC links.

    Attributes
    ----------
    condition : str
        ``"low"`` (night, cold, 000 ref. [26]) or ``"high"`` (day, ambient sunlight).
    tone_freq_hz : tuple[float, float]
        Constant tones of TX1 and TX2 [Hz] (1.00 and 0.90 MHz).
    tx_peak_power_w : float
        γ_j·max|s_j|, optical peak power of each TX [W].
    half_power_deg : float
        Half-power semi-angle of the Lambertian TX pattern [deg].
    lambertian_m : float
        TX Lambertian order as Table I prints it: m = −ln2 / ln cos(20°) = 11.14, rounded to 11 by 000.
    responsivity_a_per_w : float
        γ_i, photodiode responsivity [A/W].
    g_m : float
        FET transconductance [S].
    area_m2 : float
        Active area of the whole QRX (four cells) [m²].
    n_cells : int
        Cells of the quadrant receiver.
    bandwidth_hz : float
        TIA noise-equivalent bandwidth B [Hz]; also the sampling / clock rate.
    c_t : float
        Input capacitance C_T [F].
    open_loop_gain : float
        G, with R_F = G / (2π B C_T) (000 text after eq. 4c).
    gamma_fet, i_b2, i_b3 : float
        Γ, I_B2, I_B3 of 000 eq. (4b)-(4c).
    fov_deg : float
        Receiver half field of view [deg] (±80°).
    i_bg_a : float
        Background illumination current I_bg [A].
    temperature_k : float
        Circuit temperature T [K].
    window_s : float
        Measurement window per estimate [s] (200 Hz → 5 ms).
    L, D : float
        Ego receiver and target transmitter separations [m].
    vehicle_length : float
        Vehicle length [m].
    """

    condition: str
    i_bg_a: float
    temperature_k: float
    tone_freq_hz: tuple[float, float] = (1.00e6, 0.90e6)
    tx_peak_power_w: float = 1.0
    half_power_deg: float = 20.0
    lambertian_m: float = 11.0
    responsivity_a_per_w: float = 0.5
    g_m: float = 30e-3
    area_m2: float = 50e-6
    n_cells: int = 4
    bandwidth_hz: float = 10e6
    c_t: float = 56e-12
    open_loop_gain: float = 10.0
    gamma_fet: float = 1.5
    i_b2: float = 0.562
    i_b3: float = 0.0868
    fov_deg: float = 80.0
    window_s: float = 5e-3
    L: float = 1.6
    D: float = 1.6
    vehicle_length: float = 5.0

    def __post_init__(self) -> None:
        require_positive_fields(self, ("i_bg_a", "temperature_k", "tx_peak_power_w", "responsivity_a_per_w", "g_m",
                                       "area_m2", "bandwidth_hz", "c_t", "open_loop_gain", "window_s", "L", "D",
                                       "vehicle_length"))
        if not 0 < self.half_power_deg < 90:
            raise MeasurementError(f"half_power_deg must lie in (0, 90), got {self.half_power_deg!r}")
        if not 0 < self.fov_deg <= 90:
            raise MeasurementError(f"fov_deg must lie in (0, 90], got {self.fov_deg!r}")
        if self.n_cells < 1:
            raise MeasurementError(f"n_cells must be >= 1, got {self.n_cells!r}")

    @property
    def r_f(self) -> float:
        """TIA feedback resistance R_F = G / (2π B C_T) [Ω] (≈ 2.84 kΩ for Table I)."""
        return self.open_loop_gain / (2 * math.pi * self.bandwidth_hz * self.c_t)

    @property
    def fov_rad(self) -> float:
        return math.radians(self.fov_deg)

    @property
    def sample_rate_hz(self) -> float:
        """Sampling / clock rate [Hz]: equal to the noise-equivalent bandwidth (000 Section IV)."""
        return self.bandwidth_hz

    @property
    def samples_per_window(self) -> int:
        return int(round(self.window_s * self.sample_rate_hz))

    def with_(self, **changes) -> VehicleVLCParams:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


TABLE_I_LOW = VehicleVLCParams(condition="low", i_bg_a=10e-6, temperature_k=273.0)
"""000 Table I, low noise: I_bg = 10 µA, T = 273 K."""

TABLE_I_HIGH = VehicleVLCParams(condition="high", i_bg_a=750e-6, temperature_k=298.0)
"""000 Table I, high noise: I_bg = 750 µA, T = 298 K."""

NOISE_CONDITIONS = {"low": TABLE_I_LOW, "high": TABLE_I_HIGH}


def vehicle_preset(noise: str) -> VehicleVLCParams:
    """000 Table I for ``noise`` in {"low", "high"}."""
    try:
        return NOISE_CONDITIONS[noise]
    except KeyError:
        raise MeasurementError(f"noise must be one of {sorted(NOISE_CONDITIONS)}, got {noise!r}") from None


@dataclass(frozen=True)
class AminiParams:
    """002 Table 1 ("Some typical parameter values"), SI units.

    The table's q = 1.6e-19 C and κ = 1.38e-23 J/K are kept as printed so that the σ² values of 002's text
    can be checked against the same inputs.
    """

    q: float = 1.6e-19
    i_dc_a: float = 5e-12
    gamma_fet: float = 1.5
    responsivity_a_per_w: float = 0.4
    bandwidth_hz: float = 400e6
    open_loop_gain: float = 10.0
    k_b: float = 1.38e-23
    temperature_k: float = 300.0
    area_m2: float = 0.2e-4
    g_m: float = 30e-3
    filter_bandwidth_nm: float = 400.0
    p_bs_w_per_m2_nm: float = 5.8e-6 * 1e4
    """Background spectral irradiance: 5.8e-6 W/(cm²·nm) = 5.8e-2 W/(m²·nm)."""
    eta_f_per_m2: float = 112e-12 / 1e-4
    """Photodiode fixed capacitance per area: 112 pF/cm² = 1.12e-6 F/m²."""
    i_2: float = 0.562
    i_3: float = 0.0868
    p_diff_w: float = 0.0
    lambertian_order: float = 1.0
    tx_power_w: float = 1.0

    def __post_init__(self) -> None:
        require_positive_fields(self, ("q", "responsivity_a_per_w", "bandwidth_hz", "open_loop_gain", "k_b",
                                       "temperature_k", "area_m2", "g_m", "eta_f_per_m2", "lambertian_order",
                                       "tx_power_w"))
        require_positive_fields(self, ("i_dc_a", "filter_bandwidth_nm", "p_bs_w_per_m2_nm", "p_diff_w"),
                                allow_zero=True)

    def with_(self, **changes) -> AminiParams:
        return replace(self, **changes)


AMINI_TABLE_1 = AminiParams()


@dataclass(frozen=True)
class RoomParams:
    """001 Chapter 4: the room, the LED and the photodiodes of the SIMO receiver.

    Room 4 × 4 × 3 m with the origin at the floor centre, LED at (0, 0, 3) facing down, m = 1, P_T = 3 W;
    photodiodes of 25 mm² with a 75° FOV; robot receiver at known height 0.5 m. The thesis takes σ_n² from its
    refs. [37, 38] and reports 1.8012e-16 ≤ σ² ≤ 1.8074e-16 over the room; :attr:`sigma2` is their midpoint.
    """

    room_size_m: tuple[float, float, float] = (4.0, 4.0, 3.0)
    led_position: tuple[float, float, float] = (0.0, 0.0, 3.0)
    lambertian_order: float = 1.0
    tx_power_w: float = 3.0
    pd_area_m2: float = 25e-6
    fov_deg: float = 75.0
    receiver_height_m: float = 0.5
    sigma2: float = 0.5 * (1.8012e-16 + 1.8074e-16)
    layout_radius_max_m: float = 0.15

    @property
    def fov_rad(self) -> float:
        return math.radians(self.fov_deg)

    def with_(self, **changes) -> RoomParams:
        return replace(self, **changes)


KOKDOGAN_ROOM = RoomParams()
