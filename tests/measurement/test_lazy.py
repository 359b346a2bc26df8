"""measurement.lazy.lazy_module: nothing runs until the first attribute access, then the real module is there; an
imported module is returned as it is; a missing one raises ModuleNotFoundError."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from measurement.lazy import lazy_module


def test_deferred_until_first_attribute():
    code = ("import json, sys\n"
            "from measurement.lazy import lazy_module\n"
            "m = lazy_module('scipy.optimize')\n"
            "before = 'scipy.sparse' in sys.modules\n"
            "f = m.least_squares\n"
            "import scipy.optimize\n"
            "print(json.dumps([before, 'scipy.sparse' in sys.modules, f is scipy.optimize.least_squares,\n"
            "                  type(m).__name__]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout) == [False, True, True, "module"]


def test_imported_module_returned_and_missing_module():
    assert lazy_module("json") is json
    with pytest.raises(ModuleNotFoundError):
        lazy_module("no_such_module_vlp")
