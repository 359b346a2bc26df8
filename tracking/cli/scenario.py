"""``vlp-track scenario NAME [--png PATH] [--json PATH] [--set NAME=VALUE ...] [--params]``: ground truth and
per-step geometry of a scenario; ``--params`` lists its parameters (default, unit, valid range, meaning: the
declarations of :mod:`scenarios.parameters`) that ``--set`` changes here and in ``bounds``, ``run``, ``mc``; with
``--json`` they are written as ``{"name", "parameters": [{name, default, unit, valid, description, kind}]}``.

Prints a summary (duration, steps, gap / distance / relative-heading ranges and validity counts for the vehicle
scenarios; distance from the room centre, height and speed for the robot ones) and optionally exports the ground
truth as JSON and a PNG of the relative trajectory (vehicles, 000 Figs. 4-6 top panels) or of the path in the room
(robot, 001 Chapter 4).

JSON keys — vehicle scenarios: ``name``, ``rate_hz``, ``t`` (n), ``tx`` (n × 2 × 2, TX j at (x1j, y1j) in the ego
frame), ``relative_heading`` (n, rad), ``ego_pose`` and ``target_pose`` (n × 3: rear-axle x, y [m] and heading
[rad] in the road frame), ``L``, ``D`` [m], and the per-step booleans ``parallel``, ``far_field``, ``in_fov``.
Robot scenarios: ``t`` (n), ``receiver`` (n × 3, room frame), ``led`` (3), ``offsets`` and ``normals`` (N × 3,
room-frame axes, from ``measurement.layouts``).
"""

from __future__ import annotations

import argparse
import io
import math

import numpy as np

from measurement import layouts

# submodule imports (not ``import scenarios``): they also work where a ``tests/scenarios`` directory on sys.path
# makes the top-level name resolve to a namespace package
from scenarios.chain import ChainScenario
from scenarios.errors import ScenarioError
from scenarios.indoor import CustomLayout, RobotScenario, UniformCircular
from scenarios.plotting import plot_scenario
from scenarios.registry import names, parameter_table
from scenarios.vehicles import VehicleScenario
from tracking.cli.options import add_set_option, command_parser, scenario_overrides
from tracking.io import atomic_write_bytes, atomic_write_json, check_distinct, check_writable
from tracking.studies.scenario_input import scenario_by_name


def add_parser(subparsers) -> argparse.ArgumentParser:
    valid = ", ".join(names())
    p = command_parser(subparsers, "scenario",
                       "Build a scenario's ground truth at its sampling rate (200 Hz by default), print a summary "
                       "(duration, steps, gap and relative-heading ranges, validity counts) and optionally export "
                       "it as JSON and PNG. Files are written atomically (temporary name, then rename); an "
                       "unwritable path fails before any work.")
    p.add_argument("name", metavar="NAME", help=f"scenario name, one of: {valid}")
    p.add_argument("--params", action="store_true",
                   help="list the scenario's parameters (for --set here and in bounds, run, mc): name, default, "
                        "unit, valid range, meaning; --json writes them as JSON")
    add_set_option(p)
    p.add_argument("--png", metavar="PATH", default=None,
                   help="write a PNG: the target's trajectory in the ego frame with heading arrows (vehicle "
                        "scenarios) or the receiver's path in the room (robot scenarios)")
    p.add_argument("--json", metavar="PATH", default=None,
                   help="write the ground truth as JSON (vehicles: name, rate_hz, t, tx, relative_heading, "
                        "ego_pose, target_pose, L, D, parallel, far_field, in_fov; robots: t, receiver, led, "
                        "offsets, normals)")
    p.set_defaults(func=run)
    return p


def _layout_arrays(layout) -> tuple[np.ndarray, np.ndarray]:
    """Offsets and normals (N, 3) of a layout specification, via ``measurement.layouts``."""
    if isinstance(layout, CustomLayout):
        return np.asarray(layout.offsets, dtype=float), np.asarray(layout.normals, dtype=float)
    if isinstance(layout, UniformCircular):
        offsets, normals = layouts.uniform_circular(layout.N, layout.R, layout.beta, shift=layout.shift)
        return np.asarray(offsets, dtype=float), np.asarray(normals, dtype=float)
    # concentric circles: one uniform circle per radius, stacked (001 Proposition 1)
    parts = [layouts.uniform_circular(n, r, layout.beta, shift=s)
             for r, n, s in zip(layout.radii, layout.counts, layout.circle_shifts)]
    return (np.concatenate([np.asarray(o, dtype=float) for o, _ in parts]),
            np.concatenate([np.asarray(n, dtype=float) for _, n in parts]))


def vehicle_json(sc: VehicleScenario) -> dict:
    """The JSON document of a vehicle scenario (exactly the keys of the module docstring)."""
    return {"name": sc.name, "rate_hz": sc.rate_hz, "t": sc.t, "tx": sc.tx, "relative_heading": sc.relative_heading,
            "ego_pose": sc.ego_pose, "target_pose": sc.target_pose, "L": sc.L, "D": sc.D, "parallel": sc.parallel,
            "far_field": sc.far_field, "in_fov": sc.in_fov}


