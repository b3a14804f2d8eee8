"""Scenario files (TOML): schema with defaults, unknown keys are errors.

    name = "flex1"                        # default: the file name without .toml
    description = "..."
    [algorithm]  kind = "gauss-seidel" | "jacobi", step (s, default: smallest FMU default step),
                 start_time = 0, stop_time (required)
    [instances.<name>]  fmu = "path relative to this file", step_multiple = 1,
                 [instances.<name>.parameters]  "q0[1]" = 1.0  or  q0 = [1.0]  (vector)
    [[connections]]  from = "master.q[1]", to = "controller.q_m[1]"   (vectors: "master.q")
    [[channels]]  kind = "delay" (steps = k) | "scaled" (scale = s) | "direct",
                 from = [...], to = [...]       (replace direct connections)
    [recording]  variables = [...] (default: every output), interval (default: step),
                 output_dir (default "results/<name>", relative to the working directory),
                 csv = true, plots = true
    [metrics]    error = "controller.e", torque = "controller.tau"
    [plots]      positions = [...], estimation_errors = [["slave.q", "controller.q_hat"], ...]
    [fleet]      slaves = N, replicate = ["slave", "controller"], [fleet.parameters.<replica>]
                 (one master, N slaves: see orchestrator/fleet.py; `--slaves N` on the command line)
    [can]        opaque table handed to the channel hook registered for "can"
                 (orchestrator.channels.register_section_hook); an error if none is registered.

Errors name the file, the key and the reason (`ScenarioError`).
"""
from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import OrchestratorError, ScenarioError
from .fleet import FleetSpec, expand_fleet, override_targets, read_fleet, split_overrides

__all__ = ["Scenario", "InstanceSpec", "ConnectionSpec", "ChannelSpec", "load_scenario", "parse_scenario",
           "apply_overrides", "parse_override", "parse_value", "build_system", "expand_reference"]

ALGORITHMS = ("gauss-seidel", "jacobi")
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
    start_time: float = 0.0
    description: str = ""
    record: list[str] | None = None          # None = every output
    record_interval: float | None = None     # None = every communication step
    output_dir: Path | None = None
    write_csv: bool = True
    write_plots: bool = True
    error_signal: str = "controller.e"
    torque_signal: str = "controller.tau"
    metrics_explicit: bool = False
    plot_positions: list[str] = field(default_factory=lambda: list(DEFAULT_POSITIONS))
    plot_estimates: list[tuple[str, str]] = field(default_factory=lambda: [tuple(p) for p in DEFAULT_ESTIMATES])
    extra_sections: dict[str, dict] = field(default_factory=dict)   # e.g. {"can": {...}}
    fleet: FleetSpec = field(default_factory=FleetSpec)              # one master, N slaves
    raw: dict = field(default_factory=dict, repr=False)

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
             "recording", "metrics", "plots", "can", "fleet"}
_OPAQUE_SECTIONS = ("can",)


class _Reader:
    """Typed access to one TOML table; every key taken is marked, the rest are unknown."""

    def __init__(self, file: str, table: dict, where: str):
        if not isinstance(table, dict):
            raise ScenarioError(file, where, f"must be a table, got {type(table).__name__}")
        self.file, self.table, self.where, self.used = file, table, where, set()

    def key(self, name: str) -> str:
        return f"{self.where}.{name}" if self.where else name

    def get(self, name: str, kinds: tuple, default=None, required: bool = False):
        self.used.add(name)
        if name not in self.table:
            if required:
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
            raise ScenarioError(self.file, self.key(name), f"must be a positive number, got {value!r}")
        return value

    def strings(self, name: str, default=None) -> list[str] | None:
        value = self.get(name, (list,), default)
        if value is not None and not all(isinstance(v, str) for v in value):
            raise ScenarioError(self.file, self.key(name), "must be a list of strings")
        return value

    def finish(self) -> None:
        unknown = sorted(set(self.table) - self.used)
        if unknown:
            raise ScenarioError(self.file, self.key(unknown[0]), "unknown key" + _suggest(unknown[0], self.used))


def _type_name(kind) -> str:
    return {str: "a string", float: "a number", int: "an integer", bool: "a boolean",
            list: "an array", dict: "a table"}.get(kind, kind.__name__)


def _suggest(key: str, known: set[str]) -> str:
    import difflib
    close = difflib.get_close_matches(key, sorted(known), n=1)
    return f" (did you mean '{close[0]}'?)" if close else f" (known keys: {', '.join(sorted(known))})"


def load_scenario(path: str | Path) -> Scenario:
    """Read and check a scenario file (syntax and schema; not the FMUs)."""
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
    return parse_scenario(data, path)


def name_problem(name: str) -> str | None:
    """Why `name` cannot name a scenario (and its folder results/<name>), or None. Not starting with '.'
    keeps '.' and '..' from writing outside results/."""
    if not re.fullmatch(r"[A-Za-z0-9_-][A-Za-z0-9_.-]{0,99}", name):
        return (f"must be letters, digits, '_', '-' or '.' (not first), at most 100 characters, "
                f"got {name[:120]!r}")
    return None


