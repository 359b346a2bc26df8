"""The tracked point's error plane (``/error``): estimate − truth, with the filter's and the PCRLB's n-σ
ellipses; the truth sits at the origin, so whether the origin lies inside the filter ellipse is visible at any
zoom. Shared by the vehicle scene (TX1) and the robot room (the receiver).
"""

from __future__ import annotations

import numpy as np

from tracking.views.rerun.columns import send_points2d, send_strips2d, style_points2d, style_strips2d, ui_radius
from tracking.views.rerun.entities import COLORS, DEFAULT_N_SIGMA, sigma_tag
from tracking.views.rerun.geometry import covariance_ellipses


def log_error_plane(rec, t, error, P_xy, pcrlb_xy=None, n_sigma: float = DEFAULT_N_SIGMA) -> list[str]:
    """The tracked point's error plane (``/error``, y-up): estimate − truth as a trail, the filter's n-σ ellipse
    around it and the PCRLB's around the origin (the truth).

    Parameters
    ----------
    rec : rerun.RecordingStream
    t : (n,) [s]
    error : (n, 2) [m]
        x̂ − x, ŷ − y of the tracked point.
    P_xy : (n, 2, 2) [m²]
        Filter covariance of (x, y).
    pcrlb_xy : (n, 2, 2) [m²], optional
    n_sigma : float

    Returns
    -------
    list of str
        The trail entities.
    """
    import rerun as rr
    t = np.asarray(t, dtype=float)
    e = np.asarray(error, dtype=float)
    tag = sigma_tag(n_sigma)
    rec.log("error", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
    rec.log("error/truth", rr.Points2D([[0.0, 0.0]], colors=[COLORS["truth"]], radii=ui_radius(5.0), labels=["truth"]),
            static=True)
    style_points2d(rec, "error/estimate", [COLORS["estimate"]], 1.5)
    send_points2d(rec, "error/estimate", t, e, 1)
    strips, keep = covariance_ellipses(e, P_xy, n_sigma)
    style_strips2d(rec, f"error/ellipse_{tag}", COLORS["estimate"], 1.0, f"{n_sigma:g}σ filter")
    send_strips2d(rec, f"error/ellipse_{tag}", t[keep], strips)
    if pcrlb_xy is not None:
        strips, keep = covariance_ellipses(np.zeros_like(e), pcrlb_xy, n_sigma)
        style_strips2d(rec, f"error/pcrlb_ellipse_{tag}", COLORS["pcrlb_ellipse"], 1.0, f"{n_sigma:g}σ PCRLB")
        send_strips2d(rec, f"error/pcrlb_ellipse_{tag}", t[keep], strips)
    return ["error/estimate"]
