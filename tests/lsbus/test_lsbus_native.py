"""The LS-BUS networks in the native loop (orchestrator/native/lsbus_network.c) against the Python importer
(orchestrator/lsbus/network.py, `native=False`): the same results.csv bytes and summary metrics and channel
counters for the three compositions (integrated bus, CanBusSimulation.fmu, CAN FD), an ideal bus, a bus with
seeded errors; a network the native loop cannot step says why in `stepping`."""
from __future__ import annotations

import json

import pytest

from tests.conftest import ROOT
from orchestrator import _clib
from orchestrator.execution import run_scenario
from orchestrator.scenario import load_scenario

KEYS = ("metrics", "channels", "steps_done", "status")


def run(tmp_path, name: str, native: bool, stop: float, **network):
    scenario = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    scenario.stop_time = stop
    scenario.write_plots = False
    if network:
        scenario.extra_sections["lsbus"]["can1"].update(network)
    out = tmp_path / ("native" if native else "python")
    result, _, summary = run_scenario(scenario, out, native=native)
    assert result.completed, result.error
    written = json.loads((out / "summary.json").read_text())
    return (out / written["results_csv"]).read_bytes(), summary


@pytest.fixture(autouse=True)
def _library():
    if _clib.load_library() is None:
        pytest.fail("the native library is not built: run `make native`")


@pytest.mark.parametrize("name, stop, network", [
    ("flex1_lsbus", 0.2, {}),
    ("flex1_lsbus", 0.1, {"baud_rate": 0}),
    ("flex1_lsbus", 0.2, {"baud_rate": 1000000, "error_probability": 0.05, "seed": 7}),
    ("flex1_lsbus_bus_fmu", 0.2, {}),
    ("cft4_lsbus", 0.1, {}),
])
def test_native_network_gives_the_python_importers_bytes(tmp_path, name, stop, network):
    csv_c, summary_c = run(tmp_path, name, True, stop, **network)
    csv_py, summary_py = run(tmp_path, name, False, stop, **network)
    assert summary_c["stepping"] == "native", summary_c["stepping"]
    assert summary_py["stepping"] == "python: turned off"
    assert csv_c == csv_py
    for key in KEYS:
        assert summary_c[key] == summary_py[key], key
    stats = next(c for c in summary_c["channels"] if c.get("network"))
    assert stats.get("frames", 1) > 0 and stats["nodes"]["rx_master"]["received"] > 0   # frames did go through
    if network.get("error_probability"):
        assert stats["bus_errors"] > 0


def test_an_overloaded_bus_fails_at_the_same_point_with_the_same_error(tmp_path):
    scenario = load_scenario(ROOT / "scenarios" / "flex1_lsbus.toml")
    scenario.stop_time, scenario.write_plots = 0.2, False
    scenario.extra_sections["lsbus"]["can1"].update(error_probability=0.2, seed=7)   # retransmissions pile up
    results = [run_scenario(scenario, tmp_path / str(native), native=native)[0] for native in (True, False)]
    assert not results[0].completed and "the bus is overloaded" in str(results[0].error)
    assert (results[0].steps_done, str(results[0].error)) == (results[1].steps_done, str(results[1].error))


def test_a_network_with_a_bus_log_steps_in_python_and_says_why(tmp_path):
    _, summary = run(tmp_path, "flex1_lsbus", True, 0.01, log="bus.asc")
    assert summary["stepping"] == "python: LS-BUS network can1 writes a bus log (python-can writers, in Python)"


def test_a_network_is_not_checkpointed_by_either_loop(tmp_path):
    scenario = load_scenario(ROOT / "scenarios" / "flex1_lsbus.toml")
    scenario.stop_time, scenario.write_plots = 0.01, False
    for native in (True, False):
        result = run_scenario(scenario, tmp_path / str(native), native=native, checkpoint_every=0.005)[0]
        assert not result.completed and "cannot be checkpointed" in str(result.error), (native, result.error)
