"""python-can buses by interface name, transports that drain them, bus logs.

Lockstep: no listener threads. Frames are sent at communication points (timestamped with
the run's clock) and the bus is drained with ``recv(timeout=0)``. Across processes (for
example udp_multicast) a `BarrierTransport` adds a step marker frame after each
communication point so the receiving side knows it has everything of that step.
"""
from __future__ import annotations

import abc
import collections
import dataclasses
import os
import socket
import struct
import time
from collections.abc import Iterable, Mapping

import can

from .errors import BarrierTimeoutError, BusOpenError
from .faults import WireFrame

LOG_SUFFIXES = (".asc", ".blf", ".log")  # python-can writers: ASC, BLF, candump -L
MARKER = struct.Struct("<BBxxI")         # node id, kind, step
STEP, HELLO, ACK = 0, 1, 2              # marker kinds


ALLOW_HOST_MULTICAST = "ROBOSYNC_ALLOW_HOST_MULTICAST"


def _require_loopback_only_namespace() -> None:
    """udp_multicast is opened only in a network namespace whose only active interface is loopback (spec can.md:
    `unshare --net sh -c 'ip link set lo up; ip route add 224.0.0.0/4 dev lo; ...'`), unless the user sets
    ROBOSYNC_ALLOW_HOST_MULTICAST=1 deliberately."""
    if os.environ.get(ALLOW_HOST_MULTICAST) == "1":
        return
    active = []
    for _, name in socket.if_nameindex():
        try:
            with open(f"/sys/class/net/{name}/operstate") as f:
                state = f.read().strip()
        except OSError:
            state = "unknown"
        if name != "lo" and state != "down":
            active.append(name)
    if active:
        raise BusOpenError(f"refusing to open udp_multicast: this network namespace has active interfaces "
                           f"{', '.join(active)}; run inside a loopback-only namespace (unshare --net, see README) "
                           f"or set {ALLOW_HOST_MULTICAST}=1")


def open_bus(interface: str, channel: str, fd: bool, options: Mapping[str, object] | None = None) -> can.BusABC:
    """`can.Bus(interface=..., channel=..., fd=..., **options)`, with a clear error."""
    kwargs = dict(options or {})
    if interface == "udp_multicast":
        _require_loopback_only_namespace()
        kwargs.setdefault("hop_limit", 0)                # frames never leave this host
    if interface == "virtual":
        kwargs.setdefault("receive_own_messages", True)  # in-process lockstep reads its own frames
        kwargs.setdefault("preserve_timestamps", True)   # keep the run's clock on the frames
    try:
        return can.Bus(interface=interface, channel=channel, fd=fd, **kwargs)
    except (can.CanError, OSError, ImportError, ValueError, TypeError, NotImplementedError) as exc:
        raise BusOpenError(f"cannot open CAN interface {interface!r} channel {channel!r}: "
                           f"{type(exc).__name__}: {exc}") from exc


class BusLog:
    """Writes frames with python-can's writer for the file suffix (.asc, .blf, .log)."""

    def __init__(self, path: str | os.PathLike) -> None:
        path = os.fspath(path)
        if not path.lower().endswith(LOG_SUFFIXES):
            raise BusOpenError(f"bus log {path!r}: suffix must be one of {', '.join(LOG_SUFFIXES)}")
        directory = os.path.dirname(path)
        if directory:
            os.makedirs(directory, exist_ok=True)
        self.path = path
        self._writer = can.Logger(path)
        self.frames = 0

    def write(self, message: can.Message) -> None:
        self._writer.on_message_received(message)
        self.frames += 1

    def close(self) -> None:
        self._writer.stop()


FrameKey = tuple[int, bool]   # (arbitration id, extended): the identity frames are dispatched by


@dataclasses.dataclass(frozen=True)
class ReceivedFrame:
    frame_id: int
    data: bytes
    fd: bool
    receive_time: float
    extended: bool = False


