"""``vlp-track bounds``: per-step √CRLB of x11, y11 over a driving scenario from sampled variances (000 Figs. 4-6),
or of the receiver position over a robot scenario (001's SIMO RSS bound, :mod:`tracking.studies.robot_bounds`).

``--noise`` defaults to the platform's first noise (vehicles ``low``, robot ``signal-dependent``); ``--trials``,
``--seed``, ``--path``, ``--qrx``, ``--aoa1-dt`` and ``--png`` concern the driving scenarios only.
"""

from __future__ import annotations

import time

import numpy as np

import scenarios
from scenarios.highway import RATE_HZ
from tracking.cli.choices import method_help, noise_choice, scenario_help
from tracking.cli.options import (
    add_aoa1_dt_option,
    add_qrx_option,
    add_set_option,
    command_parser,
    int_range,
    scenario_overrides,
)
from tracking.errors import TrackingError
from tracking.io import atomic_write_json, check_distinct, check_memory, check_writable, memory_limit
from tracking.methods.registry import method_names, method_specs, scenario_platform
from tracking.studies.bounds import applicability, bound_sweep
from tracking.studies.robot_bounds import robot_bound_sweep
from tracking.studies.scenario_input import scenario_by_name
from tracking.views.figures.rendering import save_figure
from tracking.views.figures.vehicle import bounds_figure

MAX_TRIALS = 10**7
"""Largest --trials accepted by the parser (the memory check below usually refuses earlier)."""
BYTES_PER_DRAW = 16
"""Bytes per drawn observation, measured peak / (steps x (K + 1) x observations) of the procedures: 3.4 (PDoA) to
7.5 (RToF) x 8 bytes on the fast path; 16 leaves room for the waveform path's blocks."""


