"""Master algorithms, compiled once into a plain-data `Schedule`.

At every communication point t_n = t0 + n*h (integer step counter, never
accumulated) the schedule's operations run in order:
  read    get the outputs of one instance (one C call per block);
  write   copy connected source values into one instance's inputs, then set them;
  channel hand source values to a Channel, write what it delivers;
then every instance due at n (n % step_multiple == 0) steps over step_multiple*h.

Gauss-Seidel: operations in dependency order, so an input set at t_n carries the
  source's output at t_n, and outputs with direct feedthrough (ModelStructure)
  are read after their inputs are set (sampled-data semantics: plants -> controller
  -> plant input, then all step).
Jacobi: every output is read first, then every input is set; an output with direct
  feedthrough therefore lags its inputs by one communication step.
Multi-rate: an instance with step_multiple k is read and written only when due,
  and its outputs are held (zero-order hold) between its communication points.
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

from .errors import ValidationError
from .fmu import block_layout
from .system import Problem, SystemStructure, split_reference

GAUSS_SEIDEL, JACOBI = "gauss-seidel", "jacobi"
READ, WRITE, CHANNEL = "read", "write", "channel"


@dataclass(frozen=True)
class BlockPlan:
    """Scalars of one kind of one instance moved together."""
    instance: int
    kind: str
    names: tuple[str, ...]
    for_input: bool


@dataclass(frozen=True)
class Slot:
    block: int     # index into Schedule.blocks
    slot: int      # index into that block's names


@dataclass(frozen=True)
class Copy:
    source: Slot
    destination: Slot


@dataclass(frozen=True)
class Operation:
    kind: str                     # READ, WRITE or CHANNEL
    target: int                   # instance index (READ/WRITE) or channel index (CHANNEL)
    blocks: tuple[int, ...] = ()  # blocks transferred (READ/WRITE)
    copies: tuple[Copy, ...] = () # WRITE: done before the blocks are set
    step_multiple: int = 1        # run only when n % step_multiple == 0


@dataclass(frozen=True)
class Schedule:
    algorithm: str
    instances: tuple[str, ...]
    step_multiples: tuple[int, ...]
    blocks: tuple[BlockPlan, ...]
    operations: tuple[Operation, ...]
    channel_sources: tuple[tuple[Slot, ...], ...]
    channel_destinations: tuple[tuple[Slot, ...], ...]
    recorded_names: tuple[str, ...]
    recorded: tuple[Slot, ...]


def compile_schedule(system: SystemStructure, algorithm: str, recorded: list[str]) -> Schedule:
    """Decide once which values move in which order; raises ValidationError if impossible."""
    if algorithm not in (GAUSS_SEIDEL, JACOBI):
        raise ValidationError([Problem("algorithm.kind", f"unknown algorithm {algorithm!r}")])
    names = tuple(system.instances)
    index = {name: i for i, name in enumerate(names)}
    links = system.links()
    connection_pairs = [(c.source, c.destination) for c in system.connections]
    reads: dict[tuple[int, str], list[str]] = {}
    writes: dict[tuple[int, str], list[str]] = {}

    def need(table, reference):
        instance, variable = split_reference(reference)
        var = system.lookup(reference)
        bucket = table.setdefault((index[instance], var.kind), [])
        if variable not in bucket:
            bucket.append(variable)

    for source, destination, _ in links:
        need(reads, source)
        need(writes, destination)
    for reference, end, _ in system.channel_ends():
        if system.lookup(reference) is not None:
            need(reads if end == "source" else writes, reference)
    for reference in recorded:
        var = system.lookup(reference)
        if var is None:
            raise ValidationError([Problem("recording.variables", f"unknown variable '{reference}'")])
        need(writes if var.causality == "input" and reference in system.drivers() else reads, reference)

    blocks: list[BlockPlan] = []
    block_of: dict[tuple[int, str, bool], int] = {}
    for table, for_input in ((reads, False), (writes, True)):
        for (inst, kind), variables in sorted(table.items()):
            block_of[(inst, kind, for_input)] = len(blocks)
            blocks.append(BlockPlan(inst, kind, tuple(variables), for_input))

    def slot(reference: str, for_input: bool) -> Slot:
        instance, variable = split_reference(reference)
        var = system.lookup(reference)
        b = block_of[(index[instance], var.kind, for_input)]
        return Slot(b, blocks[b].names.index(variable))

    multiples = tuple(system.instances[n].step_multiple for n in names)
    read_ops = {i: Operation(READ, i, tuple(b for (j, _, inp), b in block_of.items() if j == i and not inp),
                             (), multiples[i]) for i in range(len(names))}
    copies: dict[int, list[Copy]] = {}
    for source, destination in connection_pairs:
        dst_inst = index[split_reference(destination)[0]]
        copies.setdefault(dst_inst, []).append(Copy(slot(source, False), slot(destination, True)))
    write_ops = {i: Operation(WRITE, i, tuple(b for (j, _, inp), b in block_of.items() if j == i and inp),
                              tuple(copies.get(i, ())), multiples[i]) for i in range(len(names))}
    channel_ops = {c: Operation(CHANNEL, c) for c in range(len(system.channels))}

    if algorithm == JACOBI:
        order = [(READ, i) for i in range(len(names))] + [(CHANNEL, c) for c in channel_ops] + \
                [(WRITE, i) for i in range(len(names))]
    else:
        order = _dependency_order(system, index, connection_pairs)
    table = {READ: read_ops, WRITE: write_ops, CHANNEL: channel_ops}
    operations = tuple(table[kind][target] for kind, target in order
                       if kind == CHANNEL or table[kind][target].blocks)

    recorded_slots = []
    for reference in recorded:
        var = system.lookup(reference)
        is_driven_input = var.causality == "input" and reference in system.drivers()
        recorded_slots.append(slot(reference, is_driven_input))
    return Schedule(
        algorithm=algorithm, instances=names, step_multiples=multiples, blocks=tuple(blocks),
        operations=operations,
        channel_sources=tuple(tuple(slot(s, False) for s in ch.sources) for ch in system.channels),
        channel_destinations=tuple(tuple(slot(d, True) for d in ch.destinations) for ch in system.channels),
        recorded_names=tuple(recorded), recorded=tuple(recorded_slots))


def native_plan(schedule: Schedule, system: SystemStructure) -> dict:
    """The schedule at value-reference level, as plain JSON-able data (for a native stepping path).

    blocks[i] = {instance, kind, input, vrs, n_values, offsets}; operations refer to blocks by
    index; a copy is [source block, source offset, destination block, destination offset]
    with offsets into the blocks' value arrays.
    """
    blocks = []
    for plan in schedule.blocks:
        description = system.instances[schedule.instances[plan.instance]].description
        vrs, offsets, total = block_layout(description, plan.names)
        blocks.append({"instance": plan.instance, "kind": plan.kind, "input": plan.for_input,
                       "fmi_version": description.fmi_version, "names": list(plan.names),
                       "vrs": vrs, "n_values": total, "offsets": list(offsets)})

    def offset(slot: Slot) -> list[int]:
        return [slot.block, blocks[slot.block]["offsets"][slot.slot]]
    operations = [{"kind": op.kind, "target": op.target, "blocks": list(op.blocks), "every": op.step_multiple,
                   "copies": [offset(c.source) + offset(c.destination) for c in op.copies]}
                  for op in schedule.operations]
    return {"algorithm": schedule.algorithm, "instances": list(schedule.instances),
            "step_multiples": list(schedule.step_multiples), "blocks": blocks, "operations": operations,
            "recorded": [offset(s) for s in schedule.recorded]}


def _dependency_order(system: SystemStructure, index: dict[str, int], connection_pairs) -> list[tuple[str, int]]:
    """Topological order of read/write/channel nodes; reads as early as possible."""
    nodes = [(READ, i) for i in index.values()] + [(WRITE, i) for i in index.values()] + \
            [(CHANNEL, c) for c in range(len(system.channels))]
    edges: dict[tuple, set] = {node: set() for node in nodes}
    for name, i in index.items():
        if system.instances[name].description.has_feedthrough:
            edges[(WRITE, i)].add((READ, i))
    for source, destination in connection_pairs:
        edges[(READ, index[split_reference(source)[0]])].add((WRITE, index[split_reference(destination)[0]]))
    for c, channel in enumerate(system.channels):
        for reference in channel.sources:
            edges[(READ, index[split_reference(reference)[0]])].add((CHANNEL, c))
        for reference in channel.destinations:
            edges[(CHANNEL, c)].add((WRITE, index[split_reference(reference)[0]]))
        for name in channel.after_inputs_of:          # a channel moving its own values (LS-BUS)
            edges[(WRITE, index[name])].add((CHANNEL, c))
        for name in channel.before_outputs_of:
            edges[(CHANNEL, c)].add((READ, index[name]))
    incoming = {node: 0 for node in nodes}
    for targets in edges.values():
        for target in targets:
            incoming[target] += 1
    rank = {READ: 0, CHANNEL: 1, WRITE: 2}
    ready = [(rank[k], t, (k, t)) for (k, t) in nodes if incoming[(k, t)] == 0]
    heapq.heapify(ready)
    order = []
    while ready:
        _, _, node = heapq.heappop(ready)
        order.append(node)
        for target in edges[node]:
            incoming[target] -= 1
            if incoming[target] == 0:
                heapq.heappush(ready, (rank[target[0]], target[1], target))
    if len(order) != len(nodes):
        stuck = sorted({system_name(system, n) for n in nodes if incoming[n] > 0})
        raise ValidationError([Problem("system", "cannot order the transfers at a communication point "
                                                 "(a loop through instances with direct feedthrough): "
                                                 + ", ".join(stuck))])
    return order


def system_name(system: SystemStructure, node: tuple[str, int]) -> str:
    kind, target = node
    if kind == CHANNEL:
        return f"channel {target}"
    return f"{kind} {list(system.instances)[target]}"


MAX_STEPS = 1_000_000_000   # communication steps of one run (documented in README: `orchestrator run`)


def steps_between(start: float, stop: float, step: float, where: str = "algorithm") -> int:
    """Number of communication steps; the span must be a whole number of steps (1e-9 relative),
    at most MAX_STEPS."""
    ratio = (stop - start) / step if step > 0 else math.inf
    if not math.isfinite(ratio) or ratio > MAX_STEPS + 0.5:
        raise ValidationError([Problem(where, f"stop_time - start_time = {stop - start:g} s is more than "
                                              f"{MAX_STEPS:.0e} communication steps of {step:g} s "
                                              f"(the maximum number of steps of a run)")])
    count = round(ratio)
    if count < 1 or abs(count * step - (stop - start)) > 1e-9 * max(abs(stop - start), step):
        raise ValidationError([Problem(where, f"stop_time - start_time = {stop - start:g} s is not a whole "
                                              f"number of communication steps of {step:g} s")])
    return count

