"""Execution: runs a system with a master algorithm and observers.

`Execution` takes slaves that are already loaded (FmuSlave, or any object with
the same methods: tests use fakes), compiles the schedule, initializes (FMI
initialization mode, inputs set in dependency order, exit: `Execution._initialize`, which builds the
`Wiring`: value blocks and compiled operations), then steps (`Execution._step_in_python`, or the C loop of
orchestrator/native.py) and ends the run (`Termination` when an FMU asks to stop, `_completed`, `_failed`).
`run_scenario` is the whole pipeline from a scenario file to results.
"""
from __future__ import annotations

import ctypes
import difflib
import signal
import threading
import time as wallclock
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .algorithm import CHANNEL, GAUSS_SEIDEL, WRITE, Schedule, compile_schedule, steps_between
from .channels import Channel
from .channels import checkpoint_problem as channels_checkpoint_problem
from .checkpoint import (CHECKPOINT_NAME, PREVIOUS_NAME, compare_fingerprints, fmu_fingerprint, load_checkpoint,
                         scenario_fingerprint, write_checkpoint)
from .errors import CheckpointError, ChannelError, InterruptedRun, OrchestratorError, ScenarioError, ValidationError
from .fmu import CLOCK, LOG_NAME, STEP_TERMINATED, FmuMessages, FmuSlave
from .metrics import _group_signals, compute_metrics, joint_index, metric_groups, metric_signals, worst_over_slaves
from .native import native_loop
from .outputs import ResultsDirectory
from .plots import preload_pyplot, write_plots
from .recorder import SUMMARY_NAME, BinaryRecorder, CsvRecorder, MemoryRecorder, Observer, write_json_atomically
from .scenario import _blame, _build_system, apply_overrides, blame_problems, expand_reference, override_origin
from .summary import build_summary
from .system import Problem, SystemStructure, validate

__all__ = ["run_scenario", "prepare", "load_slaves", "RunResult", "RunSettings", "Execution", "default_recorded"]


@dataclass
class RunSettings:
    stop_time: float
    step: float
    start_time: float = 0.0
    algorithm: str = GAUSS_SEIDEL
    record_every: int = 1      # record every k-th communication point (the last one always)
    native: bool = True        # step in C (orchestrator/native.py) where that applies
    threads: int | None = None # threads of the native step phase (None: the cores available, 1: sequential)


@dataclass
class CheckpointPlan:
    """Checkpoints of one run (orchestrator/checkpoint.py): where, how often, and a checkpoint to resume from."""
    directory: Path                      # the run's working directory (results.csv.tmp is there too)
    every_steps: int | None = None       # a checkpoint every k communication steps (simulated time)
    wall_every: float | None = None      # and/or every this many wall-clock seconds
    fingerprint: dict = field(default_factory=dict)   # scenario and FMUs (checkpoint.compare_fingerprints)
    command: dict = field(default_factory=dict)       # how `orchestrator resume` runs it again
    resume: dict | None = None           # a loaded checkpoint: the run continues from it
    written: list = field(default_factory=list)       # {step, time, bytes, seconds} per checkpoint written
    restore_seconds: float = 0.0         # wall time of restoring the FMUs' and the master's state


SIGNAL_EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143}


@dataclass
class RunResult:
    completed: bool
    steps_done: int            # communication steps completed
    total_steps: int
    time_reached: float        # t0 + steps_done * h
    wall_time: float
    error: OrchestratorError | None = None
    channel_statistics: list[dict] = field(default_factory=list)
    schedule: Schedule | None = None
    stepping: str = "python"   # "native", or "python: <why not native>"
    terminated: dict | None = None   # an FMU ended the run early: {instance, time, step, message}
    checkpoints: CheckpointPlan | None = None
    threads: int = 1           # threads that stepped the FMUs (the native loop's pool; 1: sequential)
    steps_on_threads: int = 0  # communication steps stepped on them (where they were faster, native.ADAPTIVE)


def default_recorded(system: SystemStructure) -> list[str]:
    """Every output of every instance (but clocks and the variables of clocks), in instance order."""
    return [f"{inst.name}.{v.name}" for inst in system.instances.values()
            for v in inst.description.with_causality("output") if v.kind != CLOCK and not v.clocks]


# kinds recorded through a float64 view of their block (exact); the others as Python objects
_FLOAT_VIEW_KINDS = ("real", "float32", "int8", "uint8", "int16", "uint16", "int", "uint32", "bool")


