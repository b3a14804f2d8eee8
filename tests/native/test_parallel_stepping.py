"""Parallel stepping (issue 24): the native loop's step phase on a pool of threads (orchestrator/native/pool.c)
writes the same results, byte for byte, as the sequential loop, for every shipped scenario and a fleet, under
both algorithms; a failing or terminating FMU ends the run as it does sequentially; `--threads` and
`algorithm.threads` are checked like the other keys; summary.json says how many threads stepped."""
from __future__ import annotations

import ctypes
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from orchestrator import native
from orchestrator.errors import ScenarioError
from orchestrator.execution import Execution, load_slaves, prepare, run_scenario
from orchestrator.recorder import MemoryRecorder
from orchestrator.resources import scenario_names
from orchestrator.scenario import apply_overrides, load_scenario

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
# the hil scenarios run as separate real-time node processes on a bus (tests/can/test_can_hil*.py); the LS-BUS
# scenarios are here (an LS-BUS network is one task of the step phase: orchestrator/native/lsbus_network.c)
NOT_HERE = {"cft4_hil", "flex1_hil"}
DO_STEP2 = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int)
DO_STEP3 = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_bool,
                            ctypes.POINTER(ctypes.c_bool), ctypes.POINTER(ctypes.c_bool),
                            ctypes.POINTER(ctypes.c_bool), ctypes.POINTER(ctypes.c_double))


@pytest.fixture(scope="module", autouse=True)
def built():
    if not native.LIBRARY.is_file():
        pytest.fail("build/native/libstepper.so is missing: run `make native` first")


@pytest.fixture(autouse=True)
def always_on_threads(monkeypatch):
    """Every point on the threads (not only where the probe finds them faster: test_adaptive_... below)."""
    monkeypatch.setattr(native, "ADAPTIVE", False)


def csv_and_summary(tmp_path: Path, name: str, threads: int, stop: float, extra=()) -> tuple[bytes, dict]:
    scenario = load_scenario(SCENARIOS / f"{name}.toml")
    missing = [spec.fmu for spec in scenario.instances.values() if not Path(spec.fmu).is_file()]
    if missing:
        pytest.fail(f"{missing[0]} is missing: run `make fmus robots` first")
    out = tmp_path / f"{name}-{threads}"
    result, _, summary = run_scenario(scenario, out, [f"algorithm.stop_time={stop}", f"algorithm.threads={threads}",
                                                      *extra], plots=False)
    assert result.completed, result.error
    return (out / "results.csv").read_bytes(), summary


@pytest.mark.parametrize("name", [n for n in scenario_names() if n not in NOT_HERE])
def test_every_scenario_writes_the_same_csv_on_one_two_and_four_threads(tmp_path, name):
    one, summary_one = csv_and_summary(tmp_path, name, 1, 0.1)
    assert summary_one["threads"] == 1 and len(one.splitlines()) > 10
    for threads in (2, 4):
        many, summary = csv_and_summary(tmp_path, name, threads, 0.1)
        assert summary["stepping"].startswith("native"), summary["stepping"]
        assert summary["threads"] == min(threads, len(summary["fmus"]))
        assert summary["steps_on_threads"] == summary["steps"] and summary_one["steps_on_threads"] == 0
        assert many == one, threads


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_fleet_writes_the_same_csv_on_one_two_and_four_threads(tmp_path, algorithm):
    """flex1_fleet: 16 slaves, 33 FMUs; more threads than cores is allowed (only slower)."""
    extra = [f"algorithm.kind={algorithm}"]
    one, _ = csv_and_summary(tmp_path, "flex1_fleet", 1, 0.05, extra)
    for threads in (2, 4):
        many, summary = csv_and_summary(tmp_path, "flex1_fleet", threads, 0.05, extra)
        assert summary["threads"] == threads and summary["algorithm"] == algorithm
        assert many == one, threads


def test_adaptive_threads_step_where_the_probe_finds_them_faster(tmp_path, monkeypatch):
    """The default: points 0-255 on the threads, 256-511 sequential, then the faster mode (stepper.c
    PROBE_EVERY); the bytes are the same whichever the machine's load made it choose."""
    monkeypatch.setattr(native, "ADAPTIVE", True)
    one, _ = csv_and_summary(tmp_path, "flex1_fleet", 1, 0.5, ["recording.interval=0.01"])
    two, summary = csv_and_summary(tmp_path, "flex1_fleet", 2, 0.5, ["recording.interval=0.01"])
    assert summary["steps"] == 1000 and summary["steps_on_threads"] in (256, 256 + 1000 - 512)
    assert two == one


