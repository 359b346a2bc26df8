"""The four vehicle methods of 000: state → P maps, fast kernels and their :class:`MethodSpec`.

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
          and t+Δt → t: the tracker's current step is the later instant), Δt = d steps (``--aoa1-dt``,
          :data:`tracking.studies.config.DEFAULT_AOA1_DT`).

AoA1 as a delayed-state filter (exact)
--------------------------------------
The measurement at step k is a function of two states, h(x_k, x_{k−d}); x_{k−d} given x_k is random (the process
noise between the instants) and its error is correlated with that of x_k. The tracker therefore runs on the
shift-register augmentation of :mod:`tracking.models.delayed` (stochastic cloning, Roumeliotis & Burdick 2002):
x_aug = [x_k; S x_{k−1}; …; S x_{k−d}] with S selecting :data:`AOA1_CLONE` = (x11, y11, ψ), and
:func:`aoa1_delayed_kernel` evaluates 000 eq. (12)-(13) at P = [TX1(t−Δt), TX1(t), TX2(t−Δt)] with
TX1(t−Δt) = (x11, y11) of the clone, TX2(t−Δt) = TX1(t−Δt) + D (cos ψ_p, sin ψ_p) and TX1(t) from x_k, with both
Jacobians (derived there, tested by finite differences). Nothing is approximated: the clone is the earlier state,
its covariance and cross-covariance come from the propagation. The first d steps have no AoA1 measurement
(predict-only). The AoA1 model's TX2(t) is TX2(t−Δt) moved with TX1 (constant heading over Δt), which is its own
assumption: in AoA1's valid geometry (ω = 0) it equals the state's TX2.

The filter's R adds the correlation of α̂ and d̂_tr (polar coordinates of one sensed displacement, 000 eq. 11:
:meth:`measurement.procedures.aoa1.AoA1Procedure.correlation`), R = diag(σ_w) ρ diag(σ_w); the snapshot CRLB keeps
000 eq. (17)'s independent observations.

The 6-state map :func:`aoa1_parameters` (TX1(t−Δt) = TX1 − v Δt, ψ(t−Δt) = ψ − ω Δt: the deterministic back-step
F⁻¹ over Δt) and its kernels :func:`aoa1_kernel` / :func:`aoa1_batch` remain for the position fix of the
(re)initiator and the loosely coupled filter, where a parameter map of the current state is needed; there the
back-step's error (covariance ≈ Δt³/3 · Σ_a for the position, and −a Δt²/2 for a relative acceleration a) is
an approximation.

Fusion: a name such as ``"rtof+aoa2"`` stacks the members' observations (in the order given) with a block-diagonal
R (independent noise between methods); its snapshot Fisher information is the sum of the members' (000 eq. 17
adds over independent observations).

The specs are registered by :mod:`tracking.methods.registry`; a new method is one more
:class:`~tracking.methods.spec.MethodSpec` passed to :func:`~tracking.methods.registry.register_method`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType

import numpy as np

from measurement import geometry
from measurement.procedures import get_procedure
from tracking.methods.spec import MethodSpec
from tracking.methods.vehicle_batch import aoa1_batch_kernel, aoa2_batch_kernel, pdoa_batch_kernel, rtof_batch_kernel
from tracking.models.vehicle import IOMEGA, IPSI, IVX, IVY, IX, IY, NX, tx_from_state

TX1_PREV = ("x11@prev", "y11@prev")
TX1_NOW = ("x11", "y11")
TX2_PREV = ("x12@prev", "y12@prev")
TX2_NOW = ("x12", "y12")
SNAPSHOT_ORDER = TX1_PREV + TX1_NOW + TX2_PREV + TX2_NOW
"""The vehicle snapshot vocabulary, in the order a fusion's snapshot vector takes it: S = [x11(t−Δt), y11(t−Δt),
x11(t), y11(t), x12(t−Δt), y12(t−Δt), x12(t), y12(t)]. The snapshot bound reports the tracked point (x11, y11)."""

STYLES = {
    "pdoa": {"color": "tab:purple", "label": "PDoA"},
    "rtof": {"color": "tab:blue", "label": "RToF"},
    "aoa2": {"color": "tab:green", "label": "AoA2"},
    "aoa1": {"color": "tab:orange", "label": "AoA1"},
}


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


AOA1_CLONE = (IX, IY, IPSI)
"""The state components AoA1's delayed-state filter clones: TX1 and ψ at t − Δt (:mod:`tracking.models.delayed`)."""


