"""Native stepping path: the fixed-step loop of `Execution.run` handed to a small C library.

`orchestrator/native/stepper.c`, built by `make native` into `build/native/libstepper.so`, is given the
FMI function pointers of the FMUs fmpy loaded, their instance pointers, the value buffers of the
execution's own IoBlocks and the compiled schedule (`algorithm.native_plan`). It steps until the next
point where Python must act (a recording point, a progress report, the end) and returns; Python records
from the same buffers with its own recorder and calls again. The C loop makes the same calls in the
same order with the same arithmetic as the Python loop, so results are bit-identical. The step phase of
each point can run on a pool of threads (`algorithm.threads`, default: the cores available; stepper.c
StepPhase, pool.c); where every operation is a transfer the threads run the transfers of their instances too
(FUSED, stepper.c fused_point: cross-thread copies wait for their source's get; fused_segment: many points per
pool run, each thread its chunk, no barrier between points), else the transfers stay on the calling thread in
the schedule's order; the results are the same bytes on any number of threads. The Python loop steps
sequentially.

It applies to systems of FmuSlave instances whose connections are all direct, or go through CAN
routes the native CAN channel can step (orchestrator/can/native_channel.py: one process, `virtual` bus,
no log, no authentication; bit-identical to the python-can path), or the routes of a real-time `orchestrator
hil` node on udp_multicast (can_node.c: the bus socket, pacing; the whole run in one call). CAN routes it
cannot step (lockstep hil nodes, real buses, a log in one process, authentication) and their after-transfer
hook keep their Python code, called back by
the C loop at their place in the schedule (`callback_reason`). A plug-in's partition (an LS-BUS network,
orchestrator/lsbus) with `native_support()` None is stepped in C too (native/lsbus_network.c: its event is an
operation of the schedule, its members step together at the place of the first), as are direct channels
(copies). Anything else (other channels such
as delays, scaling; other after-transfer hooks; fake slaves; the library not built) steps in Python;
`why_not_native` says why.

Execution layer: the library itself (loading, its structures, the layout check) is orchestrator/_clib.py; the C
structs of CAN routes come from the channels' own `native_channels(execution, slot)` (orchestrator/channels.py),
so the stepping path imports nothing of a plug-in.
"""
from __future__ import annotations

import ctypes
import os
from typing import Callable

import numpy as np

from ._clib import (CALLBACK, FAILED_CALLBACK, FAILED_CHANNEL, FAILED_NETWORK, FAILED_STEP, FAILED_TRANSFER, KINDS,
                    LIBRARY, OPERATION_CALLBACK, OPERATION_NETWORK, OPERATION_TRANSFER, Block, Copy, Instance,
                    NativeError, NativeNetwork, Operation, Probe, System, load_library)
from .algorithm import native_plan
from .channels import DirectChannel
from .channels import checkpoint_problem as channels_checkpoint_problem
from .errors import ChannelError
from .fmu import STEP_TERMINATED, FmuSlave, function_name

__all__ = ["NativeLoop", "native_loop", "why_not_native", "callback_reason", "load_library", "LIBRARY", "NativeError"]

CALLBACK_ROWS = 16        # rows per call when Python callbacks run (hil nodes: short pauses between points)
ROW_CAPACITY = 512        # rows handed to the observers per call (bounds the time between two returns)
SPIN_NS = 5_000           # a waiting thread of the step phase spins this long, then sleeps (pool.c)
ADAPTIVE = True           # threads only where they are faster (probed every 8192 points, stepper.c PROBE_EVERY)
FUSED = True              # the threads run the transfers of their chunks too, where every operation is a transfer


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity), the default of `algorithm.threads`."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def callback_reason(execution) -> str | None:
    """Why the CAN routes (and their hooks) run as Python callbacks inside the C loop, None when they run in C.

    The CAN routes that the native channel cannot step (other processes, a real bus, a log, authentication)
    keep their Python code; the C loop calls it at its place in the schedule and steps the FMUs itself."""
    reasons = [getattr(ch, "native_support")() for ch in execution.system.channels if _can_channel(ch)]
    reasons += [getattr(h, "native_support")() for h in execution.system.after_transfer]
    return next((r for r in reasons if r is not None), None)