class Wiring:
    """The runtime of one execution, built once its slaves are in initialization mode: the value blocks
    (IoBlocks) of the schedule, its operations compiled to closures (n, t), the doStep callables and the gathers
    that copy the recorded values into one row."""

    def __init__(self, system: SystemStructure, schedule: Schedule, init_schedule: Schedule, order: list,
                 recorded: list[str], observers: list[Observer]):
        self.system, self.schedule, self.order, self.observers = system, schedule, order, observers
        self.n_recorded = len(recorded)
        self.blocks = []
        for plan in schedule.blocks:
            slave = order[plan.instance]
            block = slave.io_block(plan.names, plan.for_input)
            if plan.for_input:                   # inputs given a value by parameters start there
                parameters = system.instances[schedule.instances[plan.instance]].parameters
                for name, offset in zip(plan.names, block.offsets):
                    if name in parameters:
                        block.values[offset] = parameters[name]
            self.blocks.append(block)
        self.operations = [self.compile_operation(op) for op in schedule.operations]
        self.operations += [hook for hook in system.after_transfer]
        self.init_operations = [self.compile_operation(op) for op in init_schedule.operations if op.kind != CHANNEL]
        self.steppers = self._steppers(system, schedule, order)
        self._record_columns = self._recording_gathers()
        self.fault_names = [name for ch in system.channels for name in ch.fault_outputs()]
        self.object_columns = frozenset(column for column, _, _ in self._object_gathers)
        self.row = np.zeros(len(recorded) + len(self.fault_names), dtype=object if self.object_columns else float)

    @staticmethod
    def _steppers(system: SystemStructure, schedule: Schedule, order: list) -> list:
        """(doStep, step multiple, slave) per instance; a partition's instances (channels.Partition) are
        stepped together by the partition at the place of its first instance."""
        owner = {name: p for p in system.partitions for name in p.instances}
        steppers, started = [], set()
        for name, slave, k in zip(schedule.instances, order, schedule.step_multiples):
            partition = owner.get(name)
            if partition is None:
                steppers.append((slave.stepper(), k, slave))
            elif id(partition) in started:
                steppers.append((_not_stepped, k, slave))
            else:
                started.add(id(partition))
                steppers.append((partition.step, k, slave))
        return steppers

    def _value_slot(self, slot):
        block = self.blocks[slot.block]
        return block.values, block.offsets[slot.slot]

    def compile_operation(self, op, sets: bool = True) -> Callable[[int, float], None]:
        """One operation as a closure (n, t); sets=False: inputs get their values but are not set
        (the last point of a run an FMU ended: it takes no more inputs)."""
        if op.kind == CHANNEL:
            return self.channel_operation(op.target)
        slave = self.order[op.target]
        blocks = [self.blocks[b] for b in op.blocks]
        transfers = [(b.transfer, b.function) for b in blocks] if sets or op.kind != WRITE else []
        copies = [(*self._value_slot(c.source), *self._value_slot(c.destination)) for c in op.copies]
        k = op.step_multiple

        def operation(n: int, t: float) -> None:
            if n % k:
                return
            for src, i, dst, j in copies:
                dst[j] = src[i]
            for transfer, function in transfers:
                status = transfer()
                if status > 1:
                    raise slave.error(function, status, t, n)
        return operation

    def channel_operation(self, c: int) -> Callable[[int, float], None]:
        channel: Channel = self.system.channels[c]
        sources = [self._value_slot(s) for s in self.schedule.channel_sources[c]]
        destinations = [self._value_slot(d) for d in self.schedule.channel_destinations[c]]
        count = len(destinations)

        def operation(n: int, t: float) -> None:
            try:
                channel.send(n, t, [src[i] for src, i in sources])
                values = channel.receive(n, t)
            except OrchestratorError:
                raise
            except Exception as e:  # a plug-in's own error type: translate, keep the cause
                raise ChannelError(f"channel {c} ({type(channel).__name__}) failed at step {n} "
                                   f"(t={t:.9g} s): {type(e).__name__}: {e}") from e
            if values is None:
                return
            if len(values) != count:
                raise ChannelError(f"channel {c} ({type(channel).__name__}) delivered {len(values)} values "
                                   f"for {count} destinations at step {n}")
            for (dst, j), value in zip(destinations, values):
                dst[j] = value
        return operation

    def _recording_gathers(self):
        """(numpy view, sources, columns) per block recorded through a float view; the other recorded values
        (64-bit integers, FMI 3 enumerations, strings, binaries) are read one by one into an object row."""
        by_block: dict[int, tuple[list[int], list[int]]] = {}
        self._object_gathers = []
        for column, slot in enumerate(self.schedule.recorded):
            block = self.blocks[slot.block]
            offset = block.offsets[slot.slot]
            if not _float_view(block):
                self._object_gathers.append((column, block.values, offset))
                continue
            sources, columns = by_block.setdefault(slot.block, ([], []))
            sources.append(offset)
            columns.append(column)
        gathers = []
        for b, (sources, columns) in by_block.items():
            view = _numpy_view(self.blocks[b].values)
            gathers.append((view, np.array(sources), np.array(columns)))
        return gathers

    def transfer(self, n: int, t: float) -> None:
        for operation in self.operations:
            operation(n, t)

    def record(self, n: int, t: float) -> None:
        row = self.row
        for view, sources, columns in self._record_columns:
            row[columns] = view[sources]
        for column, values, offset in self._object_gathers:
            row[column] = values[offset]
        if self.fault_names:
            faults = [v for ch in self.system.channels for v in ch.fault_outputs().values()]
            row[self.n_recorded:] = faults
        for observer in self.observers:
            observer.record(n, t, row)


