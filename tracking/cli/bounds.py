"""``vlp-track bounds``: per-step √CRLB of x11, y11 over a scenario from sampled variances (000 Figs. 4-6)."""

from __future__ import annotations

import argparse
import time

import numpy as np

from tracking.io import atomic_write_json, check_writable
from tracking.methods.registry import method_names

SCENARIOS = ("platoon", "join", "lane-change")


def add_parser(sub) -> None:
    p = sub.add_parser(
        "bounds", help="per-step sqrt(CRLB) of x11, y11 over a driving scenario (000 Figs. 4-6)",
        description="Simulate the method's parameter measurement K times at every step of a driving scenario, "
                    "sample the variances sigma_w^2 of its observations, and evaluate the snapshot CRLB of "
                    "000 eq. (15)/(17) at the true geometry.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--scenario", required=True, choices=SCENARIOS, help="driving scenario of 000 Section IV")
    p.add_argument("--method", required=True, choices=method_names("vehicle"),
                   help="VLP method whose bound is evaluated (a registered vehicle method)")
    p.add_argument("--noise", required=True, choices=("low", "high"), help="channel condition of 000 Table I")
    p.add_argument("--trials", type=int, default=100, help="K, procedure runs per step used to sample sigma_w^2")
    p.add_argument("--seed", type=int, default=0, help="seed of the variance draw")
    p.add_argument("--path", choices=("fast", "waveform"), default="fast",
                   help="signal simulation: sufficient statistics (fast) or the full 10 MHz waveform (slow)")
    p.add_argument("--allow-invalid", action="store_true",
                   help="study a method outside its assumptions (PDoA outside platoon, AoA1 in lane-change)")
    p.add_argument("--png", metavar="PATH", help="write the figure of 000 Figs. 4-6 for this method")
    p.add_argument("--json", metavar="PATH", help="write per-step results as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    import scenarios
    from tracking.errors import TrackingError
    from tracking.studies.bounds import applicability, bound_sweep

    if args.trials < 2:
        raise TrackingError(f"--trials must be >= 2, got {args.trials}")
    for path in (args.png, args.json):
        if path:
            check_writable(path)
    reason = applicability(args.method, args.scenario)
    if reason and not args.allow_invalid:
        raise TrackingError(f"--method {args.method} is not valid in --scenario {args.scenario}: {reason}; "
                            "pass --allow-invalid to study the resulting bias")
    start = time.perf_counter()
    scenario = scenarios.get(args.scenario)
    sweep = bound_sweep(scenario, args.method, args.noise, trials=args.trials, seed=args.seed, path=args.path,
                        allow_invalid=args.allow_invalid)
    wall = time.perf_counter() - start
    print(summary_text(sweep, wall))
    if args.json:
        atomic_write_json(args.json, sweep_json(sweep))
        print(f"wrote {args.json}")
    if args.png:
        from tracking.views.figures.common import save_figure
        from tracking.views.figures.vehicle import bounds_figure

        save_figure(bounds_figure(scenario, {args.noise: [sweep]}), args.png)
        print(f"wrote {args.png}")
    return 0


def sweep_json(sweep) -> dict:
    """The ``--json`` object: keys scenario, method, noise, trials, t, P, variances, sqrt_crlb_x11/y11, valid
    (every observation of the step valid, and the bound defined) and ``valid_obs`` (steps × observations, in
    ``observation_names`` order: that observation is valid; its σ_w² is finite there)."""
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


def summary_text(sweep, wall: float) -> str:
    n = sweep.t.size
    v = sweep.valid
    lines = [f"bounds: scenario={sweep.scenario} method={sweep.method} noise={sweep.noise} K={sweep.trials} "
             f"steps={n} valid={int(v.sum())} ({wall:.2f} s)"]
    if v.any():
        gap = sweep.P[:, 1]
        lines.append(f"{'':>14} {'median':>10} {'max':>10} {'at min gap':>11} {'at max gap':>11}   [cm]")
        imin = int(np.nanargmin(np.where(v, gap, np.nan)))
        imax = int(np.nanargmax(np.where(v, gap, np.nan)))
        for name, s in (("sqrt CRLB x11", sweep.sqrt_crlb_x11), ("sqrt CRLB y11", sweep.sqrt_crlb_y11)):
            lines.append(f"{name:>14} {100 * np.nanmedian(s):10.3g} {100 * np.nanmax(s):10.3g} "
                         f"{100 * s[imin]:11.3g} {100 * s[imax]:11.3g}")
        lines.append(f"gap y11 from {gap[v].min():.2f} m to {gap[v].max():.2f} m")
    reasons, counts = np.unique(sweep.reason[~v], return_counts=True)
    for r, c in zip(reasons, counts):
        lines.append(f"invalid: {c} steps: {r}")
    return "\n".join(lines)
