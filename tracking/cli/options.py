"""Options shared by subcommands, and argparse ``type=`` functions for numeric options: the message names the valid
range (argparse adds the option).

``vlp-track bounds --seed -1`` → ``vlp-track bounds: error: argument --seed: must be an integer >= 0, got '-1'``.
NaN, inf and values outside the range are refused; integers accept integer spellings and exact ones in
scientific notation (``1e3``), nothing fractional.
"""

from __future__ import annotations

import argparse
import math
import textwrap

from measurement.procedures.qrx_designs import DEFAULT_QRX, QRX_DESIGNS
from scenarios.registry import parse_overrides
from tracking.cli.commands import COMMANDS
from tracking.filters.protocol import DEFAULT_PARTICLES, PARTICLES_RANGE
from tracking.studies.config import DEFAULT_AOA1_DT
from tracking.studies.scenario_input import scenario_by_name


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


def add_qrx_option(p) -> None:
    """``--qrx``: the QRX design of the AoA procedures (``bounds``, ``run``, ``mc``)."""
    p.add_argument("--qrx", choices=QRX_DESIGNS, default=DEFAULT_QRX,
                   help=f"QRX design of the AoA methods: planoconvex (the lens QRX of 000 ref. [9], ray-traced) or "
                        f"aperture (saturating at the 80 deg FOV of 000 Table I) (default: {DEFAULT_QRX})")


def add_aoa1_dt_option(p) -> None:
    """``--aoa1-dt``: AoA1's baseline Δt between its two instants (``bounds``, ``run``, ``mc``)."""
    p.add_argument("--aoa1-dt", type=float, default=DEFAULT_AOA1_DT, metavar="S",
                   help="AoA1's baseline dt between its two bearing windows (000 eq. 12-13) in seconds, a positive "
                        f"multiple of the 5 ms step (default: {DEFAULT_AOA1_DT:g} s; 0.1 brings join's bound to "
                        "000's <= 30 cm, with --filter iekf or ukf); the tracker holds dt/step clones of the "
                        "earlier state")


def add_tracking_options(p) -> None:
    """A mistuned filter and injected faults (``run``, ``mc``)."""
    p.add_argument("--r-scale", type=float, default=1.0, metavar="X",
                   help="the filter's R is X times the sampled variances sigma_w^2 (X > 0, default 1): a mistuned "
                        "filter; the bounds keep sigma_w^2")
    p.add_argument("--dropout", type=float, default=0.0, metavar="P",
                   help="each valid observation is lost independently with probability P (default 0)")
    p.add_argument("--outliers", type=float, default=0.0, metavar="P",
                   help="each kept observation is replaced by an outlier with probability P (default 0)")
    p.add_argument("--outlier-sigma", type=float, default=20.0, metavar="S",
                   help="outlier size in units of the observation's sigma_w (default 20)")


def add_particles_option(p) -> None:
    """``--particles N``: the particle filter's N (``run``, ``mc``)."""
    lo, hi = PARTICLES_RANGE
    p.add_argument("--particles", type=int_range(lo, hi), default=DEFAULT_PARTICLES, metavar="N",
                   help=f"particles of --filter pf, an integer in [{lo}, {hi}] (default: {DEFAULT_PARTICLES}, "
                        "consistent on platoon/rtof matched; docs/TRACKERS.md); ignored by the other filters")


def add_set_option(p) -> None:
    """``--set NAME=VALUE`` (repeatable): a scenario parameter (``scenario``, ``bounds``, ``run``, ``mc``)."""
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="change a parameter of the scenario, e.g. --set ego_speed=20 (repeatable); "
                        "'vlp-track scenario NAME --params' lists them with units and ranges")


def add_process_noise_options(p) -> None:
    """``--q-long``, ``--q-lat``, ``--q-yaw``: the filter's process noise PSDs (``run``, ``mc``)."""
    for name, unit, what in (("long", "m^2/s^3", "relative acceleration along the target's heading (robot: "
                                                 "horizontal acceleration q_h)"),
                             ("lat", "m^2/s^3", "relative acceleration across it (robot: vertical, q_z)"),
                             ("yaw", "rad^2/s^3", "relative yaw acceleration (vehicles only)")):
        p.add_argument(f"--q-{name}", type=float_range(0.0, unit=unit), default=None, metavar="X",
                       help=f"process noise PSD [{unit}] of the {what}; default: tuned to the scenario "
                            f"(--truth scenario) or the matched model's value (--truth matched)")


def add_study_options(p) -> None:
    """The options of a tracked study's configuration beside its scenario, method and filter (``run``, ``mc``):
    ``--qrx``, ``--aoa1-dt``, the mistuned filter and injected faults, ``--particles``, the process noise PSDs and
    ``--set``."""
    add_qrx_option(p)
    add_aoa1_dt_option(p)
    add_tracking_options(p)
    add_particles_option(p)
    add_process_noise_options(p)
    add_set_option(p)


def scenario_overrides(scenario: str, assignments) -> tuple:
    """``--set`` assignments as ``StudyConfig.scenario_overrides`` (sorted (name, value) pairs), after building the
    scenario once with them (:func:`tracking.studies.scenario_input.scenario_by_name`, memoised: the run reuses it),
    so a bad value is refused before any work. A ScenarioError (exit 2) names an unknown parameter and lists the valid
    ones."""
    overrides = tuple(sorted(parse_overrides(scenario, assignments or ()).items()))
    if overrides:
        scenario_by_name(scenario, overrides)
    return overrides


def help_text(action: argparse.Action) -> str:
    """An option's help with its default printed once: appended as ``(default: X)`` unless the help already says
    what the default is, the option is required, or there is no default to show (None, a flag, an empty list)."""
    text = action.help or ""
    d = action.default
    if (action.required or d is None or d is False or d is argparse.SUPPRESS or d == [] or not action.option_strings
            or "default" in text.lower() or action.nargs == 0):
        return text
    return text + " (default: %(default)s)"


class HelpFormatter(argparse.HelpFormatter):
    """The subcommands' help formatter: :func:`help_text` for every option."""

    def _get_help_string(self, action):
        return help_text(action)

    def _split_lines(self, text, width):
        # names like "platoon-chain" or a user's "my-user-filter" stay whole: no break at their hyphens
        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False)


def command_parser(sub, name: str, description: str) -> argparse.ArgumentParser:
    """The parser of subcommand ``name`` in ``sub`` (the subparsers of :func:`tracking.cli.commands.build_parser`):
    its one line for ``vlp-track --help`` from :data:`tracking.cli.commands.COMMANDS` (written there once, for the
    stubs of the commands not run too), its ``description`` for ``vlp-track NAME --help``, and
    :class:`HelpFormatter`."""
    return sub.add_parser(name, help=COMMANDS[name], description=description, formatter_class=HelpFormatter)
