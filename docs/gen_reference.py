"""The scenario file reference of the guide, generated from the schema code (so it cannot drift).

The key tables are the `key = default  # meaning` blocks of the docstrings of `orchestrator.scenario`
, `orchestrator.can.config` and `orchestrator.lsbus.config`. They are checked against the code before anything is written:

- scenario: a probe scenario is parsed with `orchestrator.scenario._Reader` traced, which gives every key
  the readers take, its type, default and whether it is required; `[fleet]` against `fleet.FLEET_DEFAULTS`;
- `[can]`: against `BUS_DEFAULTS`, `ROUTE_DEFAULTS` and `ROUTE_REQUIRED` of `orchestrator/can/config.py`;
- `[lsbus.<network>]`: against `NETWORK_DEFAULTS` and `NETWORK_REQUIRED` of `orchestrator/lsbus/config.py`.

A key read but not documented, documented but not read, or documented with another default is a
`ReferenceDrift` (and `make docs` fails). The mkdocs hook (`docs/hooks.py`) puts the tables into
`docs/scenario-reference.md`; `python docs/gen_reference.py` prints them.
"""
from __future__ import annotations

import contextlib
import dataclasses
import re
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_HEADER = re.compile(r"^(\[\[?)([^\]]+)(\]\]?)\s*(?:#\s?(.*))?$")
_KEY = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\s*=\s*(.*)$")
_COMMENT = re.compile(r"\s+#(?:\s|$)")


class ReferenceDrift(Exception):
    """The documented keys and the code disagree."""


@dataclasses.dataclass
class Key:
    name: str
    value: str                  # as written: a TOML literal, <required> or <text>
    description: str
    kind: str = ""              # filled from the code
    required: bool = False

    @property
    def computed(self) -> bool:
        return self.value.startswith("<") and self.value.endswith(">")


@dataclasses.dataclass
class Section:
    name: str                   # "" (top level), "algorithm", "instances.<name>", "can.route", ...
    array: bool                 # [[...]]
    description: str
    keys: dict[str, Key] = dataclasses.field(default_factory=dict)
    required: bool = False


def parse_block(docstring: str) -> dict[str, Section]:
    """The indented `key = value  # comment` block of a docstring -> sections in order."""
    sections = {"": Section("", False, "")}
    current, last = sections[""], None
    for line in docstring.splitlines():
        if not line.startswith("    "):
            last = None
            continue
        text = line.strip()
        if not text:
            continue
        if text.startswith("#"):                      # continuation of the last description
            target = last if last is not None else current
            target.description = (target.description + " " + text.lstrip("# ").strip()).strip()
            continue
        header = _HEADER.match(text)
        if header:
            current = Section(header.group(2), header.group(1) == "[[", (header.group(4) or "").strip())
            sections[current.name] = current
            last = current
            continue
        key = _KEY.match(text)
        if not key:
            raise ReferenceDrift(f"cannot read the schema line {text!r}")
        value, _, comment = _split_comment(key.group(2))
        last = current.keys[key.group(1)] = Key(key.group(1), value, comment)
    return sections


def _split_comment(text: str) -> tuple[str, str, str]:
    match = _COMMENT.search(text)
    if not match:
        return text.strip(), "", ""
    return text[:match.start()].strip(), "#", text[match.end():].strip()


def _literal(text: str):
    return tomllib.loads(f"v = {text}")["v"]


def _type_name(kinds: tuple, refinement: str = "") -> str:
    if refinement:
        return refinement
    names = {str: "string", float: "number", int: "integer", bool: "boolean", list: "array", dict: "table"}
    return " or ".join(names.get(k, k.__name__) for k in kinds)


def _value_type(value) -> str:
    if isinstance(value, bool):
        return "boolean"
    return {int: "integer", float: "number", str: "string", list: "array", dict: "table"}.get(type(value), "")


# ------------------------------------------------------------------ scenario: the readers traced

