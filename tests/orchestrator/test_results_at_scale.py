"""Results at scale: native CSV formatting (exactly numpy's "%.17g"), a bounded in-memory copy (decimated
for long runs) with exact streamed metrics."""
from __future__ import annotations

import io

import numpy as np
import pytest

from orchestrator import execution
from orchestrator.execution import run_scenario
from orchestrator._clib import csv_formatter
from orchestrator.recorder import MemoryRecorder


def test_native_csv_formatting_is_numpys_savetxt_byte_for_byte():
    format_rows = csv_formatter()
    if format_rows is None:
        pytest.fail("build/native/libstepper.so is missing: run `make native`")
    rng = np.random.default_rng(7)
    every_bit_pattern = rng.integers(0, 2**64, size=60000, dtype=np.uint64).view(np.float64)
    typical = np.concatenate([rng.standard_normal(60000), rng.uniform(-40, 40, 60000),
                              np.round(rng.uniform(-1e4, 1e4, 30000), 4), 1e-3 * np.arange(30000)])
    special = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 1e16, 1e17, 9.999999999999999e16, 1e-5, 1e-4,
                        0.1, 1 / 3, 5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, 0.5, 2.5, -1.0])
    for values in (every_bit_pattern, typical, special):
        rows = values[: len(values) // 6 * 6].reshape(-1, 6) if len(values) >= 6 else values.reshape(1, -1)
        expected = io.BytesIO()
        np.savetxt(expected, rows, delimiter=",", fmt="%.17g")
        assert format_rows(rows) == expected.getvalue()
    rows = special.reshape(1, -1)
    expected = io.BytesIO()
    np.savetxt(expected, rows, delimiter=",", fmt="%.17g")
    assert format_rows(rows) == expected.getvalue()


def test_a_long_record_is_kept_decimated_and_bounded():
    memory = MemoryRecorder(max_rows=100)
    memory.start(["x"], 1001)
    full = np.sin(0.01 * np.arange(1001))
    for n in range(0, 1001, 50):                 # blocks (native path) and single rows (Python path) mixed
        block = np.arange(n, min(n + 50, 1001))
        if n % 100:
            memory.record_block(block, 0.5 * block, full[block, None])
        else:
            for i in block:
                memory.record(int(i), 0.5 * i, full[i: i + 1])
    memory.finish()
    assert memory.decimated and memory.rows <= 101 and memory.stride == 16
    kept = memory.steps
    assert list(kept[:-1]) == list(range(0, 1001, 16)) and kept[-1] == 1000      # every 16th, and the last
    np.testing.assert_array_equal(memory["x"], full[kept])
    np.testing.assert_array_equal(memory.time, 0.5 * kept)


def test_decimated_run_has_the_exact_metrics(flex1, tmp_path, monkeypatch):
    flex1.stop_time = 4.0
    _, full, summary = run_scenario(flex1, tmp_path / "full")
    monkeypatch.setattr(execution, "MEMORY_ROWS", 300)
    flex1.write_plots = True
    _, small, decimated = run_scenario(flex1, tmp_path / "small")
    assert not full.decimated and small.decimated and small.rows <= 301
    exact, streamed = summary["metrics"]["joints"][0], decimated["metrics"]["joints"][0]
    for key in ("max_abs_error", "max_abs_error_last_half", "max_abs_torque"):
        assert streamed[key] == exact[key], key
    assert streamed["rms_error_last_half"] == pytest.approx(exact["rms_error_last_half"], rel=1e-12)
    assert decimated["metrics"]["last_half_from"] == summary["metrics"]["last_half_from"]
    assert (tmp_path / "small" / "positions.png").is_file()


def test_binary_formats_read_back_to_the_csv_numbers(tmp_path):
    import subprocess
    import sys

    import h5py
    import pyarrow.parquet as pq
    import scipy.io
    from conftest import ROOT
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(ROOT / "scenarios" / "flex1.toml"),
                           "--stop-time", "2", "--output", str(out), "--no-plots", "--format", "parquet",
                           "--format", "hdf5", "--format", "mat"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    csv = np.loadtxt(out / "results.csv", delimiter=",", skiprows=1)
    assert header[0] == "time" and len(header) == 19 and csv.shape == (2001, 19)
    table = pq.read_table(out / "results.parquet")
    assert table.column_names == header
    np.testing.assert_array_equal(np.column_stack([table[c].to_numpy() for c in header]), csv)
    with h5py.File(out / "results.h5") as f:
        assert list(f["results"].attrs["columns"]) == header
        np.testing.assert_array_equal(f["results"][()], csv)
    mat = scipy.io.loadmat(out / "results.mat")
    assert [str(np.ravel(c)[0]) for c in np.ravel(mat["columns"])] == header     # a cell array of strings
    np.testing.assert_array_equal(mat["data"], csv)
    import json
    summary = json.loads((out / "summary.json").read_text())
    assert summary["results_files"] == ["results.parquet", "results.h5", "results.mat"]


def test_an_unknown_format_is_one_line(tmp_path):
    import subprocess
    import sys
    from conftest import ROOT
    done = subprocess.run([sys.executable, "-m", "orchestrator", "validate", str(ROOT / "scenarios" / "flex1.toml"),
                           "--set", 'recording.formats=["xlsx"]'], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr == ("orchestrator: error: --set recording.formats=[\"xlsx\"]: "
                                                    "recording.formats: unknown format 'xlsx' (formats: parquet, "
                                                    "hdf5, mat)\n")


def test_nothing_of_the_size_of_the_run_is_allocated_up_front():
    """stop_time = 1e5 at 0.5 ms recorded every 1 ms announces 1e8 rows: the recorder starts small."""
    memory = MemoryRecorder(max_rows=execution.MEMORY_ROWS)
    memory.start([f"x{i}" for i in range(18)], 100_000_001)
    assert memory._data.nbytes <= MemoryRecorder.INITIAL_ROWS * 19 * 8

