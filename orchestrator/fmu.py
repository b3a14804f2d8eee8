"""Slave layer: an FMU file's description, and one running instance of it.

Two layers, as in fmpy: fmpy's FMU2Slave/FMU3Slave hold the ctypes signatures
(declared once, by fmpy); `FmuSlave` on top gives get/set by scalar name
(FMI 3 arrays flattened to `q[1]`-style names) and precomputed `IoBlock`s
for the stepping loop: one raw C call per block, no per-step allocation.

fmpy is imported in the functions that use it (~0.6 s: `orchestrator --help` and the modules that only need
the names below do not pay it).
"""
from __future__ import annotations

import ctypes
import itertools
import re
import sys
import tempfile
import threading
import zipfile
from collections import deque
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Callable, Sequence

from . import archive
from ._clib import fmi2_formatting_logger, forget_logger
from .errors import FmuCallError, FmuError

REAL, INT, BOOL, STRING = "real", "int", "bool", "string"        # FMI 2 Real/Integer/Boolean/String, FMI 3 same
FLOAT32, BINARY, ENUM, CLOCK = "float32", "binary", "enum", "clock"
INT8, UINT8, INT16, UINT16, UINT32, INT64, UINT64 = "int8", "uint8", "int16", "uint16", "uint32", "int64", "uint64"
_KINDS = {"Real": REAL, "Float64": REAL, "Integer": INT, "Int32": INT, "Enumeration": ENUM, "Boolean": BOOL,
          "String": STRING, "Float32": FLOAT32, "Int8": INT8, "UInt8": UINT8, "Int16": INT16, "UInt16": UINT16,
          "UInt32": UINT32, "Int64": INT64, "UInt64": UINT64, "Binary": BINARY, "Clock": CLOCK}
INTEGER_KINDS = {INT8: (-2**7, 2**7 - 1), UINT8: (0, 2**8 - 1), INT16: (-2**15, 2**15 - 1), UINT16: (0, 2**16 - 1),
                 INT: (-2**31, 2**31 - 1), UINT32: (0, 2**32 - 1), INT64: (-2**63, 2**63 - 1),
                 UINT64: (0, 2**64 - 1)}        # the C type's range (ENUM: Int32 in FMI 2, Int64 in FMI 3)
FLOAT_KINDS = (REAL, FLOAT32)
MOVABLE_KINDS = (REAL, FLOAT32, *INTEGER_KINDS, ENUM, BOOL, STRING, BINARY)   # every kind but clocks
TYPE_NAMES = {REAL: "Float64/Real", FLOAT32: "Float32", INT: "Int32/Integer", ENUM: "Enumeration",
              BOOL: "Boolean", STRING: "String", BINARY: "Binary", CLOCK: "Clock",
              **{k: k.replace("uint", "UInt").replace("int", "Int") for k in (INT8, UINT8, INT16, UINT16, UINT32,
                                                                              INT64, UINT64)}}
STEP_TERMINATED = -1  # stepper status: the FMU asked to terminate (FMI 3)
LEVELS = {0: "info", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}   # fmi2Status/fmi3Status
LOG_NAME = "fmu.log"


class FmuMessages:
    """The log messages of a run's FMUs: on stderr as they happen (`[instance] warning: text`; warnings and
    worse by default, also info with console="info", nothing with console=None), every one into a log
    file, and counted per instance and level (summary.json `fmu_messages`)."""

    def __init__(self, console: str | None = "warning", stream=None):
        if console not in (None, "info", "warning"):
            raise ValueError(f"console must be None, 'info' or 'warning', got {console!r}")
        self.console, self.stream = console, stream
        self.counts: dict[str, dict[str, int]] = {}
        self._file = None

    @property
    def wants_info(self) -> bool:
        """Instantiate with loggingOn (FMUs then also send their info/debug messages)."""
        return self.console == "info"

    def open_log(self, path: Path, append: bool = False) -> None:
        self._file = open(path, "a" if append else "w", encoding="utf-8")

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def emit(self, instance: str, status: int, category: str, text: str) -> None:
        level = LEVELS.get(status, f"status {status}")
        per_instance = self.counts.setdefault(instance, {})
        per_instance[level] = per_instance.get(level, 0) + 1
        line = f"[{instance}] {level}: {text}"
        if self._file is not None:
            self._file.write(f"{line}  ({category})\n" if category else line + "\n")
            self._file.flush()
        if self.console is not None and (status >= 1 or self.console == "info"):
            stream = self.stream if self.stream is not None else sys.stderr
            stream.write(line + "\n")
            stream.flush()

    def summary(self) -> dict[str, dict[str, int]]:
        return {name: dict(sorted(levels.items())) for name, levels in self.counts.items()}


