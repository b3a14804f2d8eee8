"""Routes: source outputs -> frame -> bus -> destination inputs, as a Channel.

Sender: at every `period` (a multiple of the step, phase 0 at the start time) it samples
the sources, encodes counts + counter n mod 256 + CRC, passes the frame through the
route's FaultInjector and puts every frame whose due time has come on the bus.

Receiver: drains the bus, then judges each frame of its (id, extended flag), counting it
under exactly one reason, in this order, and delivering only fresh valid frames:

    format_errors                          a CAN FD frame on a classic route or the reverse
    length_errors, crc_errors, saturated   the frame itself is invalid
    auth_errors                            authenticated routes: the MAC does not verify with the
                                           freshness rebuilt from the clock (forged, tampered, or
                                           replayed later than the counter window), or it does
                                           but its sample is not newer than an accepted one
                                           (replayed; an injected duplicate or a held-back frame
                                           alike): `auth_forged` + `auth_replayed` = auth_errors
    duplicates                             its sample was already seen (routes without auth)
    out_of_order                           older than the newest seen sample (stale; without auth)
    implausible                            `max_velocity` given: a count moved more than
                                           max_velocity * (n - m) * period / scale + 1 counts
                                           from the last delivered sample m (its sample stays
                                           unseen: the genuine frame of it may still come)
    late                                   older than max_age when it arrives
    delivered                              otherwise; the newest one of a drain is used

The counter is unwrapped with the clock: sample n was taken at start + n * period, so n is
the newest value <= now/period congruent to the counter mod 256 (unambiguous for ages up
to 255 periods). `missing` counts samples never seen (gaps, minus late arrivals of them).
No fresh frame for `timeout` -> fault flag 1 (counted in `timeouts`); it clears after
`recovery_frames` consecutive fresh frames. The destination keeps its previous value
whenever nothing is delivered (receive() returns None).
"""
from __future__ import annotations

import collections
import math
from collections.abc import Callable, Collection, Mapping, Sequence

import numpy as np

from orchestrator.channels import Channel

from .auth import FrameAuthenticator, load_key
from .bus import TRANSPORTS, BarrierTransport, BusLog, NodeTransport, ReceivedFrame, Transport, open_bus
from .codec import FrameCodec, codec_for
from .config import CanConfig, RouteConfig
from .dbc import MessageSpec, render_dbc
from .errors import CanConfigError, FrameError
from .faults import TIME_EPS, FaultInjector, WireFrame, percentiles, wire_frame, wire_state
from .realtime import PHASE


SEQ_MODULO = 256
SENDER_COUNTS = ("samples", "saturated", "non_integer")


class RouteTiming:
    """Period, timeout and age limit of a route in seconds and steps."""

    def __init__(self, route: RouteConfig, step_size: float, start_time: float) -> None:
        period = route.period if route.period is not None else step_size
        ratio = period / step_size
        if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * ratio:
            raise CanConfigError([(f"route {route.name}.period", f"{period} s is not a multiple of the step {step_size} s")])
        self.period_steps = int(round(ratio))
        self.period = self.period_steps * step_size
        self.start_time = start_time
        self.timeout = route.timeout if route.timeout is not None else 10 * self.period
        self.max_age = route.max_age if route.max_age is not None else self.timeout

    def sample_time(self, n: int) -> float:
        return self.start_time + n * self.period


