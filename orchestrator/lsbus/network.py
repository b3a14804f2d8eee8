"""One FMI-LS-BUS network at run time: the importer's event sequence and the stepping of its FMUs.

Every member FMU (the instances holding the network's terminals, and a bus simulation FMU) is instantiated with
eventModeUsed = true and stepped by the network (`NetworkPartition`, a channels.Partition), never alone.

An event at time t (all members in Event Mode): due countdown Tx_Clocks are set; every active Tx_Data is read
(a triggered output Tx_Clock is active when fmi3GetClock says so) and handed on: bus = "direct" to the other
terminal's Rx_Data, a bus FMU's node terminal to its partner, the integrated bus to the C timing model
(orchestrator/_clib.py, src_c/lsbus/can_bus.c) whose events due at t become Confirm / Transmit / Bus Error /
Arbitration Lost operations; each Rx_Data set is followed by its Rx_Clock. This repeats until no Tx_Clock is
active (a bus FMU forwards in the same event). The countdown intervals are read (fmi3GetIntervalDecimal, qualifier
Changed: the next tick), and, once the outputs are read, fmi3UpdateDiscreteStates, the intervals again and
fmi3EnterStepMode.

At a communication point the event runs as the network's channel (`NetworkChannel`), after the inputs of the
members are set and before their outputs are read, so a frame sent at t_n carries the inputs of t_n and an ideal
bus delivers it at t_n. Inside a communication step the members are stepped together from event to event (the
next countdown tick, the bus's next frame end), each event handled in place; an event due at the end of the step
waits for the communication point.

The native loop (orchestrator/native.py) runs the same sequence in C (orchestrator/native/lsbus_network.c), call
for call: `Network.native_support` says where it cannot, `fill_native` hands it the network's state and
`from_native` takes it back.
"""
from __future__ import annotations

import ctypes
import math
from pathlib import Path

from orchestrator import _clib
from orchestrator.channels import Channel, Partition
from orchestrator.errors import ChannelError, FmuCallError

from orchestrator.can import lsbus as ops
from orchestrator.can.bus import BusLog

from .config import NetworkSpec, TerminalRef

MAX_ITERATIONS = 64          # Tx -> Rx hand-overs within one event (a bus FMU forwards in the same event)
BUS_OUTPUTS = ("frames", "bus_load", "bus_errors", "arbitration_lost", "dropped")
COUNTERS = ("received", "corrupted", "lost", "duplicated", "reordered", "implausible", "foreign", "auth_errors",
            "confirmed", "bus_errors", "fault")


