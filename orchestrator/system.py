"""System structure: instances, connections, parameters; the connection graph and its validator.

Nothing here runs an FMU: `validate()` only looks at descriptions and returns
every problem it finds as a list of `Problem(where, reason)`.
"""
from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from typing import Iterable, Sequence

from .channels import Channel
from .fmu import (BINARY, BOOL, CLOCK, ENUM, FLOAT32, FLOAT_KINDS, INT, INT64, INTEGER_KINDS, MOVABLE_KINDS, REAL,
                  STRING, TYPE_NAMES, FmuDescription, Variable)

NUMERIC = (REAL, INT, BOOL)
SETTABLE_CAUSALITIES = ("parameter", "structuralParameter", "input")


@dataclass(frozen=True)
class Problem:
    where: str     # file/key/instance the problem is about
    reason: str

    def __str__(self) -> str:
        return f"{self.where}: {self.reason}"


@dataclass
class Instance:
    name: str
    description: FmuDescription
    parameters: dict[str, object] = field(default_factory=dict)   # scalar name -> value
    step_multiple: int = 1
    where: str = ""                                                # e.g. "instances.master"
    fmu_reference: str = ""                                        # path as written in the scenario
    parameter_origins: dict[str, str] = field(default_factory=dict)  # scalar name -> the --set that gave it

    def __post_init__(self):
        self.where = self.where or f"instance '{self.name}'"


@dataclass(frozen=True)
class Connection:
    source: str         # "instance.variable" (an output)
    destination: str    # "instance.variable" (an input)
    where: str = ""     # e.g. "connections[2]"

    def label(self) -> str:
        return self.where or f"connection {self.source} -> {self.destination}"


def split_reference(reference: str) -> tuple[str, str]:
    """'master.q[1]' -> ('master', 'q[1]'); instance names contain no dot."""
    instance, dot, variable = reference.partition(".")
    return instance, variable if dot else ""


@dataclass
class SystemStructure:
    instances: dict[str, Instance]
    connections: list[Connection] = field(default_factory=list)
    channels: list[Channel] = field(default_factory=list)
    # called once per communication point after all transfers: fn(step, time)
    after_transfer: list = field(default_factory=list)
    partitions: list = field(default_factory=list)     # channels.Partition: instances a plug-in steps

    def lookup(self, reference: str) -> Variable | None:
        instance, variable = split_reference(reference)
        if instance not in self.instances:
            return None
        return self.instances[instance].description.variables.get(variable)

    def links(self) -> list[tuple[str, str, str]]:
        """Every (source, destination, where) pair, from connections and channels."""
        pairs = [(c.source, c.destination, c.label()) for c in self.connections]
        for i, channel in enumerate(self.channels):
            label = f"channel {i} ({type(channel).__name__})"
            pairs += [(s, d, label) for s, d in zip(channel.sources, channel.destinations)]
        return pairs

    def channel_ends(self) -> list[tuple[str, str, str]]:
        """Channel ends without a partner in this system: (reference, "source" | "destination", where).

        A channel pairs sources[i] with destinations[i]; what is left over is an end whose
        other side is elsewhere (a bus adapter's sending or receiving side in one process of
        `orchestrator hil`) or a destination the channel computes itself (a CAN fault flag).
        """
        ends = []
        for i, channel in enumerate(self.channels):
            label = f"channel {i} ({type(channel).__name__})"
            paired = min(len(channel.sources), len(channel.destinations))
            ends += [(s, "source", label) for s in channel.sources[paired:]]
            ends += [(d, "destination", label) for d in channel.destinations[paired:]]
        return ends

    def drivers(self) -> dict[str, str]:
        """destination -> source (or the channel, for a channel's unpaired destination)."""
        drivers = {d: s for s, d, _ in self.links()}
        drivers.update({r: where for r, end, where in self.channel_ends() if end == "destination"})
        return drivers


# ---------------------------------------------------------------- validation

def validate(system: SystemStructure) -> list[Problem]:
    """Every problem of the system, each with its reason; empty = runnable."""
    problems: list[Problem] = []
    problems += _check_instances(system)
    problems += _check_links(system)
    problems += _check_drivers(system)
    problems += _check_unconnected_inputs(system)
    for loop in algebraic_loops(system):
        problems.append(Problem("system", "algebraic loop: " + " -> ".join(loop + [loop[0]])))
    return problems


def _check_instances(system: SystemStructure) -> list[Problem]:
    problems = []
    for inst in system.instances.values():
        if not isinstance(inst.step_multiple, int) or isinstance(inst.step_multiple, bool) or inst.step_multiple < 1:
            problems.append(Problem(f"{inst.where}.step_multiple",
                                    f"must be an integer >= 1, got {inst.step_multiple!r}"))
        for name, value in inst.parameters.items():
            problem = _check_parameter(inst, name, value)
            if problem:
                where = inst.parameter_origins.get(name) or f"{inst.where}.parameters.{name}"
                problems.append(Problem(where, problem))
    return problems