@dataclass(frozen=True)
class Variable:
    """One scalar of an FMU (an element of an FMI 3 array counts as one scalar)."""
    name: str            # scalar name, e.g. "q[1]"
    kind: str            # REAL, INT, BOOL, STRING, or the FMI type name if unsupported
    causality: str
    variability: str
    vr: int
    index: int = 0       # element index inside the FMI 3 array (0 for scalars)
    size: int = 1        # number of elements of the array holding it
    unit: str | None = None
    start: float | int | bool | str | None = None
    description: str = ""
    initial: str | None = None
    minimum: float | int | None = None   # declared min/max (numbers only)
    maximum: float | int | None = None
    clocks: tuple[int, ...] = ()         # FMI 3: value references of the clocks it belongs to


@dataclass(frozen=True)
class FmuDescription:
    """What the orchestrator needs from a modelDescription.xml, read once per file."""
    path: Path
    model_identifier: str
    fmi_version: int
    guid: str
    variables: dict[str, Variable]
    feedthrough: dict[str, frozenset[str]]   # output name -> input names it depends on directly
    default_step: float | None = None
    model_name: str = ""
    fmi_version_text: str = ""
    array_names: dict[str, tuple[str, ...]] = field(default_factory=dict)  # "q" -> ("q[1]", ...)
    can_serialize: bool = False              # canSerializeFMUstate (FMI 2) / canSerializeFMUState (FMI 3)

    def with_causality(self, causality: str) -> list[Variable]:
        return [v for v in self.variables.values() if v.causality == causality]

    def expand(self, name: str) -> tuple[str, ...] | None:
        """Scalar names for `name`: itself, or all elements if it names a vector."""
        if name in self.variables:
            return (name,)
        return self.array_names.get(name)

    @property
    def has_feedthrough(self) -> bool:
        return any(self.feedthrough.values())


# ---------------------------------------------------------------- description

def _parse_start(text: str | None, kind: str, count: int) -> list:
    if text is None:
        return [None] * count
    if isinstance(text, (bytes, bytearray)):
        return [bytes(text)] * count
    parts = text.split() if count > 1 or kind not in (STRING, BINARY) else [text]
    if kind in FLOAT_KINDS:
        values = [float(p) for p in parts]
    elif kind in INTEGER_KINDS or kind == ENUM:
        values = [int(p) for p in parts]
    elif kind == BOOL:
        values = [p.lower() in ("true", "1") for p in parts]
    elif kind == BINARY:
        values = [bytes.fromhex(p) for p in parts]
    else:
        values = parts
    if len(values) == 1 and count > 1:
        values = values * count
    return values


def _array_size(variable, by_vr: dict, structural: dict | None = None) -> list[int]:
    sizes = []
    for dim in variable.dimensions:
        if dim.start is not None:
            sizes.append(int(dim.start))
        elif structural and by_vr[dim.valueReference].name in structural:    # a structural parameter set
            sizes.append(int(structural[by_vr[dim.valueReference].name]))
        else:
            sizes.append(int(by_vr[dim.valueReference].start))
    return sizes


def _scalar_names(base: str, sizes: list[int]) -> list[str]:
    if not sizes:
        return [base]
    indices = [()]
    for n in sizes:
        indices = [idx + (i,) for idx in indices for i in range(1, n + 1)]
    return [f"{base}[{','.join(map(str, idx))}]" for idx in indices]


