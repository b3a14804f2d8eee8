"""The `[can]` section inside the orchestrator: each route becomes a channel of the system.

Registered on import of `orchestrator.can` as the hook of the `[can]` section. It

- expands vector references (`"master.count"` -> `master.count[1]`, ...), fills a route's
  `units` left out with the units its destination inputs declare (the DBC unit of the scaled
  value: rad, m, N.m), and fills a route's `scale` left out for `inst.count[i]` sources with `inst.encoder_resolution[i]` (a given
  scale must equal it: a wrong factor would silently scale the positions);
- turns every problem (the [can] schema, unknown or wrong-causality variables) into one
  ValidationError naming `file: can.route[i].key`;
- replaces the direct `[[connections]]` feeding a route's destination or fault flag;
- opens the bus at the first communication point, so `orchestrator validate` opens nothing;
  a relative `log` path is resolved against the run's output directory and the routes' DBC
  is written next to the log;
- fault flags: each receiving route records column `can.<route>.fault`; a FaultFlagChannel per
  `fault_flag` input writes 1/0 at every communication point, after its routes received:
  raised while any route naming that input is faulty;
- after every communication point: `finish_step()`, and in `orchestrator hil` the real-time
  pacing of `realtime.Pacer` (mode = "realtime" in a one-process `orchestrator run` runs on
  simulation time like lockstep, the receivers tolerating frames one period early).
"""
from __future__ import annotations

import copy
import dataclasses
import ipaddress
import os
import re
from collections.abc import Mapping
from pathlib import Path

from orchestrator.algorithm import steps_between
from orchestrator.channels import Channel, SectionChannels, register_section_hook
from orchestrator.errors import ChannelError, ValidationError
from orchestrator.scenario import expand_reference
from orchestrator.system import Problem

from .auth import load_key
from .bus import BusLog, open_bus
from .config import CanConfig, parse
from .errors import CanConfigError
from .fleet_routes import expand_can_section
from .native_channel import NativeChannels
from .realtime import Pacer, realtime_teardown
from .route import CanChannel, build_channels, finish_step, routes_dbc

HOT_PATH_ENV = "ROBOSYNC_HIL_HOT_PATH"   # "python": a hil node runs its routes in Python (for comparisons)
COUNT_SOURCE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\.count\[([0-9]+)\]$")


@dataclasses.dataclass
class NodeLayout:
    """This process's part of an `orchestrator hil` run (set by orchestrator.can.hil)."""
    nodes: Mapping[int, tuple[str, ...]]   # node id -> instances it hosts
    node: int                              # this process
    table: dict                            # the [can] section resolved in the parent (scales, vectors)
    peer_timeout: float = 10.0             # s to wait for the other nodes at the start
    session: "CanSession | None" = None    # filled by the hook


# ---------------------------------------------------------------- resolving the section

def _start_value(system, reference: str):
    instance, _, variable = reference.partition(".")
    inst = system.instances[instance]
    if variable in inst.parameters:
        return inst.parameters[variable]
    var = inst.description.variables.get(variable)
    return var.start if var is not None else None


def _expand(system, references) -> list:
    if not isinstance(references, list) or not all(isinstance(r, str) for r in references):
        return references                      # left for the schema check to report
    return [name for reference in references for name in expand_reference(system, reference)]


def _declared_unit(system, reference: object) -> str:
    """The unit the destination input declares (the unit of count * scale), "" when none."""
    var = system.lookup(reference) if isinstance(reference, str) else None
    unit = getattr(var, "unit", None)
    return unit if isinstance(unit, str) and '"' not in unit and len(unit) <= 32 else ""


def _derived_scale(system, sources: list[str], key: str) -> tuple[list[float] | None, list[Problem]]:
    scales, problems = [], []
    for source in sources:
        match = COUNT_SOURCE.match(source)
        if match is None or match.group(1) not in system.instances:
            problems.append(Problem(key, f"not given, and it can only be derived for sources "
                                         f"'<instance>.count[i]' (got '{source}')"))
            continue
        resolution_name = f"{match.group(1)}.encoder_resolution[{match.group(2)}]"
        resolution = _start_value(system, resolution_name) if system.lookup(resolution_name) else None
        if not isinstance(resolution, (int, float)) or not resolution > 0:
            problems.append(Problem(key, f"not given, and {resolution_name} is {resolution!r} (an ideal sensor "
                                         f"sends no counts): set the resolution or give scale"))
            continue
        scales.append(float(resolution))
    return (scales if not problems else None), problems


