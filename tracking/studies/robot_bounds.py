"""Per-step snapshot bound of the robot's position over a robot scenario (``vlp-track bounds --scenario robot``).

The robot's SIMO RSS bound on its true path: √ of the diagonal of the snapshot CRLB of l_R (001 eq. 3.4-3.10 / 3.12,
:func:`tracking.methods.rss_bounds.snapshot_bounds`), with the variance term ½ tr(C⁻¹ ∂C C⁻¹ ∂C) of a
signal-dependent noise (002 eq. 12 in its SIMO form) and without it (the variance treated as known). The bound is
analytic: no procedure draws, so no ``trials`` and no seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tracking.methods.rss import ROBOT_METHOD, SimoObservation, robot_noise, robot_receiver
from tracking.methods.rss_bounds import snapshot_bounds
from tracking.studies.config import noise_choices


@dataclass(frozen=True)
class RobotBoundSweep:
    """The robot's per-step snapshot bound.

    Attributes
    ----------
    scenario, method, noise : str
    t : (n,) [s]
    receiver : (n, 3) [m]
        True receiver position (room frame).
    axes : tuple[str, ...]
        ``("x", "y")`` with a known height, ``("x", "y", "z")`` otherwise.
    sqrt_crlb : (n, k) [m]
        √ diag of the exact snapshot CRLB (with the variance term), NaN where the FIM is singular.
    sqrt_crlb_variance_only : (n, k) [m]
        The same without the variance term (001 eq. 3.6 alone).
    valid : (n,) bool
        The FIM is regular (every axis bounded).
    """

    scenario: str
    method: str
    noise: str
    t: np.ndarray
    receiver: np.ndarray
    axes: tuple
    sqrt_crlb: np.ndarray
    sqrt_crlb_variance_only: np.ndarray
    valid: np.ndarray


def robot_bound_sweep(scenario, noise: str | None = None) -> RobotBoundSweep:
    """The snapshot bound of the robot's position at every step of ``scenario`` (a ``scenarios.RobotScenario``)
    under robot noise ``noise`` (``"signal-dependent"`` by default, or ``"constant"``; module docstring)."""
    noise = noise_choices("robot")[0] if noise is None else noise
    model = robot_noise(noise, 1.0 / float(scenario.rate_hz))
    L_true = np.asarray(scenario.receiver, dtype=float)
    known = bool(scenario.known_height)
    obs = SimoObservation(robot_receiver(scenario), model, known, float(L_true[0, 2]))
    sb = snapshot_bounds(obs, L_true)
    exact = sb.sqrt_diag(exact=True)
    return RobotBoundSweep(scenario=scenario.name, method=ROBOT_METHOD, noise=noise, t=np.asarray(scenario.t).copy(),
                           receiver=L_true.copy(), axes=("x", "y") if known else ("x", "y", "z"), sqrt_crlb=exact,
                           sqrt_crlb_variance_only=sb.sqrt_diag(exact=False),
                           valid=np.all(np.isfinite(exact), axis=1))
