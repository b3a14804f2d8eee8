"""A hil node that stalls and catches up (issue 23): frames the others sent at later points wait in its inbox until
its own point (counted `early` per route), so the catch-up replays the causality of a run without the stall.

The receiving end of one route, in Python (route.CanChannel on a NodeTransport) and in C (can_node.c, unpaced,
an AF_UNIX socket pair: the harness of test_can_node_native.py), fed the same frames: the node is stopped for
100 periods at point 100 (as by SIGSTOP for 50 ms), then runs its points 101..199 back to back. The fact checked
is the frame each point delivers: the sample of that very point (the frames carry 1000 + 3 k counts for sample k).
"""
from __future__ import annotations

import can

from orchestrator.can.bus import NodeTransport, open_bus
from orchestrator.can.codec import codec_for
from orchestrator.can.route import CanChannel, message_spec
from test_can_node_native import SCALE, STEP, NodeUnderTest, both_receive, lib, route_config  # noqa: F401

STALL_AT, STALL = 100, 100           # points


def test_frames_from_later_points_wait_for_their_point(lib):  # noqa: F811
    route = route_config(max_age=1.0, timeout=1.0)      # the caught-up frames are old, still delivered
    codec = codec_for(message_spec(route))

    def frame(k: int) -> can.Message:
        data, _ = codec.encode([1000 + 3 * k], k % 256)
        return can.Message(arbitration_id=route.frame_id, data=data, is_fd=False, is_extended_id=False)

    steps, phase = 400, 0.4 * STEP
    feeder = can.Bus(interface="virtual", channel="early-test", receive_own_messages=False)
    transport = NodeTransport(open_bus("virtual", "early-test", True), node=2, frame_owner={(0x101, False): 1})
    python = CanChannel(route, transport, step_size=STEP, sends=False, receives=True, slack_periods=1,
                        sender_phase=0.0)
    native = NodeUnderTest(lib, route, sends=False, receives=True, steps=steps, own=False)
    try:
        for n in range(steps):
            if n < STALL_AT or n > STALL_AT + STALL:
                arriving, now = [frame(n)], n * STEP + phase
            elif n == STALL_AT:                     # woken late: everything the sender sent meanwhile is there
                arriving, now = [frame(k) for k in range(n, n + STALL + 1)], (n + STALL) * STEP + phase
            else:                                   # catching up, back to back
                arriving, now = [], (STALL_AT + STALL) * STEP + phase + (n - STALL_AT) * 1e-6
            got = both_receive(feeder, native, python, n, now, arriving)
            assert got is not None and round(got[0] / SCALE) == 1000 + 3 * n, n     # its own point's sample
        reference = python.statistics()["receiver"]
        assert native.state.statistics(0, {})["receiver"] == reference
        assert reference["early"] == STALL                  # each frame from a later point counted once
        assert reference["delivered"] == steps and reference["out_of_order"] == reference["duplicates"] == 0
        assert native.node.inbox_lost == 0
    finally:
        native.close()
        python.close()
        feeder.shutdown()