def _variables(md, structural: dict | None = None) -> tuple[dict[str, Variable], dict[str, tuple[str, ...]],
                                                            dict[str, list[str]]]:
    by_vr = {v.valueReference: v for v in md.modelVariables}
    scalars: dict[str, Variable] = {}
    arrays: dict[str, tuple[str, ...]] = {}
    names_of: dict[str, list[str]] = {}
    for mv in md.modelVariables:
        kind = _KINDS.get(mv.type, mv.type)
        sizes = _array_size(mv, by_vr, structural) if mv.dimensions else []
        names = _scalar_names(mv.name, sizes)
        starts = _parse_start(mv.start, kind, len(names)) if kind in MOVABLE_KINDS else [None] * len(names)
        unit = mv.unit or (mv.declaredType.unit if mv.declaredType is not None else None)
        minimum, maximum = _declared_bound(mv, "min", kind), _declared_bound(mv, "max", kind)
        for i, name in enumerate(names):
            scalars[name] = Variable(name, kind, mv.causality, mv.variability, mv.valueReference, i,
                                     len(names), unit, starts[i], mv.description or "", mv.initial,
                                     minimum, maximum,
                                     tuple(c.valueReference for c in getattr(mv, "clocks", None) or ()))
        if sizes:
            arrays[mv.name] = tuple(names)
        names_of[mv.name] = names
    return scalars, arrays, names_of


def _declared_bound(mv, attribute: str, kind: str):
    """min or max of a variable (or of its declared type), as a number; None if not declared."""
    text = getattr(mv, attribute, None)
    if text is None and mv.declaredType is not None:
        text = getattr(mv.declaredType, attribute, None)
    if text is None or kind not in (*FLOAT_KINDS, *INTEGER_KINDS, ENUM):
        return None
    try:
        return float(text) if kind in FLOAT_KINDS else int(text)
    except (TypeError, ValueError):
        return None


def _feedthrough(md, variables: dict[str, Variable], names_of: dict[str, list[str]]) -> dict[str, frozenset[str]]:
    inputs = [v.name for v in variables.values() if v.causality == "input"]
    result = {v.name: frozenset() for v in variables.values() if v.causality == "output"}
    for unknown in md.outputs:
        if unknown.dependencies is None:        # FMI: no attribute = depends on every input
            deps = frozenset(inputs)
        else:
            deps = frozenset(n for dep in unknown.dependencies
                             for n in names_of[dep.name] if variables[n].causality == "input")
        for name in names_of[unknown.variable.name]:
            result[name] = deps
    return result


def _indexed_groups(variables: dict[str, Variable]) -> dict[str, tuple[str, ...]]:
    """FMI 2 vectors: 'q[1]', 'q[2]' ... grouped under 'q', in index order."""
    groups: dict[str, list[tuple[int, str]]] = {}
    for name in variables:
        match = re.fullmatch(r"(.+)\[(\d+)\]", name)
        if match and match.group(1) not in variables:
            groups.setdefault(match.group(1), []).append((int(match.group(2)), name))
    return {base: tuple(n for _, n in sorted(items)) for base, items in groups.items()}


def _read_confined(path: Path):
    """fmpy's ModelDescription of an FMU archive, read within the limits of orchestrator/archive.py."""
    import fmpy
    where = f"FMU file '{path}'"
    try:
        data = archive.read_member(path, "modelDescription.xml")   # checks every member of the archive first
    except archive.ArchiveError as e:
        detail = e.reason if e.where == str(path) else f"{e.where}: {e.reason}"
        raise FmuError(where, f"cannot read modelDescription.xml ({detail})") from None
    try:
        archive.check_xml_document(data, "modelDescription.xml")
        with tempfile.TemporaryDirectory(prefix="orchestrator-md-") as folder:
            xml = Path(folder) / "modelDescription.xml"
            xml.write_bytes(data)
            md = fmpy.read_model_description(str(xml), validate=False)
        archive.check_model_description(md, "modelDescription.xml")
        if md.coSimulation is not None:
            archive.check_model_identifier(md.coSimulation.modelIdentifier, "modelDescription.xml")
    except archive.ArchiveError as e:
        reason = e.reason if e.where == str(path) else f"{e.where}: {e.reason}"
        raise FmuError(where, reason) from None
    return md


