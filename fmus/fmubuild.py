#!/usr/bin/env python3
"""Builds one FMU archive (FMI 2.0 or 3.0 Co-Simulation) from its variable table.

fmus/<Name>/variables.toml is the single source of truth: the value-reference enum and ModelData struct
(model_variables.h/.c), both modelDescription.xml files, buildDescription.xml and the variable table of the
documentation are all generated from it. The archive ships binaries/, sources/ and documentation/.
min/max of a Float64 vector may be a list, one bound per element: FMI 2 declares it per scalar, FMI 3 the
envelope on the array, and the C check (src_c/fmi/instance.c) takes each element's own bound.

    python fmus/fmubuild.py --name Flex1MasterRobot --fmi 2 --out fmus/dist/fmi2/Flex1MasterRobot.fmu \
        --platform x86_64-linux=gcc --platform x86_64-windows=x86_64-w64-mingw32-gcc \
        --platform aarch64-linux=aarch64-linux-gnu-gcc --cflags "..." --fmi-headers DIR
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import math
import html
import os
import pathlib
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import tomllib
import uuid
import zipfile
from xml.sax.saxutils import quoteattr

ROOT = pathlib.Path(__file__).resolve().parent.parent
SRC_C = ROOT / "src_c"
FRAMEWORK = ["fmi/fmu_model.h", "fmi/instance.h", "fmi/instance.c", "fmi/internal_rate.h", "fmi/internal_rate.c"]
ADAPTER = {2: "fmi/fmi2Functions.c", 3: "fmi/fmi3Functions.c"}
# Platforms: the FMI 3 platform tuple -> (FMI 2 binaries/ folder, shared-library suffix). FMI 2 standardizes only
# the x86 names (linux64, win64); for any other platform FMI 2.0.4 refers to the FMI 3 tuple (aarch64-linux).
PLATFORMS = {"x86_64-linux": ("linux64", ".so"), "x86_64-windows": ("win64", ".dll"),
             "aarch64-linux": ("aarch64-linux", ".so")}
HOST_PLATFORM = "x86_64-linux"


def platform_dir(fmi: int, platform: str) -> str:
    return PLATFORMS[platform][0] if fmi == 2 else platform


def platform_flags(platform: str, cflags: str) -> list[str]:
    """Per-platform flags: Windows DLLs are position independent anyway (no -fPIC) and use the C99 printf of
    mingw-w64 (%zu); every platform contracts no a*b+c into an FMA, so all give the same IEEE operations."""
    flags = shlex.split(cflags)
    if platform.endswith("-windows"):
        flags = [f for f in flags if f != "-fPIC"] + ["-D__USE_MINGW_ANSI_STDIO=1"]
    return flags + ["-ffp-contract=off"]

# SI base-unit exponents of every unit a variable table may use.
UNITS: dict[str, dict[str, int]] = {
    "s": {"s": 1}, "1/s": {"s": -1}, "1/s2": {"s": -2}, "1/s3": {"s": -3}, "1/s4": {"s": -4},
    "rad": {"rad": 1}, "rad/s": {"rad": 1, "s": -1}, "rad/s2": {"rad": 1, "s": -2}, "rad/s3": {"rad": 1, "s": -3},
    "m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2}, "m/s3": {"m": 1, "s": -3},
    "kg": {"kg": 1}, "kg.m2": {"kg": 1, "m": 2},
    "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2},
    "N/m": {"kg": 1, "s": -2}, "N.s/m": {"kg": 1, "s": -1}, "N/(m.s)": {"kg": 1, "s": -3},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1}, "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.m/(rad.s)": {"kg": 1, "m": 2, "s": -3, "rad": -1},
    "s/rad": {"s": 1, "rad": -1}, "s/m": {"s": 1, "m": -1}, "rad/m": {"rad": 1, "m": -1},
    "rad.s": {"rad": 1, "s": 1}, "m.s": {"m": 1, "s": 1}, "1": {},
}
TYPES = {"Float64": ("double", "TYPE_FLOAT64", "Real"), "Int32": ("int32_t", "TYPE_INT32", "Integer"),
         "Boolean": ("int", "TYPE_BOOLEAN", "Boolean"),
         "Binary": ("BinaryValue", "TYPE_BINARY", None), "Clock": ("int", "TYPE_CLOCK", None)}   # terminals only
TABLE_TYPES = ("Float64", "Int32", "Boolean")
CAUSALITIES = {"parameter": "CAUSALITY_PARAMETER", "input": "CAUSALITY_INPUT", "output": "CAUSALITY_OUTPUT",
               "local": "CAUSALITY_LOCAL", "independent": "CAUSALITY_INDEPENDENT",
               "structuralParameter": "CAUSALITY_STRUCTURAL_PARAMETER"}
# FMI-LS-BUS network terminals ([[terminal]] of a table, FMI 3 only): each expands into its four member variables
# (Binary Rx_Data / Tx_Data, Clock Rx_Clock / Tx_Clock), stored in ModelData.terminal[i] (src_c/fmi/fmu_model.h).
LSBUS_MIME = 'application/org.fmi-standard.fmi-ls-bus.can; version="1.0.0"'
LSBUS_VERSION = "1.0.0"
TX_CLOCKS = ("triggered", "countdown")     # triggered output clock, or time-based countdown input clock
TERMINAL_KEYS = {"name", "count", "tx_clock", "description"}
TERMINAL_MEMBERS = ("Rx_Data", "Rx_Clock", "Tx_Data", "Tx_Clock")
DEFAULT_BINARY_MAX_SIZE = 2048
VARIABILITIES = {"constant": "VARIABILITY_CONSTANT", "fixed": "VARIABILITY_FIXED", "tunable": "VARIABILITY_TUNABLE",
                 "discrete": "VARIABILITY_DISCRETE", "continuous": "VARIABILITY_CONTINUOUS"}
VAR_KEYS = {"name", "causality", "type", "vector", "unit", "start", "min", "max", "positive", "tunable",
            "description", "depends_on", "initial_depends_on", "dimension"}
FMU_KEYS = {"name", "description", "joints", "default_step", "stop_time", "sources", "documentation",
            "stable_step_max", "fmi3_only", "event_mode", "bus_simulation", "binary_max_size"}

# Internal rate (src_c/fmi/internal_rate.c): a parameter of one of these names makes the framework divide every
# doStep into internal steps. servo_period: a sampled servo (PID, tracking law) runs on its own clock, ticks at
# start + k servo_period, whatever the communication step; a step between ticks holds the last sample. max_step: a
# maximum internal integration step; the step is divided into ceil(h / max_step) equal internal steps. A table of a *MasterRobot or *SlavePlant that declares
# neither gets the default for its role (masters: servo_period, plants: max_step), 0.5 ms.
INTERNAL_STEP_KINDS = {"servo_period": 1, "max_step": 2}
ROLE_INTERNAL_STEP = {"MasterRobot": ("servo_period", "Period of the master's servo (sampled control law): the "
                                      "servo samples at start + k servo_period, its command held until the next "
                                      "sample, whatever the communication step (any step > 0)"),
                      "SlavePlant": ("max_step", "Maximum internal integration step: doStep divides the "
                                     "communication step into ceil(h / max_step) equal internal steps, each "
                                     "integrated with n_substeps RK4 steps")}
DEFAULT_INTERNAL_STEP = 0.0005


class TableError(Exception):
    """A variable table is malformed: names the file, the variable and the reason."""


@dataclasses.dataclass(frozen=True)
class Variable:
    name: str
    causality: str
    type: str
    dim: int               # 0 scalar, n vector
    unit: str | tuple[str, ...] | None   # a tuple: one unit per element (joints of different kinds)
    start: tuple | None    # one value per element
    min: float | None
    max: float | None
    positive: bool
    variability: str
    description: str
    depends_on: tuple[str, ...]
    vr: int = 0
    initial_depends_on: tuple[str, ...] | None = None   # None: not declared (depends on every known)
    element_min: tuple[float, ...] | None = None   # per-element bounds of a vector (min/max: their envelope)
    element_max: tuple[float, ...] | None = None
    dimension: str | None = None   # FMI 3: the structural parameter giving the array's size (dim = its maximum)
    field: str | None = None       # C lvalue in ModelData when not the name (terminal members)
    clocks: str | None = None      # Binary: the name of its clock
    interval: str | None = None    # Clock: intervalVariability (triggered, countdown)
    terminal: str | None = None    # LS-BUS terminal member: the terminal's name
    member: str | None = None      # ... and the member (Rx_Data, Rx_Clock, Tx_Data, Tx_Clock)

    @property
    def c_field(self) -> str:
        return self.field or self.name

    @property
    def count(self) -> int:
        return self.dim or 1

    def unit_of(self, k: int) -> str | None:
        return self.unit[k] if isinstance(self.unit, tuple) else self.unit

    @property
    def array_unit(self) -> str | None:
        """The unit of the whole variable (FMI 3 arrays): None when the elements' units differ."""
        if isinstance(self.unit, tuple):
            return self.unit[0] if len(set(self.unit)) == 1 else None
        return self.unit

    def element_names(self) -> list[str]:
        return [self.name] if self.dim == 0 else [f"{self.name}[{i + 1}]" for i in range(self.dim)]


