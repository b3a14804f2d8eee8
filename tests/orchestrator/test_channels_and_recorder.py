"""Channels with the real FMUs and the [can] hook; recorder and progress bar behaviour."""
from __future__ import annotations

import io

import numpy as np
import pytest

from orchestrator import channels as channel_module
from orchestrator.channels import DelayChannel, DirectChannel, SectionChannels
from orchestrator.errors import ScenarioError
from orchestrator.execution import run_scenario
from orchestrator.recorder import CsvRecorder, MemoryRecorder, ProgressBar
from orchestrator.scenario import ChannelSpec

RESOLUTION = 2 * np.pi / 4096          # a 12-bit encoder, rad per count


def short(scenario, stop=1.0):
    scenario.stop_time = stop
    scenario.record_interval = None
    scenario.instances["master"].parameters["encoder_resolution[1]"] = RESOLUTION
    return scenario


def test_int32_counts_through_a_scaled_channel_equal_the_quantized_position(flex1, tmp_path):
    """master.count[1] (Int32) * resolution -> controller.q_m[1] must reproduce the run where the
    quantized master.q[1] is connected directly (q = resolution * count by the encoder model)."""
    _, direct, _ = run_scenario(short(flex1), tmp_path / "direct")
    assert len(np.unique(direct["master.q[1]"])) > 10
    np.testing.assert_allclose(np.round(direct["master.q[1]"] / RESOLUTION) * RESOLUTION,
                               direct["master.q[1]"], rtol=0, atol=1e-12)   # really quantized
    from orchestrator.scenario import load_scenario
    routed = short(load_scenario(flex1.file))
    routed.write_csv = routed.write_plots = False
    routed.connections = [c for c in routed.connections if c.destination != "controller.q_m"]
    routed.channels = [ChannelSpec("scaled", ["master.count"], ["controller.q_m"], scale=RESOLUTION, where="test")]
    _, through_channel, _ = run_scenario(routed, tmp_path / "channel")
    for name in ("controller.e[1]", "controller.tau[1]", "slave.q[1]"):
        np.testing.assert_allclose(through_channel[name], direct[name], rtol=0, atol=1e-12, err_msg=name)


def test_delay_channel_on_the_real_loop_changes_the_result_by_the_delay(flex1, tmp_path):
    """A one-step delay on q_m: identical to a run whose controller sees q_m one step late,
    i.e. e differs from the direct run, and the delayed q_m equals the direct one shifted."""
    _, direct, _ = run_scenario(short(flex1, 0.5), tmp_path / "direct")
    from orchestrator.scenario import load_scenario
    delayed = short(load_scenario(flex1.file), 0.5)
    delayed.write_csv = delayed.write_plots = False
    delayed.connections = [c for c in delayed.connections if c.destination != "controller.q_m"]
    delayed.channels = [ChannelSpec("delay", ["master.q"], ["controller.q_m"], steps=1, where="test")]
    delayed.record = ["master.q", "controller.q_m", "controller.e", "slave.q"]
    _, late, _ = run_scenario(delayed, tmp_path / "late")
    # the master does not depend on the slave side: its q is the same, and q_m lags it by one step
    np.testing.assert_array_equal(late["master.q[1]"], direct["master.q[1]"])
    np.testing.assert_array_equal(late["controller.q_m[1]"][1:], late["master.q[1]"][:-1])
    assert np.max(np.abs(late["controller.e[1]"] - direct["controller.e[1]"])) > 1e-6


def test_can_section_without_an_adapter_is_a_clean_error(flex1, monkeypatch):
    monkeypatch.setattr(channel_module, "_SECTION_HOOKS", {})
    monkeypatch.setattr("importlib.import_module", lambda name: None)
    flex1.extra_sections = {"can": {"interface": "virtual"}}
    from orchestrator.execution import prepare
    with pytest.raises(ScenarioError, match=r"can: no adapter handles the \[can\] section"):
        prepare(flex1)