class Network:
    """The state shared by a network's channel and partition."""

    def __init__(self, spec: NetworkSpec, system, scenario=None):
        self.spec, self.system = spec, system
        self.members = spec.members
        self.slaves: dict = {}
        self.calls: dict[str, Fmi3Calls] = {}
        self.in_event = False
        self.terminals = spec.terminals + spec.bus_terminals
        self.partner: dict[int, list[int]] = {}
        n = len(spec.terminals)
        if spec.bus == "direct":
            self.partner = {0: [1], 1: [0]}
        elif spec.bus_terminals:
            self.partner = {**{i: [n + i] for i in range(n)}, **{n + i: [i] for i in range(n)}}
        self.next_tick: dict[int, float] = {}        # terminal index -> next countdown tick
        self.ticked = [0.0] * len(self.terminals)    # Tx_Clock ticked at the last event (recorded 0/1)
        self.frames = self.delivered = 0
        self.bus = None
        if spec.bus == "integrated":
            from .bus import CBus                     # the C timing model through _clib (ctypes)
            self.bus = CBus(len(spec.terminals), spec.baud_rate, spec.data_baud_rate, spec.error_probability,
                            spec.seed)
        self.scenario = scenario          # a relative log goes to its output_dir of the run (resolved when opened)
        self.logger = None
        self._logged_at, self._logged = None, set()
        self.time = 0.0
        self.columns = [f"lsbus.{spec.name}.{t.instance}.{t.terminal}.Tx_Clock" for t in self.terminals]
        self.native = None                # the C state (_clib.NativeNetwork) while the native loop steps it

    def member_names(self, term: TerminalRef) -> dict[str, str]:
        """member -> variable name of a terminal."""
        variables = self.system.instances[term.instance].description.variables
        by_vr = {v.vr: v.name for v in variables.values()}
        return {m: by_vr[vr] for m, vr in term.vrs.items()}

    # ----- FMI calls

    def enter_event_mode(self, t: float) -> None:
        for calls in self.calls.values():
            calls.enter_event_mode(t)
        self.in_event = True

    def leave_event_mode(self, t: float) -> None:
        """fmi3UpdateDiscreteStates until no member needs another, the countdown intervals again (an FMU may
        know them only once its discrete states are updated, e.g. the standard's demo bus), fmi3EnterStepMode."""
        for name, calls in self.calls.items():
            for _ in range(MAX_ITERATIONS):
                if not calls.update_discrete_states(t):
                    break
            else:
                raise ChannelError(f"lsbus.{self.spec.name}: '{name}' still needs discrete-state updates after "
                                   f"{MAX_ITERATIONS} fmi3UpdateDiscreteStates at t={t:.9g} s")
        self._read_intervals(t)
        for calls in self.calls.values():
            calls.enter_step_mode(t)
        self.in_event = False

    # ----- the event

    def event(self, t: float) -> None:
        """The LS-BUS exchange at time t, all members in Event Mode (module docstring). A Tx_Clock can only
        become active again in the same event at a terminal that was just given Rx_Data (or a countdown clock
        set again: an interval of 0), so after the first round only those are asked."""
        self.time = t
        self.ticked = [0.0] * len(self.terminals)
        asked = range(len(self.terminals))
        for _ in range(MAX_ITERATIONS):
            due = [i for i, tick in self.next_tick.items() if tick <= t + self._eps(t)]
            for i in due:
                term = self.terminals[i]
                self.calls[term.instance].set_clock(term.vrs["Tx_Clock"], t)
                del self.next_tick[i]
            inbox: dict[int, list[bytes]] = {}
            for i in sorted({*asked, *due}):
                term = self.terminals[i]
                if term.countdown:
                    if i not in due:
                        continue
                elif not self.calls[term.instance].get_clock(term.vrs["Tx_Clock"], t):
                    continue
                self.ticked[i] = 1.0
                self._route(i, self.calls[term.instance].get_binary(term.vrs["Tx_Data"], t), t, inbox)
            if self.bus is not None:
                self._bus_events(t, inbox)
            for i, parts in inbox.items():
                term = self.terminals[i]
                calls = self.calls[term.instance]
                calls.set_binary(term.vrs["Rx_Data"], b"".join(parts), t)
                calls.set_clock(term.vrs["Rx_Clock"], t)
            self._read_intervals(t)
            asked = set(inbox)
            if not asked and not any(tick <= t + self._eps(t) for tick in self.next_tick.values()):
                return
        raise ChannelError(f"lsbus.{self.spec.name}: Tx_Clocks still active after {MAX_ITERATIONS} hand-overs "
                           f"at t={t:.9g} s")

    def _route(self, i: int, data: bytes, t: float, inbox: dict) -> None:
        if not data:
            return
        if self.bus is None:
            for j in self.partner.get(i, []):
                inbox.setdefault(j, []).append(data)
            if self.spec.log:          # a bus FMU's frames to a node: logged once per frame and instant, as Rx
                self._log(data, t, rx=i >= len(self.spec.terminals))
            return
        try:
            operations = ops.decode_all(data)
        except ops.LsBusError as e:
            raise ChannelError(f"lsbus.{self.spec.name}: Tx_Data of '{self.terminals[i].instance}."
                               f"{self.terminals[i].terminal}' at t={t:.9g} s: {e}") from None
        for op in operations:
            if isinstance(op, (ops.CanTransmit, ops.CanFdTransmit)):
                self.bus.submit(t, i, op)
                self.frames += 1
                self._log(ops.encode(op), t, rx=False)
            elif isinstance(op, ops.Configuration) and op.kind == 4:
                self.bus.set_arbitration_lost_behavior(i, op.value)

    def _bus_events(self, t: float, inbox: dict) -> None:
        for kind, node, frame, code in self.bus.advance(t):
            if kind == 1:                                   # delivered: Confirm to the sender, the frame to others
                self.delivered += 1
                inbox.setdefault(node, []).append(ops.encode(ops.Confirm(frame.id)))
                data = ops.encode(frame)
                for j in range(len(self.spec.terminals)):
                    if j != node:
                        inbox.setdefault(j, []).append(data)
                self._log(data, t, rx=True)
            elif kind == 2:              # bus error: the sender (primary error flag) and the others (secondary)
                for j in range(len(self.spec.terminals)):
                    flag = ops.ErrorFlag.PRIMARY_ERROR_FLAG if j == node else ops.ErrorFlag.SECONDARY_ERROR_FLAG
                    inbox.setdefault(j, []).append(ops.encode(ops.BusError(frame.id, ops.ErrorCode(code), flag,
                                                                           j == node)))
            elif kind == 3:
                inbox.setdefault(node, []).append(ops.encode(ops.ArbitrationLost(frame.id)))

    def _read_intervals(self, t: float) -> None:
        for i, term in enumerate(self.terminals):
            if not term.countdown:
                continue
            interval, qualifier = self.calls[term.instance].interval(term.vrs["Tx_Clock"], t)
            if qualifier == 2:                              # fmi3IntervalChanged
                if not interval >= 0 or not math.isfinite(interval):
                    raise ChannelError(f"lsbus.{self.spec.name}: '{term.instance}' gave the countdown interval "
                                       f"{interval!r} s at t={t:.9g} s")
                self.next_tick[i] = t + interval

    # ----- time

    @staticmethod
    def _eps(t: float) -> float:
        return 1e-12 * max(1.0, abs(t))

    def next_event(self, after: float) -> float:
        times = [tick for tick in self.next_tick.values()]
        if self.bus is not None:
            nxt = self.bus.next_event_time()
            if nxt >= 0:
                times.append(nxt)
        times = [x for x in times if x > after + self._eps(after)]
        return min(times) if times else math.inf

    def due(self, t: float) -> bool:
        if any(tick <= t + self._eps(t) for tick in self.next_tick.values()):
            return True
        if self.bus is not None:
            nxt = self.bus.next_event_time()
            return 0 <= nxt <= t + self._eps(t)
        return False

    # ----- the native loop (orchestrator/native/lsbus_network.c)

    def native_support(self) -> str | None:
        """None if the native loop can step this network, else why not (summary.json `stepping`)."""
        name = f"LS-BUS network {self.spec.name}"
        if self.spec.log:
            return f"{name} writes a bus log (python-can writers, in Python)"
        if len(self.terminals) > _clib.NET_MAX_TERMINALS or len(self.members) > _clib.NET_MAX_MEMBERS:
            return f"{name} has more than {_clib.NET_MAX_TERMINALS} terminals or {_clib.NET_MAX_MEMBERS} FMUs"
        if any(len(js) > 1 for js in self.partner.values()):
            return f"{name} hands a Tx_Data to more than one terminal"
        return None

    def fill_native(self, net: "_clib.NativeNetwork", ticked: int) -> None:
        """The network's members, terminals and state into `net`; `ticked`: the address of its recorded Tx_Clock
        columns (doubles). The Python state is taken back by `from_native`."""
        net.composition = 2 if self.bus is not None else 1 if self.spec.bus_terminals else 0
        net.n_nodes, net.n_terminals, net.n_members = len(self.spec.terminals), len(self.terminals), len(self.members)
        index = {name: k for k, name in enumerate(self.calls)}       # (the order network.py steps them in)
        for k, name in enumerate(self.calls):
            slave = self.slaves[name]
            member = net.members[k]
            member.component = slave.fmu.component
            for f, function in enumerate(_clib.NET_FUNCTIONS):
                setattr(member, f"f{f}", ctypes.cast(getattr(slave.fmu.dll, function), ctypes.c_void_p).value)
        for i, term in enumerate(self.terminals):
            t = net.terminals[i]
            t.member, t.countdown = index[term.instance], int(term.countdown)
            t.partner = self.partner.get(i, [-1])[0]
            t.tx_data, t.tx_clock = term.vrs["Tx_Data"], term.vrs["Tx_Clock"]
            t.rx_data, t.rx_clock = term.vrs["Rx_Data"], term.vrs["Rx_Clock"]
        net.bus = ctypes.addressof(self.bus.bus) if self.bus is not None else None     # shared with CBus
        net.ticked = ctypes.cast(ticked, ctypes.POINTER(ctypes.c_double))
        for i, value in enumerate(self.ticked):
            net.ticked[i] = value
        net.in_event, net.time = int(self.in_event), self.time
        net.frames, net.delivered = self.frames, self.delivered
        for order, (i, tick) in enumerate(self.next_tick.items()):
            net.has_tick[i], net.next_tick[i], net.tick_order[i] = 1, tick, order
        net.ticks_set = len(self.next_tick)
        self.native = net

    def from_native(self) -> None:
        """The state the native loop left (the results, the counters, a Python step after it)."""
        net = self.native
        if net is None:
            return
        self.ticked = [net.ticked[i] for i in range(len(self.terminals))]
        self.in_event, self.time = bool(net.in_event), net.time
        self.frames, self.delivered = int(net.frames), int(net.delivered)
        ticks = sorted((net.tick_order[i], i) for i in range(len(self.terminals)) if net.has_tick[i])
        self.next_tick = {i: net.next_tick[i] for _, i in ticks}
        self.native = None

    def native_error(self) -> Exception:
        """The error the Python importer raises for the failure the C network reported."""
        net, name = self.native, f"lsbus.{self.spec.name}"
        t, code = net.error_time, net.error
        member = list(self.calls)[net.error_member] if 0 <= net.error_member < len(self.calls) else None
        function = _clib.NET_FUNCTIONS[net.error_function]
        term = self.terminals[net.error_terminal] if 0 <= net.error_terminal < len(self.terminals) else None
        if code == 1:
            return self.slaves[member].error(function, net.error_status, t)
        if code == 2:
            return FmuCallError(member, function, 0, "the FMU requested termination " +
                                self.slaves[member].last_message(), t, None)
        if code == 3:
            return ChannelError(f"{name}: '{member}' still needs discrete-state updates after {MAX_ITERATIONS} "
                                f"fmi3UpdateDiscreteStates at t={t:.9g} s")
        if code == 4:
            return ChannelError(f"{name}: Tx_Clocks still active after {MAX_ITERATIONS} hand-overs at t={t:.9g} s")
        if code == 5:
            why = _clib.lsbus_library().lsbus_strerror(net.error_code).decode()
            return ChannelError(f"{name}: Tx_Data of '{term.instance}.{term.terminal}' at t={t:.9g} s: offset "
                                f"{int(net.error_value)}: {why}")
        if code == 6:
            from .bus import REASONS
            function = ("can_bus_submit", "can_bus_set_arbitration_lost_behavior", "can_bus_advance",
                        "lsbus_encode")[int(net.error_value)]
            reason = REASONS.get(net.error_code) or _clib.lsbus_library().lsbus_strerror(net.error_code).decode()
            return ChannelError(f"integrated LS-BUS bus: {function} returned {net.error_code} ({reason})")
        if code == 7:
            return ChannelError(f"{name}: '{term.instance}' gave the countdown interval {net.error_value!r} s at "
                                f"t={t:.9g} s")
        return ChannelError(f"{name}: more than {_clib.NET_INBOX_BYTES} bytes of Rx_Data for "
                            f"'{term.instance}.{term.terminal}' in one hand-over at t={t:.9g} s")

    # ----- log and results

    def _log(self, data: bytes, t: float, rx: bool) -> None:
        if not self.spec.log:
            return
        if self.logger is None:                            # python-can's writers (orchestrator.can.bus)
            path = Path(self.spec.log)
            base = getattr(self.scenario, "output_dir", None)
            self.logger = BusLog(path if path.is_absolute() or base is None else Path(base) / path)
        if t != self._logged_at:
            self._logged_at, self._logged = t, set()
        for op in ops.decode_all(data):
            if isinstance(op, (ops.CanTransmit, ops.CanFdTransmit)):
                if rx and self.bus is None:
                    if op in self._logged:
                        continue
                    self._logged.add(op)
                msg = ops.to_message(op, timestamp=t)
                msg.is_rx, msg.channel = rx, self.spec.name
                self.logger.write(msg)

    def statistics(self) -> dict:
        stats = {"network": self.spec.name, "bus": self.spec.bus}
        if self.bus is not None:
            stats["baud_rate"] = self.spec.baud_rate
        if self.bus is not None:
            stats.update(self.bus.statistics(self.time))
        elif self.spec.bus in self.slaves:                  # a bus FMU: its own counters where it has them
            slave = self.slaves[self.spec.bus]
            try:
                stats.update({n: slave.get(n) for n in BUS_OUTPUTS if n in slave.description.variables})
            except Exception:   # noqa: BLE001 (a freed instance: no counters)
                pass
        receivers = {}
        for term in self.spec.terminals:
            slave = self.slaves.get(term.instance)
            if slave is None:
                continue
            names = [n for n in COUNTERS if n in slave.description.variables]
            try:
                receivers[term.instance] = {n: slave.get(n) for n in names}
            except Exception:   # noqa: BLE001 (a freed instance: no counters)
                continue
        stats["nodes"] = receivers
        return stats

    def close(self) -> None:
        if self.logger is not None:
            self.logger.close()
            self.logger = None


