"""The `[can]` section of a scenario: schema, defaults, validation.

    [can]
    interface = "virtual"        # any python-can interface name (virtual, udp_multicast, socketcan, pcan, ...)
    channel = "robosync"         # python-can channel (udp_multicast: an IPv4 group such as "239.74.163.2")
    fd = false                   # CAN FD bus (64-byte frames, up to 15 joints per frame)
    mode = "lockstep"            # "lockstep" (simulation time) or "realtime" (wall clock, `orchestrator hil`)
    log = ""                     # bus log: path ending in .asc, .blf or .log (candump); "" = none
    barrier = false              # lockstep across processes: step marker frames (see bus.BarrierTransport)
    barrier_id = 0x7FF           # frame id of the step markers
    barrier_timeout = 5.0        # s to wait for a peer's marker
    bus_options = {}             # extra keyword arguments for can.Bus (bitrate, hop_limit, ...)
    auth = "none"                # "hmac-sha256": every route's frames carry a truncated MAC (SecOC style,
                                 # orchestrator/can/auth.py); needs fd = true (64-byte frames, <= 14 joints)
    auth_key_env = ""            # the key: an environment variable holding hex digits (or auth_key_file)
    auth_key_file = ""           # the key: a file (hex text or raw bytes; relative to the scenario file) (or
                                 # auth_key_env); never the key itself
    wake_margin = 0.0            # s, from 0 to half the communication step: real-time hil nodes end each sleep
                                 # this long before the deadline and stay awake until it

    [[can.route]]                # one route = one frame id = one message
    name = "master_encoders"     # the route's name (an identifier, at most 32 characters)
    frame_id = 0x101             # > 0x7FF needs a 29-bit identifier
    extended = <frame_id > 0x7FF> # 29-bit identifier; frames are matched by (id, extended, fd, length)
    sources = ["master.count[1]"]          # outputs sampled at each period
    destinations = ["controller.q_m[1]"]   # inputs receiving count * scale
    scale = [0.0015707963267948967]        # counts -> rad or m, per signal (the DBC factor); in a
                                 # scenario it may be left out for "inst.count[i]" sources: it is then
                                 # inst.encoder_resolution[i] (orchestrator/can/integration.py)
    units = <destinations' units> # unit of each signal's scaled value (count * scale), written into the
                                 # DBC ("rad", "m", "N.m"); in a scenario it defaults to the unit the
                                 # destination input declares (orchestrator/can/integration.py)
    encoding = "counts"          # "counts": sources are integer counts; "fixed": real values, sent as round(v/scale)
    fd = <[can].fd>              # this route's frame: CAN FD (needs fd = true on the bus) or classic
    period = <step>              # s, a multiple of the communication step
    latency = 0.0                # s, added to every frame
    jitter = 0.0                 # s, uniform in [0, jitter) added per frame
    drop = 0.0                   # probability per frame, in [0, 1]: the frame is lost
    duplicate = 0.0              # probability per frame: the frame is sent twice
    reorder = 0.0                # probability per frame: the frame is held back behind the next one
    corrupt = 0.0                # probability per frame: a bit is flipped (the CRC check catches it)
    seed = 1                     # seed of the route's fault draws (numpy default_rng)
    silent = []                  # [[start, end], ...] s: windows in which the sender is silent
    timeout = <10 periods>       # s without a fresh valid frame -> fault flag raised
    max_age = <timeout>          # s: a frame older than this when it arrives is `late`, never delivered
    recovery_frames = 1          # consecutive valid frames that clear the fault flag
    max_velocity = []            # plausibility: per signal, the joint's velocity limit (rad/s or m/s, the
                                 # unit of count * scale); a sample whose count moved more than
                                 # max_velocity * (n - n_last) * period / scale + 1 counts from the last
                                 # delivered sample n_last is `implausible`, never delivered ([] = no check)
    broadcast_of = ""            # fleets (orchestrator/can/fleet_routes.py): a receiving end of route X's frame
                                 # (same frame id and sources; it sends nothing)
    receive_faults = {}          # fault keys (drop, latency, ..., seed, silent) applied on this route's
                                 # receiving side: its own injector on the frames it reads
    slave = <none>               # fleets: the slave this route serves (set by the expansion)
    fault_flag = ""              # optional input ("controller.sensor_fault") receiving the flag (0/1);
                                 # routes naming the same input share it: raised while any of them is faulty

Classic frames hold 2 joints (24-bit counts), CAN FD frames up to 15 (32-bit): more joints
need more routes or fd = true. `validate(section, step)` returns every problem as (key,
reason); `parse(section, step)` returns a CanConfig or raises CanConfigError.
"""
from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping, Sequence
from typing import NamedTuple

