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
    def open(self, columns: Sequence[str]) -> None:
        """Start a series with these variable names (time comes first, implicitly)."""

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

    def open(self, columns: Sequence[str]) -> None:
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
    """An HDF5 file: dataset `time` (s) and one float64 dataset per variable (strings become NaN)."""

    def __init__(self, path: Path, flush_every: int = 100):
        self.path = Path(path)
        self.flush_every = flush_every
        self._file = None
        self._columns: list[str] = []
        self._rows: list[list[float]] = []

    def open(self, columns: Sequence[str]) -> None:
        import h5py

        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._columns = ["time", *columns]
        self._file = h5py.File(self.path, "w")
        for name in self._columns:
            self._file.create_dataset(name, shape=(0,), maxshape=(None,), dtype="f8", chunks=(1024,))
        self._file.attrs["columns"] = self._columns

    def record(self, t: float, values: Sequence[Value]) -> None:
        row = [float(t)]
        for v in values:
            row.append(float("nan") if isinstance(v, str) else float(v))
        self._rows.append(row)
        if len(self._rows) >= self.flush_every:
            self._write()

    def _write(self) -> None:
        if not self._rows:
            return
        block = np.asarray(self._rows, dtype=float)
        for j, name in enumerate(self._columns):
            ds = self._file[name]
            n = ds.shape[0]
            ds.resize((n + len(block),))
            ds[n:] = block[:, j]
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

    def open(self, columns: Sequence[str]) -> None:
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
    """Read a CSV or HDF5 time series written here: (columns incl. time, 2-D float array)."""
    path = Path(path)
    if path.suffix in (".h5", ".hdf5"):
        import h5py

        with h5py.File(path, "r") as f:
            columns = [str(c) for c in f.attrs["columns"]]
            return columns, np.column_stack([f[c][:] for c in columns])
    with path.open(encoding="utf-8") as f:
        columns = next(csv.reader(f))
    data = np.genfromtxt(path, delimiter=",", skip_header=1, dtype=float, ndmin=2)
    return columns, data.reshape(-1, len(columns))
