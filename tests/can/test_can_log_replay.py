"""Bus logs and DBC as a user reads them: frames a node sends are logged as transmitted (Tx in .asc, T in
candump -L, is_rx False), frames it receives as Rx; each DBC signal carries the unit of its scaled value
(rad, m) and its factor. Each log is replayed with `python -m can.player` onto a virtual bus and the frames
decoded with `python -m cantools decode` (the written DBC) give the recorded positions."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import can
import cantools
import numpy as np
import pytest

from can_harness import H, NODES, RECEIVER_NODE, SENDER_NODE, counts_at, section
from orchestrator.can import build_channels, finish_step, parse
from orchestrator.execution import run_scenario
from orchestrator.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
REPLAY = Path(__file__).with_name("replay_to_candump.py")
SIGNAL = re.compile(r"(Joint\d+): (\S+) (\S+)")


def scenario_with_log(tmp_path: Path, name: str, log: str) -> Path:
    text = (ROOT / "scenarios" / name).read_text(encoding="utf-8")
    text = re.sub(r'^mode = "lockstep".*$', f'mode = "lockstep"\nlog = "{log}"', text, count=1, flags=re.M)
    text = re.sub(r'^log = "".*$', "", text, flags=re.M)
    text = text.replace('fmu = "../fmus/', f'fmu = "{(ROOT / "fmus").as_posix()}/')
    for fmu in re.findall(r'fmu = "([^"]+)"', text):
        if not Path(fmu).is_file():
            pytest.fail(f"{fmu} is missing: run `make fmus` first")
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def replay_and_decode(log: Path, dbc: Path) -> list[tuple[str, dict[str, tuple[float, str]]]]:
    """(message name, {signal: (value, unit)}) per frame, from can.player | cantools decode."""
    replayed = subprocess.run([sys.executable, str(REPLAY), str(log)], capture_output=True, text=True,
                              timeout=120, check=True).stdout
    decoded = subprocess.run([sys.executable, "-m", "cantools", "decode", "--single-line", str(dbc)],
                             input=replayed, capture_output=True, text=True, timeout=120, check=True).stdout
    frames = []
    for line in decoded.splitlines():
        _, _, message = line.partition(" :: ")
        name, _, body = message.partition("(")
        frames.append((name, {s: (float(v), u.rstrip(",)")) for s, v, u in SIGNAL.findall(body)}))
    assert len(frames) == len(replayed.splitlines())
    return frames


def run_logged(tmp_path: Path, name: str, suffix: str, stop: float):
    scenario = load_scenario(scenario_with_log(tmp_path, name, f"bus{suffix}"))
    scenario.stop_time, scenario.record_interval = stop, None
    scenario.write_csv = scenario.write_plots = False
    result, memory, _ = run_scenario(scenario, tmp_path / "out")
    assert result.completed, result.error
    return memory, tmp_path / "out" / f"bus{suffix}", tmp_path / "out" / "bus.dbc"


@pytest.mark.parametrize("suffix", [".asc", ".blf", ".log"])
def test_flex1_log_is_tx_and_replays_to_the_recorded_positions_in_rad(tmp_path, suffix):
    memory, log, dbc = run_logged(tmp_path, "flex1_can.toml", suffix, 0.05)
    frames = list(can.LogReader(str(log)))
    assert len(frames) == 2 * len(memory.time) and not any(m.is_rx for m in frames)
    text = log.read_bytes()
    if suffix == ".log":
        lines = text.decode().splitlines()
        assert all(line.endswith(" T") for line in lines) and not any(line.endswith(" R") for line in lines)
    elif suffix == ".asc":
        assert b" Tx " in text and b" Rx " not in text
    decoded = replay_and_decode(log, dbc)
    for route, source in (("master_encoders", "master.q[1]"), ("slave_encoders", "slave.q[1]")):
        values = [signals["Joint1"] for name, signals in decoded if name == route]
        assert {unit for _, unit in values} == {"rad"}
        assert np.array_equal([v for v, _ in values], memory[source])   # repr() of the float round-trips


def test_cft4_fd_log_replays_in_metres_and_radians(tmp_path):
    memory, log, dbc = run_logged(tmp_path, "cft4_can.toml", ".log", 0.02)
    assert all(m.is_fd and not m.is_rx and len(m.data) == 64 for m in can.LogReader(str(log)))
    database = cantools.database.load_file(str(dbc))
    message = database.get_message_by_name("master_encoders")
    assert [s.unit for s in message.signals[:4]] == ["m", "rad", "rad", "rad"]
    resolution = [message.get_signal_by_name(f"Joint{j}").scale for j in range(1, 5)]
    decoded = [signals for name, signals in replay_and_decode(log, dbc) if name == "master_encoders"]
    assert len(decoded) == len(memory.time)
    for j in range(1, 5):
        assert np.array_equal([s[f"Joint{j}"][0] for s in decoded], memory[f"master.q[{j}]"])
        comment = message.get_signal_by_name(f"Joint{j}").comment
        assert f"factor {resolution[j - 1]!r} ({'m' if j == 1 else 'rad'} per count)" in comment, comment


def test_a_receiving_node_logs_rx_and_the_sender_tx(tmp_path):
    sec = {**section(), "interface": "virtual", "channel": "log-direction"}
    config = parse(sec, H)
    sender, = build_channels(config, H, nodes=NODES, node=SENDER_NODE, log_path=str(tmp_path / "tx.asc"))
    receiver, = build_channels(config, H, nodes=NODES, node=RECEIVER_NODE, log_path=str(tmp_path / "rx.asc"))
    for k in range(20):
        sender.send(k, k * H, counts_at(k, 2))
        finish_step([sender], k, k * H)
        receiver.receive(k, k * H)
        finish_step([receiver], k, k * H)
    assert receiver.statistics()["receiver"]["delivered"] == 20
    sender.close()
    receiver.close()
    sent, received = list(can.LogReader(str(tmp_path / "tx.asc"))), list(can.LogReader(str(tmp_path / "rx.asc")))
    assert len(sent) == len(received) == 20
    assert not any(m.is_rx for m in sent) and all(m.is_rx for m in received)
    assert [bytes(m.data) for m in sent] == [bytes(m.data) for m in received]
