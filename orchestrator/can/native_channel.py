"""The native CAN channel: the routes of a one-process lockstep `[can]` section stepped in C.

`orchestrator/native/can_channel.c` does per route what route.py, faults.py and codec.py do on the
python-can `virtual` bus (same layout, same draws, same checks in the same order, same arithmetic),
inside the native stepping loop (orchestrator/native.py), so the run is bit-identical and costs
well under a microsecond per route and step instead of ~60 us. cantools stays the source of truth:
each route's frame layout and factors are taken from the message cantools parsed out of the route's
DBC text (`codec_for`), and precompiled into the C struct.

It applies when every route sends and receives in this process on the `virtual` interface, with no
barrier, no bus log and no authentication (those need python-can or Python's hmac); otherwise the
run steps in Python and summary.json's `stepping` says why. The fault draws (six uniforms per
submitted frame from numpy's default_rng(seed), as FaultInjector draws them) are generated here in
blocks of DRAW_ROWS rows and handed to C between calls.

A real-time `orchestrator hil` node on udp_multicast (NativeChannels with a NodeLayout) steps its routes in
`orchestrator/native/can_node.c` instead: each route only where its ends live, frames on the bus socket
python-can opened (python-can's wire format), the pacing of realtime.Pacer in C; draws, frame ages, rows
and the Tx/Rx log are sized for the whole run, so the loop never returns to Python before it ends.
"""
from __future__ import annotations

import ctypes
import math
import os
import socket
import sys

import can
import numpy as np

from orchestrator._clib import (NODE_MAX_KEYS, RX_COUNT, TX_COUNT, Flag, LogEntry, Node, Queued, Route,  # noqa: F401
                                WireMessage)     # the C structs of can_channel.h / can_node.h, also for the tests
from .dbc import layout_for
from .faults import INJECTED, percentiles
from .realtime import PHASE
from .route import SENDER_COUNTS, RouteReceiver, RouteTiming, codec_for, message_spec

DRAW_ROWS = 4096                 # fault draw rows handed to C per call
STATUS = {1: "more frames in flight than the native queue holds", 2: "fault draws ran out",
          3: "a source value is not finite", 4: "the frame age buffer is full"}
if (len(SENDER_COUNTS) + len(INJECTED), len(RouteReceiver.COUNTERS)) != (TX_COUNT, RX_COUNT):
    raise ImportError("the CAN counters of route.py / faults.py differ from TX_COUNT, RX_COUNT of orchestrator/_clib.py "
                      "(and can_channel.h)")


