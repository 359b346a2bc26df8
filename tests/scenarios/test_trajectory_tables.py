"""scenarios.trajectory_tables: the shipped integrations are the DOP853 integrator's output
(tools/make_scenario_tables.py regenerates them equal to the cross-machine rule of tools/reproduce.py; bit for bit on
the machine that made them), they are used only for their own inputs, and building the built-in driving scenarios at
their defaults does not import scipy.integrate."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from scenarios import get
from scenarios.kinematics import ATOL, METHOD, RTOL, BicycleModel, time_base
from scenarios.profiles import Constant
from scenarios.trajectory_tables import read_states, table_name
from tools.reproduce import differences

ROOT = Path(__file__).resolve().parents[2]


def _tool():
    spec = importlib.util.spec_from_file_location("make_scenario_tables", ROOT / "tools" / "make_scenario_tables.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_shipped_tables_equal_a_fresh_integration():
    tool = _tool()
    fresh = tool.tables()
    assert len(fresh) == 6                                    # ego and target of platoon, join, lane-change
    for name, states in fresh.items():
        shipped = read_states(name, states.shape[0])
        assert shipped is not None, f"{name} is not shipped: run python tools/make_scenario_tables.py"
        problems = differences(shipped, states)
        assert not problems, f"{name}: {problems}"
    shipped_names = {p.name for p in (ROOT / "scenarios" / "data").glob("trajectory_*.npy")}
    assert shipped_names == set(fresh), "stale tables: run python tools/make_scenario_tables.py"




def test_key_depends_on_every_input():
    t = time_base(200.0, 1.0)
    base = dict(wheelbase=2.9, t=t, speed=Constant(27.0), steer=Constant(0.0), initial_pose=np.zeros(3),
                method=METHOD, rtol=RTOL, atol=ATOL)
    ref = table_name(**base)
    assert ref is not None and ref == table_name(**base)
    variants = [dict(wheelbase=2.8), dict(t=t[:-1]), dict(speed=Constant(27.000000000000004)),
                dict(steer=Constant(1e-9)), dict(initial_pose=np.array([0.0, 1e-12, 0.0])), dict(rtol=1e-11)]
    names = {table_name(**{**base, **v}) for v in variants}
    assert ref not in names and len(names) == len(variants)


def test_user_callables_and_overrides_are_integrated():
    t = time_base(200.0, 0.5)
    assert table_name(2.9, t, lambda s: 0 * s + 27.0, Constant(0.0), np.zeros(3), METHOD, RTOL, ATOL) is None
    assert read_states(None, t.size) is None
    assert read_states("trajectory_0000000000000000.npy", t.size) is None
    # inputs without a table are integrated: a straight line at constant speed, against its closed form
    traj = BicycleModel().simulate(t, Constant(27.0), Constant(0.0), (1.0, 2.0, 0.3))
    np.testing.assert_allclose(traj.pose[:, 0], 1.0 + 27.0 * np.cos(0.3) * t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj.pose[:, 1], 2.0 + 27.0 * np.sin(0.3) * t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj.odometer, 27.0 * t, rtol=0, atol=1e-9)
    scn = get("platoon", duration=1.0)                       # an override: no table, integrated
    assert scn.t.size == 201 and np.all(np.isfinite(scn.target_pose))


def test_defaults_do_not_import_scipy_integrate():
    code = ("import json, sys, scenarios\n"
            "[scenarios.get(n) for n in ('platoon', 'join', 'lane-change')]\n"
            "m = sys.modules.get('scipy.integrate')\n"
            "print(json.dumps(None if m is None else type(m).__name__))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout) in (None, "_LazyModule")
