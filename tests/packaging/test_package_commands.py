"""`orchestrator --version`, `fmus`, `info` and scenario names, run from a directory outside the repository."""
from __future__ import annotations

import importlib.metadata
import json
import re
import subprocess
import sys
import tomllib

import pytest

from tests.conftest import FLEX1_NAMES, ROOT, fmu_path


def orchestrator(*args, cwd):
    return subprocess.run([sys.executable, "-m", "orchestrator", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_version_comes_from_one_place(tmp_path):
    import orchestrator as package
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" in pyproject["project"]["dynamic"] and "version" not in pyproject["project"]
    assert pyproject["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "orchestrator.__version__"}
    assert re.fullmatch(r"\d+\.\d+\.\d+", package.__version__)
    assert importlib.metadata.version("robosync") == package.__version__    # what pip recorded
    proc = orchestrator("--version", cwd=tmp_path)
    assert proc.returncode == 0 and proc.stdout.strip() == f"orchestrator (robosync) {package.__version__}"


def test_scenario_name_resolves_from_any_directory(tmp_path):
    for name in FLEX1_NAMES:
        fmu_path(2, name)
    proc = orchestrator("validate", "flex1", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(str(ROOT / "scenarios" / "flex1.toml")) and "3 instances" in proc.stdout
    proc = orchestrator("run", "flex1.toml", "--stop-time", "0.01", "--no-plots", "--no-progress", "--output", "out",
                        cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["steps"] == 20


def test_a_file_in_the_working_directory_wins_and_unknown_names_fail_as_before(tmp_path):
    (tmp_path / "flex1").write_text("not toml at all = = =")
    proc = orchestrator("validate", "flex1", cwd=tmp_path)
    assert proc.returncode == 2 and "flex1:1: TOML syntax error" in proc.stderr
    proc = orchestrator("validate", "no_such_scenario", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip() == "orchestrator: error: no_such_scenario: scenario file not found"


def test_fmus_out_copies_every_built_fmu(tmp_path):
    built = sorted((ROOT / "fmus" / "dist").glob("fmi*/*.fmu"))
    assert len(built) >= 2 * len(FLEX1_NAMES)
    proc = orchestrator("fmus", "--out", "copies", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    copies = sorted((tmp_path / "copies").glob("fmi*/*.fmu"))
    assert [c.relative_to(tmp_path / "copies") for c in copies] == [b.relative_to(ROOT / "fmus" / "dist") for b in built]
    assert all(c.read_bytes() == b.read_bytes() for c, b in zip(copies, built))
    assert proc.stdout.split() == [str(c.relative_to(tmp_path)) for c in copies]     # as given: copies/...
    proc = orchestrator("fmus", "--fmi", "3", cwd=tmp_path)
    assert proc.returncode == 0 and proc.stdout.split() == [str(b) for b in built if b.parent.name == "fmi3"]


def test_fmus_out_into_an_unwritable_place_is_one_error_line(tmp_path):
    (tmp_path / "file").write_text("")
    proc = orchestrator("fmus", "--out", tmp_path / "file" / "below", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith(f"orchestrator: error: {tmp_path / 'file' / 'below'}: cannot copy the FMUs there")


def test_info_names_the_installation_and_built_fmus_by_name(tmp_path):
    proc = orchestrator("info", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert f"(repository: {ROOT})" in proc.stdout and "flex1, flex1_can" in proc.stdout
    proc = orchestrator("info", "fmi3/Flex1SlaveController", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("Flex1SlaveController  FMI 3.0")
    proc = orchestrator("info", "Flex1SlavePlant", cwd=tmp_path)
    assert proc.returncode == 0 and proc.stdout.startswith("Flex1SlavePlant  FMI 2.0")


@pytest.mark.parametrize("argument", ["NoSuchFmu", "fmi3/NoSuchFmu"])
def test_info_of_an_unknown_fmu_is_one_error_line(tmp_path, argument):
    proc = orchestrator("info", argument, cwd=tmp_path)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr and argument in proc.stderr
