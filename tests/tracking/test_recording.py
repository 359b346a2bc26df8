"""The rerun recording of a run (tracking.views.rerun): geometry helpers, read-back of the logged numbers, the stored
blueprint, ``rerun rrd verify``, atomic writing, the robot's 3-D room view (synthetic data) and the entity table.

Read-back: ``rerun.chunk.RrdReader`` + pyarrow. Scalars are stored as float64 and must come back exactly; positions
and strips are float32 and are compared to float32 rounding of the run's numbers.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from scenarios.registry import get
from tracking.errors import TrackingError
from tracking.models.vehicle import IPSI, IX, IY, tx_from_state
from tracking.studies.config import StudyConfig
from tracking.studies.tracked_run import run_study
from tracking.views import rerun as recording
from tracking.views.rerun import writer

RrdReader = pytest.importorskip("rerun.chunk").RrdReader


def rerun_cli() -> str:
    here = Path(sys.executable).parent / "rerun"
    exe = str(here) if here.exists() else shutil.which("rerun")
    if exe is None:
        pytest.skip("the rerun CLI is not installed")
    return exe


# ---------------------------------------------------------------------------------------------------------------
# read-back helpers


def temporal(reader, entity: str):
    """(times [ns] (k,), record batch rows) of an entity's temporal data, concatenated over its chunks."""
    times, batches = [], []
    for ch in reader.store().stream().filter(content=entity, is_static=False).to_chunks():
        rb = ch.to_record_batch()
        times.append(np.asarray(rb.column(recording.TIMELINE).cast("int64").to_numpy()))
        batches.append(rb)
    if not batches:
        return np.zeros(0, dtype=np.int64), []
    order = np.argsort(np.concatenate(times), kind="stable")
    return np.concatenate(times)[order], [batches, order]


def column(reader, entity: str, name: str):
    """Rows of one component (lists of python values), time-sorted, and their times [ns]."""
    t, packed = temporal(reader, entity)
    if not packed:
        return t, []
    batches, order = packed
    rows = []
    for rb in batches:
        rows += rb.column(name).to_pylist()
    return t, [rows[i] for i in order]


def scalars(reader, entity: str):
    t, rows = column(reader, entity, "Scalars:scalars")
    return t, np.array(rows, dtype=float)


def ns(t) -> np.ndarray:
    return np.round(np.asarray(t) * 1e9).astype(np.int64)


def entities(reader) -> set[str]:
    return {ch.entity_path for ch in reader.store().stream().to_chunks()}


# ---------------------------------------------------------------------------------------------------------------
# geometry helpers


spd2 = st.tuples(st.floats(1e-6, 10.0), st.floats(1e-6, 10.0), st.floats(-np.pi, np.pi))


@settings(max_examples=50, deadline=None)
@given(spd2, st.floats(0.5, 5.0), st.floats(-100, 100), st.floats(-100, 100))
def test_ellipse_points_lie_on_the_n_sigma_contour(params, n_sigma, cx, cy):
    a, b, th = params
    V = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    C = V @ np.diag([a, b]) @ V.T
    strips, keep = recording.covariance_ellipses(np.array([[cx, cy]]), C[None], n_sigma, n_points=33)
    assert keep.tolist() == [True] and strips.shape == (1, 33, 2)
    d = strips[0] - [cx, cy]
    q = np.einsum("mi,ij,mj->m", d, np.linalg.inv(C), d)
    np.testing.assert_allclose(q, n_sigma**2, rtol=1e-8)
    np.testing.assert_array_equal(strips[0, 0], strips[0, -1])          # closed
    # the extent along x is n sqrt(C_xx): the polyline's vertices sample the contour, so they reach at most that
    assert np.max(np.abs(d[:, 0])) <= n_sigma * np.sqrt(C[0, 0]) * (1 + 1e-9)