from .auth import ALGORITHMS
from .bus import LOG_SUFFIXES
from .dbc import layout_for
from .errors import CanConfigError
from .faults import FaultSpec

VARIABLE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*\.[A-Za-z_][A-Za-z0-9_.]*(\[[0-9]+\])?$")
NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,31}$")
MODES = ("lockstep", "realtime")
ENCODINGS = ("counts", "fixed")


class Problem(NamedTuple):
    key: str
    reason: str


@dataclasses.dataclass(frozen=True)
class RouteConfig:
    name: str
    frame_id: int
    sources: tuple[str, ...]
    destinations: tuple[str, ...]
    scale: tuple[float, ...]
    fd: bool
    period: float | None          # None: the communication step
    faults: FaultSpec
    timeout: float | None          # None: 10 periods
    max_age: float | None          # None: the timeout
    recovery_frames: int = 1
    encoding: str = "counts"
    fault_flag: str = ""
    units: tuple[str, ...] = ()    # unit of each signal's physical value (DBC), "" when unknown
    extended: bool = False         # 29-bit identifier
    max_velocity: tuple[float, ...] = ()   # plausibility limit per signal (unit of count * scale per s)
    broadcast_of: str = ""         # a receiving end of that route's frame (fleets)
    receive_faults: FaultSpec | None = None   # injector on the receiving side
    slave: int | None = None       # the fleet's slave this route serves


@dataclasses.dataclass(frozen=True)
class CanConfig:
    interface: str
    channel: str
    fd: bool
    mode: str
    log: str
    barrier: bool
    barrier_id: int
    barrier_timeout: float
    bus_options: Mapping[str, object]
    routes: tuple[RouteConfig, ...]
    auth: str = "none"
    auth_key_env: str = ""
    auth_key_file: str = ""
    wake_margin: float = 0.0       # s: hil nodes (native path) wake this long before each deadline


BUS_DEFAULTS = {"interface": "virtual", "channel": "robosync", "fd": False, "mode": "lockstep", "log": "",
                "barrier": False, "barrier_id": 0x7FF, "barrier_timeout": 5.0, "bus_options": {},
                "auth": "none", "auth_key_env": "", "auth_key_file": "", "wake_margin": 0.0}
ROUTE_DEFAULTS = {"units": [], "extended": None, "max_velocity": [], "broadcast_of": "", "receive_faults": {},
                  "slave": None, "encoding": "counts", "fd": None, "period": None, "latency": 0.0, "jitter": 0.0,
                  "drop": 0.0, "duplicate": 0.0, "reorder": 0.0, "corrupt": 0.0, "seed": 1, "silent": [],
                  "timeout": None, "max_age": None, "recovery_frames": 1, "fault_flag": ""}
ROUTE_REQUIRED = ("name", "frame_id", "sources", "destinations", "scale")
PROBABILITIES = ("drop", "duplicate", "reorder", "corrupt")


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _strings(value: object) -> bool:
    return isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value)


