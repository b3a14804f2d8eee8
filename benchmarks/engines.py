"""One engine running the flex1 system (benchmarks/run_all.py starts each in its own process).

    .venv/bin/python benchmarks/engines.py ENGINE OUTPUT.npy [--stop-time T] [--slaves N]

ENGINE: orchestrator-python, orchestrator-native (Gauss-Seidel), orchestrator-python-jacobi,
orchestrator-native-jacobi, ecospy, libcosimpy (both FMI 2, their fixed-step Jacobi-like algorithm),
c-loop (build/bench/c_loop, Gauss-Seidel). Every engine steps the three FMI 2 FMUs of
scenarios/flex1.toml with the same parameters, step (0.5 ms) and connections, and records the same
outputs every 10 ms into OUTPUT.npy (rows: time, then RECORDED). It prints one JSON line:
wall_s (instantiation to the end of the run: FMU unpacking and loading excluded; the orchestrator also
gives loop_s, the stepping loop alone, initialization excluded), steps, maxrss_kb
and peak_rss_kb (VmHWM) of the process doing the work, and what the engine reports about itself.
"""
from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SCENARIO = ROOT / "scenarios" / "flex1.toml"
C_LOOP = ROOT / "build" / "bench" / "c_loop"
STEP = 0.0005
RECORD_INTERVAL = 0.01
RECORD_EVERY = 20                  # RECORD_INTERVAL / STEP
RECORDED = ("master.q[1]", "slave.q[1]", "controller.e[1]", "controller.tau[1]")
ENGINES = ("orchestrator-python", "orchestrator-native", "orchestrator-python-jacobi",
           "orchestrator-native-jacobi", "ecospy", "libcosimpy", "c-loop")


class BenchmarkError(Exception):
    """An engine could not run the benchmark."""


def flex1(stop_time: float, algorithm: str = "gauss-seidel", slaves: int = 1):
    """The shipped flex1 scenario, recording RECORDED every 10 ms, nothing written to disk."""
    from orchestrator.scenario import load_scenario
    scenario = load_scenario(SCENARIO)
    scenario.stop_time, scenario.algorithm = stop_time, algorithm
    scenario.record, scenario.record_interval = list(RECORDED), RECORD_INTERVAL
    scenario.write_csv = scenario.write_plots = False
    if slaves > 1:
        if not hasattr(scenario, "fleet"):
            raise BenchmarkError("this orchestrator has no [fleet] option: cannot build N slaves")
        scenario.fleet.slaves = slaves
    return scenario


def instances(scenario) -> list[tuple[str, Path, dict]]:
    """(instance name, FMU path, parameters) in scenario order."""
    return [(name, (scenario.file.parent / spec.fmu).resolve(), dict(spec.parameters))
            for name, spec in scenario.instances.items()]


def connections(scenario) -> list[tuple[str, str]]:
    """Scalar (source, destination) pairs: 'master.q' -> 'master.q[1]' (every FMU here has one joint)."""
    from orchestrator.execution import prepare
    system, _, _ = prepare(scenario)
    return [(c.source, c.destination) for c in system.connections]


# ---------------------------------------------------------------- engines

class LoopTimer:
    """An observer that times the stepping loop: from start() (initialization done) to finish()."""

    def start(self, names, expected_rows):
        self.started = time.perf_counter()

    def record(self, step, t, row):
        pass

    def finish(self):
        self.seconds = time.perf_counter() - self.started

    def fail(self, step, t, reason):
        pass


def run_orchestrator(stop_time: float, algorithm: str, native: bool, slaves: int,
                     threads: int | None = None) -> tuple[np.ndarray, dict]:
    from orchestrator.execution import Execution, load_slaves, prepare
    from orchestrator.recorder import MemoryRecorder
    system, recorded, settings = prepare(flex1(stop_time, algorithm, slaves))
    settings.native = native
    if threads is not None:
        settings.threads = threads
    memory, timer = MemoryRecorder(), LoopTimer()
    cpu = time.process_time()         # every thread of the process
    result = Execution(system, load_slaves(system), settings, [memory, timer], recorded).run()
    cpu = time.process_time() - cpu
    if not result.completed:
        raise BenchmarkError(f"the orchestrator failed: {result.error}")
    expected = "native" if native else "python"
    if not result.stepping.startswith(expected):
        raise BenchmarkError(f"asked for {expected} stepping, the run says {result.stepping!r}")
    if slaves == 1 and tuple(memory.names) != RECORDED:
        raise BenchmarkError(f"recorded {memory.names}, expected {list(RECORDED)}")
    rows = np.column_stack([memory.time] + [memory[n] for n in memory.names])
    return rows, {"wall_s": result.wall_time, "loop_s": timer.seconds, "steps": result.total_steps,
                  "stepping": result.stepping, "columns": len(recorded), "cpu_s": cpu,
                  "threads": getattr(result, "threads", 1), "steps_on_threads": getattr(result, "steps_on_threads", 0)}