def test_ellipses_drop_non_finite_rows_and_reject_bad_shapes():
    C = np.stack([np.eye(2), np.full((2, 2), np.nan), np.eye(2)])
    c = np.array([[0.0, 0.0], [1.0, 1.0], [np.nan, 0.0]])
    strips, keep = recording.covariance_ellipses(c, C, 2.0)
    assert keep.tolist() == [True, False, False] and strips.shape[0] == 1
    with pytest.raises(TrackingError, match="cov"):
        recording.covariance_ellipses(c, np.eye(2), 2.0)
    with pytest.raises(TrackingError, match="n_sigma"):
        recording.covariance_ellipses(c, C, -1.0)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(1e-6, 4.0), min_size=3, max_size=3),
       st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 0.1),
       st.floats(0.5, 4.0))
def test_ellipsoid_axes_rebuild_the_covariance(eig, q, n_sigma):
    Rm = Rotation.from_quat(q).as_matrix()
    C = Rm @ np.diag(eig) @ Rm.T
    half, quat, keep = recording.ellipsoid_axes(C[None], n_sigma)
    assert keep.tolist() == [True]
    M = Rotation.from_quat(quat[0]).as_matrix()
    rebuilt = M @ np.diag((half[0] / n_sigma) ** 2) @ M.T
    np.testing.assert_allclose(rebuilt, C, atol=1e-9 * max(eig))


def test_ellipsoid_of_a_known_height_covariance_is_flat():
    C = np.array([[[4e-4, 1e-4], [1e-4, 1e-4]]])
    half, quat, keep = recording.ellipsoid_axes(C, 3.0)
    assert half.shape == (1, 3) and np.sort(half[0])[0] == 0.0
    M = Rotation.from_quat(quat[0]).as_matrix()
    rebuilt = M @ np.diag((half[0] / 3.0) ** 2) @ M.T
    np.testing.assert_allclose(rebuilt[:2, :2], C[0], atol=1e-15)
    np.testing.assert_allclose(rebuilt[2], 0.0, atol=1e-15)


@pytest.mark.parametrize("name", ["platoon", "join", "lane-change"])
def test_ego_to_road_and_outline_match_the_scenarios_road_geometry(name):
    """TX1/TX2 of the ego frame mapped to the road equal the target's rear corners computed from its pose and body
    (scenarios.vehicles: rear face at −rear_overhang, lights at ±D/2), and the outline's front corners its front."""
    sc = get(name)
    length, overhang = 5.0, 1.1
    front = length - overhang
    h = sc.target_pose[:, 2]
    f = np.stack([np.cos(h), np.sin(h)], axis=-1)
    left = np.stack([-np.sin(h), np.cos(h)], axis=-1)
    rear_left = sc.target_pose[:, :2] - overhang * f + 0.5 * sc.D * left
    rear_right = sc.target_pose[:, :2] - overhang * f - 0.5 * sc.D * left
    tx_road = recording.ego_to_road(sc.tx, sc.ego_pose, front, sc.L)
    np.testing.assert_allclose(tx_road[:, 0], rear_left, atol=1e-9)
    np.testing.assert_allclose(tx_road[:, 1], rear_right, atol=1e-9)
    outline = recording.target_outline(sc.tx, sc.relative_heading, length)
    road = recording.ego_to_road(outline, sc.ego_pose, front, sc.L)
    np.testing.assert_allclose(road[:, 1], rear_left + length * f, atol=1e-9)
    np.testing.assert_allclose(road[:, 2], rear_right + length * f, atol=1e-9)
    np.testing.assert_array_equal(outline[:, 0], outline[:, 4])
    # RX2 = (L, 0) in the ego frame is the ego's front-right unit
    he = sc.ego_pose[:, 2]
    fe = np.stack([np.cos(he), np.sin(he)], axis=-1)
    le = np.stack([-np.sin(he), np.cos(he)], axis=-1)
    rx2 = recording.ego_to_road(np.broadcast_to([[sc.L, 0.0]], (sc.n_steps, 1, 2)), sc.ego_pose, front, sc.L)[:, 0]
    np.testing.assert_allclose(rx2, sc.ego_pose[:, :2] + front * fe - 0.5 * sc.L * le, atol=1e-9)


