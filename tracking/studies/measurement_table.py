"""A run's measurements as a table: the file format that brings measurements into vlp-track and takes them out.

One row per step; the columns, in this order:

* ``t`` [s]: the step's time, increasing, at the file's rate (``rate_hz`` in the header, or 1 / the first step);
* for every observation name of the method (``tracking.methods``: ``d11``, ``theta11``, ..., fusions prefixed
  ``rtof.d11``): the measured value ``NAME`` [m or rad] and its variance ``NAME_var`` [m² or rad²], the R the
  filter uses. An empty cell or ``nan`` is an observation that was not measured at that step (invalid, dropped):
  the tracker leaves it out of the update;
* optionally ``cov[A|B]``: the covariance of observations A and B [SI], where they are correlated (AoA1's α and
  d_tr, 000 eq. 11);
* optionally ``true_STATE``: the true state (``true_x11``, ``true_y11``, ...) when it is known (a simulated run),
  for NEES and errors; without it only the truth-free checks apply (NIS, whiteness);
* optionally ``u_STATE``: the known input u_k of the process model's prediction (x_k = F x_{k−1} + u_k, row 0
  unused), written by a matched-truth run whose filter applied the scenario's manoeuvre.

CSV: header lines ``# key: value`` (``value`` JSON) before the column names, ``#`` comments ignored. Parquet: the
same columns, the header keys in the schema metadata (needs pyarrow). The keys: ``format`` (1), ``method``, and
whatever the method's model needs (``L``, ``D`` [m]) or the study recorded (``scenario``, ``noise``, ``seed``,
``rate_hz``).

A file is checked when read: a missing column, a non-numeric value, time that does not increase, a step that is not
the file's rate, a variance ≤ 0 or not finite where its measurement is, are refused with one line naming the file,
the column and the row (:class:`MeasurementFileError`).
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tracking.errors import TrackingError
from tracking.io import atomic_write_bytes

FORMAT = 1
"""Version of the table format (header key ``format``)."""

RATE_RTOL = 1e-6
"""A step t_k − t_{k−1} may differ from 1 / rate_hz by this fraction (times printed with ~15 digits)."""


class MeasurementFileError(TrackingError):
    """A measurement file that cannot be used: the message names the file, the column and the row."""


@dataclass(frozen=True)
class MeasurementTable:
    """The measurements of one run (module docstring).

    Attributes
    ----------
    t : (n,) ndarray [s]
    names : tuple of str
        Observation names, in the method's order.
    z : (n, m) ndarray
        Measured values (NaN: not measured).
    variance : (n, m) ndarray
        Their variances (the filter's R diagonal; NaN where z is NaN).
    covariance : dict of (str, str) -> (n,) ndarray
        Off-diagonal covariances of correlated pairs.
    truth : dict of str -> (n,) ndarray
        True state components by state name (empty if unknown).
    inputs : dict of str -> (n,) ndarray
        Known process inputs u_k by state name (empty: none).
    metadata : dict
        Header keys (``method``, ``L``, ``D``, ``rate_hz``, ...).
    """

    t: np.ndarray
    names: tuple[str, ...]
    z: np.ndarray
    variance: np.ndarray
    covariance: dict = field(default_factory=dict)
    truth: dict = field(default_factory=dict)
    metadata: dict = field(default_factory=dict)
    inputs: dict = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        return int(self.t.shape[0])

    @property
    def R(self) -> np.ndarray:
        """(n, m, m) measurement covariance per step: the variances on the diagonal, the pairs' covariances off it."""
        n, m = self.z.shape
        R = np.zeros((n, m, m))
        idx = np.arange(m)
        R[:, idx, idx] = self.variance
        for (a, b), c in self.covariance.items():
            i, j = self.names.index(a), self.names.index(b)
            R[:, i, j] = R[:, j, i] = c
        return R

    def columns(self) -> dict[str, np.ndarray]:
        """Column name → values, in the file's order."""
        out = {"t": self.t}
        for i, name in enumerate(self.names):
            out[name] = self.z[:, i]
            out[f"{name}_var"] = self.variance[:, i]
        for (a, b), c in self.covariance.items():
            out[f"cov[{a}|{b}]"] = c
        for name, values in self.truth.items():
            out[f"true_{name}"] = values
        for name, values in self.inputs.items():
            out[f"u_{name}"] = values
        return out


def _csv_text(table: MeasurementTable) -> str:
    buf = io.StringIO()
    buf.write(f"# vlp-track measurements (tracking/studies/measurement_table.py), format {FORMAT}\n")
    for key, value in {"format": FORMAT, **table.metadata}.items():
        buf.write(f"# {key}: {json.dumps(value)}\n")
    cols = table.columns()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(cols)
    data = np.column_stack([np.asarray(v, dtype=float) for v in cols.values()])
    for row in data:
        writer.writerow(["" if not math.isfinite(v) else repr(float(v)) for v in row])
    return buf.getvalue()


def write_measurements(table: MeasurementTable, path) -> Path:
    """Write ``table`` to ``path`` atomically: CSV, or Parquet for a ``.parquet`` suffix."""
    path = Path(path)
    if path.suffix.lower() == ".parquet":
        return atomic_write_bytes(path, _parquet_bytes(table))
    return atomic_write_bytes(path, _csv_text(table).encode("utf-8"))


def _parquet_bytes(table: MeasurementTable) -> bytes:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise MeasurementFileError("Parquet measurement files need pyarrow (pip install pyarrow); or write .csv") \
            from None
    cols = table.columns()
    meta = {k: json.dumps(v) for k, v in {"format": FORMAT, **table.metadata}.items()}
    arrow = pa.table({k: pa.array(np.asarray(v, dtype=float)) for k, v in cols.items()})
    arrow = arrow.replace_schema_metadata({**(arrow.schema.metadata or {}), **{k.encode(): v.encode()
                                                                               for k, v in meta.items()}})
    sink = pa.BufferOutputStream()
    pq.write_table(arrow, sink)
    return sink.getvalue().to_pybytes()


def _read_csv(path: Path) -> tuple[dict, list[str], list[list[str]], int]:
    """Header keys, column names, data rows and the file line of the first data row."""
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise MeasurementFileError(f"{path}: not UTF-8 text ({err.reason} at byte {err.start})") from None
    meta: dict = {}
    lines = text.splitlines()
    k = 0
    while k < len(lines) and (lines[k].startswith("#") or not lines[k].strip()):
        line = lines[k][1:].strip()
        if ":" in line and not line.startswith("vlp-track"):
            key, _, value = line.partition(":")
            try:
                meta[key.strip()] = json.loads(value.strip())
            except json.JSONDecodeError:
                raise MeasurementFileError(f"{path}: line {k + 1}: header value of {key.strip()!r} is not JSON: "
                                           f"{value.strip()!r}") from None
        k += 1
    rows = list(csv.reader(lines[k:]))
    if not rows:
        raise MeasurementFileError(f"{path}: no column names (an empty table)")
    return meta, [c.strip() for c in rows[0]], [r for r in rows[1:] if r], k + 2


def _read_parquet(path: Path) -> tuple[dict, list[str], np.ndarray]:
    try:
        import pyarrow.parquet as pq
    except ImportError:
        raise MeasurementFileError(f"{path}: reading Parquet needs pyarrow (pip install pyarrow)") from None
    try:
        arrow = pq.read_table(path)
    except Exception as err:                        # pyarrow raises its own ArrowInvalid / OSError family
        raise MeasurementFileError(f"{path}: not a readable Parquet file ({err})") from None
    meta = {}
    for key, value in (arrow.schema.metadata or {}).items():
        key = key.decode("utf-8", "replace")
        if key.startswith("pandas") or key == "ARROW:schema":
            continue
        try:
            meta[key] = json.loads(value)
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise MeasurementFileError(f"{path}: metadata {key!r} is not JSON") from None
    names = list(arrow.column_names)
    try:
        data = np.column_stack([np.asarray(arrow.column(c).to_numpy(zero_copy_only=False), dtype=float)
                                for c in names]) if names else np.empty((0, 0))
    except (TypeError, ValueError) as err:
        raise MeasurementFileError(f"{path}: a column is not numeric ({err})") from None
    return meta, names, data


def _as_numbers(path: Path, names: list[str], rows: list[list[str]], first_line: int) -> np.ndarray:
    data = np.full((len(rows), len(names)), np.nan)
    for r, row in enumerate(rows):
        if len(row) != len(names):
            raise MeasurementFileError(f"{path}: row {r + 1} (line {first_line + r}) has {len(row)} fields, the "
                                       f"header {len(names)}")
        for c, cell in enumerate(row):
            cell = cell.strip()
            if cell == "":
                continue
            try:
                data[r, c] = float(cell)
            except ValueError:
                raise MeasurementFileError(f"{path}: column {names[c]!r}, row {r + 1} (line {first_line + r}): "
                                           f"{cell!r} is not a number") from None
    return data


def read_measurements(path, names=None) -> MeasurementTable:
    """Read and check a measurement table (module docstring).

    Parameters
    ----------
    path : str or Path
        A ``.csv`` file, or ``.parquet``.
    names : sequence of str, optional
        The observation names the method expects (every one needs its value and ``_var`` column); default: every
        column with a ``_var`` partner.

    Raises
    ------
    MeasurementFileError
        The file, the column and the row of the first problem.
    """
    path = Path(path)
    if not path.exists():
        raise MeasurementFileError(f"{path}: no such file")
    if not path.is_file():
        raise MeasurementFileError(f"{path}: is not a regular file (a table is a .csv or .parquet file)")
    if path.suffix.lower() == ".parquet":
        meta, cols, data = _read_parquet(path)
        first_line = None
    else:
        meta, cols, rows, first_line = _read_csv(path)
        data = _as_numbers(path, cols, rows, first_line)

    def where(r: int) -> str:
        return f"row {r + 1}" + (f" (line {first_line + r})" if first_line is not None else "")

    if meta.get("format", FORMAT) != FORMAT:
        raise MeasurementFileError(f"{path}: format {meta.get('format')!r}; this version reads format {FORMAT}")
    if len(set(cols)) != len(cols):
        dup = sorted({c for c in cols if cols.count(c) > 1})
        raise MeasurementFileError(f"{path}: duplicate column(s) {', '.join(dup)}")
    if "t" not in cols:
        raise MeasurementFileError(f"{path}: missing column 't' (the step times [s])")
    if names is None:
        names = [c for c in cols if c != "t" and not c.endswith("_var") and f"{c}_var" in cols]
    missing = [c for n in names for c in (n, f"{n}_var") if c not in cols]
    if missing:
        raise MeasurementFileError(f"{path}: missing column(s) {', '.join(missing)} (expected each observation "
                                   f"{', '.join(names)} and its _var)")
    if data.shape[0] < 2:
        raise MeasurementFileError(f"{path}: {data.shape[0]} data row(s); a track needs at least 2 steps")
    col = {c: data[:, i] for i, c in enumerate(cols)}
    t = col["t"]
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise MeasurementFileError(f"{path}: column 't', {where(int(bad[0]))}: time is missing or not finite")
    dt = np.diff(t)
    back = np.flatnonzero(dt <= 0)
    if back.size:
        r = int(back[0]) + 1
        raise MeasurementFileError(f"{path}: column 't', {where(r)}: time {float(t[r])!r} s does not increase "
                                   f"(previous {float(t[r - 1])!r} s)")
    rate = float(meta.get("rate_hz", 1.0 / dt[0]))
    if not (math.isfinite(rate) and rate > 0):
        raise MeasurementFileError(f"{path}: rate_hz {meta.get('rate_hz')!r} must be finite and > 0")
    off = np.flatnonzero(np.abs(dt * rate - 1.0) > RATE_RTOL)
    if off.size:
        r = int(off[0]) + 1
        raise MeasurementFileError(f"{path}: column 't', {where(r)}: step {float(dt[r - 1])!r} s is not the file's "
                                   f"rate ({rate!r} Hz, {1 / rate!r} s)")
    z = np.column_stack([col[n] for n in names])
    var = np.column_stack([col[f"{n}_var"] for n in names])
    measured = np.isfinite(z)
    bad = np.argwhere(measured & ~(np.isfinite(var) & (var > 0)))
    if bad.size:
        r, i = (int(v) for v in bad[0])
        raise MeasurementFileError(f"{path}: column {names[i] + '_var'!r}, {where(r)}: variance "
                                   f"{float(var[r, i])!r} must be finite and > 0 where {names[i]!r} is measured")
    var = np.where(measured, var, np.nan)
    cov = {}
    for c in cols:
        if c.startswith("cov[") and c.endswith("]") and "|" in c:
            a, _, b = c[4:-1].partition("|")
            if a not in names or b not in names or a == b:
                raise MeasurementFileError(f"{path}: column {c!r} names observations not in {', '.join(names)}")
            cov[(a, b)] = np.where(measured[:, names.index(a)] & measured[:, names.index(b)],
                                   np.nan_to_num(col[c]), 0.0)
    truth = {c[5:]: col[c] for c in cols if c.startswith("true_")}
    inputs = {c[2:]: np.nan_to_num(col[c]) for c in cols if c.startswith("u_")}
    for c in (c for c in cols if c.startswith("u_")):
        bad = np.flatnonzero(~np.isfinite(col[c][1:]))
        if bad.size:
            raise MeasurementFileError(f"{path}: column {c!r}, {where(int(bad[0]) + 1)}: a known input must be "
                                       f"finite (row 1 is unused)")
    table = MeasurementTable(t=t, names=tuple(names), z=np.where(measured, z, np.nan), variance=var,
                             covariance=cov, truth=truth, metadata={k: v for k, v in meta.items() if k != "format"},
                             inputs=inputs)
    if cov:
        R = table.R
        for r in np.flatnonzero(measured.any(axis=1)):
            sel = measured[r]
            if np.linalg.eigvalsh(R[r][np.ix_(sel, sel)])[0] <= 0:
                raise MeasurementFileError(f"{path}: {where(int(r))}: the covariance of the measured observations is "
                                           f"not positive definite (check the cov[...] columns)")
    return table