def check_trials_memory(trials: int, path: str = "fast") -> None:
    """Refuse a --trials whose draws (steps x (K + 1) x observations x BYTES_PER_DRAW) would not fit in memory."""
    steps = int(6.0 * RATE_HZ) + 1          # the longest driving scenario (platoon, 6 s)
    per_trial = steps * 6 * BYTES_PER_DRAW  # AoA1 has the most observations (6)
    check_memory(per_trial * (trials + 1), "--trials", trials, largest=max(2, memory_limit() // per_trial - 1))


def add_parser(sub) -> None:
    p = command_parser(sub, "bounds",
                       "Driving scenarios: simulate the method's parameter measurement K times at every step, sample "
                       "the variances sigma_w^2 of its observations, and evaluate the snapshot CRLB of 000 eq. "
                       "(15)/(17) of x11, y11 at the true geometry. Robot scenarios: the snapshot CRLB of the "
                       "receiver position from the SIMO RSS Fisher information (001 eq. 3.4-3.10, with the variance "
                       "term of a signal-dependent noise), analytic (no draws).")
    p.add_argument("--scenario", required=True, choices=scenarios.names(), metavar="S", help=scenario_help())
    p.add_argument("--method", required=True, choices=method_names(), metavar="M",
                   help=method_help(fusion=False) + " (a registered method of the scenario's platform)")
    p.add_argument("--noise", default=None, metavar="N",
                   help="vehicles: channel condition of 000 Table I, low or high (default: low); robot: "
                        "signal-dependent (002 eq. 5, default) or constant (001 Chapter 4's sigma^2)")
    p.add_argument("--trials", type=int_range(2, MAX_TRIALS), default=None, metavar="K",
                   help=f"K, procedure runs per step used to sample sigma_w^2 ({2} .. {MAX_TRIALS}, and the draws "
                        "must fit in a quarter of the machine's memory; default: 100; vehicles only)")
    p.add_argument("--seed", type=int_range(0), default=0, metavar="N",
                   help="seed of the variance draw (>= 0; vehicles only)")
    p.add_argument("--path", choices=("fast", "waveform"), default="fast",
                   help="signal simulation: sufficient statistics (fast) or the full 10 MHz waveform (slow)")
    add_qrx_option(p)
    add_aoa1_dt_option(p)
    add_set_option(p)
    p.add_argument("--allow-invalid", action="store_true",
                   help="study a method outside its assumptions (PDoA outside platoon, AoA1 in lane-change)")
    p.add_argument("--png", metavar="PATH", help="write the figure of 000 Figs. 4-6 for this method (vehicles)")
    p.add_argument("--json", metavar="PATH", help="write per-step results as JSON")
    p.set_defaults(func=run)


def run(args) -> int:

    platform = scenario_platform(args.scenario)
    if method_specs(args.method)[0].platform != platform:
        raise TrackingError(f"--method {args.method} is not possible in --scenario {args.scenario} (a {platform} "
                            f"scenario); use {', '.join(method_names(platform))}")
    noise = noise_choice(args.noise, platform, args.scenario)
    trials = 100 if args.trials is None else args.trials
    if platform == "vehicle":
        check_trials_memory(trials, args.path)
    elif args.png is not None:
        raise TrackingError("--png draws 000 Figs. 4-6 of a driving scenario; the robot has no such figure (use "
                            "--json)")
    for option, path in (("--png", args.png), ("--json", args.json)):
        if path is not None:
            check_writable(path, option)
    check_distinct({"--json": args.json, "--png": args.png})
    reason = applicability(args.method, args.scenario)
    if reason and not args.allow_invalid:
        raise TrackingError(f"--method {args.method} is not valid in --scenario {args.scenario}: {reason}; "
                            "pass --allow-invalid to study the resulting bias")
    overrides = scenario_overrides(args.scenario, args.set)
    start = time.perf_counter()
    scenario = scenario_by_name(args.scenario, overrides)
    if platform == "robot":
        sweep = robot_bound_sweep(scenario, noise)
        print(robot_summary_text(sweep, time.perf_counter() - start))
        ignored = [o for o, given in (("--trials", args.trials is not None), ("--seed", args.seed != 0)) if given]
        for option in ignored:
            print(f"note: {option} does not apply to the robot (its bound is analytic): ignored")
        if args.json is not None:
            atomic_write_json(args.json, robot_sweep_json(sweep))
            print(f"wrote {args.json}")
        return 0
    sweep = bound_sweep(scenario, args.method, noise, trials=trials, seed=args.seed, path=args.path,
                        allow_invalid=args.allow_invalid, qrx=args.qrx, aoa1_dt=args.aoa1_dt)
    wall = time.perf_counter() - start
    print(summary_text(sweep, wall))
    if args.json is not None:
        atomic_write_json(args.json, sweep_json(sweep))
        print(f"wrote {args.json}")
    if args.png is not None:

        save_figure(bounds_figure(scenario, {noise: [sweep]}), args.png)
        print(f"wrote {args.png}")
    return 0


def robot_sweep_json(sweep) -> dict:
    """The robot's ``--json``: scenario, method, noise, axes, t, receiver (true position, room frame), and per axis
    ``sqrt_crlb_<axis>`` (exact) and ``sqrt_crlb_variance_only_<axis>`` [m], null where unbounded; ``valid``."""
    out = {"scenario": sweep.scenario, "method": sweep.method, "noise": sweep.noise, "axes": list(sweep.axes),
           "t": sweep.t, "receiver": sweep.receiver, "valid": sweep.valid}
    for i, ax in enumerate(sweep.axes):
        out[f"sqrt_crlb_{ax}"] = sweep.sqrt_crlb[:, i]
        out[f"sqrt_crlb_variance_only_{ax}"] = sweep.sqrt_crlb_variance_only[:, i]
    return out


def robot_summary_text(sweep, wall: float) -> str:
    """Median and max √CRLB per axis of the robot's position, with and without the variance term [mm]."""
    lines = [f"bounds: scenario={sweep.scenario} method={sweep.method} noise={sweep.noise} steps={sweep.t.size} "
             f"valid={int(sweep.valid.sum())} ({wall:.2f} s)",
             f"{'':>22} {'median':>10} {'max':>10}   [mm]"]
    for i, ax in enumerate(sweep.axes):
        for label, values in (("sqrt CRLB", sweep.sqrt_crlb[:, i]),
                              ("  variance known", sweep.sqrt_crlb_variance_only[:, i])):
            fin = values[np.isfinite(values)]
            med, top = (f"{1e3 * np.median(fin):10.3g}", f"{1e3 * np.max(fin):10.3g}") if fin.size else \
                (f"{'unbounded':>10}", f"{'unbounded':>10}")
            lines.append(f"{label + ' ' + ax:>22} {med} {top}")
    lines.append("constant noise: no variance term (the two bounds are equal)" if sweep.noise == "constant" else
                 "the variance term: 1/2 tr(C^-1 dC C^-1 dC) of the signal-dependent noise (002 eq. 12, SIMO form); "
                 "'variance known' leaves it out")
    return "\n".join(lines)


def sweep_json(sweep) -> dict:
    """The ``--json`` object: keys scenario, method, noise, trials, t, P, variances, sqrt_crlb_x11/y11, valid and
    ``valid_obs``.

    ``sqrt_crlb_x11`` / ``sqrt_crlb_y11`` are numbers wherever the parameter is bounded (valid steps, and singular
    steps where it is estimable: (F⁺)_ii) and ``null`` where it is unbounded or the step invalid; ``valid`` is True
    where every observation of the step is valid and the whole parameter vector is bounded; ``valid_obs`` (steps ×
    observations, in ``observation_names`` order) marks the valid observations (their σ_w² is finite there).
    """
    meas = sweep.measurements
    valid_obs = meas.valid_obs if meas.valid_obs is not None else np.repeat(meas.valid[:, None],
                                                                            len(sweep.observation_names), axis=1)
    valid_obs = valid_obs & np.isfinite(sweep.variances)
    return {
        "scenario": sweep.scenario, "method": sweep.method, "noise": sweep.noise, "trials": sweep.trials,
        "parameter_names": list(sweep.parameter_names), "observation_names": list(sweep.observation_names),
        "t": sweep.t, "P": sweep.P, "variances": sweep.variances,
        "sqrt_crlb_x11": sweep.sqrt_crlb_x11, "sqrt_crlb_y11": sweep.sqrt_crlb_y11,
        "valid": sweep.valid, "valid_obs": valid_obs, "reason": sweep.reason,
    }


def _cm(x) -> str:
    return f"{100 * x:.3g}" if np.isfinite(x) else "unbounded"


def summary_text(sweep, wall: float) -> str:
    """Counts, then median / max √CRLB of x11, y11 and their values at the smallest and largest gap [cm].

    Statistics run over the steps where that parameter is bounded: every valid step, plus the singular steps where
    it is estimable ((F⁺)_ii, Stoica & Marzetta 2001); a parameter never bounded is printed "unbounded".
    """
    n = sweep.t.size
    v = sweep.valid
    lines = [f"bounds: scenario={sweep.scenario} method={sweep.method} noise={sweep.noise} K={sweep.trials} "
             f"steps={n} valid={int(v.sum())} ({wall:.2f} s)"]
    pairs = (("sqrt CRLB x11", sweep.sqrt_crlb_x11), ("sqrt CRLB y11", sweep.sqrt_crlb_y11))
    some = v | np.isfinite(sweep.sqrt_crlb_x11) | np.isfinite(sweep.sqrt_crlb_y11)
    if some.any():
        gap = sweep.P[:, 1]
        lines.append(f"{'':>14} {'median':>10} {'max':>10} {'at min gap':>11} {'at max gap':>11}   [cm]")
        imin = int(np.nanargmin(np.where(some, gap, np.nan)))
        imax = int(np.nanargmax(np.where(some, gap, np.nan)))
        for name, s in pairs:
            fin = s[np.isfinite(s)]
            med, top = (np.median(fin), np.max(fin)) if fin.size else (np.nan, np.nan)
            lines.append(f"{name:>14} {_cm(med):>10} {_cm(top):>10} {_cm(s[imin]):>11} {_cm(s[imax]):>11}")
        lines.append(f"gap y11 from {gap[some].min():.2f} m to {gap[some].max():.2f} m")
    singular = sweep.reason == "singular Fisher information"
    if singular.any():
        counts = ", ".join(f"{name.split()[-1]} at {int(np.count_nonzero(np.isfinite(s) & singular))}"
                           for name, s in pairs)
        lines.append(f"singular FIM at {int(singular.sum())} steps; bounded there (estimable, pseudo-inverse bound "
                     f"of Stoica & Marzetta 2001): {counts}")
    reasons, counts = np.unique(sweep.reason[~v], return_counts=True)
    for r, c in zip(reasons, counts):
        lines.append(f"invalid: {c} steps: {r}")
    return "\n".join(lines)
