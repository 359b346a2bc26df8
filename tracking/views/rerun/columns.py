"""Senders and styles of a recording: every temporal value goes through ``send_columns`` (one call per entity),
its style is logged once as static data (``RERUN_NOTES.md``: per-step ``log`` calls are 100× slower).

Rows that are not finite are left out of a series rather than logged as NaN. rerun is imported inside the
functions (it is heavy, and only needed when a recording is written).
"""

from __future__ import annotations

import numpy as np

from tracking.views.rerun.entities import TIMELINE


def time_column(t):
    """The ``time`` index of ``send_columns`` for times ``t`` [s] (a duration timeline)."""
    import rerun as rr
    return [rr.TimeColumn(TIMELINE, duration=np.asarray(t, dtype=float))]


def send_scalars(rec, path: str, t: np.ndarray, values, keep=None) -> int:
    """Send one series (values (n,)) or several in one entity (values (n, k)); rows not all finite are left out."""
    import rerun as rr
    v = np.asarray(values, dtype=float)
    if v.ndim == 1:
        v = v[:, None]
    ok = np.all(np.isfinite(v), axis=1)
    if keep is not None:
        ok &= keep
    count = int(np.count_nonzero(ok))
    if count == 0:
        return 0
    cols = rr.Scalars.columns(scalars=v[ok].ravel())
    if v.shape[1] > 1:
        cols = cols.partition(np.full(count, v.shape[1]))
    rec.send_columns(path, indexes=time_column(t[ok]), columns=cols)
    return count


def style_lines(rec, path: str, names, colors, widths=None) -> None:
    """Static line style (legend names, colours, widths) of the series in one entity."""
    import rerun as rr
    rec.log(path, rr.SeriesLines(names=list(names), colors=list(colors),
                                 widths=list(widths) if widths is not None else None), static=True)


def style_points(rec, path: str, name: str, color, marker: str = "cross", size: float = 4.0) -> None:
    """Static point style of a series drawn as markers (gated updates, invalid steps)."""
    import rerun as rr
    rec.log(path, rr.SeriesPoints(names=[name], colors=[color], markers=[marker], marker_sizes=[size]), static=True)


def send_points2d(rec, path: str, t, positions, per_row: int, keep=None) -> None:
    """positions (n, per_row, 2); rows with a non-finite point are left out."""
    import rerun as rr
    p = np.asarray(positions, dtype=float).reshape(len(t), per_row, 2)
    ok = np.all(np.isfinite(p), axis=(1, 2))
    if keep is not None:
        ok &= keep
    if not ok.any():
        return
    cols = rr.Points2D.columns(positions=p[ok].reshape(-1, 2))
    if per_row > 1:
        cols = cols.partition(np.full(int(ok.sum()), per_row))
    rec.send_columns(path, indexes=time_column(t[ok]), columns=cols)


def send_strips2d(rec, path: str, t, strips, keep=None) -> None:
    """strips (n, m, 2): one polyline per row; rows with a non-finite point are left out."""
    import rerun as rr
    s = np.asarray(strips, dtype=float)
    ok = np.all(np.isfinite(s), axis=(1, 2))
    if keep is not None:
        ok &= keep
    if not ok.any():
        return
    cols = rr.LineStrips2D.columns(strips=s[ok]).partition(np.ones(int(ok.sum()), dtype=int))
    rec.send_columns(path, indexes=time_column(t[ok]), columns=cols)


def send_arrows2d(rec, path: str, t, origins, vectors) -> None:
    """origins, vectors (n, 2): one arrow per row; rows with a non-finite value are left out."""
    import rerun as rr
    o = np.asarray(origins, dtype=float)
    v = np.asarray(vectors, dtype=float)
    ok = np.all(np.isfinite(o), axis=1) & np.all(np.isfinite(v), axis=1)
    if not ok.any():
        return
    rec.send_columns(path, indexes=time_column(t[ok]),
                     columns=rr.Arrows2D.columns(origins=o[ok], vectors=v[ok]))


def ui_radius(radius: float):
    """A radius in UI points (constant on screen at any zoom)."""
    import rerun as rr
    return rr.components.Radius.ui_points(radius)


def style_points2d(rec, path, colors, radius=4.0, labels=None) -> None:
    """Static colours, radius [UI points] and labels of a Points2D entity."""
    import rerun as rr
    rec.log(path, rr.Points2D.from_fields(colors=colors, radii=ui_radius(radius), labels=labels,
                                          show_labels=labels is not None), static=True)


def style_strips2d(rec, path, color, radius=1.0, label=None) -> None:
    """Static colour, radius [UI points] and label of a LineStrips2D entity."""
    import rerun as rr
    rec.log(path, rr.LineStrips2D.from_fields(colors=[color], radii=ui_radius(radius),
                                              labels=[label] if label else None, show_labels=False), static=True)
