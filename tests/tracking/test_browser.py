"""The recording as a user sees it: served by the rerun web viewer on 127.0.0.1, opened in headless Debian Chromium
(Playwright), screenshot after the wasm viewer had time to load, and checked to show the stored layout with data.

Run with ``pytest -m browser tests/tracking/test_browser.py``. Skipped (with the reason) where ``/usr/bin/chromium``
or Playwright is missing. The real viewer binary (``site-packages/rerun_cli/rerun``, not the Python wrapper) is
started so that it can be stopped by its own PID.

What "rendered with data" means here, from pixel statistics of the screenshot (the loading page is two flat dark
colours): thousands of distinct colours; in the middle column (the time-series views of the blueprint) the colours
logged for the error, ±σ, ±√CRLB and ±√PCRLB series; in the top-left view (the ego-frame top view) the ego's and
the target's outline colours.
"""

from __future__ import annotations

import importlib.util
import os
import socket
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from tracking.studies.config import StudyConfig
from tracking.studies.tracked_run import run_study
from tracking.views import rerun as recording

CHROMIUM = Path("/usr/bin/chromium")
WAIT_S = 25.0
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
VIEWPORT = {"width": 1920, "height": 1080}

pytestmark = pytest.mark.browser


def _requirements():
    if not CHROMIUM.exists():
        pytest.skip(f"{CHROMIUM} is not installed (Debian package chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("playwright (python) is not installed")
    spec = importlib.util.find_spec("rerun_cli")
    if spec is None or spec.origin is None:
        pytest.skip("rerun_cli (the viewer binary shipped with rerun-sdk) is not installed")
    exe = Path(spec.origin).parent / "rerun"
    if not exe.exists():
        pytest.skip(f"the rerun viewer binary {exe} is missing")
    try:
        from PIL import Image
    except ImportError:
        pytest.skip("Pillow is not installed")
    return sync_playwright, exe, Image


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for_port(port: int, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the viewer server exited with status {proc.returncode}")
        with socket.socket() as s:
            s.settimeout(0.5)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    raise TimeoutError(f"nothing listens on 127.0.0.1:{port} after {timeout} s")


def _near(region: np.ndarray, color, tol: int = 25) -> int:
    return int(np.count_nonzero(np.abs(region - np.asarray(color)).max(axis=2) <= tol))


def test_web_viewer_renders_the_recording(tmp_path):
    sync_playwright, exe, Image = _requirements()
    result = run_study(StudyConfig(scenario="platoon", method="rtof", trials=20, duration=3.0))
    rrd = tmp_path / "run.rrd"
    recording.write_recording(result, rrd)

    web, grpc = _free_port(), _free_port()
    while grpc == web:
        grpc = _free_port()
    env = {**os.environ, "RERUN_ANALYTICS": "off"}
    log = open(tmp_path / "viewer.log", "w")
    proc = subprocess.Popen([str(exe), "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(web),
                             "--port", str(grpc), str(rrd)], env=env, stdin=subprocess.DEVNULL, stdout=log,
                            stderr=subprocess.STDOUT)
    shot = tmp_path / "viewer.png"
    try:
        _wait_for_port(web, proc)
        _wait_for_port(grpc, proc)
        url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
            try:
                page = browser.new_page(viewport=VIEWPORT)
                page.goto(url)
                page.wait_for_timeout(WAIT_S * 1000)
                page.screenshot(path=str(shot))
            finally:
                browser.close()
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
        log.close()
    print(f"\nscreenshot: {shot}")

    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    H, W, _ = img.shape
    assert (W, H) == (VIEWPORT["width"], VIEWPORT["height"])
    distinct = np.unique(img.reshape(-1, 3), axis=0).shape[0]
    assert distinct > 1000, f"only {distinct} colours: still the loading page? ({shot})"
    # middle column of the stored blueprint: the per-axis bound plots, NEES and NIS
    middle = img[int(0.08 * H):int(0.80 * H), int(0.40 * W):int(0.70 * W)]
    for name in ("error", "sigma", "crlb", "pcrlb"):
        count = _near(middle, recording.COLORS[name])
        assert count >= 50, f"series colour {name} {recording.COLORS[name]}: {count} pixels in the time-series column"
    # top-left: the ego-frame top view with both outlines
    top = img[int(0.06 * H):int(0.44 * H), int(0.01 * W):int(0.35 * W)]
    for name in ("ego", "target"):
        count = _near(top, recording.COLORS[name])
        assert count >= 20, f"outline colour {name} {recording.COLORS[name]}: {count} pixels in the top view"
