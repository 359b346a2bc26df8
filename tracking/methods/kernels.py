"""The vehicle methods' observation kernels: h(x) = G(P(x)) and H = ∂h/∂x straight from the tracking state.

One kernel per method, written once over stacks of states X (…, 6): a single state (6,) is evaluated with the
``math`` functions on Python floats (:data:`measurement.geometry.base.SCALAR`, the filters' per-step call, where
numpy's per-call overhead would be most of the cost), a stack with numpy (:data:`measurement.geometry.base.ARRAY`,
a Monte Carlo chunk's linearisation, a UKF's sigma points); the formulas are the same lines. The observation
itself — each link's value and gradient — is the geometry model's (:data:`measurement.geometry.base.RANGE` /
``BEARING`` in the link order :data:`measurement.geometry.per_link.LINKS`, :func:`measurement.geometry.pdoa.
pdoa_rows`, :func:`measurement.geometry.aoa1.aoa1_rows`); what a kernel adds is the state → P map of
:mod:`tracking.methods.vehicle` and its chain rule, placed into the sparse H without a matrix product and without
the models' input checks (``tests/tracking/test_methods.py`` compares each kernel with the checked composition
G(P(x)), ∂G/∂P · ∂P/∂x, and with finite differences).

State x = [x11, y11, vx, vy, ψ, ω] (:mod:`tracking.models.vehicle`):

* PDoA (000 eq. 6, 19): P = [x11, y11]; ψ and ω do not enter.
* RToF, AoA2 (000 eq. 8/21, 10/23): P = [TX1, TX2], TX2 = TX1 + D (cos ψ, sin ψ) (000 eq. 20b), so a TX2 row's
  ∂/∂ψ = D (−sin ψ, cos ψ) · ∇g.
* AoA1 (000 eq. 12-13, 24) from TX1 at the earlier instant a, TX1 now b and the earlier heading ψ_p, with
  TX2 c = a + D (cos ψ_p, sin ψ_p) and e = b + D (cos ψ_p, sin ψ_p) (constant heading over Δt). Two maps give
  (a, ψ_p): :data:`AOA1` the back-step a = b − v Δt, ψ_p = ψ − ω Δt of the current state (minus a known input's
  ``offset``), :data:`AOA1_DELAYED` the clone S x_{k−d} of a delayed-state filter (:mod:`tracking.models.delayed_state`,
  exact; :mod:`tracking.methods.delayed_observation`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np

from measurement.geometry.aoa1 import aoa1_rows
from measurement.geometry.base import ARRAY, BEARING, RANGE, SCALAR, Link, bearing_and_gradient
from measurement.geometry.pdoa import pdoa_rows
from measurement.geometry.per_link import LINKS
from tracking.models.vehicle import IOMEGA, IPSI, IVX, IVY, IX, IY, NX

AOA1_CLONE = (IX, IY, IPSI)
"""The state components AoA1's delayed-state filter clones: TX1 and ψ at t − Δt
(:mod:`tracking.models.delayed_state`)."""


@dataclass(frozen=True)
class StateKernel:
    """A method's h and H = ∂h/∂x on a state (nx,) or a stack (…, nx) of float arrays, no input checks.

    Attributes
    ----------
    h : callable (X, L, D, dt, offset=None) -> (m,) or (…, m)
        h(X) [m or rad]. ``offset`` (nx,) or (…, nx): a known shift of the previous state (F⁻¹ u of a known
        input), used by a method whose P holds the previous instant, ignored by the others.
    h_and_jacobian : callable (X, L, D, dt, offset=None) -> (h (…, m), H (…, m, nx))
    """

    h: Callable
    h_and_jacobian: Callable


@dataclass(frozen=True)
class DelayedKernel:
    """A previous-instant method's h on the current state and a clone of the earlier one, no input checks.

    Attributes
    ----------
    h : callable (X, prev, L, D) -> (m,) or (…, m)
        X (nx,) or (…, nx) the current state, prev (c,) or (…, c) the clone S x_{k−d}.
    h_and_jacobian : callable (X, prev, L, D) -> (h, H_now (…, m, nx), H_prev (…, m, c))
    columns : callable (X, prev, L, D) -> (h (k, m), [H_now, H_prev] (k, m, nx + c)), optional
        The same on a stack (k, nx), (k, c), both Jacobians in one array (a delayed-state filter's columns,
        :meth:`tracking.methods.delayed_observation.DelayedObservation.h_and_jacobian_columns`).
    """

    h: Callable
    h_and_jacobian: Callable
    columns: Callable | None = None


def _kernel(cls, evaluate):
    """``cls`` (:class:`StateKernel` or :class:`DelayedKernel`) of the one function ``evaluate(gradient, …)``."""
    return cls(partial(evaluate, False), partial(evaluate, True))


def _split(X: np.ndarray) -> tuple:
    """(one state?, the elementwise functions, the entries of the last axis): floats for one state (nx,), arrays
    (…) for a stack (…, nx)."""
    if X.ndim == 1:
        return True, SCALAR, X.tolist()
    return False, ARRAY, (X.T if X.ndim == 2 else np.moveaxis(X, -1, 0))


def _values(h: list, single: bool) -> np.ndarray:
    """h (m,) from its entries for one state, (…, m) for a stack."""
    return np.array(h) if single else np.stack(h, axis=-1)


def _stacked(A: np.ndarray, k: int) -> np.ndarray:
    """An output (*shape, …) with its own k axes first — so that a row is written by plain indexing for one state
    and for a stack alike — as (…, *shape), contiguous."""
    if A.ndim == k:
        return A
    return np.ascontiguousarray(A.transpose(tuple(range(k, A.ndim)) + tuple(range(k))))


def _two_tx(link: Link) -> StateKernel:
    """RToF / AoA2: one ``link`` per TX j → RX i (:data:`LINKS`) at P = [TX1, TX2(ψ)] (module docstring)."""
    value, with_gradient = link.value, link.with_gradient

    def evaluate(gradient, X, L, D, dt, offset=None):
        single, ops, x = _split(X)
        c, s = ops.cos(x[IPSI]), ops.sin(x[IPSI])
        xs, ys = (x[IX], x[IX] + D * c), (x[IY], x[IY] + D * s)
        rx = (0.0, L)
        if not gradient:
            return _values([value(xs[j], ys[j], rx[i], ops) for j, i in LINKS], single)
        h = np.empty((4,) + X.shape[:-1])
        H = np.zeros((4, NX) + X.shape[:-1])
        for k, (j, i) in enumerate(LINKS):
            h[k], gx, gy = with_gradient(xs[j], ys[j], rx[i], ops)
            H[k, IX], H[k, IY] = gx, gy
            if j:
                H[k, IPSI] = D * (gy * c - gx * s)
        return (h, H) if single else (_stacked(h, 1), _stacked(H, 2))
    return _kernel(StateKernel, evaluate)


RTOF = _two_tx(RANGE)
"""RToF, 000 eq. (8), (21)."""

AOA2 = _two_tx(BEARING)
"""AoA2, 000 eq. (10), (23) ((23a) corrected)."""


def _pdoa(gradient, X, L, D, dt, offset=None):
    single, ops, x = _split(X)
    rows = pdoa_rows(x[IX], x[IY], L, D, ops, gradient)
    if not gradient:
        return _values(rows, single)
    h = np.empty((2,) + X.shape[:-1])
    H = np.zeros((2, NX) + X.shape[:-1])
    for k, row in enumerate(rows):
        h[k], H[k, IX], H[k, IY] = row
    return (h, H) if single else (_stacked(h, 1), _stacked(H, 2))


PDOA = _kernel(StateKernel, _pdoa)
"""PDoA, 000 eq. (6), (19), TX2 = (x11 + D, y11)."""


def _aoa1_rows(a, b, psi_p, D: float, ops, gradient: bool):
    """:func:`aoa1_rows` at TX1 (a, b) and TX2 (c, e) moved by D (cos ψ_p, sin ψ_p); also (cos ψ_p, sin ψ_p)."""
    c, s = ops.cos(psi_p), ops.sin(psi_p)
    pts = (a, b, (a[0] + D * c, a[1] + D * s), (b[0] + D * c, b[1] + D * s))
    return aoa1_rows(*pts, ops, gradient), c, s


def _aoa1(gradient, X, L, D, dt, offset=None):
    """AoA1 through the back-step a = b − v Δt, ψ_p = ψ − ω Δt (minus ``offset``): ∂a/∂(x11, y11) = 1,
    ∂a/∂v = −Δt, ∂ψ_p/∂ψ = 1, ∂ψ_p/∂ω = −Δt; α and d_tr depend on δ = b − a = v Δt only."""
    single, ops, x = _split(X)
    xa, ya = x[IX] - dt * x[IVX], x[IY] - dt * x[IVY]
    psi_p = x[IPSI] - dt * x[IOMEGA]
    if offset is not None:
        o = _split(np.asarray(offset, dtype=float))[2]                # (nx,) or one per state
        xa, ya, psi_p = xa - o[IX], ya - o[IY], psi_p - o[IPSI]
    rows, c, s = _aoa1_rows((xa, ya), (x[IX], x[IY]), psi_p, D, ops, gradient)
    if not gradient:
        return _values(rows, single)
    h = np.empty((6,) + X.shape[:-1])
    H = np.zeros((6, NX) + X.shape[:-1])
    for row, (g, gx, gy) in enumerate(rows[:4]):          # θ(a), θ(b), θ(c), θ(e)
        h[row], H[row, IX], H[row, IY] = g, gx, gy
        if row in (0, 2):                                   # the earlier instant: x − v Δt
            H[row, IVX], H[row, IVY] = -dt * gx, -dt * gy
        if row in (2, 3):                                   # TX2 through ψ_p = ψ − ω Δt
            gp = D * (gy * c - gx * s)
            H[row, IPSI], H[row, IOMEGA] = gp, -dt * gp
    for row in (4, 5):                                      # α, d_tr: ∂/∂v = −Δt ∂/∂a = Δt ∂/∂b
        h[row], gx, gy = rows[row]
        H[row, IVX], H[row, IVY] = dt * gx, dt * gy
    return (h, H) if single else (_stacked(h, 1), _stacked(H, 2))


AOA1 = _kernel(StateKernel, _aoa1)
"""AoA1 on the current state by the constant-velocity back-step (the (re)initiator's position fix and the loosely
coupled filter, where it is an approximation: :mod:`tracking.methods.vehicle`)."""


def _aoa1_delayed(gradient, X, prev, L, D):
    """AoA1 on (x_k, S x_{k−d}), S = :data:`AOA1_CLONE`: a = (x11, y11) and ψ_p of the clone, b of x_k.

    With the bearing gradient g(p) = (−p_y, p_x)/|p|² (000 eq. 23a, corrected), u = D (−sin ψ_p, cos ψ_p) and the
    displacement δ = b − a, s = |δ|:

    * θ11(t) = θ(a):            ∂/∂a = g(a);
    * θ11(t+Δt) = θ(b):         ∂/∂b = g(b);
    * θ12(t) = θ(c):            ∂/∂a = g(c), ∂/∂ψ_p = g(c)·u;
    * θ12(t+Δt) = θ(e):         ∂/∂b = g(e), ∂/∂ψ_p = g(e)·u;
    * α = atan2(δ_x, δ_y):      ∂/∂b = (δ_y, −δ_x)/s² = −∂/∂a;
    * d_tr = s:                 ∂/∂b = (δ_x, δ_y)/s = −∂/∂a.

    A stack (k, 6) with its Jacobian goes through :func:`_aoa1_delayed_stack` (the same formulas on the four
    bearings at once).
    """
    if gradient and X.ndim == 2:
        h, H = _aoa1_delayed_columns(X, prev, L, D)
        return h, H[:, :, :NX], H[:, :, NX:]
    single, ops, x = _split(X)
    p = _split(prev)[2]
    rows, c, s = _aoa1_rows((p[0], p[1]), (x[IX], x[IY]), p[2], D, ops, gradient)
    if not gradient:
        return _values(rows, single)
    h = np.empty((6,) + X.shape[:-1])
    Hn = np.zeros((6, NX) + X.shape[:-1])
    Hp = np.zeros((6, 3) + X.shape[:-1])
    (h[0], Hp[0, 0], Hp[0, 1]), (h[1], Hn[1, IX], Hn[1, IY]) = rows[0], rows[1]       # θ(a), θ(b)
    (h[2], gx, gy), (h[3], gxe, gye) = rows[2], rows[3]                                 # θ(c), θ(e)
    Hp[2, 0], Hp[2, 1], Hp[2, 2] = gx, gy, D * (gy * c - gx * s)
    Hn[3, IX], Hn[3, IY], Hp[3, 2] = gxe, gye, D * (gye * c - gxe * s)
    for row in (4, 5):                                      # α, d_tr of δ = b − a
        h[row], gx, gy = rows[row]
        Hn[row, IX], Hn[row, IY] = gx, gy
        Hp[row, 0], Hp[row, 1] = -gx, -gy
    return (h, Hn, Hp) if single else (_stacked(h, 1), _stacked(Hn, 2), _stacked(Hp, 2))


_ROWS_COLUMNS = (
    [(0, NX), (1, IX), (2, NX), (3, IX)]                    # ∂θ/∂x of a, b, c, e (a, c: the clone's x11)
    + [(0, NX + 1), (1, IY), (2, NX + 1), (3, IY)]          # ∂θ/∂y
    + [(2, NX + 2), (3, NX + 2)]                            # θ(c), θ(e) through ψ_p
    + [(4, IX), (4, IY), (5, IX), (5, IY)]                  # α, d_tr on b
    + [(4, NX), (4, NX + 1), (5, NX), (5, NX + 1)])         # … and on a
_FLAT = np.array([r * (NX + 3) + c for r, c in _ROWS_COLUMNS])
"""Where the 18 nonzero entries of [H_now, H_prev] (6, 9) sit in its flattened rows (:func:`_aoa1_delayed_columns`)."""


def _aoa1_delayed_columns(X, prev, L, D):
    """:func:`_aoa1_delayed` with its Jacobian on a stack X (k, 6), prev (k, 3), as (h (k, 6), [H_now, H_prev]
    (k, 6, 9)): :func:`aoa1_rows`'s formulas with the four points a, b, c, e as one (k, 2, 4) array and the 18
    nonzero Jacobian entries written in one assignment (the IEKF linearises a chunk's stack several times per
    step, where numpy's per-call cost is most of the cost)."""
    k = X.shape[0]
    pts = np.empty((k, 2, 4))                               # per run: (x, y) of a, b, c, e
    pts[:, :, 0] = prev[:, :2]
    pts[:, :, 1] = X[:, IX:IY + 1]
    cs = np.empty((k, 2))
    np.cos(prev[:, 2], out=cs[:, 0])
    np.sin(prev[:, 2], out=cs[:, 1])
    pts[:, :, 2:] = pts[:, :, :2] + (D * cs)[:, :, None]   # c = a + D (cos ψ_p, sin ψ_p), e = b + D (…)
    theta, gx, gy = bearing_and_gradient(pts[:, 0], pts[:, 1], 0.0, ARRAY)
    delta = pts[:, :, 1] - pts[:, :, 0]                     # δ = b − a
    dist = np.hypot(delta[:, 0], delta[:, 1])
    sv = dist + (dist == 0.0)                               # ARRAY.nonzero(dist): s, or 1 where s = 0
    h = np.empty((k, 6))
    h[:, :4] = theta
    h[:, 4], h[:, 5] = np.arctan2(delta[:, 0], delta[:, 1]), dist
    V = np.empty((k, 18))                                   # the entries in the order of _ROWS_COLUMNS
    V[:, 0:4], V[:, 4:8] = gx, gy
    V[:, 8:10] = D * (gy[:, 2:] * cs[:, :1] - gx[:, 2:] * cs[:, 1:])
    V[:, 10:12] = delta[:, ::-1] / (sv * sv)[:, None]       # α: (δ_y, −δ_x)/s²
    V[:, 11] *= -1.0
    V[:, 12:14] = delta / sv[:, None]                       # d_tr: (δ_x, δ_y)/s
    V[:, 14:18] = -V[:, 10:14]                              # ∂/∂a = −∂/∂b
    H = np.zeros((k, 6 * (NX + 3)))
    H[:, _FLAT] = V
    return h, H.reshape(k, 6, NX + 3)


AOA1_DELAYED = DelayedKernel(partial(_aoa1_delayed, False), partial(_aoa1_delayed, True), _aoa1_delayed_columns)
"""AoA1 on the delayed state (exact; the clone of a track's first steps equals its state, δ = 0, where α and
d_tr have no gradient: their rows are 0 and the odometry is invalid there, 000 eq. 13 needs d_tr > 0)."""