def _check_scale(system, sources: list[str], scale: list, key: str) -> list[Problem]:
    problems = []
    for source, factor in zip(sources, scale):
        match = COUNT_SOURCE.match(source)
        if match is None or match.group(1) not in system.instances:
            continue
        resolution_name = f"{match.group(1)}.encoder_resolution[{match.group(2)}]"
        resolution = _start_value(system, resolution_name) if system.lookup(resolution_name) else None
        if isinstance(resolution, (int, float)) and resolution > 0 and factor != resolution:
            problems.append(Problem(key, f"{factor!r} for '{source}' differs from {resolution_name} = "
                                         f"{resolution!r} (leave scale out to use the resolution)"))
    return problems


def resolve_section(table: dict, system, file: str) -> tuple[dict, list[Problem]]:
    """A copy of the [can] table with vector references expanded and scales filled in."""
    table = copy.deepcopy(table)
    problems: list[Problem] = []
    key_file = table.get("auth_key_file")
    if isinstance(key_file, str) and key_file and not Path(key_file).is_absolute():
        table["auth_key_file"] = str(Path(file).resolve().parent / key_file)   # relative to the scenario file
    routes = table.get("route")
    if not isinstance(routes, list):
        return table, problems
    for i, route in enumerate(routes):
        if not isinstance(route, dict):
            continue
        key = f"{file}: can.route[{i}].scale"
        for field in ("sources", "destinations"):
            if field in route:
                route[field] = _expand(system, route[field])
        if "units" not in route and isinstance(route.get("destinations"), list):
            route["units"] = [_declared_unit(system, d) for d in route["destinations"]]
        sources = route.get("sources")
        if not isinstance(sources, list) or route.get("encoding", "counts") != "counts":
            continue
        if "scale" not in route:
            scale, found = _derived_scale(system, sources, key)
            problems += found
            if scale is not None:
                route["scale"] = scale
        elif isinstance(route["scale"], list):
            problems += _check_scale(system, sources, route["scale"], key)
    return table, problems


def _reference_problems(config: CanConfig, system, file: str, hosted: set[str] | None) -> list[Problem]:
    """Route variables this system must have: sources (outputs) and destinations (inputs)."""
    problems = []

    def here(reference: str) -> bool:
        return hosted is None or reference.split(".", 1)[0] in hosted

    for i, route in enumerate(config.routes):
        checks = [("sources", s, "output") for s in route.sources] + \
                 [("destinations", d, "input") for d in route.destinations]
        if route.fault_flag:
            checks.append(("fault_flag", route.fault_flag, "input"))
        for field, reference, causality in checks:
            if not here(reference):
                continue
            var = system.lookup(reference)
            key = f"{file}: can.route[{i}].{field}"
            if var is None:
                problems.append(Problem(key, f"unknown variable '{reference}'"))
            elif var.causality != causality:
                problems.append(Problem(key, f"'{reference}' is {var.causality}, not an {causality}"))
    return problems


# ---------------------------------------------------------------- the bus of one process

