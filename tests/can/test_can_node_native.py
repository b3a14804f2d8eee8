"""A hil node's native hot path (orchestrator/native/can_node.c) against the Python path, without a network:

- the wire: its udp_multicast packing is byte for byte python-can's own `pack_message`, and it reads what
  python-can packs (and refuses what is not such a message);
- the sending end: with every fault kind, the frames it puts on a socket (read back with python-can's
  `unpack_message`) and its counters equal route.RouteSender's with the same seed;
- the receiving end: a scripted stream of good, duplicated, old, corrupted, short, wrong-format, saturated,
  foreign, own and error frames, with silences, gives the same deliveries, fault flags, counters, frame ages
  and bus counts as route.RouteReceiver behind bus.NodeTransport on a python-can bus.

The node runs unpaced here (simulation clock t0 + n*h, no sleeping) and talks over an AF_UNIX socket pair."""
from __future__ import annotations

import ctypes
import math
import socket
from types import SimpleNamespace

import can
import numpy as np
import pytest
from can.interfaces.udp_multicast.utils import pack_message, unpack_message

from orchestrator.can.bus import NodeTransport, open_bus
from orchestrator.can.codec import codec_for
from orchestrator.can.config import parse
from orchestrator.can.native_channel import LogEntry, NativeRouteState, Node, Route, WireMessage
from orchestrator.can.route import CanChannel, RouteSender, RouteTiming, message_spec
from orchestrator._clib import load_library

STEP = 0.0005
SCALE = 9.587379924285257e-05


@pytest.fixture(scope="module")
def lib():
    library = load_library()
    if library is None:
        pytest.fail("build/native/libstepper.so is missing: run `make native` first")
    return library


def route_config(**keys):
    table = {"interface": "virtual", "channel": "node-test", "fd": True, "mode": "realtime",
             "route": [{"name": "master_encoders", "frame_id": 0x101, "sources": ["master.count[1]"],
                        "destinations": ["controller.q_m[1]"], "scale": [SCALE], "timeout": 0.005, "fd": False,
                        **keys}]}
    return parse(table, STEP).routes[0]


def wire_message(message: can.Message) -> WireMessage:
    m = WireMessage(frame_id=message.arbitration_id, extended=int(message.is_extended_id),
                    remote=int(message.is_remote_frame), error=int(message.is_error_frame), fd=int(message.is_fd),
                    length=len(message.data))
    m.data[:len(message.data)] = bytes(message.data)
    return m


MESSAGES = [
    can.Message(timestamp=0.0, arbitration_id=0x101, data=bytes(range(8)), is_extended_id=False, is_rx=False),
    can.Message(timestamp=12.3456789, arbitration_id=0x7F, data=b"\x01\x02\x03", is_extended_id=False),
    can.Message(timestamp=1e-9, arbitration_id=0x1ABCDEF0, data=bytes(range(64)), is_fd=True,
                bitrate_switch=True, is_extended_id=True),
    can.Message(timestamp=-3.5, arbitration_id=0xFF, data=bytes(12), is_fd=True, bitrate_switch=True,
                is_extended_id=False),
    can.Message(timestamp=7.0, arbitration_id=0x12345, data=b"", is_extended_id=True),
]


@pytest.mark.parametrize("index", range(len(MESSAGES)))
def test_the_wire_format_is_python_cans_udp_multicast_packing(lib, index):
    message = MESSAGES[index]
    out = ctypes.create_string_buffer(512)
    count = lib.stepper_wire_pack(ctypes.byref(wire_message(message)), message.timestamp, out, len(out))
    assert out.raw[:count] == pack_message(message)
    back = unpack_message(out.raw[:count])
    assert back.equals(message, timestamp_delta=0.0, check_direction=False)


def test_the_wire_reader_takes_python_cans_messages_and_refuses_others(lib):
    import msgpack
    frames = MESSAGES + [can.Message(arbitration_id=0x55, is_remote_frame=True, dlc=0),
                         can.Message(arbitration_id=0x56, is_error_frame=True)]
    for message in frames:
        blob = pack_message(message)
        m = WireMessage()
        assert lib.stepper_wire_unpack(blob, len(blob), ctypes.byref(m)) == 0, message
        assert (m.frame_id, bool(m.extended), bool(m.remote), bool(m.error), bool(m.fd)) == \
            (message.arbitration_id, message.is_extended_id, message.is_remote_frame, message.is_error_frame,
             message.is_fd)
        assert bytes(m.data[:m.length]) == bytes(message.data)
    good = pack_message(MESSAGES[0])
    refused = [b"", b"\x80", good[:-1], good + b"\x00", msgpack.packb([1, 2, 3]), msgpack.packb({"data": b""}),
               msgpack.packb({"arbitration_id": 0x101, "data": bytes(9), "is_fd": False}),     # 9 bytes, classic
               msgpack.packb({"arbitration_id": 0x800, "data": b"", "is_extended_id": False}),  # 12-bit id
               msgpack.packb({"arbitration_id": 0x101, "data": [1, 2]})]
    for blob in refused:
        assert lib.stepper_wire_unpack(blob, len(blob), ctypes.byref(WireMessage())) == -1, blob


