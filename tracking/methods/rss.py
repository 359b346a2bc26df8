r"""The robot's method ``rss``: SIMO RSS of 001's receiver, per-photodiode noise from 002 eq. (5) with RSN.

One LED at l_T = (0, 0, 3) m facing down (001 Chapter 4: m = 1, P_T = 3 W), a robot carrying the SIMO receiver of
001 (N photodiodes of 25 mm², FOV 75°, layout from the scenario, by default N = 12, R = 5 cm, β* = 26.68°).
:func:`run_robot_study` is the robot counterpart of :func:`tracking.studies.tracked_run.run_study` (same arguments,
returns a :class:`RobotRunResult`, a subclass of :class:`tracking.studies.tracked_run.RunResult`).

Measurement and noise (the lead's decision, 002 Table 1 applied to 001's receiver)
--------------------------------------------------------------------------------
Observation n = the RSS of photodiode n as an optical power [W]: z_n = f_n(l_R) + η_n, f_n of 001 eq. (3.3) with
the FOV indicator of (2.1) (:func:`measurement.rss.simo_rss`, Jacobian 001 eq. 3.7-3.9). A photodiode outside its
FOV at the *true* position gives no observation that step (dropped, NaN); no observation at all gives a predict-only
step. The filter also leaves out a photodiode whose FOV excludes the LED at its *prior* (f_n jumps by ~500 σ_n at a
FOV edge; :func:`filter_with_predicted_noise`). The receiver layout is fixed in the room frame (as in 001 and
:mod:`scenarios.indoor`); a layout turning with the robot would need the step index inside the adapter's h (not
available, see :func:`run_robot_study`).

002 Table 1 describes a 400 MHz front end; taken per sample it gives σ ≈ 1.1e-6 W per photodiode here (√CRLB ≈ 1 m).
The RSS a 200 Hz tracker receives is the mean of the photodiode output over one T = 5 ms window; for white noise
of variance σ0² in a noise bandwidth B the window mean has variance σ0² / (2 B T). Per photodiode
(:class:`RobotNoise`, all in W², the unit of the observation)::

    σ_n² = [σ_T² + 2 q B R_p (f_n + P_diff)] / (2 B T) / R_p²,     σ_T² = σ_TH² + σ_BG² + σ_DC²   (002 eq. 5)

with 002 Table 1 (B = 400 MHz, R_p = 0.4 A/W, ...) and 001's photodiode area S = 25 mm² in σ_TH², σ_BG² (the
photodiode is 001's; Table 1's 0.2 cm² is not used). 2BT = 4e6. Two remarks: (i) the FET channel-noise term of
σ_TH² (∝ B³) is not white but rises as f²; treating it as white over B overstates its share of the window mean
(conservative); (ii) the RSN term is state-dependent through f_n: ∂σ_n²/∂f_n = q / (R_p T) [W].

Numbers (default layout, height 0.5 m, :func:`noise_survey` on a 41 × 41 grid over |x|, |y| <= 1.95 m):
σ_n² ∈ [3.0980e-19, 3.1006e-19] W² (σ_n ∈ [5.5660e-10, 5.5683e-10] W; f_n ∈ [0.30, 3.5] µW); the RSN share of
σ_n² is at most 9.1e-4 and lowers the bound by < 0.05 % (√CRLB with σ_T² alone is 4e-4 smaller at the centre).
001 uses σ² ∈ [1.8012e-16, 1.8074e-16]; read as W² (the unit of its eq. 2.1, and the reading under which its
Chapter 4 √CRLBs of 1-3 cm are reproduced, :mod:`measurement.rss`) it is 582 × this model's variance, so every
√CRLB here is √582 = 24.1 × smaller. Known-height √CRLB = √trace (001 eq. 3.4) on the diagonal, this model / with
001's σ²: 0.405 / 9.77 mm at (0, 0), 0.529 / 12.8 mm at (1, 1), 0.914 / 22.1 mm at (1.5, 1.5), 1.54 / 37.3 mm at
(1.95, 1.95); unknown height (3-D): 0.410, 0.740, 1.29, 2.20 mm. (Were 001's value meant in A², the W² variance
would be 1.8e-16 / R_p² — R_p is not given in 001 — and its figures would not follow.) 001's relative spread over
the room, (max − min)/mean = 3.4e-3, is 4 × this model's (8.3e-4); 001 gives no bandwidth or averaging window, so
the two cannot be reconciled from the thesis's text; nothing was tuned towards it.

Two noise models, selected by ``StudyConfig.noise`` (:func:`robot_noise`): ``signal-dependent`` (:class:`RobotNoise`,
the model above, the default) and ``constant`` (:class:`ConstantNoise`: 001 Chapter 4's σ² per photodiode, state-
independent, so the FIM is 001 eq. 3.6 alone and the snapshot bound is :func:`measurement.rss.simo_crlb` with 001's
σ², 3.17 / 3.32 where those closed forms apply).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from measurement import layouts
from measurement.noise import amini_noise_components
from measurement.presets import AMINI_TABLE_1, KOKDOGAN_ROOM, AminiParams
from measurement.rss import SimoReceiver, simo_noise_variance
from scenarios.indoor import Concentric, CustomLayout, UniformCircular
from tracking.errors import TrackingError
from tracking.methods.spec import MethodSpec

ROBOT_METHOD = "rss"
"""The registry name of the robot's SIMO RSS method."""