def test_names_and_tags():
    assert recording.sigma_tag(3) == "3sigma" and recording.sigma_tag(2.5) == "2p5sigma"
    assert recording.entity_name("rtof.d11") == "rtof_d11" and recording.entity_name("dd_A") == "dd_A"


# ---------------------------------------------------------------------------------------------------------------
# a recorded run


@pytest.fixture(scope="module")
def lane_change_run():
    """UKF, AoA2 in lane-change, high noise, 1 s: angles (wrapped residuals), heading changes, some structure."""
    return run_study(StudyConfig(scenario="lane-change", method="aoa2", noise="high", filter="ukf", trials=20))


@pytest.fixture(scope="module")
def platoon_run():
    return run_study(StudyConfig(scenario="platoon", method="rtof+aoa2", trials=20, duration=1.0))


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, lane_change_run):
    path = tmp_path_factory.mktemp("rec") / "run.rrd"
    info = recording.write_recording(lane_change_run, path, recording_id="00000000-0000-4000-8000-000000000001")
    return lane_change_run, path, info


def test_time_series_equal_the_runs_numbers(recorded):
    result, path, info = recorded
    assert info.path == path and path.stat().st_size == info.n_bytes > 0
    rd = RrdReader(path)
    t = ns(result.t)
    for ax in ("x", "y"):
        for entity, expected in ((f"/series/{ax}/error", getattr(result, f"error_{ax}")[:, None]),
                                 (f"/series/{ax}/sigma", np.stack([getattr(result, f"sigma_{ax}"),
                                                                   -getattr(result, f"sigma_{ax}")], 1)),
                                 (f"/series/{ax}/sqrt_crlb", np.stack([getattr(result, f"sqrt_crlb_{ax}"),
                                                                       -getattr(result, f"sqrt_crlb_{ax}")], 1)),
                                 (f"/series/{ax}/sqrt_pcrlb", np.stack([getattr(result, f"sqrt_pcrlb_{ax}"),
                                                                        -getattr(result, f"sqrt_pcrlb_{ax}")], 1))):
            finite = np.all(np.isfinite(expected), axis=1)
            assert finite.sum() > 0.5 * len(t), entity
            tt, v = scalars(rd, entity)
            np.testing.assert_array_equal(tt, t[finite], err_msg=entity)
            np.testing.assert_array_equal(v, expected[finite], err_msg=entity)       # float64: exact
    # the σ series is what the filter's covariance says
    np.testing.assert_array_equal(scalars(rd, "/series/x/sigma")[1][:, 0], np.sqrt(result.P_est[:, IX, IX]))


def test_consistency_series_and_their_chi2_bounds(recorded):
    result, path, _ = recorded
    rd = RrdReader(path)
    t = ns(result.t)
    tt, v = scalars(rd, "/series/nees/value")
    ok = np.isfinite(result.nees)
    np.testing.assert_array_equal(tt, t[ok])
    np.testing.assert_array_equal(v[:, 0], result.nees[ok])
    _, b = scalars(rd, "/series/nees/bounds")
    nx = result.x_est.shape[1]
    np.testing.assert_allclose(b, np.broadcast_to(chi2.ppf([0.025, 0.975], nx), b.shape), rtol=1e-12)
    tt, v = scalars(rd, "/series/nis/value")
    ok = np.isfinite(result.nis)
    np.testing.assert_array_equal(tt, t[ok])
    np.testing.assert_array_equal(v[:, 0], result.nis[ok])
    tt, b = scalars(rd, "/series/nis/bounds")
    dof = result.nis_dof[result.nis_dof > 0]
    np.testing.assert_array_equal(tt, t[result.nis_dof > 0])
    np.testing.assert_allclose(b, np.stack([chi2.ppf(0.025, dof), chi2.ppf(0.975, dof)], 1), rtol=1e-12)
    gated = np.asarray(result.gated)
    tt, g = scalars(rd, "/series/nis/gated")
    np.testing.assert_array_equal(tt, t[gated & np.isfinite(result.nis)])