def trace_scenario_readers() -> dict[tuple[str, str], dict]:
    """(section, key) -> {kinds, default, required, refinement} for every key the scenario readers take."""
    from orchestrator import scenario as sc
    calls: dict[tuple[str, str], dict] = {}

    def section_of(where: str) -> str:
        where = re.sub(r"^instances\.[^.]+$", "instances.<name>", where)
        return re.sub(r"\[\d+\]$", "", where)

    original = {name: getattr(sc._Reader, name) for name in ("get", "positive", "finite", "strings")}

    def get(self, name, kinds, default=None, required=False):
        calls.setdefault((section_of(self.where), name), {"kinds": kinds, "default": default,
                                                          "required": required, "refinement": ""})
        return original["get"](self, name, kinds, default, required)

    def refined(method, label):
        def wrapper(self, name, *args, **kwargs):
            result = original[method](self, name, *args, **kwargs)
            calls[(section_of(self.where), name)]["refinement"] = label
            return result
        return wrapper

    probe = {"algorithm": {"stop_time": 1.0}, "instances": {"a": {"fmu": "a.fmu"}},
             "connections": [{"from": "a.y", "to": "a.u"}],
             "channels": [{"kind": "delay", "from": ["a.y"], "to": ["a.u"]}]}
    patches = {"get": get, "positive": refined("positive", "positive number"),
               "finite": refined("finite", "number"), "strings": refined("strings", "array of strings")}
    with contextlib.ExitStack() as stack:
        for name, function in patches.items():
            setattr(sc._Reader, name, function)
            stack.callback(setattr, sc._Reader, name, original[name])
        sc.parse_scenario(probe, Path("probe.toml"))
    return calls


def scenario_sections() -> dict[str, Section]:
    from orchestrator import fleet, scenario as sc
    sections = parse_block(sc.__doc__)
    calls = trace_scenario_readers()
    problems = []
    tables = {k for (s, k), c in calls.items() if s == "" and c["kinds"] in ((dict,), (list,))}
    documented_tables = {name.split(".")[0] for name in sections if name}
    if tables != documented_tables:
        problems.append(f"sections: read {sorted(tables)}, documented {sorted(documented_tables)}")
    for name, section in sections.items():
        if name in ("fleet", "can", "lsbus"):
            continue
        read = {k: c for (s, k), c in calls.items() if s == name and not (s == "" and k in tables)}
        problems += _compare(name, section, read)
    for name, call in calls.items():
        if name[0] == "" and name[1] in tables:
            top = name[1]
            for section in sections.values():
                if section.name.split(".")[0] == top and section.name.count(".") <= 1:
                    section.required = call["required"]
    fleet_section = sections.get("fleet")
    if fleet_section is None or set(fleet_section.keys) != set(fleet.FLEET_DEFAULTS):
        problems.append(f"[fleet]: keys {sorted(fleet.FLEET_DEFAULTS)} in fleet.FLEET_DEFAULTS, documented "
                        f"{sorted(fleet_section.keys) if fleet_section else []}")
    else:
        for key in fleet_section.keys.values():
            default = fleet.FLEET_DEFAULTS[key.name]
            key.kind = _value_type(default)
            if not key.computed and _literal(key.value) != default:
                problems.append(f"fleet.{key.name}: documented {key.value}, FLEET_DEFAULTS has {default!r}")
    if problems:
        raise ReferenceDrift("orchestrator/scenario.py docstring vs the code:\n  " + "\n  ".join(problems))
    return sections


def _compare(name: str, section: Section, read: dict[str, dict]) -> list[str]:
    where = name or "top level"
    problems = [f"{where}: key '{k}' is read but not documented" for k in read if k not in section.keys]
    problems += [f"{where}: key '{k}' is documented but not read" for k in section.keys if k not in read]
    for key in section.keys.values():
        call = read.get(key.name)
        if call is None:
            continue
        key.kind, key.required = _type_name(call["kinds"], call["refinement"]), call["required"]
        if (key.value == "<required>") != call["required"]:
            problems.append(f"{where}.{key.name}: required is {call['required']}, documented {key.value}")
        elif not key.computed and _literal(key.value) != call["default"]:
            problems.append(f"{where}.{key.name}: documented default {key.value}, the code has {call['default']!r}")
    return problems


# ------------------------------------------------------------------ [can]

def can_sections() -> dict[str, Section]:
    from orchestrator.can import config
    sections = parse_block(config.__doc__)
    problems = []
    bus, route = sections.get("can"), sections.get("can.route")
    if bus is None or route is None:
        raise ReferenceDrift("orchestrator/can/config.py docstring: needs a [can] and a [[can.route]] block")
    problems += _compare_defaults("can", bus, config.BUS_DEFAULTS, (), config.CanConfig)
    problems += _compare_defaults("can.route", route, config.ROUTE_DEFAULTS, config.ROUTE_REQUIRED,
                                  config.RouteConfig)
    if problems:
        raise ReferenceDrift("orchestrator/can/config.py docstring vs the code:\n  " + "\n  ".join(problems))
    return {"can": bus, "can.route": route}