def run_ecospy(stop_time: float) -> tuple[np.ndarray, dict]:
    from ecospy import EcosSimulation, EcosSimulationStructure
    scenario = flex1(stop_time)
    structure = EcosSimulationStructure()
    parameters = {}
    for name, path, values in instances(scenario):
        structure.add_model(name, str(path))
        parameters.update({f"{name}::{key}": value for key, value in values.items()})
    for source, destination in connections(scenario):
        structure.make_real_connection(source.replace(".", "::", 1), destination.replace(".", "::", 1))
    structure.add_parameter_set("benchmark", parameters)
    simulation = EcosSimulation(structure=structure, step_size=STEP)
    identifiers = [r.replace(".", "::", 1) for r in RECORDED]
    steps = round(stop_time / STEP)
    rows = np.empty((steps // RECORD_EVERY + 1, len(RECORDED) + 1))
    started, cpu = time.perf_counter(), time.process_time()
    simulation.init(parameter_set="benchmark")
    rows[0] = [simulation.get_time(), *(simulation.get_real(i) for i in identifiers)]
    for r in range(1, len(rows)):
        simulation.step(RECORD_EVERY)
        rows[r] = [simulation.get_time(), *(simulation.get_real(i) for i in identifiers)]
    simulation.terminate()
    wall, cpu = time.perf_counter() - started, time.process_time() - cpu
    simulation.free()
    return rows, {"wall_s": wall, "steps": steps, "cpu_s": cpu}


def run_libcosimpy(stop_time: float) -> tuple[np.ndarray, dict]:
    from fmpy import read_model_description
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    log_output_level(CosimLogLevel.ERROR)
    scenario = flex1(stop_time)
    execution = CosimExecution.from_step_size(step_size=round(STEP * 1e9))
    index, vr, initial = {}, {}, []
    for name, path, values in instances(scenario):
        index[name] = execution.add_local_slave(CosimLocalSlave(fmu_path=str(path), instance_name=name))
        described = {v.name: v for v in read_model_description(str(path)).modelVariables}
        vr[name] = {n: v.valueReference for n, v in described.items()}
        initial += [(name, key, value, described[key].type) for key, value in values.items()]
    for name, key, value, kind in initial:
        setter = {"Boolean": execution.boolean_initial_value, "Integer": execution.integer_initial_value}
        setter.get(kind, execution.real_initial_value)(index[name], vr[name][key], value)
    for source, destination in connections(scenario):
        (si, sv), (di, dv) = source.split(".", 1), destination.split(".", 1)
        execution.connect_real_variables(index[si], vr[si][sv], index[di], vr[di][dv])
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    probes = [(index[i], vr[i][v]) for i, v in (r.split(".", 1) for r in RECORDED)]
    steps = round(stop_time / STEP)
    rows = np.full((steps // RECORD_EVERY + 1, len(RECORDED) + 1), np.nan)
    rows[0, 0] = 0.0               # libcosim initializes inside its first step: nothing to observe at t = 0
    started = time.perf_counter()
    for r in range(1, len(rows)):
        execution.step(RECORD_EVERY)
        rows[r] = [execution.status().current_time * 1e-9,
                   *(observer.last_real_values(i, [v])[0] for i, v in probes)]
    wall = time.perf_counter() - started
    return rows, {"wall_s": wall, "steps": steps}


def c_loop_plan(stop_time: float, directory: Path, scenario=None, recorded=RECORDED) -> Path:
    """The plan file of build/bench/c_loop: the flex1 FMUs (or those of `scenario`, a loaded scenario) unpacked,
    parameters, links in Gauss-Seidel order."""
    import fmpy
    from orchestrator.algorithm import GAUSS_SEIDEL, compile_schedule
    from orchestrator.execution import prepare
    from orchestrator.fmu import BOOL, REAL, read_description
    step = STEP if scenario is None else scenario.step
    scenario = scenario or flex1(stop_time)
    system, _, _ = prepare(scenario)
    names = list(system.instances)
    lines = [f"step {step!r}", f"steps {round(stop_time / step)}", f"record_every {RECORD_EVERY}"]
    described = {}
    for name, path, _ in instances(scenario):
        d = read_description(path)
        if d.fmi_version != 2:
            raise BenchmarkError("c_loop drives FMI 2 FMUs only")
        unzipped = Path(fmpy.extract(str(path), unzipdir=str(directory / name)))
        library = unzipped / "binaries" / "linux64" / f"{d.model_identifier}.so"
        lines.append(f"fmu {library} {d.guid} {(unzipped / 'resources').as_uri()}/ {name}")
        described[name] = d
    for i, (name, _, values) in enumerate(instances(scenario)):
        for key, value in values.items():
            var = described[name].variables[key]
            if var.kind not in (REAL, BOOL):
                raise BenchmarkError(f"c_loop sets Real and Boolean parameters only, not {name}.{key}")
            lines.append(f"{'bool' if var.kind == BOOL else 'real'} {i} {var.vr} {float(value)!r}")
    schedule = compile_schedule(system, GAUSS_SEIDEL, [])
    pairs = {c.destination: c.source for c in system.connections}
    for operation in (op for op in schedule.operations if op.kind == "write"):
        for copy in operation.copies:
            plan = schedule.blocks[copy.destination.block]
            destination = f"{names[plan.instance]}.{plan.names[copy.destination.slot]}"
            source_instance, source_variable = pairs[destination].split(".", 1)
            destination_instance, destination_variable = destination.split(".", 1)
            lines.append(f"link {names.index(source_instance)} {described[source_instance].variables[source_variable].vr} "
                         f"{names.index(destination_instance)} "
                         f"{described[destination_instance].variables[destination_variable].vr}")
    for reference in recorded:
        instance, variable = reference.split(".", 1)
        lines.append(f"record {names.index(instance)} {described[instance].variables[variable].vr}")
    plan_path = directory / "plan.txt"
    plan_path.write_text("\n".join(lines) + "\n")
    return plan_path


def run_c_loop(stop_time: float) -> tuple[np.ndarray, dict]:
    if not C_LOOP.is_file():
        raise BenchmarkError(f"{C_LOOP.relative_to(ROOT)} is not built (`make c-loop`)")
    with tempfile.TemporaryDirectory() as tmp:
        plan = c_loop_plan(stop_time, Path(tmp))
        output = Path(tmp) / "rows.bin"
        proc = subprocess.run([str(C_LOOP), str(plan), str(output)], capture_output=True, text=True, timeout=600)
        if proc.returncode != 0:
            raise BenchmarkError(f"c_loop failed ({proc.returncode}): {proc.stderr.strip()}")
        rows = np.fromfile(output, dtype=np.float64).reshape(-1, len(RECORDED) + 1)
    words = proc.stdout.split()
    measured = dict(zip(words[::2], words[1::2]))
    return rows, {"wall_s": float(measured["wall_s"]), "steps": int(measured["steps"]),
                  "maxrss_kb": int(measured["maxrss_kb"]), "peak_rss_kb": int(measured["peak_rss_kb"])}


def peak_rss_kb() -> int:
    """VmHWM: the peak resident set of this process's own address space (ru_maxrss on Linux also carries
    the peak of the process that exec'd it, which matters for the small C program)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return -1


def run(engine: str, stop_time: float, slaves: int, threads: int | None = None) -> tuple[np.ndarray, dict]:
    if engine.startswith("orchestrator-"):
        algorithm = "jacobi" if engine.endswith("-jacobi") else "gauss-seidel"
        return run_orchestrator(stop_time, algorithm, "-native" in engine, slaves, threads)
    if slaves != 1:
        raise BenchmarkError(f"{engine} runs the 3-FMU system only (--slaves 1)")
    return {"ecospy": run_ecospy, "libcosimpy": run_libcosimpy, "c-loop": run_c_loop}[engine](stop_time)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="run the flex1 benchmark in one engine")
    parser.add_argument("engine", choices=ENGINES)
    parser.add_argument("output", type=Path, help="recorded rows (.npy)")
    parser.add_argument("--stop-time", type=float, default=300.0)
    parser.add_argument("--slaves", type=int, default=1)
    parser.add_argument("--threads", type=int, default=None, help="orchestrator: threads of the native loop "
                        "(default: its own default, the cores available)")
    parser.add_argument("--spin-ns", type=int, default=None, help="orchestrator: spin time of the pool's waits")
    parser.add_argument("--always-threads", action="store_true",
                        help="orchestrator: every point on the threads (not only where they are faster)")
    args = parser.parse_args(argv)
    import orchestrator.native
    if args.spin_ns is not None:
        orchestrator.native.SPIN_NS = args.spin_ns
    if args.always_threads:
        orchestrator.native.ADAPTIVE = False
    try:
        rows, measured = run(args.engine, args.stop_time, args.slaves, args.threads)
    except BenchmarkError as e:
        print(f"engines: error: {args.engine}: {e}", file=sys.stderr)
        return 1
    np.save(args.output, rows)
    measured.setdefault("maxrss_kb", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
    measured.setdefault("peak_rss_kb", peak_rss_kb())
    print(json.dumps({"engine": args.engine, "slaves": args.slaves, **measured}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
