"""Build the orchestrator's own test FMUs (FMI 2.0 and 3.0 Co-Simulation) from the tables below.

    python tests/orchestrator/fmus/build_test_fmus.py --out build/test_fmus --fmi-headers DIR [--cc gcc]

Per model: a variable table (value reference = position), `models/<Name>.c` (the behaviour), the glue
`fmi2_glue.c` / `fmi3_glue.c`; this script writes `vars.h` (value references), `vars.c` (types, settable
flags, start values), both modelDescription.xml and zips build/test_fmus/fmi{2,3}/<Name>.fmu.
"""
from __future__ import annotations

import argparse
import hashlib
import shutil
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

HERE = Path(__file__).resolve().parent
CFLAGS = ["-std=c99", "-O2", "-fPIC", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-fvisibility=hidden"]


@dataclass(frozen=True)
class Var:
    name: str
    type: str            # FMI 3 type name: Float64, Float32, Int8 ... UInt64, Boolean, String, Binary, Enumeration
    causality: str       # parameter, input, output, local
    start: object = None
    variability: str | None = None
    description: str = ""


COLORS = (("red", 1), ("green", 2), ("blue", 3))      # the Enumeration type of the test FMUs

MODELS: dict[str, list[Var]] = {
    "BouncingBall": [
        Var("h", "Float64", "output", 1.0, "continuous", "height above the floor"),
        Var("v", "Float64", "output", 0.0, "continuous", "velocity (up)"),
        Var("g", "Float64", "parameter", 9.81, "fixed", "gravity"),
        Var("e", "Float64", "parameter", 0.7, "tunable", "coefficient of restitution"),
        Var("bounces", "Int32", "output", 0, "discrete", "number of floor contacts so far"),
    ],
    "Terminator": [
        Var("x", "Float64", "output", 0.0, "continuous", "rate * time"),
        Var("steps", "Int32", "output", 0, "discrete", "doStep calls so far"),
        Var("t_end", "Float64", "parameter", 0.35, "fixed", "the time at which the FMU ends the simulation"),
        Var("rate", "Float64", "parameter", 2.0, "fixed", "slope of x"),
    ],
    "Crasher": [
        Var("y", "Float64", "output", 0.0, "continuous", "the time reached"),
        Var("u", "Float64", "input", 0.0, None, "not used (an input to connect it to another instance)"),
        Var("crash_at", "Float64", "parameter", 0.0, "fixed", "from this time on (> 0) the process aborts in doStep"),
        Var("marker", "String", "parameter", "", "fixed",
            "a file: abort only if it does not exist yet, and create it first (one crash); empty: every time"),
    ],
    "Logger": [
        Var("y", "Float64", "output", 0.0, "continuous", "the time reached"),
        Var("steps", "Int32", "output", 0, "discrete", "doStep calls so far"),
    ],
}

ALL_TYPES = (("Float64", 1.5), ("Float32", 0.1), ("Int8", -100), ("UInt8", 200), ("Int16", -30000),
             ("UInt16", 60000), ("Int32", -2000000000), ("UInt32", 4000000000), ("Int64", -9000000000000000001),
             ("UInt64", 18000000000000000001), ("Boolean", True), ("String", 'h\u00e9llo, "world"'),
             ("Binary", b"\x00\xffA"), ("Enumeration", 2))
MODELS["AllTypes"] = [v for t, start in ALL_TYPES for v in (
    Var(f"u_{t}", t, "input", start, None, f"an input of type {t}"),
    Var(f"y_{t}", t, "output", "" if t == "String" else b"" if t == "Binary" else
        (False if t == "Boolean" else 1 if t == "Enumeration" else 0), None, f"y_{t} = u_{t} (after each step)"))]
MODELS["Strings"] = [
    Var("greeting", "String", "parameter", "hello", "fixed", "the first word"),
    Var("name", "String", "input", "world", None, "the second word"),
    Var("message", "String", "output", "", None, "greeting + ', ' + name after each step"),
    Var("length", "Int32", "output", 0, "discrete", "the number of bytes of message"),
]

FMI2_TYPE = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String",
             "Enumeration": "Enumeration"}