class RouteSender:
    def __init__(self, route: RouteConfig, codec: FrameCodec, transport: Transport, timing: RouteTiming,
                 authenticator: FrameAuthenticator | None = None) -> None:
        self.route = route
        self.codec = codec
        self.transport = transport
        self.timing = timing
        self.authenticator = authenticator
        self.injector = FaultInjector(route.faults)
        self.counts = dict.fromkeys(SENDER_COUNTS, 0)
        transport.register(tx_id=(route.frame_id, route.extended))

    def send(self, step: int, now: float, values: Sequence[float]) -> None:
        if step % self.timing.period_steps == 0:
            n = step // self.timing.period_steps
            if self.route.encoding == "fixed":
                counts = self.codec.quantize(values)
            else:
                counts = [int(round(v)) for v in values]
                self.counts["non_integer"] += sum(1 for v, c in zip(values, counts) if v != c)
            data, saturated = self.codec.encode(counts, n % SEQ_MODULO, authenticator=self.authenticator,
                                                freshness=n)
            self.counts["samples"] += 1
            self.counts["saturated"] += saturated
            self.injector.submit(WireFrame(self.route.frame_id, data, self.route.fd, self.timing.sample_time(n),
                                           self.route.extended), now)
        due = self.injector.release(now)
        if due:
            self.transport.transmit(due, now)

    def statistics(self) -> dict:
        return {**self.counts, "injected": dict(self.injector.counts), "in_flight": self.injector.pending()}

    def checkpoint_state(self) -> dict:
        return {"counts": dict(self.counts), "injector": self.injector.checkpoint_state()}

    def restore_state(self, state: dict) -> None:
        self.counts = {k: int(state["counts"][k]) for k in SENDER_COUNTS}
        self.injector.restore_state(state["injector"])


