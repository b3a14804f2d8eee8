"""Slave layer: an FMU file's description, and one running instance of it.

Two layers, as in fmpy: fmpy's FMU2Slave/FMU3Slave hold the ctypes signatures
(declared once, by fmpy); `FmuSlave` on top gives get/set by scalar name
(FMI 3 arrays flattened to `q[1]`-style names) and precomputed `IoBlock`s
for the stepping loop: one raw C call per block, no per-step allocation.
"""
from __future__ import annotations

import ctypes
import threading
import zipfile
from collections import deque
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Callable, Sequence

from . import archive
from .errors import FmuCallError, FmuError

REAL, INT, BOOL, STRING = "real", "int", "bool", "string"
_KINDS = {"Real": REAL, "Float64": REAL, "Integer": INT, "Int32": INT, "Enumeration": INT,
          "Boolean": BOOL, "String": STRING}
STEP_TERMINATED = -1  # stepper status: the FMU asked to terminate (FMI 3)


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
    parts = text.split() if count > 1 or kind != STRING else [text]
    if kind == REAL:
        values = [float(p) for p in parts]
    elif kind == INT:
        values = [int(p) for p in parts]
    elif kind == BOOL:
        values = [p.lower() in ("true", "1") for p in parts]
    else:
        values = parts
    if len(values) == 1 and count > 1:
        values = values * count
    return values


def _array_size(variable, by_vr: dict) -> list[int]:
    sizes = []
    for dim in variable.dimensions:
        if dim.start is not None:
            sizes.append(int(dim.start))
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


def _variables(md) -> tuple[dict[str, Variable], dict[str, tuple[str, ...]], dict[str, list[str]]]:
    by_vr = {v.valueReference: v for v in md.modelVariables}
    scalars: dict[str, Variable] = {}
    arrays: dict[str, tuple[str, ...]] = {}
    names_of: dict[str, list[str]] = {}
    for mv in md.modelVariables:
        kind = _KINDS.get(mv.type, mv.type)
        sizes = _array_size(mv, by_vr) if mv.dimensions else []
        names = _scalar_names(mv.name, sizes)
        starts = _parse_start(mv.start, kind, len(names)) if kind in (REAL, INT, BOOL, STRING) else [None] * len(names)
        unit = mv.unit or (mv.declaredType.unit if mv.declaredType is not None else None)
        for i, name in enumerate(names):
            scalars[name] = Variable(name, kind, mv.causality, mv.variability, mv.valueReference, i,
                                     len(names), unit, starts[i], mv.description or "", mv.initial)
        if sizes:
            arrays[mv.name] = tuple(names)
        names_of[mv.name] = names
    return scalars, arrays, names_of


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
    import re
    groups: dict[str, list[tuple[int, str]]] = {}
    for name in variables:
        match = re.fullmatch(r"(.+)\[(\d+)\]", name)
        if match and match.group(1) not in variables:
            groups.setdefault(match.group(1), []).append((int(match.group(2)), name))
    return {base: tuple(n for _, n in sorted(items)) for base, items in groups.items()}


def _read_confined(path: Path):
    """fmpy's ModelDescription of an FMU archive, read within the limits of orchestrator/archive.py."""
    import tempfile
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
def _cached_description(path: Path, mtime: float) -> FmuDescription:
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
    variables, arrays, names_of = _variables(md)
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
        fmi_version_text=md.fmiVersion, array_names=arrays)


def read_description(path: str | Path) -> FmuDescription:
    """Read (once per file and modification time) the description of an FMU file."""
    path = Path(path).resolve()
    if not path.is_file():
        raise FmuError(f"FMU file '{path}'", "not found")
    return _cached_description(path, path.stat().st_mtime)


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
                    directory = str(archive.extract(key, prefix="orchestrator-fmu-"))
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