C_FIELD = {"Float64": "real", "Float32": "real", "Boolean": "boolean", "String": "text", "Binary": "bytes",
           "Enumeration": "integer", **{f"Int{n}": "integer" for n in (8, 16, 32, 64)},
           **{f"UInt{n}": "unsigned_integer" for n in (8, 16, 32, 64)}}
TF_TYPE = {"Float64": "TF_FLOAT64", "Float32": "TF_FLOAT32", "Int8": "TF_INT8", "UInt8": "TF_UINT8",
           "Int16": "TF_INT16", "UInt16": "TF_UINT16", "Int32": "TF_INT32", "UInt32": "TF_UINT32",
           "Int64": "TF_INT64", "UInt64": "TF_UINT64", "Boolean": "TF_BOOLEAN", "String": "TF_STRING",
           "Binary": "TF_BINARY", "Enumeration": "TF_ENUMERATION"}


def variables_of(name: str, fmi: int) -> list[Var]:
    """The model's variables for one FMI version (FMI 2 has only Real, Integer, Boolean, String, Enumeration)."""
    return [v for v in MODELS[name] if fmi == 3 or v.type in FMI2_TYPE]


def _variability(v: Var) -> str:
    if v.variability:
        return v.variability
    if v.type in ("Float64", "Float32"):
        return "continuous" if v.causality != "parameter" else "fixed"
    return "discrete" if v.causality != "parameter" else "fixed"


def _text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, bytes):
        return value.hex()
    return repr(value) if isinstance(value, float) else str(value)


def _c_literal(value) -> str:
    return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'


def write_sources(name: str, fmi: int, directory: Path) -> None:
    all_vars = MODELS[name]
    header = ["/* generated by build_test_fmus.py */", "#ifndef VARS_H", "#define VARS_H"]
    header += [f"#define VR_{v.name} {i}" for i, v in enumerate(all_vars)] + ["#endif", ""]
    (directory / "vars.h").write_text("\n".join(header))
    lines = ['#include <string.h>', '#include "testfmu.h"', "", "void tf_start_values(TfModel *m)", "{",
             "    memset(m->v, 0, sizeof m->v);", f"    m->n_vars = {len(all_vars)};", "    m->step_count = 0;"]
    for i, v in enumerate(all_vars):
        lines.append(f"    m->v[{i}].type = {TF_TYPE[v.type]};")
        lines.append(f"    m->v[{i}].settable = {int(v.causality in ('parameter', 'input'))};")
        if v.start is None:
            continue
        field = C_FIELD[v.type]
        if v.type == "String":
            lines.append(f"    strcpy(m->v[{i}].text, {_c_literal(v.start)});")
        elif v.type == "Binary":
            data = ", ".join(str(b) for b in v.start)
            lines.append(f"    {{ static const unsigned char start[] = {{{data or 0}}}; "
                         f"memcpy(m->v[{i}].bytes, start, {len(v.start)}); m->v[{i}].n_bytes = {len(v.start)}; }}")
        elif v.type == "Boolean":
            lines.append(f"    m->v[{i}].boolean = {int(bool(v.start))};")
        elif field == "unsigned_integer":
            lines.append(f"    m->v[{i}].unsigned_integer = {int(v.start)}ULL;")
        elif field == "integer":
            value = int(v.start)
            lines.append(f"    m->v[{i}].integer = {value}LL;" if value != -2**63 else
                         f"    m->v[{i}].integer = -9223372036854775807LL - 1;")
        else:
            lines.append(f"    m->v[{i}].real = {float(v.start)!r};")
    lines += ["}", ""]
    (directory / "vars.c").write_text("\n".join(lines))


