"""PDoA observation model of 000 eq. (6), Jacobian (19), for longitudinally parallel vehicles."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import GeometryValidityError
from .base import ARRAY, ModelBase, Ops, as_points, as_tx, check_distance, check_length, distance, range_and_gradient
from .inverse import intersect_rays
from .per_link import LINKS

__all__ = ["PDoA", "pdoa_rows"]


def pdoa_rows(x, y, L: float, D: float, ops: Ops = ARRAY, gradient: bool = True) -> list:
    """Δd = d(TX1) − d(TX2) at RX1, then RX2, with TX2 = (x + D, y), 000 eq. (6); with ``gradient``, each row is
    (Δd, ∂Δd/∂x11, ∂Δd/∂y11), 000 eq. (19): the difference of the two ranges' gradients (000 eq. 21).

    ``x``, ``y`` [m]: TX1, floats (``ops`` :data:`.base.SCALAR`) or arrays of one shape (:data:`.base.ARRAY`).
    """
    if not gradient:
        return [distance(x, y, x_rx, ops) - distance(x + D, y, x_rx, ops) for x_rx in (0.0, L)]
    rows = []
    for x_rx in (0.0, L):
        d1, gx1, gy1 = range_and_gradient(x, y, x_rx, ops)
        d2, gx2, gy2 = range_and_gradient(x + D, y, x_rx, ops)
        rows.append((d1 - d2, gx1 - gx2, gy1 - gy2))
    return rows


@dataclass(frozen=True)
class PDoA(ModelBase):
    """PDoA observation model, 000 eq. (6), Jacobian 000 eq. (19).

        Δd_A = √(x11² + y11²) − √((x11 + D)² + y11²)                    (6a)
        Δd_B = √((x11 − L)² + y11²) − √((x11 − L + D)² + y11²)          (6b)

    Valid for longitudinally parallel vehicles only: TX2 = (x11 + D, y11). :meth:`jacobian_free_tx2` gives the
    model with TX2 free (P = [x11, y11, x12, y12]) used to show that its 4 × 4 FIM is singular (000 Sec. III-B-1):
    two observations cannot fix four coordinates, so its rank is at most 2.

    Parameters
    ----------
    L : float [m]
        Ego receiver separation (> 0).
    D : float [m]
        Target transmitter separation (> 0).
    """

    L: float
    D: float

    parameter_names: ClassVar[tuple[str, ...]] = ("x11", "y11")
    observation_names: ClassVar[tuple[str, ...]] = ("dd_A", "dd_B")
    angular: ClassVar[tuple[bool, ...]] = (False, False)
    free_tx2_parameter_names: ClassVar[tuple[str, ...]] = ("x11", "y11", "x12", "y12")

    def __post_init__(self) -> None:
        object.__setattr__(self, "L", check_length("L", self.L))
        object.__setattr__(self, "D", check_length("D", self.D))

    @classmethod
    def from_separations(cls, L: float, D: float) -> PDoA:
        """The model for receiver / transmitter separations L, D [m]."""
        return cls(L, D)

    def _checked(self, P, n_params: int, name: str):
        pts, single = as_points(P, n_params, name)
        tx = ((pts[:, 0], pts[:, 1]), (pts[:, 0] + self.D, pts[:, 1]) if n_params == 2 else (pts[:, 2], pts[:, 3]))
        rx = (0.0, self.L)
        d = np.stack([distance(*tx[j], rx[i]) for j, i in LINKS], axis=1)
        check_distance(d, pts, "a transmitter at a receiver", name)
        return tx, d, single

    def h(self, P) -> np.ndarray:
        """G = [Δd_A, Δd_B] [m], 000 eq. (6).

        Parameters
        ----------
        P : array_like, (2,) or (n, 2) [m]
            [x11, y11].

        Returns
        -------
        ndarray, (2,) or (n, 2) [m]
        """
        _, d, single = self._checked(P, 2, "P")
        G = np.stack([d[:, 0] - d[:, 1], d[:, 2] - d[:, 3]], axis=-1)
        return G[0] if single else G

    def jacobian(self, P) -> np.ndarray:
        """∂G/∂P, 000 eq. (19): rows (Δd_A, Δd_B), columns (x11, y11).

        Returns
        -------
        ndarray, (2, 2) or (n, 2, 2) [m/m]
        """
        tx, _, single = self._checked(P, 2, "P")
        J = np.empty((tx[0][0].shape[0], 2, 2))
        for k, (_, gx, gy) in enumerate(pdoa_rows(*tx[0], self.L, self.D)):
            J[:, k, 0], J[:, k, 1] = gx, gy       # 000 (19a, 19c) for k = 0, (19b, 19d) for k = 1
        return J[0] if single else J

    def h_free_tx2(self, P4) -> np.ndarray:
        """G = [d11 − d12, d21 − d22] [m] with TX2 free; P4 = [x11, y11, x12, y12], (4,) or (n, 4) [m]."""
        _, d, single = self._checked(P4, 4, "P4")
        G = np.stack([d[:, 0] - d[:, 1], d[:, 2] - d[:, 3]], axis=-1)
        return G[0] if single else G

    def jacobian_free_tx2(self, P4) -> np.ndarray:
        """∂G/∂P4 of :meth:`h_free_tx2`, shape (2, 4) or (n, 2, 4).

        Only two observations for four coordinates: the 4 × 4 FIM Jᵀ W J has rank ≤ 2 whatever the geometry
        (000 Sec. III-A-1 / III-B-1). With the parallel constraint, ``jacobian(P) = jacobian_free_tx2(expand(P)) C``,
        C = ∂P4/∂P = [[1, 0], [0, 1], [1, 0], [0, 1]].
        """
        tx, _, single = self._checked(P4, 4, "P4")
        rx = (0.0, self.L)
        J = np.zeros((tx[0][0].shape[0], 2, 4))
        for j, i in LINKS:                        # Δd of RX i: + the range to TX1, − the range to TX2
            _, gx, gy = range_and_gradient(*tx[j], rx[i])
            sign = 1.0 if j == 0 else -1.0
            J[:, i, 2 * j], J[:, i, 2 * j + 1] = sign * gx, sign * gy
        return J[0] if single else J

    def initial_guess(self, z: np.ndarray) -> np.ndarray:
        """P (2,) [m] from G = ``z`` (2,) [m]: far-field bearings cos θ ≈ −Δd/D of the TX midpoint from each
        receiver, triangulated, then TX1 = midpoint − (D/2, 0) (:mod:`measurement.estimators`)."""
        th_a = np.arccos(np.clip(-z[0] / self.D, -1.0, 1.0))
        th_b = np.arccos(np.clip(-z[1] / self.D, -1.0, 1.0))
        mid = intersect_rays((0.0, 0.0), th_a, (self.L, 0.0), th_b, "the TX midpoint (far-field PDoA)")
        return mid - np.array([0.5 * self.D, 0.0])

    def expand(self, P) -> np.ndarray:
        """[x11, y11] → [x11, y11, x11 + D, y11], (2,) / (n, 2) → (4,) / (n, 4) [m]."""
        pts, single = as_points(P, 2)
        out = np.concatenate([pts, pts + np.array([self.D, 0.0])], axis=1)
        return out[0] if single else out

    def parameters_from_tx(self, tx, atol: float = 1e-6) -> np.ndarray:
        """P = [x11, y11] from TX positions, checking the parallel-vehicles assumption.

        Parameters
        ----------
        tx : array_like, (2, 2) or (n, 2, 2) [m]
            ``tx[k, j] = (x1j, y1j)``.
        atol : float [m]
            Largest accepted deviation of TX2 − TX1 from (D, 0).

        Raises
        ------
        GeometryValidityError
            If the vehicles are not longitudinally parallel with light separation D (PDoA would be biased).
        """
        arr, single = as_tx(tx)
        dev = np.hypot(*(arr[:, 1] - arr[:, 0] - np.array([self.D, 0.0])).T)
        if np.any(dev > atol):
            k = int(np.argmax(dev > atol))
            raise GeometryValidityError(
                f"tx: PDoA needs longitudinally parallel vehicles, TX2 − TX1 = (D, 0) = ({self.D}, 0) m within "
                f"atol = {atol} m; step {k} has TX2 − TX1 = {(arr[k, 1] - arr[k, 0]).tolist()!r}")
        out = arr[:, 0].copy()
        return out[0] if single else out
