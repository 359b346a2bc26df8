"""Method registry: each localization method's observation model, measurement procedure and state → P map.

A tracker is *tightly coupled*: its measurement function is the method's observation model G (000 eq. 6, 8, 10,
12-13, in :mod:`measurement.geometry`) evaluated at the parameter vector P(x) built from the tracking state x of
:mod:`tracking.models.vehicle`, so h(x) = G(P(x)) and H = ∂G/∂P · ∂P/∂x. R at each step is diag(σ_w²) from the
procedure's
sampled variances (:mod:`tracking.studies.run`).

State → P maps (x = [x11, y11, vx, vy, ψ, ω], TX2 = TX1 + D (cos ψ, sin ψ))
--------------------------------------------------------------------------
``pdoa``  P = [x11, y11] (000 eq. 18b). The model assumes TX2 = (x11 + D, y11): longitudinally parallel vehicles
          (ψ = 0), so ψ and ω do not enter h and are unobserved; only valid in ``platoon``.
``rtof``, ``aoa2``  P = [x11, y11, x12, y12] = [x11, y11, x11 + D cos ψ, y11 + D sin ψ] (000 eq. 20b).
``aoa1``  P = [x11(t−Δt), y11(t−Δt), x11(t), y11(t), x12(t−Δt), y12(t−Δt)] (000 eq. 24b with the paper's t → t−Δt
          and t+Δt → t: the tracker's current step is the later instant). The previous instant comes from the
          deterministic back-step x(t−Δt) ≈ F⁻¹ x(t) (:meth:`tracking.models.vehicle.ProcessModel.backstep`):
          x11(t−Δt) = x11 − vx Δt, y11(t−Δt) = y11 − vy Δt, ψ(t−Δt) = ψ − ω Δt, and
          TX2(t−Δt) = TX1(t−Δt) + D (cos ψ(t−Δt), sin ψ(t−Δt)).
          With this map, α = atan2(vx, vy) and d_tr = |v| Δt: the odometry rows observe the relative velocity.
          *Approximations* (the 6-state filter cannot hold the previous instant; a delayed-state / cloned filter
          would):

          - random part: for a truth drawn from the process model, x(t−Δt) = F⁻¹ x(t) − F⁻¹ w, so the back-stepped
            TX1 is off by a zero-mean error of covariance Δt³/3 · Σ_a, correlated with the process noise of x(t),
            which the filter does not model: σ = 4.6e-5 m per axis for q = 0.05 m²/s³ at 200 Hz, 13 % of the
            0.35 mm σ of d_tr with AoA1's default odometry (+1.7 % in that innovation's variance);
          - deterministic part: −a Δt²/2 for a relative acceleration a (2.1e-5 m at 2 m/s², 6 % of σ(d_tr)),
            a bias that accumulates in the velocity estimate (measured: ANEES 8.3 instead of 6 after 2 s of the
            accelerating ``platoon``). A filter that knows the input u_k of the motion (a matched study) passes the
            offset F⁻¹ u_k to the kernels (``offset``), which removes it (ANEES 6.8 there); a scenario study
            cannot, and carries it as model error;
          - the AoA1 model moves TX2 rigidly with TX1 over Δt (constant heading), so its TX2(t) differs from the
            state's by D ω Δt: zero in AoA1's valid geometry (ω = 0).

Fusion: a name such as ``"rtof+aoa2"`` stacks the members' observations (in the order given) with a block-diagonal
R (independent noise between methods); its snapshot Fisher information is the sum of the members' (000 eq. 17
adds over independent observations).

Extension point: a new method is a :class:`MethodSpec` (observation-model factory, procedure factory, state → P
map with its Jacobian, the scenarios where it is invalid and why) added to :data:`BUILTIN_METHODS` or passed in a
registry mapping to :func:`get_method` / :func:`observation_function`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from tracking.errors import TrackingError
from tracking.models.vehicle import IOMEGA, IPSI, IVX, IVY, IX, IY, NX, wrap


def _as_states(X) -> tuple[np.ndarray, bool]:
    X = np.asarray(X, dtype=float)
    if X.ndim == 1 and X.shape[0] == NX:
        return X[None, :], True
    if X.ndim == 2 and X.shape[1] == NX:
        return X, False
    raise TrackingError(f"state must have shape ({NX},) or (n, {NX}), got shape {X.shape}")


# ---------------------------------------------------------------------------------------------------------------
# state → P maps, vectorised over a (n, 6) stack: each returns P (n, p) and ∂P/∂x (n, p, 6)


def pdoa_parameters(X: np.ndarray, D: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """P = [x11, y11] and ∂P/∂x (ψ, ω unused: the parallel-vehicles model)."""
    n = X.shape[0]
    P = X[:, [IX, IY]].copy()
    J = np.zeros((n, 2, NX))
    J[:, 0, IX] = J[:, 1, IY] = 1.0
    return P, J


def two_tx_parameters(X: np.ndarray, D: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """P = [x11, y11, x11 + D cos ψ, y11 + D sin ψ] and ∂P/∂x (RToF, AoA2: 000 eq. 20b)."""
    n = X.shape[0]
    c, s = np.cos(X[:, IPSI]), np.sin(X[:, IPSI])
    P = np.stack([X[:, IX], X[:, IY], X[:, IX] + D * c, X[:, IY] + D * s], axis=1)
    J = np.zeros((n, 4, NX))
    J[:, 0, IX] = J[:, 1, IY] = J[:, 2, IX] = J[:, 3, IY] = 1.0
    J[:, 2, IPSI] = -D * s
    J[:, 3, IPSI] = D * c
    return P, J


def aoa1_parameters(X: np.ndarray, D: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """P = [TX1(t−Δt), TX1(t), TX2(t−Δt)] by the constant-velocity back-step, and ∂P/∂x (module docstring)."""
    n = X.shape[0]
    xp = X[:, IX] - dt * X[:, IVX]
    yp = X[:, IY] - dt * X[:, IVY]
    psi_p = X[:, IPSI] - dt * X[:, IOMEGA]
    c, s = np.cos(psi_p), np.sin(psi_p)
    P = np.stack([xp, yp, X[:, IX], X[:, IY], xp + D * c, yp + D * s], axis=1)
    J = np.zeros((n, 6, NX))
    for row, (ipos, ivel) in ((0, (IX, IVX)), (1, (IY, IVY)), (4, (IX, IVX)), (5, (IY, IVY))):
        J[:, row, ipos] = 1.0
        J[:, row, ivel] = -dt
    J[:, 2, IX] = J[:, 3, IY] = 1.0
    J[:, 4, IPSI] = -D * s
    J[:, 4, IOMEGA] = D * s * dt
    J[:, 5, IPSI] = D * c
    J[:, 5, IOMEGA] = -D * c * dt
    return P, J


# ---------------------------------------------------------------------------------------------------------------
# fast kernels: h and H = ∂h/∂x straight from the state, for the filters' per-step calls. They implement the same
# formulas as measurement.geometry composed with the maps above (000 eq. 8/21, 10/23, 6/19, 12-13/24) without
# the per-call validation; tests/tracking/test_methods.py checks them against that composition.


def _range_row(xj, yj, xr):
    dx = xj - xr
    d = math.hypot(dx, yj)
    return d, dx / d, yj / d


def _bearing_row(xj, yj, xr):
    dx = xj - xr
    rho2 = dx * dx + yj * yj
    return math.atan2(yj, dx), -yj / rho2, dx / rho2


def _two_tx_kernel(row_fn):
    def kernel(x, L, D, dt):
        x11, y11, psi = float(x[IX]), float(x[IY]), float(x[IPSI])
        c, s = math.cos(psi), math.sin(psi)
        x12, y12 = x11 + D * c, y11 + D * s
        h = np.empty(4)
        H = np.zeros((4, NX))
        k = 0
        for xr in (0.0, L):
            g, gx, gy = row_fn(x11, y11, xr)
            h[k] = g
            H[k, IX], H[k, IY] = gx, gy
            k += 1
            g, gx, gy = row_fn(x12, y12, xr)
            h[k] = g
            H[k, IX], H[k, IY], H[k, IPSI] = gx, gy, D * (gy * c - gx * s)
            k += 1
        return h, H
    return kernel


rtof_kernel = _two_tx_kernel(_range_row)
aoa2_kernel = _two_tx_kernel(_bearing_row)


def pdoa_kernel(x, L, D, dt):
    """Δd_A = d11 − d12, Δd_B = d21 − d22 with TX2 = (x11 + D, y11) (000 eq. 6, 19)."""
    x11, y11 = float(x[IX]), float(x[IY])
    h = np.empty(2)
    H = np.zeros((2, NX))
    for k, xr in enumerate((0.0, L)):
        d1, gx1, gy1 = _range_row(x11, y11, xr)
        d2, gx2, gy2 = _range_row(x11 + D, y11, xr)
        h[k] = d1 - d2
        H[k, IX], H[k, IY] = gx1 - gx2, gy1 - gy2
    return h, H


def aoa1_kernel(x, L, D, dt, offset=None):
    """AoA1 (000 eq. 12-13, 24) through the back-step map (module docstring); ``offset`` (6,) is subtracted from
    the back-stepped previous state (F⁻¹ u of a known input), which leaves H unchanged."""
    x11, y11, vx, vy = float(x[IX]), float(x[IY]), float(x[IVX]), float(x[IVY])
    psi_p = float(x[IPSI]) - dt * float(x[IOMEGA])
    xa, ya = x11 - dt * vx, y11 - dt * vy
    if offset is not None:
        xa, ya, psi_p = xa - float(offset[IX]), ya - float(offset[IY]), psi_p - float(offset[IPSI])
    c, s = math.cos(psi_p), math.sin(psi_p)
    # TX2(t) of the AoA1 model: TX2(t−Δt) moved rigidly with TX1 (constant heading)
    pts = ((xa, ya), (x11, y11), (xa + D * c, ya + D * s), (x11 + D * c, y11 + D * s))
    h = np.empty(6)
    H = np.zeros((6, NX))
    for row, (px, py) in enumerate(pts):
        g, gx, gy = _bearing_row(px, py, 0.0)
        h[row] = g
        H[row, IX], H[row, IY] = gx, gy
        if row in (0, 2):                       # previous instant: x − v dt
            H[row, IVX], H[row, IVY] = -dt * gx, -dt * gy
        if row in (2, 3):                       # TX2 through ψ(t − Δt) = ψ − ω dt
            gp = D * (gy * c - gx * s)
            H[row, IPSI], H[row, IOMEGA] = gp, -dt * gp
    dx, dy = x11 - xa, y11 - ya                 # = v Δt (+ the offset's displacement)
    s2 = dx * dx + dy * dy
    sv = math.sqrt(s2)
    h[4] = math.atan2(dx, dy)
    h[5] = sv
    H[4, IVX], H[4, IVY] = dt * dy / s2, -dt * dx / s2
    H[5, IVX], H[5, IVY] = dt * dx / sv, dt * dy / sv
    return h, H


def _wrap_pi(a):
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def rtof_batch(X, L, D, dt):
    """h of :data:`rtof_kernel` on a stack of states (n, 6) → (n, 4)."""
    x1, y1 = X[:, IX], X[:, IY]
    x2, y2 = x1 + D * np.cos(X[:, IPSI]), y1 + D * np.sin(X[:, IPSI])
    return np.stack([np.hypot(x1, y1), np.hypot(x2, y2), np.hypot(x1 - L, y1), np.hypot(x2 - L, y2)], axis=1)


def aoa2_batch(X, L, D, dt):
    """h of :data:`aoa2_kernel` on a stack of states (n, 6) → (n, 4)."""
    x1, y1 = X[:, IX], X[:, IY]
    x2, y2 = x1 + D * np.cos(X[:, IPSI]), y1 + D * np.sin(X[:, IPSI])
    return np.stack([np.arctan2(y1, x1), np.arctan2(y2, x2), np.arctan2(y1, x1 - L), np.arctan2(y2, x2 - L)],
                    axis=1)


def pdoa_batch(X, L, D, dt):
    """h of :func:`pdoa_kernel` on a stack of states (n, 6) → (n, 2)."""
    x1, y1 = X[:, IX], X[:, IY]
    return np.stack([np.hypot(x1, y1) - np.hypot(x1 + D, y1),
                     np.hypot(x1 - L, y1) - np.hypot(x1 - L + D, y1)], axis=1)


def aoa1_batch(X, L, D, dt, offset=None):
    """h of :func:`aoa1_kernel` on a stack of states (n, 6) → (n, 6)."""
    x1, y1, vx, vy = X[:, IX], X[:, IY], X[:, IVX], X[:, IVY]
    psi_p = X[:, IPSI] - dt * X[:, IOMEGA]
    xa, ya = x1 - dt * vx, y1 - dt * vy
    if offset is not None:
        xa, ya, psi_p = xa - offset[IX], ya - offset[IY], psi_p - offset[IPSI]
    c, s = D * np.cos(psi_p), D * np.sin(psi_p)
    return np.stack([np.arctan2(ya, xa), np.arctan2(y1, x1), np.arctan2(ya + s, xa + c), np.arctan2(y1 + s, x1 + c),
                     np.arctan2(x1 - xa, y1 - ya), np.hypot(x1 - xa, y1 - ya)], axis=1)


# ---------------------------------------------------------------------------------------------------------------
# registry


def _model_factory(class_name: str, uses_D: bool) -> Callable[[float, float], object]:
    def build(L: float, D: float):
        from measurement import geometry
        cls = getattr(geometry, class_name)
        if class_name == "AoA1":
            return cls()
        return cls(L, D) if uses_D else cls(L)
    build.__name__ = f"build_{class_name}"
    return build


def _procedure_factory(name: str) -> Callable[..., object]:
    def build(**options):
        from measurement.procedures import get_procedure
        return get_procedure(name, **options)
    build.__name__ = f"build_{name}_procedure"
    return build


@dataclass(frozen=True)
class MethodSpec:
    """One localization method as the tracker sees it.

    Attributes
    ----------
    name : str
        Registry name (``"pdoa"``, ``"rtof"``, ``"aoa2"``, ``"aoa1"``).
    model_factory : callable (L, D) -> observation model
        Builds the :mod:`measurement.geometry` model (``h``, ``jacobian``, ``observation_names``, ``angular``).
    procedure_factory : callable (**options) -> Procedure
        Builds the signal-level measurement procedure (:mod:`measurement.procedures`).
    parameters : callable (X (n, 6), D, dt) -> (P (n, p), ∂P/∂x (n, p, 6))
        State → P map and its Jacobian.
    invalid_scenarios : Mapping[str, str]
        Scenario name → why the method's assumptions fail there (000 Section IV).
    requires_parallel : bool
        The model assumes ψ ≡ 0 (PDoA): a matched truth needs ψ = ω = 0 and ``q_yaw = 0``.
    requires_constant_heading : bool
        The model assumes a constant ψ over Δt (AoA1): a matched truth needs ω = 0 and ``q_yaw = 0``.
    requires_no_sideslip : bool
        The procedure's odometry assumes each vehicle moves along its heading (AoA1, 000 eq. 11): a matched truth
        needs ``q_lat = 0`` and a relative velocity along the target's heading.
    previous_instant : bool
        P holds positions at the previous step (AoA1): the true P takes them from the previous true state.
    snapshot_columns : tuple[int, ...]
        Where P sits in the common snapshot vector S = [x11(t−Δt), y11(t−Δt), x11(t), y11(t), x12(t−Δt),
        y12(t−Δt), x12(t), y12(t)] used to add Fisher informations of a fusion (:mod:`tracking.studies.run`).
    kernel : callable (x (6,), L, D, dt) -> (h (m,), H (m, 6)), optional
        Fast single-state h and H (the EKF's per-step call); the model composition is used if None.
    batch_h : callable (X (n, 6), L, D, dt) -> (n, m), optional
        Fast h on a stack of states (the UKF's sigma points); the model composition is used if None.
    """

    name: str
    model_factory: Callable[[float, float], object]
    procedure_factory: Callable[..., object]
    parameters: Callable[[np.ndarray, float, float], tuple[np.ndarray, np.ndarray]]
    invalid_scenarios: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))
    requires_parallel: bool = False
    requires_constant_heading: bool = False
    requires_no_sideslip: bool = False
    previous_instant: bool = False
    snapshot_columns: tuple[int, ...] = ()
    kernel: Callable | None = None
    batch_h: Callable | None = None

    def validity_in(self, scenario: str) -> tuple[bool, str]:
        """(valid, reason) of this method in a named scenario (reason '' when valid)."""
        reason = self.invalid_scenarios.get(scenario, "")
        return (not reason), reason


_NOT_PARALLEL = ("000 Section IV: PDoA assumes longitudinally parallel vehicles (TX2 = TX1 + (D, 0)); the target "
                 "is not parallel to the ego in this scenario, so PDoA is biased and its CRLB does not apply")
_HEADING_CHANGES = ("000 Section IV: AoA1 assumes a constant relative heading over Δt (000 eq. 12-13); the target "
                    "changes heading during the lane change, so AoA1 is biased and its CRLB does not apply")
_VEHICLE_ONLY = "vehicle method: the robot scenario has no target vehicle (use the SIMO RSS method)"

BUILTIN_METHODS: Mapping[str, MethodSpec] = MappingProxyType({
    "pdoa": MethodSpec("pdoa", _model_factory("PDoA", True), _procedure_factory("pdoa"), pdoa_parameters,
                       MappingProxyType({"join": _NOT_PARALLEL, "lane-change": _NOT_PARALLEL,
                                         "robot": _VEHICLE_ONLY}),
                       requires_parallel=True, snapshot_columns=(2, 3), kernel=pdoa_kernel, batch_h=pdoa_batch),
    "rtof": MethodSpec("rtof", _model_factory("RToF", False), _procedure_factory("rtof"), two_tx_parameters,
                       MappingProxyType({"robot": _VEHICLE_ONLY}), snapshot_columns=(2, 3, 6, 7),
                       kernel=rtof_kernel, batch_h=rtof_batch),
    "aoa2": MethodSpec("aoa2", _model_factory("AoA2", False), _procedure_factory("aoa2"), two_tx_parameters,
                       MappingProxyType({"robot": _VEHICLE_ONLY}), snapshot_columns=(2, 3, 6, 7),
                       kernel=aoa2_kernel, batch_h=aoa2_batch),
    "aoa1": MethodSpec("aoa1", _model_factory("AoA1", False), _procedure_factory("aoa1"), aoa1_parameters,
                       MappingProxyType({"lane-change": _HEADING_CHANGES, "robot": _VEHICLE_ONLY}),
                       requires_constant_heading=True, requires_no_sideslip=True, previous_instant=True,
                       snapshot_columns=(0, 1, 2, 3, 4, 5), kernel=aoa1_kernel, batch_h=aoa1_batch),
})
"""The vehicle methods of 000. The robot's ``rss`` method (001/002) has its own state and is registered by its
module; any mapping of name → :class:`MethodSpec` can be passed as ``registry``."""


def method_names(name: str) -> tuple[str, ...]:
    """Split a method or fusion name (``"rtof+aoa2"``) into its members, rejecting empty or repeated members."""
    if not isinstance(name, str) or not name:
        raise TrackingError(f"method must be a non-empty string such as 'rtof' or 'rtof+aoa2', got {name!r}")
    parts = tuple(p.strip().lower() for p in name.split("+"))
    if any(not p for p in parts) or len(set(parts)) != len(parts):
        raise TrackingError(f"method {name!r}: members must be non-empty and distinct, e.g. 'rtof+aoa2'")
    return parts


def get_method(name: str, registry: Mapping[str, MethodSpec] = BUILTIN_METHODS) -> MethodSpec:
    """The :class:`MethodSpec` of one method name; unknown names list the valid ones."""
    key = name.strip().lower() if isinstance(name, str) else name
    try:
        return registry[key]
    except (KeyError, TypeError):
        raise TrackingError(f"method must be one of {sorted(registry)} (or a fusion such as 'rtof+aoa2'), "
                            f"got {name!r}") from None


def check_scenario(method: str, scenario: str, registry: Mapping[str, MethodSpec] = BUILTIN_METHODS
                   ) -> tuple[bool, str]:
    """(valid, reason) for a method or fusion in a named scenario; a fusion is invalid if any member is."""
    reasons = []
    for part in method_names(method):
        ok, why = get_method(part, registry).validity_in(scenario)
        if not ok:
            reasons.append(f"{part}: {why}")
    return (not reasons), "; ".join(reasons)


# ---------------------------------------------------------------------------------------------------------------
# the tracker's measurement function


@dataclass(frozen=True)
class ObservationFunction:
    """h(x) = stacked G_i(P_i(x)) of one method or a fusion, with H = ∂h/∂x.

    Build with :func:`observation_function`. ``h`` / ``jacobian`` accept a state (6,) or a stack (n, 6).

    Attributes
    ----------
    name : str
        ``"rtof"`` or ``"rtof+aoa2"``.
    methods : tuple[str, ...]
    models : tuple
        The :mod:`measurement.geometry` models, one per member.
    observation_names : tuple[str, ...]
        Member-prefixed for a fusion (``"rtof.d11"``), the model's names otherwise.
    angular : (m,) bool
    slices : tuple[slice, ...]
        Where each member's observations sit in the stacked vector.
    L, D, dt : float
    """

    name: str
    methods: tuple[str, ...]
    models: tuple
    specs: tuple
    observation_names: tuple[str, ...]
    angular: np.ndarray
    slices: tuple
    L: float
    D: float
    dt: float

    @property
    def n_obs(self) -> int:
        return len(self.observation_names)

    @property
    def _single_kernel(self):
        """The one member's kernel when there is a single member with a kernel (the per-step fast path)."""
        if len(self.specs) == 1 and self.specs[0].kernel is not None:
            return self.specs[0].kernel
        return None

    @property
    def any_angular(self) -> bool:
        return bool(np.any(self.angular))

    def parameters(self, X) -> tuple[np.ndarray, ...]:
        """Each member's P(x), (p,) or (n, p)."""
        Xs, single = _as_states(X)
        out = tuple(spec.parameters(Xs, self.D, self.dt)[0] for spec in self.specs)
        return tuple(P[0] for P in out) if single else out

    def h(self, X) -> np.ndarray:
        """h(x) through the observation models (validated), (m,) or (n, m) [m or rad]."""
        Xs, single = _as_states(X)
        G = np.concatenate([model.h(spec.parameters(Xs, self.D, self.dt)[0])
                            for spec, model in zip(self.specs, self.models)], axis=1)
        return G[0] if single else G

    def h_batch(self, X: np.ndarray, offset=None) -> np.ndarray:
        """h on a stack of states (n, 6) → (n, m) by the fast kernels (no validation; the UKF's sigma points).

        ``offset`` (6,): known shift of the previous state (F⁻¹ u of a known input), used by members whose P holds
        the previous instant (AoA1); ignored by the others.
        """
        out = []
        for spec, model in zip(self.specs, self.models):
            if spec.batch_h is not None:
                if spec.previous_instant and offset is not None:
                    out.append(spec.batch_h(X, self.L, self.D, self.dt, offset))
                else:
                    out.append(spec.batch_h(X, self.L, self.D, self.dt))
            else:
                out.append(model.h(spec.parameters(X, self.D, self.dt)[0]))
        return out[0] if len(out) == 1 else np.concatenate(out, axis=1)

    def jacobian(self, X) -> np.ndarray:
        """H = ∂h/∂x = ∂G/∂P · ∂P/∂x, (m, 6) or (n, m, 6)."""
        Xs, single = _as_states(X)
        blocks = []
        for spec, model in zip(self.specs, self.models):
            P, dP = spec.parameters(Xs, self.D, self.dt)
            blocks.append(np.einsum("nmp,npx->nmx", model.jacobian(P), dP))
        H = np.concatenate(blocks, axis=1)
        return H[0] if single else H

    def h_and_jacobian(self, x, offset=None) -> tuple[np.ndarray, np.ndarray]:
        """(h (m,), H (m, 6)) at one state by the fast kernels (the EKF's per-step call; no validation).

        ``offset`` as in :meth:`h_batch`.
        """
        fast = self._single_kernel
        if fast is not None:
            if offset is None or not self.specs[0].previous_instant:
                return fast(x, self.L, self.D, self.dt)
            return fast(x, self.L, self.D, self.dt, offset)
        hs, Hs = [], []
        for spec, model in zip(self.specs, self.models):
            if spec.kernel is not None:
                if spec.previous_instant and offset is not None:
                    h, H = spec.kernel(x, self.L, self.D, self.dt, offset)
                else:
                    h, H = spec.kernel(x, self.L, self.D, self.dt)
            else:
                P, dP = spec.parameters(np.asarray(x, dtype=float).reshape(1, NX), self.D, self.dt)
                h, H = model.h(P)[0], model.jacobian(P)[0] @ dP[0]
            hs.append(h)
            Hs.append(H)
        if len(hs) == 1:
            return hs[0], Hs[0]
        return np.concatenate(hs), np.concatenate(Hs, axis=0)

    def model_h_and_jacobian(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(h, H) at one state through the validated observation models (reference for the kernels)."""
        return self.h(x), self.jacobian(x)

    def residual(self, z, zhat) -> np.ndarray:
        """z − ẑ with the angular entries wrapped to (−π, π]; shapes (..., m) broadcast."""
        r = np.asarray(z, dtype=float) - np.asarray(zhat, dtype=float)
        if self.any_angular:
            r[..., self.angular] = wrap(r[..., self.angular])
        return r

    def member(self, method: str) -> ObservationFunction:
        """The single-method observation function of one member of a fusion."""
        if method not in self.methods:
            raise TrackingError(f"method must be one of the members {list(self.methods)}, got {method!r}")
        k = self.methods.index(method)
        return _single(self.specs[k], self.models[k], self.L, self.D, self.dt)


def _single(spec: MethodSpec, model, L: float, D: float, dt: float) -> ObservationFunction:
    m = len(model.observation_names)
    return ObservationFunction(
        name=spec.name, methods=(spec.name,), models=(model,), specs=(spec,),
        observation_names=tuple(model.observation_names), angular=np.asarray(model.angular, dtype=bool),
        slices=(slice(0, m),), L=L, D=D, dt=dt)


def observation_function(method: str, L: float, D: float, dt: float,
                         registry: Mapping[str, MethodSpec] = BUILTIN_METHODS) -> ObservationFunction:
    """The tracker's measurement function for a method or a fusion (``"rtof+aoa2"``).

    Parameters
    ----------
    method : str
        A name of ``registry`` or several joined by ``+``.
    L, D : float [m]
        Ego receiver / target transmitter separations (> 0).
    dt : float [s]
        Time step (AoA1's Δt; > 0).
    """
    for name, value in (("L", L), ("D", D), ("dt", dt)):
        if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value > 0):
            raise TrackingError(f"{name} must be finite and > 0, got {value!r}")
    L, D, dt = float(L), float(D), float(dt)
    parts = method_names(method)
    specs = tuple(get_method(p, registry) for p in parts)
    models = tuple(spec.model_factory(L, D) for spec in specs)
    if len(parts) == 1:
        return _single(specs[0], models[0], L, D, dt)
    names, angular, slices, start = [], [], [], 0
    for spec, model in zip(specs, models):
        m = len(model.observation_names)
        names += [f"{spec.name}.{o}" for o in model.observation_names]
        angular += list(model.angular)
        slices.append(slice(start, start + m))
        start += m
    return ObservationFunction(
        name="+".join(parts), methods=parts, models=models, specs=specs, observation_names=tuple(names),
        angular=np.asarray(angular, dtype=bool), slices=tuple(slices), L=L, D=D, dt=dt)
