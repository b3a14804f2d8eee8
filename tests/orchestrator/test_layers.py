"""The layers of orchestrator/README.md as import-linter checks them (contracts in pyproject.toml), and the
checks themselves: each contract fails on a copy of the package with one deliberate upward import, and the
module graph (grimp, an independent reading of the imports) has no cycle."""
from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import grimp
import pytest

from orchestrator.system import strongly_connected_components

ROOT = Path(__file__).resolve().parents[2]
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")


def lint(cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(LINT_IMPORTS), "--no-cache", "--no-logo"], cwd=cwd, capture_output=True, text=True,
                          timeout=300, env={"PATH": str(LINT_IMPORTS.parent), "PYTHONPATH": str(cwd)})


def test_the_import_contracts_hold():
    proc = lint(ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Contracts: " in proc.stdout and " 0 broken" in proc.stdout


@pytest.fixture
def package_copy(tmp_path: Path) -> Path:
    """The package's Python files and the contracts, in a folder of their own."""
    shutil.copytree(ROOT / "orchestrator", tmp_path / "orchestrator",
                    ignore=shutil.ignore_patterns("__pycache__", "_data", "native", "*.dbc"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path)
    return tmp_path


# (module of the copy, the import added to it, the contract it breaks, the message naming the offender)
VIOLATIONS = [
    ("fmu.py", "from . import execution", "The orchestrator's layers",
     "orchestrator.fmu is not allowed to import orchestrator.execution"),
    ("_clib.py", "from . import fmu", "The orchestrator's layers",
     "orchestrator._clib is not allowed to import orchestrator.fmu"),
    ("scenario.py", "import orchestrator.can", "The core does not import the CAN adapter",
     "orchestrator.scenario is not allowed to import orchestrator.can"),
    ("can/route.py", "from . import integration", "The CAN adapter's layers",
     "orchestrator.can.route is not allowed to import orchestrator.can.integration"),
    ("execution.py", "import orchestrator.lsbus", "The core does not import the LS-BUS importer",
     "orchestrator.execution is not allowed to import orchestrator.lsbus"),
    ("lsbus/terminals.py", "from . import network", "The LS-BUS importer's layers",
     "orchestrator.lsbus.terminals is not allowed to import orchestrator.lsbus.network"),
    ("system.py", "import cantools", "python-can and cantools are imported by the CAN adapter only",
     "orchestrator.system -> cantools"),
]


@pytest.mark.parametrize("module, line, contract, message", VIOLATIONS, ids=[v[0] for v in VIOLATIONS])
def test_each_contract_fails_on_an_upward_import(package_copy, module, line, contract, message):
    path = package_copy / "orchestrator" / module
    text = path.read_text()
    anchor = "from __future__ import annotations\n"
    path.write_text(text.replace(anchor, anchor + line + "  # the deliberate violation\n", 1))
    proc = lint(package_copy)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    text = " ".join(proc.stdout.split())           # (long lines are wrapped)
    assert re.search(re.escape(contract) + r"(?:(?!KEPT).)*? BROKEN", text), proc.stdout
    assert message in text, proc.stdout


def test_the_unmodified_copy_passes(package_copy):
    """(So the failures above come from the added import, not from the copying.)"""
    proc = lint(package_copy)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def cycles_in(root: Path) -> list[list[str]]:
    """The cycles (strongly connected components of more than one module, by the project's own Tarjan in
    orchestrator.system) of the package `orchestrator` below `root`. grimp reads the import graph in a fresh
    interpreter (this one has the package imported already, and grimp would find that one)."""
    code = ("import json, sys, grimp; g = grimp.build_graph('orchestrator', cache_dir=None); "
            "print(json.dumps({m: sorted(g.find_modules_directly_imported_by(m)) for m in sorted(g.modules)}))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, cwd=root, env={"PYTHONPATH": str(root)})
    assert proc.returncode == 0, proc.stderr
    graph = json.loads(proc.stdout)
    return sorted(sorted(c) for c in strongly_connected_components(graph) if len(c) > 1)


def test_no_import_cycle_among_the_modules():
    assert cycles_in(ROOT) == []


def test_the_cycle_finder_finds_a_cycle(package_copy):
    path = package_copy / "orchestrator" / "errors.py"
    path.write_text(path.read_text() + "\nfrom . import resources  # noqa: E402  (resources imports errors)\n")
    assert cycles_in(package_copy) == [["orchestrator.errors", "orchestrator.resources"]]
