"""The `[lsbus.<network>]` scenario section: FMI-LS-BUS CAN networks between FMI 3 FMUs.

    [lsbus.<network>]            # one CAN network (FMI-LS-BUS 1.0) between network terminals
    terminals = <required>       # list of "instance.Terminal" (terminalsAndIcons.xml), the nodes of the network
    bus = "integrated"           # "integrated" (the orchestrator's bus), "direct" (two terminals wired to each
                                 # other) or the name of an instance that is a bus simulation FMU
    bus_terminals = []           # with a bus FMU: its terminal for each entry of terminals, same order
    baud_rate = 500000           # integrated bus: bit/s of the arbitration phase; 0 = ideal (no transmission time)
    data_baud_rate = 2000000     # integrated bus: bit/s of the CAN FD data phase (bit-rate switch)
    error_probability = 0.0      # integrated bus: probability of a bus error per transmission attempt
    seed = 1                     # integrated bus: seed of the error draws
    log = ""                     # python-can log of every frame on the bus (.asc, .blf, .log), relative to the output dir

Checked by `validate`: each terminal (instance, FMI 3, terminal kind, the four members, matching rule, MIME
type, the clocks' kinds), unknown names (with a suggestion), a terminal or bus terminal used twice, clocks of an
FMU no network terminal holds. Every problem names the file, the key and the reason.
"""
from __future__ import annotations

import dataclasses
import difflib

from orchestrator.system import Problem

from .terminals import FmuTerminals, Terminal, check_terminal, read_terminals

NETWORK_DEFAULTS = {"bus": "integrated", "bus_terminals": [], "baud_rate": 500000, "data_baud_rate": 2000000,
                    "error_probability": 0.0, "seed": 1, "log": ""}
NETWORK_REQUIRED = ("terminals",)
_TYPES = {"terminals": list, "bus": str, "bus_terminals": list, "baud_rate": int, "data_baud_rate": int,
          "error_probability": (int, float), "seed": int, "log": str}


@dataclasses.dataclass(frozen=True)
class TerminalRef:
    instance: str
    terminal: str
    vrs: dict                      # member -> value reference
    countdown: bool                # Tx_Clock is a countdown input clock
    where: str


@dataclasses.dataclass
class NetworkSpec:
    name: str
    terminals: list[TerminalRef]
    bus: str
    bus_terminals: list[TerminalRef]
    baud_rate: int
    data_baud_rate: int
    error_probability: float
    seed: int
    log: str

    @property
    def members(self) -> tuple[str, ...]:
        names = [t.instance for t in self.terminals + self.bus_terminals]
        return tuple(dict.fromkeys(names))