class NativeRouteState:
    """One route stepped in C: its configuration, fault draws, frame ages, and statistics like CanChannel's."""

    def __init__(self, channel, struct: Route, step: float, start_time: float, slack: int,
                 whole_run: int | None = None, sender_phase: float = 0.0) -> None:
        """`whole_run`: the run's step count when one call steps the whole run (a hil node): draws and frame
        ages are then sized for it, so Python never acts between the points."""
        route = channel.route
        self.channel, self.route, self.struct = channel, route, struct
        self.timing = RouteTiming(route, step, start_time)
        samples = None if whole_run is None else whole_run // self.timing.period_steps + 2
        self.draw_rows = DRAW_ROWS if samples is None else samples + 1
        self.whole_run = whole_run is not None
        codec = codec_for(message_spec(route))          # the layout as cantools reads it from the DBC
        layout = layout_for(route.fd)
        if (codec.length, codec.count_bits, codec.joints) != (layout.length, layout.count_bits, len(route.sources)):
            raise ValueError(f"route {route.name}: the DBC message does not have the adapter layout")
        self.codec = codec
        self.rng = np.random.default_rng(route.faults.seed)
        self.draws = np.zeros((self.draw_rows, 6))
        faults = route.faults
        in_flight = (faults.latency + faults.jitter) / self.timing.period
        self.queue = (Queued * (2 * int(math.ceil(in_flight)) + 8))()
        self.silent = (ctypes.c_double * max(1, 2 * len(faults.silent)))(*[t for w in faults.silent for t in w])
        self.ages_buffer = np.zeros(2 * self.draw_rows + len(self.queue))
        self.ages: list[np.ndarray] = []
        s = struct
        s.n_signals, s.length, s.count_bits = codec.joints, codec.length, codec.count_bits
        s.encoding_fixed = int(route.encoding == "fixed")
        s.period_steps, s.slack_periods, s.recovery_frames = self.timing.period_steps, slack, route.recovery_frames
        s.n_silent, s.n_rates, s.queue_capacity = len(faults.silent), len(route.max_velocity), len(self.queue)
        s.start_time, s.period, s.timeout, s.max_age = start_time, self.timing.period, self.timing.timeout, \
            self.timing.max_age
        s.latency, s.jitter, s.drop = faults.latency, faults.jitter, faults.drop
        s.duplicate, s.reorder, s.corrupt = faults.duplicate, faults.reorder, faults.corrupt
        for j, scale in enumerate(codec.scales):
            s.scales[j] = scale
        for j, (v, scale) in enumerate(zip(route.max_velocity, route.scale)):
            s.count_rates[j] = v * self.timing.period / scale   # as RouteReceiver.count_rates
        s.silent = ctypes.cast(self.silent, ctypes.POINTER(ctypes.c_double))
        s.draws = self.draws.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        s.n_draws = s.next_draw = 0
        s.queue = ctypes.cast(self.queue, ctypes.POINTER(Queued))
        s.ages = self.ages_buffer.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        s.ages_capacity = len(self.ages_buffer)
        s.sends = s.receives = 1
        s.frame_fd, s.extended, s.frame_id = int(route.fd), int(route.extended), route.frame_id
        s.node_slot, s.sender_phase = -1, sender_phase

    def connect(self, sources: list[tuple[int, int]], destinations: list[tuple[int, int]]) -> None:
        """Where the source values and the destination inputs sit (a hil node may hold only one end)."""
        for j, (sb, so) in enumerate(sources):
            self.struct.source_block[j], self.struct.source_offset[j] = sb, so
        for j, (db, do) in enumerate(destinations):
            self.struct.destination_block[j], self.struct.destination_offset[j] = db, do

    def max_steps(self) -> int:
        """Steps one call may advance so that the draws handed over suffice."""
        return (self.draw_rows - 1) * self.timing.period_steps

    def refill(self) -> None:
        """Before a call: unused draws to the front, new ones from the route's generator behind them."""
        s = self.struct
        if (s.n_draws == self.draw_rows and s.next_draw == 0) or (self.whole_run and s.n_draws):
            return                                    # none used since the last refill, or drawn for the whole run
        left = s.n_draws - s.next_draw
        if left:
            self.draws[:left] = self.draws[s.next_draw:s.n_draws]
        self.draws[left:] = self.rng.random((self.draw_rows - left, 6))
        s.n_draws, s.next_draw = self.draw_rows, 0

    def collect(self) -> None:
        """After a call: keep the ages of the frames delivered."""
        if self.struct.n_ages:
            self.ages.append(self.ages_buffer[:self.struct.n_ages].copy())
            self.struct.n_ages = 0

    @property
    def fault(self) -> bool:
        return bool(self.struct.fault)

    def statistics(self, bus_frames: int, bus: dict | None = None) -> dict:
        s = self.struct
        sender = dict(zip(SENDER_COUNTS + INJECTED, (int(v) for v in s.sender)))
        age = percentiles(self.frame_ages().tolist())
        receiver = dict(zip(RouteReceiver.COUNTERS, (int(v) for v in s.receiver)))
        stats = {"frame_id": self.route.frame_id, "extended": self.route.extended, "fd": self.route.fd,
                 **({"slave": self.route.slave} if self.route.slave is not None else {}),
                 "authenticated": False, "period": self.timing.period}
        if s.sends:
            stats["sender"] = {**{k: sender[k] for k in SENDER_COUNTS}, "injected": {k: sender[k] for k in INJECTED},
                               "in_flight": int(s.queue_length + s.held)}
        if s.receives:
            stats["receiver"] = {**receiver, "early": int(s.early), "fault": int(s.fault), "fault_time": s.fault_time,
                                 "age_p50": age["p50"], "age_p99": age["p99"], "age_max": age["max"]}
        stats["bus"] = bus if bus is not None else {"sent": bus_frames, "received": bus_frames, "foreign": 0,
                                                    "send_errors": 0}
        return stats

    def frame_ages(self) -> np.ndarray:
        """Age of every frame delivered so far (s)."""
        return np.concatenate(self.ages) if self.ages else np.zeros(0)

    # ----- checkpoints: the C run state (injector queue, held frame, receiver, counters), draws, generator
    def checkpoint_state(self) -> dict:
        return {"struct": _struct_bytes(self.struct), "queue": _struct_bytes(self.queue), "draws": self.draws.copy(),
                "rng": self.rng.bit_generator.state, "ages": self.frame_ages()}

    def restore_state(self, state: dict) -> None:
        _restore_struct(self.struct, state["struct"])
        ctypes.memmove(ctypes.addressof(self.queue), state["queue"], ctypes.sizeof(self.queue))
        self.draws[:] = state["draws"]
        self.rng.bit_generator.state = state["rng"]
        self.ages = [np.asarray(state["ages"], dtype=float)] if len(state["ages"]) else []