@dataclasses.dataclass(frozen=True)
class FmuTable:
    name: str
    description: str
    joints: int
    default_step: float
    stop_time: float
    sources: tuple[str, ...]
    documentation: str
    variables: tuple[Variable, ...]
    guid: str
    folder: pathlib.Path
    stable_step_max: float = 0.0   # slave controllers: largest stable communication step of the default gains
    fmi3_only: bool = False        # no FMI 2 build (LS-BUS FMUs: Binary and Clock variables)
    event_mode: bool = False       # FMI 3 Event Mode, clocks (hasEventMode="true")
    bus_simulation: bool = False   # fmi-ls-manifest.xml isBusSimulationFMU
    binary_max_size: int = DEFAULT_BINARY_MAX_SIZE
    terminals: tuple[tuple[str, str, str], ...] = ()   # (name, tx_clock, description) in ModelData.terminal order

    @property
    def internal_step(self) -> Variable | None:
        """The internal-rate parameter (servo_period or max_step), or None."""
        return next((v for v in self.variables if v.name in INTERNAL_STEP_KINDS and v.causality == "parameter"),
                    None)


def _variable(raw: dict, joints: int, where: str) -> Variable:
    unknown = set(raw) - VAR_KEYS
    if unknown:
        raise TableError(f"{where}: unknown keys {sorted(unknown)}")
    for key in ("name", "causality", "description"):
        if key not in raw:
            raise TableError(f"{where}: missing key '{key}'")
    name, causality, vtype = raw["name"], raw["causality"], raw.get("type", "Float64")
    if causality not in CAUSALITIES:
        raise TableError(f"{where} ({name}): causality must be one of {sorted(CAUSALITIES)}")
    if vtype not in TABLE_TYPES:
        raise TableError(f"{where} ({name}): type must be one of {sorted(TABLE_TYPES)} (Binary and Clock "
                         f"variables come from [[terminal]])")
    unit = raw.get("unit")
    dim = joints if raw.get("vector", False) else 0
    dimension = raw.get("dimension")
    if dimension is not None and not raw.get("vector", False):
        raise TableError(f"{where} ({name}): 'dimension' (a structural parameter's name) needs vector = true")
    if causality == "structuralParameter" and (vtype != "Int32" or raw.get("vector", False)):
        raise TableError(f"{where} ({name}): a structural parameter must be a scalar Int32")
    if isinstance(unit, list):
        if len(unit) != joints or not raw.get("vector", False):
            raise TableError(f"{where} ({name}): a list of units needs a vector variable and one unit per joint")
        unit = tuple(unit)
    for u in (unit if isinstance(unit, tuple) else (unit,)):
        if u is not None and u not in UNITS:
            raise TableError(f"{where} ({name}): unit '{u}' is not in fmubuild.UNITS")
    if vtype == "Float64" and unit is None:
        raise TableError(f"{where} ({name}): every Float64 variable needs a unit (use \"1\" if dimensionless)")
    start = raw.get("start")
    if causality in ("parameter", "input", "structuralParameter"):
        if start is None:
            raise TableError(f"{where} ({name}): parameters and inputs need a start value")
        values = list(start) if isinstance(start, list) else [start] * (dim or 1)
        if len(values) != (dim or 1):
            raise TableError(f"{where} ({name}): start has {len(values)} values, expected {dim or 1}")
        start = tuple(values)
    elif start is not None:
        raise TableError(f"{where} ({name}): outputs are calculated and take no start value")
    if causality in ("parameter", "structuralParameter"):
        variability = "tunable" if raw.get("tunable", False) else "fixed"
    elif causality == "independent":
        variability = "continuous"
    else:
        variability = "continuous" if vtype == "Float64" else "discrete"
    bounds = {key: _element_bounds(raw.get(key), dim, vtype, f"{where} ({name}): {key}") for key in ("min", "max")}
    element_min, element_max = bounds["min"], bounds["max"]
    for k, x in enumerate(start or ()):
        if (element_min and x < element_min[k]) or (element_max and x > element_max[k]):
            raise TableError(f"{where} ({name}): start value {x!r} of element {k + 1} is outside its bounds")
    return Variable(name=name, causality=causality, type=vtype, dim=dim, unit=unit, start=start,
                    min=min(element_min) if element_min else raw.get("min"),
                    max=max(element_max) if element_max else raw.get("max"), positive=bool(raw.get("positive", False)),
                    variability=variability, description=raw["description"],
                    depends_on=tuple(raw.get("depends_on", ())), element_min=element_min, element_max=element_max,
                    initial_depends_on=_initial_dependencies(raw, dim, where), dimension=dimension)


def _initial_dependencies(raw: dict, dim: int, where: str):
    """initial_depends_on: a list for every element, or a table {1 = [...], 2 = [...]} with one list per element."""
    deps = raw.get("initial_depends_on")
    if deps is None or isinstance(deps, list):
        return None if deps is None else tuple(deps)
    if not isinstance(deps, dict) or sorted(deps) != [str(k + 1) for k in range(dim or 1)]:
        raise TableError(f"{where} ({raw['name']}): initial_depends_on must be a list or a table with keys 1..{dim}")
    return tuple(tuple(deps[str(k + 1)]) for k in range(dim))


def _names_of(deps) -> list[str]:
    """Every dependency entry of a list, or of a per-element tuple of lists."""
    if deps and isinstance(deps[0], tuple):
        return [d for element in deps for d in element]
    return list(deps or ())


_ELEMENT = re.compile(r"^(.*)\[(i|\d+)\]$")


def _base_name(entry: str) -> str:
    m = _ELEMENT.match(entry.removeprefix("!"))
    return m.group(1) if m else entry.removeprefix("!")


def _element_bounds(value, dim: int, vtype: str, where: str) -> tuple[float, ...] | None:
    """A list min/max: one bound per element of a Float64 vector (None for a scalar bound or none)."""
    if not isinstance(value, list):
        return None
    if vtype != "Float64" or not dim or len(value) != dim:
        raise TableError(f"{where}: a list of bounds needs a Float64 vector variable and one bound per joint")
    if not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in value):
        raise TableError(f"{where}: every bound must be a finite number")
    return tuple(float(x) for x in value)