def _guid(name: str, fmi: int) -> str:
    digest = hashlib.sha256(f"orchestrator-test-fmu/{name}/{fmi}".encode()).hexdigest()
    return f"{{{digest[:8]}-{digest[8:12]}-{digest[12:16]}-{digest[16:20]}-{digest[20:32]}}}"


def _initial(v: Var) -> str:
    if v.causality == "output":
        return ' initial="exact"'
    return ""


def model_description_2(name: str) -> str:
    variables = variables_of(name, 2)
    index = {v.name: i + 1 for i, v in enumerate(variables)}
    all_vars = MODELS[name]
    types = ""
    if any(v.type == "Enumeration" for v in variables):
        items = "".join(f'<Item name="{n}" value="{k}"/>' for n, k in COLORS)
        types = f'  <TypeDefinitions><SimpleType name="Color"><Enumeration>{items}</Enumeration></SimpleType></TypeDefinitions>\n'
    rows = []
    for v in variables:
        vr = all_vars.index(v)
        start = f' start={quoteattr(_text(v.start))}' if v.start is not None else ""
        declared = ' declaredType="Color"' if v.type == "Enumeration" else ""
        rows.append(f'    <ScalarVariable name="{v.name}" valueReference="{vr}" causality="{v.causality}" '
                    f'variability="{_variability(v)}"{_initial(v)} description={quoteattr(v.description)}>'
                    f'<{FMI2_TYPE[v.type]}{declared}{start}/></ScalarVariable>')
    outputs = "".join(f'<Unknown index="{index[v.name]}"/>' for v in variables if v.causality == "output")
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n'
            f'<fmiModelDescription fmiVersion="2.0" modelName="{name}" guid="{_guid(name, 2)}" '
            f'description="orchestrator test FMU" generationTool="build_test_fmus.py" variableNamingConvention="flat">\n'
            f'  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true"/>\n{types}'
            f'  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.01"/>\n'
            f'  <ModelVariables>\n' + "\n".join(rows) + "\n  </ModelVariables>\n"
            f'  <ModelStructure><Outputs>{outputs}</Outputs></ModelStructure>\n</fmiModelDescription>\n')


def model_description_3(name: str) -> str:
    variables = variables_of(name, 3)
    all_vars = MODELS[name]
    types = ""
    if any(v.type == "Enumeration" for v in variables):
        items = "".join(f'<Item name="{n}" value="{k}"/>' for n, k in COLORS)
        types = f'  <TypeDefinitions><EnumerationType name="Color">{items}</EnumerationType></TypeDefinitions>\n'
    rows = [f'    <Float64 name="time" valueReference="{len(all_vars)}" causality="independent" '
            f'variability="continuous" description="simulation time"/>']
    for v in variables:
        vr = all_vars.index(v)
        head = (f'<{v.type} name="{v.name}" valueReference="{vr}" causality="{v.causality}" '
                f'variability="{_variability(v)}"{_initial(v)} description={quoteattr(v.description)}')
        head += ' declaredType="Color"' if v.type == "Enumeration" else ""
        if v.type in ("String", "Binary"):
            start = f'<Start value={quoteattr(_text(v.start))}/>' if v.start is not None else ""
            rows.append(f"    {head}>{start}</{v.type}>")
        else:
            start = f' start={quoteattr(_text(v.start))}' if v.start is not None else ""
            rows.append(f"    {head}{start}/>")
    outputs = "".join(f'<Output valueReference="{all_vars.index(v)}"/>' for v in variables if v.causality == "output")
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n'
            f'<fmiModelDescription fmiVersion="3.0" modelName="{name}" instantiationToken="{_guid(name, 3)}" '
            f'description="orchestrator test FMU" generationTool="build_test_fmus.py" variableNamingConvention="flat">\n'
            f'  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true" '
            f'canReturnEarlyAfterIntermediateUpdate="false"/>\n{types}'
            f'  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.01"/>\n'
            f'  <ModelVariables>\n' + "\n".join(rows) + "\n  </ModelVariables>\n"
            f'  <ModelStructure>{outputs}</ModelStructure>\n</fmiModelDescription>\n')


