"""Glue between ``scenarios`` (ground truth) and ``measurement`` (link geometry, procedures, models)."""

from __future__ import annotations

import numpy as np

from measurement.link import LinkGeometry, link_geometry


def link_from_scenario(scenario) -> LinkGeometry:
    """The :class:`~measurement.link.LinkGeometry` a vehicle scenario presents to the measurement procedures.

    Built from the scenario's TX positions, relative heading and odometry; the scenario's own distances and angles
    are checked against it in ``tests/scenarios`` (two implementations of the same geometry).
    """
    return link_geometry(scenario.t, scenario.tx, scenario.relative_heading, scenario.L,
                         ego_step_distance=scenario.ego_step_distance,
                         target_step_distance=scenario.target_step_distance)


def true_parameters(method: str, tx: np.ndarray, D: float) -> tuple[np.ndarray, np.ndarray]:
    """True parameter vector P of ``method`` at every step from TX positions (n, 2, 2), paper ordering.

    Returns ``(P, ok)`` where ``ok`` marks the steps at which P is defined (AoA1 needs the previous step, so
    step 0 is not). PDoA takes TX1 only (its model fixes TX2 = TX1 + (D, 0)); AoA1 stacks TX1 at t − Δt, TX1 at t
    and TX2 at t − Δt (000 eq. 24b with t − Δt, t in the roles of t, t + Δt).
    """
    n = tx.shape[0]
    ok = np.ones(n, dtype=bool)
    if method == "pdoa":
        P = tx[:, 0, :].copy()
    elif method in ("rtof", "aoa2"):
        P = tx.reshape(n, 4).copy()
    elif method == "aoa1":
        prev = np.concatenate([tx[:1], tx[:-1]], axis=0)
        P = np.concatenate([prev[:, 0], tx[:, 0], prev[:, 1]], axis=1)
        ok[0] = False
    else:
        raise ValueError(f"method must be one of ['pdoa', 'rtof', 'aoa2', 'aoa1'], got {method!r}")
    return P, ok
