"""The 001 Chapter 4 room as the 001 figures use it (:data:`measurement.presets.KOKDOGAN_ROOM`): its constants,
receiver positions along the room diagonal, the set-up sentence of the captions and CRLB helpers.

σ² is the midpoint of the thesis's per-position range (:data:`THESIS_SIGMA2_RANGE`); :data:`SIGMA_SPREAD` is the
largest change of √CRLB this causes.
"""

from __future__ import annotations

import math

import numpy as np

from measurement import rss
from measurement.presets import KOKDOGAN_ROOM

ROOM = KOKDOGAN_ROOM
L_T = np.asarray(ROOM.led_position, dtype=float)
H = ROOM.led_position[2] - ROOM.receiver_height_m
"""LED height above the receiver plane, 2.5 m (001 Chapter 4)."""
HALF_WIDTH = 0.5 * ROOM.room_size_m[0]
THESIS_SIGMA2_RANGE = (1.8012e-16, 1.8074e-16)
"""σ²_min, σ²_max [W²] over the room as printed in 001 Chapter 4 (our σ² is their midpoint)."""
SIGMA_SPREAD = 0.5 * (THESIS_SIGMA2_RANGE[1] / ROOM.sigma2 - 1.0)
"""Largest relative change of √CRLB (∝ σ) from using the midpoint instead of the thesis's per-position σ_n²."""


def setup_caption(where: str = "along the room diagonal x = y", known_height: bool = True) -> str:
    """The set-up sentence of a 001 caption."""
    height = (f"at the known height {ROOM.receiver_height_m:g} m (H = {H:g} m)" if known_height else
              f"at height {ROOM.receiver_height_m:g} m, estimated (3-D)")
    return (f"001 Chapter 4 room: LED at (0, 0, 3) m, m = {ROOM.lambertian_order:g}, P_T = {ROOM.tx_power_w:g} W, "
            f"S = {ROOM.pd_area_m2 * 1e6:g} mm², FOV {ROOM.fov_deg:g}°, σ² = {ROOM.sigma2:.5g} W² for every PD "
            f"(thesis: {THESIS_SIGMA2_RANGE[0]:.5g}-{THESIS_SIGMA2_RANGE[1]:.5g} W² per position, i.e. √CRLB "
            f"within ±{100 * SIGMA_SPREAD:.2g} %); receiver {height}, {where}")


def diagonal_positions(D) -> np.ndarray:
    """Receiver positions (n, 3) at horizontal distance D from the room centre along x = y, at the known height."""
    D = np.atleast_1d(np.asarray(D, dtype=float))
    c = D / math.sqrt(2.0)
    return np.stack([c, c, np.full_like(c, ROOM.receiver_height_m)], axis=1)


def max_distance(R: float) -> float:
    """Largest horizontal distance from the centre with every PD of radius R inside the room [m]."""
    return rss.room_max_horizontal_distance(HALF_WIDTH, R)


def room_args():
    """(m, P_T, S, σ²) of the room for the :mod:`measurement.rss` closed forms."""
    return ROOM.lambertian_order, ROOM.tx_power_w, ROOM.pd_area_m2, ROOM.sigma2


def crlb_from_fim(F: np.ndarray, rcond: float = 1e-12) -> np.ndarray:
    """trace(F⁻¹) per (…, k, k) FIM, NaN where F is singular (fewer PDs in view than unknowns) [m²]."""
    eig = np.linalg.eigvalsh(F)
    ok = (eig[..., -1] > 0) & (eig[..., 0] > rcond * eig[..., -1])
    out = np.full(F.shape[:-2], np.nan)
    if np.any(ok):
        out[ok] = np.trace(np.linalg.inv(F[ok]), axis1=-2, axis2=-1)
    return out


def relative_error(a, b) -> np.ndarray:
    """|a / b − 1|."""
    return np.abs(np.asarray(a) / np.asarray(b) - 1.0)


def first_exceeding(D, err, level) -> float:
    """Smallest D at which ``err`` exceeds ``level`` (inf if never)."""
    idx = np.flatnonzero(np.asarray(err) > level)
    return float(D[idx[0]]) if idx.size else math.inf
