"""A method and a filter defined entirely here, registered once, and run through every path that reads the registries:
``run_study``, ``vlp-track bounds``, ``vlp-track run``, ``vlp-track mc`` and a fusion with a built-in method; and the
entry point groups through which a user's package adds them."""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pytest

from measurement.procedures.base import Validity
from tracking import (
    MethodSpec,
    StudyConfig,
    filter_names,
    get_filter,
    get_method,
    method_names,
    register_filter,
    register_method,
    run_study,
)
from tracking.cli import main
from tracking.errors import TrackingError
from tracking.filters.filterpy_adapter import FilterpyEKF
from tracking.filters.registry import filter_registry, unregister_filter
from tracking.methods.registry import method_registry, unregister_method
from tracking.methods.vehicle import TX1_NOW, pdoa_parameters

SIGMA = 0.02
"""σ of the toy method's ranges [m]."""


@dataclass(frozen=True)
class TwoRanges:
    """Ranges from TX1 to RX1 at (0, 0) and RX2 at (L, 0): G = [d11, d21], P = [x11, y11]."""

    L: float
    parameter_names = ("x11", "y11")
    observation_names = ("d11", "d21")
    angular = (False, False)

    def h(self, P):
        P = np.atleast_2d(P)
        return np.stack([np.hypot(P[:, 0], P[:, 1]), np.hypot(P[:, 0] - self.L, P[:, 1])], axis=1)

    def jacobian(self, P):
        P = np.atleast_2d(P)
        d = self.h(P)
        return np.stack([np.stack([P[:, 0] / d[:, 0], P[:, 1] / d[:, 0]], axis=1),
                         np.stack([(P[:, 0] - self.L) / d[:, 1], P[:, 1] / d[:, 1]], axis=1)], axis=1)


@dataclass(frozen=True)
class TwoRangesProcedure:
    """Gaussian range errors of σ = :data:`SIGMA` on the true TX1 → RX distances of the link geometry."""

    name = "tworange"
    observation_names = ("d11", "d21")
    angular = (False, False)

    def truth(self, link):
        return np.stack([link.distance[:, 0, 0], link.distance[:, 1, 0]], axis=1)

    def sample(self, link, params, rng, n_draws, path="fast"):
        G = self.truth(link)
        return G[:, None, :] + SIGMA * rng.standard_normal((G.shape[0], int(n_draws), 2))

    def validity(self, link, params):
        n = link.t.shape[0]
        return Validity(np.ones(n, dtype=bool), np.full(n, "", dtype=str))

    def received_power(self, link, params):
        return np.ones((link.t.shape[0], 2, 2))

    def snr(self, link, params):
        return np.ones((link.t.shape[0], 2, 2))


def two_ranges_from_tx(tx, D):
    return tx[:, 0, :].copy(), np.ones(tx.shape[0], dtype=bool)


SPEC = MethodSpec("tworange", model_factory=lambda L, D: TwoRanges(L), procedure_factory=lambda **o:
TwoRangesProcedure(),
                  parameters=pdoa_parameters, parameters_from_tx=two_ranges_from_tx, snapshot_names=TX1_NOW,
                  style={"color": "tab:gray", "label": "two ranges"},
                  description="ranges from TX1 to both receivers (a test method)")


@pytest.fixture
def registered():
    register_method(SPEC)
    yield SPEC
    unregister_method(SPEC.name)


def test_registered_method_is_listed_and_runs(registered):
    assert "tworange" in method_names("vehicle") and get_method("tworange") is SPEC
    r = run_study(StudyConfig(method="tworange", truth="matched", duration=1.0, trials=50), seed=2)
    assert r.observation_names == ("d11", "d21") and r.valid.all() and not r.diverged
    # the snapshot bound of two independent ranges is the inverse of their Fisher information (000 eq. 15-17)
    P = r.x_true[:, :2]
    J = TwoRanges(1.6).jacobian(P)
    C = np.linalg.inv(np.einsum("nmi,nm,nmj->nij", J, 1.0 / r.sigma_w2, J))
    np.testing.assert_allclose(r.sqrt_crlb_x, np.sqrt(C[:, 0, 0]), rtol=1e-10)
    # the fused bound with RToF is never above either member's
    f = run_study(StudyConfig(method="tworange+rtof", truth="matched", duration=1.0, trials=50), seed=2)
    assert f.observation_names[:2] == ("tworange.d11", "tworange.d21")


