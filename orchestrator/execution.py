"""Execution: runs a system with a master algorithm and observers.

`Execution` takes slaves that are already loaded (FmuSlave, or any object with
the same methods: tests use fakes), compiles the schedule, initializes (FMI
initialization mode, inputs set in dependency order, exit), then steps.
`run_scenario` is the whole pipeline from a scenario file to results.
"""
from __future__ import annotations

import ctypes
import time as wallclock
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .algorithm import CHANNEL, GAUSS_SEIDEL, Schedule, compile_schedule, steps_between
from .channels import Channel
from .errors import ChannelError, InterruptedRun, OrchestratorError, ValidationError
from .fmu import STEP_TERMINATED
from .native import native_loop
from .recorder import Observer
from .system import Problem, SystemStructure

__all__ = ["run_scenario", "prepare", "load_slaves", "RunResult", "RunSettings", "Execution", "default_recorded"]


@dataclass
class RunSettings:
    stop_time: float
    step: float
    start_time: float = 0.0
    algorithm: str = GAUSS_SEIDEL
    record_every: int = 1      # record every k-th communication point (the last one always)
    native: bool = True        # step in C (orchestrator/native.py) where that applies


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


def default_recorded(system: SystemStructure) -> list[str]:
    """Every output of every instance, in instance order."""
    return [f"{inst.name}.{v.name}" for inst in system.instances.values()
            for v in inst.description.with_causality("output")]


