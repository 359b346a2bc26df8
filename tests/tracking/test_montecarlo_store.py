"""The Monte Carlo store when two studies meet and when what it reads back is not what it wrote
(docs/RELIABILITY.md, Monte Carlo studies): one owner per directory, claimed before any work, in other processes and
in other threads; outputs compared by the file they resolve to; every file read back (manifest, run files, variance
cache) checked against its key and checksum, recomputed with a note or refused in one line, never a traceback.

Tiny studies (0.25 s = 50 steps, K = 20; the bit-flip file 0.05 s = 10 steps) keep each test at a few seconds.
"""

from __future__ import annotations

import io
import json
import logging
import os
import random
import re
import shutil
import struct
import subprocess
import sys
import threading
from pathlib import Path
from unittest import mock

import numpy as np
import pytest

from tracking.cli.commands import main
from tracking.errors import TrackingError
from tracking.studies.montecarlo import MANIFEST, run_monte_carlo
from tracking.studies.montecarlo.identity import config_hash
from tracking.studies.montecarlo.records import ARRAYS, InvalidRunFileError, RunRecord
from tracking.studies.montecarlo.store import StudyStore
from tracking.studies.tracked_run import StudyConfig, VarianceCache
from tracking.studies.variances import SampledVariances, cache_file_bytes, read_cache_file

CFG = StudyConfig(scenario="platoon", method="rtof", filter="ekf", truth="scenario", duration=0.25, trials=20)
SHORT = ["--duration", "0.25", "--trials", "20", "--no-progress"]
MC = ["mc", "--scenario", "platoon", "--method", "rtof", "--filter", "ekf"]
REPO = Path(__file__).resolve().parents[2]


def cli(args, cwd, **kw):
    env = {**os.environ, "RERUN_ANALYTICS": "off", "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", "tracking.cli", *args], cwd=cwd, env=env, timeout=300,
                          capture_output=True, text=True, **kw)


def one_line(err: str, command: str = "mc") -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"vlp-track {command}: error:") and "Traceback" not in err, err
    return lines[0]


def snapshot(d: Path) -> dict:
    """Name → bytes of every file under ``d``."""
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def same_runs(a, b) -> bool:
    return a.runs == b.runs and all(x.arrays_equal(y) for x, y in zip(a.records, b.records)) and a.anees == b.anees


# ---------------------------------------------------------------------------------------------------------------
# one owner: the directory is claimed before any work


_HOLD = """
import sys
from tracking.studies.montecarlo.identity import config_hash
from tracking.studies.montecarlo.store import StudyStore
from tracking.studies.tracked_run import StudyConfig
cfg = StudyConfig(scenario="platoon", method="rtof", filter="ekf", truth="scenario", duration=0.25, trials=20)
store = StudyStore(sys.argv[1], cfg, 1, 64, config_hash(cfg, 1)).open()
print("claimed", flush=True)
sys.stdin.read()                                   # hold the claim until the test closes stdin
store.close()
"""