def aoa1_delayed_kernel(x, prev, L, D):
    """AoA1 (000 eq. 12-13, 24) on the pair (x_k, S x_{k−d}) of the delayed-state filter, with its Jacobians.

    ``prev`` = (x11, y11, ψ) at t − Δt (:data:`AOA1_CLONE`). P = [a, b, c] with a = TX1(t − Δt), b = TX1(t) from
    x_k, c = TX2(t − Δt) = a + D (cos ψ_p, sin ψ_p); the model's TX2(t) is e = c + (b − a) = b + D (cos ψ_p,
    sin ψ_p) (constant heading over Δt). With the bearing gradient g(p) = (−p_y, p_x)/|p|² (000 eq. 23a,
    corrected) and the displacement δ = b − a, s = |δ|:

    * θ11(t) = θ(a):            ∂/∂a = g(a);
    * θ11(t+Δt) = θ(b):         ∂/∂b = g(b);
    * θ12(t) = θ(c):            ∂/∂a = g(c), ∂/∂ψ_p = D g(c)·(−sin ψ_p, cos ψ_p);
    * θ12(t+Δt) = θ(e):         ∂/∂b = g(e), ∂/∂ψ_p = D g(e)·(−sin ψ_p, cos ψ_p);
    * α = atan2(δ_x, δ_y):      ∂/∂b = (δ_y, −δ_x)/s² = −∂/∂a;
    * d_tr = s:                 ∂/∂b = (δ_x, δ_y)/s = −∂/∂a.

    Returns
    -------
    h : (6,) [rad, m]
    H_now : (6, 6)
        ∂h/∂x_k (only x11, y11 enter).
    H_prev : (6, 3)
        ∂h/∂(x11, y11, ψ) at t − Δt.
    """
    xa, ya, psi_p = float(prev[0]), float(prev[1]), float(prev[2])
    xb, yb = float(x[IX]), float(x[IY])
    c, s = math.cos(psi_p), math.sin(psi_p)
    h = np.empty(6)
    Hn = np.zeros((6, NX))
    Hp = np.zeros((6, 3))
    g, gx, gy = _bearing_row(xa, ya, 0.0)
    h[0], Hp[0, 0], Hp[0, 1] = g, gx, gy
    g, gx, gy = _bearing_row(xb, yb, 0.0)
    h[1], Hn[1, IX], Hn[1, IY] = g, gx, gy
    g, gx, gy = _bearing_row(xa + D * c, ya + D * s, 0.0)
    h[2], Hp[2, 0], Hp[2, 1], Hp[2, 2] = g, gx, gy, D * (gy * c - gx * s)
    g, gx, gy = _bearing_row(xb + D * c, yb + D * s, 0.0)
    h[3], Hn[3, IX], Hn[3, IY], Hp[3, 2] = g, gx, gy, D * (gy * c - gx * s)
    dx, dy = xb - xa, yb - ya
    s2 = dx * dx + dy * dy
    sv = math.sqrt(s2)
    h[4], h[5] = math.atan2(dx, dy), sv
    if s2 == 0.0:
        # no displacement over Δt (the clones of a track's first steps equal its state): α has no gradient and
        # d_tr = |δ| none at 0; the rows stay 0 — the odometry is invalid there (000 eq. 13 needs d_tr > 0), so a
        # fusion that evaluates every member's h never uses them
        return h, Hn, Hp
    Hn[4, IX], Hn[4, IY] = dy / s2, -dx / s2
    Hn[5, IX], Hn[5, IY] = dx / sv, dy / sv
    Hp[4, 0], Hp[4, 1] = -dy / s2, dx / s2
    Hp[5, 0], Hp[5, 1] = -dx / sv, -dy / sv
    return h, Hn, Hp