DEFAULT_WINDOW_S = 5e-3
"""T, the averaging window of one RSS sample [s] (one 200 Hz step)."""


def default_noise_params() -> AminiParams:
    """002 Table 1 with 001's photodiode area S = 25 mm² (the robot's noise parameters)."""
    return AMINI_TABLE_1.with_(area_m2=KOKDOGAN_ROOM.pd_area_m2)


@dataclass(frozen=True)
class RobotNoise:
    """Per-photodiode variance of a window-averaged RSS sample, 002 eq. (5) with RSN (module docstring).

    Parameters
    ----------
    params : AminiParams
        Receiver noise parameters; default 002 Table 1 with 001's S = 25 mm².
    window_s : float [s]
        Averaging window T (> 0); 5 ms = one step at 200 Hz.
    """

    params: object = field(default_factory=default_noise_params)
    window_s: float = DEFAULT_WINDOW_S

    def __post_init__(self) -> None:
        if not isinstance(self.params, AminiParams):
            raise TrackingError(f"params must be a measurement.presets.AminiParams, got {type(self.params).__name__}")
        w = float(self.window_s)
        if not (math.isfinite(w) and w > 0):
            raise TrackingError(f"window_s must be finite and > 0 s, got {self.window_s!r}")
        object.__setattr__(self, "window_s", w)

    @property
    def averaging(self) -> float:
        """2 B T: the factor by which the window mean reduces the per-sample variance."""
        return 2.0 * self.params.bandwidth_hz * self.window_s

    @property
    def slope(self) -> float:
        """∂σ_n²/∂f_n = 2 q B R_p / (2 B T) / R_p² = q / (R_p T) [W]."""
        return self.params.q / (self.params.responsivity_a_per_w * self.window_s)

    def variance(self, powers) -> np.ndarray:
        """σ_n² [W²] of the window mean at received optical powers ``powers`` [W] (>= 0, any shape)."""
        return simo_noise_variance(powers, self.params) / self.averaging

    def constant_variance(self) -> float:
        """The signal-independent part σ_T² / (2BT) / R_p² [W²] (RSN left out)."""
        return float(self.variance(0.0)) - self.params.p_diff_w * self.slope

    def components(self, powers) -> dict:
        """Windowed σ² of each 002 eq. (5) term [W²]: ``thermal``, ``background``, ``dark``, ``signal`` (RSN),
        ``constant``, ``total`` (:func:`measurement.noise.amini_noise_components` / (2BT R_p²))."""
        p = self.params
        comps = amini_noise_components(p.responsivity_a_per_w * np.asarray(powers, dtype=float), p)
        scale = self.averaging * p.responsivity_a_per_w**2
        return {k: np.asarray(v, dtype=float) / scale for k, v in comps.items()}