def test_residuals_against_sigma_w(recorded):
    result, path, _ = recorded
    rd = RrdReader(path)
    t = ns(result.t)
    assert result.residual.shape[1] == len(result.observation_names) == 4
    for j, name in enumerate(result.observation_names):
        tt, v = scalars(rd, f"/series/residual/{recording.entity_name(name)}/value")
        ok = np.isfinite(result.residual[:, j])
        assert ok.sum() > 0
        np.testing.assert_array_equal(tt, t[ok])
        np.testing.assert_array_equal(v[:, 0], result.residual[ok, j])
        tt, s = scalars(rd, f"/series/residual/{recording.entity_name(name)}/sigma_w")
        sw = np.sqrt(result.sigma_w2[:, j])
        ok = np.isfinite(sw)
        np.testing.assert_array_equal(tt, t[ok])
        np.testing.assert_array_equal(s, np.stack([sw[ok], -sw[ok]], 1))


def test_power_snr_and_invalid_marks(recorded):
    result, path, _ = recorded
    rd = RrdReader(path)
    t = ns(result.t)
    for i in range(2):
        for j in range(2):
            tt, p = scalars(rd, f"/series/power/rx{i + 1}/tx{j + 1}")
            np.testing.assert_array_equal(tt, t)
            np.testing.assert_array_equal(p[:, 0], result.received_power[:, i, j])
            tt, s = scalars(rd, f"/series/snr/rx{i + 1}/tx{j + 1}")
            np.testing.assert_allclose(s[:, 0], 10 * np.log10(result.snr[:, i, j]), rtol=1e-12)
    invalid = ~np.asarray(result.valid)
    tt, _ = scalars(rd, "/series/snr/invalid")
    np.testing.assert_array_equal(tt, t[invalid])


def test_top_view_geometry(recorded):
    result, path, _ = recorded
    rd = RrdReader(path)
    t = ns(result.t)
    D = get("lane-change").D
    tx_true = tx_from_state(result.x_true, D)
    tx_est = tx_from_state(result.x_est, D)
    tt, rows = column(rd, "/world/target/tx", "Points2D:positions")
    np.testing.assert_array_equal(tt, t)
    np.testing.assert_array_equal(np.array(rows), tx_true.astype(np.float32))
    _, rows = column(rd, "/world/estimate/tx", "Points2D:positions")
    np.testing.assert_array_equal(np.array(rows), tx_est.astype(np.float32))
    _, rows = column(rd, "/world/track/tx1_estimate", "Points2D:positions")
    np.testing.assert_array_equal(np.array(rows)[:, 0], tx_est[:, 0].astype(np.float32))
    # the heading arrow points along the target's forward direction (−sin ψ, cos ψ)
    _, rows = column(rd, "/world/target/heading", "Arrows2D:vectors")
    v = np.array(rows)[:, 0]
    psi = result.x_true[:, IPSI]
    np.testing.assert_allclose(v, recording.HEADING_ARROW_LENGTH * np.stack([-np.sin(psi), np.cos(psi)], 1), atol=1e-6)
    # the 3σ ellipse of TX1: (p − x̂)ᵀ P⁻¹ (p − x̂) = 9 up to float32 rounding of p
    tt, rows = column(rd, f"/world/estimate/ellipse_{recording.sigma_tag(3)}", "LineStrips2D:strips")
    np.testing.assert_array_equal(tt, t)
    pts = np.array([r[0] for r in rows], dtype=float)                       # (n, m, 2)
    d = pts - tx_est[:, None, 0]
    Pxy = result.P_est[:, [IX, IY]][:, :, [IX, IY]]
    q = np.einsum("kmi,kij,kmj->km", d, np.linalg.inv(Pxy), d)
    # float32 positions of ~20 m carry an absolute error ~1e-6 m; the ellipse is ~cm: compare in those terms
    sig = np.sqrt(np.linalg.eigvalsh(Pxy)[:, :1])
    tol = 2 * 3 * 2e-6 / sig * 9
    assert np.all(np.abs(q - 9.0) <= np.maximum(tol, 1e-6))
    # the error plane carries the same ellipse around the error
    _, rows = column(rd, f"/error/ellipse_{recording.sigma_tag(3)}", "LineStrips2D:strips")
    e = tx_est[:, 0] - tx_true[:, 0]
    d = np.array([r[0] for r in rows], dtype=float) - e[:, None]
    q = np.einsum("kmi,kij,kmj->km", d, np.linalg.inv(Pxy), d)
    np.testing.assert_allclose(q, 9.0, rtol=1e-4)


