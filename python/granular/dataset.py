"""The Parquet dataset a run writes: snapshots and observable series in one folder.

Layout::

    DIR/dataset.json                         format marker
    DIR/snapshots/snapshot-00000.parquet     one snapshot per file, numbered in order
    DIR/series/NAME/part-00000.parquet       rows of the series NAME, in order

Each snapshot file is the :meth:`granular.Snapshot.to_arrow` table (time, phase, plate and
the scene as JSON in its schema metadata), so it reads back bit for bit. Every file is
written whole or not at all (a temporary file renamed into place), so a run stopped at any
point leaves a dataset that reads. Units: those of the snapshots and of the series' own
columns (σ = m = g = 1).

    >>> with DatasetWriter("out") as data:
    ...     data.add_snapshot(sim.snapshot())
    ...     data.add_series("energy", {"time": sim.time, "kinetic": sum(sim.kinetic_energy())})
    >>> dataset = read_dataset("out")
    >>> dataset.snapshots[-1], dataset.series["energy"]
"""

from __future__ import annotations

import errno
import json
import re
from collections.abc import Iterator, Mapping, Sequence
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from ._files import atomic_file, make_directory
from .snapshot import Snapshot

__all__ = ["DatasetWriter", "Dataset", "read_dataset"]

_FORMAT = "granular.dataset/1"
_MARKER = "dataset.json"
_SNAPSHOT = re.compile(r"snapshot-(\d+)\.parquet")
_PART = re.compile(r"part-(\d+)\.parquet")
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


def _numbered(directory: Path, pattern: re.Pattern) -> list[Path]:
    """Files of ``directory`` whose names match ``pattern``, by their number."""
    if not directory.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in directory.iterdir() if (m := pattern.fullmatch(p.name))]
    return [p for _, p in sorted(found)]


def _write_parquet(path: Path, table) -> None:
    import pyarrow.parquet as pq

    with atomic_file(path, binary=True) as handle:
        pq.write_table(table, handle)


def _as_table(name: str, data: Any):
    """``data`` (a pyarrow.Table, or a dict of equal-length 1-d arrays or scalars) as a table."""
    import pyarrow as pa

    if isinstance(data, pa.Table):
        return data
    if not isinstance(data, Mapping) or not data:
        raise TypeError(f"invalid series {name!r}: give a pyarrow.Table or a dict of column arrays, "
                        f"not {type(data).__name__}")
    columns = {}
    for column, values in data.items():
        array = np.atleast_1d(np.asarray(values))
        if array.ndim != 1:
            raise ValueError(f"invalid series {name!r}: column {column!r} has shape {array.shape}, "
                             "must be a scalar or a 1-d array")
        columns[str(column)] = array
    lengths = {c: len(a) for c, a in columns.items()}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"invalid series {name!r}: columns of different lengths {lengths}")
    return pa.table(columns)


class DatasetWriter:
    """Writes a run's dataset into ``directory`` (created if needed).

    :meth:`add_snapshot` writes one Parquet file per snapshot at once; :meth:`add_series`
    collects rows of a named series and writes them as parts of ``rows_per_part`` rows (and
    the rest at :meth:`flush` or :meth:`close`). Use it as a context manager to close it.

    A folder that already holds a dataset is refused (FileExistsError) unless
    ``append=True``, which numbers new snapshots and parts after those already there.
    """

    def __init__(self, directory: str | PathLike, *, append: bool = False, rows_per_part: int = 10_000):
        if isinstance(rows_per_part, bool) or not isinstance(rows_per_part, int) or rows_per_part < 1:
            raise ValueError(f"invalid rows_per_part = {rows_per_part!r}: must be an integer >= 1")
        self.directory = Path(directory)
        marker = self.directory / _MARKER
        if marker.exists() and not append:
            raise FileExistsError(errno.EEXIST, "already holds a granular dataset (pass append=True to add to it)",
                                  str(self.directory))
        make_directory(self.directory / "snapshots")
        make_directory(self.directory / "series")
        if not marker.exists():
            with atomic_file(marker) as handle:
                json.dump({"format": _FORMAT}, handle)
                handle.write("\n")
        existing = _numbered(self.directory / "snapshots", _SNAPSHOT)
        self._next_snapshot = int(_SNAPSHOT.fullmatch(existing[-1].name).group(1)) + 1 if existing else 0
        self._rows_per_part = rows_per_part
        self._pending: dict[str, list] = {}
        self._schemas: dict[str, Any] = {}
        self._next_part: dict[str, int] = {}
        self._closed = False

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"the dataset writer of {self.directory} is closed")

    def add_snapshot(self, snapshot: Snapshot) -> Path:
        """Writes ``snapshot`` as ``snapshots/snapshot-NNNNN.parquet`` (the next number) and
        returns the path."""
        self._check_open()
        if not isinstance(snapshot, Snapshot):
            raise TypeError(f"add_snapshot() takes a granular.Snapshot, not {type(snapshot).__name__}")
        path = self.directory / "snapshots" / f"snapshot-{self._next_snapshot:05d}.parquet"
        _write_parquet(path, snapshot.to_arrow())
        self._next_snapshot += 1
        return path

    def add_series(self, name: str, data: Any) -> None:
        """Adds rows to the series ``name`` (letters, digits, '_', '.', '-'): a pyarrow.Table,
        or a dict of column name → scalar (one row) or 1-d array (one row per element). Every
        call must give the same columns with the same types."""
        self._check_open()
        if not isinstance(name, str) or not _NAME.fullmatch(name):
            raise ValueError(f"invalid series name = {name!r}: use letters, digits, '_', '.' and '-', "
                             "starting with a letter or digit")
        table = _as_table(name, data)
        if name not in self._schemas:
            parts = _numbered(self.directory / "series" / name, _PART)
            self._next_part[name] = int(_PART.fullmatch(parts[-1].name).group(1)) + 1 if parts else 0
            if parts:
                import pyarrow.parquet as pq

                self._schemas[name] = pq.read_schema(parts[-1])
            else:
                self._schemas[name] = table.schema
        self._check_schema(name, self._schemas[name], table)
        pending = self._pending.setdefault(name, [])
        pending.append(table)
        if sum(t.num_rows for t in pending) >= self._rows_per_part:
            self._flush_series(name)

    @staticmethod
    def _check_schema(name: str, expected, table) -> None:
        if not table.schema.equals(expected, check_metadata=False):
            raise ValueError(f"invalid series {name!r}: columns {table.schema.names} of types "
                             f"{[str(t) for t in table.schema.types]} differ from its earlier rows' "
                             f"{expected.names} of types {[str(t) for t in expected.types]}")

    def _flush_series(self, name: str) -> None:
        import pyarrow as pa

        pending = self._pending.get(name)
        if not pending:
            return
        directory = make_directory(self.directory / "series" / name)
        part = self._next_part[name]
        _write_parquet(directory / f"part-{part:05d}.parquet", pa.concat_tables(pending))
        self._next_part[name] = part + 1
        self._pending[name] = []

    def flush(self) -> None:
        """Writes every series' collected rows as a new part now."""
        self._check_open()
        for name in list(self._pending):
            self._flush_series(name)

    def close(self) -> None:
        """Writes what is left and closes the writer (closing twice does nothing)."""
        if not self._closed:
            self.flush()
            self._closed = True

    def __enter__(self) -> "DatasetWriter":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else f"{self._next_snapshot} snapshots"
        return f"DatasetWriter({str(self.directory)!r}, {state})"