class Transport(abc.ABC):
    """One bus shared by the routes of a process; dispatches received frames by id.

    Template method: `poll()` reads pending messages with `_collect()` (the subclass's
    way of knowing it has everything for this step), logs and dispatches them by
    (id, extended flag): a 29-bit frame 0x101 is not the 11-bit route 0x101 (it is
    `foreign`); the receiving route then checks the FD flag and the length.
    """

    def __init__(self, bus: can.BusABC, log: BusLog | None = None) -> None:
        self.bus = bus
        self.log = log
        self._inboxes: dict[FrameKey, list[collections.deque[ReceivedFrame]]] = {}   # one per receiving route
        self._tx_ids: set[FrameKey] = set()
        self.counts = {"sent": 0, "received": 0, "foreign": 0, "send_errors": 0}
        self._users = 0
        self._closed = False

    def acquire(self) -> None:
        """One more user (a channel); `release()` by the last one closes the bus."""
        self._users += 1

    def register(self, rx_id: FrameKey | None = None, tx_id: FrameKey | None = None) -> collections.deque[ReceivedFrame] | None:
        """Register a route's (id, extended) keys; returns the inbox of `rx_id`."""
        if tx_id is not None:
            self._tx_ids.add(tx_id)
        if rx_id is None:
            return None
        inbox: collections.deque[ReceivedFrame] = collections.deque()
        self._inboxes.setdefault(rx_id, []).append(inbox)   # a broadcast frame reaches every receiving route
        return inbox

    def transmit(self, frames: Iterable[WireFrame], now: float) -> None:
        for frame in frames:
            msg = can.Message(arbitration_id=frame.frame_id, data=frame.data, is_fd=frame.fd,
                              bitrate_switch=frame.fd, is_extended_id=frame.extended, timestamp=now,
                              is_rx=False)   # logged as transmitted (Tx in .asc, T in candump)
            try:
                self.bus.send(msg)
            except can.CanError:
                self.counts["send_errors"] += 1  # a full tx queue loses the frame, counted
                continue
            self.counts["sent"] += 1
            if self.log is not None:
                self.log.write(msg)
            self._sent(frame, now)

    def _sent(self, frame: WireFrame, now: float) -> None:
        """A frame went out (subclasses may deliver it locally)."""

    def poll(self, step: int, now: float) -> None:
        for msg in self._collect(step):
            if msg.is_error_frame or msg.is_remote_frame:
                self.counts["foreign"] += 1
                continue
            key = (msg.arbitration_id, bool(msg.is_extended_id))
            inboxes = self._inboxes.get(key)
            if inboxes is None:
                if not self._is_control(msg):
                    self.counts["foreign"] += 1
                continue
            self.counts["received"] += 1
            frame = ReceivedFrame(msg.arbitration_id, bytes(msg.data), bool(msg.is_fd), now, key[1])
            for inbox in inboxes:
                inbox.append(frame)
            if self.log is not None and key not in self._tx_ids:
                msg.timestamp = now
                msg.is_rx = True
                self.log.write(msg)

    def end_step(self, step: int) -> None:
        """Called once the sends of communication point `step` are done."""

    def finish_step(self, step: int, now: float) -> None:
        """End of communication point `step` (call once per transport and step)."""
        self.end_step(step)

    def _is_control(self, msg: can.Message) -> bool:
        return False

    @abc.abstractmethod
    def _collect(self, step: int) -> list[can.Message]:
        """Messages available for communication point `step`."""

    def _drain(self) -> list[can.Message]:
        out = []
        recv = self.bus.recv
        while (msg := recv(timeout=0)) is not None:
            out.append(msg)
        return out

    # ----- checkpoints (lockstep in one process): the counters and the frames still on the bus
    def checkpoint_state(self) -> dict:
        """Read without losing them: what is on the bus is drained and sent again, in its order."""
        pending = self._drain()
        for msg in pending:
            self.bus.send(msg)
        return {"counts": dict(self.counts), "pending": [_message_state(m) for m in pending]}

    def restore_state(self, state: dict) -> None:
        self._drain()                                 # (a fresh bus: nothing of this process's own)
        self.counts = {k: int(state["counts"][k]) for k in self.counts}
        for values in state["pending"]:
            self.bus.send(_message(values))

    def release(self) -> None:
        """A route is done; the last one closes the bus and the log."""
        self._users -= 1
        if self._users <= 0:
            self.close()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self.bus.shutdown()
        finally:
            if self.log is not None:
                self.log.close()