def _check_route(route: object, key: str, bus_fd: bool, step: float | None, auth: bool = False) -> list[Problem]:
    if not isinstance(route, Mapping):
        return [Problem(key, "must be a table")]
    problems = [Problem(f"{key}.{k}", "unknown key") for k in route if k not in ROUTE_DEFAULTS
                and k not in ROUTE_REQUIRED]
    problems += [Problem(f"{key}.{k}", "required") for k in ROUTE_REQUIRED if k not in route]
    get = route.get
    if "name" in route and not (isinstance(get("name"), str) and NAME.match(get("name"))):
        problems.append(Problem(f"{key}.name", "must be an identifier of at most 32 characters"))
    if "frame_id" in route and not (_is_int(get("frame_id")) and 0 <= get("frame_id") <= 0x1FFFFFFF):
        problems.append(Problem(f"{key}.frame_id", "must be an integer in 0 .. 0x1FFFFFFF"))
    extended = get("extended")
    if extended is not None and not isinstance(extended, bool):
        problems.append(Problem(f"{key}.extended", "must be true or false"))
    elif extended is False and _is_int(get("frame_id")) and get("frame_id") > 0x7FF:
        problems.append(Problem(f"{key}.extended", f"false, but frame_id 0x{get('frame_id'):X} needs a 29-bit identifier"))
    n = None
    for field in ("sources", "destinations"):
        if field not in route:
            continue
        value = get(field)
        if not _strings(value) or not value:
            problems.append(Problem(f"{key}.{field}", 'must be a non-empty list of "instance.variable"'))
            continue
        bad = [v for v in value if not VARIABLE.match(v)]
        if bad:
            problems.append(Problem(f"{key}.{field}", f'not "instance.variable": {", ".join(bad)}'))
        if n is not None and len(value) != n:
            problems.append(Problem(f"{key}.destinations", f"{len(value)} entries for {n} sources"))
        n = len(value)
    if "scale" in route:
        scale = get("scale")
        if not (isinstance(scale, (list, tuple)) and scale and all(_is_number(s) and s > 0 for s in scale)):
            problems.append(Problem(f"{key}.scale", "must be a list of positive numbers (counts -> rad or m)"))
        elif n is not None and len(scale) != n:
            problems.append(Problem(f"{key}.scale", f"{len(scale)} entries for {n} sources"))
    units = get("units", [])
    if not _strings(units) or any('"' in u or len(u) > 32 for u in units):
        problems.append(Problem(f"{key}.units", 'must be a list of unit strings (at most 32 characters, no ")'))
    elif units and n is not None and len(units) != n:
        problems.append(Problem(f"{key}.units", f"{len(units)} entries for {n} sources"))
    if get("encoding", "counts") not in ENCODINGS:
        problems.append(Problem(f"{key}.encoding", f"must be one of {', '.join(ENCODINGS)}"))
    fd = get("fd", bus_fd)
    if not isinstance(fd, bool):
        problems.append(Problem(f"{key}.fd", "must be true or false"))
    elif fd and not bus_fd:
        problems.append(Problem(f"{key}.fd", "a CAN FD route needs fd = true in [can]"))
    elif auth and not fd:
        problems.append(Problem(f"{key}.fd", "authenticated frames are CAN FD frames (room for the MAC): "
                                "set fd = true in [can] and leave the route's fd out"))
    elif n is not None and n > layout_for(fd, auth).capacity:
        kind = "an authenticated CAN FD" if auth else ("a CAN FD" if fd else "a classic CAN")
        problems.append(Problem(f"{key}.sources", f"{n} signals: {kind} frame carries at most "
                                f"{layout_for(fd, auth).capacity}; split the route or use fd = true"))
    limits = get("max_velocity", [])
    if not (isinstance(limits, (list, tuple)) and all(_is_number(v) and v > 0 for v in limits)):
        problems.append(Problem(f"{key}.max_velocity", "must be a list of positive velocity limits "
                                "(unit of the scaled value per second)"))
    elif limits and n is not None and len(limits) != n:
        problems.append(Problem(f"{key}.max_velocity", f"{len(limits)} entries for {n} sources"))
    for field in ("period", "timeout", "max_age"):
        value = get(field)
        if value is not None and not (_is_number(value) and value > 0):
            problems.append(Problem(f"{key}.{field}", "must be a positive number of seconds"))
    period = get("period")
    if step is not None and _is_number(period) and period > 0:
        ratio = period / step
        if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * ratio:
            problems.append(Problem(f"{key}.period", f"{period} s is not a multiple of the step {step} s"))
    for field in ("latency", "jitter"):
        if not (_is_number(get(field, 0.0)) and get(field, 0.0) >= 0):
            problems.append(Problem(f"{key}.{field}", "must be a number of seconds >= 0"))
    for field in PROBABILITIES:
        if not (_is_number(get(field, 0.0)) and 0.0 <= get(field, 0.0) <= 1.0):
            problems.append(Problem(f"{key}.{field}", "must be a probability in [0, 1]"))
    if not (_is_int(get("seed", 1)) and get("seed", 1) >= 0):
        problems.append(Problem(f"{key}.seed", "must be an integer >= 0"))
    if not (_is_int(get("recovery_frames", 1)) and get("recovery_frames", 1) >= 1):
        problems.append(Problem(f"{key}.recovery_frames", "must be an integer >= 1"))
    silent = get("silent", [])
    if not (isinstance(silent, (list, tuple)) and all(
            isinstance(w, (list, tuple)) and len(w) == 2 and all(_is_number(t) for t in w) and w[0] < w[1]
            for w in silent)):
        problems.append(Problem(f"{key}.silent", "must be a list of [start, end] with start < end"))
    flag = get("fault_flag", "")
    if not isinstance(flag, str) or (flag and not VARIABLE.match(flag)):
        problems.append(Problem(f"{key}.fault_flag", 'must be "" or "instance.variable"'))
    problems += _check_receive_faults(get("receive_faults", {}), f"{key}.receive_faults")
    slave = get("slave")
    if isinstance(slave, Mapping):
        problems.append(Problem(f"{key}.slave", "per-slave tables need a [fleet] of more than one slave"))
    elif slave is not None and not (_is_int(slave) and slave >= 1):
        problems.append(Problem(f"{key}.slave", "must be an integer >= 1"))
    if not isinstance(get("broadcast_of", ""), str):
        problems.append(Problem(f"{key}.broadcast_of", "must be the name of a route"))
    return problems


