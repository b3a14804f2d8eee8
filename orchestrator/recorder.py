"""Observers: record the values of a run (in memory, CSV), and the progress bar.

The CSV is written to `results.csv.tmp`, flushed every block of rows, and
renamed to `results.csv` only when the run completes; a failed run leaves
`results.partial.csv` (everything recorded before the failure) instead.
"""
from __future__ import annotations

import abc
import json
import os
import sys
import time as wallclock
from pathlib import Path

import numpy as np

from ._clib import csv_formatter
from .errors import OutputError

CSV_NAME = "results.csv"
PARTIAL_CSV_NAME = "results.partial.csv"
SUMMARY_NAME = "summary.json"


class Observer(abc.ABC):
    """Sees every recorded row of a run.

    `object_columns` (set by the execution before `start` when there are any): columns whose values are
    Python objects (str, bytes, exact 64-bit ints) in a row of dtype object; otherwise rows are float arrays.
    """

    object_columns: frozenset = frozenset()

    def start(self, names: list[str], expected_rows: int) -> None:
        """Before the first row: the column names (without time) and how many rows will come."""

    @abc.abstractmethod
    def record(self, step: int, time: float, row: np.ndarray) -> None:
        """A row of values at communication point `step` (the row buffer is reused: copy it)."""

    def record_block(self, steps: np.ndarray, times: np.ndarray, rows: np.ndarray) -> None:
        """Several rows at once (the native stepping path); the default records them one by one."""
        for step, time, row in zip(steps, times, rows):
            self.record(int(step), float(time), row)

    def finish(self) -> None:
        """The run completed."""

    def fail(self, step: int, time: float, reason: str) -> None:
        """The run stopped early at `step`; keep what was recorded."""

    # checkpoints (orchestrator/checkpoint.py): an observer that can be resumed says so (None) and gives its state
    def checkpoint_support(self) -> str | None:
        """None if the observer can be checkpointed, else why not."""
        return f"the observer {type(self).__name__} cannot be checkpointed"

    def checkpoint_state(self) -> dict:
        """Its state after the rows recorded so far (a file observer flushes and fsyncs first)."""
        raise NotImplementedError

    def resume(self, names: list[str], expected_rows: int, state: dict) -> None:
        """Instead of `start` when a run resumes: back to `state`."""
        raise NotImplementedError