def _suggest(name: str, names) -> str:
    close = difflib.get_close_matches(name, list(names), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _terminal(system, reference, where: str, problems: list, used: dict) -> TerminalRef | None:
    if not isinstance(reference, str) or "." not in reference:
        problems.append(Problem(where, f"{reference!r} is not \"instance.Terminal\""))
        return None
    instance, _, name = reference.partition(".")
    inst = system.instances.get(instance)
    if inst is None:
        problems.append(Problem(where, f"unknown instance '{instance}'" + _suggest(instance, system.instances)))
        return None
    if inst.description.fmi_version != 3:
        problems.append(Problem(where, f"instance '{instance}' is FMI {inst.description.fmi_version}: "
                                       f"LS-BUS terminals need FMI 3"))
        return None
    fmu: FmuTerminals = read_terminals(inst.description.path)
    terminal: Terminal | None = fmu.terminals.get(name)
    if terminal is None:
        known = sorted(fmu.terminals)
        problems.append(Problem(where, f"'{instance}' has no network terminal '{name}'" +
                                (_suggest(name, known) or f" (its network terminals: {known})")))
        return None
    reasons = check_terminal(fmu, terminal)
    if reasons:
        problems += [Problem(where, f"terminal '{reference}': {r}") for r in reasons]
        return None
    if reference in used:
        problems.append(Problem(where, f"terminal '{reference}' is used twice (also {used[reference]})"))
        return None
    used[reference] = where
    vrs = {m: fmu.variables[v].vr for m, v in terminal.members.items()}
    countdown = fmu.variables[terminal.members["Tx_Clock"]].interval == "countdown"
    return TerminalRef(instance, name, vrs, countdown, where)


def parse_section(table, system, file: str) -> tuple[list[NetworkSpec], list[Problem]]:
    """The networks of an `[lsbus]` table and every problem found."""
    problems: list[Problem] = []
    networks: list[NetworkSpec] = []
    used: dict[str, str] = {}
    if not isinstance(table, dict) or not table:
        return [], [Problem(f"{file}: lsbus", "expected one table per network: [lsbus.<network>]")]
    for name, net in table.items():
        where = f"{file}: lsbus.{name}"
        if not isinstance(net, dict):
            problems.append(Problem(where, "expected a table [lsbus.<network>]"))
            continue
        keys = {**NETWORK_DEFAULTS, **net}
        for key in net:
            if key not in _TYPES:
                problems.append(Problem(f"{where}.{key}", "unknown key" + _suggest(key, _TYPES)))
        for key in NETWORK_REQUIRED:
            if key not in net:
                problems.append(Problem(f"{where}.{key}", "required"))
        bad = [k for k in _TYPES if k in keys and (not isinstance(keys[k], _TYPES[k]) or isinstance(keys[k], bool))]
        for key in bad:
            problems.append(Problem(f"{where}.{key}", f"{keys[key]!r} is not of type "
                                                      f"{getattr(_TYPES[key], '__name__', 'number')}"))
        if bad or "terminals" not in net:
            continue
        for key in ("baud_rate", "data_baud_rate"):
            if keys[key] < 0:
                problems.append(Problem(f"{where}.{key}", f"{keys[key]} bit/s: must be >= 0"))
        if not 0.0 <= keys["error_probability"] < 1.0:
            problems.append(Problem(f"{where}.error_probability", f"{keys['error_probability']} is not in [0, 1)"))
        terminals = [_terminal(system, r, f"{where}.terminals[{i}]", problems, used)
                     for i, r in enumerate(keys["terminals"])]
        bus, bus_terminals = keys["bus"], []
        if bus == "direct":
            if len(keys["terminals"]) != 2:
                problems.append(Problem(f"{where}.terminals", f"bus = \"direct\" wires two terminals, "
                                                              f"got {len(keys['terminals'])}"))
        elif bus == "integrated":
            if not keys["terminals"] or len(keys["terminals"]) > 16:
                problems.append(Problem(f"{where}.terminals", "the integrated bus has 1 to 16 nodes"))
        elif bus not in system.instances:
            problems.append(Problem(f"{where}.bus", f"'{bus}' is neither \"integrated\", \"direct\" nor an instance"
                                    + _suggest(bus, [*system.instances, "integrated", "direct"])))
        else:
            bus_description = system.instances[bus].description
            if bus_description.fmi_version != 3 or not read_terminals(bus_description.path).bus_simulation:
                problems.append(Problem(f"{where}.bus", f"instance '{bus}' is not a bus simulation FMU "
                                                        f"(isBusSimulationFMU in its fmi-ls-manifest.xml)"))
            elif len(keys["bus_terminals"]) != len(keys["terminals"]):
                problems.append(Problem(f"{where}.bus_terminals", f"{len(keys['bus_terminals'])} bus terminals for "
                                                                  f"{len(keys['terminals'])} terminals"))
            else:
                bus_terminals = [_terminal(system, f"{bus}.{r}" if isinstance(r, str) and "." not in r else r,
                                           f"{where}.bus_terminals[{i}]", problems, used)
                                 for i, r in enumerate(keys["bus_terminals"])]
        if keys["bus_terminals"] and bus in ("integrated", "direct"):
            problems.append(Problem(f"{where}.bus_terminals", f"only with a bus simulation FMU (bus = \"{bus}\")"))
        if keys["log"] and not keys["log"].lower().endswith((".asc", ".blf", ".log")):
            problems.append(Problem(f"{where}.log", f"'{keys['log']}': a python-can log is .asc, .blf or .log"))
        if any(t is None for t in terminals + bus_terminals):
            continue
        networks.append(NetworkSpec(name, terminals, bus, bus_terminals, keys["baud_rate"], keys["data_baud_rate"],
                                    float(keys["error_probability"]), keys["seed"], keys["log"]))
    problems += _unconnected_clocks(system, networks, file)
    for network in networks:
        clipped = (network.bus == "integrated" and network.baud_rate > 0) or \
            any(t.countdown for t in network.terminals + network.bus_terminals)
        for member in network.members:
            fmu = read_terminals(system.instances[member].description.path)
            if not fmu.event_mode:
                problems.append(Problem(f"{file}: lsbus.{network.name}", f"instance '{member}' has no event mode "
                                                                         f"(CoSimulation hasEventMode)"))
            if clipped and not fmu.variable_steps:
                problems.append(Problem(f"{file}: lsbus.{network.name}",
                                        f"instance '{member}' is stepped between clock ticks but does not declare "
                                        f"canHandleVariableCommunicationStepSize"))
    for network in networks:
        for member in network.members:
            if system.instances[member].step_multiple != 1:
                problems.append(Problem(f"{file}: instances.{member}.step_multiple",
                                        f"instance '{member}' of LS-BUS network '{network.name}' is stepped by "
                                        f"the network: step_multiple must be 1"))
    return networks, problems


def _unconnected_clocks(system, networks: list[NetworkSpec], file: str) -> list[Problem]:
    """Clocks of FMI 3 instances that no network terminal holds (the importer would never tick them)."""
    held = {(t.instance, vr) for n in networks for t in n.terminals + n.bus_terminals
            for m, vr in t.vrs.items() if m.endswith("Clock")}
    buses = {n.bus for n in networks}
    problems = []
    for name, inst in system.instances.items():
        if inst.description.fmi_version != 3 or name in buses:   # a bus FMU's unused node terminals stay idle
            continue
        clocks = [v for v in inst.description.variables.values() if v.kind == "clock"]
        for clock in clocks:
            if (name, clock.vr) not in held:
                problems.append(Problem(f"{file}: lsbus", f"clock '{name}.{clock.name}' is not connected: no "
                                                          f"[lsbus] network holds its terminal"))
    return problems
