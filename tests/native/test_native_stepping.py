"""The native (C) stepping path against the Python-stepped one: the same arrays bit for bit, the same errors,
the same partial results; where it does not apply, Python steps and says why; and the plain C loop of the
benchmark (another importer, written independently in C) computes the same Gauss-Seidel trajectory."""
from __future__ import annotations

import ctypes
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from orchestrator import _clib, native
from orchestrator.execution import Execution, load_slaves, prepare
from orchestrator.recorder import MemoryRecorder
from orchestrator.scenario import ChannelSpec, load_scenario

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "flex1.toml"
NAMES = {"master": "Flex1MasterRobot", "slave": "Flex1SlavePlant", "controller": "Flex1SlaveController"}


@pytest.fixture(scope="module", autouse=True)
def built():
    missing = [p for p in [native.LIBRARY] + [ROOT / "fmus" / "dist" / f"fmi{v}" / f"{n}.fmu"
                                               for v in (2, 3) for n in NAMES.values()] if not p.is_file()]
    if missing:
        pytest.fail(f"{missing[0].relative_to(ROOT)} is missing: run `make native fmus` first")


def scenario(stop=2.0, interval=0.001, versions=(2, 2, 2), algorithm="gauss-seidel", record=None):
    s = load_scenario(SCENARIO)
    s.stop_time, s.record_interval, s.algorithm = stop, interval, algorithm
    s.write_csv = s.write_plots = False
    for (instance, name), version in zip(NAMES.items(), versions):
        s.instances[instance].fmu = str(ROOT / "fmus" / "dist" / f"fmi{version}" / f"{name}.fmu")
    if record is not None:
        s.record = record
    return s


def run(s, use_native: bool, overrides=(), progress=None):
    system, recorded, settings = prepare(s, list(overrides))
    settings.native = use_native
    memory = MemoryRecorder()
    result = Execution(system, load_slaves(system), settings, [memory], recorded, progress).run()
    return result, memory


def both(make):
    """The same scenario (built twice by `make`) stepped natively and in Python."""
    fast, fast_memory = run(make(), True)
    slow, slow_memory = run(make(), False)
    assert fast.stepping == "native", fast.stepping
    assert slow.stepping == "python: turned off"
    return (fast, fast_memory), (slow, slow_memory)


def assert_identical(a: MemoryRecorder, b: MemoryRecorder):
    assert a.names == b.names and a.rows == b.rows > 1
    assert np.array_equal(a.steps, b.steps)
    assert np.array_equal(a.time, b.time)
    for name in a.names:
        assert np.array_equal(a[name], b[name]), name


# ---------------------------------------------------------------- bit-identical

EXTRA = ["master.count[1]", "controller.observer_held_torque"]     # an Int32 output, a Boolean parameter


@pytest.mark.parametrize("case", ["flex1", "mixed-fmi2-fmi3", "all-fmi3", "jacobi", "every-step"])
def test_native_run_is_bit_identical_to_the_python_run(case):
    options = {"flex1": {},
               "mixed-fmi2-fmi3": {"versions": (3, 2, 3)},
               "all-fmi3": {"versions": (3, 3, 3), "algorithm": "jacobi"},
               "jacobi": {"algorithm": "jacobi", "versions": (2, 3, 2)},
               "every-step": {"interval": None, "stop": 0.5}}[case]
    (fast, a), (slow, b) = both(lambda: scenario(**options))
    assert fast.completed and slow.completed and fast.steps_done == slow.steps_done == fast.total_steps
    assert_identical(a, b)
    assert np.max(np.abs(a["controller.e[1]"])) > 1e-3     # a run that did something


def test_recorded_int32_and_boolean_values_match():
    """Int32 (fmi2GetInteger / fmi3GetInt32) and Boolean (GetBoolean) reads on the native path, FMI 2 and 3."""
    def make():
        s = scenario(stop=0.5, versions=(3, 2, 2), record=["master.q", "slave.q", *EXTRA])
        s.instances["master"].parameters["encoder_resolution[1]"] = 2 * np.pi / 4096
        return s
    (_, a), (_, b) = both(make)
    assert_identical(a, b)
    counts = a["master.count[1]"]
    assert len(np.unique(counts)) > 3 and np.array_equal(counts, np.round(counts))
    np.testing.assert_allclose(counts * 2 * np.pi / 4096, a["master.q[1]"], rtol=0, atol=1e-12)
    assert np.all(a["controller.observer_held_torque"] == 0.0)      # the scenario sets it false


