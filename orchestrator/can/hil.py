"""`orchestrator hil SCENARIO`: the scenario's instances as separate processes talking over the bus.

Nodes: the instances linked by direct connections (after the [can] routes replaced theirs)
stay together; each connected group is one node process (flex1: node 1 = master, node 2 =
slave + controller). Each node runs the orchestrator's own pipeline on its sub-system
(run_scenario), paced by the wall clock (realtime.Pacer), and records its own results in
OUTPUT/nodes/node<k>/. The parent waits for them (always reaping them), merges the results
by step index into OUTPUT/results.csv, writes summary.json (metrics of the merged run, the
routes' counters, and under "hil" each node's timing and each route's frame latency), and
the usual plots. A node that hears no peer within --peer-timeout fails with that message.

Hot path: on udp_multicast in real time each node runs its points entirely in C (orchestrator/native/
can_node.c inside the native stepping loop: FMU steps, route encode with the layout precompiled from the
cantools DBC, the seeded faults, send/receive on python-can's own socket in python-can's wire format, the
receiver's checks, absolute-deadline sleeps, timing and Tx/Rx log buffers); Python opens the bus, shakes
hands, and writes logs and results after the run. Other buses, authentication, fleet broadcasts or
ROBOSYNC_HIL_HOT_PATH=python keep the Python path; timing.json / summary.json `hot_path` says which ran.

`--lockstep`: the same node processes, not paced: each communication point is advanced only
when every frame of that point has arrived, known by a step marker each node puts on the bus
after its sends (bus.BarrierTransport, `can.barrier_id`); a marker missing for
`can.barrier_timeout` s fails the run with that message. The results are then bit-identical to
`orchestrator run` of the same scenario (in one process, in lockstep), so the distributed setup
can serve as a regression test.

Run a node by hand: python -m orchestrator.can.hil OUTPUT/nodes/node<k>/spec.json
"""
from __future__ import annotations

import copy
import functools
import math
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from orchestrator.channels import register_section_hook
from orchestrator.errors import CheckpointError, OrchestratorError
from orchestrator.execution import prepare, run_scenario
from orchestrator.recorder import SUMMARY_NAME, write_json_atomically
from orchestrator.scenario import apply_overrides, load_scenario

from .errors import HilError
from .integration import FaultFlagChannel, NodeLayout, RouteChannel, resolve_section, section_hook
from .merge import last_point, merge_nodes, write_timing_plot

TIMING_NAME = "timing.json"
SERIES_NAME = "timing.npz"       # per point: periods, work; per delivered frame: ages (for the histograms)
TIMING_PLOT = "hil_timing.png"
NODE_LOG = "node.log"


# ---------------------------------------------------------------- layout

def plan_nodes(system) -> dict[int, tuple[str, ...]]:
    """Groups of instances linked directly (connections, non-CAN channels); node ids from 1."""
    group = {name: name for name in system.instances}

    def find(name: str) -> str:
        while group[name] != name:
            group[name] = group[group[name]]
            name = group[name]
        return name

    pairs = [(c.source, c.destination) for c in system.connections]
    pairs += [(s, d) for ch in system.channels if not isinstance(ch, (RouteChannel, FaultFlagChannel))
              for s in ch.sources for d in ch.destinations]
    for source, destination in pairs:
        group[find(source.split(".", 1)[0])] = find(destination.split(".", 1)[0])
    nodes: dict[str, list[str]] = {}
    for name in system.instances:
        nodes.setdefault(find(name), []).append(name)
    return {k + 1: tuple(members) for k, members in enumerate(nodes.values())}


def _layout_problems(config_table: dict, nodes: dict[int, tuple[str, ...]]) -> list[str]:
    where = {name: k for k, members in nodes.items() for name in members}
    problems = []
    if len(nodes) < 2:
        problems.append("every instance is linked to the others by direct connections: nothing travels "
                        "only over the bus, so there is nothing to split into processes")
    for i, route in enumerate(config_table["route"]):
        ends = [r.split(".", 1)[0] for r in route["sources"]], \
            [r.split(".", 1)[0] for r in route["destinations"] + ([route["fault_flag"]] if route.get("fault_flag") else [])]
        for label, instances in zip(("sources", "destinations and fault_flag"), ends):
            if len({where[name] for name in instances}) > 1:
                problems.append(f"can.route[{i}]: its {label} live in different processes")
    return problems


HIL_CHECKPOINTS = ("orchestrator hil nodes are not checkpointed: a real-time node's results depend on the wall "
                   "clock (a resumed run cannot repeat them), and a --lockstep node would need every node to save "
                   "its FMUs, routes and the frames on the bus between the processes at one barrier point, and "
                   "the parent to restart and merge them (not implemented); run it with `orchestrator run` to "
                   "checkpoint it in one process")