def test_can_section_hook_gets_the_table_and_replaces_connections(flex1, tmp_path, monkeypatch):
    seen = {}
    steps = []

    def hook(table, system, scenario):
        seen.update(table=table, step=scenario.step, instances=set(system.instances))
        return SectionChannels([DirectChannel(["master.q[1]"], ["controller.q_m[1]"])],
                               after_transfer=lambda n, t: steps.append(n))
    monkeypatch.setattr(channel_module, "_SECTION_HOOKS", {"can": hook})
    flex1.connections = [c for c in flex1.connections if c.destination != "controller.q_m"]
    flex1.extra_sections = {"can": {"interface": "virtual"}}
    flex1.stop_time, flex1.record_interval = 0.01, None
    result, memory, summary = run_scenario(flex1, tmp_path)
    assert result.completed
    assert seen == {"table": {"interface": "virtual"}, "step": 5e-4, "instances": {"master", "slave", "controller"}}
    assert steps == list(range(21))
    np.testing.assert_array_equal(memory["controller.e[1]"], memory["slave.q[1]"] - memory["master.q[1]"])


def test_delay_channel_fifo():
    channel = DelayChannel(["a.y"], ["b.u"], k=2)
    out = []
    for n in range(5):
        channel.send(n, 0.1 * n, [float(n)])
        out.append(channel.receive(n, 0.1 * n))
    assert out == [None, None, (0.0,), (1.0,), (2.0,)]
    with pytest.raises(ValueError):
        DelayChannel(["a"], ["b", "c"], 1)


def test_memory_recorder_grows_and_names():
    memory = MemoryRecorder()
    memory.start(["x", "y"], expected_rows=2)
    for n in range(5):
        memory.record(n, 0.5 * n, np.array([n, -n], dtype=float))
    np.testing.assert_array_equal(memory["y"], [0, -1, -2, -3, -4])
    np.testing.assert_array_equal(memory.time, [0, 0.5, 1.0, 1.5, 2.0])
    with pytest.raises(KeyError, match="'z' was not recorded"):
        memory["z"]


def test_csv_recorder_flushes_and_renames(tmp_path):
    csv = CsvRecorder(tmp_path, block_rows=3)
    csv.start(["a"], 10)
    for n in range(7):
        csv.record(n, n * 0.1, np.array([n * 1.0]))
    text = (tmp_path / "results.csv.tmp").read_text().splitlines()
    assert text[0] == "time,a" and len(text) == 1 + 6            # two full blocks already on disk
    assert not (tmp_path / "results.csv").exists()
    csv.finish()
    lines = (tmp_path / "results.csv").read_text().splitlines()
    assert len(lines) == 8 and lines[-1] == "0.60000000000000009,6"   # %.17g round-trips exactly
    assert float(lines[-1].split(",")[0]) == 6 * 0.1


def test_csv_recorder_failure_keeps_a_partial_file(tmp_path):
    (tmp_path / "results.csv").write_text("old complete run\n")
    csv = CsvRecorder(tmp_path, block_rows=100)
    csv.start(["a"], 10)
    csv.record(0, 0.0, np.array([1.0]))
    csv.fail(1, 0.1, "boom")
    assert not (tmp_path / "results.csv").exists()
    assert (tmp_path / "results.partial.csv").read_text().splitlines() == ["time,a", "0,1"]


class Terminal(io.StringIO):
    def __init__(self, tty):
        super().__init__()
        self.tty = tty

    def isatty(self):
        return self.tty


def test_progress_bar_only_on_a_terminal_and_after_the_delay():
    silent = Terminal(False)
    bar = ProgressBar(silent, delay=0.0)
    bar(5, 10)
    bar(10, 10)
    assert silent.getvalue() == ""
    quick = Terminal(True)
    bar = ProgressBar(quick, delay=3600.0)          # finishes "within a second": nothing shown
    bar(5, 10)
    bar(10, 10)
    assert quick.getvalue() == ""
    shown = Terminal(True)
    bar = ProgressBar(shown, delay=0.0, width=10)
    bar(5, 10)
    bar(10, 10)
    assert "[#####.....]  50.0%" in shown.getvalue() and shown.getvalue().endswith("\n")
    assert "100.0%" in shown.getvalue()
