"""The orchestrator as an FMI-LS-BUS importer (orchestrator/lsbus/), on its own clocked test FMUs LsNode,
LsNodeCountdown and LsNodeLateCountdown (tests/orchestrator/fmus/lsbus/LsNode.c, `make test-fmus`): event mode, triggered output and
countdown input clocks, Binary hand-over, the [lsbus] checks of `validate`. References are facts of the setup:
an ideal wire delivers at the instant of sending, a countdown clock ticks at multiples of its interval."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import ROOT
from orchestrator.errors import ValidationError
from orchestrator.execution import prepare, run_scenario
from orchestrator.scenario import load_scenario


def fmu(name: str) -> str:
    path = ROOT / "build" / "test_fmus" / "fmi3" / f"{name}.fmu"
    if not path.is_file():
        pytest.fail(f"{path.relative_to(ROOT)} is missing: run `make test-fmus` first")
    return path.as_posix()


def scenario_text(network: str, node: str = "LsNode", step: float = 0.001, stop: float = 0.02,
                  extra: str = "") -> str:
    return f'''name = "lsbus_test"
[algorithm]
step = {step}
stop_time = {stop}
[instances.a]
fmu = "{fmu(node)}"
[instances.a.parameters]
frame_id = 0x101
{extra}
[instances.b]
fmu = "{fmu("LsNode")}"
[instances.b.parameters]
send = false
[instances.src]
fmu = "{fmu("Terminator")}"
[instances.src.parameters]
t_end = 100.0
[[connections]]
from = "src.steps"
to = "a.value"
{network}
'''


def run(tmp_path, text: str):
    """The run of the native loop (orchestrator/native/lsbus_network.c), checked against the Python importer's:
    the same recorded values, bit for bit, and the same counters."""
    path = tmp_path / "lsbus.toml"
    path.write_text(text)
    scenario = load_scenario(path)
    scenario.write_plots = False
    result, memory, summary = run_scenario(scenario, tmp_path / "out")
    assert result.completed, result.error
    python, memory_py, summary_py = run_scenario(scenario, tmp_path / "python", native=False)
    assert python.completed, python.error
    assert summary["stepping"] == "native" and summary_py["stepping"] == "python: turned off"
    assert summary["channels"] == summary_py["channels"]
    for name in memory_py.names:
        assert np.array_equal(memory[name], memory_py[name]), name
    return memory, summary


DIRECT = '[lsbus.can1]\nterminals = ["a.CanBus", "b.CanBus"]\nbus = "direct"\n'


def test_a_direct_wire_delivers_each_frame_at_the_point_it_is_sent(tmp_path):
    memory, summary = run(tmp_path, scenario_text(DIRECT))
    steps = memory["src.steps"]
    # the frame of the event at t_n carries a.value = src.steps(t_n), set before Tx_Data is read: no delay
    assert np.array_equal(memory["b.received_value"], steps)
    assert np.array_equal(memory["b.received"], np.arange(len(steps)))       # one frame per step, none at t0
    assert np.allclose(memory["b.rx_time"], memory["time"], rtol=1e-12, atol=0)     # the FMU sums its steps
    assert not memory["a.received"].any()                                   # b never sends
    # the triggered Tx_Clock as a 0/1 column: a ticks at every point after the first, b never
    assert np.array_equal(memory["lsbus.can1.a.CanBus.Tx_Clock"], (np.arange(len(steps)) > 0).astype(float))
    assert not memory["lsbus.can1.b.CanBus.Tx_Clock"].any()
    assert summary["channels"][0]["network"] == "can1"
    assert summary["channels"][0]["nodes"]["b"]["received"] == len(steps) - 1


# LsNodeLateCountdown gives its interval only after fmi3UpdateDiscreteStates (NotYetKnown before), as the
# standard's demo bus simulation FMU does: the importer reads the intervals again before fmi3EnterStepMode
@pytest.mark.parametrize("node", ["LsNodeCountdown", "LsNodeLateCountdown"])
def test_a_countdown_clock_ticks_inside_the_communication_steps(tmp_path, node):
    period = 0.0025                      # ticks at 2.5 ms, 5 ms, ...: between the 1 ms communication points
    memory, _ = run(tmp_path, scenario_text(DIRECT, node, extra=f"period = {period}"))
    t = memory["time"]
    ticks = np.floor(t / period + 1e-9)
    assert np.array_equal(memory["b.received"], ticks)
    last_tick = np.where(ticks > 0, ticks * period, 0.0)
    assert np.allclose(memory["b.rx_time"], last_tick, rtol=0, atol=1e-12)   # delivered at the tick itself
    # a tick between two points sends the input held over that step: src.steps of the point before the tick
    held = np.floor(last_tick / 0.001 + 1e-9)
    assert np.array_equal(memory["b.received_value"], np.where(ticks > 0, held, 0))


@pytest.mark.parametrize("network, key, message", [
    ('terminals = ["x.CanBus", "b.CanBus"]\nbus = "direct"', "lsbus.can1.terminals[0]",
     "unknown instance 'x'"),
    ('terminals = ["a.CanBuss", "b.CanBus"]\nbus = "direct"', "lsbus.can1.terminals[0]",
     "did you mean 'CanBus'"),
    ('terminals = ["a.CanBus", "a.CanBus"]\nbus = "direct"', "lsbus.can1.terminals[1]", "used twice"),
    ('terminals = ["a.CanBus", "b.CanBus"]\nbus = "direct"\nbaud = 5', "lsbus.can1.baud", "did you mean 'baud_rate'"),
    ('terminals = ["a.CanBus", "b.CanBus"]\nbus = "src"', "lsbus.can1.bus", "not a bus simulation FMU"),
    ('terminals = ["a.CanBus", "b.CanBus"]\nbus = "intergrated"', "lsbus.can1.bus", "did you mean 'integrated'"),
    ('terminals = ["a.CanBus"]\nbus = "direct"', "lsbus.can1.terminals", "two terminals"),
    ('terminals = ["a.CanBus", "b.CanBus"]\nlog = "bus.txt"', "lsbus.can1.log", ".asc, .blf or .log"),
    ('terminals = ["a.CanBus"]\nbus = "integrated"', "lsbus", "clock 'b.CanBus.Tx_Clock' is not connected"),
])
def test_validate_names_file_key_and_reason(tmp_path, network, key, message):
    path = tmp_path / "bad.toml"
    path.write_text(scenario_text("[lsbus.can1]\n" + network))
    with pytest.raises(ValidationError) as caught:
        prepare(load_scenario(path))
    text = str(caught.value)
    assert f"{path}: {key}" in text and message in text, text


def test_a_terminal_that_is_not_an_lsbus_terminal_is_refused(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(scenario_text('[lsbus.can1]\nterminals = ["src.CanBus", "b.CanBus"]\nbus = "direct"'))
    with pytest.raises(ValidationError, match=r"lsbus\.can1\.terminals\[0\].*'src' has no network terminal"):
        prepare(load_scenario(path))


def test_export_ssp_keeps_the_terminal_members_and_runs_again(tmp_path):
    import xml.etree.ElementTree as ET
    import zipfile

    from orchestrator.ssp import SSD, export_ssp, load_ssp
    path = tmp_path / "lsbus.toml"
    path.write_text(scenario_text(DIRECT))
    archive = export_ssp(load_scenario(path), tmp_path / "lsbus.ssp")
    root = ET.fromstring(zipfile.ZipFile(archive).read("SystemStructure.ssd"))
    wired = {(c.get("startElement") + "." + c.get("startConnector"), c.get("endElement") + "." + c.get("endConnector"))
             for c in root.iter(f"{{{SSD}}}Connection")}
    assert wired == {("src.steps", "a.value"),
                     ("a.CanBus.Tx_Data", "b.CanBus.Rx_Data"), ("a.CanBus.Tx_Clock", "b.CanBus.Rx_Clock"),
                     ("b.CanBus.Tx_Data", "a.CanBus.Rx_Data"), ("b.CanBus.Tx_Clock", "a.CanBus.Rx_Clock")}
    again = load_ssp(archive)
    again.write_plots = False
    result, memory, _ = run_scenario(again, tmp_path / "from_ssp")
    assert result.completed, result.error
    assert np.array_equal(memory["b.received_value"], memory["src.steps"])