@lru_cache(maxsize=64)
def _cached_description(path: Path, mtime: float, structural: tuple = ()) -> FmuDescription:
    try:
        md = _read_confined(path)
    except FmuError:
        raise
    except (zipfile.BadZipFile, KeyError, OSError, ValueError) as e:
        raise FmuError(f"FMU file '{path}'", f"cannot read modelDescription.xml ({e})") from e
    except Exception as e:  # fmpy and lxml raise plain Exception subclasses: translate, never swallow
        raise FmuError(f"FMU file '{path}'", f"invalid modelDescription.xml ({e})") from e
    if md.coSimulation is None:
        raise FmuError(f"FMU file '{path}'", "does not support Co-Simulation")
    variables, arrays, names_of = _variables(md, dict(structural))
    arrays = {**_indexed_groups(variables), **arrays}
    major = md.fmiMajorVersion
    if major not in (2, 3):
        raise FmuError(f"FMU file '{path}'", f"FMI {md.fmiVersion} is not supported (FMI 2 or 3 only)")
    step = md.defaultExperiment.stepSize if md.defaultExperiment is not None else None
    return FmuDescription(
        path=path, model_identifier=md.coSimulation.modelIdentifier, fmi_version=major,
        guid=md.guid if major == 2 else md.instantiationToken, variables=variables,
        feedthrough=_feedthrough(md, variables, names_of),
        default_step=float(step) if step is not None else None, model_name=md.modelName or "",
        fmi_version_text=md.fmiVersion, array_names=arrays,
        can_serialize=bool(md.coSimulation.canSerializeFMUstate and md.coSimulation.canGetAndSetFMUstate))


def read_description(path: str | Path, structural: dict | None = None) -> FmuDescription:
    """Read (once per file and modification time) the description of an FMU file; `structural`: values of FMI 3
    structural parameters that size arrays (e.g. {"n": 4}), the arrays then have these sizes."""
    path = Path(path).resolve()
    if not path.is_file():
        raise FmuError(f"FMU file '{path}'", "not found")
    return _cached_description(path, path.stat().st_mtime, tuple(sorted((structural or {}).items())))


def structural_sizes(description: FmuDescription, parameters: dict) -> dict:
    """The parameters given that are FMI 3 structural parameters (integers: they may size arrays)."""
    return {k: v for k, v in parameters.items() if isinstance(v, int) and not isinstance(v, bool)
            and (var := description.variables.get(k)) is not None and var.causality == "structuralParameter"}


# ---------------------------------------------------------------- running instance

@dataclass
class IoBlock:
    """Values of some scalars of one kind, moved by one C call (`transfer()` -> status)."""
    names: tuple[str, ...]
    kind: str
    values: object                 # ctypes array (or list for fake slaves)
    offsets: tuple[int, ...]       # where each name's value sits in `values`
    transfer: Callable[[], int]    # get (outputs) or set (inputs) the whole block
    function: str                  # FMI function name, for error messages


class _UnpackedArchives:
    """Each FMU archive is unpacked once and shared by all its instances (reference-counted), so the dynamic
    loader maps one copy of its binary however many robots use it; removed when the last instance closes."""

    def __init__(self):
        self._lock = threading.Lock()
        self._dirs: dict[Path, tuple[str, int]] = {}

    def acquire(self, path: Path) -> str:
        key = Path(path).resolve()
        with self._lock:
            directory, users = self._dirs.get(key, (None, 0))
            if directory is None:   # confined, size-limited unpacking (orchestrator/archive.py)
                try:
                    directory = str(archive.extract(key, prefix="orchestrator-fmu-", keep=archive.loadable_member))
                except archive.ArchiveError as e:
                    raise FmuError(f"FMU file '{key}'", e.reason) from None
            self._dirs[key] = (directory, users + 1)
            return directory

    def release(self, path: Path) -> None:
        key = Path(path).resolve()
        with self._lock:
            directory, users = self._dirs.pop(key, (None, 0))
            if users > 1:
                self._dirs[key] = (directory, users - 1)
            elif directory:
                archive.remove(directory)


_UNPACKED = _UnpackedArchives()
_ENVIRONMENTS = itertools.count(1)     # FMI 2 componentEnvironment of each instance (tells the log apart)


