"""Regenerate measurement/data/qrx_planoconvex.csv, the ray-traced response of the lens QRX of 000 ref. [9].

Usage: ``python tools/make_qrx_table.py [--check]`` (``--check``: compare with the shipped file, exit 1 if it
differs; numbers to the cross-machine tolerance of ``tools/reproduce.py``, the text exactly). The trace is
:func:`measurement.procedures.qrx_raytrace.trace_columns` (exact refraction, Fresnel losses); the table format is
:func:`measurement.procedures.qrx_planoconvex.format_table`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from measurement.procedures.qrx_planoconvex import TABLE_N_GRID, format_table, response_table
from measurement.procedures.qrx_raytrace import PlanoConvexLens

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))                      # for tools.reproduce when run as a script

from tools.reproduce import text_differences  # noqa: E402

TABLE = ROOT / "measurement" / "data" / "qrx_planoconvex.csv"


def table_text() -> str:
    """The CSV text the shipped table must equal."""
    lens = PlanoConvexLens()
    psi, fm, fp, a0 = response_table(lens)
    return format_table(psi, fm, fp, a0, lens, TABLE_N_GRID)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with the shipped table instead of writing it")
    args = parser.parse_args(argv)
    text = table_text()
    if args.check:
        problems = text_differences(TABLE.read_text(), text)
        print("table up to date" if not problems else f"{TABLE} differs from a fresh trace: " + "; ".join(problems[:4]))
        return 1 if problems else 0
    tmp = TABLE.with_suffix(".tmp")
    tmp.write_text(text)
    tmp.replace(TABLE)
    print(f"wrote {TABLE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
