"""The orchestrator on its own small test FMUs (tests/orchestrator/fmus/, built by `make test-fmus`), FMI 2.0
and 3.0: results against fmpy.simulate_fmu (another master driving the same FMU) and analytic facts."""
from __future__ import annotations

import csv
import json
import math
import subprocess
import sys

import fmpy
import numpy as np
import pytest

from conftest import ROOT
from orchestrator.execution import run_scenario
from orchestrator.scenario import load_scenario

STEP, STOP = 0.01, 1.0


def own_fmu(version: int, name: str):
    path = ROOT / "build" / "test_fmus" / f"fmi{version}" / f"{name}.fmu"
    if not path.is_file():
        pytest.fail(f"{path.relative_to(ROOT)} is missing: run `make test-fmus` first")
    return path


def one_instance(tmp_path, version: int, name: str, instance: str, extra: str = "") -> "Path":
    path = tmp_path / f"{name}{version}.toml"
    path.write_text(f'name = "{name.lower()}{version}"\n[algorithm]\nstep = {STEP}\nstop_time = {STOP}\n'
                    f'[instances.{instance}]\nfmu = "{own_fmu(version, name).as_posix()}"\n{extra}')
    return path


def run(tmp_path, version, name, instance, extra=""):
    scenario = load_scenario(one_instance(tmp_path, version, name, instance, extra))
    scenario.write_plots = False
    result, memory, summary = run_scenario(scenario, tmp_path / f"out{version}")
    return result, memory, summary


def fmpy_reference(version: int, name: str, **kwargs):
    return fmpy.simulate_fmu(str(own_fmu(version, name)), stop_time=STOP, output_interval=STEP, **kwargs)


