"""Sweeps that resume and survive lost workers (issue 23).

The scenario is flex1 with one more, unconnected instance: the test FMU Crasher (tests/orchestrator/fmus), which
aborts the process it runs in when a step reaches `crash_at` (once, with a marker file; or every time). Facts
compared: the rows of the same runs done one by one in this process without any crash (`run_one`), and the
rows of the killed sweep's own sweep.csv (which runs it had complete).
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from orchestrator.sweep import (FAILED, OK, GridAxis, _fresh_outputs, plan_requests, read_table, reusable_rows, run_one,
                                run_sweep)

ROOT = Path(__file__).resolve().parents[2]
STOP = 0.2
VOLATILE = ("wall_time", "output")          # differ between two sweeps of the same runs


@pytest.fixture(scope="module")
def scenario(tmp_path_factory) -> Path:
    crasher = ROOT / "build" / "test_fmus" / "fmi2" / "Crasher.fmu"
    if not crasher.is_file():
        pytest.fail("build/test_fmus/fmi2/Crasher.fmu is missing: run `make test-fmus`")
    for name in ("Flex1MasterRobot", "Flex1SlavePlant", "Flex1SlaveController"):
        if not (ROOT / "fmus" / "dist" / "fmi2" / f"{name}.fmu").is_file():
            pytest.fail("the flex1 FMUs are missing: run `make fmus`")
    text = (ROOT / "scenarios" / "flex1.toml").read_text().replace('"../fmus/', f'"{(ROOT / "fmus").as_posix()}/')
    text = text.replace("[[connections]]", f'[instances.crasher]\nfmu = "{crasher.as_posix()}"\n\n[[connections]]', 1)
    path = tmp_path_factory.mktemp("scenario") / "flex1_crasher.toml"
    path.write_text(text)
    return path


def alone(scenario: Path, axes, tmp_path: Path, overrides=()) -> list[dict]:
    """The runs of the grid one by one in this process (no worker, no crash)."""
    return [run_one(r) for r in plan_requests(scenario, axes, tmp_path / "alone", tuple(overrides), stop_time=STOP,
                                              write_csv=False)]


def same_rows(rows, expected) -> None:
    assert [{k: v for k, v in r.items() if k not in VOLATILE and k != "error"} for r in rows] == \
        [{k: v for k, v in r.items() if k not in VOLATILE and k != "error"} for r in expected]


def test_a_worker_killed_during_a_run_gives_the_same_rows(scenario, tmp_path):
    marker = tmp_path / "crashed-once"
    axes = [GridAxis("controller.k0", (60.0, 70.0, 80.0))]
    overrides = ("crasher.crash_at=0.1", f'crasher.marker="{marker.as_posix()}"')
    result = run_sweep(scenario, axes, tmp_path / "sweep", overrides=overrides, workers=2, stop_time=STOP,
                       write_csv=False, retries=2)
    assert marker.is_file()                                  # a worker did die in the middle of a run
    assert [r["status"] for r in result.rows] == [OK, OK, OK]
    same_rows(result.rows, alone(scenario, axes, tmp_path, ("crasher.crash_at=0",)))
    same_rows(read_table(result.csv_path), result.rows)


def test_a_run_that_kills_its_worker_every_time_ends_failed(scenario, tmp_path):
    axes = [GridAxis("crasher.crash_at", (0.0, 0.1))]
    result = run_sweep(scenario, axes, tmp_path / "sweep", workers=2, stop_time=STOP, write_csv=False, retries=1)
    good, bad = result.rows
    assert good["status"] == OK
    assert bad["status"] == FAILED and "worker process died every time" in bad["error"] and \
        "KilledWorker" in bad["error"]


def test_a_killed_sweep_resumed_runs_only_the_missing_runs(scenario, tmp_path):
    out = tmp_path / "sweep"
    grid = ["--grid", "controller.k0=55:80:6"]
    common = ["sweep", str(scenario), *grid, "--stop-time", str(STOP), "--workers", "2", "--output", str(out),
              "--no-progress", "--no-run-csv"]
    process = subprocess.Popen([sys.executable, "-m", "orchestrator", *common], cwd=tmp_path,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    table = out / "sweep.csv"
    deadline = time.monotonic() + 120
    while process.poll() is None and time.monotonic() < deadline:      # killed once a run has finished
        if table.is_file() and any(r["status"] != "pending" for r in read_table(table)):
            os.killpg(process.pid, signal.SIGKILL)                      # the sweep and its workers
            break
        time.sleep(0.02)
    process.wait(timeout=30)
    left = read_table(table)
    missing = sum(r["status"] not in (OK, "diverged") for r in left)
    done = subprocess.run([sys.executable, "-m", "orchestrator", *common, "--resume"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f"({6 - missing} complete in the previous sweep, {missing} run now)" in done.stdout
    rows = read_table(table)
    same_rows(rows, alone(scenario, [GridAxis("controller.k0", (55.0, 60.0, 65.0, 70.0, 75.0, 80.0))], tmp_path))
    kept = [r for r in left if r["status"] == OK]
    assert all(rows[r["run"]]["wall_time"] == r["wall_time"] for r in kept)      # not run again
    # a changed grid reuses what matches (55 and 80); 90, now run 0, does not get run-0000, which holds 55's results
    requests = plan_requests(scenario, [GridAxis("controller.k0", (90, 55, 80))], out, stop_time=STOP,
                             write_csv=False)
    reused = reusable_rows(out, requests, [], json.loads((out / "sweep.json").read_text()))
    assert sorted(reused) == [1, 2] and [reused[i]["wall_time"] for i in (1, 2)] == \
        [rows[0]["wall_time"], rows[5]["wall_time"]]
    assert reused[1]["output"] == rows[0]["output"] == str(out / "run-0000")
    fresh = _fresh_outputs(requests, reused)
    assert fresh[0].output_dir == str(out / "run-0000-2")