class NetworkChannel(Channel):
    """The event of a communication point, at its place in the schedule (after the members' inputs are set,
    before their outputs are read); records each Tx_Clock as a 0/1 column lsbus.<network>.<instance>.Tx_Clock."""

    def __init__(self, network: Network):
        self.network = network
        self.sources = self.destinations = ()
        self.after_inputs_of = self.before_outputs_of = network.members
        self._columns = network.columns

    def send(self, step, time, values):
        if self.network.in_event:
            self.network.event(time)

    def receive(self, step, time):
        return None

    def fault_outputs(self) -> dict[str, float]:
        return dict(zip(self._columns, self.network.ticked))

    def native_support(self) -> str | None:
        return self.network.native_support()

    def ssp_connections(self) -> list[tuple[str, str]]:
        """The network as SSP connections of its terminals' members (orchestrator/ssp.py): Tx_Data -> Rx_Data and
        a triggered Tx_Clock -> Rx_Clock of each pair of wired terminals (direct, or node <-> bus FMU terminal).
        The integrated bus has no SSP element: its terminals are wired to each other only when there are two."""
        net = self.network
        pairs = {i: js for i, js in net.partner.items()}
        if net.spec.bus == "integrated" and len(net.terminals) == 2:
            pairs = {0: [1], 1: [0]}
        connections = []
        for i, js in pairs.items():
            a = net.terminals[i]
            for j in js:
                b = net.terminals[j]
                names_a, names_b = net.member_names(a), net.member_names(b)
                connections.append((f"{a.instance}.{names_a['Tx_Data']}", f"{b.instance}.{names_b['Rx_Data']}"))
                if not a.countdown:
                    connections.append((f"{a.instance}.{names_a['Tx_Clock']}",
                                        f"{b.instance}.{names_b['Rx_Clock']}"))
        return connections

    def statistics(self) -> dict:
        return self.network.statistics()

    def close(self) -> None:
        self.network.close()


