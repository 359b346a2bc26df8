"""``vlp-track scenario``: summary, JSON keys and shapes, PNG, errors (exit 2, one line, nothing written).

The CLI runs in a subprocess (``python -m tracking.cli``): that is how users run it, and it keeps the exit status
and stderr exactly as a shell sees them.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from measurement import layouts
from scenarios.registry import ROBOT_SCENARIOS, VEHICLE_SCENARIOS, get, names

VEHICLE_KEYS = {"name", "rate_hz", "t", "tx", "relative_heading", "ego_pose", "target_pose", "L", "D", "parallel",
                "far_field", "in_fov"}
ROBOT_KEYS = {"t", "receiver", "led", "offsets", "normals"}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def vlp(*args, cwd):
    return subprocess.run([sys.executable, "-m", "tracking.cli", "scenario", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


def test_help_explains_every_option(tmp_path):
    out = vlp("--help", cwd=tmp_path)
    assert out.returncode == 0
    text = " ".join(out.stdout.split()).replace("- ", "-")    # argparse may wrap "platoon-chain" at its hyphen
    for word in ("NAME", "--png PATH", "--json PATH", "heading arrows", "ground truth", *names()):
        assert word in text, word


@pytest.mark.parametrize("name", VEHICLE_SCENARIOS)
def test_vehicle_json_keys_shapes_values_and_png(tmp_path, name):
    js, png = tmp_path / f"{name}.json", tmp_path / f"{name}.png"
    out = vlp(name, "--json", str(js), "--png", str(png), cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stderr == ""
    assert f"scenario {name}" in out.stdout and "steps" in out.stdout and "validity" in out.stdout
    assert "gap" in out.stdout and "relative heading" in out.stdout
    doc = json.loads(js.read_text())
    assert set(doc) == VEHICLE_KEYS
    sc = get(name)
    n = sc.n_steps
    assert doc["name"] == name and doc["rate_hz"] == 200.0 and doc["L"] == 1.6 and doc["D"] == 1.6
    for key, shape in [("t", (n,)), ("tx", (n, 2, 2)), ("relative_heading", (n,)), ("ego_pose", (n, 3)),
                       ("target_pose", (n, 3))]:
        arr = np.asarray(doc[key], dtype=float)
        assert arr.shape == shape, key
        np.testing.assert_allclose(arr, getattr(sc, key), rtol=0, atol=1e-12, err_msg=key)
    for key in ("parallel", "far_field", "in_fov"):
        assert len(doc[key]) == n and all(isinstance(v, bool) for v in doc[key])
        assert doc[key] == getattr(sc, key).tolist()
    assert png.read_bytes()[:8] == PNG_MAGIC
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([js.name, png.name])   # no temporary leftovers


def test_robot_json_keys_and_layout(tmp_path):
    js, png = tmp_path / "robot.json", tmp_path / "robot.png"
    out = vlp("robot", "--json", str(js), "--png", str(png), cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "distance from centre" in out.stdout
    doc = json.loads(js.read_text())
    assert set(doc) == ROBOT_KEYS
    sc = get("robot")
    np.testing.assert_allclose(doc["t"], sc.t)
    assert np.asarray(doc["receiver"]).shape == (sc.n_steps, 3)
    np.testing.assert_allclose(doc["receiver"], sc.receiver, atol=1e-12)
    assert doc["led"] == [0.0, 0.0, 3.0]
    ref = layouts.uniform_circular(12, 0.05, sc.layout.beta, 0.0)
    np.testing.assert_allclose(doc["offsets"], ref.offsets, atol=1e-15)
    np.testing.assert_allclose(doc["normals"], ref.normals, atol=1e-15)
    assert png.read_bytes()[:8] == PNG_MAGIC


@pytest.mark.parametrize("name", [n for n in ROBOT_SCENARIOS if n != "robot"])
def test_other_robot_scenarios_summarise(tmp_path, name):
    out = vlp(name, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert f"scenario {name}" in out.stdout and "height" in out.stdout
    assert list(tmp_path.iterdir()) == []


def test_unknown_name_exits_2_with_one_line(tmp_path):
    out = vlp("overtake", "--json", str(tmp_path / "x.json"), cwd=tmp_path)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "overtake" in lines[0] and "platoon" in lines[0] and "lane-change" in lines[0]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("bad", ["missing_dir/out.json", "a_directory"])
def test_unwritable_path_exits_2_and_writes_nothing(tmp_path, bad):
    (tmp_path / "a_directory").mkdir()
    before = sorted(p.name for p in tmp_path.iterdir())
    good_png = tmp_path / "ok.png"
    out = vlp("platoon", "--png", str(good_png), "--json", str(tmp_path / bad), cwd=tmp_path)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "--json" in lines[0]
    assert out.stdout == ""                                   # failed before any work: no summary either
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert list((tmp_path / "a_directory").iterdir()) == []
    out = vlp("join", "--png", str(tmp_path / bad), cwd=tmp_path)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1 and "--png" in out.stderr
