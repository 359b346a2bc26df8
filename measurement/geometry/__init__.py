"""Observation models G(P) of the four vehicle VLC localization methods of 000, with analytic Jacobians.

Each model is a frozen dataclass exposing

* ``parameter_names`` — the entries of P, paper ordering (000 eq. 18b, 20b, 24b);
* ``observation_names`` — the entries of G (000 eq. 18a, 20a, 22a, 24a);
* ``angular`` — True for angle observations (their residuals wrap to (−π, π]);
* ``h(P)`` — G(P); ``jacobian(P)`` — ∂G/∂P of shape (len(G), len(P)).

* ``from_separations(L, D)`` — the model for receiver / transmitter separations L, D [m];
* ``initial_guess(z)`` — P from one noisy G in closed form (000 Fig. 2, :mod:`.inverse`).

``h`` and ``jacobian`` take one parameter vector, shape (p,), or a time-major stack, shape (n, p), and return
(m,) / (m, p) or (n, m) / (n, m, p); a stack is evaluated without a Python loop over its rows. Each formula is
written once, in the rows the model is built from (:data:`.base.RANGE`, :data:`.base.BEARING`,
:func:`.pdoa.pdoa_rows`, :func:`.aoa1.aoa1_rows`), for floats or arrays; the tracker's kernels
(:mod:`tracking.methods.kernels`) compose the same rows with its state → P maps.

Frame (000 Fig. 1, docs/ARCHITECTURE.md): ego frame with RX1 at the origin, RX2 at (L, 0), +y forward towards
the target; TX1 at (x11, y11), TX2 at (x12, y12). d_ij and θ_ij are from TX j to RX i; θ_ij is measured from +x
with ``atan2`` (000 eq. 3 and 10 print arctan(y/x), which loses the quadrant).

Models
------
:class:`PDoA`
    000 eq. (6) / (19): P = [x11, y11], G = [Δd_A, Δd_B], Δd_A = d11 − d12, Δd_B = d21 − d22, with TX2 =
    (x11 + D, y11) (longitudinally parallel vehicles). 000 eq. (5) reads as a difference between receivers; (6) and
    (19), which the CRLB uses, are differences between the two transmitters at one receiver (seeds README).
:class:`RToF`
    000 eq. (8) / (21): P = [x11, y11, x12, y12], G = [d11, d12, d21, d22].
:class:`AoA2`
    000 eq. (10) / (23): same P, G = [θ11, θ12, θ21, θ22]. 000 eq. (23a) prints sqrt(x² + y²) in the denominator;
    the derivative of atan2(y, x) has x² + y² (as in 23b), which is what is implemented.
:class:`AoA1`
    000 eq. (12)-(13) / (24): one receiver (RX1), two instants t and t + Δt, constant relative heading (the target
    translates by (d_x, d_y) relative to the ego during Δt).

Degenerate geometry raises :class:`~measurement.errors.MeasurementError`: a transmitter at a receiver (distance
below :data:`MIN_DISTANCE`, where ranges and bearings are not differentiable) and, for AoA1, a zero relative
displacement (α undefined).
"""

from __future__ import annotations

from .aoa1 import AoA1
from .base import MAX_COORDINATE, MIN_DISTANCE, ObservationModel
from .pdoa import PDoA
from .per_link import AoA2, RToF

__all__ = ["MAX_COORDINATE", "METHODS", "MIN_DISTANCE", "AoA1", "AoA2", "ObservationModel", "PDoA", "RToF"]

METHODS = {"pdoa": PDoA, "rtof": RToF, "aoa2": AoA2, "aoa1": AoA1}
"""Model class per method name (as used by the procedures and the CLI)."""
