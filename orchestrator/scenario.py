"""Scenario files (TOML): schema with defaults, unknown keys are errors.

Every key with its default and meaning (`docs/gen_reference.py` turns this block into the scenario file
reference of the guide and checks it against the readers below: a key read here but not listed, or listed
with another default, fails `make docs`). `<required>` marks a required key, `<...>` a default that depends
on the rest of the scenario. Any key can be set from the command line with `--set SECTION.KEY=VALUE`.

    name = <the file name without .toml>  # the scenario's name; results go to results/<name>
                                 # (letters, digits, '_', '-', '.', not first; at most 100 characters)
    description = ""             # free text, written into summary.json (and an exported SSP)

    [algorithm]                  # how the FMUs are stepped
    kind = "gauss-seidel"        # "gauss-seidel" (outputs resolved in dependency order) or "jacobi"
    step = <the smallest default step of the FMUs>  # s, the communication step
    start_time = 0.0             # s
    stop_time = <required>       # s, after start_time
    threads = <the cores available>  # threads stepping the FMUs in the native loop (1 to 64; 1: sequential)

    [instances.<name>]           # one FMU instance; <name> is an identifier (letters, digits, '_')
    fmu = <required>             # path of the .fmu, relative to this file
    step_multiple = 1            # stepped (read, written) every k communication steps, outputs held between
    parameters = {}              # parameters and start values: "q0[1]" = 1.0, or q0 = [1.0] for a vector

    [[connections]]              # output -> input, applied at every communication point
    from = <required>            # "master.q[1]", or a whole vector "master.q"
    to = <required>              # "controller.q_m[1]" (a vector: the same number of elements)

    [[channels]]                 # a transport between outputs and inputs (replaces direct connections)
    kind = <required>            # "direct", "delay" (by `steps` communication steps) or "scaled" (times `scale`)
    from = <none: a non-empty list is needed>  # list of outputs
    to = <none: a non-empty list is needed>    # list of inputs, as many as outputs
    steps = 0                    # delay channels: steps of delay (>= 0)
    scale = 1.0                  # scaled channels: factor

    [recording]                  # what the run writes into its results directory
    variables = <every output>   # list of "instance.variable" (vectors by their base name)
    interval = <the communication step>  # s between recorded rows
    output_dir = <"results/<name>">  # results directory, relative to the working directory
    csv = true                   # write results.csv
    formats = []                 # also "parquet", "hdf5", "mat": results.parquet / .h5 / .mat
    plots = true                 # write the PNG plots

    [metrics]                    # the signals of summary.json's per-joint metrics
    error = "controller.e"       # the coordination error e (max |e|, RMS of e)
    torque = "controller.tau"    # the torque (max |tau|)

    [plots]                      # the signals of the PNG plots
    positions = ["master.q_ref", "master.q", "slave.q"]  # plotted together per joint
    estimation_errors = <[["controller.e", "controller.e_hat"], ["slave.q", "controller.q_hat"], ...]>
                                 # [true, estimate] pairs: one estimation-error figure per pair

    [fleet]                      # one master, N slaves (orchestrator/fleet.py; `--slaves N` sets slaves)
    slaves = 1                   # N, from 1 to 1000 (1 = the scenario as written)
    replicate = ["slave", "controller"]  # the instances copied per slave as slave1..N, controller1..N
    parameters = {}              # one table per replica: [fleet.parameters.controller3] k0 = 70.0

    [checkpoint]                 # checkpoints of the run (orchestrator/checkpoint.py; `orchestrator resume DIR`)
    every = <none: no checkpoints>  # simulated s between checkpoints (`--checkpoint-every`)
    wall_every = <none>          # wall-clock s between checkpoints (also with `every`: whichever comes first)

    [can]                        # encoder samples over a CAN bus: the keys of orchestrator/can/config.py
                                 # (an opaque table handed to the hook registered for "can" with
                                 # orchestrator.channels.register_section_hook; an error if none is)

    [lsbus]                      # FMI-LS-BUS networks, one table per network: the keys of
                                 # orchestrator/lsbus/config.py (an opaque table, like [can])

Errors name the file, the key and the reason (`ScenarioError`).
"""
from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .channels import DelayChannel, DirectChannel, ScaledChannel, SectionChannels, find_section_hook
from .errors import FmuError, OrchestratorError, ScenarioError
from .fleet import DEFAULT_REPLICATED, FleetSpec, _expand_in_place, override_targets, read_fleet
from .fmu import read_description, structural_sizes
from .system import Connection, Instance, Problem, SystemStructure

__all__ = ["Scenario", "InstanceSpec", "ConnectionSpec", "ChannelSpec", "load_scenario", "parse_scenario",
           "apply_overrides", "parse_override", "parse_value", "build_system", "expand_reference"]

