"""Print the AoA rows of docs/SECTION_IV.md and the comparisons against RToF, for one QRX design.

Usage: ``python tools/section_iv_numbers.py [planoconvex|aperture]`` (bound_sweep with trials=100, seed=1).
"""

from __future__ import annotations

import sys

import numpy as np

import scenarios
from tracking.studies.bounds import bound_sweep


def row(name, method, noise, s):
    b = np.hypot(s.sqrt_crlb_x11, s.sqrt_crlb_y11)[s.valid]
    if b.size == 0:
        return f"| {name} | {method} | {noise} | 0/{s.t.size} | — | — | — | — | — |"
    return (f"| {name} | {method} | {noise} | {s.valid.sum()}/{s.t.size} | {100 * np.median(b):.3g} cm | "
            f"{100 * b.min():.3g} | {100 * b.max():.3g} | {100 * np.mean(b < 0.1):.0f} % | "
            f"{100 * np.mean(b < 0.3):.0f} % |")


def main(qrx: str = "planoconvex") -> None:
    sweeps = {}
    for name, methods in (("platoon", ("rtof", "aoa2", "aoa1")), ("join", ("rtof", "aoa2", "aoa1")),
                          ("lane-change", ("rtof", "aoa2"))):
        sc = scenarios.get(name)
        for method in methods:
            for noise in ("low", "high"):
                s = bound_sweep(sc, method, noise, trials=100, seed=1, qrx=qrx)
                sweeps[name, method, noise] = s
                if method != "rtof":
                    print(row(name, method, noise, s))
    s = sweeps["platoon", "aoa2", "low"]
    b = np.hypot(s.sqrt_crlb_x11, s.sqrt_crlb_y11)
    print(f"platoon aoa2 low: 2-D bound first >= 10 cm at a gap of {s.P[np.argmax(b >= 0.1), 1]:.1f} m")
    for noise in ("low", "high"):
        r, a = sweeps["lane-change", "rtof", noise], sweeps["lane-change", "aoa2", noise]
        both = r.valid & a.valid
        br = np.hypot(r.sqrt_crlb_x11, r.sqrt_crlb_y11)[both]
        ba = np.hypot(a.sqrt_crlb_x11, a.sqrt_crlb_y11)[both]
        print(f"lane-change {noise}: AoA2 better than RToF at {100 * np.mean(ba < br):.0f} % of {both.sum()} steps; "
              f"median AoA2 {100 * np.median(ba):.3g} cm vs RToF {100 * np.median(br):.3g} cm")
    for name in ("join",):
        for m in ("rtof", "aoa2"):
            s = sweeps[name, m, "low"]
            b = np.hypot(s.sqrt_crlb_x11, s.sqrt_crlb_y11)[s.valid]
            print(f"join {m} low: median {100 * np.median(b):.3g} cm, <= 30 cm at {100 * np.mean(b <= 0.3):.0f} %")


if __name__ == "__main__":
    main(*sys.argv[1:])
