"""SSP 1.0 archives: export a scenario (SystemStructure.ssd + FMUs under resources/), and read one back.

The .ssd carries the standard parts: components, connectors, connections,
inline parameter bindings (ssv:ParameterSet), DefaultExperiment, the connections of the four members of
every FMI-LS-BUS network terminal (a channel's `ssp_connections()`; clocks as untyped connectors), plus two
annotations: the OSP one (`osp:FixedStepAlgorithm baseStepSize`, read by
libcosim) and ours (`org.robosync.orchestrator`: algorithm kind, step,
step multiples, recording, metrics, plots as JSON) so that `orchestrator run
X.ssp` reproduces the TOML run exactly.
"""
from __future__ import annotations

import atexit
import json
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from . import archive as archives
from .errors import SspError
from .execution import prepare
from .scenario import ConnectionSpec, InstanceSpec, Scenario, name_problem

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
OUR_ANNOTATION = "org.robosync.orchestrator"
FMU_TYPE = "application/x-fmu-sharedlibrary"
PLUG_IN_SECTIONS = ("lsbus",)       # carried in our annotation (an SSP importer sees the connections)
PLUG_IN_CONNECTION = "FMI-LS-BUS terminal member"
_SSV_TYPES = {"real": "Real", "float32": "Real", "bool": "Boolean", "string": "String", "binary": "String",
              **{k: "Integer" for k in ("int", "int8", "uint8", "int16", "uint16", "uint32", "int64", "uint64",
                                        "enum")}}     # Binary values travel as hex strings

for _prefix, _uri in (("ssd", SSD), ("ssc", SSC), ("ssv", SSV), ("osp", OSP)):
    ET.register_namespace(_prefix, _uri)


def _q(namespace: str, tag: str) -> str:
    return f"{{{namespace}}}{tag}"


# ---------------------------------------------------------------- export