RECEIVE_FAULT_KEYS = ("latency", "jitter", "drop", "duplicate", "reorder", "corrupt", "seed", "silent")


def _check_receive_faults(faults: object, key: str) -> list[Problem]:
    if not isinstance(faults, Mapping):
        return [Problem(key, "must be a table of fault keys")]
    problems = [Problem(f"{key}.{k}", "unknown key") for k in faults if k not in RECEIVE_FAULT_KEYS]
    for field in ("latency", "jitter"):
        if not (_is_number(faults.get(field, 0.0)) and faults.get(field, 0.0) >= 0):
            problems.append(Problem(f"{key}.{field}", "must be a number of seconds >= 0"))
    for field in PROBABILITIES:
        if not (_is_number(faults.get(field, 0.0)) and 0.0 <= faults.get(field, 0.0) <= 1.0):
            problems.append(Problem(f"{key}.{field}", "must be a probability in [0, 1]"))
    if not (_is_int(faults.get("seed", 1)) and faults.get("seed", 1) >= 0):
        problems.append(Problem(f"{key}.seed", "must be an integer >= 0"))
    silent = faults.get("silent", [])
    if not (isinstance(silent, (list, tuple)) and all(
            isinstance(w, (list, tuple)) and len(w) == 2 and all(_is_number(t) for t in w) and w[0] < w[1]
            for w in silent)):
        problems.append(Problem(f"{key}.silent", "must be a list of [start, end] with start < end"))
    return problems


def _fault_spec(r: Mapping) -> FaultSpec:
    return FaultSpec(latency=float(r.get("latency", 0.0)), jitter=float(r.get("jitter", 0.0)),
                     drop=float(r.get("drop", 0.0)), duplicate=float(r.get("duplicate", 0.0)),
                     reorder=float(r.get("reorder", 0.0)), corrupt=float(r.get("corrupt", 0.0)),
                     seed=int(r.get("seed", 1)), silent=tuple((float(a), float(b)) for a, b in r.get("silent", [])))


