"""flex1 over FMI-LS-BUS (scenarios/flex1_lsbus.toml, flex1_lsbus_bus_fmu.toml): CanEncoderTx / CanEncoderRx
(fmus/dist/fmi3-lsbus, `make fmus`) on the integrated bus and on CanBusSimulation.fmu. References: the direct
flex1 run of the same quantized positions (orchestrator channels, no LS-BUS), the frame lengths of
lsbus_reference (ISO 11898-1, computed here from the logged frames' bytes), the seeded error draws."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT
from orchestrator.execution import run_scenario
from orchestrator.scenario import load_scenario

from lsbus_reference import classic_frame_bits, read_candump, splitmix_draws

H = 0.0005
R = 9.587379924285257e-05            # the encoders' resolution of flex1_lsbus.toml
COMPARED = ["master.q[1]", "slave.q[1]", "controller.q_m[1]", "controller.q_s[1]", "controller.tau[1]",
            "controller.e[1]"]


def lsbus_scenario(name: str, stop: float, **network):
    for fmu in ("CanEncoderTx", "CanEncoderRx", "CanBusSimulation"):
        if not (ROOT / "fmus" / "dist" / "fmi3-lsbus" / f"{fmu}.fmu").is_file():
            pytest.fail(f"fmus/dist/fmi3-lsbus/{fmu}.fmu is missing: run `make fmus` first")
    scenario = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    scenario.stop_time, scenario.record_interval = stop, None
    scenario.write_csv = scenario.write_plots = False
    scenario.extra_sections["lsbus"]["can1"].update(network)
    return scenario


def network(summary) -> dict:
    """The statistics of the network can1 in summary.json."""
    stats, = [c for c in summary["channels"] if c.get("network") == "can1"]
    return stats


def run(scenario, directory: Path, overrides=()):
    result, memory, summary = run_scenario(scenario, directory, list(overrides))
    assert result.completed, result.error
    return memory, summary


def test_an_ideal_bus_is_the_direct_run_of_the_quantized_positions(tmp_path):
    """CanEncoderTx builds its frame in the event at t_n from count(t_n) (the importer sets the inputs before it
    reads Tx_Data), an ideal bus (baud_rate = 0) delivers it at t_n: the run equals flex1 with the quantized
    positions wired directly (encoder_resolution, no channel, no delay), bit for bit."""
    over_bus, _ = run(lsbus_scenario("flex1_lsbus", 0.5, baud_rate=0), tmp_path / "lsbus")
    direct = load_scenario(ROOT / "scenarios" / "flex1.toml")
    direct.stop_time, direct.record_interval = 0.5, None
    direct.write_csv = direct.write_plots = False
    direct.record = COMPARED
    assert not direct.channels                   # master.q -> controller.q_m, slave.q -> controller.q_s
    quantized, _ = run(direct, tmp_path / "direct", [f"master.encoder_resolution[1]={R!r}",
                                                     f"slave.encoder_resolution[1]={R!r}"])
    assert len(np.unique(over_bus["controller.q_m[1]"])) > 20
    for name in COMPARED:
        assert np.array_equal(over_bus[name], quantized[name]), name


@pytest.fixture(scope="module")
def timed(tmp_path_factory):
    """flex1_lsbus at 500 kbit/s with a log, on the integrated bus and on CanBusSimulation.fmu."""
    out = tmp_path_factory.mktemp("flex1_lsbus")
    runs = {}
    for name in ("flex1_lsbus", "flex1_lsbus_bus_fmu"):
        memory, summary = run(lsbus_scenario(name, 0.05, log="bus.log"), out / name)
        runs[name] = memory, summary, read_candump(out / name / "bus.log")
    return runs


def test_each_frame_arrives_after_its_bit_length_the_lower_id_first(timed):
    _, summary, log = timed["flex1_lsbus"]
    baud = 500_000
    sent = [(t, i, d) for t, i, d, k in log if k == "T"]
    received = {(i, d): t for t, i, d, k in log if k == "R"}
    assert len(sent) == 2 * 101 and len(received) >= 2 * 100    # 2 frames at t = 0 and at the end of every step
    checked = 0
    for t, i, d in sent:
        if i != 0x101 or (i, d) not in received:
            continue
        other = next(d2 for t2, i2, d2 in sent if t2 == t and i2 == 0x102)
        first = classic_frame_bits(0x101, d) / baud                 # 0x101 wins the arbitration against 0x102
        assert received[(0x101, d)] == pytest.approx(t + first, abs=1e-6)       # (the log has microseconds)
        assert received[(0x102, other)] == pytest.approx(t + first + classic_frame_bits(0x102, other) / baud,
                                                         abs=1e-6)
        checked += 1
    assert checked >= 99
    assert network(summary)["frames"] == len(received)


def test_the_bus_fmu_gives_the_integrated_bus_delivery_times_and_results(timed):
    integrated, bus_fmu = timed["flex1_lsbus"], timed["flex1_lsbus_bus_fmu"]
    assert bus_fmu[2] == integrated[2]                               # every frame, same instants
    for name in integrated[0].names:
        if not name.startswith("lsbus.") and name in bus_fmu[0].names:
            assert np.array_equal(integrated[0][name], bus_fmu[0][name]), name
    for key in ("frames", "bus_errors"):
        assert network(bus_fmu[1])[key] == network(integrated[1])[key], key
    assert network(bus_fmu[1])["bus_load"] == pytest.approx(network(integrated[1])["bus_load"],
                                                                   rel=1e-12)


def test_bus_errors_and_a_silent_sender_give_the_counters_and_the_safe_behaviour(tmp_path):
    """tx_master left out of the network (a silent sender): rx_master times out, its fault puts the controller
    into its safe behaviour; tx_slave's frames meet seeded bus errors and are retransmitted."""
    baud, p, seed, stop = 500_000, 0.2, 11, 0.05
    scenario = lsbus_scenario("flex1_lsbus", stop, baud_rate=baud, error_probability=p, seed=seed, log="bus.log",
                              terminals=["rx_master.CanBus", "tx_slave.CanBus", "rx_slave.CanBus"])
    del scenario.instances["tx_master"]
    scenario.connections = [c for c in scenario.connections if "tx_master" not in (c.source + c.destination)]
    scenario.record = list(scenario.record) + ["tx_slave.bus_errors"]
    memory, summary = run(scenario, tmp_path)
    t = memory["time"]
    timeout = 0.005
    fault = memory["rx_master.fault"].astype(bool)
    assert not fault[t <= timeout - H / 2].any() and fault[t >= timeout + H].all()
    assert np.array_equal(memory["controller.sensor_fault"].astype(bool), fault)
    assert np.array_equal(memory["controller.safe_mode"].astype(bool), fault)
    assert memory["rx_master.received"][-1] == 0
    # the slave's frames: each attempt draws once; an error -> a retransmission right after the errored frame
    sent = [(ts, d) for ts, i, d, k in read_candump(tmp_path / "bus.log") if k == "T"]
    draws, free, errors, delivered = splitmix_draws(seed), 0.0, 0, 0
    for ts, d in sent:
        start = max(ts, free)
        for _ in range(16):
            free = start + classic_frame_bits(0x102, d) / baud
            if free > t[-1] + 1e-12:
                break
            if next(draws) >= p:
                delivered += 1
                break
            errors += 1
            start = free
    assert errors > 0
    assert network(summary)["bus_errors"] == errors
    assert memory["tx_slave.bus_errors"][-1] == errors
    assert memory["rx_slave.received"][-1] == delivered and memory["rx_slave.lost"][-1] == 0
