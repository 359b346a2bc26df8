"""The QRX designs an AoA procedure can use, by name (``--qrx`` of the CLI).

* ``planoconvex`` (default): the plano-convex lens QRX of 000 ref. [9], ray-traced
  (:class:`.qrx_planoconvex.PlanoConvexQRX`); 000 Sec. IV: "QRXs in [9] are used" for AoA2 and AoA1.
* ``aperture``: the aperture QRX of :class:`.qrx.QRXOptics` (saturating at the ±80° FOV of 000 Table I), the
  design used before the lens; it stays selectable.

The lens measures angles about 9× more precisely at the same SNR (dθ/dρ = 1.27 rad against 11.3 rad at normal
incidence). At that precision a single EKF / UKF update at the default prior (10 cm at 5 m) is off by several σ_θ
(a bearing's second-order error has RMS σ²/r² although its mean vanishes), so tracks start with the iterated
update of :mod:`tracking.filters.initiation`, which the rule there triggers from the RMS of that error.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import MeasurementError
from ..presets import VehicleVLCParams
from .qrx import QRXOptics
from .qrx_planoconvex import PlanoConvexQRX
from .receiver import BudgetedProcedure

QRX_DESIGNS = ("planoconvex", "aperture")
DEFAULT_QRX = "planoconvex"
QRX_LABELS = {"planoconvex": "the plano-convex lens QRX of 000 ref. [9] (ray-traced, FOV ±52°)",
              "aperture": "the aperture QRX (saturating at the ±80° FOV of 000 Table I)"}
"""One phrase per design, for captions and summaries."""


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


@dataclass(frozen=True)
class QrxProcedure(BudgetedProcedure):
    """A :class:`.receiver.BudgetedProcedure` that measures angles with a QRX design (AoA2, AoA1): its ``optics``
    field, else the optics of its ``qrx`` design for the preset.

    Attributes
    ----------
    min_snr, min_distance, optics, max_elements, block_elements
        As in :class:`.receiver.BudgetedProcedure` (``optics`` None: the design ``qrx`` for the preset).
    qrx : str
        QRX design when ``optics`` is None (:data:`QRX_DESIGNS`): ``"planoconvex"`` (default, the lens QRX of
        000 ref. [9]) or ``"aperture"``.
    """

    qrx: str = DEFAULT_QRX

    def __post_init__(self) -> None:
        super().__post_init__()
        check_qrx(self.qrx)

    def _optics(self, params: VehicleVLCParams):
        return qrx_optics(self.qrx, params) if self.optics is None else self.optics