def load_table(folder: pathlib.Path) -> FmuTable:
    path = folder / "variables.toml"
    text = path.read_bytes()
    try:
        data = tomllib.loads(text.decode())
    except tomllib.TOMLDecodeError as exc:
        raise TableError(f"{path}: {exc}") from exc
    fmu = data.get("fmu", {})
    unknown = (set(fmu) - FMU_KEYS) | (set(data) - {"fmu", "variable", "terminal"})
    if unknown:
        raise TableError(f"{path}: unknown keys {sorted(unknown)}")
    joints = int(fmu["joints"])
    variables = [Variable("time", "independent", "Float64", 0, "s", None, None, None, False, "continuous",
                          "Simulation time", ())]
    for i, raw in enumerate(data.get("variable", [])):
        variables.append(_variable(raw, joints, f"{path}: variable #{i + 1}"))
    terminals = _terminals(data.get("terminal", []), bool(fmu.get("event_mode", False)), path)
    variables += _terminal_variables(terminals)
    declared = [v.name for v in variables if v.name in INTERNAL_STEP_KINDS]
    if len(declared) > 1:
        raise TableError(f"{path}: declares both {' and '.join(declared)}: an FMU has one internal rate")
    role = next((r for r in ROLE_INTERNAL_STEP if str(fmu.get("name", "")).endswith(r)), None)
    if not declared and role:
        name, description = ROLE_INTERNAL_STEP[role]
        variables.append(_variable({"name": name, "causality": "parameter", "unit": "s",
                                    "start": DEFAULT_INTERNAL_STEP, "positive": True, "max": 1.0,
                                    "description": description}, joints, f"{path}: default {name}"))
    for v in variables:
        if v.name in INTERNAL_STEP_KINDS and (v.causality != "parameter" or v.dim or v.type != "Float64"
                                              or v.variability != "fixed"):
            raise TableError(f"{path}: {v.name} must be a fixed (not tunable) scalar Float64 parameter")
    names = [v.name for v in variables]
    duplicates = {n for n in names if names.count(n) > 1}
    if duplicates:
        raise TableError(f"{path}: duplicate variable names {sorted(duplicates)}")
    by_name = {v.name: v for v in variables}
    for v in variables:
        if v.dimension is not None:
            known = by_name.get(v.dimension)
            if known is None or known.causality != "structuralParameter":
                raise TableError(f"{path}: {v.name}: dimension '{v.dimension}' is not a structural parameter")
            if known.max != v.dim or not (known.min or 0) >= 0 or known.start[0] > v.dim:
                raise TableError(f"{path}: {v.name}: structural parameter {known.name} needs min >= 0 and "
                                 f"max = joints = {v.dim} (the storage of the array)")
            if v.start is not None and len(set(v.start)) != 1:
                raise TableError(f"{path}: {v.name}: an array sized by {known.name} takes one start value for all")
    for v in variables:
        if (v.depends_on or v.initial_depends_on is not None) and v.causality != "output":
            raise TableError(f"{path}: {v.name}: depends_on / initial_depends_on are only meaningful for outputs")
        for dep in v.depends_on:
            known = by_name.get(_base_name(dep))
            if known is None or known.causality != "input":
                raise TableError(f"{path}: {v.name}: depends_on '{dep}' is not an input")
        for dep in _names_of(v.initial_depends_on):
            if dep == "*":
                continue
            known = by_name.get(_base_name(dep))
            if known is None or known.causality not in ("input", "parameter"):
                raise TableError(f"{path}: {v.name}: initial_depends_on '{dep}' is not an input or a parameter")
        for dep in (*v.depends_on, *_names_of(v.initial_depends_on)):
            m = _ELEMENT.match(dep.removeprefix("!"))
            known = by_name.get(_base_name(dep))
            if m and m.group(2) == "i" and (not v.dim or known.dim != v.dim):
                raise TableError(f"{path}: {v.name}: '{dep}' (element i of element i) needs two vectors of one size")
            if m and m.group(2) != "i" and not 1 <= int(m.group(2)) <= known.dim:
                raise TableError(f"{path}: {v.name}: '{dep}': {known.name} has no such element")
    numbered, vr = [], 0
    for v in variables:           # each element takes one value reference; FMI 3 uses the first
        numbered.append(dataclasses.replace(v, vr=vr))
        vr += v.count
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "robosync:" + hashlib.sha256(text).hexdigest())) + "}"
    return FmuTable(name=fmu["name"], description=fmu["description"], joints=joints,
                    default_step=float(fmu["default_step"]), stop_time=float(fmu["stop_time"]),
                    sources=tuple(fmu.get("sources", ())), documentation=fmu.get("documentation", ""),
                    variables=tuple(numbered), guid=guid, folder=folder,
                    stable_step_max=float(fmu.get("stable_step_max", 0.0)),
                    fmi3_only=bool(fmu.get("fmi3_only", False)) or bool(terminals),
                    event_mode=bool(fmu.get("event_mode", False)), bus_simulation=bool(fmu.get("bus_simulation", False)),
                    binary_max_size=int(fmu.get("binary_max_size", DEFAULT_BINARY_MAX_SIZE)), terminals=terminals)


def _terminals(raw: list, event_mode: bool, path: pathlib.Path) -> tuple[tuple[str, str, str], ...]:
    """[[terminal]] entries -> (name, tx_clock, description); name may hold {k} with count = K (Node1..NodeK)."""
    out = []
    for i, t in enumerate(raw):
        where = f"{path}: terminal #{i + 1}"
        unknown = set(t) - TERMINAL_KEYS
        if unknown:
            raise TableError(f"{where}: unknown keys {sorted(unknown)}")
        if not event_mode:
            raise TableError(f"{where}: a network terminal needs [fmu] event_mode = true (clocks)")
        if t.get("tx_clock") not in TX_CLOCKS:
            raise TableError(f"{where}: tx_clock must be one of {list(TX_CLOCKS)}")
        count = int(t.get("count", 1))
        if ("{k}" in t.get("name", "")) != (count > 1) or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_{}]*", t.get("name", "")):
            raise TableError(f"{where}: name must be an identifier, with {{k}} exactly when count > 1")
        for k in range(1, count + 1):
            out.append((t["name"].replace("{k}", str(k)), t["tx_clock"], t.get("description", "CAN bus terminal")))
    names = [t[0] for t in out]
    if len(set(names)) != len(names):
        raise TableError(f"{path}: terminal names repeat")
    return tuple(out)


def _terminal_variables(terminals) -> list[Variable]:
    out = []
    for i, (name, tx_clock, description) in enumerate(terminals):
        def member(m, causality, vtype, what, **kw):
            return Variable(name=f"{name}.{m}", causality=causality, type=vtype, dim=0, unit=None,
                            start=("",) if vtype == "Binary" and causality == "input" else None, min=None, max=None,
                            positive=False, variability="discrete", description=f"{description}: {what}",
                            depends_on=(), field=f"terminal[{i}].{m}", terminal=name, member=m, **kw)
        out += [member("Rx_Data", "input", "Binary", "bus operations received", clocks=f"{name}.Rx_Clock"),
                member("Rx_Clock", "input", "Clock", "ticks when Rx_Data holds operations", interval="triggered"),
                member("Tx_Data", "output", "Binary", "bus operations to transmit", clocks=f"{name}.Tx_Clock"),
                member("Tx_Clock", "output" if tx_clock == "triggered" else "input", "Clock",
                       "ticks when Tx_Data holds operations" if tx_clock == "triggered"
                       else "countdown clock of the next bus event (fmi3GetIntervalDecimal)", interval=tx_clock)]
    return out


