"""The QRX designs an AoA procedure can use, by name (``--qrx`` of the CLI).

* ``planoconvex``: the plano-convex lens QRX of 000 ref. [9], ray-traced (:class:`.qrx_planoconvex.PlanoConvexQRX`);
  000 Sec. IV uses the QRXs of [9] for AoA2 and AoA1, and the Section IV reproduction (``docs/SECTION_IV.md``)
  uses it.
* ``aperture`` (default): the aperture QRX of :class:`.qrx.QRXOptics` (saturating at the ±80° FOV of 000 Table I).

Why the default is still the aperture QRX: the lens measures angles about 9× more precisely at the same SNR
(dθ/dρ = 1.27 rad against 11.3 rad at normal incidence), and at that precision the EKF / UKF trackers are not yet
consistent from their default prior: in matched ``platoon`` AoA2 studies (K = 277, 4 seeds) two of four runs have
their first updates rejected by the χ² gate and are re-initialised after 20 consecutive rejections (NEES mean
6.9 and 13.4 against 6), where the aperture QRX gives four consistent runs. The bounds are unaffected; the trackers
need an initiation matched to millimetre-level bearings first.
"""

from __future__ import annotations

from ..errors import MeasurementError
from ..presets import VehicleVLCParams
from .qrx import QRXOptics
from .qrx_planoconvex import PlanoConvexQRX

QRX_DESIGNS = ("planoconvex", "aperture")
DEFAULT_QRX = "aperture"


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