class CanSession:
    """The bus of one [can] section in one process, opened at first use, shared by its routes."""

    def __init__(self, config: CanConfig, step: float, start_time: float, scenario,
                 layout: NodeLayout | None = None, pacer=None) -> None:
        self.config, self.step, self.start_time = config, step, start_time
        self.scenario, self.layout, self.pacer = scenario, layout, pacer
        self.channels: list[CanChannel] | None = None
        self.native = None                           # native_channel.NativeChannels of a hil node's C hot path
        self._native_bus = None
        self.users = 0
        self.closed = False
        self.log_path: Path | None = None

    def _resolve_log(self) -> Path | None:
        if not self.config.log:
            return None
        path = Path(self.config.log)
        if not path.is_absolute():
            path = Path(self.scenario.results_dir) / path
        if self.layout is not None:                 # one log per node process
            path = path.with_name(f"{path.stem}.node{self.layout.node}{path.suffix}")
        return path

    def open(self) -> list[CanChannel]:
        if self.channels is not None:
            return self.channels
        if self.closed:
            raise ChannelError("the CAN bus of this run was already closed")
        self.log_path = self._resolve_log()
        clock = None
        if self.pacer is not None:
            start = self.start_time
            clock = lambda: self.pacer.clock() + start  # noqa: E731  (wall clock of the run)
        nodes = None if self.layout is None else self.layout.nodes
        node = None if self.layout is None else self.layout.node
        self.channels = build_channels(self.config, self.step, self.start_time, nodes=nodes, node=node,
                                       clock=clock, log_path=str(self.log_path) if self.log_path else None,
                                       handshake_timeout=None if self.layout is None else self.layout.peer_timeout)
        if self.log_path is not None:
            self.log_path.with_suffix(".dbc").write_text(routes_dbc(self.config, self.step), encoding="utf-8")
        if self.pacer is not None:
            try:
                self.pacer.start(self.channels[0].transport.bus)
            except BaseException:
                self._close_all()
                raise
        return self.channels

    def open_native(self, native):
        """A hil node's C hot path (native_channel.NativeChannels): python-can opens the bus, the start
        handshake and the real-time set-up run here; the C loop then sleeps until step 0 itself."""
        if self.closed:
            raise ChannelError("the CAN bus of this run was already closed")
        self.log_path = self._resolve_log()
        bus = open_bus(self.config.interface, self.config.channel, self.config.fd, self.config.bus_options)
        try:
            self.pacer.handshake(bus)
        except BaseException:
            bus.shutdown()
            raise
        self.native, self._native_bus = native, bus
        if self.log_path is not None:
            self.log_path.with_suffix(".dbc").write_text(routes_dbc(self.config, self.step), encoding="utf-8")
        return bus

    def hot_path(self) -> str:
        """Which code ran the routes of this hil node: "native" (can_node.c) or "python: <why>"."""
        if self.native is not None:
            return "native"
        return f"python: {self._node_native_support() or 'the C stepping loop did not run'}"

    def frame_ages(self) -> dict:
        """Route name -> ages (s) of the frames delivered here, for the hil histograms."""
        if self.native is not None:
            return {s.route.name: s.frame_ages() for s in self.native.states if s.struct.receives}
        return {ch.route.name: list(ch.receiver.ages) for ch in self.channels or () if ch.receiver is not None}

    def _node_native_support(self) -> str | None:
        """None if can_node.c can run this hil node's routes (real time on udp_multicast), else why not."""
        config = self.config
        if self.pacer is None:
            return "the routes run across processes in lockstep (a bus barrier, python-can)"
        if os.environ.get(HOT_PATH_ENV) == "python":
            return f"{HOT_PATH_ENV}=python"
        if config.interface != "udp_multicast":
            return f"CAN interface {config.interface!r} (the native node speaks udp_multicast only)"
        try:
            ipaddress.IPv4Address(config.channel)
        except ValueError:
            return f"channel {config.channel!r} is not an IPv4 group"
        if config.auth != "none":
            return "frames are authenticated (can.auth)"
        if any(r.broadcast_of or r.receive_faults is not None for r in config.routes):
            return "a fleet's broadcast route (one frame, several receivers)"
        if len({(r.frame_id, r.extended) for r in config.routes}) > 32:
            return "more than 32 frame ids"
        return None

    def native_support(self) -> str | None:
        """None if the native CAN channel (native_channel.py) can step this session's routes, else why not."""
        config = self.config
        if self.layout is not None or self.pacer is not None:
            reason = self._node_native_support()
            return None if reason is None else f"the routes run across processes (orchestrator hil): {reason}"
        reason = self._one_process_problem("the native channel stands in for 'virtual' only", "")
        if reason is not None:
            return reason
        if config.auth != "none":
            return "frames are authenticated (can.auth)"
        if any(r.broadcast_of or r.receive_faults is not None for r in config.routes):
            return "a fleet's broadcast route (one frame, several receivers)"
        return None

    def checkpoint_support(self) -> str | None:
        """None if the routes of this session can be checkpointed on the Python path, else why not."""
        if self.layout is not None or self.pacer is not None:
            return "CAN routes across the processes of `orchestrator hil` (a hil node)"
        return self._one_process_problem("the frames on a real bus cannot be saved, only those of 'virtual'",
                                         ": its writer cannot be cut back to a checkpoint")

    def _one_process_problem(self, bus: str, log: str) -> str | None:
        """Why the routes need more than python-can's `virtual` bus in lockstep (None: they do not)."""
        config = self.config
        if config.interface != "virtual":
            return f"CAN interface {config.interface!r} ({bus})"
        if config.barrier:
            return "can.barrier is set"
        if config.log:
            return f"a bus log is written (can.log){log}"
        return None

    def after_transfer(self, step: int, time: float) -> None:
        if self.channels is None:
            return
        finish_step(self.channels, step, time)
        if self.pacer is not None:
            self.pacer.wait(step)

    def release(self) -> None:
        self.users -= 1
        if self.users <= 0:
            self._close_all()

    def _close_all(self) -> None:
        self.closed = True
        for channel in self.channels or ():
            channel.close()
        if self._native_bus is not None:              # the C hot path ran: real time ends, then the log
            bus, self._native_bus = self._native_bus, None
            self.pacer.misses = int(self.native.node.misses)
            realtime_teardown(self.pacer.granted)
            try:
                if self.log_path is not None:
                    log = BusLog(self.log_path)
                    try:
                        for message in self.native.log_messages():
                            log.write(message)
                    finally:
                        log.close()
            finally:
                bus.shutdown()


