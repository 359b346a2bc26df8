"""Shipped integrations of the kinematic bicycle for the built-in driving scenarios at their defaults.

The ground truth of ``platoon``, ``join`` and ``lane-change`` is the DOP853 integration of
:meth:`scenarios.kinematics.BicycleModel.integrate_states` (rtol = atol = 1e-12). The integration itself is cheap
(~20 ms per vehicle), but ``scipy.integrate`` is not: importing it pulls in ``scipy.optimize`` and
``scipy.sparse``, 0.2-0.4 s of every process start. So the states (x, y, h, odometer) of each vehicle of each
built-in scenario, at its default parameters, are shipped as ``scenarios/data/trajectory_<digest>.npy`` (float64,
exact: they are the integrator's output bit for bit), written by ``tools/make_scenario_tables.py``;
``tests/scenarios/test_trajectory_tables.py`` integrates again and compares bit for bit.

A table is used only for its own inputs: the file name is a SHA-256 digest of everything the integration depends on
(the wheelbase, the sample times, the initial pose, the speed and steering profiles — frozen dataclasses of
:mod:`scenarios.profiles`, by their ``repr`` — the method and tolerances). Any other input (an override, a user's
own profile callable) is integrated as before.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
from importlib import resources

import numpy as np

__all__ = ["TABLE_PACKAGE", "read_states", "table_name"]

TABLE_PACKAGE = ("scenarios", "data")
"""(package, folder) of the shipped trajectories."""


def _shippable(profile) -> bool:
    return dataclasses.is_dataclass(profile) and type(profile).__module__ == "scenarios.profiles"


def table_name(wheelbase: float, t: np.ndarray, speed, steer, initial_pose, method: str, rtol: float,
               atol: float) -> str | None:
    """File name of the integration of these inputs, or None if a profile is not one of :mod:`scenarios.profiles`
    (its ``repr`` would not identify it)."""
    if not (_shippable(speed) and _shippable(steer)):
        return None
    h = hashlib.sha256()
    h.update(repr((float(wheelbase), speed, steer, method, float(rtol), float(atol))).encode())
    for a in (t, initial_pose):
        h.update(np.ascontiguousarray(a, dtype="<f8").tobytes())
    return f"trajectory_{h.hexdigest()[:16]}.npy"


def read_states(name: str | None, n: int) -> np.ndarray | None:
    """The shipped (n, 4) states of table ``name``, or None if there is none (or it does not have n rows)."""
    if name is None:
        return None
    res = resources.files(TABLE_PACKAGE[0]).joinpath(TABLE_PACKAGE[1], name)
    try:
        data = res.read_bytes()
    except (FileNotFoundError, NotADirectoryError):
        return None
    states = np.load(io.BytesIO(data), allow_pickle=False)
    if states.shape != (n, 4) or states.dtype != np.float64:
        return None
    return states
