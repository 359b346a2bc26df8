"""tracking.filters.filterpy_import: a default ``vlp-track run`` (recording included) imports none of the heavy scipy
subpackages, and the deferred filterpy subpackages still behave as the real ones (same names, same results) once
asked for."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from tracking.filters.filterpy_import import DEFERRED, DeferredPackage

HEAVY = ("scipy.stats", "scipy.ndimage", "scipy.interpolate", "scipy.integrate", "scipy.optimize", "scipy.sparse",
         "scipy.spatial")
"""Not imported (or only bound lazily, measurement.lazy) on the path of a default run."""


def _fresh(code: str) -> dict:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_run_path_does_not_import_the_heavy_scipy_subpackages(tmp_path):
    doc = _fresh("import contextlib, io, json, sys\n"
                 "from tracking.cli.commands import main\n"
                 "with contextlib.redirect_stdout(io.StringIO()):\n"
                 f"    main(['run', '--rrd', {str(tmp_path / 'r.rrd')!r}])\n"
                 f"print(json.dumps({{m: type(sys.modules[m]).__name__ if m in sys.modules else None "
                 f"for m in {HEAVY!r}}}))")
    assert all(v in (None, "_LazyModule") for v in doc.values()), doc


def test_deferred_stats_equal_the_real_module():
    code = ("import json, sys, numpy as np, tracking.filters.filterpy_adapter\n"
            "import filterpy.stats as st\n"
            "before = 'scipy.stats' in sys.modules\n"
            "v = float(st.logpdf(np.array([0.3, -0.2]), np.zeros(2), np.array([[2.0, 0.3], [0.3, 1.0]])))\n"
            "names = sorted(st.__all__)\n"
            "print(json.dumps({'type': type(st).__name__, 'before': before, 'after': 'scipy.stats' in sys.modules,\n"
            "                  'v': v, 'names': names, 'gauss': st.gaussian(0.5, 0.0, 2.0)}))")
    doc = _fresh(code)
    assert doc["type"] == "DeferredPackage" and not doc["before"] and doc["after"]
    from scipy.stats import multivariate_normal
    ref = multivariate_normal(np.zeros(2), np.array([[2.0, 0.3], [0.3, 1.0]])).logpdf([0.3, -0.2])
    assert abs(doc["v"] - ref) <= 1e-12 * abs(ref)
    import filterpy.stats.stats as real
    assert doc["names"] == sorted(k for k in vars(real) if not k.startswith("_"))   # what import * binds
    assert doc["gauss"] == real.gaussian(0.5, 0.0, 2.0)


def test_not_installed_when_filterpy_is_already_imported(tmp_path):
    doc = _fresh("import json, sys, filterpy.kalman, tracking.filters.filterpy_import as f\n"
                 "print(json.dumps({'again': f.defer_filterpy_extras(), 'stats': type(sys.modules['filterpy.stats'])"
                 ".__name__}))")
    assert doc == {"again": False, "stats": "module"}


def test_stand_in_star_names_and_missing_attribute():
    import filterpy.discrete_bayes.discrete_bayes as real
    name = "filterpy.discrete_bayes"
    pkg = DeferredPackage(name + "_copy", real.__file__.rsplit("/", 1)[0], DEFERRED[name][0])
    pkg.deferred_module = real.__name__
    assert pkg.normalize is real.normalize
    try:
        pkg.no_such_name  # noqa: B018
    except AttributeError as exc:
        assert "no_such_name" in str(exc)
    else:
        raise AssertionError("a missing name must raise AttributeError")