class RouteChannel(Channel):
    """One route as seen by the orchestrator (the sending and/or receiving end hosted here)."""

    native_kind = NativeChannels.ROUTE

    def __init__(self, session: CanSession, index: int, sends: bool, receives: bool,
                 sources_here: bool = True) -> None:
        route = session.config.routes[index]
        self.session, self.index, self.route = session, index, route
        self.name = route.name
        self.sends, self.receives = sends, receives
        self.fault_key = f"can.{route.name}.fault"
        # a broadcast's receiving end reads the sources (not used) so the schedule runs it after the sender
        self.sources = route.sources if sends or (route.broadcast_of and sources_here) else ()
        self.destinations = route.destinations if receives else ()
        self._inner: CanChannel | None = None
        self._native = None          # native_channel.NativeChannels stepping this route in C
        self._released = False
        self.keeps_transport = session.users == 0     # its checkpoint holds the bus's (the session's first route)
        session.users += 1

    def native_support(self) -> str | None:
        reason = self.session.native_support()
        if reason is None and self.session.layout is None and not (self.sends and self.receives):
            reason = f"route {self.name} is only half here"
        return reason

    def native_channels(self, execution, slot) -> NativeChannels:
        """The C structs of every route and fault flag of the system, for the native stepping loop."""
        return NativeChannels(execution, slot)

    def adopt_native(self, channels) -> None:
        """This route is stepped by the native CAN channel: state and statistics come from there."""
        self._native = channels

    def _open(self) -> CanChannel:
        self._inner = self.session.open()[self.index]
        return self._inner

    # ----- checkpoints of the Python path (the native one: native_channel.NativeChannels)
    def checkpoint_support(self) -> str | None:
        return self.session.checkpoint_support()

    def checkpoint_state(self) -> dict:
        inner = self._inner or self._open()
        state = {"route": self.name, "channel": inner.checkpoint_state()}
        if self.keeps_transport:
            state["transport"] = inner.transport.checkpoint_state()
        return state

    def restore_state(self, state: dict) -> None:
        if state.get("route") != self.name:
            raise ValueError(f"the checkpoint has CAN route {state.get('route')!r} where the run has {self.name!r}")
        inner = self._inner or self._open()
        if "transport" in state:
            inner.transport.restore_state(state["transport"])
        inner.restore_state(state["channel"])

    @property
    def faulty(self) -> bool:
        if self._native is not None:
            return self._native.state_of(self).fault
        return self._inner is not None and self._inner.receiver is not None and self._inner.receiver.fault

    def send(self, step, time, values):
        inner = self._inner or self._open()
        inner.send(step, time, values)

    def receive(self, step, time):
        if not self.receives:
            return None
        inner = self._inner or self._open()
        return inner.receive(step, time)

    def fault_outputs(self):
        if not self.receives:
            return {}
        return {self.fault_key: 1.0 if self.faulty else 0.0}

    def statistics(self):
        stats = {"kind": "can", "route": self.name}
        if self.session.layout is not None:
            stats["node"] = self.session.layout.node
        if self._native is not None:
            return {**stats, **self._native.statistics_of(self)}
        if self._inner is None:
            return {**stats, "opened": False}
        return {**stats, **self._inner.statistics(), "bus": dict(self._inner.transport.counts)}

    def close(self):
        if not self._released:
            self._released = True
            self.session.release()