def _check_parameter(inst: Instance, name: str, value) -> str | None:
    var = inst.description.variables.get(name)
    if var is None:
        return f"'{inst.name}' ({inst.description.model_identifier}) has no variable '{name}'" + \
            _close_variable(inst.description, name, SETTABLE_CAUSALITIES)
    if var.causality not in SETTABLE_CAUSALITIES:
        return f"'{name}' is {var.causality}: only parameters and inputs can be set"
    if var.variability == "constant":
        return f"'{name}' is a constant"
    return _value_type_problem(var, value)


_ARTICLE = {REAL: "a Real", INT: "an Integer", BOOL: "a Boolean", STRING: "a String", ENUM: "an Enumeration",
            BINARY: "a Binary", CLOCK: "a Clock"}
FLOAT32_MAX = 3.4028234663852886e38


def type_label(kind: str) -> str:
    """'a Real', 'an Int8', ... for messages."""
    if kind in _ARTICLE:
        return _ARTICLE[kind]
    name = TYPE_NAMES.get(kind, kind)
    return ("an " if name[0] in "AEIOU" else "a ") + name


def _value_type_problem(var: Variable, value) -> str | None:
    kind, is_bool = var.kind, isinstance(value, bool)
    if kind not in MOVABLE_KINDS:
        return f"'{var.name}' is {type_label(kind)}: " + \
            ("clocks are not supported" if kind == CLOCK else "this type cannot be set from a scenario")
    if kind in FLOAT_KINDS:
        ok = not is_bool and isinstance(value, (int, float))
    elif kind in INTEGER_KINDS or kind == ENUM:
        ok = not is_bool and isinstance(value, int)
    elif kind == BOOL:
        ok = is_bool
    elif kind == STRING:
        ok = isinstance(value, str)
    else:                                            # Binary: bytes, or a string of hex digits
        ok = isinstance(value, bytes) or (isinstance(value, str) and _is_hex(value))
    if not ok:
        return f"type mismatch: '{var.name}' is {type_label(kind)}, got {value!r}" + \
            (" (give a string of hex digits)" if kind == BINARY else "")
    if kind in INTEGER_KINDS or kind == ENUM:
        return integer_range_problem(var, value)
    if kind == FLOAT32 and abs(value) > FLOAT32_MAX:
        return f"{value!r} is outside the range of '{var.name}' (a Float32: |x| <= {FLOAT32_MAX:.8g})"
    return None


def _is_hex(text: str) -> bool:
    try:
        bytes.fromhex(text)
    except ValueError:
        return False
    return True


INT32_RANGE = INTEGER_KINDS[INT]     # FMI 2 Integer and FMI 3 Int32 are C int32


def integer_range_problem(var: Variable, value: int) -> str | None:
    """An integer outside the C type or the declared min/max is refused (it would wrap or be rejected)."""
    low, high = INTEGER_KINDS.get(var.kind, INTEGER_KINDS[INT64])     # Enumeration: Int32 (FMI 2) or Int64
    if not low <= value <= high:
        what = "a 32-bit Integer" if var.kind == INT else TYPE_NAMES.get(var.kind, var.kind)
        return f"{value} is outside the range of '{var.name}' ({what}: {low}..{high})"
    minimum, maximum = var.minimum, var.maximum
    if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
        shown = f"{minimum if minimum is not None else '-inf'}..{maximum if maximum is not None else 'inf'}"
        return f"{value} is outside the declared range of '{var.name}' ({shown})"
    return None


def _describe_missing(system: SystemStructure, reference: str) -> str:
    instance, variable = split_reference(reference)
    if instance not in system.instances:
        known = ", ".join(sorted(system.instances)) or "none"
        return f"unknown instance '{instance}' in '{reference}' (instances: {known})"
    description = system.instances[instance].description
    return f"unknown variable '{variable}' of instance '{instance}' ({description.model_identifier})" + \
        _close_variable(description, variable)


