"""Bus logs in python-can's formats, read back with python-can's readers; bad frames on the
bus (wrong length, foreign ids) are counted, never delivered."""
from __future__ import annotations

import can
import pytest

from can_harness import H, counts_at, run_virtual, section
from orchestrator.can import build_channels, parse
from orchestrator.can.bus import BusLog
from orchestrator.can.errors import BusOpenError


@pytest.mark.parametrize("suffix", [".asc", ".blf", ".log"])
def test_bus_log_holds_every_frame_sent(tmp_path, suffix):
    path = tmp_path / f"bus{suffix}"
    trace = run_virtual(section(duplicate=0.1, seed=4), 100, log=str(path))
    frames = [m for m in can.LogReader(str(path)) if not m.is_error_frame]
    sent = 100 + trace.stats["sender"]["injected"]["duplicated"]
    assert len(frames) == sent
    assert {m.arbitration_id for m in frames} == {0x101}
    assert all(len(m.data) == 8 for m in frames)


def test_log_suffix_is_checked(tmp_path):
    with pytest.raises(BusOpenError):
        BusLog(tmp_path / "bus.txt")


def test_wrong_length_and_foreign_frames_are_counted_not_delivered():
    sec = {**section(), "interface": "virtual", "channel": "logs-wrong-length"}
    channel, = build_channels(parse(sec, H), H)
    intruder = can.Bus(interface="virtual", channel="logs-wrong-length")
    try:
        channel.send(0, 0.0, counts_at(0, 2))
        assert channel.receive(0, 0.0) is not None
        intruder.send(can.Message(arbitration_id=0x101, data=bytes(7), is_extended_id=False))
        intruder.send(can.Message(arbitration_id=0x555, data=bytes(8), is_extended_id=False))
        assert channel.receive(1, H) is None
        stats = channel.statistics()["receiver"]
        assert stats["length_errors"] == 1 and stats["delivered"] == 1
        assert channel.transport.counts["foreign"] == 1
    finally:
        intruder.shutdown()
        channel.close()


def test_missing_interface_is_a_clear_error():
    sec = {**section(), "interface": "no_such_interface"}
    with pytest.raises(BusOpenError, match="no_such_interface"):
        build_channels(parse(sec, H), H)