class NodeUnderTest:
    """One route on an unpaced NativeNode, its socket the one end of an AF_UNIX datagram pair."""

    def __init__(self, lib, route, sends: bool, receives: bool, steps: int, own: bool, sender_phase: float = 0.0,
                 slack: int = 1):
        self.lib = lib
        self.ours, self.theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.theirs.setblocking(False)
        self.struct = Route()
        self.state = NativeRouteState(SimpleNamespace(route=route), self.struct, STEP, 0.0, slack, whole_run=steps,
                                      sender_phase=sender_phase)
        self.struct.sends, self.struct.receives, self.struct.node_slot = int(sends), int(receives), 0
        self.state.refill()
        lib.stepper_reset_routes(ctypes.byref(_OneRouteSystem(self.struct)))
        node = self.node = Node(socket_fd=self.ours.fileno(), connected=1, paced=0, bus_fd=1, n_keys=1)
        node.key_id[0], node.key_own[0], node.key_receives[0] = route.frame_id, int(own), int(receives)
        self.log = (LogEntry * (4 * steps + 64))()
        node.log, node.log_capacity = ctypes.cast(self.log, ctypes.POINTER(LogEntry)), len(self.log)
        self.values = (ctypes.c_double * 15)()
        self.positions = (ctypes.c_double * 15)()
        self.delivered = ctypes.c_int()

    def point(self, n: int, now: float, values=()):
        for j, v in enumerate(values):
            self.values[j] = v
        status = self.lib.stepper_node_route(ctypes.byref(self.node), ctypes.byref(self.struct), n, now, self.values,
                                             self.positions, ctypes.byref(self.delivered))
        assert status == 0
        self.state.collect()                                  # the frame ages, as after a stepping call
        return [self.positions[0]] if self.delivered.value else None

    def sent(self) -> list[can.Message]:
        out = []
        while True:
            try:
                out.append(unpack_message(self.theirs.recv(4096)))
            except BlockingIOError:
                return out

    def close(self):
        self.ours.close()
        self.theirs.close()


def _OneRouteSystem(route: Route):
    from orchestrator._clib import System
    system = System()
    system.routes, system.n_routes = ctypes.addressof(route), 1
    return system


class RecordingTransport:
    """Stands in for the bus under route.RouteSender: the frames it hands over, with the time."""

    def __init__(self):
        self.frames = []

    def register(self, rx_id=None, tx_id=None):
        return None

    def transmit(self, frames, now):
        self.frames += [(now, f.frame_id, bytes(f.data), f.fd, f.extended) for f in frames]


FAULTS = {"drop": 0.1, "duplicate": 0.1, "reorder": 0.1, "corrupt": 0.1, "latency": 0.0005, "jitter": 0.001,
          "silent": [[0.1, 0.12]], "seed": 11}


def test_the_sending_end_puts_the_python_paths_frames_on_the_wire(lib):
    route = route_config(**FAULTS)
    steps = 1000
    python = RouteSender(route, codec_for(message_spec(route)), RecordingTransport(), RouteTiming(route, STEP, 0.0))
    native = NodeUnderTest(lib, route, sends=True, receives=False, steps=steps, own=True)
    wire = []
    try:
        for n in range(steps + 1):
            now = n * STEP
            value = 3000.0 * math.sin(7.0 * now) + 0.25 * (n % 3)         # some non-integer counts too
            python.send(n, now, [value])
            native.point(n, now, [value])
            wire += native.sent()
    finally:
        native.close()
    expected = python.transport.frames
    assert len(expected) > 800
    got = [(m.timestamp, m.arbitration_id, bytes(m.data), m.is_fd, m.is_extended_id) for m in wire]
    assert got == expected
    assert all(not m.is_remote_frame and not m.is_error_frame and m.bitrate_switch == m.is_fd for m in wire)
    stats = native.state.statistics(0, {})
    assert stats["sender"] == python.statistics()
    assert all(stats["sender"]["injected"][k] > 0 for k in ("dropped", "duplicated", "reordered", "corrupted",
                                                            "silenced"))
    assert native.node.sent == len(expected) and native.node.n_log == len(expected)
    log = [(e.time, e.frame_id, bytes(e.data[:e.length]), bool(e.fd), bool(e.extended), e.is_rx)
           for e in native.log[:native.node.n_log]]
    assert log == [(*frame, 0) for frame in expected]                       # logged as transmitted


