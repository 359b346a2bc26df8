"""The filter protocol is checked before any run: a registered filter missing ``S``, ``mask=`` or the factory's
signature is refused by :func:`tracking.filters.probe.probe_filter` in one line naming what is missing, from
``run_study``, ``run_monte_carlo`` and the CLI (exit status 2), and a filter without ``mask=`` still runs a method
that never needs it."""

from __future__ import annotations

import re

import numpy as np
import pytest

from tracking import StudyConfig, register_filter, run_study
from tracking.cli.commands import main
from tracking.errors import FilterProtocolError
from tracking.filters.filterpy_adapter import FilterpyEKF
from tracking.filters.probe import probe_filter
from tracking.filters.registry import unregister_filter
from tracking.studies.montecarlo import run_monte_carlo
from tracking.studies.platforms import Platform


class NoMask(FilterpyEKF):
    """filterpy's names, but an update without mask= / offset=."""

    def update(self, z, R=None):
        super().update(z, R=R)


class NoS:
    """x, P, predict, update and y, but no S."""

    def __init__(self, obs, process, config, x0, P0):
        self.inner = FilterpyEKF(obs, process, config, x0, P0)

    x = property(lambda self: self.inner.x, lambda self, v: setattr(self.inner, "x", v))
    P = property(lambda self: self.inner.P, lambda self, v: setattr(self.inner, "P", v))
    y = property(lambda self: self.inner.y)

    def predict(self, u=None):
        self.inner.predict(u)

    def update(self, z, R=None, mask=None, offset=None):
        self.inner.update(z, R=R, mask=mask, offset=offset)


def wrong_signature(obs, process, x0):
    return FilterpyEKF(obs, process, None, x0, None)


class ColumnState(FilterpyEKF):
    """filterpy's EKF keeps x as a column: (nx, 1)."""

    @property
    def x(self):
        return self.f.x.reshape(-1, 1)

    @x.setter
    def x(self, value):
        self.f.x = np.ravel(value)


FILTERS = {"no-mask": NoMask, "no-s": NoS, "wrong-signature": wrong_signature, "column-state": ColumnState}


@pytest.fixture
def registered():
    for name, factory in FILTERS.items():
        register_filter(name, factory)
    yield
    for name in FILTERS:
        unregister_filter(name)


def test_the_built_in_filters_pass_the_probe():
    for name in ("ekf", "ukf", "iekf"):
        probe_filter(name, needs_mask="a fusion", needs_offset="aoa1")


@pytest.mark.parametrize(("name", "needs", "match"), [
    ("no-s", {}, r"filter 'no-s' has no S \(its covariance"),
    ("no-mask", {"needs_mask": "method aoa1"}, r"filter 'no-mask': update\(\) takes no mask= keyword, which method "
                                                r"aoa1 needs"),
    ("no-mask", {"needs_offset": "method aoa1 in a matched study"}, r"takes no offset= keyword"),
    ("wrong-signature", {}, r"its factory must take \(obs, process, config, x0, P0\), but "
                            r"wrong_signature\(obs, process, x0\) cannot"),
    ("column-state", {}, r"x and P must have shapes \(nx,\) and \(nx, nx\)"),
])
def test_a_filter_outside_the_protocol_is_refused_naming_the_member(registered, name, needs, match):
    with pytest.raises(FilterProtocolError, match=match) as info:
        probe_filter(name, **needs)
    assert "\n" not in str(info.value)


def test_a_filter_without_mask_runs_a_method_that_never_needs_it(registered):
    probe_filter("no-mask")
    r = run_study(StudyConfig(method="rtof", filter="no-mask", duration=0.1))
    assert np.isfinite(r.nees).all()


@pytest.mark.parametrize(("config", "why"), [
    (dict(method="aoa1", scenario="join"), "method aoa1"),
    (dict(method="rtof+aoa2"), "the fusion rtof[+]aoa2"),
    (dict(method="rtof", dropout=0.1), "dropout = 0.1 [(]injected dropouts[)]"),
])
def test_run_study_refuses_before_the_run_naming_the_method(registered, monkeypatch, config, why):
    def no_run(*args, **kwargs):
        raise AssertionError("a run started")
    monkeypatch.setattr("tracking.studies.tracked_run.platform_of",
                        lambda config, registry: Platform("vehicle", no_run, no_run, no_run, no_run))
    with pytest.raises(FilterProtocolError, match=f"mask= keyword, which {why} needs"):
        run_study(StudyConfig(filter="no-mask", duration=0.1, **config))


def test_run_monte_carlo_refuses_before_any_run(registered, monkeypatch, tmp_path):
    monkeypatch.setattr("tracking.studies.montecarlo.runner._compute_serial",
                        lambda *a, **k: pytest.fail("a run started"))
    with pytest.raises(FilterProtocolError, match="has no S"):
        run_monte_carlo(StudyConfig(filter="no-s", duration=0.1), 3, progress=False, out_dir=tmp_path / "study")
    assert not (tmp_path / "study").exists()


@pytest.mark.parametrize(("argv", "match"), [
    (["run", "--no-rrd", "--filter", "no-s", "--duration", "0.1"], "has no S"),
    (["run", "--no-rrd", "--filter", "no-mask", "--method", "rtof+aoa2", "--duration", "0.1"],
     "which the fusion rtof[+]aoa2 needs"),
    (["mc", "--no-progress", "--scenario", "platoon", "--method", "rtof", "--filter", "no-mask", "--runs", "2",
      "--dropout", "0.2", "--duration", "0.1"], "which dropout = 0.2 [(]injected dropouts[)] needs"),
    (["mc", "--no-progress", "--scenario", "platoon", "--method", "rtof", "--filter", "wrong-signature",
      "--runs", "2", "--duration", "0.1"], "its factory must take"),
])
def test_the_cli_refuses_with_exit_2_and_one_line(registered, capsys, tmp_path, monkeypatch, argv, match):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and re.search(match, err[0]), err
    assert list(tmp_path.iterdir()) == []


class DelayedOnly(FilterpyEKF):
    """A filter written for the delayed-state process: it reads the clones the synthetic problem has not."""

    def __init__(self, obs, process, config, x0, P0):
        self.lag = int(process.lag)
        super().__init__(obs, process, config, x0, P0)


def test_a_filter_needing_the_studys_own_models_is_checked_by_its_signature_only():
    register_filter("delayed-only", DelayedOnly)
    try:
        probe_filter("delayed-only", needs_mask="method aoa1")          # no refusal: the synthetic process lacks lag
        r = run_study(StudyConfig(scenario="join", method="aoa1", filter="delayed-only", duration=0.1), seed=0)
        assert r.n_steps > 0 and not r.diverged
    finally:
        unregister_filter("delayed-only")