ALGORITHMS = ("gauss-seidel", "jacobi")
MAX_THREADS = 64          # algorithm.threads, --threads
RESULT_FORMATS = ("parquet", "hdf5", "mat")
CHANNEL_KINDS = ("direct", "delay", "scaled")
DEFAULT_POSITIONS = ("master.q_ref", "master.q", "slave.q")
DEFAULT_ESTIMATES = (("controller.e", "controller.e_hat"), ("slave.q", "controller.q_hat"),
                     ("slave.qd", "controller.qd_hat"), ("slave.theta", "controller.theta_hat"),
                     ("slave.thetad", "controller.thetad_hat"))


@dataclass
class InstanceSpec:
    name: str
    fmu: Path                      # resolved path
    fmu_text: str                  # as written in the scenario
    step_multiple: int = 1
    parameters: dict[str, Any] = field(default_factory=dict)   # names as written (scalar or vector)


@dataclass
class ConnectionSpec:
    source: str
    destination: str
    where: str


@dataclass
class ChannelSpec:
    kind: str
    sources: list[str]
    destinations: list[str]
    steps: int = 0
    scale: float = 1.0
    where: str = ""


@dataclass
class Scenario:
    file: Path
    name: str
    stop_time: float
    instances: dict[str, InstanceSpec]
    connections: list[ConnectionSpec] = field(default_factory=list)
    channels: list[ChannelSpec] = field(default_factory=list)
    algorithm: str = "gauss-seidel"
    step: float | None = None
    threads: int | None = None               # threads of the native step phase; None = the cores available
    start_time: float = 0.0
    description: str = ""
    record: list[str] | None = None          # None = every output
    record_interval: float | None = None     # None = every communication step
    output_dir: Path | None = None
    write_csv: bool = True
    formats: list[str] = field(default_factory=list)           # binary results besides CSV: parquet, hdf5, mat
    write_plots: bool = True
    error_signal: str = "controller.e"
    torque_signal: str = "controller.tau"
    metrics_explicit: bool = False
    plot_positions: list[str] = field(default_factory=lambda: list(DEFAULT_POSITIONS))
    plot_estimates: list[tuple[str, str]] = field(default_factory=lambda: [tuple(p) for p in DEFAULT_ESTIMATES])
    extra_sections: dict[str, dict] = field(default_factory=dict)   # e.g. {"can": {...}}
    checkpoint_every: float | None = None        # simulated s between checkpoints (None: none)
    checkpoint_wall_every: float | None = None   # wall-clock s between checkpoints
    fleet: FleetSpec = field(default_factory=FleetSpec)              # one master, N slaves
    raw: dict = field(default_factory=dict, repr=False)
    origins: dict = field(default_factory=dict, repr=False)          # key -> Override that set it

    @property
    def results_dir(self) -> Path:
        if self.output_dir is not None:
            return self.output_dir
        problem = name_problem(self.name)
        if problem:     # results/<name> must stay inside results/
            raise ScenarioError(str(self.file), "name", problem)
        return Path("results") / self.name


# ---------------------------------------------------------------- reading

_TOP_KEYS = {"name", "description", "algorithm", "instances", "connections", "channels",
             "recording", "metrics", "plots", "checkpoint", "can", "fleet"}
_OPAQUE_SECTIONS = ("can", "lsbus")


class _Reader:
    """Typed access to one TOML table; every key taken is marked, the rest are unknown."""

    def __init__(self, file: str, table: dict, where: str, known: tuple[str, ...] = ()):
        if not isinstance(table, dict):
            raise ScenarioError(file, where, f"must be a table, got {type(table).__name__}")
        self.file, self.table, self.where, self.used = file, table, where, set()
        self.known = known       # every key of this table (for "did you mean" before all are read)

    def key(self, name: str) -> str:
        return f"{self.where}.{name}" if self.where else name

    def get(self, name: str, kinds: tuple, default=None, required: bool = False):
        self.used.add(name)
        if name not in self.table:
            if required:
                unknown = sorted(set(self.table) - self.used - set(self.known))
                close = difflib.get_close_matches(name, unknown, n=1)
                if close:       # a misspelled required key: name the misspelling
                    raise ScenarioError(self.file, self.key(close[0]), f"unknown key (did you mean '{name}'?)")
                raise ScenarioError(self.file, self.key(name), "missing required key")
            return default
        value = self.table[name]
        if float in kinds and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
            expected = " or ".join(_type_name(k) for k in kinds)
            raise ScenarioError(self.file, self.key(name), f"must be {expected}, got {value!r}")
        return value

    def positive(self, name: str, default=None, required=False) -> float | None:
        value = self.get(name, (float,), default, required)
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ScenarioError(self.file, self.key(name), f"must be a positive finite number, got {value!r}")
        return value

    def finite(self, name: str, default=None, required=False) -> float | None:
        value = self.get(name, (float,), default, required)
        if value is not None and not math.isfinite(value):
            raise ScenarioError(self.file, self.key(name), f"must be a finite number, got {value!r}")
        return value

    def strings(self, name: str, default=None) -> list[str] | None:
        value = self.get(name, (list,), default)
        if value is not None and not all(isinstance(v, str) for v in value):
            raise ScenarioError(self.file, self.key(name), "must be a list of strings")
        return value

    def finish(self) -> None:
        unknown = sorted(set(self.table) - self.used)
        if unknown:
            raise ScenarioError(self.file, self.key(unknown[0]),
                                "unknown key" + _suggest(unknown[0], self.used | set(self.known)))