def test_lane_lines_of_the_ego_frame_are_the_roads(recorded):
    """The static ego-frame lane lines, mapped back to the road at any step, lie on the road's lane lines."""
    from scenarios.highway import LANE_WIDTH
    result, path, _ = recorded
    rd = RrdReader(path)
    ch = rd.store().stream().filter(content="/world/lanes", is_static=True).to_chunks()[0]
    lanes = np.array(ch.to_record_batch().column("LineStrips2D:strips").to_pylist()[0], dtype=float)
    sc = get("lane-change")
    for k in (0, sc.n_steps - 1):
        road = recording.ego_to_road(lanes.reshape(1, -1, 2), sc.ego_pose[k:k + 1], 5.0 - 1.1, sc.L)[0]
        ys = np.unique(np.round(road[:, 1], 5))
        np.testing.assert_allclose(ys, np.array([-1.5, -0.5, 0.5, 1.5, 2.5]) * LANE_WIDTH, atol=1e-5)


def test_static_y_up_transforms(recorded):
    _, path, _ = recorded
    rd = RrdReader(path)
    for root in ("/world", "/road", "/error"):
        chunks = rd.store().stream().filter(content=root, is_static=True).to_chunks()
        scale = [np.array(c.to_record_batch().column("Transform3D:scale").to_pylist()).reshape(-1, 3)
                 for c in chunks if "Transform3D:scale" in c.to_record_batch().schema.names]
        assert len(scale) == 1, root
        np.testing.assert_array_equal(scale[0], [[1.0, -1.0, 1.0]], err_msg=root)


def test_rrd_verify_passes(recorded):
    _, path, _ = recorded
    out = subprocess.run([rerun_cli(), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "RERUN_ANALYTICS": "off"})
    assert out.returncode == 0, out.stderr
    assert "verified without error" in (out.stdout + out.stderr)


def _blueprint_views(path) -> tuple[dict, set]:
    rd = RrdReader(path)
    bps = rd.blueprints()
    assert len(bps) == 1 and bps[0].application_id == recording.APP_ID
    views, overrides = {}, set()
    for ch in rd.stream(store=bps[0]).to_chunks():
        rb = ch.to_record_batch()
        if "ViewBlueprint:display_name" in rb.schema.names:
            views[rb.column("ViewBlueprint:display_name").to_pylist()[0][0]] = \
                rb.column("ViewBlueprint:class_identifier").to_pylist()[0][0]
        if "VisibleTimeRanges:ranges" in rb.schema.names and "/overrides/" in ch.entity_path:
            overrides.add(ch.entity_path.split("/overrides/")[1].removesuffix("/visualizers"))
    return views, overrides


