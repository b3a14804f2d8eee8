"""The native CAN channel (orchestrator/native/can_channel.c) against the python-can `virtual` bus path:
the same flex1_can scenario with each fault kind, stepped natively and with --no-native, must give
bit-identical recorded columns and identical per-route statistics; each variant is checked to have
really exercised its fault (its counter is non-zero)."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from orchestrator.execution import run_scenario
from orchestrator._clib import load_library
from orchestrator.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]

# route keys for master_encoders -> (counter path in its statistics that must be > 0)
VARIANTS = {
    "drop": ('drop = 0.2\nseed = 3', ("sender", "injected", "dropped")),
    "duplicate": ('duplicate = 0.2\nseed = 4', ("receiver", "duplicates")),
    "reorder": ('reorder = 0.2\nseed = 5', ("receiver", "out_of_order")),
    "corrupt": ('corrupt = 0.2\nseed = 6', ("receiver", "crc_errors")),
    "latency": ('latency = 0.0015', ("receiver", "delivered")),
    "jitter": ('latency = 0.0005\njitter = 0.002\nmax_age = 0.002\nseed = 7', ("receiver", "late")),
    "silent": ('silent = [[0.1, 0.2], [0.3, 0.31]]', ("receiver", "timeouts")),
    "period": ('period = 0.002', ("receiver", "delivered")),
    "implausible": ('max_velocity = [0.4]', ("receiver", "implausible")),
    "all": ('drop = 0.05\nduplicate = 0.05\nreorder = 0.05\ncorrupt = 0.05\nlatency = 0.0005\njitter = 0.001\n'
            'silent = [[0.2, 0.25]]\nseed = 8', ("receiver", "missing")),
}


def variant(tmp_path: Path, keys: str, name: str) -> Path:
    text = (ROOT / "scenarios" / "flex1_can.toml").read_text(encoding="utf-8")
    text = text.replace('fmu = "../fmus/', f'fmu = "{(ROOT / "fmus").as_posix()}/')
    text = text.replace('name = "master_encoders"', f'name = "master_encoders"\n{keys}', 1)
    if name == "saturated":      # 5e-8 rad per count: |q| > 0.42 rad does not fit 24 bits
        text = re.sub(r"encoder_resolution = \[[0-9.e-]+\]", "encoder_resolution = [5e-08]", text, count=1)
    path = tmp_path / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def run(path: Path, out: Path, native: bool):
    scenario = load_scenario(path)
    scenario.stop_time, scenario.record_interval = 0.5, None
    scenario.write_csv = scenario.write_plots = False
    result, memory, summary = run_scenario(scenario, out, native=native)
    assert result.completed, result.error
    return result, memory, summary


@pytest.mark.parametrize("name", [*VARIANTS, "saturated"])
def test_native_channel_is_bit_identical_to_the_python_can_path(tmp_path, name):
    for fmu in ("Flex1MasterRobot", "Flex1SlavePlant", "Flex1SlaveController"):
        if not (ROOT / "fmus" / "dist" / "fmi2" / f"{fmu}.fmu").is_file():
            pytest.fail(f"fmus/dist/fmi2/{fmu}.fmu is missing: run `make fmus` first")
    if load_library() is None:
        pytest.fail("build/native/libstepper.so is missing: run `make native` first")
    keys, counter = VARIANTS.get(name, ("", ("receiver", "saturated")))
    path = variant(tmp_path, keys, name)
    native_result, native, native_summary = run(path, tmp_path / "native", True)
    python_result, python, python_summary = run(path, tmp_path / "python", False)
    assert native_result.stepping == "native", native_result.stepping
    assert python_result.stepping.startswith("python"), python_result.stepping
    assert native.names == python.names and "can.master_encoders.fault" in native.names
    for column in native.names:
        assert np.array_equal(native[column], python[column]), column
    assert np.array_equal(native.time, python.time)
    stats = {c["route"]: c for c in native_summary["channels"] if c.get("kind") == "can"}
    assert json.dumps(native_summary["channels"], sort_keys=True) == \
        json.dumps(python_summary["channels"], sort_keys=True)
    value = stats["master_encoders"]
    for key in counter:
        value = value[key]
    assert value > 0, (name, counter)


def test_routes_the_native_channel_cannot_step_run_as_python_callbacks_bit_identically(tmp_path, monkeypatch):
    """A bus log or authentication keeps the python-can route code; the C loop calls it at its place in the
    schedule (and steps the FMUs itself): the same results as the Python loop."""
    monkeypatch.setenv("ROBOSYNC_TEST_CAN_KEY", "00" * 16)
    for extra, reason in (('log = "bus.log"\n[[can.route]]', "bus log"),
                          ('fd = true\nauth = "hmac-sha256"\nauth_key_env = "ROBOSYNC_TEST_CAN_KEY"\n[[can.route]]',
                           "authenticated")):
        text = (ROOT / "scenarios" / "flex1_can.toml").read_text(encoding="utf-8")
        text = text.replace('fmu = "../fmus/', f'fmu = "{(ROOT / "fmus").as_posix()}/')
        text = text.replace('log = ""', "").replace("[[can.route]]", extra.replace("\n[[can.route]]", "") +
                                                   "\n\n[[can.route]]", 1)
        text = text.replace('name = "master_encoders"', 'name = "master_encoders"\ndrop = 0.1\nlatency = 0.001', 1)
        path = tmp_path / "kept.toml"
        path.write_text(text, encoding="utf-8")
        runs = {}
        for native in (True, False):
            scenario = load_scenario(path)
            scenario.stop_time, scenario.record_interval = 0.2, None
            scenario.write_csv = scenario.write_plots = False
            result, memory, summary = run_scenario(scenario, tmp_path / f"out-{native}", native=native)
            assert result.completed, result.error
            runs[native] = (result, memory, summary)
        (fast, a, sa), (slow, b, sb) = runs[True], runs[False]
        assert fast.stepping.startswith("native, CAN routes in Python callbacks") and reason in fast.stepping
        assert slow.stepping.startswith("python")
        for column in b.names:
            assert np.array_equal(a[column], b[column]), column
        assert json.dumps(sa["channels"], sort_keys=True) == json.dumps(sb["channels"], sort_keys=True)