def parse_scenario(data: dict, path: Path) -> Scenario:
    file = str(path)
    top = _Reader(file, data, "")
    for key in _OPAQUE_SECTIONS:
        top.get(key, (dict,))
    name = top.get("name", (str,), path.stem)
    problem = name_problem(name)
    if problem:
        raise ScenarioError(file, "name", problem)
    scenario = Scenario(file=path, name=name, stop_time=0.0, instances={}, raw=data,
                        description=top.get("description", (str,), ""))
    _read_algorithm(scenario, _Reader(file, top.get("algorithm", (dict,), required=True), "algorithm"))
    _read_instances(scenario, file, top.get("instances", (dict,), required=True), path.parent)
    _read_connections(scenario, file, top.get("connections", (list,), []))
    _read_channels(scenario, file, top.get("channels", (list,), []))
    _read_recording(scenario, _Reader(file, top.get("recording", (dict,), {}), "recording"), path.parent)
    _read_metrics(scenario, _Reader(file, top.get("metrics", (dict,), {}), "metrics"))
    _read_plots(scenario, _Reader(file, top.get("plots", (dict,), {}), "plots"))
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
    scenario.start_time = r.get("start_time", (float,), 0.0)
    scenario.stop_time = r.get("stop_time", (float,), required=True)
    if not scenario.stop_time > scenario.start_time:
        raise ScenarioError(r.file, r.key("stop_time"),
                            f"must be after start_time ({scenario.start_time}), got {scenario.stop_time}")
    r.finish()


def _read_instances(scenario: Scenario, file: str, table: dict, base: Path) -> None:
    if not table:
        raise ScenarioError(file, "instances", "at least one instance is needed")
    for name, body in table.items():
        where = f"instances.{name}"
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
            raise ScenarioError(file, where, "an instance name must be an identifier (letters, digits, '_')")
        r = _Reader(file, body, where)
        fmu_text = r.get("fmu", (str,), required=True)
        step_multiple = r.get("step_multiple", (int,), 1)
        if step_multiple < 1:
            raise ScenarioError(file, r.key("step_multiple"), f"must be >= 1, got {step_multiple}")
        parameters = r.get("parameters", (dict,), {})
        for key, value in parameters.items():
            if not _is_parameter_value(value):
                raise ScenarioError(file, f"{where}.parameters.{key}",
                                    f"must be a number, a boolean or an array of them, got {value!r}")
        r.finish()
        scenario.instances[name] = InstanceSpec(name, (base / fmu_text), fmu_text, step_multiple, dict(parameters))


def _is_parameter_value(value) -> bool:
    if isinstance(value, list):
        return bool(value) and all(isinstance(v, (int, float, bool)) for v in value)
    return isinstance(value, (int, float, bool))


def _read_connections(scenario: Scenario, file: str, items: list) -> None:
    for i, item in enumerate(items):
        r = _Reader(file, item, f"connections[{i}]")
        source = r.get("from", (str,), required=True)
        destination = r.get("to", (str,), required=True)
        r.finish()
        scenario.connections.append(ConnectionSpec(source, destination, f"{file}: connections[{i}]"))


def _read_channels(scenario: Scenario, file: str, items: list) -> None:
    for i, item in enumerate(items):
        r = _Reader(file, item, f"channels[{i}]")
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
    scenario.write_plots = r.get("plots", (bool,), True)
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

def parse_override(text: str) -> tuple[str, str, object]:
    """'--set instance.variable=value' -> (instance, variable, value)."""
    reference, eq, value_text = text.partition("=")
    instance, dot, variable = reference.strip().partition(".")
    if not eq or not dot or not instance or not variable:
        raise ScenarioError("--set", text, "expected instance.variable=value")
    return instance, variable, parse_value(value_text.strip(), f"--set {text}")


def parse_value(text: str, where: str):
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


def apply_overrides(scenario: Scenario, overrides: list[str]) -> None:
    """Set parameters; with a fleet, `controller.k0=70` sets every replica, `controller3.k0=70` one."""
    expand_fleet(scenario)
    for text in split_overrides(overrides, scenario.fleet):
        instance, variable, value = parse_override(text)
        for target in override_targets(instance, scenario.fleet):
            if target not in scenario.instances:
                known = ", ".join(sorted(scenario.instances))
                raise ScenarioError("--set", text, f"unknown instance '{instance}' (instances: {known})")
            scenario.instances[target].parameters[variable] = value


# ---------------------------------------------------------------- scenario -> system structure

def build_system(scenario: Scenario):
    """Load the FMU descriptions and build the system structure.

    Returns (system, problems): problems found while expanding names (vectors,
    parameters); `system.validate` finds the rest.
    """
    from .errors import FmuError
    from .fmu import read_description
    from .system import Connection, Instance, Problem, SystemStructure

    file = str(scenario.file)
    expand_fleet(scenario)
    problems: list[Problem] = []
    instances = {}
    for spec in scenario.instances.values():
        where = f"{file}: instances.{spec.name}"
        try:
            description = read_description(spec.fmu)
        except FmuError as e:
            raise FmuError(f"{where}.fmu", f"{e.reason} (FMU '{spec.fmu_text}')") from e
        instance = Instance(spec.name, description, {}, spec.step_multiple, where, spec.fmu_text)
        for key, value in spec.parameters.items():
            expanded, problem = _expand_parameter(description, key, value)
            if problem:
                problems.append(Problem(f"{where}.parameters.{key}", problem))
            instance.parameters.update(expanded)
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
    return system, problems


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
    from .channels import DelayChannel, DirectChannel, ScaledChannel
    from .system import Problem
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
    import importlib
    from .channels import SectionChannels, section_hook
    hook = section_hook(section)
    if hook is None:
        try:
            importlib.import_module(f"orchestrator.{section}")
        except ModuleNotFoundError as e:
            if e.name != f"orchestrator.{section}":
                raise
        hook = section_hook(section)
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