# ---------------------------------------------------------------- C code

def _c_number(x: float | int | bool, vtype: str) -> str:
    if vtype == "Boolean":
        return "1" if x else "0"
    if vtype == "Int32":
        return str(int(x))
    return repr(float(x))


def generate_header(t: FmuTable, scalar: bool = False) -> str:
    lines = [f"/* Generated by fmus/fmubuild.py from fmus/{t.name}/variables.toml: do not edit. */",
             "#ifndef MODEL_VARIABLES_H", "#define MODEL_VARIABLES_H", "#include <stdint.h>", '#include "binding.h"',
             f'#define MODEL_NAME "{t.name}"', f'#define MODEL_GUID "{t.guid}"', f"#define MODEL_NUM_JOINTS {t.joints}",
             f"#define MODEL_NUM_VARIABLES {len(t.variables)}",
             f"#define MODEL_NUM_VRS {t.variables[-1].vr + t.variables[-1].count}",
             f"#define MODEL_HAS_EVENT_MODE {int(t.event_mode)}",
             f"#define MODEL_NUM_TERMINALS {len(t.terminals)}",
             f"#define MODEL_BINARY_MAX_SIZE {t.binary_max_size}",
             f"#define MODEL_NUM_STRUCTURAL {sum(v.causality == 'structuralParameter' for v in t.variables)}"]
    if t.terminals:   # before binding.h: its ModelInternal may hold Binary buffers too
        lines.remove('#include "binding.h"')
        lines += ["typedef struct { uint32_t size; uint8_t data[MODEL_BINARY_MAX_SIZE]; } BinaryValue;",
                  "/* One LS-BUS network terminal: its four members (clocks: 1 active, 0 inactive). */",
                  "typedef struct { BinaryValue Rx_Data, Tx_Data; int Rx_Clock, Tx_Clock; } TerminalData;",
                  '#include "binding.h"']
    rate = t.internal_step   # src_c/fmi/internal_rate.c
    lines += [f"#define MODEL_INTERNAL_STEP_KIND {INTERNAL_STEP_KINDS[rate.name] if rate else 0}",
              f'#define MODEL_INTERNAL_STEP_NAME "{rate.name if rate else ""}"',
              f"#define MODEL_INTERNAL_STEP(d) ({f'(d)->{rate.name}' if rate else '0.0'})",
              f"#define MODEL_STABLE_STEP_MAX {t.stable_step_max!r}"]
    lines += ["#define FMI3_ARRAYS 0   /* scalar FMI 3 build: every element its own variable */"] if scalar else []
    lines += ["", "typedef enum {"]
    lines += [f"    VR_{v.name.replace('.', '_')} = {v.vr}," for v in t.variables]
    lines += ["} ValueReference;", "", "typedef struct {"]
    for v in t.variables:
        if v.field:
            continue
        ctype = TYPES[v.type][0]
        lines.append(f"    {ctype} {v.name}{f'[{v.dim}]' if v.dim else ''};  /* {v.description} */")
    if t.terminals:
        lines.append(f"    TerminalData terminal[{len(t.terminals)}];  /* " +
                     ", ".join(name for name, _, _ in t.terminals) + " */")
    lines += ["    ModelInternal internal;", "} ModelData;", "",
              "extern const VariableInfo model_variables[MODEL_NUM_VARIABLES];",
              "extern const short model_vr_variable[MODEL_NUM_VRS];",
              "extern const unsigned char model_vr_element[MODEL_NUM_VRS];",
              "void model_set_start_values(ModelData *d);", "#endif", ""]
    return "\n".join(lines)


def generate_source(t: FmuTable) -> str:
    lines = [f"/* Generated by fmus/fmubuild.py from fmus/{t.name}/variables.toml: do not edit. */",
             "#include <stddef.h>", '#include "fmi/fmu_model.h"', "",
             "const VariableInfo model_variables[MODEL_NUM_VARIABLES] = {"]
    for v in t.variables:     # per-element bounds of a vector: static arrays the table rows point to
        for key, values in (("min", v.element_min), ("max", v.element_max)):
            if values:
                lines.insert(-1, f"static const double model_{key}_{v.name}[{v.dim}] = "
                                 f"{{{', '.join(repr(x) for x in values)}}};")
    vr_of = {v.name: v.vr for v in t.variables}
    for v in t.variables:
        lo = v.min if v.min is not None else (0.0 if v.positive else 0.0)
        has_min = int(v.min is not None or v.positive)
        hi = v.max if v.max is not None else 0.0
        lines.append(f'    {{"{v.name}", {v.vr}, {v.dim}, {TYPES[v.type][1]}, {CAUSALITIES[v.causality]}, '
                     f"{VARIABILITIES[v.variability]}, offsetof(ModelData, {v.c_field}), {float(lo)!r}, {float(hi)!r}, "
                     f"{has_min}, {int(v.max is not None)}, {int(v.positive)}, "
                     f"{f'model_min_{v.name}' if v.element_min else 'NULL'}, "
                     f"{f'model_max_{v.name}' if v.element_max else 'NULL'}, "
                     f"{vr_of[v.dimension] if v.dimension else -1}}},")
    lines += ["};", "", "const short model_vr_variable[MODEL_NUM_VRS] = {"]
    lines += [f"    {i}," for i, v in enumerate(t.variables) for _ in range(v.count)]
    lines += ["};", "", "const unsigned char model_vr_element[MODEL_NUM_VRS] = {"]
    lines += [f"    {k}," for v in t.variables for k in range(v.count)]
    lines += ["};", "", "void model_set_start_values(ModelData *d)", "{"]
    for v in t.variables:
        if v.start is None or v.type == "Binary":   # Binary starts empty (the reset zeroes ModelData)
            continue
        for k, x in enumerate(v.start):
            target = f"d->{v.name}[{k}]" if v.dim else f"d->{v.name}"
            lines.append(f"    {target} = {_c_number(x, v.type)};")
    lines += ["}", ""]
    return "\n".join(lines)


# ---------------------------------------------------------------- XML

def _xml_number(x, vtype: str) -> str:
    if vtype == "Boolean":
        return "true" if x else "false"
    if vtype == "Int32":
        return str(int(x))
    return repr(float(x))


def _unit_definitions(t: FmuTable) -> list[str]:
    used = sorted({v.unit_of(k) for v in t.variables for k in range(v.count) if v.unit_of(k)})
    out = ["  <UnitDefinitions>"]
    for u in used:
        exps = " ".join(f'{k}="{e}"' for k, e in UNITS[u].items())
        out.append(f"    <Unit name={quoteattr(u)}><BaseUnit {exps}/></Unit>")
    out.append("  </UnitDefinitions>")
    return out


LOG_CATEGORIES = ["  <LogCategories>",
                  '    <Category name="logEvents" description="Informational messages (debug logging)"/>',
                  '    <Category name="logStatusWarning" description="Warnings, e.g. gains outside the stable range"/>',
                  '    <Category name="logStatusError" description="Errors: rejected values, illegal calls"/>',
                  "  </LogCategories>"]


def _range_attrs(v: Variable, element: int | None = None) -> str:
    """min/max of the variable (FMI 3 arrays: the envelope) or of one element (FMI 2 scalars)."""
    attrs = ""
    if v.type == "Boolean":
        return attrs
    lo = v.element_min[element] if element is not None and v.element_min else v.min
    hi = v.element_max[element] if element is not None and v.element_max else v.max
    if lo is not None or v.positive:
        attrs += f' min="{_xml_number(lo if lo is not None else 0.0, v.type)}"'
    if hi is not None:
        attrs += f' max="{_xml_number(hi, v.type)}"'
    return attrs