def _close_variable(description: FmuDescription, name: str, causalities: Sequence[str] | None = None) -> str:
    """' (did you mean 'x'?)' among the FMU's variable and vector names (of these causalities)."""
    names = {v.name for v in description.variables.values() if causalities is None or v.causality in causalities}
    names |= {base for base, elements in description.array_names.items() if set(elements) & names}
    close = difflib.get_close_matches(name, sorted(names), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _check_links(system: SystemStructure) -> list[Problem]:
    problems = []
    channel_pairs = {(s, d) for ch in system.channels for s, d in zip(ch.sources, ch.destinations)}
    for source, destination, where in system.links():
        src, dst = system.lookup(source), system.lookup(destination)
        if src is None:
            problems.append(Problem(where, _describe_missing(system, source)))
        if dst is None:
            problems.append(Problem(where, _describe_missing(system, destination)))
        if src is None or dst is None:
            continue
        if src.causality != "output":
            problems.append(Problem(where, f"causality: source '{source}' is {src.causality}, not an output"))
        if dst.causality != "input":
            problems.append(Problem(where, f"causality: destination '{destination}' is {dst.causality}, not an input"))
        if CLOCK in (src.kind, dst.kind):
            clock = source if src.kind == CLOCK else destination
            problems.append(Problem(where, f"'{clock}' is a Clock: clocks are not supported"))
            continue
        through_channel = (source, destination) in channel_pairs
        if through_channel:
            if src.kind not in NUMERIC or dst.kind not in NUMERIC:
                problems.append(Problem(where, f"type mismatch: a channel carries numbers, "
                                               f"'{source}' is {src.kind}, '{destination}' is {dst.kind}"))
        elif src.kind != dst.kind:
            problems.append(Problem(where, f"type mismatch: '{source}' is {src.kind}, '{destination}' is {dst.kind}"
                                           " (a connection joins variables of the same type)"))
        elif src.unit and dst.unit and src.unit != dst.unit:
            problems.append(Problem(where, f"unit mismatch: '{source}' is in {src.unit}, '{destination}' in {dst.unit}"))
    for reference, end, where in system.channel_ends():
        var = system.lookup(reference)
        wanted = "output" if end == "source" else "input"
        if var is None:
            problems.append(Problem(where, _describe_missing(system, reference)))
        elif var.causality != wanted:
            problems.append(Problem(where, f"causality: {end} '{reference}' is {var.causality}, not an {wanted}"))
        elif var.kind not in NUMERIC:
            problems.append(Problem(where, f"type mismatch: a channel carries numbers, '{reference}' is {var.kind}"))
    return problems


def _check_drivers(system: SystemStructure) -> list[Problem]:
    first: dict[str, tuple[str, str]] = {}
    problems = []
    unpaired = [(where, r, where) for r, end, where in system.channel_ends() if end == "destination"]
    for source, destination, where in system.links() + unpaired:
        if destination in first:
            other_source, other_where = first[destination]
            problems.append(Problem(where, f"input '{destination}' has two drivers: "
                                           f"'{other_source}' ({other_where}) and '{source}'"))
        else:
            first[destination] = (source, where)
    return problems


def _check_unconnected_inputs(system: SystemStructure) -> list[Problem]:
    driven = set(system.drivers())
    problems = []
    for inst in system.instances.values():
        for var in inst.description.with_causality("input"):
            reference = f"{inst.name}.{var.name}"
            if var.kind == "clock" or var.clocks:     # clocks and clocked inputs: a plug-in's (LS-BUS) or refused
                continue
            if reference not in driven and var.start is None and var.name not in inst.parameters:
                problems.append(Problem(inst.where, f"input '{var.name}' is not connected and has no start value"))
    return problems


# ---------------------------------------------------------------- connection graph

def dependency_graph(system: SystemStructure) -> dict[str, set[str]]:
    """Variable-level graph: links (output -> input) and direct feedthrough (input -> output)."""
    graph: dict[str, set[str]] = {}
    for source, destination, _ in system.links():
        graph.setdefault(source, set()).add(destination)
        graph.setdefault(destination, set())
    for inst in system.instances.values():
        for output, inputs in inst.description.feedthrough.items():
            for name in inputs:
                graph.setdefault(f"{inst.name}.{name}", set()).add(f"{inst.name}.{output}")
                graph.setdefault(f"{inst.name}.{output}", set())
    return graph


def strongly_connected_components(graph: dict[str, Iterable[str]]) -> list[list[str]]:
    """Tarjan's algorithm, iterative; components in reverse topological order."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    components: list[list[str]] = []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.get(root, ()))))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            advanced = False
            for child in children:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                    advanced = True
                    break
                if child in on_stack:
                    low[node] = min(low[node], index[child])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                components.append(component)
    return components


def algebraic_loops(system: SystemStructure) -> list[list[str]]:
    """Each cycle of the dependency graph (one list of variables per strongly connected set)."""
    graph = dependency_graph(system)
    loops = []
    for component in strongly_connected_components(graph):
        if len(component) > 1 or component[0] in graph.get(component[0], ()):
            loops.append(_cycle_through(component, graph))
    return loops


def _cycle_through(component: Sequence[str], graph: dict[str, set[str]]) -> list[str]:
    """One readable cycle inside a strongly connected component."""
    members = set(component)
    start = min(component)
    path, seen = [start], {start}
    node = start
    while True:
        nxt = sorted(c for c in graph[node] if c in members)
        if start in nxt and len(path) > 1 or nxt == [start]:
            return path
        candidates = [c for c in nxt if c not in seen]
        if not candidates:
            return path
        node = candidates[0]
        path.append(node)
        seen.add(node)