def _check_broadcast(routes, i: int, name: str, key: str) -> list[Problem]:
    """A receiving end of route `name`: that route exists, sends its own frame, same id and sources."""
    origin = next((r for r in routes if isinstance(r, Mapping) and r.get("name") == name), None)
    if origin is None or origin is routes[i]:
        return [Problem(f"{key}.broadcast_of", f"no other route named {name!r}")]
    if origin.get("broadcast_of"):
        return [Problem(f"{key}.broadcast_of", f"route {name!r} is itself a receiving end")]
    problems = []
    for field in ("frame_id", "sources", "extended", "fd", "scale"):
        if routes[i].get(field) != origin.get(field):
            problems.append(Problem(f"{key}.{field}", f"must equal that of route {name!r} (a receiving end of its frame)"))
    return problems


def validate(section: object, step: float | None = None) -> list[Problem]:
    """Every problem of a `[can]` section; [] when valid. `step`: communication step, if known."""
    if not isinstance(section, Mapping):
        return [Problem("can", "must be a table")]
    problems = [Problem(f"can.{k}", "unknown key") for k in section if k not in BUS_DEFAULTS and k != "route"]
    get = section.get
    for field in ("interface", "channel", "log"):
        if not isinstance(get(field, BUS_DEFAULTS[field]), str):
            problems.append(Problem(f"can.{field}", "must be a string"))
    if not get("interface", "virtual"):
        problems.append(Problem("can.interface", "must name a python-can interface"))
    for field in ("fd", "barrier"):
        if not isinstance(get(field, False), bool):
            problems.append(Problem(f"can.{field}", "must be true or false"))
    if get("mode", "lockstep") not in MODES:
        problems.append(Problem("can.mode", f"must be one of {', '.join(MODES)}"))
    log = get("log", "")
    if isinstance(log, str) and log and not log.lower().endswith(LOG_SUFFIXES):
        problems.append(Problem("can.log", f"must end in {', '.join(LOG_SUFFIXES)}"))
    barrier_id = get("barrier_id", 0x7FF)
    if not (_is_int(barrier_id) and 0 <= barrier_id <= 0x1FFFFFFF):
        problems.append(Problem("can.barrier_id", "must be an integer in 0 .. 0x1FFFFFFF"))
    if not (_is_number(get("barrier_timeout", 5.0)) and get("barrier_timeout", 5.0) > 0):
        problems.append(Problem("can.barrier_timeout", "must be a positive number of seconds"))
    margin = get("wake_margin", 0.0)
    if not (_is_number(margin) and 0 <= margin <= 0.5 * (step if step else 1e-3)):
        problems.append(Problem("can.wake_margin", "must be a number of seconds from 0 to half the communication "
                                                   "step (the node must still sleep every point)"))
    if not isinstance(get("bus_options", {}), Mapping):
        problems.append(Problem("can.bus_options", "must be a table"))
    auth = get("auth", "none")
    if auth not in ALGORITHMS:
        problems.append(Problem("can.auth", f"must be one of {', '.join(ALGORITHMS)}"))
    key_sources = [k for k in ("auth_key_env", "auth_key_file") if get(k, "")]
    for field in ("auth_key_env", "auth_key_file"):
        if not isinstance(get(field, ""), str):
            problems.append(Problem(f"can.{field}", "must be a string"))
    if "auth_key" in section or "key" in section:
        problems.append(Problem("can.auth_key", "the key is never written into a scenario: name an environment "
                                "variable (auth_key_env) or a file (auth_key_file)"))
    if auth not in ("none", None) and auth in ALGORITHMS and len(key_sources) != 1:
        problems.append(Problem("can.auth_key_env", "authentication needs exactly one of auth_key_env "
                                "(an environment variable) or auth_key_file (a file) naming the key"))
    if auth == "none" and key_sources:
        problems.append(Problem(f"can.{key_sources[0]}", 'a key is named but auth = "none"'))
    routes = get("route")
    if not isinstance(routes, (list, tuple)) or not routes:
        problems.append(Problem("can.route", "at least one [[can.route]] is required"))
        return problems
    bus_fd = get("fd", False) is True
    authenticated = auth in ALGORITHMS and auth != "none"
    ids: dict[tuple[int, bool], str] = {}
    names: set[str] = set()
    destinations: dict[str, str] = {}
    flags: dict[str, list[str]] = {}
    for i, route in enumerate(routes):
        key = f"can.route[{i}]"
        problems += _check_route(route, key, bus_fd, step, authenticated)
        if not isinstance(route, Mapping):
            continue
        name, frame_id = route.get("name"), route.get("frame_id")
        if isinstance(name, str):
            if name in names:
                problems.append(Problem(f"{key}.name", f"duplicate route name {name!r}"))
            names.add(name)
        broadcast_of = route.get("broadcast_of", "")
        if isinstance(broadcast_of, str) and broadcast_of:
            problems += _check_broadcast(routes, i, broadcast_of, key)
        elif _is_int(frame_id):
            extended = route.get("extended")
            identity = (frame_id, extended if isinstance(extended, bool) else frame_id > 0x7FF)
            if identity in ids:
                problems.append(Problem(f"{key}.frame_id", f"0x{frame_id:X} is already used by route {ids[identity]!r}"))
            if get("barrier", False) and frame_id == barrier_id:
                problems.append(Problem(f"{key}.frame_id", "collides with can.barrier_id"))
            ids[identity] = str(name)
        targets = list(route.get("destinations", []) if _strings(route.get("destinations", [])) else [])
        for target in targets:
            if target in destinations:
                problems.append(Problem(f"{key}.destinations", f"{target} is already fed by route {destinations[target]!r}"))
            destinations[target] = str(name)
        flag = route.get("fault_flag")
        if isinstance(flag, str) and flag:
            flags.setdefault(flag, []).append(key)
    for flag, keys in flags.items():   # several routes may share a flag (raised while any is faulty)
        if flag in destinations:
            problems.append(Problem(f"{keys[0]}.fault_flag", f"{flag} is a data destination of route "
                                    f"{destinations[flag]!r}"))
    return problems


