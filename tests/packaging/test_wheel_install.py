"""The wheel as a user gets it: built from the repository, installed into a fresh venv outside it, and used there
(`orchestrator run flex1`, `orchestrator fmus --out`, `fmpy validate`, the example suite with the plugin loaded
from the installed package). One build and one venv for the module. The wheel and its dependencies are installed
by uv when the dev venv has it (`make venv`: its cache holds the same packages, so nothing is downloaded again;
a fresh machine's pip cache is empty), else by pip; either resolves the wheel's requirements from the registry.
The user venv's processes write their bytecode as a user's would (PYTHONDONTWRITEBYTECODE, set on CI, is left out
of their environment): without it every process compiled numpy, scipy, fmpy ... from source again."""
from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tarfile
import time
import zipfile
from pathlib import Path

import pytest

import orchestrator
from tests.conftest import ROOT

# build's isolated environments (setuptools, twice: the sdist, then the wheel from it) and the user venv's packages
# installed by uv when the venv has it (make venv); pip took 6 times as long to make each build environment.
INSTALLER = ["--installer", "uv"] if importlib.util.find_spec("uv") else []
BUILT = sorted((ROOT / "fmus" / "dist").glob("fmi*/*.fmu"))
NATIVE = ROOT / "build" / "native" / "libstepper.so"


