"""``vlp-track run`` on its defaults (recording included), end to end, for this tree and an older one, interleaved.

Usage: ``git archive COMMIT | tar -x -C /tmp/old && python tools/compare_run_startup.py /tmp/old [--runs 5]``.
Each run is a fresh process; reported per tree, as medians over ``--runs``: the wall clock of the subprocess from
start to exit, its CPU time (``getrusage`` of the child), the real-time factor to exit and the one the run prints
(``--json``'s ``real_time_factor``, process start to the end of the work), and the printed split. The older tree runs
as ``python -c "from tracking.cli import main; sys.exit(main())"`` with ``PYTHONPATH`` on it (its console script);
this tree through the installed ``vlp-track`` script.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", help="source tree of the older version (measurement/, scenarios/, tracking/)")
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args(argv)
    env = {**os.environ, "RERUN_ANALYTICS": "off"}
    script = Path(sys.executable).parent / "vlp-track"
    cmds = {"before": ([sys.executable, "-c", "import sys; from tracking.cli import main; sys.exit(main())"],
                       {**env, "PYTHONPATH": str(Path(args.before).resolve())}),
            "after": ([str(script)], env)}
    rows: dict[str, list[dict]] = {k: [] for k in cmds}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.runs):
            for name, (cmd, e) in cmds.items():
                js = Path(tmp) / f"{name}.json"
                r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                t0 = time.perf_counter()
                subprocess.run([*cmd, "run", "--rrd", str(Path(tmp) / f"{name}.rrd"), "--json", str(js)], env=e,
                               check=True, stdout=subprocess.DEVNULL, cwd=tmp)
                wall = time.perf_counter() - t0
                r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                d = json.loads(js.read_text())
                dur = d["n_steps"] / d["rate_hz"]
                rows[name].append(dict(wall_to_exit=wall, cpu=r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime,
                                       rtf_to_exit=dur / wall, rtf_printed=d["real_time_factor"],
                                       **{k: d[k] for k in d if k.endswith("_wall_s")
                                          and not k.startswith(("run_", "recording_wall_time"))}))
    for name, rs in rows.items():
        med = {k: statistics.median(r[k] for r in rs) for k in rs[0]}
        print(f"{name:7s} " + " ".join(f"{k}={v:.3f}" for k, v in med.items()))
    print("load average:", open("/proc/loadavg").read().split()[:3] if os.path.exists("/proc/loadavg") else "?")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