def export_ssp(scenario: Scenario, output: Path) -> Path:
    """Write `scenario` as an SSP archive (validated first); returns the path written."""
    system, recorded, settings = prepare(scenario)
    output = Path(output)
    sources = _resource_names(system)
    root = ET.Element(_q(SSD, "SystemStructureDescription"), {"version": "1.0", "name": scenario.name})
    ssd_system = ET.SubElement(root, _q(SSD, "System"), {"name": scenario.name, "description": scenario.description})
    elements = ET.SubElement(ssd_system, _q(SSD, "Elements"))
    for inst in system.instances.values():
        _component(elements, inst, sources[inst.name])
    connections = ET.SubElement(ssd_system, _q(SSD, "Connections"))
    for c in system.connections:
        (se, sc), (ee, ec) = c.source.split(".", 1), c.destination.split(".", 1)
        ET.SubElement(connections, _q(SSD, "Connection"),
                      {"startElement": se, "startConnector": sc, "endElement": ee, "endConnector": ec})
    experiment = ET.SubElement(root, _q(SSD, "DefaultExperiment"),
                               {"startTime": repr(settings.start_time), "stopTime": repr(settings.stop_time)})
    annotations = ET.SubElement(experiment, _q(SSD, "Annotations"))
    osp = ET.SubElement(annotations, _q(SSC, "Annotation"), {"type": "com.opensimulationplatform"})
    algorithm = ET.SubElement(osp, _q(OSP, "Algorithm"))
    ET.SubElement(algorithm, _q(OSP, "FixedStepAlgorithm"), {"baseStepSize": repr(settings.step)})
    ours = ET.SubElement(annotations, _q(SSC, "Annotation"), {"type": OUR_ANNOTATION})
    ours.text = json.dumps(_settings_annotation(scenario, system, settings, recorded))
    if any(not hasattr(ch, "ssp_connections") for ch in system.channels):
        raise SspError(f"{scenario.file}: channels cannot be exported to SSP (SSP has no equivalent)")
    for channel in system.channels:          # a plug-in's network (LS-BUS): its terminals' member connections
        for source, destination in channel.ssp_connections():
            (se, sc), (ee, ec) = source.split(".", 1), destination.split(".", 1)
            ET.SubElement(connections, _q(SSD, "Connection"), {"startElement": se, "startConnector": sc,
                                                               "endElement": ee, "endConnector": ec,
                                                               "description": PLUG_IN_CONNECTION})
    ET.indent(root)
    output.parent.mkdir(parents=True, exist_ok=True)
    temporary = output.with_name(output.name + ".tmp")
    with zipfile.ZipFile(temporary, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("SystemStructure.ssd", ET.tostring(root, encoding="utf-8", xml_declaration=True))
        written = set()
        for name, source in sources.items():
            if source not in written:
                archive.write(system.instances[name].description.path, source)
                written.add(source)
    temporary.replace(output)
    return output


def _resource_names(system) -> dict[str, str]:
    """instance -> path inside the archive, one copy per FMU file, no name clashes."""
    by_file: dict[Path, str] = {}
    result = {}
    for inst in system.instances.values():
        path = inst.description.path
        if path not in by_file:
            name = f"resources/{path.name}"
            if name in by_file.values():
                name = f"resources/fmi{inst.description.fmi_version}_{len(by_file)}_{path.name}"
            by_file[path] = name
        result[inst.name] = by_file[path]
    return result


def _component(parent, inst, source: str) -> None:
    component = ET.SubElement(parent, _q(SSD, "Component"), {"name": inst.name, "type": FMU_TYPE, "source": source})
    connectors = ET.SubElement(component, _q(SSD, "Connectors"))
    for var in inst.description.variables.values():
        if var.causality in ("input", "output") and var.kind in _SSV_TYPES:
            connector = ET.SubElement(connectors, _q(SSD, "Connector"), {"name": var.name, "kind": var.causality})
            ET.SubElement(connector, _q(SSC, _SSV_TYPES[var.kind]))
        elif var.causality in ("input", "output") and var.kind == "clock":    # SSP 1.0: no type, the FMU's
            ET.SubElement(connectors, _q(SSD, "Connector"), {"name": var.name, "kind": var.causality})
    if not inst.parameters:
        return
    bindings = ET.SubElement(component, _q(SSD, "ParameterBindings"))
    binding = ET.SubElement(bindings, _q(SSD, "ParameterBinding"))
    values = ET.SubElement(binding, _q(SSD, "ParameterValues"))
    parameter_set = ET.SubElement(values, _q(SSV, "ParameterSet"), {"version": "1.0", "name": f"{inst.name}_parameters"})
    parameters = ET.SubElement(parameter_set, _q(SSV, "Parameters"))
    for name, value in inst.parameters.items():
        kind = inst.description.variables[name].kind
        parameter = ET.SubElement(parameters, _q(SSV, "Parameter"), {"name": name})
        ET.SubElement(parameter, _q(SSV, _SSV_TYPES[kind]), {"value": _ssv_text(_SSV_TYPES[kind], value)})


def _ssv_text(ssv_type: str, value) -> str:
    if ssv_type == "Boolean":
        return "true" if value else "false"
    if ssv_type == "Integer":
        return str(int(value))
    if ssv_type == "String":
        return value.hex() if isinstance(value, bytes) else str(value)
    return repr(float(value))


def _settings_annotation(scenario, system, settings, recorded) -> dict:
    return {"algorithm": settings.algorithm, "step": settings.step,
            "step_multiples": {n: i.step_multiple for n, i in system.instances.items()},
            "record": recorded, "record_interval": settings.step * settings.record_every,
            "error": scenario.error_signal, "torque": scenario.torque_signal,
            "metrics_explicit": scenario.metrics_explicit,
            "plot_positions": scenario.plot_positions, "plot_estimates": [list(p) for p in scenario.plot_estimates],
            "write_csv": scenario.write_csv, "write_plots": scenario.write_plots,
            "sections": {k: v for k, v in scenario.extra_sections.items() if k in PLUG_IN_SECTIONS}}


# ---------------------------------------------------------------- import

def load_ssp(path: Path, allow_outside_sources: bool = False) -> Scenario:
    """An SSP archive (or a folder holding SystemStructure.ssd) as a Scenario.

    Component sources must lie inside the archive (or folder) unless `allow_outside_sources`
    (CLI: --allow-outside-sources); an archive is unpacked within the limits of orchestrator/archive.py."""
    path = Path(path)
    base = _unpack(path)
    try:
        return _load_unpacked(path, base, allow_outside_sources)
    except BaseException:
        if base != path:
            archives.remove(base)
        raise


def _load_unpacked(path: Path, base: Path, allow_outside_sources: bool) -> Scenario:
    ssd_path = base / "SystemStructure.ssd"
    if not ssd_path.is_file():
        raise SspError(f"{path}: no SystemStructure.ssd in the archive")
    limit = archives.limits().max_xml_bytes
    if ssd_path.stat().st_size > limit:
        raise SspError(f"{path}: SystemStructure.ssd is larger than {limit} bytes "
                       f"({archives.ENVIRONMENT['max_xml_bytes']})")
    data = ssd_path.read_bytes()
    try:
        archives.check_xml_document(data, "SystemStructure.ssd")
        root = ET.fromstring(data)
    except archives.ArchiveError as e:
        raise SspError(f"{path}: {e}") from None
    except ET.ParseError as e:
        raise SspError(f"{path}: SystemStructure.ssd: XML error: {e}") from None
    system = root.find(_q(SSD, "System"))
    if system is None:
        raise SspError(f"{path}: SystemStructure.ssd has no ssd:System")
    experiment = root.find(_q(SSD, "DefaultExperiment"))
    settings = _our_settings(experiment)
    start = float(experiment.get("startTime", 0.0)) if experiment is not None else 0.0
    if experiment is None or experiment.get("stopTime") is None:
        raise SspError(f"{path}: SystemStructure.ssd: DefaultExperiment with a stopTime is needed")
    name = root.get("name") or system.get("name") or path.stem
    if name_problem(name):
        raise SspError(f"{path}: SystemStructure.ssd: scenario name: {name_problem(name)}")
    scenario = Scenario(file=path, name=name, stop_time=float(experiment.get("stopTime")), instances={},
                        start_time=start, description=system.get("description", ""))
    scenario.step = settings.get("step", _osp_step(experiment))
    multiples = settings.get("step_multiples", {})
    for component in system.iter(_q(SSD, "Component")):
        instance = component.get("name")
        source = component.get("source")
        if not instance or not source:
            raise SspError(f"{path}: a ssd:Component lacks a name or a source")
        scenario.instances[instance] = InstanceSpec(instance, _source(path, base, instance, source, allow_outside_sources),
                                                    source, int(multiples.get(instance, 1)),
                                                    _parameters(path, component))
    for c in system.iter(_q(SSD, "Connection")):
        if c.get("description") == PLUG_IN_CONNECTION and settings.get("sections"):
            continue                            # carried by the plug-in's section (the annotation)
        scenario.connections.append(ConnectionSpec(f"{c.get('startElement')}.{c.get('startConnector')}",
                                                   f"{c.get('endElement')}.{c.get('endConnector')}",
                                                   f"{path}: SystemStructure.ssd connection"))
    _apply_settings(scenario, settings)
    return scenario


def _unpack(path: Path) -> Path:
    if path.is_dir():
        return path
    if not path.is_file():
        raise SspError(f"{path}: SSP archive not found")
    try:   # confined, size-limited; nothing is left behind on an error
        directory = archives.extract(path, prefix="orchestrator-ssp-")
    except archives.ArchiveError as e:
        raise SspError(str(e)) from None
    atexit.register(archives.remove, directory)
    return directory


def _source(path: Path, base: Path, instance: str, source: str, allow_outside: bool) -> Path:
    """The FMU file of a component: inside the archive unless the user allowed outside paths."""
    what = f"{path}: component '{instance}': source"
    if source.startswith("file:"):
        raise SspError(f"{what} {source!r}: only relative paths inside the archive are supported")
    if allow_outside:
        return base / source
    try:
        return archives.confined(base, source, what)
    except archives.ArchiveError as e:
        raise SspError(f"{e} (allow it with --allow-outside-sources)") from None


def _our_settings(experiment) -> dict:
    if experiment is None:
        return {}
    for annotation in experiment.iter(_q(SSC, "Annotation")):
        if annotation.get("type") == OUR_ANNOTATION and annotation.text:
            try:
                return json.loads(annotation.text)
            except json.JSONDecodeError as e:
                raise SspError(f"annotation {OUR_ANNOTATION}: invalid JSON ({e})") from None
    return {}


def _osp_step(experiment) -> float | None:
    for node in experiment.iter(_q(OSP, "FixedStepAlgorithm")):
        return float(node.get("baseStepSize"))
    return None


def _parameters(path: Path, component) -> dict:
    values = {}
    for parameter in component.iter(_q(SSV, "Parameter")):
        for kind in ("Real", "Integer", "Boolean", "String"):
            node = parameter.find(_q(SSV, kind))
            if node is not None:
                text = node.get("value", "")
                try:
                    values[parameter.get("name")] = (float(text) if kind == "Real" else int(text) if kind == "Integer"
                                                     else text if kind == "String"
                                                     else text.strip().lower() in ("true", "1"))
                except ValueError:
                    raise SspError(f"{path}: component '{component.get('name')}': parameter "
                                   f"'{parameter.get('name')}' has a bad {kind} value {text!r}") from None
    if any(node.tag == _q(SSD, "ParameterBinding") and node.get("source") for node in component.iter()):
        raise SspError(f"{path}: component '{component.get('name')}': parameter bindings in external .ssv "
                       f"files are not supported (inline ssv:ParameterSet only)")
    return values


def _apply_settings(scenario: Scenario, settings: dict) -> None:
    scenario.algorithm = settings.get("algorithm", scenario.algorithm)
    scenario.record = settings.get("record")
    scenario.record_interval = settings.get("record_interval")
    scenario.error_signal = settings.get("error", scenario.error_signal)
    scenario.torque_signal = settings.get("torque", scenario.torque_signal)
    scenario.metrics_explicit = settings.get("metrics_explicit", False)
    scenario.plot_positions = settings.get("plot_positions", scenario.plot_positions)
    scenario.plot_estimates = [tuple(p) for p in settings.get("plot_estimates", scenario.plot_estimates)]
    scenario.write_csv = settings.get("write_csv", True)
    scenario.write_plots = settings.get("write_plots", True)
    scenario.extra_sections.update(settings.get("sections", {}))