class RouteReceiver:
    COUNTERS = ("received", "delivered", "format_errors", "length_errors", "crc_errors", "saturated",
                "auth_errors", "duplicates", "out_of_order", "implausible", "late", "missing", "timeouts")

    def __init__(self, route: RouteConfig, codec: FrameCodec, transport: Transport, timing: RouteTiming,
                 slack_periods: int = 0, authenticator: FrameAuthenticator | None = None,
                 sender_phase: float = 0.0) -> None:
        self.route = route
        self.codec = codec
        self.transport = transport
        self.timing = timing
        self.slack_periods = slack_periods
        self.sender_phase = sender_phase      # hil: the sending node samples this long after t0 + n * period
        self.authenticator = authenticator
        self.inbox = transport.register(rx_id=(route.frame_id, route.extended))
        self.counts = dict.fromkeys(self.COUNTERS, 0)
        self.auth_counts = {"auth_forged": 0, "auth_replayed": 0}
        # plausibility: counts per period each signal may move (max_velocity * period / scale)
        self.count_rates = tuple(v * timing.period / s for v, s in zip(route.max_velocity, route.scale))
        self.last_counts: tuple[int, ...] | None = None
        self.last_delivered = -1
        # fleets: faults of this receiving side (its own injector on the frames it reads)
        self.injector = FaultInjector(route.receive_faults) if route.receive_faults is not None else None
        self.last_n = -1
        self.last_fresh = timing.start_time   # sample time of the newest delivered frame
        self.fault = False
        self.valid_run = 0
        self.fault_time = 0.0
        self._seen: set[int] = set()
        self._gaps: set[int] = set()
        self._prev_now: float | None = None
        self.ages: list[float] = []
        self._early: list[ReceivedFrame] = []     # frames stamped after the current point: kept until theirs
        self.early = 0                            # frames that had to wait so (a stalled node catching up)

    def _unwrap(self, seq: int, now: float) -> int:
        newest = math.floor((now - self.timing.start_time) / self.timing.period + 1e-6) + self.slack_periods
        return newest - ((newest - seq) % SEQ_MODULO)

    def _stale(self, counter: str) -> None:
        if self.authenticator is None:
            self.counts[counter] += 1
        else:
            self.counts["auth_errors"] += 1
            self.auth_counts["auth_replayed"] += 1

    def _implausible(self, counts: Sequence[int], n: int) -> bool:
        if not self.count_rates or self.last_counts is None:
            return False
        periods = n - self.last_delivered
        return any(abs(c - last) > rate * periods + 1
                   for c, last, rate in zip(counts, self.last_counts, self.count_rates))

    def _judge(self, received: ReceivedFrame, now: float):
        counts = self.counts
        counts["received"] += 1
        data = received.data
        if received.fd != self.route.fd:
            counts["format_errors"] += 1
            self.valid_run = 0
            return None
        try:
            frame = self.codec.decode(data)
        except FrameError as err:
            counts[err.counter] += 1
            self.valid_run = 0
            return None
        n = self._unwrap(frame.seq, now)
        if self.authenticator is not None and not self.authenticator.verify(n, data):
            counts["auth_errors"] += 1
            self.auth_counts["auth_forged"] += 1
            self.valid_run = 0
            return None
        if n in self._seen:
            self._stale("duplicates")
            return None
        if n < self.last_n:
            self._stale("out_of_order")
            self._seen.add(n)
            if n in self._gaps:
                self._gaps.discard(n)
                counts["missing"] -= 1
            return None
        if self._implausible(frame.counts, n):
            counts["implausible"] += 1
            self.valid_run = 0
            return None
        gap = n - self.last_n - 1
        if gap > 0:
            counts["missing"] += gap
            self._gaps.update(range(max(self.last_n + 1, n - SEQ_MODULO), n))
        self.last_n = n
        self._seen.add(n)
        if len(self._seen) > 2 * SEQ_MODULO:
            floor = n - SEQ_MODULO
            self._seen = {s for s in self._seen if s > floor}
            self._gaps = {s for s in self._gaps if s > floor}
        age = now - (self.timing.sample_time(n) + self.sender_phase)
        if age > self.timing.max_age + TIME_EPS:
            counts["late"] += 1
            self.valid_run = 0
            return None
        counts["delivered"] += 1
        self.valid_run += 1
        self.last_counts, self.last_delivered = frame.counts, n
        self.last_fresh = self.timing.sample_time(n)
        self.ages.append(age)
        return frame

    def _arrived(self, now: float) -> list[ReceivedFrame]:
        """The frames read from the bus, through this side's own injector when it has one."""
        inbox = self.inbox
        frames = list(inbox)
        inbox.clear()
        if self.injector is None:
            return frames
        for frame in frames:
            self.injector.submit(WireFrame(frame.frame_id, frame.data, frame.fd, now, frame.extended), now)
        return [ReceivedFrame(f.frame_id, f.data, f.fd, now, f.extended) for f in self.injector.release(now)]

    def _ahead(self, received: ReceivedFrame, now: float, point: int) -> bool:
        """Whether a frame is stamped after sample `point` (a node behind its deadlines reads frames the
        others sent at later points); a frame that does not decode is judged (and refused) at once."""
        try:
            seq = self.codec.decode(received.data).seq
        except FrameError:
            return False
        return self._unwrap(seq, now) > point

    def receive(self, step: int, now: float) -> list[float] | None:
        self.transport.poll(step, now)
        newest = None
        point = step // self.timing.period_steps
        waiting, self._early = self._early, []
        kept = {id(f) for f in waiting}
        for received in waiting + self._arrived(now):
            if received.fd == self.route.fd and self._ahead(received, now, point):
                self._early.append(received)
                self.early += id(received) not in kept
                continue
            frame = self._judge(received, now)
            if frame is not None:
                newest = frame
        if self.fault and self._prev_now is not None:
            self.fault_time += now - self._prev_now
        self._prev_now = now
        stale = now - self.last_fresh > self.timing.timeout + TIME_EPS
        if self.fault:
            if not stale and self.valid_run >= self.route.recovery_frames:
                self.fault = False
        elif stale:
            self.fault = True
            self.valid_run = 0
            self.counts["timeouts"] += 1
        if newest is None:
            return None
        return self.codec.positions(newest.counts)

    # ----- checkpoints: counters, windows, fault state, frame ages, the frames waiting (inbox, early)
    _SCALARS = ("last_delivered", "last_n", "last_fresh", "fault", "valid_run", "fault_time", "_prev_now", "early")

    def checkpoint_state(self) -> dict:
        return {"counts": dict(self.counts), "auth_counts": dict(self.auth_counts),
                "last_counts": None if self.last_counts is None else list(self.last_counts),
                **{k: getattr(self, k) for k in self._SCALARS},
                "seen": sorted(self._seen), "gaps": sorted(self._gaps), "ages": np.asarray(self.ages, dtype=float),
                "early_frames": [wire_state(f) for f in self._early], "inbox": [wire_state(f) for f in self.inbox],
                "injector": None if self.injector is None else self.injector.checkpoint_state()}

    def restore_state(self, state: dict) -> None:
        self.counts = {k: int(state["counts"][k]) for k in self.COUNTERS}
        self.auth_counts = {k: int(v) for k, v in state["auth_counts"].items()}
        self.last_counts = None if state["last_counts"] is None else tuple(int(c) for c in state["last_counts"])
        for k in self._SCALARS:
            setattr(self, k, state[k])
        self.fault = bool(self.fault)
        self._seen, self._gaps = {int(n) for n in state["seen"]}, {int(n) for n in state["gaps"]}
        self.ages = state["ages"].tolist()
        self._early = [wire_frame(f, ReceivedFrame) for f in state["early_frames"]]
        self.inbox.clear()
        self.inbox.extend(wire_frame(f, ReceivedFrame) for f in state["inbox"])
        if self.injector is not None:
            self.injector.restore_state(state["injector"])

    def statistics(self) -> dict:
        age = percentiles(self.ages)
        extra = dict(self.auth_counts) if self.authenticator is not None else {}
        if self.injector is not None:
            extra["injected"] = dict(self.injector.counts)
            extra["in_flight"] = self.injector.pending()
        return {**self.counts, **extra, "early": self.early, "fault": int(self.fault), "fault_time": self.fault_time,
                "age_p50": age["p50"], "age_p99": age["p99"], "age_max": age["max"]}