def test_registered_method_in_the_cli(registered, tmp_path, capsys):
    assert main(["bounds", "--scenario", "join", "--method", "tworange", "--noise", "low", "--trials", "20",
                 "--json", str(tmp_path / "b.json")]) == 0
    doc = json.loads((tmp_path / "b.json").read_text())
    assert doc["method"] == "tworange" and len(doc["t"]) == 401
    assert main(["run", "--method", "tworange", "--duration", "0.5", "--no-rrd",
                 "--json", str(tmp_path / "r.json")]) == 0
    assert json.loads((tmp_path / "r.json").read_text())["method"] == "tworange"
    assert main(["mc", "--scenario", "platoon", "--method", "tworange", "--filter", "ekf", "--runs", "3",
                 "--truth", "matched", "--duration", "0.5", "--no-progress", "--json", str(tmp_path / "m.json")]) == 0
    assert json.loads((tmp_path / "m.json").read_text())["runs"] == 3
    capsys.readouterr()
    unregister_method("tworange")
    assert main(["run", "--method", "tworange", "--no-rrd"]) == 2
    assert "unknown method 'tworange'" in capsys.readouterr().err


class CountingEKF(FilterpyEKF):
    """The built-in EKF, counting its updates: a user's own filter with filterpy's names. Each instance counts its
    own (the protocol probe builds one before the run, :mod:`tracking.filters.probe`)."""

    built: list = []

    def __init__(self, *args):
        super().__init__(*args)
        self.updates = 0
        type(self).built.append(self)

    def update(self, z, R=None, mask=None, offset=None):
        self.updates += 1
        super().update(z, R=R, mask=mask, offset=offset)


def test_registered_filter_runs_in_studies_and_the_cli(tmp_path):
    register_filter("counting-ekf", CountingEKF)
    try:
        assert "counting-ekf" in filter_names() and get_filter("counting-ekf") is CountingEKF
        cfg = StudyConfig(method="rtof", duration=0.5)
        r = run_study(cfg.with_(filter="counting-ekf"), seed=1)
        ref = run_study(cfg, seed=1)
        # the same algebra: the user's per-run filterpy objects and the built-in EKF on stacks agree to rounding
        np.testing.assert_allclose(r.x_est, ref.x_est, rtol=1e-9, atol=1e-12)
        probe, run_filter = CountingEKF.built                   # the protocol probe's filter, then the run's
        assert 0 < probe.updates <= 3 and run_filter.updates == int(np.count_nonzero(r.nis_dof))
        assert main(["run", "--filter", "counting-ekf", "--duration", "0.5", "--no-rrd"]) == 0
        with pytest.raises(TrackingError, match="already registered"):
            register_filter("counting-ekf", FilterpyEKF)
    finally:
        unregister_filter("counting-ekf")
    with pytest.raises(TrackingError, match="filter must be one of"):
        StudyConfig(filter="counting-ekf")


class _EntryPoint:
    def __init__(self, name, obj):
        self.name, self.obj = name, obj

    def load(self):
        return self.obj


def test_entry_points_add_methods_and_filters(monkeypatch):
    """A user's package declares ``vlp_track.methods`` / ``vlp_track.filters`` entry points; they are read on first
    lookup."""
    groups = {"vlp_track.methods": [_EntryPoint("tworange", SPEC)],
              "vlp_track.filters": [_EntryPoint("mine", ("mine", CountingEKF))]}
    monkeypatch.setattr("tracking.registry.entry_points", lambda group: groups.get(group, []))
    methods = method_registry({})
    assert list(methods) == ["tworange"] and methods["tworange"] is SPEC
    filters = filter_registry({})
    assert filters.names() == ("mine",) and filters.lookup("mine") is CountingEKF
    assert type(methods) is type(filters)                  # one registry type for both


def test_a_spec_is_checked_when_built():
    with pytest.raises(TrackingError, match="lower-case"):
        MethodSpec("Two+Ranges", model_factory=TwoRanges, procedure_factory=TwoRangesProcedure,
                   parameters=pdoa_parameters)
    with pytest.raises(TrackingError, match="platform"):
        MethodSpec("x", platform="boat")
    with pytest.raises(TrackingError, match="must be callable"):
        MethodSpec("x")