def _struct_bytes(struct) -> bytes:
    return ctypes.string_at(ctypes.addressof(struct), ctypes.sizeof(struct))


def _restore_struct(struct, data: bytes) -> None:
    """A ctypes struct back to saved bytes, but for its pointers (the buffers of this process)."""
    if len(data) != ctypes.sizeof(struct):
        raise ValueError(f"a saved {type(struct).__name__} has {len(data)} bytes, expected {ctypes.sizeof(struct)}")
    kept = []
    for name, kind in ((f[0], f[1]) for f in type(struct)._fields_):
        if issubclass(kind, (ctypes._Pointer, ctypes.c_void_p)):
            field = getattr(type(struct), name)
            kept.append((field.offset, ctypes.string_at(ctypes.addressof(struct) + field.offset, field.size)))
    ctypes.memmove(ctypes.addressof(struct), data, len(data))
    for offset, raw in kept:
        ctypes.memmove(ctypes.addressof(struct) + offset, raw, len(raw))


class NativeChannels:
    """The routes and fault flags of a system, as C structs for the stepping loop.

    `kinds[c]` = (operation kind, index) of system.channels[c] for the operations table; a channel's
    `native_kind` (integration.RouteChannel, FaultFlagChannel) says which it is."""

    ROUTE, FLAG = 1, 2            # StepperOperation.kind of a route, of a fault flag (stepper.c)

    def __init__(self, execution, slot) -> None:
        system, schedule, settings = execution.system, execution.schedule, execution.settings
        routes = [ch for ch in system.channels if getattr(ch, "native_kind", None) == self.ROUTE]
        flags = [ch for ch in system.channels if getattr(ch, "native_kind", None) == self.FLAG]
        self.routes = (Route * max(1, len(routes)))()
        self.flags = (Flag * max(1, len(flags)))()
        self.states: list[NativeRouteState] = []
        self.kinds: dict[int, tuple[int, int]] = {}
        route_index: dict[int, int] = {}
        self.session = routes[0].session if routes else None
        self.node: Node | None = None                 # a hil node: routes on the bus socket, paced in C
        layout = None if self.session is None else self.session.layout
        for c, channel in enumerate(system.channels):
            if getattr(channel, "native_kind", None) == self.ROUTE:
                slack = 1 if channel.session.config.mode == "realtime" else 0
                state = NativeRouteState(channel, self.routes[len(self.states)], settings.step,
                                         settings.start_time, slack,
                                         whole_run=None if layout is None else execution.total_steps,
                                         sender_phase=0.0 if layout is None else _sender_phase(channel, settings.step))
                state.struct.sends, state.struct.receives = int(channel.sends), int(channel.receives)
                state.connect([slot(s) for s in schedule.channel_sources[c]],
                              [slot(d) for d in schedule.channel_destinations[c]])
                route_index[id(channel)] = len(self.states)
                self.kinds[c] = (self.ROUTE, len(self.states))
                self.states.append(state)
        for c, channel in enumerate(system.channels):
            if getattr(channel, "native_kind", None) == self.FLAG:
                flag = self.flags[len(self.kinds) - len(self.states)]
                members = [route_index[id(r)] for r in channel.routes]
                flag.n_routes = len(members)
                for i, m in enumerate(members):
                    flag.routes[i] = m
                flag.block, flag.offset = slot(schedule.channel_destinations[c][0])
                self.kinds[c] = (self.FLAG, len(self.kinds) - len(self.states))
        self.fault_columns = (ctypes.c_int32 * max(1, len(routes)))()
        self.n_fault_columns = 0
        for channel in system.channels:                     # the order of execution.Wiring.fault_names
            if getattr(channel, "native_kind", None) == self.ROUTE and channel.fault_outputs():
                self.fault_columns[self.n_fault_columns] = route_index[id(channel)]
                self.n_fault_columns += 1
        self.n_routes, self.n_flags = len(routes), len(flags)
        for state in self.states:
            state.channel.adopt_native(self)
        if layout is not None:
            self._prepare_node(execution.total_steps, settings.start_time)

    # ----- a hil node (can_node.c)

    def _prepare_node(self, total_steps: int, start_time: float) -> None:
        """Everything a hil node's C loop needs for the whole run, allocated and drawn before open_node()."""
        session = self.session
        self.start_time = start_time
        keys: dict[tuple[int, bool], int] = {}
        node = self.node = Node()
        for state in self.states:
            key = (state.route.frame_id, state.route.extended)
            if key not in keys:
                if len(keys) >= NODE_MAX_KEYS:
                    raise ValueError(f"a hil node handles at most {NODE_MAX_KEYS} frame ids natively")
                keys[key] = len(keys)
                node.key_id[keys[key]], node.key_extended[keys[key]] = key[0], int(key[1])
            k = state.struct.node_slot = keys[key]
            node.key_own[k] |= state.struct.sends
            node.key_receives[k] |= state.struct.receives
        node.n_keys = len(keys)
        config = session.config
        sends = sum(s.struct.sends for s in self.states)
        receives = sum(s.struct.receives and not s.struct.sends for s in self.states)
        self.log = (LogEntry * (int(1.25 * (total_steps + 2) * (sends + receives)) + 4096))() if config.log else None
        if self.log is not None:
            node.log, node.log_capacity = ctypes.cast(self.log, ctypes.POINTER(LogEntry)), len(self.log)
        for state in self.states:
            state.refill()                            # the fault draws of the whole run

    def open_node(self) -> None:
        """After every allocation: the real-time set-up, the bus opened by python-can and the start handshake
        (realtime.Pacer) in Python; then the C loop sends, receives, sleeps and records on its own until the
        run ends. (Nothing heavy may come between the handshake and step 0, START_DELAY later.)"""
        session, node = self.session, self.node
        config, pacer, start_time = session.config, session.pacer, self.start_time
        bus = session.open_native(self)
        with socket.socket(fileno=os.dup(bus.fileno())) as sock:       # the port python-can bound
            node.port = sock.getsockname()[1]
        node.socket_fd, node.connected, node.paced, node.bus_fd = bus.fileno(), 0, 1, int(config.fd)
        node.group_address = int.from_bytes(socket.inet_aton(config.channel), sys.byteorder)   # network order in memory
        node.origin_ns, node.phase_ns = int(round(pacer.origin * 1e9)), int(round(pacer.phase * 1e9))
        node.step_ns, node.start_time, node.total_steps = int(round(pacer.step * 1e9)), start_time, pacer.total
        node.wake_margin_ns = int(round(config.wake_margin * 1e9))
        node.wake = pacer.wake.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        node.work = pacer.work.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

    def node_bus(self) -> dict:
        """bus.Transport.counts of the node (and what the C buffers had to drop, counted)."""
        n = self.node
        return {"sent": int(n.sent), "received": int(n.received), "foreign": int(n.foreign),
                "send_errors": int(n.send_errors), "inbox_lost": int(n.inbox_lost), "log_lost": int(n.log_lost)}

    def log_messages(self):
        """The Tx/Rx frames the C loop recorded, as python-can Messages (is_rx as the Python path logs them)."""
        for e in (self.log or ())[:self.node.n_log]:
            fd = bool(e.fd)
            yield can.Message(timestamp=e.time, arbitration_id=e.frame_id, is_extended_id=bool(e.extended),
                              is_fd=fd, bitrate_switch=fd, data=bytes(e.data[:e.length]), is_rx=bool(e.is_rx))

    def max_steps(self) -> int:
        return min((s.max_steps() for s in self.states), default=1 << 62)

    def checkpoint_state(self) -> list[dict]:
        return [state.checkpoint_state() for state in self.states]

    def restore_state(self, saved: list[dict]) -> None:
        if len(saved) != len(self.states):
            raise ValueError(f"the checkpoint has {len(saved)} CAN routes, the run {len(self.states)}")
        for state, values in zip(self.states, saved):
            state.restore_state(values)

    def before_call(self) -> None:
        for state in self.states:
            state.refill()

    def after_call(self) -> None:
        for state in self.states:
            state.collect()

    def describe_failure(self, route: int, status: int) -> tuple[str, str]:
        """(what failed, why) for a FAILED_CHANNEL of the C loop at route index `route`."""
        return f"CAN route {self.states[route].route.name} (native channel)", str(STATUS.get(status, status))

    def state_of(self, channel) -> NativeRouteState:
        return next(s for s in self.states if s.channel is channel)

    def statistics_of(self, channel) -> dict:
        state = self.state_of(channel)
        return state.statistics(self.bus_frames(), self.node_bus() if self.node is not None else None)

    def bus_frames(self) -> int:
        return sum(int(s.struct.bus_frames) for s in self.states)


def _sender_phase(channel, step: float) -> float:
    """realtime.Pacer: the leader's points are at the deadlines, the other nodes' PHASE periods later
    (as route.build_channels gives the Python path's receivers)."""
    layout = channel.session.layout
    source = channel.route.sources[0].split(".", 1)[0]
    sender = next((k for k, members in layout.nodes.items() if source in members), None)
    timing = RouteTiming(channel.route, step, 0.0)
    return 0.0 if sender == min(layout.nodes) else PHASE * timing.period / timing.period_steps
