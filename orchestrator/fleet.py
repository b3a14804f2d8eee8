"""One master, N slaves: the `[fleet]` option of a scenario.

    [fleet]
    slaves = 4                               # N (default 1 = the scenario as written)
    replicate = ["slave", "controller"]      # the instances copied per slave (the default)
    [fleet.parameters.controller3]           # per-replica parameters (after the copied ones)
    k0 = 70.0
    [fleet.parameters.slave2]
    q0 = 0.6

`orchestrator run SCENARIO --slaves N` sets N. With N > 1 every replicated instance `x`
becomes `x1` ... `xN`, each with the parameters of `x`. Connections:
- between two replicated instances: one per copy (slave3.q -> controller3.q_s);
- from a non-replicated instance to a replicated one: fanned out to every copy (master.q -> controller1..N.q_m);
- from a replicated instance to a non-replicated one: an error (one input cannot have N drivers).
Channels are replicated the same way (one channel object per copy, so a delay line per slave).
A `[can]` section's routes are written out per slave (by the replicator the CAN adapter registers with its
section hook, orchestrator/can/fleet_routes.py: the master's
frame broadcast once to every controller, per-slave routes with frame id = base + id_stride * (k - 1)).
Recording variables and plot signals naming a replicated instance expand to every copy (the
estimation-error figure shows the first slave only); the metrics
are computed per slave (summary.json `metrics.slaves`), and `metrics.joints` holds the worst over the slaves.
Overrides: `--set controller.k0=70` sets every replica, `--set controller3.k0=70` only the third; a
replica's own override wins whatever the order on the command line.

Expansion happens once, on the copy that `apply_overrides`, `build_system` or `expand_fleet` make (the scenario
given stays as loaded), so `fleet.slaves` can be changed after loading.
"""
from __future__ import annotations

import copy
import dataclasses
from collections.abc import Iterable

from .channels import section_replicator
from .errors import ScenarioError

DEFAULT_REPLICATED = ("slave", "controller")
FLEET_DEFAULTS = {"slaves": 1, "replicate": list(DEFAULT_REPLICATED), "parameters": {}}   # the [fleet] keys


@dataclasses.dataclass
class FleetSpec:
    slaves: int = 1
    replicate: tuple[str, ...] = DEFAULT_REPLICATED
    replica_parameters: dict[str, dict] = dataclasses.field(default_factory=dict)   # "controller3" -> {k0: 70}
    declared: bool = False          # a [fleet] table was written in the scenario
    expanded: bool = False

    @property
    def active(self) -> bool:
        """True when the instances are (or will be) replicated."""
        return self.slaves > 1


def read_fleet(file: str, table: dict | None) -> FleetSpec:
    """The `[fleet]` table (None: no table) -> FleetSpec; errors name the file and the key."""
    if table is None:
        return FleetSpec()
    if not isinstance(table, dict):
        raise ScenarioError(file, "fleet", f"must be a table, got {table!r}")
    unknown = sorted(set(table) - set(FLEET_DEFAULTS))
    if unknown:
        raise ScenarioError(file, f"fleet.{unknown[0]}", f"unknown key (known keys: {', '.join(sorted(FLEET_DEFAULTS))})")
    slaves = check_slave_count(table.get("slaves", FLEET_DEFAULTS["slaves"]), file, "fleet.slaves")
    replicate = table.get("replicate", list(FLEET_DEFAULTS["replicate"]))
    if not (isinstance(replicate, list) and replicate and all(isinstance(r, str) for r in replicate)):
        raise ScenarioError(file, "fleet.replicate", f"must be a non-empty list of instance names, got {replicate!r}")
    parameters = table.get("parameters", dict(FLEET_DEFAULTS["parameters"]))
    if not isinstance(parameters, dict) or not all(isinstance(v, dict) for v in parameters.values()):
        raise ScenarioError(file, "fleet.parameters",
                            "must hold one table per replica, e.g. [fleet.parameters.controller3] k0 = 70")
    return FleetSpec(slaves, tuple(replicate), {k: dict(v) for k, v in parameters.items()}, declared=True)


MAX_SLAVES = 1000   # slaves of one fleet (each ~2 FMU instances; documented in README, `--slaves`)