class FmuLoading:
    """Loading an instance: the FMU archive unpacked (shared by its instances), its binary loaded through fmpy's
    FMU2Slave/FMU3Slave, instantiated with a logger (FMI 2: printf arguments formatted in C, _clib), freed."""

    def __init__(self, description: FmuDescription, instance_name: str, log: FmuMessages | None = None):
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave
        self.description = description
        self.instance_name = instance_name
        self.log = log
        self.messages: deque[str] = deque(maxlen=8)       # warnings and worse (error messages)
        self.last_any_message = ""                          # of any level (a termination's reason)
        self._unzip_dir = _UNPACKED.acquire(description.path)
        cls = FMU2Slave if description.fmi_version == 2 else FMU3Slave
        try:   # only binaries/<platform>/<modelIdentifier> of the unpacked copy is ever loaded
            library = archive.binary_path(self._unzip_dir, description.model_identifier, description.fmi_version,
                                          f"FMU file '{description.path}'")
            self.fmu = cls(guid=description.guid, unzipDirectory=self._unzip_dir, libraryPath=str(library),
                           modelIdentifier=description.model_identifier, instanceName=instance_name)
        except archive.ArchiveError as e:
            _UNPACKED.release(description.path)
            self._unzip_dir = None
            raise FmuError(f"instance '{instance_name}' ({description.path.name})", e.reason) from None
        except Exception as e:  # fmpy raises plain Exception for a missing/unloadable binary
            _UNPACKED.release(description.path)
            self._unzip_dir = None
            raise FmuError(f"instance '{instance_name}' ({description.path.name})",
                           f"cannot load the FMU binary ({e})") from e
        self._instantiated = False
        self._keep: list = []      # ctypes objects referenced by C (kept alive)
        self.event_mode = False    # FMI 3: instantiated with eventModeUsed (set by a plug-in, e.g. LS-BUS)

    # ----- logging

    def _log(self, status: int, category: bytes | None, message: bytes | None) -> None:
        text = (message or b"").decode("utf-8", "replace")
        self.last_any_message = text
        if status >= 1:
            self.messages.append(text)
        if self.log is not None:
            self.log.emit(self.instance_name, status, (category or b"").decode("utf-8", "replace"), text)

    def last_message(self) -> str:
        return self.messages[-1] if self.messages else ""

    def _error(self, function: str, status: int, time=None, step=None) -> FmuCallError:
        return FmuCallError(self.instance_name, function, status, self.last_message(), time, step)

    # ----- instance

    def instantiate(self) -> None:
        from fmpy import calloc, free
        from fmpy import fmi2
        logging_on = self.log is not None and self.log.wants_info
        try:
            if self.description.fmi_version == 2:
                callbacks = fmi2.fmi2CallbackFunctions()
                self._log_environment = next(_ENVIRONMENTS)
                proxy = fmi2_formatting_logger(self._log_environment, self._log)   # printf arguments formatted
                if proxy is not None:
                    callbacks.logger = ctypes.cast(proxy, fmi2.fmi2CallbackLoggerTYPE)
                    callbacks.componentEnvironment = self._log_environment
                else:
                    callbacks.logger = fmi2.fmi2CallbackLoggerTYPE(
                        lambda env, name, status, category, message: self._log(status, category, message))
                callbacks.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(calloc)
                callbacks.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(free)
                self._keep.append(callbacks)
                self.fmu.instantiate(callbacks=callbacks, loggingOn=logging_on)
            else:
                self.fmu.instantiate(loggingOn=logging_on, eventModeUsed=self.event_mode,
                                     logMessage=lambda env, status, category, message:
                                     self._log(status, category, message))
        except Exception as e:  # fmpy raises plain Exception when instantiation returns NULL
            raise FmuError(f"instance '{self.instance_name}'", f"instantiation failed ({e}) {self.last_message()}".strip()) from e
        self._instantiated = True

    def close(self) -> None:
        """Free the instance and the unpacked files; safe to call twice."""
        if self._instantiated:
            self._instantiated = False
            self.fmu.freeInstance()
        if getattr(self, "_log_environment", None):
            forget_logger(self._log_environment)
        if self._unzip_dir:
            _UNPACKED.release(self.description.path)
            self._unzip_dir = None


