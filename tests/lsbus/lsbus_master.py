"""A small FMI-LS-BUS test master on fmpy's low-level FMI 3 API (Event Mode, clocks, binaries): enough to run our
LS-BUS FMUs directly (Tx_Data -> Rx_Data) or through a bus simulation FMU with countdown Tx clocks. The
orchestrator's importer is another module (lsbus-master); this one only serves the FMU tests.

Sequence (the issue's): instantiate with eventModeUsed; after initialization every FMU is in Event Mode; in each
event set due countdown clocks, pass each active Tx_Data to the receiving Rx_Data and tick its Rx_Clock (repeated
until no clock is active: an answer may follow in the same instant), read the countdown intervals, then
updateDiscreteStates and enterStepMode; step to the next communication point or clock tick."""
from __future__ import annotations

import dataclasses
import math
import pathlib
import shutil
import tempfile
from ctypes import c_double, c_int, c_uint32

from fmpy import read_model_description
from fmpy.fmi3 import FMU3Slave


@dataclasses.dataclass
class Node:
    name: str
    fmu: FMU3Slave
    vrs: dict          # variable name -> value reference
    countdown: set     # names of countdown (input) Tx clocks
    log: list

    def vr(self, name: str) -> int:
        return self.vrs[name]


class Master:
    def __init__(self, archives: dict[str, pathlib.Path], links: list[tuple[str, str, str, str]],
                 parameters: dict[str, dict] | None = None, structural: dict[str, dict] | None = None,
                 start: float = 0.0):
        """archives: instance -> .fmu; links: (instance, terminal, instance, terminal) both ways (Tx -> Rx)."""
        self.tmp = tempfile.mkdtemp(prefix="lsbus_master_")
        self.nodes: dict[str, Node] = {}
        self.links = links
        self.time = start
        self.tap = None      # tap(src, dst, data) -> data: a test may alter what travels
        for name, path in archives.items():
            md = read_model_description(str(path))
            unzip = pathlib.Path(self.tmp) / name
            shutil.unpack_archive(str(path), str(unzip), "zip")
            log: list = []

            def logger(env, status, category, message, log=log):
                log.append((status, message.decode() if message else ""))
            fmu = FMU3Slave(guid=md.guid, unzipDirectory=str(unzip),
                            modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
            fmu.instantiate(eventModeUsed=True, logMessage=logger)
            vrs = {v.name: v.valueReference for v in md.modelVariables}
            countdown = {v.name for v in md.modelVariables if v.type == "Clock" and v.intervalVariability == "countdown"}
            self.nodes[name] = Node(name, fmu, vrs, countdown, log)
        for name, values in (structural or {}).items():
            node = self.nodes[name]
            node.fmu.enterConfigurationMode()
            for key, value in values.items():
                node.fmu.setInt32([node.vr(key)], [value])
            node.fmu.exitConfigurationMode()
        for node in self.nodes.values():
            for key, value in (parameters or {}).get(node.name, {}).items():
                self.set(node.name, key, value)
            node.fmu.enterInitializationMode(startTime=start)
            node.fmu.exitInitializationMode()
        self.next_tick: dict[tuple[str, str], float] = {}
        self.events = 0
        self.handle_event(due=set())

    def set(self, instance: str, name: str, value):
        node = self.nodes[instance]
        values = value if isinstance(value, (list, tuple)) else [value]
        if isinstance(values[0], bool):
            node.fmu.setBoolean([node.vr(name)], values)
        elif isinstance(values[0], int):
            node.fmu.setInt32([node.vr(name)], values)
        else:
            node.fmu.setFloat64([node.vr(name)], values)

    def get_int(self, instance: str, name: str, n: int = 1) -> list[int]:
        return list(self.nodes[instance].fmu.getInt32([self.nodes[instance].vr(name)], n))

    def get_real(self, instance: str, name: str, n: int = 1) -> list[float]:
        return list(self.nodes[instance].fmu.getFloat64([self.nodes[instance].vr(name)], n))

    def get_bool(self, instance: str, name: str) -> bool:
        return bool(self.nodes[instance].fmu.getBoolean([self.nodes[instance].vr(name)])[0])

    def _route(self, due: set) -> bool:
        """One pass: tick due countdown clocks, move every active Tx_Data to its receiver. True if anything moved."""
        moved = False
        for (src, sterm, dst, dterm) in self.links:
            s, d = self.nodes[src], self.nodes[dst]
            clock = f"{sterm}.Tx_Clock"
            if clock in s.countdown:
                if (src, clock) not in due:
                    continue
                s.fmu.setClock([s.vr(clock)], [True])
                due.discard((src, clock))
                active = True
            else:
                active = s.fmu.getClock([s.vr(clock)])[0]
            if not active:
                continue
            data = s.fmu.getBinary([s.vr(f"{sterm}.Tx_Data")])[0]
            if self.tap is not None:
                data = self.tap(src, dst, data)
            d.fmu.setBinary([d.vr(f"{dterm}.Rx_Data")], [data])
            d.fmu.setClock([d.vr(f"{dterm}.Rx_Clock")], [True])
            moved = True
        return moved

    def handle_event(self, due: set) -> None:
        """The FMUs are in Event Mode at self.time."""
        self.events += 1
        for _ in range(50):
            if not self._route(due):
                break
        for node in self.nodes.values():   # countdown clocks: when they tick next
            for clock in node.countdown:
                intervals, qualifiers = (c_double * 1)(), (c_int * 1)()
                node.fmu.getIntervalDecimal((c_uint32 * 1)(node.vr(clock)), intervals, qualifiers)
                if qualifiers[0] == 2:          # fmi3IntervalChanged
                    self.next_tick[(node.name, clock)] = self.time + intervals[0]
        for node in self.nodes.values():
            node.fmu.updateDiscreteStates()
        for node in self.nodes.values():
            node.fmu.enterStepMode()

    def run_until(self, t_end: float, h: float, before_step=None) -> None:
        """Communication points every h; steps clipped to countdown ticks."""
        grid = self.time
        while self.time < t_end - 1e-12:
            target = min(grid + h, t_end)
            ticks = [t for t in self.next_tick.values() if t >= self.time - 1e-15]
            t_next = min([target] + ticks)
            if before_step is not None and math.isclose(self.time, grid, abs_tol=1e-12):
                before_step(self)
            if t_next > self.time:
                need = False
                for node in self.nodes.values():
                    event, *_ = node.fmu.doStep(self.time, t_next - self.time)
                    need |= bool(event)
                self.time = t_next
            else:
                need = False
            due = {key for key, t in self.next_tick.items() if t <= self.time + 1e-15}
            for key in due:
                del self.next_tick[key]
            if need or due:
                for node in self.nodes.values():
                    node.fmu.enterEventMode()
                self.handle_event(due)
            if math.isclose(self.time, target, abs_tol=1e-12):
                grid = target

    def close(self) -> None:
        for node in self.nodes.values():
            try:
                node.fmu.terminate()
            finally:
                node.fmu.freeInstance()
        shutil.rmtree(self.tmp, ignore_errors=True)