def _initial(v: Variable) -> str:
    if v.type in ("Binary", "Clock"):
        return ""
    if v.causality in ("parameter", "structuralParameter"):
        return ' initial="exact"'
    if v.causality == "output":
        return ' initial="calculated"'
    return ""


def _expand(t: FmuTable, deps: tuple[str, ...]) -> list[tuple[str, str | None]]:
    """Dependency entries of a table -> (variable, element) pairs. "*": every parameter, "!x": not x,
    "x[i]": element i of x for element i of the output, "x[3]": element 3 of x, "x": every element of x."""
    excluded = {_base_name(d) for d in deps if d.startswith("!")}
    out: dict[tuple[str, str | None], None] = {}
    for d in deps:
        if d == "*":
            for v in t.variables:
                if v.causality == "parameter" and v.name not in excluded:
                    out[(v.name, None)] = None
        elif not d.startswith("!"):
            m = _ELEMENT.match(d)
            out[(m.group(1), m.group(2)) if m else (d, None)] = None
    return list(out)


def _element_deps(v: Variable, k: int, initial: bool):
    deps = v.initial_depends_on if initial else v.depends_on
    if deps is not None and deps and isinstance(deps[0], tuple):
        return deps[k]
    return deps


def element_dependencies(t: FmuTable, v: Variable, k: int, initial: bool) -> list[str] | None:
    """The scalar names (FMI 2 elements) element k of output v depends on; None: undeclared (every known)."""
    deps = _element_deps(v, k, initial)
    if deps is None:
        return None
    by_name = {x.name: x for x in t.variables}
    names = []
    for name, element in _expand(t, deps):
        elements = by_name[name].element_names()
        names += elements if element is None else [elements[k]] if element == "i" else [elements[int(element) - 1]]
    return names


def variable_dependencies(t: FmuTable, v: Variable, initial: bool) -> list[Variable] | None:
    """The variables (FMI 3 arrays as a whole) output v depends on, by value reference; None: undeclared."""
    per_element = [_element_deps(v, k, initial) for k in range(v.count)]
    if per_element[0] is None:
        return None
    by_name = {x.name: x for x in t.variables}
    names = {name for deps in per_element for name, _ in _expand(t, deps)}
    return sorted((by_name[name] for name in names), key=lambda x: x.vr)


def _dependency_attrs(indices: list[int] | None) -> str:
    if indices is None:
        return ""
    deps = " ".join(str(i) for i in sorted(set(indices)))
    kinds = f' dependenciesKind="{" ".join("dependent" for _ in set(indices))}"' if indices else ""
    return f' dependencies="{deps}"{kinds}'


def model_description_fmi2(t: FmuTable, sources: list[str]) -> str:
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<fmiModelDescription fmiVersion="2.0" modelName="{t.name}" guid="{t.guid}" '
           f'description={quoteattr(t.description)} generationTool="robosync fmubuild" '
           'variableNamingConvention="structured" numberOfEventIndicators="0">',
           f'  <CoSimulation modelIdentifier="{t.name}" canHandleVariableCommunicationStepSize="true" '
           'canGetAndSetFMUstate="true" canSerializeFMUstate="true" canInterpolateInputs="false" '
           'maxOutputDerivativeOrder="0" providesDirectionalDerivative="false">',
           "    <SourceFiles>"]
    out += [f'      <File name="{s}"/>' for s in sources if s.endswith(".c")]
    out += ["    </SourceFiles>", "  </CoSimulation>"]
    out += _unit_definitions(t) + LOG_CATEGORIES
    out.append(f'  <DefaultExperiment startTime="0" stopTime="{t.stop_time!r}" stepSize="{t.default_step!r}"/>')
    out.append("  <ModelVariables>")
    index: dict[str, int] = {}
    for v in t.variables:
        if v.causality == "independent":
            continue   # FMI 2 needs no time variable, and FMI Library (libcosim) rejects one without a start
        tag = TYPES[v.type][2]
        for k, element in enumerate(v.element_names()):
            index[element] = len(index) + 1
            attrs = f' name="{element}" valueReference="{v.vr + k}" description={quoteattr(v.description)}'
            attrs += f' causality="{v.causality}" variability="{v.variability}"{_initial(v)}'
            unit = v.unit_of(k)
            inner = (f' unit="{unit}"' if unit and v.type == "Float64" else "") + _range_attrs(v, k)
            if v.start is not None:
                inner += f' start="{_xml_number(v.start[k], v.type)}"'
            out.append(f"    <ScalarVariable{attrs}><{tag}{inner}/></ScalarVariable>")
    out += ["  </ModelVariables>", "  <ModelStructure>", "    <Outputs>"]
    outputs = [v for v in t.variables if v.causality == "output"]
    for initial in (False, True):
        for v in outputs:
            for k, element in enumerate(v.element_names()):
                deps = element_dependencies(t, v, k, initial)
                indices = None if deps is None else [index[e] for e in deps]
                out.append(f'      <Unknown index="{index[element]}"{_dependency_attrs(indices)}/>')
        out += ["    </Outputs>", "    <InitialUnknowns>"] if not initial else []
    out += ["    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(out)


def model_description_fmi3(t: FmuTable, scalar: bool = False) -> str:
    """scalar: every vector element is its own scalar variable q[1], q[2], ... (value reference vr + k, as in
    FMI 2) for importers without FMI 3 array support; model_variables.h then defines FMI3_ARRAYS 0."""
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<fmiModelDescription fmiVersion="3.0" modelName="{t.name}" instantiationToken="{t.guid}" '
           f'description={quoteattr(t.description)} generationTool="robosync fmubuild" '
           'variableNamingConvention="structured">',
           f'  <CoSimulation modelIdentifier="{t.name}" canHandleVariableCommunicationStepSize="true" '
           f'canGetAndSetFMUState="true" canSerializeFMUState="true" hasEventMode="{str(t.event_mode).lower()}" '
           'providesIntermediateUpdate="false" canReturnEarlyAfterIntermediateUpdate="false" '
           'maxOutputDerivativeOrder="0" providesDirectionalDerivatives="false"/>']
    out += _unit_definitions(t) + LOG_CATEGORIES
    out.append(f'  <DefaultExperiment startTime="0" stopTime="{t.stop_time!r}" stepSize="{t.default_step!r}"/>')
    out.append("  <ModelVariables>")
    vr_by_name = {v.name: v.vr for v in t.variables}
    for v in t.variables:
        tag = v.type
        if v.type == "Clock":
            out.append(f'    <Clock name="{v.name}" valueReference="{v.vr}" description={quoteattr(v.description)} '
                       f'causality="{v.causality}" variability="discrete" intervalVariability="{v.interval}"/>')
            continue
        if v.type == "Binary":
            attrs = (f' name="{v.name}" valueReference="{v.vr}" description={quoteattr(v.description)} '
                     f'causality="{v.causality}" variability="discrete" clocks="{vr_by_name[v.clocks]}" '
                     f'mimeType={quoteattr(LSBUS_MIME)} maxSize="{t.binary_max_size}"')
            if v.causality == "input":
                out.append(f'    <Binary{attrs}><Start value=""/></Binary>')
            else:
                out.append(f"    <Binary{attrs}/>")
            continue
        if v.dimension and scalar:
            raise TableError(f"{t.folder}: {v.name}: an array sized by a structural parameter has no scalar build")
        elements = list(enumerate(v.element_names())) if scalar else [(None, v.name)]
        for k, name in elements:
            description = v.description
            unit = v.unit_of(k) if k is not None else v.array_unit
            if v.type == "Float64" and unit is None:   # FMI 3 arrays carry one unit: name them per element
                description += f" [units per element: {', '.join(v.unit)}]"
            attrs = f' name="{name}" valueReference="{v.vr + (k or 0)}" description={quoteattr(description)}'
            attrs += f' causality="{v.causality}" variability="{v.variability}"{_initial(v)}'
            attrs += (f' unit="{unit}"' if unit and v.type == "Float64" else "") + _range_attrs(v, k)
            if v.start is not None:
                values = v.start if k is None else (v.start[k],)
                if v.dimension:   # as many start values as the structural parameter's start makes elements
                    values = values[:int(next(x for x in t.variables if x.name == v.dimension).start[0])]
                attrs += f' start="{" ".join(_xml_number(x, v.type) for x in values)}"'
            if v.dimension and k is None:
                out.append(f'    <{tag}{attrs}><Dimension valueReference="{vr_by_name[v.dimension]}"/></{tag}>')
            elif v.dim and k is None:
                out.append(f'    <{tag}{attrs}><Dimension start="{v.dim}"/></{tag}>')
            else:
                out.append(f"    <{tag}{attrs}/>")
    out += ["  </ModelVariables>", "  <ModelStructure>"]
    outputs = [v for v in t.variables if v.causality == "output"]
    vr_of = {name: v.vr + k for v in t.variables for k, name in enumerate(v.element_names())}
    for tag, initial in (("Output", False), ("InitialUnknown", True)):
        for v in outputs:
            if v.type in ("Binary", "Clock"):   # output clocks are initial unknowns, clocked outputs not
                if not initial or v.type == "Clock":
                    out.append(f'    <{tag} valueReference="{v.vr}"/>')
                continue
            if scalar:
                for k, name in enumerate(v.element_names()):
                    deps = element_dependencies(t, v, k, initial)
                    attrs = _dependency_attrs(None if deps is None else [vr_of[d] for d in deps])
                    out.append(f'    <{tag} valueReference="{v.vr + k}"{attrs}/>')
                continue
            deps = variable_dependencies(t, v, initial)
            attrs = _dependency_attrs(None if deps is None else [d.vr for d in deps])
            out.append(f'    <{tag} valueReference="{v.vr}"{attrs}/>')
    out += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(out)


