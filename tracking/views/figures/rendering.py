"""What every figure module shares (the bottom of the figures package; arrows: catalogue → per-seed modules →
common): :class:`FigureResult`, :class:`FigureUnavailableError`, the caption under a figure, PNG rendering and
atomic saving, number formatting for captions.

No matplotlib import at module level (the figure objects are passed in), so the catalogue stays cheap to import.
"""

from __future__ import annotations

import io
import textwrap
from collections.abc import Mapping
from dataclasses import dataclass, field

from tracking.io import atomic_write_bytes


@dataclass(frozen=True)
class FigureResult:
    """One reproduced figure: the matplotlib figure, its caption and the numbers drawn.

    Attributes
    ----------
    name : str
        File stem (``NAME.png``), e.g. ``"002-fig3"``.
    figure : matplotlib.figure.Figure
    seed_figure : str
        The seed figure reproduced (``"002 Fig. 3"``) or ``"none (tracking)"``.
    caption : str
        Which seed figure, its set-up, and where our numbers differ from the seed's (by how much).
    data : mapping of str to ndarray
        The arrays plotted (for tests and for readers who want the numbers).
    notes : tuple of str
        Remarks printed by the command (e.g. a method skipped because its procedure is missing).
    """

    name: str
    figure: object
    seed_figure: str
    caption: str
    data: Mapping = field(default_factory=dict)
    notes: tuple = ()


class FigureUnavailableError(Exception):
    """A figure cannot be made in this installation (e.g. a module it needs is missing): skipped with a note."""


CAPTION_FONTSIZE = 7.0
CHARS_PER_INCH = 18.5
"""Characters of a 7-pt caption per inch of figure width (wrapping; conservative for DejaVu Sans)."""

CM = 100.0
"""Centimetres per metre (axes drawn in cm)."""


def attach_caption(fig, caption: str) -> None:
    """Draw ``caption`` under the axes of ``fig`` (wrapped to the figure width; saved with a tight bounding box)."""
    width = max(40, int(fig.get_figwidth() * CHARS_PER_INCH))
    paragraphs = [textwrap.fill(p, width) for p in caption.split("\n")]
    fig.text(0.005, -0.01, "\n".join(paragraphs), ha="left", va="top", fontsize=CAPTION_FONTSIZE, wrap=False)


def png_bytes(fig, dpi: int = 120) -> bytes:
    """Render ``fig`` to PNG bytes (tight bounding box, so the caption under the axes is included)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight", pad_inches=0.12)
    return buf.getvalue()


def save_figure(fig, path, dpi: int = 130) -> None:
    """Render ``fig`` to PNG in memory and write it atomically (no half file on interruption)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    atomic_write_bytes(path, buf.getvalue())


def fmt(x: float, digits: int = 3) -> str:
    """A number with ``digits`` significant digits for a caption."""
    return f"{x:.{digits}g}"


def plain_log_ticks(axis) -> None:
    """Plain numbers (not 4×10⁰) on a log axis; minor labels only when it spans less than 1.5 decades."""
    from matplotlib.ticker import FuncFormatter, NullFormatter

    lo, hi = sorted(axis.get_view_interval())
    label = FuncFormatter(lambda v, _: f"{v:g}")
    axis.set_major_formatter(label)
    axis.set_minor_formatter(label if lo > 0 and hi / lo < 30 else NullFormatter())