def why_not_native(execution) -> str | None:
    """None if `execution` can step natively, else the reason it steps in Python."""
    if not getattr(execution.settings, "native", True):
        return "turned off"
    system = execution.system
    for partition in system.partitions:
        support = getattr(partition, "native_support", None)
        reason = support() if support is not None else "instances stepped by a plug-in"
        if reason is not None:
            return reason
    can = any(_can_channel(ch) for ch in system.channels)
    for c, channel in enumerate(system.channels):
        if can and not _can_channel(channel) or getattr(channel, "native_support", None) is None and \
                not _direct_channel(execution, c):
            return f"the system has channels ({type(channel).__name__}) that act at every step in Python"
    for hook in execution.system.after_transfer:
        if getattr(hook, "native_support", None) is None:
            return "the system has after-transfer hooks"
    if not all(isinstance(slave, FmuSlave) for slave in execution._order):
        return "not every instance is an FmuSlave"
    other = sorted({block.kind for block in execution.wiring.blocks} - set(KINDS))
    if other:
        return f"values of types {', '.join(other)} move (the native path moves real, int and bool)"
    if execution.wiring.object_columns:
        return "values recorded as objects"
    if getattr(execution, "pacing", None) is not None:
        return "real-time pacing acts at every step in Python"
    return None


def _can_channel(channel) -> bool:
    """A channel stepped by the C structs of its plug-in (the CAN routes: `native_channels`)."""
    return getattr(channel, "native_channels", None) is not None


def _direct_channel(execution, c: int) -> bool:
    """Channel c is a DirectChannel between values of the same kind: copies in C."""
    if type(execution.system.channels[c]) is not DirectChannel:
        return False
    blocks, schedule = execution.wiring.blocks, execution.schedule
    return all(blocks[a.block].kind == blocks[b.block].kind and blocks[a.block].kind in KINDS
               for a, b in zip(schedule.channel_sources[c], schedule.channel_destinations[c]))


# ---------------------------------------------------------------- one execution

def _ctype_of(kind: str, fmi_version: int):
    if kind == "real":
        return ctypes.c_double
    if kind == "int":
        return ctypes.c_int32
    return ctypes.c_int if fmi_version == 2 else ctypes.c_bool


def _address(function) -> int:
    return ctypes.cast(function, ctypes.c_void_p).value