def terminals_and_icons(t: FmuTable) -> str:
    """terminalsAndIcons/terminalsAndIcons.xml: one FMI-LS-BUS network terminal per [[terminal]] entry."""
    out = ['<?xml version="1.0" encoding="UTF-8"?>', '<fmiTerminalsAndIcons fmiVersion="3.0">', "  <Terminals>"]
    for name, _, description in t.terminals:
        out.append(f'    <Terminal terminalKind="org.fmi-ls-bus.network-terminal" matchingRule="org.fmi-ls-bus.transceiver" '
                   f'name="{name}" description={quoteattr(description)}>')
        for member in TERMINAL_MEMBERS:
            out.append(f'      <TerminalMemberVariable variableKind="signal" variableName="{name}.{member}" '
                       f'memberName="{member}"/>')
        out.append("    </Terminal>")
    out += ["  </Terminals>", "</fmiTerminalsAndIcons>", ""]
    return "\n".join(out)


def ls_bus_manifest(t: FmuTable) -> str:
    """extra/org.fmi-standard.fmi-ls-bus/fmi-ls-manifest.xml."""
    return "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<fmiLayeredStandardManifest xmlns:fmi-ls="http://fmi-standard.org/fmi-ls-manifest"',
        '    fmi-ls:fmi-ls-name="org.fmi-standard.fmi-ls-bus"',
        f'    fmi-ls:fmi-ls-version="{LSBUS_VERSION}"',
        '    fmi-ls:fmi-ls-description="Layered Standard for the simulation of bus communication on a Physical Signal '
        'Abstraction or Network Abstraction based level."',
        f'    isBusSimulationFMU="{str(t.bus_simulation).lower()}"/>', ""])


def build_description_fmi3(t: FmuTable, sources: list[str]) -> str:
    out = ['<?xml version="1.0" encoding="UTF-8"?>', '<fmiBuildDescription fmiVersion="3.0">',
           f'  <BuildConfiguration modelIdentifier="{t.name}">', '    <SourceFileSet language="C99">']
    out += [f'      <SourceFile name="{s}"/>' for s in sources if s.endswith(".c")]
    out += ["    </SourceFileSet>", "  </BuildConfiguration>", "</fmiBuildDescription>", ""]
    return "\n".join(out)


def _rate_html(t: FmuTable) -> list[str]:
    """What the documentation says about communication steps (internal rate, stable range)."""
    out = []
    rate = t.internal_step
    if rate is not None and rate.name == "servo_period":
        out.append(f"<p>Internal rate: the servo runs on its own clock, period servo_period (default {rate.start[0]} "
                   "s), whatever the communication step h: it samples at the ticks start + k servo_period (k counted "
                   "as an integer and saved with the FMU state) and holds its command until the next tick. A doStep "
                   "of any h &gt; 0 runs the ticks inside it and carries the phase into the next step; a step ending "
                   "within a few ulps of a tick (an importer adding h repeatedly) ends on it. Every whole multiple "
                   "gives, at the common communication points, the trajectory of stepping at servo_period "
                   "(measured bit-identical); any other step differs only by the RK4 error of the split internal "
                   "steps (tests/fmu/test_any_step.py).</p>")
    elif rate is not None:
        out.append(f"<p>Internal rate: doStep integrates with internal steps no longer than max_step (default "
                   f"{rate.start[0]} s): h is divided into ceil(h / max_step) equal internal steps, each with "
                   "n_substeps RK4 steps. A whole multiple of max_step gives, at the common communication points, "
                   "the same trajectory as stepping at max_step (tested to 1e-12, measured bit-identical); any "
                   "other step runs with the shorter equal internal steps (differences of the RK4 error only).</p>")
    if rate is not None:   # masters and plants (fmus/shared/divergence.h)
        out.append("<p>Divergence: doStep stops with an error naming the state variable, its value and the time "
                   "when the robot's state becomes non-finite or a joint speed (qd, and thetad of an elastic joint) "
                   "exceeds 1e4 rad/s (m/s for a prismatic joint), beyond any robot: the loop is unstable at that "
                   "step or with those gains. It is checked before and after every internal step, so it is reported "
                   "before the dynamics' own checks (M(q) positive definite) trip on a diverged state.</p>")
    if t.stable_step_max > 0:
        flexible = any(v.name == "gamma1" for v in t.variables)
        how = ("measured on the family's loop with the master moving: bounded over 30 s at this step, diverging at "
               "twice it; `orchestrator tune` has no model of the flexible loop" if flexible else
               "`orchestrator tune` computes the limit for other gains")
        out.append(f"<p>Communication step: this controller samples its inputs at the communication points. With "
                   f"the default gains the sampled loop stays stable for h up to {t.stable_step_max} s "
                   f"({how}); a doStep with a larger h logs a "
                   "warning and returns Warning. The shipped scenarios use 0.5 ms.</p>")
    elif any(v.name == "gamma1" for v in t.variables):    # a flexible controller without a measured range
        out.append("<p>Communication step: this controller samples its inputs at the communication points. No "
                   "stable range of h is declared for its default gains, and none is warned about: `orchestrator "
                   "tune` has no model of the flexible loop, and for a generated robot the range has not been "
                   "measured on its loop. Run the loop at the step you intend (the generated scenario uses its "
                   "build step) and check that the error stays bounded.</p>")
    return out