def aoa1_delayed_batch(X, prev, L, D):
    """h of :func:`aoa1_delayed_kernel` on stacks: X (n, 6), prev (n, 3) → (n, 6)."""
    xa, ya, psi_p = prev[:, 0], prev[:, 1], prev[:, 2]
    xb, yb = X[:, IX], X[:, IY]
    c, s = D * np.cos(psi_p), D * np.sin(psi_p)
    dx, dy = xb - xa, yb - ya
    return np.stack([np.arctan2(ya, xa), np.arctan2(yb, xb), np.arctan2(ya + s, xa + c), np.arctan2(yb + s, xb + c),
                     np.arctan2(dx, dy), np.hypot(dx, dy)], axis=1)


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
    """h of :func:`aoa1_kernel` on a stack of states (n, 6) → (n, 6); ``offset`` (6,) or one per state (n, 6)."""
    x1, y1, vx, vy = X[:, IX], X[:, IY], X[:, IVX], X[:, IVY]
    psi_p = X[:, IPSI] - dt * X[:, IOMEGA]
    xa, ya = x1 - dt * vx, y1 - dt * vy
    if offset is not None:
        offset = np.asarray(offset, dtype=float)
        xa, ya, psi_p = xa - offset[..., IX], ya - offset[..., IY], psi_p - offset[..., IPSI]
    c, s = D * np.cos(psi_p), D * np.sin(psi_p)
    return np.stack([np.arctan2(ya, xa), np.arctan2(y1, x1), np.arctan2(ya + s, xa + c), np.arctan2(y1 + s, x1 + c),
                     np.arctan2(x1 - xa, y1 - ya), np.hypot(x1 - xa, y1 - ya)], axis=1)


def aoa1_true_parameters(X: np.ndarray, D: float, dt: float, lag: int = 1) -> np.ndarray:
    """AoA1's true P along a true state sequence: the earlier instant is the true state ``lag`` steps before
    (Δt = ``dt``; the back-step over Δt is only used at the first ``lag`` steps, which have no measurement)."""
    prev = np.empty_like(X)
    prev[lag:] = X[:-lag]
    prev[:lag] = X[:lag]
    prev[:lag, IX] -= dt * X[:lag, IVX]
    prev[:lag, IY] -= dt * X[:lag, IVY]
    prev[:lag, IPSI] -= dt * X[:lag, IOMEGA]
    tp = tx_from_state(prev, D)
    return np.concatenate([tp[:, 0], X[:, [IX, IY]], tp[:, 1]], axis=1)


# ---------------------------------------------------------------------------------------------------------------
# true P from a scenario's TX positions (n, 2, 2) (bound sweeps), paper ordering


def pdoa_from_tx(tx: np.ndarray, D: float) -> tuple[np.ndarray, np.ndarray]:
    """PDoA takes TX1 only (its model fixes TX2 = TX1 + (D, 0))."""
    return tx[:, 0, :].copy(), np.ones(tx.shape[0], dtype=bool)


def two_tx_from_tx(tx: np.ndarray, D: float) -> tuple[np.ndarray, np.ndarray]:
    """RToF, AoA2: [x11, y11, x12, y12]."""
    return tx.reshape(tx.shape[0], 4).copy(), np.ones(tx.shape[0], dtype=bool)