def test_a_new_out_dir_in_use_by_another_process_is_refused_before_any_work(tmp_path, capsys):
    d = tmp_path / "c3"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    holder = subprocess.Popen([sys.executable, "-c", _HOLD, str(d)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              text=True, env=env)
    try:
        assert holder.stdout.readline().strip() == "claimed"
        assert d.is_dir() and os.listdir(d) == []     # claimed at once, before the first run is saved
        work = mock.patch("tracking.studies.montecarlo.runner._compute_serial",
                          side_effect=AssertionError("work started"))
        for argv in (MC + ["--runs", "3", "--seed", "0", "--duration", "0.5"] + SHORT[2:],   # another study
                     MC + ["--runs", "64", "--seed", "1"] + SHORT):                           # the same one
            with work:
                rc = main(argv + ["--out", str(d)])
            line = one_line(capsys.readouterr().err)
            assert rc == 2 and "--out" in line and "in use by another running study" in line
            assert os.listdir(d) == []
    finally:
        holder.stdin.close()
        holder.wait(timeout=60)
    assert not d.exists()                           # the holder saved nothing: it removed what it created


@pytest.mark.slow
def test_two_commands_racing_on_one_new_out_leave_one_intact_study(tmp_path, capsys):
    d = tmp_path / "c3"
    first = MC + ["--runs", "8", "--seed", "1"] + SHORT + ["--out", str(d)]
    second = MC + ["--runs", "3", "--seed", "0", "--duration", "0.1", "--trials", "20", "--no-progress",
                   "--out", str(d)]
    env = {**os.environ, "RERUN_ANALYTICS": "off", "PYTHONPATH": str(REPO)}
    procs = [subprocess.Popen([sys.executable, "-m", "tracking.cli", *argv], cwd=tmp_path, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for argv in (first, second)]
    out = [p.communicate(timeout=300) + (p.returncode,) for p in procs]
    codes = sorted(rc for _, _, rc in out)
    assert codes == [0, 2], out                     # one wins; the other is refused (in use, or a different study)
    winner = 0 if out[0][2] == 0 else 1
    loser_err = out[1 - winner][1]
    assert "in use by another running study" in loser_err or "holds a different study" in loser_err, loser_err
    manifest = json.loads((d / MANIFEST).read_text())
    assert manifest["seed"] == (1, 0)[winner] and manifest["runs"] == (8, 3)[winner]
    assert main((first, second)[winner]) == 0       # the winner's study is whole: it resumes, computing none
    assert f"0 runs computed, {(8, 3)[winner]} loaded" in capsys.readouterr().out


def test_threads_of_one_process_claiming_one_new_dir_get_one_owner(tmp_path):
    d = tmp_path / "study"
    store = StudyStore(d, CFG, 1, 2, config_hash(CFG, 1)).open()
    try:
        errors = []

        def other():
            try:
                run_monte_carlo(CFG, 2, seed=1, out_dir=d, progress=False)
            except TrackingError as exc:
                errors.append(str(exc))

        t = threading.Thread(target=other)
        t.start()
        t.join(60)
        assert len(errors) == 1 and "out_dir" in errors[0] and "in use by another running study" in errors[0]
        assert os.listdir(d) == []
    finally:
        store.close()
    assert not d.exists()
    # many threads at once, each its own study: exactly one saves, and the directory holds that one whole
    barrier = threading.Barrier(4)
    results, refused = {}, []

    def claim(seed):
        barrier.wait()
        try:
            results[seed] = run_monte_carlo(CFG, 2, seed=seed, out_dir=d, progress=False,
                                            cache=VarianceCache())
        except TrackingError as exc:
            refused.append(str(exc))

    threads = [threading.Thread(target=claim, args=(s,)) for s in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert len(refused) == 4 - len(results) and all("in use" in e or "different study" in e for e in refused)
    owner = json.loads((d / MANIFEST).read_text())["seed"]
    assert owner in results
    resumed = run_monte_carlo(CFG, 2, seed=owner, out_dir=d, progress=False, cache=VarianceCache())
    assert resumed.computed == () and same_runs(resumed, results[owner])


def test_json_naming_a_new_out_dir_itself_is_refused_before_work(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with mock.patch("tracking.cli.mc.run_monte_carlo", side_effect=AssertionError("work started")):
        assert main(MC + ["--runs", "2"] + SHORT + ["--out", "new", "--json", "./new"]) == 2
    assert "names the --out directory" in one_line(capsys.readouterr().err) and os.listdir(tmp_path) == []


@pytest.mark.parametrize("how", ["removed before the open", "replaced before the lock"])
def test_a_claim_on_a_directory_its_previous_owner_removes_is_made_again(tmp_path, how):
    d = tmp_path / "study"
    real_open, calls = os.open, []

    def racing_open(path, flags, *args, **kw):
        if os.fspath(path) == str(d) and not calls:     # the previous owner removes it under our feet, once
            calls.append(path)
            if how == "removed before the open":
                os.rmdir(d)
            else:
                fd = real_open(path, flags, *args, **kw)
                os.rmdir(d)
                os.mkdir(d)                              # another inode at the same name
                return fd
        return real_open(path, flags, *args, **kw)

    with mock.patch("tracking.studies.montecarlo.store.os.open", side_effect=racing_open):
        store = StudyStore(d, CFG, 1, 2, config_hash(CFG, 1)).open()
    try:
        assert calls and os.path.samestat(os.fstat(store._lock_fd), os.stat(d))   # the lock is on the one there
    finally:
        store.close()
    assert d.exists() == (how == "replaced before the lock")    # a directory someone else made is left to them


def test_a_study_that_fails_before_saving_leaves_no_directory(tmp_path):
    d = tmp_path / "new" / "deep" / "study"
    with pytest.raises(TrackingError, match="cannot connect"):
        run_monte_carlo(CFG, 2, out_dir=d, scheduler="tcp://127.0.0.1:9", timeout=0.5, progress=False)
    assert not (tmp_path / "new").exists()


# ---------------------------------------------------------------------------------------------------------------
# outputs compared by the file they resolve to


def _study(tmp_path) -> tuple[Path, dict]:
    d = tmp_path / "vj3"
    assert main(MC + ["--runs", "2"] + SHORT + ["--out", str(d)]) == 0
    return d, snapshot(d)


def test_json_reaching_a_store_file_by_any_path_is_refused_before_work(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    d, before = _study(tmp_path)
    (tmp_path / "elsewhere").mkdir()
    os.symlink(d / MANIFEST, tmp_path / "s.json")
    os.symlink(d, tmp_path / "alias")
    os.symlink(tmp_path / "elsewhere", tmp_path / "up")            # up/.. is tmp_path, not '.' spelled lexically
    os.link(d / "run-000001.npz", tmp_path / "hard.npz")
    capsys.readouterr()
    paths = ["vj3", "alias", "s.json", "alias/study.json", "alias/run-000000.npz", "vj3/./run-000001.npz",
             "up/../vj3/study.json", "hard.npz", "vj3/variances/x.json", "alias/run-000007.npz"]
    with mock.patch("tracking.cli.mc.run_monte_carlo", side_effect=AssertionError("work started")):
        for path in paths:
            rc = main(MC + ["--runs", "2"] + SHORT + ["--out", "vj3", "--json", path])
            line = one_line(capsys.readouterr().err)
            assert rc == 2 and "--json" in line and ("study store" in line or "the --out directory" in line), \
                (path, line)
    assert snapshot(d) == before
    assert main(MC + ["--runs", "2"] + SHORT + ["--out", "vj3"]) == 0       # it still resumes
    assert "0 runs computed, 2 loaded" in capsys.readouterr().out


def test_outputs_of_one_command_on_one_file_by_a_symlink_are_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    os.symlink("a.out", "link.out")
    for argv in (["run", "--duration", "0.05", "--trials", "4", "--json", "link.out", "--rrd", "a.out"],
                 ["scenario", "join", "--json", "link.out", "--png", "a.out"]):
        assert main(argv) == 2
        assert "name the same file" in one_line(capsys.readouterr().err, argv[0])
    assert sorted(os.listdir(tmp_path)) == ["link.out"]


# ---------------------------------------------------------------------------------------------------------------
# the variance cache: key and checksum checked before use


def _variance_value(n=5, m=3, seed=0) -> SampledVariances:
    rng = np.random.default_rng(seed)
    var = rng.random((n, m))
    return SampledVariances(var, rng.random((n, m)), np.ones(n, bool), np.array([""] * n), 20,
                            rng.random((n, 2, 2)), rng.random((n, 2, 2)), np.ones((n, m), bool))


def _flip(data: bytes, bit: int) -> bytes:
    b = bytearray(data)
    b[bit // 8] ^= 1 << (bit % 8)
    return bytes(b)


DAMAGE = {
    "empty": lambda data, other: b"",
    "truncated": lambda data, other: data[: len(data) // 2],
    "bit in the data": lambda data, other: _flip(data, 8 * 200 + 3),
    "bit in the end record": lambda data, other: _flip(data, 8 * data.rfind(b"PK\x05\x06") + 1),
    "bit in the central directory": lambda data, other: _flip(data, 8 * (data.rfind(b"PK\x01\x02") + 10)),
    "another key's file": lambda data, other: other,
    "an older layout": lambda data, other: _old_layout(),
}


def _old_layout() -> bytes:
    v = _variance_value()
    buf = io.BytesIO()
    np.savez(buf, variances=v.variances, bias=v.bias, valid=v.valid, reason=v.reason, trials=np.int64(20),
             received_power=v.received_power, snr=v.snr, valid_obs=v.valid_obs)
    return buf.getvalue()


@pytest.mark.parametrize("damage", DAMAGE)
def test_a_damaged_or_foreign_variance_cache_file_is_recomputed_with_a_note(tmp_path, caplog, damage):
    key, other_key = "a" * 32, "b" * 32
    value = _variance_value()
    path = tmp_path / f"variances-{key}.npz"
    path.write_bytes(DAMAGE[damage](cache_file_bytes(key, value), cache_file_bytes(other_key, _variance_value(seed=1))))
    with caplog.at_level(logging.WARNING, logger="tracking.studies.variances"):
        assert read_cache_file(path, key) is None
        cache = VarianceCache()
        assert cache.get(key, str(tmp_path)) is None and cache.misses == 1
    notes = [r.getMessage() for r in caplog.records]
    assert len(notes) == 2 and all(str(path) in n and "recomputed" in n and "\n" not in n for n in notes), notes
    cache.put(key, value, str(tmp_path))                             # the recomputed value replaces it
    back = read_cache_file(path, key)
    assert back is not None and all(np.array_equal(getattr(back, f), getattr(value, f))
                                    for f in ("variances", "bias", "valid", "valid_obs", "snr"))


def test_a_variance_cache_name_that_is_not_a_regular_file_is_refused(tmp_path):
    key = "c" * 32
    os.mkfifo(tmp_path / f"variances-{key}.npz")                     # reading it would block
    with pytest.raises(TrackingError, match="is not a regular file"):
        VarianceCache().get(key, str(tmp_path))


def test_another_studys_variance_cache_in_out_is_not_used(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    low = run_monte_carlo(CFG, 3, seed=2, out_dir=a, progress=False, cache=VarianceCache())
    run_monte_carlo(CFG.with_(noise="high"), 1, seed=2, out_dir=b, progress=False, cache=VarianceCache())
    (mine,), (theirs,) = list((a / "variances").iterdir()), list((b / "variances").iterdir())
    shutil.copyfile(theirs, mine)                                    # a valid cache, of another key
    (a / "run-000001.npz").unlink()
    res = run_monte_carlo(CFG, 3, seed=2, out_dir=a, progress=False, cache=VarianceCache())
    assert res.computed == (1,) and same_runs(res, low)
    assert res.anees == low.anees


def test_a_broken_variance_cache_is_one_note_on_stderr_and_the_same_numbers(tmp_path):
    d = tmp_path / "s"
    argv = MC + ["--runs", "2"] + SHORT + ["--out", str(d), "--json", str(tmp_path / "a.json")]
    assert main(argv) == 0                    # the study's own memo: the draw is made and written
    (cache,) = list((d / "variances").iterdir())
    data = cache.read_bytes()
    cache.write_bytes(_flip(data, 8 * data.rfind(b"PK\x05\x06")))                  # the zip's end record
    (d / "run-000000.npz").unlink()
    again = cli(argv[:-1] + [str(tmp_path / "b.json")], tmp_path)
    assert again.returncode == 0 and "Traceback" not in again.stderr, again.stderr
    lines = again.stderr.strip().splitlines()
    assert len(lines) == 1 and "variance cache" in lines[0] and "recomputed" in lines[0], again.stderr
    a, b = (json.loads((tmp_path / n).read_text()) for n in ("a.json", "b.json"))
    assert a["anees"] == b["anees"] and a["nees"] == b["nees"]


# ---------------------------------------------------------------------------------------------------------------
# the manifest: key and checksum


def test_an_edited_or_damaged_manifest_is_refused_in_one_line(tmp_path, capsys):
    d = tmp_path / "s"
    run_monte_carlo(CFG, 2, seed=3, out_dir=d, progress=False)
    m = d / MANIFEST
    good = m.read_bytes()
    doc = json.loads(good)
    doc["runs"] = 5                                                  # valid JSON, same study, not what was written
    m.write_text(json.dumps(doc))
    with pytest.raises(TrackingError, match="fails its checksum"):
        run_monte_carlo(CFG, 2, seed=3, out_dir=d, progress=False)
    for bad in (good.replace(b'"seed": 3', b'"seed": 4'), _flip(good, 8 * 40 + 5), good[:30], b"", b"[1, 2]",
                b"\xff\xfe", b"[" * 100000):
        m.write_bytes(bad)
        rc = main(MC + ["--runs", "2", "--seed", "3"] + SHORT + ["--out", str(d)])
        assert rc == 2 and "--out" in one_line(capsys.readouterr().err)
    m.unlink()
    m.mkdir()
    assert main(MC + ["--runs", "2", "--seed", "3"] + SHORT + ["--out", str(d)]) == 2
    assert "not a regular file" in one_line(capsys.readouterr().err)


def test_a_format_2_directory_is_refused_naming_both_formats(tmp_path):
    d = tmp_path / "s"
    run_monte_carlo(CFG, 1, seed=3, out_dir=d, progress=False)
    doc = json.loads((d / MANIFEST).read_text())
    doc["format"] = 2
    (d / MANIFEST).write_text(json.dumps(doc))
    with pytest.raises(TrackingError, match="format 2, this runner writes format 3"):
        run_monte_carlo(CFG, 1, seed=3, out_dir=d, progress=False)


# ---------------------------------------------------------------------------------------------------------------
# run files: every bit flip is identical data or a clean rejection


def _layout(data: bytes) -> dict:
    """Byte ranges of a zip: each member's local header and its data (the .npy bytes, under its CRC), the central
    directory (one entry per member) and the end record."""
    eocd = data.rfind(b"PK\x05\x06")
    cd_size, cd_offset = struct.unpack("<II", data[eocd + 12:eocd + 20])
    headers, members, pos = [], [], 0
    while data[pos:pos + 4] == b"PK\x03\x04":
        n_name, n_extra = struct.unpack("<HH", data[pos + 26:pos + 30])
        start = pos + 30 + n_name + n_extra
        size = struct.unpack("<I", data[pos + 18:pos + 22])[0]
        if size == 0xFFFFFFFF:                                      # zip64: the size is in the extra field
            size = struct.unpack("<Q", data[pos + 30 + n_name + 12:pos + 30 + n_name + 20])[0]
        headers.append(range(pos, start))
        members.append(range(start, start + size))
        pos = start + size
    entries, q = [], cd_offset
    while data[q:q + 4] == b"PK\x01\x02":
        n = 46 + sum(struct.unpack("<HHH", data[q + 28:q + 34]))
        entries.append(range(q, q + n))
        q += n
    return {"headers": headers, "members": members, "entries": entries, "end": range(eocd, len(data))}


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("flip") / "s"
    res = run_monte_carlo(CFG.with_(duration=0.05), 1, seed=7, out_dir=d, progress=False, cache=VarianceCache())
    return (d / "run-000000.npz").read_bytes(), res.records[0]


def _check_flips(data: bytes, record, bits) -> int:
    """Flip each bit alone: the file loads to the same record and meta, or is rejected (InvalidRunFileError,
    nothing else). A flip inside a member's data always is (its CRC). Returns how many were rejected."""
    rejected = 0
    _, meta = RunRecord.from_npz_bytes(data)
    in_data = {i for r in _layout(data)["members"] for i in r}
    for bit in bits:
        try:
            rec, m = RunRecord.from_npz_bytes(_flip(data, bit))
        except InvalidRunFileError:
            rejected += 1
            continue
        assert rec.arrays_equal(record) and m == meta and rec.notes == record.notes, f"bit {bit} loaded other data"
        assert bit // 8 not in in_data, f"bit {bit} of a member's data was not noticed"
    return rejected


def test_bit_flips_of_the_zip_records_and_a_sample_elsewhere_are_the_same_data_or_rejected(run_file):
    data, record = run_file
    lay = _layout(data)
    # one member per array, plus meta and scalars
    assert len(lay["members"]) == len(lay["entries"]) == len(ARRAYS) + 2 and lay["end"].stop == len(data)
    # exhaustively: the end record, one member's central-directory entry and local header (the fields that
    # escaped before: version needed, flags read as encryption); each other entry and header alike, sampled
    exhaustive = [*lay["end"], *lay["entries"][0], *lay["headers"][0]]
    bits = [8 * i + b for i in exhaustive for b in range(8)]
    rest = sorted(set(range(8 * len(data))) - set(bits))
    bits += random.Random(11).sample(rest, 800)
    rejected = _check_flips(data, record, bits)
    assert rejected > 0.5 * len(bits)


@pytest.mark.slow
def test_every_bit_flip_of_a_run_file_is_the_same_data_or_rejected(run_file):
    data, record = run_file
    assert _check_flips(data, record, range(8 * len(data))) > 0.5 * 8 * len(data)


def test_a_run_file_of_the_right_key_with_other_content_is_recomputed(tmp_path):
    d = tmp_path / "s"
    first = run_monte_carlo(CFG, 2, seed=8, out_dir=d, progress=False)
    p = d / "run-000001.npz"
    with np.load(p) as f:
        entries = {k: f[k] for k in f.files}
    entries["nees"] = entries["nees"] * 2                            # a valid zip, right key, other numbers
    buf = io.BytesIO()
    np.savez(buf, **entries)
    p.write_bytes(buf.getvalue())
    res = run_monte_carlo(CFG, 2, seed=8, out_dir=d, progress=False)
    assert res.computed == (1,) and any("run-000001.npz unreadable (checksum" in n for n in res.notes), res.notes
    assert same_runs(res, first)


def test_every_test_that_reliability_md_names_exists():
    doc = (REPO / "docs" / "RELIABILITY.md").read_text()
    tests = REPO / "tests"
    source = "\n".join(p.read_text() for p in tests.rglob("*.py"))
    files = {p.stem for p in tests.rglob("test_*.py")}
    named = {n for n in re.findall(r"\b(test_\w+)", doc) if not n.endswith("_")}    # test_fuzz_{...}: a family
    assert named, "no test named"
    missing = sorted(n for n in named if n not in files and not re.search(rf"^\s*def {n}\(", source, re.M))
    assert not missing, missing


def test_a_variances_name_that_cannot_take_the_cache_is_refused_naming_out(tmp_path, capsys):
    d = tmp_path / "s"
    d.mkdir()
    (d / "variances").write_text("not a directory")
    with mock.patch("tracking.studies.montecarlo.runner._compute_serial", side_effect=AssertionError("work")):
        assert main(MC + ["--runs", "2"] + SHORT + ["--out", str(d)]) == 2
    line = one_line(capsys.readouterr().err)
    assert "--out" in line and "'variances' there is not a directory" in line and "cache_dir" not in line
    assert sorted(os.listdir(d)) == ["variances"]