def robot_json(sc: RobotScenario) -> dict:
    """The JSON document of a robot scenario: t, receiver, led, offsets, normals."""
    offsets, normals = _layout_arrays(sc.layout)
    return {"t": sc.t, "receiver": sc.receiver, "led": sc.led, "offsets": offsets, "normals": normals}


def _range(lo_hi, fmt=".3f") -> str:
    lo, hi = lo_hi
    return f"{lo:{fmt}} .. {hi:{fmt}}"


def chain_json(sc: ChainScenario) -> dict:
    """The JSON document of a platoon chain: name, rate_hz, t, n_vehicles, poses (leader first), leader_tx1 (in
    each follower's ego frame) and every link's vehicle document."""
    return {"name": sc.name, "rate_hz": sc.rate_hz, "t": sc.t, "n_vehicles": sc.n_vehicles, "poses": sc.poses,
            "leader_tx1": sc.leader_tx1, "links": [vehicle_json(link) for link in sc.links]}


def summary_lines(sc) -> list[str]:
    if isinstance(sc, ChainScenario):
        lines = [f"scenario {sc.name}: {sc.n_vehicles} vehicles, {sc.duration:.3f} s, {sc.n_steps} steps at "
                 f"{sc.rate_hz:g} Hz; link i = follower i tracking vehicle i - 1"]
        for i, link in enumerate(sc.links, start=1):
            lines += [f"link {i}:"] + ["  " + line for line in summary_lines(link)[1:]]
        return lines
    s = sc.summary()
    lines = [f"scenario {s['name']}: {s['duration_s']:.3f} s, {s['steps']} steps at {s['rate_hz']:g} Hz"]
    if isinstance(sc, VehicleScenario):
        n = s["steps"]
        lines += [
            f"  gap               {_range(s['gap_m'])} m",
            f"  TX-RX distance    {_range(s['distance_m'])} m",
            f"  relative heading  {_range(s['relative_heading_deg'])} deg",
            f"  L, D              {sc.L:g} m, {sc.D:g} m",
            "  validity (steps)  " + ", ".join(f"{k} {v}/{n}" for k, v in s["counts"].items()),
            f"  tolerances        parallel |psi| < {sc.parallel_tol:g} rad, constant heading |dpsi| <= "
            f"{sc.heading_step_tol:g} rad/step, far field d >= {sc.min_distance:g} m, FOV +-"
            f"{math.degrees(sc.fov):g} deg",
        ]
    else:
        lines += [
            f"  distance from centre {_range(s['distance_from_centre_m'])} m",
            f"  height               {_range(s['height_m'])} m (known height: {s['known_height']})",
            f"  speed                {_range(s['speed_m_s'])} m/s",
            f"  receiver layout      {type(sc.layout).__name__}, {s['photodiodes']} photodiodes",
        ]
    return lines


def params_lines(name: str, table) -> list[str]:
    """The ``--params`` table: name, default, unit, valid range, meaning (one parameter a line)."""
    w = max(len(q.valid) for q in table) + 2
    lines = [f"scenario {name}: parameters (vlp-track ... --set NAME=VALUE)",
             f"  {'name':<22}{'default':>12}  {'unit':<10}{'valid':<{w}}meaning"]
    for q in table:
        default = "-" if q.kind == "object" else ("none" if q.default is None else f"{q.default:g}"
                                                 if isinstance(q.default, float) else str(q.default).lower())
        lines.append(f"  {q.name:<22}{default:>12}  {q.unit or '-':<10}{q.valid:<{w}}{q.description}")
    return lines


def _png_bytes(sc) -> bytes:

    ax = plot_scenario(sc)
    buf = io.BytesIO()
    ax.figure.savefig(buf, format="png", dpi=120)
    return buf.getvalue()


def run(args) -> int:
    # fail on bad output paths (and a missing layouts module) before any work
    png = check_writable(args.png, "--png") if args.png is not None else None
    out = check_writable(args.json, "--json") if args.json is not None else None
    check_distinct({"--json": out, "--png": png})
    if args.name not in names():
        raise ScenarioError(f"unknown scenario {args.name!r}; valid names: {', '.join(names())}")
    if args.params:
        table = parameter_table(args.name)
        for line in params_lines(args.name, table):
            print(line)
        if out is not None:
            atomic_write_json(out, {"name": args.name, "parameters": [
                {"name": q.name, "default": q.default if q.kind != "object" else None, "unit": q.unit,
                 "valid": q.valid, "description": q.description, "kind": q.kind} for q in table]})
            print(f"wrote {out}")
        return 0
    sc = scenario_by_name(args.name, scenario_overrides(args.name, args.set))
    for line in summary_lines(sc):
        print(line)
    if out is not None:
        doc = (vehicle_json(sc) if isinstance(sc, VehicleScenario) else chain_json(sc)
               if isinstance(sc, ChainScenario) else robot_json(sc))
        atomic_write_json(out, doc)
        print(f"wrote {out}")
    if png is not None:
        atomic_write_bytes(png, _png_bytes(sc))
        print(f"wrote {png}")
    return 0
