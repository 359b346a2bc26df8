"""argparse ``type=`` functions for numeric options: the message names the valid range (argparse adds the option).

``vlp-track bounds --seed -1`` → ``vlp-track bounds: error: argument --seed: must be an integer >= 0, got '-1'``.
NaN, inf and values outside the range are refused; integers accept integer spellings and exact ones in
scientific notation (``1e3``), nothing fractional.
"""

from __future__ import annotations

import argparse
import math


def _range_text(lo, hi) -> str:
    if hi is None:
        return f">= {lo}"
    return f"in [{lo}, {hi}]"


def int_range(lo: int, hi: int | None = None):
    """A ``type=`` function accepting integers in [lo, hi] (hi None: no upper limit)."""

    def parse(text: str) -> int:
        try:
            value = int(str(text).strip().replace("_", ""), 10)
        except ValueError:
            try:
                f = float(text)             # 1e3: an integer in scientific notation
            except ValueError:
                f = math.nan
            if not (math.isfinite(f) and f.is_integer() and abs(f) < 2**53):
                raise argparse.ArgumentTypeError(f"must be an integer {_range_text(lo, hi)}, got {text!r}") from None
            value = int(f)
        if value < lo or (hi is not None and value > hi):
            raise argparse.ArgumentTypeError(f"must be an integer {_range_text(lo, hi)}, got {text!r}")
        return value

    parse.__name__ = "integer"
    return parse


def float_range(lo: float, hi: float | None = None, *, lo_open: bool = False, unit: str = ""):
    """A ``type=`` function accepting finite numbers in [lo, hi] (``lo_open``: (lo, hi])."""
    u = f" {unit}" if unit else ""

    def parse(text: str) -> float:
        bound = f"> {lo:g}{u}" if lo_open else f">= {lo:g}{u}"
        if hi is not None:
            bound += f" and <= {hi:g}{u}"
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a finite number {bound}, got {text!r}") from None
        if not math.isfinite(value) or value < lo or (lo_open and value == lo) or (hi is not None and value > hi):
            raise argparse.ArgumentTypeError(f"must be a finite number {bound}, got {text!r}")
        return value

    parse.__name__ = "number"
    return parse