def parse(section: Mapping, step: float | None = None, source: str = "") -> CanConfig:
    """A CanConfig with defaults filled in; raises CanConfigError listing every problem."""
    problems = validate(section, step)
    if problems:
        raise CanConfigError([tuple(p) for p in problems], source)
    bus = {**BUS_DEFAULTS, **{k: v for k, v in section.items() if k != "route"}}
    routes = []
    for raw in section["route"]:
        r = {**ROUTE_DEFAULTS, **raw}
        faults = _fault_spec(r)
        routes.append(RouteConfig(
            name=r["name"], frame_id=int(r["frame_id"]), sources=tuple(r["sources"]),
            destinations=tuple(r["destinations"]), scale=tuple(float(s) for s in r["scale"]),
            fd=bus["fd"] if r["fd"] is None else r["fd"], period=r["period"], faults=faults,
            timeout=r["timeout"], max_age=r["max_age"], recovery_frames=int(r["recovery_frames"]),
            encoding=r["encoding"], fault_flag=r["fault_flag"], units=tuple(r["units"]),
            extended=int(r["frame_id"]) > 0x7FF if r["extended"] is None else bool(r["extended"]),
            max_velocity=tuple(float(v) for v in r["max_velocity"]), broadcast_of=r["broadcast_of"],
            receive_faults=_fault_spec(r["receive_faults"]) if r["receive_faults"] else None, slave=r["slave"]))
    return CanConfig(interface=bus["interface"], channel=bus["channel"], fd=bus["fd"], mode=bus["mode"],
                     log=bus["log"], barrier=bus["barrier"], barrier_id=int(bus["barrier_id"]),
                     barrier_timeout=float(bus["barrier_timeout"]), bus_options=dict(bus["bus_options"]),
                     routes=tuple(routes), auth=bus["auth"], auth_key_env=bus["auth_key_env"],
                     auth_key_file=bus["auth_key_file"], wake_margin=float(bus["wake_margin"]))
