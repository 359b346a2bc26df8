"""``vlp-track figures``: every figure written as a valid, non-trivial PNG with captions.md / index.json; bad output
paths and names fail before any work (exit 2, one stderr line, nothing written); missing methods are skipped.

The CLI runs in a subprocess (``python -m tracking.cli``), as users run it; the ``--quick`` run of every figure is
made once per module and shared, in the slow stage (about 30 s; the default run renders a named subset).
"""

from __future__ import annotations

import io
import json
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.image import imread

from tracking.views.figures import catalogue as figures
from tracking.views.figures.catalogue import FIGURES, make_all
from tracking.views.figures.rendering import FigureUnavailableError

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def vlp(*args, cwd):
    return subprocess.run([sys.executable, "-m", "tracking.cli", "figures", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=600)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("figs")
    out = base / "out" / "nested"
    js = base / "summary.json"
    proc = vlp("--out", str(out), "--quick", "--json", str(js), cwd=base)
    return proc, out, js


@pytest.mark.slow
def test_quick_run_writes_every_figure(quick_run):
    proc, out, js = quick_run
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    expected = {f"{name}.png" for name in FIGURES}
    files = {p.name for p in out.iterdir()}
    assert files == expected | {"captions.md", "index.json"}          # nothing else (no temporary leftovers)
    for name in FIGURES:
        path = out / f"{name}.png"
        data = path.read_bytes()
        assert data[:8] == PNG_MAGIC, name
        assert len(data) > 30_000, name
        img = imread(io.BytesIO(data))
        assert img.shape[0] > 400 and img.shape[1] > 600, name
        gray = img[..., :3].mean(axis=2)
        assert float(np.std(gray)) > 0.05, name                        # not a blank canvas
        assert np.mean(gray < 0.5) > 0.005, name                       # some dark ink: text, lines
        assert f"wrote {path}" in proc.stdout


@pytest.mark.slow
def test_captions_and_index_list_each_figure(quick_run):
    proc, out, js = quick_run
    md = (out / "captions.md").read_text()
    index = json.loads((out / "index.json").read_text())
    assert index["quick"] is True and index["skipped"] == []
    assert [e["name"] for e in index["figures"]] == list(FIGURES)
    for e in index["figures"]:
        assert f"## {e['name']}" in md and f"({e['file']})" in md
        assert e["caption"] in md and len(e["caption"]) > 200
        if e["name"].startswith(("000", "001", "002")):
            seed = e["seed_figure"]
            assert e["caption"].startswith(f"Reproduces {seed}"), e["name"]
            assert "Set-up" in e["caption"] and ("Differences from the seed" in e["caption"] or "Ours:" in e["caption"])
    summary = json.loads(js.read_text())
    assert set(summary) == {"out", "quick", "figures", "skipped", "wall_time_s"}
    assert summary["figures"] == index["figures"]
    assert summary["wall_time_s"] > 0          # how long is a benchmark's question, not a test's (366 s at load 10)


def test_help_explains_options(tmp_path):
    out = vlp("--help", cwd=tmp_path)
    assert out.returncode == 0
    text = " ".join(out.stdout.split())
    for word in ("--out DIR", "--quick", "--only NAME", "--json PATH", "captions.md", "000-fig4-platoon"):
        assert word in text, word


@pytest.mark.parametrize("case", ["under_a_file", "out_is_a_file", "json_in_missing_dir", "unknown_name"])
def test_bad_input_exits_2_before_any_work(tmp_path, case):
    (tmp_path / "a_file").write_text("x")
    before = sorted(p.name for p in tmp_path.iterdir())
    args = {
        "under_a_file": ["--out", str(tmp_path / "a_file" / "figs")],
        "out_is_a_file": ["--out", str(tmp_path / "a_file")],
        "json_in_missing_dir": ["--out", str(tmp_path / "new_out"), "--json", str(tmp_path / "missing" / "s.json")],
        "unknown_name": ["--out", str(tmp_path / "new_out"), "--only", "002-fig3", "no-such-figure"],
    }[case]
    proc = vlp(*args, "--quick", cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vlp-track figures: error:")
    assert proc.stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == before         # nothing written, no directory created
    if case == "unknown_name":
        assert "no-such-figure" in lines[0] and "002-fig3" in lines[0] and "000-fig4-platoon" in lines[0]


def test_only_writes_the_named_figures(tmp_path):
    proc = vlp("--out", str(tmp_path / "o"), "--only", "002-fig3", "001-fig4-1b", "--quick", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    files = sorted(p.name for p in (tmp_path / "o").iterdir())
    assert files == ["001-fig4-1b.png", "002-fig3.png", "captions.md", "index.json"]
    index = json.loads((tmp_path / "o" / "index.json").read_text())
    assert [e["name"] for e in index["figures"]] == ["002-fig3", "001-fig4-1b"]


def test_unavailable_figure_is_skipped_with_its_reason(tmp_path, monkeypatch):
    def missing(quick):
        raise FigureUnavailableError("tracking.studies.tracked_run is not installed")

    monkeypatch.setitem(figures.FIGURES, "tracking-join-aoa1", missing)
    lines = []
    written = make_all(tmp_path, quick=True, only=["002-fig6", "tracking-join-aoa1"], log=lines.append)
    assert [p.name for p, _ in written] == ["002-fig6.png"]
    index = json.loads((tmp_path / "index.json").read_text())
    reason = "tracking.studies.tracked_run is not installed"
    assert index["skipped"] == [{"name": "tracking-join-aoa1", "reason": reason}]
    assert "tracking-join-aoa1: tracking.studies.tracked_run is not installed" in (tmp_path / "captions.md").read_text()
    assert any(line.startswith("skipped tracking-join-aoa1") for line in lines)


def test_missing_procedure_skips_that_method_with_a_note(monkeypatch):
    from tracking.methods import vehicle as bs  # the procedure factories of the registered vehicle methods
    from tracking.views.figures.vehicle import scenario_bounds_figure

    real = bs.get_procedure

    def fake(name, **options):
        if name == "aoa2":
            raise ModuleNotFoundError("No module named 'measurement.procedures.aoa'")
        return real(name, **options)

    monkeypatch.setattr(bs, "get_procedure", fake)
    res = scenario_bounds_figure("lane-change", trials=5)
    assert len(res.notes) == 1 and "aoa2 skipped" in res.notes[0]
    assert "rtof_low_sqrt_crlb" in res.data and not any(k.startswith("aoa2") for k in res.data)
    assert "Skipped:" in res.caption and "methods RToF; excluded" in res.caption
