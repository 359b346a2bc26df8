"""The QRX designs an AoA procedure can use, by name (``--qrx`` of the CLI).

* ``planoconvex`` (default): the plano-convex lens QRX of 000 ref. [9], ray-traced
  (:class:`.qrx_planoconvex.PlanoConvexQRX`); 000 Sec. IV uses the QRXs of [9] for AoA2 and AoA1.
* ``aperture``: the aperture QRX of :class:`.qrx.QRXOptics` (saturating at the ±80° FOV of 000 Table I), the
  design this project used before; kept selectable.
"""

from __future__ import annotations

from ..errors import MeasurementError
from ..presets import VehicleVLCParams
from .qrx import QRXOptics
from .qrx_planoconvex import PlanoConvexQRX

QRX_DESIGNS = ("planoconvex", "aperture")
DEFAULT_QRX = "planoconvex"


def check_qrx(name) -> str:
    """``name`` if it is one of :data:`QRX_DESIGNS`, else a MeasurementError naming the choices."""
    if name not in QRX_DESIGNS:
        raise MeasurementError(f"qrx must be one of {list(QRX_DESIGNS)}, got {name!r}")
    return name


def qrx_optics(name: str, params: VehicleVLCParams):
    """The optics of QRX design ``name`` for the preset ``params`` (Table I area and FOV)."""
    if check_qrx(name) == "aperture":
        return QRXOptics.for_params(params)
    return PlanoConvexQRX.for_params(params)
