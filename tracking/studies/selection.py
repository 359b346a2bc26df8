"""The method per step (``--method best``): at each step, the valid member whose snapshot bound of TX1 is smallest.

For every member j of the fusion (:data:`tracking.methods.selection.ALL_VEHICLE_METHODS`) and step k, the selector
computes the snapshot CRLB of the member's parameters from that step's sampled σ_w² of its valid observations alone
(000 eq. 15-17, :func:`tracking.studies.snapshot.snapshot_bound`, at the true parameters as every snapshot bound
of a run) and reads b_jk = tr CRLB(x11, y11), the mean-square error bound of TX1. The member used at step k is
argmin_j b_jk over the members with a finite b_jk (a member outside its validity, or whose FIM does not bound TX1,
has none); the run then updates with that member's observations only (the others' measurements are masked), and a
step where no member bounds TX1 is predict-only. The filter, its R and the posterior bound are those of the fusion
with this per-step mask (the PCRLB counts only the observations used).

Evaluating the bounds at the true parameters makes this the choice of a selector that knows the geometry (as the
snapshot bounds of every run are computed); a receiver would evaluate them at its predicted state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tracking.methods.vehicle import TX1_NOW
from tracking.studies.snapshot import snapshot_bound

__all__ = ["MemberSelection", "member_bounds", "select_members"]


@dataclass(frozen=True)
class MemberSelection:
    """The per-step choice of one member (module docstring).

    Attributes
    ----------
    names : tuple of str
        The members, in the fusion's order.
    bound : (n, M) [m²]
        b_jk = tr CRLB(x11, y11) of member j alone at step k (NaN: not bounded).
    sqrt_crlb_xy : (n, M, 2) [m]
        √CRLB of x11, y11 of every member alone.
    choice : (n,) int
        Index of the member used at each step, −1 where none bounds TX1.
    """

    names: tuple
    bound: np.ndarray
    sqrt_crlb_xy: np.ndarray
    choice: np.ndarray

    @property
    def chosen_sqrt_crlb_xy(self) -> np.ndarray:
        """√CRLB of x11, y11 of the member used at each step, (n, 2) [m] (NaN where none)."""
        out = np.full((self.choice.shape[0], 2), np.nan)
        k = np.flatnonzero(self.choice >= 0)
        out[k] = self.sqrt_crlb_xy[k, self.choice[k]]
        return out

    def mask(self, z: np.ndarray, slices) -> np.ndarray:
        """``z`` (n, m) with every observation of the members not chosen at a step set to NaN (a copy)."""
        out = np.array(z, dtype=float, copy=True)
        for j, sl in enumerate(slices):
            out[self.choice != j, sl] = np.nan
        return out

    def steps(self) -> dict:
        """Member → number of steps it was used (``"none"``: no member bounded TX1)."""
        out = {name: int(np.count_nonzero(self.choice == j)) for j, name in enumerate(self.names)}
        out["none"] = int(np.count_nonzero(self.choice < 0))
        return out

    def labels(self) -> list[str]:
        """The member used at each step (``""`` where none)."""
        return [self.names[j] if j >= 0 else "" for j in self.choice.tolist()]

    def switches(self) -> np.ndarray:
        """Steps k ≥ 1 where the member used differs from step k − 1's."""
        return np.flatnonzero(np.diff(self.choice) != 0) + 1


def member_bounds(obs, X_true: np.ndarray, R: np.ndarray, valid_obs: np.ndarray, lag: int = 1
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(b (n, M) [m²], √CRLB of x11, y11 (n, M, 2) [m]) of each member alone (module docstring).

    Parameters
    ----------
    obs : ObservationFunction
        The fusion's (``specs``, ``models``, ``slices``, ``D``, ``dt``).
    X_true : (n, nx)
    R : (n, m)
        σ_w² of every observation, NaN where not valid.
    valid_obs : (n, m) bool
    lag : int
        AoA1's baseline in steps.
    """
    n = X_true.shape[0]
    M = len(obs.specs)
    sq = np.full((n, M, 2), np.nan)
    for j, (spec, model, sl) in enumerate(zip(obs.specs, obs.models, obs.slices)):
        var = np.where(valid_obs[:, sl], R[:, sl], np.nan)
        sb = snapshot_bound([(spec.snapshot_names, model, spec.truth(X_true, obs.D, obs.dt, lag), var)],
                            valid_obs[:, sl].any(axis=1))
        sq[:, j] = sb.sqrt_diag(TX1_NOW)
    return np.sum(sq**2, axis=-1), sq


def select_members(obs, X_true: np.ndarray, R: np.ndarray, valid_obs: np.ndarray, lag: int = 1) -> MemberSelection:
    """The per-step choice of :func:`member_bounds`'s smallest finite bound (ties: the first member)."""
    b, sq = member_bounds(obs, X_true, R, valid_obs, lag)
    finite = np.isfinite(b)
    choice = np.where(finite.any(axis=1), np.argmin(np.where(finite, b, np.inf), axis=1), -1)
    for a in (b, sq, choice):
        a.setflags(write=False)
    return MemberSelection(names=tuple(s.name for s in obs.specs), bound=b, sqrt_crlb_xy=sq, choice=choice)
