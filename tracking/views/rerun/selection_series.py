"""The member ``--method best`` used at each step, in a run's recording: the series ``/series/method`` (the
member's index in the fusion, −1 where none bounds TX1) and one ``/log/method`` TextLog line at every switch
(:mod:`tracking.studies.selection`)."""

from __future__ import annotations

import numpy as np

from tracking.views.rerun.columns import send_scalars, style_lines, time_column
from tracking.views.rerun.entities import COLORS

__all__ = ["SELECTION_SERIES", "log_selection"]

SELECTION_SERIES = "series/method"


def log_selection(rec, result) -> int:
    """Log the choice of a ``best`` run (nothing for other runs); returns the number of switches logged."""
    sel = getattr(result, "selection", None)
    if sel is None:
        return 0
    import rerun as rr
    t = np.asarray(result.t, dtype=float)
    names = ", ".join(f"{j} {n}" for j, n in enumerate(sel.names))
    style_lines(rec, SELECTION_SERIES, [f"member used ({names}; -1 none)"], [COLORS["estimate"]])
    send_scalars(rec, SELECTION_SERIES, t, np.asarray(sel.choice, dtype=float))
    switches = sel.switches()
    if switches.size:
        labels = ["none" if j < 0 else sel.names[j] for j in sel.choice.tolist()]
        texts = [f"best: {labels[k - 1]} -> {labels[k]} (tr CRLB of TX1: "
                 + ", ".join(f"{n} {np.sqrt(b) * 100:.3g} cm" for n, b in zip(sel.names, sel.bound[k])
                             if np.isfinite(b)) + ")" for k in switches]
        rec.send_columns("log/method", indexes=time_column(t[switches]),
                         columns=rr.TextLog.columns(text=texts, level=["INFO"] * len(texts)))
    return int(switches.size)