class Termination:
    """An FMU asking, in its doStep, to end the run early (FMI 3 terminateSimulation, FMI 2 fmi2Discard with
    fmi2Terminated): until when its results are valid, and the last point recorded."""

    def __init__(self, execution: "Execution"):
        self.settings, self.schedule, self.order = execution.settings, execution.schedule, execution._order
        self.total_steps, self.system = execution.total_steps, execution.system

    def valid_until(self, slave, status: int, n: int) -> float | None:
        """The time an FMU's results are valid for if its doStep status at point n asks to end the run."""
        terminated_at = getattr(slave, "terminated_at", None)
        if terminated_at is None:
            return None
        k = self.schedule.step_multiples[self.order.index(slave)]
        k = k if n + k <= self.total_steps else self.total_steps - n
        s = self.settings
        end = terminated_at(status, s.start_time + n * s.step, k * s.step)
        if end is not None and status == STEP_TERMINATED:
            return s.start_time + (n + k) * s.step          # the step was completed: its grid point
        return end

    def finish(self, wiring: Wiring, n: int, index: int, status: int, stepped: list[int] | None = None) -> dict:
        """An FMU asked to end the run in its step at point n: the other instances due at n still step (so
        every output is at the same point), then the outputs are read once more (inputs are not set) and
        recorded as the last row, at the time the terminating FMU's results are valid for. `stepped`: the
        statuses of the instances' steps at n when they all stepped already (the native loop's threads)."""
        s = self.settings
        t = s.start_time + n * s.step
        slave = self.order[index]
        end_time = self.valid_until(slave, status, n)
        for j, (step, k, other) in enumerate(wiring.steppers[index + 1:], index + 1):
            if n % k == 0:
                other_status = stepped[j] if stepped is not None else \
                    step(t, (k if n + k <= self.total_steps else self.total_steps - n) * s.step)
                if (other_status > 1 or other_status == STEP_TERMINATED) and \
                        self.valid_until(other, other_status, n) is None:
                    raise other.error(other.step_function, other_status, t, n)
        for operation in [wiring.compile_operation(op, sets=False) for op in self.schedule.operations] + \
                list(self.system.after_transfer):
            operation(n + 1, end_time)
        wiring.record(n + 1, end_time)
        return {"instance": slave.instance_name, "time": end_time, "step": n,
                "message": getattr(slave, "last_any_message", "")}