class NetworkPartition(Partition):
    """The members of a network, stepped together between its events."""

    def __init__(self, network: Network, channel: NetworkChannel | None = None):
        self.network = network
        self.instances = network.members
        self.channel = channel            # its event (the native loop runs both: orchestrator/native.py)

    def native_support(self) -> str | None:
        return self.network.native_support()

    def native_network(self, net, ticked: int) -> None:
        self.network.fill_native(net, ticked)

    def native_done(self) -> None:
        self.network.from_native()

    def native_error(self) -> Exception:
        return self.network.native_error()

    def event_mode(self, instance: str) -> bool:
        return True

    def bind(self, slaves: dict) -> None:
        self.network.slaves = {name: slaves[name] for name in self.instances}

    def _bind_calls(self) -> None:
        self.network.calls = {name: Fmi3Calls(self.network.slaves[name]) for name in self.instances}

    def start(self, time: float) -> None:
        self._bind_calls()                            # (the instances exist now)
        self.network.in_event = True                  # with eventModeUsed, Event Mode follows initialization
        self.network.time = time

    def step(self, time: float, step: float) -> int:
        net = self.network
        calls = list(net.calls.values())
        if net.in_event:
            net.leave_event_mode(time)
        end = time + step
        t = time
        while t < end - net._eps(end):
            target = min(end, net.next_event(t))
            needs = False
            for c in calls:
                needs = c.do_step(t, target - t) or needs
            t = target
            if needs or net.due(t):
                net.enter_event_mode(t)
                if t < end - net._eps(end):          # inside the communication step: handled here
                    net.event(t)
                    net.leave_event_mode(t)
        return 0


