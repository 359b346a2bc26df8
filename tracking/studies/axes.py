"""Per-axis views of results over named axes: a run's ``error`` is (n, k) over ``axis_names`` (``x``, ``y`` and,
for a 3-D robot run, ``z``), and ``error_x`` is ``error[:, axis_index("x")]`` (:class:`AxisViews`)."""

from __future__ import annotations

import numpy as np

from tracking.methods.registry import scenario_platform

AXIS_ARRAYS = ("error", "sigma", "sqrt_crlb", "sqrt_pcrlb")
"""The per-axis arrays of a run, (n, k) each over ``axis_names``: estimate − truth of the tracked point, the
filter's σ, the snapshot √CRLB and the √PCRLB [m]."""

POSITION_AXES = ("x", "y", "z")
"""Every position axis a tracked point may have."""

VEHICLE_AXES = ("x", "y")
"""Axes of the tracked point of a vehicle run (TX1: x11, y11)."""

TRACKED_POINTS = {"vehicle": "TX1", "robot": "receiver"}
"""The tracked point of each platform: the target's rear-left light TX1 (x11, y11) for a vehicle, the receiver's
reference point l_R for the robot."""


def tracked_point(config) -> str:
    """The name of the tracked point of a run or study of ``config`` (its scenario's platform, :data:`TRACKED_POINTS`):
    the one place the summaries, the recordings and the results take it from."""
    return TRACKED_POINTS[scenario_platform(config.scenario)]


def axis_property(array: str, axis: str) -> property:
    """A read-only per-axis view ``array[:, axis]`` (None where the result has no such axis)."""
    def get(self):
        return self.axis_values(array, axis)
    get.__doc__ = f"``{array}`` on axis {axis!r}: (n,), or None where the result has no {axis!r} axis."
    return property(get)


class AxisViews:
    """The per-axis names (``error_x``, ..., ``sqrt_pcrlb_z``) of a result holding :data:`AXIS_ARRAYS` and
    ``axis_names``."""

    error_x, error_y, error_z = (axis_property("error", a) for a in POSITION_AXES)
    sigma_x, sigma_y, sigma_z = (axis_property("sigma", a) for a in POSITION_AXES)
    sqrt_crlb_x, sqrt_crlb_y, sqrt_crlb_z = (axis_property("sqrt_crlb", a) for a in POSITION_AXES)
    sqrt_pcrlb_x, sqrt_pcrlb_y, sqrt_pcrlb_z = (axis_property("sqrt_pcrlb", a) for a in POSITION_AXES)

    def axis_index(self, axis: str) -> int:
        """Column of ``axis`` in the per-axis arrays (ValueError naming the axes if there is no such axis)."""
        if axis not in self.axis_names:
            raise ValueError(f"axis must be one of {tuple(self.axis_names)}, got {axis!r}")
        return self.axis_names.index(axis)

    def axis_values(self, array: str, axis: str) -> np.ndarray | None:
        """``array[:, axis]`` of one of :data:`AXIS_ARRAYS` (None where there is no ``axis``)."""
        if array not in AXIS_ARRAYS:
            raise ValueError(f"array must be one of {AXIS_ARRAYS}, got {array!r}")
        if axis not in self.axis_names:
            return None
        return getattr(self, array)[:, self.axis_names.index(axis)]
