"""``vlp-track run`` and ``mc`` on the platoon chain (``--scenario platoon-chain``): one table row per follower.

``run`` writes the chain's recording (:mod:`tracking.views.rerun.chain_scene`) where ``--rrd`` / the default path
says, unless ``--no-rrd``.

``run`` prints, per follower k, its own link's 2-D RMSE and √PCRLB and the composed leader position's 2-D RMSE,
filter σ, √PCRLB and mean NEES (:mod:`tracking.studies.chain`); ``--json`` holds link 1's summary keys (the pair
study's, so every ``run`` key is present), ``links`` (every link's summary), ``n_vehicles`` and ``chain``: per
follower ``rmse``, ``rmse_composed``, ``sqrt_pcrlb_composed`` [m] and the extras of
:meth:`tracking.studies.chain.ChainResult.followers`. ``mc`` runs serially (no ``--workers`` / ``--scheduler`` /
``--out``) and writes ``chain``: per follower ``anees`` (dof 2) with ``anees_interval``; with ``--check`` it exits
with :data:`EXIT_INCONSISTENT` when a follower's composed ANEES is outside its interval or a link diverged.
"""

from __future__ import annotations

import shlex
import sys
import time

from tracking.errors import TrackingError
from tracking.io import atomic_write_json
from tracking.studies.chain import chain_monte_carlo, n_vehicles, run_chain
from tracking.views.rerun.chain_scene import write_chain_recording

EXIT_INCONSISTENT = 3
"""Exit status of ``mc --check`` on an inconsistent chain (the same as ``mc``'s)."""

__all__ = ["EXIT_INCONSISTENT", "chain_mc_table", "chain_run_table", "mc_chain", "run_chain_command"]


def _cm(x) -> str:
    return f"{100 * x:9.2f}" if x == x else f"{'n/a':>9}"


def chain_run_table(result, wall: float) -> str:
    """The table of a chain run."""
    c = result.config
    lines = [f"vlp-track run: scenario={c.scenario} n_vehicles={result.n_followers + 1} method={c.method} "
             f"noise={c.noise} trials={c.trials} filter={c.filter} truth={c.truth} seed={c.seed}",
             f"{result.t.size} steps per link at {1 / result.links[0].process.dt:g} Hz; composed point: the "
             "leader's TX1 in each follower's ego frame",
             "",
             f"{'follower':<9}{'RMSE':>9}{'√PCRLB':>9}   {'composed:':<10}{'RMSE':>9}{'σ':>9}{'√PCRLB':>9}"
             f"{'NEES':>8}   [cm, 2-D; NEES dof 2]"]
    for f in result.followers():
        lines.append(f"{f['follower']:<9}{_cm(f['rmse'])}{_cm(f['sqrt_pcrlb'])}   {'':<10}{_cm(f['rmse_composed'])}"
                     f"{_cm(f['sigma_composed'])}{_cm(f['sqrt_pcrlb_composed'])}{f['nees_composed']:8.3f}"
                     + ("   diverged" if f["diverged"] else ""))
    lines.append(f"wall time {wall:.3f} s")
    return "\n".join(lines)


def run_chain_command(config, json_path=None, rrd=None, n_sigma: float = 3.0, spawn=None) -> int:
    """``vlp-track run`` on a chain config: table, the recording (``rrd``, if not None), optional JSON;
    ``spawn``: a callable opening a viewer on the recording (``--spawn``), returning a warning or None."""
    t0 = time.perf_counter()
    result = run_chain(config)
    wall = time.perf_counter() - t0
    print(chain_run_table(result, wall))
    if rrd is not None:
        path, n_bytes, rec_wall = write_chain_recording(result, rrd, n_sigma=n_sigma)
        print(f"recording: {path.resolve()} ({n_bytes} bytes, {rec_wall:.2f} s)")
        print(f"open it with: rerun {shlex.quote(str(path.resolve()))}")
    if json_path is not None:
        doc = dict(result.links[0].summary())
        doc.update(scenario=config.scenario, n_vehicles=n_vehicles(config),
                   rrd=None if rrd is None else str(rrd), trials=config.trials,
                   links=[r.summary() for r in result.links], chain=result.followers(), run_wall_time_s=wall)
        atomic_write_json(json_path, doc)
        print(f"wrote {json_path}")
    warning = spawn(rrd) if spawn is not None and rrd is not None else None
    if warning:
        print(f"vlp-track run: warning: {warning}", file=sys.stderr)
    return 0


def chain_mc_table(result, wall: float) -> str:
    """The table of a chain Monte Carlo study."""
    c = result.config
    lines = [f"vlp-track mc: scenario={c.scenario} n_vehicles={len(result.anees) + 1} method={c.method} "
             f"noise={c.noise} trials={c.trials} filter={c.filter} truth={c.truth} runs={result.runs} "
             f"seed={result.seed}",
             f"{result.t.size} steps per run; composed point: the leader's TX1 in each follower's ego frame; serial",
             "",
             f"{'follower':<9}{'ANEES':>8}   {'95 % interval *':<18}{'verdict':<10}{'RMSE':>9}{'composed':>10}"
             f"{'√PCRLB':>9}   [cm, 2-D; ANEES dof 2]"]
    for f in result.followers():
        lo, hi = f["anees_interval"]
        lines.append(f"{f['follower']:<9}{f['anees']:8.3f}   {f'[{lo:.3f}, {hi:.3f}]':<18}"
                     f"{'inside' if f['anees_inside'] else 'outside':<10}{_cm(f['rmse'])} {_cm(f['rmse_composed'])}"
                     f"{_cm(f['sqrt_pcrlb_composed'])}" + (f"   diverged {f['diverged']}" if f["diverged"] else ""))
    lines.append(f"* M-run interval of one step, conservative for the time average; wall time {wall:.3f} s")
    return "\n".join(lines)


def mc_chain(args, config) -> int:
    """``vlp-track mc`` on a chain config (serial)."""
    for option, value in (("--workers", args.workers), ("--scheduler", args.scheduler), ("--out", args.out)):
        if value is not None:
            raise TrackingError(f"{option} is not available for --scenario {config.scenario}: the chain study runs "
                                f"serially in memory; drop {option}")
    t0 = time.perf_counter()
    result = chain_monte_carlo(config, args.runs, seed=args.seed)
    wall = time.perf_counter() - t0
    print(chain_mc_table(result, wall))
    followers = result.followers()
    consistent = all(f["anees_inside"] and not f["diverged"] for f in followers)
    print(f"verdict: {'CONSISTENT' if consistent else 'NOT CONSISTENT'} (every follower's composed ANEES inside its "
          "interval, no link diverged)")
    if args.json is not None:
        doc = {"scenario": config.scenario, "method": config.method, "filter": config.filter, "truth": config.truth,
               "noise": config.noise, "runs": result.runs, "seed": result.seed, "n_vehicles": len(followers) + 1,
               "consistent": consistent, "chain": followers, "t": result.t, "wall_time_s": wall}
        atomic_write_json(args.json, doc)
        print(f"wrote {args.json}")
    return EXIT_INCONSISTENT if getattr(args, "check", False) and not consistent else 0