class ValueAccess:
    """Values of a loaded instance: slow by name (parameters, tests, tools), fast through IoBlocks."""

    # ----- slow access by name (parameters, tests, tools)

    def _vars(self, names: Sequence[str]) -> list[Variable]:
        missing = [n for n in names if n not in self.description.variables]
        if missing:
            raise FmuError(f"instance '{self.instance_name}'", f"no variable named {missing[0]!r}")
        return [self.description.variables[n] for n in names]

    def get(self, name: str):
        block = self.io_block([name], for_input=False)
        status = block.transfer()
        if status > 1:
            raise self._error(block.function, status)
        return block.values[block.offsets[0]]

    def set_values(self, values: dict[str, float | int | bool]) -> None:
        """Set scalars by name (arrays: the other elements keep their start values)."""
        by_kind: dict[str, list[str]] = {}
        for var in self._vars(list(values)):
            by_kind.setdefault(var.kind, []).append(var.name)
        for kind, names in by_kind.items():
            block = self.io_block(names, for_input=True)
            for name, offset in zip(names, block.offsets):
                block.values[offset] = values[name]
            status = block.transfer()
            if status > 1:
                raise self._error(block.function, status)

    # ----- fast access

    def io_block(self, names: Sequence[str], for_input: bool) -> IoBlock:
        """A block moving `names` (all of one kind) with one C call per transfer.

        FMI 3 arrays move whole: an input block holds every element, initialised
        from the start values, so elements nobody drives keep them.
        """
        variables = self._vars(names)
        kinds = {v.kind for v in variables}
        if len(kinds) != 1 or next(iter(kinds)) not in MOVABLE_KINDS:
            unsupported = sorted(v.name for v in variables if v.kind not in MOVABLE_KINDS)
            reason = f"'{unsupported[0]}' is a Clock: clocks are not supported" if unsupported else \
                f"cannot move variables of types {sorted(kinds)} in one block"
            raise FmuError(f"instance '{self.instance_name}'", reason)
        kind = kinds.pop()
        vrs, offsets, total = block_layout(self.description, names)
        base = {vr: offset for vr, offset in zip(vrs, _array_starts(self.description, vrs))}
        version = self.description.fmi_version
        values = value_array(kind, version, total)
        if for_input:
            for vr in vrs:
                elements = [v for v in self.description.variables.values() if v.vr == vr]
                for element in elements:
                    if element.start is not None:
                        values[base[vr] + element.index] = element.start
        vr_array = (ctypes.c_uint * len(vrs))(*vrs)
        function = function_name(kind, version, "Set" if for_input else "Get")
        raw = getattr(self.fmu.dll, function)
        component = self.fmu.component
        nvr = len(vrs)
        if kind in (STRING, BINARY):
            if kind == STRING:
                arrays = (values.array,) if version == 2 else (values.array, total)
            else:      # our own view of the binary arrays (void* values) for this instance's function object
                raw.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint), ctypes.c_size_t,
                                ctypes.POINTER(ctypes.c_size_t), ctypes.POINTER(ctypes.c_void_p), ctypes.c_size_t]
                arrays = (values.sizes, values.pointers, total)

            def transfer(raw=raw, component=component, vr_array=vr_array, nvr=nvr, arrays=arrays):
                return raw(component, vr_array, nvr, *arrays)
            return IoBlock(tuple(names), kind, values, offsets, transfer, function)
        if version == 2:
            def transfer(raw=raw, component=component, vr_array=vr_array, nvr=nvr, values=values):
                return raw(component, vr_array, nvr, values)
        else:
            def transfer(raw=raw, component=component, vr_array=vr_array, nvr=nvr, values=values, total=total):
                return raw(component, vr_array, nvr, values, total)
        return IoBlock(tuple(names), kind, values, offsets, transfer, function)