def check_slave_count(value, file: str, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_SLAVES:
        raise ScenarioError(file, key, f"must be an integer from 1 to {MAX_SLAVES}, got {value!r}")
    return value


def replica_name(base: str, k: int) -> str:
    return f"{base}{k}"


def replica_reference(reference: str, k: int, replicated: Iterable[str]) -> str:
    """'controller.e' -> 'controller3.e' when 'controller' is replicated; other references unchanged."""
    instance, dot, rest = reference.partition(".")
    return f"{replica_name(instance, k)}{dot}{rest}" if instance in set(replicated) else reference


def expand_references(references: Iterable[str], fleet: FleetSpec) -> list[str]:
    """Every reference to a replicated instance -> one per copy (in copy order); others kept."""
    out: list[str] = []
    for reference in references:
        if _instance_of(reference) in fleet.replicate:
            out += [replica_reference(reference, k, fleet.replicate) for k in range(1, fleet.slaves + 1)]
        else:
            out.append(reference)
    return out


def metric_groups(scenario) -> list[tuple[str | None, str, str]]:
    """(slave label or None, error reference, torque reference) per slave of the scenario."""
    fleet = getattr(scenario, "fleet", None)
    if fleet is None or not fleet.active:
        return [(None, scenario.error_signal, scenario.torque_signal)]
    return [(replica_name("slave", k), replica_reference(scenario.error_signal, k, fleet.replicate),
             replica_reference(scenario.torque_signal, k, fleet.replicate)) for k in range(1, fleet.slaves + 1)]


def _instance_of(reference: str) -> str:
    return reference.partition(".")[0]


# ---------------------------------------------------------------- expansion

def expand_fleet(scenario):
    """A copy of the scenario with its instances replicated (see the module docstring); the one given is not
    changed."""
    expanded = copy.deepcopy(scenario)
    _expand_in_place(expanded)
    return expanded


def _expand_in_place(scenario) -> None:
    """expand_fleet on the scenario itself (once: idempotent), for the private copies of orchestrator.scenario."""
    fleet: FleetSpec = scenario.fleet
    if fleet.expanded:
        return
    file = str(scenario.file)
    if not fleet.active:
        if fleet.replica_parameters:
            first = sorted(fleet.replica_parameters)[0]
            raise ScenarioError(file, f"fleet.parameters.{first}",
                                "per-replica parameters need more than one slave (fleet.slaves or --slaves N)")
        fleet.expanded = True
        return
    _check_replicable(scenario, fleet, file)
    _replicate_instances(scenario, fleet)
    scenario.connections = _replicate_connections(scenario.connections, fleet)
    scenario.channels = _replicate_channels(scenario.channels, fleet)
    for section, table in list(scenario.extra_sections.items()):    # [can]: orchestrator/can/fleet_routes.py
        scenario.extra_sections[section] = section_replicator(section)(table, fleet.slaves, set(fleet.replicate), file)
    if scenario.record is not None:
        scenario.record = expand_references(scenario.record, fleet)
    scenario.plot_positions = expand_references(scenario.plot_positions, fleet)
    # the estimation-error figure has one panel per pair: drawn for the first slave only
    scenario.plot_estimates = [(replica_reference(a, 1, fleet.replicate), replica_reference(b, 1, fleet.replicate))
                               for a, b in scenario.plot_estimates]
    fleet.expanded = True


def _check_replicable(scenario, fleet: FleetSpec, file: str) -> None:
    for name in fleet.replicate:
        if name not in scenario.instances:
            raise ScenarioError(file, "fleet.replicate",
                                f"no instance '{name}' to replicate (instances: {', '.join(scenario.instances)})")
    taken = set(scenario.instances)
    for name in fleet.replicate:
        for k in range(1, fleet.slaves + 1):
            if replica_name(name, k) in taken:
                raise ScenarioError(file, f"instances.{replica_name(name, k)}",
                                    f"clashes with replica {k} of '{name}' (fleet.slaves = {fleet.slaves})")
    other_sections = sorted(s for s in scenario.extra_sections if section_replicator(s) is None)   # [can] has one
    if other_sections:
        section = other_sections[0]
        raise ScenarioError(file, section, f"a [{section}] section cannot be replicated for a fleet "
                                           f"of {fleet.slaves} slaves; run it with one slave")
    allowed = {replica_name(name, k) for name in fleet.replicate for k in range(1, fleet.slaves + 1)}
    for replica, values in fleet.replica_parameters.items():
        if replica not in allowed:
            raise ScenarioError(file, f"fleet.parameters.{replica}",
                                f"no such replica with {fleet.slaves} slaves (replicas: "
                                f"{_replica_range(fleet)})")
        for key, value in values.items():
            if not _is_parameter_value(value):
                raise ScenarioError(file, f"fleet.parameters.{replica}.{key}",
                                    f"must be a number, a boolean or an array of them, got {value!r}")


def _replica_range(fleet: FleetSpec) -> str:
    return ", ".join(f"{name}1..{name}{fleet.slaves}" for name in fleet.replicate)


def _is_parameter_value(value) -> bool:
    if isinstance(value, list):
        return bool(value) and all(isinstance(v, (int, float, bool)) for v in value)
    return isinstance(value, (int, float, bool))


def _replicate_instances(scenario, fleet: FleetSpec) -> None:
    instances = {}
    for name, spec in scenario.instances.items():
        if name not in fleet.replicate:
            instances[name] = spec
            continue
        for k in range(1, fleet.slaves + 1):
            replica = copy.deepcopy(spec)
            replica.name = replica_name(name, k)
            replica.parameters.update(copy.deepcopy(fleet.replica_parameters.get(replica.name, {})))
            instances[replica.name] = replica
    scenario.instances = instances


def _replicate_connections(connections: list, fleet: FleetSpec) -> list:
    out = []
    for spec in connections:
        source_replicated = _instance_of(spec.source) in fleet.replicate
        destination_replicated = _instance_of(spec.destination) in fleet.replicate
        if source_replicated and not destination_replicated:
            raise ScenarioError(spec.where.partition(": ")[0], spec.where.partition(": ")[2] or "connections",
                                f"'{spec.source}' is replicated for {fleet.slaves} slaves but '{spec.destination}' "
                                f"is not: one input cannot have {fleet.slaves} drivers")
        if not destination_replicated:
            out.append(spec)
            continue
        for k in range(1, fleet.slaves + 1):
            out.append(dataclasses.replace(spec, source=replica_reference(spec.source, k, fleet.replicate),
                                           destination=replica_reference(spec.destination, k, fleet.replicate),
                                           where=f"{spec.where} (slave {k})"))
    return out


def _replicate_channels(channels: list, fleet: FleetSpec) -> list:
    out = []
    for spec in channels:
        replicated_destinations = [d for d in spec.destinations if _instance_of(d) in fleet.replicate]
        replicated_sources = [s for s in spec.sources if _instance_of(s) in fleet.replicate]
        if replicated_sources and len(replicated_destinations) < len(spec.destinations):
            raise ScenarioError(spec.where.partition(": ")[0], spec.where.partition(": ")[2] or "channels",
                                "a channel from a replicated instance must lead only to replicated instances")
        if not replicated_destinations:
            out.append(spec)
            continue
        for k in range(1, fleet.slaves + 1):
            out.append(dataclasses.replace(
                spec, sources=[replica_reference(s, k, fleet.replicate) for s in spec.sources],
                destinations=[replica_reference(d, k, fleet.replicate) for d in spec.destinations],
                where=f"{spec.where} (slave {k})"))
    return out


# ---------------------------------------------------------------- overrides

def split_overrides(overrides: Iterable[str], fleet: FleetSpec) -> list[str]:
    """Overrides in the order to apply them: those naming a replicated base instance first
    (they set every copy), then the rest in their given order (a replica's own value wins)."""
    overrides = list(overrides)
    if not fleet.active:
        return overrides
    base = [o for o in overrides if _instance_of(o.strip()) in fleet.replicate]
    return base + [o for o in overrides if o not in base]


def override_targets(instance: str, fleet: FleetSpec) -> list[str]:
    """The instances an override naming `instance` applies to."""
    if fleet.active and fleet.expanded and instance in fleet.replicate:
        return [replica_name(instance, k) for k in range(1, fleet.slaves + 1)]
    return [instance]