def message_spec(route: RouteConfig, timing_period: float | None = None, authenticated: bool = False) -> MessageSpec:
    units = route.units or ("",) * len(route.scale)
    per = "count" if route.encoding == "counts" else "unit of the raw signal"
    return MessageSpec(route.name, route.frame_id, route.fd, route.scale, units=units, extended=route.extended,
                       authenticated=authenticated,
                       comments=tuple(f"{s} -> {d}; physical value = raw * factor {f!r} ({u or 'no unit'} per {per})"
                                      for s, d, f, u in zip(route.sources, route.destinations, route.scale, units)),
                       comment=f"route {route.name}", sender=route.sources[0].split(".")[0].upper(),
                       receiver=route.destinations[0].split(".")[0].upper(),
                       cycle_time_ms=int(round(timing_period * 1000)) if timing_period else 0)


class CanChannel(Channel):
    """One route as a Channel: send() at the sources' side, receive() at the destinations'."""

    def __init__(self, route: RouteConfig, transport: Transport, *, step_size: float, start_time: float = 0.0,
                 sends: bool = True, receives: bool = True, clock: Callable[[], float] | None = None,
                 slack_periods: int = 0, key: bytes | None = None, sender_phase: float = 0.0) -> None:
        self.route = route
        self.name = route.name
        self.sources = route.sources
        self.destinations = route.destinations
        self.fault_destination = route.fault_flag or None
        self.fault_key = f"can.{route.name}.fault"
        self.timing = RouteTiming(route, step_size, start_time)
        self.codec = codec_for(message_spec(route, authenticated=key is not None))
        self.transport = transport
        self.clock = clock
        authenticator = None if key is None else FrameAuthenticator(key, route.frame_id, route.extended)
        self.sender = RouteSender(route, self.codec, transport, self.timing, authenticator) if sends else None
        self.receiver = RouteReceiver(route, self.codec, transport, self.timing, slack_periods,
                                      authenticator, sender_phase) if receives else None
        transport.acquire()
        self._closed = False

    def _now(self, time: float) -> float:
        return self.clock() if self.clock is not None else time

    def send(self, step: int, time: float, values: Sequence[float]) -> None:
        if self.sender is not None:
            self.sender.send(step, self._now(time), values)

    def receive(self, step: int, time: float) -> Sequence[float] | None:
        if self.receiver is None:
            return None
        return self.receiver.receive(step, self._now(time))

    def fault_outputs(self) -> dict[str, float]:
        if self.receiver is None:
            return {}
        return {self.fault_key: 1.0 if self.receiver.fault else 0.0}

    def statistics(self) -> dict:
        stats: dict = {"frame_id": self.route.frame_id, "extended": self.route.extended, "fd": self.route.fd,
                       **({"slave": self.route.slave} if self.route.slave is not None else {}),
                       "authenticated": self.codec.authenticated, "period": self.timing.period}
        if self.sender is not None:
            stats["sender"] = self.sender.statistics()
        if self.receiver is not None:
            stats["receiver"] = self.receiver.statistics()
        return stats

    def checkpoint_state(self) -> dict:
        return {"sender": None if self.sender is None else self.sender.checkpoint_state(),
                "receiver": None if self.receiver is None else self.receiver.checkpoint_state()}

    def restore_state(self, state: dict) -> None:
        for end in ("sender", "receiver"):
            if (getattr(self, end) is None) != (state[end] is None):
                raise ValueError(f"route {self.name}: the checkpoint's {end} does not match the run's")
            if state[end] is not None:
                getattr(self, end).restore_state(state[end])

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.transport.release()


