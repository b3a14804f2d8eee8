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
import time as wallclock
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .algorithm import CHANNEL, GAUSS_SEIDEL, WRITE, Schedule, compile_schedule, steps_between
from .channels import Channel
from .errors import ChannelError, InterruptedRun, OrchestratorError, ScenarioError, ValidationError
from .fmu import CLOCK, LOG_NAME, STEP_TERMINATED, FmuMessages, FmuSlave
from .metrics import _group_signals, compute_metrics, joint_index, metric_groups, metric_signals, worst_over_slaves
from .native import native_loop
from .outputs import ResultsDirectory
from .plots import write_plots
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
    threads: int = 1           # threads that stepped the FMUs (the native loop's pool; 1: sequential)
    steps_on_threads: int = 0  # communication steps stepped on them (where they were faster, native.ADAPTIVE)


def default_recorded(system: SystemStructure) -> list[str]:
    """Every output of every instance (but clocks), in instance order."""
    return [f"{inst.name}.{v.name}" for inst in system.instances.values()
            for v in inst.description.with_causality("output") if v.kind != CLOCK]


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
        self.steppers = [(slave.stepper(), k, slave) for slave, k in zip(order, schedule.step_multiples)]
        self._record_columns = self._recording_gathers()
        self.fault_names = [name for ch in system.channels for name in ch.fault_outputs()]
        self.object_columns = frozenset(column for column, _, _ in self._object_gathers)
        self.row = np.zeros(len(recorded) + len(self.fault_names), dtype=object if self.object_columns else float)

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
        self.threads, self.steps_on_threads = 1, 0

    # ----- initialization

    def _initialize(self) -> None:
        """FMI initialization mode: instantiate, set up, parameters, enter; the runtime built; the inputs made
        consistent in dependency order; exit."""
        s = self.settings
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

    def _start_observers(self, total: int, every: int) -> None:
        names = self.recorded + self.wiring.fault_names
        rows = total // every + 1 + (1 if total % every else 0)
        for observer in self.observers:
            if self.wiring.object_columns:      # columns of Python objects (strings, bytes, 64-bit ints)
                observer.object_columns = self.wiring.object_columns
            observer.start(names, rows)

    # ----- the stepping loop

    def _step_in_python(self, total: int, every: int):
        """Points 0 .. total-1: transfers, the row at n % every == 0, doStep of every instance due.
        Returns None, or (point, instance index, status) when an FMU asked to end the run in its step there;
        `self.position` follows the point reached."""
        s = self.settings
        t0, h = s.start_time, s.step
        wiring, progress = self.wiring, self.progress
        ops, steppers = wiring.operations, wiring.steppers
        progress_every = max(1, total // 200)
        for n in range(total):
            self.position = n
            t = t0 + n * h
            for operation in ops:
                operation(n, t)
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
        started = wallclock.perf_counter()
        self.position = 0
        native = None
        terminated = None
        try:
            self._initialize()
            self._start_observers(total, every)
            native, self.stepping = native_loop(self)
            if native is not None:
                ended = native.run(self.observers, self.progress, total, every)
            else:
                ended = self._step_in_python(total, every)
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
                           terminated, self.threads, self.steps_on_threads)
        self._close()
        return result

    def _failed(self, e: BaseException, n: int, started: float) -> RunResult:
        """The observers told where the run stopped; ours (OrchestratorError, an interrupt) -> a failed
        RunResult, anything else (a bug) raised again after closing."""
        s = self.settings
        t0, h = s.start_time, s.step
        error = e if isinstance(e, OrchestratorError) else \
            InterruptedRun("interrupted by the user") if isinstance(e, KeyboardInterrupt) else e
        for observer in self.observers:
            observer.fail(n, t0 + n * h, str(error))
        result = RunResult(False, n, self.total_steps, t0 + n * h, wallclock.perf_counter() - started, error,
                           [ch.statistics() for ch in self.system.channels], self.schedule, self.stepping,
                           threads=self.threads, steps_on_threads=self.steps_on_threads)
        self._close()
        if not isinstance(error, OrchestratorError):
            raise                      # (called while handling e)
        return result

    def _close(self) -> None:
        for channel in self.system.channels:
            channel.close()
        for slave in self._order:
            slave.close()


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
            self.sum_squares += np.sum(last ** 2, axis=0)
            self.count_last += len(last)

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
    """
    scenario = apply_overrides(scenario, list(overrides))    # a copy: the scenario given is not changed
    system, recorded, settings = _prepare(scenario)
    settings.native = native
    if settings.threads is None:
        settings.threads = default_threads
    directory = Path(output_dir) if output_dir is not None else scenario.results_dir
    results = ResultsDirectory(directory)
    staging = results.open()
    messages = messages if messages is not None else FmuMessages()
    try:
        messages.open_log(staging / LOG_NAME)
        scenario.output_dir = staging    # plug-ins resolve relative paths here (the CAN bus log)
        memory = MemoryRecorder(max_rows=MEMORY_ROWS)
        streaming = _streaming_metrics(scenario, system, settings, recorded)
        observers: list[Observer] = [memory] + ([streaming] if streaming is not None else [])
        csv = CsvRecorder(staging) if scenario.write_csv else None
        if csv is not None:
            observers.append(csv)
        binary = [BinaryRecorder(staging, name) for name in getattr(scenario, "formats", [])]
        observers += binary
        result = _run_loaded(system, settings, observers, recorded, progress, messages)
        messages.close()
        metrics = _metrics_of(scenario, system, memory, streaming, result)
        summary = build_summary(scenario, system, settings, result, metrics, csv.path if csv else None)
        if binary:
            summary["results_files"] = [b.path.name for b in binary if b.path is not None]
        summary["fmu_messages"] = messages.summary()
        if result.completed and (scenario.write_plots if plots is None else plots):
            summary["plots"] = [p.name for p in write_plots(scenario, memory, staging)]
        summary["files"] = sorted({p.name for p in staging.iterdir()} | {SUMMARY_NAME})
        write_json_atomically(staging / SUMMARY_NAME, summary)
        results.commit()
    finally:
        messages.close()
        results.abandon()
        scenario.output_dir = directory
    return result, memory, summary


def _run_loaded(system, settings: RunSettings, observers: list, recorded: list[str], progress,
                messages=None) -> RunResult:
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
    return execution.run()