def aoa1_from_tx(tx: np.ndarray, D: float, lag: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """AoA1 stacks TX1 at t − Δt, TX1 at t and TX2 at t − Δt (000 eq. 24b with t − Δt, t in the roles of t,
    t + Δt), Δt = ``lag`` steps; the first ``lag`` steps have no earlier instant (``ok`` False)."""
    prev = np.concatenate([np.repeat(tx[:1], lag, axis=0), tx[:-lag]], axis=0)[:tx.shape[0]]
    ok = np.ones(tx.shape[0], dtype=bool)
    ok[:lag] = False
    return np.concatenate([prev[:, 0], tx[:, 0], prev[:, 1]], axis=1), ok


# ---------------------------------------------------------------------------------------------------------------
# the specs


def model_factory(class_name: str):
    """(L, D) → the :mod:`measurement.geometry` model ``class_name`` (PDoA takes L and D, AoA1 neither)."""
    cls = getattr(geometry, class_name)

    def build(L: float, D: float):
        if class_name == "AoA1":
            return cls()
        return cls(L, D) if class_name == "PDoA" else cls(L)
    build.__name__ = f"build_{class_name}"
    return build


def procedure_factory(name: str):
    """(**options) → the measurement procedure of 000 method ``name`` (:func:`measurement.procedures.get_procedure`)."""
    def build(**options):
        return get_procedure(name, **options)
    build.__name__ = f"build_{name}_procedure"
    return build


_NOT_PARALLEL = ("000 Section IV: PDoA assumes longitudinally parallel vehicles (TX2 = TX1 + (D, 0)); the target "
                 "is not parallel to the ego in this scenario, so PDoA is biased and its CRLB does not apply")
_HEADING_CHANGES = ("000 Section IV: AoA1 assumes a constant relative heading over Δt (000 eq. 12-13); the target "
                    "changes heading during the lane change, so AoA1 is biased and its CRLB does not apply")

VEHICLE_METHODS: Mapping[str, MethodSpec] = MappingProxyType({
    "pdoa": MethodSpec("pdoa", description="phase difference of arrival, two tones at each receiver (000 eq. 5-6)",
                       model_factory=model_factory("PDoA"), procedure_factory=procedure_factory("pdoa"),
                       parameters=pdoa_parameters, parameters_from_tx=pdoa_from_tx, style=STYLES["pdoa"],
                       invalid_scenarios={"join": _NOT_PARALLEL, "lane-change": _NOT_PARALLEL},
                       requires_parallel=True, snapshot_names=TX1_NOW, kernel=pdoa_kernel, batch_h=pdoa_batch,
                       batch_kernel=pdoa_batch_kernel),
    "rtof": MethodSpec("rtof", description="round-trip flight time, a two-leg transponder per link (000 eq. 7-8)",
                       model_factory=model_factory("RToF"), procedure_factory=procedure_factory("rtof"),
                       parameters=two_tx_parameters, parameters_from_tx=two_tx_from_tx, style=STYLES["rtof"],
                       snapshot_names=TX1_NOW + TX2_NOW,
                       kernel=rtof_kernel, batch_h=rtof_batch, batch_kernel=rtof_batch_kernel),
    "aoa2": MethodSpec("aoa2", description="angles of arrival at two quadrant receivers (000 eq. 9-10)",
                       model_factory=model_factory("AoA2"), procedure_factory=procedure_factory("aoa2"),
                       parameters=two_tx_parameters, parameters_from_tx=two_tx_from_tx, style=STYLES["aoa2"],
                       snapshot_names=TX1_NOW + TX2_NOW,
                       kernel=aoa2_kernel, batch_h=aoa2_batch, batch_kernel=aoa2_batch_kernel),
    "aoa1": MethodSpec("aoa1", description="angles at one receiver at two instants with odometry (000 eq. 11-13)",
                       model_factory=model_factory("AoA1"), procedure_factory=procedure_factory("aoa1"),
                       parameters=aoa1_parameters, true_parameters=aoa1_true_parameters,
                       parameters_from_tx=aoa1_from_tx, style=STYLES["aoa1"],
                       invalid_scenarios={"lane-change": _HEADING_CHANGES},
                       requires_constant_heading=True, requires_no_sideslip=True, previous_instant=True,
                       snapshot_names=TX1_PREV + TX1_NOW + TX2_PREV, kernel=aoa1_kernel, batch_h=aoa1_batch,
                       batch_kernel=aoa1_batch_kernel,
                       delayed_kernel=aoa1_delayed_kernel, delayed_batch_h=aoa1_delayed_batch,
                       clone=AOA1_CLONE),
})
"""The vehicle methods of 000, in the order the CLI lists them."""

