"""`[can]` together with `[fleet]` (one master, N slaves): the routes of the scenario as written, per slave.

Called by orchestrator/fleet.py when the instances are replicated. Each `[[can.route]]`:

- master -> controller (sources not replicated, destinations replicated), a *broadcast*: the master's frame
  goes on the bus once per sample and every slave controller receives it. It becomes the routes
  `<name>1` .. `<name>N` with the same frame id: `<name>1` sends it (the route's fault keys act on the
  wire, every slave sees them) and receives it for slave 1; `<name>k` (k > 1, `broadcast_of = "<name>1"`)
  only receives it, for slave k.
- slave -> controller (sources and destinations replicated), *per slave*: routes `<name>1` .. `<name>N`,
  each with its own sender; frame id of slave k = frame_id + id_stride * (k - 1) (id_stride default
  0x10, so 0x102, 0x112, 0x122, ... for a base id 0x102); seed of slave k = seed + k - 1.
- other routes (no replicated instance) are kept as they are.

Per-slave settings: `[can.route.slave.K]` below a `[[can.route]]` holds keys for slave K only. On a
per-slave route: any fault or receiver key (drop, duplicate, reorder, corrupt, latency, jitter, seed,
silent, timeout, max_age, recovery_frames, max_velocity). On a broadcast route the frame is shared, so
the fault keys of slave K act on its receiving side (`receive_faults`: its own injector on the frames it
reads, seed default seed + K), and timeout, max_age, recovery_frames, max_velocity are its receiver's.
"""
from __future__ import annotations

import copy

from orchestrator.errors import ScenarioError

DEFAULT_ID_STRIDE = 0x10
FAULT_KEYS = ("latency", "jitter", "drop", "duplicate", "reorder", "corrupt", "seed", "silent")
RECEIVER_KEYS = ("timeout", "max_age", "recovery_frames", "max_velocity")


def _instance(reference) -> str:
    return reference.partition(".")[0] if isinstance(reference, str) else ""


def _replica(reference: str, k: int, replicated) -> str:
    instance, dot, rest = reference.partition(".")
    return f"{instance}{k}{dot}{rest}" if instance in replicated else reference


def _slave_tables(route: dict, key: str, slaves: int, file: str) -> dict[int, dict]:
    tables = route.pop("slave", {})
    if not isinstance(tables, dict):
        raise ScenarioError(file, f"{key}.slave", "must hold one table per slave, e.g. [can.route.slave.2] drop = 0.1")
    out = {}
    for label, table in tables.items():
        if not (str(label).isdigit() and 1 <= int(label) <= slaves):
            raise ScenarioError(file, f"{key}.slave.{label}", f"no slave {label} (slaves 1..{slaves})")
        if not isinstance(table, dict):
            raise ScenarioError(file, f"{key}.slave.{label}", "must be a table of route keys")
        unknown = sorted(set(table) - set(FAULT_KEYS) - set(RECEIVER_KEYS))
        if unknown:
            raise ScenarioError(file, f"{key}.slave.{label}.{unknown[0]}",
                                f"not a per-slave key (per-slave keys: {', '.join(FAULT_KEYS + RECEIVER_KEYS)})")
        out[int(label)] = dict(table)
    return out


def expand_can_section(table: dict, slaves: int, replicated, file: str) -> dict:
    """The [can] table with every route touching a replicated instance written out per slave."""
    table = copy.deepcopy(table)
    routes = table.get("route")
    if not isinstance(routes, list):
        return table                          # left for the schema check to report
    out = []
    for i, route in enumerate(routes):
        key = f"can.route[{i}]"
        if not isinstance(route, dict):
            out.append(route)
            continue
        sources, destinations = route.get("sources", []), route.get("destinations", [])
        source_copies = {_instance(s) in replicated for s in sources} if isinstance(sources, list) else set()
        destination_copies = {_instance(d) in replicated for d in destinations} if isinstance(destinations, list) \
            else set()
        stride = route.pop("id_stride", DEFAULT_ID_STRIDE)
        if not (isinstance(stride, int) and not isinstance(stride, bool) and stride > 0):
            raise ScenarioError(file, f"{key}.id_stride", f"must be a positive integer, got {stride!r}")
        per_slave = _slave_tables(route, key, slaves, file)
        if True not in source_copies | destination_copies:
            if per_slave:
                raise ScenarioError(file, f"{key}.slave", "this route touches no replicated instance")
            out.append(route)
            continue
        if len(source_copies) > 1 or len(destination_copies) > 1:
            raise ScenarioError(file, key, "its sources (or destinations) mix replicated and other instances")
        if True in source_copies and True not in destination_copies:
            raise ScenarioError(file, f"{key}.destinations", f"the sources are replicated for {slaves} slaves but "
                                "the destinations are not: one input cannot have several drivers")
        name = route.get("name", "route")
        broadcast = True not in source_copies
        for k in range(1, slaves + 1):
            copy_k = copy.deepcopy(route)
            copy_k["name"] = f"{name}{k}"
            copy_k["destinations"] = [_replica(d, k, replicated) for d in destinations]
            copy_k["sources"] = [_replica(s, k, replicated) for s in sources]
            if isinstance(route.get("fault_flag"), str) and route["fault_flag"]:
                copy_k["fault_flag"] = _replica(route["fault_flag"], k, replicated)
            own = per_slave.get(k, {})
            if broadcast:
                if k > 1:
                    copy_k["broadcast_of"] = f"{name}1"
                    for fault in FAULT_KEYS:          # the wire's faults are the sender's
                        copy_k.pop(fault, None)
                receive = {f: own[f] for f in FAULT_KEYS if f in own}
                if receive:
                    receive.setdefault("seed", int(route.get("seed", 1)) + k)
                    copy_k["receive_faults"] = receive
                copy_k.update({r: own[r] for r in RECEIVER_KEYS if r in own})
            else:
                if isinstance(route.get("frame_id"), int):
                    copy_k["frame_id"] = route["frame_id"] + stride * (k - 1)
                copy_k["seed"] = int(route.get("seed", 1)) + k - 1
                copy_k.update(own)
            copy_k["slave"] = k
            out.append(copy_k)
    table["route"] = out
    return table