def _message_state(msg: can.Message) -> list:
    return [msg.arbitration_id, bool(msg.is_extended_id), bool(msg.is_fd), bool(msg.bitrate_switch), bytes(msg.data),
            float(msg.timestamp), bool(msg.is_error_frame), bool(msg.is_remote_frame)]


def _message(values: list) -> can.Message:
    frame_id, extended, fd, brs, data, timestamp, error, remote = values
    return can.Message(arbitration_id=int(frame_id), is_extended_id=bool(extended), is_fd=bool(fd),
                       bitrate_switch=bool(brs), data=bytes(data), timestamp=float(timestamp),
                       is_error_frame=bool(error), is_remote_frame=bool(remote), is_rx=False)


class DrainTransport(Transport):
    """Whatever has arrived: recv(timeout=0) until empty (lockstep in one process, realtime)."""

    def _collect(self, step: int) -> list[can.Message]:
        return self._drain()


class NodeTransport(DrainTransport):
    """Whatever has arrived, in one node of several (orchestrator hil, real time): a route whose both ends
    live in this node gets its frames at once (not a period later through the interface's loopback), and
    the looped-back copies of this node's own frames are dropped."""

    def __init__(self, bus: can.BusABC, log: BusLog | None = None, *, node: int,
                 frame_owner: Mapping[FrameKey, int]) -> None:
        super().__init__(bus, log)
        self.node = node
        self.frame_owner = dict(frame_owner)

    def _sent(self, frame: WireFrame, now: float) -> None:
        key = (frame.frame_id, frame.extended)
        inboxes = self._inboxes.get(key)
        if inboxes is not None:
            self.counts["received"] += 1
            for inbox in inboxes:
                inbox.append(ReceivedFrame(frame.frame_id, frame.data, frame.fd, now, frame.extended))

    def _collect(self, step: int) -> list[can.Message]:
        return [m for m in self._drain()
                if self.frame_owner.get((m.arbitration_id, bool(m.is_extended_id))) != self.node]


