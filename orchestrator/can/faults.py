"""Seeded fault injection on frames, in the clock of the run (simulation time in lockstep).

Per submitted frame the injector draws one row ``u = rng.random(6)`` from
``numpy.random.default_rng(seed)`` (always six numbers, whatever is decided, so a run
can be replayed) and applies, in this order:

    drop       u[0] < drop        the frame never reaches the wire
    corrupt    u[3] < corrupt     one bit flipped: bit floor(u[5] * 8 * len) (after the CRC
                                  was computed; CRC-8 detects every single-bit error)
    delay      due = now + latency + u[4] * jitter
    duplicate  u[1] < duplicate   a second copy with the same due time
    reorder    u[2] < reorder     held back and sent right after the next frame; a frame
                                  is not reordered while another one is held

Frames sampled inside a `silent` window [start, end) are not sent (a silent sender).
`release(now)` returns the frames whose due time has come, in (due, submission) order.
"""
from __future__ import annotations

import dataclasses
import heapq
from collections.abc import Sequence

import numpy as np

TIME_EPS = 1e-9  # s: a due time within this of a communication point counts as reached
DRAW_BLOCK = 1024   # rows drawn at once (numpy fills them in the order single calls would)
INJECTED = ("submitted", "dropped", "corrupted", "duplicated", "reordered", "silenced")   # FaultInjector.counts


@dataclasses.dataclass(frozen=True)
class FaultSpec:
    latency: float = 0.0
    jitter: float = 0.0
    drop: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    corrupt: float = 0.0
    seed: int = 1
    silent: tuple[tuple[float, float], ...] = ()


@dataclasses.dataclass(frozen=True)
class WireFrame:
    """A frame on its way: payload plus the identity of the sample it carries."""

    frame_id: int
    data: bytes
    fd: bool
    sample_time: float
    extended: bool = False   # 29-bit identifier


class FaultInjector:
    """Applies a FaultSpec to a stream of frames; counts what it did."""

    def __init__(self, spec: FaultSpec) -> None:
        self.spec = spec
        self.rng = np.random.default_rng(spec.seed)
        self._draws = np.zeros((0, 6))      # rows drawn ahead in blocks: the same stream as rng.random(6) per frame
        self._next = 0
        self._queue: list[tuple[float, int, WireFrame]] = []
        self._order = 0
        self._held: WireFrame | None = None
        self._held_due = 0.0
        self.counts = dict.fromkeys(INJECTED, 0)

    def _push(self, due: float, frame: WireFrame) -> None:
        heapq.heappush(self._queue, (due, self._order, frame))
        self._order += 1

    def submit(self, frame: WireFrame, now: float) -> None:
        spec = self.spec
        self.counts["submitted"] += 1
        if self._next >= len(self._draws):
            self._draws, self._next = self.rng.random((DRAW_BLOCK, 6)).tolist(), 0
        u = self._draws[self._next]
        self._next += 1
        if any(start <= now < end for start, end in spec.silent):
            self.counts["silenced"] += 1
            return
        if u[0] < spec.drop:
            self.counts["dropped"] += 1
            return
        if u[3] < spec.corrupt:
            data = bytearray(frame.data)
            bit = min(int(u[5] * 8 * len(data)), 8 * len(data) - 1)
            data[bit // 8] ^= 1 << (bit % 8)
            frame = dataclasses.replace(frame, data=bytes(data))
            self.counts["corrupted"] += 1
        due = now + spec.latency + u[4] * spec.jitter
        copies = 2 if u[1] < spec.duplicate else 1
        self.counts["duplicated"] += copies - 1
        if self._held is not None:
            for _ in range(copies):
                self._push(due, frame)
            self._push(max(due, self._held_due), self._held)
            self._held = None
            return
        if u[2] < spec.reorder:
            self.counts["reordered"] += 1
            self._held, self._held_due = frame, due
            copies -= 1  # the duplicate (if any) goes out now, the original later
        for _ in range(copies):
            self._push(due, frame)

    def release(self, now: float) -> list[WireFrame]:
        out = []
        queue = self._queue
        while queue and queue[0][0] <= now + TIME_EPS:
            out.append(heapq.heappop(queue)[2])
        return out

    def pending(self) -> int:
        return len(self._queue) + (self._held is not None)

    # ----- checkpoints: the generator, the rows drawn ahead, the frames in flight (heap order) and held back
    def checkpoint_state(self) -> dict:
        return {"rng": self.rng.bit_generator.state, "draws": np.array(self._draws, dtype=float).reshape(-1, 6),
                "next": self._next, "queue": [[due, order, wire_state(f)] for due, order, f in self._queue],
                "order": self._order, "held": None if self._held is None else wire_state(self._held),
                "held_due": self._held_due, "counts": dict(self.counts)}

    def restore_state(self, state: dict) -> None:
        self.rng.bit_generator.state = state["rng"]
        self._draws, self._next = state["draws"].tolist(), int(state["next"])
        self._queue = [(float(due), int(order), wire_frame(f)) for due, order, f in state["queue"]]
        self._order = int(state["order"])
        self._held = None if state["held"] is None else wire_frame(state["held"])
        self._held_due = float(state["held_due"])
        self.counts = {k: int(state["counts"][k]) for k in INJECTED}


def wire_state(frame) -> list:
    """A WireFrame (or bus.ReceivedFrame: the same fields) as checkpoint values."""
    return [frame.frame_id, bytes(frame.data), frame.fd,
            frame.sample_time if isinstance(frame, WireFrame) else frame.receive_time, frame.extended]


def wire_frame(values: list, kind=None):
    frame_id, data, fd, time, extended = values
    return (kind or WireFrame)(int(frame_id), bytes(data), bool(fd), float(time), bool(extended))



def percentiles(values: Sequence[float]) -> dict[str, float]:
    """p50, p99, max of `values` (NaN when empty)."""
    if len(values) == 0:
        return {"p50": float("nan"), "p99": float("nan"), "max": float("nan")}
    arr = np.asarray(values, dtype=float)
    return {"p50": float(np.percentile(arr, 50)), "p99": float(np.percentile(arr, 99)), "max": float(arr.max())}
