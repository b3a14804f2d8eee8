"""The FMI-LS-BUS network terminals of an FMU: terminalsAndIcons/terminalsAndIcons.xml, the clock and MIME
attributes of its modelDescription.xml, the layered standard's manifest (isBusSimulationFMU).

A CAN network terminal (FMI-LS-BUS 1.0): terminalKind `org.fmi-ls-bus.network-terminal`, matchingRule
`org.fmi-ls-bus.transceiver`, exactly the members Tx_Data, Tx_Clock, Rx_Data, Rx_Clock; Tx_Data/Rx_Data are
Binary with the CAN MIME type, Rx_Clock a triggered input clock, Tx_Clock a triggered output clock or a
countdown input clock. `check_terminal` lists what is wrong (empty: a terminal the importer can run).
"""
from __future__ import annotations

import dataclasses
import functools
import zipfile
import xml.etree.ElementTree as ET
from pathlib import Path

KIND = "org.fmi-ls-bus.network-terminal"
RULE = "org.fmi-ls-bus.transceiver"
MIME = "application/org.fmi-standard.fmi-ls-bus.can"
MEMBERS = ("Tx_Data", "Tx_Clock", "Rx_Data", "Rx_Clock")
TERMINALS_XML = "terminalsAndIcons/terminalsAndIcons.xml"
MANIFEST_XML = "extra/org.fmi-standard.fmi-ls-bus/fmi-ls-manifest.xml"


@dataclasses.dataclass(frozen=True)
class XmlVariable:
    name: str
    type: str                      # FMI 3 element name: Binary, Clock, Float64 ...
    vr: int
    causality: str
    interval: str = ""             # Clock: intervalVariability
    mime: str = ""                 # Binary: mimeType
    clocks: tuple[int, ...] = ()


@dataclasses.dataclass(frozen=True)
class Terminal:
    name: str
    kind: str
    rule: str
    members: dict                  # memberName -> variableName


@dataclasses.dataclass(frozen=True)
class FmuTerminals:
    terminals: dict                # name -> Terminal
    variables: dict                # name -> XmlVariable
    bus_simulation: bool           # manifest isBusSimulationFMU
    variable_steps: bool           # canHandleVariableCommunicationStepSize
    event_mode: bool               # hasEventMode

    @property
    def clocks(self) -> list[XmlVariable]:
        return [v for v in self.variables.values() if v.type == "Clock"]


def _local(tag: str) -> str:
    return tag.rpartition("}")[2]


@functools.lru_cache(maxsize=64)
def _read(path: str, mtime: float) -> FmuTerminals:
    with zipfile.ZipFile(path) as archive:
        names = set(archive.namelist())
        description = ET.fromstring(archive.read("modelDescription.xml"))
        terminals_root = ET.fromstring(archive.read(TERMINALS_XML)) if TERMINALS_XML in names else None
        manifest = ET.fromstring(archive.read(MANIFEST_XML)) if MANIFEST_XML in names else None
    variables = {}
    for element in description.iter():
        if _local(element.tag) in ("ModelVariables",):
            for v in element:
                clocks = tuple(int(c) for c in (v.get("clocks") or "").split())
                variables[v.get("name")] = XmlVariable(v.get("name"), _local(v.tag), int(v.get("valueReference")),
                                                       v.get("causality", "local"), v.get("intervalVariability", ""),
                                                       v.get("mimeType", ""), clocks)
    cosim = next((e for e in description if _local(e.tag) == "CoSimulation"), None)
    terminals = {}
    if terminals_root is not None:
        for element in terminals_root.iter():
            if _local(element.tag) != "Terminal" or element.get("terminalKind") != KIND:
                continue
            members = {m.get("memberName"): m.get("variableName") for m in element
                       if _local(m.tag) == "TerminalMemberVariable"}
            terminals[element.get("name")] = Terminal(element.get("name"), element.get("terminalKind", ""),
                                                      element.get("matchingRule", ""), members)
    bus = False
    if manifest is not None:
        bus = any(_local(k) == "isBusSimulationFMU" and v == "true" for k, v in manifest.attrib.items())
    flag = (lambda name: cosim is not None and cosim.get(name) == "true")
    return FmuTerminals(terminals, variables, bus, flag("canHandleVariableCommunicationStepSize"),
                        flag("hasEventMode"))


def read_terminals(path: str | Path) -> FmuTerminals:
    path = Path(path)
    return _read(str(path), path.stat().st_mtime)


def all_terminal_names(fmu: FmuTerminals) -> list[str]:
    return sorted(fmu.terminals)


def check_terminal(fmu: FmuTerminals, terminal: Terminal) -> list[str]:
    """Why `terminal` is not an FMI-LS-BUS CAN network terminal this importer runs (empty: it is)."""
    problems = []
    if terminal.rule != RULE:
        problems.append(f"matchingRule '{terminal.rule}', expected '{RULE}'")
    if sorted(terminal.members) != sorted(MEMBERS):
        problems.append(f"members {sorted(terminal.members)}, expected exactly {list(MEMBERS)}")
        return problems
    var = {m: fmu.variables.get(n) for m, n in terminal.members.items()}
    for member, v in var.items():
        if v is None:
            problems.append(f"member {member}: variable '{terminal.members[member]}' is not in modelDescription.xml")
    if problems:
        return problems
    for member, causality in (("Tx_Data", "output"), ("Rx_Data", "input")):
        v = var[member]
        if v.type != "Binary" or v.causality != causality:
            problems.append(f"{member} '{v.name}' is {v.causality} {v.type}, expected {causality} Binary")
        elif v.mime.split(";")[0].strip() != MIME:
            problems.append(f"{member} '{v.name}' has MIME type '{v.mime}', expected '{MIME}; version=\"1.0.0\"'")
    rx, tx = var["Rx_Clock"], var["Tx_Clock"]
    if rx.type != "Clock" or rx.causality != "input" or rx.interval != "triggered":
        problems.append(f"Rx_Clock '{rx.name}' must be a triggered input Clock")
    if tx.type != "Clock" or (tx.causality, tx.interval) not in (("output", "triggered"), ("input", "countdown")):
        problems.append(f"Tx_Clock '{tx.name}' must be a triggered output Clock or a countdown input Clock")
    return problems