def test_multi_rate_with_a_clipped_last_step_is_bit_identical():
    """Base step 0.1 ms, controller every 5 steps, plant every 3; 1.0013 s is not a multiple of either
    (the last steps are clipped to the stop time), nor of the 1 ms recording interval."""
    def make():
        s = scenario(stop=1.0013, interval=0.001, versions=(2, 3, 2))
        s.step = 1e-4
        s.instances["controller"].step_multiple = 5
        s.instances["slave"].step_multiple = 3
        return s
    (fast, a), (_, b) = both(make)
    assert fast.total_steps == 10013 and a.steps[-1] == 10013
    assert_identical(a, b)


def test_progress_is_reported_up_to_the_end():
    seen = []
    result, _ = run(scenario(stop=1.0), True, progress=lambda n, total: seen.append((n, total)))
    assert result.stepping == "native"
    assert seen[0] == (0, 2000) and seen[-1] == (2000, 2000)
    assert [n for n, _ in seen] == sorted(n for n, _ in seen) and len(seen) > 100


# ---------------------------------------------------------------- failures

@pytest.mark.parametrize("versions,function", [((2, 2, 2), "fmi2DoStep"), ((2, 2, 3), "fmi3DoStep")])
def test_an_fmu_error_mid_run_gives_the_same_error_and_partial_results(versions, function):
    """k0 = 1e5 is far beyond the stability limit (without the controller's torque limit, which would saturate the
    torque instead): the loop diverges and the first FMU to notice (the slave plant, whose rotor speed passes the
    divergence bound, fmus/shared/divergence.h) stops the run with an error, in both loops alike."""
    unstable = ["controller.k0=1e5", "controller.tau_max[1]=0"]
    fast, a = run(scenario(stop=5.0, versions=versions), True, unstable)
    slow, b = run(scenario(stop=5.0, versions=versions), False, unstable)
    assert fast.stepping == "native" and not fast.completed and not slow.completed
    assert type(fast.error) is type(slow.error)
    assert str(fast.error) == str(slow.error)
    assert re.search(r"instance '(slave|controller)': fmi[23]DoStep returned error .*the solution diverged",
                     str(fast.error)), fast.error
    assert fast.steps_done == slow.steps_done == fast.error.step and 0 < fast.steps_done < fast.total_steps
    assert fast.time_reached == slow.time_reached
    assert_identical(a, b)
    assert a.steps[-1] <= fast.steps_done


GET_REAL = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint32), ctypes.c_size_t,
                            ctypes.POINTER(ctypes.c_double))
DO_STEP3 = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_bool,
                            *[ctypes.POINTER(ctypes.c_bool)] * 3, ctypes.POINTER(ctypes.c_double))


def test_a_get_failing_inside_the_c_loop_stops_it_there(monkeypatch):
    """The controller's fmi2GetReal, as the C loop calls it, fails at its 101st call (communication point 100:
    the loop's first call is at point 0): the loop stops at once and Python raises what its own loop raises
    for that call (FmuCallError naming instance, function, status, time and step); rows before it are kept."""
    calls = []
    fill = native.NativeLoop._fill_block

    def fill_with_failing_get(self, block, entry, io, slave):
        fill(self, block, entry, io, slave)
        if slave.instance_name == "controller" and not entry["input"] and entry["kind"] == "real":
            real = GET_REAL(block.function)

            def get(component, vrs, n_vrs, values):
                calls.append(1)
                return 3 if len(calls) > 100 else real(component, vrs, n_vrs, values)
            callback = GET_REAL(get)
            self._keep.append(callback)
            block.function = ctypes.cast(callback, ctypes.c_void_p).value
    monkeypatch.setattr(native.NativeLoop, "_fill_block", fill_with_failing_get)
    failed, partial = run(scenario(stop=1.0), True)
    monkeypatch.undo()
    _, complete = run(scenario(stop=1.0), False)
    assert failed.stepping == "native" and not failed.completed and len(calls) == 101
    assert str(failed.error) == "instance 'controller': fmi2GetReal returned error (3) at t=0.05 s (step 100)"
    assert failed.steps_done == 100 and failed.time_reached == 100 * 0.0005
    assert partial.rows == 50 and partial.steps[-1] == 98          # points 0, 2, ..., 98 (every 1 ms)
    for name in partial.names:
        assert np.array_equal(partial[name], complete[name][:50]), name