class FmuSlave:
    """One instance of an FMU, driven through fmpy's low-level slave classes."""

    def __init__(self, description: FmuDescription, instance_name: str):
        import fmpy
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave
        self.description = description
        self.instance_name = instance_name
        self.messages: deque[str] = deque(maxlen=8)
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

    # ----- logging

    def _log(self, status: int, category: bytes | None, message: bytes | None) -> None:
        text = (message or b"").decode("utf-8", "replace")
        if status >= 1:
            self.messages.append(text)

    def last_message(self) -> str:
        return self.messages[-1] if self.messages else ""

    def _error(self, function: str, status: int, time=None, step=None) -> FmuCallError:
        return FmuCallError(self.instance_name, function, status, self.last_message(), time, step)

    # ----- life cycle

    def instantiate(self) -> None:
        from fmpy import calloc, free
        from fmpy import fmi2, fmi3
        try:
            if self.description.fmi_version == 2:
                callbacks = fmi2.fmi2CallbackFunctions()
                callbacks.logger = fmi2.fmi2CallbackLoggerTYPE(
                    lambda env, name, status, category, message: self._log(status, category, message))
                callbacks.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(calloc)
                callbacks.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(free)
                self._keep.append(callbacks)
                self.fmu.instantiate(callbacks=callbacks)
            else:
                self.fmu.instantiate(logMessage=lambda env, status, category, message:
                                     self._log(status, category, message))
        except Exception as e:  # fmpy raises plain Exception when instantiation returns NULL
            raise FmuError(f"instance '{self.instance_name}'", f"instantiation failed ({e}) {self.last_message()}".strip()) from e
        self._instantiated = True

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

    def close(self) -> None:
        """Free the instance and the unpacked files; safe to call twice."""
        if self._instantiated:
            self._instantiated = False
            self.fmu.freeInstance()
        if self._unzip_dir:
            _UNPACKED.release(self.description.path)
            self._unzip_dir = None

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
        if len(kinds) != 1 or next(iter(kinds)) not in (REAL, INT, BOOL):
            raise FmuError(f"instance '{self.instance_name}'",
                           f"cannot move variables of types {sorted(kinds)} in one block")
        kind = kinds.pop()
        vrs, offsets, total = block_layout(self.description, names)
        base = {vr: offset for vr, offset in zip(vrs, _array_starts(self.description, vrs))}
        version = self.description.fmi_version
        ctype = _ctype(kind, version)
        values = (ctype * total)()
        if for_input:
            for vr in vrs:
                elements = [v for v in self.description.variables.values() if v.vr == vr]
                for element in elements:
                    if element.start is not None:
                        values[base[vr] + element.index] = element.start
        vr_array = (ctypes.c_uint * len(vrs))(*vrs)
        function = _function_name(kind, version, "Set" if for_input else "Get")
        raw = getattr(self.fmu.dll, function)
        component = self.fmu.component
        nvr = len(vrs)
        if version == 2:
            def transfer(raw=raw, component=component, vr_array=vr_array, nvr=nvr, values=values):
                return raw(component, vr_array, nvr, values)
        else:
            def transfer(raw=raw, component=component, vr_array=vr_array, nvr=nvr, values=values, total=total):
                return raw(component, vr_array, nvr, values, total)
        return IoBlock(tuple(names), kind, values, offsets, transfer, function)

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
            if status <= 1 and terminate.value:
                return STEP_TERMINATED
            return status
        return step

    @property
    def step_function(self) -> str:
        return "fmi2DoStep" if self.description.fmi_version == 2 else "fmi3DoStep"

    def error(self, function: str, status: int, time=None, step=None) -> FmuCallError:
        if status == STEP_TERMINATED:
            return FmuCallError(self.instance_name, function, 0,
                                "the FMU requested termination " + self.last_message(), time, step)
        return self._error(function, status, time, step)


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


def _ctype(kind: str, version: int):
    if kind == REAL:
        return ctypes.c_double
    if kind == INT:
        return ctypes.c_int32
    return ctypes.c_int if version == 2 else ctypes.c_bool


def _function_name(kind: str, version: int, verb: str) -> str:
    names = {2: {REAL: "Real", INT: "Integer", BOOL: "Boolean"},
             3: {REAL: "Float64", INT: "Int32", BOOL: "Boolean"}}
    return f"fmi{version}{verb}{names[version][kind]}"