def assert_same_as_fmpy(memory, reference, instance: str, names: list[str]):
    """Same rows, same times, the same values. fmpy's step is the difference of its grid times
    ((n+1)*h - n*h, not always h bit for bit), ours is h: values agree to rounding (1e-12)."""
    assert memory.rows == len(reference)
    np.testing.assert_allclose(memory.time, reference["time"], rtol=0, atol=1e-12)
    for name in names:
        np.testing.assert_allclose(memory[f"{instance}.{name}"], reference[name], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("version", [2, 3])
def test_bouncing_ball_events_inside_do_step(tmp_path, version):
    result, memory, summary = run(tmp_path, version, "BouncingBall", "ball")
    assert result.completed and summary["status"] == "completed"
    assert_same_as_fmpy(memory, fmpy_reference(version, "BouncingBall"), "ball", ["h", "v", "bounces"])
    # analytic: first contact at sqrt(2 h0 / g), then a parabola with v+ = e g t1 (h0 = 1, g = 9.81, e = 0.7)
    t1 = math.sqrt(2 * 1.0 / 9.81)
    v_up = 0.7 * 9.81 * t1
    s = 1.0 - t1
    assert memory["ball.h"][-1] == pytest.approx(v_up * s - 0.5 * 9.81 * s * s, abs=1e-12)
    assert memory["ball.bounces"][np.searchsorted(memory.time, t1)] == 1 and memory["ball.bounces"][0] == 0


@pytest.mark.parametrize("version", [2, 3])
def test_termination_is_a_normal_end_like_fmpy(tmp_path, version):
    """t_end = 0.35: fmpy ends with a row at 0.35 (FMI 2: fmi2LastSuccessfulTime; FMI 3: the completed step)."""
    path = one_instance(tmp_path, version, "Terminator", "clock", '[plots]\npositions = ["clock.x"]\n')
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(path), "--output", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    message = "t_end = 0.35 reached: ending the simulation"
    assert done.stderr.splitlines() == [f"[clock] discard: {message}"]
    assert f"terminated: instance 'clock' ended the simulation at t=0.35 s: {message}" in done.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "terminated" and summary["results_csv"] == "results.csv"
    assert summary["terminated"]["instance"] == "clock" and summary["terminated"]["message"] == message
    assert summary["terminated"]["time"] == pytest.approx(0.35, abs=1e-12) and summary["steps_done"] == 35
    assert "positions.png" in summary["plots"] and (out / "positions.png").is_file()
    with open(out / "results.csv") as f:
        rows = list(csv.reader(f))
    reference = fmpy_reference(version, "Terminator")
    assert rows[0] == ["time", "clock.x", "clock.steps"] and len(rows) - 1 == len(reference) == 36
    ours = np.array(rows[1:], dtype=float)
    np.testing.assert_allclose(ours[:, 0], reference["time"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours[:, 1], reference["x"], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(ours[:, 2], reference["steps"])
    assert ours[-1, 1] == pytest.approx(2.0 * 0.35)                  # x = rate * t_end


@pytest.mark.parametrize("version", [2, 3])
def test_termination_in_a_system_steps_the_others_to_the_same_point(tmp_path, version):
    """A second instance after the terminating one still steps at that point: every column ends at 0.35."""
    path = one_instance(tmp_path, version, "Terminator", "clock",
                        f'[instances.ball]\nfmu = "{own_fmu(version, "BouncingBall").as_posix()}"\n')
    scenario = load_scenario(path)
    scenario.write_plots = False
    result, memory, summary = run_scenario(scenario, tmp_path / "out")
    assert result.completed and result.terminated["instance"] == "clock"
    ball = fmpy.simulate_fmu(str(own_fmu(version, "BouncingBall")), stop_time=0.35, output_interval=STEP)
    np.testing.assert_allclose(memory["ball.h"], ball["h"], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("version", [2, 3])
def test_messages_at_every_level(tmp_path, version):
    path = one_instance(tmp_path, version, "Logger", "log")
    for verbose, info in ((False, 0), (True, 1 + 100)):       # info: at initialization and at every step
        out = tmp_path / f"out{verbose}"
        done = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(path), "--output", str(out),
                               "--no-plots", *(["-v"] if verbose else [])], capture_output=True, text=True,
                              timeout=120)
        assert done.returncode == 0, done.stderr
        counts = json.loads((out / "summary.json").read_text())["fmu_messages"]["log"]
        expected = {"warning": 1, "discard": 1, "error": 1, "fatal": 1, **({"info": info} if info else {})}
        assert counts == expected
        lines = done.stderr.splitlines()
        assert "[log] warning: a warning" in lines and "[log] fatal: a fatal-level message (the call still " \
                                                       "succeeds)" in lines
        assert ("[log] info: step 100 to t=1" in lines) is verbose
        assert len(lines) == sum(expected.values())
        log = (out / "fmu.log").read_text().splitlines()
        assert len(log) == sum(expected.values()) and log[0].startswith("[log] ")


# ---------------------------------------------------------------- every variable type

FMI3_TYPES = ["Float64", "Float32", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64",
              "Boolean", "String", "Binary", "Enumeration"]
FMI2_TYPES = ["Float64", "Int32", "Boolean", "String", "Enumeration"]
SET = {"Float64": ("-2.75", -2.75), "Float32": ("0.1", 0.10000000149011612), "Int8": ("-128", -128),
       "UInt8": ("255", 255), "Int16": ("32767", 32767), "UInt16": ("65535", 65535),
       "Int32": ("-2147483648", -2147483648), "UInt32": ("4294967295", 4294967295),
       "Int64": ("-9223372036854775808", -9223372036854775808),
       "UInt64": ("18446744073709551615", 18446744073709551615), "Boolean": ("false", False),
       "String": ('"a \\"b\\", c"', 'a "b", c'), "Binary": ("cafe00", b"\xca\xfe\x00"), "Enumeration": ("3", 3)}
CSV_TEXT = {"Float64": "-2.75", "Float32": "0.10000000149011612", "Boolean": "0", "String": '"a ""b"", c"',
            "Binary": "0xcafe00"}


@pytest.mark.parametrize("version", [2, 3])
def test_every_type_is_set_moved_and_recorded(tmp_path, version):
    """Extreme values of each C type set with --set, copied by the FMU to its outputs, recorded exactly:
    numbers as numbers, booleans 0/1, strings quoted, binaries as hex; numbers as fmpy.simulate_fmu has them."""
    types = FMI3_TYPES if version == 3 else FMI2_TYPES
    path = one_instance(tmp_path, version, "AllTypes", "all")
    out = tmp_path / "out"
    sets = [arg for t in types for arg in ("--set", f"all.u_{t}={SET[t][0]}")]
    done = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(path), "--output", str(out),
                           "--no-plots", *sets], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    lines = (out / "results.csv").read_text(encoding="utf-8").splitlines()
    header = lines[0].split(",")
    assert header == ["time", *[f"all.y_{t}" for t in types]]
    last = next(csv.reader([lines[-1]]))
    for t, field in zip(types, last[1:]):
        expected = SET[t][1]
        text = CSV_TEXT.get(t, str(expected))
        assert field == (text if t != "String" else expected) and text in lines[-1], (t, field)
    reference = fmpy.simulate_fmu(str(own_fmu(version, "AllTypes")), stop_time=STOP, output_interval=STEP,
                                  start_values={f"u_{t}": SET[t][1] for t in types
                                                if t not in ("String", "Binary")})
    for t in types:
        if t in ("String", "Binary"):
            continue
        ours = [row[1 + types.index(t)] for row in csv.reader(lines[2:])]     # from t = 0.01 (after a step)
        assert [float(v) if t.startswith("Float") else int(v) for v in ours] == list(reference[f"y_{t}"][1:]), t


@pytest.mark.parametrize("version", [2, 3])
def test_connections_of_every_type(tmp_path, version):
    types = FMI3_TYPES if version == 3 else FMI2_TYPES
    fmu = own_fmu(version, "AllTypes").as_posix()
    links = "".join(f'[[connections]]\nfrom = "a.y_{t}"\nto = "b.u_{t}"\n' for t in types)
    path = one_instance(tmp_path, version, "AllTypes", "a", f'[instances.b]\nfmu = "{fmu}"\n{links}')
    scenario = load_scenario(path)
    scenario.write_plots = False
    from orchestrator.fmu import read_description
    starts = {v.name: v.start for v in read_description(own_fmu(version, "AllTypes")).variables.values()}
    result, memory, _ = run_scenario(scenario, tmp_path / "out")
    assert result.completed and result.stepping.startswith("python")
    for t in types:   # a.y = a.u (its start) after the first step, b.y = a.y one step later (Gauss-Seidel)
        start = starts[f"u_{t}"]
        assert memory[f"b.y_{t}"][-1] == (float(np.float32(start)) if t == "Float32" else start), t


def test_mismatched_types_are_refused_by_validate_naming_both(tmp_path):
    fmu = own_fmu(3, "AllTypes").as_posix()
    path = one_instance(tmp_path, 3, "AllTypes", "a", f'[instances.b]\nfmu = "{fmu}"\n'
                        '[[connections]]\nfrom = "a.y_Int8"\nto = "b.u_UInt8"\n')
    done = subprocess.run([sys.executable, "-m", "orchestrator", "validate", str(path)], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 3
    assert done.stderr == (f"orchestrator: error: {path}: connections[0]: type mismatch: 'a.y_Int8' is int8, "
                           f"'b.u_UInt8' is uint8 (a connection joins variables of the same type)\n")


@pytest.mark.parametrize("override, message", [
    ("all.u_Int8=128", "128 is outside the range of 'u_Int8' (Int8: -128..127)"),
    ("all.u_UInt64=-1", "-1 is outside the range of 'u_UInt64' (UInt64: 0..18446744073709551615)"),
    ("all.u_UInt8=1.5", "type mismatch: 'u_UInt8' is an UInt8, got 1.5"),
    ("all.u_Float32=1e39", "1e+39 is outside the range of 'u_Float32' (a Float32: |x| <= 3.4028235e+38)"),
    ("all.u_Binary=xyz", "type mismatch: 'u_Binary' is a Binary, got 'xyz' (give a string of hex digits)"),
    ("all.u_String=1", "type mismatch: 'u_String' is a String, got 1"),
])
def test_values_outside_the_type_are_refused(tmp_path, override, message):
    path = one_instance(tmp_path, 3, "AllTypes", "all")
    done = subprocess.run([sys.executable, "-m", "orchestrator", "validate", str(path), "--set", override],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 3 and done.stderr == f"orchestrator: error: --set {override}: {message}\n"


@pytest.mark.parametrize("version", [2, 3])
def test_string_parameters(tmp_path, version):
    path = one_instance(tmp_path, version, "Strings", "greet", '[instances.greet.parameters]\ngreeting = "hi"\n')
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(path), "--output", str(out),
                           "--no-plots", "--set", "greet.name=there"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    lines = (out / "results.csv").read_text().splitlines()
    assert lines[0] == "time,greet.message,greet.length" and lines[-1] == '1,"hi, there",9'
    assert lines[1] == '0,"",0'                      # before the first step
    reference = fmpy.simulate_fmu(str(own_fmu(version, "Strings")), stop_time=STOP, output_interval=STEP,
                                  start_values={"greeting": "hi", "name": "there"})
    assert list(reference["length"]) == [int(row.rsplit(",", 1)[1]) for row in lines[1:]]


def test_ssp_round_trip_keeps_parameters_of_every_type(tmp_path):
    from orchestrator.ssp import export_ssp, load_ssp
    values = {f"u_{t}": SET[t][1] for t in FMI3_TYPES}
    values["u_Binary"] = "cafe00"                      # as a scenario gives it (hex digits)
    body = "".join(f"{k} = {json.dumps(v) if not isinstance(v, bool) else str(v).lower()}\n"
                   for k, v in values.items() if k not in ("u_UInt64",))    # TOML integers stop at 2^63 - 1
    path = one_instance(tmp_path, 3, "AllTypes", "all", f"[instances.all.parameters]\n{body}")
    archive = export_ssp(load_scenario(path), tmp_path / "all.ssp")
    loaded = load_ssp(archive).instances["all"].parameters
    assert loaded == {name: value for name, value in values.items() if name != "u_UInt64"}


def test_binary_formats_refuse_text_columns_in_validate(tmp_path):
    path = one_instance(tmp_path, 3, "AllTypes", "all")
    done = subprocess.run([sys.executable, "-m", "orchestrator", "validate", str(path), "--set",
                           'recording.formats=["parquet"]'], capture_output=True, text=True, timeout=120)
    assert done.returncode == 3
    assert done.stderr == ("orchestrator: error: --set recording.formats=[\"parquet\"]: recording.formats: parquet: "
                           "'all.y_Int64' is int64; only results.csv holds strings, binaries and 64-bit integers\n")