class NativeLoop:
    """The C stepping loop of one Execution, after its runtime (IoBlocks) is built."""

    def __init__(self, lib: ctypes.CDLL, execution):
        self.lib, self.execution = lib, execution
        self.position = 0
        self.threads = 1
        plan = self._plan = native_plan(execution.schedule, execution.system)
        slaves = execution._order
        self._keep: list = []
        blocks = (Block * len(plan["blocks"]))()
        for i, (entry, io) in enumerate(zip(plan["blocks"], execution.wiring.blocks)):
            self._fill_block(blocks[i], entry, io, slaves[entry["instance"]])
        instances = (Instance * len(slaves))()
        for i, (slave, k) in enumerate(zip(slaves, plan["step_multiples"])):
            version = slave.description.fmi_version
            instances[i].fmi_version, instances[i].step_multiple = version, k
            instances[i].component = slave.fmu.component
            instances[i].do_step = _address(getattr(slave.fmu.dll, slave.step_function))
        self.can = None
        self.callback_reason = callback_reason(execution)
        self.partitions = list(execution.system.partitions)
        if any(_can_channel(ch) for ch in execution.system.channels) and self.callback_reason is None:
            offsets = [b["offsets"] for b in plan["blocks"]]      # the C structs of the plug-in's channels
            native_channels = execution.system.channels[0].native_channels
            self.can = native_channels(execution, lambda slot: (slot.block, offsets[slot.block][slot.slot]))
        self._callbacks: list[Callable[[int], None]] = []
        self._error: BaseException | None = None
        self.fault_values = np.zeros(max(1, len(execution.wiring.fault_names)))
        operations, operation_blocks, copies = self._operations(plan["operations"])
        probes = (Probe * max(1, len(plan["recorded"])))(*(Probe(*p) for p in plan["recorded"]))
        n_faults = len(execution.wiring.fault_names)
        # a hil node's C hot path steps the whole run in one call (no Python between its points)
        self.row_capacity = ROW_CAPACITY if self.can is None or self.can.node is None else \
            execution.total_steps // max(1, execution.settings.record_every) + 2
        self.rows = np.zeros((self.row_capacity, len(plan["recorded"]) + n_faults))
        s = execution.settings
        self.system = System(t0=s.start_time, h=s.step, total_steps=execution.total_steps,
                              record_every=max(1, s.record_every), probes=probes, n_probes=len(plan["recorded"]),
                              rows=self.rows.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                              row_capacity=self.row_capacity, n_rows=0,
                              instances=instances, n_instances=len(slaves), blocks=blocks,
                              n_blocks=len(blocks), operations=operations, n_operations=len(operations),
                              operation_blocks=operation_blocks, copies=copies)
        if self.can is not None:
            can = self.can
            self.system.routes, self.system.n_routes = ctypes.addressof(can.routes), can.n_routes
            self.system.flags, self.system.n_flags = ctypes.addressof(can.flags), can.n_flags
            self.system.fault_columns, self.system.n_fault_columns = can.fault_columns, can.n_fault_columns
            if can.node is not None:
                self.system.node = ctypes.addressof(can.node)
        elif n_faults:                            # fault columns from the Python channels (callbacks)
            columns = (ctypes.c_int32 * n_faults)(*(-1 - k for k in range(n_faults)))
            self._keep.append(columns)
            self.system.fault_columns, self.system.n_fault_columns = columns, n_faults
        if self.partitions:
            self._networks(instances)
        self._callback = CALLBACK(self._run_callback)
        self.system.callback = ctypes.cast(self._callback, ctypes.c_void_p).value
        self.system.fault_values = self.fault_values.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self._keep += [blocks, instances, operations, operation_blocks, copies, probes]
        self._ref = ctypes.byref(self.system)
        lib.stepper_reset_routes(self._ref)
        if self.can is not None and self.can.node is not None:
            self.can.open_node()                   # a hil node: handshake last, step 0 follows shortly

    def _networks(self, instances) -> None:
        """The LS-BUS networks (the plug-in's partitions) as C structs: their Tx_Clock columns are fault values."""
        names, names_in_order = self.execution.wiring.fault_names, list(self.execution.schedule.instances)
        networks = (NativeNetwork * len(self.partitions))()
        self._keep.append(networks)
        for k, partition in enumerate(self.partitions):
            columns = list(partition.channel.fault_outputs())
            first = names.index(columns[0]) if columns else 0
            partition.native_network(networks[k], self.fault_values.ctypes.data + 8 * first)
            members = [names_in_order.index(name) for name in partition.instances]
            for i in members:
                instances[i].network, instances[i].network_first = k + 1, int(i == min(members))
        self.system.networks, self.system.n_networks = ctypes.addressof(networks), len(self.partitions)

    def _fill_block(self, block: Block, entry: dict, io, slave) -> None:
        version, kind = entry["fmi_version"], entry["kind"]
        values = io.values
        if not isinstance(values, ctypes.Array) or values._type_ is not _ctype_of(kind, version) \
                or len(values) != entry["n_values"]:
            raise NativeError(f"instance '{slave.instance_name}': a value block does not have the layout "
                              f"the native path expects ({kind}, {entry['n_values']} values)")
        vrs = (ctypes.c_uint32 * len(entry["vrs"]))(*entry["vrs"])
        self._keep.append(vrs)
        function = function_name(kind, version, "Set" if entry["input"] else "Get")
        block.fmi_version, block.kind, block.is_input = version, KINDS[kind], int(entry["input"])
        block.instance = entry["instance"]
        block.component = slave.fmu.component
        block.function = _address(getattr(slave.fmu.dll, function))
        block.vrs, block.n_vrs = vrs, len(entry["vrs"])
        block.values, block.n_values = ctypes.addressof(values), len(values)

    def _python_operation(self, operation, channel=None) -> int:
        """A callback index running `operation(n, t)` (and refreshing the channel's fault columns)."""
        s, execution = self.execution.settings, self.execution
        t0, h = s.start_time, s.step
        columns = []
        if channel is not None:
            names = execution.wiring.fault_names
            columns = [(names.index(key), key) for key in channel.fault_outputs()]
        values = self.fault_values

        def run(n: int) -> None:
            operation(n, t0 + n * h)
            if columns:
                faults = channel.fault_outputs()
                for k, key in columns:
                    values[k] = faults[key]
        self._callbacks.append(run)
        return len(self._callbacks) - 1

    def _run_callback(self, index: int, n: int) -> int:
        try:
            self._callbacks[index](n)
            return 0
        except BaseException as error:           # raised again in Python by _raise
            self._error = error
            return 1

    def _operations(self, entries: list[dict]):
        hooks = list(self.execution.system.after_transfer) if self.can is None else []
        entries = list(entries) + [{"kind": "hook", "target": i, "blocks": [], "copies": []} for i in range(len(hooks))]
        operations = (Operation * len(entries))()
        n_blocks = sum(len(op["blocks"]) for op in entries)
        n_copies = sum(len(op["copies"]) for op in entries) + sum(
            len(self.execution.schedule.channel_sources[op["target"]]) for op in entries if op["kind"] == "channel")
        operation_blocks = (ctypes.c_int32 * max(1, n_blocks))()
        copies = (Copy * max(1, n_copies))()
        b = c = 0
        for op, entry in zip(operations, entries):
            if entry["kind"] == "channel":           # every point, as Wiring.channel_operation
                channel = self.execution.system.channels[entry["target"]]
                network = next((k for k, p in enumerate(self.partitions) if p.channel is channel), None)
                if self.can is not None:
                    op.kind, op.channel = self.can.kinds[entry["target"]]
                elif network is not None:            # an LS-BUS network's event (lsbus_network.c)
                    op.kind, op.channel = OPERATION_NETWORK, network
                elif type(channel) is DirectChannel:     # the values of the same point: copies
                    pairs = zip(self.execution.schedule.channel_sources[entry["target"]],
                                self.execution.schedule.channel_destinations[entry["target"]])
                    entry = {"kind": "copies", "target": -1, "every": 1, "blocks": [],
                             "copies": [[a.block, self._plan["blocks"][a.block]["offsets"][a.slot],
                                         b.block, self._plan["blocks"][b.block]["offsets"][b.slot]]
                                        for a, b in pairs]}
                else:
                    index = entry["target"]
                    op.kind = OPERATION_CALLBACK
                    op.channel = self._python_operation(self.execution.wiring.channel_operation(index),
                                                        self.execution.system.channels[index])
                if entry["kind"] == "channel":
                    op.instance, op.every = -1, 1
                    continue
            if entry["kind"] == "hook":              # after every transfer, as in Wiring.operations
                op.kind, op.channel = OPERATION_CALLBACK, self._python_operation(hooks[entry["target"]])
                op.instance, op.every = -1, 1
                continue
            op.kind = OPERATION_TRANSFER
            op.instance, op.every = entry["target"], entry["every"]
            op.first_block, op.n_blocks, op.first_copy, op.n_copies = b, len(entry["blocks"]), c, len(entry["copies"])
            for block in entry["blocks"]:
                operation_blocks[b] = block
                b += 1
            for copy in entry["copies"]:
                copies[c] = Copy(*copy)
                c += 1
        return operations, operation_blocks, copies

    # ----- stepping

    def run(self, observers, progress: Callable[[int, int], None] | None, total: int, every: int, start: int = 0,
            stops=None):
        """Transfers at 0, then steps 0 .. total-1 with every transfer, rows at n % every == 0 below total
        handed to `observers`; `position` follows the communication point reached (the failing one on an error).
        Returns None, or (point, instance index, status) when an FMU asked to end the run in its step there.
        `start` > 0: a resumed run, its transfers at `start` restored from a checkpoint. `stops`: the execution's
        `next_stop(n)` (a point the loop must return at) and `pause(n)` (called there: checkpoints, signals).
        """
        lib, ref = self.lib, self._ref
        wanted = self.execution.settings.threads or available_cores()
        threads = min(wanted, self.system.n_instances)
        self.threads = lib.stepper_pool_start(ref, threads, SPIN_NS, int(ADAPTIVE), int(FUSED)) \
            if threads > 1 else 1
        self.execution.threads = self.threads
        try:
            return self._run(observers, progress, total, every, start, stops)
        finally:
            self.execution.steps_on_threads = lib.stepper_pool_stop(ref)
            for partition in self.partitions:     # the networks' state back to Python (results, statistics)
                partition.native_done()

    def _run(self, observers, progress, total: int, every: int, start: int, stops):
        lib, ref = self.lib, self._ref
        progress_every = max(1, total // 200) if progress is not None else total
        can = self.can
        span = can.max_steps() if can is not None else total
        if self._callbacks:
            span = min(span, CALLBACK_ROWS * every)
        self.position = start
        if start == 0:
            if can is not None:
                can.before_call()
            failed = lib.stepper_transfer(ref, 0)
            if can is not None:
                can.after_call()
            if failed:
                self._raise()
        n = start
        while n < total:
            if progress is not None and n % progress_every == 0:
                progress(n, total)
            end = min(total, (n // every + self.row_capacity) * every, (n // progress_every + 1) * progress_every, n + span)
            if stops is not None:
                end = min(end, stops.next_stop(n))
            if can is not None:
                can.before_call()
            failed = lib.stepper_advance(ref, n, end)
            if can is not None:
                can.after_call()
            self._deliver(observers, -(-n // every) * every, every)
            if failed:
                ended = self._ended()
                if ended is not None:
                    return ended
                self._raise()
            n = self.position = end
            if stops is not None and n < total:
                stops.pause(n, self)
        return None

    # ----- checkpoints (the C loop's own state: the CAN routes it steps; execution.py saves the rest)

    def checkpoint_support(self) -> str | None:
        if self.can is not None and self.can.node is not None:
            return "a hil node's real-time loop"
        for partition in self.partitions:         # (an LS-BUS network: its channel says)
            reason = partition.channel.checkpoint_support()
            if reason is not None:
                return reason
        if self.callback_reason is not None:        # the Python channels' own state, and the fault columns
            return channels_checkpoint_problem(self.execution.system)
        return None

    def checkpoint_state(self):
        if self.can is not None:
            return self.can.checkpoint_state()
        if self.callback_reason is not None:
            return {"callbacks": [channel.checkpoint_state() for channel in self.execution.system.channels],
                    "fault_values": self.fault_values.copy()}
        return None

    def restore_state(self, state) -> None:
        if self.can is not None:
            self.can.restore_state(state)
        elif self.callback_reason is not None:
            for channel, data in zip(self.execution.system.channels, state["callbacks"]):
                channel.restore_state(data)
            self.fault_values[:] = state["fault_values"]

    def _ended(self):
        """(point, instance, status[, statuses]) if the failure is an FMU asking to end the run
        (Termination.finish); with threads, every instance due there stepped: their statuses come along."""
        failure = self.system.failure
        if failure.where != FAILED_STEP or not (failure.terminated or failure.status == 2):
            return None
        status = STEP_TERMINATED if failure.terminated else failure.status
        slave = self.execution._order[failure.instance]
        if self.execution.termination.valid_until(slave, status, failure.step) is None:
            return None
        self.position = failure.step
        if self.lib.stepper_stepped_all(self._ref):
            statuses = [STEP_TERMINATED if inst.terminated else inst.status for inst in self.system.instances[:len(
                self.execution._order)]]
            return failure.step, failure.instance, status, statuses
        return failure.step, failure.instance, status

    def _deliver(self, observers, first: int, every: int) -> None:
        """The rows of the last call (at first, first + every, ...) to the observers, as one block."""
        count = self.system.n_rows
        if not count:
            return
        t0, h = self.execution.settings.start_time, self.execution.settings.step
        steps = first + every * np.arange(count, dtype=np.int64)
        times = t0 + steps * h          # the same double arithmetic as t0 + n * h per row
        rows = self.rows[:count]
        for observer in observers:
            record_block = getattr(observer, "record_block", None)
            if record_block is not None:
                record_block(steps, times, rows)
            else:                              # a duck-typed observer: row by row
                for n, t, row in zip(steps.tolist(), times.tolist(), rows):
                    observer.record(n, t, row)

    def _raise(self) -> None:
        failure = self.system.failure
        n = self.position = failure.step
        s = self.execution.settings
        t = s.start_time + n * s.step
        if failure.where == FAILED_CALLBACK and self._error is not None:
            error, self._error = self._error, None
            raise error
        if failure.where == FAILED_NETWORK:
            raise self.partitions[failure.block].native_error()
        if failure.where == FAILED_CHANNEL:
            what, why = self.can.describe_failure(failure.block, failure.status)
            raise ChannelError(f"{what} failed at step {n} (t={t:.9g} s): {why}")
        slave = self.execution._order[failure.instance]
        if failure.where == FAILED_TRANSFER:
            raise slave.error(self.execution.wiring.blocks[failure.block].function, failure.status, t, n)
        status = STEP_TERMINATED if failure.terminated else failure.status
        raise slave.error(slave.step_function, status, t, n)


def native_loop(execution) -> tuple[NativeLoop | None, str]:
    """(the loop, "native") where the native path applies, else (None, "python: <reason>")."""
    reason = why_not_native(execution)
    if reason is None:
        lib = load_library()
        if lib is None:
            reason = "the native library is not built"
        else:
            loop = NativeLoop(lib, execution)
            if loop.callback_reason is not None:
                return loop, f"native, CAN routes in Python callbacks: {loop.callback_reason}"
            return loop, "native"
    return None, f"python: {reason}"