def build(name: str, fmi: int, out: Path, headers: Path, cc: str) -> Path:
    platform = "linux64" if fmi == 2 else "x86_64-linux"
    with tempfile.TemporaryDirectory(prefix=f"testfmu-{name}-") as temporary:
        work = Path(temporary)
        write_sources(name, fmi, work)
        library = work / f"{name}.so"
        sources = [HERE / f"fmi{fmi}_glue.c", HERE / "common.c", HERE / "models" / f"{name}.c", work / "vars.c"]
        subprocess.run([cc, *CFLAGS, "-shared", f"-I{headers}", f"-I{HERE}", f"-I{work}", "-o", str(library),
                        *map(str, sources), "-lm"], check=True)
        description = model_description_2(name) if fmi == 2 else model_description_3(name)
        target = out / f"fmi{fmi}" / f"{name}.fmu"
        target.parent.mkdir(parents=True, exist_ok=True)
        partial = target.with_suffix(".fmu.tmp")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("modelDescription.xml", description)
            archive.write(library, f"binaries/{platform}/{name}.so")
        partial.replace(target)
        return target


# ---------------------------------------------------------------- LS-BUS CAN nodes (lsbus/LsNode.c, own glue)

LS_MIME = 'application/org.fmi-standard.fmi-ls-bus.can; version="1.0.0"'
LS_NODES = {"LsNode": False, "LsNodeCountdown": True,     # name -> Tx_Clock is a countdown input clock
            "LsNodeLateCountdown": True}                 # its interval known only after fmi3UpdateDiscreteStates


def lsbus_model_description(name: str, countdown: bool) -> str:
    mime = quoteattr(LS_MIME)
    tx_clock = ('<Clock name="CanBus.Tx_Clock" valueReference="12" causality="input" variability="discrete" '
                'intervalVariability="countdown"/>' if countdown else
                '<Clock name="CanBus.Tx_Clock" valueReference="12" causality="output" variability="discrete" '
                'intervalVariability="triggered"/>')
    rows = [
        '<Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>',
        '<Int32 name="value" valueReference="1" causality="input" variability="discrete" start="0"/>',
        '<Int32 name="frame_id" valueReference="2" causality="parameter" variability="fixed" start="257"/>',
        '<Int32 name="rx_id" valueReference="3" causality="parameter" variability="fixed" start="-1"/>',
        '<Boolean name="send" valueReference="4" causality="parameter" variability="fixed" start="true"/>',
        '<Float64 name="period" valueReference="5" causality="parameter" variability="fixed" start="0"/>',
        '<Int32 name="received_value" valueReference="6" causality="output" variability="discrete" initial="exact" start="0"/>',
        '<Int32 name="received" valueReference="7" causality="output" variability="discrete" initial="exact" start="0"/>',
        '<Int32 name="confirmed" valueReference="8" causality="output" variability="discrete" initial="exact" start="0"/>',
        '<Int32 name="bus_errors" valueReference="9" causality="output" variability="discrete" initial="exact" start="0"/>',
        '<Float64 name="rx_time" valueReference="10" causality="output" variability="discrete" initial="exact" start="0"/>',
        f'<Binary name="CanBus.Tx_Data" valueReference="11" causality="output" variability="discrete" '
        f'initial="calculated" clocks="12" mimeType={mime}/>',
        tx_clock,
        f'<Binary name="CanBus.Rx_Data" valueReference="13" causality="input" variability="discrete" clocks="14" '
        f'mimeType={mime}><Start value=""/></Binary>',
        '<Clock name="CanBus.Rx_Clock" valueReference="14" causality="input" variability="discrete" '
        'intervalVariability="triggered"/>',
    ]
    outputs = "".join(f'<Output valueReference="{vr}"/>' for vr in (6, 7, 8, 9, 10, 11) + (() if countdown else (12,)))
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n'
            f'<fmiModelDescription fmiVersion="3.0" modelName="{name}" instantiationToken="{_guid(name, 3)}" '
            f'description="orchestrator LS-BUS test node" generationTool="build_test_fmus.py" '
            f'variableNamingConvention="structured">\n'
            f'  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true" '
            f'hasEventMode="true"/>\n'
            f'  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.001"/>\n'
            f'  <ModelVariables>\n    ' + "\n    ".join(rows) + "\n  </ModelVariables>\n"
            f'  <ModelStructure>{outputs}</ModelStructure>\n</fmiModelDescription>\n')