@dataclass(frozen=True)
class ConstantNoise:
    """State-independent per-photodiode variance σ² [W²] of 001 Chapter 4 (``--noise constant``).

    001 (Chapter 4) draws every photodiode's RSS noise with one variance σ² = 1.8e-16 (``KOKDOGAN_ROOM.sigma2``, read
    in W², the unit of its eq. 2.1), independent of the received power; its bounds (001 eq. 3.4-3.10, the closed
    forms 3.17 and 3.32) therefore have no variance term ½ tr(C⁻¹∂C C⁻¹∂C): ``slope`` is 0. The same interface as
    :class:`RobotNoise` (``variance``, ``slope``, ``constant_variance``, ``components``).

    Parameters
    ----------
    sigma2 : float [W²]
        Variance of every photodiode's RSS sample (finite, > 0); default 001's σ².
    """

    sigma2: float = KOKDOGAN_ROOM.sigma2

    def __post_init__(self) -> None:
        v = self.sigma2
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not (math.isfinite(v) and v > 0):
            raise TrackingError(f"sigma2 must be a finite variance > 0 W², got {v!r}")
        object.__setattr__(self, "sigma2", float(v))

    @property
    def slope(self) -> float:
        """∂σ²/∂f_n = 0: the variance does not depend on the state."""
        return 0.0

    def variance(self, powers) -> np.ndarray:
        """σ² [W²] broadcast to the shape of ``powers`` (any shape)."""
        return np.full(np.shape(powers), self.sigma2)

    def constant_variance(self) -> float:
        return self.sigma2

    def components(self, powers) -> dict:
        """``constant`` = ``total`` = σ², ``signal`` (RSN) = 0 [W²], shaped like ``powers``."""
        v = self.variance(powers)
        return {"constant": v, "total": v.copy(), "signal": np.zeros_like(v)}


ROBOT_NOISE_MODELS = ("signal-dependent", "constant")
"""``--noise`` names of the robot: 002 eq. (5) with RSN windowed over T (:class:`RobotNoise`, the default) and
001 Chapter 4's constant σ² (:class:`ConstantNoise`)."""

NOISE_DESCRIPTIONS = {
    "signal-dependent": "002 eq. (5) with received-signal shot noise, 002 Table 1, averaged over the 5 ms step "
                        "(state-dependent: the FIM has the variance term)",
    "constant": "001 Chapter 4's constant sigma^2 = 1.8e-16 W^2 per photodiode (state-independent: no variance term)",
}
"""One line per robot noise model, for summaries, recordings and captions."""


def robot_noise(name: str, window_s: float = DEFAULT_WINDOW_S):
    """The robot's noise model called ``name`` (:data:`ROBOT_NOISE_MODELS`); ``window_s`` is T of the
    signal-dependent model."""
    if name == "signal-dependent":
        return RobotNoise(window_s=window_s)
    if name == "constant":
        return ConstantNoise()
    raise TrackingError(f"noise must be one of {', '.join(ROBOT_NOISE_MODELS)} for the robot, got {name!r}")


def noise_name(noise) -> str:
    """``"signal-dependent"`` or ``"constant"`` for a noise model object."""
    return "constant" if isinstance(noise, ConstantNoise) else "signal-dependent"


