"""Regenerate measurement/data/counter_quantisation_*.csv, the phase counter's σ-only quantisation term G(σ) of
measurement/procedures/counter_fast.py eq. (2) for the default designs of the presets (low and high noise of
000 Table I), so that no process pays the ~0.1-0.2 s of computing it.

Usage: ``python tools/make_counter_tables.py [--check]`` (``--check``: compare with the shipped files, exit 1 if
one differs or is missing; numbers are compared to the cross-machine tolerance of ``tools/reproduce.py``, the text
exactly, since another processor's kernels move G by a few ulp).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from measurement.presets import vehicle_preset
from measurement.procedures.counter_design import PhaseCounterDesign
from measurement.procedures.counter_fast import (
    format_quantisation_table,
    quantisation_table_name,
    quantisation_values,
)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))                      # for tools.reproduce when run as a script

from tools.reproduce import text_differences  # noqa: E402

DATA = ROOT / "measurement" / "data"
PRESETS = ("low", "high")


def tables() -> dict[str, str]:
    """File name → CSV text of every shipped table (one per distinct design of the presets)."""
    out = {}
    for noise in PRESETS:
        design = PhaseCounterDesign.for_params(vehicle_preset(noise))
        _, G, S0 = quantisation_values(design)
        out[quantisation_table_name(design)] = format_quantisation_table(design, G, S0)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with the shipped tables instead of writing")
    args = parser.parse_args(argv)
    bad = 0
    for name, text in tables().items():
        path = DATA / name
        if args.check:
            problems = text_differences(path.read_text(), text) if path.exists() else ["missing"]
            print(f"{name}: {'up to date' if not problems else 'differs from a fresh computation: '}"
                  + "; ".join(problems[:4]))
            bad += bool(problems)
            continue
        tmp = path.with_suffix(".tmp")
        tmp.write_text(text)
        tmp.replace(path)
        print(f"wrote {path}")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