def test_blueprint_is_stored_with_every_view_and_the_trails(recorded):
    result, path, _ = recorded
    views, overrides = _blueprint_views(path)
    assert views["Top view, ego frame [m] (3σ ellipses)"] == "2D"
    assert views["Road frame [m]"] == "2D"
    assert views["TX1 error plane (estimate − truth) [m]"] == "2D"
    for ax in ("x", "y"):
        assert views[f"{ax} of TX1: error, ±σ, ±√CRLB, ±√PCRLB [m]"] == "TimeSeries"
    assert "NEES, χ²(6) 95 % bounds" in views and "NIS, χ²(n_z) 95 % bounds" in views
    for name in result.observation_names:
        assert f"residual {name} vs ±σ_w" in views
    assert "Received power [W]" in views and "SNR [dB]" in views
    assert overrides == set(recording.VEHICLE_TRAILS)


def table_patterns() -> list[re.Pattern]:
    pats = []
    for row in recording.ENTITY_TABLE:
        for path in row.path.split(", "):
            rx = re.escape(path)
            rx = re.sub(r"\\\{([^}]*,[^}]*)\\\}", lambda m: "(" + "|".join(m.group(1).split(",")) + ")", rx)
            rx = re.sub(r"\\\{[a-z_]+\\\}", "[^/]+", rx)
            pats.append(re.compile(rx + "$"))
    return pats


def test_every_logged_entity_is_in_the_table(recorded):
    _, path, _ = recorded
    pats = table_patterns()
    logged = {e for e in entities(RrdReader(path)) if not e.startswith("/__")}
    missing = sorted(e for e in logged if not any(p.match(e) for p in pats))
    assert not missing, missing
    md = recording.entity_table_markdown()
    assert md.startswith("| entity path |") and md.count("\n") == len(recording.ENTITY_TABLE) + 1


def test_fusion_recording_names_members_and_pcrlb_ellipses(tmp_path, platoon_run):
    path = tmp_path / "fusion.rrd"
    recording.write_recording(platoon_run, path, n_sigma=2.0)
    rd = RrdReader(path)
    ents = entities(rd)
    assert platoon_run.observation_names[0] == "rtof.d11" and platoon_run.observation_names[-1] == "aoa2.theta22"
    for name in platoon_run.observation_names:
        assert f"/series/residual/{recording.entity_name(name)}/value" in ents
    assert "/series/residual/rtof_d11/value" in ents and "/series/residual/aoa2_theta22/sigma_w" in ents
    assert f"/world/estimate/ellipse_{recording.sigma_tag(2.0)}" in ents
    _, rows = column(rd, f"/error/pcrlb_ellipse_{recording.sigma_tag(2.0)}", "LineStrips2D:strips")
    Pc = platoon_run.pcrlb[:, [IX, IY]][:, :, [IX, IY]]
    d = np.array([r[0] for r in rows], dtype=float)
    q = np.einsum("kmi,kij,kmj->km", d, np.linalg.inv(Pc), d)
    np.testing.assert_allclose(q, 4.0, rtol=1e-4)
    views, _ = _blueprint_views(path)
    assert "Top view, ego frame [m] (2σ ellipses)" in views


def test_atomic_write_leaves_nothing_on_failure(tmp_path, platoon_run, monkeypatch):
    with pytest.raises(TrackingError, match="does not exist"):
        recording.write_recording(platoon_run, tmp_path / "missing" / "x.rrd")

    def boom(*a, **k):
        raise RuntimeError("logging failed")

    monkeypatch.setattr(writer, "log_time_series", boom)
    with pytest.raises(RuntimeError, match="logging failed"):
        recording.write_recording(platoon_run, tmp_path / "x.rrd")
    assert list(tmp_path.iterdir()) == []


def test_disabled_rerun_is_an_error_not_an_empty_file(tmp_path, platoon_run, monkeypatch):
    monkeypatch.setenv("RERUN", "off")
    with pytest.raises(TrackingError, match="disabled"):
        recording.write_recording(platoon_run, tmp_path / "x.rrd")
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------------------------------------------
# the robot's room (synthetic arrays)