LS_TERMINALS = """<?xml version="1.0" encoding="UTF-8"?>
<fmiTerminalsAndIcons fmiVersion="3.0">
  <Terminals>
    <Terminal name="CanBus" terminalKind="org.fmi-ls-bus.network-terminal" matchingRule="org.fmi-ls-bus.transceiver">
      <TerminalMemberVariable variableName="CanBus.Tx_Data" memberName="Tx_Data" variableKind="signal"/>
      <TerminalMemberVariable variableName="CanBus.Tx_Clock" memberName="Tx_Clock" variableKind="signal"/>
      <TerminalMemberVariable variableName="CanBus.Rx_Data" memberName="Rx_Data" variableKind="signal"/>
      <TerminalMemberVariable variableName="CanBus.Rx_Clock" memberName="Rx_Clock" variableKind="signal"/>
    </Terminal>
  </Terminals>
</fmiTerminalsAndIcons>
"""
LS_MANIFEST = """<?xml version="1.0" encoding="UTF-8"?>
<fmiLayeredStandardManifest xmlns:fmi-ls="http://fmi-standard.org/fmi-ls-manifest" fmi-ls:fmi-ls-name="org.fmi-standard.fmi-ls-bus"
  fmi-ls:fmi-ls-version="1.0.0" fmi-ls:fmi-ls-description="FMI-LS-BUS CAN node" isBusSimulationFMU="false"/>
"""


def build_lsbus(name: str, countdown: bool, out: Path, headers: Path, cc: str) -> Path:
    with tempfile.TemporaryDirectory(prefix=f"testfmu-{name}-") as temporary:
        library = Path(temporary) / f"{name}.so"
        defines = (["-DCOUNTDOWN"] if countdown else []) + (["-DLATE_INTERVAL"] if "Late" in name else [])
        subprocess.run([cc, *CFLAGS, *defines, "-shared", f"-I{headers}", f"-I{HERE}", "-o", str(library),
                        str(HERE / "lsbus" / "LsNode.c")], check=True)
        target = out / "fmi3" / f"{name}.fmu"
        target.parent.mkdir(parents=True, exist_ok=True)
        partial = target.with_suffix(".fmu.tmp")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("modelDescription.xml", lsbus_model_description(name, countdown))
            archive.writestr("terminalsAndIcons/terminalsAndIcons.xml", LS_TERMINALS)
            archive.writestr("extra/org.fmi-standard.fmi-ls-bus/fmi-ls-manifest.xml", LS_MANIFEST)
            archive.write(library, f"binaries/x86_64-linux/{name}.so")
        partial.replace(target)
        return target


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--fmi-headers", type=Path, required=True)
    parser.add_argument("--cc", default="gcc")
    args = parser.parse_args(argv)
    if shutil.which(args.cc) is None:
        print(f"build_test_fmus.py: compiler {args.cc!r} not found", file=sys.stderr)
        return 1
    for name in MODELS:
        for fmi in (2, 3):
            print(f"  TEST FMU  {build(name, fmi, args.out, args.fmi_headers, args.cc)}")
    for name, countdown in LS_NODES.items():
        print(f"  TEST FMU  {build_lsbus(name, countdown, args.out, args.fmi_headers, args.cc)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