def prepare_hil(scenario, overrides: list[str], lockstep: bool = False, barrier_timeout: float | None = None):
    """Check the scenario for hil; returns (system, recorded, settings, nodes, resolved [can] table)."""
    if "can" not in scenario.extra_sections:
        raise HilError(f"{scenario.file}: orchestrator hil needs a [can] section (the processes talk only over the bus)")
    scenario = apply_overrides(scenario, overrides)     # a copy, read below with the overrides
    if getattr(scenario, "checkpoint_every", None) or getattr(scenario, "checkpoint_wall_every", None):
        raise CheckpointError(f"{scenario.file}: checkpoint", HIL_CHECKPOINTS)
    system, recorded, settings = prepare(scenario, [])
    table = scenario.extra_sections["can"]
    if not lockstep and table.get("mode", "lockstep") != "realtime":
        raise HilError(f"{scenario.file}: can.mode: orchestrator hil paces the processes by the wall clock; "
                       f"set mode = \"realtime\" (got {table.get('mode', 'lockstep')!r}), or run it with --lockstep")
    if table.get("interface", "virtual") == "virtual":
        raise HilError(f"{scenario.file}: can.interface: 'virtual' works inside one process only; "
                       f"use a bus between processes (udp_multicast, socketcan, ...)")
    resolved, problems = resolve_section(table, system, str(scenario.file))
    nodes = plan_nodes(system)
    reasons = [str(p) for p in problems] + _layout_problems(resolved, nodes)
    if reasons:
        raise HilError(f"{scenario.file}: cannot run as separate processes: " + "; ".join(reasons))
    if barrier_timeout is not None and not (math.isfinite(barrier_timeout) and barrier_timeout > 0):
        raise HilError(f"--barrier-timeout: must be a positive number of seconds (got {barrier_timeout!r})")
    if lockstep:                     # simulation time, a step barrier carried on the bus
        resolved["mode"], resolved["barrier"] = "lockstep", True
        if barrier_timeout is not None:
            resolved["barrier_timeout"] = barrier_timeout
    return system, recorded, settings, nodes, resolved


# ---------------------------------------------------------------- one node process

def node_scenario(scenario, hosted: tuple[str, ...], output: Path):
    """The part of `scenario` hosted by one node (its instances, their links, its recording)."""
    sub = copy.deepcopy(scenario)
    inside = set(hosted)

    def here(reference: str) -> bool:
        return reference.split(".", 1)[0] in inside

    sub.instances = {name: spec for name, spec in sub.instances.items() if name in inside}
    sub.connections = [c for c in sub.connections if here(c.source) and here(c.destination)]
    sub.channels = [c for c in sub.channels if all(map(here, c.sources + c.destinations))]
    if sub.record is not None:
        sub.record = [r for r in sub.record if here(r)]
    sub.metrics_explicit = False
    sub.write_csv, sub.write_plots = True, False
    sub.output_dir = output
    return sub


def run_node(spec: dict) -> int:
    """Body of a node process; returns its exit status."""
    scenario = load_scenario(spec["scenario"])
    scenario.stop_time, scenario.step = spec["stop_time"], spec["step"]
    scenario = apply_overrides(scenario, spec["overrides"])
    nodes = {int(k): tuple(v) for k, v in spec["nodes"].items()}
    node, output = int(spec["node"]), Path(spec["output"])
    layout = NodeLayout(nodes, node, spec["can"], spec["peer_timeout"])
    register_section_hook("can", functools.partial(section_hook, layout=layout))
    result, _, _ = run_scenario(node_scenario(scenario, nodes[node], output), output, [], plots=False)
    timing = {"node": node, "instances": list(nodes[node]), "completed": result.completed,
              "error": None if result.error is None else str(result.error)}
    if layout.session is not None and layout.session.pacer is not None:
        timing.update(layout.session.pacer.statistics())
        timing["hot_path"] = layout.session.hot_path()
        series = layout.session.pacer.series()
        for name, ages in layout.session.frame_ages().items():
            series[f"age:{name}"] = np.asarray(ages, dtype=float)
        np.savez(output / SERIES_NAME, **series)
    write_json_atomically(output / TIMING_NAME, timing)
    if not result.completed:
        print(f"node {node}: error: {result.error}", file=sys.stderr)
        return getattr(result.error, "exit_code", 1) or 1
    return 0


def _node_main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m orchestrator.can.hil SPEC.json", file=sys.stderr)
        return 2
    try:
        return run_node(json.loads(Path(argv[0]).read_text(encoding="utf-8")))
    except OrchestratorError as e:
        print(f"orchestrator hil node: error: {e}", file=sys.stderr)
        return e.exit_code or 1
    except KeyboardInterrupt:
        return 130


# ---------------------------------------------------------------- the parent

def _spawn(specs: list[dict]) -> list[tuple[dict, subprocess.Popen]]:
    children = []
    for spec in specs:
        directory = Path(spec["output"])
        directory.mkdir(parents=True, exist_ok=True)
        spec_path = directory / "spec.json"
        spec_path.write_text(json.dumps(spec, indent=2), encoding="utf-8")
        log = open(directory / NODE_LOG, "w", encoding="utf-8")
        try:
            process = subprocess.Popen([sys.executable, "-m", "orchestrator.can.hil", str(spec_path)],
                                       stdout=log, stderr=subprocess.STDOUT)
        finally:
            log.close()
        children.append((spec, process))
    return children


