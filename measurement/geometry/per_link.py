"""One observation per TX j → RX i link: RToF (000 eq. 8, 21) and dual-receiver AoA (000 eq. 10, 23)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .base import ModelBase, as_points, as_tx, bearing_and_gradient, check_distance, check_length, range_and_gradient

__all__ = ["AoA2", "RToF"]


class _PerLinkModel(ModelBase):
    """One observation per TX j → RX i link, G = [g11, g12, g21, g22] of P = [x11, y11, x12, y12] (RToF, AoA2).

    Subclasses give ``_link`` (value and gradient of one link's observation, :func:`.base.range_and_gradient` or
    :func:`.base.bearing_and_gradient`).
    """

    L: float
    _link: ClassVar[Callable]

    parameter_names: ClassVar[tuple[str, ...]] = ("x11", "y11", "x12", "y12")

    def __post_init__(self) -> None:
        object.__setattr__(self, "L", check_length("L", self.L))

    def _terms(self, P):
        pts, single = as_points(P, 4)
        x, y = pts[:, 0::2], pts[:, 1::2]                      # (n, j)
        dist = np.stack([np.hypot(x - x_rx, y) for x_rx in (0.0, self.L)], axis=1)
        check_distance(dist, pts, "a transmitter at a receiver")
        # per RX i: value, ∂/∂x, ∂/∂y, each (n, j)
        return single, [type(self)._link(x, y, x_rx) for x_rx in (0.0, self.L)]

    def h(self, P) -> np.ndarray:
        """G(P), shape (4,) or (n, 4), paper ordering [g11, g12, g21, g22] (class docstring).

        Parameters
        ----------
        P : array_like, (4,) or (n, 4) [m]
            [x11, y11, x12, y12].
        """
        single, terms = self._terms(P)
        G = np.concatenate([terms[0][0], terms[1][0]], axis=1)
        return G[0] if single else G

    def jacobian(self, P) -> np.ndarray:
        """∂G/∂P, shape (4, 4) or (n, 4, 4): g_ij depends on TX j only (class docstring)."""
        single, terms = self._terms(P)
        n = terms[0][0].shape[0]
        J = np.zeros((n, 4, 4))
        for i, (_, gx, gy) in enumerate(terms):
            for j in range(2):
                J[:, 2 * i + j, 2 * j] = gx[:, j]
                J[:, 2 * i + j, 2 * j + 1] = gy[:, j]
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

    ∂d_ij/∂x1j = (x1j − x_RXi)/d_ij, ∂d_ij/∂y1j = y1j/d_ij, zero for the other TX. G = [d11, d12, d21, d22] [m].

    Parameters
    ----------
    L : float [m]
        Ego receiver separation (> 0).
    """

    L: float

    observation_names: ClassVar[tuple[str, ...]] = ("d11", "d12", "d21", "d22")
    angular: ClassVar[tuple[bool, ...]] = (False, False, False, False)
    _link: ClassVar[Callable] = staticmethod(range_and_gradient)


@dataclass(frozen=True)
class AoA2(_PerLinkModel):
    """Dual-receiver AoA observation model, 000 eq. (10), Jacobian 000 eq. (23) (with (23a) corrected).

        θ_1j = atan2(y1j, x1j),   θ_2j = atan2(y1j, x1j − L),   j ∈ {1, 2}

    ∂θ_ij/∂x1j = −y1j/ρ², ∂θ_ij/∂y1j = (x1j − x_RXi)/ρ², ρ² = (x1j − x_RXi)² + y1j². 000 (23a) prints √ρ²
    in the denominator; differentiating atan2 gives ρ² (the same form as 000 (23b)); the tests check this against
    finite differences. G = [θ11, θ12, θ21, θ22] [rad] in (−π, π].

    Parameters
    ----------
    L : float [m]
        Ego receiver separation (> 0).
    """

    L: float

    observation_names: ClassVar[tuple[str, ...]] = ("theta11", "theta12", "theta21", "theta22")
    angular: ClassVar[tuple[bool, ...]] = (True, True, True, True)
    _link: ClassVar[Callable] = staticmethod(bearing_and_gradient)