class FmuState:
    """The state of an instance in FMI terms: set up, initialization mode, stepping (doStep bound once), the end
    an FMU may ask for, termination; FMI errors with the instance's last message."""

    def _call(self, function: str, *args, time=None):
        from fmpy.fmi1 import FMICallException
        try:
            return getattr(self.fmu, function)(*args)
        except FMICallException as e:
            raise self._error(e.function, e.status, time) from e

    def setup(self, start_time: float, stop_time: float | None) -> None:
        if self.description.fmi_version == 2:
            self._call("setupExperiment", None, start_time, stop_time)
        self._start_time, self._stop_time = start_time, stop_time

    def enter_initialization(self) -> None:
        if self.description.fmi_version == 2:
            self._call("enterInitializationMode")
        else:
            self._call("enterInitializationMode", None, self._start_time, self._stop_time)

    def exit_initialization(self) -> None:
        self._call("exitInitializationMode")

    def terminate(self) -> None:
        if self._instantiated:
            self._call("terminate")

    # ----- stepping

    def stepper(self) -> Callable[[float, float], int]:
        """doStep(t, h) -> status, bound once (STEP_TERMINATED if an FMI 3 FMU asks to stop)."""
        component = self.fmu.component
        if self.description.fmi_version == 2:
            raw = self.fmu.dll.fmi2DoStep

            def step(t, h, raw=raw, component=component):
                return raw(component, t, h, 1)
            return step
        raw = self.fmu.dll.fmi3DoStep
        flags = [ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool()]
        last = ctypes.c_double()
        refs = [ctypes.byref(f) for f in flags] + [ctypes.byref(last)]
        self._keep.append((flags, last, refs))
        terminate = flags[1]

        def step(t, h, raw=raw, component=component, e=refs[0], s=refs[1], r=refs[2], l=refs[3]):
            status = raw(component, t, h, True, e, s, r, l)
            if status <= 2 and terminate.value:
                return STEP_TERMINATED
            return status
        return step

    def terminated_at(self, status: int, t: float, h: float) -> float | None:
        """If a doStep(t, h) status means the FMU asked to end the simulation: the time its results are
        valid for (FMI 3 terminateSimulation: t + h; FMI 2 fmi2Discard with fmi2Terminated: its
        fmi2LastSuccessfulTime); otherwise None."""
        if status == STEP_TERMINATED:
            return t + h
        if status != 2 or self.description.fmi_version != 2:
            return None
        from fmpy.fmi2 import fmi2Boolean, fmi2Real
        flag, last = fmi2Boolean(), fmi2Real()
        dll, component = self.fmu.dll, self.fmu.component
        if dll.fmi2GetBooleanStatus(component, 3, ctypes.byref(flag)) > 1 or not flag.value:   # fmi2Terminated
            return None
        if dll.fmi2GetRealStatus(component, 2, ctypes.byref(last)) > 1:                     # fmi2LastSuccessfulTime
            return t
        return float(last.value)

    # ----- checkpoints (orchestrator/checkpoint.py)

    def save_state(self) -> bytes:
        """The instance's state, serialized by the FMU (fmi2SerializeFMUstate / fmi3SerializeFMUState)."""
        v2 = self.description.fmi_version == 2
        state = self._call("getFMUstate" if v2 else "getFMUState")
        try:
            return bytes(self._call("serializeFMUstate" if v2 else "serializeFMUState", state))
        finally:
            self._call("freeFMUstate" if v2 else "freeFMUState", state)

    def restore_state(self, data: bytes) -> None:
        """Back to a state save_state gave (the FMU checks it on deserialization: issue 14)."""
        v2 = self.description.fmi_version == 2
        state = self._call("deSerializeFMUstate" if v2 else "deserializeFMUState", bytes(data))
        try:
            self._call("setFMUstate" if v2 else "setFMUState", state)
        finally:
            self._call("freeFMUstate" if v2 else "freeFMUState", state)

    @property
    def step_function(self) -> str:
        return "fmi2DoStep" if self.description.fmi_version == 2 else "fmi3DoStep"

    def error(self, function: str, status: int, time=None, step=None) -> FmuCallError:
        if status == STEP_TERMINATED:
            return FmuCallError(self.instance_name, function, 0,
                                "the FMU requested termination " + self.last_message(), time, step)
        return self._error(function, status, time, step)


class FmuSlave(FmuLoading, ValueAccess, FmuState):
    """One instance of an FMU, driven through fmpy's low-level slave classes: loading (FmuLoading), value access
    (ValueAccess), its state (FmuState); the three parts share its attributes (description, instance_name, fmu:
    fmpy's slave, log, messages)."""