class _Snapshots(Sequence):
    """The snapshots of a dataset, read from disk only when indexed or iterated."""

    def __init__(self, paths: list[Path]):
        self._paths = paths

    def __len__(self) -> int:
        return len(self._paths)

    def __getitem__(self, index):
        if isinstance(index, slice):
            return _Snapshots(self._paths[index])
        return Snapshot.read_parquet(self._paths[index])

    def __iter__(self) -> Iterator[Snapshot]:
        for path in self._paths:
            yield Snapshot.read_parquet(path)

    @property
    def paths(self) -> list[Path]:
        """The snapshot files, in order."""
        return list(self._paths)

    @property
    def times(self) -> np.ndarray:
        """The snapshot times in √(σ/g), read from the files' metadata only."""
        import pyarrow.parquet as pq

        return np.array([float(pq.read_schema(p).metadata[b"time"]) for p in self._paths])

    def __repr__(self) -> str:
        return f"<{len(self)} snapshots>"


class _Series(Mapping):
    """The series of a dataset by name, each read as a pyarrow.Table when asked for."""

    def __init__(self, directory: Path):
        self._directory = directory
        folders = directory.iterdir() if directory.is_dir() else ()
        self._names = sorted(p.name for p in folders if p.is_dir() and _numbered(p, _PART))

    def __getitem__(self, name: str):
        import pyarrow.dataset as ds

        if name not in self._names:
            raise KeyError(f"no series {name!r} in {self._directory.parent} (it has {self._names})")
        parts = _numbered(self._directory / name, _PART)
        return ds.dataset([str(p) for p in parts], format="parquet").to_table()

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)

    def __repr__(self) -> str:
        return f"<series {self._names}>"


class Dataset:
    """A dataset read by :func:`read_dataset`.

    Attributes
    ----------
    directory : the dataset's folder.
    snapshots : a sequence of :class:`granular.Snapshot`, in the order written, each read
        from its file when indexed or iterated (``snapshots.times`` reads only the times).
    series : a mapping of series name → ``pyarrow.Table`` (its rows in the order written),
        each read through ``pyarrow.dataset`` when asked for.
    """

    def __init__(self, directory: Path):
        self.directory = directory
        self.snapshots = _Snapshots(_numbered(directory / "snapshots", _SNAPSHOT))
        self.series = _Series(directory / "series")

    def __repr__(self) -> str:
        return f"Dataset({str(self.directory)!r}, {len(self.snapshots)} snapshots, series={list(self.series)})"


def read_dataset(directory: str | PathLike) -> Dataset:
    """Opens the dataset in ``directory`` (written by :class:`DatasetWriter`); raises
    FileNotFoundError when the folder holds none."""
    directory = Path(directory)
    marker = directory / _MARKER
    try:
        meta = json.loads(marker.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FileNotFoundError(errno.ENOENT, f"no granular dataset (no {_MARKER})", str(directory)) from None
    except (ValueError, OSError) as error:
        raise ValueError(f"{marker}: unreadable dataset marker ({error})") from None
    found = meta.get("format") if isinstance(meta, dict) else meta
    if found != _FORMAT:
        raise ValueError(f"{marker}: format {found!r}, expected {_FORMAT!r}")
    return Dataset(directory)