def documentation_html(t: FmuTable, fmi: int) -> str:
    doc = (t.folder / t.documentation).read_text() if t.documentation else ""
    rows = []
    for v in t.variables:
        start = "" if v.start is None or v.type == "Binary" else " ".join(_xml_number(x, v.type) for x in v.start)
        name = v.name + (f"[1..{v.dim}]" if v.dim else "")
        rows.append("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in
                                     (name, v.causality, v.variability, v.type,
                                      ", ".join(v.unit) if isinstance(v.unit, tuple) else (v.unit or ""), start,
                                      v.description)) + "</tr>")
    return "\n".join([
        "<!DOCTYPE html>", f"<html><head><meta charset=\"utf-8\"><title>{t.name}</title></head><body>",
        f"<h1>{t.name}</h1>", f"<p>{html.escape(t.description)}</p>",
        f"<p>FMI {fmi}.0 Co-Simulation. Default communication step {t.default_step} s.</p>", *_rate_html(t),
        f"<pre>{html.escape(doc)}</pre>", "<h2>Variables</h2>",
        "<table border=\"1\"><tr><th>name</th><th>causality</th><th>variability</th><th>type</th><th>unit</th>"
        "<th>start</th><th>description</th></tr>", *rows, "</table>", "</body></html>", ""])


# ---------------------------------------------------------------- build

def stage_sources(t: FmuTable, fmi: int, staging: pathlib.Path, scalar: bool = False) -> list[str]:
    """Copies every source the FMU needs into sources/ (the tree below src_c is kept) and returns their names."""
    rel = FRAMEWORK + [ADAPTER[fmi]] + list(t.sources)
    rel += [p.relative_to(SRC_C).as_posix() for p in sorted(SRC_C.rglob("*.h"))]   # every header: small, and
    # includes then resolve as they do in the repository
    for name in rel:
        target = staging / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(SRC_C / name, target)
    shared = ROOT / "fmus" / "shared"   # role templates and family adapters of the rigid FMUs
    for extra in sorted(t.folder.iterdir()) + sorted(shared.glob("*.h")):
        if extra.suffix in (".c", ".h"):
            shutil.copy2(extra, staging / extra.name)
            rel.append(extra.name)
    rel += chain_code_source(t, staging)
    (staging / "model_variables.h").write_text(generate_header(t, scalar))
    (staging / "model_variables.c").write_text(generate_source(t))
    rel += ["model_variables.h", "model_variables.c"]
    return sorted(set(rel))


def chain_code_source(t: FmuTable, staging: pathlib.Path) -> list[str]:
    """The robot's generated chain code (orchestrator/robot/codegen.py) for an FMU over a family adapter."""
    sys.path.insert(0, str(ROOT))
    from orchestrator.robot import codegen
    starts = {v.name: v.start for v in t.variables if v.start is not None}
    if codegen.FAMILY_HEADER.search("".join(p.read_text() for p in sorted(t.folder.glob("binding.[ch]")))) is None:
        return []
    model = codegen.model_of_table(starts, t.folder)
    # The rigid FMUs: M by composite bodies (equal to rounding; over the shipped rigid scenarios the outputs stay
    # within 1e-10 of the generic chain's, tests/robot/test_codegen.py); the flexible ones (their tables have K):
    # bit for bit the generic chain (M from the Jacobians), the flexible loops amplify any rounding difference.
    flexible = "K" in starts
    functions = codegen.FLEX_FMU if flexible else codegen.RIGID_FMU
    (staging / "rigid_chain_code.c").write_text(codegen.generate([("robot", model)] if model else [],
                                                                 functions=functions, crba_mass_matrix=not flexible))
    return ["rigid_chain_code.c"]


# ---- the object cache: one object per (compiler, flags, source and the headers it includes), shared by every FMU,
# FMI version and variant (the numerics of src_c/ are the same translation unit in all of them). The key hashes
# the compiler's --version, the flags, the source's name and the bytes of the source and of every project header it
# includes, transitively (both include forms, resolved as the compiler does: the including file's folder for "x",
# then the -I folders; a header not found there is the toolchain's, covered by its --version). Every #include line
# counts, also one inside #if 0 or a comment: a key may change for nothing, never stay for a change. A computed
# #include (a macro) or a flag that brings headers of its own (-I, -include, -isystem, --sysroot ...) makes the
# key the hash of the compiler's -E output instead, the folders' names taken out.
# So a changed source, header, flag or compiler is a new key; without -flto, objects compiled apart link into the
# same binary as one call. FMUBUILD_CACHE=DIR moves it, FMUBUILD_CACHE= (empty) turns it off.
CACHE = pathlib.Path(os.environ.get("FMUBUILD_CACHE", ROOT / "build" / "fmu-objects")) \
    if os.environ.get("FMUBUILD_CACHE", None) != "" else None
_COMPILER_IDS: dict[str, str] = {}


@dataclasses.dataclass(frozen=True)
class Target:
    platform: str
    cc: str
    flags: tuple[str, ...]
    ldflags: str
    binary: pathlib.Path


def _run(cmd: list[str]) -> tuple[int, str]:
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    return proc.returncode, proc.stdout.decode(errors="replace")


def _compiler_id(cc: str) -> str:
    if cc not in _COMPILER_IDS:
        code, out = _run([*shlex.split(cc), "--version"])
        _COMPILER_IDS[cc] = out if code == 0 else cc
    return _COMPILER_IDS[cc]


_HEADER_FLAGS = ("-I", "-i", "--include", "--sysroot", "-nostdinc")
_INCLUDE = re.compile(rb'^[ \t]*#[ \t]*include[ \t]*(?:"([^"\n]+)"|<([^>\n]+)>|(\S))', re.MULTILINE)


def _include_closure(source: pathlib.Path, folders: list[pathlib.Path]) -> list[tuple[str, bytes]] | None:
    """(name, bytes) of the source and of every header it includes from `folders`, transitively, in a fixed order;
    None for a computed #include. Names are relative to the folder a file was found in (the key must not depend on
    where the staging folder is)."""
    seen: dict[pathlib.Path, tuple[str, bytes]] = {}
    todo = [(source, source.name)]
    while todo:
        path, name = todo.pop()
        if path in seen:
            continue
        data = path.read_bytes()
        seen[path] = (name, data)
        for quoted, angled, other in _INCLUDE.findall(data):
            if other:
                return None
            header = (quoted or angled).decode()
            candidates = ([path.parent] if quoted else []) + folders
            for folder in candidates:
                found = (folder / header).resolve()
                if found.is_file():
                    base = next((f for f in folders if found.is_relative_to(f)), None)
                    if base is None:    # outside every folder (a "../" out of them): let the compiler say
                        return None
                    todo.append((found, found.relative_to(base).as_posix()))
                    break
    return sorted(seen.values())