class MemoryRecorder(Observer):
    """Keeps the rows in a numpy array grown by doubling. With `max_rows`, a long run is kept decimated:
    when the array holds max_rows rows, every second one is dropped and from then on only every
    `stride`-th row is kept (the last row of the run always), so memory stays bounded whatever the
    stop time; `decimated` says so (plots use this copy; exact metrics come from execution.StreamingMetrics)."""

    def __init__(self, max_rows: int | None = None):
        self.max_rows = max_rows
        self.stride = 1
        self._seen = 0
        self._last = None
        self.names: list[str] = []
        self._objects: dict[int, list] = {}
        self._data = np.empty((0, 1))
        self._steps = np.empty(0, dtype=np.int64)
        self.rows = 0

    INITIAL_ROWS = 1 << 16      # grown by doubling: nothing of the size of the whole run allocated up front

    def start(self, names, expected_rows):
        self.names = list(names)
        rows = max(1, min(expected_rows, self.INITIAL_ROWS))
        self._data = np.empty((rows, len(names) + 1))
        self._steps = np.empty(rows, dtype=np.int64)
        self.rows = 0
        self._objects = {column: [] for column in self.object_columns}
        self._numeric = np.array([c for c in range(len(names)) if c not in self.object_columns], dtype=np.int64)

    @property
    def decimated(self) -> bool:
        return self.stride > 1

    def checkpoint_support(self):
        return None

    def checkpoint_state(self):
        last = None if self._last is None else [self._last[0], self._last[1], np.asarray(self._last[2], dtype=float)
                                                if not self._objects else list(self._last[2])]
        return {"rows": self.rows, "data": self._data[: self.rows].copy(), "steps": self._steps[: self.rows].copy(),
                "stride": self.stride, "seen": self._seen, "last": last,
                "objects": {str(c): list(v) for c, v in self._objects.items()}}

    def resume(self, names, expected_rows, state):
        self.start(names, expected_rows)
        rows = int(state["rows"])
        while len(self._data) < rows:
            self._grow_to(rows)
        self._data[:rows] = state["data"]
        self._steps[:rows] = state["steps"]
        self.rows, self.stride, self._seen = rows, int(state["stride"]), int(state["seen"])
        last = state["last"]
        self._last = None if last is None else (int(last[0]), float(last[1]),
                                                np.array(last[2], dtype=object if self._objects else float))
        self._objects = {int(c): list(v) for c, v in state["objects"].items()}

    def _grow_to(self, rows: int) -> None:
        self._data = np.empty((max(rows, 1), self._data.shape[1]))
        self._steps = np.empty(max(rows, 1), dtype=np.int64)

    def record_block(self, steps, times, rows):
        if self._objects:
            return super().record_block(steps, times, rows)
        count = len(steps)
        if self.max_rows is not None:
            keep = np.nonzero((self._seen + np.arange(count)) % self.stride == 0)[0]
            if self.rows + len(keep) > self.max_rows:      # a halving inside this block: row by row
                return super().record_block(steps, times, rows)
            self._seen += count
            self._last = None if keep.size and keep[-1] == count - 1 else \
                (int(steps[-1]), float(times[-1]), np.array(rows[-1], copy=True))
            steps, times, rows, count = steps[keep], times[keep], rows[keep], len(keep)
        while self.rows + count > len(self._data):
            self._grow()
        self._data[self.rows: self.rows + count, 0] = times
        self._data[self.rows: self.rows + count, 1:] = rows
        self._steps[self.rows: self.rows + count] = steps
        self.rows += count

    def _grow(self):
        self._data = np.concatenate([self._data, np.empty_like(self._data[: max(1, self.rows)])])
        self._steps = np.concatenate([self._steps, np.empty_like(self._steps[: max(1, self.rows)])])

    def record(self, step, time, row):
        if self.max_rows is not None:
            index, self._seen = self._seen, self._seen + 1
            if index % self.stride:
                self._last = (step, time, np.array(row, copy=True))   # kept only if it is the run's last
                return
            self._last = None
            if self.rows >= self.max_rows:        # full: keep every second row, double the stride
                self._data[: self.rows // 2 + self.rows % 2] = self._data[: self.rows: 2]
                self._steps[: self.rows // 2 + self.rows % 2] = self._steps[: self.rows: 2]
                self.rows = self.rows // 2 + self.rows % 2
                self.stride *= 2
                if index % self.stride:
                    self._last = (step, time, np.array(row, copy=True))
                    return
        self._append(step, time, row)

    def _flush_last(self):
        if self._last is not None:
            step, time, row = self._last
            self._last = None
            self._append(step, time, row)

    def finish(self):
        self._flush_last()

    def fail(self, step, time, reason):
        self._flush_last()

    def _append(self, step, time, row):
        if self.rows == len(self._data):          # more rows than announced: grow
            self._grow()
        self._data[self.rows, 0] = time
        if self._objects:
            self._data[self.rows, 1 + self._numeric] = row[self._numeric]
            for column, values in self._objects.items():
                value = row[column]
                values.append(value)
                self._data[self.rows, 1 + column] = value if isinstance(value, (int, float)) else np.nan
        else:
            self._data[self.rows, 1:] = row
        self._steps[self.rows] = step
        self.rows += 1

    @property
    def time(self) -> np.ndarray:
        return self._data[: self.rows, 0]

    @property
    def steps(self) -> np.ndarray:
        return self._steps[: self.rows]

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        try:
            column = self.names.index(name)
        except ValueError:
            raise KeyError(f"'{name}' was not recorded") from None
        if column in self._objects:              # exact values: ints, str, bytes
            return np.array(self._objects[column][: self.rows], dtype=object if
                            any(isinstance(v, bytes) for v in self._objects[column][:1]) else None)
        return self._data[: self.rows, 1 + column]

    def __contains__(self, name: str) -> bool:
        return name == "time" or name in self.names

    def as_dict(self) -> dict[str, np.ndarray]:
        return {"time": self.time, **{n: self[n] for n in self.names}}


class _ResultFile(Observer):
    """A results file written to a temporary name: `final_path` when the run completes, `partial_path` if not."""

    final_path: Path
    partial_path: Path

    def _close(self, target: Path) -> None:
        raise NotImplementedError

    def finish(self):
        self._close(self.final_path)

    def fail(self, step, time, reason):
        self._close(self.partial_path)

    # block buffering shared by the file formats: rows go into `_buffer` (block_rows x columns),
    # `_write_buffer()` writes and empties it whenever `_buffer_due()` says so
    def _buffer_due(self) -> bool:
        return self._count == self.block_rows

    def _buffer_row(self, time, row):
        self._buffer[self._count, 0] = time
        self._buffer[self._count, 1:] = row
        self._count += 1
        if self._buffer_due():
            self._write_buffer()

    def _buffer_block(self, times, rows):
        done, count = 0, len(times)
        while done < count:
            take = min(count - done, self.block_rows - self._count)
            self._buffer[self._count: self._count + take, 0] = times[done: done + take]
            self._buffer[self._count: self._count + take, 1:] = rows[done: done + take]
            self._count += take
            done += take
            if self._buffer_due():
                self._write_buffer()

    def _write_buffer(self) -> None:
        raise NotImplementedError


class CsvRecorder(_ResultFile):
    """results.csv: `time`, then one column per recorded variable; written incrementally."""

    def __init__(self, directory: Path, block_rows: int = 2000, flush_seconds: float = 1.0):
        self.directory = Path(directory)
        self.final_path = self.directory / CSV_NAME
        self.temporary_path = self.directory / (CSV_NAME + ".tmp")
        self.partial_path = self.directory / PARTIAL_CSV_NAME
        self.block_rows, self.flush_seconds = block_rows, flush_seconds
        self._file = None
        self.path: Path | None = None     # where the data ended up

    def start(self, names, expected_rows):
        self.directory.mkdir(parents=True, exist_ok=True)
        for stale in (self.final_path, self.partial_path):
            stale.unlink(missing_ok=True)
        self._format = csv_formatter()       # native %.17g formatting (None: numpy.savetxt)
        self._file = open(self.temporary_path, "wb")
        self._file.write((",".join(["time", *names]) + "\n").encode("utf-8"))
        self._file.flush()
        self._buffer = np.empty((self.block_rows, len(names) + 1))
        self._object_rows = [] if self.object_columns else None
        self._count = 0
        self._last_flush = wallclock.monotonic()

    def checkpoint_support(self):
        return None

    def checkpoint_state(self):
        """The rows so far written, flushed and fsynced: the file's length."""
        self._write_buffer()
        os.fsync(self._file.fileno())
        return {"bytes": self._file.tell()}

    def resume(self, names, expected_rows, state):
        """Continue results.csv.tmp cut back to the checkpoint's length (rows after it are written again)."""
        self.directory.mkdir(parents=True, exist_ok=True)
        self._format = csv_formatter()
        try:
            self._file = open(self.temporary_path, "r+b")
        except OSError as e:
            raise OutputError(f"{self.temporary_path}: cannot resume the recording ({e.strerror or e})") from None
        length = int(state["bytes"])
        if self._file.seek(0, os.SEEK_END) < length:
            self._file.close()
            raise OutputError(f"{self.temporary_path}: shorter than the checkpoint's {length} bytes")
        self._file.truncate(length)
        self._file.seek(length)
        self._buffer = np.empty((self.block_rows, len(names) + 1))
        self._object_rows = [] if self.object_columns else None
        self._count = 0
        self._last_flush = wallclock.monotonic()

    def record(self, step, time, row):
        if self._object_rows is not None:      # strings, binaries, 64-bit integers: formatted one by one
            self._object_rows.append([time, *row])
            if len(self._object_rows) == self.block_rows or \
                    wallclock.monotonic() - self._last_flush > self.flush_seconds:
                self._write_buffer()
            return
        self._buffer_row(time, row)

    def record_block(self, steps, times, rows):
        if self._object_rows is not None:
            return super().record_block(steps, times, rows)
        self._buffer_block(times, rows)

    def _buffer_due(self):
        return self._count == self.block_rows or wallclock.monotonic() - self._last_flush > self.flush_seconds

    def _write_buffer(self):
        if self._object_rows:
            text = "".join(",".join(map(csv_field, r)) + "\n" for r in self._object_rows)
            self._file.write(text.encode("utf-8"))
            self._object_rows.clear()
        if self._count:
            if self._format is not None:
                self._file.write(self._format(self._buffer[: self._count]))
            else:
                np.savetxt(self._file, self._buffer[: self._count], delimiter=",", fmt="%.17g")
            self._count = 0
        self._file.flush()
        self._last_flush = wallclock.monotonic()

    def _close(self, target: Path):
        if self._file is None:
            return
        self._write_buffer()
        os.fsync(self._file.fileno())
        self._file.close()
        self._file = None
        os.replace(self.temporary_path, target)
        self.path = target


BINARY_FORMATS = {"parquet": "parquet", "hdf5": "h5", "mat": "mat"}     # --format name -> file suffix


class BinaryRecorder(_ResultFile):
    """results.parquet (pyarrow), results.h5 (h5py: dataset "results", attribute "columns") or results.mat
    (scipy.io: "columns" and "data"): the columns of results.csv, streamed block by block; results.partial.<suffix>
    when the run fails. Each library is imported when its format is asked for (optional packages, slow to import).

    Staged (MAT always; parquet and HDF5 in a checkpointed run): the rows go to a raw side file
    results.<suffix>.raw (float64, row after row), which a checkpoint flushes and fsyncs and a resumed run cuts back
    to the checkpoint's row; the format's file is written from it at the end, block by block as the streaming
    writer writes it, so it is the same file (parquet, HDF5: the same bytes; MAT: the same but for the creation
    date scipy.io writes into its header)."""

    def __init__(self, directory: Path, format_name: str, block_rows: int = 4096, staged: bool = False):
        if format_name not in BINARY_FORMATS:
            raise ValueError(f"unknown format {format_name!r}")
        self.format_name, self.block_rows = format_name, block_rows
        self.staged = staged or format_name == "mat"
        suffix = BINARY_FORMATS[format_name]
        self.directory = Path(directory)
        self.final_path = self.directory / f"results.{suffix}"
        self.partial_path = self.directory / f"results.partial.{suffix}"
        self.temporary_path = self.directory / f"results.{suffix}.tmp"
        self.raw_path = self.directory / f"results.{suffix}.raw"
        self.path: Path | None = None
        self._writer = None

    def _prepare(self, names):
        if self.object_columns:
            raise OutputError(f"--format {self.format_name}: the run records strings, binaries or 64-bit integers; "
                              f"only results.csv holds those")
        self.columns = ["time", *names]
        self._buffer = np.empty((self.block_rows, len(self.columns)))
        self._count, self.rows = 0, 0

    def start(self, names, expected_rows):
        self._prepare(names)
        if self.staged:
            self._writer = open(self.raw_path, "wb")
        else:
            self._open_format()

    def _open_format(self):
        if self.format_name == "parquet":
            import pyarrow as pa
            import pyarrow.parquet as pq
            self._schema = pa.schema([(c, pa.float64()) for c in self.columns])
            self._writer = pq.ParquetWriter(self.temporary_path, self._schema)
        elif self.format_name == "hdf5":
            import h5py
            self._writer = h5py.File(self.temporary_path, "w")
            self._dataset = self._writer.create_dataset("results", shape=(0, len(self.columns)),
                                                        maxshape=(None, len(self.columns)), dtype="f8",
                                                        chunks=(self.block_rows, len(self.columns)))
            self._dataset.attrs["columns"] = self.columns
            self._written = 0

    def record(self, step, time, row):
        self._buffer_row(time, row)

    def record_block(self, steps, times, rows):
        self._buffer_block(times, rows)

    def checkpoint_support(self):
        return None if self.staged else \
            f"results.{BINARY_FORMATS[self.format_name]} is streamed, not staged (BinaryRecorder(staged=True))"

    def checkpoint_state(self):
        """The rows so far in the raw side file, flushed and fsynced."""
        self._write_buffer()
        self._writer.flush()
        os.fsync(self._writer.fileno())
        return {"rows": self.rows, "columns": len(self.columns)}

    def resume(self, names, expected_rows, state):
        """Continue the raw side file cut back to the checkpoint's row (rows after it are written again)."""
        self._prepare(names)
        rows, width = int(state["rows"]), int(state["columns"])
        if width != len(self.columns):
            raise OutputError(f"{self.raw_path}: the checkpoint has {width} columns, the run {len(self.columns)}")
        try:
            self._writer = open(self.raw_path, "r+b")
        except OSError as e:
            raise OutputError(f"{self.raw_path}: cannot resume the recording ({e.strerror or e})") from None
        length = rows * width * 8
        if self._writer.seek(0, os.SEEK_END) < length:
            self._writer.close()
            self._writer = None
            raise OutputError(f"{self.raw_path}: shorter than the checkpoint's {rows} rows")
        self._writer.truncate(length)
        self._writer.seek(length)
        self.rows = rows

    def _write_buffer(self):
        block = self._buffer[: self._count]
        if not len(block):
            return
        if self.staged:
            self._writer.write(np.ascontiguousarray(block).tobytes())
        else:
            self._write_block(block)
        self.rows += len(block)
        self._count = 0

    def _write_block(self, block):
        """One block into the parquet file (a row group) or the HDF5 dataset."""
        if self.format_name == "parquet":
            import pyarrow as pa
            self._writer.write_table(pa.Table.from_arrays([pa.array(block[:, i]) for i in range(block.shape[1])],
                                                          schema=self._schema))
        else:
            self._dataset.resize(self._written + len(block), axis=0)
            self._dataset[self._written:] = block
            self._written += len(block)

    def _close(self, target: Path):
        if self._writer is None:
            return
        self._write_buffer()
        self._writer.close()
        self._writer = None
        if self.staged:
            self._write_from_raw()
        os.replace(self.temporary_path, target)
        self.path = target

    def _write_from_raw(self):
        """The format's file from the raw side file: MAT at once, parquet / HDF5 in the streaming writer's
        blocks (the same row groups and chunks as a streamed run)."""
        width = len(self.columns)
        data = np.memmap(self.raw_path, dtype=np.float64, mode="r", shape=(self.rows, width)) \
            if self.rows else np.empty((0, width))
        try:
            if self.format_name == "mat":
                import scipy.io
                scipy.io.savemat(self.temporary_path, {"columns": np.array(self.columns, dtype=object), "data": data},
                                 do_compression=False)
            else:
                self._open_format()
                try:
                    for first in range(0, self.rows, self.block_rows):
                        self._write_block(np.array(data[first: first + self.block_rows]))
                finally:
                    self._writer.close()
                    self._writer = None
        finally:
            del data
        self.raw_path.unlink()


def csv_field(value) -> str:
    """One CSV field: numbers as numbers (%.17g, exact integers), booleans 0/1, strings quoted, bytes 0x-hex."""
    if isinstance(value, (bool, np.bool_)):
        return "1" if value else "0"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, str):
        return '"' + value.replace('"', '""') + '"'
    if isinstance(value, bytes):
        return "0x" + value.hex()
    return "%.17g" % value


def write_json_atomically(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(path.name + ".tmp")
    temporary.write_text(json.dumps(data, indent=2, default=_json_default) + "\n", encoding="utf-8")
    os.replace(temporary, path)


def _json_default(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot write {type(value).__name__} to JSON")


class ProgressBar:
    """A one-line progress bar on stderr, shown only on a terminal and for runs over a second."""

    def __init__(self, stream=None, width: int = 30, delay: float = 1.0, enabled: bool | None = None):
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.width, self.delay = width, delay
        self._start = wallclock.monotonic()
        self._shown = False

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        elapsed = wallclock.monotonic() - self._start
        if elapsed < self.delay and done < total:
            return
        if not self._shown and done >= total:
            return                                    # finished within the delay: stay silent
        fraction = done / total if total else 1.0
        filled = int(self.width * fraction)
        eta = elapsed * (1 - fraction) / fraction if fraction > 0 else 0.0
        self.stream.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] {100 * fraction:5.1f}%"
                          f"  {elapsed:6.1f} s  eta {eta:5.1f} s")
        self._shown = True
        if done >= total:
            self.stream.write("\n")
            self._shown = False
        self.stream.flush()

    def close(self) -> None:
        if self._shown:
            self.stream.write("\n")
            self.stream.flush()
            self._shown = False