def _type_name(kind) -> str:
    return {str: "a string", float: "a number", int: "an integer", bool: "a boolean",
            list: "an array", dict: "a table"}.get(kind, kind.__name__)


def _suggest(key: str, known: set[str], what: str = "keys") -> str:
    close = difflib.get_close_matches(key, sorted(known), n=1)
    return f" (did you mean '{close[0]}'?)" if close else f" (known {what}: {', '.join(sorted(known)) or 'none'})"


def did_you_mean(name: str, known, what: str = "names") -> str:
    """' (did you mean 'x'?)' for the closest of `known`, else the list of them (at most 12)."""
    known = sorted(known)
    close = difflib.get_close_matches(name, known, n=1)
    if close:
        return f" (did you mean '{close[0]}'?)"
    shown = ", ".join(known[:12]) + (f", ... ({len(known)} in all)" if len(known) > 12 else "")
    return f" ({what}: {shown or 'none'})"


def load_scenario(path: str | Path, overrides=()) -> Scenario:
    """Read and check a scenario file (syntax and schema; not the FMUs).

    `overrides` ('PATH=VALUE' strings or `Override`s, see `apply_dotted_overrides`) are set in the raw
    TOML before the check, so they are validated like the file (errors name the override).
    """
    path = Path(path)
    file = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(file, None, "scenario file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(file, None, f"cannot read the scenario file ({e})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        match = re.search(r"at line (\d+)", str(e))
        line = int(match.group(1)) if match else None
        if line is None and "end of document" in str(e):
            line = max(1, len(text.splitlines()))
        reason = re.sub(r"\s*\(at (line \d+, column \d+|end of document)\)", "", str(e))
        raise ScenarioError(file, None, f"TOML syntax error: {reason}", line=line) from None
    if overrides:
        data, origins = apply_dotted_overrides(data, overrides)
        return parse_scenario(data, path, origins)
    return parse_scenario(data, path)


def name_problem(name: str) -> str | None:
    """Why `name` cannot name a scenario (and its folder results/<name>), or None. Not starting with '.'
    keeps '.' and '..' from writing outside results/."""
    if not re.fullmatch(r"[A-Za-z0-9_-][A-Za-z0-9_.-]{0,99}", name):
        return (f"must be letters, digits, '_', '-' or '.' (not first), at most 100 characters, "
                f"got {name[:120]!r}")
    return None


def parse_scenario(data: dict, path: Path, origins: dict | None = None) -> Scenario:
    """The scenario of a raw TOML dict; `origins` ({key: Override}, from `apply_dotted_overrides`) makes
    errors about overridden values name the override instead of the file."""
    try:
        scenario = _parse_scenario(data, Path(path))
    except ScenarioError as e:
        raise _blame(e, origins or {}) from None
    scenario.origins = dict(origins or {})
    return scenario


def _parse_scenario(data: dict, path: Path) -> Scenario:
    file = str(path)
    top = _Reader(file, data, "", tuple(_TOP_KEYS))
    for key in _OPAQUE_SECTIONS:
        top.get(key, (dict,))
    name = top.get("name", (str,), path.stem)
    problem = name_problem(name)
    if problem:
        raise ScenarioError(file, "name", problem)
    scenario = Scenario(file=path, name=name, stop_time=0.0, instances={}, raw=data,
                        description=top.get("description", (str,), ""))
    _read_algorithm(scenario, _Reader(file, top.get("algorithm", (dict,), required=True), "algorithm",
                                       ("kind", "step", "start_time", "stop_time", "threads")))
    _read_instances(scenario, file, top.get("instances", (dict,), required=True), path.parent)
    _read_connections(scenario, file, top.get("connections", (list,), []))
    _read_channels(scenario, file, top.get("channels", (list,), []))
    _read_recording(scenario, _Reader(file, top.get("recording", (dict,), {}), "recording"), path.parent)
    _read_metrics(scenario, _Reader(file, top.get("metrics", (dict,), {}), "metrics"))
    _read_plots(scenario, _Reader(file, top.get("plots", (dict,), {}), "plots"))
    _read_checkpoint(scenario, _Reader(file, top.get("checkpoint", (dict,), {}), "checkpoint"))
    scenario.extra_sections = {k: data[k] for k in _OPAQUE_SECTIONS if k in data}
    scenario.fleet = read_fleet(file, top.get("fleet", (dict,)))
    top.finish()
    return scenario


def _read_algorithm(scenario: Scenario, r: _Reader) -> None:
    kind = r.get("kind", (str,), "gauss-seidel")
    if kind not in ALGORITHMS:
        raise ScenarioError(r.file, r.key("kind"), f"must be one of {', '.join(ALGORITHMS)}, got {kind!r}")
    scenario.algorithm = kind
    scenario.step = r.positive("step")
    scenario.start_time = r.finite("start_time", 0.0)
    scenario.stop_time = r.finite("stop_time", required=True)
    if not scenario.stop_time > scenario.start_time:
        raise ScenarioError(r.file, r.key("stop_time"),
                            f"must be after start_time ({scenario.start_time}), got {scenario.stop_time}")
    threads = r.get("threads", (int,), None)
    if threads is not None and not 1 <= threads <= MAX_THREADS:
        raise ScenarioError(r.file, r.key("threads"), f"must be between 1 and {MAX_THREADS}, got {threads}")
    scenario.threads = threads
    r.finish()


def _read_instances(scenario: Scenario, file: str, table: dict, base: Path) -> None:
    if not table:
        raise ScenarioError(file, "instances", "at least one instance is needed")
    for name, body in table.items():
        where = f"instances.{name}"
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
            raise ScenarioError(file, where, "an instance name must be an identifier (letters, digits, '_')")
        r = _Reader(file, body, where, ("fmu", "step_multiple", "parameters"))
        fmu_text = r.get("fmu", (str,), required=True)
        step_multiple = r.get("step_multiple", (int,), 1)
        if step_multiple < 1:
            raise ScenarioError(file, r.key("step_multiple"), f"must be >= 1, got {step_multiple}")
        parameters = r.get("parameters", (dict,), {})
        _check_parameter_values(file, where, parameters)
        r.finish()
        scenario.instances[name] = InstanceSpec(name, (base / fmu_text), fmu_text, step_multiple, dict(parameters))


def _is_parameter_value(value) -> bool:
    if isinstance(value, list):
        return bool(value) and all(_is_scalar_value(v) for v in value)
    return _is_scalar_value(value)


def _is_scalar_value(value) -> bool:
    return isinstance(value, (bool, int, str)) or (isinstance(value, float) and math.isfinite(value))


def _check_parameter_values(file: str, where: str, parameters: dict) -> None:
    for key, value in parameters.items():
        if not _is_parameter_value(value):
            raise ScenarioError(file, f"{where}.parameters.{key}",
                                f"must be a finite number, a boolean, a string or an array of them, got {value!r}")


def _read_connections(scenario: Scenario, file: str, items: list) -> None:
    for i, item in enumerate(items):
        r = _Reader(file, item, f"connections[{i}]", ("from", "to"))
        source = r.get("from", (str,), required=True)
        destination = r.get("to", (str,), required=True)
        r.finish()
        scenario.connections.append(ConnectionSpec(source, destination, f"{file}: connections[{i}]"))


def _read_channels(scenario: Scenario, file: str, items: list) -> None:
    for i, item in enumerate(items):
        r = _Reader(file, item, f"channels[{i}]", ("kind", "from", "to", "steps", "scale"))
        kind = r.get("kind", (str,), required=True)
        if kind not in CHANNEL_KINDS:
            raise ScenarioError(file, r.key("kind"), f"must be one of {', '.join(CHANNEL_KINDS)}, got {kind!r}")
        sources = r.strings("from") or []
        destinations = r.strings("to") or []
        if not sources or len(sources) != len(destinations):
            raise ScenarioError(file, r.key("to"), "'from' and 'to' must be non-empty lists of the same length")
        steps = r.get("steps", (int,), 0)
        if steps < 0:
            raise ScenarioError(file, r.key("steps"), f"must be >= 0, got {steps}")
        scale = r.get("scale", (float,), 1.0)
        r.finish()
        scenario.channels.append(ChannelSpec(kind, sources, destinations, steps, scale, f"{file}: channels[{i}]"))


def _read_recording(scenario: Scenario, r: _Reader, base: Path) -> None:
    scenario.record = r.strings("variables")
    scenario.record_interval = r.positive("interval")
    output_dir = r.get("output_dir", (str,))
    scenario.output_dir = Path(output_dir) if output_dir is not None else None
    scenario.write_csv = r.get("csv", (bool,), True)
    formats = r.strings("formats", [])
    unknown = [f for f in formats if f not in RESULT_FORMATS]
    if unknown:
        raise ScenarioError(r.file, r.key("formats"), f"unknown format {unknown[0]!r} (formats: "
                                                      f"{', '.join(RESULT_FORMATS)})")
    scenario.formats = list(dict.fromkeys(formats))
    scenario.write_plots = r.get("plots", (bool,), True)
    r.finish()


def _read_checkpoint(scenario: Scenario, r: _Reader) -> None:
    scenario.checkpoint_every = r.positive("every")
    scenario.checkpoint_wall_every = r.positive("wall_every")
    r.finish()


def _read_metrics(scenario: Scenario, r: _Reader) -> None:
    scenario.metrics_explicit = bool(r.table)
    scenario.error_signal = r.get("error", (str,), scenario.error_signal)
    scenario.torque_signal = r.get("torque", (str,), scenario.torque_signal)
    r.finish()


def _read_plots(scenario: Scenario, r: _Reader) -> None:
    scenario.plot_positions = r.strings("positions", list(DEFAULT_POSITIONS))
    pairs = r.get("estimation_errors", (list,), None)
    if pairs is not None:
        if not all(isinstance(p, list) and len(p) == 2 and all(isinstance(s, str) for s in p) for p in pairs):
            raise ScenarioError(r.file, r.key("estimation_errors"), "must be a list of [true, estimate] string pairs")
        scenario.plot_estimates = [tuple(p) for p in pairs]
    r.finish()


# ---------------------------------------------------------------- overrides

@dataclass(frozen=True)
class Override:
    """One value set from outside the file: `instance.variable=value` or a dotted TOML path
    (`algorithm.step`, `recording.interval`, `can.route.master_encoders.drop`, `instances.slave.fmu`)."""
    path: str              # as written: "controller.k0", "algorithm.step", "can.route[0].drop"
    value: object
    origin: str            # how the user gave it, for messages: "--set algorithm.step=0", "--step"
    show_key: bool = True  # False for an option that is the key itself (--step, --stop-time)


def parse_override(text: str, origin: str | None = None) -> Override:
    """'--set PATH=VALUE' -> Override; VALUE is a TOML value (1, 2.5, true, "text", [1, 2]) or a bare word (a string)."""
    path, eq, value_text = text.partition("=")
    path = path.strip()
    origin = origin or f"--set {text}"
    if not eq or "." not in path or path.startswith(".") or path.endswith(".") or ".." in path:
        raise ScenarioError(origin, None, "expected INSTANCE.VARIABLE=VALUE or a dotted scenario key "
                                          "SECTION.KEY=VALUE (e.g. algorithm.step=0.001)")
    value_text = value_text.strip()
    if not value_text:
        raise ScenarioError(origin, None, "no value after '='")
    return Override(path, parse_override_value(value_text), origin)


def parse_override_value(text: str):
    """A TOML value (numbers, booleans, "strings", arrays; True/False too), else the text as a string."""
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    if re.fullmatch(r"[+-]?\d+", text):          # any size (TOML integers stop at 64 bits signed: UInt64)
        return int(text)
    try:
        return tomllib.loads(f"value = {text}")["value"]
    except tomllib.TOMLDecodeError:
        return text


def parse_value(text: str, where: str):
    """A number or a boolean (sweep grids); anything else is an error naming `where`."""
    lowered = text.lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    if re.fullmatch(r"[+-]?\d+", text):
        return int(text)
    try:
        value = float(text)
    except ValueError:
        raise ScenarioError(where, None, f"value {text!r} is not a number or a boolean") from None
    if not math.isfinite(value):
        raise ScenarioError(where, None, f"value {text!r} is not finite")
    return value


_PATH_PART = re.compile(r"([^.\[\]]+)((?:\[\d+\])*)")


def _path_parts(override: Override) -> list[str | int]:
    """'can.route[0].drop' -> ['can', 'route', 0, 'drop'] (a bracket after a name indexes an array)."""
    parts: list[str | int] = []
    for piece in override.path.split("."):
        match = _PATH_PART.fullmatch(piece)
        if not match:
            raise ScenarioError(override.origin, None, f"cannot read the key {override.path!r}")
        parts.append(match.group(1))
        parts += [int(i) for i in re.findall(r"\[(\d+)\]", match.group(2))]
    return parts


def _as_toml_path(override: Override, data: dict) -> list[str | int]:
    """The TOML path an override sets: `instance.variable` -> instances.<instance>.parameters.<variable>,
    a fleet replica's -> fleet.parameters.<replica>.<variable>, a dotted section path as it is."""
    first, _, rest = override.path.partition(".")
    instances = data.get("instances") if isinstance(data.get("instances"), dict) else {}
    if first in instances or (first not in _TOP_KEYS and not first.startswith("instances")):
        if first not in instances:
            fleet = data.get("fleet") if isinstance(data.get("fleet"), dict) else {}
            base = re.fullmatch(r"(.*?)(\d+)", first)
            replicas = fleet.get("replicate", list(DEFAULT_REPLICATED))
            if base and base.group(1) in instances and base.group(1) in replicas:
                return ["fleet", "parameters", first, rest]
            raise ScenarioError(override.origin, None, f"unknown instance '{first}'"
                                + did_you_mean(first, set(instances) | _TOP_KEYS, "instances and sections"))
        return ["instances", first, "parameters", rest]    # the variable name as it is ("Kp[1]")
    return _path_parts(override)


def _set_path(data: dict, parts: list, override: Override) -> list[str]:
    """Set data[parts...] = value (tables created as needed); returns the canonical keys of the value
    ('can.route[0].drop') and of every table it created (errors about them name the override)."""
    node, key_text, created = data, "", []
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        if isinstance(node, list):
            if isinstance(part, str):     # an array of tables selected by its `name` (can.route.<name>)
                names = [t.get("name") for t in node if isinstance(t, dict)]
                if part not in names:
                    raise ScenarioError(override.origin, None, f"no element named '{part}' in {key_text}"
                                        + did_you_mean(part, [n for n in names if isinstance(n, str)], "names"))
                part = names.index(part)
            if not 0 <= part < len(node):
                raise ScenarioError(override.origin, None, f"{key_text} has {len(node)} elements, no [{part}]")
            key_text += f"[{part}]"
        elif isinstance(node, dict):
            if isinstance(part, int):
                raise ScenarioError(override.origin, None, f"{key_text} is a table, not an array")
            key_text += f".{part}" if key_text else part
        else:
            raise ScenarioError(override.origin, None, f"{key_text} is a value, not a table")
        if last:
            node[part] = override.value
        else:
            if isinstance(node, dict) and part not in node:
                node[part] = [] if isinstance(parts[depth + 1], int) else {}
                created.append(key_text)
            node = node[part]
    return [key_text, *created]


def apply_dotted_overrides(data: dict, overrides) -> tuple[dict, dict[str, Override]]:
    """Apply overrides to a raw scenario dict (as read from TOML) before validation.

    `overrides`: `Override`s or 'PATH=VALUE' strings. PATH is a dotted TOML path (`algorithm.step`,
    `recording.interval`, `can.route.master_encoders.drop` - an array of tables by its `name` or `[index]`)
    or `instance.variable` (= `instances.<instance>.parameters.<variable>`; for a fleet replica such as
    `controller3.k0`, `fleet.parameters.controller3.k0`). Returns (a deep copy of data with the values set,
    {canonical key: Override}); `parse_scenario(new_data, path, origins)` then validates exactly like the
    file and names the command-line option in its errors. The input dict is not changed.
    """
    data = copy.deepcopy(data)
    origins: dict[str, Override] = {}
    set_paths = []
    for item in overrides:
        override = item if isinstance(item, Override) else parse_override(item)
        parts = _as_toml_path(override, data)
        if parts[0] != _path_parts(override)[0]:       # instance.variable: the key is the option itself
            override = dataclasses.replace(override, show_key=False)
        for key in _set_path(data, parts, override):
            origins[key] = override
        set_paths.append(parts)
    _base_values_win_over_file_replicas(data, set_paths)
    return data, origins


def _base_values_win_over_file_replicas(data: dict, set_paths: list[list]) -> None:
    """`--set controller.k0=70` sets every replica: the file's [fleet.parameters.controllerK] k0 gives way,
    a replica's own override (`--set controller3.k0=75`) does not."""
    replica_tables = (data.get("fleet") or {}).get("parameters") if isinstance(data.get("fleet"), dict) else None
    if not isinstance(replica_tables, dict):
        return
    own = {(p[2], p[3]) for p in set_paths if p[:2] == ["fleet", "parameters"] and len(p) == 4}
    for p in set_paths:
        if p[0] == "instances" and len(p) == 4 and p[2] == "parameters":
            for replica, table in replica_tables.items():
                if re.fullmatch(re.escape(p[1]) + r"\d+", replica) and isinstance(table, dict) \
                        and (replica, p[3]) not in own:
                    table.pop(p[3], None)


def _blame(error: ScenarioError, origins: dict[str, Override]) -> ScenarioError:
    """A file error about a value an override set -> the same error naming the override."""
    key = error.key or ""
    for canonical, override in origins.items():
        if key == canonical or key.startswith(canonical + ".") or key.startswith(canonical + "["):
            return ScenarioError(override.origin, key if override.show_key else None, error.reason)
    return error


def blame_problems(scenario, problems: list) -> list:
    """Problems at 'file: key' about a value an override set -> the same problems naming the override."""
    origins = getattr(scenario, "origins", {})
    if not origins:
        return list(problems)
    prefix, out = f"{scenario.file}: ", []
    for problem in problems:
        if problem.where.startswith(prefix):
            blamed = _blame(ScenarioError(str(scenario.file), problem.where[len(prefix):], problem.reason), origins)
            if blamed.file != str(scenario.file):
                problem = Problem(blamed.file + (f": {blamed.key}" if blamed.key else ""), problem.reason)
        out.append(problem)
    return out


def override_origin(scenario, key: str) -> str:
    """Where to point a message about a scenario key: the override that set it, else 'file: key'."""
    override = getattr(scenario, "origins", {}).get(key)
    if override is not None:
        return override.origin if not override.show_key else f"{override.origin}: {key}"
    return f"{scenario.file}: {key}"


def apply_overrides(scenario: Scenario, overrides) -> Scenario:
    """A copy of the scenario with --set values (and --stop-time/--step as Overrides) applied with the
    validation of the file, and the fleet expanded. With a fleet, `controller.k0=70` sets every replica,
    `controller3.k0=70` one. The scenario given is not changed.

    The copy is re-read from the raw TOML with the values set; fields a caller changed after loading
    (fleet.slaves, write_csv, ...) keep the caller's value.
    """
    scenario = copy.deepcopy(scenario)
    overrides = [o if isinstance(o, Override) else parse_override(o) for o in overrides]
    if overrides:
        if scenario.raw and not (scenario.fleet.expanded and scenario.fleet.active):
            _reread_with(scenario, overrides)
        else:           # not from TOML (SSP), or its fleet already replicated
            _apply_to_fields(scenario, overrides)
    _expand_in_place(scenario)
    return scenario


def _reread_with(scenario: Scenario, overrides: list[Override]) -> None:
    data, origins = apply_dotted_overrides(scenario.raw, overrides)
    baseline = parse_scenario(scenario.raw, scenario.file)
    fresh = parse_scenario(data, scenario.file, origins)
    for f in dataclasses.fields(Scenario):
        if f.name not in ("raw", "origins"):
            setattr(scenario, f.name, _merge(getattr(scenario, f.name), getattr(baseline, f.name),
                                             getattr(fresh, f.name)))
    scenario.raw, scenario.origins = data, {**scenario.origins, **origins}


def _merge(current, baseline, fresh):
    """The re-read value `fresh`, except where a caller changed `current` away from `baseline` (the value as
    read before): dataclass fields and dict entries are compared one by one, anything else as a whole."""
    if current == baseline:
        return fresh
    if dataclasses.is_dataclass(current) and type(current) is type(baseline) is type(fresh):
        for f in dataclasses.fields(current):
            setattr(current, f.name, _merge(getattr(current, f.name), getattr(baseline, f.name),
                                            getattr(fresh, f.name)))
        return current
    if isinstance(current, dict) and isinstance(baseline, dict) and isinstance(fresh, dict):
        merged = {}
        for key, value in fresh.items():
            if key in current and key in baseline:
                merged[key] = _merge(current[key], baseline[key], value)
            elif key not in baseline:
                merged[key] = value
        merged.update({k: v for k, v in current.items() if k not in baseline and k not in fresh})
        return merged
    return current


def _apply_to_fields(scenario: Scenario, overrides: list[Override]) -> None:
    """Overrides set on the fields (an SSP scenario, or one whose fleet is replicated already):
    instance parameters (every replica of a replicated base), [algorithm] and [recording]."""
    file = str(scenario.file)
    algorithm = {"kind": scenario.algorithm, "start_time": scenario.start_time, "stop_time": scenario.stop_time}
    if scenario.step is not None:
        algorithm["step"] = scenario.step
    if scenario.threads is not None:
        algorithm["threads"] = scenario.threads
    recording = {} if scenario.record_interval is None else {"interval": scenario.record_interval}
    sections = {"algorithm": algorithm, "recording": recording}
    names = {re.sub(r"\d+$", "", n) for n in scenario.instances} | set(scenario.instances)
    parameters: list[tuple[str, str, Override]] = []
    section_overrides = []
    for override in overrides:
        instance, _, variable = override.path.partition(".")
        if instance in names and instance not in _TOP_KEYS:
            parameters.append((instance, variable, override))
        elif instance in sections:
            section_overrides.append(override)
        else:
            raise ScenarioError(override.origin, None, f"unknown instance '{instance}'"
                                + did_you_mean(instance, set(scenario.instances), "instances")
                                + ("" if instance not in _TOP_KEYS else
                                   " (only [algorithm], [recording] and parameters can be set here)"))
    data, origins = apply_dotted_overrides(sections, section_overrides)
    try:
        _read_algorithm(scenario, _Reader(file, data["algorithm"], "algorithm"))
        r = _Reader(file, data["recording"], "recording")
        scenario.record_interval = r.positive("interval")
        r.finish()
    except ScenarioError as e:
        raise _blame(e, origins) from None
    base_first = sorted(parameters, key=lambda p: p[0] not in scenario.fleet.replicate)
    for instance, variable, override in base_first:
        try:
            _check_parameter_values(override.origin, "", {variable: override.value})
        except ScenarioError as e:
            raise ScenarioError(override.origin, None, e.reason) from None
        for target in override_targets(instance, scenario.fleet):
            if target not in scenario.instances:
                raise ScenarioError(override.origin, None, f"unknown instance '{instance}'"
                                    + did_you_mean(instance, set(scenario.instances), "instances"))
            scenario.instances[target].parameters[variable] = override.value
            origins[f"instances.{target}.parameters.{variable}"] = override
    scenario.origins = {**scenario.origins, **origins}


# ---------------------------------------------------------------- scenario -> system structure

def build_system(scenario: Scenario):
    """Load the FMU descriptions and build the system structure (of a copy: the scenario is not changed).

    Returns (system, problems): problems found while expanding names (vectors,
    parameters); `system.validate` finds the rest.
    """
    return _build_system(copy.deepcopy(scenario))


def _build_system(scenario: Scenario):
    """build_system on the scenario itself (expands its fleet, sets its default step): for a caller's own copy,
    which the section hooks (the [can] bus) then hold."""

    file = str(scenario.file)
    _expand_in_place(scenario)
    problems: list[Problem] = []
    instances = {}
    for spec in scenario.instances.values():
        where = f"{file}: instances.{spec.name}"
        try:
            description = read_description(spec.fmu)
            sizes = structural_sizes(description, spec.parameters)
            if sizes:                          # FMI 3 arrays sized by structural parameters set here
                description = read_description(spec.fmu, sizes)
        except FmuError as e:
            raise FmuError(f"{where}.fmu", f"{e.reason} (FMU '{spec.fmu_text}')") from e
        instance = Instance(spec.name, description, {}, spec.step_multiple, where, spec.fmu_text)
        for key, value in spec.parameters.items():
            expanded, problem = _expand_parameter(description, key, value)
            origin = _parameter_origin(scenario, spec.name, key)
            if problem:
                problems.append(Problem(origin or f"{where}.parameters.{key}", problem))
            instance.parameters.update(expanded)
            if origin:
                instance.parameter_origins.update({name: origin for name in expanded})
        instances[spec.name] = instance
    system = SystemStructure(instances)
    if scenario.step is None:
        steps = [i.description.default_step for i in instances.values() if i.description.default_step]
        scenario.step = min(steps) if steps else None
    for spec in scenario.connections:
        pairs, problem = _expand_pair(system, spec.source, spec.destination)
        if problem:
            problems.append(Problem(spec.where, problem))
        system.connections += [Connection(s, d, spec.where) for s, d in pairs]
    for spec in scenario.channels:
        system.channels.append(_make_channel(system, spec, problems))
    for section, table in scenario.extra_sections.items():
        made = _section_channels(scenario, section, table, system)
        system.channels += list(made.channels)
        if made.after_transfer is not None:
            system.after_transfer.append(made.after_transfer)
        system.partitions += list(made.partitions)
    return system, problems


def _parameter_origin(scenario: Scenario, instance: str, key: str) -> str | None:
    """The override that set this parameter (a fleet replica's own, or its base instance's), or None."""
    candidates = [f"instances.{instance}.parameters.{key}", f"fleet.parameters.{instance}.{key}"]
    base = re.fullmatch(r"(.*?)\d+", instance)
    if scenario.fleet.active and base:
        candidates.append(f"instances.{base.group(1)}.parameters.{key}")
    for candidate in candidates:
        override = scenario.origins.get(candidate)
        if override is not None:
            return override.origin
    return None


def expand_reference(system, reference: str) -> list[str]:
    """'master.q' -> ['master.q[1]', ...]; unknown names are returned unchanged."""
    instance, variable = reference.partition(".")[::2]
    inst = system.instances.get(instance)
    names = inst.description.expand(variable) if inst is not None else None
    return [f"{instance}.{n}" for n in names] if names else [reference]


def _expand_pair(system, source: str, destination: str):
    sources, destinations = expand_reference(system, source), expand_reference(system, destination)
    if len(sources) != len(destinations):
        return [], f"'{source}' has {len(sources)} elements but '{destination}' has {len(destinations)}"
    return list(zip(sources, destinations)), None


def _expand_parameter(description, key: str, value):
    names = description.expand(key)
    if names is None:
        return {key: value}, None          # unknown name: reported by the validator
    values = value if isinstance(value, list) else [value] * len(names)
    if len(values) != len(names):
        return {}, f"'{key}' has {len(names)} elements, got {len(values)} values"
    return dict(zip(names, values)), None


def _make_channel(system, spec: ChannelSpec, problems: list):
    sources = [s for ref in spec.sources for s in expand_reference(system, ref)]
    destinations = [d for ref in spec.destinations for d in expand_reference(system, ref)]
    if len(sources) != len(destinations):
        problems.append(Problem(spec.where, f"{len(sources)} sources but {len(destinations)} destinations"))
        destinations = sources = []
    if spec.kind == "delay":
        return DelayChannel(sources, destinations, spec.steps)
    if spec.kind == "scaled":
        return ScaledChannel(sources, destinations, spec.scale)
    return DirectChannel(sources, destinations)


def _section_channels(scenario: Scenario, section: str, table: dict, system) -> list:
    hook = find_section_hook(section)      # imports orchestrator.<section> first: the plug-in registers itself
    if hook is None:
        raise ScenarioError(str(scenario.file), section,
                            f"no adapter handles the [{section}] section (none registered with "
                            f"orchestrator.channels.register_section_hook)")
    try:
        made = hook(table, system, scenario)
    except OrchestratorError:
        raise
    except Exception as e:  # the plug-in's own error type: translate, keep the cause
        raise ScenarioError(str(scenario.file), section, f"{type(e).__name__}: {e}") from e
    return made if isinstance(made, SectionChannels) else SectionChannels(list(made))
