"""Wall-clock pacing of one `orchestrator hil` node process, and the start handshake.

Start: every node repeats HELLO (a marker frame on `control_id`, see bus.MARKER) until the
leader (the smallest node id) has heard every peer; the leader then sends START carrying
the instant of step 0 (START_DELAY ahead) on time.monotonic(), in microseconds modulo 2**32.
The nodes of `orchestrator hil` run on one machine, so they share that clock and step 0
is the same instant in every node (frame ages are then true latencies). A node that hears
nobody within `peer_timeout` raises BarrierTimeoutError (the run fails with that message).

Pacing: communication point n starts at the absolute deadline t0 + n*h on
time.monotonic() (never accumulated sleeps): the node sleeps until it (clock_nanosleep under
time.sleep, timer slack lowered to 1 us with prctl), never spins, so two nodes on a 2-core
machine do not starve each other. `wait(n)` runs after the transfers of point n (the
orchestrator's after-transfer hook), so the FMUs step between the deadlines. Statistics: the
period between successive wake-ups (jitter = |period - h|), how late each wake-up was, the
work per point (wake-up to the end of its transfers), and deadline misses (a point whose work
ended after the next deadline), also as a fraction of the points.

Phase: the leader's points start at the deadlines, every other node's PHASE periods later, so
the frames the leader (the master's node in flex1 and cft4) sends at a point have arrived when
the other nodes read their inputs of that point (frame latency well under one period instead of
one period plus the transport). Frame ages are measured on the shared clock (origin = step 0).

The native hot path (can_node.c, see hil.py) paces the same way in C: `handshake()` here, then the C loop
sleeps to the same deadlines (clock_nanosleep TIMER_ABSTIME on CLOCK_MONOTONIC, the clock of
time.monotonic()) and fills `wake`, `work` and the miss count, so `statistics()` is the same.

Before step 0 `realtime_setup()` freezes and disables the garbage collector (no collection
pause inside the loop), asks for SCHED_FIFO (priority RT_PRIORITY) and mlockall, and reports
what was granted (summary.json, hil.nodes[].timing.realtime).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import time

import can
import numpy as np

from .bus import MARKER
from .errors import BarrierTimeoutError

HELLO, START = 1, 3          # marker kinds (bus.py uses 0 = STEP, 1 = HELLO, 2 = ACK)
START_DELAY = 0.2            # s from the leader's START to step 0
HELLO_EVERY = 0.02           # s between HELLO repeats
PHASE = 0.4                  # periods by which the non-leader nodes follow the leader
RT_PRIORITY = 10             # SCHED_FIFO priority asked for (1..99; the kernel's RT throttling still applies)
TIMER_SLACK_NS = 1000        # prctl(PR_SET_TIMERSLACK): how late the kernel may wake a sleeping node
PR_SET_TIMERSLACK, MCL_CURRENT, MCL_FUTURE = 29, 1, 2


def realtime_setup(fifo: bool = True) -> dict:
    """GC frozen and off, SCHED_FIFO, mlockall, fine timer slack: what was granted."""
    gc.collect()
    gc.freeze()
    gc.disable()
    granted = {"gc_frozen": True, "sched_fifo": False, "mlockall": False, "timer_slack_ns": None}
    if fifo and hasattr(os, "sched_setscheduler"):
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(RT_PRIORITY))
            granted["sched_fifo"] = True
        except OSError as error:
            granted["sched_fifo_error"] = error.strerror or str(error)
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            granted["mlockall"] = True
        else:
            granted["mlockall_error"] = os.strerror(ctypes.get_errno())
        if libc.prctl(PR_SET_TIMERSLACK, TIMER_SLACK_NS, 0, 0, 0) == 0:
            granted["timer_slack_ns"] = TIMER_SLACK_NS
    except (OSError, AttributeError) as error:
        granted["mlockall_error"] = str(error)
    return granted


def realtime_teardown(granted: dict) -> None:
    """Back to normal scheduling and memory (the node then writes its results)."""
    if granted.get("sched_fifo"):
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
    if granted.get("mlockall"):
        try:
            ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").munlockall()
        except (OSError, AttributeError):
            pass
    gc.enable()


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
        self.phase = 0.0 if node == self.leader else PHASE * step
        self.wake = np.full(total_steps + 1, np.nan)     # wake-up of point n, s after the origin
        self.work = np.full(total_steps + 1, np.nan)     # s from the wake-up of point n to the end of its transfers
        self.misses = 0
        self.started = False
        self.granted: dict = {}

    def clock(self) -> float:
        return time.monotonic() - self.origin

    # ----- start

    def handshake(self, bus: can.BusABC) -> None:
        """Real-time set-up, then the handshake (the native hot path, can_node.c, sleeps until step 0 itself).
        The set-up comes first: mlockall of a large process can take longer than START_DELAY."""
        self.granted = realtime_setup()
        self.origin = self._handshake(bus)
        self.started = True

    def start(self, bus: can.BusABC) -> None:
        """Handshake, real-time set-up, then sleep until step 0."""
        self.handshake(bus)
        self._sleep_until(self.origin + self.phase)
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

    @staticmethod
    def _sleep_until(when: float) -> None:
        remaining = when - time.monotonic()
        if remaining > 0:
            time.sleep(remaining)            # no spinning: the other node may need this core

    def wait(self, n: int) -> None:
        """After the transfers of point n: wait for the deadline of point n + 1."""
        now = time.monotonic()
        self.work[n] = now - self.origin - self.wake[n]
        if n >= self.total:
            realtime_teardown(self.granted)
            return
        deadline = self.origin + self.phase + (n + 1) * self.step
        if now > deadline:
            self.misses += 1
        else:
            self._sleep_until(deadline)
        self.wake[n + 1] = self.clock()

    def series(self) -> dict[str, np.ndarray]:
        """Per point: the periods between wake-ups and the work (s), for the histograms."""
        wake = self.wake[~np.isnan(self.wake)]
        return {"period": np.diff(wake), "work": self.work[~np.isnan(self.work)]}

    def statistics(self) -> dict:
        wake = self.wake[~np.isnan(self.wake)]
        periods = np.diff(wake)
        late = wake - self.phase - self.step * np.arange(len(wake))
        jitter = np.abs(periods - self.step)

        def stats(values: np.ndarray) -> dict:
            if len(values) == 0:
                return {"p50_us": None, "p99_us": None, "max_us": None}
            return {"p50_us": float(np.percentile(values, 50) * 1e6), "p99_us": float(np.percentile(values, 99) * 1e6),
                    "max_us": float(values.max() * 1e6)}
        work = self.work[~np.isnan(self.work)]
        return {"node": self.node, "period": self.step, "phase": self.phase, "points": int(len(wake)),
                "deadline_misses": self.misses, "missed_fraction": self.misses / max(1, len(wake) - 1),
                "period_jitter": stats(jitter), "wake_lateness": stats(late), "work": stats(work),
                "realtime": dict(self.granted)}