def _wait_all(children, budget: float, grace: float = 5.0) -> None:
    """Wait for every node; once one has died (killed, crashed), the others get `grace` s (the barrier or
    receive timeout and a margin) to stop on their own, then a SIGINT (they end as failed runs, keeping their
    results), then they are killed at the budget's end."""
    deadline = time.monotonic() + budget
    interrupt_at = None
    try:
        while any(p.poll() is None for _, p in children):
            now = time.monotonic()
            if now > deadline:
                raise HilError(f"the node processes did not finish within {budget:.0f} s; stopped them")
            if interrupt_at is None and any(p.returncode is not None and p.returncode < 0 for _, p in children):
                interrupt_at = now + grace
            elif interrupt_at is not None and now > interrupt_at:
                for _, process in children:
                    if process.poll() is None:
                        process.send_signal(signal.SIGINT)
                interrupt_at = math.inf
            time.sleep(0.05)
    finally:
        for _, process in children:          # always reap, also on Ctrl-C or an error
            if process.poll() is None:
                process.kill()
            process.wait()


def _node_failure(spec: dict, process: subprocess.Popen) -> str:
    log = Path(spec["output"]) / NODE_LOG
    lines = [line for line in log.read_text(encoding="utf-8", errors="replace").splitlines() if line.strip()] \
        if log.is_file() else []
    last = lines[-1] if lines else "no output"
    name = f"node {spec['node']} ({', '.join(spec['nodes'][str(spec['node'])])})"
    if process.returncode < 0:
        reached = last_point(Path(spec["output"]))
        point = f"its last recorded point t={reached:.9g} s" if reached is not None else "before recording a point"
        return f"{name} died ({_signal_name(-process.returncode)}), {point}"
    return f"{name} exited with {process.returncode}: {last}"


def _signal_name(number: int) -> str:
    try:
        return f"killed by {signal.Signals(number).name}"
    except ValueError:
        return f"killed by signal {number}"


def dead_nodes(children) -> list[dict]:
    """The nodes whose process died (a signal), with the last point each recorded."""
    return [{"node": spec["node"], "instances": spec["nodes"][str(spec["node"])],
             "signal": _signal_name(-process.returncode).removeprefix("killed by "),
             "last_time": last_point(Path(spec["output"]))}
            for spec, process in children if process.returncode is not None and process.returncode < 0]


def run_hil(scenario, output_dir: Path | None = None, overrides: list[str] = (), peer_timeout: float = 10.0,
            plots: bool | None = None, lockstep: bool = False, barrier_timeout: float | None = None) -> dict:
    """Run the scenario as node processes, merge, write results; returns the summary."""
    scenario = apply_overrides(scenario, list(overrides))     # a copy: the scenario given is not changed
    system, recorded, settings, nodes, table = prepare_hil(scenario, [], lockstep, barrier_timeout)
    directory = Path(output_dir) if output_dir is not None else scenario.results_dir
    directory.mkdir(parents=True, exist_ok=True)
    (directory / SUMMARY_NAME).unlink(missing_ok=True)
    specs = [{"scenario": str(Path(scenario.file).resolve()), "stop_time": settings.stop_time,
              "step": settings.step, "overrides": list(overrides), "node": k,
              "nodes": {str(j): list(v) for j, v in nodes.items()}, "can": table, "peer_timeout": peer_timeout,
              "output": str((directory / "nodes" / f"node{k}").resolve())} for k in nodes]
    started = time.monotonic()
    children = _spawn(specs)
    duration = settings.stop_time - settings.start_time
    steps = duration / settings.step
    grace = (table.get("barrier_timeout", 5.0) if lockstep else
             max([r.get("timeout") or 0.0 for r in table.get("route", [])] + [0.0])) + 2.0
    _wait_all(children, 2 * peer_timeout + 60 + (2e-3 * steps + table.get("barrier_timeout", 5.0) if lockstep
                                                 else 3 * duration), grace)
    wall = time.monotonic() - started
    failures = [_node_failure(spec, p) for spec, p in children if p.returncode != 0]
    try:
        summary = merge_nodes(scenario, system, recorded, settings, specs, directory, wall, failures, plots)
    except HilError:
        if not failures:
            raise
        summary = {}                         # a node died before recording: its failure says why
    if summary:
        summary["hil"]["mode"] = "lockstep" if lockstep else "realtime"
        dead = dead_nodes(children)
        if dead:
            summary["hil"]["dead_nodes"] = dead
        if not lockstep:
            plot = write_timing_plot([Path(spec["output"]) for spec in specs], directory / TIMING_PLOT,
                                     settings.step)
            if plot is not None:
                summary["hil"]["timing_plot"] = plot.name
        write_json_atomically(directory / SUMMARY_NAME, summary)
    if failures:
        raise HilError("; ".join(failures) + f" (node results and logs in {directory / 'nodes'})")
    return summary


if __name__ == "__main__":
    sys.exit(_node_main(sys.argv[1:]))