def _object(target: Target, source: pathlib.Path, includes: list[str], sources_dir: pathlib.Path,
            tmp: pathlib.Path) -> pathlib.Path:
    """The object file of one source: from the cache, or compiled (and then stored)."""
    cc = shlex.split(target.cc)
    local = tmp / f"{target.platform}-{source.relative_to(sources_dir).as_posix().replace('/', '__')}.o"
    compile_cmd = [*cc, *target.flags, *includes, "-c", str(source), "-o", str(local)]
    if CACHE is None:
        key = None
    else:
        digest = hashlib.sha256()
        for part in (_compiler_id(target.cc), "\0".join(target.flags), source.relative_to(sources_dir).as_posix()):
            digest.update(part.encode() + b"\0")
        folders = [pathlib.Path(i[2:]).resolve() for i in includes]
        # flags that add headers from elsewhere (-I, -include, ...): only the preprocessed text knows them
        closure = None if any(f.startswith(_HEADER_FLAGS) for f in target.flags) else \
            _include_closure(source.resolve(), folders)
        if closure is not None:
            for name, data in closure:
                digest.update(name.encode() + b"\0" + hashlib.sha256(data).digest())
        else:
            code, text = _run([*cc, *target.flags, *includes, "-E", str(source)])
            for folder in folders:
                text = text.replace(str(folder), "@INCLUDE@")
            digest.update(b"-E\0" + text.encode())
            if code != 0:   # let the compiler report it
                digest = None
        key = digest.hexdigest() if digest is not None else None
        if key is not None:
            cached = CACHE / key[:2] / f"{key}.o"
            if cached.is_file():
                return cached
    code, out = _run(compile_cmd)
    if code != 0:
        raise CompileError(" ".join(compile_cmd) + "\n" + out)
    if out:
        sys.stderr.write(out)
    if key is not None:
        try:
            cached.parent.mkdir(parents=True, exist_ok=True)
            partial = cached.with_name(f"{key}.{os.getpid()}.partial")
            shutil.copyfile(local, partial)
            os.replace(partial, cached)   # atomic: a parallel build of the same object writes the same bytes
        except OSError:
            pass                          # a read-only tree: build without the cache
    return local


class CompileError(Exception):
    pass


def compile_binaries(targets: list[Target], sources_dir: pathlib.Path, sources: list[str], fmi_headers: str,
                     tmp: pathlib.Path) -> None:
    """Compiles every source for every platform (a few compilers at once, objects from the cache when they are
    there), then links each binary; any failure stops the build with the compiler's output."""
    import concurrent.futures
    includes = [f"-I{sources_dir}", f"-I{fmi_headers}"]
    c_files = [sources_dir / s for s in sources if s.endswith(".c")]
    work = [(t, c) for t in targets for c in c_files]
    failed = []
    with concurrent.futures.ThreadPoolExecutor(max_workers=max(2, len(targets))) as pool:
        futures = [pool.submit(_object, t, c, includes, sources_dir, tmp) for t, c in work]
        objects: dict[str, list[pathlib.Path]] = {t.platform: [] for t in targets}
        for (t, _), future in zip(work, futures):
            try:
                objects[t.platform].append(future.result())
            except CompileError as exc:
                sys.stderr.write(str(exc))
                failed.append(t.platform)
        if not failed:
            links = {t.platform: pool.submit(_run, [*shlex.split(t.cc), *t.flags, "-shared", "-o", str(t.binary),
                                                    *map(str, objects[t.platform]), *shlex.split(t.ldflags),
                                                    "-Wl,--no-undefined", "-lm"]) for t in targets}
            for platform, future in links.items():
                code, out = future.result()
                if code != 0:
                    sys.stderr.write(out)
                    failed.append(platform)
    if failed:
        raise SystemExit(f"fmubuild: compiling for {', '.join(dict.fromkeys(failed))} failed")


def build(name: str, fmi: int, out: pathlib.Path, compilers: dict[str, str], cflags: str, ldflags: str,
          fmi_headers: str, scalar: bool = False, table_dir: pathlib.Path | None = None) -> None:
    """compilers: platform tuple -> C compiler (one binary each). scalar: FMI 3 with scalar variables.
    table_dir: a generated table (orchestrator robot); default fmus/NAME."""
    table = load_table(table_dir or ROOT / "fmus" / name)
    if table.name != name:
        raise TableError(f"{table.folder}/variables.toml: [fmu] name is '{table.name}', expected '{name}'")
    if table.fmi3_only and fmi != 3:
        raise TableError(f"{table.folder}/variables.toml: an FMI 3-only FMU (fmi3_only, or network terminals) has "
                         f"no FMI {fmi} build")
    if scalar:   # another interface: another instantiation token
        table = dataclasses.replace(table, guid="{" + str(uuid.uuid5(uuid.NAMESPACE_URL, table.guid + ":scalar")) + "}")
    with tempfile.TemporaryDirectory() as tmp:
        unzip = pathlib.Path(tmp) / name
        sources_dir = unzip / "sources"
        sources = stage_sources(table, fmi, sources_dir, scalar)
        targets = []
        for platform, cc in compilers.items():
            binary_dir = unzip / "binaries" / platform_dir(fmi, platform)
            binary_dir.mkdir(parents=True)
            targets.append(Target(platform, cc, tuple(platform_flags(platform, cflags)), ldflags,
                                  binary_dir / f"{name}{PLATFORMS[platform][1]}"))
        objects = pathlib.Path(tmp) / "objects"
        objects.mkdir()
        compile_binaries(targets, sources_dir, sources, fmi_headers, objects)
        if fmi == 2:
            (unzip / "modelDescription.xml").write_text(model_description_fmi2(table, sources))
        else:
            (unzip / "modelDescription.xml").write_text(model_description_fmi3(table, scalar))
            (sources_dir / "buildDescription.xml").write_text(build_description_fmi3(table, sources))
            if table.terminals:
                (unzip / "terminalsAndIcons").mkdir()
                (unzip / "terminalsAndIcons" / "terminalsAndIcons.xml").write_text(terminals_and_icons(table))
                extra = unzip / "extra" / "org.fmi-standard.fmi-ls-bus"
                extra.mkdir(parents=True)
                (extra / "fmi-ls-manifest.xml").write_text(ls_bus_manifest(table))
        (unzip / "documentation").mkdir()
        (unzip / "documentation" / "index.html").write_text(documentation_html(table, fmi))
        out.parent.mkdir(parents=True, exist_ok=True)
        partial = out.with_name(out.name + ".partial")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
            for path in sorted(unzip.rglob("*")):
                if path.is_file():
                    archive.write(path, path.relative_to(unzip).as_posix())
        os.replace(partial, out)   # never leave a half-written archive under the final name


def parse_platform(text: str) -> tuple[str, str]:
    platform, _, cc = text.partition("=")
    if platform not in PLATFORMS or not cc:
        raise argparse.ArgumentTypeError(f"'{text}': expected TUPLE=COMPILER with TUPLE one of {sorted(PLATFORMS)}")
    return platform, cc


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--name", required=True)
    parser.add_argument("--fmi", type=int, choices=(2, 3), required=True)
    parser.add_argument("--out", type=pathlib.Path, required=True)
    parser.add_argument("--cc", default="gcc", help="compiler of the x86_64-linux binary when no --platform is given")
    parser.add_argument("--platform", action="append", type=parse_platform, default=[], metavar="TUPLE=CC",
                        help=f"build a binary for TUPLE ({', '.join(PLATFORMS)}) with compiler CC; repeatable")
    parser.add_argument("--cflags", default="-std=c99 -O2 -fPIC -Wall -Wextra -Wpedantic -Werror -fvisibility=hidden")
    parser.add_argument("--ldflags", default="")
    parser.add_argument("--fmi3-scalar", action="store_true",
                        help="FMI 3 with scalar variables q[1], q[2], ... (importers without array support)")
    parser.add_argument("--fmi-headers", required=True)
    parser.add_argument("--table", type=pathlib.Path, default=None,
                        help="folder of a generated variables.toml (+ binding.c/.h, README.md); default fmus/NAME")
    args = parser.parse_args(argv)
    try:
        compilers = dict(args.platform) or {HOST_PLATFORM: args.cc}
        if args.fmi3_scalar and args.fmi != 3:
            parser.error("--fmi3-scalar needs --fmi 3")
        build(args.name, args.fmi, args.out, compilers, args.cflags, args.ldflags, args.fmi_headers,
              args.fmi3_scalar, args.table)
    except TableError as exc:
        print(f"fmubuild: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
