"""tracking.studies.measurement_table: the measurement file format round-trips exactly (CSV and Parquet), a NaN is
an unmeasured observation, and every kind of bad file is refused with one line naming the column and the row."""

from __future__ import annotations

import numpy as np
import pytest

from tracking.studies.measurement_table import (
    MeasurementFileError,
    MeasurementTable,
    read_measurements,
    write_measurements,
)


@pytest.fixture
def table(rng):
    n = 50
    t = np.arange(n) / 200.0
    z = rng.normal(5.0, 0.1, (n, 3))
    z[7, 1] = np.nan                                                  # one observation not measured
    var = np.full((n, 3), 1e-4) * rng.uniform(0.5, 2.0, (n, 3))
    var[7, 1] = np.nan
    cov = {("alpha", "d_tr"): np.full(n, -2e-5)}
    truth = {"x11": rng.normal(0, 1, n), "y11": rng.normal(5, 1, n)}
    return MeasurementTable(t=t, names=("theta", "alpha", "d_tr"), z=z, variance=var, covariance=cov, truth=truth,
                            metadata={"method": "test", "L": 1.6, "rate_hz": 200.0})


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_round_trip_is_exact(table, tmp_path, suffix):
    if suffix == ".parquet":
        pytest.importorskip("pyarrow")
    path = write_measurements(table, tmp_path / f"m{suffix}")
    back = read_measurements(path, names=table.names)
    assert back.names == table.names and back.metadata == table.metadata
    for a, b in ((back.t, table.t), (back.z, table.z), (back.variance, table.variance)):
        np.testing.assert_array_equal(a, b)                       # NaN where not measured, bits elsewhere
    np.testing.assert_array_equal(back.covariance[("alpha", "d_tr")], np.where(np.arange(50) == 7, 0.0, -2e-5))
    assert set(back.truth) == {"x11", "y11"}
    np.testing.assert_array_equal(back.truth["x11"], table.truth["x11"])
    R = back.R
    assert R.shape == (50, 3, 3) and R[0, 1, 2] == R[0, 2, 1] == -2e-5 and R[0, 0, 0] == table.variance[0, 0]


def test_names_default_to_columns_with_variances(table, tmp_path):
    path = write_measurements(table, tmp_path / "m.csv")
    assert read_measurements(path).names == ("theta", "alpha", "d_tr")


def _csv(tmp_path, body: str):
    path = tmp_path / "bad.csv"
    path.write_text("# rate_hz: 200\nt,d11,d11_var\n" + body)
    return path


@pytest.mark.parametrize("body, message", [
    ("0,5,1e-4\n0.005,5,0\n", r"column 'd11_var', row 2 \(line 4\): variance 0.0 must be finite and > 0"),
    ("0,5,1e-4\n0.005,5,-1\n", r"column 'd11_var', row 2"),
    ("0,5,1e-4\n0.005,5,\n", r"column 'd11_var', row 2"),
    ("0,5,1e-4\n0.005,5,1e-4\n0.004,5,1e-4\n", r"column 't', row 3 \(line 5\): time 0.004 s does not increase"),
    ("0,5,1e-4\n0.005,5,1e-4\n0.0125,5,1e-4\n", r"column 't', row 3.*not the file's rate \(200.0 Hz"),
    ("0,5,1e-4\n0.005,five,1e-4\n", r"column 'd11', row 2 \(line 4\): 'five' is not a number"),
    ("0,5,1e-4\n0.005,5\n", r"row 2 \(line 4\) has 2 fields, the header 3"),
    ("0,5,1e-4\n", r"1 data row\(s\)"),
    ("0,5,1e-4\n,5,1e-4\n", r"column 't', row 2.*not finite"),
])
def test_bad_rows_name_column_and_row(tmp_path, body, message):
    with pytest.raises(MeasurementFileError, match=message):
        read_measurements(_csv(tmp_path, body), names=("d11",))


def test_nan_measurement_is_unmeasured(tmp_path):
    table = read_measurements(_csv(tmp_path, "0,5,1e-4\n0.005,nan,\n0.01,,1e-4\n"), names=("d11",))
    assert np.isnan(table.z[1:, 0]).all() and np.isnan(table.variance[1:, 0]).all() and table.z[0, 0] == 5


def test_missing_columns_and_bad_headers(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text("t,d11,d11_var\n0,5,1e-4\n0.005,5,1e-4\n")
    with pytest.raises(MeasurementFileError, match=r"missing column\(s\) d21, d21_var"):
        read_measurements(path, names=("d11", "d21"))
    path.write_text("d11,d11_var\n5,1e-4\n5,1e-4\n")
    with pytest.raises(MeasurementFileError, match="missing column 't'"):
        read_measurements(path)
    path.write_text("# rate_hz: two hundred\nt,d11,d11_var\n0,5,1e-4\n0.005,5,1e-4\n")
    with pytest.raises(MeasurementFileError, match="line 1: header value of 'rate_hz' is not JSON"):
        read_measurements(path)
    path.write_text("# format: 9\nt,d11,d11_var\n0,5,1e-4\n0.005,5,1e-4\n")
    with pytest.raises(MeasurementFileError, match="format 9"):
        read_measurements(path)
    path.write_text("t,d11,d11,d11_var\n0,5,5,1e-4\n0.005,5,5,1e-4\n")
    with pytest.raises(MeasurementFileError, match="duplicate column"):
        read_measurements(path)
    path.write_bytes(b"t,d11,d11_var\n0,\xff,1e-4\n")
    with pytest.raises(MeasurementFileError, match="not UTF-8"):
        read_measurements(path)
    with pytest.raises(MeasurementFileError, match="no such file"):
        read_measurements(tmp_path / "absent.csv")


def test_covariance_must_be_positive_definite(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text("t,a,a_var,b,b_var,cov[a|b]\n0,1,1e-4,2,1e-4,0\n0.005,1,1e-4,2,1e-4,2e-4\n")
    with pytest.raises(MeasurementFileError, match=r"row 2 \(line 3\): the covariance .* not positive definite"):
        read_measurements(path)
    path.write_text("t,a,a_var,cov[a|c]\n0,1,1e-4,0\n0.005,1,1e-4,0\n")
    with pytest.raises(MeasurementFileError, match=r"'cov\[a\|c\]' names observations not in a"):
        read_measurements(path)


def test_broken_parquet_is_one_line(tmp_path):
    pytest.importorskip("pyarrow")
    path = tmp_path / "m.parquet"
    path.write_bytes(b"PAR1 not really")
    with pytest.raises(MeasurementFileError, match="not a readable Parquet file"):
        read_measurements(path)
