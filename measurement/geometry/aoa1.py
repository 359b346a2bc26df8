"""Single-receiver AoA observation model of 000 eq. (12)-(13), Jacobian (24) derived in the class docstring."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import GeometryValidityError, MeasurementError
from .base import ARRAY, MIN_DISTANCE, ModelBase, Ops, as_points, as_tx, bearing, bearing_and_gradient, check_distance
from .inverse import intersect_rays

__all__ = ["AoA1", "aoa1_rows"]


def aoa1_rows(a, b, c, e, ops: Ops = ARRAY, gradient: bool = True) -> list:
    """The six entries of AoA1's G from its four TX positions, 000 eq. (12)-(13), each (x, y) [m]: a = TX1(t),
    b = TX1(t + Δt), c = TX2(t), e = TX2(t + Δt), as floats (``ops`` :data:`.base.SCALAR`) or arrays of one shape.

    Returns [θ(a), θ(b), θ(c), θ(e), α, d_tr], bearings from RX1 at the origin, α = atan2(δ_x, δ_y) and d_tr = |δ|
    of the displacement δ = b − a. With ``gradient``, each entry is (value, ∂/∂x, ∂/∂y): a bearing's with respect
    to its own point (000 eq. 23a corrected), α's and d_tr's with respect to b (= −∂/∂a): (δ_y, −δ_x)/s² and
    (δ_x, δ_y)/s (class docstring of :class:`AoA1`). At δ = 0 (the caller's check, or a tracker's first clones)
    those two gradients are 0 instead of 0/0.
    """
    dx, dy = b[0] - a[0], b[1] - a[1]
    s = ops.hypot(dx, dy)
    if not gradient:
        return [bearing(a[0], a[1], 0.0, ops), bearing(b[0], b[1], 0.0, ops), bearing(c[0], c[1], 0.0, ops),
                bearing(e[0], e[1], 0.0, ops), ops.atan2(dx, dy), s]
    sv = ops.nonzero(s)
    s2 = sv * sv
    return [bearing_and_gradient(a[0], a[1], 0.0, ops), bearing_and_gradient(b[0], b[1], 0.0, ops),
            bearing_and_gradient(c[0], c[1], 0.0, ops), bearing_and_gradient(e[0], e[1], 0.0, ops),
            (ops.atan2(dx, dy), dy / s2, -dx / s2), (s, dx / sv, dy / sv)]


@dataclass(frozen=True)
class AoA1(ModelBase):
    """Single-receiver AoA observation model, 000 eq. (12)-(13) and (24).

    P = [x11(t), y11(t), x11(t+Δt), y11(t+Δt), x12(t), y12(t)] =: [x_a, y_a, x_b, y_b, x_c, y_c],
    G = [θ11(t), θ11(t+Δt), θ12(t), θ12(t+Δt), α, d_tr], all bearings from RX1 at the origin.

    Constant relative heading over Δt (000 Sec. III-A-4) makes the target's motion relative to the ego a pure
    translation (d_x, d_y) = (x_b − x_a, y_b − y_a) (eq. 13), so TX2 at t + Δt is (x_e, y_e) = (x_c + d_x, y_c + d_y).

        θ11(t) = atan2(y_a, x_a),  θ11(t+Δt) = atan2(y_b, x_b),  θ12(t) = atan2(y_c, x_c),
        θ12(t+Δt) = atan2(y_e, x_e),
        α = atan2(d_x, d_y)       (eq. 12c: arctan(d_x/d_y), the displacement's angle from +y, positive to +x),
        d_tr = √(d_x² + d_y²)     (eq. 12c).

    This matches the measured α̂, d̂_tr of 000 eq. (11) with ψ_c the compass (clockwise) heading difference: the
    ego advances d_rr along +y and the target d_tt along (sin ψ_c, cos ψ_c), so (d_x, d_y) = (d_tt sin ψ_c,
    d_tt cos ψ_c − d_rr), and π/2 − arctan(d_y/d_x) of (11a) is atan2(d_x, d_y) (docs/ARCHITECTURE.md on (11b)).

    Jacobian (000 eq. 24; "straightforward" there, derived here). With ρ_k² = x_k² + y_k², the bearings follow
    000 (23a) (corrected): ∂θ/∂x_k = −y_k/ρ_k², ∂θ/∂y_k = x_k/ρ_k². For θ12(t+Δt), the chain rule through
    x_e = x_c + x_b − x_a, y_e = y_c + y_b − y_a with g_x = −y_e/ρ_e², g_y = x_e/ρ_e² gives

        ∂θ12(t+Δt)/∂(x_a, y_a, x_b, y_b, x_c, y_c) = (−g_x, −g_y, g_x, g_y, g_x, g_y).

    For α = atan2(d_x, d_y), with s² = d_x² + d_y²: ∂α/∂d_x = d_y/s², ∂α/∂d_y = −d_x/s² (derivative of
    atan2(u, v) is (v du − u dv)/(u² + v²)), and ∂d_x/∂x_b = 1 = −∂d_x/∂x_a, likewise for d_y, so

        ∂α/∂(x_a, y_a, x_b, y_b) = (−d_y, d_x, d_y, −d_x)/s²,   zero for (x_c, y_c);

    for d_tr = s: ∂s/∂d_x = d_x/s, ∂s/∂d_y = d_y/s, so

        ∂d_tr/∂(x_a, y_a, x_b, y_b) = (−d_x, −d_y, d_x, d_y)/s,   zero for (x_c, y_c).

    :meth:`jacobian_extended` is the 8-coordinate model with (x12(t+Δt), y12(t+Δt)) free, where θ12(t+Δt) depends
    on them alone: six observations for eight coordinates, so its 8 × 8 FIM has rank ≤ 6 (000 Sec. III-B-4); its
    null space holds the radial directions of TX2 at t and at t + Δt, along which no bearing changes.
    """

    parameter_names: ClassVar[tuple[str, ...]] = ("x11_t", "y11_t", "x11_tdt", "y11_tdt", "x12_t", "y12_t")
    observation_names: ClassVar[tuple[str, ...]] = ("theta11_t", "theta11_tdt", "theta12_t", "theta12_tdt",
                                                    "alpha", "d_tr")
    angular: ClassVar[tuple[bool, ...]] = (True, True, True, True, True, False)
    extended_parameter_names: ClassVar[tuple[str, ...]] = parameter_names + ("x12_tdt", "y12_tdt")

    @classmethod
    def from_separations(cls, L: float, D: float) -> AoA1:
        """The model (one receiver at the origin: neither L nor D enters G(P))."""
        return cls()

    def _checked(self, pts: np.ndarray, name: str) -> tuple:
        """The four TX positions (a, b, c, e) of P8-like points (n, 8), checked (distances, displacement)."""
        xs, ys = pts[:, 0::2], pts[:, 1::2]                      # (n, 4): a, b, c, e
        check_distance(np.hypot(xs, ys), pts, "a transmitter at the receiver", name)
        s = np.hypot(pts[:, 2] - pts[:, 0], pts[:, 3] - pts[:, 1])
        bad = s < MIN_DISTANCE
        if np.any(bad):
            k = int(np.argmax(bad))
            raise MeasurementError(
                f"{name}: AoA1 needs a relative displacement d_tr = |(d_x, d_y)| >= {MIN_DISTANCE} m of TX1 "
                f"between t and t + Δt (α = atan2(d_x, d_y) is undefined otherwise); row {k}: "
                f"{name} = {pts[k].tolist()!r}")
        return tuple((xs[:, q], ys[:, q]) for q in range(4))

    def expand(self, P) -> np.ndarray:
        """P (6,) / (n, 6) → P8 (8,) / (n, 8), appending x12(t+Δt) = x12(t) + d_x, y12(t+Δt) = y12(t) + d_y."""
        pts, single = as_points(P, 6)
        e = pts[:, 4:6] + pts[:, 2:4] - pts[:, 0:2]
        out = np.concatenate([pts, e], axis=1)
        return out[0] if single else out

    def h(self, P) -> np.ndarray:
        """G = [θ11(t), θ11(t+Δt), θ12(t), θ12(t+Δt), α, d_tr] [rad, …, rad, m], 000 eq. (12)-(13).

        Parameters
        ----------
        P : array_like, (6,) or (n, 6) [m]
            [x11(t), y11(t), x11(t+Δt), y11(t+Δt), x12(t), y12(t)].

        Returns
        -------
        ndarray, (6,) or (n, 6)
        """
        pts, single = as_points(P, 6)
        G = np.stack(aoa1_rows(*self._checked(self.expand(pts), "P"), gradient=False), axis=1)
        return G[0] if single else G

    def jacobian(self, P) -> np.ndarray:
        """∂G/∂P, 000 eq. (24) with the α and d_tr rows derived in the class docstring; (6, 6) or (n, 6, 6)."""
        pts, single = as_points(P, 6)
        rows = aoa1_rows(*self._checked(self.expand(pts), "P"))
        J = np.zeros((pts.shape[0], 6, 6))
        for row in range(3):                                    # θ at a, b, c: their own coordinates
            _, J[:, row, 2 * row], J[:, row, 2 * row + 1] = rows[row]
        ge = np.stack(rows[3][1:], axis=1)                      # θ12(t+Δt) through (x_e, y_e)
        J[:, 3, 0:2] = -ge
        J[:, 3, 2:4] = ge
        J[:, 3, 4:6] = ge
        for row in (4, 5):                                      # α, d_tr of δ = b − a: ∂/∂a = −∂/∂b
            gb = np.stack(rows[row][1:], axis=1)
            J[:, row, 0:2] = -gb
            J[:, row, 2:4] = gb
        return J[0] if single else J

    def h_extended(self, P8) -> np.ndarray:
        """G of the 8-coordinate model (TX2 at t + Δt free), P8 (8,) or (n, 8) [m]."""
        pts, single = as_points(P8, 8, "P8")
        G = np.stack(aoa1_rows(*self._checked(pts, "P8"), gradient=False), axis=1)
        return G[0] if single else G

    def jacobian_extended(self, P8) -> np.ndarray:
        """∂G/∂P8 of :meth:`h_extended`, shape (6, 8) or (n, 6, 8); rank ≤ 6, so the 8 × 8 FIM is singular."""
        pts, single = as_points(P8, 8, "P8")
        rows = aoa1_rows(*self._checked(pts, "P8"))
        J = np.zeros((pts.shape[0], 6, 8))
        for row in range(4):
            _, J[:, row, 2 * row], J[:, row, 2 * row + 1] = rows[row]
        for row in (4, 5):
            gb = np.stack(rows[row][1:], axis=1)
            J[:, row, 0:2] = -gb
            J[:, row, 2:4] = gb
        return J[0] if single else J

    def initial_guess(self, z: np.ndarray) -> np.ndarray:
        """P (6,) [m] from G = ``z`` (6,): the displacement (d_x, d_y) = d_tr (sin α, cos α) is the baseline that
        triangulates TX1 from its bearings at t and t + Δt, and TX2 likewise (:mod:`measurement.estimators`)."""
        d = z[5] * np.array([np.sin(z[4]), np.cos(z[4])])
        # TX at t on the ray θ(t) from the RX; at t + Δt it is that point + d, on the ray θ(t + Δt) from the RX,
        # i.e. the point at t is also on the ray θ(t + Δt) from −d
        tx1 = intersect_rays((0.0, 0.0), z[0], -d, z[1], "TX1 at t and t + Δt")
        tx2 = intersect_rays((0.0, 0.0), z[2], -d, z[3], "TX2 at t and t + Δt")
        return np.concatenate([tx1, tx1 + d, tx2])

    def parameters_from_tx(self, tx, tx_next, atol: float = 1e-6) -> np.ndarray:
        """P from TX positions at t and t + Δt, checking the constant-relative-heading assumption.

        Parameters
        ----------
        tx, tx_next : array_like, (2, 2) or (n, 2, 2) [m]
            TX positions at t and at t + Δt.
        atol : float [m]
            Largest accepted difference between the displacements of TX2 and TX1.

        Raises
        ------
        GeometryValidityError
            If TX2 and TX1 moved differently (relative heading changed: AoA1 would be biased).
        """
        a, single = as_tx(tx)
        b, single_b = as_tx(tx_next, "tx_next")
        if a.shape != b.shape:
            raise MeasurementError(f"tx and tx_next must have the same shape, got {a.shape} and {b.shape}")
        move = b - a
        dev = np.hypot(*(move[:, 1] - move[:, 0]).T)
        if np.any(dev > atol):
            k = int(np.argmax(dev > atol))
            raise GeometryValidityError(
                f"tx_next: AoA1 needs a constant relative heading (TX1 and TX2 translate alike) within atol = "
                f"{atol} m; step {k}: TX1 moved {move[k, 0].tolist()!r}, TX2 moved {move[k, 1].tolist()!r}")
        out = np.concatenate([a[:, 0], b[:, 0], a[:, 1]], axis=1)
        return out[0] if single else out