def _run(command, cwd, timeout=600, env=None):
    return subprocess.run([str(c) for c in command], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env=env)


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(venv bin directory, wheel, sdist, a working directory outside the repository, environment)."""
    if len(BUILT) < 18 or not NATIVE.is_file():
        pytest.fail("the FMUs and the native library are not built: run `make fmus native` first")
    base = tmp_path_factory.mktemp("wheel")
    installer = INSTALLER
    proc = _run([sys.executable, "-m", "build", *installer, "--outdir", base / "dist", ROOT], cwd=base, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    wheel, = (base / "dist").glob("robosync-*.whl")
    sdist, = (base / "dist").glob("robosync-*.tar.gz")
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTEST_ADDOPTS", "PYTHONDONTWRITEBYTECODE")}
    proc = _run([sys.executable, "-m", "venv", base / "venv"], cwd=base)
    assert proc.returncode == 0, proc.stderr
    bin_dir = base / "venv" / "bin"
    started = time.perf_counter()
    # No .pyc of numpy, scipy, dask ... ahead (uv's default, pip's --no-compile: CPU the suite would pay for modules
    # it never imports); Python compiles what it imports, once, as it does for a user.
    if INSTALLER:
        command = [sys.executable, "-m", "uv", "pip", "install", "-q", "--python", bin_dir / "python", wheel, "pytest"]
    else:
        command = [bin_dir / "python", "-m", "pip", "install", "-q", "--no-compile", "--disable-pip-version-check",
                   wheel, "pytest"]
    proc = _run(command, cwd=base, timeout=900, env=env)
    install_seconds = time.perf_counter() - started
    assert proc.returncode == 0, proc.stderr[-3000:]
    print(f"\nwheel {wheel.name}: {wheel.stat().st_size / 1e6:.2f} MB, sdist {sdist.stat().st_size / 1e6:.2f} MB, "
          f"{'uv pip' if INSTALLER else 'pip'} install (with dependencies) {install_seconds:.1f} s")
    work = base / "user"
    work.mkdir()
    return bin_dir, wheel, sdist, work, env


def test_wheel_and_sdist_carry_the_fmus_scenarios_and_native_library(installed):
    _, wheel, sdist, _, _ = installed
    version = orchestrator.__version__
    assert wheel.name.startswith(f"robosync-{version}-py3-none-") and wheel.name.endswith(".whl")
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        for fmu in BUILT:
            member = f"orchestrator/_data/fmus/dist/{fmu.parent.name}/{fmu.name}"
            assert archive.read(member) == fmu.read_bytes(), member      # every platform binary inside, as built
        assert archive.read("orchestrator/_data/build/native/libstepper.so") == NATIVE.read_bytes()
        scenarios = {n for n in names if n.startswith("orchestrator/_data/scenarios/")}
        assert {f"orchestrator/_data/scenarios/{p.name}" for p in (ROOT / "scenarios").glob("*.toml")} == scenarios
        assert {"orchestrator/can/route.py", "orchestrator/can/encoders.dbc", "orchestrator/pytest_plugin.py"} <= names
        entry_points = archive.read(f"robosync-{version}.dist-info/entry_points.txt").decode()
        assert "[pytest11]\nrobosync = orchestrator.pytest_plugin" in entry_points
        assert "orchestrator = orchestrator.cli:main" in entry_points
    with tarfile.open(sdist) as archive:
        members = set(archive.getnames())
    prefix = f"robosync-{version}/orchestrator/_data/"
    assert {f"{prefix}fmus/dist/{f.parent.name}/{f.name}" for f in BUILT} <= members
    assert f"{prefix}build/native/libstepper.so" in members and f"{prefix}scenarios/flex1.toml" in members


def test_version_and_info_outside_the_repository(installed):
    bin_dir, _, _, work, env = installed
    proc = _run([bin_dir / "orchestrator", "--version"], cwd=work, env=env)
    assert proc.stdout.strip() == f"orchestrator (robosync) {orchestrator.__version__}"
    proc = _run([bin_dir / "orchestrator", "info"], cwd=work, env=env)
    assert proc.returncode == 0, proc.stderr
    site = str(bin_dir.parent)
    assert "installed package: " + site in proc.stdout and "flex1, flex1_can" in proc.stdout
    assert f"native stepping library: {site}" in proc.stdout and f"FMUs: {len(BUILT)} " in proc.stdout


def test_run_flex1_by_name_with_the_installed_fmus(installed):
    bin_dir, _, _, work, env = installed
    proc = _run([bin_dir / "orchestrator", "run", "flex1", "--stop-time", "1.0", "--no-progress"], cwd=work, env=env)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((work / "results" / "flex1" / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["steps"] == 2000
    assert summary["stepping"] == "native"                               # the packaged library was loaded
    assert summary["scenario"]["file"].startswith(str(bin_dir.parent))   # the installed scenario, not the clone's
    rows = (work / "results" / "flex1" / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + 1001 and rows[0].startswith("time,master.q_ref[1]")
    assert (work / "results" / "flex1" / "error.png").read_bytes()[:4] == b"\x89PNG"


def test_fmus_out_gives_valid_fmus(installed):
    bin_dir, _, _, work, env = installed
    proc = _run([bin_dir / "orchestrator", "fmus", "--out", "fmus"], cwd=work, env=env)
    assert proc.returncode == 0, proc.stderr
    copies = sorted((work / "fmus").glob("fmi*/*.fmu"))
    assert [(c.parent.name, c.name) for c in copies] == [(b.parent.name, b.name) for b in BUILT]
    check = ("import sys\nfrom fmpy.validation import validate_fmu\n"       # what `fmpy validate` runs, in one process
             "for path in sys.argv[1:]:\n    problems = validate_fmu(path)\n    print(path, len(problems), *problems, sep=' | ')")
    proc = _run([bin_dir / "python", "-c", check, *copies], cwd=work, env=env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == [f"{c} | 0" for c in copies]
    proc = _run([bin_dir / "fmpy", "validate", copies[-1]], cwd=work, env=env)     # and the command itself once
    assert proc.returncode == 0 and proc.stdout.strip() == "No problems found.", proc.stdout + proc.stderr


def test_the_example_suite_passes_with_the_installed_plugin(installed):
    bin_dir, _, _, work, env = installed
    shutil.copytree(ROOT / "examples", work / "examples")
    proc = _run([bin_dir / "python", "-m", "pytest", "-p", "no:cacheprovider", "examples/tests"], cwd=work,
                timeout=900, env=env)
    assert proc.returncode == 0, proc.stdout[-5000:] + proc.stderr[-2000:]
    assert f"robosync {orchestrator.__version__} (installed package: {bin_dir.parent}" in proc.stdout
    expected = sum(1 for test in (ROOT / "examples" / "tests").glob("test_*.py")
                   for line in test.read_text().splitlines() if line.startswith("def test_"))
    assert f"{expected} passed" in proc.stdout and "failed" not in proc.stdout


def test_building_without_the_built_artefacts_names_what_is_missing(tmp_path):
    """A clone where `make fmus native` has not run: the wheel build stops and says what to do."""
    source = tmp_path / "clone"
    shutil.copytree(ROOT / "orchestrator", source / "orchestrator", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "scenarios", source / "scenarios")
    for name in ("pyproject.toml", "setup.py", "README.md"):
        shutil.copy(ROOT / name, source / name)
    proc = _run([sys.executable, "-m", "build", *INSTALLER, "--wheel", "--outdir", tmp_path / "dist", source],
                cwd=tmp_path)
    assert proc.returncode != 0 and not list(tmp_path.glob("dist/*.whl"))
    assert ("setup.py: nothing built at fmus/dist/fmi*/*.fmu, build/native/libstepper.so: run `make dist` "
            "(or `make fmus native` first)") in proc.stdout + proc.stderr