class Execution:
    """Runs a system of loaded slaves: initialization (`_initialize`), the stepping loop (`_step_in_python`, or
    the native one: orchestrator/native.py), the end of the run (`Termination`, `_completed`, `_failed`)."""

    def __init__(self, system: SystemStructure, slaves: dict, settings: RunSettings,
                 observers: list[Observer] = (), recorded: list[str] | None = None,
                 progress: Callable[[int, int], None] | None = None):
        self.system, self.slaves, self.settings = system, slaves, settings
        self.observers = list(observers)
        self.recorded = list(recorded) if recorded is not None else default_recorded(system)
        self.progress = progress
        self.total_steps = steps_between(settings.start_time, settings.stop_time, settings.step)
        self.schedule = compile_schedule(system, settings.algorithm, self.recorded)
        # initialization always resolves inputs in dependency order (same blocks, other order)
        self._init_schedule = compile_schedule(system, GAUSS_SEIDEL, self.recorded)
        self._order = [self.slaves[name] for name in self.schedule.instances]
        self.termination = Termination(self)
        self.wiring: Wiring | None = None
        self.stepping = "python"
        self.checkpoints: CheckpointPlan | None = None   # set by run_scenario (--checkpoint-every, resume)
        self.handle_signals = False      # SIGINT/SIGTERM end the run at the next point (a checkpoint first)
        self.signal: int | None = None
        self._start = 0                  # the first point stepped (> 0: resumed from a checkpoint)
        self._last_checkpoint = 0.0
        self.threads, self.steps_on_threads = 1, 0

    # ----- initialization

    def _initialize(self) -> None:
        """FMI initialization mode: instantiate, set up, parameters, enter; the runtime built; the inputs made
        consistent in dependency order; exit."""
        s = self.settings
        for partition in self.system.partitions:       # plug-ins stepping their own instances (LS-BUS)
            for name in partition.instances:
                self.slaves[name].event_mode = partition.event_mode(name)
            partition.bind(self.slaves)
        for name, slave in zip(self.schedule.instances, self._order):
            slave.instantiate()
            slave.setup(s.start_time, s.stop_time)
            parameters = self.system.instances[name].parameters
            if parameters:
                slave.set_values(parameters)
            slave.enter_initialization()
        self.wiring = Wiring(self.system, self.schedule, self._init_schedule, self._order, self.recorded,
                             self.observers)
        for operation in self.wiring.init_operations:     # inputs consistent before leaving initialization
            operation(0, s.start_time)
        for slave in self._order:
            slave.exit_initialization()
        for partition in self.system.partitions:
            partition.start(s.start_time)

    def _start_observers(self, total: int, every: int, resumed: list | None = None) -> None:
        names = self.recorded + self.wiring.fault_names
        rows = total // every + 1 + (1 if total % every else 0)
        for i, observer in enumerate(self.observers):
            if self.wiring.object_columns:      # columns of Python objects (strings, bytes, 64-bit ints)
                observer.object_columns = self.wiring.object_columns
            if resumed is not None:
                observer.resume(names, rows, resumed[i])
            else:
                observer.start(names, rows)

    # ----- checkpoints and signals (orchestrator/checkpoint.py)

    def checkpoint_problem(self, native) -> str | None:
        """Why this run cannot be checkpointed (None: it can), before its first step."""
        for name, slave in zip(self.schedule.instances, self._order):
            description = getattr(slave, "description", None)
            if not getattr(description, "can_serialize", False):
                return f"instance '{name}': its FMU cannot serialize its state (canSerializeFMUstate = false)"
        if native is not None:
            reason = native.checkpoint_support()
            if reason is not None:
                return reason
        else:
            reason = channels_checkpoint_problem(self.system)
            if reason is not None:
                return reason
        for observer in self.observers:
            reason = observer.checkpoint_support()
            if reason is not None:
                return reason
        return None

    def next_stop(self, n: int) -> int:
        """The next point after n where the loop must give control back (a checkpoint due)."""
        k = self.checkpoints.every_steps if self.checkpoints is not None else None
        return (n // k + 1) * k if k else self.total_steps

    def pause(self, n: int, native=None) -> None:
        """At point n, after its transfers: a checkpoint when one is due; the end of the run after a signal."""
        plan = self.checkpoints
        if plan is not None and n > self._start:
            k, wall = plan.every_steps, plan.wall_every
            if (k and n % k == 0) or self.signal is not None or \
                    (wall and wallclock.perf_counter() - self._last_checkpoint >= wall):
                self.write_checkpoint(n, native)
        if self.signal is not None:
            name = signal.Signals(self.signal).name
            t = self.settings.start_time + n * self.settings.step
            saved = f"; checkpoint at t={t:.9g} s" if plan is not None else ""
            raise InterruptedRun(f"interrupted by {name} at t={t:.9g} s{saved}", SIGNAL_EXIT.get(self.signal, 130))

    def write_checkpoint(self, n: int, native=None) -> None:
        plan, s = self.checkpoints, self.settings
        started = wallclock.perf_counter()
        state = {"step": n, "time": s.start_time + n * s.step, "total_steps": self.total_steps,
                 "stepping": self.stepping, "fingerprint": plan.fingerprint, "command": plan.command,
                 "instances": list(self.schedule.instances),
                 "fmus": [slave.save_state() for slave in self._order],
                 "blocks": [_block_state(block) for block in self.wiring.blocks],
                 "channels": native.checkpoint_state() if native is not None else
                 [channel.checkpoint_state() for channel in self.system.channels],
                 "observers": [observer.checkpoint_state() for observer in self.observers]}
        try:
            path, size = write_checkpoint(plan.directory, state)
        except OSError as e:
            raise CheckpointError(str(plan.directory), f"cannot write the checkpoint ({e.strerror or e})") from None
        now = wallclock.perf_counter()
        plan.written.append({"step": n, "time": state["time"], "bytes": size, "seconds": now - started})
        self._last_checkpoint = now

    def _restore(self, state: dict, native) -> None:
        """The FMUs' and the master's state of a checkpoint (the FMUs are initialized)."""
        if list(state["instances"]) != list(self.schedule.instances):
            raise CheckpointError("checkpoint", f"instances {state['instances']} differ from the run's "
                                                f"{list(self.schedule.instances)}")
        if state["stepping"].split(":")[0] != self.stepping.split(":")[0]:
            raise CheckpointError("checkpoint", f"written by the {state['stepping']} loop, this run steps "
                                                f"{self.stepping}")
        for slave, data in zip(self._order, state["fmus"]):
            slave.restore_state(data)
        for block, data in zip(self.wiring.blocks, state["blocks"]):
            _restore_block(block, data)
        if native is not None:
            native.restore_state(state["channels"])
        else:
            for channel, data in zip(self.system.channels, state["channels"]):
                channel.restore_state(data)

    def _install_signals(self):
        if not self.handle_signals or threading.current_thread() is not threading.main_thread():
            return None

        def handler(signum, frame):
            if self.signal is not None:     # a second one: stop now
                raise KeyboardInterrupt
            self.signal = signum
        return {sig: signal.signal(sig, handler) for sig in SIGNAL_EXIT}

    # ----- the stepping loop

    def _step_in_python(self, total: int, every: int, start: int = 0):
        """Points start .. total-1: transfers, the row at n % every == 0, doStep of every instance due.
        Returns None, or (point, instance index, status) when an FMU asked to end the run in its step there;
        `self.position` follows the point reached. A resumed run (start > 0) has the transfers of `start`
        restored from its checkpoint."""
        s = self.settings
        t0, h = s.start_time, s.step
        wiring, progress = self.wiring, self.progress
        ops, steppers = wiring.operations, wiring.steppers
        progress_every = max(1, total // 200)
        watch = self.checkpoints is not None or self.handle_signals
        stop = self.next_stop(start) if watch else total
        for n in range(start, total):
            self.position = n
            t = t0 + n * h
            if n != start or start == 0:
                for operation in ops:
                    operation(n, t)
            if watch and n > start and (n == stop or self.signal is not None or n % 64 == 0):
                self.pause(n)
                stop = self.next_stop(n)
            if n % every == 0:
                wiring.record(n, t)
            for i, (step, k, slave) in enumerate(steppers):
                if n % k == 0:
                    status = step(t, (k if n + k <= total else total - n) * h)
                    if status > 1 or status == STEP_TERMINATED:
                        if self.termination.valid_until(slave, status, n) is None:
                            raise slave.error(slave.step_function, status, t, n)
                        return n, i, status
            if progress is not None and n % progress_every == 0:
                progress(n, total)
        return None

    def run(self) -> RunResult:
        s = self.settings
        t0, h, total, every = s.start_time, s.step, self.total_steps, max(1, s.record_every)
        started = self._last_checkpoint = wallclock.perf_counter()
        self.position = 0
        native = None
        terminated = None
        previous_handlers = self._install_signals()
        try:
            self._initialize()
            plan = self.checkpoints
            resume = plan.resume if plan is not None else None
            native, self.stepping = native_loop(self)
            if plan is not None:
                problem = self.checkpoint_problem(native)
                if problem is not None:
                    raise CheckpointError("checkpoints", f"this run cannot be checkpointed: {problem}")
            if resume is not None:
                restoring = wallclock.perf_counter()
                self._restore(resume, native)
                self._start = self.position = int(resume["step"])
                plan.restore_seconds = wallclock.perf_counter() - restoring
            self._start_observers(total, every, resume["observers"] if resume is not None else None)
            watch = self if plan is not None or self.handle_signals else None
            if native is not None:
                ended = native.run(self.observers, self.progress, total, every, self._start, watch)
            else:
                ended = self._step_in_python(total, every, self._start)
            if ended is not None:
                terminated = self.termination.finish(self.wiring, *ended)
                n = self.position = ended[0] + 1
            else:
                n = self.position = total
                t = t0 + total * h
                if native is None:                    # (the native loop did the transfers at total)
                    self.wiring.transfer(total, t)
                self.wiring.record(total, t)
            for slave in self._order:
                slave.terminate()
        except BaseException as e:  # keep what was recorded, then report (ours) or re-raise (a bug)
            return self._failed(e, native.position if native is not None else self.position, started)
        finally:
            for sig, handler in (previous_handlers or {}).items():
                signal.signal(sig, handler)
        return self._completed(n, terminated, started)

    # ----- the end of the run

    def _completed(self, n: int, terminated: dict | None, started: float) -> RunResult:
        s, total = self.settings, self.total_steps
        for observer in self.observers:
            observer.finish()
        if self.progress is not None:
            self.progress(total, total)
        reached = s.start_time + total * s.step if terminated is None else terminated["time"]
        result = RunResult(True, n, total, reached, wallclock.perf_counter() - started, None,
                           [ch.statistics() for ch in self.system.channels], self.schedule, self.stepping,
                           terminated, self.checkpoints, self.threads, self.steps_on_threads)
        self._close()
        return result

    def _failed(self, e: BaseException, n: int, started: float) -> RunResult:
        """The observers told where the run stopped; ours (OrchestratorError, an interrupt) -> a failed
        RunResult, anything else (a bug) raised again after closing."""
        s = self.settings
        t0, h = s.start_time, s.step
        error = e if isinstance(e, OrchestratorError) else \
            InterruptedRun("interrupted by the user") if isinstance(e, KeyboardInterrupt) else e
        resumable = isinstance(error, InterruptedRun) and self.checkpoints is not None and self.checkpoints.written
        if not resumable:          # (a run interrupted after a checkpoint keeps its files as they are, to resume)
            for observer in self.observers:
                observer.fail(n, t0 + n * h, str(error))
        result = RunResult(False, n, self.total_steps, t0 + n * h, wallclock.perf_counter() - started, error,
                           [ch.statistics() for ch in self.system.channels], self.schedule, self.stepping,
                           checkpoints=self.checkpoints, threads=self.threads,
                           steps_on_threads=self.steps_on_threads)
        self._close()
        if not isinstance(error, OrchestratorError):
            raise                      # (called while handling e)
        return result

    def _close(self) -> None:
        for channel in self.system.channels:
            channel.close()
        for slave in self._order:
            slave.close()


def _block_state(block):
    """A value block's values as saved in a checkpoint: the raw bytes of a ctypes array, else a list."""
    values = block.values
    if isinstance(values, ctypes.Array):
        return ctypes.string_at(ctypes.addressof(values), ctypes.sizeof(values))
    return [values[i] for i in range(len(values))]


def _restore_block(block, data) -> None:
    values = block.values
    if isinstance(values, ctypes.Array):
        if len(data) != ctypes.sizeof(values):
            raise CheckpointError("checkpoint", f"a value block of {block.names[0]}... has {len(data)} bytes, "
                                                f"the run's {ctypes.sizeof(values)}")
        ctypes.memmove(ctypes.addressof(values), data, len(data))
        return
    for i, value in enumerate(data):
        values[i] = value


def _not_stepped(t: float, h: float) -> int:
    """The doStep of an instance its partition steps (at the place of the partition's first instance)."""
    return 0


def _float_view(block) -> bool:
    """Whether a block's values are recorded exactly through a float64 numpy view."""
    return isinstance(block.values, ctypes.Array) and block.kind in _FLOAT_VIEW_KINDS or \
        not isinstance(block.values, ctypes.Array) and block.kind in ("real", "int", "bool")


def _numpy_view(values) -> np.ndarray:
    if isinstance(values, ctypes.Array):
        view = np.ctypeslib.as_array(values)
        return view
    return np.asarray(values)


# ---------------------------------------------------------------- the whole pipeline

def prepare(scenario, overrides: list[str] = ()):
    """Scenario -> (system, recorded names, settings); raises on any problem found before running.
    The scenario given is not changed (the overrides go to a copy)."""
    return _prepare(apply_overrides(scenario, list(overrides)))


def _prepare(scenario):
    """prepare of a scenario with its overrides applied, built in place (a caller's own copy)."""
    try:
        system, problems = _build_system(scenario)
    except ValidationError as e:
        raise ValidationError(blame_problems(scenario, e.problems), e.source) from None
    except ScenarioError as e:
        raise _blame(e, scenario.origins) from None
    problems += validate(system)
    step = scenario.step if scenario.step is not None else _default_step(system)
    if step is None:
        problems.append(Problem(override_origin(scenario, "algorithm.step"), "not given and no FMU has a default step"))
    recorded = default_recorded(system)
    if scenario.record is not None:
        recorded = [r for ref in scenario.record for r in expand_reference(system, ref)]
        for reference in recorded:
            var = system.lookup(reference)
            if var is None:
                problems.append(Problem(f"{scenario.file}: recording.variables",
                                        f"unknown variable '{reference}'" + _close_reference(system, reference)))
            elif var.kind == "clock":
                problems.append(Problem(f"{scenario.file}: recording.variables",
                                        f"'{reference}' is a Clock: clocks are not supported"))
    if getattr(scenario, "formats", None):
        exact = [r for r in recorded if (v := system.lookup(r)) is not None and not _float_recorded(v, system, r)]
        if exact:
            problems.append(Problem(override_origin(scenario, "recording.formats"),
                                    f"{', '.join(scenario.formats)}: '{exact[0]}' is {system.lookup(exact[0]).kind}"
                                    f"; only results.csv holds strings, binaries and 64-bit integers"))
    signals, metric_problems = metric_signals(scenario, system)
    problems += metric_problems
    recorded += [n for names in signals.values() for n in names if n not in recorded]
    if problems:
        raise ValidationError(blame_problems(scenario, problems))
    every = 1
    if scenario.record_interval is not None:
        every = round(scenario.record_interval / step)
        if every < 1 or abs(every * step - scenario.record_interval) > 1e-9 * scenario.record_interval:
            where = override_origin(scenario, "recording.interval")
            if "recording.interval" not in scenario.origins and "algorithm.step" in scenario.origins:
                where = override_origin(scenario, "algorithm.step") + ": recording.interval"
            raise ValidationError([Problem(where, f"{scenario.record_interval:g} s is not a "
                                                  f"multiple of the step {step:g} s")])
    where = override_origin(scenario, "algorithm.stop_time")
    if "algorithm.stop_time" not in scenario.origins and "algorithm.step" in scenario.origins:
        where = override_origin(scenario, "algorithm.step")
    steps_between(scenario.start_time, scenario.stop_time, step, where)
    settings = RunSettings(scenario.stop_time, step, scenario.start_time, scenario.algorithm, every,
                           threads=scenario.threads)
    return system, recorded, settings


def _float_recorded(var, system: SystemStructure, reference: str) -> bool:
    """Whether a variable is recorded as a float (every kind but strings, binaries, 64-bit integers and the
    Int64 enumerations of FMI 3)."""
    if var.kind == "enum":
        return system.instances[reference.partition(".")[0]].description.fmi_version == 2
    return var.kind in _FLOAT_VIEW_KINDS


def _close_reference(system: SystemStructure, reference: str) -> str:
    names = [f"{i.name}.{n}" for i in system.instances.values()
             for n in [*i.description.variables, *i.description.array_names]]
    close = difflib.get_close_matches(reference, names, n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _default_step(system: SystemStructure) -> float | None:
    steps = [i.description.default_step for i in system.instances.values() if i.description.default_step]
    return min(steps) if steps else None


MEMORY_ROWS = 200_000    # rows kept in memory for plots and metrics; longer runs keep a decimated copy (README)


class StreamingMetrics(Observer):
    """The metrics of metrics.compute_metrics accumulated row by row, so they stay exact when the in-memory
    copy of a long run is decimated: per signal max |x| over the run and, from the half of the planned run
    on, max |x|, the sum of x^2 and the row count (used when the run completed)."""

    def __init__(self, signals: list[str], half: float):
        self.signals, self.half = list(signals), half
        self.columns: list[int] = []
        self.max_abs = np.zeros(len(signals))
        self.max_abs_last = np.full(len(signals), -np.inf)
        self.nan_seen = np.zeros(len(signals), dtype=bool)        # a non-finite value is the worst
        self.nan_seen_last = np.zeros(len(signals), dtype=bool)
        self.sum_squares = np.zeros(len(signals))
        self.count_last = 0

    def start(self, names, expected_rows):
        self.columns = [names.index(n) for n in self.signals]

    def record(self, step, time, row):
        self.record_block(None, np.array([time]), np.asarray(row)[None, :])

    def record_block(self, steps, times, rows):
        values = np.abs(np.asarray(rows)[:, self.columns].astype(float))
        if not len(values):
            return
        self.max_abs = np.fmax(self.max_abs, np.max(values, axis=0))
        self.nan_seen |= np.isnan(values).any(axis=0)
        last = values[np.asarray(times) >= self.half]
        if len(last):
            self.max_abs_last = np.fmax(self.max_abs_last, np.max(last, axis=0))
            self.nan_seen_last |= np.isnan(last).any(axis=0)
            # added row after row (np.cumsum is sequential): the same sum however the rows come in blocks
            # (the native loop's calls, a run resumed from a checkpoint)
            self.sum_squares = np.cumsum(np.vstack([self.sum_squares, last ** 2]), axis=0)[-1]
            self.count_last += len(last)

    _STATE = ("max_abs", "max_abs_last", "nan_seen", "nan_seen_last", "sum_squares")

    def checkpoint_support(self):
        return None

    def checkpoint_state(self):
        return {**{k: getattr(self, k).copy() for k in self._STATE}, "count_last": self.count_last}

    def resume(self, names, expected_rows, state):
        self.start(names, expected_rows)
        for k in self._STATE:
            setattr(self, k, np.array(state[k]))
        self.count_last = int(state["count_last"])

    def joint_metrics(self, signals: dict[str, list[str]]) -> list[dict]:
        index = {name: i for i, name in enumerate(self.signals)}
        whole = np.where(self.nan_seen, np.nan, self.max_abs)
        last = np.where(self.nan_seen_last, np.nan, self.max_abs_last)
        joints: dict[int, dict] = {}
        for name in signals.get("error", []):
            i = index[name]
            joints.setdefault(joint_index(name), {}).update(
                error=name, max_abs_error=float(whole[i]), max_abs_error_last_half=float(last[i]),
                rms_error_last_half=float(np.sqrt(self.sum_squares[i] / max(1, self.count_last))))
        for name in signals.get("torque", []):
            joints.setdefault(joint_index(name), {}).update(torque=name, max_abs_torque=float(whole[index[name]]))
        return [{"joint": j, **values} for j, values in sorted(joints.items())]


def _streaming_metrics(scenario, system, settings: RunSettings, recorded: list[str]):
    """A StreamingMetrics for the metric signals of the scenario (None if it has none)."""
    signals, _ = metric_signals(scenario, system)
    names = [n for role in ("error", "torque") for n in signals.get(role, []) if n in recorded]
    if not names:
        return None
    total = steps_between(settings.start_time, settings.stop_time, settings.step)
    end = settings.start_time + total * settings.step
    return StreamingMetrics(names, settings.start_time + 0.5 * (end - settings.start_time))


def _metrics_of(scenario, system, memory, streaming, result) -> dict:
    """compute_metrics on the memory copy; for a decimated completed run the exact streamed values."""
    if not memory.decimated or streaming is None or not result.completed or result.terminated:
        metrics = compute_metrics(scenario, system, memory)
        if memory.decimated:
            metrics["from_decimated_record"] = True
        return metrics
    groups = metric_groups(scenario)
    per_group = [(label, streaming.joint_metrics(_group_signals(scenario, system, error, torque)[0]))
                 for label, error, torque in groups]
    if groups[0][0] is None:
        return {"last_half_from": streaming.half, "joints": per_group[0][1]}
    slaves = [{"slave": label, "joints": joints} for label, joints in per_group]
    return {"last_half_from": streaming.half, "joints": worst_over_slaves(slaves), "slaves": slaves}


def load_slaves(system: SystemStructure, log=None) -> dict:
    """One FmuSlave per instance; `log` (fmu.FmuMessages) receives their log messages."""
    slaves = {}
    try:
        for name, inst in system.instances.items():
            slaves[name] = FmuSlave(inst.description, name, log)
    except OrchestratorError:
        for slave in slaves.values():
            slave.close()
        raise
    return slaves


def run_scenario(scenario, output_dir: Path | None = None, overrides: list[str] = (),
                 progress=None, plots: bool | None = None, native: bool = True, messages=None,
                 checkpoint_every: float | None = None, checkpoint_wall_every: float | None = None,
                 resume: bool = False, command: dict | None = None, handle_signals: bool = False,
                 default_threads: int | None = None):
    """Run a scenario end to end; returns (RunResult, MemoryRecorder, summary dict). The scenario given is not
    changed (the overrides go to a copy, so a second call does not carry the first's).

    native=False steps in Python even where the native (C) stepping path applies.
    default_threads: threads of the native step phase when the scenario sets no `algorithm.threads` (None:
    the cores available).
    messages: an fmu.FmuMessages for the FMUs' log messages (default: warnings and errors on stderr);
    every message also goes to fmu.log, the counts to summary.json `fmu_messages`.

    The result files are written to output_dir (default: scenario.results_dir) through a staging
    directory (orchestrator/outputs.py): the previous results there stay whole until this run has
    ended, and a directory holding someone else's files is refused before the run. A failed run
    (also one failing before the first step) still writes summary.json (status "failed", where it
    stopped) and results.partial.csv, then returns with result.completed False.

    Checkpoints (orchestrator/checkpoint.py): checkpoint_every (simulated s) / checkpoint_wall_every (wall s),
    default the scenario's [checkpoint] keys; the run then writes into DIR/.orchestrator-staging-checkpointed/,
    which a killed or interrupted run leaves behind. resume=True continues the run left there from its last
    complete checkpoint (refused if the scenario or an FMU changed). `command` is stored in the checkpoint (how
    `orchestrator resume` runs it again). handle_signals: SIGINT/SIGTERM end the run at the next point, after a
    last checkpoint (the files are kept for resume; summary.json says "interrupted"), exit 130/143.
    """
    scenario = apply_overrides(scenario, list(overrides))    # a copy: the scenario given is not changed
    system, recorded, settings = _prepare(scenario)
    settings.native = native
    if settings.threads is None:
        settings.threads = default_threads
    directory = Path(output_dir) if output_dir is not None else scenario.results_dir
    every = checkpoint_every if checkpoint_every is not None else getattr(scenario, "checkpoint_every", None)
    wall_every = checkpoint_wall_every if checkpoint_wall_every is not None else \
        getattr(scenario, "checkpoint_wall_every", None)
    checkpointed = bool(every or wall_every or resume)
    plan = None
    if checkpointed:
        plan = _checkpoint_plan(scenario, system, settings, every, wall_every, command)
    results = ResultsDirectory(directory)
    staging = results.open(work=checkpointed, resume=resume)
    notes: list[str] = []
    if plan is not None:
        plan.directory = staging
        if resume:
            plan.resume, loaded_from, notes = _load_resumable(staging, plan)
    messages = messages if messages is not None else FmuMessages()
    result = None
    try:
        messages.open_log(staging / LOG_NAME, append=resume)
        scenario.output_dir = staging    # plug-ins resolve relative paths here (the CAN bus log)
        memory = MemoryRecorder(max_rows=MEMORY_ROWS)
        streaming = _streaming_metrics(scenario, system, settings, recorded)
        observers: list[Observer] = [memory] + ([streaming] if streaming is not None else [])
        csv = CsvRecorder(staging) if scenario.write_csv else None
        if csv is not None:
            observers.append(csv)
        binary = [BinaryRecorder(staging, name, staged=checkpointed) for name in getattr(scenario, "formats", [])]
        observers += binary
        if scenario.write_plots if plots is None else plots:
            preload_pyplot()
        result = _run_loaded(system, settings, observers, recorded, progress, messages, plan, handle_signals)
        messages.close()
        metrics = _metrics_of(scenario, system, memory, streaming, result)
        summary = build_summary(scenario, system, settings, result, metrics, csv.path if csv else None)
        if binary:
            summary["results_files"] = [b.path.name for b in binary if b.path is not None]
        summary["fmu_messages"] = messages.summary()
        if plan is not None:
            summary["checkpoints"] = _checkpoint_summary(plan, notes, loaded_from if resume else None)
        if _resumable(result):
            summary["status"] = "interrupted"
            summary["resume"] = f"orchestrator resume {directory}"
            results.keep_for_resume(summary)
            return result, memory, summary
        for name in (CHECKPOINT_NAME, PREVIOUS_NAME):      # a run that ended needs no checkpoint
            (staging / name).unlink(missing_ok=True)
        if result.completed and (scenario.write_plots if plots is None else plots):
            summary["plots"] = [p.name for p in write_plots(scenario, memory, staging)]
        summary["files"] = sorted({p.name for p in staging.iterdir()} | {SUMMARY_NAME})
        write_json_atomically(staging / SUMMARY_NAME, summary)
        results.commit()
    finally:
        messages.close()
        if _resumable(result) or (checkpointed and result is None):
            results.staging = None        # kept: a checkpointed run stopped before its end can be resumed
        results.abandon()
        scenario.output_dir = directory
    return result, memory, summary


def _resumable(result: RunResult | None) -> bool:
    return result is not None and isinstance(result.error, InterruptedRun) and result.checkpoints is not None \
        and bool(result.checkpoints.written)


def _checkpoint_plan(scenario, system, settings: RunSettings, every, wall_every, command) -> CheckpointPlan:
    """The checkpoints of a run, refused before it starts when an FMU cannot serialize its state."""
    for name, inst in system.instances.items():
        if not inst.description.can_serialize:
            raise CheckpointError(f"instance '{name}' ({inst.description.path.name})",
                                  "its FMU cannot serialize its state (canSerializeFMUstate = false): "
                                  "this run cannot be checkpointed")
    steps = None
    if every:
        steps = max(1, round(every / settings.step))
    fingerprint = {"scenario": scenario_fingerprint(_scenario_table(scenario), scenario.fleet.slaves),
                   "fmus": fmu_fingerprint({n: i.description for n, i in system.instances.items()})}
    return CheckpointPlan(Path("."), steps, wall_every or None, fingerprint, dict(command or {}))


def _scenario_table(scenario) -> dict:
    """The scenario as a table: its TOML (overrides applied), or its fields when it has none (SSP)."""
    if scenario.raw:
        return scenario.raw
    import dataclasses
    return {f.name: getattr(scenario, f.name) for f in dataclasses.fields(scenario)
            if f.name not in ("raw", "origins", "file", "output_dir")}


def _load_resumable(staging: Path, plan: CheckpointPlan):
    """The last complete checkpoint of a run's working directory, refused if the scenario or an FMU changed."""
    state, path, notes = load_checkpoint(staging)
    reasons = compare_fingerprints(state.get("fingerprint", {}), plan.fingerprint)
    if reasons:
        raise CheckpointError(str(path), "cannot resume: " + "; ".join(reasons))
    if not plan.command:
        plan.command = state.get("command", {})
    return state, path, notes


def _checkpoint_summary(plan: CheckpointPlan, notes: list[str], loaded_from: Path | None) -> dict:
    written = plan.written
    out = {"every_steps": plan.every_steps, "wall_every": plan.wall_every, "written": len(written),
           "bytes_last": written[-1]["bytes"] if written else 0,
           "seconds_total": sum(w["seconds"] for w in written),
           "last_time": written[-1]["time"] if written else None}
    if loaded_from is not None:
        out["resumed_from"] = {"file": loaded_from.name, "step": int(plan.resume["step"]),
                               "time": float(plan.resume["time"]), "restore_seconds": plan.restore_seconds}
        if notes:
            out["resumed_from"]["fell_back"] = notes
    return out


def _run_loaded(system, settings: RunSettings, observers: list, recorded: list[str], progress,
                messages=None, plan: CheckpointPlan | None = None, handle_signals: bool = False) -> RunResult:
    """Load the FMUs and run; an FMU that cannot be loaded is a failed run at step 0 (not an exception)."""
    total = steps_between(settings.start_time, settings.stop_time, settings.step)
    try:
        slaves = load_slaves(system, messages)
    except OrchestratorError as e:
        for observer in observers:
            observer.fail(0, settings.start_time, str(e))
        return RunResult(False, 0, total, settings.start_time, 0.0, e)
    try:
        execution = Execution(system, slaves, settings, observers, recorded, progress)
    except BaseException:
        for slave in slaves.values():
            slave.close()
        raise
    execution.checkpoints, execution.handle_signals = plan, handle_signals
    return execution.run()