class BarrierTransport(Transport):
    """Lockstep across processes: each node sends a marker (its id, the step) after its
    sends of a step; `poll(step)` waits until every peer's marker of that step arrived.

    A peer's frames are FIFO, so whatever a peer sent after its marker of `step` belongs
    to a later step: those frames (known by `frame_owner`: frame id -> node) are kept for
    the next polls, which makes the cut exact."""

    def __init__(self, bus: can.BusABC, log: BusLog | None = None, *, node: int, peers: Iterable[int],
                 frame_owner: Mapping[FrameKey, int] | None = None, marker_id: int = 0x7FF,
                 timeout: float = 5.0) -> None:
        super().__init__(bus, log)
        self.node = node
        self.peers = frozenset(peers) - {node}
        self.frame_owner = dict(frame_owner or {})
        self.marker_id = marker_id
        self.timeout = timeout
        self._seen: dict[int, int] = {peer: -1 for peer in self.peers}
        self._deferred: list[can.Message] = []
        self._ended = -1

    def _sent(self, frame: WireFrame, now: float) -> None:
        """A route whose both ends live in this node gets its frame here at once: the looped-back copy
        is dropped with our other own frames, so the cut stays exact."""
        key = (frame.frame_id, frame.extended)
        inboxes = self._inboxes.get(key)
        if inboxes is not None and self.frame_owner.get(key) == self.node:
            self.counts["received"] += 1
            for inbox in inboxes:
                inbox.append(ReceivedFrame(frame.frame_id, frame.data, frame.fd, now, frame.extended))

    def end_step(self, step: int) -> None:
        if step <= self._ended:
            return
        self._ended = step
        self._send_marker(STEP, step)

    def _send_marker(self, kind: int, step: int = 0) -> None:
        self.bus.send(can.Message(arbitration_id=self.marker_id, is_extended_id=self.marker_id > 0x7FF,
                                  data=MARKER.pack(self.node, kind, step)))

    def handshake(self, timeout: float | None = None) -> None:
        """Before step 0: repeat HELLO until every peer answered, so no peer misses frames
        because its socket was not open yet. Peers still saying HELLO later get an ACK."""
        heard: set[int] = set()
        timeout = self.timeout if timeout is None else timeout
        deadline = time.monotonic() + timeout
        next_hello = 0.0
        while heard < self.peers:
            now = time.monotonic()
            if now > deadline:
                raise BarrierTimeoutError(f"node {self.node}: handshake: no answer from node(s) "
                                          f"{sorted(self.peers - heard)} within {timeout:g} s (is the other side running?)")
            if now >= next_hello:
                self._send_marker(HELLO)
                next_hello = now + 0.02
            msg = self.bus.recv(timeout=0.01)
            if msg is None or msg.arbitration_id != self.marker_id or len(msg.data) != MARKER.size:
                continue
            node, kind, _ = MARKER.unpack(bytes(msg.data))
            if node in self.peers and kind in (HELLO, ACK):
                heard.add(node)
                if kind == HELLO:
                    self._send_marker(ACK)

    def _is_control(self, msg: can.Message) -> bool:
        return msg.arbitration_id == self.marker_id

    def finish_step(self, step: int, now: float) -> None:
        """Send our marker and wait for the peers' (keeps nodes without receivers in step)."""
        self.poll(step, now)

    def _collect(self, step: int) -> list[can.Message]:
        self.end_step(step)  # our own marker first, so two waiting nodes cannot deadlock
        out: list[can.Message] = []
        backlog, self._deferred = self._deferred, []
        deadline = time.monotonic() + self.timeout
        for msg in backlog:
            self._sort(msg, step, out)
        while True:
            done = self._complete(step)
            msg = self.bus.recv(timeout=0 if done else 0.05)
            if msg is None:
                if done:
                    return out
                if time.monotonic() > deadline:
                    missing = sorted(p for p in self.peers if self._seen[p] < step)
                    raise BarrierTimeoutError(f"node {self.node}: lockstep barrier: no step marker of step {step} "
                                              f"from node(s) {missing} within {self.timeout:g} s "
                                              f"(can.barrier_timeout); the peer stopped or is too slow")
                continue
            self._sort(msg, step, out)

    def _sort(self, msg: can.Message, step: int, out: list[can.Message]) -> None:
        marker = msg.arbitration_id == self.marker_id and len(msg.data) == MARKER.size
        kind = STEP
        if marker:
            owner, kind, marked = MARKER.unpack(bytes(msg.data))
        else:
            owner = self.frame_owner.get((msg.arbitration_id, bool(msg.is_extended_id)))
        if marker and kind != STEP:
            if kind == HELLO and owner != self.node:
                self._send_marker(ACK)  # a late peer still shaking hands
            return
        if owner == self.node:
            return  # our own frame or marker, looped back by the interface
        if owner in self._seen and self._seen[owner] >= step:
            self._deferred.append(msg)  # sent after that peer's marker of this step
        elif marker:
            if owner in self._seen:
                self._seen[owner] = marked
        else:
            out.append(msg)

    def _complete(self, step: int) -> bool:
        return all(seen >= step for seen in self._seen.values())


TRANSPORTS = {"lockstep": DrainTransport, "realtime": DrainTransport, "barrier": BarrierTransport}
