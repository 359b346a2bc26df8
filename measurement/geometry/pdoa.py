"""PDoA observation model of 000 eq. (6), Jacobian (19), for longitudinally parallel vehicles."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import GeometryValidityError
from .base import ModelBase, as_points, as_tx, check_distance, check_length, range_and_gradient

__all__ = ["PDoA"]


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

    def _terms(self, P):
        pts, single = as_points(P, 2)
        x, y = pts[:, 0], pts[:, 1]
        r11 = range_and_gradient(x, y, 0.0)
        r12 = range_and_gradient(x + self.D, y, 0.0)
        r21 = range_and_gradient(x, y, self.L)
        r22 = range_and_gradient(x + self.D, y, self.L)
        check_distance(np.stack([r11[0], r12[0], r21[0], r22[0]], axis=1), pts, "a transmitter at a receiver")
        return single, r11, r12, r21, r22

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
        single, r11, r12, r21, r22 = self._terms(P)
        G = np.stack([r11[0] - r12[0], r21[0] - r22[0]], axis=-1)
        return G[0] if single else G

    def jacobian(self, P) -> np.ndarray:
        """∂G/∂P, 000 eq. (19): rows (Δd_A, Δd_B), columns (x11, y11).

        Returns
        -------
        ndarray, (2, 2) or (n, 2, 2) [m/m]
        """
        single, r11, r12, r21, r22 = self._terms(P)
        J = np.empty((r11[0].shape[0], 2, 2))
        J[:, 0, 0] = r11[1] - r12[1]          # f1(x11) − f1(x11 + D)              (19a)
        J[:, 1, 0] = r21[1] - r22[1]          # f1(x11 − L) − f1(x11 − L + D)      (19b)
        J[:, 0, 1] = r11[2] - r12[2]          # y11 (f2(x11) − f2(x11 + D))        (19c)
        J[:, 1, 1] = r21[2] - r22[2]          # y11 (f2(x11 − L) − f2(x11 − L + D)) (19d)
        return J[0] if single else J

    def _terms_free(self, P4):
        pts, single = as_points(P4, 4, "P4")
        r11 = range_and_gradient(pts[:, 0], pts[:, 1], 0.0)
        r12 = range_and_gradient(pts[:, 2], pts[:, 3], 0.0)
        r21 = range_and_gradient(pts[:, 0], pts[:, 1], self.L)
        r22 = range_and_gradient(pts[:, 2], pts[:, 3], self.L)
        check_distance(np.stack([r11[0], r12[0], r21[0], r22[0]], axis=1), pts, "a transmitter at a receiver",
                        "P4")
        return single, r11, r12, r21, r22

    def h_free_tx2(self, P4) -> np.ndarray:
        """G = [d11 − d12, d21 − d22] [m] with TX2 free; P4 = [x11, y11, x12, y12], (4,) or (n, 4) [m]."""
        single, r11, r12, r21, r22 = self._terms_free(P4)
        G = np.stack([r11[0] - r12[0], r21[0] - r22[0]], axis=-1)
        return G[0] if single else G

    def jacobian_free_tx2(self, P4) -> np.ndarray:
        """∂G/∂P4 of :meth:`h_free_tx2`, shape (2, 4) or (n, 2, 4).

        Only two observations for four coordinates: the 4 × 4 FIM Jᵀ W J has rank ≤ 2 whatever the geometry
        (000 Sec. III-A-1 / III-B-1). With the parallel constraint, ``jacobian(P) = jacobian_free_tx2(expand(P)) C``,
        C = ∂P4/∂P = [[1, 0], [0, 1], [1, 0], [0, 1]].
        """
        single, r11, r12, r21, r22 = self._terms_free(P4)
        J = np.zeros((r11[0].shape[0], 2, 4))
        J[:, 0, 0], J[:, 0, 1] = r11[1], r11[2]
        J[:, 0, 2], J[:, 0, 3] = -r12[1], -r12[2]
        J[:, 1, 0], J[:, 1, 1] = r21[1], r21[2]
        J[:, 1, 2], J[:, 1, 3] = -r22[1], -r22[2]
        return J[0] if single else J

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
