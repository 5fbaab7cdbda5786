"""Observers of a run: CSV, HDF5 and in-memory time series, flushed as they go.

A recorder gets the column names once, then one row per recorded step. CSV rows are
flushed at once, HDF5 rows at least every ``flush_every`` rows; ``close`` writes the rest,
and the master calls it also after a failure, so the steps before it are kept.
"""

from __future__ import annotations

import csv
from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from cosim.participant import Value


class Recorder(ABC):
    """Receives the time series of a run."""

    @abstractmethod
    def open(self, columns: Sequence[str], types: Sequence[str] | None = None) -> None:
        """Start a series with these variable names (time comes first, implicitly) and, where
        known, their FMI types (``Real``, ``Integer``, ``Boolean``, ``String``)."""

    @abstractmethod
    def record(self, t: float, values: Sequence[Value]) -> None:
        """One row at time ``t`` (s), values in column order."""

    def close(self) -> None:
        """Write what is buffered and release the file."""


def _cell(value: Value) -> str:
    if isinstance(value, float):
        return repr(value)  # shortest string that round-trips: results compare to 1e-12 and better
    if isinstance(value, bool):
        return "1" if value else "0"
    return str(value)


class CsvRecorder(Recorder):
    """A CSV file: header `time,p.var,...`, one row per recorded step, flushed per row."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._file = None
        self._writer = None

    def open(self, columns: Sequence[str], types: Sequence[str] | None = None) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("w", newline="", encoding="utf-8")
        self._writer = csv.writer(self._file)
        self._writer.writerow(["time", *columns])
        self._file.flush()

    def record(self, t: float, values: Sequence[Value]) -> None:
        self._writer.writerow([repr(float(t)), *map(_cell, values)])
        self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


class Hdf5Recorder(Recorder):
    """An HDF5 file: dataset `time` (s) and one dataset per variable: float64, or variable-length
    UTF-8 strings for String variables (by ``types``; without them, by the first row's values)."""

    def __init__(self, path: Path, flush_every: int = 100):
        self.path = Path(path)
        self.flush_every = flush_every
        self._file = None
        self._columns: list[str] = []
        self._types: list[str] | None = None
        self._text: list[bool] = []  # per column (time first): a string dataset
        self._rows: list[list[Value]] = []

    def open(self, columns: Sequence[str], types: Sequence[str] | None = None) -> None:
        import h5py

        if types is not None and len(types) != len(columns):
            raise ValueError(f"{len(types)} types for {len(columns)} columns")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._columns = ["time", *columns]
        self._types = None if types is None else ["Real", *types]
        self._text = []
        self._file = h5py.File(self.path, "w")
        self._file.attrs["columns"] = self._columns

    def _create(self, first: Sequence[Value]) -> None:
        """The datasets, typed by the variables' types or else by the first row."""
        import h5py

        if self._types is not None:
            self._text = [t == "String" for t in self._types]
        else:
            self._text = [isinstance(v, str) for v in first]
        for name, text in zip(self._columns, self._text, strict=True):
            dtype = h5py.string_dtype() if text else "f8"
            self._file.create_dataset(name, shape=(0,), maxshape=(None,), dtype=dtype, chunks=(1024,))

    def record(self, t: float, values: Sequence[Value]) -> None:
        row = [float(t), *values]
        if not self._text:
            self._create(row)
        self._rows.append(row)
        if len(self._rows) >= self.flush_every:
            self._write()

    def _write(self) -> None:
        if not self._rows:
            return
        for j, (name, text) in enumerate(zip(self._columns, self._text, strict=True)):
            column = [row[j] for row in self._rows]
            if text:
                block = np.array(["" if isinstance(v, float) and v != v else str(v) for v in column],
                                 dtype=object)  # a NaN (not set yet) is stored as ""
            else:
                block = np.array([float("nan") if isinstance(v, str) else float(v) for v in column])
            ds = self._file[name]
            n = ds.shape[0]
            ds.resize((n + len(block),))
            ds[n:] = block
        self._rows.clear()
        self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._write()
            self._file.close()
            self._file = None


class MemoryRecorder(Recorder):
    """Keeps the series in memory (library use and tests): ``.time`` and ``.series[name]`` arrays."""

    def __init__(self) -> None:
        self.columns: list[str] = []
        self._t: list[float] = []
        self._rows: list[Sequence[Value]] = []

    def open(self, columns: Sequence[str], types: Sequence[str] | None = None) -> None:
        self.columns = list(columns)
        self._t.clear()
        self._rows.clear()

    def record(self, t: float, values: Sequence[Value]) -> None:
        self._t.append(t)
        self._rows.append(list(values))

    @property
    def time(self) -> np.ndarray:
        """Recorded times in s."""
        return np.asarray(self._t, dtype=float)

    def __getitem__(self, name: str) -> np.ndarray:
        j = self.columns.index(name)
        return np.asarray([row[j] for row in self._rows])


def read_series(path: Path) -> tuple[list[str], np.ndarray]:
    """Read a CSV or HDF5 time series written here: (columns incl. time, 2-D float array).

    String columns are NaN in this table; :func:`read_column` returns their text."""
    path = Path(path)
    if path.suffix in (".h5", ".hdf5"):
        import h5py

        with h5py.File(path, "r") as f:
            columns = [str(c) for c in f.attrs["columns"]]
            numeric = [f[c][:] if f[c].dtype.kind == "f" else np.full(f[c].shape, np.nan) for c in columns]
            return columns, np.column_stack(numeric)
    with path.open(encoding="utf-8") as f:
        columns = next(csv.reader(f))
    data = np.genfromtxt(path, delimiter=",", skip_header=1, dtype=float, ndmin=2)
    return columns, data.reshape(-1, len(columns))


def read_column(path: Path, name: str) -> np.ndarray:
    """One column of a time series: floats, or ``str`` objects for a String variable (HDF5)."""
    path = Path(path)
    if path.suffix in (".h5", ".hdf5"):
        import h5py

        with h5py.File(path, "r") as f:
            if name not in f.attrs["columns"]:
                raise KeyError(f"{path}: no column '{name}' (columns: {', '.join(f.attrs['columns'])})")
            ds = f[name]
            return ds.asstr()[:] if ds.dtype.kind == "O" else ds[:]
    columns, data = read_series(path)
    if name not in columns:
        raise KeyError(f"{path}: no column '{name}' (columns: {', '.join(columns)})")
    return data[:, columns.index(name)]
