"""Realtime mode: the channel reads a clock instead of the simulation time (wall clock in
`orchestrator hil`; a fake clock here, so the test does not depend on machine speed)."""
from __future__ import annotations

from can_harness import H, counts_at, section
from orchestrator.can import build_channels, parse


def test_realtime_receiver_uses_the_clock_and_tolerates_early_reads():
    now = [0.0]
    sec = {**section(timeout=5 * H), "interface": "virtual", "channel": "realtime-fake-clock", "mode": "realtime"}
    channel, = build_channels(parse(sec, H), H, clock=lambda: now[0])
    try:
        for k in range(200):
            # the sender runs a little late, the receiver reads slightly before the nominal time
            now[0] = k * H + 0.3 * H
            channel.send(k, k * H, counts_at(k, 2))
            now[0] = k * H - 0.2 * H if k else 0.0
            value = channel.receive(k, k * H)
            expected = [float(c) * s for c, s in zip(counts_at(k, 2), sec["route"][0]["scale"])]
            assert value == expected
        for k in range(200, 220):  # the sender stops: the flag rises after the timeout
            now[0] = k * H
            channel.receive(k, k * H)
        stats = channel.statistics()["receiver"]
        assert stats["delivered"] == 200 and stats["timeouts"] == 1
        assert channel.fault_outputs() == {"can.master_encoders.fault": 1.0}
    finally:
        channel.close()