def test_threads_are_capped_by_the_instances_and_default_to_the_cores(tmp_path):
    _, summary = csv_and_summary(tmp_path, "flex1", 8, 0.01)
    assert summary["threads"] == 3                                   # three FMUs: three threads at most
    scenario = load_scenario(SCENARIOS / "flex1.toml")
    result, _, summary = run_scenario(scenario, tmp_path / "default", ["algorithm.stop_time=0.01"], plots=False)
    assert summary["threads"] == min(3, native.available_cores()) == result.threads
    result, _, summary = run_scenario(scenario, tmp_path / "python", ["algorithm.stop_time=0.01"], plots=False,
                                      native=False)
    assert summary["threads"] == 1 and summary["stepping"] == "python: turned off"


@pytest.mark.parametrize("value", ["0", "65", "2.5", "true"])
def test_a_bad_thread_count_names_the_key(value):
    scenario = load_scenario(SCENARIOS / "flex1.toml")
    with pytest.raises(ScenarioError, match="algorithm.threads"):
        apply_overrides(scenario, [f"algorithm.threads={value}"])


def test_a_bad_threads_option_is_refused(tmp_path):
    run = [sys.executable, "-m", "orchestrator", "run", str(SCENARIOS / "flex1.toml"), "--stop-time", "0.01",
           "--no-plots", "--no-progress"]
    proc = subprocess.run(run + ["--threads", "0", "--output", str(tmp_path / "bad")], capture_output=True,
                          text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode != 0 and "--threads" in proc.stderr and "between 1 and" in proc.stderr, proc.stderr


# ---------------------------------------------------------------- the end of a run on threads

def flex1(versions=(2, 2, 2), stop=0.2):
    names = {"master": "Flex1MasterRobot", "slave": "Flex1SlavePlant", "controller": "Flex1SlaveController"}
    s = load_scenario(SCENARIOS / "flex1.toml")
    s.stop_time, s.record_interval = stop, 0.001
    s.write_csv = s.write_plots = False
    for (instance, name), version in zip(names.items(), versions):
        s.instances[instance].fmu = str(ROOT / "fmus" / "dist" / f"fmi{version}" / f"{name}.fmu")
    return s


def run_flex1(s, threads: int):
    system, recorded, settings = prepare(s)
    settings.threads = threads
    memory = MemoryRecorder()
    result = Execution(system, load_slaves(system), settings, [memory], recorded).run()
    assert result.stepping == "native" and result.threads == threads
    return result, memory


def wrap_first_step(monkeypatch, fmi_version: int, after: int, outcome: str, index: int = 0):
    """The master's doStep (instance 0, or `index`) through a Python wrapper: from call `after` on it fails
    (`error`) or asks to terminate (`terminate`, FMI 3). The other instances step all the same on other threads."""
    init = native.NativeLoop.__init__

    def init_with_wrapped_step(self, lib, execution):
        init(self, lib, execution)
        calls = []
        if fmi_version == 2:
            real = DO_STEP2(self.system.instances[index].do_step)

            def step(instance, t, h, no_set_state):
                calls.append(t)
                status = real(instance, t, h, no_set_state)
                return 3 if len(calls) > after else status
            callback = DO_STEP2(step)
        else:
            real = DO_STEP3(self.system.instances[index].do_step)

            def step(instance, t, h, no_set_state, event, terminate, early, last):
                calls.append(t)
                status = real(instance, t, h, no_set_state, event, terminate, early, last)
                terminate[0] = len(calls) > after
                return status
            callback = DO_STEP3(step)
        self._keep.append(callback)
        self.system.instances[index].do_step = ctypes.cast(callback, ctypes.c_void_p).value
    monkeypatch.setattr(native.NativeLoop, "__init__", init_with_wrapped_step)


def same_rows(a: MemoryRecorder, b: MemoryRecorder) -> bool:
    return list(a.steps) == list(b.steps) and all(np.array_equal(a[n], b[n]) for n in a.names)


def test_a_failing_step_ends_the_run_as_on_one_thread(monkeypatch):
    wrap_first_step(monkeypatch, 2, 40, "error")
    runs = [run_flex1(flex1(), threads) for threads in (1, 2)]
    (one, one_rows), (two, two_rows) = runs
    assert not one.completed and not two.completed
    assert str(one.error) == str(two.error) and "fmi2DoStep" in str(one.error) and one.steps_done == 40
    assert two.steps_done == 40 and same_rows(one_rows, two_rows)


def test_a_failing_step_in_a_fleet_ends_the_run_as_on_one_thread(monkeypatch):
    """The last controller of a fleet fails inside a segment of points (stepper.c fused_segment), stepped by
    whichever thread holds its chunk: the same error, point and rows as the sequential loop."""
    wrap_first_step(monkeypatch, 2, 150, "error", index=8)
    s = load_scenario(SCENARIOS / "flex1_fleet.toml")
    s.fleet.slaves, s.stop_time, s.record_interval, s.write_csv, s.write_plots = 4, 0.5, 0.001, False, False
    (one, one_rows), (two, two_rows) = [run_flex1(s, threads) for threads in (1, 2)]
    assert not one.completed and not two.completed and one.steps_done == two.steps_done == 150
    assert str(one.error) == str(two.error) and "fmi2DoStep" in str(one.error)
    assert same_rows(one_rows, two_rows)


def test_a_terminating_fmu_ends_the_run_as_on_one_thread(monkeypatch):
    """The master (first in order) asks to terminate: sequentially Python steps the instances after it
    (Termination.finish); on threads they stepped already, and the last row is the same."""
    wrap_first_step(monkeypatch, 3, 40, "terminate")
    (one, one_rows), (two, two_rows) = [run_flex1(flex1(versions=(3, 2, 2)), threads) for threads in (1, 2)]
    assert one.completed and two.completed and one.terminated == two.terminated
    assert one.terminated["instance"] == "master" and one.terminated["step"] == 40
    assert same_rows(one_rows, two_rows) and one_rows.steps[-1] == 41


SET_REAL2 = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint32), ctypes.c_size_t,
                             ctypes.POINTER(ctypes.c_double))