class Fmi3Calls:
    """The FMI 3 calls of one member, bound once to its C functions (as FmuSlave.stepper does for doStep):
    each status checked, an error raised with the FMU's last message."""

    def __init__(self, slave):
        from fmpy.fmi3 import fmi3Binary
        self.slave = slave
        dll, self.component = slave.fmu.dll, slave.fmu.component
        self.fn = {name: getattr(dll, name) for name in (
            "fmi3EnterEventMode", "fmi3EnterStepMode", "fmi3UpdateDiscreteStates", "fmi3GetClock", "fmi3SetClock",
            "fmi3GetBinary", "fmi3SetBinary", "fmi3GetIntervalDecimal", "fmi3DoStep")}
        self.vr = (ctypes.c_uint32 * 1)()
        self.clock = (ctypes.c_bool * 1)()
        self.active = (ctypes.c_bool * 1)(True)
        self.flags = [ctypes.c_bool() for _ in range(5)]
        self.refs = [ctypes.byref(f) for f in self.flags]
        self.time_value = ctypes.c_double()
        self.time_ref = ctypes.byref(self.time_value)
        self.size = (ctypes.c_size_t * 1)()
        self.binary = (fmi3Binary * 1)()
        self.binary_type = fmi3Binary
        self.interval_value = (ctypes.c_double * 1)()
        self.qualifier = (ctypes.c_int * 1)()

    def _check(self, function: str, status: int, t: float) -> None:
        if status > 1:
            raise self.slave.error(function, status, t)

    def enter_event_mode(self, t: float) -> None:
        self._check("fmi3EnterEventMode", self.fn["fmi3EnterEventMode"](self.component), t)

    def enter_step_mode(self, t: float) -> None:
        self._check("fmi3EnterStepMode", self.fn["fmi3EnterStepMode"](self.component), t)

    def update_discrete_states(self, t: float) -> bool:
        """True while the FMU needs another update."""
        r = self.refs
        self._check("fmi3UpdateDiscreteStates",
                    self.fn["fmi3UpdateDiscreteStates"](self.component, r[0], r[1], r[2], r[3], r[4], self.time_ref),
                    t)
        if self.flags[1].value:
            raise FmuCallError(self.slave.instance_name, "fmi3UpdateDiscreteStates", 0,
                               "the FMU requested termination " + self.slave.last_message(), t, None)
        return self.flags[0].value

    def get_clock(self, vr: int, t: float) -> bool:
        self.vr[0] = vr
        self._check("fmi3GetClock", self.fn["fmi3GetClock"](self.component, self.vr, 1, self.clock), t)
        return bool(self.clock[0])

    def set_clock(self, vr: int, t: float) -> None:
        self.vr[0] = vr
        self._check("fmi3SetClock", self.fn["fmi3SetClock"](self.component, self.vr, 1, self.active), t)

    def get_binary(self, vr: int, t: float) -> bytes:
        self.vr[0] = vr
        self._check("fmi3GetBinary", self.fn["fmi3GetBinary"](self.component, self.vr, 1, self.size, self.binary, 1),
                    t)
        return ctypes.string_at(self.binary[0], self.size[0]) if self.binary[0] and self.size[0] else b""

    def set_binary(self, vr: int, data: bytes, t: float) -> None:
        self.vr[0] = vr
        buffer = (ctypes.c_uint8 * max(1, len(data))).from_buffer_copy(data.ljust(1, b"\0"))
        self.size[0] = len(data)
        values = (self.binary_type * 1)(ctypes.cast(buffer, self.binary_type))
        self._check("fmi3SetBinary", self.fn["fmi3SetBinary"](self.component, self.vr, 1, self.size, values, 1), t)

    def interval(self, vr: int, t: float) -> tuple[float, int]:
        self.vr[0] = vr
        self._check("fmi3GetIntervalDecimal", self.fn["fmi3GetIntervalDecimal"](
            self.component, self.vr, 1, self.interval_value, self.qualifier), t)
        return self.interval_value[0], self.qualifier[0]

    def do_step(self, t: float, h: float) -> bool:
        """doStep(t, h); True if the FMU asks for event handling."""
        r = self.refs
        status = self.fn["fmi3DoStep"](self.component, t, h, True, r[0], r[1], r[2], self.time_ref)
        self._check("fmi3DoStep", status, t)
        if self.flags[1].value:
            raise FmuCallError(self.slave.instance_name, "fmi3DoStep", 0,
                               "the FMU requested termination " + self.slave.last_message(), t, None)
        return self.flags[0].value