def lsbus_sections() -> dict[str, Section]:
    from orchestrator.lsbus import config
    sections = parse_block(config.__doc__)
    network = sections.get("lsbus.<network>")
    if network is None:
        raise ReferenceDrift("orchestrator/lsbus/config.py docstring: needs a [lsbus.<network>] block")
    problems = _compare_defaults("lsbus.<network>", network, config.NETWORK_DEFAULTS, config.NETWORK_REQUIRED,
                                 config.NetworkSpec)
    if problems:
        raise ReferenceDrift("orchestrator/lsbus/config.py docstring vs the code:\n  " + "\n  ".join(problems))
    return {"lsbus.<network>": network}


def _annotation_type(config_class, name: str) -> str:
    """The type of a key whose default is computed: from the parsed configuration's field annotation."""
    fields = {f.name: str(f.type) for f in dataclasses.fields(config_class)}
    kind = fields.get(name, "").replace(" | None", "")
    return {"bool": "boolean", "float": "number", "int": "integer", "str": "string"}.get(kind, "")


def _compare_defaults(where: str, section: Section, defaults: dict, required: tuple, config_class) -> list[str]:
    known = set(defaults) | set(required)
    problems = [f"{where}: key '{k}' is in the code but not documented" for k in known if k not in section.keys]
    problems += [f"{where}: key '{k}' is documented but not in the code" for k in section.keys if k not in known]
    for key in section.keys.values():
        if key.name in required:
            key.required = True
            key.kind = _value_type(_literal(key.value)) if not key.computed else ""
        elif key.name in defaults:
            default = defaults[key.name]
            key.kind = _value_type(default) if default is not None else _annotation_type(config_class, key.name)
            if not key.computed and _literal(key.value) != default:
                problems.append(f"{where}.{key.name}: documented default {key.value}, the code has {default!r}")
    return problems


# ------------------------------------------------------------------ markdown

def _cell(text: str, code: bool = False) -> str:
    text = text.replace("|", "\\|")
    return text if code else text.replace("<", "&lt;").replace(">", "&gt;")


def _default_cell(key: Key) -> str:
    if key.value == "<required>" or (key.required and not key.computed):
        return "**required**" + (f" (e.g. `{_cell(key.value, True)}`)" if key.value != "<required>" else "")
    if key.computed:
        return _cell(key.value[1:-1])
    return f"`{_cell(key.value, True)}`"


def section_table(section: Section, prefix: str = "") -> str:
    rows = ["| key | type | default | meaning |", "|---|---|---|---|"]
    for key in section.keys.values():
        rows.append(f"| `{prefix}{key.name}` | {key.kind or '–'} | {_default_cell(key)} | {_cell(key.description)} |")
    return "\n".join(rows)


def _title(section: Section) -> str:
    return f"[[{section.name}]]" if section.array else f"[{section.name}]"


def scenario_markdown() -> str:
    parts = []
    for name, section in scenario_sections().items():
        if name == "":
            parts.append("### Top level\n\n" + section_table(section))
            continue
        required = " (required)" if section.required else ""
        text = f"### `{_title(section)}`{required}\n\n{_cell(section.description)}"
        if section.keys:
            text += "\n\n" + section_table(section)
        parts.append(text)
    return "\n\n".join(parts) + "\n"


def can_markdown(sections: dict[str, Section] | None = None) -> str:
    sections = can_sections() if sections is None else sections
    return "\n\n".join(f"### `{_title(s)}`\n\n{_cell(s.description)}\n\n{section_table(s)}".replace("\n\n\n", "\n\n")
                       for s in sections.values()) + "\n"


def lsbus_markdown() -> str:
    return can_markdown(lsbus_sections())


def scenarios_markdown() -> str:
    """The shipped scenarios (scenarios/*.toml) with their `description`."""
    rows = ["| scenario | what |", "|---|---|"]
    for path in sorted((ROOT / "scenarios").glob("*.toml")):
        description = tomllib.loads(path.read_text(encoding="utf-8")).get("description", "")
        rows.append(f"| `scenarios/{path.name}` | {_cell(description)} |")
    return "\n".join(rows) + "\n"


def main() -> int:
    sys.path.insert(0, str(ROOT))
    try:
        print("## Scenario\n\n" + scenario_markdown() + "\n## CAN\n\n" + can_markdown() +
              "\n## FMI-LS-BUS\n\n" + lsbus_markdown())
    except ReferenceDrift as e:
        print(f"gen_reference: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