def synthetic_room(rng, n=120):
    t = np.arange(n) / 200.0
    s = np.linspace(0, 1, n)
    true = np.stack([-1.2 + 2.4 * s, -1.0 + 2.0 * s, np.full(n, 0.8)], 1)
    A = rng.normal(size=(n, 3, 3)) * 0.01
    cov = A @ np.swapaxes(A, 1, 2) + 1e-6 * np.eye(3)
    est = true + np.einsum("kij,kj->ki", np.linalg.cholesky(cov), rng.standard_normal((n, 3)))
    cov[5] = np.nan
    ang = np.arange(8) * 2 * np.pi / 8
    offsets = np.stack([0.05 * np.cos(ang), 0.05 * np.sin(ang), np.zeros(8)], 1)
    normals = np.stack([np.sin(0.3) * np.cos(ang), np.sin(0.3) * np.sin(ang), np.full(8, np.cos(0.3))], 1)
    return t, true, est, cov, offsets, normals


def test_room_3d_view_from_plain_arrays(tmp_path, rng):
    import rerun as rr
    import rerun.blueprint as rrb

    t, true, est, cov, offsets, normals = synthetic_room(rng)
    rec = rr.RecordingStream(recording.APP_ID, recording_id="00000000-0000-4000-8000-000000000002")
    mem = rec.memory_recording()
    rec.send_blueprint(rrb.Blueprint(rrb.Spatial3DView(origin="/room")), make_active=True, make_default=True)
    trails = recording.log_room_3d(rec, t, true, est, cov, led=[0, 0, 3], room=[4, 4, 3], pd_offsets=offsets,
                           pd_normals=normals)
    assert trails == ["room/track/estimate"] and "room/track/estimate" in recording.ROBOT_TRAILS
    rec.flush()
    path = tmp_path / "room.rrd"
    path.write_bytes(mem.drain_as_bytes())
    rd = RrdReader(path)
    tt, rows = column(rd, "/room/estimate/ellipsoid_3sigma", "Ellipsoids3D:half_sizes")
    keep = np.ones(len(t), bool)
    keep[5] = False
    np.testing.assert_array_equal(tt, ns(t[keep]))
    half = np.array(rows, dtype=float)[:, 0]
    _, qrows = column(rd, "/room/estimate/ellipsoid_3sigma", "Ellipsoids3D:quaternions")
    quat = np.array(qrows, dtype=float)[:, 0]
    M = Rotation.from_quat(quat).as_matrix()
    rebuilt = np.einsum("kij,kj,klj->kil", M, (half / 3.0) ** 2, M)
    scale = np.max(np.abs(cov[keep]), axis=(1, 2))[:, None, None]
    assert np.all(np.abs(rebuilt - cov[keep]) <= 1e-5 * scale)               # float32 storage
    _, crow = column(rd, "/room/estimate/ellipsoid_3sigma", "Ellipsoids3D:centers")
    np.testing.assert_array_equal(np.array(crow)[:, 0], est[keep].astype(np.float32))
    _, prow = column(rd, "/room/receiver/photodiodes", "Points3D:positions")
    np.testing.assert_array_equal(np.array(prow), (true[:, None] + offsets).astype(np.float32))
    static = {ch.entity_path for ch in rd.store().stream().filter(is_static=True).to_chunks()}
    assert {"/room", "/room/box", "/room/led", "/room/path/true"} <= static
    pats = table_patterns()
    logged = {e for e in entities(rd) if not e.startswith("/__")}
    assert not [e for e in logged if not any(p.match(e) for p in pats)]
    out = subprocess.run([rerun_cli(), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "RERUN_ANALYTICS": "off"})
    assert out.returncode == 0, out.stderr


def test_room_3d_rejects_bad_shapes(rng):
    import rerun as rr
    t, true, est, cov, offsets, _ = synthetic_room(rng, 10)
    rec = rr.RecordingStream(recording.APP_ID, recording_id="00000000-0000-4000-8000-000000000003")
    rec.memory_recording()
    with pytest.raises(TrackingError, match="receiver"):
        recording.log_room_3d(rec, t, true[:5], est, cov, [0, 0, 3], [4, 4, 3], offsets)
    with pytest.raises(TrackingError, match="pd_offsets"):
        recording.log_room_3d(rec, t, true, est, cov, [0, 0, 3], [4, 4, 3], offsets[:, :2])
    with pytest.raises(TrackingError, match="room"):
        recording.log_room_3d(rec, t, true, est, cov, [0, 0, 3], [4, 4, -3], offsets)


