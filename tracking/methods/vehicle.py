"""The four vehicle methods of 000: state → P maps and their :class:`MethodSpec` (kernels: :mod:`.kernels`).

A tracker is *tightly coupled*: its measurement function is the method's observation model G (000 eq. 6, 8, 10,
12-13, in :mod:`measurement.geometry`) evaluated at the parameter vector P(x) built from the tracking state x of
:mod:`tracking.models.vehicle`, so h(x) = G(P(x)) and H = ∂G/∂P · ∂P/∂x. R at each step is diag(σ_w²) from the
procedure's
sampled variances (:mod:`tracking.studies.tracked_run`).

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
shift-register augmentation of :mod:`tracking.models.delayed_state` (stochastic cloning, Roumeliotis & Burdick 2002):
x_aug = [x_k; S x_{k−1}; …; S x_{k−d}] with S selecting :data:`AOA1_CLONE` = (x11, y11, ψ), and
:data:`tracking.methods.kernels.AOA1_DELAYED` evaluates 000 eq. (12)-(13) at P = [TX1(t−Δt), TX1(t), TX2(t−Δt)] with
TX1(t−Δt) = (x11, y11) of the clone, TX2(t−Δt) = TX1(t−Δt) + D (cos ψ_p, sin ψ_p) and TX1(t) from x_k, with both
Jacobians (derived there, tested by finite differences). Nothing is approximated: the clone is the earlier state,
its covariance and cross-covariance come from the propagation. The first d steps have no AoA1 measurement
(predict-only). The AoA1 model's TX2(t) is TX2(t−Δt) moved with TX1 (constant heading over Δt), which is its own
assumption: in AoA1's valid geometry (ω = 0) it equals the state's TX2.

The filter's R adds the correlation of α̂ and d̂_tr (polar coordinates of one sensed displacement, 000 eq. 11:
:meth:`measurement.procedures.aoa1.AoA1Procedure.correlation`), R = diag(σ_w) ρ diag(σ_w); the snapshot CRLB keeps
000 eq. (17)'s independent observations.

The 6-state map :func:`aoa1_parameters` (TX1(t−Δt) = TX1 − v Δt, ψ(t−Δt) = ψ − ω Δt: the deterministic back-step
F⁻¹ over Δt) and its kernel :data:`tracking.methods.kernels.AOA1` remain for the position fix of the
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

from collections.abc import Mapping
from types import MappingProxyType

import numpy as np

from measurement.geometry import AoA1, AoA2, PDoA, RToF
from measurement.procedures import get_procedure
from tracking.methods.kernels import AOA1, AOA1_CLONE, AOA1_DELAYED, AOA2, PDOA, RTOF
from tracking.methods.spec import MethodSpec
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
                       model_factory=PDoA.from_separations, procedure_factory=procedure_factory("pdoa"),
                       parameters=pdoa_parameters, parameters_from_tx=pdoa_from_tx, style=STYLES["pdoa"],
                       invalid_scenarios={"join": _NOT_PARALLEL, "lane-change": _NOT_PARALLEL},
                       requires_parallel=True, snapshot_names=TX1_NOW, kernel=PDOA),
    "rtof": MethodSpec("rtof", description="round-trip flight time, a two-leg transponder per link (000 eq. 7-8)",
                       model_factory=RToF.from_separations, procedure_factory=procedure_factory("rtof"),
                       parameters=two_tx_parameters, parameters_from_tx=two_tx_from_tx, style=STYLES["rtof"],
                       snapshot_names=TX1_NOW + TX2_NOW,
                       kernel=RTOF),
    "aoa2": MethodSpec("aoa2", description="angles of arrival at two quadrant receivers (000 eq. 9-10)",
                       model_factory=AoA2.from_separations, procedure_factory=procedure_factory("aoa2"),
                       parameters=two_tx_parameters, parameters_from_tx=two_tx_from_tx, style=STYLES["aoa2"],
                       snapshot_names=TX1_NOW + TX2_NOW,
                       kernel=AOA2),
    "aoa1": MethodSpec("aoa1", description="angles at one receiver at two instants with odometry (000 eq. 11-13)",
                       model_factory=AoA1.from_separations, procedure_factory=procedure_factory("aoa1"),
                       parameters=aoa1_parameters, true_parameters=aoa1_true_parameters,
                       parameters_from_tx=aoa1_from_tx, style=STYLES["aoa1"],
                       invalid_scenarios={"lane-change": _HEADING_CHANGES},
                       requires_constant_heading=True, requires_no_sideslip=True, previous_instant=True,
                       snapshot_names=TX1_PREV + TX1_NOW + TX2_PREV, kernel=AOA1, delayed_kernel=AOA1_DELAYED,
                       clone=AOA1_CLONE),
})
"""The vehicle methods of 000, in the order the CLI lists them."""

