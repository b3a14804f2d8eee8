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

    def finish(self) -> None:
        """The run completed."""

    def fail(self, step: int, time: float, reason: str) -> None:
        """The run stopped early at `step`; keep what was recorded."""


class MemoryRecorder(Observer):
    """Keeps everything in a preallocated numpy array."""

    def __init__(self):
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

    def record(self, step, time, row):
        if self.rows == len(self._data):          # more rows than announced: grow
            self._data = np.concatenate([self._data, np.empty_like(self._data[: max(1, self.rows)])])
            self._steps = np.concatenate([self._steps, np.empty_like(self._steps[: max(1, self.rows)])])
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


class CsvRecorder(Observer):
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
        self._file = open(self.temporary_path, "w", encoding="utf-8", newline="")
        self._file.write(",".join(["time", *names]) + "\n")
        self._file.flush()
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
        self._buffer[self._count, 0] = time
        self._buffer[self._count, 1:] = row
        self._count += 1
        if self._count == self.block_rows or wallclock.monotonic() - self._last_flush > self.flush_seconds:
            self._write_buffer()

    def _write_buffer(self):
        if self._object_rows:
            self._file.write("".join(",".join(map(csv_field, r)) + "\n" for r in self._object_rows))
            self._object_rows.clear()
        if self._count:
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

    def finish(self):
        self._close(self.final_path)

    def fail(self, step, time, reason):
        self._close(self.partial_path)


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
