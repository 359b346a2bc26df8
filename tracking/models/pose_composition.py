"""Composition of relative poses along a platoon chain, with its first-order Jacobians.

Link i (i = 1 … N − 1) tracks vehicle i − 1 from vehicle i in vehicle i's ego frame (000 Fig. 1: origin RX1, +x
towards RX2, +y forward): its pose is p_i = (x11, y11) (the predecessor's TX1) and ψ_i (its heading relative to
vehicle i, counter-clockwise, so TX2 = TX1 + D (cos ψ_i, sin ψ_i)). A point with coordinates q in the ego frame of
vehicle i − 1 is, in vehicle i's ego frame, at

    p_i + R(ψ_i) (o + q),      R(ψ) = [[cos ψ, −sin ψ], [sin ψ, cos ψ]],

with o the predecessor's own RX1 relative to its own TX1 in its ego frame (:func:`scenarios.chain.rx1_from_tx1`).
The leader's TX1 in follower k's frame is therefore Q_1 = p_1 and Q_k = p_k + R(ψ_k)(o + Q_{k−1}); the headings add.

Jacobians (the pose of link i is u_i = (x11, y11, ψ)_i)::

    ∂Q_k/∂u_k = [I₂, R'(ψ_k)(o + Q_{k−1})]              (k ≥ 2; [I₂, 0] for k = 1)
    ∂Q_k/∂u_i = R(ψ_k) ∂Q_{k−1}/∂u_i                    (i < k)

and the first-order covariance of Q_k from independent links (block-diagonal joint covariance) is
Σ_k = Σ_{i ≤ k} J_ki P_i J_kiᵀ with J_ki = ∂Q_k/∂u_i.
"""

from __future__ import annotations

import numpy as np

__all__ = ["compose_chain", "composed_covariance", "rotation", "rotation_derivative"]


def rotation(psi) -> np.ndarray:
    """R(ψ), shape (..., 2, 2)."""
    c, s = np.cos(psi), np.sin(psi)
    return np.stack([np.stack([c, -s], axis=-1), np.stack([s, c], axis=-1)], axis=-2)


def rotation_derivative(psi) -> np.ndarray:
    """dR/dψ, shape (..., 2, 2)."""
    c, s = np.cos(psi), np.sin(psi)
    return np.stack([np.stack([-s, -c], axis=-1), np.stack([c, -s], axis=-1)], axis=-2)


def compose_chain(poses, offset) -> tuple[np.ndarray, np.ndarray]:
    """The leader's TX1 in every follower's frame and the Jacobians of it (module docstring).

    Parameters
    ----------
    poses : (n, K, 3) [m, m, rad]
        (x11, y11, ψ) of links 1 … K at n steps.
    offset : (2,) [m]
        o, the predecessor's RX1 relative to its TX1 in its own ego frame.

    Returns
    -------
    Q : (n, K, 2) [m]
        Q[:, k − 1] = the leader's TX1 in follower k's ego frame.
    J : (n, K, K, 2, 3)
        J[:, k − 1, i − 1] = ∂Q_k/∂u_i (zero for i > k).
    """
    poses = np.asarray(poses, dtype=float)
    o = np.asarray(offset, dtype=float)
    n, K = poses.shape[0], poses.shape[1]
    Q = np.empty((n, K, 2))
    J = np.zeros((n, K, K, 2, 3))
    Q[:, 0] = poses[:, 0, :2]
    J[:, 0, 0, :, :2] = np.eye(2)
    for k in range(1, K):
        R = rotation(poses[:, k, 2])
        lever = o + Q[:, k - 1]
        Q[:, k] = poses[:, k, :2] + np.einsum("nab,nb->na", R, lever)
        J[:, k, :k] = np.einsum("nab,nibc->niac", R, J[:, k - 1, :k])
        J[:, k, k, :, :2] = np.eye(2)
        J[:, k, k, :, 2] = np.einsum("nab,nb->na", rotation_derivative(poses[:, k, 2]), lever)
    return Q, J


def composed_covariance(J, covariances) -> np.ndarray:
    """Σ_k = Σ_i J_ki P_i J_kiᵀ of independent links (module docstring).

    Parameters
    ----------
    J : (n, K, K, 2, 3)
        From :func:`compose_chain`.
    covariances : (n, K, 3, 3)
        Each link's covariance of (x11, y11, ψ) (the filter's marginal, or its posterior bound).

    Returns
    -------
    (n, K, 2, 2)
    """
    return np.einsum("nkiab,nibc,nkidc->nkad", J, np.asarray(covariances, dtype=float), J)
