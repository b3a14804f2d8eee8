"""The integrated bus of the LS-BUS importer (composition 3: the C timing model of src_c/lsbus through _clib) on
the LsNode test FMUs. References computed here, independently of the C model: the bit length of each classic
frame from the ISO 11898-1 layout (CRC-15, dynamic stuff bits), arbitration by identifier, the error draws of
splitmix64 of the seed."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import ROOT
from orchestrator.execution import run_scenario
from orchestrator.scenario import load_scenario

from lsbus_reference import classic_frame_bits, splitmix_draws

STEP, STOP = 0.001, 0.01


def fmu(name: str) -> str:
    path = ROOT / "build" / "test_fmus" / "fmi3" / f"{name}.fmu"
    if not path.is_file():
        pytest.fail(f"{path.relative_to(ROOT)} is missing: run `make test-fmus` first")
    return path.as_posix()


@pytest.fixture(autouse=True)
def native_library():
    from orchestrator import _clib
    if _clib.lsbus_library() is None:
        pytest.fail("build/native/libstepper.so is missing: run `make native` first")


def test_the_reference_bit_length_of_a_known_frame():
    # id 0x000, no data: SOF..DLC = 19 dominant bits and the CRC-15 of zeros, 15 more: 34 zeros, a recessive
    # stuff bit after every 5 of them (the stuff bit starts the next run): 6; 34 + 6 + 13 = 53
    assert classic_frame_bits(0x000, b"") == 53


# ---------------------------------------------------------------- runs

def run(tmp_path, network: str, nodes: str):
    path = tmp_path / "bus.toml"
    path.write_text(f'''name = "lsbus_bus"
[algorithm]
step = {STEP}
stop_time = {STOP}
[instances.src]
fmu = "{fmu("Terminator")}"
[instances.src.parameters]
t_end = 100.0
{nodes}
{network}
''')
    scenario = load_scenario(path)
    scenario.write_plots = False
    result, memory, summary = run_scenario(scenario, tmp_path / "out")
    assert result.completed, result.error
    return memory, summary


def node(name: str, frame_id: int = 0x101, send: bool = True, rx_id: int = -1, driven: bool = True) -> str:
    text = (f'[instances.{name}]\nfmu = "{fmu("LsNode")}"\n[instances.{name}.parameters]\n'
            f'frame_id = {frame_id}\nrx_id = {rx_id}\nsend = {"true" if send else "false"}\nperiod = {STEP}\n')
    if driven:
        text += f'[[connections]]\nfrom = "src.steps"\nto = "{name}.value"\n'
    return text


def value_bytes(v: int) -> bytes:
    return int(v).to_bytes(4, "little", signed=True)


def test_delivery_times_are_the_frame_lengths_and_arbitration_follows_the_ids(tmp_path):
    baud = 500_000
    nodes = node("a", 0x101) + node("c", 0x0F0) + node("b", send=False, rx_id=0x101, driven=False) + \
        node("d", send=False, rx_id=0x0F0, driven=False)
    memory, summary = run(tmp_path, f'[lsbus.can1]\nterminals = ["a.CanBus", "c.CanBus", "b.CanBus", "d.CanBus"]\n'
                                     f'baud_rate = {baud}\n', nodes)
    t, steps = memory["time"], memory["src.steps"]
    for n in range(2, len(t)):
        sent_at, value = t[n - 1], steps[n - 1]       # both frames of point n-1 are on the bus before point n
        first = classic_frame_bits(0x0F0, value_bytes(value)) / baud       # 0x0F0 wins the arbitration
        second = classic_frame_bits(0x101, value_bytes(value)) / baud      # then 0x101, right after it
        assert memory["d.rx_time"][n] == pytest.approx(sent_at + first, abs=1e-12)
        assert memory["b.rx_time"][n] == pytest.approx(sent_at + first + second, abs=1e-12)
        assert memory["b.received_value"][n] == value and memory["d.received_value"][n] == value
    # a and c send at every point after the first; those of the last point are still on the bus at the end
    assert summary["channels"][0]["frames"] == 2 * (len(t) - 2)
    assert memory["a.confirmed"][-1] == len(t) - 2     # every delivered frame of a confirmed to a
    busy = sum(classic_frame_bits(i, value_bytes(v)) for v in steps[1:-1] for i in (0x0F0, 0x101)) / baud
    assert summary["channels"][0]["bus_load"] == pytest.approx(busy / t[-1], rel=1e-9)


def test_an_ideal_bus_delivers_at_the_point_of_sending(tmp_path):
    nodes = node("a", 0x101) + node("b", send=False, driven=False)
    memory, _ = run(tmp_path, '[lsbus.can1]\nterminals = ["a.CanBus", "b.CanBus"]\nbaud_rate = 0\n', nodes)
    assert np.array_equal(memory["b.received_value"], memory["src.steps"])
    assert np.array_equal(memory["b.received"], np.maximum(np.arange(len(memory["time"])), 0))


def test_bus_errors_follow_the_seeded_draws(tmp_path):
    baud, p, seed = 500_000, 0.3, 7
    nodes = node("a", 0x101) + node("b", send=False, driven=False)
    memory, summary = run(tmp_path, f'[lsbus.can1]\nterminals = ["a.CanBus", "b.CanBus"]\nbaud_rate = {baud}\n'
                                     f'error_probability = {p}\nseed = {seed}\n', nodes)
    t, steps = memory["time"], memory["src.steps"]
    draws = splitmix_draws(seed)
    end = t[-1]
    free, errors, delivered = 0.0, 0, []           # one sender: its frames one after the other, each attempt a draw
    for k in range(1, len(t) - 1):                 # a sends at every point after the first
        start = max(t[k], free)
        duration = classic_frame_bits(0x101, value_bytes(steps[k])) / baud
        for attempt in range(16):
            free = start + duration
            if next(draws) >= p:
                delivered.append(free)
                break
            errors += free <= end + 1e-12          # a bus error is reported at the end of its attempt
            start = free
    assert summary["channels"][0]["bus_errors"] == errors > 0
    assert memory["a.bus_errors"][-1] == errors and memory["b.bus_errors"][-1] == errors
    assert memory["b.received"][-1] == sum(d <= end + 1e-12 for d in delivered)