def test_an_fmi3_fmu_asking_to_terminate_stops_the_c_loop(monkeypatch):
    """fmi3DoStep returning OK with terminateSimulation = true at point 40 ends the run there normally: the C
    loop stops, the outputs are read at point 41 (where that step ended) and recorded as the last row."""
    calls = []
    init = native.NativeLoop.__init__

    def init_with_terminating_step(self, lib, execution):
        init(self, lib, execution)
        real = DO_STEP3(self.system.instances[2].do_step)

        def step(instance, t, h, no_set_state, event, terminate, early, last):
            calls.append(t)
            status = real(instance, t, h, no_set_state, event, terminate, early, last)
            terminate[0] = len(calls) > 40
            return status
        callback = DO_STEP3(step)
        self._keep.append(callback)
        self.system.instances[2].do_step = ctypes.cast(callback, ctypes.c_void_p).value
    monkeypatch.setattr(native.NativeLoop, "__init__", init_with_terminating_step)
    ended, memory = run(scenario(stop=1.0, versions=(2, 2, 3)), True)
    assert ended.completed and ended.error is None and len(calls) == 41
    assert ended.terminated["instance"] == "controller" and ended.terminated["step"] == 40
    assert ended.steps_done == 41 and ended.time_reached == ended.terminated["time"] == pytest.approx(41 * 5e-4)
    assert list(memory.steps[-3:]) == [38, 40, 41]      # every 2nd point (1 ms), then the last one
    assert memory.time[-1] == pytest.approx(41 * 5e-4)


# ---------------------------------------------------------------- where it does not apply

def test_channels_step_in_python_and_say_so():
    s = scenario(stop=0.2)
    s.connections = [c for c in s.connections if c.destination != "controller.q_m"]
    s.channels = [ChannelSpec("delay", ["master.q"], ["controller.q_m"], steps=1, where="test")]
    result, memory = run(s, True)
    assert result.completed and result.stepping.startswith("python: the system has channels")
    assert memory.rows == 201


def test_a_missing_library_is_a_one_line_notice(tmp_path, capsys):
    assert _clib.load_library(tmp_path / "libstepper.so") is None
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "not built" in lines[0] and "stepping in Python" in lines[0]


def test_the_library_layout_matches_the_python_structures():
    lib = _clib.load_library()
    assert lib is not None
    for which, struct in enumerate(_clib.STRUCTS):        # the stepper's and the CAN channel's
        assert lib.stepper_struct_size(which) == ctypes.sizeof(struct), struct.__name__


# ---------------------------------------------------------------- command line and the C floor

def test_no_native_flag_writes_the_same_csv(tmp_path):
    outputs = {}
    for flag in ([], ["--no-native"]):
        out = tmp_path / ("python" if flag else "native")
        proc = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(SCENARIO), "--stop-time", "1",
                               "--output", str(out), "--no-plots", "--no-progress", *flag],
                              capture_output=True, text=True, timeout=300, cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
        assert proc.stderr == ""
        outputs[bool(flag)] = (out / "results.csv").read_bytes()
    assert outputs[True] == outputs[False] and outputs[True].count(b"\n") == 1002


def test_plain_c_loop_computes_the_orchestrators_gauss_seidel_trajectory(tmp_path):
    """benchmarks/c_loop.c wires the FMUs itself (dlopen, get/set per link in dependency order, doStep):
    an independent importer; its rows must equal the orchestrator's bit for bit."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import engines
    if not engines.C_LOOP.is_file():
        pytest.fail("build/bench/c_loop is missing: run `make c-loop`")
    rows, measured = engines.run("c-loop", 2.0, 1)
    ours, _ = engines.run("orchestrator-native", 2.0, 1)
    assert measured["steps"] == 4000 and rows.shape == ours.shape == (201, 5)
    assert np.array_equal(rows, ours)
