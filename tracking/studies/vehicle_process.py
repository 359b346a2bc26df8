"""Process models of the vehicle studies: the scenario Q tuning rule and the matched model with the methods'
assumptions imposed (:mod:`tracking.studies.vehicle_run`, "Scenario Q tuning"), and the odometry of a matched truth."""

from __future__ import annotations

import numpy as np

from tracking.models.vehicle import IOMEGA, IPSI, IX, IY, ProcessModel
from tracking.studies.config import MATCHED_Q, SCENARIO_Q_FLOOR, SCENARIO_Q_TAU


def scenario_process(scenario, dt: float, window=slice(None)) -> ProcessModel:
    """The per-scenario Q tuning of the module docstring, from the scenario's relative kinematics."""
    v = scenario.tx1_relative_velocity[window]
    w = scenario.relative_yaw_rate[window]
    if v.shape[0] >= 2:
        a = np.gradient(v, dt, axis=0)
        alpha = np.gradient(w, dt)
        peak_lat, peak_long = float(np.max(np.abs(a[:, 0]))), float(np.max(np.abs(a[:, 1])))
        peak_yaw = float(np.max(np.abs(alpha)))
    else:
        peak_lat = peak_long = peak_yaw = 0.0
    return ProcessModel(
        dt=dt,
        q_long=max(peak_long**2 * SCENARIO_Q_TAU, SCENARIO_Q_FLOOR["q_long"]),
        q_lat=max(peak_lat**2 * SCENARIO_Q_TAU, SCENARIO_Q_FLOOR["q_lat"]),
        q_yaw=max(peak_yaw**2 * SCENARIO_Q_TAU, SCENARIO_Q_FLOOR["q_yaw"]))


def matched_process(specs, x0: np.ndarray, dt: float, q_long=None, q_lat=None, q_yaw=None
                    ) -> tuple[ProcessModel, np.ndarray, list[str]]:
    """Process model and initial truth of a matched study, with the methods' assumptions imposed.

    Returns (model, x0, notes): PDoA → ψ₀ = ω₀ = 0, q_yaw = 0; AoA1 → ω₀ = 0, q_yaw = 0, q_lat = 0 about the
    target's heading ψ₀ (``ref_heading``), velocity kept as it is (the scenario's relative velocity has no
    sideslip when the ego drives straight). An explicit q that contradicts an assumption is kept, with a note:
    the drawn truth then leaves the method's validity and the procedure reports it.
    """
    x0 = np.array(x0, dtype=float)
    q = {"q_long": MATCHED_Q["q_long"] if q_long is None else q_long,
         "q_lat": MATCHED_Q["q_lat"] if q_lat is None else q_lat,
         "q_yaw": MATCHED_Q["q_yaw"] if q_yaw is None else q_yaw}
    notes = []
    ref = 0.0
    if any(s.requires_parallel for s in specs):
        x0[IPSI] = x0[IOMEGA] = 0.0
        if q_yaw is None:
            q["q_yaw"] = 0.0
        elif q_yaw > 0:
            notes.append("q_yaw > 0 with a parallel-vehicles method (PDoA): the matched truth leaves its validity")
    if any(s.requires_constant_heading for s in specs):
        x0[IOMEGA] = 0.0
        if q_yaw is None:
            q["q_yaw"] = 0.0
        elif q_yaw > 0:
            notes.append("q_yaw > 0 with a constant-heading method (AoA1): the matched truth leaves its validity")
    if any(s.requires_no_sideslip for s in specs):
        ref = float(x0[IPSI])
        if q_lat is None:
            q["q_lat"] = 0.0
        elif q_lat > 0:
            notes.append("q_lat > 0 with AoA1: the target slides sideways, its odometry model (000 eq. 11) no "
                         "longer holds and the procedure marks those steps invalid")
    return ProcessModel(dt=dt, ref_heading=ref, **q), x0, notes


def matched_odometry(X: np.ndarray, ego_step: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ego, target) step distances of a matched truth [m], (n,) each.

    The ego keeps the scenario's step distance d_rr (it drives straight); the target moves, in the ego frame, by
    the relative displacement of TX1 plus the ego's (0, d_rr), and d_tt is the length of that move. When the
    truth has no sideslip (AoA1's matched model) this move lies along the target's heading and AoA1's sensor model
    (000 eq. 11) holds exactly.
    """
    n = X.shape[0]
    d_rr = np.asarray(ego_step, dtype=float).copy()
    move = np.zeros((n, 2))
    move[1:] = X[1:, [IX, IY]] - X[:-1, [IX, IY]]
    move[:, 1] += d_rr
    d_tt = np.hypot(move[:, 0], move[:, 1])
    d_tt[0] = 0.0
    return d_rr, d_tt