# ---------------------------------------------------------------------------------------------------------------
# a recorded robot run (tracking.studies.robot_run)


@pytest.mark.parametrize("scenario", ["robot", "robot-3d"])
def test_robot_run_recording(tmp_path, scenario):
    from tracking.studies.robot_run import run_robot_study
    result = run_robot_study(StudyConfig(scenario=scenario, method="rss", duration=0.5))
    path = tmp_path / "robot.rrd"
    recording.write_recording(result, path)
    rd = RrdReader(path)
    t = ns(result.t)
    three = scenario == "robot-3d"
    axes = ("x", "y", "z") if three else ("x", "y")
    for ax in axes:
        tt, v = scalars(rd, f"/series/{ax}/error")
        np.testing.assert_array_equal(tt, t)
        np.testing.assert_array_equal(v[:, 0], getattr(result, f"error_{ax}"))
        _, v = scalars(rd, f"/series/{ax}/sqrt_pcrlb")
        np.testing.assert_array_equal(v[:, 0], getattr(result, f"sqrt_pcrlb_{ax}"))
    assert ("/series/z/error" in entities(rd)) == three
    sc = get(scenario)
    _, rows = column(rd, "/room/receiver/true", "Points3D:positions")
    np.testing.assert_array_equal(np.array(rows)[:, 0], sc.receiver[:t.size].astype(np.float32))
    _, rows = column(rd, "/room/receiver/estimate", "Points3D:positions")
    est = np.array(rows, dtype=float)[:, 0]
    np.testing.assert_array_equal(est[:, :2], result.x_est[:, :2].astype(np.float32))
    if three:
        np.testing.assert_array_equal(est[:, 2], result.x_est[:, 2].astype(np.float32))
    for i in range(len(result.observation_names)):
        _, p = scalars(rd, f"/series/power/pd{i + 1}")
        np.testing.assert_array_equal(p[:, 0], result.received_power[:, i])
    views, overrides = _blueprint_views(path)
    assert views["Room (3-D) [m] (3σ ellipsoids)"] == "3D"
    assert views["receiver error plane (estimate − truth) [m]"] == "2D"
    assert ("z of receiver: error, ±σ, ±√CRLB, ±√PCRLB [m]" in views) == three
    assert overrides == set(recording.ROBOT_TRAILS)
    pats = table_patterns()
    logged = {e for e in entities(rd) if not e.startswith("/__")}
    assert not [e for e in logged if not any(p.match(e) for p in pats)]
    out = subprocess.run([rerun_cli(), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "RERUN_ANALYTICS": "off"})
    assert out.returncode == 0, out.stderr


@pytest.mark.parametrize("noise", ["signal-dependent", "constant"])
def test_robot_recording_says_which_noise(tmp_path, noise):
    """The robot's noise model is a static TextLog at /log/noise (001 Chapter 4's constant σ² or 002 eq. 5)."""
    from tracking.studies.robot_run import run_robot_study
    result = run_robot_study(StudyConfig(scenario="robot", method="rss", noise=noise, duration=0.1))
    path = tmp_path / "robot.rrd"
    recording.write_recording(result, path)
    rd = RrdReader(path)
    texts = []
    for ch in rd.store().stream().filter(content="/log/noise", is_static=True).to_chunks():
        texts += ch.to_record_batch().column("TextLog:text").to_pylist()
    texts = [t[0] if isinstance(t, list) else t for t in texts]
    assert len(texts) == 1 and texts[0].startswith(f"noise model: {noise}: ")
    assert ("001 Chapter 4" in texts[0]) == (noise == "constant")
