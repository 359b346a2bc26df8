"""One observation per TX j → RX i link: RToF (000 eq. 8, 21) and dual-receiver AoA (000 eq. 10, 23)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .base import BEARING, RANGE, Link, ModelBase, as_points, as_tx, check_distance, check_length
from .inverse import intersect_rays, trilaterate

__all__ = ["LINKS", "AoA2", "RToF"]

LINKS = ((0, 0), (1, 0), (0, 1), (1, 1))
"""(TX j, RX i), 0-based, of each entry of G = [g11, g12, g21, g22] (000 eq. 20a, 22a: RX1's links first)."""


@dataclass(frozen=True)
class _PerLinkModel(ModelBase):
    """One observation per TX j → RX i link, G = [g11, g12, g21, g22] of P = [x11, y11, x12, y12] (RToF, AoA2).

    Parameters
    ----------
    L : float [m]
        Ego receiver separation (> 0).

    Subclasses give ``link`` (:data:`.base.RANGE` or :data:`.base.BEARING`): the link's value and gradient, the
    one place its formula is written.
    """

    L: float
    link: ClassVar[Link]

    parameter_names: ClassVar[tuple[str, ...]] = ("x11", "y11", "x12", "y12")

    def __post_init__(self) -> None:
        object.__setattr__(self, "L", check_length("L", self.L))

    @classmethod
    def from_separations(cls, L: float, D: float):
        """The model for receiver / transmitter separations L, D [m] (D does not enter: both TX are free)."""
        return cls(L)

    def _transmitters(self, P):
        pts, single = as_points(P, 4)
        tx = ((pts[:, 0], pts[:, 1]), (pts[:, 2], pts[:, 3]))
        dist = np.stack([np.hypot(pts[:, 0::2] - x_rx, pts[:, 1::2]) for x_rx in (0.0, self.L)], axis=1)
        check_distance(dist, pts, "a transmitter at a receiver")
        return tx, single

    def h(self, P) -> np.ndarray:
        """G(P), shape (4,) or (n, 4), paper ordering [g11, g12, g21, g22] (:data:`LINKS`).

        Parameters
        ----------
        P : array_like, (4,) or (n, 4) [m]
            [x11, y11, x12, y12].
        """
        tx, single = self._transmitters(P)
        rx = (0.0, self.L)
        G = np.stack([self.link.value(*tx[j], rx[i]) for j, i in LINKS], axis=1)
        return G[0] if single else G

    def jacobian(self, P) -> np.ndarray:
        """∂G/∂P, shape (4, 4) or (n, 4, 4): g_ij depends on TX j only (class docstring)."""
        tx, single = self._transmitters(P)
        rx = (0.0, self.L)
        J = np.zeros((tx[0][0].shape[0], 4, 4))
        for k, (j, i) in enumerate(LINKS):
            _, J[:, k, 2 * j], J[:, k, 2 * j + 1] = self.link.with_gradient(*tx[j], rx[i])
        return J[0] if single else J

    def parameters_from_tx(self, tx) -> np.ndarray:
        """P = [x11, y11, x12, y12] from ``tx`` (2, 2) or (n, 2, 2) [m]."""
        arr, single = as_tx(tx)
        out = arr.reshape(-1, 4)
        return out[0] if single else out


@dataclass(frozen=True)
class RToF(_PerLinkModel):
    """RToF observation model, 000 eq. (8), Jacobian 000 eq. (21).

        d_1j = √(x1j² + y1j²),   d_2j = √((x1j − L)² + y1j²),   j ∈ {1, 2}

    ∂d_ij/∂x1j = (x1j − x_RXi)/d_ij, ∂d_ij/∂y1j = y1j/d_ij, zero for the other TX. G = [d11, d12, d21, d22] [m];
    L [m] is the ego receiver separation (> 0).
    """

    observation_names: ClassVar[tuple[str, ...]] = ("d11", "d12", "d21", "d22")
    angular: ClassVar[tuple[bool, ...]] = (False, False, False, False)
    link: ClassVar[Link] = RANGE

    def initial_guess(self, z: np.ndarray) -> np.ndarray:
        """P (4,) [m] from G = ``z`` (4,) [m]: trilateration of each TX from its two ranges, on the y > 0 side."""
        return np.concatenate([trilaterate(z[0], z[2], self.L), trilaterate(z[1], z[3], self.L)])


@dataclass(frozen=True)
class AoA2(_PerLinkModel):
    """Dual-receiver AoA observation model, 000 eq. (10), Jacobian 000 eq. (23) (with (23a) corrected).

        θ_1j = atan2(y1j, x1j),   θ_2j = atan2(y1j, x1j − L),   j ∈ {1, 2}

    ∂θ_ij/∂x1j = −y1j/ρ², ∂θ_ij/∂y1j = (x1j − x_RXi)/ρ², ρ² = (x1j − x_RXi)² + y1j². 000 (23a) prints √ρ²
    in the denominator; differentiating atan2 gives ρ² (the same form as 000 (23b)); the tests check this against
    finite differences. G = [θ11, θ12, θ21, θ22] [rad] in (−π, π]; L [m] is the ego receiver separation (> 0).
    """

    observation_names: ClassVar[tuple[str, ...]] = ("theta11", "theta12", "theta21", "theta22")
    angular: ClassVar[tuple[bool, ...]] = (True, True, True, True)
    link: ClassVar[Link] = BEARING

    def initial_guess(self, z: np.ndarray) -> np.ndarray:
        """P (4,) [m] from G = ``z`` (4,) [rad]: triangulation of each TX from its bearings at RX1 and RX2."""
        rx1, rx2 = (0.0, 0.0), (self.L, 0.0)
        return np.concatenate([intersect_rays(rx1, z[0], rx2, z[2], "TX1"),
                               intersect_rays(rx1, z[1], rx2, z[3], "TX2")])