class Execution:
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
        self.stepping = "python"

    # ----- set-up

    def _initialize(self) -> None:
        s = self.settings
        for name, slave in zip(self.schedule.instances, self._order):
            slave.instantiate()
            slave.setup(s.start_time, s.stop_time)
            parameters = self.system.instances[name].parameters
            if parameters:
                slave.set_values(parameters)
            slave.enter_initialization()
        self._build_runtime()
        for operation in self._init_ops:          # inputs consistent before leaving initialization
            operation(0, s.start_time)
        for slave in self._order:
            slave.exit_initialization()

    def _build_runtime(self) -> None:
        sched = self.schedule
        self.blocks = []
        for plan in sched.blocks:
            slave = self._order[plan.instance]
            block = slave.io_block(plan.names, plan.for_input)
            if plan.for_input:                   # inputs given a value by parameters start there
                parameters = self.system.instances[sched.instances[plan.instance]].parameters
                for name, offset in zip(plan.names, block.offsets):
                    if name in parameters:
                        block.values[offset] = parameters[name]
            self.blocks.append(block)
        self._ops = [self._compile_operation(op) for op in sched.operations]
        self._ops += [hook for hook in self.system.after_transfer]
        self._init_ops = [self._compile_operation(op) for op in self._init_schedule.operations
                          if op.kind != CHANNEL]
        self._steppers = [(slave.stepper(), k, slave) for slave, k in zip(self._order, sched.step_multiples)]
        self._record_columns = self._recording_gathers()
        self._fault_names = [name for ch in self.system.channels for name in ch.fault_outputs()]
        self.row = np.zeros(len(self.recorded) + len(self._fault_names))

    def _value_slot(self, slot):
        block = self.blocks[slot.block]
        return block.values, block.offsets[slot.slot]

    def _compile_operation(self, op) -> Callable[[int, float], None]:
        if op.kind == CHANNEL:
            return self._channel_operation(op.target)
        slave = self._order[op.target]
        blocks = [self.blocks[b] for b in op.blocks]
        transfers = [(b.transfer, b.function) for b in blocks]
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

    def _channel_operation(self, c: int) -> Callable[[int, float], None]:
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
        by_block: dict[int, tuple[list[int], list[int]]] = {}
        for column, slot in enumerate(self.schedule.recorded):
            sources, columns = by_block.setdefault(slot.block, ([], []))
            sources.append(self.blocks[slot.block].offsets[slot.slot])
            columns.append(column)
        gathers = []
        for b, (sources, columns) in by_block.items():
            view = _numpy_view(self.blocks[b].values)
            gathers.append((view, np.array(sources), np.array(columns)))
        return gathers

    # ----- stepping

    def _transfer(self, n: int, t: float) -> None:
        for operation in self._ops:
            operation(n, t)

    def _record(self, n: int, t: float) -> None:
        row = self.row
        for view, sources, columns in self._record_columns:
            row[columns] = view[sources]
        if self._fault_names:
            faults = [v for ch in self.system.channels for v in ch.fault_outputs().values()]
            row[len(self.recorded):] = faults
        for observer in self.observers:
            observer.record(n, t, row)

    def run(self) -> RunResult:
        s = self.settings
        t0, h, total, every = s.start_time, s.step, self.total_steps, max(1, s.record_every)
        started = wallclock.perf_counter()
        n = 0
        native = None
        try:
            self._initialize()
            names = self.recorded + self._fault_names
            rows = total // every + 1 + (1 if total % every else 0)
            for observer in self.observers:
                observer.start(names, rows)
            native, self.stepping = native_loop(self)
            if native is not None:
                native.run(self.observers, self.progress, total, every)
                n = total
            ops, steppers, progress = self._ops, self._steppers, self.progress
            progress_every = max(1, total // 200)
            for n in (range(total) if native is None else ()):   # the Python loop
                t = t0 + n * h
                for operation in ops:
                    operation(n, t)
                if n % every == 0:
                    self._record(n, t)
                for step, k, slave in steppers:
                    if n % k == 0:
                        status = step(t, (k if n + k <= total else total - n) * h)
                        if status > 1 or status == STEP_TERMINATED:
                            raise slave.error(slave.step_function, status, t, n)
                if progress is not None and n % progress_every == 0:
                    progress(n, total)
            n = total
            t = t0 + total * h
            if native is None:                    # (the native loop did the transfers at total)
                self._transfer(total, t)
            self._record(total, t)
            for slave in self._order:
                slave.terminate()
        except BaseException as e:  # keep what was recorded, then report (ours) or re-raise (a bug)
            n = native.position if native is not None else n
            error = e if isinstance(e, OrchestratorError) else \
                InterruptedRun("interrupted by the user") if isinstance(e, KeyboardInterrupt) else e
            for observer in self.observers:
                observer.fail(n, t0 + n * h, str(error))
            result = RunResult(False, n, total, t0 + n * h, wallclock.perf_counter() - started, error,
                               [ch.statistics() for ch in self.system.channels], self.schedule, self.stepping)
            self._close()
            if not isinstance(error, OrchestratorError):
                raise
            return result
        for observer in self.observers:
            observer.finish()
        if self.progress is not None:
            self.progress(total, total)
        result = RunResult(True, total, total, t0 + total * h, wallclock.perf_counter() - started, None,
                           [ch.statistics() for ch in self.system.channels], self.schedule, self.stepping)
        self._close()
        return result

    def _close(self) -> None:
        for channel in self.system.channels:
            channel.close()
        for slave in self._order:
            slave.close()


def _numpy_view(values) -> np.ndarray:
    if isinstance(values, ctypes.Array):
        view = np.ctypeslib.as_array(values)
        return view
    return np.asarray(values)


# ---------------------------------------------------------------- the whole pipeline

def prepare(scenario, overrides: list[str] = ()):
    """Scenario -> (system, recorded names, settings); raises on any problem found before running."""
    from .metrics import metric_signals
    from .scenario import apply_overrides, build_system, expand_reference
    from .system import validate
    apply_overrides(scenario, list(overrides))
    system, problems = build_system(scenario)
    problems += validate(system)
    step = scenario.step if scenario.step is not None else _default_step(system)
    if step is None:
        problems.append(Problem(f"{scenario.file}: algorithm.step", "not given and no FMU has a default step"))
    recorded = default_recorded(system)
    if scenario.record is not None:
        recorded = [r for ref in scenario.record for r in expand_reference(system, ref)]
        for reference in recorded:
            if system.lookup(reference) is None:
                problems.append(Problem(f"{scenario.file}: recording.variables", f"unknown variable '{reference}'"))
    signals, metric_problems = metric_signals(scenario, system)
    problems += metric_problems
    recorded += [n for names in signals.values() for n in names if n not in recorded]
    if problems:
        raise ValidationError(problems)
    every = 1
    if scenario.record_interval is not None:
        every = round(scenario.record_interval / step)
        if every < 1 or abs(every * step - scenario.record_interval) > 1e-9 * scenario.record_interval:
            raise ValidationError([Problem(f"{scenario.file}: recording.interval",
                                           f"{scenario.record_interval:g} s is not a multiple of the step {step:g} s")])
    steps_between(scenario.start_time, scenario.stop_time, step, f"{scenario.file}: algorithm.stop_time")
    settings = RunSettings(scenario.stop_time, step, scenario.start_time, scenario.algorithm, every)
    return system, recorded, settings


def _default_step(system: SystemStructure) -> float | None:
    steps = [i.description.default_step for i in system.instances.values() if i.description.default_step]
    return min(steps) if steps else None


def load_slaves(system: SystemStructure) -> dict:
    from .fmu import FmuSlave
    slaves = {}
    try:
        for name, inst in system.instances.items():
            slaves[name] = FmuSlave(inst.description, name)
    except OrchestratorError:
        for slave in slaves.values():
            slave.close()
        raise
    return slaves


def run_scenario(scenario, output_dir: Path | None = None, overrides: list[str] = (),
                 progress=None, plots: bool | None = None, native: bool = True):
    """Run a scenario end to end; returns (RunResult, MemoryRecorder, summary dict).

    native=False steps in Python even where the native (C) stepping path applies.

    The result files are written to output_dir (default: scenario.results_dir).
    A failed run still writes summary.json (status "failed", where it stopped)
    and results.partial.csv, then returns with result.completed False.
    """
    from .metrics import compute_metrics
    from .recorder import CsvRecorder, MemoryRecorder, SUMMARY_NAME, write_json_atomically
    from .summary import build_summary
    system, recorded, settings = prepare(scenario, overrides)
    settings.native = native
    directory = Path(output_dir) if output_dir is not None else scenario.results_dir
    scenario.output_dir = directory    # plug-ins resolve relative paths here (the CAN bus log)
    memory = MemoryRecorder()
    observers: list[Observer] = [memory]
    csv = CsvRecorder(directory) if scenario.write_csv else None
    if csv is not None:
        observers.append(csv)
    directory.mkdir(parents=True, exist_ok=True)
    (directory / SUMMARY_NAME).unlink(missing_ok=True)
    execution = Execution(system, load_slaves(system), settings, observers, recorded, progress)
    result = execution.run()
    metrics = compute_metrics(scenario, system, memory)
    summary = build_summary(scenario, system, settings, result, metrics, csv.path if csv else None)
    if result.completed and (scenario.write_plots if plots is None else plots):
        from .plots import write_plots
        summary["plots"] = [p.name for p in write_plots(scenario, memory, directory)]
    write_json_atomically(directory / SUMMARY_NAME, summary)
    return result, memory, summary
