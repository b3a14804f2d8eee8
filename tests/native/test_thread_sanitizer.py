"""The native loop's threads under ThreadSanitizer (issue 24): `make tsan` builds the stepping library and the
flex1 FMUs with -fsanitize=thread; a fleet of them steps on 2 and 4 threads in a Python process with libtsan
preloaded, and must end without a single report (a data race in the pool, in the step phase or in an FMU's
shared state: static or global data written by two instances) and with the rows of the sequential run.
The FMUs' shared state is also checked without running them: tests/fmu/test_fmu_static_state.py."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LIBRARY = ROOT / "build" / "tsan" / "libstepper.so"
FMUS = ROOT / "build" / "tsan" / "fmi2"
NAMES = {"master": "Flex1MasterRobot", "slave": "Flex1SlavePlant", "controller": "Flex1SlaveController"}

SCRIPT = r"""
import sys
from pathlib import Path
import numpy as np
from orchestrator import _clib, native
lib = _clib.load_library(Path(sys.argv[1]))
native.load_library = lambda: lib                      # the sanitized library steps
native.ADAPTIVE = False                                # every point on the threads
from orchestrator.execution import Execution, load_slaves, prepare
from orchestrator.recorder import MemoryRecorder
from orchestrator.scenario import load_scenario
rows = {}
for threads in (1, 2, 4):
    s = load_scenario(Path(sys.argv[2]))
    s.fleet.slaves, s.stop_time, s.write_csv, s.write_plots = 4, 0.02, False, False
    for instance, name in zip(("master", "slave", "controller"), sys.argv[3:]):
        s.instances[instance].fmu = name
    system, recorded, settings = prepare(s)
    settings.threads = threads
    memory = MemoryRecorder()
    result = Execution(system, load_slaves(system), settings, [memory], recorded).run()
    assert result.completed and result.stepping == "native" and result.threads == threads, result
    rows[threads] = np.column_stack([memory[n] for n in memory.names])
assert all(np.array_equal(rows[1], r) for r in rows.values())
print("steps", result.total_steps, "columns", rows[1].shape[1])
"""


def libtsan() -> str:
    path = subprocess.run(["gcc", "-print-file-name=libtsan.so"], capture_output=True, text=True).stdout.strip()
    if not os.path.isabs(path) or not Path(path).is_file():
        pytest.fail("gcc's libtsan is not installed (Debian: libtsan2 comes with gcc)")
    return path


def test_a_fleet_on_threads_has_no_data_race():
    missing = [p for p in [LIBRARY, *(FMUS / f"{n}.fmu" for n in NAMES.values())] if not p.is_file()]
    if missing:
        pytest.fail(f"{missing[0].relative_to(ROOT)} is missing: run `make tsan` first")
    env = dict(os.environ, LD_PRELOAD=libtsan(), TSAN_OPTIONS="halt_on_error=1:exitcode=66:report_bugs=1")
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(LIBRARY), str(ROOT / "scenarios" / "flex1_fleet.toml"),
                           *(str(FMUS / f"{n}.fmu") for n in NAMES.values())],
                          capture_output=True, text=True, timeout=300, env=env, cwd=ROOT)
    assert "ThreadSanitizer" not in proc.stderr, proc.stderr[-4000:]
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert proc.stdout.startswith("steps 40 columns"), proc.stdout