def test_a_failing_set_ends_the_run_as_on_one_thread(monkeypatch):
    """The threads run the transfers of their chunks too (stepper.c fused_point): a set refused from its 30th
    call on ends the run with the sequential loop's error and rows, and no chunk waits for ever."""
    init = native.NativeLoop.__init__

    def init_with_failing_set(self, lib, execution):
        init(self, lib, execution)
        block = next(b for b in self.system.blocks if b.is_input and b.kind == 0 and b.instance == 2)
        real, calls = SET_REAL2(block.function), []

        def set_real(instance, vrs, count, values):
            calls.append(1)
            return 3 if len(calls) >= 30 else real(instance, vrs, count, values)
        callback = SET_REAL2(set_real)
        self._keep.append(callback)
        block.function = ctypes.cast(callback, ctypes.c_void_p).value
    monkeypatch.setattr(native.NativeLoop, "__init__", init_with_failing_set)
    (one, one_rows), (two, two_rows) = [run_flex1(flex1(), threads) for threads in (1, 2)]
    assert not one.completed and not two.completed
    assert str(one.error) == str(two.error) and "fmi2SetReal" in str(one.error)
    assert one.steps_done == two.steps_done and same_rows(one_rows, two_rows)


def test_a_thread_held_up_ends_the_segment_with_the_same_rows(monkeypatch):
    """Consecutive points run as one segment on the threads without a barrier between them (stepper.c
    fused_segment); a chunk held up (here one doStep that sleeps 5 ms, as a thread the machine does not run)
    cuts the segment short and the points go on one by one: the rows stay those of the sequential loop."""
    init = native.NativeLoop.__init__

    def init_with_slow_step(self, lib, execution):
        init(self, lib, execution)
        last = self.system.n_instances - 1
        real, calls = DO_STEP2(self.system.instances[last].do_step), []

        def step(instance, t, h, no_set_state):
            calls.append(t)
            if len(calls) in (1000, 2000):
                time.sleep(0.005)
            return real(instance, t, h, no_set_state)
        callback = DO_STEP2(step)
        self._keep.append(callback)
        self.system.instances[last].do_step = ctypes.cast(callback, ctypes.c_void_p).value
    monkeypatch.setattr(native.NativeLoop, "__init__", init_with_slow_step)
    s = load_scenario(SCENARIOS / "flex1_fleet.toml")
    s.fleet.slaves, s.stop_time, s.record_interval, s.write_csv, s.write_plots = 4, 1.5, 0.001, False, False
    (one, one_rows), (two, two_rows) = [run_flex1(s, threads) for threads in (1, 2)]
    assert one.completed and two.completed and two.steps_on_threads == two.total_steps == 3000
    assert same_rows(one_rows, two_rows)
