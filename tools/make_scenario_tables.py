"""Regenerate scenarios/data/trajectory_*.npy, the DOP853 integrations of the kinematic bicycle for every vehicle of the
built-in driving scenarios at their defaults (scenarios/trajectory_tables.py), so that building them needs no
``scipy.integrate`` import.

Usage: ``python tools/make_scenario_tables.py [--check]`` (``--check``: compare with the shipped files to the
cross-machine tolerance of ``tools/reproduce.py``, exit 1 if one differs or is missing; another processor's
floating-point kernels move the integration by a few ulp). Stale tables (of inputs no built-in scenario uses any
more) are removed."""

from __future__ import annotations

import argparse
import io
import sys
from pathlib import Path

import numpy as np

from scenarios import kinematics, registry, trajectory_tables

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))                      # for tools.reproduce when run as a script

from tools.reproduce import differences  # noqa: E402

DATA = ROOT / "scenarios" / "data"


def tables() -> dict[str, np.ndarray]:
    """File name → integrated states of every vehicle of every built-in driving scenario (defaults), integrated
    afresh: ``BicycleModel.simulate`` is run with the table look-up off and its integrations recorded."""
    found: dict[str, np.ndarray] = {}
    original_read = kinematics.read_states
    original_integrate = kinematics.BicycleModel.integrate_states

    def record(model, t, speed, steer, pose0):
        states = original_integrate(model, t, speed, steer, pose0)
        name = trajectory_tables.table_name(model.wheelbase, t, speed, steer, pose0, kinematics.METHOD,
                                            kinematics.RTOL, kinematics.ATOL)
        if name is not None:
            found[name] = states
        return states

    kinematics.read_states = lambda name, n: None
    kinematics.BicycleModel.integrate_states = record
    try:
        for name in registry.VEHICLE_SCENARIOS:
            registry.get(name)
    finally:
        kinematics.read_states = original_read
        kinematics.BicycleModel.integrate_states = original_integrate
    return found


def npy_bytes(states: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(states, dtype="<f8"), allow_pickle=False)
    return buf.getvalue()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with the shipped tables instead of writing")
    args = parser.parse_args(argv)
    fresh = tables()
    bad = 0
    for name, states in fresh.items():
        path = DATA / name
        if args.check:
            problems = differences(np.load(path, allow_pickle=False), states) if path.exists() else ["missing"]
            print(f"{name}: {'up to date' if not problems else 'differs from a fresh integration: '}"
                  + "; ".join(problems[:4]))
            bad += bool(problems)
            continue
        data = npy_bytes(states)
        DATA.mkdir(exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_bytes(data)
        tmp.replace(path)
        print(f"wrote {path}")
    for stale in sorted(set(p.name for p in DATA.glob("trajectory_*.npy")) - set(fresh)):
        if args.check:
            print(f"{stale}: stale (no built-in scenario uses it)")
            bad += 1
        else:
            (DATA / stale).unlink()
            print(f"removed {DATA / stale}")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
