"""Record the golden outputs of the CLI (``run``, ``bounds``, ``mc`` JSON) that a refactor must reproduce bit for bit.

Run from the repository root: ``python tests/golden/make_golden.py``. It writes ``tests/golden/data/NAME.json.gz``
for every case of :data:`CASES`; ``tests/golden/test_golden.py`` reruns each case and compares the JSON exactly
(floats included), leaving out only the keys of :data:`VOLATILE` (wall-clock times, output paths).
Regenerate only when a change of numbers is intended, and say so in the commit message. :func:`compare` is the
comparison: bit for bit on the recording machine, the cross-machine rule of ``tools/reproduce.py`` elsewhere.
"""

from __future__ import annotations

import gzip
import json
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))                # for tools.reproduce when run as a script

from tools.reproduce import CROSS_MACHINE_RTOL, differences  # noqa: E402

DATA = HERE / "data"

CASES: dict[str, list[str]] = {
    "run_default": ["run", "--no-rrd"],
    "run_join_aoa2_ukf": ["run", "--no-rrd", "--scenario", "join", "--method", "aoa2", "--filter", "ukf",
                          "--duration", "1"],
    "run_lane_fusion_ekf": ["run", "--no-rrd", "--scenario", "lane-change", "--method", "rtof+aoa2",
                            "--duration", "1", "--seed", "3"],
    "run_platoon_pdoa_matched_ukf": ["run", "--no-rrd", "--method", "pdoa", "--filter", "ukf", "--truth", "matched",
                                     "--duration", "1", "--noise", "high"],
    "run_join_aoa1_ekf": ["run", "--no-rrd", "--scenario", "join", "--method", "aoa1", "--duration", "1"],
    "run_platoon_loose": ["run", "--no-rrd", "--coupling", "loose", "--duration", "1", "--trials", "50"],
    "run_robot_ekf": ["run", "--no-rrd", "--scenario", "robot", "--duration", "1"],
    "run_robot3d_ukf": ["run", "--no-rrd", "--scenario", "robot-3d", "--filter", "ukf", "--duration", "1"],
    "run_robot_loop_matched": ["run", "--no-rrd", "--scenario", "robot-loop", "--truth", "matched",
                               "--duration", "1", "--seed", "5"],
    "bounds_join_rtof": ["bounds", "--scenario", "join", "--method", "rtof", "--noise", "low", "--trials", "20"],
    "bounds_platoon_aoa1_high": ["bounds", "--scenario", "platoon", "--method", "aoa1", "--noise", "high",
                                 "--trials", "20"],
    "bounds_lane_aoa2": ["bounds", "--scenario", "lane-change", "--method", "aoa2", "--noise", "low",
                         "--trials", "20", "--seed", "2"],
    "mc_platoon_rtof_matched": ["mc", "--no-progress", "--scenario", "platoon", "--method", "rtof", "--filter", "ekf",
                                "--runs", "3", "--truth", "matched", "--duration", "1"],
    "mc_join_aoa2_ukf": ["mc", "--no-progress", "--scenario", "join", "--method", "aoa2", "--filter", "ukf",
                         "--runs", "2", "--duration", "1"],
    "mc_robot_matched": ["mc", "--no-progress", "--scenario", "robot", "--method", "rss", "--filter", "ekf",
                         "--runs", "2", "--truth", "matched", "--duration", "1"],
}
"""Case name → ``vlp-track`` arguments (``--json`` is added)."""

LOOSER: dict[str, tuple[float, tuple[str, ...] | None]] = {
    # 000's AoA1 at its one-step baseline: the snapshot FIM has condition numbers up to 6e10 (median 8e8), and its
    # inverse inherits ε · cond(F): a 4e-16 relative perturbation of F (measurement.bounds.crlb wrapped) moves the
    # mean √CRLB of this case by 1.3e-7 to 4.4e-7; 7.2e-8 measured between an AVX2 and an AVX-512 processor.
    "run_join_aoa1_ekf": (1e-5, ("mean_sqrt_crlb_x", "mean_sqrt_crlb_y")),
    # the robot's matched-truth study: every float of it differs by up to 1.3e-7 between an AVX2 and an AVX-512
    # processor (1e-8 at the first steps, ~1e-11 after 100 steps); perturbing np.cos, np.linalg.solve / inv /
    # cholesky / eigh by an ulp and the MLE's tolerance each move it by at most 1e-11, so the amplifying operation
    # is elsewhere and not yet identified.
    "mc_robot_matched": (1e-6, None),
}
"""Cases (and keys, None: all) compared across processors at a looser relative tolerance than
``tools.reproduce.CROSS_MACHINE_RTOL``, each with its measured reason."""

VOLATILE = ("wall_time_s", "run_wall_time_s", "recording_wall_time_s", "compute_wall_time_s", "real_time_factor",
            "throughput_runs_per_s", "rrd", "out", "config_hash")
"""Keys whose values depend on the machine or the output path, not on the numbers."""

ADDED_KEYS = ("consistent", "verdicts", "family_confidence", "per_statistic_confidence", "whiteness")
"""Keys added to the documents after they were recorded: compared where a recorded document holds them, and
otherwise not an unexpected key."""


def compare(name: str, expected: dict, actual: dict) -> list[str]:
    """Differences of case ``name``'s JSON beyond its tolerance: :data:`LOOSER`'s for its named keys,
    ``CROSS_MACHINE_RTOL`` for the rest; [] if none."""
    rtol, keys = LOOSER.get(name, (CROSS_MACHINE_RTOL, None))
    if keys is None:
        return differences(expected, actual, rtol)

    def part(doc: dict, named: bool) -> dict:
        return {k: v for k, v in doc.items() if (k in keys) == named}

    return differences(part(expected, False), part(actual, False)) + differences(part(expected, True),
                                                                                  part(actual, True), rtol)


def run_case(args: list[str]) -> dict:
    """The JSON document ``vlp-track ARGS --json`` writes, without the :data:`VOLATILE` keys."""
    from tracking import cli

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "out.json"
        rc = cli.main([*args, "--json", str(path)])
        if rc != 0:
            raise RuntimeError(f"vlp-track {' '.join(args)} exited {rc}")
        doc = json.loads(path.read_text())
    return {k: v for k, v in doc.items() if k not in VOLATILE and not k.endswith("_wall_s")}


def main() -> int:
    DATA.mkdir(exist_ok=True)
    only = set(sys.argv[1:])
    for name, args in CASES.items():
        if only and name not in only:
            continue
        doc = run_case(args)
        with gzip.open(DATA / f"{name}.json.gz", "wt", compresslevel=9) as fh:
            json.dump(doc, fh, sort_keys=True)
        print(f"{name}: {len(doc)} keys")
    return 0


if __name__ == "__main__":
    sys.exit(main())