@dataclass(frozen=True)
class SimoObservation:
    """The tracker's measurement function h(x) = [f_1(l_R(x)), …, f_N(l_R(x))] [W] on the robot state of
    :mod:`tracking.models.robot` (nx = 4 with a known height, 6 without).

    Has the names of :class:`tracking.methods.observation.ObservationFunction` that the filters read (``n_obs``,
    ``angular``, ``any_angular``, ``name``, ``h_and_jacobian``, ``h_batch``) and adds the noise model.

    Parameters
    ----------
    receiver : measurement.rss.SimoReceiver
        LED, layout, photodiodes (001 Chapter 2).
    noise : RobotNoise or ConstantNoise
    known_height : bool
        True: x = [x, y, vx, vy] and l_R = (x, y, height); False: x = [x, y, z, vx, vy, vz].
    height : float [m]
        The known height (ignored when ``known_height`` is False).
    """

    receiver: object
    noise: RobotNoise | ConstantNoise
    known_height: bool
    height: float = 0.5

    name = ROBOT_METHOD
    methods = (ROBOT_METHOD,)

    def __post_init__(self) -> None:
        r = self.receiver
        object.__setattr__(self, "known_height", bool(self.known_height))
        h = float(self.height)
        if self.known_height and not (math.isfinite(h) and h < float(r.l_T[2])):
            raise TrackingError(f"height must be finite and below the LED ({float(r.l_T[2])} m), got {self.height!r}")
        object.__setattr__(self, "height", h)
        object.__setattr__(self, "_npos", 2 if self.known_height else 3)

    @property
    def n_obs(self) -> int:
        return int(self.receiver.n_pd)

    @property
    def n_position(self) -> int:
        """Estimated position coordinates: 2 (known height) or 3."""
        return self._npos

    @property
    def observation_names(self) -> tuple[str, ...]:
        return tuple(f"pd{i + 1}" for i in range(self.n_obs))

    @property
    def angular(self) -> np.ndarray:
        return np.zeros(self.n_obs, dtype=bool)

    @property
    def any_angular(self) -> bool:
        return False

    def position(self, X) -> np.ndarray:
        """l_R (…, 3) [m] from states (…, ≥ n_position) whose first entries are the position."""
        X = np.asarray(X, dtype=float)
        if not self.known_height:
            return X[..., :3].copy()
        return np.concatenate([X[..., :2], np.full(X.shape[:-1] + (1,), self.height)], axis=-1)

    @property
    def nx(self) -> int:
        """State dimension: position and velocity, 2 · :attr:`n_position`."""
        return 2 * self._npos

    def terms(self, L):
        """(f (…, N) [W], ∂f/∂l_R (…, N, 3) [W/m], visible (…, N)) at receiver position(s) L, 001 eq. (3.3),
        (3.7)-(3.9), unchecked (:meth:`measurement.rss.SimoReceiver.kernel`)."""
        return self.receiver.kernel(L)

    def h(self, X) -> np.ndarray:
        """RSS (…, N) [W] through :func:`measurement.rss.simo_rss` (validated)."""
        return self.receiver.h(self.position(X))

    def jacobian(self, X) -> np.ndarray:
        """∂h/∂x (…, N, nx) [W/m, W/(m/s)] (validated path, :func:`measurement.rss.simo_rss_jacobian`)."""
        g = self.receiver.jacobian(self.position(X))
        out = np.zeros(g.shape[:-1] + (self.nx,))
        out[..., : self._npos] = g[..., : self._npos]
        return out

    def h_and_jacobian(self, X, offset=None) -> tuple[np.ndarray, np.ndarray]:
        """(h (…, N), H (…, N, nx)) at one state or a stack by the unchecked kernel (the EKF's per-step call, a
        Monte Carlo chunk's linearisation). ``offset`` (the filters' previous-instant offset, for AoA1) does not
        apply to the RSS and is ignored."""
        f, g, _ = self.terms(self.position(X))
        H = np.zeros(f.shape + (self.nx,))
        H[..., : self._npos] = g[..., : self._npos]
        return f, H

    def h_and_jacobian_batch(self, X, offsets=None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`h_and_jacobian` on a stack of states (n, nx) (the batched EKF's call); ``offsets`` ignored."""
        return self.h_and_jacobian(X)

    def h_batch(self, X, offset=None) -> np.ndarray:
        """h on a stack of states (n, nx) → (n, N) by the fast kernel (the UKF's sigma points); ``offset`` ignored."""
        return self.terms(self.position(X))[0]

    def in_fov(self, X) -> np.ndarray:
        return self.receiver.in_fov(self.position(X))

    def variances(self, X) -> np.ndarray:
        """σ_n² (…, N) [W²] at the power received at state(s) X (RSN included)."""
        return self.noise.variance(self.terms(self.position(X))[0])


def layout_arrays(layout) -> tuple[np.ndarray, np.ndarray]:
    """Offsets and unit normals (N, 3) of a :mod:`scenarios.indoor` layout specification (room-frame axes)."""
    if isinstance(layout, UniformCircular):
        lay = layouts.uniform_circular(layout.N, layout.R, layout.beta, shift=layout.shift)
    elif isinstance(layout, Concentric):
        lay = layouts.concentric(layout.radii, layout.counts, layout.beta, layout.circle_shifts)
    elif isinstance(layout, CustomLayout):
        lay = layouts.custom(layout.offsets, layout.normals)
    else:
        raise TrackingError(f"layout must be a scenarios.indoor layout specification, got {type(layout).__name__}")
    return np.asarray(lay.offsets, dtype=float), np.asarray(lay.normals, dtype=float)


def robot_receiver(scenario, room=None):
    """The :class:`measurement.rss.SimoReceiver` of a robot scenario: its LED and layout, 001 Chapter 4's
    photodiodes and LED (``room``: a :class:`measurement.presets.RoomParams`, default KOKDOGAN_ROOM)."""
    room = KOKDOGAN_ROOM if room is None else room
    offsets, normals = layout_arrays(scenario.layout)
    return SimoReceiver(np.asarray(scenario.led, dtype=float), offsets, normals, room.lambertian_order,
                        room.tx_power_w, room.pd_area_m2, room.fov_rad)


RSS_METHOD = MethodSpec(
    ROBOT_METHOD, platform="robot", style={"color": "tab:red", "label": "SIMO RSS"},
    description="received signal strength at 001's multi-photodiode receiver, 002 noise with RSN or 001's constant "
                "sigma^2 (robot)")
"""The robot's method: its state, observation and run are those of :mod:`tracking.models.robot`,
:class:`SimoObservation` and :mod:`tracking.studies.robot_run`."""
