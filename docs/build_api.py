"""The checks of the API reference (`make docs` runs them from docs/hooks.py; mkdocstrings renders the pages).

Problems: a warning Python emits while importing the public modules, a name listed in a module's
`__all__` that the module does not have, and a broken reference: a backticked `orchestrator.xxx`
name in a docstring that does not resolve to a documented module or public name.

    python docs/build_api.py       (exit 1 and the list on a problem)
"""
from __future__ import annotations

import importlib
import inspect
import re
import sys
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODULES = ["orchestrator", "orchestrator.testing", "orchestrator.pytest_plugin", "orchestrator.resources",
           "orchestrator.execution", "orchestrator.scenario", "orchestrator.errors", "orchestrator.can"]
REFERENCE = re.compile(r"`(orchestrator(?:\.[A-Za-z_][A-Za-z0-9_]*)*)`")


def _documented_objects(module) -> list[tuple[str, object]]:
    """(qualified name, object) of the module and of every name in its __all__ (and their public members)."""
    out = [(module.__name__, module)]
    for name in getattr(module, "__all__", []):
        if not hasattr(module, name):
            continue                                   # reported by check()
        value = getattr(module, name)
        out.append((f"{module.__name__}.{name}", value))
        if inspect.isclass(value):
            out += [(f"{module.__name__}.{name}.{member}", attribute) for member, attribute in vars(value).items()
                    if not member.startswith("_") and (inspect.isfunction(attribute) or isinstance(attribute, property))]
    return out


def _resolves(reference: str, documented: set[str]) -> bool:
    """`orchestrator.a.b`: a documented module, or a public name reachable from one."""
    if reference in documented:
        return True
    parts = reference.split(".")
    for cut in range(len(parts) - 1, 0, -1):
        module_name = ".".join(parts[:cut])
        if module_name not in MODULES:
            continue
        value = importlib.import_module(module_name)
        for part in parts[cut:]:
            if part.startswith("_") or not hasattr(value, part):
                return False
            value = getattr(value, part)
        return ".".join(parts[:cut + 1]) in documented
    return False


def check(modules) -> list[str]:
    """Problems of the documented modules: missing __all__, __all__ names missing, broken references."""
    problems = []
    documented = {name for module in modules for name, _ in _documented_objects(module)}
    for module in modules:
        if not hasattr(module, "__all__"):
            problems.append(f"{module.__name__}: no __all__ (the public names must be listed)")
        for name in getattr(module, "__all__", []):
            if not hasattr(module, name):
                problems.append(f"{module.__name__}.__all__: '{name}' is not defined")
        for name, value in _documented_objects(module):
            doc = inspect.getdoc(value) if not isinstance(value, (str, int, float)) else None
            for reference in REFERENCE.findall(doc or ""):
                if not _resolves(reference, documented):
                    problems.append(f"{name}: broken reference `{reference}`")
    return list(dict.fromkeys(problems))


def api_problems() -> list[str]:
    """`check` on every module of MODULES, plus every warning Python emits while importing them."""
    sys.path.insert(0, str(ROOT))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        modules = [importlib.import_module(name) for name in MODULES]
        for module in modules:               # names imported on first use (orchestrator.__getattr__) resolved now
            for name in getattr(module, "__all__", []):
                getattr(module, name, None)
        problems = check(modules)
    return problems + [f"warning: {w.category.__name__}: {w.message}" for w in caught]


def main(argv: list[str]) -> int:
    problems = api_problems()
    if problems:
        print("API reference: " + f"{len(problems)} problem(s):\n  " + "\n  ".join(problems), file=sys.stderr)
        return 1
    print(f"API reference: {len(MODULES)} modules, no problem")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
