"""Wall-clock pacing of one `orchestrator hil` node process, and the start handshake.

Start: every node repeats HELLO (a marker frame on `control_id`, see bus.MARKER) until the
leader (the smallest node id) has heard every peer; the leader then sends START carrying
the instant of step 0 (START_DELAY ahead) on time.monotonic(), in microseconds modulo 2**32.
The nodes of `orchestrator hil` run on one machine, so they share that clock and step 0
is the same instant in every node (frame ages are then true latencies). A node that hears
nobody within `peer_timeout` raises BarrierTimeoutError (the run fails with that message).

Pacing: communication point n starts at the absolute deadline t0 + n*h on
time.monotonic() (never accumulated sleeps): sleep until SPIN_MARGIN before it, then spin.
`wait(n)` runs after the transfers of point n (the orchestrator's after-transfer hook), so
the FMUs step between the deadlines. Statistics: the period between successive wake-ups
(jitter = |period - h|), how late each wake-up was, and deadline misses (a point whose work
ended after the next deadline).
"""
from __future__ import annotations

import time

import can
import numpy as np

from .bus import MARKER
from .errors import BarrierTimeoutError

HELLO, START = 1, 3          # marker kinds (bus.py uses 0 = STEP, 1 = HELLO, 2 = ACK)
START_DELAY = 0.2            # s from the leader's START to step 0
HELLO_EVERY = 0.02           # s between HELLO repeats
SPIN_MARGIN = 2e-4           # s before a deadline where sleeping stops and spinning starts


WRAP_MASK = 0xFFFFFFFF       # START carries microseconds modulo 2**32 (71 minutes)


def _unwrap_instant(wrapped_us: int, now: float) -> float:
    """The instant (s, time.monotonic()) nearest to `now` whose microseconds modulo 2**32 are `wrapped_us`."""
    now_us = int(round(now * 1e6))
    delta = (wrapped_us - now_us) & WRAP_MASK
    if delta > WRAP_MASK // 2:
        delta -= WRAP_MASK + 1
    return (now_us + delta) * 1e-6


def _marker(control_id: int, node: int, kind: int, value: int = 0) -> can.Message:
    return can.Message(arbitration_id=control_id, is_extended_id=control_id > 0x7FF,
                       data=MARKER.pack(node, kind, value))


class Pacer:
    def __init__(self, step: float, total_steps: int, node: int, nodes: tuple[int, ...], control_id: int,
                 peer_timeout: float) -> None:
        self.step, self.total, self.node = step, total_steps, node
        self.peers = frozenset(nodes) - {node}
        self.leader = min(nodes)
        self.control_id, self.peer_timeout = control_id, peer_timeout
        self.origin = 0.0
        self.wake = np.full(total_steps + 1, np.nan)     # wake-up of point n, s after the origin
        self.misses = 0
        self.started = False

    def clock(self) -> float:
        return time.monotonic() - self.origin

    # ----- start

    def start(self, bus: can.BusABC) -> None:
        """Handshake, then sleep until step 0."""
        self.origin = self._handshake(bus)
        self._sleep_until(self.origin)
        self.wake[0] = self.clock()
        self.started = True

    def _handshake(self, bus: can.BusABC) -> float:
        deadline = time.monotonic() + self.peer_timeout
        heard: set[int] = set()
        next_hello = 0.0
        while True:
            now = time.monotonic()
            if now > deadline:
                missing = sorted(self.peers - heard) if self.node == self.leader else [self.leader]
                raise BarrierTimeoutError(f"node {self.node}: no answer from peer node(s) {missing} within "
                                          f"{self.peer_timeout:g} s (is the other side running?)")
            if now >= next_hello:
                bus.send(_marker(self.control_id, self.node, HELLO))
                next_hello = now + HELLO_EVERY
            msg = bus.recv(timeout=0.005)
            if msg is None or msg.arbitration_id != self.control_id or len(msg.data) != MARKER.size:
                continue
            sender, kind, value = MARKER.unpack(bytes(msg.data))
            if sender == self.node:
                continue
            if self.node != self.leader and kind == START:
                return _unwrap_instant(value, time.monotonic())
            if self.node == self.leader and kind == HELLO:
                heard.add(sender)
                if heard >= self.peers:
                    return self._announce_start(bus)

    def _announce_start(self, bus: can.BusABC) -> float:
        """Leader: START three times, so one lost frame does not matter."""
        origin = time.monotonic() + START_DELAY
        for _ in range(3):
            bus.send(_marker(self.control_id, self.node, START, int(round(origin * 1e6)) & WRAP_MASK))
            time.sleep(0.002)
        return origin

    # ----- pacing

    def _sleep_until(self, when: float) -> None:
        remaining = when - time.monotonic()
        if remaining > SPIN_MARGIN:
            time.sleep(remaining - SPIN_MARGIN)
        while time.monotonic() < when:
            pass

    def wait(self, n: int) -> None:
        """After the transfers of point n: wait for the deadline of point n + 1."""
        if n >= self.total:
            return
        deadline = self.origin + (n + 1) * self.step
        if time.monotonic() > deadline:
            self.misses += 1
        else:
            self._sleep_until(deadline)
        self.wake[n + 1] = self.clock()

    def statistics(self) -> dict:
        wake = self.wake[~np.isnan(self.wake)]
        periods = np.diff(wake)
        late = wake - self.step * np.arange(len(wake))
        jitter = np.abs(periods - self.step)

        def stats(values: np.ndarray) -> dict:
            if len(values) == 0:
                return {"p50_us": None, "p99_us": None, "max_us": None}
            return {"p50_us": float(np.percentile(values, 50) * 1e6), "p99_us": float(np.percentile(values, 99) * 1e6),
                    "max_us": float(values.max() * 1e6)}
        return {"node": self.node, "period": self.step, "points": int(len(wake)),
                "deadline_misses": self.misses, "period_jitter": stats(jitter), "wake_lateness": stats(late)}