def instance_of(variable: str) -> str:
    return variable.split(".", 1)[0]


def routes_dbc(config: CanConfig, step_size: float) -> str:
    """DBC text of every route of `config` (factor = the route's scale)."""
    specs = [message_spec(r, RouteTiming(r, step_size, 0.0).period, config.auth != "none") for r in config.routes]
    return render_dbc(specs, "robosync CAN adapter routes (see orchestrator/can/dbc.py for the layout)")


def build_channels(config: CanConfig, step_size: float, start_time: float = 0.0, *,
                   nodes: Mapping[int, Collection[str]] | None = None, node: int | None = None,
                   clock: Callable[[], float] | None = None, log_path: str | None = None,
                   handshake_timeout: float | None = None) -> list[CanChannel]:
    """Open the bus of `config` and make one CanChannel per route.

    One process (lockstep): `nodes` None, every route sends and receives here.
    Several processes: `nodes` maps a node id to the instances it hosts and `node` is this
    process; a route sends where its sources live and receives where its destinations live.
    """
    key = None if config.auth == "none" else load_key(config.auth_key_env, config.auth_key_file)
    log_file = config.log if log_path is None else log_path
    log = BusLog(log_file) if log_file else None
    bus = open_bus(config.interface, config.channel, config.fd, config.bus_options)
    try:
        if config.barrier:
            if nodes is None or node is None:
                raise CanConfigError([("can.barrier", "needs the process layout (nodes, node)")])
            owner = {(r.frame_id, r.extended): n for r in config.routes for n, hosted in nodes.items()
                     if instance_of(r.sources[0]) in hosted}
            transport: Transport = BarrierTransport(bus, log, node=node, peers=nodes.keys(), frame_owner=owner,
                                                    marker_id=config.barrier_id, timeout=config.barrier_timeout)
            transport.handshake(handshake_timeout)
        elif nodes is not None and node is not None:
            owner = {(r.frame_id, r.extended): n for r in config.routes for n, hosted in nodes.items()
                     if instance_of(r.sources[0]) in hosted}
            transport = NodeTransport(bus, log, node=node, frame_owner=owner)
        else:
            transport = TRANSPORTS[config.mode](bus, log)
        hosted = None if nodes is None else set(nodes[node])
        slack = 1 if config.mode == "realtime" else 0
        channels = []
        for route in config.routes:
            sends = (hosted is None or instance_of(route.sources[0]) in hosted) and not route.broadcast_of
            receives = hosted is None or instance_of(route.destinations[0]) in hosted
            phase = 0.0
            if config.mode == "realtime" and nodes is not None:   # realtime.Pacer: followers wake later
                sender = next((k for k, members in nodes.items() if instance_of(route.sources[0]) in members), None)
                phase = 0.0 if sender == min(nodes) else PHASE * RouteTiming(route, step_size, start_time).period \
                    / RouteTiming(route, step_size, start_time).period_steps
            channels.append(CanChannel(route, transport, step_size=step_size, start_time=start_time, sends=sends,
                                       receives=receives, clock=clock, slack_periods=slack, key=key,
                                       sender_phase=phase))
    except BaseException:
        bus.shutdown()
        if log is not None:
            log.close()
        raise
    return channels


def finish_step(channels: Sequence[CanChannel], step: int, time: float) -> None:
    """End of a communication point: once per transport (markers, barrier wait)."""
    seen = set()
    for channel in channels:
        if id(channel.transport) not in seen:
            seen.add(id(channel.transport))
            channel.transport.finish_step(step, channel._now(time))
