"""Observers of a run: CSV, HDF5 and in-memory time series, flushed as they go.

A recorder gets the column names once, then one row per recorded step. CSV rows are
flushed at once, HDF5 rows at least every ``flush_every`` rows; ``close`` writes the rest,
and the master calls it also after a failure, so the steps before it are kept.

An array variable (FMI 3.0, ``shapes`` given to ``open``) is one value per row, a flat list:
HDF5 keeps it as one 2-D dataset (time x size) under its name, CSV as the columns
``name[0]``, ``name[1]``, ... (row-major).
"""

from __future__ import annotations

import csv
import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from cosim.participant import Value


class Recorder(ABC):
    """Receives the time series of a run."""

    @abstractmethod
    def open(self, columns: Sequence[str], types: Sequence[str] | None = None,
             shapes: Sequence[tuple[int, ...]] | None = None) -> None:
        """Start a series with these variable names (time comes first, implicitly) and, where
        known, their FMI types (``Real``, ``Integer``, ``Boolean``, ``String``) and shapes
        (``()`` for a scalar, the dimensions of an array)."""

    @abstractmethod
    def record(self, t: float, values: Sequence[Value]) -> None:
        """One row at time ``t`` (s), values in column order."""

    def close(self) -> None:
        """Write what is buffered and release the file."""


def _sizes(columns: Sequence[str], shapes: Sequence[tuple[int, ...]] | None) -> list[int]:
    """Values per column: 0 for a scalar, the array's size for an array."""
    if shapes is None:
        return [0] * len(columns)
    if len(shapes) != len(columns):
        raise ValueError(f"{len(shapes)} shapes for {len(columns)} columns")
    return [math.prod(shape) if shape else 0 for shape in shapes]


def array_columns(name: str, size: int) -> list[str]:
    """The CSV columns of an array variable: ``name[0]``, ``name[1]``, ..."""
    return [f"{name}[{k}]" for k in range(size)]


def _flat(name: str, value: Value, size: int) -> list[Value]:
    """An array's values for one row; NaNs if not set yet; a wrong count is refused by name."""
    if isinstance(value, float) and value != value:
        return [value] * size
    values = list(value) if isinstance(value, list | tuple | np.ndarray) else [value]
    if len(values) != size:
        raise ValueError(f"recorded array '{name}' has {len(values)} values in this row; its shape "
                         f"says {size}")
    return values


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

    def open(self, columns: Sequence[str], types: Sequence[str] | None = None,
             shapes: Sequence[tuple[int, ...]] | None = None) -> None:
        self._columns = list(columns)
        self._sizes = _sizes(columns, shapes)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("w", newline="", encoding="utf-8")
        self._writer = csv.writer(self._file)
        header = ["time"]
        for name, size in zip(columns, self._sizes, strict=True):
            header += array_columns(name, size) if size else [name]
        self._writer.writerow(header)
        self._file.flush()

    def record(self, t: float, values: Sequence[Value]) -> None:
        cells = [repr(float(t))]
        for name, size, value in zip(self._columns, self._sizes, values, strict=True):
            if size:
                cells += map(_cell, _flat(name, value, size))
            elif isinstance(value, list):
                raise ValueError(f"'{name}' is an array but was opened as a scalar column; give "
                                 "open() its shape")
            else:
                cells.append(_cell(value))
        self._writer.writerow(cells)
        self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


class Hdf5Recorder(Recorder):
    """An HDF5 file: dataset `time` (s) and one dataset per variable: float64, or variable-length
    UTF-8 strings for String variables (by ``types``; without them, by the first row's values);
    an array variable is a 2-D float64 dataset (rows x size)."""

    def __init__(self, path: Path, flush_every: int = 100):
        self.path = Path(path)
        self.flush_every = flush_every
        self._file = None
        self._columns: list[str] = []
        self._types: list[str] | None = None
        self._text: list[bool] = []  # per column (time first): a string dataset
        self._sizes: list[int] = []  # per column (time first): 0, or an array's size
        self._rows: list[list[Value]] = []

    def open(self, columns: Sequence[str], types: Sequence[str] | None = None,
             shapes: Sequence[tuple[int, ...]] | None = None) -> None:
        import h5py

        if types is not None and len(types) != len(columns):
            raise ValueError(f"{len(types)} types for {len(columns)} columns")
        self._sizes = [0, *_sizes(columns, shapes)]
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
        for name, text, size in zip(self._columns, self._text, self._sizes, strict=True):
            if size:
                rows = max(1, 65536 // (8 * size))  # chunks of ~64 kB
                self._file.create_dataset(name, shape=(0, size), maxshape=(None, size), dtype="f8",
                                          chunks=(rows, size))
                continue
            dtype = h5py.string_dtype() if text else "f8"
            self._file.create_dataset(name, shape=(0,), maxshape=(None,), dtype=dtype, chunks=(1024,))

    def record(self, t: float, values: Sequence[Value]) -> None:
        row = [float(t), *values]
        for j, size in enumerate(self._sizes):
            if size:  # checked here, so a bad row is refused before it is buffered
                row[j] = _flat(self._columns[j], row[j], size)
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
            if self._sizes[j]:
                block = np.array(column, dtype=float)
            elif text:
                block = np.array(["" if isinstance(v, float) and v != v else str(v) for v in column],
                                 dtype=object)  # a NaN (not set yet) is stored as ""
            else:
                block = np.array([float("nan") if isinstance(v, str) else float(v) for v in column])
            ds = self._file[name]
            n = ds.shape[0]
            ds.resize((n + len(block), *ds.shape[1:]))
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

    def open(self, columns: Sequence[str], types: Sequence[str] | None = None,
             shapes: Sequence[tuple[int, ...]] | None = None) -> None:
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

    String columns are NaN in this table; :func:`read_column` returns their text. An array
    variable is the columns ``name[0]``, ``name[1]``, ... from both formats."""
    path = Path(path)
    if path.suffix in (".h5", ".hdf5"):
        import h5py

        with h5py.File(path, "r") as f:
            columns, numeric = [], []
            for c in (str(c) for c in f.attrs["columns"]):
                ds = f[c]
                columns += array_columns(c, ds.shape[1]) if ds.ndim == 2 else [c]
                numeric.append(ds[:] if ds.dtype.kind == "f" else np.full(ds.shape, np.nan))
            return columns, np.column_stack(numeric)
    with path.open(encoding="utf-8") as f:
        columns = next(csv.reader(f))
    data = np.genfromtxt(path, delimiter=",", skip_header=1, dtype=float, ndmin=2)
    return columns, data.reshape(-1, len(columns))


def read_column(path: Path, name: str) -> np.ndarray:
    """One column of a time series: floats, or ``str`` objects for a String variable (HDF5); an
    array variable (by its name) is a 2-D array, rows x size, from both formats."""
    path = Path(path)
    if path.suffix in (".h5", ".hdf5"):
        import h5py

        with h5py.File(path, "r") as f:
            if name not in f.attrs["columns"]:
                raise KeyError(f"{path}: no column '{name}' (columns: {', '.join(f.attrs['columns'])})")
            ds = f[name]
            return ds.asstr()[:] if ds.dtype.kind == "O" else ds[:]
    columns, data = read_series(path)
    if name not in columns and f"{name}[0]" in columns:
        first = columns.index(f"{name}[0]")
        size = 1
        while first + size < len(columns) and columns[first + size] == f"{name}[{size}]":
            size += 1
        return data[:, first:first + size]
    if name not in columns:
        raise KeyError(f"{path}: no column '{name}' (columns: {', '.join(columns)})")
    return data[:, columns.index(name)]