def block_layout(description: FmuDescription, names: Sequence[str]) -> tuple[list[int], tuple[int, ...], int]:
    """(value references, offset of each name in the value array, number of values) of a block.

    FMI 2: one value per reference.  FMI 3: an array reference moves all its elements.
    """
    variables = [description.variables[n] for n in names]
    vrs: list[int] = []
    base: dict[int, int] = {}
    total = 0
    for v in variables:
        if v.vr not in base:
            base[v.vr] = total
            vrs.append(v.vr)
            total += v.size
    return vrs, tuple(base[v.vr] + v.index for v in variables), total


def _array_starts(description: FmuDescription, vrs: list[int]) -> list[int]:
    sizes = {v.vr: v.size for v in description.variables.values()}
    starts, total = [], 0
    for vr in vrs:
        starts.append(total)
        total += sizes[vr]
    return starts


_CTYPES = {REAL: ctypes.c_double, FLOAT32: ctypes.c_float, INT8: ctypes.c_int8, UINT8: ctypes.c_uint8,
           INT16: ctypes.c_int16, UINT16: ctypes.c_uint16, INT: ctypes.c_int32, UINT32: ctypes.c_uint32,
           INT64: ctypes.c_int64, UINT64: ctypes.c_uint64}


def _ctype(kind: str, version: int):
    if kind in _CTYPES:
        return _CTYPES[kind]
    if kind == ENUM:
        return ctypes.c_int32 if version == 2 else ctypes.c_int64     # FMI 3: the Int64 functions
    return ctypes.c_int if version == 2 else ctypes.c_bool


def function_name(kind: str, version: int, verb: str) -> str:
    names = {2: {REAL: "Real", INT: "Integer", ENUM: "Integer", BOOL: "Boolean", STRING: "String"},
             3: {REAL: "Float64", FLOAT32: "Float32", INT8: "Int8", UINT8: "UInt8", INT16: "Int16",
                 UINT16: "UInt16", INT: "Int32", UINT32: "UInt32", INT64: "Int64", UINT64: "UInt64",
                 ENUM: "Int64", BOOL: "Boolean", STRING: "String", BINARY: "Binary"}}
    return f"fmi{version}{verb}{names[version][kind]}"


class TextValues:
    """String values of a block: a C array of char* (what FMI moves) seen as Python str."""

    def __init__(self, count: int):
        self.array = (ctypes.c_char_p * count)()
        self._keep = [b""] * count           # the bytes the pointers of set values point into

    def __len__(self) -> int:
        return len(self.array)

    def __getitem__(self, i: int) -> str:
        raw = self.array[i]
        return raw.decode("utf-8", "replace") if raw is not None else ""

    def __setitem__(self, i: int, value) -> None:
        data = value.encode("utf-8") if isinstance(value, str) else bytes(value)
        self._keep[i] = data
        self.array[i] = data


class BinaryValues:
    """Binary values of a block: pointers and sizes (what fmi3Get/SetBinary move) seen as Python bytes."""

    def __init__(self, count: int):
        self.pointers = (ctypes.c_void_p * count)()
        self.sizes = (ctypes.c_size_t * count)()
        self._keep: list = [None] * count

    def __len__(self) -> int:
        return len(self.pointers)

    def __getitem__(self, i: int) -> bytes:
        pointer, size = self.pointers[i], self.sizes[i]
        return ctypes.string_at(pointer, size) if pointer and size else b""

    def __setitem__(self, i: int, value) -> None:
        data = bytes.fromhex(value) if isinstance(value, str) else bytes(value)
        buffer = ctypes.create_string_buffer(data, max(1, len(data)))
        self._keep[i] = buffer
        self.pointers[i] = ctypes.addressof(buffer)
        self.sizes[i] = len(data)


def value_array(kind: str, version: int, count: int):
    """The value storage of a block: a ctypes array of the FMI type, or Text/BinaryValues."""
    if kind == STRING:
        return TextValues(count)
    if kind == BINARY:
        return BinaryValues(count)
    return (_ctype(kind, version) * count)()