def scripted_stream(route, steps: int, seed: int = 5):
    """Per point, the messages arriving there: mostly the frame of that sample, with every kind of trouble."""
    codec = codec_for(message_spec(route))
    rng = np.random.default_rng(seed)
    stream = []

    def frame(k: int, count: int = None, fd: bool = False, length: int = None, flip: int = None, **keys):
        data, _ = codec.encode([int(1000 + 3 * k) if count is None else count], k % 256)
        data = bytearray(data)
        if flip is not None:
            data[flip // 8] ^= 1 << (flip % 8)
        if length is not None:
            data = data[:length] if length < len(data) else data + bytes(length - len(data))
        return can.Message(arbitration_id=keys.get("frame_id", route.frame_id), data=bytes(data), is_fd=fd,
                           is_extended_id=keys.get("extended", False), is_error_frame=keys.get("error", False))

    for n in range(steps):
        arriving = []
        silent = 200 <= n < 230 or 400 <= n < 403
        if not silent:
            arriving.append(frame(n))
        if n == 230:
            arriving.insert(0, frame(n - 20))                 # older than max_age after the silence: late
        u = rng.random() if not silent else 1.0
        if u < 0.05 and n > 3:
            arriving.append(frame(n - 1))                      # duplicate
        elif u < 0.10 and n > 5:
            arriving.append(frame(n - 4))                      # old: out of order or duplicate
        elif u < 0.14:
            arriving.append(frame(n, flip=int(rng.integers(0, 64))))                # CRC
        elif u < 0.17:
            arriving.append(frame(n, length=7))                # length
        elif u < 0.20:
            arriving.append(frame(n, fd=True))                 # an FD frame on a classic route
        elif u < 0.22:
            arriving.append(frame(n, count=-(1 << 23)))        # the sentinel: saturated
        elif u < 0.25:
            arriving.append(frame(n, frame_id=0x333))          # foreign
        elif u < 0.28:
            arriving.append(frame(n, frame_id=0x102))          # the receiving node's own id: dropped
        elif u < 0.30:
            arriving.append(frame(n, error=True))              # an error frame: foreign
        elif u < 0.32:
            arriving.append(frame(n, extended=True))           # the 29-bit 0x101 is not the route: foreign
        elif u < 0.34:
            arriving.insert(0, frame(n, count=100000 + n))     # a jump no joint makes: implausible
        if 0.97 < u < 1.0 and arriving:
            arriving = arriving[1:]                            # the sample itself lost
        stream.append(arriving)
    return stream


def both_receive(feeder, native, python, n: int, now: float, arriving) -> list | None:
    """The messages arriving at point n to both receiving ends; what they deliver (the same)."""
    for message in arriving:
        feeder.send(message)
        native.theirs.send(pack_message(message))
    expected = python.receive(n, now)
    got = native.point(n, now)
    assert got == (None if expected is None else list(expected)), n
    return got


def test_the_receiving_end_judges_and_counts_as_the_python_path(lib):
    route = route_config(max_velocity=[50.0], recovery_frames=2)
    steps, phase = 600, 0.4 * STEP
    stream = scripted_stream(route, steps)
    feeder = can.Bus(interface="virtual", channel="node-test-rx", receive_own_messages=False)
    bus = open_bus("virtual", "node-test-rx", True)
    owner = {(0x101, False): 1, (0x102, False): 2}
    transport = NodeTransport(bus, node=2, frame_owner=owner)
    python = CanChannel(route, transport, step_size=STEP, sends=False, receives=True, slack_periods=1,
                        sender_phase=0.0)
    native = NodeUnderTest(lib, route, sends=False, receives=True, steps=steps, own=False)
    native.node.n_keys = 2                                    # the node's own frame id, dropped when looped back
    native.node.key_id[1], native.node.key_own[1] = 0x102, 1
    try:
        for n, arriving in enumerate(stream):
            now = n * STEP + phase
            both_receive(feeder, native, python, n, now, arriving)
            assert native.state.fault == python.receiver.fault, n
        stats = native.state.statistics(0, {})["receiver"]
        reference = python.statistics()["receiver"]
        assert stats == reference
        for counter in ("delivered", "duplicates", "out_of_order", "crc_errors", "length_errors", "format_errors",
                        "saturated", "late", "missing", "timeouts", "implausible"):
            assert reference[counter] > 0, counter                           # every kind really happened
        assert np.array_equal(native.state.frame_ages(), np.asarray(python.receiver.ages))
        bus_counts = native.node
        assert (bus_counts.received, bus_counts.foreign) == (transport.counts["received"], transport.counts["foreign"])
        rx = [(e.frame_id, bytes(e.data[:e.length])) for e in native.log[:native.node.n_log]]
        assert all(e.is_rx for e in native.log[:native.node.n_log]) and len(rx) == transport.counts["received"]
    finally:
        native.close()
        python.close()
        feeder.shutdown()