class FaultFlagChannel(Channel):
    """Writes a fault flag input: 1 while any of its routes is faulty, else 0.

    Its sources are those of its routes (read, not used), so the schedule runs it after
    them: channels that become ready together run in list order, and it comes last."""

    native_kind = NativeChannels.FLAG
    native_channels = RouteChannel.native_channels

    def __init__(self, flag: str, routes: list[RouteChannel]) -> None:
        self.flag, self.routes = flag, routes
        self.sources = tuple(dict.fromkeys(s for r in routes for s in r.sources))
        self.destinations = (flag,)
        self._value = [0]

    def send(self, step, time, values):
        pass

    def receive(self, step, time):
        self._value[0] = 1 if any(route.faulty for route in self.routes) else 0
        return self._value

    def checkpoint_support(self) -> str | None:
        return next((r for r in (route.checkpoint_support() for route in self.routes) if r), None)

    def checkpoint_state(self) -> dict:
        return {}                   # its value is the routes' (restored with them)

    def restore_state(self, state: dict) -> None:
        pass

    def native_support(self) -> str | None:
        reasons = [r for r in (route.native_support() for route in self.routes) if r]
        if len(self.routes) > 16:
            reasons.append("more than 16 routes share one fault flag")
        return reasons[0] if reasons else None


# ---------------------------------------------------------------- the hook

def _replace_connections(system, config: CanConfig) -> None:
    routed = {d for r in config.routes for d in r.destinations}
    routed |= {r.fault_flag for r in config.routes if r.fault_flag}
    system.connections[:] = [c for c in system.connections if c.destination not in routed]


def _route_channels(session: CanSession, hosted: set[str] | None) -> list[Channel]:
    """The routes involved here, then one FaultFlagChannel per fault flag input hosted here."""
    def here(reference: str) -> bool:
        return hosted is None or reference.split(".", 1)[0] in hosted

    routes: list[RouteChannel] = []
    flags: dict[str, list[RouteChannel]] = {}
    for index, route in enumerate(session.config.routes):
        sends, receives = here(route.sources[0]) and not route.broadcast_of, here(route.destinations[0])
        if not (sends or receives):
            continue
        channel = RouteChannel(session, index, sends, receives, here(route.sources[0]))
        routes.append(channel)
        if route.fault_flag and receives and here(route.fault_flag):
            flags.setdefault(route.fault_flag, []).append(channel)
    return routes + [FaultFlagChannel(flag, members) for flag, members in flags.items()]


def section_hook(table: dict, system, scenario, layout: NodeLayout | None = None) -> SectionChannels:
    """The `[can]` section of `scenario` -> SectionChannels (routes, finish_step / pacing)."""
    file = str(scenario.file)
    step = scenario.step
    if layout is None:
        table, problems = resolve_section(table, system, file)
    else:
        table, problems = layout.table, []
    try:
        config = parse(table, step, source=file)
    except CanConfigError as error:
        raise ValidationError(problems + [Problem(f"{file}: {key}", reason) for key, reason in error.problems]) from None
    hosted = None if layout is None else set(layout.nodes[layout.node])
    problems += _reference_problems(config, system, file, hosted)
    if config.auth != "none":
        try:
            load_key(config.auth_key_env, config.auth_key_file)
        except CanConfigError as error:
            problems += [Problem(f"{file}: {key}", reason) for key, reason in error.problems]
    if problems:
        raise ValidationError(problems)
    _replace_connections(system, config)
    pacer = None
    if layout is not None and config.mode == "realtime":
        pacer = Pacer(step, steps_between(scenario.start_time, scenario.stop_time, step), layout.node,
                      tuple(layout.nodes), config.barrier_id, layout.peer_timeout, config.wake_margin)
    session = CanSession(config, step, scenario.start_time, scenario, layout, pacer)
    if layout is not None:
        layout.session = session
    return SectionChannels(_route_channels(session, hosted), AfterTransfer(session))


class AfterTransfer:
    """The section's after-transfer hook (finish_step, pacing); the native loop may skip it while the bus is
    never opened (the native CAN channel steps the routes)."""

    def __init__(self, session: CanSession) -> None:
        self.session = session

    def __call__(self, step: int, time: float) -> None:
        self.session.after_transfer(step, time)

    def native_support(self) -> str | None:
        return self.session.native_support()

    def checkpoint_support(self) -> str | None:
        """Lockstep in one process: it only ends each point on the transport (DrainTransport: nothing kept)."""
        return self.session.checkpoint_support()


def register() -> None:
    register_section_hook("can", section_hook, replicate=expand_can_section)
